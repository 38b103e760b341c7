//! Lecture 2 — model-based RL, in the order of the slides.
//!
//! 1. [`dyna`]: the Dyna architecture on a finite state and action space — act in the real world,
//!    learn a model `P̂, r̂` (maximum likelihood from counts, or Sutton & Barto's last-seen
//!    model), update `Q` from the real sample by TD, then make `p` more TD updates from samples
//!    of the model (planning). Dyna-Q+ adds the exploration bonus `κ√τ` in planning.
//! 2. [`learned_model`], [`dyna_continuous`]: Dyna on a continuous state space — a linear or MLP
//!    model of `[s' − s, r]` fitted by least squares (the Gaussian MLE), imagined episodes from
//!    visited states, and TRPO as the planner; k-step errors measure the distribution mismatch.
//!
//! Value-aware model learning (VAML), iterative VAML and policy-aware model learning (PAML) join
//! this tree in lecture order as they are written.

pub mod dyna;
pub mod dyna_continuous;
pub mod learned_model;
