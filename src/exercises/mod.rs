//! Checkers for the notebooks' exercises, one file per chapter.
//!
//! A student writes a function; the checker runs it next to the library's own on random inputs
//! and edge cases and returns a [`CheckReport`] (it never panics on a wrong answer, so a wrong
//! attempt shows a message instead of killing the kernel). Where a wrong answer matches a common
//! slip, the report names the slip. A report displays itself in a notebook.
//!
//! | chapter | checkers |
//! |---|---|
//! | 1 | [`check_discounted_return`] |
//! | 2 | [`check_reward_to_go`] |
//! | 3 | [`check_conjugate_gradient`] |
//! | 4 | [`check_gae`] |
//! | 5 | [`check_dyna_planning`] |
//! | 6 | [`check_vaml_loss`] |
//! | 7 | [`check_paml_loss`] |
//! | robots | [`check_pendulum_energy`] |

use rand::RngExt;
use rand_xoshiro::Xoshiro256PlusPlus;

mod ch01;
mod ch02;
mod ch03;
mod ch04;
mod ch05;
mod ch06;
mod ch07;
mod robots;

pub use ch01::*;
pub use ch02::*;
pub use ch03::*;
pub use ch04::*;
pub use ch05::*;
pub use ch06::*;
pub use ch07::*;
pub use robots::*;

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

/// A random test episode for case `case`: the first is empty; lengths 1–50; rewards in
/// `[−2, 2)`; `γ` cycles through 1, 0 and two draws from `[0.5, 1)`.
pub(crate) fn random_rewards(rng: &mut Xoshiro256PlusPlus, case: usize) -> (Vec<f64>, f64) {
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
    (rewards, gamma)
}

/// Where a student's per-step answer first departs from the library's: a wrong length, or the
/// first step whose value differs by more than 1e-9 relative (a NaN counts as a difference).
pub(crate) fn per_step_disagreement(got: &[f64], expected: &[f64]) -> Option<String> {
    if got.len() != expected.len() {
        return Some(format!(
            "yours has {} entries, expected one per step",
            got.len()
        ));
    }
    (0..got.len())
        .find(|&t| {
            let agrees = (got[t] - expected[t]).abs() <= 1e-9 * expected[t].abs().max(1.0);
            !agrees
        })
        .map(|t| format!("at t = {t} yours {}, expected {}", got[t], expected[t]))
}
