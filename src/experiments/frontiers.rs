//! The frontiers page's demonstration: the direction practical implementations follow, without
//! the factor `γᵗ`, is not the gradient of the discounted objective, and not the gradient of any
//! function (Nota & Thomas 2020) — measured exactly on finite MDPs with softmax logits.
//!
//! With `π(·|s) = softmax(z_s)` the policy gradient theorem gives
//! `∂J/∂z_{s,a} = η_γ(s) π(a|s) A_γ(s,a)` with the discounted visits `η_γ(s) = Σ_t γᵗ Pr(s_t = s)`
//! ([`crate::exact::logit_gradient`]). Weighting every step's score by `A_γ(s_t, a_t)` alone,
//! `E[Σ_t ∇log π(a_t|s_t) A_γ(s_t, a_t)]`, replaces `η_γ` by the undiscounted visits
//! `η_1(s) = Σ_t Pr(s_t = s)`: [`undiscounted_direction`].

use std::path::{Path, PathBuf};

use nalgebra::{DMatrix, DVector};
use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};
use rand_xoshiro::Xoshiro256PlusPlus;

use crate::env::tabular::{FiniteMdp, FiniteMdpSpec};
use crate::error::{check_at_least, check_in_range, check_positive, Error, Result};
use crate::exact::{logit_gradient, policy_evaluation, q_from_v, state_visitation};
use crate::experiments::common::{save_figure, save_text};
use crate::mbrl::paml::softmax_policy;
use crate::plot::{learning_curves, Curve, Figure};
use crate::stats;

/// The discounts of the figure's sweep.
pub const SWEEP_GAMMAS: [f64; 10] = [0.5, 0.7, 0.8, 0.9, 0.95, 0.97, 0.99, 0.995, 0.999, 1.0];

/// States, actions and per-step end probability of the sweep's random episodic MDPs.
pub const SWEEP_SHAPE: (usize, usize, f64) = (6, 3, 0.05);

/// A random episodic MDP: [`FiniteMdp::random`] on `n_states` states, plus one terminal state
/// that every step enters with probability `end_prob` (the other transitions scaled by
/// `1 − end_prob`), so episodes last `1/end_prob` steps on average and the undiscounted visits
/// `η_1` are finite. The terminal state is the last one, `n_states`.
pub fn episodic_random_mdp(
    n_states: usize,
    n_actions: usize,
    gamma: f64,
    end_prob: f64,
    seed: u64,
) -> Result<FiniteMdp> {
    check_in_range("end_prob", end_prob, f64::MIN_POSITIVE, 1.0)?;
    let base = FiniteMdp::random(n_states, n_actions, gamma, seed)?.to_spec();
    let n = n_states + 1;
    let mut transitions: Vec<Vec<Vec<f64>>> = base
        .transitions
        .iter()
        .map(|rows| {
            rows.iter()
                .map(|row| {
                    let mut r: Vec<f64> = row.iter().map(|p| p * (1.0 - end_prob)).collect();
                    r.push(end_prob);
                    r
                })
                .collect()
        })
        .collect();
    let mut stay = vec![0.0; n];
    stay[n_states] = 1.0;
    transitions.push(vec![stay; n_actions]);
    let mut rewards = base.rewards.clone();
    rewards.push(vec![0.0; n_actions]);
    let mut initial = base.initial.clone();
    initial.push(0.0);
    FiniteMdp::new(FiniteMdpSpec {
        name: format!("episodic-{n_states}x{n_actions}-end{end_prob}-seed{seed}"),
        description: None,
        n_states: n,
        n_actions,
        gamma,
        initial,
        transitions,
        rewards,
        terminal: vec![n_states],
    })
}

// ANCHOR: undiscounted_direction
/// The direction practical implementations follow, in softmax-logit coordinates:
///
/// ```text
/// ḡ_{s,a} = η_1(s) π(a|s) A_γ(s,a),   η_1(s) = Σ_t Pr(s_t = s)  (no γᵗ),
/// ```
///
/// the expectation of `Σ_t ∇_z log π(a_t|s_t) A_γ(s_t, a_t)`. Equals [`logit_gradient`] at
/// `γ = 1`. Needs every state to reach a terminal state under `π` (else `η_1` is infinite).
pub fn undiscounted_direction(mdp: &FiniteMdp, pi: &DMatrix<f64>) -> Result<DMatrix<f64>> {
    let v = policy_evaluation(mdp, pi)?;
    let q = q_from_v(mdp, &v)?;
    let eta_1 = state_visitation(&mdp.with_gamma(1.0)?, pi)?;
    Ok(DMatrix::from_fn(mdp.n_states(), mdp.n_actions(), |s, a| {
        eta_1[s] * pi[(s, a)] * (q[(s, a)] - v[s])
    }))
}
// ANCHOR_END: undiscounted_direction

