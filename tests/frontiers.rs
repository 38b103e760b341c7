//! The frontiers page's demonstration (Nota & Thomas 2020), checked exactly on random episodic
//! MDPs with softmax logits:
//!
//! - the exact gradient `∇J` of the discounted objective matches central finite differences of
//!   `J` itself, and the γᵗ-free direction `ḡ` does not (for γ < 1);
//! - both directions are what their sampled estimators average to: Monte Carlo means of
//!   `Σ_t γᵗ ∇log π A` and `Σ_t ∇log π A` over simulated episodes, within 5 standard errors;
//! - the angle between `ḡ` and `∇J` is far above rounding for every γ < 1, shrinks as γ → 1,
//!   and vanishes at γ = 1;
//! - `∇J` has zero circulation around a loop and a symmetric Jacobian (a Hessian), while `ḡ`
//!   has neither for γ < 1: no function has `ḡ` as its gradient.

use nalgebra::DMatrix;
use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use rlbook::env::tabular::FiniteMdp;
use rlbook::exact::{expected_return, logit_gradient, policy_evaluation, q_from_v};
use rlbook::experiments::frontiers::*;
use rlbook::mbrl::paml::softmax_policy;

fn instance(gamma: f64, seed: u64) -> (FiniteMdp, DMatrix<f64>) {
    let (n, na, end) = SWEEP_SHAPE;
    let mdp = episodic_random_mdp(n, na, gamma, end, seed).unwrap();
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let z = random_logits(&mdp, 1.0, &mut rng);
    (mdp, z)
}

fn live(mdp: &FiniteMdp) -> Vec<(usize, usize)> {
    (0..mdp.n_states())
        .filter(|&s| !mdp.is_terminal(s))
        .flat_map(|s| (0..mdp.n_actions()).map(move |a| (s, a)))
        .collect()
}

#[test]
fn exact_gradient_matches_finite_differences_and_the_undiscounted_direction_does_not() {
    for (gamma, seed) in [(0.5, 1), (0.9, 2), (0.99, 3)] {
        let (mdp, z) = instance(gamma, seed);
        let grad = logit_gradient(&mdp, &softmax_policy(&z)).unwrap();
        let tilde = undiscounted_field(&mdp, &z).unwrap();
        // Central differences: truncation h²/6·|J'''| and rounding ε|J|/h. Here |J| ≤ 1/(1 − γ)
        // ≤ 100 and h = 1e-5, so rounding is ≲ 1e-9 and truncation ≲ 1e-10 · |J'''|; 1e-6 of
        // the gradient's size leaves room for |J'''| up to 10⁴ times the gradient's.
        let h = 1e-5;
        let scale = grad.amax();
        let mut worst = 0.0f64;
        let mut fd = DMatrix::zeros(mdp.n_states(), mdp.n_actions());
        for (s, a) in live(&mdp) {
            let mut plus = z.clone();
            plus[(s, a)] += h;
            let mut minus = z.clone();
            minus[(s, a)] -= h;
            let d = (expected_return(&mdp, &softmax_policy(&plus)).unwrap()
                - expected_return(&mdp, &softmax_policy(&minus)).unwrap())
                / (2.0 * h);
            fd[(s, a)] = d;
            worst = worst.max((d - grad[(s, a)]).abs());
        }
        assert!(worst <= 1e-6 * scale, "γ = {gamma}: |FD − ∇J| = {worst:e}");
        let off = (&fd - &tilde).amax();
        assert!(
            off > 1e3 * 1e-6 * scale,
            "γ = {gamma}: ḡ should differ from FD of J, |FD − ḡ| = {off:e}"
        );
    }
}

/// Monte Carlo means and standard errors of the per-episode sums `Σ_t γᵗ ψ_t A(s_t, a_t)`
/// (discounted) and `Σ_t ψ_t A(s_t, a_t)` (undiscounted), `ψ = ∂ log π(a|s)/∂z = e_a − π(·|s)`,
/// simulated from the MDP's tables with the exact advantage.
fn monte_carlo(
    mdp: &FiniteMdp,
    pi: &DMatrix<f64>,
    episodes: usize,
    seed: u64,
) -> [(DMatrix<f64>, DMatrix<f64>); 2] {
    let v = policy_evaluation(mdp, pi).unwrap();
    let q = q_from_v(mdp, &v).unwrap();
    let (n, na) = (mdp.n_states(), mdp.n_actions());
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let draw = |rng: &mut Xoshiro256PlusPlus, probs: &mut dyn Iterator<Item = f64>| {
        let u: f64 = rng.random();
        let mut acc = 0.0;
        let mut last = 0;
        for (i, p) in probs.enumerate() {
            acc += p;
            last = i;
            if u < acc {
                return i;
            }
        }
        last
    };
    let mut sums = [DMatrix::zeros(n, na), DMatrix::zeros(n, na)];
    let mut squares = [DMatrix::zeros(n, na), DMatrix::zeros(n, na)];
    for _ in 0..episodes {
        let mut ep = [DMatrix::zeros(n, na), DMatrix::zeros(n, na)];
        let mut s = draw(&mut rng, &mut mdp.initial().iter().copied());
        let mut discount = 1.0;
        while !mdp.is_terminal(s) {
            let a = draw(&mut rng, &mut pi.row(s).iter().copied());
            let adv = q[(s, a)] - v[s];
            for b in 0..na {
                let psi = f64::from(u8::from(a == b)) - pi[(s, b)];
                ep[0][(s, b)] += discount * psi * adv;
                ep[1][(s, b)] += psi * adv;
            }
            discount *= mdp.gamma();
            s = draw(&mut rng, &mut (0..n).map(|s2| mdp.p(s, a, s2)));
        }
        for k in 0..2 {
            sums[k] += &ep[k];
            squares[k] += ep[k].component_mul(&ep[k]);
        }
    }
    let m = episodes as f64;
    let stats = |k: usize| {
        let mean = &sums[k] / m;
        let var = (&squares[k] / m - mean.component_mul(&mean)) * (m / (m - 1.0));
        (mean, var.map(|x| (x.max(0.0) / m).sqrt()))
    };
    [stats(0), stats(1)]
}

