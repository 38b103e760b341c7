//! Chapter 6: the VAML loss and one IterVAML iteration.

use nalgebra::DMatrix;
use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

use super::CheckReport;

/// The signature of a student's VAML loss: `(model, data, φ, B)` ↦
/// `(1/n) Σ_{x,a,x'} n(x, a, x') sup_{‖w‖ ≤ B} |wᵀ(φ(x') − E_{P̂}[φ(X')|x,a])|²`, with the
/// arguments of [`crate::mbrl::vaml::vaml_loss`] (`φ` is the `N × d` feature table).
pub type VamlLossFn = dyn Fn(
    &crate::mbrl::model_class::BlockModel,
    &crate::mbrl::model_class::TransitionCounts,
    &DMatrix<f64>,
    f64,
) -> f64;

/// Checks a student's VAML loss against [`crate::mbrl::vaml::vaml_loss`] on 60 random cases —
/// random MDPs of 3–12 states and 1–3 actions, tabular and aggregated classes, MLE and
/// feature-matching models, 1–5 random features, `B ∈ [0.5, 3]`, 1–6 samples per pair — to a
/// relative tolerance of 1e-9. A wrong answer is compared with the usual slips (`B` for `B²`, no
/// `B²`, a sum instead of a mean, the supremum's square root) and the report says which it matches.
pub fn check_vaml_loss(student: &VamlLossFn) -> CheckReport {
    use crate::mbrl::model_class::{BlockClass, TransitionCounts};
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(2028);
    let name = "VAML loss".to_string();
    let cases = 60;
    for case in 0..cases {
        let n = rng.random_range(3..=12);
        let na = rng.random_range(1..=3);
        let k = if case % 2 == 0 {
            n
        } else {
            rng.random_range(1..=n)
        };
        let d = rng.random_range(1..=5);
        let phi = DMatrix::from_fn(n, d, |_, _| rng.random_range(-1.0..1.0));
        let b = rng.random_range(0.5..3.0);
        let per_pair = rng.random_range(1..=6);
        let outcome = (|| -> crate::Result<(f64, f64, f64, String)> {
            let mdp = crate::env::tabular::FiniteMdp::random(n, na, 0.9, 3000 + case as u64)?;
            let class = BlockClass::contiguous(n, k)?;
            let data = TransitionCounts::sample(&mdp, per_pair, &mut rng.clone());
            let model = if case % 3 == 0 {
                class.fit_mle(&data)?
            } else {
                class.fit_feature_mean(&data, &phi)?
            };
            let expected = crate::mbrl::vaml::vaml_loss(&model, &data, &phi, b)?;
            let got = student(&model, &data, &phi, b);
            // The usual slips, for the report.
            let mut sqrt_sum = 0.0;
            for x in 0..n {
                for a in 0..na {
                    let pred = model.feature_mean(x, a, &phi);
                    for (s, &c) in data.row(x, a).iter().enumerate() {
                        sqrt_sum += c * b * (phi.row(s).transpose() - &pred).norm();
                    }
                }
            }
            let total = data.total();
            let slips = [
                (expected / b, "the loss with B instead of B²"),
                (expected / (b * b), "the loss without the factor B²"),
                (
                    expected * total,
                    "the sum over the samples instead of the mean",
                ),
                (
                    sqrt_sum / total,
                    "the mean of B‖φ(x') − φ̂‖, without the square",
                ),
            ];
            let hint = slips
                .iter()
                .find(|(v, _)| (got - v).abs() <= 1e-9 * v.abs().max(1.0))
                .map_or(String::new(), |(_, what)| format!(" — yours equals {what}"));
            Ok((got, expected, total, hint))
        })();
        let (got, expected, total, hint) = match outcome {
            Ok(v) => v,
            Err(e) => {
                return CheckReport {
                    exercise: name,
                    cases: case + 1,
                    first_failure: Some(format!("the checker could not set up a case: {e}")),
                }
            }
        };
        let agrees = (got - expected).abs() <= 1e-9 * expected.abs().max(1.0);
        if !agrees {
            return CheckReport {
                exercise: name,
                cases: case + 1,
                first_failure: Some(format!(
                    "case {case}: {n} states, {na} actions, {k} blocks, d = {d}, B = {b:.3}, \
                     n = {total} transitions: yours {got}, expected {expected}{hint}"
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
