//! Lecture 1 — policy gradient, in the order of the slides.
//!
//! 1. [`reinforce`]: the Monte-Carlo policy gradient `∇J(θ) ≈ (1/N) Σ_i Σ_t ∇log π_θ(a_t|s_t) R(τ_i)`,
//!    and the loop every method here shares: sample, weight, step;
//! 2. [`estimators`]: the weights — total return, reward-to-go, baselines (variance reduction);
//!    [`exact_gradient`]: the exact `∇J(θ)` on a finite MDP they are measured against;
//! 3. [`npg`]: the natural gradient `θ + α F⁻¹ĝ` (Fisher matrix, Fisher-vector products);
//! 4. [`trpo`]: the importance-sampled surrogate, conjugate gradient, backtracking line search;
//! 5. [`gae`]: generalized advantage estimation, the geometric mixture of k-step advantages
//!    (shared by TRPO's `gae_lambda` and PPO);
//! 6. [`ppo`]: the clipped surrogate, minibatch epochs, and the code-level details.

pub mod estimators;
pub mod exact_gradient;
pub mod gae;
pub mod npg;
pub mod ppo;
pub mod reinforce;
pub mod trpo;
