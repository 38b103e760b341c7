//! Chapter 7, part B: PAML on our linear system with REINFORCE planning.

use nalgebra::DMatrix;
use rlbook::mbrl::paml_linear::{
    paml_loss, paml_loss_grad, reinforce_gradient, ModelNoise, RotatingSystem, SharedRotationClass,
};

/// The analytic `∇_φ L` against central differences of `L` at an arbitrary model and gain.
#[test]
fn paml_gradient_matches_finite_differences() {
    let system = RotatingSystem::new(6).unwrap();
    let k = DMatrix::from_row_slice(2, 2, &[-0.3, 0.2, -0.1, -0.4]);
    let mut rng = rlbook::seeded(3);
    let real = system.rollouts(&k, 20, &mut rng).unwrap();
    let g_real = reinforce_gradient(&real, system.policy_std);
    let class = SharedRotationClass { dim: 6 };
    let mut model = class.fit_mle(&real).unwrap();
    model.phi[1] += 0.2;
    let noise = ModelNoise::draw(&real.starts(), 8, system.horizon, &mut rng).unwrap();
    let (loss, grad) = paml_loss_grad(&system, &model, &k, &g_real, &noise).unwrap();
    assert!((loss - paml_loss(&system, &model, &k, &g_real, &noise)).abs() <= 1e-9 * loss);
    let h = 1e-5;
    for c in 0..class.n_params() {
        let mut plus = model.clone();
        plus.phi[c] += h;
        let mut minus = model.clone();
        minus.phi[c] -= h;
        let fd = (paml_loss(&system, &plus, &k, &g_real, &noise)
            - paml_loss(&system, &minus, &k, &g_real, &noise))
            / (2.0 * h);
        assert!(
            (fd - grad[c]).abs() <= 1e-5 * (1.0 + grad.amax()),
            "parameter {c}: finite difference {fd} vs analytic {}",
            grad[c]
        );
    }
}
