//! Trajectories sampled from an env by a policy, and the returns computed from them.
//!
//! A [`Trajectory`] is one episode `τ = (s₀, a₀, r₀, s₁, …, s_T)`; an [`EpisodeBatch`] is the
//! `N` trajectories one policy-gradient update averages over.

use nalgebra::DMatrix;
use rand::Rng;

use crate::env::{Action, Env};
use crate::error::Result;
use crate::policy::MlpPolicy;

/// One episode.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Trajectory {
    /// Observations `s_0 … s_{T−1}` (the one before each action).
    pub obs: Vec<Vec<f64>>,
    /// Actions `a_0 … a_{T−1}`.
    pub actions: Vec<Action>,
    /// Rewards `r_0 … r_{T−1}`.
    pub rewards: Vec<f64>,
    /// `log π_old(a_t|s_t)` when the action was drawn.
    pub log_probs: Vec<f64>,
    /// The observation after the last step.
    pub final_obs: Vec<f64>,
    /// The episode ended in a terminal state.
    pub terminated: bool,
    /// The episode was cut by the time limit.
    pub truncated: bool,
}

impl Trajectory {
    /// Number of steps `T`.
    pub fn len(&self) -> usize {
        self.rewards.len()
    }

    /// True for an episode with no steps.
    pub fn is_empty(&self) -> bool {
        self.rewards.is_empty()
    }

    /// The trajectory's return `R(τ) = Σ_t γᵗ r_t`.
    pub fn discounted_return(&self, gamma: f64) -> f64 {
        discounted_return(&self.rewards, gamma)
    }
}

// ANCHOR: discounted_return
/// The discounted return `R(τ) = Σ_{t=0}^{T−1} γᵗ r_t`, summed backwards (Horner's scheme) so
/// that each reward is multiplied once: `R = r₀ + γ(r₁ + γ(r₂ + …))`.
pub fn discounted_return(rewards: &[f64], gamma: f64) -> f64 {
    rewards.iter().rev().fold(0.0, |acc, r| r + gamma * acc)
}
// ANCHOR_END: discounted_return

/// A batch of `N` complete episodes drawn with the same policy.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct EpisodeBatch {
    /// The episodes, in the order they were played.
    pub trajectories: Vec<Trajectory>,
}

impl EpisodeBatch {
    /// Total steps `Σ_i T_i`.
    pub fn n_steps(&self) -> usize {
        self.trajectories.iter().map(Trajectory::len).sum()
    }

    /// Number of episodes `N`.
    pub fn n_episodes(&self) -> usize {
        self.trajectories.len()
    }

    /// Undiscounted episode returns.
    pub fn episode_returns(&self) -> Vec<f64> {
        self.trajectories
            .iter()
            .map(|t| t.discounted_return(1.0))
            .collect()
    }

    /// All observations as a matrix, one column per step, episode after episode.
    pub fn obs_matrix(&self) -> DMatrix<f64> {
        let dim = self
            .trajectories
            .iter()
            .find_map(|t| t.obs.first().map(Vec::len))
            .unwrap_or(0);
        let flat: Vec<f64> = self
            .trajectories
            .iter()
            .flat_map(|t| t.obs.iter().flatten().copied())
            .collect();
        DMatrix::from_vec(dim, flat.len() / dim.max(1), flat)
    }

    /// All actions, in the column order of [`EpisodeBatch::obs_matrix`].
    pub fn actions(&self) -> Vec<Action> {
        self.trajectories
            .iter()
            .flat_map(|t| t.actions.iter().cloned())
            .collect()
    }
}

/// Plays one episode: `reset(seed)`, then actions `a_t ~ π(·|s_t)` until the episode terminates or
/// is truncated.
///
/// The env must wrap a time limit (or reach a terminal state with probability one), as every env
/// from [`crate::env::make`] does.
pub fn play_episode<R: Rng + ?Sized>(
    env: &mut dyn Env,
    policy: &MlpPolicy,
    seed: Option<u64>,
    rng: &mut R,
) -> Result<Trajectory> {
    let mut traj = Trajectory::default();
    let mut obs = env.reset(seed);
    let mut next = vec![0.0; obs.len()];
    loop {
        let (action, log_prob) = policy.act(&obs, rng);
        let out = env.step_into(&action, &mut next)?;
        traj.obs.push(std::mem::replace(&mut obs, next.clone()));
        traj.actions.push(action);
        traj.rewards.push(out.reward);
        traj.log_probs.push(log_prob);
        if out.done() {
            traj.terminated = out.terminated;
            traj.truncated = out.truncated;
            traj.final_obs = obs;
            return Ok(traj);
        }
    }
}

