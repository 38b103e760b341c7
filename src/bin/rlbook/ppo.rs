//! `rlbook train ppo`: its flags and its run.

use std::path::Path;

use clap::Args;
use rlbook::checkpoint;
use rlbook::env::{self, EnvId};
use rlbook::error::{Error, Result};
use rlbook::nn::Precision;
use rlbook::pg::ppo::{PolicyObjective, Ppo, PpoConfig, PpoRun};
use rlbook::presets;
use rlbook::runlog::write_run;

use crate::driver::{self, CheckpointArgs, Resumable};
use crate::train::Common;
use crate::CliResult;

/// `rlbook train ppo`: the settings start from [`presets::ppo`] for the env.
#[derive(Args)]
pub struct PpoArgs {
    /// Env name or id [default: cartpole].
    #[arg(long, value_enum, ignore_case = true)]
    env: Option<EnvId>,
    /// Total environment steps (over all parallel envs).
    #[arg(long)]
    steps: Option<usize>,
    /// Adam's learning rate (annealed linearly to 0 with --anneal-lr true).
    #[arg(long, allow_hyphen_values = true)]
    lr: Option<f64>,
    /// Discount γ.
    #[arg(long, allow_hyphen_values = true)]
    gamma: Option<f64>,
    /// GAE's λ in [0, 1].
    #[arg(long, allow_hyphen_values = true)]
    gae_lambda: Option<f64>,
    /// Hidden-layer widths of the actor and the critic, comma-separated, e.g. 64,64.
    #[arg(long, value_delimiter = ',')]
    hidden: Option<Vec<usize>>,
    /// Parallel envs.
    #[arg(long)]
    num_envs: Option<usize>,
    /// Steps per env per rollout (the batch is num-envs × num-steps).
    #[arg(long)]
    num_steps: Option<usize>,
    /// Minibatches the batch is split into per epoch.
    #[arg(long)]
    num_minibatches: Option<usize>,
    /// Passes over the batch per update.
    #[arg(long)]
    update_epochs: Option<usize>,
    /// The clip range ε of the ratio r = π_θ/π_old in min(r Â, clip(r, 1 − ε, 1 + ε) Â).
    #[arg(long, allow_hyphen_values = true)]
    clip_coef: Option<f64>,
    /// The policy objective: `clipped`, min(r Â, clip(r, 1 − ε, 1 + ε) Â), or `adaptive-kl`,
    /// r Â − β KL(π_old ‖ π_θ) with β doubled or halved after each update as the measured KL
    /// lands above 1.5 × --kl-target or below it / 1.5 [default: clipped].
    #[arg(long, value_enum)]
    objective: Option<PolicyObjective>,
    /// The adaptive-KL objective's target d_targ of the mean KL(π_old ‖ π_θ) per update
    /// [default: 0.01].
    #[arg(long, allow_hyphen_values = true)]
    kl_target: Option<f64>,
    /// The adaptive-KL objective's initial penalty weight β₀ [default: 1].
    #[arg(long, allow_hyphen_values = true)]
    kl_beta0: Option<f64>,
    /// Weight of the entropy bonus.
    #[arg(long, allow_hyphen_values = true)]
    ent_coef: Option<f64>,
    /// Weight of the value loss.
    #[arg(long, allow_hyphen_values = true)]
    vf_coef: Option<f64>,
    /// The global gradient norm is clipped to this.
    #[arg(long, allow_hyphen_values = true)]
    max_grad_norm: Option<f64>,
    /// Stop an update's epochs once the approximate KL exceeds this.
    #[arg(long, allow_hyphen_values = true)]
    target_kl: Option<f64>,
    /// Normalize the advantages per minibatch.
    #[arg(long, value_name = "BOOL")]
    norm_adv: Option<bool>,
    /// Clip the value loss around the old values.
    #[arg(long, value_name = "BOOL")]
    clip_vloss: Option<bool>,
    /// Normalize observations by running statistics.
    #[arg(long, value_name = "BOOL")]
    norm_obs: Option<bool>,
    /// Scale rewards by the running std of the discounted return.
    #[arg(long, value_name = "BOOL")]
    norm_reward: Option<bool>,
    /// Anneal the learning rate linearly to 0.
    #[arg(long, value_name = "BOOL")]
    anneal_lr: Option<bool>,
    /// The precision the actor's and the critic's networks compute in: `f64`, or `f32` (twice
    /// the SIMD width, as CleanRL and SB3 compute; Adam and the losses stay in f64)
    /// [default: f64].
    #[arg(long, value_enum)]
    precision: Option<Precision>,
    #[command(flatten)]
    common: Common,
    #[command(flatten)]
    checkpoint: CheckpointArgs,
}

