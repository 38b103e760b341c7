// Worked solutions of lab 4 (notebooks/04_gae_ppo.ipynb).

// SOLUTION: my_gae
/// `Â_t = δ_t + γλ (1 − end_t) Â_{t+1}`, backwards; the boundary's value is already in
/// `next_values`, so `δ_t` needs no special case.
pub fn my_gae(
    rewards: &[f64],
    values: &[f64],
    next_values: &[f64],
    episode_ends: &[bool],
    gamma: f64,
    lambda: f64,
) -> Vec<f64> {
    let mut advantages = vec![0.0; rewards.len()];
    let mut next = 0.0; // Â_{t+1}; nothing follows the rollout's last step
    for t in (0..rewards.len()).rev() {
        let delta = rewards[t] + gamma * next_values[t] - values[t];
        let carry = if episode_ends[t] { 0.0 } else { next };
        advantages[t] = delta + gamma * lambda * carry;
        next = advantages[t];
    }
    advantages
}
// SOLUTION_END: my_gae

// SOLUTION: my_clipped_policy_loss
/// `ℓ = −min(r Â, clip(r, 1 − ε, 1 + ε) Â)` and `∂ℓ/∂log π`: `−Â r` (`∂r/∂log π = r`) where the
/// unclipped term is the smaller, 0 where the clip is active.
pub fn my_clipped_policy_loss(ratio: f64, advantage: f64, clip: f64) -> (f64, f64) {
    let unclipped = -advantage * ratio;
    let clipped = -advantage * ratio.clamp(1.0 - clip, 1.0 + clip);
    if unclipped >= clipped {
        (unclipped, -advantage * ratio)
    } else {
        (clipped, 0.0)
    }
}
// SOLUTION_END: my_clipped_policy_loss

// SOLUTION: my_clipped_value_loss
/// `½ (V − R)²`, or with clipping `½ max((V − R)², (V_clip − R)²)` with
/// `V_clip = V_old + clip(V − V_old, ±ε)`, and `∂ℓ/∂V`: through whichever term is the larger
/// (through `V_clip` only while `V` is inside `V_old ± ε`).
pub fn my_clipped_value_loss(v: f64, v_old: f64, target: f64, clip: Option<f64>) -> (f64, f64) {
    let unclipped = (v - target).powi(2);
    let Some(eps) = clip else {
        return (0.5 * unclipped, v - target);
    };
    let v_clipped = v_old + (v - v_old).clamp(-eps, eps);
    let clipped = (v_clipped - target).powi(2);
    if unclipped >= clipped {
        (0.5 * unclipped, v - target)
    } else if (v - v_old).abs() <= eps {
        (0.5 * clipped, v_clipped - target)
    } else {
        (0.5 * clipped, 0.0)
    }
}
// SOLUTION_END: my_clipped_value_loss
