//! Gradient checks of the hand-derived derivatives, and the conjugate-gradient solver.
//!
//! Each analytic derivative is compared with a central finite difference
//! `(f(x + h e_i) − f(x − h e_i)) / 2h`, whose truncation error is `O(h²)`; with `h = 1e-5` the
//! relative error of a correct derivative is ~1e-9, so the 1e-6 threshold separates a right
//! derivative from a wrong one by orders of magnitude.

use nalgebra::{DMatrix, DVector};
use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use rlbook::dist::{Categorical, DiagGaussian};
use rlbook::linalg::{conjugate_gradient, gemm, matmul};
use rlbook::nn::{orthogonal, tanh, tanh_f32, tanh_in_place, tanh_in_place_f32, Activation, Mlp};
use rlbook::optim::{clip_grad_norm, linear_anneal, Adam, Sgd};

const H: f64 = 1e-5;

fn rel_err(a: &[f64], b: &[f64]) -> f64 {
    let diff: f64 = a
        .iter()
        .zip(b)
        .map(|(x, y)| (x - y).powi(2))
        .sum::<f64>()
        .sqrt();
    let scale: f64 = a.iter().chain(b).map(|x| x * x).sum::<f64>().sqrt();
    diff / scale.max(1e-12)
}

fn fd_grad(f: impl Fn(&[f64]) -> f64, x: &[f64]) -> Vec<f64> {
    (0..x.len())
        .map(|i| {
            let mut p = x.to_vec();
            let mut m = x.to_vec();
            p[i] += H;
            m[i] -= H;
            (f(&p) - f(&m)) / (2.0 * H)
        })
        .collect()
}

fn rng(seed: u64) -> Xoshiro256PlusPlus {
    Xoshiro256PlusPlus::seed_from_u64(seed)
}

fn random_matrix(r: usize, c: usize, rng: &mut Xoshiro256PlusPlus) -> DMatrix<f64> {
    DMatrix::from_fn(r, c, |_, _| rng.random_range(-1.0..1.0))
}

fn nets(rng: &mut Xoshiro256PlusPlus) -> Vec<Mlp> {
    let mut nets: Vec<Mlp> = [Activation::Tanh, Activation::Relu, Activation::Identity]
        .iter()
        .map(|&act| Mlp::new(&[3, 5, 4, 2], act, Activation::Tanh, 1.0, rng).unwrap())
        .collect();
    // A bias-free linear map, with weights moved off zero.
    let mut linear = Mlp::linear(3, 2).unwrap();
    let theta = DVector::from_fn(linear.n_params(), |_, _| rng.random_range(-1.0..1.0));
    linear.set_params(&theta).unwrap();
    assert_eq!(linear.n_params(), 6);
    nets.push(linear);
    nets
}

#[test]
fn mlp_vjp_matches_finite_differences() {
    let mut r = rng(1);
    for net in nets(&mut r) {
        let x = random_matrix(3, 6, &mut r);
        let ybar = random_matrix(2, 6, &mut r);
        // Scalar objective ℓ(θ, X) = ⟨Ȳ, f_θ(X)⟩, whose gradients are exactly the VJP.
        let cache = net.forward_cached(&x);
        let (g_theta, g_x) = net.backward(&cache, &ybar);
        // The parameter gradient alone is the same computation, stopped before `∂ℓ/∂X`.
        assert_eq!(net.param_grad(&cache, &ybar), g_theta);
        let theta = net.params();
        let loss_theta = |t: &[f64]| {
            let mut n = net.clone();
            n.set_params(&DVector::from_column_slice(t)).unwrap();
            n.forward(&x).dot(&ybar)
        };
        let fd = fd_grad(loss_theta, theta.as_slice());
        let e = rel_err(g_theta.as_slice(), &fd);
        assert!(e < 1e-6, "parameter VJP relative error {e:e}");
        let loss_x = |xs: &[f64]| {
            net.forward(&DMatrix::from_column_slice(3, 6, xs))
                .dot(&ybar)
        };
        let fd = fd_grad(loss_x, x.as_slice());
        let e = rel_err(g_x.as_slice(), &fd);
        assert!(e < 1e-6, "input VJP relative error {e:e}");
    }
}

