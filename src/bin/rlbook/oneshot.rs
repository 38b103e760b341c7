//! The model-based algorithms on finite and linear systems, whose runs go start to end in one
//! command: Dyna-Q, IterVAML, PAML, PAML on the linear system.

use clap::Args;
use rlbook::env::EnvId;
use rlbook::mbrl::dyna::{DynaConfig, ModelKind};
use rlbook::mbrl::paml_linear::{ModelFit, PamlLinearConfig};

use crate::driver::{progress_bar, run_to_end, Finished};
use crate::train::Common;
use crate::CliResult;

/// `rlbook train dyna-q`: Sutton & Barto's Figure 8.2 settings by default.
#[derive(Args)]
pub struct DynaQArgs {
    /// A tabular env: dyna-maze, blocking-maze or shortcut-maze [default: dyna-maze].
    #[arg(long, value_enum, ignore_case = true)]
    env: Option<EnvId>,
    /// Episodes to play [default: 50].
    #[arg(long)]
    episodes: Option<usize>,
    /// Planning updates p per real step [default: 5].
    #[arg(long)]
    planning_steps: Option<usize>,
    /// The TD step size α [default: 0.1].
    #[arg(long, allow_hyphen_values = true)]
    lr: Option<f64>,
    /// Discount γ [default: 0.95].
    #[arg(long, allow_hyphen_values = true)]
    gamma: Option<f64>,
    /// ε of the ε-greedy policy [default: 0.1].
    #[arg(long, allow_hyphen_values = true)]
    epsilon: Option<f64>,
    /// The learned model [default: mle].
    #[arg(long, value_enum)]
    model: Option<ModelKind>,
    /// Dyna-Q+: the exploration bonus weight κ in r + κ√τ [default: 0, plain Dyna-Q].
    #[arg(long, allow_hyphen_values = true)]
    kappa: Option<f64>,
    #[command(flatten)]
    common: Common,
}

/// Tabular Dyna-Q (Dyna-Q+ with `--kappa`). Writes metrics.csv (one row per episode) and
/// summary.json.
pub fn train_dyna_q(args: &DynaQArgs) -> CliResult {
    let d = DynaConfig::default();
    let config = DynaConfig {
        env: args.env.map_or(d.env, |e| e.name().to_string()),
        seed: args.common.seed.unwrap_or(d.seed),
        episodes: args.episodes.unwrap_or(d.episodes),
        gamma: args.gamma.unwrap_or(d.gamma),
        alpha: args.lr.unwrap_or(d.alpha),
        epsilon: args.epsilon.unwrap_or(d.epsilon),
        planning_steps: args.planning_steps.unwrap_or(d.planning_steps),
        model: args.model.unwrap_or(d.model),
        kappa: args.kappa.unwrap_or(d.kappa),
    };
    config.validate()?;
    run_to_end(&args.common, || {
        let bar = progress_bar(config.episodes as u64);
        let run = rlbook::mbrl::dyna::train(&config, &mut |log| {
            bar.set_position(log.episode as u64 + 1);
            bar.set_message(format!("{} steps", log.length));
        })?;
        bar.finish_and_clear();
        let (episode_return, env_steps, length) = run.logs.last().map_or((f64::NAN, 0, 0), |l| {
            (l.episode_return, l.env_steps, l.length)
        });
        Ok(Finished {
            algorithm: config.algorithm(),
            line: format!(
                "{} on {}: last episode {length} steps after {} episodes ({env_steps} env steps)",
                config.algorithm(),
                config.env,
                run.logs.len(),
            ),
            logs: run.logs,
            config: run.config,
            final_return: episode_return,
            env_steps,
        })
    })
}

/// `rlbook train itervaml`.
#[derive(Args)]
pub struct IterVamlArgs {
    /// Sampled transitions per state-action pair of the chain [default: 8].
    #[arg(long)]
    per_pair: Option<usize>,
    /// Blocks of the aggregated model, 1 to 20 (20 is the tabular model) [default: 5].
    #[arg(long)]
    blocks: Option<usize>,
    /// IterVAML iterations.
    #[arg(long)]
    iters: Option<usize>,
    #[command(flatten)]
    common: Common,
}

/// IterVAML on chapter 6's chain. Writes metrics.csv (one row per iteration: the IterVAML and
/// MLE step losses, the value error, the greedy policy's true return) and summary.json.
pub fn train_itervaml(args: &IterVamlArgs) -> CliResult {
    use rlbook::mbrl::itervaml::{run_on_chain, ChainRunConfig};
    let d = ChainRunConfig::default();
    let config = ChainRunConfig {
        seed: args.common.seed.unwrap_or(d.seed),
        per_pair: args.per_pair.unwrap_or(d.per_pair),
        blocks: args.blocks.unwrap_or(d.blocks),
        iterations: args.iters.unwrap_or(d.iterations),
    };
    run_to_end(&args.common, || {
        let logs = run_on_chain(&config)?;
        let (value_error, greedy_return) = logs
            .last()
            .map_or((f64::NAN, f64::NAN), |l| (l.value_error, l.greedy_return));
        Ok(Finished {
            algorithm: "itervaml",
            line: format!(
                "itervaml on the chain ({} blocks, {} transitions per pair): after {} iterations \
                 value error {value_error:.3}, greedy return {greedy_return:.4}",
                config.blocks,
                config.per_pair,
                logs.len(),
            ),
            env_steps: config.per_pair * rlbook::env::tabular::CHAIN_STATES * 2,
            logs,
            config,
            final_return: greedy_return,
        })
    })
}

