//! Chapter 4 — GAE and PPO. The lecture's claims, checked:
//!
//! - GAE with λ = 0 is the one-step TD error and with λ = 1 the discounted Monte-Carlo return
//!   minus V; for every λ it equals the direct O(T²) geometric mixture of k-step estimators;
//! - a terminated episode does not bootstrap, a truncated one bootstraps from V(final obs), and
//!   the trace never crosses an episode boundary;
//! - the clipped surrogate's gradient is zero for a sample whose ratio is already outside
//!   [1 − ε, 1 + ε] in the direction of its advantage;
//! - GAE trades bias for variance: with the exact V every λ gives an unbiased gradient, with an
//!   imperfect V the bias falls to zero as λ → 1 while the variance grows;
//! - GAE over a batch of episodes (`gae::batch_advantages`, TRPO's GAE path) bootstraps a
//!   truncated episode from V(final obs) and a terminated one from 0, episode by episode; with
//!   λ = 1 and no bootstrap an episode's advantage is the Monte-Carlo `G_t − V(s_t)`; TRPO with
//!   GAE learns CartPole;
//! - PPO with CleanRL's configuration solves CartPole-v1 (final return ≥ 475) on 3 seeds.

use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use rlbook::experiments::ch04::{measure_gae, LAMBDAS};
use rlbook::pg::gae::{episode_advantages, gae};
use rlbook::pg::ppo::{clipped_loss_and_grad, value_loss_and_grad};

/// A random rollout of `n` steps with episode ends (some terminated, some truncated).
struct Rollout {
    rewards: Vec<f64>,
    values: Vec<f64>,
    next_values: Vec<f64>,
    ends: Vec<bool>,
    terminated: Vec<bool>,
}

fn rollout(n: usize, seed: u64) -> Rollout {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let values: Vec<f64> = (0..n).map(|_| rng.random_range(-1.0..1.0)).collect();
    let rewards: Vec<f64> = (0..n).map(|_| rng.random_range(-1.0..1.0)).collect();
    let mut ends = vec![false; n];
    let mut terminated = vec![false; n];
    let mut next_values = vec![0.0; n];
    for t in 0..n {
        let u: f64 = rng.random();
        if u < 0.1 {
            ends[t] = true;
            terminated[t] = true;
            next_values[t] = 0.0;
        } else if u < 0.15 {
            ends[t] = true;
            next_values[t] = rng.random_range(-1.0..1.0); // V(final observation)
        } else {
            next_values[t] = if t + 1 < n {
                values[t + 1]
            } else {
                rng.random_range(-1.0..1.0)
            };
        }
    }
    Rollout {
        rewards,
        values,
        next_values,
        ends,
        terminated,
    }
}

/// The k-step estimator at t: Σ_{l<k} γˡ r_{t+l} + γᵏ V(s_{t+k}) − V(s_t), stopping (with its
/// bootstrap value) at the end of the episode or of the rollout.
fn k_step(r: &Rollout, t: usize, k: usize, gamma: f64) -> f64 {
    let mut total = 0.0;
    let mut discount = 1.0;
    for l in 0..k {
        let s = t + l;
        total += discount * r.rewards[s];
        discount *= gamma;
        if r.ends[s] || s + 1 == r.rewards.len() || l + 1 == k {
            return total + discount * r.next_values[s] - r.values[t];
        }
    }
    unreachable!("the loop returns at l = k − 1")
}

/// The steps left until the episode or the rollout ends, counting t itself.
fn horizon(r: &Rollout, t: usize) -> usize {
    (t..r.rewards.len())
        .find(|&s| r.ends[s])
        .map_or(r.rewards.len() - t, |s| s - t + 1)
}

#[test]
fn lambda_zero_is_the_td_error() {
    let r = rollout(200, 1);
    let (adv, ret) = gae(&r.rewards, &r.values, &r.next_values, &r.ends, 0.97, 0.0);
    for t in 0..200 {
        let td = r.rewards[t] + 0.97 * r.next_values[t] - r.values[t];
        assert!((adv[t] - td).abs() < 1e-12);
        assert!((ret[t] - (adv[t] + r.values[t])).abs() < 1e-12);
    }
}

