//! Chapter 2 — variance reduction. The lecture's claims, checked against exact answers:
//!
//! - the exact policy gradient (policy gradient theorem with the exact visitation) is the
//!   derivative of the exact `J(θ)`;
//! - every estimator — total return, reward-to-go, and each baseline — is unbiased: its mean over
//!   many batches agrees with the exact gradient within a confidence interval from the samples;
//! - reward-to-go has lower variance than the total return, and a learned state-value baseline
//!   lower still, by margins far outside sampling noise (finite MDP and CartPole);
//! - shifting every reward by a constant inflates the vanilla estimator's variance and leaves the
//!   baselined ones unchanged ("susceptible to scale variations");
//! - on Sutton & Barto's short corridor the optimum is p ≈ 0.59 with v ≈ −11.6, and REINFORCE with
//!   a baseline approaches it faster than without.
//!
//! Every sample is drawn from fixed seeds; the tolerances are multiples of standard errors
//! computed from the same samples.

use nalgebra::DVector;
use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};
use rand_xoshiro::Xoshiro256PlusPlus;
use rlbook::env::tabular::{short_corridor, short_corridor_value, Featurized};
use rlbook::exact::expected_return;
use rlbook::experiments::ch02::*;
use rlbook::nn::Activation;
use rlbook::pg::estimators::Estimator;
use rlbook::pg::exact_gradient::policy_gradient_exact;
use rlbook::policy::MlpPolicy;

fn stats_of(stats: &[EstimatorStats], e: Estimator) -> &EstimatorStats {
    stats.iter().find(|s| s.estimator == e).unwrap()
}

fn fd_check(policy: &MlpPolicy, env: &Featurized) {
    let (_, grad) = policy_gradient_exact(policy, env).unwrap();
    let theta = policy.params();
    let h = 1e-5;
    let j_at = |t: &DVector<f64>| {
        let mut p = policy.clone();
        p.set_params(t).unwrap();
        policy_gradient_exact(&p, env).unwrap().0
    };
    let fd = DVector::from_fn(theta.len(), |i, _| {
        let (mut a, mut b) = (theta.clone(), theta.clone());
        a[i] += h;
        b[i] -= h;
        (j_at(&a) - j_at(&b)) / (2.0 * h)
    });
    let err = (&grad - &fd).amax();
    assert!(
        err < 1e-7,
        "exact gradient vs finite differences: max error {err:e}"
    );
}

#[test]
fn exact_gradient_is_the_derivative_of_the_exact_return() {
    let env = Featurized::one_hot(random_layered_mdp(5, 3, 3, 0.0, 7));
    fd_check(&random_tabular_policy(&env, 8).unwrap(), &env);
    // Through a hidden layer: the chain rule runs through the network's backward pass.
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(3);
    let obs = rlbook::env::Space::Box {
        low: vec![0.0; 16],
        high: vec![1.0; 16],
    };
    let acts = rlbook::env::Space::Discrete { n: 3 };
    let mut mlp = MlpPolicy::for_spaces(&obs, &acts, &[6], Activation::Tanh, &mut rng).unwrap();
    let theta = DVector::from_fn(mlp.n_params(), |_, _| StandardNormal.sample(&mut rng));
    mlp.set_params(&theta).unwrap();
    fd_check(&mlp, &env);
    // The short corridor (γ = 1, episodic, one shared feature).
    let corridor = short_corridor();
    let mut p = MlpPolicy::linear_softmax(1, 2).unwrap();
    p.set_params(&DVector::from_vec(vec![0.3, -0.2])).unwrap();
    fd_check(&p, &corridor);
}

#[test]
fn every_estimator_is_unbiased_and_variance_falls_with_each_step() {
    let m = measure_finite_mdp(0.0, 1000, 10).unwrap();
    // Bonferroni over the 48 coordinates at a family-wise level of 1e-3: z = 4.26. A coordinate
    // with zero spread (the terminal state's, never acted in) must be exactly zero.
    for s in &m.stats {
        let z = s.max_z(&m.exact_gradient);
        assert!(z < 4.26, "{}: max |z| = {z:.2}", s.estimator.name());
        for k in 0..m.exact_gradient.len() {
            if s.std_error[k] == 0.0 {
                assert_eq!(s.mean[k], 0.0);
                assert!(m.exact_gradient[k].abs() < 1e-12);
            }
        }
    }
    let total = stats_of(&m.stats, Estimator::TotalReturn);
    let rtg = stats_of(&m.stats, Estimator::RewardToGo);
    let baseline = stats_of(&m.stats, Estimator::ValueBaseline);
    for (a, b) in [(total, rtg), (rtg, baseline)] {
        let (gap, se) = a.variance_gap(b);
        assert!(
            gap > 10.0 * se,
            "{} − {}: {gap:.4} ± {se:.4}",
            a.estimator.name(),
            b.estimator.name()
        );
    }
}

