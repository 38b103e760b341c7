//! The run drivers. [`drive`] runs the resumable algorithms: the run folder, the progress bar, a
//! checkpoint every K updates, the pause at `--stop-at`, the save when training stops on a NaN,
//! the final save and the closing one-line summary; [`continue_run`] resumes one. [`run_to_end`]
//! runs the algorithms that go start to end in one call: it times the run, writes the run folder
//! and prints the closing line.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use indicatif::{ProgressBar, ProgressStyle};
use rlbook::checkpoint;
use rlbook::error::{check_at_least, Error, Result};
use rlbook::pg::reinforce::Reinforce;
use rlbook::runlog::write_run;
use serde::Serialize;

use crate::commands::checkpoint_path;
use crate::train::Common;
use crate::{CliResult, Failure};

/// How long a run goes between saves when `--checkpoint-every` is not given.
const SAVE_INTERVAL: Duration = Duration::from_secs(10);

/// The checkpoint flags of the algorithms whose runs can be paused and continued bitwise.
#[derive(clap::Args)]
pub struct CheckpointArgs {
    /// Continue the run saved in this folder (its checkpoint.json) instead of starting afresh;
    /// only the budget, --out, --checkpoint-every and --stop-at may be given with it.
    #[arg(long, value_name = "DIR")]
    pub resume: Option<PathBuf>,
    /// Save checkpoint.json and the metrics every this many updates [default: after the first
    /// update that ends 10 s of running since the last save, and at the end].
    #[arg(long, value_name = "K")]
    pub checkpoint_every: Option<usize>,
    /// Pause the run after the first update that brings the env steps (real steps for dyna) to
    /// at least STEPS: save the checkpoint and exit; --resume then continues it.
    #[arg(long, value_name = "STEPS")]
    pub stop_at: Option<usize>,
}

/// A training run that updates in steps and saves and loads itself between them.
pub trait Resumable: Sized {
    /// The checkpoint's algorithm name (`trpo`, `ppo`, `dyna`, …).
    fn algorithm(&self) -> &'static str;
    /// Loads the run a checkpoint file holds.
    fn resume(path: &Path) -> Result<Self>;
    /// One update; returns the progress bar's message.
    fn update(&mut self) -> Result<String>;
    /// True once the run's budget is used up.
    fn is_done(&self) -> bool;
    /// Updates made so far.
    fn updates(&self) -> usize;
    /// Environment steps taken so far (real steps for Dyna): what `--stop-at` counts.
    fn env_steps(&self) -> usize;
    /// The progress bar's `(position, length)`.
    fn progress(&self) -> (u64, u64);
    /// Writes checkpoint.json, metrics.csv and summary.json of the run so far into `out`.
    fn save_run(&self, out: &Path) -> Result<()>;
    /// The closing line, once the run is done.
    fn summary(&self, out: &Path) -> Result<String>;
}

/// Loads the run saved in `dir`, refusing a run of another algorithm than `algorithm`.
pub fn resume<A: Resumable>(dir: &Path, algorithm: &str) -> Result<A> {
    let file = checkpoint_path(dir);
    let (saved, _) = checkpoint::read(&file)?;
    if saved != algorithm {
        return Err(Error::invalid(
            "algorithm",
            algorithm,
            format!("the run to resume is a {saved} run"),
        ));
    }
    A::resume(&file)
}