impl PpoArgs {
    /// Each configuration flag with whether it was given: refused with `--resume`.
    fn config_flags(&self) -> [(&'static str, bool); 24] {
        [
            ("--env", self.env.is_some()),
            ("--seed", self.common.seed.is_some()),
            ("--lr", self.lr.is_some()),
            ("--gamma", self.gamma.is_some()),
            ("--gae-lambda", self.gae_lambda.is_some()),
            ("--hidden", self.hidden.is_some()),
            ("--num-envs", self.num_envs.is_some()),
            ("--num-steps", self.num_steps.is_some()),
            ("--num-minibatches", self.num_minibatches.is_some()),
            ("--update-epochs", self.update_epochs.is_some()),
            ("--clip-coef", self.clip_coef.is_some()),
            ("--objective", self.objective.is_some()),
            ("--kl-target", self.kl_target.is_some()),
            ("--kl-beta0", self.kl_beta0.is_some()),
            ("--ent-coef", self.ent_coef.is_some()),
            ("--vf-coef", self.vf_coef.is_some()),
            ("--max-grad-norm", self.max_grad_norm.is_some()),
            ("--target-kl", self.target_kl.is_some()),
            ("--norm-adv", self.norm_adv.is_some()),
            ("--clip-vloss", self.clip_vloss.is_some()),
            ("--norm-obs", self.norm_obs.is_some()),
            ("--norm-reward", self.norm_reward.is_some()),
            ("--anneal-lr", self.anneal_lr.is_some()),
            ("--precision", self.precision.is_some()),
        ]
    }

    /// The configuration: [`presets::ppo`] for the env with the flags given.
    fn config(&self) -> PpoConfig {
        let env = self.env.unwrap_or(EnvId::CartPole).name().to_string();
        let d = presets::ppo(&env);
        PpoConfig {
            env,
            seed: self.common.seed.unwrap_or(d.seed),
            total_steps: self.steps.unwrap_or(d.total_steps),
            learning_rate: self.lr.unwrap_or(d.learning_rate),
            gamma: self.gamma.unwrap_or(d.gamma),
            gae_lambda: self.gae_lambda.unwrap_or(d.gae_lambda),
            hidden: self.hidden.clone().unwrap_or(d.hidden.clone()),
            num_envs: self.num_envs.unwrap_or(d.num_envs),
            num_steps: self.num_steps.unwrap_or(d.num_steps),
            num_minibatches: self.num_minibatches.unwrap_or(d.num_minibatches),
            update_epochs: self.update_epochs.unwrap_or(d.update_epochs),
            clip_coef: self.clip_coef.unwrap_or(d.clip_coef),
            objective: self.objective.unwrap_or(d.objective),
            kl_target: self.kl_target.unwrap_or(d.kl_target),
            kl_beta0: self.kl_beta0.unwrap_or(d.kl_beta0),
            ent_coef: self.ent_coef.unwrap_or(d.ent_coef),
            vf_coef: self.vf_coef.unwrap_or(d.vf_coef),
            max_grad_norm: self.max_grad_norm.or(d.max_grad_norm),
            target_kl: self.target_kl.or(d.target_kl),
            norm_adv: self.norm_adv.unwrap_or(d.norm_adv),
            clip_vloss: self.clip_vloss.unwrap_or(d.clip_vloss),
            norm_obs: self.norm_obs.unwrap_or(d.norm_obs),
            norm_reward: self.norm_reward.unwrap_or(d.norm_reward),
            anneal_lr: self.anneal_lr.unwrap_or(d.anneal_lr),
            precision: self.precision.unwrap_or(d.precision),
            ..d
        }
    }
}

/// PPO for `--steps` total steps, fresh or resumed. Writes metrics.csv, summary.json and
/// checkpoint.json: the whole run, for `--resume` and `rlbook eval` — or, on an env that cannot
/// be snapshot (the hopper), only the trained policy, for `rlbook eval`.
pub fn train_ppo(args: &PpoArgs) -> CliResult {
    let checkpoint = &args.checkpoint;
    if let Some(dir) = &checkpoint.resume {
        let set_budget = |agent: &mut PpoAgent| match args.steps {
            Some(steps) => agent.ppo.set_total_steps(steps),
            None => Ok(()),
        };
        let flags = (&args.config_flags()[..], "--steps");
        return driver::continue_run(dir, "ppo", flags, set_budget, &args.common, checkpoint);
    }
    let config = args.config();
    let resumable = env::make(&config.env)?.snapshot().map(|_| ());
    if let (Err(e), Some(_)) = (&resumable, checkpoint.stop_at) {
        return Err(Error::invalid("--stop-at", config.env, format!("cannot resume: {e}")).into());
    }
    let agent = PpoAgent {
        ppo: Ppo::new(&config)?,
        resumable: resumable.is_ok(),
    };
    driver::drive(agent, &args.common.out_dir(), checkpoint)
}

/// A PPO run for the driver, and whether its envs can be snapshot for a resumable checkpoint.
struct PpoAgent {
    ppo: Ppo,
    resumable: bool,
}

impl PpoAgent {
    /// The run so far as a [`PpoRun`], for its final return.
    fn run_so_far(&self) -> PpoRun {
        let s = self.ppo.state();
        PpoRun {
            policy: s.policy.clone(),
            value: s.value.clone(),
            obs_norm: s.obs_norm.clone(),
            logs: s.logs.clone(),
            config: s.config.clone(),
        }
    }
}

impl Resumable for PpoAgent {
    fn algorithm(&self) -> &'static str {
        "ppo"
    }

