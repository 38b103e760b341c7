//! `rlbook train dyna`: its flags and its run.

use clap::Args;
use rand::SeedableRng;
use rand_xoshiro::Xoshiro256PlusPlus;
use rlbook::env;
use rlbook::error::Result;
use rlbook::mbrl::dyna_continuous::{ContinuousDynaConfig, DynaModel};
use rlbook::mbrl::learned_model::{ModelClass, RewardSource};
use rlbook::presets;
use rlbook::rollout::evaluate;
use rlbook::runlog::write_run;

use crate::driver::progress_bar;
use crate::train::Common;
use crate::CliResult;

/// `rlbook train dyna`: the settings start from [`presets::dyna`] for the env and model.
#[derive(Args)]
pub struct DynaArgs {
    /// Env name or id [default: pendulum].
    #[arg(long)]
    env: Option<String>,
    /// What the planner's imagined episodes are played by [default: mlp].
    #[arg(long, value_enum)]
    model: Option<DynaModel>,
    /// Budget of real env steps.
    #[arg(long)]
    steps: Option<usize>,
    /// Real episodes per iteration.
    #[arg(long)]
    episodes: Option<usize>,
    /// TRPO updates on imagined episodes per iteration.
    #[arg(long)]
    planning_steps: Option<usize>,
    /// The length of every imagined episode.
    #[arg(long)]
    horizon: Option<usize>,
    /// The imagined reward [default: known].
    #[arg(long, value_enum)]
    reward: Option<RewardSource>,
    #[command(flatten)]
    common: Common,
}

/// Dyna with a learned continuous model for a budget of `--steps` real steps. Writes
/// metrics.csv (one row per iteration; `env_steps` counts real steps) and summary.json.
pub fn train_dyna(args: &DynaArgs) -> CliResult {
    let env_name = args.env.clone().unwrap_or_else(|| "pendulum".to_string());
    let model = args.model.unwrap_or(DynaModel::Learned(ModelClass::Mlp));
    let d = presets::dyna(&env_name, model);
    let config = ContinuousDynaConfig {
        seed: args.common.seed.unwrap_or(d.seed),
        real_steps: args.steps.unwrap_or(d.real_steps),
        real_episodes: args.episodes.unwrap_or(d.real_episodes),
        planner_updates: args.planning_steps.unwrap_or(d.planner_updates),
        horizon: args.horizon.unwrap_or(d.horizon),
        reward: args.reward.unwrap_or(d.reward),
        ..d
    };
    let out = args.common.out_dir();
    let bar = progress_bar(config.real_steps as u64);
    let run = rlbook::mbrl::dyna_continuous::train(&config, &mut |log| {
        bar.set_position(log.real_steps as u64);
        bar.set_message(format!("return {:.1}", log.mean_return));
    })?;
    bar.finish_and_clear();
    let (real_steps, imagined_steps, wall_s) = run
        .logs
        .last()
        .map_or((0, 0, 0.0), |l| (l.real_steps, l.imagined_steps, l.wall_s));
    let eval = final_evaluation(&config.env, run.policy(), config.seed)?;
    write_run(
        &out,
        "dyna",
        &run.logs,
        &run.config,
        eval.mean_return(),
        real_steps,
        wall_s,
    )?;
    println!(
        "dyna ({} model) on {}: final policy {:.1} ± {:.1} over 10 real episodes after \
         {real_steps} real and {imagined_steps} imagined steps in {wall_s:.1} s -> {}",
        config.model.name(),
        config.env,
        eval.mean_return(),
        eval.std_return(),
        out.display()
    );
    Ok(())
}

/// Ten real episodes of `policy` on `env`, sampling its actions from `seed`: the summary's
/// final return.
fn final_evaluation(
    env: &str,
    policy: &rlbook::policy::MlpPolicy,
    seed: u64,
) -> Result<rlbook::rollout::Evaluation> {
    let mut eval_env = env::make(env)?;
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    evaluate(eval_env.as_mut(), policy, 10, 1_000_000, false, &mut rng)
}
