//! The data a continuous model is fitted on: real transitions `(s, a, r, s')`, recorded by
//! playing episodes through the one episode loop ([`crate::rollout::run_episode`]).

use nalgebra::DMatrix;

use crate::env::{Action, Env, Space};
use crate::error::{Error, Result};
use crate::policy::MlpPolicy;
use crate::rollout::{run_episode, PolicyActor, States, Trajectory};
use crate::Rng;

// ANCHOR: transitions
/// Real transitions `(s, a, r, s')`, with the true env's internal state at `s` (which only the
/// "perfect model" uses, to restart the simulator there).
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Transitions {
    /// Observations `s`.
    pub obs: Vec<Vec<f64>>,
    /// Actions `a`, clipped into the action box (what the env applied).
    pub actions: Vec<Vec<f64>>,
    /// Rewards `r`.
    pub rewards: Vec<f64>,
    /// Next observations `s'`.
    pub next_obs: Vec<Vec<f64>>,
    /// The env's internal state at `s` ([`Env::state`]).
    pub states: Vec<Vec<f64>>,
}
// ANCHOR_END: transitions

impl Transitions {
    /// Number of transitions.
    pub fn len(&self) -> usize {
        self.rewards.len()
    }

    /// True if there are none.
    pub fn is_empty(&self) -> bool {
        self.rewards.is_empty()
    }

    /// Appends one transition.
    pub fn push(&mut self, obs: &[f64], action: &[f64], reward: f64, next: &[f64], state: &[f64]) {
        self.obs.push(obs.to_vec());
        self.actions.push(action.to_vec());
        self.rewards.push(reward);
        self.next_obs.push(next.to_vec());
        self.states.push(state.to_vec());
    }

    /// Appends every transition of `other`.
    pub fn extend(&mut self, other: &Transitions) {
        self.obs.extend_from_slice(&other.obs);
        self.actions.extend_from_slice(&other.actions);
        self.rewards.extend_from_slice(&other.rewards);
        self.next_obs.extend_from_slice(&other.next_obs);
        self.states.extend_from_slice(&other.states);
    }

    /// Appends every step of a trajectory played with [`States::Record`]: `(s_t, a_t, r_t,
    /// s_{t+1})` with the action clipped into `space` and the env's state `x_t` at `s_t`.
    pub fn push_episode(&mut self, episode: &Trajectory, space: &Space) -> Result<()> {
        if episode.states.len() != episode.len() + 1 {
            return Err(Error::invalid(
                "trajectory states",
                format!(
                    "{} states for {} steps",
                    episode.states.len(),
                    episode.len()
                ),
                "must hold one state per step and the final one (play it with States::Record)",
            ));
        }
        for (t, next) in episode.next_obs().enumerate() {
            let action = clipped_action(&episode.actions[t], space);
            let (obs, reward, state) = (&episode.obs[t], episode.rewards[t], &episode.states[t]);
            self.push(obs, &action, reward, next, state);
        }
        Ok(())
    }

    /// The first `n` transitions.
    pub fn head(&self, n: usize) -> Transitions {
        let n = n.min(self.len());
        Transitions {
            obs: self.obs[..n].to_vec(),
            actions: self.actions[..n].to_vec(),
            rewards: self.rewards[..n].to_vec(),
            next_obs: self.next_obs[..n].to_vec(),
            states: self.states[..n].to_vec(),
        }
    }

    /// The transitions at `indices`, in that order.
    pub fn select(&self, indices: &[usize]) -> Transitions {
        let mut out = Transitions::default();
        for &i in indices {
            out.push(
                &self.obs[i],
                &self.actions[i],
                self.rewards[i],
                &self.next_obs[i],
                &self.states[i],
            );
        }
        out
    }

    /// Model inputs `x_i = [s_i, a_i]` as the columns of a matrix.
    pub(super) fn inputs(&self) -> DMatrix<f64> {
        let d = self.obs[0].len() + self.actions[0].len();
        DMatrix::from_fn(d, self.len(), |k, i| {
            let s = &self.obs[i];
            if k < s.len() {
                s[k]
            } else {
                self.actions[i][k - s.len()]
            }
        })
    }

    /// Model targets `y_i = [s'_i − s_i, r_i]` as the columns of a matrix.
    pub(super) fn targets(&self) -> DMatrix<f64> {
        let d = self.obs[0].len();
        DMatrix::from_fn(d + 1, self.len(), |k, i| {
            if k < d {
                self.next_obs[i][k] - self.obs[i][k]
            } else {
                self.rewards[i]
            }
        })
    }
}

/// An action as the env applies it: a continuous action clipped into the box.
pub fn clipped_action(action: &Action, space: &Space) -> Vec<f64> {
    match (action, space) {
        (Action::Continuous(v), Space::Box { low, high }) => v
            .iter()
            .zip(low.iter().zip(high))
            .map(|(x, (lo, hi))| x.clamp(*lo, *hi))
            .collect(),
        (Action::Continuous(v), _) => v.clone(),
        (Action::Discrete(a), _) => vec![*a as f64],
    }
}

/// Plays `episodes` real episodes with `policy` (episode `i` from `reset(seed + i)`, actions
/// `a ~ π(·|s)` drawn from `rng`) and records every transition; returns them with each episode's
/// undiscounted return.
pub fn record_transitions(
    env: &mut dyn Env,
    policy: &MlpPolicy,
    episodes: usize,
    seed: u64,
    rng: &mut Rng,
) -> Result<(Transitions, Vec<f64>)> {
    let mut data = Transitions::default();
    let mut returns = Vec::with_capacity(episodes);
    let space = env.action_space();
    for i in 0..episodes {
        let mut actor = PolicyActor::new(policy, rng);
        let seed = Some(seed.wrapping_add(i as u64));
        let episode = run_episode(env, seed, &mut actor, States::Record)?;
        data.push_episode(&episode, &space)?;
        returns.push(episode.total_reward());
    }
    Ok((data, returns))
}
