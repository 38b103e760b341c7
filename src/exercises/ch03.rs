//! Chapter 3: conjugate gradient, the Fisher-vector product and the line search.

use nalgebra::{DMatrix, DVector};
use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

use super::CheckReport;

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
