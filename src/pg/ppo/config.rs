//! PPO's settings: CleanRL's `ppo.py` defaults, rl-zoo's Pendulum settings and CleanRL's
//! continuous-action ones, each field checked by [`PpoConfig::validate`].

use crate::error::{check_at_least, check_in_range, check_positive, Error, Result};

/// The policy objective PPO's epochs minimize (Schulman et al. 2017, §3 and §4).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
pub enum PolicyObjective {
    /// The clipped surrogate `−min(r Â, clip(r, 1 − ε, 1 + ε) Â)` per sample
    /// ([`super::clipped_loss_and_grad`]).
    #[default]
    Clipped,
    /// The KL-penalized surrogate `−r Â + β KL(π_old(·|s) ‖ π_θ(·|s))` per sample, with β
    /// adapted after every update from the measured KL `d` of the update: `β ← 2β` if
    /// `d > 1.5 d_targ`, `β ← β/2` if `d < d_targ / 1.5` ([`PpoConfig::kl_target`],
    /// [`PpoConfig::kl_beta0`]).
    AdaptiveKl,
}

impl PolicyObjective {
    /// Both objectives, the paper's order.
    pub const ALL: [PolicyObjective; 2] = [PolicyObjective::Clipped, PolicyObjective::AdaptiveKl];

    /// Short name (CLI and figures).
    pub fn name(self) -> &'static str {
        match self {
            PolicyObjective::Clipped => "clipped",
            PolicyObjective::AdaptiveKl => "adaptive-kl",
        }
    }
}

crate::error::named_choice!(PolicyObjective, "objective");

fn default_kl_target() -> f64 {
    0.01
}

fn default_kl_beta0() -> f64 {
    1.0
}

/// PPO's settings. [`PpoConfig::default`] is CleanRL's `ppo.py` configuration for CartPole-v1.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PpoConfig {
    /// Env name for [`crate::env::make`].
    pub env: String,
    /// Seed of everything.
    pub seed: u64,
    /// Total environment steps.
    pub total_steps: usize,
    /// Parallel envs.
    pub num_envs: usize,
    /// Steps per env per rollout (batch = `num_envs × num_steps`).
    pub num_steps: usize,
    /// Adam's step size (annealed linearly to 0 if `anneal_lr`).
    pub learning_rate: f64,
    /// Adam's ε (CleanRL: 1e-5).
    pub adam_eps: f64,
    /// Discount γ.
    pub gamma: f64,
    /// GAE's λ.
    pub gae_lambda: f64,
    /// Minibatches per epoch.
    pub num_minibatches: usize,
    /// Epochs over each batch.
    pub update_epochs: usize,
    /// The clip range ε.
    pub clip_coef: f64,
    /// Weight of the entropy bonus.
    pub ent_coef: f64,
    /// Weight of the value loss.
    pub vf_coef: f64,
    /// Global gradient-norm clip (`None`: off).
    pub max_grad_norm: Option<f64>,
    /// Stop the epochs early once the approximate KL exceeds this (`None`: off).
    pub target_kl: Option<f64>,
    /// Normalize advantages per minibatch.
    pub norm_adv: bool,
    /// Clip the value loss around the old values.
    pub clip_vloss: bool,
    /// Normalize observations by running mean and variance.
    pub norm_obs: bool,
    /// Scale rewards by the running standard deviation of the discounted return, then clip them
    /// to ±10 (gymnasium's `NormalizeReward` and CleanRL's continuous PPO). The logged returns
    /// stay the raw ones.
    #[serde(default)]
    pub norm_reward: bool,
    /// Anneal the learning rate linearly to 0.
    pub anneal_lr: bool,
    /// Orthogonal initialization (gain √2 hidden, 0.01 policy head, 1 value head); off: Gaussian
    /// `N(0, 1/fan_in)` weights.
    pub ortho_init: bool,
    /// Hidden widths of the actor and the critic (tanh).
    pub hidden: Vec<usize>,
    /// The policy objective: the clipped surrogate (the default) or the adaptive KL penalty.
    #[serde(default)]
    pub objective: PolicyObjective,
    /// The adaptive-KL objective's target `d_targ` of the mean `KL(π_old ‖ π_θ)` per update
    /// (the paper's best: 0.01).
    #[serde(default = "default_kl_target")]
    pub kl_target: f64,
    /// The adaptive-KL objective's initial penalty weight β₀ (the rule corrects it within a few
    /// updates, by factors of 2).
    #[serde(default = "default_kl_beta0")]
    pub kl_beta0: f64,
    /// The precision the actor's and the critic's networks compute in. `f64` by default; with
    /// `f32` the forward and backward passes run in single precision (twice the SIMD width, as
    /// CleanRL and SB3 compute) while Adam, the distributions and the losses stay in `f64`, and
    /// the networks follow the `f64` parameters after every step.
    #[serde(default)]
    pub precision: crate::nn::Precision,
}

