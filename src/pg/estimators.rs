//! Lecture 1, recap — the policy-gradient estimators and how they reduce variance.
//!
//! Every estimator here has the same form,
//!
//! ```text
//! ĝ = (1/N) Σ_i Σ_t w_{i,t} ∇_θ log π_θ(a_{i,t} | s_{i,t}),
//! ```
//!
//! and differs only in the weight `w_{i,t}` given to step `t` of trajectory `i` — so one function
//! ([`policy_gradient`]) computes all of them, and [`step_weights`] is where they differ:
//!
//! | [`Estimator`] | weight `w_{i,t}` |
//! |---|---|
//! | `TotalReturn` (vanilla REINFORCE) | `R(τ_i) = Σ_t γᵗ r_t` |
//! | `MeanBaseline` | `R(τ_i) − b`, `b` = mean return of the *other* trajectories |
//! | `OptimalBaseline` | `R(τ_i) − b*`, `b* = E[‖g‖² R] / E[‖g‖²]` with `g = Σ_t ∇log π` |
//! | `RewardToGo` (causality) | `Σ_{t' ≥ t} γ^{t'} r_{t'}` — rewards before `t` dropped |
//! | `TimeBaseline` | reward-to-go minus its mean at the same `t` over the *other* trajectories |
//! | `ValueBaseline` | reward-to-go minus `γᵗ V_φ(s_t)`, `V_φ` fitted on earlier data |
//! | `Advantage` | `G_t − V_φ(s_t)` with `G_t = Σ_{t' ≥ t} γ^{t'−t} r_{t'}` (no `γᵗ`: biased for `γ < 1`) |
//!
//! All of them but `Advantage` are unbiased for `∇J(θ)` of the discounted objective `J = E[Σ_t γᵗ r_t]`:
//! a reward earned before `t` is independent of `a_t` given the past, and a baseline that does not
//! depend on `a_t` (nor, for the batch baselines, on trajectory `i` itself: hence the
//! leave-one-out means) has `E[∇log π(a_t|s_t) b] = b ∇Σ_a π(a|s_t) = 0`. The factor `γᵗ` in the
//! reward-to-go is what the discounted objective asks for; implementations that drop it estimate
//! a slightly different, biased direction.

use nalgebra::DVector;

use crate::error::{Error, Result};
use crate::pg::gae::episode_advantages;
use crate::policy::MlpPolicy;
use crate::rollout::EpisodeBatch;
use crate::value::ValueFunction;

/// Which weight multiplies each score `∇log π(a_t|s_t)`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
pub enum Estimator {
    /// The whole trajectory's return at every step (vanilla REINFORCE).
    #[cfg_attr(feature = "cli", value(name = "total"))]
    TotalReturn,
    /// The return minus the other trajectories' mean return.
    MeanBaseline,
    /// The return minus the variance-minimizing constant `b* = E[‖g‖²R]/E[‖g‖²]`.
    OptimalBaseline,
    /// The discounted rewards from `t` on (causality).
    #[cfg_attr(feature = "cli", value(name = "rtg"))]
    RewardToGo,
    /// Reward-to-go minus the other trajectories' mean reward-to-go at the same `t`.
    #[cfg_attr(feature = "cli", value(name = "rtg-time-baseline"))]
    TimeBaseline,
    /// Reward-to-go minus `γᵗ V_φ(s_t)`, a learned state-value baseline.
    #[cfg_attr(feature = "cli", value(name = "baseline"))]
    ValueBaseline,
    /// The advantage estimate `G_t − V_φ(s_t)` without the factor `γᵗ`: what practical
    /// implementations (TRPO, PPO) weight by. Identical to `ValueBaseline` for `γ = 1`; for
    /// `γ < 1` it stops discounting a step's importance by how late it comes, a bias traded for
    /// equal attention to every step.
    Advantage,
}

impl Estimator {
    /// Every estimator, in the order of the chapter.
    pub const ALL: [Estimator; 7] = [
        Estimator::TotalReturn,
        Estimator::MeanBaseline,
        Estimator::OptimalBaseline,
        Estimator::RewardToGo,
        Estimator::TimeBaseline,
        Estimator::ValueBaseline,
        Estimator::Advantage,
    ];

    /// Short name (CLI and figures).
    pub fn name(self) -> &'static str {
        match self {
            Estimator::TotalReturn => "total",
            Estimator::MeanBaseline => "mean-baseline",
            Estimator::OptimalBaseline => "optimal-baseline",
            Estimator::RewardToGo => "rtg",
            Estimator::TimeBaseline => "rtg-time-baseline",
            Estimator::ValueBaseline => "baseline",
            Estimator::Advantage => "advantage",
        }
    }

    /// True if the weights need a value function.
    pub fn needs_value(self) -> bool {
        matches!(self, Estimator::ValueBaseline | Estimator::Advantage)
    }
}

