//! Chapter 3 — the natural policy gradient and TRPO. The lecture's claims, checked:
//!
//! - the Fisher-vector products (empirical `(1/N)Gᵀ(Gv)` and Gauss-Newton `JᵀMJv`) equal the
//!   explicit matrices times `v`, and the Gauss-Newton Fisher is the Hessian of the mean KL at
//!   `θ_old` (finite differences);
//! - conjugate gradient reaches the explicit natural direction;
//! - natural steps are covariant: under `θ = Aφ` they move the policy identically, vanilla steps
//!   do not;
//! - every TRPO step the line search accepts has mean KL ≤ δ and a positive surrogate gain, both
//!   recomputed from the parameters before and after the update on the batch it used; where the
//!   full natural step leaves the trust region the search backtracks; a rejected search leaves θ
//!   unchanged;
//! - TRPO solves CartPole (≥ 475).

use nalgebra::{DMatrix, DVector};
use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};
use rand_xoshiro::Xoshiro256PlusPlus;
use rayon::prelude::*;
use rlbook::env::{make, Action};
use rlbook::experiments::ch03::*;
use rlbook::nn::Activation;
use rlbook::pg::estimators::{batch_weights, Estimator};
use rlbook::pg::npg::*;
use rlbook::pg::reinforce::{Reinforce, ReinforceConfig};
use rlbook::pg::trpo::{trust_region_step, TrustRegionConfig};
use rlbook::policy::{ActionDist, MlpPolicy};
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

/// `KL(p‖q)` written out from the distributions' parameters: `Σ_i p_i (log p_i − log q_i)` for
/// categoricals, `Σ_j [log σ_q − log σ_p + (σ_p² + (μ_p − μ_q)²) / (2σ_q²) − ½]` for diagonal
/// Gaussians.
fn kl_by_hand(p: &ActionDist, q: &ActionDist) -> f64 {
    match (p, q) {
        (ActionDist::Categorical(p), ActionDist::Categorical(q)) => p
            .probs
            .iter()
            .zip(p.log_probs.iter().zip(&q.log_probs))
            .map(|(pi, (lp, lq))| pi * (lp - lq))
            .sum(),
        (ActionDist::Gaussian(p), ActionDist::Gaussian(q)) => (0..p.mean.len())
            .map(|j| {
                let (sp, sq) = (p.log_std[j].exp(), q.log_std[j].exp());
                q.log_std[j] - p.log_std[j]
                    + (sp * sp + (p.mean[j] - q.mean[j]).powi(2)) / (2.0 * sq * sq)
                    - 0.5
            })
            .sum(),
        _ => unreachable!("one policy, one kind of distribution"),
    }
}

/// `log q(a) − log p(a)` written out (the Gaussian's `½ log 2π` cancels).
fn log_ratio_by_hand(p: &ActionDist, q: &ActionDist, a: &Action) -> f64 {
    match (p, q, a) {
        (ActionDist::Categorical(p), ActionDist::Categorical(q), Action::Discrete(i)) => {
            q.log_probs[*i] - p.log_probs[*i]
        }
        (ActionDist::Gaussian(p), ActionDist::Gaussian(q), Action::Continuous(a)) => (0..a.len())
            .map(|j| {
                let z = |mean: f64, log_std: f64| (a[j] - mean) / log_std.exp();
                0.5 * z(p.mean[j], p.log_std[j]).powi(2) - 0.5 * z(q.mean[j], q.log_std[j]).powi(2)
                    + p.log_std[j]
                    - q.log_std[j]
            })
            .sum(),
        _ => unreachable!("one policy, one kind of distribution and action"),
    }
}

/// The mean KL `(1/T) Σ_t KL(π_old(·|s_t) ‖ π_new(·|s_t))` over the batch's states and the
/// surrogate gain `(1/N) Σ_t (π_new(a_t|s_t)/π_old(a_t|s_t) − 1) w_t`, recomputed from the two
/// parameter vectors.
fn kl_and_gain(
    old: &MlpPolicy,
    theta: &DVector<f64>,
    batch: &EpisodeBatch,
    weights: &[f64],
) -> (f64, f64) {
    let mut new = old.clone();
    new.set_params(theta).unwrap();
    let (mut kl, mut gain, mut t) = (0.0, 0.0, 0);
    for traj in &batch.trajectories {
        for (s, a) in traj.obs.iter().zip(&traj.actions) {
            let (p, q) = (old.dist(s), new.dist(s));
            kl += kl_by_hand(&p, &q);
            gain += (log_ratio_by_hand(&p, &q, a).exp() - 1.0) * weights[t];
            t += 1;
        }
    }
    (kl / t as f64, gain / batch.n_episodes() as f64)
}

