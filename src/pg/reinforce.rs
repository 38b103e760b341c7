//! REINFORCE (Williams 1992): the lecture's vanilla Monte-Carlo policy gradient.
//!
//! The log-derivative trick turns the gradient of the expected return into an expectation that
//! samples can estimate:
//!
//! ```text
//! ∇_θ J(θ) = ∇_θ ∫ p_θ(τ) R(τ) dτ = ∫ p_θ(τ) ∇_θ log p_θ(τ) R(τ) dτ
//!          = E_τ[ Σ_t ∇_θ log π_θ(a_t|s_t) · R(τ) ]
//!          ≈ (1/N) Σ_{i=1}^{N} Σ_t ∇_θ log π_θ(a_{i,t}|s_{i,t}) · R(τ_i)
//! ```
//!
//! (the dynamics' terms of `log p_θ(τ)` do not depend on θ and drop out). Every `(s, a)` of a
//! trajectory is weighted by the *whole* trajectory's return — the estimator the slides call
//! the "single sample estimate", which couples all actions together.
//!
//! [`train`] reads top to bottom like the slide: sample N trajectories with π_θ, form the
//! estimate, take an ascent step θ ← θ + α ĝ (here with Adam), repeat.

use std::time::Instant;

use nalgebra::DVector;
use rand::SeedableRng;
use rand_xoshiro::Xoshiro256PlusPlus;

use crate::env::{self, Env};
use crate::error::{check_at_least, check_in_range, check_positive, Error, Result};
use crate::nn::Activation;
use crate::optim::Adam;
use crate::policy::MlpPolicy;
use crate::rollout::{collect_episodes, EpisodeBatch};

/// REINFORCE's settings. [`ReinforceConfig::default`] solves CartPole-v1.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ReinforceConfig {
    /// Env name for [`crate::env::make`].
    pub env: String,
    /// Seed for the policy's initialisation, the action sampling and the env's reset stream.
    pub seed: u64,
    /// Number of updates.
    pub iterations: usize,
    /// Optional budget of environment steps: training stops once it is used up.
    pub max_env_steps: Option<usize>,
    /// Trajectories `N` per update.
    pub episodes_per_batch: usize,
    /// Adam's step size `α`.
    pub learning_rate: f64,
    /// Adam's `ε`.
    pub adam_eps: f64,
    /// Discount `γ` of the return `R(τ) = Σ γᵗ r_t` (1 for the plain sum of rewards).
    pub gamma: f64,
    /// Hidden-layer widths of the policy MLP.
    pub hidden: Vec<usize>,
}

impl Default for ReinforceConfig {
    fn default() -> Self {
        ReinforceConfig {
            env: "cartpole".to_string(),
            seed: 1,
            iterations: 60,
            max_env_steps: None,
            episodes_per_batch: 20,
            learning_rate: 0.01,
            adam_eps: 1e-8,
            gamma: 1.0,
            hidden: vec![32],
        }
    }
}

impl ReinforceConfig {
    /// Checks every field; the error names the field, the value and what is allowed.
    pub fn validate(&self) -> Result<()> {
        check_at_least("iterations", self.iterations, 1)?;
        check_at_least("episodes_per_batch", self.episodes_per_batch, 1)?;
        if let Some(steps) = self.max_env_steps {
            check_at_least("steps", steps, 1)?;
        }
        check_positive("learning_rate", self.learning_rate)?;
        check_positive("adam_eps", self.adam_eps)?;
        check_in_range("gamma", self.gamma, 0.0, 1.0)?;
        if let Some(i) = self.hidden.iter().position(|&h| h == 0) {
            return Err(Error::invalid(
                format!("hidden[{i}]"),
                0,
                "must be at least 1",
            ));
        }
        Ok(())
    }
}

/// What one update logs.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct IterationLog {
    /// Update index, from 0.
    pub iteration: usize,
    /// Environment steps taken so far, this batch included.
    pub env_steps: usize,
    /// Mean undiscounted return of the batch's episodes.
    pub mean_return: f64,
    /// Mean episode length of the batch.
    pub mean_length: f64,
    /// `‖ĝ‖₂` of the policy-gradient estimate.
    pub grad_norm: f64,
    /// Mean policy entropy over the batch's states.
    pub entropy: f64,
    /// Seconds since training started.
    pub wall_s: f64,
}

