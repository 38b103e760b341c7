//! Chapter 1 — REINFORCE. The lecture's claims, checked:
//!
//! 1. the estimator is the gradient of the surrogate `(1/N) Σ_i Σ_t log π_θ(a_t|s_t) R(τ_i)`
//!    (the log-derivative trick, implemented by hand, checked by finite differences) for the
//!    softmax and the Gaussian policy;
//! 2. following it raises CartPole's mean return from the random policy's (≈22): every one of the
//!    figure's five seeds improves, and their mean final return is above 150 by a one-sided
//!    t-test at 5% (seed 4 alone ends below 150: a claim about seeds, not about each seed).

use nalgebra::DVector;
use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use rlbook::env::{make, Action};
use rlbook::experiments::ch01::reinforce_cartpole;
use rlbook::nn::Activation;
use rlbook::pg::reinforce::{reinforce_gradient, ReinforceConfig};
use rlbook::policy::MlpPolicy;
use rlbook::rollout::{collect_episodes, EpisodeBatch};
use rlbook::stats::{mean, mean_se};

/// `(1/N) Σ_i Σ_t log π_θ(a_t|s_t) R(τ_i)` at parameters `theta`, with the batch held fixed.
fn surrogate(policy: &MlpPolicy, theta: &DVector<f64>, batch: &EpisodeBatch, gamma: f64) -> f64 {
    let mut p = policy.clone();
    p.set_params(theta).unwrap();
    let n = batch.n_episodes() as f64;
    batch
        .trajectories
        .iter()
        .map(|t| {
            let ret = t.discounted_return(gamma);
            t.obs
                .iter()
                .zip(&t.actions)
                .map(|(o, a)| p.dist(o).log_prob(a) * ret / n)
                .sum::<f64>()
        })
        .sum()
}

fn check_gradient_on(env_name: &str) {
    let mut env = make(env_name).unwrap();
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(11);
    let policy = MlpPolicy::for_spaces(
        &env.observation_space(),
        &env.action_space(),
        &[8],
        Activation::Tanh,
        &mut rng,
    )
    .unwrap();
    let mut seeds = Xoshiro256PlusPlus::seed_from_u64(3);
    let batch = collect_episodes(env.as_mut(), &policy, 3, &mut seeds, &mut rng).unwrap();
    let gamma = 0.99;
    let g = reinforce_gradient(&policy, &batch, gamma);
    let theta = policy.params();
    let h = 1e-6;
    let fd = DVector::from_fn(theta.len(), |i, _| {
        let mut p = theta.clone();
        let mut m = theta.clone();
        p[i] += h;
        m[i] -= h;
        (surrogate(&policy, &p, &batch, gamma) - surrogate(&policy, &m, &batch, gamma)) / (2.0 * h)
    });
    let rel = (&g - &fd).norm() / fd.norm();
    assert!(rel < 1e-6, "{env_name}: relative error {rel:e}");
}

#[test]
fn reinforce_gradient_is_the_surrogate_gradient_softmax() {
    check_gradient_on("cartpole");
}

#[test]
fn reinforce_gradient_is_the_surrogate_gradient_gaussian() {
    check_gradient_on("pendulum");
}

/// Mean return of the uniformly random policy over `episodes` episodes, and its standard error.
fn random_policy_return(episodes: usize) -> (f64, f64) {
    let mut env = make("cartpole").unwrap();
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(99);
    env.reset(Some(99));
    let returns: Vec<f64> = (0..episodes)
        .map(|_| {
            env.reset(None);
            let mut total = 0.0;
            loop {
                let s = env.step(&Action::Discrete(rng.random_range(0..2))).unwrap();
                total += s.reward;
                if s.terminated || s.truncated {
                    return total;
                }
            }
        })
        .collect();
    mean_se(&returns)
}

/// `t_{0.95, 4}`: the one-sided 5% critical value of Student's t with 4 degrees of freedom.
const T_95_4: f64 = 2.132;

#[test]
fn reinforce_learns_cartpole_over_five_seeds() {
    let (random_mean, random_se) = random_policy_return(2000);
    // gymnasium's documented figure for the random policy is about 22.
    assert!(
        (random_mean - 22.0).abs() < 4.0 * random_se + 0.5,
        "random policy {random_mean}"
    );

    let config = ReinforceConfig::default();
    // The seeds of the chapter's figure and table (about 1 s each in a release build).
    let sweep = reinforce_cartpole(&[1, 2, 3, 4, 5], &config).unwrap();
    let mut finals = Vec::new();
    for run in &sweep.runs {
        let first = run.logs[0].mean_return;
        // The first batch is played by the nearly uniform initial policy (output gain 0.01).
        assert!(
            first < random_mean + 10.0,
            "seed {}: first batch {first}",
            run.config.seed
        );
        // The last 5 updates' batches hold 100 episodes: their mean is the learned policy's.
        let last: Vec<f64> = run
            .logs
            .iter()
            .rev()
            .take(5)
            .map(|l| l.mean_return)
            .collect();
        let final_mean = mean(&last);
        assert!(
            final_mean > first,
            "seed {}: final mean return {final_mean:.1} does not improve on {first:.1}",
            run.config.seed
        );
        finals.push(final_mean);
        assert!(run
            .logs
            .iter()
            .all(|l| l.grad_norm.is_finite() && l.entropy > 0.0));
    }
    // Over seeds: the mean final return m and its standard error s/√5; m − 150 > t · SE rejects
    // "the mean over seeds is at most 150" at 5%. Measured: 303.3 ± 56.0, 2.74 standard errors.
    let (m, se) = mean_se(&finals);
    assert!(
        m - 150.0 > T_95_4 * se,
        "mean final return over seeds {m:.1} ± {se:.1} (per seed {finals:?})"
    );
    assert!(sweep.figure.svg.contains("<polygon"));
}