impl Default for PpoConfig {
    fn default() -> Self {
        PpoConfig {
            env: "cartpole".into(),
            seed: 1,
            total_steps: 500_000,
            num_envs: 4,
            num_steps: 128,
            learning_rate: 2.5e-4,
            adam_eps: 1e-5,
            gamma: 0.99,
            gae_lambda: 0.95,
            num_minibatches: 4,
            update_epochs: 4,
            clip_coef: 0.2,
            ent_coef: 0.01,
            vf_coef: 0.5,
            max_grad_norm: Some(0.5),
            target_kl: None,
            norm_adv: true,
            clip_vloss: true,
            norm_obs: false,
            norm_reward: false,
            anneal_lr: true,
            ortho_init: true,
            hidden: vec![64, 64],
            objective: PolicyObjective::Clipped,
            kl_target: default_kl_target(),
            kl_beta0: default_kl_beta0(),
            precision: crate::nn::Precision::F64,
        }
    }
}

impl PpoConfig {
    /// rl-baselines3-zoo's settings for Pendulum-v1 on SB3's PPO defaults, without gSDE: 4 envs ×
    /// 1024 steps, γ 0.9, λ 0.95, 10 epochs of minibatches of 64, constant lr 1e-3, no entropy
    /// bonus, no value clipping, no observation normalization, 100k steps.
    ///
    /// Value clipping is off as in SB3 (`clip_range_vf = None`): the critic's targets at γ = 0.9
    /// are about −60 from the first batch (the episode returns about −1200), and clipping the
    /// value's change to ±0.2 per update keeps the critic from ever catching up — with it on,
    /// no seed learns in 100k steps (chapter 4's ablation).
    pub fn pendulum() -> Self {
        PpoConfig {
            env: "pendulum".into(),
            total_steps: 100_000,
            num_envs: 4,
            num_steps: 1024,
            learning_rate: 1e-3,
            gamma: 0.9,
            gae_lambda: 0.95,
            num_minibatches: 64,
            update_epochs: 10,
            ent_coef: 0.0,
            clip_vloss: false,
            anneal_lr: false,
            norm_obs: false,
            ..PpoConfig::default()
        }
    }

    /// CleanRL's `ppo_continuous_action.py` configuration for MuJoCo-style locomotion and arm
    /// tasks: one env × 2048 steps, 32 minibatches of 64, 10 epochs, lr 3e-4 annealed, γ 0.99,
    /// λ 0.95, no entropy bonus, observations and rewards normalized, 1M steps.
    pub fn mujoco(env: &str) -> Self {
        PpoConfig {
            env: env.into(),
            total_steps: 1_000_000,
            num_envs: 1,
            num_steps: 2048,
            learning_rate: 3e-4,
            num_minibatches: 32,
            update_epochs: 10,
            ent_coef: 0.0,
            norm_obs: true,
            norm_reward: true,
            ..PpoConfig::default()
        }
    }

    /// Checks every field.
    pub fn validate(&self) -> Result<()> {
        check_at_least("num_envs", self.num_envs, 1)?;
        check_at_least("num_steps", self.num_steps, 1)?;
        check_at_least("num_minibatches", self.num_minibatches, 1)?;
        check_at_least("update_epochs", self.update_epochs, 1)?;
        check_at_least(
            "total_steps",
            self.total_steps,
            self.num_envs * self.num_steps,
        )?;
        if self.num_minibatches > self.num_envs * self.num_steps {
            return Err(Error::invalid(
                "num_minibatches",
                self.num_minibatches,
                format!(
                    "must be at most the batch size {}",
                    self.num_envs * self.num_steps
                ),
            ));
        }
        check_positive("learning_rate", self.learning_rate)?;
        check_positive("adam_eps", self.adam_eps)?;
        check_in_range("gamma", self.gamma, 0.0, 1.0)?;
        check_in_range("gae_lambda", self.gae_lambda, 0.0, 1.0)?;
        check_positive("clip_coef", self.clip_coef)?;
        check_in_range("ent_coef", self.ent_coef, 0.0, f64::MAX)?;
        check_in_range("vf_coef", self.vf_coef, 0.0, f64::MAX)?;
        if let Some(m) = self.max_grad_norm {
            check_positive("max_grad_norm", m)?;
        }
        if let Some(k) = self.target_kl {
            check_positive("target_kl", k)?;
        }
        check_positive("kl_target", self.kl_target)?;
        check_positive("kl_beta0", self.kl_beta0)?;
        if let Some(i) = self.hidden.iter().position(|&h| h == 0) {
            return Err(Error::invalid(
                format!("hidden[{i}]"),
                0,
                "must be at least 1",
            ));
        }
        Ok(())
    }

    /// Updates in the run: `total_steps / (num_envs × num_steps)`.
    pub fn num_updates(&self) -> usize {
        self.total_steps / (self.num_envs * self.num_steps)
    }
}
