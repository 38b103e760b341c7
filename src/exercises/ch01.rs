//! Chapter 1: the return, the score function and the REINFORCE gradient.

use rand::SeedableRng;
use rand_xoshiro::Xoshiro256PlusPlus;

use super::{random_rewards, CheckReport};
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
