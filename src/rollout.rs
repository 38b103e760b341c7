//! Playing whole episodes with an actor and storing what happened: the one episode loop and the
//! one episode storage of the library.
//!
//! A [`Trajectory`] is one episode `τ = (s₀, a₀, r₀, s₁, …, s_T)`; [`run_episode`] plays one with
//! any [`Actor`] (a policy sampled for training, its most likely action for evaluation, a random
//! or hand-written controller). Everything that plays whole episodes goes through it:
//!
//! | caller | actor | what it keeps of the trajectories |
//! |---|---|---|
//! | [`collect_episodes`] (REINFORCE, NPG, TRPO) | `a ~ π_θ(·\|s)` | an [`EpisodeBatch`] |
//! | [`evaluate`], [`evaluate_normalized`] | sampled or most likely, on normalized inputs | an [`Evaluation`] |
//! | `mbrl::env_model::record_transitions` (Dyna's real data) | `a ~ π_θ(·\|s)` | its `Transitions` |
//! | chapter 5's imagined rollouts, the robots' random reacher | a policy in a model env, uniform actions | observations, final states |
//!
//! PPO stores its samples differently, in [`crate::pg::ppo::RolloutBuffer`]: fixed-length segments
//! of `num_steps` steps from `num_envs` envs stepped together, cut across episode boundaries
//! (an episode that ends inside a segment restarts at once, and one still running at its end is
//! bootstrapped from `V`). A trajectory here is the other shape of the same data — one whole
//! episode from its reset to its end — which is what Monte-Carlo returns and per-episode
//! statistics need.

use nalgebra::DMatrix;
use rand::Rng;

use crate::env::{Action, Env};
use crate::error::Result;
use crate::policy::MlpPolicy;
use crate::stats;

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
    /// The env's internal states ([`Env::state`]) `x_0 … x_T`, before every step and after the
    /// last one (`T + 1` entries), when the episode was played with [`States::Record`]; empty
    /// otherwise. They are what rendering, task measures (a reacher's final distance) and
    /// restarting a simulator at a visited state need.
    pub states: Vec<Vec<f64>>,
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

    /// The undiscounted return `Σ_t r_t`, summed in step order (as a running total while
    /// acting would be): what evaluations and real-data logs report.
    pub fn total_reward(&self) -> f64 {
        self.rewards.iter().fold(0.0, |total, r| total + r)
    }

    /// The observations after each step, `s_1 … s_T` (the last is [`Trajectory::final_obs`]).
    pub fn next_obs(&self) -> impl Iterator<Item = &[f64]> + '_ {
        self.obs
            .iter()
            .skip(1)
            .chain(std::iter::once(&self.final_obs))
            .take(self.len())
            .map(Vec::as_slice)
    }

    /// The env's internal state after the last step, if states were recorded.
    pub fn final_state(&self) -> Option<&[f64]> {
        self.states.last().map(Vec::as_slice)
    }
}

// ANCHOR: discounted_return
/// The discounted return `R(τ) = Σ_{t=0}^{T−1} γᵗ r_t`, summed backwards (Horner's scheme) so
/// that each reward is multiplied once: `R = r₀ + γ(r₁ + γ(r₂ + …))`.
pub fn discounted_return(rewards: &[f64], gamma: f64) -> f64 {
    rewards.iter().rev().fold(0.0, |acc, r| r + gamma * acc)
}
// ANCHOR_END: discounted_return

/// What chooses the actions of an episode: `a_t` from the observation `s_t`, with
/// `log π(a_t|s_t)` (the log-density of the action under the actor's own distribution; 0 where
/// an actor has none that matters).
///
/// Any closure `FnMut(&[f64]) -> (Action, f64)` is an actor; [`PolicyActor`] is an
/// [`MlpPolicy`] sampled, or its most likely action.
pub trait Actor {
    /// The action for observation `obs`, and its log-probability.
    fn act(&mut self, obs: &[f64]) -> (Action, f64);
}

impl<F: FnMut(&[f64]) -> (Action, f64)> Actor for F {
    fn act(&mut self, obs: &[f64]) -> (Action, f64) {
        self(obs)
    }
}