/// The angle in degrees between two directions (as flattened vectors), in `[0, 180]`; errors if
/// either is zero or they differ in shape.
pub fn angle_degrees(a: &DMatrix<f64>, b: &DMatrix<f64>) -> Result<f64> {
    if a.shape() != b.shape() {
        return Err(Error::invalid(
            "b",
            format!("{}×{} matrix", b.nrows(), b.ncols()),
            format!("must have the shape of a, {}×{}", a.nrows(), a.ncols()),
        ));
    }
    let (na, nb) = (a.norm(), b.norm());
    if na == 0.0 || nb == 0.0 {
        return Err(Error::invalid(
            "direction",
            "zero vector",
            "an angle needs two non-zero directions",
        ));
    }
    Ok((a.dot(b) / (na * nb)).clamp(-1.0, 1.0).acos().to_degrees())
}

/// Logits with i.i.d. `N(0, scale²)` entries (zero rows at terminal states).
pub fn random_logits(mdp: &FiniteMdp, scale: f64, rng: &mut Xoshiro256PlusPlus) -> DMatrix<f64> {
    DMatrix::from_fn(mdp.n_states(), mdp.n_actions(), |s, _| {
        let z: f64 = StandardNormal.sample(rng);
        if mdp.is_terminal(s) {
            0.0
        } else {
            scale * z
        }
    })
}

/// The angle between `ḡ` and `∇J` for random instances across discounts.
#[derive(Debug, Clone, PartialEq)]
pub struct GammaSweep {
    /// The discounts.
    pub gammas: Vec<f64>,
    /// `angles[i][k]`: instance `i` (its own MDP and policy) at `gammas[k]`, in degrees.
    pub angles: Vec<Vec<f64>>,
}

/// Measures [`angle_degrees`]`(ḡ, ∇J)` for `instances` random episodic MDPs of
/// [`SWEEP_SHAPE`] (MDP seed `seed + i`) and random policies (logits `N(0, 1)`), each at every
/// discount of `gammas` (the same MDP and policy across discounts).
pub fn gamma_sweep(gammas: &[f64], instances: usize, seed: u64) -> Result<GammaSweep> {
    check_at_least("instances", instances, 1)?;
    let (n, na, end) = SWEEP_SHAPE;
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let angles = (0..instances)
        .map(|i| {
            let mdp = episodic_random_mdp(n, na, 0.9, end, seed + i as u64)?;
            let pi = softmax_policy(&random_logits(&mdp, 1.0, &mut rng));
            gammas
                .iter()
                .map(|&g| {
                    let m = mdp.with_gamma(g)?;
                    angle_degrees(&undiscounted_direction(&m, &pi)?, &logit_gradient(&m, &pi)?)
                })
                .collect::<Result<Vec<f64>>>()
        })
        .collect::<Result<Vec<_>>>()?;
    Ok(GammaSweep {
        gammas: gammas.to_vec(),
        angles,
    })
}

/// The sweep's figure: the angle against `−log₁₀(1 − γ)`, mean ± s.e. over instances, with the
/// median and the largest instance as their own lines.
pub fn gamma_sweep_figure(sweep: &GammaSweep) -> Result<Figure> {
    // γ = 1 sits one decade past the last γ < 1 on this axis.
    let x: Vec<f64> = sweep
        .gammas
        .iter()
        .map(|&g| if g < 1.0 { -(1.0 - g).log10() } else { 4.0 })
        .collect();
    let column = |k: usize| -> Vec<f64> { sweep.angles.iter().map(|r| r[k]).collect() };
    let k_all = 0..sweep.gammas.len();
    let median: Vec<f64> = k_all.clone().map(|k| stats::median(&column(k))).collect();
    let max: Vec<f64> = k_all
        .map(|k| column(k).into_iter().fold(0.0, f64::max))
        .collect();
    learning_curves(
        "Angle between the γᵗ-free direction and ∇J (random episodic MDPs)",
        "−log₁₀(1 − γ)   (4 = γ = 1)",
        "angle (degrees)",
        &[
            // An angle lies in [0°, 180°].
            Curve::new("mean over instances", x.clone(), sweep.angles.clone())?.bounded(0.0, 180.0),
            Curve::new("median", x.clone(), vec![median])?,
            Curve::new("largest", x, vec![max])?,
        ],
    )
}

