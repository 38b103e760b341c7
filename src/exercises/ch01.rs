//! Chapter 1: the return, the score function and the REINFORCE gradient.

use nalgebra::{DMatrix, DVector};
use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

use super::{
    failed, norm_disagreement, passed, random_policy_case, random_rewards, slip_hint,
    vector_disagreement, CheckReport,
};
use crate::dist::{Categorical, DiagGaussian};
use crate::env::Action;
use crate::policy::MlpPolicy;
use crate::rollout::discounted_return;

/// Checks a student's discounted return `R = Σ_t γᵗ r_t` against
/// [`crate::rollout::discounted_return`] on 200 random reward sequences (lengths 0–50, including
/// the empty episode) and discounts (including γ = 0 and γ = 1), to a relative tolerance of 1e-9.
pub fn check_discounted_return(student: impl Fn(&[f64], f64) -> f64) -> CheckReport {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(2024);
    let cases = 200;
    for case in 0..cases {
        let (rewards, gamma) = random_rewards(&mut rng, case);
        let len = rewards.len();
        let expected = discounted_return(&rewards, gamma);
        let got = student(&rewards, gamma);
        // Written so that a NaN answer counts as a disagreement.
        let agrees = (got - expected).abs() <= 1e-9 * expected.abs().max(1.0);
        if !agrees {
            let shown: Vec<String> = rewards.iter().take(4).map(|r| format!("{r:.3}")).collect();
            return CheckReport {
                exercise: "discounted return".into(),
                cases: case + 1,
                first_failure: Some(format!(
                    "case {case}: rewards [{}{}] ({} steps), gamma {gamma:.3}: yours {got}, expected {expected}",
                    shown.join(", "),
                    if len > 4 { ", …" } else { "" },
                    len
                )),
            };
        }
    }
    CheckReport {
        exercise: "discounted return".into(),
        cases,
        first_failure: None,
    }
}

/// Checks a student's softmax score `∇_z log π(a) = e_a − softmax(z)` (the gradient of the log
/// probability of action `a` with respect to the logits `z`, what [`crate::dist::Categorical`]
/// gives a policy's backward pass) on 200 random cases: 1–6 logits in `[−3, 3)` (one action: the
/// gradient is 0), every action, and logits offset by ±750 (where `exp` overflows unless the
/// largest logit is subtracted first), to a relative tolerance of 1e-9. Names the slips: the
/// sign flipped, `e_a` alone, and `1 − p_a` at `a` only.
pub fn check_softmax_score(student: impl Fn(&[f64], usize) -> Vec<f64>) -> CheckReport {
    let name = "softmax score";
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(2101);
    let cases = 200;
    for case in 0..cases {
        let n = if case == 0 {
            1
        } else {
            rng.random_range(2..=6)
        };
        let offset = match case % 10 {
            3 => 750.0,
            7 => -750.0,
            _ => 0.0,
        };
        let logits: Vec<f64> = (0..n)
            .map(|_| offset + rng.random_range(-3.0..3.0))
            .collect();
        let a = rng.random_range(0..n);
        let dist = Categorical::from_logits(&logits);
        let expected = dist.grad_log_prob(a);
        let got = student(&logits, a);
        if let Some(why) = vector_disagreement(&got, &expected, 1e-9) {
            let p = &dist.probs;
            let one_hot: Vec<f64> = (0..n).map(|i| f64::from(u8::from(i == a))).collect();
            let only_a: Vec<f64> = (0..n)
                .map(|i| if i == a { 1.0 - p[a] } else { 0.0 })
                .collect();
            let slips = [
                (
                    expected.iter().map(|g| -g).collect(),
                    "softmax(z) − e_a: the sign flipped",
                ),
                (
                    one_hot,
                    "e_a alone: the log-sum-exp's gradient −softmax(z) is missing",
                ),
                (
                    only_a,
                    "1 − p_a at a and 0 elsewhere: every other logit b gets −p_b too",
                ),
            ];
            let big = if offset != 0.0 {
                " (large logits: subtract the largest before exp)"
            } else {
                ""
            };
            return failed(
                name,
                case + 1,
                format!(
                    "case {case}: {n} logits, action {a}{big}: {why}{}",
                    slip_hint(&got, &slips, 1e-9)
                ),
            );
        }
    }
    passed(name, cases)
}

