//! Chapter 3's asserted claims, measured:
//!
//! - the trajectory importance ratio `W_T = Π π′/π` has mean 1 and a second moment that grows
//!   geometrically with the horizon: the exact recursion matches the one-state closed form
//!   `(1 + χ²)^T` and Monte Carlo on a 6-state MDP;
//! - the performance-difference lemma holds to rounding and TRPO's lower bound holds, for random
//!   policy pairs on random MDPs; the surrogate agrees with `J` to second order;
//! - a fixed natural step and a KL-sized one under little damping overshoot the trust region and
//!   lose the return TRPO's line search keeps on CartPole-v1.

use nalgebra::DMatrix;
use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use rlbook::env::tabular::FiniteMdp;
use rlbook::experiments::exact_claims::*;
use rlbook::experiments::frontiers::random_logits;
use rlbook::mbrl::paml::softmax_policy;

#[test]
fn one_state_ratio_moments_are_one_plus_chi_square_to_the_horizon() {
    let mdp = FiniteMdp::random(1, 3, 0.9, 5).unwrap();
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(5);
    let pi = softmax_policy(&random_logits(&mdp, 1.0, &mut rng));
    let target = softmax_policy(&random_logits(&mdp, 1.0, &mut rng));
    let chi2: f64 = (0..3)
        .map(|a| target[(0, a)].powi(2) / pi[(0, a)])
        .sum::<f64>()
        - 1.0;
    let m = ratio_second_moments(&mdp, &pi, &target, 50).unwrap();
    for (t, x) in m.iter().enumerate() {
        let closed = (1.0 + chi2).powi(t as i32);
        assert!(
            (x - closed).abs() <= 1e-12 * closed,
            "T = {t}: {x} vs {closed}"
        );
    }
}

/// Samples `W_T` for `episodes` trajectories of `T` steps under `pi` from the tables.
fn sampled_ratios(
    mdp: &FiniteMdp,
    pi: &DMatrix<f64>,
    target: &DMatrix<f64>,
    horizon: usize,
    episodes: usize,
    seed: u64,
) -> Vec<f64> {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let draw = |rng: &mut Xoshiro256PlusPlus, probs: Vec<f64>| {
        let u: f64 = rng.random();
        let mut acc = 0.0;
        for (i, p) in probs.iter().enumerate() {
            acc += p;
            if u < acc {
                return i;
            }
        }
        probs.len() - 1
    };
    let n = mdp.n_states();
    (0..episodes)
        .map(|_| {
            let mut s = draw(&mut rng, mdp.initial().to_vec());
            let mut w = 1.0;
            for _ in 0..horizon {
                let a = draw(&mut rng, pi.row(s).iter().copied().collect());
                w *= target[(s, a)] / pi[(s, a)];
                s = draw(&mut rng, (0..n).map(|s2| mdp.p(s, a, s2)).collect());
            }
            w
        })
        .collect()
}

#[test]
fn ratio_moments_match_monte_carlo_and_grow_geometrically() {
    let mdp = claims_mdp().unwrap();
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(1);
    let z = random_logits(&mdp, 1.0, &mut rng);
    let noise = random_logits(&mdp, 1.0, &mut rng);
    let pi = softmax_policy(&z);
    let target = softmax_policy(&(&z + &noise * 0.2));
    let exact = ratio_second_moments(&mdp, &pi, &target, 500).unwrap();
    for horizon in [1, 5, 20] {
        let w = sampled_ratios(&mdp, &pi, &target, horizon, 200_000, 7 + horizon as u64);
        let w2: Vec<f64> = w.iter().map(|x| x * x).collect();
        // Sample means within 5 of their own standard errors (a correct value fails with
        // probability 6e-7 per check; the heavy right tail of W² makes the SE itself noisy, so
        // 5 rather than 3).
        let (m1, se1) = rlbook::stats::mean_se(&w);
        let (m2, se2) = rlbook::stats::mean_se(&w2);
        assert!(
            (m1 - 1.0).abs() < 5.0 * se1,
            "E[W_{horizon}] = {m1} ± {se1}"
        );
        assert!(
            (m2 - exact[horizon]).abs() < 5.0 * se2,
            "E[W²_{horizon}] = {m2} ± {se2} vs exact {}",
            exact[horizon]
        );
    }
    for t in 1..exact.len() {
        assert!(exact[t] > exact[t - 1], "E[W²] must grow: T = {t}");
    }
    // Geometric: the per-step factor settles (to M's spectral radius) and exceeds 1.
    let rate = |t: usize| exact[t + 1] / exact[t];
    assert!((rate(499) - rate(250)).abs() < 1e-9 * rate(250));
    assert!(rate(499) > 1.0 + 1e-3, "per-step growth {}", rate(499));
}