crate::error::named_choice!(Estimator, "estimator");

// ANCHOR: returns_to_go
/// The tails of the discounted return, `Σ_{t' ≥ t} γ^{t'} r_{t'}` for every `t` (computed
/// backwards: `tail_t = γᵗ r_t + tail_{t+1}`). `tail_0` is the return `R(τ)`.
pub fn discounted_tails(rewards: &[f64], gamma: f64) -> Vec<f64> {
    let mut tails = vec![0.0; rewards.len()];
    let mut acc = 0.0;
    for t in (0..rewards.len()).rev() {
        acc += gamma.powi(t as i32) * rewards[t];
        tails[t] = acc;
    }
    tails
}

/// The reward-to-go `G_t = Σ_{t' ≥ t} γ^{t'−t} r_{t'}` (what a value function is fitted to).
pub fn reward_to_go(rewards: &[f64], gamma: f64) -> Vec<f64> {
    let mut g = vec![0.0; rewards.len()];
    let mut acc = 0.0;
    for t in (0..rewards.len()).rev() {
        acc = rewards[t] + gamma * acc;
        g[t] = acc;
    }
    g
}
// ANCHOR_END: returns_to_go

/// Mean of `values` leaving out entry `i` (0 when nothing is left): a baseline for trajectory
/// `i` that does not depend on trajectory `i`, which keeps the estimator unbiased.
fn leave_one_out_mean(sum: f64, count: usize, own: f64) -> f64 {
    if count > 1 {
        (sum - own) / (count - 1) as f64
    } else {
        0.0
    }
}

// ANCHOR: total_return_weights
/// Vanilla REINFORCE's weights: every step of trajectory `i` gets the whole return `R(τ_i)`.
pub fn total_return_weights(batch: &EpisodeBatch, gamma: f64) -> Vec<f64> {
    batch
        .trajectories
        .iter()
        .flat_map(|traj| std::iter::repeat_n(traj.discounted_return(gamma), traj.len()))
        .collect()
}
// ANCHOR_END: total_return_weights

// ANCHOR: step_weights
/// The weights `w_{i,t}` of every step of the batch, in batch order (trajectory after
/// trajectory).
///
/// `values` are `V_φ(s_t)` for every step (needed by [`Estimator::ValueBaseline`]);
/// `score_sq_norms` are `‖Σ_t ∇log π(a_t|s_t)‖²` per trajectory (needed by
/// [`Estimator::OptimalBaseline`]).
pub fn step_weights(
    estimator: Estimator,
    batch: &EpisodeBatch,
    gamma: f64,
    values: Option<&[f64]>,
    score_sq_norms: Option<&[f64]>,
) -> Result<Vec<f64>> {
    let trajs = &batch.trajectories;
    let n = trajs.len();
    let returns: Vec<f64> = trajs.iter().map(|t| t.discounted_return(gamma)).collect();
    let tails: Vec<Vec<f64>> = trajs
        .iter()
        .map(|t| discounted_tails(&t.rewards, gamma))
        .collect();
    let per_step = |f: &dyn Fn(usize, usize) -> f64| -> Vec<f64> {
        (0..n)
            .flat_map(|i| (0..trajs[i].len()).map(move |t| (i, t)))
            .map(|(i, t)| f(i, t))
            .collect()
    };
    Ok(match estimator {
        Estimator::TotalReturn => total_return_weights(batch, gamma),
        Estimator::MeanBaseline => {
            let sum: f64 = returns.iter().sum();
            per_step(&|i, _| returns[i] - leave_one_out_mean(sum, n, returns[i]))
        }
        Estimator::OptimalBaseline => {
            let norms = score_sq_norms.ok_or_else(|| missing("score_sq_norms", estimator))?;
            let num: f64 = norms.iter().zip(&returns).map(|(g, r)| g * r).sum();
            let den: f64 = norms.iter().sum();
            per_step(&|i, _| {
                let (num_i, den_i) = (num - norms[i] * returns[i], den - norms[i]);
                let b = if n > 1 && den_i > 0.0 {
                    num_i / den_i
                } else {
                    0.0
                };
                returns[i] - b
            })
        }
        // ANCHOR_END: step_weights
        // ANCHOR: step_weights_rtg
        Estimator::RewardToGo => per_step(&|i, t| tails[i][t]),
        Estimator::TimeBaseline => {
            let horizon = trajs.iter().map(|t| t.len()).max().unwrap_or(0);
            let mut sum = vec![0.0; horizon];
            let mut count = vec![0usize; horizon];
            for tail in &tails {
                for (t, v) in tail.iter().enumerate() {
                    sum[t] += v;
                    count[t] += 1;
                }
            }
            per_step(&|i, t| tails[i][t] - leave_one_out_mean(sum[t], count[t], tails[i][t]))
        }
        Estimator::ValueBaseline | Estimator::Advantage => {
            let v = values.ok_or_else(|| missing("values", estimator))?;
            if v.len() != batch.n_steps() {
                return Err(Error::invalid(
                    "values.len()",
                    v.len(),
                    format!("must equal the batch's {} steps", batch.n_steps()),
                ));
            }
            let offsets: Vec<usize> = trajs
                .iter()
                .scan(0, |o, t| {
                    let start = *o;
                    *o += t.len();
                    Some(start)
                })
                .collect();
            if estimator == Estimator::ValueBaseline {
                per_step(&|i, t| tails[i][t] - gamma.powi(t as i32) * v[offsets[i] + t])
            } else {
                // G_t − V(s_t), as the telescoping sum of TD errors: GAE(γ, λ = 1) without a
                // bootstrap (the one advantage routine, shared with TRPO's GAE and PPO).
                let advantages: Vec<Vec<f64>> = trajs
                    .iter()
                    .enumerate()
                    .map(|(i, t)| {
                        let vs = &v[offsets[i]..offsets[i] + t.len()];
                        episode_advantages(&t.rewards, vs, 0.0, gamma, 1.0)
                    })
                    .collect();
                per_step(&|i, t| advantages[i][t])
            }
        }
    })
}
// ANCHOR_END: step_weights_rtg