/// A vector field over the logits: `ḡ` or `∇J` at the softmax policy of `z`.
pub type LogitField = fn(&FiniteMdp, &DMatrix<f64>) -> Result<DMatrix<f64>>;

/// `∇J` as a [`LogitField`].
pub fn exact_field(mdp: &FiniteMdp, z: &DMatrix<f64>) -> Result<DMatrix<f64>> {
    logit_gradient(mdp, &softmax_policy(z))
}

/// `ḡ` as a [`LogitField`].
pub fn undiscounted_field(mdp: &FiniteMdp, z: &DMatrix<f64>) -> Result<DMatrix<f64>> {
    undiscounted_direction(mdp, &softmax_policy(z))
}

/// The work of a field around a circle and what it is compared with.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoopIntegral {
    /// `∮ g · dz` around the circle.
    pub circulation: f64,
    /// `∮ |g · dz|`, the scale a non-zero circulation is measured against.
    pub absolute: f64,
}

/// The circulation `∮ g · dz` of `field` around the circle `z(φ) = z0 + r (cos φ u + sin φ v)`,
/// by the trapezoid rule on `points` equally spaced angles (spectrally accurate for a smooth
/// periodic integrand). A gradient field has zero circulation around every loop (Stokes), so a
/// non-zero one proves that no function has `field` as its gradient.
pub fn loop_integral(
    mdp: &FiniteMdp,
    field: LogitField,
    z0: &DMatrix<f64>,
    u: &DMatrix<f64>,
    v: &DMatrix<f64>,
    radius: f64,
    points: usize,
) -> Result<LoopIntegral> {
    check_positive("radius", radius)?;
    check_at_least("points", points, 3)?;
    let dphi = std::f64::consts::TAU / points as f64;
    let (mut circulation, mut absolute) = (0.0, 0.0);
    for k in 0..points {
        let phi = k as f64 * dphi;
        let z = z0 + (u * phi.cos() + v * phi.sin()) * radius;
        let dz = (v * phi.cos() - u * phi.sin()) * (radius * dphi);
        let w = field(mdp, &z)?.dot(&dz);
        circulation += w;
        absolute += w.abs();
    }
    Ok(LoopIntegral {
        circulation,
        absolute,
    })
}

/// The relative asymmetry `‖Jac − Jacᵀ‖_F / ‖Jac + Jacᵀ‖_F` of a field's Jacobian over the
/// logits of the non-terminal states, by central differences with step `h`. A gradient field's
/// Jacobian is a Hessian, symmetric up to the difference error `O(h²)`.
pub fn jacobian_asymmetry(
    mdp: &FiniteMdp,
    field: LogitField,
    z0: &DMatrix<f64>,
    h: f64,
) -> Result<f64> {
    check_positive("h", h)?;
    let coords: Vec<(usize, usize)> = (0..mdp.n_states())
        .filter(|&s| !mdp.is_terminal(s))
        .flat_map(|s| (0..mdp.n_actions()).map(move |a| (s, a)))
        .collect();
    let d = coords.len();
    let mut jac = DMatrix::zeros(d, d);
    for (j, &(s, a)) in coords.iter().enumerate() {
        let mut plus = z0.clone();
        plus[(s, a)] += h;
        let mut minus = z0.clone();
        minus[(s, a)] -= h;
        let diff = (field(mdp, &plus)? - field(mdp, &minus)?) / (2.0 * h);
        let col = DVector::from_iterator(d, coords.iter().map(|&(s2, a2)| diff[(s2, a2)]));
        jac.set_column(j, &col);
    }
    let t = jac.transpose();
    Ok((&jac - &t).norm() / (&jac + &t).norm())
}

/// One instance's test for a potential: circulation and Jacobian asymmetry of `∇J` and `ḡ`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CurlMeasurement {
    /// The discount.
    pub gamma: f64,
    /// [`loop_integral`] of `∇J`.
    pub exact_loop: LoopIntegral,
    /// [`loop_integral`] of `ḡ`.
    pub undiscounted_loop: LoopIntegral,
    /// [`jacobian_asymmetry`] of `∇J`.
    pub exact_asymmetry: f64,
    /// [`jacobian_asymmetry`] of `ḡ`.
    pub undiscounted_asymmetry: f64,
}

