//! Chapter 3: conjugate gradient, the Fisher-vector product and the line search.

use nalgebra::{DMatrix, DVector};
use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

use super::{
    close, failed, norm_disagreement, passed, random_policy_case, setup_failed, CheckReport,
};
use crate::pg::trpo::{LineSearch, LineSearchOutcome};
use crate::policy::MlpPolicy;

/// The signature of a student's conjugate-gradient solver: given `v ↦ A v`, `b` and an
/// iteration count, return `x ≈ A⁻¹ b`.
pub type CgSolver =
    dyn Fn(&dyn Fn(&DVector<f64>) -> DVector<f64>, &DVector<f64>, usize) -> DVector<f64>;

/// Checks a student's conjugate gradient on 30 random symmetric positive-definite systems of
/// sizes 1 to 30 (condition number ≤ 40): with `d` iterations the answer must match a Cholesky
/// solve to a relative error of 1e-6 — the lecture's "converges in at most d steps".
pub fn check_conjugate_gradient(student: &CgSolver) -> CheckReport {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(2026);
    let name = "conjugate gradient".to_string();
    for d in 1..=30 {
        let q = crate::nn::orthogonal(d, d, 1.0, &mut rng);
        let eig = DVector::from_fn(d, |_, _| rng.random_range(0.5..20.0));
        let a = &q * DMatrix::from_diagonal(&eig) * q.transpose();
        let b = DVector::from_fn(d, |_, _| rng.random_range(-1.0..1.0));
        let exact = a.clone().cholesky().expect("SPD by construction").solve(&b);
        let got = student(&|v: &DVector<f64>| &a * v, &b, d);
        let err = if got.len() == d {
            (&got - &exact).norm() / exact.norm()
        } else {
            f64::INFINITY
        };
        let agrees = err <= 1e-6;
        if !agrees {
            return CheckReport {
                exercise: name,
                cases: d,
                first_failure: Some(format!(
                    "d = {d}: relative error {err:.3e} after {d} iterations (needs ≤ 1e-6){}",
                    if got.len() == d {
                        String::new()
                    } else {
                        format!("; yours has {} entries", got.len())
                    }
                )),
            };
        }
    }
    CheckReport {
        exercise: name,
        cases: 30,
        first_failure: None,
    }
}

/// The signature of a student's Fisher-vector product: `(policy, observations as columns, v) ↦
/// F v`, with `F` the Gauss-Newton Fisher `(1/N) Σ_i J_iᵀ M_i J_i` of the policy at the states.
pub type FvpFn = dyn Fn(&MlpPolicy, &DMatrix<f64>, &DVector<f64>) -> DVector<f64>;

/// Checks a student's Fisher-vector product `F v = (1/N) Σ_i J_iᵀ M_i J_i v` — `J_i = ∂φ_i/∂θ`
/// the Jacobian of state `i`'s distribution parameters (logits, or `[μ, log σ]`), `M_i` their
/// Fisher (`diag(p) − ppᵀ`, or `diag(1/σ², 2)`) — against the **explicit** matrix
/// [`crate::pg::npg::gauss_newton_fisher`] times `v`, on 30 random small policies (softmax and
/// Gaussian, with and without a hidden layer), 1–10 states and random directions `v` (and a unit
/// vector), to a relative tolerance of 1e-9 in norm. Names the slips: the `1/N` missing, `M`
/// left out (`Jᵀ J v`), and the sign flipped.
pub fn check_fisher_vector_product(student: &FvpFn) -> CheckReport {
    use crate::pg::npg::gauss_newton_fisher;
    let name = "Fisher-vector product";
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(2301);
    let cases = 30;
    for case in 0..cases {
        let c = match random_policy_case(&mut rng, name, case, 10) {
            Ok(c) => c,
            Err(report) => return report,
        };
        let (policy, obs, n) = (&c.policy, &c.obs, c.n);
        let d = policy.n_params();
        let v = if case == 2 {
            DVector::from_fn(d, |i, _| f64::from(u8::from(i == 0)))
        } else {
            DVector::from_fn(d, |_, _| rng.random_range(-1.0..1.0))
        };
        let fisher = gauss_newton_fisher(policy, obs);
        let expected = &fisher * &v;
        let got = student(policy, obs, &v);
        if let Some(why) = norm_disagreement(&got, &expected) {
            // Jᵀ J v / N: the Gauss-Newton form with M = I.
            let jv = policy.dist_param_jvp(obs, &v);
            let jtjv = policy.backprop_dist_grads(obs, |i, _| {
                jv.column(i).iter().map(|x| x / n as f64).collect()
            });
            let slips = [
                (
                    (&expected * n as f64).as_slice().to_vec(),
                    "N F v: the mean over the states (1/N) is missing",
                ),
                (
                    jtjv.as_slice().to_vec(),
                    "(1/N) Σ Jᵀ J v: the distribution's Fisher M_i is left out",
                ),
                ((-&expected).as_slice().to_vec(), "−F v: the sign flipped"),
            ];
            return c.failed(name, "states", why, &got, &slips);
        }
    }
    passed(name, cases)
}

/// The signature of a student's backtracking line search: `(θ_old, full step s, settings,
/// evaluate) ↦ outcome`, where `evaluate(θ)` returns the trial's `(surrogate gain, mean KL)`; the
/// arguments and result of [`crate::pg::trpo::backtracking_line_search`].
pub type LineSearchFn = dyn Fn(
    &DVector<f64>,
    &DVector<f64>,
    &LineSearch,
    &mut dyn FnMut(&DVector<f64>) -> (f64, f64),
) -> LineSearchOutcome;