#[test]
fn mlp_jvp_matches_finite_differences() {
    let mut r = rng(2);
    for net in nets(&mut r) {
        let x = random_matrix(3, 5, &mut r);
        let theta = net.params();
        let v = DVector::from_fn(theta.len(), |_, _| r.random_range(-1.0..1.0));
        let (y, ydot) = net.jvp(&x, &v);
        assert!(
            (y - net.forward(&x)).norm() < 1e-14,
            "JVP's primal output differs"
        );
        let at = |s: f64| {
            let mut n = net.clone();
            n.set_params(&(&theta + &v * s)).unwrap();
            n.forward(&x)
        };
        let fd = (at(H) - at(-H)) / (2.0 * H);
        let e = rel_err(ydot.as_slice(), fd.as_slice());
        assert!(e < 1e-6, "JVP relative error {e:e}");
        // JVP and VJP are adjoint: ⟨Ȳ, J v⟩ = ⟨Jᵀ Ȳ, v⟩.
        let ybar = random_matrix(2, 5, &mut r);
        let (g, _) = net.backward(&net.forward_cached(&x), &ybar);
        assert!((ydot.dot(&ybar) - g.dot(&v)).abs() < 1e-10);
    }
}

#[test]
fn params_round_trip_and_shape_errors() {
    let mut r = rng(3);
    let mut net = Mlp::new(
        &[4, 8, 2],
        Activation::Tanh,
        Activation::Identity,
        0.01,
        &mut r,
    )
    .unwrap();
    assert_eq!(net.n_params(), 4 * 8 + 8 + 8 * 2 + 2);
    let p = net.params().map(|x| x + 1.0);
    net.set_params(&p).unwrap();
    assert_eq!(net.params(), p);
    let err = net.set_params(&DVector::zeros(3)).unwrap_err().to_string();
    assert!(err.contains("params.len() = 3"), "{err}");
    assert!(Mlp::new(&[4], Activation::Tanh, Activation::Identity, 1.0, &mut r).is_err());
    assert!(Mlp::new(
        &[4, 0, 2],
        Activation::Tanh,
        Activation::Identity,
        1.0,
        &mut r
    )
    .is_err());
}

#[test]
fn orthogonal_init_is_orthogonal_with_gain() {
    let mut r = rng(4);
    for (rows, cols) in [(8, 3), (3, 8), (5, 5)] {
        let w = orthogonal(rows, cols, 2.0, &mut r);
        let gram = if rows >= cols {
            w.transpose() * &w
        } else {
            &w * w.transpose()
        };
        let k = rows.min(cols);
        let eye = DMatrix::<f64>::identity(k, k) * 4.0;
        assert!((gram - eye).norm() < 1e-12);
    }
}

fn categorical_from(z: &[f64]) -> Categorical {
    Categorical::from_logits(z)
}

