//! Dyna-Q and Dyna-Q+ on a finite state and action space — the lecture's "Dyna Architecture:
//! Finite State/Action Space" box, which is Sutton & Barto's Tabular Dyna-Q (§8.2).
//!
//! For each real time step `t`:
//!
//! 1. **act**: `A_t ~ π(·|X_t)`, ε-greedy in `Q` (ties broken at random); receive
//!    `X'_t ~ P*(·|X_t, A_t)` and `R_t` from the real world;
//! 2. **learn the model**: the maximum-likelihood estimate from counts
//!    `P̂(x'|x,a) = #{X'_i = x', X_i = x, A_i = a} / #{X_i = x, A_i = a}` and the mean reward
//!    `r̂(x,a)` ([`MleModel`]), or Sutton & Barto's deterministic model that remembers the last
//!    outcome ([`LastSeenModel`]);
//! 3. **TD update from the real sample**:
//!    `Q(X_t,A_t) ← Q(X_t,A_t) + α (R_t + γ max_a' Q(X'_t,a') − Q(X_t,A_t))`;
//! 4. **plan**, `p` times: draw `X̃ ~ ν̃` (a state visited before) and `Ã` (an action tried there
//!    before), `X̃' ~ P̂(·|X̃,Ã)`, `r̃ = r̂(X̃,Ã)`, and make the same TD update on `(X̃, Ã, r̃, X̃')`.
//!
//! The lecture writes the TD target with the policy's expectation `Σ_a' π(a'|X') Q(X',a')`; with
//! `π` greedy in `Q` that is the `max` of Q-learning, which Tabular Dyna-Q uses.
//!
//! **Dyna-Q+** (S&B §8.3) adds the exploration bonus `r̃ + κ√τ` in planning, `τ` the number of real
//! steps since `Ã` was last tried in `X̃`, and lets planning pick actions never tried in `X̃`,
//! which the model takes to lead back to `X̃` with reward 0 (S&B's footnote).
//!
//! Acting and planning draw from separate random streams, so the number of planning steps `p`
//! does not change the real trajectory's randomness: while every reward is 0 and `Q` is all zero,
//! planning leaves `Q` at zero and every `p` takes the same real steps.
//!
//! The pieces: [`model`] holds the learned tabular models, [`config`] the settings and what a
//! run logs, [`agent`] the agent — acting, the TD update, the real step and planning.

use nalgebra::DMatrix;

use crate::error::Result;

pub mod agent;
pub mod config;
pub mod model;

pub use agent::DynaQ;
pub use config::{DynaConfig, EpisodeLog, Transition};
pub use model::{LastSeenModel, MleModel, ModelKind, Outcome, TabularModel};

/// A finished [`train`] run.
pub struct DynaRun {
    /// The configuration.
    pub config: DynaConfig,
    /// One entry per episode.
    pub logs: Vec<EpisodeLog>,
    /// The final action values.
    pub q: DMatrix<f64>,
}

/// Trains a fresh agent on `config.env` for `config.episodes` episodes, calling `on_episode`
/// after each.
pub fn train(config: &DynaConfig, on_episode: &mut dyn FnMut(&EpisodeLog)) -> Result<DynaRun> {
    config.validate()?;
    let mut env = crate::env::make(&config.env)?;
    let mut agent = DynaQ::for_env(config, env.as_ref())?;
    for _ in 0..config.episodes {
        on_episode(&agent.episode(env.as_mut())?);
    }
    Ok(agent.into_run())
}
