//! Chapter 4: GAE and PPO's clipped losses.

use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

use super::{close, failed, passed, per_step_disagreement, slip_hint, CheckReport};

/// The signature of a student's GAE: `(rewards, values, next_values, episode_ends, γ, λ)` →
/// one advantage per step, with the arguments of [`crate::pg::gae::gae`].
pub type GaeFn = dyn Fn(&[f64], &[f64], &[f64], &[bool], f64, f64) -> Vec<f64>;

/// Checks a student's GAE(γ, λ) against [`crate::pg::gae::gae`] on 200 random rollouts of 1–40
/// steps with episode ends inside them (terminated: `next_values` 0; truncated: a bootstrap
/// value), λ cycling through 0, 1 and random values, to a relative tolerance of 1e-9.
pub fn check_gae(student: &GaeFn) -> CheckReport {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(2027);
    let name = "GAE".to_string();
    let cases = 200;
    for case in 0..cases {
        let n = rng.random_range(1..=40);
        let rewards: Vec<f64> = (0..n).map(|_| rng.random_range(-1.0..1.0)).collect();
        let values: Vec<f64> = (0..n).map(|_| rng.random_range(-1.0..1.0)).collect();
        let mut ends = vec![false; n];
        let mut next_values = vec![0.0; n];
        for t in 0..n {
            let u: f64 = rng.random();
            if u < 0.1 {
                ends[t] = true; // terminated: no future
            } else if u < 0.15 {
                ends[t] = true; // truncated: V(final observation)
                next_values[t] = rng.random_range(-1.0..1.0);
            } else if t + 1 < n {
                next_values[t] = values[t + 1];
            } else {
                next_values[t] = rng.random_range(-1.0..1.0);
            }
        }
        let gamma = rng.random_range(0.8..1.0);
        let lambda = match case % 3 {
            0 => 0.0,
            1 => 1.0,
            _ => rng.random_range(0.0..1.0),
        };
        let (expected, _) =
            crate::pg::gae::gae(&rewards, &values, &next_values, &ends, gamma, lambda);
        let got = student(&rewards, &values, &next_values, &ends, gamma, lambda);
        let describe = || {
            let boundaries: Vec<usize> = (0..n).filter(|&t| ends[t]).collect();
            format!(
                "case {case}: {n} steps, episode ends at {boundaries:?}, gamma {gamma:.3}, lambda {lambda:.3}"
            )
        };
        if let Some(why) = per_step_disagreement(&got, &expected) {
            return CheckReport {
                exercise: name,
                cases: case + 1,
                first_failure: Some(format!("{}: {why}", describe())),
            };
        }
    }
    CheckReport {
        exercise: name,
        cases,
        first_failure: None,
    }
}

/// The ratios and advantages the clipped-loss checker tries: a grid of edge cases around the clip
/// range's ends (never exactly on them, where the loss has a kink and either one-sided gradient
/// is a right answer) and `Â = 0`, then random `r ∈ [0, 3)`, `Â ∈ [−3, 3)`, `ε ∈ [0.05, 0.4)`.
fn clip_cases(rng: &mut Xoshiro256PlusPlus, cases: usize) -> Vec<(f64, f64, f64)> {
    let mut out = Vec::with_capacity(cases);
    for &eps in &[0.2, 0.1] {
        for &r in &[
            0.0,
            0.5,
            1.0 - eps - 1e-6,
            1.0 - eps + 1e-6,
            1.0,
            1.0 + eps - 1e-6,
            1.0 + eps + 1e-6,
            2.0,
        ] {
            for &adv in &[-1.5, 0.0, 1.5] {
                out.push((r, adv, eps));
            }
        }
    }
    while out.len() < cases {
        out.push((
            rng.random_range(0.0..3.0),
            rng.random_range(-3.0..3.0),
            rng.random_range(0.05..0.4),
        ));
    }
    out
}

/// Checks a student's PPO clipped policy loss and its gradient, `(r, Â, ε) ↦ (ℓ, ∂ℓ/∂log π)` with
///
/// `ℓ = −min(r Â, clip(r, 1 − ε, 1 + ε) Â)`,  `∂ℓ/∂log π = −Â r` where `r Â` is the smaller term
/// and 0 where the clip is active (`∂r/∂log π = r`),
///
/// against [`crate::pg::ppo::clipped_loss_and_grad`] on 300 cases (the edges of the clip range,
/// `Â = 0`, then random), to 1e-12 relative. Names the slips: the gradient kept where the clip is
/// active, `max` for `min`, the derivative in `r` instead of `log π`, the loss without its minus.
/// A function that passes plugs into [`crate::pg::ppo::Ppo::with_policy_loss`].
pub fn check_clipped_policy_loss(student: impl Fn(f64, f64, f64) -> (f64, f64)) -> CheckReport {
    use crate::pg::ppo::clipped_loss_and_grad;
    let name = "PPO clipped policy loss";
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(2401);
    let cases = clip_cases(&mut rng, 300);
    for (case, &(r, adv, eps)) in cases.iter().enumerate() {
        let expected = clipped_loss_and_grad(r, adv, eps);
        let got = student(r, adv, eps);
        if close(got.0, expected.0, 1e-12) && close(got.1, expected.1, 1e-12) {
            continue;
        }
        let clipped_r = r.clamp(1.0 - eps, 1.0 + eps);
        let slips = [
            (
                vec![expected.0, -adv * r],
                "the gradient −Â r even where the clip is active: a clipped sample pushes no further (0)",
            ),
            (
                vec![-(r * adv).max(clipped_r * adv), if r * adv >= clipped_r * adv { -adv * r } else { 0.0 }],
                "−max(r Â, clip(r) Â): the pessimistic bound takes the min",
            ),
            (
                vec![expected.0, if expected.1 == 0.0 { 0.0 } else { -adv }],
                "the derivative with respect to r (−Â); the loss is chained through log π (−Â r)",
            ),
            (
                vec![-expected.0, -expected.1],
                "min(r Â, clip(r) Â) without the minus: that is the objective, not the loss",
            ),
        ];
        return pair_failed(
            name,
            case,
            &format!("r = {r}, Â = {adv}, ε = {eps}"),
            got,
            expected,
            &slips,
        );
    }
    passed(name, cases.len())
}