#[test]
fn both_directions_are_what_their_estimators_average_to() {
    let (mdp, z) = instance(0.5, 4);
    let pi = softmax_policy(&z);
    let grad = logit_gradient(&mdp, &pi).unwrap();
    let tilde = undiscounted_direction(&mdp, &pi).unwrap();
    let [(disc, disc_se), (undisc, undisc_se)] = monte_carlo(&mdp, &pi, 40_000, 11);
    // 5 standard errors per coordinate: with 18 coordinates and two estimators, a correct mean
    // fails with probability below 36 · 6e-7.
    for (s, a) in live(&mdp) {
        let zd = (disc[(s, a)] - grad[(s, a)]) / disc_se[(s, a)];
        let zu = (undisc[(s, a)] - tilde[(s, a)]) / undisc_se[(s, a)];
        assert!(
            zd.abs() < 5.0,
            "discounted estimator at ({s},{a}): z = {zd}"
        );
        assert!(zu.abs() < 5.0, "γᵗ-free estimator at ({s},{a}): z = {zu}");
    }
    // And the bias is real: the γᵗ-free mean is many standard errors away from ∇J.
    let gap = (&undisc - &grad).norm();
    let noise = undisc_se.norm();
    assert!(gap > 10.0 * noise, "gap {gap} vs noise {noise}");
}

#[test]
fn the_angle_is_large_for_small_gamma_shrinks_towards_one_and_vanishes_at_one() {
    let sweep = gamma_sweep(&SWEEP_GAMMAS, 50, 1).unwrap();
    let medians: Vec<f64> = (0..sweep.gammas.len())
        .map(|k| {
            let col: Vec<f64> = sweep.angles.iter().map(|r| r[k]).collect();
            rlbook::stats::median(&col)
        })
        .collect();
    assert!(medians[0] > 10.0, "median angle at γ = 0.5: {}", medians[0]);
    for w in medians.windows(2) {
        assert!(w[1] < w[0], "medians must shrink with γ: {medians:?}");
    }
    let last = sweep.gammas.len() - 1;
    assert_eq!(sweep.gammas[last], 1.0);
    for (i, row) in sweep.angles.iter().enumerate() {
        // acos near 1 resolves angles down to ~1e-6 degrees; every γ < 1 is far above that.
        let smallest = row[..last].iter().copied().fold(f64::INFINITY, f64::min);
        assert!(smallest > 1e-3, "instance {i}: {row:?}");
        assert!(row[last] < 1e-5, "instance {i} at γ = 1: {}", row[last]);
    }
}

#[test]
fn the_undiscounted_direction_has_curl_and_the_gradient_has_none() {
    let curls = curl_measurements(&CURL_GAMMAS, 7).unwrap();
    for c in &curls {
        // A gradient's circulation is zero; the trapezoid rule on a smooth periodic integrand is
        // exact to rounding, ~1e-16 per point times 256 points.
        assert!(
            c.exact_loop.circulation.abs() <= 1e-12 * c.exact_loop.absolute,
            "∇J at γ = {}: {:?}",
            c.gamma,
            c.exact_loop
        );
        // A Hessian is symmetric; central differences leave O(h²) = 1e-8 and rounding ε/h.
        assert!(c.exact_asymmetry < 1e-6, "∇J Jacobian at γ = {}", c.gamma);
        if c.gamma < 1.0 {
            assert!(
                c.undiscounted_loop.circulation.abs() > 1e-3 * c.undiscounted_loop.absolute,
                "ḡ at γ = {}: {:?}",
                c.gamma,
                c.undiscounted_loop
            );
            assert!(
                c.undiscounted_asymmetry > 1e-4,
                "ḡ Jacobian at γ = {}",
                c.gamma
            );
        } else {
            assert!(c.undiscounted_loop.circulation.abs() <= 1e-12 * c.undiscounted_loop.absolute);
        }
    }
    // The circulation is not a quadrature artefact: twice the points give the same number.
    let (mdp, z0) = instance(0.5, 7);
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(99);
    let u = random_logits(&mdp, 1.0, &mut rng);
    let u = &u / u.norm();
    let v = random_logits(&mdp, 1.0, &mut rng);
    let v = &v - &u * u.dot(&v);
    let v = &v / v.norm();
    let coarse = loop_integral(&mdp, undiscounted_field, &z0, &u, &v, 1.0, 128).unwrap();
    let fine = loop_integral(&mdp, undiscounted_field, &z0, &u, &v, 1.0, 512).unwrap();
    assert!(coarse.circulation.abs() > 1e-3 * coarse.absolute);
    assert!((coarse.circulation - fine.circulation).abs() < 1e-9 * fine.absolute);
}

#[test]
fn bad_input_is_refused_with_the_field_named() {
    let err = episodic_random_mdp(3, 2, 0.9, 0.0, 1)
        .unwrap_err()
        .to_string();
    assert!(err.contains("end_prob"), "{err}");
    let a = DMatrix::zeros(2, 2);
    let err = angle_degrees(&a, &DMatrix::zeros(2, 2))
        .unwrap_err()
        .to_string();
    assert!(err.contains("direction"), "{err}");
    let err = angle_degrees(&a, &DMatrix::zeros(3, 2))
        .unwrap_err()
        .to_string();
    assert!(err.contains('b'), "{err}");
}
