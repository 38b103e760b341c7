//! Finite MDPs with explicit dynamics.
//!
//! A [`FiniteMdp`] holds the tables `P(s'|s,a)`, `R(s,a)`, `ν` and `γ`. It is both the input of
//! the exact solvers in [`crate::exact`] (policy evaluation by a linear solve, value iteration,
//! discounted visitation) and a steppable [`crate::env::Env`], so a sampled algorithm can be
//! checked against the exact answer on the same MDP. MDPs load from JSON (schema on
//! [`FiniteMdp`]) or are drawn at random with [`FiniteMdp::random`]. [`Featurized`] shows a finite
//! MDP to a policy through a feature table, e.g. one-hot, or the short corridor's one constant
//! feature ([`short_corridor`]).

mod features;
mod finite_mdp;

pub use features::{short_corridor, short_corridor_value, Featurized, SHORT_CORRIDOR_MAX_STEPS};
pub use finite_mdp::{FiniteMdp, FiniteMdpSpec};