/// Checks one TRPO step from the outside, given the policy before it, the batch and weights it
/// used and the parameters it returned: an accepted step has mean KL ≤ δ (up to rounding) and a
/// positive surrogate gain, recomputed here, and the logged values are these; a rejected one
/// leaves θ. Where the full natural step `√(2δ / xᵀFx) x` (rebuilt from the batch's gradient and
/// the CG direction) leaves the trust region, the search must have backtracked, with every
/// earlier trial failing and an accepted step at `θ_old + βᵏ · full step`. Returns whether the full
/// step left the region.
fn check_trpo_step(
    old: &MlpPolicy,
    batch: &EpisodeBatch,
    weights: &[f64],
    tr: &TrustRegionConfig,
    theta_new: &DVector<f64>,
    step: &StepLog,
    what: &str,
) -> bool {
    let theta_old = old.params();
    if step.accepted == Some(true) {
        let (kl, gain) = kl_and_gain(old, theta_new, batch, weights);
        assert!(
            kl <= tr.max_kl * (1.0 + 1e-9),
            "{what}: KL {kl} > δ = {}",
            tr.max_kl
        );
        assert!(kl > 0.0 && gain > 0.0, "{what}: KL {kl}, gain {gain}");
        assert!((kl - step.kl.unwrap()).abs() <= 1e-9 * kl, "{what}");
        let logged_gain = step.surrogate_gain.unwrap();
        assert!((gain - logged_gain).abs() <= 1e-9 * gain, "{what}");
    } else {
        assert_eq!(theta_new, &theta_old, "{what}: a rejected search moved θ");
    }

    let grad = rlbook::pg::estimators::gradient_from_weights(old, batch, weights);
    let fvp = batch_fvp(old, batch, tr.fisher);
    let solver = Solver::ConjugateGradient {
        iterations: tr.cg_iterations,
    };
    let (x, _, _) = natural_direction(&*fvp, &grad, solver, tr.damping).unwrap();
    let xfx = x.dot(&(fvp(&x) + &x * tr.damping));
    let full = &x * (2.0 * tr.max_kl / xfx).sqrt();
    let (kl_full, _) = kl_and_gain(old, &(&theta_old + &full), batch, weights);
    if kl_full <= tr.max_kl {
        return false;
    }
    let k = step.backtracks.unwrap();
    assert!(
        k >= 1,
        "{what}: full step KL {kl_full} > δ but no backtrack"
    );
    for j in 0..k {
        let trial = &theta_old + &full * tr.backtrack_ratio.powi(j as i32);
        let (kl_j, gain_j) = kl_and_gain(old, &trial, batch, weights);
        assert!(
            kl_j > tr.max_kl || gain_j <= 0.0,
            "{what}: trial {j} (KL {kl_j}, gain {gain_j}) was acceptable"
        );
    }
    if step.accepted == Some(true) {
        let landed = &theta_old + &full * tr.backtrack_ratio.powi(k as i32);
        assert!((landed - theta_new).amax() < 1e-12, "{what}");
    }
    true
}

/// TRPO's updates on CartPole and Pendulum, checked from the outside ([`check_trpo_step`]): the
/// batch each update used is replayed from the run's streams (its size and mean return match
/// the log bitwise), and the parameters before and after the update are compared on it.
#[test]
fn every_accepted_trpo_step_respects_the_trust_region() {
    for env in ["cartpole", "pendulum"] {
        let config = ReinforceConfig {
            iterations: 12,
            ..rlbook::presets::trpo(env)
        };
        let tr = match config.update {
            rlbook::pg::reinforce::UpdateRule::TrustRegion(c) => c,
            _ => unreachable!("the TRPO preset uses the trust-region rule"),
        };
        let mut agent = Reinforce::new(&config).unwrap();
        let (mut accepted, mut outside) = (0, 0);
        while !agent.is_done() {
            let before = agent.state.clone();
            let batch = collect_episodes(
                make(env).unwrap().as_mut(),
                &before.policy,
                config.episodes_per_batch,
                &mut before.episode_seeds.clone(),
                &mut before.action_rng.clone(),
            )
            .unwrap();
            let weights = batch_weights(
                config.estimator,
                &before.policy,
                &batch,
                config.gamma,
                before.value.as_ref(),
            )
            .unwrap();
            let log = agent.update().unwrap().clone();
            let what = format!("{env} iteration {}", log.iteration);
            assert_eq!(log.env_steps - before.env_steps, batch.n_steps(), "{what}");
            let returns = batch.episode_returns();
            let mean_return = returns.iter().sum::<f64>() / returns.len() as f64;
            assert_eq!(log.mean_return.to_bits(), mean_return.to_bits(), "{what}");
            let theta_new = agent.state.policy.params();
            outside += usize::from(check_trpo_step(
                &before.policy,
                &batch,
                &weights,
                &tr,
                &theta_new,
                &log.step,
                &what,
            ));
            accepted += usize::from(log.step.accepted == Some(true));
        }
        println!("{env}: {accepted} of 12 steps accepted, {outside} full steps outside δ");
        assert!(accepted >= 10, "{env}: only {accepted} accepted steps");
    }
}

/// Where the quadratic model of the KL is poor — large radii δ, policies moved off their
/// initialization, little damping — the full natural step overshoots the trust region; the line search must then
/// backtrack to a step inside it ([`check_trpo_step`]). At least one such step must occur among
/// the trials, and some steps must be accepted.
#[test]
fn a_full_step_outside_the_trust_region_is_backtracked() {
    let (mut outside, mut accepted) = (0, 0);
    for env in ["cartpole", "pendulum"] {
        for seed in 0..4 {
            let (policy, batch) = setup(env, seed);
            let weights =
                batch_weights(Estimator::RewardToGo, &policy, &batch, 0.99, None).unwrap();
            let grad = rlbook::pg::estimators::gradient_from_weights(&policy, &batch, &weights);
            for max_kl in [0.01, 0.1, 0.5, 2.0] {
                // Little damping: the step is sized by the Fisher itself, not by λI.
                let tr = TrustRegionConfig {
                    max_kl,
                    damping: 1e-4,
                    ..TrustRegionConfig::default()
                };
                let (theta, step) =
                    trust_region_step(&policy, &batch, &weights, &grad, &tr).unwrap();
                let what = format!("{env} seed {seed} δ = {max_kl}");
                outside += usize::from(check_trpo_step(
                    &policy, &batch, &weights, &tr, &theta, &step, &what,
                ));
                accepted += usize::from(step.accepted == Some(true));
            }
        }
    }
    println!("{outside} of 32 full steps outside δ, {accepted} accepted");
    assert!(outside >= 1, "no full step left the trust region");
    assert!(accepted >= 16, "only {accepted} accepted steps");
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