/// The report of a `(loss, gradient)` answer that disagrees in case `case`, described by
/// `context`, naming the first slip it matches to 1e-12.
fn pair_failed(
    name: &str,
    case: usize,
    context: &str,
    got: (f64, f64),
    expected: (f64, f64),
    slips: &[(Vec<f64>, &str)],
) -> CheckReport {
    failed(
        name,
        case + 1,
        format!(
            "case {case}: {context}: yours ({}, {}), expected ({}, {}){}",
            got.0,
            got.1,
            expected.0,
            expected.1,
            slip_hint(&[got.0, got.1], slips, 1e-12)
        ),
    )
}

/// Checks a student's PPO value loss and its gradient, `(V, V_old, R, clip) ↦ (ℓ, ∂ℓ/∂V)`:
/// `ℓ = ½ (V − R)²` without clipping, and with a clip range `ε`
///
/// `ℓ = ½ max((V − R)², (V_old + clip(V − V_old, −ε, ε) − R)²)`,
///
/// whose gradient is `V − R` where the unclipped term is the larger, `V_clip − R` where the
/// clipped one is and `V` is inside `V_old ± ε`, and 0 where it is outside — against
/// [`crate::pg::ppo::value_loss_and_grad`] on 300 cases (`V` at and beyond `V_old ± ε` on both
/// sides of the target, no clip, then random), to 1e-12 relative. Names the slips: `min` for
/// `max`, the ½ missing, the gradient `V − R` kept where the clipped term wins. A function that
/// passes plugs into [`crate::pg::ppo::Ppo::with_value_loss`].
pub fn check_clipped_value_loss(
    student: impl Fn(f64, f64, f64, Option<f64>) -> (f64, f64),
) -> CheckReport {
    use crate::pg::ppo::value_loss_and_grad;
    let name = "PPO clipped value loss";
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(2402);
    let mut cases: Vec<(f64, f64, f64, Option<f64>)> = Vec::new();
    for &(v_old, target) in &[(0.0, 1.0), (0.0, -1.0), (1.0, 0.0)] {
        for &dv in &[-1.0, -0.25, -0.1, 0.0, 0.1, 0.25, 1.0] {
            cases.push((v_old + dv, v_old, target, Some(0.2)));
        }
        cases.push((v_old + 0.5, v_old, target, None));
    }
    while cases.len() < 300 {
        let v_old = rng.random_range(-3.0..3.0);
        let clip = if rng.random_bool(0.2) {
            None
        } else {
            Some(rng.random_range(0.05..1.0))
        };
        cases.push((
            v_old + rng.random_range(-2.0..2.0),
            v_old,
            rng.random_range(-3.0..3.0),
            clip,
        ));
    }
    for (case, &(v, v_old, target, clip)) in cases.iter().enumerate() {
        let expected = value_loss_and_grad(v, v_old, target, clip);
        let got = student(v, v_old, target, clip);
        if close(got.0, expected.0, 1e-12) && close(got.1, expected.1, 1e-12) {
            continue;
        }
        let unclipped = (v - target).powi(2);
        let v_clipped = clip.map_or(v, |eps| v_old + (v - v_old).clamp(-eps, eps));
        let clipped = (v_clipped - target).powi(2);
        let min_variant = if unclipped <= clipped {
            vec![0.5 * unclipped, v - target]
        } else {
            vec![
                0.5 * clipped,
                if clip.is_some_and(|eps| (v - v_old).abs() <= eps) {
                    v_clipped - target
                } else {
                    0.0
                },
            ]
        };
        let slips = [
            (
                min_variant,
                "½ min(…) of the two squared errors: the pessimistic value loss takes the max",
            ),
            (
                vec![2.0 * expected.0, 2.0 * expected.1],
                "twice the loss: the factor ½ is missing",
            ),
            (
                vec![expected.0, v - target],
                "the gradient V − R even where the clipped term is the larger",
            ),
        ];
        return pair_failed(
            name,
            case,
            &format!("V = {v}, V_old = {v_old}, R = {target}, clip {clip:?}"),
            got,
            expected,
            &slips,
        );
    }
    passed(name, cases.len())
}