/// An [`MlpPolicy`] acting: `a ~ π_θ(·|s)` drawn from `rng`, or with
/// [`PolicyActor::deterministic`] the most likely action (the mean of a Gaussian, the argmax of
/// a softmax), optionally on observations rewritten by a normalizer first.
pub struct PolicyActor<'a, R: Rng + ?Sized> {
    policy: &'a MlpPolicy,
    rng: &'a mut R,
    deterministic: bool,
    normalize: Option<Normalize<'a>>,
    seen: Vec<f64>,
}

/// An in-place rewrite of the observation before the policy sees it.
type Normalize<'a> = &'a dyn Fn(&mut [f64]);

impl<'a, R: Rng + ?Sized> PolicyActor<'a, R> {
    /// `a ~ π_θ(·|s)`, one draw from `rng` per step (the same draws as [`MlpPolicy::act`]).
    pub fn new(policy: &'a MlpPolicy, rng: &'a mut R) -> Self {
        PolicyActor {
            policy,
            rng,
            deterministic: false,
            normalize: None,
            seen: Vec::new(),
        }
    }

    /// With `true`, the most likely action instead of a sample (`rng` is then not drawn from).
    pub fn deterministic(mut self, deterministic: bool) -> Self {
        self.deterministic = deterministic;
        self
    }

    /// Feeds the policy `normalize(s)` instead of `s` (PPO's frozen observation normalizer); the
    /// env's observation itself is left as it is.
    pub fn normalized(mut self, normalize: &'a dyn Fn(&mut [f64])) -> Self {
        self.normalize = Some(normalize);
        self
    }
}

impl<R: Rng + ?Sized> Actor for PolicyActor<'_, R> {
    fn act(&mut self, obs: &[f64]) -> (Action, f64) {
        let dist = match self.normalize {
            Some(normalize) => {
                self.seen.clear();
                self.seen.extend_from_slice(obs);
                normalize(&mut self.seen);
                self.policy.dist(&self.seen)
            }
            None => self.policy.dist(obs),
        };
        let action = if self.deterministic {
            dist.mode()
        } else {
            dist.sample(self.rng)
        };
        let log_prob = dist.log_prob(&action);
        (action, log_prob)
    }
}

/// Whether [`run_episode`] also keeps the env's internal state at every step
/// ([`Trajectory::states`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum States {
    /// Observations, actions and rewards only.
    Skip,
    /// Also `x_0 … x_T` from [`Env::state`].
    Record,
}

// ANCHOR: run_episode
/// Plays one episode: `reset(seed)`, then `a_t` from `actor` at every step until the episode
/// terminates or is truncated, storing every step in a [`Trajectory`].
///
/// The env must wrap a time limit (or reach a terminal state with probability one), as every env
/// from [`crate::env::make`] does.
pub fn run_episode(
    env: &mut dyn Env,
    seed: Option<u64>,
    actor: &mut dyn Actor,
    states: States,
) -> Result<Trajectory> {
    let mut traj = Trajectory::default();
    let record = states == States::Record;
    let mut obs = env.reset(seed);
    let mut next = vec![0.0; obs.len()];
    loop {
        if record {
            traj.states.push(env.state());
        }
        let (action, log_prob) = actor.act(&obs);
        let out = env.step_into(&action, &mut next)?;
        traj.obs.push(std::mem::replace(&mut obs, next.clone()));
        traj.actions.push(action);
        traj.rewards.push(out.reward);
        traj.log_probs.push(log_prob);
        if out.done() {
            if record {
                traj.states.push(env.state());
            }
            traj.terminated = out.terminated;
            traj.truncated = out.truncated;
            traj.final_obs = obs;
            return Ok(traj);
        }
    }
}
// ANCHOR_END: run_episode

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