/// Samples `n_episodes` episodes with `policy`. Episode `i` starts from `reset(seed_i)` with
/// `seed_i` drawn from `episode_seeds`, so a run is fixed by its two streams alone and can be
/// checkpointed between batches without saving the env's internals.
pub fn collect_episodes<S: Rng + ?Sized, R: Rng + ?Sized>(
    env: &mut dyn Env,
    policy: &MlpPolicy,
    n_episodes: usize,
    episode_seeds: &mut S,
    rng: &mut R,
) -> Result<EpisodeBatch> {
    let trajectories = (0..n_episodes)
        .map(|_| play_episode(env, policy, Some(episode_seeds.next_u64()), rng))
        .collect::<Result<Vec<_>>>()?;
    Ok(EpisodeBatch { trajectories })
}

/// The first kind of batch entry that is NaN or infinite (`"observation"` or `"reward"`), if any.
pub fn first_non_finite(batch: &EpisodeBatch) -> Option<&'static str> {
    let bad = |v: &f64| !v.is_finite();
    for t in &batch.trajectories {
        if t.obs.iter().flatten().chain(&t.final_obs).any(bad) {
            return Some("observation");
        }
        if t.rewards.iter().any(bad) {
            return Some("reward");
        }
    }
    None
}

/// What [`evaluate`] measures.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Evaluation {
    /// Undiscounted return of each episode.
    pub returns: Vec<f64>,
    /// Length of each episode.
    pub lengths: Vec<usize>,
    /// Internal env states of the first episode (initial state included), for rendering.
    pub first_episode_states: Vec<Vec<f64>>,
    /// Internal env state at the end of each episode (for task measures such as a reacher's
    /// final distance or a hopper's forward progress).
    pub final_states: Vec<Vec<f64>>,
}

impl Evaluation {
    /// Mean return.
    pub fn mean_return(&self) -> f64 {
        self.returns.iter().sum::<f64>() / self.returns.len().max(1) as f64
    }

    /// Sample standard deviation of the return (0 for one episode).
    pub fn std_return(&self) -> f64 {
        let n = self.returns.len();
        if n < 2 {
            return 0.0;
        }
        let m = self.mean_return();
        (self.returns.iter().map(|r| (r - m).powi(2)).sum::<f64>() / (n - 1) as f64).sqrt()
    }
}

/// Plays `episodes` episodes (episode `i` from `reset(seed + i)`), sampling actions from the
/// policy or, with `deterministic`, taking its most likely action.
pub fn evaluate<R: Rng + ?Sized>(
    env: &mut dyn Env,
    policy: &MlpPolicy,
    episodes: usize,
    seed: u64,
    deterministic: bool,
    rng: &mut R,
) -> Result<Evaluation> {
    evaluate_normalized(env, policy, &|_| {}, episodes, seed, deterministic, rng)
}

/// [`evaluate`] for a policy trained on transformed observations (PPO's running observation
/// normalization): `normalize` rewrites each observation in place before the policy sees it.
pub fn evaluate_normalized<R: Rng + ?Sized>(
    env: &mut dyn Env,
    policy: &MlpPolicy,
    normalize: &dyn Fn(&mut [f64]),
    episodes: usize,
    seed: u64,
    deterministic: bool,
    rng: &mut R,
) -> Result<Evaluation> {
    let mut eval = Evaluation {
        returns: Vec::with_capacity(episodes),
        lengths: Vec::with_capacity(episodes),
        first_episode_states: Vec::new(),
        final_states: Vec::with_capacity(episodes),
    };
    let mut seen = Vec::new();
    for i in 0..episodes {
        let mut obs = env.reset(Some(seed.wrapping_add(i as u64)));
        let (mut total, mut length) = (0.0, 0);
        if i == 0 {
            eval.first_episode_states.push(env.state());
        }
        loop {
            seen.clone_from(&obs);
            normalize(&mut seen);
            let dist = policy.dist(&seen);
            let action = if deterministic {
                dist.mode()
            } else {
                dist.sample(rng)
            };
            let out = env.step_into(&action, &mut obs)?;
            total += out.reward;
            length += 1;
            if i == 0 {
                eval.first_episode_states.push(env.state());
            }
            if out.done() {
                break;
            }
        }
        eval.returns.push(total);
        eval.lengths.push(length);
        eval.final_states.push(env.state());
    }
    Ok(eval)
}
