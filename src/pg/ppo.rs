//! Lecture 1, part 5 — Proximal Policy Optimization (Schulman et al. 2017), written like
//! CleanRL's `ppo.py`: one loop, top to bottom, with the code-level details that matter
//! (Engstrom et al. 2020) each behind a switch so that they can be ablated.
//!
//! TRPO constrains the step by the KL; PPO restricts how far the policy moves directly, through
//! the clipped surrogate
//!
//! ```text
//! L^CLIP(θ) = E[ min( r_t(θ) Â_t, clip(r_t(θ), 1 − ε, 1 + ε) Â_t ) ],   r_t = π_θ(a_t|s_t) / π_old(a_t|s_t)
//! ```
//!
//! which stops rewarding a move once the ratio leaves `[1 − ε, 1 + ε]` in the advantage's
//! direction — so several epochs of minibatch gradient steps on one batch stay safe, with no
//! second-order optimization.

use std::time::Instant;

use nalgebra::{DMatrix, DVector};
use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_xoshiro::Xoshiro256PlusPlus;

use crate::env::{self, Action, VecEnv};
use crate::error::{check_at_least, check_in_range, check_positive, Error, Result};
use crate::nn::Activation;
use crate::optim::{clip_grad_norm, linear_anneal, Adam};
use crate::pg::gae::gae;
use crate::policy::{ActionDist, MlpPolicy};
use crate::value::ValueFunction;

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

/// What one PPO update logs — the diagnostics CleanRL logs.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PpoLog {
    /// Update index, from 0.
    pub iteration: usize,
    /// Environment steps so far.
    pub env_steps: usize,
    /// Mean return of the episodes that ended during this rollout (NaN if none did).
    pub mean_return: f64,
    /// Their mean length.
    pub mean_length: f64,
    /// Learning rate used.
    pub learning_rate: f64,
    /// Mean clipped-surrogate loss of the last epoch.
    pub policy_loss: f64,
    /// Mean value loss of the last epoch.
    pub value_loss: f64,
    /// Mean policy entropy of the last epoch.
    pub entropy: f64,
    /// `E[−log r]`, the old KL estimator.
    pub old_approx_kl: f64,
    /// `E[(r − 1) − log r]`, the unbiased, non-negative estimator.
    pub approx_kl: f64,
    /// Fraction of samples whose ratio left `[1 − ε, 1 + ε]`.
    pub clip_fraction: f64,
    /// `1 − Var(R − V) / Var(R)` of the value targets before the update.
    pub explained_variance: f64,
    /// Epochs run (fewer than configured after a target-KL stop).
    pub epochs: usize,
    /// Seconds since the start.
    pub wall_s: f64,
}

/// Running mean and variance of observations (Welford / Chan's parallel update), used to
/// normalize them: `(x − μ) / √(σ² + 1e-8)` as gymnasium's `NormalizeObservation` does, then
/// clipped to ±10 as CleanRL's continuous PPO does with a separate `TransformObservation`.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RunningNorm {
    /// Running mean.
    pub mean: DVector<f64>,
    /// Running variance.
    pub var: DVector<f64>,
    /// Pseudo-count (starts at 1e-4 like gymnasium's).
    pub count: f64,
}

impl RunningNorm {
    /// A normalizer for `dim` inputs.
    pub fn new(dim: usize) -> Self {
        RunningNorm {
            mean: DVector::zeros(dim),
            var: DVector::from_element(dim, 1.0),
            count: 1e-4,
        }
    }

    /// Folds in the columns of `x`.
    pub fn update(&mut self, x: &DMatrix<f64>) {
        let n = x.ncols() as f64;
        let batch_mean = x.column_mean();
        let batch_var = x.column_variance();
        let delta = &batch_mean - &self.mean;
        let total = self.count + n;
        self.mean += &delta * (n / total);
        let m2 = &self.var * self.count
            + batch_var * n
            + delta.component_mul(&delta) * (self.count * n / total);
        self.var = m2 / total;
        self.count = total;
    }

