//! The 20-state chain of chapters 6 and 7 (our own instance), the finite MDP on which MLE, VAML,
//! IterVAML and PAML are compared, with the constants its experiments share: the aggregation of
//! the misspecified model class and VAML's value features.

use nalgebra::DMatrix;

use super::{FiniteMdp, FiniteMdpSpec};

/// The chain's number of states.
pub const CHAIN_STATES: usize = 20;
/// The chain's discount.
pub const CHAIN_GAMMA: f64 = 0.9;
/// The aggregated (mismatched) model class's number of blocks: 5 blocks of 4 states.
pub const CHAIN_BLOCKS: usize = 5;
/// VAML's value class on the chain: `F = {wᵀφ : ‖w‖ ≤ B}` with this many features
/// ([`chain_features`]).
pub const CHAIN_FEATURES: usize = 4;

// ANCHOR: chain
/// The chain (our own instance): states `0..20` in a line, actions left (0) and right (1). The
/// chosen move happens with probability 0.7, the agent stays with 0.2 and moves the other way
/// with 0.1 (a move off an end stays). Being in state 19 pays 1 per step and being in state 0
/// pays 0.5, `γ = 0.9`, uniform start. `V*` is steep near the ends and flat in the middle, and the
/// optimal policy heads left from the first few states and right from the rest.
pub fn chain() -> FiniteMdp {
    let n = CHAIN_STATES;
    let transitions = (0..n)
        .map(|x| {
            (0..2)
                .map(|a| {
                    let (toward, away) = if a == 0 {
                        (x.saturating_sub(1), (x + 1).min(n - 1))
                    } else {
                        ((x + 1).min(n - 1), x.saturating_sub(1))
                    };
                    let mut row = vec![0.0; n];
                    row[toward] += 0.7;
                    row[x] += 0.2;
                    row[away] += 0.1;
                    row
                })
                .collect()
        })
        .collect();
    let rewards = (0..n)
        .map(|x| {
            let r = if x == n - 1 {
                1.0
            } else if x == 0 {
                0.5
            } else {
                0.0
            };
            vec![r, r]
        })
        .collect();
    FiniteMdp::new(FiniteMdpSpec {
        name: "vaml-chain".into(),
        description: Some("rlbook chapter 6: 20-state random walk, rewards at both ends".into()),
        n_states: n,
        n_actions: 2,
        gamma: CHAIN_GAMMA,
        initial: vec![1.0 / n as f64; n],
        transitions,
        rewards,
        terminal: Vec::new(),
    })
    .expect("the chain's tables are valid")
}
// ANCHOR_END: chain

/// VAML's features on the chain: `d` Gaussian bumps `φ_j(x) = exp(−(x − c_j)²/(2 s²))` with
/// centres `c_j` spread evenly over `0..N−1` and width `s` = their spacing (an `N × d` table).
pub fn chain_features(n_states: usize, d: usize) -> DMatrix<f64> {
    let spacing = (n_states - 1) as f64 / (d.max(2) - 1) as f64;
    DMatrix::from_fn(n_states, d, |x, j| {
        let c = j as f64 * spacing;
        (-(x as f64 - c).powi(2) / (2.0 * spacing * spacing)).exp()
    })
}
