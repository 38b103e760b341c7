//! Chapter 2: reward-to-go and baselines.

use rand::SeedableRng;
use rand_xoshiro::Xoshiro256PlusPlus;

use super::{per_step_disagreement, random_rewards, CheckReport};
use crate::pg::estimators::reward_to_go;

/// Checks a student's reward-to-go `G_t = Σ_{t' ≥ t} γ^{t'−t} r_{t'}` (one value per step)
/// against [`crate::pg::estimators::reward_to_go`] on 200 random reward sequences, to a relative
/// tolerance of 1e-9.
pub fn check_reward_to_go(student: impl Fn(&[f64], f64) -> Vec<f64>) -> CheckReport {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(2025);
    let cases = 200;
    let name = "reward-to-go".to_string();
    for case in 0..cases {
        let (rewards, gamma) = random_rewards(&mut rng, case);
        let expected = reward_to_go(&rewards, gamma);
        let got = student(&rewards, gamma);
        if let Some(why) = per_step_disagreement(&got, &expected) {
            return CheckReport {
                exercise: name,
                cases: case + 1,
                first_failure: Some(format!(
                    "case {case}: {} rewards, gamma {gamma:.3}: {why}",
                    rewards.len()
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
