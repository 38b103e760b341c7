//! PPO's settings: CleanRL's `ppo.py` defaults, rl-zoo's Pendulum settings and CleanRL's
//! continuous-action ones, each field checked by [`PpoConfig::validate`].

use crate::error::{check_at_least, check_in_range, check_positive, Error, Result};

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
        }
    }
}

impl PpoConfig {
    /// rl-baselines3-zoo's settings for Pendulum-v1 on SB3's PPO defaults, without gSDE: 4 envs ×
    /// 1024 steps, γ 0.9, λ 0.95, 10 epochs of minibatches of 64, constant lr 1e-3, no entropy
    /// bonus, no value clipping, no observation normalization, 100k steps.
    ///
    /// Value clipping is off as in SB3 (`clip_range_vf = None`): Pendulum's returns are in the
    /// hundreds, and clipping the value's change to ±0.2 per update keeps the critic from ever
    /// catching up — with it on, no seed learns in 100k steps (chapter 4's ablation).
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
