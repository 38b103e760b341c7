//! # rlbook
//!
//! Two robot-learning lectures as runnable Rust. The module tree follows the slides:
//!
//! | lecture section | module |
//! |---|---|
//! | numerics the algorithms share | [`nn`], [`dist`], [`optim`], [`linalg`], [`stats`] |
//! | environments (gymnasium-exact classic control, finite MDPs), replaying gymnasium's recordings | [`mod@env`], [`exact`], [`oracle`] |
//! | policies, rollouts | [`policy`], [`rollout`] |
//! | Lecture 1 — policy gradient: REINFORCE | [`pg::reinforce`] |
//! | Lecture 1 — baselines and reward-to-go (variance reduction), the exact gradient they estimate | [`pg::estimators`], [`pg::exact_gradient`] |
//! | Lecture 1 — natural policy gradient, TRPO | [`pg::npg`], [`pg::trpo`] |
//! | Lecture 1 — GAE, PPO | [`pg::gae`], [`pg::ppo`] |
//! | Lecture 2 — model-based RL: Dyna-Q, Dyna-Q+ (models from counts, planning) | [`mbrl::dyna`] |
//! | Lecture 2 — value-aware model learning: model classes, VAML, IterVAML | [`mbrl::model_class`], [`mbrl::vaml`], [`mbrl::itervaml`] |
//! | Lecture 2 — policy-aware model learning (PAML) on finite MDPs | [`mbrl::paml`] |
//! | Lecture 2 — Dyna with a learned continuous model, distribution mismatch | [`mbrl::env_model`], [`mbrl::dyna_continuous`] |
//! | Lecture 2 — policy-aware model learning on a continuous linear system, REINFORCE planning | [`mbrl::paml_linear`] |
//! | every per-env hyperparameter (rl-zoo style), what the CLI and the figures start from | [`presets`] |
//! | the book's figures, one function each, per chapter | [`experiments`] |
//! | plots, notebook exercises, benchmarks | [`plot`], [`exercises`], [`mod@bench`] |

#![warn(missing_docs)]

pub mod bench;
pub mod checkpoint;
pub mod dist;
pub mod env;
pub mod error;
pub mod exact;
pub mod exercises;
pub mod experiments;
pub mod io;
pub mod linalg;
pub mod mbrl;
pub mod nn;
pub mod optim;
pub mod oracle;
pub mod pg;
pub mod plot;
pub mod policy;
pub mod presets;
pub mod render;
pub mod rollout;
pub mod runlog;
mod simd;
pub mod stats;
pub mod value;

pub use error::{Error, Result};

/// The random number generator every part of rlbook uses (portable, seedable, serializable).
pub type Rng = rand_xoshiro::Xoshiro256PlusPlus;

/// A generator seeded from `seed`: `rlbook::seeded(1)`.
pub fn seeded(seed: u64) -> Rng {
    <Rng as rand::SeedableRng>::seed_from_u64(seed)
}