#[test]
fn lambda_one_is_the_monte_carlo_return_minus_v() {
    let r = rollout(200, 2);
    let gamma = 0.97;
    let (adv, _) = gae(&r.rewards, &r.values, &r.next_values, &r.ends, gamma, 1.0);
    for (t, a) in adv.iter().enumerate() {
        let h = horizon(&r, t);
        let mut mc = 0.0;
        for l in 0..h {
            mc += gamma.powi(l as i32) * r.rewards[t + l];
        }
        // Bootstrapped only where the episode did not terminate (truncation or rollout end).
        mc += gamma.powi(h as i32) * r.next_values[t + h - 1];
        if r.terminated[t + h - 1] {
            assert_eq!(r.next_values[t + h - 1], 0.0);
        }
        assert!((a - (mc - r.values[t])).abs() < 1e-10, "t = {t}");
    }
}

#[test]
fn every_lambda_is_the_geometric_mixture_of_k_step_estimators() {
    let r = rollout(120, 3);
    let gamma = 0.95;
    for lambda in [0.0, 0.3, 0.8, 0.95, 1.0] {
        let (adv, _) = gae(
            &r.rewards,
            &r.values,
            &r.next_values,
            &r.ends,
            gamma,
            lambda,
        );
        for (t, a) in adv.iter().enumerate() {
            // (1 − λ) Σ_{k<h} λ^{k−1} Â⁽ᵏ⁾ + λ^{h−1} Â⁽ʰ⁾: the weights of the estimators that
            // reach past the boundary all fall on the longest one.
            let h = horizon(&r, t);
            let mut mix = 0.0;
            for k in 1..h {
                mix += (1.0 - lambda) * lambda.powi(k as i32 - 1) * k_step(&r, t, k, gamma);
            }
            mix += lambda.powi(h as i32 - 1) * k_step(&r, t, h, gamma);
            assert!(
                (a - mix).abs() < 1e-10,
                "λ = {lambda}, t = {t}: {a} vs {mix}"
            );
        }
    }
}

#[test]
fn truncation_bootstraps_and_termination_does_not() {
    // One step, reward 1, V(s) = 0: terminated gives 1, truncated gives 1 + γ V(final) = 1 + γ·5.
    let (a, _) = gae(&[1.0], &[0.0], &[0.0], &[true], 0.9, 0.95);
    assert_eq!(a[0], 1.0);
    let (a, _) = gae(&[1.0], &[0.0], &[5.0], &[true], 0.9, 0.95);
    assert!((a[0] - 5.5).abs() < 1e-12);
    // The trace stops at a boundary: the first episode's advantage ignores the second's rewards.
    let (a, _) = gae(
        &[0.0, 100.0],
        &[0.0, 0.0],
        &[0.0, 0.0],
        &[true, true],
        0.9,
        1.0,
    );
    assert_eq!(a[0], 0.0);
}

#[test]
fn clipped_objective_has_zero_gradient_outside_the_clip_range() {
    let eps = 0.2;
    for (ratio, adv, zero) in [
        (1.5, 1.0, true),   // A > 0, ratio above 1 + ε: clipped, no push
        (1.1, 1.0, false),  // inside the range
        (0.5, 1.0, false),  // A > 0 but ratio below 1 − ε: the unclipped term is the min, push
        (0.5, -1.0, true),  // A < 0, ratio below 1 − ε: clipped
        (1.5, -1.0, false), // A < 0, ratio above: the objective still pulls it back
        (0.9, -1.0, false),
    ] {
        let (loss, grad) = clipped_loss_and_grad(ratio, adv, eps);
        assert_eq!(grad == 0.0, zero, "ratio {ratio}, A {adv}");
        // The loss is −min(rA, clip(r)A) and, where not clipped, its derivative in log π is −rA.
        let expected = -(ratio * adv).min(ratio.clamp(1.0 - eps, 1.0 + eps) * adv);
        assert!((loss - expected).abs() < 1e-15);
        if !zero {
            assert!((grad + ratio * adv).abs() < 1e-15);
        }
    }
    // Finite differences in log π agree everywhere off the kinks.
    for &(ratio, adv) in &[(1.5, 1.0), (1.05, 1.0), (0.7, -2.0), (1.3, -0.5)] {
        let h = 1e-7;
        let f = |lr: f64| clipped_loss_and_grad(lr.exp(), adv, eps).0;
        let fd = (f(f64::ln(ratio) + h) - f(f64::ln(ratio) - h)) / (2.0 * h);
        assert!((fd - clipped_loss_and_grad(ratio, adv, eps).1).abs() < 1e-6);
    }
}

