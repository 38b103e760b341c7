//! Lecture 1 — policy gradient, in the order of the slides.
//!
//! 1. [`reinforce`]: the Monte-Carlo policy gradient `∇J(θ) ≈ (1/N) Σ_i Σ_t ∇log π_θ(a_t|s_t) R(τ_i)`,
//!    and the loop every method here shares: sample, weight, step;
//! 2. [`estimators`]: the weights — total return, reward-to-go, baselines (variance reduction);
//! 3. [`npg`]: the natural gradient `θ + α F⁻¹ĝ` (Fisher matrix, Fisher-vector products);
//! 4. [`trpo`]: the importance-sampled surrogate, conjugate gradient, backtracking line search.
//!
//! GAE and PPO follow in a later chapter.

pub mod estimators;
pub mod gae;
pub mod npg;
pub mod ppo;
pub mod reinforce;
pub mod trpo;
