//! Chapter 7: the PAML loss and its gradient in the model.

use nalgebra::{DMatrix, DVector};
use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

use super::CheckReport;

/// A student's PAML loss: `(true MDP, model MDP, π) ↦ ‖∇_z J_P(π) − ∇_z J_P̂(π)‖²` for a
/// tabular softmax policy with logits `z` (the model MDP has the true rewards, discount and start).
pub type PamlLossFn =
    dyn Fn(&crate::env::tabular::FiniteMdp, &crate::env::tabular::FiniteMdp, &DMatrix<f64>) -> f64;

/// Checks a student's PAML loss against [`crate::mbrl::paml::paml_loss`] on 40 random cases —
/// random MDPs of 3–10 states and 2–3 actions, `γ ∈ [0.5, 0.95]`, softmax block models (tabular
/// or aggregated) with random logits, random softmax policies — to a relative tolerance of 1e-9.
/// A wrong answer is compared with the usual slips, step by step (the norm without the square,
/// the normalized visitation `d = (1 − γ) η` in place of `η`, `Q` in place of the advantage, the
/// factor `π(a|x)` dropped) and the report names the first step that matches.
pub fn check_paml_loss(student: &PamlLossFn) -> CheckReport {
    use crate::exact::{logit_gradient, policy_evaluation, q_from_v, state_visitation};
    use crate::mbrl::model_class::BlockClass;
    use crate::mbrl::paml::{paml_loss, softmax_policy, SoftmaxBlockModel};
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(2029);
    let name = "PAML loss".to_string();
    let cases = 40;
    for case in 0..cases {
        let n = rng.random_range(3..=10);
        let na = rng.random_range(2..=3);
        let gamma = rng.random_range(0.5..0.95);
        let k = if case % 2 == 0 {
            n
        } else {
            rng.random_range(1..=n)
        };
        let logits: Vec<DVector<f64>> = (0..n * na)
            .map(|_| DVector::from_fn(k, |_, _| rng.random_range(-2.0..2.0)))
            .collect();
        let z = DMatrix::from_fn(n, na, |_, _| rng.random_range(-1.5..1.5));
        let outcome = (|| -> crate::Result<(f64, f64, String)> {
            let mdp = crate::env::tabular::FiniteMdp::random(n, na, gamma, 4000 + case as u64)?;
            let class = BlockClass::contiguous(n, k)?;
            let model = SoftmaxBlockModel::from_logits(&class, na, logits.clone())?;
            let model_mdp = model.to_mdp(&mdp)?;
            let pi = softmax_policy(&z);
            let target = logit_gradient(&mdp, &pi)?;
            let expected = paml_loss(&model, &mdp, &pi, &target)?;
            let got = student(&mdp, &model_mdp, &pi);
            // The usual slips: the gradient built with one step changed, in both MDPs.
            let variant =
                |m: &crate::env::tabular::FiniteMdp, step: usize| -> crate::Result<DMatrix<f64>> {
                    let v = policy_evaluation(m, &pi)?;
                    let q = q_from_v(m, &v)?;
                    let eta = state_visitation(m, &pi)?;
                    Ok(DMatrix::from_fn(n, na, |x, a| {
                        let weight = if step == 1 {
                            (1.0 - gamma) * eta[x]
                        } else {
                            eta[x]
                        };
                        let adv = if step == 2 {
                            q[(x, a)]
                        } else {
                            q[(x, a)] - v[x]
                        };
                        let prob = if step == 3 { 1.0 } else { pi[(x, a)] };
                        weight * prob * adv
                    }))
                };
            let mut slips = vec![(
                expected.sqrt(),
                "the norm ‖·‖ without the square".to_string(),
            )];
            for (step, what) in [
                (1, "the normalized visitation d = (1 − γ) η in place of η"),
                (2, "Q(x,a) in place of the advantage Q(x,a) − V(x)"),
                (3, "the gradient without the factor π(a|x)"),
            ] {
                let l = (variant(&model_mdp, step)? - variant(&mdp, step)?).norm_squared();
                slips.push((l, what.to_string()));
            }
            let hint = slips
                .iter()
                .find(|(v, _)| (got - v).abs() <= 1e-9 * v.abs().max(1e-12))
                .map_or(String::new(), |(_, what)| format!(" — yours equals {what}"));
            Ok((got, expected, hint))
        })();
        let (got, expected, hint) = match outcome {
            Ok(v) => v,
            Err(e) => {
                return CheckReport {
                    exercise: name,
                    cases: case + 1,
                    first_failure: Some(format!("the checker could not set up a case: {e}")),
                }
            }
        };
        // Relative 1e-9, with an absolute floor at 1e-15 for losses that are nearly 0 (a NaN
        // agrees with nothing).
        let agrees = (got - expected).abs() <= 1e-9 * expected.abs() + 1e-15;
        if !agrees {
            return CheckReport {
                exercise: name,
                cases: case + 1,
                first_failure: Some(format!(
                    "case {case}: {n} states, {na} actions, {k} blocks, γ = {gamma:.3}: yours \
                     {got}, expected {expected}{hint}"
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