#[test]
fn performance_difference_lemma_is_exact_and_the_trpo_bound_holds() {
    let mut checked = 0;
    for (mdp_seed, gamma) in [(1, 0.5), (2, 0.9), (3, 0.99), (4, 0.9)] {
        let mdp = FiniteMdp::random(5, 3, gamma, mdp_seed).unwrap();
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(mdp_seed);
        for scale in [0.05, 0.3, 1.0, 3.0] {
            for _ in 0..8 {
                let z = random_logits(&mdp, 1.0, &mut rng);
                let z_new = &z + random_logits(&mdp, scale, &mut rng);
                let b =
                    surrogate_bound(&mdp, &softmax_policy(&z), &softmax_policy(&z_new)).unwrap();
                // Both sides come from linear solves with condition number ≤ (1 + γ)/(1 − γ) ≤
                // 200 on values ≤ 1/(1 − γ) = 100: rounding ≲ 1e-16 · 200 · 100 per solve.
                assert!(
                    (b.pdl_gain - b.j_gain).abs() < 1e-10,
                    "PDL: {} vs {}",
                    b.pdl_gain,
                    b.j_gain
                );
                assert!(b.j_gain >= b.tv_bound() - 1e-10, "TV bound broken: {b:?}");
                assert!(b.j_gain >= b.kl_bound() - 1e-10, "KL bound broken: {b:?}");
                assert!(b.tv_bound() >= b.kl_bound(), "Pinsker: {b:?}");
                checked += 1;
            }
        }
    }
    assert_eq!(checked, 128);
}

#[test]
fn the_surrogate_agrees_with_j_to_second_order_and_the_bound_can_guarantee_a_gain() {
    let mdp = claims_mdp().unwrap();
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(2);
    let z = random_logits(&mdp, 1.0, &mut rng);
    let d = random_logits(&mdp, 1.0, &mut rng);
    let pi = softmax_policy(&z);
    let err = |step: f64| {
        let b = surrogate_bound(&mdp, &pi, &softmax_policy(&(&z + &d * step))).unwrap();
        (b.j_gain - b.surrogate_gain).abs()
    };
    // An O(α²) error quarters when α halves (up to the O(α³) term).
    let ratio = err(1e-2) / err(5e-3);
    assert!((ratio - 4.0).abs() < 0.2, "error ratio {ratio}");
    let line = bound_line(41, 1).unwrap();
    assert!(
        line.iter().any(|(_, b)| b.kl_bound() > 0.0),
        "the bound never certifies a gain"
    );
    for (a, b) in &line {
        assert!(b.j_gain >= b.kl_bound() - 1e-12, "α = {a}");
        assert!((b.pdl_gain - b.j_gain).abs() < 1e-12, "α = {a}");
    }
}

#[test]
fn bad_policies_are_refused_with_the_field_named() {
    let mdp = claims_mdp().unwrap();
    let mut pi = DMatrix::from_element(6, 3, 1.0 / 3.0);
    let target = pi.clone();
    pi[(2, 1)] = 0.0;
    pi[(2, 0)] = 2.0 / 3.0;
    let err = ratio_second_moments(&mdp, &pi, &target, 3)
        .unwrap_err()
        .to_string();
    assert!(err.contains("behaviour[2][1]"), "{err}");
    let bad = DMatrix::from_element(6, 2, 0.5);
    let err = ratio_second_moments(&mdp, &bad, &target, 3)
        .unwrap_err()
        .to_string();
    assert!(err.contains("pi"), "{err}");
    let err = surrogate_bound(&mdp.with_gamma(1.0).unwrap(), &target, &target)
        .unwrap_err()
        .to_string();
    assert!(err.contains("gamma"), "{err}");
}

#[test]
fn natural_steps_without_the_line_search_overshoot_and_lose_what_trpo_keeps() {
    let configs = overshoot_configs(OVERSHOOT_STEPS);
    let runs = overshoot_runs(&configs, &OVERSHOOT_SEEDS).unwrap();
    let of =
        |k: usize| -> Vec<&StepRun> { runs.iter().filter(|r| r.label == configs[k].0).collect() };
    let final_return = |r: &StepRun| {
        let last: Vec<f64> = r.returns.iter().rev().take(5).copied().collect();
        rlbook::stats::mean(&last)
    };
    let largest = |r: &StepRun| r.kl.iter().copied().fold(0.0, f64::max);
    let (fixed, kl_sized, trpo) = (of(0), of(1), of(2));
    assert_eq!(trpo.len(), OVERSHOOT_SEEDS.len());
    for r in &trpo {
        // The line search's guarantee, and that it had work to do.
        assert!(
            largest(r) <= OVERSHOOT_MAX_KL,
            "TRPO seed {}: {}",
            r.seed,
            largest(r)
        );
        assert!(r.shortened > 0, "TRPO seed {} never backtracked", r.seed);
    }
    for r in fixed.iter().chain(&kl_sized) {
        assert!(
            largest(r) > 2.0 * OVERSHOOT_MAX_KL,
            "{} seed {}: largest step KL {}",
            r.label,
            r.seed,
            largest(r)
        );
    }
    // Paired by seed (same seed, same first batch): TRPO's final return minus the natural
    // step's, whose mean must exceed twice its standard error over the 5 seeds (one-sided t-test
    // at about the 5% level with 4 degrees of freedom needs 2.13; we ask 2).
    for npg in [&fixed, &kl_sized] {
        let diffs: Vec<f64> = trpo
            .iter()
            .zip(npg.iter())
            .map(|(t, n)| {
                assert_eq!(t.seed, n.seed);
                final_return(t) - final_return(n)
            })
            .collect();
        let (m, se) = rlbook::stats::mean_se(&diffs);
        assert!(
            m > 2.0 * se,
            "{}: TRPO − NPG = {m} ± {se} ({diffs:?})",
            npg[0].label
        );
    }
}
