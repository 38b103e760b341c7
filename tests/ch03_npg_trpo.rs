//! Chapter 3 — the natural policy gradient and TRPO. The lecture's claims, checked:
//!
//! - the Fisher-vector products (empirical `(1/N)Gᵀ(Gv)` and Gauss-Newton `JᵀMJv`) equal the
//!   explicit matrices times `v`, and the Gauss-Newton Fisher is the Hessian of the mean KL at
//!   `θ_old` (finite differences);
//! - conjugate gradient reaches the explicit natural direction;
//! - natural steps are covariant: under `θ = Aφ` they move the policy identically, vanilla steps
//!   do not;
//! - every TRPO step the line search accepts has mean KL ≤ δ and a positive surrogate gain, and a
//!   rejected search leaves θ unchanged;
//! - TRPO solves CartPole (≥ 475).

use nalgebra::{DMatrix, DVector};
use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};
use rand_xoshiro::Xoshiro256PlusPlus;
use rayon::prelude::*;
use rlbook::env::make;
use rlbook::experiments::ch03::*;
use rlbook::nn::Activation;
use rlbook::pg::estimators::{batch_weights, Estimator};
use rlbook::pg::npg::*;
use rlbook::pg::reinforce::{Reinforce, ReinforceConfig};
use rlbook::pg::trpo::{trust_region_step, TrustRegionConfig};
use rlbook::policy::MlpPolicy;
use rlbook::rollout::{collect_episodes, EpisodeBatch};

fn setup(env_name: &str, seed: u64) -> (MlpPolicy, EpisodeBatch) {
    let mut env = make(env_name).unwrap();
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let mut policy = MlpPolicy::for_spaces(
        &env.observation_space(),
        &env.action_space(),
        &[5],
        Activation::Tanh,
        &mut rng,
    )
    .unwrap();
    // Move off the near-uniform initialization so that the Fisher is not trivial.
    let theta = policy.params().map(|t| {
        let z: f64 = StandardNormal.sample(&mut rng);
        t + 0.3 * z
    });
    policy.set_params(&theta).unwrap();
    let mut seeds = Xoshiro256PlusPlus::seed_from_u64(seed + 1);
    let batch = collect_episodes(env.as_mut(), &policy, 3, &mut seeds, &mut rng).unwrap();
    (policy, batch)
}

fn random_vector(d: usize, seed: u64) -> DVector<f64> {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    DVector::from_fn(d, |_, _| StandardNormal.sample(&mut rng))
}

#[test]
fn fisher_vector_products_match_the_explicit_matrices() {
    for env in ["cartpole", "pendulum"] {
        let (policy, batch) = setup(env, 1);
        let obs = batch.obs_matrix();
        let v = random_vector(policy.n_params(), 2);
        let scores = policy.per_sample_scores(&obs, &batch.actions());
        let fe = empirical_fisher(&scores);
        assert!((empirical_fvp(&scores, &v) - &fe * &v).norm() < 1e-10 * (&fe * &v).norm());
        let fg = gauss_newton_fisher(&policy, &obs);
        assert!(
            (gauss_newton_fvp(&policy, &obs, &v) - &fg * &v).norm() < 1e-10 * (&fg * &v).norm()
        );
        assert!(
            (&fg - fg.transpose()).amax() < 1e-10,
            "{env}: F is symmetric"
        );
    }
}

#[test]
fn gauss_newton_fisher_is_the_hessian_of_the_mean_kl() {
    for env in ["cartpole", "pendulum"] {
        let (policy, batch) = setup(env, 3);
        let obs = batch.obs_matrix();
        let old = policy.dists(&obs);
        let theta = policy.params();
        let d = theta.len();
        let h = 1e-5;
        let grad_at = |t: &DVector<f64>| {
            let mut p = policy.clone();
            p.set_params(t).unwrap();
            grad_mean_kl(&old, &p, &obs)
        };
        let mut hessian = DMatrix::zeros(d, d);
        for j in 0..d {
            let (mut a, mut b) = (theta.clone(), theta.clone());
            a[j] += h;
            b[j] -= h;
            hessian.set_column(j, &((grad_at(&a) - grad_at(&b)) / (2.0 * h)));
        }
        let fisher = gauss_newton_fisher(&policy, &obs);
        let err = (&hessian - &fisher).amax() / fisher.amax();
        assert!(err < 1e-6, "{env}: relative error {err:e}");
        // The gradient of the KL vanishes at θ_old: the KL is second order in the step.
        assert!(grad_at(&theta).amax() < 1e-12);
    }
}

