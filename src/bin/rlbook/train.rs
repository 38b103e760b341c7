//! `rlbook train ALGO`: one subcommand per algorithm, each with only the flags it takes, its
//! settings starting from [`rlbook::presets`].

use std::path::PathBuf;

use clap::{Args, Subcommand};
use rlbook::env::EnvId;
use rlbook::error::Error;
use rlbook::optim::OptimizerKind;
use rlbook::pg::estimators::Estimator;
use rlbook::pg::npg::NaturalStep;
use rlbook::pg::reinforce::{Reinforce, ReinforceConfig, UpdateRule};
use rlbook::presets;

use crate::driver::{self, CheckpointArgs};
use crate::{dyna, oneshot, ppo, CliResult};

/// The algorithms `rlbook train` runs.
#[derive(Subcommand)]
pub enum Algorithm {
    /// Vanilla REINFORCE: every step weighted by its trajectory's whole return (chapter 1).
    Reinforce(ReinforceArgs),
    /// The natural policy gradient with a KL-sized step (chapter 3).
    Npg(SecondOrderArgs),
    /// Trust Region Policy Optimization (chapter 3; on a robot, the robot's book settings).
    Trpo(SecondOrderArgs),
    /// Proximal Policy Optimization with CleanRL's defaults (chapter 4; presets per env).
    Ppo(Box<ppo::PpoArgs>),
    /// Tabular Dyna-Q on a maze, Dyna-Q+ with --kappa (chapter 5).
    DynaQ(oneshot::DynaQArgs),
    /// Dyna with a learned continuous model: TRPO planning on imagined episodes from visited
    /// states, on a pendulum (chapter 5).
    Dyna(dyna::DynaArgs),
    /// Iterative VAML on chapter 6's 20-state chain, with a tabular or aggregated model.
    Itervaml(oneshot::IterVamlArgs),
    /// PAML vs MLE in closed loop with exact gradients on chapter 6's chain (chapter 7), with a
    /// tabular or aggregated model (--blocks).
    Paml(oneshot::PamlArgs),
    /// MLE, VAML or PAML with REINFORCE planning on chapter 7's rotating linear system.
    PamlLinear(oneshot::PamlLinearArgs),
}

/// The flags every algorithm takes.
#[derive(Args)]
pub struct Common {
    /// Random seed [default: 1].
    #[arg(long)]
    pub seed: Option<u64>,
    /// Output folder [default: runs/latest; with --resume, the resumed run's folder].
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
}

impl Common {
    /// The run folder: `--out`, or `runs/latest`.
    pub fn out_dir(&self) -> PathBuf {
        self.out
            .clone()
            .unwrap_or_else(|| PathBuf::from("runs/latest"))
    }
}

/// The flags of the REINFORCE family (reinforce, npg, trpo).
#[derive(Args)]
pub struct PgArgs {
    /// Env name or id [default: cartpole].
    #[arg(long, value_enum, ignore_case = true)]
    pub env: Option<EnvId>,
    /// Number of updates (with --resume: the new total).
    #[arg(long)]
    pub iters: Option<usize>,
    /// Budget of environment steps: training stops once it is used up (with --resume: the new
    /// budget).
    #[arg(long)]
    pub steps: Option<usize>,
    /// Episodes N per update.
    #[arg(long)]
    pub episodes: Option<usize>,
    /// The weight of each score ∇log π(a|s).
    #[arg(long, value_enum)]
    pub estimator: Option<Estimator>,
    /// The policy's optimizer.
    #[arg(long, value_enum)]
    pub optimizer: Option<OptimizerKind>,
    /// Learning rate α of the policy.
    #[arg(long, allow_hyphen_values = true)]
    pub lr: Option<f64>,
    /// Discount γ.
    #[arg(long, allow_hyphen_values = true)]
    pub gamma: Option<f64>,
    /// Hidden-layer widths, comma-separated, e.g. 64,64.
    #[arg(long, value_delimiter = ',')]
    pub hidden: Option<Vec<usize>>,
    /// The value baseline's learning rate.
    #[arg(long, allow_hyphen_values = true)]
    pub value_lr: Option<f64>,
    /// Regression steps on the value baseline per update.
    #[arg(long)]
    pub value_iters: Option<usize>,
    /// GAE's λ in [0, 1] for the advantage estimator: GAE(γ, λ) instead of the Monte-Carlo
    /// G_t − V(s_t) (chapter 4).
    #[arg(long, allow_hyphen_values = true)]
    pub gae_lambda: Option<f64>,
}

/// `rlbook train reinforce`.
#[derive(Args)]
pub struct ReinforceArgs {
    #[command(flatten)]
    pg: PgArgs,
    #[command(flatten)]
    common: Common,
    #[command(flatten)]
    checkpoint: CheckpointArgs,
}