    /// Normalizes the columns of `x`.
    pub fn apply(&self, x: &DMatrix<f64>) -> DMatrix<f64> {
        let mut y = x.clone();
        for mut col in y.column_iter_mut() {
            self.apply_in_place(col.as_mut_slice());
        }
        y
    }

    /// Normalizes one observation in place: `clip((x − μ) / √(σ² + 1e-8), ±10)`.
    pub fn apply_in_place(&self, x: &mut [f64]) {
        for (i, xi) in x.iter_mut().enumerate() {
            *xi = ((*xi - self.mean[i]) / (self.var[i] + 1e-8).sqrt()).clamp(-10.0, 10.0);
        }
    }
}

/// Reward scaling by the running standard deviation of the discounted return (gymnasium's
/// `NormalizeReward`): per env `G ← γ G (1 − terminated) + r`, the variance σ² of all `G` seen so
/// far, and the reward passed on as `clip(r / √(σ² + 1e-8), ±10)`. It keeps the critic's targets
/// near unit scale whatever the task's reward scale, without shifting them (a shift would change
/// which policies are optimal once episodes have varying lengths).
#[derive(Debug, Clone, PartialEq)]
pub struct RewardScale {
    /// The running discounted return of each env.
    pub returns: Vec<f64>,
    /// The running statistics of those returns.
    pub stats: RunningNorm,
    /// The discount γ.
    pub gamma: f64,
}

impl RewardScale {
    /// A scaler for `n_envs` envs with discount `gamma`.
    pub fn new(n_envs: usize, gamma: f64) -> Self {
        RewardScale {
            returns: vec![0.0; n_envs],
            stats: RunningNorm::new(1),
            gamma,
        }
    }

    /// Folds one vector step into the statistics and returns the scaled rewards.
    pub fn scale(&mut self, rewards: &[f64], terminated: &[bool]) -> Vec<f64> {
        for ((g, r), done) in self.returns.iter_mut().zip(rewards).zip(terminated) {
            *g = *g * self.gamma * if *done { 0.0 } else { 1.0 } + r;
        }
        self.stats.update(&DMatrix::from_row_slice(
            1,
            self.returns.len(),
            &self.returns,
        ));
        let std = (self.stats.var[0] + 1e-8).sqrt();
        rewards
            .iter()
            .map(|r| (r / std).clamp(-10.0, 10.0))
            .collect()
    }
}

// ANCHOR: clipped_objective
/// The per-sample clipped surrogate loss `−min(r Â, clip(r, 1−ε, 1+ε) Â)` and its derivative
/// with respect to `log π_θ(a|s)` (`∂r/∂log π = r`): `−Â r` where the unclipped term is the
/// smaller one, and **0** where the clip is active — a sample whose ratio is already outside
/// `[1 − ε, 1 + ε]` in the direction of its advantage pushes no further.
pub fn clipped_loss_and_grad(ratio: f64, advantage: f64, clip: f64) -> (f64, f64) {
    let unclipped = -advantage * ratio;
    let clipped = -advantage * ratio.clamp(1.0 - clip, 1.0 + clip);
    if unclipped >= clipped {
        (unclipped, -advantage * ratio)
    } else {
        (clipped, 0.0)
    }
}
// ANCHOR_END: clipped_objective

/// The value loss `½ (V − R)²`, or with clipping `½ max((V − R)², (V_old + clip(V − V_old, ±ε) − R)²)`,
/// and its derivative with respect to `V`.
pub fn value_loss_and_grad(v: f64, v_old: f64, target: f64, clip: Option<f64>) -> (f64, f64) {
    let unclipped = (v - target).powi(2);
    match clip {
        None => (0.5 * unclipped, v - target),
        Some(eps) => {
            let v_clipped = v_old + (v - v_old).clamp(-eps, eps);
            let clipped = (v_clipped - target).powi(2);
            if unclipped >= clipped {
                (0.5 * unclipped, v - target)
            } else if (v - v_old).abs() <= eps {
                (0.5 * clipped, v_clipped - target)
            } else {
                (0.5 * clipped, 0.0)
            }
        }
    }
}