/// Checks a student's diagonal-Gaussian score with respect to the head's parameters `[μ, log σ]`,
///
/// `∂/∂μ_i log π(a) = (a_i − μ_i)/σ_i²`,   `∂/∂log σ_i log π(a) = (a_i − μ_i)²/σ_i² − 1`,
///
/// returned as one vector `[∂μ_1, …, ∂μ_k, ∂log σ_1, …, ∂log σ_k]` (the layout of
/// [`crate::dist::DiagGaussian::grad_log_prob`]), on 200 random cases of 1–4 dimensions with
/// `log σ ∈ [−2, 1)` and the action at the mean or up to 3σ from it, to a relative tolerance of
/// 1e-9. Names the slips: `σ` in place of `σ²`, the `−1` missing, the derivative in `σ` instead
/// of `log σ`, and `μ − a` for `a − μ`.
pub fn check_gaussian_score(student: impl Fn(&[f64], &[f64], &[f64]) -> Vec<f64>) -> CheckReport {
    let name = "Gaussian score";
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(2102);
    let cases = 200;
    for case in 0..cases {
        let k = rng.random_range(1..=4);
        let mean: Vec<f64> = (0..k).map(|_| rng.random_range(-2.0..2.0)).collect();
        let log_std: Vec<f64> = (0..k).map(|_| rng.random_range(-2.0..1.0)).collect();
        let action: Vec<f64> = (0..k)
            .map(|i| {
                if case == 0 {
                    mean[i]
                } else {
                    mean[i] + log_std[i].exp() * rng.random_range(-3.0..3.0)
                }
            })
            .collect();
        let expected = DiagGaussian::new(&mean, &log_std).grad_log_prob(&action);
        let got = student(&mean, &log_std, &action);
        if let Some(why) = vector_disagreement(&got, &expected, 1e-9) {
            let variant = |f: &dyn Fn(f64, f64) -> (f64, f64)| -> Vec<f64> {
                let pairs: Vec<(f64, f64)> = (0..k)
                    .map(|i| f(action[i] - mean[i], log_std[i].exp()))
                    .collect();
                pairs
                    .iter()
                    .map(|p| p.0)
                    .chain(pairs.iter().map(|p| p.1))
                    .collect()
            };
            let slips = [
                (
                    variant(&|d, s| (d / s, d * d / (s * s) - 1.0)),
                    "(a − μ)/σ for the mean: divide by σ², not σ",
                ),
                (
                    variant(&|d, s| (d / (s * s), d * d / (s * s))),
                    "(a − μ)²/σ² for log σ: the −1 from the normalizer −log σ is missing",
                ),
                (
                    variant(&|d, s| (d / (s * s), d * d / (s * s * s) - 1.0 / s)),
                    "the derivative with respect to σ; the head's parameter is log σ (multiply by σ)",
                ),
                (
                    variant(&|d, s| (-d / (s * s), d * d / (s * s) - 1.0)),
                    "(μ − a)/σ² for the mean: the sign flipped",
                ),
            ];
            return failed(
                name,
                case + 1,
                format!(
                    "case {case}: μ = {mean:.3?}, log σ = {log_std:.3?}, a = {action:.3?}: {why}{}",
                    slip_hint(&got, &slips, 1e-9)
                ),
            );
        }
    }
    passed(name, cases)
}

/// The signature of a student's REINFORCE gradient: `(policy, observations as columns, actions,
/// weights) ↦ Σ_i w_i ∇_θ log π_θ(a_i|s_i)`, laid out as [`MlpPolicy::params`].
pub type ReinforceGradientFn = dyn Fn(&MlpPolicy, &DMatrix<f64>, &[Action], &[f64]) -> DVector<f64>;

/// Checks a student's REINFORCE gradient `ĝ = Σ_i w_i ∇_θ log π_θ(a_i|s_i)` — the weighted sum
/// of the scores, with the weights (returns, rewards-to-go or advantages) given — against
/// [`MlpPolicy::grad_weighted_log_prob`] on 40 random small policies (softmax and Gaussian, with
/// and without a hidden layer, random parameters) and batches of 1–20 sampled actions with
/// weights in `[−2, 2)` (and all weights 0), to a relative tolerance of 1e-9 in norm. Names the
/// slips: a mean instead of a sum, the weights dropped, the sign flipped.
pub fn check_reinforce_gradient(student: &ReinforceGradientFn) -> CheckReport {
    let name = "REINFORCE gradient";
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(2103);
    let cases = 40;
    for case in 0..cases {
        let c = match random_policy_case(&mut rng, name, case, 20) {
            Ok(c) => c,
            Err(report) => return report,
        };
        let (policy, obs, actions, n) = (&c.policy, &c.obs, &c.actions, c.n);
        let weights: Vec<f64> = (0..n)
            .map(|_| {
                if case == 4 {
                    0.0
                } else {
                    rng.random_range(-2.0..2.0)
                }
            })
            .collect();
        let expected = policy.grad_weighted_log_prob(obs, actions, &weights);
        let got = student(policy, obs, actions, &weights);
        if let Some(why) = norm_disagreement(&got, &expected) {
            let unweighted = policy.grad_weighted_log_prob(obs, actions, &vec![1.0; n]);
            let slips = [
                (
                    (&expected / n as f64).as_slice().to_vec(),
                    "the mean over the samples; this exercise asks for the sum",
                ),
                (
                    unweighted.as_slice().to_vec(),
                    "the sum of the scores without the weights",
                ),
                ((-&expected).as_slice().to_vec(), "−ĝ: the sign flipped"),
            ];
            return c.failed(name, "samples", why, &got, &slips);
        }
    }
    passed(name, cases)
}
