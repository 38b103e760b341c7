//! Lecture 1, part 4 — Generalized Advantage Estimation (Schulman et al. 2016).
//!
//! The k-step advantage estimators trade bias for variance:
//!
//! ```text
//! Â⁽¹⁾_t = δ_t = r_t + γV(s_{t+1}) − V(s_t)                 (low variance, biased by V's error)
//! Â⁽ᵏ⁾_t = Σ_{l<k} γˡ r_{t+l} + γᵏ V(s_{t+k}) − V(s_t) = Σ_{l<k} γˡ δ_{t+l}
//! Â⁽∞⁾_t = Σ_l γˡ r_{t+l} − V(s_t)                         (Monte Carlo: unbiased, high variance)
//! ```
//!
//! GAE sums them geometrically, `Â^{GAE(γ,λ)}_t = (1−λ) Σ_{k≥1} λ^{k−1} Â⁽ᵏ⁾_t = Σ_l (γλ)ˡ δ_{t+l}`
//! — eligibility traces for advantages — computed backwards in one pass:
//! `Â_t = δ_t + γλ Â_{t+1}`.
//!
//! Episode boundaries inside a rollout are handled by what `next_values` holds for each step:
//! `V(s_{t+1})` normally; **0 when the episode terminated** (a terminal state has no future);
//! **V of the final observation when it was truncated** by a time limit (the state still had a
//! future, only the episode was cut). The recursion does not cross a boundary.

// ANCHOR: gae
/// GAE(γ, λ) advantages and the value targets `Â_t + V(s_t)` for one env's run of steps.
///
/// - `values[t] = V(s_t)`;
/// - `next_values[t]`: `V(s_{t+1})`, or 0 if step `t` terminated the episode, or `V(final obs)`
///   if it was truncated (for the rollout's last step: `V` of the observation after it);
/// - `episode_ends[t]`: step `t` ended an episode (terminated or truncated), so the trace stops.
pub fn gae(
    rewards: &[f64],
    values: &[f64],
    next_values: &[f64],
    episode_ends: &[bool],
    gamma: f64,
    lambda: f64,
) -> (Vec<f64>, Vec<f64>) {
    let n = rewards.len();
    let mut advantages = vec![0.0; n];
    let mut next_advantage = 0.0;
    for t in (0..n).rev() {
        let delta = rewards[t] + gamma * next_values[t] - values[t];
        let carry = if episode_ends[t] { 0.0 } else { next_advantage };
        advantages[t] = delta + gamma * lambda * carry;
        next_advantage = advantages[t];
    }
    let returns = advantages.iter().zip(values).map(|(a, v)| a + v).collect();
    (advantages, returns)
}
// ANCHOR_END: gae