#[test]
fn a_reward_shift_inflates_the_vanilla_variance_but_not_the_baselined() {
    let plain = measure_finite_mdp(0.0, 600, 10).unwrap();
    let shifted = measure_finite_mdp(10.0, 600, 10).unwrap();
    let ratio =
        |e| stats_of(&shifted.stats, e).total_variance / stats_of(&plain.stats, e).total_variance;
    assert!(
        ratio(Estimator::TotalReturn) > 50.0,
        "vanilla ×{:.1}",
        ratio(Estimator::TotalReturn)
    );
    // Every episode has the same length, so a batch baseline absorbs the shift exactly...
    for e in [Estimator::MeanBaseline, Estimator::TimeBaseline] {
        assert!((ratio(e) - 1.0).abs() < 1e-6, "{}: ×{}", e.name(), ratio(e));
    }
    // ...and the learned one up to its fitting error.
    let learned = ratio(Estimator::ValueBaseline);
    assert!(
        (learned - 1.0).abs() < 0.1,
        "learned baseline ×{learned:.3}"
    );
}

#[test]
fn on_cartpole_reward_to_go_and_a_learned_baseline_each_lower_the_variance() {
    let stats = measure_cartpole(0.0, 10, 400, 10).unwrap();
    let total = stats_of(&stats, Estimator::TotalReturn);
    let rtg = stats_of(&stats, Estimator::RewardToGo);
    let baseline = stats_of(&stats, Estimator::ValueBaseline);
    for (a, b) in [(total, rtg), (rtg, baseline)] {
        let (gap, se) = a.variance_gap(b);
        assert!(
            gap > 5.0 * se,
            "{} − {}: {gap:.1} ± {se:.1}",
            a.estimator.name(),
            b.estimator.name()
        );
    }
}

#[test]
fn the_short_corridor_optimum_and_the_baseline_speed_up() {
    let (_, _, p_star, v_star) = corridor_value_curve();
    assert!((p_star - 0.59).abs() < 0.01, "p* = {p_star}");
    assert!((v_star + 11.6).abs() < 0.1, "v* = {v_star}");
    // The closed form agrees with exact policy evaluation of the MDP.
    let corridor = short_corridor();
    for p in [0.1, 0.3, 0.59, 0.8] {
        let pi = nalgebra::DMatrix::from_fn(4, 2, |_, a| if a == 1 { p } else { 1.0 - p });
        let j = expected_return(corridor.mdp(), &pi).unwrap();
        assert!((j - short_corridor_value(p)).abs() < 1e-9, "p = {p}: {j}");
    }

    let [plain, with_baseline] = FIGURE_13_2;
    let runs = 40;
    let window = |r: &[Vec<f64>]| -> Vec<f64> {
        r.iter()
            .map(|x| x[100..300].iter().sum::<f64>() / 200.0)
            .collect()
    };
    let a = window(&corridor_runs(plain, runs, 300, 2).unwrap());
    let b = window(&corridor_runs(with_baseline, runs, 300, 2).unwrap());
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let se = |v: &[f64]| {
        let m = mean(v);
        (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (v.len() - 1) as f64 / v.len() as f64)
            .sqrt()
    };
    let (ma, mb) = (mean(&a), mean(&b));
    let gap_se = (se(&a).powi(2) + se(&b).powi(2)).sqrt();
    assert!(
        mb - ma > 5.0 * gap_se,
        "episodes 100–300: without {ma:.2}, with baseline {mb:.2} (± {gap_se:.2})"
    );
    assert!(
        mb > v_star - 1.5,
        "with a baseline the return is near the optimum: {mb:.2}"
    );
}