#[test]
fn conjugate_gradient_reaches_the_explicit_natural_direction() {
    let (policy, batch) = setup("cartpole", 5);
    let obs = batch.obs_matrix();
    let g = random_vector(policy.n_params(), 6);
    let fvp = |v: &DVector<f64>| gauss_newton_fvp(&policy, &obs, v);
    let (exact, _, res_exact) = natural_direction(&fvp, &g, Solver::Cholesky, 1e-3).unwrap();
    let d = policy.n_params();
    let (cg, iterations, res_cg) = natural_direction(
        &fvp,
        &g,
        Solver::ConjugateGradient { iterations: 3 * d },
        1e-3,
    )
    .unwrap();
    assert!(
        res_exact < 1e-9 && res_cg < 1e-9,
        "{res_exact:e} {res_cg:e}"
    );
    assert!(iterations <= 3 * d);
    let gap = (&exact - &cg).norm() / exact.norm();
    assert!(gap < 1e-6, "relative gap {gap:e}");
}

#[test]
fn natural_steps_are_covariant_and_vanilla_steps_are_not() {
    let trials = covariance_trials(7).unwrap();
    for t in &trials {
        // Solver tolerance: the two natural results agree to rounding.
        assert!(t.natural_kl < 1e-12, "natural: {t:?}");
        // A with condition 1 is orthogonal, AAᵀ = I, and leaves even the vanilla step unchanged;
        // any other A moves the vanilla result by a sizeable fraction of the step itself.
        if t.condition > 1.5 {
            assert!(t.vanilla_kl > 0.1 * t.natural_step_kl, "vanilla: {t:?}");
        }
    }
    let worst = trials.iter().map(|t| t.natural_kl).fold(0.0, f64::max);
    let best_vanilla = trials
        .iter()
        .filter(|t| t.condition > 1.5)
        .map(|t| t.vanilla_kl)
        .fold(f64::INFINITY, f64::min);
    println!("natural: max KL between parameterizations {worst:e}; vanilla: min {best_vanilla:e}");
}

#[test]
fn every_accepted_trpo_step_respects_the_trust_region() {
    for env in ["cartpole", "pendulum"] {
        let config = ReinforceConfig {
            iterations: 12,
            ..rlbook::presets::trpo(env)
        };
        let max_kl = match config.update {
            rlbook::pg::reinforce::UpdateRule::TrustRegion(c) => c.max_kl,
            _ => unreachable!("the TRPO preset uses the trust-region rule"),
        };
        let mut agent = Reinforce::new(&config).unwrap();
        let mut accepted = 0;
        while !agent.is_done() {
            let before = agent.state.policy.params();
            let log = agent.update().unwrap().clone();
            let kl = log.step.kl.unwrap();
            let gain = log.step.surrogate_gain.unwrap();
            if log.step.accepted == Some(true) {
                accepted += 1;
                assert!(
                    kl <= max_kl,
                    "{env} iteration {}: KL {kl} > δ = {max_kl}",
                    log.iteration
                );
                assert!(gain > 0.0, "{env} iteration {}: gain {gain}", log.iteration);
                assert!(agent.state.policy.params() != before);
            } else {
                assert_eq!(agent.state.policy.params(), before);
            }
        }
        assert!(accepted >= 10, "{env}: only {accepted} accepted steps");
    }
}

#[test]
fn a_rejected_line_search_leaves_the_parameters_unchanged() {
    // Ascending along −ĝ lowers the surrogate at every trial, so the search must reject.
    let (policy, batch) = setup("cartpole", 9);
    let weights = batch_weights(Estimator::RewardToGo, &policy, &batch, 1.0, None).unwrap();
    let grad = rlbook::pg::estimators::gradient_from_weights(&policy, &batch, &weights);
    let config = TrustRegionConfig::default();
    let (theta, log) = trust_region_step(&policy, &batch, &weights, &(-&grad), &config).unwrap();
    assert_eq!(log.accepted, Some(false));
    assert_eq!(log.backtracks, Some(config.max_backtracks));
    assert_eq!(theta, policy.params());
    let (theta, log) = trust_region_step(&policy, &batch, &weights, &grad, &config).unwrap();
    assert_eq!(log.accepted, Some(true));
    assert_ne!(theta, policy.params());
}

/// Gymnasium's definition of solving CartPole-v1: an average return of at least 475 over 100
/// consecutive episodes. After the preset's 50 updates, the final policy (sampling its actions,
/// as it was trained) is played for 100 fresh episodes; seeds 1, 2 and 3 must each solve it.
#[test]
fn trpo_solves_cartpole() {
    let finals: Vec<f64> = [1u64, 2, 3]
        .par_iter()
        .map(|&seed| {
            let mut agent = Reinforce::new(&ReinforceConfig {
                seed,
                ..rlbook::presets::trpo("cartpole")
            })
            .unwrap();
            while !agent.is_done() {
                agent.update().unwrap();
            }
            let mut env = rlbook::env::make("cartpole").unwrap();
            let mut rng = Xoshiro256PlusPlus::seed_from_u64(7);
            let eval = rlbook::rollout::evaluate(
                env.as_mut(),
                &agent.state.policy,
                100,
                1000,
                false,
                &mut rng,
            )
            .unwrap();
            eval.returns.iter().sum::<f64>() / 100.0
        })
        .collect();
    for (seed, f) in finals.iter().enumerate() {
        assert!(*f >= 475.0, "seed {}: {f:.1}", seed + 1);
    }
}