/// Checks a student's TRPO line search against [`crate::pg::trpo::backtracking_line_search`]:
/// trials `θ_k = θ_old + βᵏ s` for `k = 0, …, max_backtracks`, the first with surrogate gain
/// `> 0` **and** mean KL `≤ δ` accepted; if none passes, `θ` is returned **unchanged** (bitwise
/// `θ_old`) with `accepted = false`, `backtracks = max_backtracks` and KL and gain 0.
///
/// 120 synthetic problems in 1–6 dimensions with a concave quadratic surrogate
/// `L(θ_old + Δ) − L(θ_old) = gᵀΔ − ½ c ‖Δ‖²` and a quadratic KL `½ κ ‖Δ‖²`: full steps that pass
/// at once, steps that must shrink for the KL, steps that overshoot the surrogate's maximum, and
/// directions that ascend nothing (every trial fails). The accepted θ must match to 1e-12
/// relative and the flags exactly. The report names the slip: a trial accepted whose gain is not
/// positive (the surrogate test missing) or whose KL exceeds δ (the KL test missing), a later
/// trial taken when an earlier one passed, and a rejected search that moved θ.
pub fn check_line_search(student: &LineSearchFn) -> CheckReport {
    let name = "TRPO line search";
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(2302);
    let cases = 120;
    for case in 0..cases {
        let d = rng.random_range(1..=6);
        let theta_old: DVector<f64> = DVector::from_fn(d, |_, _| rng.random_range(-1.0..1.0));
        let g: DVector<f64> = DVector::from_fn(d, |_, _| rng.random_range(-1.0..1.0));
        let search = LineSearch {
            max_kl: rng.random_range(0.005..0.05),
            backtrack_ratio: rng.random_range(0.5..0.9),
            max_backtracks: rng.random_range(0..=10),
        };
        // The full step along ±g, sized so the quadratic KL at k = 0 is δ times a factor that
        // decides the case: ≤ 1 passes the KL at once, > 1 needs backtracking for the KL.
        let kappa = rng.random_range(0.5..2.0);
        let kl_factor = match case % 4 {
            0 => rng.random_range(0.2..1.0),
            _ => rng.random_range(1.0..30.0),
        };
        let length = (2.0 * search.max_kl * kl_factor / kappa).sqrt();
        let sign = if case % 5 == 4 { -1.0 } else { 1.0 };
        let step = &g * (sign * length / g.norm().max(1e-12));
        // The surrogate's curvature: small (the step improves it) or large (it overshoots).
        let c = if case % 3 == 2 {
            rng.random_range(2.0..6.0) * g.norm() / length
        } else {
            rng.random_range(0.0..0.5) * g.norm() / length
        };
        let gain_kl = |theta: &DVector<f64>| -> (f64, f64) {
            let delta = theta - &theta_old;
            let dd = delta.norm_squared();
            (g.dot(&delta) - 0.5 * c * dd, 0.5 * kappa * dd)
        };
        let expected =
            crate::pg::trpo::backtracking_line_search(&theta_old, &step, &search, &mut |t| {
                Ok(gain_kl(t))
            });
        let expected = match expected {
            Ok(o) => o,
            Err(e) => return setup_failed(name, case, e),
        };
        let got = student(&theta_old, &step, &search, &mut |t| gain_kl(t));
        let theta_agrees = got.theta.len() == d
            && (&got.theta - &expected.theta).norm() <= 1e-12 * expected.theta.norm().max(1.0);
        let flags_agree =
            got.accepted == expected.accepted && got.backtracks == expected.backtracks;
        let values_agree = close(got.kl, expected.kl, 1e-9) && close(got.gain, expected.gain, 1e-9);
        if theta_agrees && flags_agree && values_agree {
            continue;
        }
        let describe = format!(
            "case {case}: d = {d}, δ = {:.4}, β = {:.3}, {} backtracks allowed",
            search.max_kl, search.backtrack_ratio, search.max_backtracks
        );
        let expected_text = if expected.accepted {
            format!("trial {} accepted", expected.backtracks)
        } else {
            "no trial passes".to_string()
        };
        // What the student's θ is, judged by the true surrogate and KL.
        let hint = if !expected.accepted && got.theta != theta_old {
            " — no trial passed, yet your θ moved: a rejected search must return θ_old itself"
                .to_string()
        } else if got.accepted && got.theta.len() == d {
            let (gain, kl) = gain_kl(&got.theta);
            if gain <= 0.0 {
                format!(
                    " — your accepted θ has surrogate gain {gain:.3e} ≤ 0: the test that the \
                     surrogate improves is missing"
                )
            } else if kl > search.max_kl {
                format!(" — your accepted θ has KL {kl:.3e} > δ: the KL test is missing")
            } else if expected.accepted && got.backtracks > expected.backtracks {
                format!(
                    " — trial {} already passed both tests: take the first that does",
                    expected.backtracks
                )
            } else {
                String::new()
            }
        } else {
            String::new()
        };
        return failed(
            name,
            case + 1,
            format!(
                "{describe}: {expected_text} (KL {:.4e}, gain {:.4e}); yours: accepted {}, \
                 backtracks {}, KL {:.4e}, gain {:.4e}{}{hint}",
                expected.kl,
                expected.gain,
                got.accepted,
                got.backtracks,
                got.kl,
                got.gain,
                if theta_agrees { "" } else { ", θ differs" },
            ),
        );
    }
    passed(name, cases)
}