#[test]
fn categorical_score_kl_entropy_gradients() {
    let mut r = rng(5);
    for _ in 0..5 {
        let zp: Vec<f64> = (0..4).map(|_| r.random_range(-2.0..2.0)).collect();
        let zq: Vec<f64> = (0..4).map(|_| r.random_range(-2.0..2.0)).collect();
        let p = categorical_from(&zp);
        let q = categorical_from(&zq);
        for a in 0..4 {
            let fd = fd_grad(|z| categorical_from(z).log_prob(a), &zp);
            assert!(rel_err(&p.grad_log_prob(a), &fd) < 1e-6);
        }
        let fd = fd_grad(|z| categorical_from(z).kl(&q), &zp);
        assert!(rel_err(&p.grad_kl_wrt_self(&q), &fd) < 1e-6);
        let fd = fd_grad(|z| p.kl(&categorical_from(z)), &zq);
        assert!(rel_err(&p.grad_kl_wrt_other(&q), &fd) < 1e-6);
        let fd = fd_grad(|z| categorical_from(z).entropy(), &zp);
        assert!(rel_err(&p.grad_entropy(), &fd) < 1e-6);
        // The Fisher matrix is E[score scoreᵀ] and the Hessian of KL(p_old‖p) at p = p_old.
        let mut e_ss = DMatrix::zeros(4, 4);
        for a in 0..4 {
            let s = DVector::from_vec(p.grad_log_prob(a));
            e_ss += &s * s.transpose() * p.probs[a];
        }
        assert!((p.fisher() - &e_ss).norm() < 1e-12);
        let hess_col = |j: usize| {
            fd_grad(
                |z| {
                    let mut zz = zp.clone();
                    zz[j] = z[0];
                    DVector::from_vec(p.grad_kl_wrt_other(&categorical_from(&zz)))[j]
                },
                &[zp[j]],
            )[0]
        };
        for j in 0..4 {
            assert!((hess_col(j) - p.fisher()[(j, j)]).abs() < 1e-6);
        }
        let v: Vec<f64> = (0..4).map(|_| r.random_range(-1.0..1.0)).collect();
        let mv = p.fisher() * DVector::from_column_slice(&v);
        assert!(rel_err(&p.fisher_vector(&v), mv.as_slice()) < 1e-12);
        assert!(p.kl(&p).abs() < 1e-15 && p.kl(&q) > 0.0);
    }
}

fn gaussian_from(params: &[f64]) -> DiagGaussian {
    let k = params.len() / 2;
    DiagGaussian::new(&params[..k], &params[k..])
}

#[test]
fn gaussian_score_kl_entropy_gradients() {
    let mut r = rng(6);
    for _ in 0..5 {
        let pp: Vec<f64> = (0..6).map(|_| r.random_range(-1.0..1.0)).collect();
        let qq: Vec<f64> = (0..6).map(|_| r.random_range(-1.0..1.0)).collect();
        let p = gaussian_from(&pp);
        let q = gaussian_from(&qq);
        let a = p.sample(&mut r);
        let fd = fd_grad(|x| gaussian_from(x).log_prob(&a), &pp);
        assert!(rel_err(&p.grad_log_prob(&a), &fd) < 1e-6);
        let fd = fd_grad(|x| gaussian_from(x).kl(&q), &pp);
        assert!(rel_err(&p.grad_kl_wrt_self(&q), &fd) < 1e-6);
        let fd = fd_grad(|x| p.kl(&gaussian_from(x)), &qq);
        assert!(rel_err(&p.grad_kl_wrt_other(&q), &fd) < 1e-6);
        let fd = fd_grad(|x| gaussian_from(x).entropy(), &pp);
        assert!(rel_err(&p.grad_entropy(), &fd) < 1e-6);
        // Fisher = Hessian of KL(p‖q) in q's parameters at q = p.
        for j in 0..6 {
            let h = fd_grad(
                |x| {
                    let mut y = pp.clone();
                    y[j] = x[0];
                    p.grad_kl_wrt_other(&gaussian_from(&y))[j]
                },
                &[pp[j]],
            )[0];
            assert!((h - p.fisher()[(j, j)]).abs() < 1e-5 * p.fisher()[(j, j)].max(1.0));
        }
        assert!(p.kl(&p).abs() < 1e-15 && p.kl(&q) > 0.0);
    }
}

#[test]
fn gaussian_log_prob_integrates_to_one_and_samples_match_moments() {
    let p = DiagGaussian::new(&[0.3], &[-0.7]);
    let (lo, hi, n) = (-6.0, 6.0, 20_000);
    let dx = (hi - lo) / n as f64;
    let total: f64 = (0..n)
        .map(|i| p.log_prob(&[lo + (i as f64 + 0.5) * dx]).exp() * dx)
        .sum();
    assert!((total - 1.0).abs() < 1e-9);
    let mut r = rng(7);
    let m = 200_000;
    let xs: Vec<f64> = (0..m).map(|_| p.sample(&mut r)[0]).collect();
    let mean = xs.iter().sum::<f64>() / m as f64;
    let sigma = (-0.7f64).exp();
    // The sample mean's standard error is σ/√m; 5 of them is a p ≈ 6e-7 event.
    assert!((mean - 0.3).abs() < 5.0 * sigma / (m as f64).sqrt());
}

