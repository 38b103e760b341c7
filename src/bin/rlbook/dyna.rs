//! `rlbook train dyna`: its flags and its run.

use std::path::Path;

use clap::Args;
use rand::SeedableRng;
use rand_xoshiro::Xoshiro256PlusPlus;
use rlbook::checkpoint;
use rlbook::env::{self, EnvId};
use rlbook::error::Result;
use rlbook::mbrl::dyna_continuous::{ContinuousDyna, ContinuousDynaConfig, DynaModel};
use rlbook::mbrl::env_model::{ModelClass, RewardSource};
use rlbook::presets;
use rlbook::rollout::{evaluate, Evaluation};
use rlbook::runlog::write_run;

use crate::driver::{self, CheckpointArgs, Resumable};
use crate::train::Common;
use crate::CliResult;

/// `rlbook train dyna`: the settings start from [`presets::dyna`] for the env and model.
#[derive(Args)]
pub struct DynaArgs {
    /// Env name or id [default: pendulum].
    #[arg(long, value_enum, ignore_case = true)]
    env: Option<EnvId>,
    /// What the planner's imagined episodes are played by [default: mlp].
    #[arg(long, value_enum)]
    model: Option<DynaModel>,
    /// Budget of real env steps (with --resume: the new budget).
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
    #[command(flatten)]
    checkpoint: CheckpointArgs,
}

/// Dyna with a learned continuous model for a budget of `--steps` real steps, fresh or resumed.
/// Writes metrics.csv (one row per iteration; `env_steps` counts real steps), summary.json and
/// checkpoint.json.
pub fn train_dyna(args: &DynaArgs) -> CliResult {
    let checkpoint = &args.checkpoint;
    if let Some(dir) = &checkpoint.resume {
        let given = [
            ("--env", args.env.is_some()),
            ("--seed", args.common.seed.is_some()),
            ("--model", args.model.is_some()),
            ("--episodes", args.episodes.is_some()),
            ("--planning-steps", args.planning_steps.is_some()),
            ("--horizon", args.horizon.is_some()),
            ("--reward", args.reward.is_some()),
        ];
        let set_budget = |agent: &mut ContinuousDyna| match args.steps {
            Some(steps) => agent.set_real_steps(steps),
            None => Ok(()),
        };
        let flags = (&given[..], "--steps");
        return driver::continue_run(dir, "dyna", flags, set_budget, &args.common, checkpoint);
    }
    let env_name = args.env.unwrap_or(EnvId::Pendulum).name().to_string();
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
    driver::drive(
        ContinuousDyna::new(&config)?,
        &args.common.out_dir(),
        checkpoint,
    )
}

/// Ten real episodes of the run's policy, its actions sampled from the run's seed: the
/// summary's final return.
fn final_evaluation(dyna: &ContinuousDyna) -> Result<Evaluation> {
    let mut eval_env = env::make(&dyna.config.env)?;
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(dyna.config.seed);
    evaluate(
        eval_env.as_mut(),
        dyna.policy(),
        10,
        1_000_000,
        false,
        &mut rng,
    )
}

impl Resumable for ContinuousDyna {
    fn algorithm(&self) -> &'static str {
        "dyna"
    }

    fn resume(path: &Path) -> Result<Self> {
        ContinuousDyna::resume(path)
    }

    fn update(&mut self) -> Result<String> {
        Ok(format!("return {:.1}", self.iterate()?.mean_return))
    }

    fn is_done(&self) -> bool {
        ContinuousDyna::is_done(self)
    }

    fn updates(&self) -> usize {
        self.logs.len()
    }

    fn env_steps(&self) -> usize {
        self.logs.last().map_or(0, |l| l.real_steps)
    }

    fn progress(&self) -> (u64, u64) {
        (
            Resumable::env_steps(self) as u64,
            self.config.real_steps as u64,
        )
    }

    fn save_run(&self, out: &Path) -> Result<()> {
        self.save(&out.join(checkpoint::FILE_NAME))?;
        let (real_steps, wall_s) = self
            .logs
            .last()
            .map_or((0, 0.0), |l| (l.real_steps, l.wall_s));
        write_run(
            out,
            "dyna",
            &self.logs,
            &self.config,
            final_evaluation(self)?.mean_return(),
            real_steps,
            wall_s,
        )
    }

    fn summary(&self, out: &Path) -> Result<String> {
        let eval = final_evaluation(self)?;
        let (real_steps, imagined_steps, wall_s) = self
            .logs
            .last()
            .map_or((0, 0, 0.0), |l| (l.real_steps, l.imagined_steps, l.wall_s));
        Ok(format!(
            "dyna ({} model) on {}: final policy {:.1} ± {:.1} over 10 real episodes after \
             {real_steps} real and {imagined_steps} imagined steps in {wall_s:.1} s -> {}",
            self.config.model.name(),
            self.config.env,
            eval.mean_return(),
            eval.std_return(),
            out.display()
        ))
    }
}