#[test]
fn clipped_value_loss_stops_pushing_past_the_clip() {
    // V moved beyond V_old + ε: the clipped term, fixed at V_old + ε, is the larger one and does
    // not depend on V, so the loss stops pulling.
    let (_, g) = value_loss_and_grad(1.0, 0.0, 3.0, Some(0.2));
    assert_eq!(g, 0.0);
    let (l, g) = value_loss_and_grad(0.1, 0.0, 3.0, Some(0.2));
    assert!((l - 0.5 * 2.9f64.powi(2)).abs() < 1e-12 && (g + 2.9).abs() < 1e-12);
    let (_, g) = value_loss_and_grad(1.0, 0.0, 3.0, None);
    assert_eq!(g, -2.0);
}

#[test]
fn episode_advantages_bootstrap_only_where_asked() {
    let r = rollout(30, 9);
    let (rewards, values) = (&r.rewards[..12], &r.values[..12]);
    let gamma = 0.95;
    let mc = episode_advantages(rewards, values, 0.0, gamma, 1.0);
    for t in 0..12 {
        let g: f64 = (t..12)
            .map(|s| gamma.powi((s - t) as i32) * rewards[s])
            .sum();
        assert!((mc[t] - (g - values[t])).abs() < 1e-12);
    }
    // A truncated episode adds γ^{T−t} V(final observation) to every step's advantage at λ = 1.
    let cut = episode_advantages(rewards, values, 2.0, gamma, 1.0);
    for t in 0..12 {
        let extra = gamma.powi((12 - t) as i32) * 2.0;
        assert!((cut[t] - mc[t] - extra).abs() < 1e-12);
    }
}

/// `gae::batch_advantages` on a batch of three episodes of a random value network: terminated,
/// then truncated (in the middle of the batch), then terminated on the time limit's last step
/// (terminated wins: no future). Compared with the definition written out:
/// `δ_t = r_t + γ V(s_{t+1}) − V(s_t)` with `V(s_T)` = V(final observation) for the truncated
/// episode and 0 after termination, and `Â_t = Σ_{l<T−t} (γλ)ˡ δ_{t+l}` summed forwards within
/// the episode.
#[test]
fn batch_advantages_bootstrap_the_truncated_episode_inside_a_batch() {
    use nalgebra::DMatrix;
    use rlbook::env::Action;
    use rlbook::optim::OptimizerKind;
    use rlbook::pg::gae::batch_advantages;
    use rlbook::rollout::{EpisodeBatch, Trajectory};
    use rlbook::value::ValueFunction;

    let mut rng = Xoshiro256PlusPlus::seed_from_u64(11);
    let value = ValueFunction::new(3, &[8], OptimizerKind::Adam, 0.01, &mut rng).unwrap();
    let mut episode = |len: usize, terminated: bool, truncated: bool| {
        let mut obs = || {
            (0..3)
                .map(|_| rng.random_range(-2.0..2.0))
                .collect::<Vec<f64>>()
        };
        let states: Vec<Vec<f64>> = (0..len).map(|_| obs()).collect();
        let final_obs = obs();
        Trajectory {
            actions: vec![Action::Discrete(0); len],
            rewards: (0..len).map(|_| rng.random_range(-1.0..1.0)).collect(),
            log_probs: vec![0.0; len],
            obs: states,
            final_obs,
            terminated,
            truncated,
            states: Vec::new(),
        }
    };
    let batch = EpisodeBatch {
        trajectories: vec![
            episode(4, true, false),
            episode(5, false, true),
            episode(3, true, true),
        ],
    };
    let v = |s: &[f64]| value.predict(&DMatrix::from_column_slice(3, 1, s))[0];
    let (gamma, lambda) = (0.9, 0.8);

    let mut expected = Vec::new();
    for traj in &batch.trajectories {
        let n = traj.len();
        let next_value = |t: usize| match (t + 1 < n, traj.terminated) {
            (true, _) => v(&traj.obs[t + 1]),
            (false, true) => 0.0,
            (false, false) => v(&traj.final_obs),
        };
        let delta: Vec<f64> = (0..n)
            .map(|t| traj.rewards[t] + gamma * next_value(t) - v(&traj.obs[t]))
            .collect();
        for t in 0..n {
            let mut a = 0.0;
            let mut weight = 1.0;
            for d in &delta[t..] {
                a += weight * d;
                weight *= gamma * lambda;
            }
            expected.push(a);
        }
    }
    let got = batch_advantages(&batch, &value, gamma, lambda);
    assert_eq!(got.len(), 12);
    for (t, (g, e)) in got.iter().zip(&expected).enumerate() {
        assert!((g - e).abs() < 1e-12, "step {t}: {g} vs {e}");
    }
    // The bootstrap matters here: the truncated episode's last advantage carries γ V(final obs),
    // which is far from 0 for this network.
    let cut = &batch.trajectories[1];
    let bootstrap = gamma * v(&cut.final_obs);
    assert!(bootstrap.abs() > 1e-3, "{bootstrap}");
    let last = got[8];
    assert!((last - (cut.rewards[4] + bootstrap - v(&cut.obs[4]))).abs() < 1e-12);
}

