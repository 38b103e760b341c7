//! Finite MDPs with explicit dynamics.
//!
//! A [`FiniteMdp`] holds the tables `P(s'|s,a)`, `R(s,a)`, `ν` and `γ`. It is both the input of
//! the exact solvers in [`crate::exact`] (policy evaluation by a linear solve, value iteration,
//! discounted visitation) and a steppable [`crate::env::Env`], so a sampled algorithm can be
//! checked against the exact answer on the same MDP. MDPs load from JSON (schema on
//! [`FiniteMdp`]) or are drawn at random with [`FiniteMdp::random`]. [`Featurized`] shows a finite
//! MDP to a policy through a feature table, e.g. one-hot, or the short corridor's one constant
//! feature ([`short_corridor`]). [`GridMaze`] holds Sutton & Barto's Dyna, blocking and shortcut
//! mazes (chapter 5), both as an env and as a [`FiniteMdp`]; [`chain`] is the 20-state chain of
//! chapters 6 and 7.

mod chain;
mod features;
mod finite_mdp;
mod maze;

pub use chain::{chain, chain_features, CHAIN_BLOCKS, CHAIN_FEATURES, CHAIN_GAMMA, CHAIN_STATES};
pub use features::{short_corridor, short_corridor_value, Featurized, SHORT_CORRIDOR_MAX_STEPS};
pub use finite_mdp::{FiniteMdp, FiniteMdpSpec};
pub use maze::{GridMaze, MAZE_ACTIONS};

/// The state index in `state`, which must be `[s]` with `s` an integer in `0..n` for which
/// `allowed(s)` holds; otherwise an error saying so (`what` describes the allowed states).
fn state_index(
    state: &[f64],
    n: usize,
    allowed: impl Fn(usize) -> bool,
    what: &str,
) -> crate::Result<usize> {
    let space = crate::env::Space::Discrete { n };
    if space.contains(state) && allowed(state[0] as usize) {
        Ok(state[0] as usize)
    } else {
        Err(crate::Error::invalid(
            "state",
            format!("{state:?}"),
            format!("must be [s] with s {what} in 0..{n}"),
        ))
    }
}