/// A finished run: the trained policy and one log row per update.
#[derive(Debug, Clone)]
pub struct ReinforceRun {
    /// The final policy.
    pub policy: MlpPolicy,
    /// One row per update.
    pub logs: Vec<IterationLog>,
    /// The configuration that produced it.
    pub config: ReinforceConfig,
}

// ANCHOR: reinforce_gradient
/// The vanilla REINFORCE estimate `ĝ = (1/N) Σ_i Σ_t ∇_θ log π_θ(a_{i,t}|s_{i,t}) · R(τ_i)`:
/// every step of trajectory `i` is weighted by that trajectory's whole return.
pub fn reinforce_gradient(policy: &MlpPolicy, batch: &EpisodeBatch, gamma: f64) -> DVector<f64> {
    let n = batch.n_episodes() as f64;
    let weights: Vec<f64> = batch
        .trajectories
        .iter()
        .flat_map(|traj| {
            let ret = traj.discounted_return(gamma);
            std::iter::repeat_n(ret / n, traj.len())
        })
        .collect();
    policy.grad_weighted_log_prob(&batch.obs_matrix(), &batch.actions(), &weights)
}
// ANCHOR_END: reinforce_gradient

/// Mean entropy of `π(·|s)` over the batch's states.
pub fn mean_entropy(policy: &MlpPolicy, batch: &EpisodeBatch) -> f64 {
    let dists = policy.dists(&batch.obs_matrix());
    dists.iter().map(|d| d.entropy()).sum::<f64>() / dists.len().max(1) as f64
}

/// Trains a fresh policy on `config.env`, calling `on_iteration` after every update.
pub fn train(
    config: &ReinforceConfig,
    on_iteration: &mut dyn FnMut(&IterationLog),
) -> Result<ReinforceRun> {
    config.validate()?;
    let mut env = env::make(&config.env)?;
    train_on(env.as_mut(), config, on_iteration)
}

// ANCHOR: train
/// The REINFORCE loop on a given env (its name in `config` is not used).
pub fn train_on(
    env: &mut dyn Env,
    config: &ReinforceConfig,
    on_iteration: &mut dyn FnMut(&IterationLog),
) -> Result<ReinforceRun> {
    config.validate()?;
    let start = Instant::now();
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(config.seed);
    let mut policy = MlpPolicy::for_spaces(
        &env.observation_space(),
        &env.action_space(),
        &config.hidden,
        Activation::Tanh,
        &mut rng,
    )?;
    let mut theta = policy.params();
    let mut adam = Adam::new(theta.len(), config.learning_rate, config.adam_eps)?;
    env.reset(Some(config.seed)); // seeds the env's own stream; episodes continue it
    let mut logs = Vec::new();
    let mut env_steps = 0;

    for iteration in 0..config.iterations {
        // 1. Sample N trajectories τ_i ~ π_θ.
        let batch = collect_episodes(env, &policy, config.episodes_per_batch, &mut rng)?;
        env_steps += batch.n_steps();

        // 2. Estimate ∇J(θ) by the log-derivative trick.
        let grad = reinforce_gradient(&policy, &batch, config.gamma);
        let grad_norm = grad.norm();
        if !grad_norm.is_finite() {
            return Err(Error::NonFinite {
                quantity: "policy gradient".to_string(),
                iteration,
            });
        }

        // 3. Ascend: θ ← θ + α ĝ (Adam minimizes, so it is handed −ĝ).
        let entropy = mean_entropy(&policy, &batch);
        adam.step(&mut theta, &(-grad));
        policy.set_params(&theta)?;

        let returns = batch.episode_returns();
        let log = IterationLog {
            iteration,
            env_steps,
            mean_return: returns.iter().sum::<f64>() / returns.len() as f64,
            mean_length: batch.n_steps() as f64 / batch.n_episodes() as f64,
            grad_norm,
            entropy,
            wall_s: start.elapsed().as_secs_f64(),
        };
        on_iteration(&log);
        logs.push(log);
        if config
            .max_env_steps
            .is_some_and(|budget| env_steps >= budget)
        {
            break;
        }
    }
    Ok(ReinforceRun {
        policy,
        logs,
        config: config.clone(),
    })
}
// ANCHOR_END: train
