//! The `rlbook` command line: train, replay, list envs, regenerate the book's figures.
//!
//! Every failure is reported as one line on stderr with a non-zero exit code; no input makes it
//! panic.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::{Parser, Subcommand, ValueEnum};
use indicatif::{ProgressBar, ProgressStyle};

use rand::SeedableRng;
use rand_xoshiro::Xoshiro256PlusPlus;
use rlbook::checkpoint;
use rlbook::env::{self, ENV_NAMES};
use rlbook::error::{check_at_least, Error, Result};
use rlbook::mbrl::dyna::{DynaConfig, ModelKind};
use rlbook::optim::OptimizerKind;
use rlbook::pg::estimators::Estimator;
use rlbook::pg::npg::NaturalStep;
use rlbook::pg::ppo::{PpoConfig, TrainedPolicy};
use rlbook::pg::reinforce::{Reinforce, ReinforceConfig, UpdateRule};
use rlbook::rollout::evaluate;
use rlbook::runlog::{plot_runs, write_run, RunLog};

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
    Train(Box<TrainArgs>),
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
    /// Overlay runs (mean ± std over runs that differ only in their seed) into an SVG.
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

#[derive(Clone, Copy, ValueEnum)]
enum Algorithm {
    /// Vanilla REINFORCE: every step weighted by its trajectory's whole return.
    Reinforce,
    /// The natural policy gradient with a KL-sized step (chapter 3).
    Npg,
    /// Trust Region Policy Optimization (chapter 3).
    Trpo,
    /// Proximal Policy Optimization with CleanRL's defaults (chapter 4).
    Ppo,
    /// Tabular Dyna-Q on a maze, Dyna-Q+ with --kappa (chapter 5).
    DynaQ,
    /// Iterative VAML on chapter 6's 20-state chain, with a tabular or aggregated model.
    Itervaml,
    /// PAML vs MLE in closed loop with exact gradients on chapter 6's chain (chapter 7), with a
    /// tabular or aggregated model (--blocks).
    Paml,
    /// Dyna with a learned continuous model (--model linear, mlp or true): TRPO planning on
    /// imagined episodes from visited states, on a pendulum (chapter 5).
    Dyna,
    /// MLE, VAML or PAML (--model mle, vaml or paml) with REINFORCE planning on chapter 7's
    /// rotating linear system.
    PamlLinear,
}