/// `rlbook train npg` and `rlbook train trpo`.
#[derive(Args)]
pub struct SecondOrderArgs {
    #[command(flatten)]
    pg: PgArgs,
    /// The KL radius δ of the step.
    #[arg(long, allow_hyphen_values = true)]
    max_kl: Option<f64>,
    #[command(flatten)]
    common: Common,
    #[command(flatten)]
    checkpoint: CheckpointArgs,
}

/// Runs `rlbook train ALGO`.
pub fn run(algorithm: Algorithm) -> CliResult {
    match algorithm {
        Algorithm::Reinforce(a) => train_pg("reinforce", &a.pg, None, &a.common, &a.checkpoint),
        Algorithm::Npg(a) => train_pg("npg", &a.pg, a.max_kl, &a.common, &a.checkpoint),
        Algorithm::Trpo(a) => train_pg("trpo", &a.pg, a.max_kl, &a.common, &a.checkpoint),
        Algorithm::Ppo(a) => ppo::train_ppo(&a),
        Algorithm::DynaQ(a) => oneshot::train_dyna_q(&a),
        Algorithm::Dyna(a) => dyna::train_dyna(&a),
        Algorithm::Itervaml(a) => oneshot::train_itervaml(&a),
        Algorithm::Paml(a) => oneshot::train_paml(&a),
        Algorithm::PamlLinear(a) => oneshot::train_paml_linear(&a),
    }
}

/// REINFORCE, NPG or TRPO (`algorithm`), fresh from [`presets`] or resumed.
fn train_pg(
    algorithm: &str,
    pg: &PgArgs,
    max_kl: Option<f64>,
    common: &Common,
    checkpoint: &CheckpointArgs,
) -> CliResult {
    if let Some(dir) = &checkpoint.resume {
        let given = [
            ("--env", pg.env.is_some()),
            ("--seed", common.seed.is_some()),
            ("--episodes", pg.episodes.is_some()),
            ("--estimator", pg.estimator.is_some()),
            ("--optimizer", pg.optimizer.is_some()),
            ("--lr", pg.lr.is_some()),
            ("--gamma", pg.gamma.is_some()),
            ("--hidden", pg.hidden.is_some()),
            ("--value-lr", pg.value_lr.is_some()),
            ("--value-iters", pg.value_iters.is_some()),
            ("--gae-lambda", pg.gae_lambda.is_some()),
            ("--max-kl", max_kl.is_some()),
        ];
        let set_budget = |agent: &mut Reinforce| {
            let config = &mut agent.state.config;
            if let Some(iters) = pg.iters {
                config.iterations = iters;
            }
            if pg.steps.is_some() {
                config.max_env_steps = pg.steps;
            }
            config.validate()
        };
        let flags = (&given[..], "--iters and --steps");
        return driver::continue_run(dir, algorithm, flags, set_budget, common, checkpoint);
    }
    let env = pg.env.unwrap_or(EnvId::CartPole).name().to_string();
    let mut defaults = match algorithm {
        "npg" => presets::npg(&env),
        "trpo" => presets::trpo(&env),
        _ => presets::reinforce(&env),
    };
    if let Some(max_kl) = max_kl {
        match &mut defaults.update {
            UpdateRule::TrustRegion(c) => c.max_kl = max_kl,
            UpdateRule::Natural(c) => c.step = NaturalStep::Kl { max_kl },
            UpdateRule::Gradient => {
                return Err(
                    Error::invalid("--max-kl", max_kl, "applies to npg and trpo only").into(),
                )
            }
        }
    }
    let config = ReinforceConfig {
        env,
        seed: common.seed.unwrap_or(defaults.seed),
        // With only a step budget, iterate until the budget is used up.
        iterations: pg.iters.unwrap_or(if pg.steps.is_some() {
            usize::MAX
        } else {
            defaults.iterations
        }),
        max_env_steps: pg.steps.or(defaults.max_env_steps),
        episodes_per_batch: pg.episodes.unwrap_or(defaults.episodes_per_batch),
        learning_rate: pg.lr.unwrap_or(defaults.learning_rate),
        gamma: pg.gamma.unwrap_or(defaults.gamma),
        hidden: pg.hidden.clone().unwrap_or(defaults.hidden.clone()),
        estimator: pg.estimator.unwrap_or(defaults.estimator),
        optimizer: pg.optimizer.unwrap_or(defaults.optimizer),
        value_learning_rate: pg.value_lr.unwrap_or(defaults.value_learning_rate),
        value_iterations: pg.value_iters.unwrap_or(defaults.value_iterations),
        gae_lambda: pg.gae_lambda.or(defaults.gae_lambda),
        ..defaults
    };
    driver::drive(Reinforce::new(&config)?, &common.out_dir(), checkpoint)
}
