//! The `rlbook` command line: train, replay, list envs, regenerate the book's figures.
//!
//! Every failure is reported as one line on stderr with a non-zero exit code; no input makes it
//! panic.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::{Parser, Subcommand, ValueEnum};
use indicatif::{ProgressBar, ProgressStyle};

use rlbook::env::{self, ENV_NAMES};
use rlbook::error::{Error, Result};
use rlbook::io::write_atomic;
use rlbook::pg::reinforce::{self, IterationLog, ReinforceConfig};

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
    /// Train an algorithm; writes DIR/metrics.csv and DIR/summary.json.
    Train(TrainArgs),
    /// Replay actions from a given state under the gymnasium oracle protocol; one JSON line per step.
    Replay {
        /// Env name or id (cartpole, pendulum, acrobot).
        #[arg(long)]
        env: String,
        /// The initial internal state as a JSON array, e.g. "[0.01, 0, 0.02, 0]".
        #[arg(long)]
        state: String,
        /// The actions: a JSON array, or the path of a file holding one (or an oracle file).
        #[arg(long)]
        actions: String,
    },
    /// List the environments with their spaces.
    Envs,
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
    },
}

#[derive(Clone, Copy, ValueEnum)]
enum Algorithm {
    /// Vanilla REINFORCE: every step weighted by its trajectory's whole return.
    Reinforce,
}

#[derive(clap::Args)]
struct TrainArgs {
    /// The algorithm.
    algorithm: Algorithm,
    /// Env name or id.
    #[arg(long, default_value = "cartpole")]
    env: String,
    /// Number of updates.
    #[arg(long)]
    iters: Option<usize>,
    /// Budget of environment steps (training stops once it is used up).
    #[arg(long)]
    steps: Option<usize>,
    /// Random seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Output folder.
    #[arg(long, default_value = "runs/latest")]
    out: PathBuf,
    /// Episodes per update (REINFORCE's N).
    #[arg(long)]
    episodes: Option<usize>,
    /// Learning rate.
    #[arg(long, allow_hyphen_values = true)]
    lr: Option<f64>,
    /// Discount γ.
    #[arg(long, allow_hyphen_values = true)]
    gamma: Option<f64>,
    /// Hidden-layer widths, comma-separated, e.g. 64,64.
    #[arg(long, value_delimiter = ',')]
    hidden: Option<Vec<usize>>,
}

fn main() -> ExitCode {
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
            // clap's message is several lines (usage, tips): keep the one that says what is wrong.
            let text = e.to_string();
            let first = text.lines().next().unwrap_or("invalid arguments");
            eprintln!("{first} (see rlbook --help)");
            return ExitCode::from(2);
        }
    };
    match run(cli.command) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}

fn run(command: Command) -> Result<()> {
    match command {
        Command::Train(args) => train(args),
        Command::Replay {
            env,
            state,
            actions,
        } => replay(&env, &state, &actions),
        Command::Envs => {
            for (short, _) in ENV_NAMES {
                let e = env::make(short)?;
                println!(
                    "{short:<10} {:<13} obs {}  action {}  limit {}",
                    e.id(),
                    e.observation_space().describe(),
                    e.action_space().describe(),
                    e.max_episode_steps()
                        .map_or("none".into(), |m| m.to_string()),
                );
            }
            Ok(())
        }
        Command::Figures { name, out, list } => {
            if list {
                for (f, what) in rlbook::experiments::FIGURES {
                    println!("{f:<24} {what}");
                }
                return Ok(());
            }
            for path in rlbook::experiments::make_figures(name.as_deref(), &out)? {
                println!("wrote {}", path.display());
            }
            Ok(())
        }
    }
}