/// On a 10-layer finite MDP with the exact gradient known (2000 batches × 10 episodes, common
/// random numbers across λ): the max |z| over the 93 coordinates of an unbiased estimator stays
/// below 4.4 (a Bonferroni bound at 0.1% overall); with V̂ = V^π + ε (σ = 0.5) λ = 0 is biased by
/// many standard errors and the bias shrinks monotonically to the noise floor at λ = 1; the
/// variance with the exact V grows at every step of λ, and from λ = 0 to λ = 1 by more than 10
/// standard errors of the difference.
#[test]
fn gae_trades_bias_for_variance_across_lambda() {
    let m = measure_gae(2000, 10, 0.5).unwrap();
    for p in &m.exact_value {
        assert!(
            p.max_z < 4.4,
            "exact V, λ = {}: max |z| {}",
            p.lambda,
            p.max_z
        );
    }
    let (first, last) = (&m.noisy_value[0], &m.noisy_value[LAMBDAS.len() - 1]);
    assert!(last.max_z < 4.4, "noisy V, λ = 1: max |z| {}", last.max_z);
    assert!(
        first.max_z > 20.0,
        "noisy V, λ = 0: max |z| {}",
        first.max_z
    );
    assert!(first.bias > 5.0 * first.noise_floor);
    for w in m.noisy_value.windows(2) {
        assert!(w[1].bias < w[0].bias, "bias must fall with λ: {w:?}");
    }
    for w in m.exact_value.windows(2) {
        assert!(
            w[1].total_variance > w[0].total_variance,
            "variance must grow with λ: {w:?}"
        );
    }
    let (v0, v1) = (&m.exact_value[0], &m.exact_value[LAMBDAS.len() - 1]);
    let se = (v0.total_variance_se.powi(2) + v1.total_variance_se.powi(2)).sqrt();
    assert!(v1.total_variance - v0.total_variance > 10.0 * se);
}

/// TRPO with `gae_lambda` runs and learns on CartPole (a short budget: above the random
/// policy's ≈ 22 by a wide margin), and an out-of-range λ is refused by name.
#[test]
fn trpo_with_gae_learns_and_validates_lambda() {
    use rlbook::pg::reinforce::{train, ReinforceConfig};
    let config = ReinforceConfig {
        gae_lambda: Some(0.97),
        iterations: 25,
        ..rlbook::presets::trpo("cartpole")
    };
    let run = train(&config, &mut |_| {}).unwrap();
    let last: f64 = run
        .logs
        .iter()
        .rev()
        .take(3)
        .map(|l| l.mean_return)
        .sum::<f64>()
        / 3.0;
    assert!(last > 60.0, "TRPO + GAE after 25 updates: {last}");
    let bad = ReinforceConfig {
        gae_lambda: Some(1.5),
        ..rlbook::presets::trpo("cartpole")
    };
    let err = train(&bad, &mut |_| {}).unwrap_err().to_string();
    assert!(err.starts_with("gae_lambda = 1.5"), "{err}");
}

/// The chapter's headline: PPO with CleanRL's configuration (500k steps) solves CartPole-v1 —
/// final return (mean of the last five updates' episodes) ≥ 475 — on seeds 1, 2, 3.
#[test]
fn ppo_solves_cartpole_on_three_seeds() {
    use rayon::prelude::*;
    use rlbook::pg::ppo::{train, PpoConfig};
    let finals: Vec<f64> = [1u64, 2, 3]
        .par_iter()
        .map(|&seed| {
            let run = train(
                &PpoConfig {
                    seed,
                    ..PpoConfig::default()
                },
                &mut |_| {},
            )
            .unwrap();
            run.final_return()
        })
        .collect();
    for (seed, f) in [1, 2, 3].iter().zip(&finals) {
        assert!(*f >= 475.0, "seed {seed}: final return {f}");
    }
}
