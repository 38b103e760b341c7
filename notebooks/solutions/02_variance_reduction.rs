// Worked solutions of lab 2 (notebooks/02_variance_reduction.ipynb).

// SOLUTION: my_reward_to_go
/// `G_t = r_t + γ G_{t+1}`, backwards: one pass, each reward multiplied once.
pub fn my_reward_to_go(rewards: &[f64], gamma: f64) -> Vec<f64> {
    let mut to_go = vec![0.0; rewards.len()];
    let mut acc = 0.0; // G_{t+1}
    for t in (0..rewards.len()).rev() {
        acc = rewards[t] + gamma * acc;
        to_go[t] = acc;
    }
    to_go
}
// SOLUTION_END: my_reward_to_go

// SOLUTION: my_leave_one_out_weights
/// `w_i = R_i − (Σ_j R_j − R_i)/(N − 1)`: the other episodes' mean, which does not depend on
/// episode `i` (no baseline is left when `N = 1`).
pub fn my_leave_one_out_weights(returns: &[f64]) -> Vec<f64> {
    let n = returns.len();
    let sum: f64 = returns.iter().sum();
    returns
        .iter()
        .map(|&r| {
            let others = if n > 1 {
                (sum - r) / (n - 1) as f64
            } else {
                0.0
            };
            r - others
        })
        .collect()
}
// SOLUTION_END: my_leave_one_out_weights

// SOLUTION: my_value_baseline_advantages
/// `Â_t = G_t − V(s_t)`, the reward-to-go minus the critic's value of the same state.
pub fn my_value_baseline_advantages(rewards: &[f64], values: &[f64], gamma: f64) -> Vec<f64> {
    let mut advantages = vec![0.0; rewards.len()];
    let mut to_go = 0.0;
    for t in (0..rewards.len()).rev() {
        to_go = rewards[t] + gamma * to_go;
        advantages[t] = to_go - values[t];
    }
    advantages
}
// SOLUTION_END: my_value_baseline_advantages