    fn resume(path: &Path) -> Result<Self> {
        let (_, doc) = checkpoint::read(path)?;
        if doc["state"].get("envs").is_none() {
            return Err(Error::invalid(
                "--resume",
                path.display(),
                "holds only the trained policy (its env cannot be snapshot): rlbook eval reads \
                 it, but the run cannot continue",
            ));
        }
        Ok(PpoAgent {
            ppo: Ppo::resume(path)?,
            resumable: true,
        })
    }

    fn update(&mut self) -> Result<String> {
        Ok(format!("return {:.1}", self.ppo.update()?.mean_return))
    }

    fn is_done(&self) -> bool {
        self.ppo.is_done()
    }

    fn updates(&self) -> usize {
        self.ppo.state().iteration
    }

    fn env_steps(&self) -> usize {
        self.ppo.env_steps()
    }

    fn progress(&self) -> (u64, u64) {
        (
            self.ppo.env_steps() as u64,
            self.ppo.config().total_steps as u64,
        )
    }

    fn save_run(&self, out: &Path) -> Result<()> {
        let file = out.join(checkpoint::FILE_NAME);
        if self.resumable {
            self.ppo.save(&file)?;
        } else {
            checkpoint::save(&file, "ppo", &self.ppo.trained_policy())?;
        }
        write_run(
            out,
            "ppo",
            self.ppo.logs(),
            self.ppo.config(),
            self.run_so_far().final_return(),
            self.ppo.env_steps(),
            self.ppo.logs().last().map_or(0.0, |l| l.wall_s),
        )
    }

    fn summary(&self, out: &Path) -> Result<String> {
        Ok(format!(
            "ppo on {}: final mean return {:.1} after {} env steps in {:.1} s -> {}",
            self.ppo.config().env,
            self.run_so_far().final_return(),
            self.ppo.env_steps(),
            self.ppo.logs().last().map_or(0.0, |l| l.wall_s),
            out.display()
        ))
    }
}