/// `rlbook train paml`.
#[derive(Args)]
pub struct PamlArgs {
    /// Blocks of the aggregated model, 1 to 20 (20 is the tabular model) [default: 5].
    #[arg(long)]
    blocks: Option<usize>,
    /// Outer iterations (model fit + policy-gradient steps).
    #[arg(long)]
    iters: Option<usize>,
    /// Policy-gradient steps z ← z + lr ∇_z J in the model per model fit, at least 1 [default: 1].
    #[arg(long)]
    pg_steps: Option<usize>,
    /// The planner's learning rate on the policy's logits, > 0 [default: 5].
    #[arg(long)]
    pg_lr: Option<f64>,
    #[command(flatten)]
    common: Common,
}

/// PAML and MLE in closed loop on chapter 6's chain, the initial policy from `--seed`. Writes
/// metrics.csv (one row per iteration: both policies' true returns and PAML's loss) and
/// summary.json.
pub fn train_paml(args: &PamlArgs) -> CliResult {
    use rlbook::mbrl::paml::{run_on_chain, ChainRunConfig, PgSettings};
    let d = ChainRunConfig::default();
    let config = ChainRunConfig {
        seed: args.common.seed.unwrap_or(d.seed),
        blocks: args.blocks.unwrap_or(d.blocks),
        iterations: args.iters.unwrap_or(d.iterations),
        pg: PgSettings {
            steps: args.pg_steps.unwrap_or(d.pg.steps),
            lr: args.pg_lr.unwrap_or(d.pg.lr),
        },
    };
    run_to_end(&args.common, || {
        let logs = run_on_chain(&config)?;
        let (paml_return, mle_return, paml_loss) =
            logs.last().map_or((f64::NAN, f64::NAN, f64::NAN), |l| {
                (l.paml_return, l.mle_return, l.paml_loss)
            });
        Ok(Finished {
            algorithm: "paml",
            line: format!(
                "paml on the chain ({} blocks): after {} iterations true return \
                 {paml_return:.4} (MLE {mle_return:.4}), PAML loss {paml_loss:.2e}",
                config.blocks,
                logs.len(),
            ),
            logs,
            config,
            final_return: paml_return,
            env_steps: 0,
        })
    })
}

/// `rlbook train paml-linear`.
#[derive(Args)]
pub struct PamlLinearArgs {
    /// How the model is fitted [default: paml].
    #[arg(long, value_enum)]
    model: Option<ModelFit>,
    /// Rounds of collect → fit → plan.
    #[arg(long)]
    iters: Option<usize>,
    /// Real episodes per round.
    #[arg(long)]
    episodes: Option<usize>,
    /// REINFORCE steps in the model per round.
    #[arg(long)]
    planning_steps: Option<usize>,
    #[command(flatten)]
    common: Common,
}

/// Chapter 7's closed loop on the rotating linear system. Writes metrics.csv (the exact true
/// return per round) and summary.json.
pub fn train_paml_linear(args: &PamlLinearArgs) -> CliResult {
    let fit = args.model.unwrap_or(ModelFit::Paml);
    let d = PamlLinearConfig::default();
    let config = PamlLinearConfig {
        iterations: args.iters.unwrap_or(d.iterations),
        real_episodes: args.episodes.unwrap_or(d.real_episodes),
        planning_steps: args.planning_steps.unwrap_or(d.planning_steps),
        ..d
    };
    let seed = args.common.seed.unwrap_or(1);
    run_to_end(&args.common, || {
        let run = rlbook::mbrl::paml_linear::train(&config, fit, seed)?;
        let initial = run.true_returns.first().copied().unwrap_or(f64::NAN);
        let final_return = run.true_returns.last().copied().unwrap_or(f64::NAN);
        Ok(Finished {
            algorithm: "paml-linear",
            line: format!(
                "paml-linear ({}) on the rotating system, D = {}: true return {initial:.3} -> \
                 {final_return:.3} after {} rounds; one-step MSE {:.3} (relevant pair {:.3})",
                fit.label(),
                config.system.dim(),
                config.iterations,
                run.mse_all,
                run.mse_relevant,
            ),
            logs: run.rounds(),
            config: serde_json::json!({ "seed": seed, "model": fit, "closed_loop": config }),
            final_return,
            env_steps: config.iterations * config.real_episodes * config.system.horizon,
        })
    })
}