fn missing(what: &str, estimator: Estimator) -> Error {
    Error::invalid(
        what,
        "missing",
        format!("the {} estimator needs it", estimator.name()),
    )
}

/// The trajectory scores `g_i = Σ_t ∇_θ log π_θ(a_{i,t}|s_{i,t})`, one per trajectory.
pub fn trajectory_scores(policy: &MlpPolicy, batch: &EpisodeBatch) -> Vec<DVector<f64>> {
    batch
        .trajectories
        .iter()
        .map(|t| {
            let single = EpisodeBatch {
                trajectories: vec![t.clone()],
            };
            policy.grad_weighted_log_prob(&single.obs_matrix(), &t.actions, &vec![1.0; t.len()])
        })
        .collect()
}

/// The weights of `estimator` for the batch, computing what it needs: `V_φ(s_t)` from `value`
/// for [`Estimator::ValueBaseline`] (fitted on earlier data, so that it does not depend on this
/// batch), the trajectory scores for [`Estimator::OptimalBaseline`].
pub fn batch_weights(
    estimator: Estimator,
    policy: &MlpPolicy,
    batch: &EpisodeBatch,
    gamma: f64,
    value: Option<&ValueFunction>,
) -> Result<Vec<f64>> {
    let values = match (estimator.needs_value(), value) {
        (true, Some(v)) => Some(v.predict(&batch.obs_matrix())),
        (true, None) => return Err(missing("value function", estimator)),
        (false, _) => None,
    };
    let norms = (estimator == Estimator::OptimalBaseline).then(|| {
        trajectory_scores(policy, batch)
            .iter()
            .map(|g| g.norm_squared())
            .collect::<Vec<f64>>()
    });
    step_weights(estimator, batch, gamma, values.as_deref(), norms.as_deref())
}

// ANCHOR: policy_gradient
/// `ĝ = (1/N) Σ_i Σ_t w_{i,t} ∇_θ log π_θ(a_{i,t}|s_{i,t})` with the weights of `estimator`.
pub fn policy_gradient(
    estimator: Estimator,
    policy: &MlpPolicy,
    batch: &EpisodeBatch,
    gamma: f64,
    value: Option<&ValueFunction>,
) -> Result<DVector<f64>> {
    let weights = batch_weights(estimator, policy, batch, gamma, value)?;
    Ok(gradient_from_weights(policy, batch, &weights))
}
// ANCHOR_END: policy_gradient

// ANCHOR: gradient_from_weights
/// `(1/N) Σ_i Σ_t w_{i,t} ∇_θ log π_θ(a_{i,t}|s_{i,t})` for given step weights (batch order):
/// one backward pass through the policy network for the whole batch.
pub fn gradient_from_weights(
    policy: &MlpPolicy,
    batch: &EpisodeBatch,
    weights: &[f64],
) -> DVector<f64> {
    let n = batch.n_episodes() as f64;
    let scaled: Vec<f64> = weights.iter().map(|w| w / n).collect();
    policy.grad_weighted_log_prob(&batch.obs_matrix(), &batch.actions(), &scaled)
}
// ANCHOR_END: gradient_from_weights
