//! Chapter 4: GAE and PPO's clipped losses.

use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

use super::{per_step_disagreement, CheckReport};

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