#[derive(clap::Args)]
struct TrainArgs {
    /// The algorithm.
    algorithm: Algorithm,
    /// Env name or id [default: cartpole].
    #[arg(long)]
    env: Option<String>,
    /// Number of updates (with --resume: the new total).
    #[arg(long)]
    iters: Option<usize>,
    /// Budget of environment steps (training stops once it is used up).
    #[arg(long)]
    steps: Option<usize>,
    /// Random seed [default: 1].
    #[arg(long)]
    seed: Option<u64>,
    /// Output folder [default: runs/latest, or the resumed run's folder].
    #[arg(long)]
    out: Option<PathBuf>,
    /// Continue the run saved in this folder (its checkpoint.json) instead of starting afresh.
    #[arg(long)]
    resume: Option<PathBuf>,
    /// Save checkpoint.json and the metrics every this many updates.
    #[arg(long, default_value_t = 10)]
    checkpoint_every: usize,
    /// Episodes per update (REINFORCE's N); for dyna-q the number of episodes.
    #[arg(long)]
    episodes: Option<usize>,
    /// REINFORCE's weighting: total (whole return), rtg (reward-to-go), baseline (reward-to-go
    /// minus a learned V), or mean-baseline, optimal-baseline, rtg-time-baseline.
    #[arg(long)]
    estimator: Option<String>,
    /// The optimizer: adam or sgd.
    #[arg(long)]
    optimizer: Option<String>,
    /// The value baseline's learning rate.
    #[arg(long, allow_hyphen_values = true)]
    value_lr: Option<f64>,
    /// Regression steps on the value baseline per update.
    #[arg(long)]
    value_iters: Option<usize>,
    /// NPG/TRPO: the KL radius δ.
    #[arg(long, allow_hyphen_values = true)]
    max_kl: Option<f64>,
    /// Learning rate (dyna-q: the TD step size α).
    #[arg(long, allow_hyphen_values = true)]
    lr: Option<f64>,
    /// Discount γ.
    #[arg(long, allow_hyphen_values = true)]
    gamma: Option<f64>,
    /// Hidden-layer widths, comma-separated, e.g. 64,64.
    #[arg(long, value_delimiter = ',')]
    hidden: Option<Vec<usize>>,
    /// GAE's λ in [0, 1] (chapter 4): PPO's (default 0.95), or for npg/trpo advantages by
    /// GAE(γ, λ) instead of the Monte-Carlo G_t − V(s_t).
    #[arg(long, allow_hyphen_values = true)]
    gae_lambda: Option<f64>,
    /// Dyna-Q: planning updates p per real step [default: 5].
    #[arg(long)]
    planning_steps: Option<usize>,
    /// Dyna-Q: ε of the ε-greedy policy [default: 0.1].
    #[arg(long, allow_hyphen_values = true)]
    epsilon: Option<f64>,
    /// Dyna-Q: the learned model, mle (counts) or last-seen (Sutton & Barto's) [default: mle].
    /// paml-linear: how the model is fitted, mle, vaml or paml [default: paml].
    #[arg(long)]
    model: Option<String>,
    /// Dyna-Q+: the exploration bonus weight κ in r + κ√τ [default: 0, plain Dyna-Q].
    #[arg(long, allow_hyphen_values = true)]
    kappa: Option<f64>,
    /// IterVAML: sampled transitions per state-action pair of the chain [default: 8].
    #[arg(long)]
    per_pair: Option<usize>,
    /// IterVAML and PAML: blocks of the aggregated model, 1 to 20 (20 is the tabular model)
    /// [default: 5].
    #[arg(long)]
    blocks: Option<usize>,
    /// Dyna: the length of every imagined episode [default: 50].
    #[arg(long)]
    horizon: Option<usize>,
    /// Dyna: the imagined reward, known (the task's reward function) or model [default: known].
    #[arg(long)]
    reward: Option<String>,
}

impl TrainArgs {
    /// The configuration flags given; they cannot change on --resume.
    fn config_flags(&self) -> Vec<&'static str> {
        [
            ("--env", self.env.is_some()),
            ("--seed", self.seed.is_some()),
            ("--episodes", self.episodes.is_some()),
            ("--lr", self.lr.is_some()),
            ("--gamma", self.gamma.is_some()),
            ("--hidden", self.hidden.is_some()),
            ("--estimator", self.estimator.is_some()),
            ("--optimizer", self.optimizer.is_some()),
            ("--value-lr", self.value_lr.is_some()),
            ("--value-iters", self.value_iters.is_some()),
            ("--max-kl", self.max_kl.is_some()),
            ("--gae-lambda", self.gae_lambda.is_some()),
        ]
        .into_iter()
        .filter_map(|(name, given)| given.then_some(name))
        .collect()
    }

    /// Every optional flag, with whether it was given (`--out`, `--seed`, `--resume` and
    /// `--checkpoint-every` are handled by each command itself).
    fn given_flags(&self) -> [(&'static str, bool); 21] {
        [
            ("--env", self.env.is_some()),
            ("--iters", self.iters.is_some()),
            ("--steps", self.steps.is_some()),
            ("--episodes", self.episodes.is_some()),
            ("--estimator", self.estimator.is_some()),
            ("--optimizer", self.optimizer.is_some()),
            ("--value-lr", self.value_lr.is_some()),
            ("--value-iters", self.value_iters.is_some()),
            ("--max-kl", self.max_kl.is_some()),
            ("--lr", self.lr.is_some()),
            ("--gamma", self.gamma.is_some()),
            ("--hidden", self.hidden.is_some()),
            ("--gae-lambda", self.gae_lambda.is_some()),
            ("--planning-steps", self.planning_steps.is_some()),
            ("--epsilon", self.epsilon.is_some()),
            ("--model", self.model.is_some()),
            ("--kappa", self.kappa.is_some()),
            ("--per-pair", self.per_pair.is_some()),
            ("--blocks", self.blocks.is_some()),
            ("--horizon", self.horizon.is_some()),
            ("--reward", self.reward.is_some()),
        ]
    }

    /// The run folder: `--out`, or `runs/latest`.
    fn out_dir(&self) -> PathBuf {
        self.out
            .clone()
            .unwrap_or_else(|| PathBuf::from("runs/latest"))
    }

    /// Fails if `--resume` was given to `algorithm` (shown as `display`, e.g. "Dyna-Q"), whose
    /// runs keep no optimizer or rollout state to continue from.
    fn refuse_resume(&self, algorithm: &str, display: &str) -> Result<()> {
        match self.resume {
            Some(_) => Err(Error::invalid(
                "--resume",
                algorithm,
                format!(
                    "{display} runs cannot be resumed; resume works for reinforce, npg and trpo"
                ),
            )),
            None => Ok(()),
        }
    }

    /// Fails on the first given flag that `algorithm` does not take, naming the ones it does.
    fn accept_only(&self, algorithm: &str, takes: &[&str]) -> Result<()> {
        match self
            .given_flags()
            .into_iter()
            .find(|(flag, given)| *given && !takes.contains(flag))
        {
            Some((flag, _)) => Err(Error::invalid(
                flag,
                "given",
                format!(
                    "does not apply to {algorithm} (it takes {}, --seed, --out)",
                    takes.join(", ")
                ),
            )),
            None => Ok(()),
        }
    }
}