/// [`CurlMeasurement`]s on one random episodic MDP of [`SWEEP_SHAPE`] (seed `seed`), at a random
/// policy and in a random plane (orthonormal `u`, `v`), for each discount: a circle of radius 1
/// with 256 points, Jacobians with `h = 10⁻⁴`.
pub fn curl_measurements(gammas: &[f64], seed: u64) -> Result<Vec<CurlMeasurement>> {
    let (n, na, end) = SWEEP_SHAPE;
    let mdp = episodic_random_mdp(n, na, 0.9, end, seed)?;
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let z0 = random_logits(&mdp, 1.0, &mut rng);
    let u0 = random_logits(&mdp, 1.0, &mut rng);
    let v0 = random_logits(&mdp, 1.0, &mut rng);
    // Gram-Schmidt: an orthonormal pair spanning the plane of the loop.
    let u = &u0 / u0.norm();
    let v1 = &v0 - &u * u.dot(&v0);
    let v = &v1 / v1.norm();
    gammas
        .iter()
        .map(|&g| {
            let m = mdp.with_gamma(g)?;
            Ok(CurlMeasurement {
                gamma: g,
                exact_loop: loop_integral(&m, exact_field, &z0, &u, &v, 1.0, 256)?,
                undiscounted_loop: loop_integral(&m, undiscounted_field, &z0, &u, &v, 1.0, 256)?,
                exact_asymmetry: jacobian_asymmetry(&m, exact_field, &z0, 1e-4)?,
                undiscounted_asymmetry: jacobian_asymmetry(&m, undiscounted_field, &z0, 1e-4)?,
            })
        })
        .collect()
}

/// The markdown table of the sweep (median, 90% quantile and largest angle per discount) and of
/// the curl measurements.
pub fn frontiers_table(sweep: &GammaSweep, curls: &[CurlMeasurement]) -> String {
    let mut out = format!(
        "Angle between ḡ (no γᵗ) and ∇J over {} random episodic MDPs ({} states, {} actions, \
         episodes of 1/{} = {:.0} steps on average) with random softmax policies, in degrees:\n\n\
         | γ | median | 90% quantile | largest |\n|---:|---:|---:|---:|\n",
        sweep.angles.len(),
        SWEEP_SHAPE.0,
        SWEEP_SHAPE.1,
        SWEEP_SHAPE.2,
        1.0 / SWEEP_SHAPE.2
    );
    for (k, g) in sweep.gammas.iter().enumerate() {
        let col: Vec<f64> = sweep.angles.iter().map(|r| r[k]).collect();
        out.push_str(&format!(
            "| {g} | {:.2} | {:.2} | {:.2} |\n",
            stats::median(&col),
            stats::quantile(&col, 0.9),
            col.iter().copied().fold(0.0, f64::max)
        ));
    }
    out.push_str(
        "\nCirculation around a circle of radius 1 in a random plane of logit space (256 points), \
         and the relative asymmetry of the field's Jacobian (central differences, h = 1e-4):\n\n\
         | γ | ∮ ∇J·dz | ∮ ḡ·dz | ∮ \\|ḡ·dz\\| | asym. Jac ∇J | asym. Jac ḡ |\n\
         |---:|---:|---:|---:|---:|---:|\n",
    );
    for c in curls {
        out.push_str(&format!(
            "| {} | {:.2e} | {:.3e} | {:.3e} | {:.1e} | {:.3e} |\n",
            c.gamma,
            c.exact_loop.circulation,
            c.undiscounted_loop.circulation,
            c.undiscounted_loop.absolute,
            c.exact_asymmetry,
            c.undiscounted_asymmetry
        ));
    }
    out
}

/// The discounts of the curl measurements.
pub const CURL_GAMMAS: [f64; 4] = [0.5, 0.9, 0.99, 1.0];

/// `rlbook figures pg_not_gradient`: the sweep over 50 instances (`pg_not_gradient.svg`) and the
/// table with the curl measurements (`pg_not_gradient.md`).
pub fn make_pg_not_gradient(out: &Path) -> Result<Vec<PathBuf>> {
    let sweep = gamma_sweep(&SWEEP_GAMMAS, 50, 1)?;
    let curls = curl_measurements(&CURL_GAMMAS, 7)?;
    Ok(vec![
        save_figure(out, "pg_not_gradient.svg", &gamma_sweep_figure(&sweep)?)?,
        save_text(out, "pg_not_gradient.md", &frontiers_table(&sweep, &curls))?,
    ])
}
