//! # rlbook
//!
//! Two robot-learning lectures as runnable Rust. The module tree follows the slides:
//!
//! | lecture section | module |
//! |---|---|
//! | numerics the algorithms share | [`nn`], [`dist`], [`optim`], [`linalg`] |
//! | environments (gymnasium-exact classic control, finite MDPs) | [`env`], [`exact`] |
//! | policies, rollouts | [`policy`], [`rollout`] |
//! | Lecture 1 — policy gradient: REINFORCE | [`pg::reinforce`] |
//! | plots, notebook exercises | [`plot`], [`exercises`] |
//!
//! Later chapters (baselines, NPG, TRPO, GAE, PPO, Dyna, VAML, IterVAML, PAML) join this tree in
//! lecture order as they are written.

pub mod checkpoint;
pub mod dist;
pub mod env;
pub mod error;
pub mod exact;
pub mod exercises;
pub mod experiments;
pub mod io;
pub mod linalg;
pub mod nn;
pub mod optim;
pub mod pg;
pub mod plot;
pub mod policy;
pub mod render;
pub mod replay;
pub mod rollout;
pub mod runlog;
pub mod value;

pub use error::{Error, Result};