/// A finished PPO run.
#[derive(Debug, Clone)]
pub struct PpoRun {
    /// The actor.
    pub policy: MlpPolicy,
    /// The critic.
    pub value: ValueFunction,
    /// The observation normalizer (if on).
    pub obs_norm: Option<RunningNorm>,
    /// One row per update.
    pub logs: Vec<PpoLog>,
    /// The configuration.
    pub config: PpoConfig,
}

impl PpoRun {
    /// The run's final return: the mean of the last five updates' mean episode returns (updates
    /// in which no episode ended are skipped) — what the benchmark, the chapter test and the
    /// ablation report.
    pub fn final_return(&self) -> f64 {
        let last: Vec<f64> = self
            .logs
            .iter()
            .rev()
            .map(|l| l.mean_return)
            .filter(|r| r.is_finite())
            .take(5)
            .collect();
        if last.is_empty() {
            f64::NAN
        } else {
            last.iter().sum::<f64>() / last.len() as f64
        }
    }

    /// `(environment steps, mean episode return)` of every update in which an episode ended: the
    /// learning curve.
    pub fn curve(&self) -> (Vec<f64>, Vec<f64>) {
        self.logs
            .iter()
            .filter(|l| l.mean_return.is_finite())
            .map(|l| (l.env_steps as f64, l.mean_return))
            .unzip()
    }

    /// What the trained agent needs to act: the actor and its frozen observation normalizer.
    pub fn trained_policy(&self) -> TrainedPolicy {
        TrainedPolicy {
            env: self.config.env.clone(),
            policy: self.policy.clone(),
            obs_norm: self.obs_norm.clone(),
        }
    }
}

/// A trained actor with the observation normalizer it was trained with (PPO's, frozen; none for
/// REINFORCE, NPG and TRPO). A PPO run's checkpoint ("ppo") holds one: enough to evaluate and
/// render the policy (`rlbook eval`), not to resume training.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TrainedPolicy {
    /// The env it was trained on.
    pub env: String,
    /// The actor.
    pub policy: MlpPolicy,
    /// The running observation normalizer at the end of training, frozen (`None`: raw inputs).
    pub obs_norm: Option<RunningNorm>,
}

impl TrainedPolicy {
    /// Plays `episodes` episodes of `env` (see [`crate::rollout::evaluate`]), feeding the
    /// policy normalized observations as in training.
    pub fn evaluate<R: rand::Rng + ?Sized>(
        &self,
        env: &mut dyn crate::env::Env,
        episodes: usize,
        seed: u64,
        deterministic: bool,
        rng: &mut R,
    ) -> Result<crate::rollout::Evaluation> {
        let normalize = |obs: &mut [f64]| {
            if let Some(norm) = &self.obs_norm {
                norm.apply_in_place(obs);
            }
        };
        crate::rollout::evaluate_normalized(
            env,
            &self.policy,
            &normalize,
            episodes,
            seed,
            deterministic,
            rng,
        )
    }
}

fn explained_variance(pred: &[f64], target: &[f64]) -> f64 {
    let var = |v: &[f64]| {
        let m = v.iter().sum::<f64>() / v.len() as f64;
        v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / v.len() as f64
    };
    let resid: Vec<f64> = target.iter().zip(pred).map(|(t, p)| t - p).collect();
    let vt = var(target);
    if vt == 0.0 {
        f64::NAN
    } else {
        1.0 - var(&resid) / vt
    }
}

/// Reinitializes every layer with Gaussian `N(0, 1/fan_in)` weights and zero biases (the
/// "no orthogonal init" arm of the ablation).
fn gaussian_init(net: &mut crate::nn::Mlp, rng: &mut Xoshiro256PlusPlus) {
    use rand_distr::{Distribution, Normal};
    for layer in &mut net.layers {
        let fan_in = layer.w.ncols() as f64;
        let normal = Normal::new(0.0, 1.0 / fan_in.sqrt()).expect("positive std");
        layer.w = DMatrix::from_fn(layer.w.nrows(), layer.w.ncols(), |_, _| normal.sample(rng));
        layer.b.fill(0.0);
    }
}