#[test]
fn categorical_sampling_matches_probabilities() {
    let p = Categorical::from_logits(&[0.0, 1.0, -1.0]);
    let mut r = rng(8);
    let m = 100_000;
    let mut counts = [0usize; 3];
    for _ in 0..m {
        counts[p.sample(&mut r)] += 1;
    }
    for (c, q) in counts.iter().zip(&p.probs) {
        let se = (q * (1.0 - q) / m as f64).sqrt();
        assert!((*c as f64 / m as f64 - q).abs() < 5.0 * se);
    }
}

/// `Q Λ Qᵀ` with a Haar-random orthogonal `Q` and eigenvalues spread over [0.5, 20]: a
/// condition number of 40, where floating-point CG still behaves like the exact algorithm.
fn random_spd(d: usize, r: &mut Xoshiro256PlusPlus) -> DMatrix<f64> {
    let q = orthogonal(d, d, 1.0, r);
    let eig = DVector::from_fn(d, |_, _| r.random_range(0.5..20.0));
    &q * DMatrix::from_diagonal(&eig) * q.transpose()
}

#[test]
fn cg_converges_within_d_iterations_and_matches_cholesky() {
    let mut r = rng(9);
    for d in [1, 2, 5, 10, 20, 40] {
        let a = random_spd(d, &mut r);
        let b = DVector::from_fn(d, |_, _| r.random_range(-1.0..1.0));
        let res = conjugate_gradient(|v| &a * v, &b, 1e-9, 10 * d);
        assert!(
            res.iterations <= d,
            "d = {d}: {} iterations",
            res.iterations
        );
        let exact = a.clone().cholesky().unwrap().solve(&b);
        let true_residual = (&b - &a * &res.x).norm();
        assert!(true_residual < 1e-8, "d = {d}: residual {true_residual:e}");
        assert!((&res.x - &exact).norm() / exact.norm() < 1e-8);
    }
}

#[test]
fn cg_respects_iteration_cap_and_stops_on_negative_curvature() {
    let mut r = rng(10);
    let a = random_spd(30, &mut r);
    let b = DVector::from_element(30, 1.0);
    let res = conjugate_gradient(|v| &a * v, &b, 1e-12, 3);
    assert_eq!(res.iterations, 3);
    assert!(res.residual_norm > 1e-12);
    let neg = -DMatrix::<f64>::identity(3, 3);
    let res = conjugate_gradient(|v| &neg * v, &DVector::from_element(3, 1.0), 1e-10, 10);
    assert_eq!(res.iterations, 0);
}

#[test]
fn optimizers_minimize_a_quadratic() {
    // f(θ) = ½‖θ − c‖², ∇f = θ − c.
    let c = DVector::from_vec(vec![1.0, -2.0, 3.0]);
    let mut theta = DVector::zeros(3);
    let mut sgd = Sgd::new(0.1).unwrap();
    for _ in 0..200 {
        let g = &theta - &c;
        sgd.step(&mut theta, &g);
    }
    assert!((&theta - &c).norm() < 1e-8);
    let mut theta = DVector::zeros(3);
    let mut adam = Adam::new(3, 0.05, 1e-8).unwrap();
    for _ in 0..2000 {
        let g = &theta - &c;
        adam.step(&mut theta, &g);
    }
    assert!((&theta - &c).norm() < 1e-3);
    // Adam's first step has size lr in every coordinate (bias correction).
    let mut theta = DVector::zeros(3);
    let mut adam = Adam::new(3, 0.01, 1e-12).unwrap();
    adam.step(&mut theta, &DVector::from_vec(vec![5.0, -0.001, 2.0]));
    assert!((theta.abs() - DVector::from_element(3, 0.01)).norm() < 1e-9);
    assert!(Adam::new(3, -1.0, 1e-8).is_err() && Adam::new(3, 1e-3, 0.0).is_err());
    assert!(Sgd::new(f64::NAN).is_err());
}