fn progress_bar(total: u64) -> ProgressBar {
    if !std::io::stderr().is_terminal() {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::new(total);
    bar.set_style(
        ProgressStyle::with_template("{bar:40} {pos}/{len} {msg} [{elapsed_precise}]")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    bar
}

fn train(args: TrainArgs) -> Result<()> {
    match args.algorithm {
        Algorithm::Reinforce => {
            let defaults = ReinforceConfig::default();
            let config = ReinforceConfig {
                env: args.env.clone(),
                seed: args.seed,
                // With only a step budget, iterate until the budget is used up.
                iterations: args.iters.unwrap_or(if args.steps.is_some() {
                    usize::MAX
                } else {
                    defaults.iterations
                }),
                max_env_steps: args.steps,
                episodes_per_batch: args.episodes.unwrap_or(defaults.episodes_per_batch),
                learning_rate: args.lr.unwrap_or(defaults.learning_rate),
                gamma: args.gamma.unwrap_or(defaults.gamma),
                hidden: args.hidden.clone().unwrap_or(defaults.hidden),
                ..defaults
            };
            config.validate()?;
            env::make(&config.env)?;
            let bar = progress_bar(match args.steps {
                Some(s) => s as u64,
                None => config.iterations as u64,
            });
            let by_steps = args.steps.is_some();
            let run = reinforce::train(&config, &mut |log: &IterationLog| {
                bar.set_position(if by_steps {
                    log.env_steps as u64
                } else {
                    log.iteration as u64 + 1
                });
                bar.set_message(format!("return {:.1}", log.mean_return));
            })?;
            bar.finish_and_clear();
            write_run(&args.out, "reinforce", &run.logs, &run.config)
        }
    }
}

/// Writes metrics.csv (one row per iteration) and summary.json, each atomically.
fn write_run(
    out: &Path,
    algorithm: &str,
    logs: &[IterationLog],
    config: &impl serde::Serialize,
) -> Result<()> {
    let mut csv =
        String::from("iteration,env_steps,mean_return,mean_length,grad_norm,entropy,wall_s\n");
    for l in logs {
        csv.push_str(&format!(
            "{},{},{},{},{},{},{}\n",
            l.iteration,
            l.env_steps,
            l.mean_return,
            l.mean_length,
            l.grad_norm,
            l.entropy,
            l.wall_s
        ));
    }
    let last = logs
        .last()
        .ok_or_else(|| Error::invalid("iters", 0, "must be at least 1"))?;
    let summary = serde_json::json!({
        "algorithm": algorithm,
        "rlbook_version": env!("CARGO_PKG_VERSION"),
        "final_return": last.mean_return,
        "env_steps": last.env_steps,
        "iterations": logs.len(),
        "wall_s": last.wall_s,
        "seed": serde_json::to_value(config).ok().and_then(|c| c.get("seed").cloned()),
        "config": config,
    });
    let text = serde_json::to_string_pretty(&summary).map_err(|e| Error::json("summary", e))?;
    write_atomic(&out.join("metrics.csv"), csv.as_bytes())?;
    write_atomic(&out.join("summary.json"), text.as_bytes())?;
    println!(
        "{algorithm} on {}: final mean return {:.1} after {} env steps in {:.1} s -> {}",
        serde_json::to_value(config)
            .ok()
            .and_then(|c| c.get("env").and_then(|e| e.as_str().map(String::from)))
            .unwrap_or_default(),
        last.mean_return,
        last.env_steps,
        last.wall_s,
        out.display()
    );
    Ok(())
}

fn replay(env_name: &str, state: &str, actions: &str) -> Result<()> {
    let initial: Vec<f64> = serde_json::from_str(state).map_err(|e| Error::json("--state", e))?;
    let env = env::make(env_name)?;
    let text = if Path::new(actions).is_file() {
        std::fs::read_to_string(actions).map_err(|e| Error::io(actions, e))?
    } else {
        actions.to_string()
    };
    // An oracle file carries its actions under "actions"; a plain file is just the array.
    let array = match serde_json::from_str::<serde_json::Value>(&text) {
        Ok(serde_json::Value::Object(map)) => {
            map.get("actions").map(|a| a.to_string()).ok_or_else(|| {
                Error::invalid(
                    "--actions",
                    actions,
                    "a JSON object must have an \"actions\" array",
                )
            })?
        }
        _ => text,
    };
    let acts = rlbook::replay::parse_actions(&array, &env.action_space())?;
    let rows = rlbook::replay::replay(env_name, &initial, &acts)?;
    let mut out = String::new();
    for row in rows {
        out.push_str(&serde_json::to_string(&row).map_err(|e| Error::json("row", e))?);
        out.push('\n');
    }
    print!("{out}");
    Ok(())
}