// ANCHOR: ppo
/// Trains PPO with `config`, calling `on_update` after every update.
pub fn train(config: &PpoConfig, on_update: &mut dyn FnMut(&PpoLog)) -> Result<PpoRun> {
    config.validate()?;
    let start = Instant::now();
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(config.seed);
    let name = config.env.clone();
    let mut envs = VecEnv::new(|| env::make(&name), config.num_envs, config.seed)?;
    let obs_space = envs.observation_space();
    let obs_dim = obs_space.dim();
    let (n_envs, n_steps) = (config.num_envs, config.num_steps);
    let batch_size = n_envs * n_steps;
    let minibatch_size = batch_size / config.num_minibatches;

    // Actor and critic: separate tanh networks, as in CleanRL.
    let mut policy = MlpPolicy::for_spaces(
        &obs_space,
        &envs.action_space(),
        &config.hidden,
        Activation::Tanh,
        &mut rng,
    )?;
    let mut value = ValueFunction::new(
        obs_dim,
        &config.hidden,
        crate::optim::OptimizerKind::Adam,
        config.learning_rate,
        &mut rng,
    )?;
    if !config.ortho_init {
        gaussian_init(&mut policy.net, &mut rng);
        gaussian_init(&mut value.net, &mut rng);
    }
    let n_pi = policy.n_params();
    let mut params = DVector::from_iterator(
        n_pi + value.net.n_params(),
        policy.params().iter().chain(value.params().iter()).copied(),
    );
    let mut adam = Adam::new(params.len(), config.learning_rate, config.adam_eps)?;
    let mut obs_norm = config.norm_obs.then(|| RunningNorm::new(obs_dim));
    let mut reward_scale = config
        .norm_reward
        .then(|| RewardScale::new(n_envs, config.gamma));

    // Rollout storage, env-major: sample (e, t) lives at column e * n_steps + t.
    let mut obs_buf = DMatrix::zeros(obs_dim, batch_size);
    let mut actions: Vec<Action> = vec![Action::Discrete(0); batch_size];
    let mut log_probs = vec![0.0; batch_size];
    let mut rewards = vec![0.0; batch_size];
    let mut values = vec![0.0; batch_size];
    let mut next_values = vec![0.0; batch_size];
    let mut ends = vec![false; batch_size];
    let mut terminated = vec![false; batch_size];
    let (mut ep_return, mut ep_length) = (vec![0.0; n_envs], vec![0usize; n_envs]);

    let mut logs = Vec::new();
    let mut env_steps = 0;
    let num_updates = config.num_updates();
    for iteration in 0..num_updates {
        let lr = if config.anneal_lr {
            linear_anneal(config.learning_rate, iteration, num_updates)
        } else {
            config.learning_rate
        };
        adam.lr = lr;
        let (mut finished_returns, mut finished_lengths) = (Vec::new(), Vec::new());
        let mut truncated_finals: Vec<(usize, Vec<f64>)> = Vec::new();

        // 1. Roll out num_steps in each of the num_envs envs with the current policy.
        for t in 0..n_steps {
            let raw = DMatrix::from_column_slice(obs_dim, n_envs, envs.obs());
            if let Some(norm) = obs_norm.as_mut() {
                norm.update(&raw);
            }
            let obs = obs_norm
                .as_ref()
                .map_or_else(|| raw.clone(), |n| n.apply(&raw));
            let dists = policy.dists(&obs);
            let v = value.predict(&obs);
            let acts: Vec<Action> = dists.iter().map(|d| d.sample(&mut rng)).collect();
            let step = envs.step(&acts)?;
            let scaled = reward_scale
                .as_mut()
                .map(|rs| rs.scale(&step.rewards, &step.terminated));
            for e in 0..n_envs {
                let k = e * n_steps + t;
                obs_buf.set_column(k, &obs.column(e));
                log_probs[k] = dists[e].log_prob(&acts[e]);
                actions[k] = acts[e].clone();
                rewards[k] = scaled.as_ref().map_or(step.rewards[e], |r| r[e]);
                values[k] = v[e];
                ends[k] = step.terminated[e] || step.truncated[e];
                ep_return[e] += step.rewards[e];
                ep_length[e] += 1;
                if ends[k] {
                    finished_returns.push(ep_return[e]);
                    finished_lengths.push(ep_length[e] as f64);
                    ep_return[e] = 0.0;
                    ep_length[e] = 0;
                }
            }
            for e in 0..n_envs {
                if step.truncated[e] && !step.terminated[e] {
                    let last = step.final_obs[e]
                        .clone()
                        .expect("a finished episode keeps its last observation");
                    truncated_finals.push((e * n_steps + t, last));
                }
                terminated[e * n_steps + t] = step.terminated[e];
            }
        }
        // What follows each step: V(s_{t+1}), which is the next step's value; 0 after a
        // termination; V(final observation) after a truncation, whose state still had a future;
        // and for the rollout's last step, V of the observation the envs are in now.
        let now = DMatrix::from_column_slice(obs_dim, n_envs, envs.obs());
        let now = obs_norm
            .as_ref()
            .map_or_else(|| now.clone(), |n| n.apply(&now));
        let bootstrap = value.predict(&now);
        for (e, last_value) in bootstrap.iter().enumerate() {
            for t in 0..n_steps {
                let k = e * n_steps + t;
                next_values[k] = if terminated[k] {
                    0.0
                } else if t + 1 < n_steps {
                    values[k + 1]
                } else {
                    *last_value
                };
            }
        }
        if !truncated_finals.is_empty() {
            let finals = DMatrix::from_fn(obs_dim, truncated_finals.len(), |i, j| {
                truncated_finals[j].1[i]
            });
            let finals = obs_norm
                .as_ref()
                .map_or_else(|| finals.clone(), |n| n.apply(&finals));
            for ((k, _), v) in truncated_finals.iter().zip(value.predict(&finals)) {
                next_values[*k] = v;
            }
        }
        env_steps += batch_size;
        if obs_buf.iter().chain(&rewards).any(|x| !x.is_finite()) {
            return Err(Error::NonFinite {
                quantity: "observation or reward".into(),
                iteration,
            });
        }

        // 2. GAE per env, then flatten.
        let mut advantages = vec![0.0; batch_size];
        let mut targets = vec![0.0; batch_size];
        for e in 0..n_envs {
            let r = e * n_steps..(e + 1) * n_steps;
            let (adv, ret) = gae(
                &rewards[r.clone()],
                &values[r.clone()],
                &next_values[r.clone()],
                &ends[r.clone()],
                config.gamma,
                config.gae_lambda,
            );
            advantages[r.clone()].copy_from_slice(&adv);
            targets[r].copy_from_slice(&ret);
        }
        let explained = explained_variance(&values, &targets);

        // 3. Several epochs of minibatch steps on the clipped surrogate.
        let mut order: Vec<usize> = (0..batch_size).collect();
        let (mut pg_sum, mut v_sum, mut ent_sum, mut count) = (0.0, 0.0, 0.0, 0.0);
        let (mut kl_old_sum, mut kl_sum, mut clip_sum) = (0.0, 0.0, 0.0);
        let mut epochs = 0;
        'epochs: for _ in 0..config.update_epochs {
            epochs += 1;
            order.shuffle(&mut rng);
            (pg_sum, v_sum, ent_sum, count, kl_old_sum, kl_sum, clip_sum) =
                (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
            for mb in order.chunks(minibatch_size) {
                let m = mb.len() as f64;
                let mb_obs = DMatrix::from_fn(obs_dim, mb.len(), |i, j| obs_buf[(i, mb[j])]);
                let mut adv: Vec<f64> = mb.iter().map(|&k| advantages[k]).collect();
                if config.norm_adv && adv.len() > 1 {
                    let mean = adv.iter().sum::<f64>() / m;
                    let std =
                        (adv.iter().map(|a| (a - mean).powi(2)).sum::<f64>() / (m - 1.0)).sqrt();
                    adv.iter_mut().for_each(|a| *a = (*a - mean) / (std + 1e-8));
                }
                // Actor and critic are separate networks, so their gradients are computed on
                // two threads at once (the same arithmetic either way: bitwise deterministic).
                let clip = config.clip_vloss.then_some(config.clip_coef);
                let (grad_pi, grad_v) = rayon::join(
                    // Policy: ∂/∂φ of mean(clipped loss) − ent_coef · mean(H), per sample.
                    || {
                        policy.backprop_dist_grads(&mb_obs, |j, d: &ActionDist| {
                            let k = mb[j];
                            let new_lp = d.log_prob(&actions[k]);
                            let log_ratio = new_lp - log_probs[k];
                            let ratio = log_ratio.exp();
                            let (loss, dloss_dlogp) =
                                clipped_loss_and_grad(ratio, adv[j], config.clip_coef);
                            let h = d.entropy();
                            pg_sum += loss;
                            ent_sum += h;
                            kl_old_sum += -log_ratio;
                            kl_sum += (ratio - 1.0) - log_ratio;
                            clip_sum += f64::from(u8::from((ratio - 1.0).abs() > config.clip_coef));
                            let score = d.grad_log_prob(&actions[k]);
                            let dh = d.grad_entropy();
                            score
                                .iter()
                                .zip(&dh)
                                .map(|(s, e)| (dloss_dlogp * s - config.ent_coef * e) / m)
                                .collect()
                        })
                    },
                    // Critic: ∂/∂V of vf_coef · mean(value loss).
                    || {
                        let cache = value.net.forward_cached(&mb_obs);
                        let upstream = DMatrix::from_fn(1, mb.len(), |_, j| {
                            let k = mb[j];
                            let (l, g) = value_loss_and_grad(
                                cache.output[(0, j)],
                                values[k],
                                targets[k],
                                clip,
                            );
                            v_sum += l;
                            config.vf_coef * g / m
                        });
                        value.net.backward(&cache, &upstream).0
                    },
                );
                count += m;

                let mut grad = DVector::from_iterator(
                    params.len(),
                    grad_pi.iter().chain(grad_v.iter()).copied(),
                );
                if let Some(max) = config.max_grad_norm {
                    clip_grad_norm(&mut grad, max);
                }
                adam.step(&mut params, &grad);
                if params.iter().any(|p| !p.is_finite()) {
                    return Err(Error::NonFinite {
                        quantity: "parameter".into(),
                        iteration,
                    });
                }
                policy.set_params(&params.rows(0, n_pi).into_owned())?;
                value
                    .net
                    .set_params(&params.rows(n_pi, params.len() - n_pi).into_owned())?;
            }
            if config
                .target_kl
                .is_some_and(|target| kl_sum / count > target)
            {
                break 'epochs;
            }
        }

        let mean = |v: &[f64]| {
            if v.is_empty() {
                f64::NAN
            } else {
                v.iter().sum::<f64>() / v.len() as f64
            }
        };
        let log = PpoLog {
            iteration,
            env_steps,
            mean_return: mean(&finished_returns),
            mean_length: mean(&finished_lengths),
            learning_rate: lr,
            policy_loss: pg_sum / count,
            value_loss: v_sum / count,
            entropy: ent_sum / count,
            old_approx_kl: kl_old_sum / count,
            approx_kl: kl_sum / count,
            clip_fraction: clip_sum / count,
            explained_variance: explained,
            epochs,
            wall_s: start.elapsed().as_secs_f64(),
        };
        on_update(&log);
        logs.push(log);
    }
    Ok(PpoRun {
        policy,
        value,
        obs_norm,
        logs,
        config: config.clone(),
    })
}
// ANCHOR_END: ppo