#[test]
fn grad_clipping_and_annealing() {
    let mut g = DVector::from_vec(vec![3.0, 4.0]);
    let norm = clip_grad_norm(&mut g, 1.0);
    assert_eq!(norm, 5.0);
    assert!((g.norm() - 1.0).abs() < 1e-6);
    let mut small = DVector::from_vec(vec![0.3, 0.4]);
    clip_grad_norm(&mut small, 1.0);
    assert_eq!(small, DVector::from_vec(vec![0.3, 0.4]));
    assert_eq!(linear_anneal(1.0, 0, 4), 1.0);
    assert_eq!(linear_anneal(1.0, 2, 4), 0.5);
    assert_eq!(linear_anneal(1.0, 4, 4), 0.0);
}

/// The network's `tanh` against libm's on a dense grid and at the edges: absolute error at the
/// level of one rounding (the derivation in `src/nn/tanh.rs` bounds it near 2.2e-16), relative
/// error tiny near 0 (the Taylor branch), exact saturation, odd symmetry, NaN propagation — and
/// the vectorized slice version equal bit for bit to the scalar one.
#[test]
fn fast_tanh_matches_libm() {
    let mut xs: Vec<f64> = (-250_000..=250_000).map(|i| i as f64 * 1e-4).collect();
    xs.extend([
        1e-300, -1e-300, 1e-10, 0.00999, 0.01, 19.9, 20.0, 21.0, 700.0, -700.0,
    ]);
    xs.extend([f64::INFINITY, f64::NEG_INFINITY]);
    let mut worst_abs: f64 = 0.0;
    for &x in &xs {
        let (ours, libm) = (tanh(x), x.tanh());
        worst_abs = worst_abs.max((ours - libm).abs());
        assert_eq!(tanh(-x), -ours, "odd symmetry at {x}");
        if x.abs() < 0.01 && x != 0.0 {
            assert!(
                ((ours - libm) / libm).abs() < 1e-15,
                "relative error at {x}"
            );
        }
    }
    assert!(worst_abs <= 2.5e-16, "worst absolute error {worst_abs:e}");
    assert_eq!(tanh(30.0), 1.0);
    assert_eq!(tanh(f64::NEG_INFINITY), -1.0);
    assert!(tanh(f64::NAN).is_nan());
    let mut slice = xs.clone();
    tanh_in_place(&mut slice);
    for (x, y) in xs.iter().zip(&slice) {
        assert_eq!(y.to_bits(), tanh(*x).to_bits(), "slice vs scalar at {x}");
    }
}

/// The single-precision `tanh` against the double-precision one on a dense grid: within a few
/// `f32` roundings absolutely and relatively (an `f32` ulp near 1 is 6e-8, near 0 relative
/// 6e-8), exactly odd, saturating at ±1, NaN kept, and the slice form equal to the scalar one.
#[test]
fn single_precision_tanh_is_within_a_few_roundings() {
    let mut xs: Vec<f32> = (-120_000..=120_000).map(|i| i as f32 * 1e-4).collect();
    xs.extend([
        1e-30, -1e-30, 1e-6, 0.2499, 0.25, 8.9, 9.0, 9.5, 80.0, -80.0,
    ]);
    let (mut worst_abs, mut worst_rel): (f64, f64) = (0.0, 0.0);
    for &x in &xs {
        let (ours, exact) = (f64::from(tanh_f32(x)), f64::from(x).tanh());
        worst_abs = worst_abs.max((ours - exact).abs());
        if x != 0.0 {
            worst_rel = worst_rel.max(((ours - exact) / exact).abs());
        }
        assert_eq!(tanh_f32(-x), -tanh_f32(x), "odd symmetry at {x}");
    }
    // Measured here: 8.8e-8 absolute, 1.8e-7 relative; the bounds leave a factor of 1.7.
    assert!(worst_abs <= 1.5e-7, "worst absolute error {worst_abs:e}");
    assert!(worst_rel <= 3e-7, "worst relative error {worst_rel:e}");
    assert_eq!(tanh_f32(20.0), 1.0);
    assert_eq!(tanh_f32(f32::NEG_INFINITY), -1.0);
    assert!(tanh_f32(f32::NAN).is_nan());
    let mut slice = xs.clone();
    tanh_in_place_f32(&mut slice);
    for (x, y) in xs.iter().zip(&slice) {
        assert_eq!(
            y.to_bits(),
            tanh_f32(*x).to_bits(),
            "slice vs scalar at {x}"
        );
    }
}

