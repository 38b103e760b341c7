//! Dyna-Q's settings, and what a run reports: each real step and each finished episode.

use super::model::ModelKind;
use crate::error::{check_in_range, Error, Result};

/// Dyna-Q's settings. [`DynaConfig::default`] is Sutton & Barto's Figure 8.2 agent with 5
/// planning steps: `γ = 0.95`, `α = 0.1`, `ε = 0.1`, 50 episodes of the Dyna maze.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct DynaConfig {
    /// Env name for [`crate::env::make`] (used by [`train`](super::train)).
    pub env: String,
    /// Seed of the acting stream; the planning stream and the env's reset seed derive from it.
    pub seed: u64,
    /// Episodes [`train`](super::train) runs.
    pub episodes: usize,
    /// Discount `γ ∈ [0, 1]`.
    pub gamma: f64,
    /// TD step size `α ∈ (0, 1]`.
    pub alpha: f64,
    /// Exploration `ε ∈ [0, 1]` of the ε-greedy policy.
    pub epsilon: f64,
    /// Planning updates `p` per real step (0: plain Q-learning).
    pub planning_steps: usize,
    /// The model learned from real transitions.
    pub model: ModelKind,
    /// Dyna-Q+'s bonus weight `κ ≥ 0` in `r̃ + κ√τ`; 0 is plain Dyna-Q, `κ > 0` also lets
    /// planning try actions never taken in a state.
    pub kappa: f64,
}

impl Default for DynaConfig {
    fn default() -> Self {
        DynaConfig {
            env: "dyna-maze".into(),
            seed: 1,
            episodes: 50,
            gamma: 0.95,
            alpha: 0.1,
            epsilon: 0.1,
            planning_steps: 5,
            model: ModelKind::Mle,
            kappa: 0.0,
        }
    }
}

impl DynaConfig {
    /// Checks every field's range (the env name is checked when it is made).
    pub fn validate(&self) -> Result<()> {
        check_in_range("gamma", self.gamma, 0.0, 1.0)?;
        check_in_range("epsilon", self.epsilon, 0.0, 1.0)?;
        if !(self.alpha > 0.0 && self.alpha <= 1.0) {
            return Err(Error::invalid("alpha", self.alpha, "must be in (0, 1]"));
        }
        if !(self.kappa.is_finite() && self.kappa >= 0.0) {
            return Err(Error::invalid(
                "kappa",
                self.kappa,
                "must be a finite number ≥ 0",
            ));
        }
        crate::error::check_at_least("episodes", self.episodes, 1)
    }

    /// The algorithm's name: `dyna-q`, or `dyna-q+` when `κ > 0`.
    pub fn algorithm(&self) -> &'static str {
        if self.kappa > 0.0 {
            "dyna-q+"
        } else {
            "dyna-q"
        }
    }
}

/// One real step, as [`DynaQ::step`](super::DynaQ::step) took it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Transition {
    /// `X_t`.
    pub state: usize,
    /// `A_t`.
    pub action: usize,
    /// `R_t`.
    pub reward: f64,
    /// `X'_t`.
    pub next: usize,
    /// The episode ended in a terminal state.
    pub terminated: bool,
    /// The episode was cut by a time limit.
    pub truncated: bool,
}

/// One finished episode.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct EpisodeLog {
    /// Episode index, from 0.
    pub episode: usize,
    /// Real steps taken so far, all episodes.
    pub env_steps: usize,
    /// The episode's (undiscounted) return.
    #[serde(rename = "return")]
    pub episode_return: f64,
    /// The episode's length in steps.
    pub length: usize,
}
