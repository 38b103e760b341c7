//! Lecture 2 — model-based RL, in the order of the slides.
//!
//! 1. [`dyna`]: the Dyna architecture on a finite state and action space — act in the real world,
//!    learn a model `P̂, r̂` (maximum likelihood from counts, or Sutton & Barto's last-seen
//!    model), update `Q` from the real sample by TD, then make `p` more TD updates from samples
//!    of the model (planning). Dyna-Q+ adds the exploration bonus `κ√τ` in planning.
//! 2. [`env_model`], [`dyna_continuous`]: Dyna on a continuous state space — a linear or MLP
//!    model of `[s' − s, r]` fitted by least squares (the Gaussian MLE), imagined episodes from
//!    visited states, and TRPO as the planner; k-step errors measure the distribution mismatch.
//! 3. [`model_class`]: model classes — tabular, state aggregation (misspecified) and Gaussian with a
//!    mean linear in features — each fitted by maximum likelihood and by value-aware losses.
//! 4. [`vaml`]: VAML, `min_P̂ (1/n) Σ_i sup_{V ∈ F} |V(X'_i) − (P̂V)(X_i,A_i)|²`, with the inner
//!    supremum in closed form for a linear `F`.
//! 5. [`itervaml`]: IterVAML, approximate value iteration with a model fitted for each `V_k`.
//! 6. [`paml`]: policy-aware model learning on finite MDPs, `min_w ‖∇J_P(π) − ∇J_P̂w(π)‖²`
//!    over softmax-parameterized block models, with the loss's analytic gradient.
//! 7. [`paml_linear`]: PAML on a continuous linear system, both gradients REINFORCE estimates
//!    and the model's differentiated through reparameterized rollouts; REINFORCE plans in it.

pub mod dyna;
pub mod dyna_continuous;
pub mod env_model;
pub mod itervaml;
pub mod model_class;
pub mod paml;
pub mod paml_linear;
pub mod vaml;