/// A network cast to `f32` and back holds its parameters rounded to `f32`, and its forward
/// and backward passes agree with the `f64` network's to single precision (relative 1e-5 of
/// the largest entry, a few hundred `f32` roundings along a 64-wide sum).
#[test]
fn a_network_in_single_precision_agrees_to_single_precision() {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(4);
    let net = Mlp::new(
        &[4, 64, 64, 2],
        Activation::Tanh,
        Activation::Identity,
        1.0,
        &mut rng,
    )
    .unwrap();
    let single: Mlp<f32> = net.cast();
    let back: Mlp<f64> = single.cast();
    for (a, b) in net.params().iter().zip(back.params().iter()) {
        assert_eq!(*b, f64::from(*a as f32));
    }
    let x = DMatrix::from_fn(4, 128, |i, j| ((i * 31 + j * 7) % 23) as f64 / 11.5 - 1.0);
    let dy = DMatrix::from_fn(2, 128, |i, j| ((i + 3 * j) % 5) as f64 / 5.0 - 0.4);
    let close = |a: &[f64], b: &[f64], what: &str| {
        let scale = a.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let worst = a
            .iter()
            .zip(b)
            .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
        assert!(
            worst <= 1e-5 * scale,
            "{what}: {worst:e} against scale {scale:e}"
        );
    };
    let y64 = net.forward(&x);
    let y32 = single.forward(&x.map(|v| v as f32)).map(f64::from);
    close(y64.as_slice(), y32.as_slice(), "forward");
    let (g64, _) = net.backward(&net.forward_cached(&x), &dy);
    let cache = single.forward_cached(&x.map(|v| v as f32));
    let (g32, _) = single.backward(&cache, &dy.map(|v| v as f32));
    close(g64.as_slice(), g32.map(f64::from).as_slice(), "backward");
    // Parameters written from f64 are rounded, and a wrong length is refused.
    let mut copy: Mlp<f32> = single.clone();
    copy.set_params_from_f64(net.params().as_slice()).unwrap();
    assert_eq!(copy, single);
    let err = copy.set_params_from_f64(&[0.0; 3]).unwrap_err().to_string();
    assert!(err.contains("params.len()") && err.contains('3'), "{err}");
}

/// `gemm` with every transpose combination against nalgebra's own products.
#[test]
fn gemm_matches_nalgebra_for_all_transposes() {
    let mut r = rng(11);
    for (m, k, n) in [(1, 1, 1), (4, 64, 4), (64, 4, 128), (3, 7, 5), (2, 64, 1)] {
        let a = random_matrix(m, k, &mut r);
        let b = random_matrix(k, n, &mut r);
        let expect = &a * &b;
        let at = a.transpose();
        let bt = b.transpose();
        for (ta, tb) in [(false, false), (true, false), (false, true), (true, true)] {
            let got = matmul(if ta { &at } else { &a }, ta, if tb { &bt } else { &b }, tb);
            assert!((&got - &expect).norm() <= 1e-12 * expect.norm().max(1.0));
        }
        let mut c = DMatrix::from_element(m, n, 1.0);
        gemm(2.0, &a, false, &b, false, 3.0, &mut c);
        let want = &expect * 2.0 + DMatrix::from_element(m, n, 3.0);
        assert!((&c - &want).norm() <= 1e-12 * want.norm());
    }
}

