//! Chapter 6: the VAML loss and one IterVAML iteration.

use nalgebra::{DMatrix, DVector};
use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

use super::{
    all_close, case_failure, passed, random_block_count, setup_failed, slip_hint, CheckReport,
};
use crate::env::tabular::FiniteMdp;
use crate::exact::q_from_v;
use crate::mbrl::itervaml::{itervaml_step, IterVamlStepFn};
use crate::mbrl::model_class::{BlockClass, TransitionCounts};

/// The sizes of a random case: `n ∈ 3..=12` states, `na ∈ 1..=3` actions and `k` blocks (the
/// tabular class on even cases, a random aggregation on odd ones).
fn random_sizes(rng: &mut Xoshiro256PlusPlus, case: usize) -> (usize, usize, usize) {
    let n = rng.random_range(3..=12);
    let na = rng.random_range(1..=3);
    (n, na, random_block_count(rng, case, n))
}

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
        let (n, na, k) = random_sizes(&mut rng, case);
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
            Err(e) => return setup_failed(&name, case, e),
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

/// Checks a student's IterVAML iteration, `(mdp, class, data, Q_k) ↦` an [`IterVamlStep`](crate::mbrl::itervaml::IterVamlStep):
///
/// ```text
/// V_k = max_a Q_k,   P̂_k = argmin_{P̂ ∈ class} Σ_i |V_k(X'_i) − (P̂ V_k)(X_i, A_i)|²,
/// Q_{k+1} = r + γ P̂_k V_k
/// ```
///
/// (the fit is [`BlockClass::fit_feature_mean`] with the one feature `V_k`; the backup uses the
/// model and `mdp`'s rewards) — against [`crate::mbrl::itervaml::itervaml_step`] on 40 random
/// cases: MDPs of 3–12 states and 1–3 actions, tabular and aggregated classes, 1–6 samples per
/// pair, `Q_k = 0` and random `Q_k`. `V_k` and `Q_{k+1}` must agree to 1e-9 relative. Names the
/// slips: the class's MLE in place of the value-aware fit, the true `P` in the backup, the mean
/// over actions in place of the max, the discount left out. A function that passes plugs into
/// [`crate::mbrl::itervaml::itervaml_with`].
pub fn check_itervaml_step(student: &IterVamlStepFn) -> CheckReport {
    let name = "IterVAML iteration";
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(2601);
    let cases = 40;
    for case in 0..cases {
        let (n, na, k) = random_sizes(&mut rng, case);
        let per_pair = rng.random_range(1..=6);
        let q = if case < 2 {
            DMatrix::zeros(n, na)
        } else {
            DMatrix::from_fn(n, na, |_, _| rng.random_range(-3.0..3.0))
        };
        let mut data_rng = rng.clone();
        let _: u64 = rng.random();
        let outcome = (|| -> crate::Result<Option<String>> {
            let mdp = FiniteMdp::random(n, na, 0.9, 5000 + case as u64)?;
            let class = BlockClass::contiguous(n, k)?;
            let data = TransitionCounts::sample(&mdp, per_pair, &mut data_rng);
            let expected = itervaml_step(&mdp, &class, &data, &q)?;
            let got = match student(&mdp, &class, &data, &q) {
                Ok(step) => step,
                Err(e) => return Ok(Some(format!("yours returned an error: {e}"))),
            };
            if got.v.len() != n || !all_close(got.v.as_slice(), expected.v.as_slice(), 1e-9) {
                let mean = DVector::from_fn(n, |x, _| q.row(x).mean());
                let hint = if got.v.len() == n && all_close(got.v.as_slice(), mean.as_slice(), 1e-9)
                {
                    " — yours is the mean over actions; V_k(x) = max_a Q_k(x, a)"
                } else {
                    ""
                };
                return Ok(Some(format!("V_k differs{hint}")));
            }
            if got.q.shape() != expected.q.shape() {
                return Ok(Some(format!(
                    "your Q_{{k+1}} is {:?}, expected {:?}",
                    got.q.shape(),
                    expected.q.shape()
                )));
            }
            if all_close(got.q.as_slice(), expected.q.as_slice(), 1e-9) {
                return Ok(None);
            }
            let v = &expected.v;
            let mle_q = q_from_v(&class.fit_mle(&data)?.to_mdp(&mdp)?, v)?;
            let true_q = q_from_v(&mdp, v)?;
            let no_gamma = {
                let model_mdp = expected.model.to_mdp(&mdp)?;
                DMatrix::from_fn(n, na, |x, a| {
                    mdp.reward(x, a) + (0..n).map(|y| model_mdp.p(x, a, y) * v[y]).sum::<f64>()
                })
            };
            let slips = [
                (
                    mle_q.as_slice().to_vec(),
                    "the backup through the class's MLE; IterVAML fits the model for V_k",
                ),
                (
                    true_q.as_slice().to_vec(),
                    "the backup through the true P, which the agent does not know",
                ),
                (
                    no_gamma.as_slice().to_vec(),
                    "r + P̂ V_k: the discount γ is left out",
                ),
            ];
            let (i, (g, e)) = got
                .q
                .iter()
                .zip(expected.q.iter())
                .enumerate()
                .find(|(_, (g, e))| !super::close(**g, **e, 1e-9))
                .expect("some entry differs");
            Ok(Some(format!(
                "Q_{{k+1}}({}, {}) is {g}, expected {e}{}",
                i % n,
                i / n,
                slip_hint(got.q.as_slice(), &slips, 1e-9)
            )))
        })();
        let context = format!("{n} states, {na} actions, {k} blocks, {per_pair} samples per pair");
        if let Some(report) = case_failure(name, case, &context, outcome) {
            return report;
        }
    }
    passed(name, cases)
}