/// Plays one episode with actions `a_t ~ π(·|s_t)` drawn from `rng` ([`run_episode`] with a
/// sampling [`PolicyActor`]).
pub fn play_episode<R: Rng + ?Sized>(
    env: &mut dyn Env,
    policy: &MlpPolicy,
    seed: Option<u64>,
    rng: &mut R,
) -> Result<Trajectory> {
    run_episode(env, seed, &mut PolicyActor::new(policy, rng), States::Skip)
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
    /// The measures of played episodes: each one's [`Trajectory::total_reward`] and length, the
    /// first one's states and each one's final state (empty where states were not recorded).
    pub fn from_trajectories(trajectories: &[Trajectory]) -> Evaluation {
        Evaluation {
            returns: trajectories.iter().map(Trajectory::total_reward).collect(),
            lengths: trajectories.iter().map(Trajectory::len).collect(),
            first_episode_states: trajectories
                .first()
                .map(|t| t.states.clone())
                .unwrap_or_default(),
            final_states: trajectories
                .iter()
                .map(|t| t.final_state().unwrap_or_default().to_vec())
                .collect(),
        }
    }

    /// Mean return `Σ_i R_i / n` (0 for no episode).
    pub fn mean_return(&self) -> f64 {
        stats::mean_opt(&self.returns).unwrap_or(0.0)
    }

    /// Sample standard deviation of the return, `√(Σ_i (R_i − R̄)² / (n − 1))` (0 for fewer than
    /// two episodes).
    pub fn std_return(&self) -> f64 {
        if self.returns.len() < 2 {
            0.0
        } else {
            stats::std_sample(&self.returns)
        }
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
    evaluate_actor(
        env,
        &mut PolicyActor::new(policy, rng).deterministic(deterministic),
        episodes,
        seed,
    )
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
    let mut actor = PolicyActor::new(policy, rng)
        .deterministic(deterministic)
        .normalized(normalize);
    evaluate_actor(env, &mut actor, episodes, seed)
}

/// Plays `episodes` episodes with any actor, episode `i` from `reset(seed + i)` with its states
/// recorded, and measures them ([`Evaluation::from_trajectories`]).
pub fn evaluate_actor(
    env: &mut dyn Env,
    actor: &mut dyn Actor,
    episodes: usize,
    seed: u64,
) -> Result<Evaluation> {
    let trajectories = (0..episodes)
        .map(|i| {
            run_episode(
                env,
                Some(seed.wrapping_add(i as u64)),
                actor,
                States::Record,
            )
        })
        .collect::<Result<Vec<_>>>()?;
    Ok(Evaluation::from_trajectories(&trajectories))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::make;
    use crate::nn::Activation;

    #[test]
    fn a_policy_actor_draws_what_the_policy_draws() {
        let mut env = make("cartpole").unwrap();
        let mut init = crate::seeded(3);
        let space = (env.observation_space(), env.action_space());
        let policy =
            MlpPolicy::for_spaces(&space.0, &space.1, &[8], Activation::Tanh, &mut init).unwrap();
        let (mut a, mut b) = (crate::seeded(9), crate::seeded(9));
        let by_actor = play_episode(env.as_mut(), &policy, Some(4), &mut a).unwrap();
        let mut obs = env.reset(Some(4));
        let mut by_hand = Trajectory::default();
        loop {
            let (action, log_prob) = policy.act(&obs, &mut b);
            let step = env.step(&action).unwrap();
            by_hand.obs.push(std::mem::replace(&mut obs, step.obs));
            by_hand.actions.push(action);
            by_hand.rewards.push(step.reward);
            by_hand.log_probs.push(log_prob);
            if step.terminated || step.truncated {
                (by_hand.terminated, by_hand.truncated) = (step.terminated, step.truncated);
                by_hand.final_obs = obs;
                break;
            }
        }
        assert_eq!(by_actor, by_hand);
    }

    #[test]
    fn recorded_states_bracket_every_step() {
        let mut env = make("pendulum").unwrap();
        let mut push_right = |_: &[f64]| (Action::Continuous(vec![2.0]), 0.0);
        let traj = run_episode(env.as_mut(), Some(1), &mut push_right, States::Record).unwrap();
        assert_eq!((traj.len(), traj.states.len()), (200, 201));
        assert!(traj.truncated && !traj.terminated);
        assert_eq!(traj.final_state(), Some(env.state().as_slice()));
        let next: Vec<&[f64]> = traj.next_obs().collect();
        assert_eq!(next.len(), traj.len());
        assert_eq!(
            next[..199],
            traj.obs[1..].iter().map(Vec::as_slice).collect::<Vec<_>>()[..]
        );
        assert_eq!(next[199], traj.final_obs.as_slice());
        let eval = Evaluation::from_trajectories(std::slice::from_ref(&traj));
        assert_eq!(eval.first_episode_states, traj.states);
        assert_eq!(
            eval.returns,
            vec![traj.rewards.iter().fold(0.0, |a, r| a + r)]
        );
        assert_eq!(
            (eval.mean_return(), eval.std_return()),
            (eval.returns[0], 0.0)
        );
    }
}