/// Refuses the configuration flags given with `--resume`: a resumed run keeps its
/// configuration. `given` lists each configuration flag with whether it was given; `budget`
/// names the flags that may change.
pub fn refuse_config_flags(given: &[(&'static str, bool)], budget: &str) -> Result<()> {
    match given.iter().find(|(_, g)| *g) {
        Some((flag, _)) => Err(Error::invalid(
            *flag,
            "given with --resume",
            format!(
                "a resumed run keeps its configuration; only {budget}, --out, \
                 --checkpoint-every and --stop-at may be given"
            ),
        )),
        None => Ok(()),
    }
}

/// `--resume DIR`: refuses the configuration flags `given` (only the budget flags `budget` may
/// change), loads the `algorithm` run saved in `dir`, lets `set_budget` apply the budget flags,
/// and drives it on, saving into `--out` or else back into `dir`.
pub fn continue_run<A: Resumable>(
    dir: &Path,
    algorithm: &str,
    (given, budget): (&[(&'static str, bool)], &str),
    set_budget: impl FnOnce(&mut A) -> Result<()>,
    common: &Common,
    ck: &CheckpointArgs,
) -> CliResult {
    refuse_config_flags(given, budget)?;
    let mut agent: A = resume(dir, algorithm)?;
    set_budget(&mut agent)?;
    let out = common.out.clone().unwrap_or_else(|| dir.to_path_buf());
    drive(agent, &out, ck)
}

/// Runs `agent` to the end of its budget (or to `--stop-at`), saving into `out`.
pub fn drive<A: Resumable>(mut agent: A, out: &Path, ck: &CheckpointArgs) -> CliResult {
    if let Some(every) = ck.checkpoint_every {
        check_at_least("checkpoint_every", every, 1)?;
    }
    if let Some(stop) = ck.stop_at {
        check_at_least("stop_at", stop, 1)?;
    }
    let (position, length) = agent.progress();
    let bar = progress_bar(length);
    bar.set_position(position);
    let mut last_save = Instant::now();
    while !agent.is_done() {
        let message = match agent.update() {
            Ok(message) => message,
            // The agent is left as before the failed update: keep what it learned until then
            // (a run that fails on its first update leaves the folder as it was).
            Err(error @ Error::NonFinite { .. }) if agent.updates() > 0 => {
                bar.finish_and_clear();
                agent.save_run(out)?;
                return Err(Failure {
                    error,
                    note: Some(format!("the run up to it is saved in {}", out.display())),
                });
            }
            Err(error) => return Err(error.into()),
        };
        bar.set_position(agent.progress().0);
        bar.set_message(message);
        if let Some(stop) = ck.stop_at.filter(|&s| agent.env_steps() >= s) {
            if !agent.is_done() {
                agent.save_run(out)?;
                bar.finish_and_clear();
                println!(
                    "{} paused at {} env steps (--stop-at {stop}) after {} updates -> {}; \
                     continue with: rlbook train {} --resume {}",
                    agent.algorithm(),
                    agent.env_steps(),
                    agent.updates(),
                    out.display(),
                    agent.algorithm(),
                    out.display()
                );
                return Ok(());
            }
        }
        // Saving rewrites the whole state and log, so a fixed count of updates would cost a fast
        // run (PPO on CartPole: 3 ms per update) a sixth of its time; by default it waits for
        // SAVE_INTERVAL of running instead.
        let due = match ck.checkpoint_every {
            Some(every) => agent.updates().is_multiple_of(every),
            None => last_save.elapsed() >= SAVE_INTERVAL,
        };
        if due {
            agent.save_run(out)?;
            last_save = Instant::now();
        }
    }
    agent.save_run(out)?;
    bar.finish_and_clear();
    println!("{}", agent.summary(out)?);
    Ok(())
}

/// What a run that goes start to end in one call leaves for its run folder and closing line.
pub struct Finished<L, C> {
    /// The algorithm's name in summary.json.
    pub algorithm: &'static str,
    /// The rows of metrics.csv.
    pub logs: Vec<L>,
    /// The configuration summary.json records.
    pub config: C,
    /// The summary's final return.
    pub final_return: f64,
    /// The summary's env steps.
    pub env_steps: usize,
    /// The closing line, before its timing and run folder.
    pub line: String,
}

/// Runs `train` once, timed, then writes metrics.csv and summary.json into `--out` and prints
/// the closing line with the wall time and the folder.
pub fn run_to_end<L: Serialize, C: Serialize>(
    common: &Common,
    train: impl FnOnce() -> Result<Finished<L, C>>,
) -> CliResult {
    let out = common.out_dir();
    let started = std::time::Instant::now();
    let run = train()?;
    let wall_s = started.elapsed().as_secs_f64();
    write_run(
        &out,
        run.algorithm,
        &run.logs,
        &run.config,
        run.final_return,
        run.env_steps,
        wall_s,
    )?;
    println!("{} in {wall_s:.2} s -> {}", run.line, out.display());
    Ok(())
}

/// A progress bar on a terminal, hidden otherwise (tests, pipes, CI logs).
pub fn progress_bar(total: u64) -> ProgressBar {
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

impl Resumable for Reinforce {
    fn algorithm(&self) -> &'static str {
        self.state.config.update.algorithm()
    }

    fn resume(path: &Path) -> Result<Self> {
        Reinforce::resume(path)
    }

    fn update(&mut self) -> Result<String> {
        Ok(format!(
            "return {:.1}",
            Reinforce::update(self)?.mean_return
        ))
    }

    fn is_done(&self) -> bool {
        Reinforce::is_done(self)
    }

    fn updates(&self) -> usize {
        self.state.iteration
    }

    fn env_steps(&self) -> usize {
        self.state.env_steps
    }

    fn progress(&self) -> (u64, u64) {
        let s = &self.state;
        match s.config.max_env_steps {
            Some(budget) => (s.env_steps as u64, budget as u64),
            None => (s.iteration as u64, s.config.iterations as u64),
        }
    }

    fn save_run(&self, out: &Path) -> Result<()> {
        self.save(&out.join(checkpoint::FILE_NAME))?;
        let s = &self.state;
        let last = s.logs.last();
        write_run(
            out,
            s.config.update.algorithm(),
            &s.logs,
            &s.config,
            last.map_or(f64::NAN, |l| l.mean_return),
            s.env_steps,
            last.map_or(0.0, |l| l.wall_s),
        )
    }

    fn summary(&self, out: &Path) -> Result<String> {
        let s = &self.state;
        Ok(match s.logs.last() {
            Some(last) => format!(
                "{} on {}: final mean return {:.1} after {} env steps in {:.1} s -> {}",
                s.config.update.algorithm(),
                s.config.env,
                last.mean_return,
                s.env_steps,
                last.wall_s,
                out.display()
            ),
            None => "nothing to do: the run has no updates to make".to_string(),
        })
    }
}
