//! Chapter 2: reward-to-go and baselines.

use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

use super::{
    failed, passed, per_step_disagreement, random_rewards, slip_hint, vector_disagreement,
    CheckReport,
};
use crate::pg::estimators::reward_to_go;

/// Checks a student's reward-to-go `G_t = Σ_{t' ≥ t} γ^{t'−t} r_{t'}` (one value per step)
/// against [`crate::pg::estimators::reward_to_go`] on 200 random reward sequences, to a relative
/// tolerance of 1e-9.
pub fn check_reward_to_go(student: impl Fn(&[f64], f64) -> Vec<f64>) -> CheckReport {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(2025);
    let cases = 200;
    let name = "reward-to-go".to_string();
    for case in 0..cases {
        let (rewards, gamma) = random_rewards(&mut rng, case);
        let expected = reward_to_go(&rewards, gamma);
        let got = student(&rewards, gamma);
        if let Some(why) = per_step_disagreement(&got, &expected) {
            return CheckReport {
                exercise: name,
                cases: case + 1,
                first_failure: Some(format!(
                    "case {case}: {} rewards, gamma {gamma:.3}: {why}",
                    rewards.len()
                )),
            };
        }
    }
    CheckReport {
        exercise: name,
        cases,
        first_failure: None,
    }
}

/// Checks a student's leave-one-out baseline weights for a batch of `N` episodes with returns
/// `R_1, …, R_N`: episode `i`'s weight is its return minus the mean of the **other** returns,
///
/// `w_i = R_i − (1/(N − 1)) Σ_{j ≠ i} R_j`   (and `w_1 = R_1` when `N = 1`: nothing is left),
///
/// a baseline that does not depend on episode `i`, so the estimator stays unbiased (the weights
/// of [`crate::pg::estimators::Estimator::MeanBaseline`]). 100 random batches of 1–30 returns in
/// `[−50, 50)` (and a batch of equal returns), to a relative tolerance of 1e-9. Names the slips:
/// the mean including `R_i` (biased), `N` in place of `N − 1`, no baseline.
pub fn check_leave_one_out_weights(student: impl Fn(&[f64]) -> Vec<f64>) -> CheckReport {
    let name = "leave-one-out baseline weights";
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(2201);
    let cases = 100;
    for case in 0..cases {
        let n = if case == 0 {
            1
        } else {
            rng.random_range(2..=30)
        };
        let returns: Vec<f64> = if case == 1 {
            vec![7.0; n]
        } else {
            (0..n).map(|_| rng.random_range(-50.0..50.0)).collect()
        };
        let sum: f64 = returns.iter().sum();
        let loo = |r: f64| {
            if n > 1 {
                (sum - r) / (n - 1) as f64
            } else {
                0.0
            }
        };
        let expected: Vec<f64> = returns.iter().map(|&r| r - loo(r)).collect();
        let got = student(&returns);
        if let Some(why) = vector_disagreement(&got, &expected, 1e-9) {
            let mean = sum / n as f64;
            let slips = [
                (
                    returns.iter().map(|r| r - mean).collect(),
                    "R_i minus the mean of all N returns, R_i included (a biased baseline)",
                ),
                (
                    returns.iter().map(|r| r - (sum - r) / n as f64).collect(),
                    "the other returns' sum divided by N instead of N − 1",
                ),
                (returns.clone(), "the returns themselves: no baseline"),
            ];
            return failed(
                name,
                case + 1,
                format!(
                    "case {case}: {n} returns: {why}{}",
                    slip_hint(&got, &slips, 1e-9)
                ),
            );
        }
    }
    passed(name, cases)
}

/// Checks a student's value-baseline advantages for one episode, `Â_t = G_t − V(s_t)` with the
/// reward-to-go `G_t = Σ_{t' ≥ t} γ^{t'−t} r_{t'}` and the critic's `V(s_t)` given per step, on
/// 200 random episodes of 0–50 steps (γ = 1, 0 and random), to a relative tolerance of 1e-9.
/// Names the slips: the whole return `G_0` at every step, `V(s_{t+1})` in place of `V(s_t)`,
/// and `V − G`.
pub fn check_value_baseline_advantages(
    student: impl Fn(&[f64], &[f64], f64) -> Vec<f64>,
) -> CheckReport {
    let name = "value-baseline advantages";
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(2202);
    let cases = 200;
    for case in 0..cases {
        let (rewards, gamma) = random_rewards(&mut rng, case);
        let n = rewards.len();
        let values: Vec<f64> = (0..n).map(|_| rng.random_range(-5.0..5.0)).collect();
        let g = reward_to_go(&rewards, gamma);
        let expected: Vec<f64> = g.iter().zip(&values).map(|(g, v)| g - v).collect();
        let got = student(&rewards, &values, gamma);
        if let Some(why) = per_step_disagreement(&got, &expected) {
            let whole = g.first().copied().unwrap_or(0.0);
            let slips = [
                (
                    values.iter().map(|v| whole - v).collect(),
                    "the whole return G_0 minus V(s_t): use the reward-to-go G_t",
                ),
                (
                    (0..n)
                        .map(|t| g[t] - values.get(t + 1).copied().unwrap_or(0.0))
                        .collect(),
                    "G_t − V(s_{t+1}): the baseline of the next state",
                ),
                (
                    expected.iter().map(|a| -a).collect(),
                    "V(s_t) − G_t: the sign flipped",
                ),
            ];
            return failed(
                name,
                case + 1,
                format!(
                    "case {case}: {n} steps, gamma {gamma:.3}: {why}{}",
                    slip_hint(&got, &slips, 1e-9)
                ),
            );
        }
    }
    passed(name, cases)
}
