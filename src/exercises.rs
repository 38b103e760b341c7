//! Checkers for the notebooks' exercises.
//!
//! A student writes a function; the checker runs it next to the library's own on random inputs
//! and returns a [`CheckReport`] (it never panics, so a wrong attempt shows a message instead of
//! killing the kernel). A report displays itself in a notebook.

use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

use crate::rollout::discounted_return;

/// The outcome of checking a student's function.
#[derive(Debug, Clone, PartialEq)]
pub struct CheckReport {
    /// Exercise name.
    pub exercise: String,
    /// Cases tried.
    pub cases: usize,
    /// The first case that disagreed, described, or `None` if all agreed.
    pub first_failure: Option<String>,
}

impl CheckReport {
    /// True if every case agreed.
    pub fn passed(&self) -> bool {
        self.first_failure.is_none()
    }

    /// Shows the report as the value of a notebook cell.
    pub fn evcxr_display(&self) {
        println!("{self}");
    }
}

impl std::fmt::Display for CheckReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match &self.first_failure {
            None => write!(
                f,
                "✓ {}: all {} random cases agree with the library",
                self.exercise, self.cases
            ),
            Some(why) => write!(f, "✗ {}: {why}", self.exercise),
        }
    }
}

/// Checks a student's discounted return `R = Σ_t γᵗ r_t` against
/// [`crate::rollout::discounted_return`] on 200 random reward sequences (lengths 0–50, including
/// the empty episode) and discounts (including γ = 0 and γ = 1), to a relative tolerance of 1e-9.
pub fn check_discounted_return(student: impl Fn(&[f64], f64) -> f64) -> CheckReport {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(2024);
    let cases = 200;
    for case in 0..cases {
        let len = if case == 0 {
            0
        } else {
            rng.random_range(1..=50)
        };
        let rewards: Vec<f64> = (0..len).map(|_| rng.random_range(-2.0..2.0)).collect();
        let gamma = match case % 4 {
            0 => 1.0,
            1 => 0.0,
            _ => rng.random_range(0.5..1.0),
        };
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