/// The flags the REINFORCE family (reinforce, npg, trpo) takes.
const REINFORCE_FLAGS: &[&str] = &[
    "--env",
    "--iters",
    "--steps",
    "--episodes",
    "--estimator",
    "--optimizer",
    "--value-lr",
    "--value-iters",
    "--max-kl",
    "--lr",
    "--gamma",
    "--hidden",
    "--gae-lambda",
];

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
        Command::Train(args) => train(*args),
        Command::Replay {
            env,
            state,
            actions,
        } => replay(&env, &state, &actions),
        Command::Eval {
            checkpoint,
            episodes,
            seed,
            deterministic,
            render,
        } => eval(
            &checkpoint,
            episodes,
            seed,
            deterministic,
            render.as_deref(),
        ),
        Command::Plot {
            runs,
            out,
            x,
            metric,
        } => {
            let logs = runs
                .iter()
                .map(|d| RunLog::read(d))
                .collect::<Result<Vec<_>>>()?;
            plot_runs(&logs, &x, &metric)?.save(&out)?;
            println!("wrote {}", out.display());
            Ok(())
        }
        Command::Bench { name, out } => {
            for line in rlbook::bench::run(name.as_deref(), &out)? {
                println!("{line}");
            }
            Ok(())
        }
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
        Command::Figures {
            name,
            out,
            list,
            cost,
        } => {
            use rlbook::experiments::{make_figures, Cost, Selection, FIGURES};
            if list {
                for f in FIGURES {
                    let tag = if f.cost == Cost::Heavy {
                        " [heavy]"
                    } else {
                        ""
                    };
                    println!("{:<24} {}{tag}", f.name, f.about);
                }
                return Ok(());
            }
            let selection = match (name.as_deref(), cost) {
                (Some(n), _) => Selection::Named(n),
                (None, Some(FigureCost::Light)) => Selection::Cost(Cost::Light),
                (None, Some(FigureCost::Heavy)) => Selection::Cost(Cost::Heavy),
                (None, None) => Selection::All,
            };
            for path in make_figures(selection, &out)? {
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
    check_at_least("checkpoint_every", args.checkpoint_every, 1)?;
    match args.algorithm {
        Algorithm::Ppo => train_ppo(&args),
        Algorithm::DynaQ => train_dyna(&args),
        Algorithm::Itervaml => train_itervaml(&args),
        Algorithm::Paml => train_paml(&args),
        Algorithm::Dyna => train_continuous_dyna(&args),
        Algorithm::PamlLinear => train_paml_linear(&args),
        Algorithm::Reinforce | Algorithm::Npg | Algorithm::Trpo => {
            args.accept_only("reinforce, npg and trpo", REINFORCE_FLAGS)?;
            let (mut agent, out) = match &args.resume {
                Some(dir) => resume_reinforce(&args, dir)?,
                None => {
                    let env_name = args.env.clone().unwrap_or_else(|| "cartpole".to_string());
                    let mut defaults = match args.algorithm {
                        Algorithm::Npg => ReinforceConfig::npg(&env_name),
                        // A robot's TRPO settings are the ones its book results use.
                        Algorithm::Trpo => rlbook::experiments::robots::task(&env_name)
                            .map_or_else(|_| ReinforceConfig::trpo(&env_name), |t| t.trpo),
                        _ => ReinforceConfig::default(),
                    };
                    if let Some(max_kl) = args.max_kl {
                        match &mut defaults.update {
                            UpdateRule::TrustRegion(c) => c.max_kl = max_kl,
                            UpdateRule::Natural(c) => c.step = NaturalStep::Kl { max_kl },
                            UpdateRule::Gradient => {
                                return Err(Error::invalid(
                                    "--max-kl",
                                    max_kl,
                                    "applies to npg and trpo only",
                                ))
                            }
                        }
                    }
                    let config = ReinforceConfig {
                        env: env_name,
                        seed: args.seed.unwrap_or(defaults.seed),
                        // With only a step budget, iterate until the budget is used up.
                        iterations: args.iters.unwrap_or(if args.steps.is_some() {
                            usize::MAX
                        } else {
                            defaults.iterations
                        }),
                        max_env_steps: args.steps.or(defaults.max_env_steps),
                        episodes_per_batch: args.episodes.unwrap_or(defaults.episodes_per_batch),
                        learning_rate: args.lr.unwrap_or(defaults.learning_rate),
                        gamma: args.gamma.unwrap_or(defaults.gamma),
                        hidden: args.hidden.clone().unwrap_or(defaults.hidden.clone()),
                        estimator: match &args.estimator {
                            Some(name) => Estimator::parse(name)?,
                            None => defaults.estimator,
                        },
                        optimizer: match &args.optimizer {
                            Some(name) => OptimizerKind::parse(name)?,
                            None => defaults.optimizer,
                        },
                        value_learning_rate: args.value_lr.unwrap_or(defaults.value_learning_rate),
                        value_iterations: args.value_iters.unwrap_or(defaults.value_iterations),
                        gae_lambda: args.gae_lambda.or(defaults.gae_lambda),
                        ..defaults
                    };
                    let out = args.out_dir();
                    (Reinforce::new(&config)?, out)
                }
            };
            let config = &agent.state.config;
            let by_steps = config.max_env_steps.is_some();
            let bar = progress_bar(match config.max_env_steps {
                Some(s) => s as u64,
                None => config.iterations as u64,
            });
            if let Some(given) = args.resume.as_ref().map(|_| args.algorithm) {
                let algorithm = agent.state.config.update.algorithm();
                let named = match given {
                    Algorithm::Reinforce => "reinforce",
                    Algorithm::Npg => "npg",
                    Algorithm::Trpo => "trpo",
                    Algorithm::Ppo => "ppo",
                    Algorithm::DynaQ => "dyna-q",
                    Algorithm::Itervaml => "itervaml",
                    Algorithm::Paml => "paml",
                    Algorithm::Dyna => "dyna",
                    Algorithm::PamlLinear => "paml-linear",
                };
                if algorithm != named {
                    return Err(Error::invalid(
                        "algorithm",
                        named,
                        format!("the run to resume is a {algorithm} run"),
                    ));
                }
            }
            let algorithm = agent.state.config.update.algorithm();
            while !agent.is_done() {
                let log = agent.update()?;
                bar.set_position(if by_steps {
                    log.env_steps as u64
                } else {
                    log.iteration as u64 + 1
                });
                bar.set_message(format!("return {:.1}", log.mean_return));
                if agent.state.iteration % args.checkpoint_every == 0 {
                    save_reinforce(&agent, &out)?;
                }
            }
            save_reinforce(&agent, &out)?;
            bar.finish_and_clear();
            let s = &agent.state;
            match s.logs.last() {
                Some(last) => println!(
                    "{algorithm} on {}: final mean return {:.1} after {} env steps in {:.1} s -> {}",
                    s.config.env,
                    last.mean_return,
                    s.env_steps,
                    last.wall_s,
                    out.display()
                ),
                None => println!("nothing to do: the run has no updates to make"),
            }
            Ok(())
        }
    }
}

/// PPO: CleanRL's configuration (the rl-zoo-style one on Pendulum), `--steps` total steps.
/// Writes metrics.csv, summary.json and checkpoint.json (the final policy with its observation
/// normalizer, for `rlbook eval`); PPO runs cannot be resumed.
fn train_ppo(args: &TrainArgs) -> Result<()> {
    args.refuse_resume("ppo", "PPO")?;
    args.accept_only(
        "ppo",
        &[
            "--env",
            "--steps",
            "--lr",
            "--gamma",
            "--hidden",
            "--gae-lambda",
        ],
    )?;
    let env_name = args.env.clone().unwrap_or_else(|| "cartpole".to_string());
    let defaults = PpoConfig::for_env(&env_name);
    let config = PpoConfig {
        env: env_name,
        seed: args.seed.unwrap_or(defaults.seed),
        total_steps: args.steps.unwrap_or(defaults.total_steps),
        learning_rate: args.lr.unwrap_or(defaults.learning_rate),
        gamma: args.gamma.unwrap_or(defaults.gamma),
        hidden: args.hidden.clone().unwrap_or(defaults.hidden.clone()),
        gae_lambda: args.gae_lambda.unwrap_or(defaults.gae_lambda),
        ..defaults
    };
    config.validate()?;
    env::make(&config.env)?;
    let out = args.out_dir();
    let bar = progress_bar(config.total_steps as u64);
    let run = rlbook::pg::ppo::train(&config, &mut |log| {
        bar.set_position(log.env_steps as u64);
        bar.set_message(format!("return {:.1}", log.mean_return));
    })?;
    bar.finish_and_clear();
    let final_return = run.final_return();
    let last = run
        .logs
        .last()
        .expect("validate guarantees at least one update");
    checkpoint::save(
        &out.join(checkpoint::FILE_NAME),
        "ppo",
        &run.trained_policy(),
    )?;
    write_run(
        &out,
        "ppo",
        &run.logs,
        &run.config,
        final_return,
        last.env_steps,
        last.wall_s,
    )?;
    println!(
        "ppo on {}: final mean return {final_return:.1} after {} env steps in {:.1} s -> {}",
        run.config.env,
        last.env_steps,
        last.wall_s,
        out.display()
    );
    Ok(())
}

/// Tabular Dyna-Q (Dyna-Q+ with `--kappa`) for `--episodes` episodes on a tabular env (default
/// the Dyna maze, Sutton & Barto's Figure 8.2 settings). Writes metrics.csv (one row per
/// episode) and summary.json; Dyna runs do not checkpoint.
fn train_dyna(args: &TrainArgs) -> Result<()> {
    args.refuse_resume("dyna-q", "Dyna-Q")?;
    args.accept_only(
        "dyna-q",
        &[
            "--env",
            "--episodes",
            "--planning-steps",
            "--lr",
            "--gamma",
            "--epsilon",
            "--model",
            "--kappa",
        ],
    )?;
    let d = DynaConfig::default();
    let config = DynaConfig {
        env: args.env.clone().unwrap_or(d.env),
        seed: args.seed.unwrap_or(d.seed),
        episodes: args.episodes.unwrap_or(d.episodes),
        gamma: args.gamma.unwrap_or(d.gamma),
        alpha: args.lr.unwrap_or(d.alpha),
        epsilon: args.epsilon.unwrap_or(d.epsilon),
        planning_steps: args.planning_steps.unwrap_or(d.planning_steps),
        model: match &args.model {
            Some(name) => ModelKind::parse(name)?,
            None => d.model,
        },
        kappa: args.kappa.unwrap_or(d.kappa),
    };
    config.validate()?;
    let out = args.out_dir();
    let started = std::time::Instant::now();
    let bar = progress_bar(config.episodes as u64);
    let run = rlbook::mbrl::dyna::train(&config, &mut |log| {
        bar.set_position(log.episode as u64 + 1);
        bar.set_message(format!("{} steps", log.length));
    })?;
    bar.finish_and_clear();
    let wall_s = started.elapsed().as_secs_f64();
    let last = run
        .logs
        .last()
        .expect("validate asks for at least one episode");
    write_run(
        &out,
        config.algorithm(),
        &run.logs,
        &run.config,
        last.episode_return,
        last.env_steps,
        wall_s,
    )?;
    println!(
        "{} on {}: last episode {} steps after {} episodes ({} env steps) in {wall_s:.1} s -> {}",
        config.algorithm(),
        config.env,
        last.length,
        run.logs.len(),
        last.env_steps,
        out.display()
    );
    Ok(())
}

/// IterVAML on chapter 6's chain (`--per-pair` transitions per pair from `--seed`, a model of
/// `--blocks` blocks, `--iters` iterations). Writes metrics.csv (one row per iteration: the
/// IterVAML and MLE step losses, the value error, the greedy policy's true return) and
/// summary.json; nothing to resume.
fn train_itervaml(args: &TrainArgs) -> Result<()> {
    args.refuse_resume("itervaml", "IterVAML")?;
    args.accept_only("itervaml", &["--per-pair", "--blocks", "--iters"])?;
    let d = rlbook::mbrl::itervaml::ChainRunConfig::default();
    let config = rlbook::mbrl::itervaml::ChainRunConfig {
        seed: args.seed.unwrap_or(d.seed),
        per_pair: args.per_pair.unwrap_or(d.per_pair),
        blocks: args.blocks.unwrap_or(d.blocks),
        iterations: args.iters.unwrap_or(d.iterations),
    };
    let out = args.out_dir();
    let started = std::time::Instant::now();
    let logs = rlbook::mbrl::itervaml::run_on_chain(&config)?;
    let wall_s = started.elapsed().as_secs_f64();
    let last = logs.last().expect("at least one iteration was checked");
    write_run(
        &out,
        "itervaml",
        &logs,
        &config,
        last.greedy_return,
        config.per_pair * rlbook::env::tabular::CHAIN_STATES * 2,
        wall_s,
    )?;
    println!(
        "itervaml on the chain ({} blocks, {} transitions per pair): after {} iterations value \
         error {:.3}, greedy return {:.4} in {wall_s:.2} s -> {}",
        config.blocks,
        config.per_pair,
        logs.len(),
        last.value_error,
        last.greedy_return,
        out.display()
    );
    Ok(())
}

/// PAML and MLE in closed loop on chapter 6's chain (a model of `--blocks` blocks, `--iters`
/// outer iterations, the initial policy from `--seed`). Writes metrics.csv (one row per
/// iteration: both policies' true returns and PAML's loss) and summary.json; nothing to resume.
fn train_paml(args: &TrainArgs) -> Result<()> {
    args.refuse_resume("paml", "PAML")?;
    args.accept_only("paml", &["--blocks", "--iters"])?;
    let d = rlbook::mbrl::paml::ChainRunConfig::default();
    let config = rlbook::mbrl::paml::ChainRunConfig {
        seed: args.seed.unwrap_or(d.seed),
        blocks: args.blocks.unwrap_or(d.blocks),
        iterations: args.iters.unwrap_or(d.iterations),
    };
    let out = args.out_dir();
    let started = std::time::Instant::now();
    let logs = rlbook::mbrl::paml::run_on_chain(&config)?;
    let wall_s = started.elapsed().as_secs_f64();
    let last = logs.last().expect("at least one iteration was checked");
    write_run(&out, "paml", &logs, &config, last.paml_return, 0, wall_s)?;
    println!(
        "paml on the chain ({} blocks): after {} iterations true return {:.4} (MLE {:.4}), \
         PAML loss {:.2e} in {wall_s:.2} s -> {}",
        config.blocks,
        logs.len(),
        last.paml_return,
        last.mle_return,
        last.paml_loss,
        out.display()
    );
    Ok(())
}

/// Chapter 7's closed loop on the rotating linear system: `--model mle` or `paml` [default:
/// paml], `--iters` rounds, `--episodes` real episodes per round, `--planning-steps` REINFORCE
/// steps in the model per round. Writes metrics.csv (the exact true return per round) and
/// summary.json; nothing to resume.
fn train_paml_linear(args: &TrainArgs) -> Result<()> {
    args.refuse_resume("paml-linear", "PAML (linear system)")?;
    args.accept_only(
        "paml-linear",
        &["--model", "--iters", "--episodes", "--planning-steps"],
    )?;
    use rlbook::mbrl::paml_linear::{train, ModelFit, PamlLinearConfig};
    let fit = match &args.model {
        Some(name) => ModelFit::parse(name)?,
        None => ModelFit::Paml,
    };
    let d = PamlLinearConfig::default();
    let config = PamlLinearConfig {
        iterations: args.iters.unwrap_or(d.iterations),
        real_episodes: args.episodes.unwrap_or(d.real_episodes),
        planning_steps: args.planning_steps.unwrap_or(d.planning_steps),
        ..d
    };
    let seed = args.seed.unwrap_or(1);
    let out = args.out_dir();
    let started = std::time::Instant::now();
    let run = train(&config, fit, seed)?;
    let wall_s = started.elapsed().as_secs_f64();
    let final_return = *run.true_returns.last().expect("the initial return");
    let summary = serde_json::json!({ "seed": seed, "model": fit, "closed_loop": config });
    write_run(
        &out,
        "paml-linear",
        &run.rounds(),
        &summary,
        final_return,
        config.iterations * config.real_episodes * config.system.horizon,
        wall_s,
    )?;
    println!(
        "paml-linear ({}) on the rotating system, D = {}: true return {:.3} -> {final_return:.3} \
         after {} rounds; one-step MSE {:.3} (relevant pair {:.3}) in {wall_s:.2} s -> {}",
        fit.label(),
        config.system.dim(),
        run.true_returns[0],
        config.iterations,
        run.mse_all,
        run.mse_relevant,
        out.display()
    );
    Ok(())
}

/// Loads the run in `dir`; only the budget (--iters, --steps) and --out may change.
fn resume_reinforce(args: &TrainArgs, dir: &Path) -> Result<(Reinforce, PathBuf)> {
    if let Some(flag) = args.config_flags().first() {
        return Err(Error::invalid(
            *flag,
            "given with --resume",
            "a resumed run keeps its configuration; only --iters, --steps and --out may change",
        ));
    }
    let mut agent = Reinforce::resume(&checkpoint_path(dir))?;
    if let Some(iters) = args.iters {
        agent.state.config.iterations = iters;
    }
    if args.steps.is_some() {
        agent.state.config.max_env_steps = args.steps;
    }
    agent.state.config.validate()?;
    Ok((agent, args.out.clone().unwrap_or_else(|| dir.to_path_buf())))
}

/// Writes checkpoint.json, metrics.csv and summary.json of the run so far.
fn save_reinforce(agent: &Reinforce, out: &Path) -> Result<()> {
    agent.save(&out.join(checkpoint::FILE_NAME))?;
    let s = &agent.state;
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

/// A checkpoint file, given itself or the run folder holding it.
fn checkpoint_path(path: &Path) -> PathBuf {
    if path.is_dir() {
        path.join(checkpoint::FILE_NAME)
    } else {
        path.to_path_buf()
    }
}

fn eval(
    path: &Path,
    episodes: usize,
    seed: u64,
    deterministic: bool,
    render: Option<&Path>,
) -> Result<()> {
    check_at_least("episodes", episodes, 1)?;
    let file = checkpoint_path(path);
    let (algorithm, _) = checkpoint::read(&file)?;
    let agent = match algorithm.as_str() {
        "reinforce" | "npg" | "trpo" => {
            let agent = Reinforce::resume(&file)?;
            TrainedPolicy {
                env: agent.state.config.env,
                policy: agent.state.policy,
                obs_norm: None,
            }
        }
        "ppo" => checkpoint::load::<TrainedPolicy>(&file, "ppo")?,
        other => {
            return Err(Error::invalid(
                "algorithm",
                other,
                "eval knows reinforce, npg, trpo and ppo checkpoints",
            ));
        }
    };
    let mut env = env::make(&agent.env)?;
    if let Some(gif) = render {
        if !rlbook::render::can_render(env.id()) {
            return Err(Error::invalid(
                "--render",
                env.id(),
                "no renderer for this env",
            ));
        }
        if gif.extension().is_none_or(|e| e != "gif") {
            return Err(Error::invalid(
                "--render",
                gif.display(),
                "must be a .gif path",
            ));
        }
    }
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let result = agent.evaluate(env.as_mut(), episodes, seed, deterministic, &mut rng)?;
    println!(
        "{algorithm} on {}: return {:.2} ± {:.2} (mean ± std over {episodes} episodes, mean length {:.1})",
        env.id(),
        result.mean_return(),
        result.std_return(),
        result.lengths.iter().sum::<usize>() as f64 / episodes as f64
    );
    if let Some(gif) = render {
        let frame_ms = rlbook::render::frame_ms(env.id());
        rlbook::render::episode_gif(env.id(), &result.first_episode_states, frame_ms, gif)?;
        println!("wrote {}", gif.display());
    }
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

/// Dyna with a learned continuous model for a budget of `--steps` real steps on a pendulum
/// (default Pendulum-v1 with the MLP model and the chapter's settings,
/// [`ContinuousDynaConfig::new`]). Writes metrics.csv (one row per iteration; `env_steps` counts
/// real steps) and summary.json; these runs do not checkpoint.
fn train_continuous_dyna(args: &TrainArgs) -> Result<()> {
    use rlbook::mbrl::dyna_continuous::{ContinuousDynaConfig, DynaModel};
    use rlbook::mbrl::env_model::RewardSource;
    args.refuse_resume("dyna", "Dyna")?;
    args.accept_only(
        "dyna",
        &[
            "--env",
            "--model",
            "--steps",
            "--episodes",
            "--planning-steps",
            "--horizon",
            "--reward",
        ],
    )?;
    let env_name = args.env.clone().unwrap_or_else(|| "pendulum".to_string());
    let model = match &args.model {
        Some(name) => DynaModel::parse(name)?,
        None => DynaModel::Learned(rlbook::mbrl::env_model::ModelClass::Mlp),
    };
    let d = ContinuousDynaConfig::new(&env_name, model);
    let config = ContinuousDynaConfig {
        seed: args.seed.unwrap_or(d.seed),
        real_steps: args.steps.unwrap_or(d.real_steps),
        real_episodes: args.episodes.unwrap_or(d.real_episodes),
        planner_updates: args.planning_steps.unwrap_or(d.planner_updates),
        horizon: args.horizon.unwrap_or(d.horizon),
        reward: match args.reward.as_deref() {
            None => d.reward,
            Some("known") => RewardSource::Known,
            Some("model") => RewardSource::Model,
            Some(other) => {
                return Err(Error::invalid("--reward", other, "must be known or model"));
            }
        },
        ..d
    };
    let out = args.out_dir();
    let bar = progress_bar(config.real_steps as u64);
    let run = rlbook::mbrl::dyna_continuous::train(&config, &mut |log| {
        bar.set_position(log.real_steps as u64);
        bar.set_message(format!("return {:.1}", log.mean_return));
    })?;
    bar.finish_and_clear();
    let last = run.logs.last().expect("a budget of at least one step");
    let mut eval_env = env::make(&config.env)?;
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(config.seed);
    let eval = evaluate(
        eval_env.as_mut(),
        run.policy(),
        10,
        1_000_000,
        false,
        &mut rng,
    )?;
    write_run(
        &out,
        "dyna",
        &run.logs,
        &run.config,
        eval.mean_return(),
        last.real_steps,
        last.wall_s,
    )?;
    println!(
        "dyna ({} model) on {}: final policy {:.1} ± {:.1} over 10 real episodes after {} real and \
         {} imagined steps in {:.1} s -> {}",
        config.model.name(),
        config.env,
        eval.mean_return(),
        eval.std_return(),
        last.real_steps,
        last.imagined_steps,
        last.wall_s,
        out.display()
    );
    Ok(())
}