/// `linalg::all_finite` agrees with testing every entry, wherever the one bad entry sits (in
/// the eight-entry chunks or in the rest) and whatever it is (±∞, NaN); −0 and huge finite
/// entries count as finite.
#[test]
fn all_finite_finds_any_bad_entry() {
    use rlbook::linalg::all_finite;
    assert!(all_finite(&[]));
    for n in [1usize, 7, 8, 9, 64, 67] {
        let xs: Vec<f64> = (0..n).map(|i| (i as f64 - 3.0) * 1e300).collect();
        assert!(all_finite(&xs), "n = {n}");
        assert!(all_finite(&vec![-0.0; n]), "n = {n}, −0");
        for i in 0..n {
            for bad in [f64::INFINITY, f64::NEG_INFINITY, f64::NAN] {
                let mut ys = xs.clone();
                ys[i] = bad;
                assert!(!all_finite(&ys), "n = {n}, {bad} at {i}");
            }
        }
    }
}

/// The `f32` product (the networks' single-precision passes) against the exact product of the
/// same `f32` inputs, for shapes that cover every edge of its 16 × 4 tiles, products large
/// enough to go to `sgemm`, every transpose, `β = 0` (whatever `C` held, even NaN, is not read)
/// and `β ≠ 0`: each entry within the standard bound `(k + 2) u Σ_p |A_ip B_pj|` of a
/// `k`-term `f32` sum, `u = 2⁻²⁴`. And a column of the product is bitwise the same whatever
/// columns come with it (what the networks' column split and the acting batches rely on).
#[test]
fn f32_gemm_is_within_the_rounding_bound_on_every_shape() {
    let mut r = rng(12);
    let mut f32_matrix =
        |rows: usize, cols: usize| random_matrix(rows, cols, &mut r).map(|v| v as f32);
    let u = 2f64.powi(-24);
    for &(m, k, n) in &[
        (1, 1, 1),
        (2, 64, 128),
        (7, 3, 5),
        (8, 8, 4),
        (9, 17, 6),
        (15, 64, 3),
        (16, 4, 128),
        (17, 2, 9),
        (33, 65, 7),
        (64, 64, 128),
        (64, 128, 4),
        (256, 256, 2),
        (257, 5, 3),
        (5, 300, 2),
        (3, 0, 4),
    ] {
        let (a, b) = (f32_matrix(m, k), f32_matrix(k, n));
        let (a64, b64) = (a.map(f64::from), b.map(f64::from));
        let (exact, bound) = (&a64 * &b64, a64.abs() * b64.abs());
        let (at, bt) = (a.transpose(), b.transpose());
        for (ta, tb) in [(false, false), (true, false), (false, true), (true, true)] {
            let (op_a, op_b) = (if ta { &at } else { &a }, if tb { &bt } else { &b });
            let mut c = DMatrix::from_element(m, n, f32::NAN);
            gemm(1.0, op_a, ta, op_b, tb, 0.0, &mut c);
            let mut c2 = DMatrix::from_element(m, n, 0.5f32);
            gemm(2.0, op_a, ta, op_b, tb, 3.0, &mut c2);
            for j in 0..n {
                for i in 0..m {
                    let tol = (k as f64 + 2.0) * u * bound[(i, j)];
                    let got = f64::from(c[(i, j)]);
                    assert!(
                        (got - exact[(i, j)]).abs() <= tol,
                        "({m}, {k}, {n}) transposes {ta} {tb} at ({i}, {j}): {got} vs {}",
                        exact[(i, j)]
                    );
                    let want = 2.0 * exact[(i, j)] + 1.5;
                    let got = f64::from(c2[(i, j)]);
                    assert!((got - want).abs() <= 2.0 * tol + 4.0 * u * want.abs());
                }
            }
            for j in [0, n / 2, n - 1] {
                let one = matmul(op_a, ta, &b.columns(j, 1).into_owned(), false);
                let whole = matmul(op_a, ta, &b, false);
                assert_eq!(
                    one.column(0),
                    whole.column(j),
                    "column {j} alone, ({m}, {k}, {n})"
                );
            }
        }
    }
}
