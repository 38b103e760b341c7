//! Lecture 1 — policy gradient, in the order of the slides.
//!
//! 1. [`reinforce`]: the Monte-Carlo policy gradient `∇J(θ) ≈ (1/N) Σ_i Σ_t ∇log π_θ(a_t|s_t) R(τ_i)`.
//!
//! Reward-to-go and baselines, the natural policy gradient, TRPO, GAE and PPO follow in later
//! chapters.

pub mod estimators;
pub mod reinforce;
