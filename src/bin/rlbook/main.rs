//! The `rlbook` command line: train, replay, evaluate, plot, list envs, regenerate the book's
//! figures.
//!
//! Every failure is reported as one line on stderr with a non-zero exit code; no input makes it
//! panic.

mod commands;
mod driver;
mod dyna;
mod oneshot;
mod ppo;
mod train;

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand, ValueEnum};

#[derive(Parser)]
#[command(
    name = "rlbook",
    version,
    about = "Robot-learning lectures as runnable Rust"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Train an algorithm; writes DIR/metrics.csv and DIR/summary.json (and DIR/checkpoint.json
    /// for the algorithms that resume).
    Train {
        #[command(subcommand)]
        algorithm: train::Algorithm,
    },
    /// Replay actions from a given state under the gymnasium oracle protocol; one JSON line per step.
    Replay {
        /// Env name or id (the oracle recordings are of cartpole, pendulum and acrobot).
        #[arg(long, value_enum, ignore_case = true)]
        env: rlbook::env::EnvId,
        /// The initial internal state as a JSON array, e.g. "[0.01, 0, 0.02, 0]".
        #[arg(long)]
        state: String,
        /// The actions: a JSON array, or the path of a file holding one (or an oracle file).
        #[arg(long)]
        actions: String,
    },
    /// Evaluate a saved policy: mean ± std return over N episodes, optionally a GIF of the first.
    Eval {
        /// A checkpoint.json, or the run folder holding one.
        checkpoint: PathBuf,
        /// Episodes to play.
        #[arg(long, default_value_t = 10)]
        episodes: usize,
        /// Seed of the first episode's reset (episode i uses seed + i) and of the action sampling.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Take the most likely action instead of sampling.
        #[arg(long)]
        deterministic: bool,
        /// Write the first episode as a GIF animation to this path.
        #[arg(long)]
        render: Option<PathBuf>,
    },
    /// Overlay runs (mean ± standard error over runs that differ only in their seed) into an SVG.
    Plot {
        /// Run folders (each with metrics.csv and summary.json).
        #[arg(required = true)]
        runs: Vec<PathBuf>,
        /// The SVG to write.
        #[arg(long, default_value = "runs/plot.svg")]
        out: PathBuf,
        /// The x axis: a metrics column such as iteration or env_steps.
        #[arg(long, default_value = "env_steps")]
        x: String,
        /// The y axis: a metrics column such as mean_return.
        #[arg(long, default_value = "mean_return")]
        metric: String,
    },
    /// List the environments with their spaces.
    Envs,
    /// Run a benchmark (wall-clock measurements; see BENCHMARKS.md).
    Bench {
        /// A benchmark name; omit for all.
        name: Option<String>,
        /// Where plots go.
        #[arg(long, default_value = "book/src/figures")]
        out: PathBuf,
    },
    /// Regenerate the book's figures (all, or the one named).
    Figures {
        /// A figure name; omit for all.
        name: Option<String>,
        /// Output folder.
        #[arg(long, default_value = "book/src/figures")]
        out: PathBuf,
        /// List the figures instead of making them.
        #[arg(long)]
        list: bool,
        /// Only the figures of this cost (light: what CI remakes; heavy: the long training runs).
        #[arg(long, value_enum, conflicts_with = "name")]
        cost: Option<FigureCost>,
    },
}

/// The `--cost` of `rlbook figures`.
#[derive(Clone, Copy, ValueEnum)]
enum FigureCost {
    /// Figures that take seconds to a minute or two: CI remakes them on every run.
    Light,
    /// Figures made of many long training runs: remade on demand and committed.
    Heavy,
}

/// A command's failure: the library's error, with what the command had saved by then.
struct Failure {
    error: rlbook::error::Error,
    note: Option<String>,
}

impl From<rlbook::error::Error> for Failure {
    fn from(error: rlbook::error::Error) -> Self {
        Failure { error, note: None }
    }
}

/// What every command returns.
type CliResult = std::result::Result<(), Failure>;

/// Restores the default action of SIGPIPE, so that `rlbook envs | head` ends quietly the way a
/// Unix tool does when its reader goes away, instead of Rust's print macros panicking on the
/// broken pipe.
#[cfg(unix)]
fn quiet_broken_pipe() {
    const SIGPIPE: i32 = 13;
    const SIG_DFL: usize = 0;
    unsafe extern "C" {
        fn signal(signum: i32, handler: usize) -> usize;
    }
    // SAFETY: `signal` from the C library, called once before any thread starts, with the
    // default disposition, which installs no Rust handler.
    unsafe {
        signal(SIGPIPE, SIG_DFL);
    }
}

#[cfg(not(unix))]
fn quiet_broken_pipe() {}

/// glibc's `free` hands the top of the heap back to the OS as soon as 128 KiB of it is free,
/// and serves blocks from 128 KiB up with fresh `mmap`s: a loop that allocates and frees a few
/// hundred KiB per step (PPO's minibatches, the figures' training runs) faults the same pages in
/// again every time — 99,000 page faults, a tenth of an `f32` PPO run on CartPole. The command
/// line keeps up to 64 MiB of freed heap and takes blocks below 32 MiB from it. Results do not
/// change; only where the memory comes from.
fn keep_freed_memory() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: `mallopt` only sets two of glibc's allocator parameters, before any other thread
    // exists.
    unsafe {
        libc::mallopt(libc::M_TRIM_THRESHOLD, 64 << 20);
        libc::mallopt(libc::M_MMAP_THRESHOLD, 32 << 20);
    }
}

fn main() -> ExitCode {
    keep_freed_memory();
    quiet_broken_pipe();
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => {
            use clap::error::ErrorKind;
            if matches!(e.kind(), ErrorKind::DisplayHelp | ErrorKind::DisplayVersion) {
                print!("{e}");
                return ExitCode::SUCCESS;
            }
            if e.kind() == ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand {
                eprint!("{e}");
                return ExitCode::from(2);
            }
            // clap's message is several lines (usage, tips): keep the one that says what is
            // wrong, and the choices when a value was not one of them.
            let text = e.to_string();
            let first = text.lines().next().unwrap_or("invalid arguments");
            match text
                .lines()
                .map(str::trim)
                .find(|l| l.starts_with("[possible values:"))
            {
                Some(choices) => eprintln!("{first} {choices} (see rlbook --help)"),
                None => eprintln!("{first} (see rlbook --help)"),
            }
            return ExitCode::from(2);
        }
    };
    let result = match cli.command {
        Command::Train { algorithm } => train::run(algorithm),
        Command::Replay {
            env,
            state,
            actions,
        } => commands::replay(env, &state, &actions).map_err(Failure::from),
        Command::Eval {
            checkpoint,
            episodes,
            seed,
            deterministic,
            render,
        } => commands::eval(
            &checkpoint,
            episodes,
            seed,
            deterministic,
            render.as_deref(),
        )
        .map_err(Failure::from),
        Command::Plot {
            runs,
            out,
            x,
            metric,
        } => commands::plot(&runs, &out, &x, &metric).map_err(Failure::from),
        Command::Envs => commands::envs().map_err(Failure::from),
        Command::Bench { name, out } => {
            commands::bench(name.as_deref(), &out).map_err(Failure::from)
        }
        Command::Figures {
            name,
            out,
            list,
            cost,
        } => commands::figures(name.as_deref(), &out, list, cost).map_err(Failure::from),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(Failure { error, note }) => {
            match note {
                Some(note) => eprintln!("error: {error} ({note})"),
                None => eprintln!("error: {error}"),
            }
            ExitCode::FAILURE
        }
    }
}
