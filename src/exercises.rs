//! Checkers for the notebooks' exercises.
//!
//! A student writes a function; the checker runs it next to the library's own on random inputs
//! and returns a [`CheckReport`] (it never panics, so a wrong attempt shows a message instead of
//! killing the kernel). A report displays itself in a notebook.

use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

use nalgebra::{DMatrix, DVector};

use crate::pg::estimators::reward_to_go;
use crate::rollout::discounted_return;

/// The outcome of checking a student's function.
#[derive(Debug, Clone, PartialEq)]
pub struct CheckReport {
    /// Exercise name.
    pub exercise: String,
    /// Cases tried.
    pub cases: usize,
    /// The first case that disagreed, described, or `None` if all agreed.
    pub first_failure: Option<String>,
}

impl CheckReport {
    /// True if every case agreed.
    pub fn passed(&self) -> bool {
        self.first_failure.is_none()
    }

    /// Shows the report as the value of a notebook cell.
    pub fn evcxr_display(&self) {
        println!("{self}");
    }
}

impl std::fmt::Display for CheckReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match &self.first_failure {
            None => write!(
                f,
                "✓ {}: all {} random cases agree with the library",
                self.exercise, self.cases
            ),
            Some(why) => write!(f, "✗ {}: {why}", self.exercise),
        }
    }
}

/// Checks a student's discounted return `R = Σ_t γᵗ r_t` against
/// [`crate::rollout::discounted_return`] on 200 random reward sequences (lengths 0–50, including
/// the empty episode) and discounts (including γ = 0 and γ = 1), to a relative tolerance of 1e-9.
pub fn check_discounted_return(student: impl Fn(&[f64], f64) -> f64) -> CheckReport {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(2024);
    let cases = 200;
    for case in 0..cases {
        let (rewards, gamma) = random_rewards(&mut rng, case);
        let len = rewards.len();
        let expected = discounted_return(&rewards, gamma);
        let got = student(&rewards, gamma);
        // Written so that a NaN answer counts as a disagreement.
        let agrees = (got - expected).abs() <= 1e-9 * expected.abs().max(1.0);
        if !agrees {
            let shown: Vec<String> = rewards.iter().take(4).map(|r| format!("{r:.3}")).collect();
            return CheckReport {
                exercise: "discounted return".into(),
                cases: case + 1,
                first_failure: Some(format!(
                    "case {case}: rewards [{}{}] ({} steps), gamma {gamma:.3}: yours {got}, expected {expected}",
                    shown.join(", "),
                    if len > 4 { ", …" } else { "" },
                    len
                )),
            };
        }
    }
    CheckReport {
        exercise: "discounted return".into(),
        cases,
        first_failure: None,
    }
}

/// A random test episode for case `case`: the first is empty; lengths 1–50; rewards in
/// `[−2, 2)`; `γ` cycles through 1, 0 and two draws from `[0.5, 1)`.
fn random_rewards(rng: &mut Xoshiro256PlusPlus, case: usize) -> (Vec<f64>, f64) {
    let len = if case == 0 {
        0
    } else {
        rng.random_range(1..=50)
    };
    let rewards: Vec<f64> = (0..len).map(|_| rng.random_range(-2.0..2.0)).collect();
    let gamma = match case % 4 {
        0 => 1.0,
        1 => 0.0,
        _ => rng.random_range(0.5..1.0),
    };
    (rewards, gamma)
}

/// Where a student's per-step answer first departs from the library's: a wrong length, or the
/// first step whose value differs by more than 1e-9 relative (a NaN counts as a difference).
fn per_step_disagreement(got: &[f64], expected: &[f64]) -> Option<String> {
    if got.len() != expected.len() {
        return Some(format!(
            "yours has {} entries, expected one per step",
            got.len()
        ));
    }
    (0..got.len())
        .find(|&t| {
            let agrees = (got[t] - expected[t]).abs() <= 1e-9 * expected[t].abs().max(1.0);
            !agrees
        })
        .map(|t| format!("at t = {t} yours {}, expected {}", got[t], expected[t]))
}

/// Checks a student's reward-to-go `G_t = Σ_{t' ≥ t} γ^{t'−t} r_{t'}` (one value per step)
/// against [`crate::pg::estimators::reward_to_go`] on 200 random reward sequences, to a relative
/// tolerance of 1e-9.
pub fn check_reward_to_go(student: impl Fn(&[f64], f64) -> Vec<f64>) -> CheckReport {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(2025);
    let cases = 200;
    let name = "reward-to-go".to_string();
    for case in 0..cases {
        let (rewards, gamma) = random_rewards(&mut rng, case);
        let expected = reward_to_go(&rewards, gamma);
        let got = student(&rewards, gamma);
        if let Some(why) = per_step_disagreement(&got, &expected) {
            return CheckReport {
                exercise: name,
                cases: case + 1,
                first_failure: Some(format!(
                    "case {case}: {} rewards, gamma {gamma:.3}: {why}",
                    rewards.len()
                )),
            };
        }
    }
    CheckReport {
        exercise: name,
        cases,
        first_failure: None,
    }
}

/// The signature of a student's conjugate-gradient solver: given `v ↦ A v`, `b` and an
/// iteration count, return `x ≈ A⁻¹ b`.
pub type CgSolver =
    dyn Fn(&dyn Fn(&DVector<f64>) -> DVector<f64>, &DVector<f64>, usize) -> DVector<f64>;

/// Checks a student's conjugate gradient on 30 random symmetric positive-definite systems of
/// sizes 1 to 30 (condition number ≤ 40): with `d` iterations the answer must match a Cholesky
/// solve to a relative error of 1e-6 — the lecture's "converges in at most d steps".
pub fn check_conjugate_gradient(student: &CgSolver) -> CheckReport {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(2026);
    let name = "conjugate gradient".to_string();
    for d in 1..=30 {
        let q = crate::nn::orthogonal(d, d, 1.0, &mut rng);
        let eig = DVector::from_fn(d, |_, _| rng.random_range(0.5..20.0));
        let a = &q * DMatrix::from_diagonal(&eig) * q.transpose();
        let b = DVector::from_fn(d, |_, _| rng.random_range(-1.0..1.0));
        let exact = a.clone().cholesky().expect("SPD by construction").solve(&b);
        let got = student(&|v: &DVector<f64>| &a * v, &b, d);
        let err = if got.len() == d {
            (&got - &exact).norm() / exact.norm()
        } else {
            f64::INFINITY
        };
        let agrees = err <= 1e-6;
        if !agrees {
            return CheckReport {
                exercise: name,
                cases: d,
                first_failure: Some(format!(
                    "d = {d}: relative error {err:.3e} after {d} iterations (needs ≤ 1e-6){}",
                    if got.len() == d {
                        String::new()
                    } else {
                        format!("; yours has {} entries", got.len())
                    }
                )),
            };
        }
    }
    CheckReport {
        exercise: name,
        cases: 30,
        first_failure: None,
    }
}

/// The signature of a student's GAE: `(rewards, values, next_values, episode_ends, γ, λ)` →
/// one advantage per step, with the arguments of [`crate::pg::gae::gae`].
pub type GaeFn = dyn Fn(&[f64], &[f64], &[f64], &[bool], f64, f64) -> Vec<f64>;

/// Checks a student's GAE(γ, λ) against [`crate::pg::gae::gae`] on 200 random rollouts of 1–40
/// steps with episode ends inside them (terminated: `next_values` 0; truncated: a bootstrap
/// value), λ cycling through 0, 1 and random values, to a relative tolerance of 1e-9.
pub fn check_gae(student: &GaeFn) -> CheckReport {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(2027);
    let name = "GAE".to_string();
    let cases = 200;
    for case in 0..cases {
        let n = rng.random_range(1..=40);
        let rewards: Vec<f64> = (0..n).map(|_| rng.random_range(-1.0..1.0)).collect();
        let values: Vec<f64> = (0..n).map(|_| rng.random_range(-1.0..1.0)).collect();
        let mut ends = vec![false; n];
        let mut next_values = vec![0.0; n];
        for t in 0..n {
            let u: f64 = rng.random();
            if u < 0.1 {
                ends[t] = true; // terminated: no future
            } else if u < 0.15 {
                ends[t] = true; // truncated: V(final observation)
                next_values[t] = rng.random_range(-1.0..1.0);
            } else if t + 1 < n {
                next_values[t] = values[t + 1];
            } else {
                next_values[t] = rng.random_range(-1.0..1.0);
            }
        }
        let gamma = rng.random_range(0.8..1.0);
        let lambda = match case % 3 {
            0 => 0.0,
            1 => 1.0,
            _ => rng.random_range(0.0..1.0),
        };
        let (expected, _) =
            crate::pg::gae::gae(&rewards, &values, &next_values, &ends, gamma, lambda);
        let got = student(&rewards, &values, &next_values, &ends, gamma, lambda);
        let describe = || {
            let boundaries: Vec<usize> = (0..n).filter(|&t| ends[t]).collect();
            format!(
                "case {case}: {n} steps, episode ends at {boundaries:?}, gamma {gamma:.3}, lambda {lambda:.3}"
            )
        };
        if let Some(why) = per_step_disagreement(&got, &expected) {
            return CheckReport {
                exercise: name,
                cases: case + 1,
                first_failure: Some(format!("{}: {why}", describe())),
            };
        }
    }
    CheckReport {
        exercise: name,
        cases,
        first_failure: None,
    }
}

/// What a student's Dyna-Q planning loop is given: the learned model, the states visited so far
/// (`ν̃`), the actions tried in each state, and the TD step size and discount.
pub struct PlanningInputs<'a> {
    /// The learned model `P̂, r̂`; `model.sample(x, a, rng)` draws `(r̃, X̃', terminal)`.
    pub model: &'a dyn crate::mbrl::dyna::TabularModel,
    /// The states visited so far.
    pub visited: &'a [usize],
    /// `tried[x]`: the actions tried in state `x` so far.
    pub tried: &'a [Vec<usize>],
    /// TD step size α.
    pub alpha: f64,
    /// Discount γ.
    pub gamma: f64,
}

/// The signature of a student's planning loop: `p` planning updates on `q` (states × actions),
/// drawing from `rng` in the library's order — `x = visited[rng.random_range(0..visited.len())]`,
/// then `a = tried[x][rng.random_range(0..tried[x].len())]`, then `model.sample(x, a, rng)` —
/// each followed by the Q-learning update `Q(x,a) += α (r̃ + γ max_a' Q(x̃',a') − Q(x,a))`
/// (no bootstrap if the sampled transition is terminal).
pub type PlanningFn = dyn Fn(&mut DMatrix<f64>, &PlanningInputs, usize, &mut crate::Rng);

/// Checks a student's Dyna-Q planning loop against [`crate::mbrl::dyna::DynaQ::plan_steps`]: on
/// the Dyna maze, after 20 different numbers of real steps (10 to 2005, no planning during them;
/// the later ones, after the goal has been reached, are where a wrong loop shows),
/// both plan `p ∈ {1, 5, 50}` updates from the same Q, model and random stream; every entry of
/// the resulting Q tables must agree to 1e-12.
pub fn check_dyna_planning(student: &PlanningFn) -> CheckReport {
    use crate::mbrl::dyna::{DynaConfig, DynaQ};
    let name = "Dyna-Q planning loop".to_string();
    let mut cases = 0;
    for (k, real_steps) in (1..=20).map(|k| (k, k * k * 5 + 5)).collect::<Vec<_>>() {
        for p in [1usize, 5, 50] {
            cases += 1;
            let config = DynaConfig {
                env: "dyna-maze".into(),
                seed: 100 + k as u64,
                planning_steps: 0,
                ..DynaConfig::default()
            };
            let outcome = (|| -> crate::Result<(DMatrix<f64>, DMatrix<f64>)> {
                let mut env = crate::env::make("dyna-maze")?;
                let mut agent = DynaQ::for_env(&config, env.as_ref())?;
                agent.run_steps(env.as_mut(), real_steps)?;
                let mut q = agent.q().clone();
                let mut rng = agent.planning_rng().clone();
                let inputs = PlanningInputs {
                    model: agent.model(),
                    visited: agent.visited(),
                    tried: agent.tried_actions(),
                    alpha: config.alpha,
                    gamma: config.gamma,
                };
                student(&mut q, &inputs, p, &mut rng);
                agent.plan_steps(p);
                Ok((q, agent.q().clone()))
            })();
            let (got, expected) = match outcome {
                Ok(pair) => pair,
                Err(e) => {
                    return CheckReport {
                        exercise: name,
                        cases,
                        first_failure: Some(format!("the checker could not set up a case: {e}")),
                    }
                }
            };
            if got.shape() != expected.shape() {
                return CheckReport {
                    exercise: name,
                    cases,
                    first_failure: Some(format!(
                        "after {real_steps} real steps, p = {p}: your Q is {:?}, expected {:?}",
                        got.shape(),
                        expected.shape()
                    )),
                };
            }
            if let Some((i, (g, e))) =
                got.iter()
                    .zip(expected.iter())
                    .enumerate()
                    .find(|(_, (g, e))| {
                        let agrees = (*g - *e).abs() <= 1e-12;
                        !agrees
                    })
            {
                let (x, a) = (i % got.nrows(), i / got.nrows());
                return CheckReport {
                    exercise: name,
                    cases,
                    first_failure: Some(format!(
                        "after {real_steps} real steps, p = {p}: Q({x}, {a}) is {g}, expected {e}"
                    )),
                };
            }
        }
    }
    CheckReport {
        exercise: name,
        cases,
        first_failure: None,
    }
}

/// Checks a student's mechanical energy `E(θ, θ̇)` of the rapier pendulum
/// ([`crate::env::robots::RapierPendulum`]: a uniform rod of mass m = 1 kg and length l = 1 m on
/// a pivot at one end, θ = 0 upright, g = 9.8 m/s²) against [`RapierPendulum::energy`] at 100
/// states, to a relative tolerance of 1e-9:
///
/// `E = ½ (m l²/3) θ̇² + m g (l/2) cos θ`,
///
/// the kinetic energy of a rotation about the pivot (inertia `m l²/12` about the centre plus
/// `m (l/2)²` by the parallel-axis theorem) and the potential energy of the centre of mass, with
/// its zero at the pivot's height. The states are the upright and hanging rest states, then θ in
/// `[−2π, 2π)` (unwrapped, as the robot reports it) and θ̇ in `[−8, 8)`; each is written into a
/// `RapierPendulum` with `set_state`, so the reference is the robot's own. When every answer is
/// off by the same constant, the report says so: the potential's zero is elsewhere.
///
/// [`RapierPendulum::energy`]: crate::env::robots::RapierPendulum::energy
pub fn check_pendulum_energy(student: impl Fn(f64, f64) -> f64) -> CheckReport {
    use crate::env::robots::RapierPendulum;
    use crate::env::Env;
    use std::f64::consts::PI;
    let name = "pendulum energy".to_string();
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(2028);
    let mut states = vec![[0.0, 0.0], [PI, 0.0]];
    while states.len() < 100 {
        states.push([
            rng.random_range(-2.0 * PI..2.0 * PI),
            rng.random_range(-8.0..8.0),
        ]);
    }
    let mut pendulum = RapierPendulum::new();
    let mut offsets = Vec::with_capacity(states.len());
    let mut first_failure = None;
    for (case, &[theta, theta_dot]) in states.iter().enumerate() {
        if let Err(e) = pendulum.set_state(&[theta, theta_dot]) {
            return CheckReport {
                exercise: name,
                cases: case + 1,
                first_failure: Some(format!("the checker could not set up a case: {e}")),
            };
        }
        let expected = pendulum.energy();
        let got = student(theta, theta_dot);
        offsets.push(got - expected);
        // Written so that a NaN answer counts as a disagreement.
        let agrees = (got - expected).abs() <= 1e-9 * expected.abs().max(1.0);
        if !agrees && first_failure.is_none() {
            first_failure = Some((case, theta, theta_dot, got, expected));
        }
    }
    let Some((case, theta, theta_dot, got, expected)) = first_failure else {
        return CheckReport {
            exercise: name,
            cases: states.len(),
            first_failure: None,
        };
    };
    // A constant offset at every state: the right dynamics with another zero of the potential.
    let c = offsets[0];
    let constant = offsets
        .iter()
        .all(|d| (d - c).abs() <= 1e-9 * c.abs().max(1.0));
    let hint = if constant {
        format!(
            " (yours is off by the same {c:.6} J at every state: right up to a constant; put \
             the zero of the potential energy at the pivot's height)"
        )
    } else {
        String::new()
    };
    CheckReport {
        exercise: name,
        cases: case + 1,
        first_failure: Some(format!(
            "case {case}: θ = {theta:.4} rad, θ̇ = {theta_dot:.4} rad/s: yours {got}, expected {expected}{hint}"
        )),
    }
}

/// The signature of a student's VAML loss: `(model, data, φ, B)` ↦
/// `(1/n) Σ_{x,a,x'} n(x, a, x') sup_{‖w‖ ≤ B} |wᵀ(φ(x') − E_{P̂}[φ(X')|x,a])|²`, with the
/// arguments of [`crate::mbrl::vaml::vaml_loss`] (`φ` is the `N × d` feature table).
pub type VamlLossFn = dyn Fn(
    &crate::mbrl::model_class::BlockModel,
    &crate::mbrl::model_class::TransitionCounts,
    &DMatrix<f64>,
    f64,
) -> f64;

/// Checks a student's VAML loss against [`crate::mbrl::vaml::vaml_loss`] on 60 random cases —
/// random MDPs of 3–12 states and 1–3 actions, tabular and aggregated classes, MLE and
/// feature-matching models, 1–5 random features, `B ∈ [0.5, 3]`, 1–6 samples per pair — to a
/// relative tolerance of 1e-9. A wrong answer is compared with the usual slips (`B` for `B²`, no
/// `B²`, a sum instead of a mean, the supremum's square root) and the report says which it matches.
pub fn check_vaml_loss(student: &VamlLossFn) -> CheckReport {
    use crate::mbrl::model_class::{BlockClass, TransitionCounts};
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(2028);
    let name = "VAML loss".to_string();
    let cases = 60;
    for case in 0..cases {
        let n = rng.random_range(3..=12);
        let na = rng.random_range(1..=3);
        let k = if case % 2 == 0 {
            n
        } else {
            rng.random_range(1..=n)
        };
        let d = rng.random_range(1..=5);
        let phi = DMatrix::from_fn(n, d, |_, _| rng.random_range(-1.0..1.0));
        let b = rng.random_range(0.5..3.0);
        let per_pair = rng.random_range(1..=6);
        let outcome = (|| -> crate::Result<(f64, f64, f64, String)> {
            let mdp = crate::env::tabular::FiniteMdp::random(n, na, 0.9, 3000 + case as u64)?;
            let class = BlockClass::contiguous(n, k)?;
            let data = TransitionCounts::sample(&mdp, per_pair, &mut rng.clone());
            let model = if case % 3 == 0 {
                class.fit_mle(&data)?
            } else {
                class.fit_feature_mean(&data, &phi)?
            };
            let expected = crate::mbrl::vaml::vaml_loss(&model, &data, &phi, b)?;
            let got = student(&model, &data, &phi, b);
            // The usual slips, for the report.
            let mut sqrt_sum = 0.0;
            for x in 0..n {
                for a in 0..na {
                    let pred = model.feature_mean(x, a, &phi);
                    for (s, &c) in data.row(x, a).iter().enumerate() {
                        sqrt_sum += c * b * (phi.row(s).transpose() - &pred).norm();
                    }
                }
            }
            let total = data.total();
            let slips = [
                (expected / b, "the loss with B instead of B²"),
                (expected / (b * b), "the loss without the factor B²"),
                (
                    expected * total,
                    "the sum over the samples instead of the mean",
                ),
                (
                    sqrt_sum / total,
                    "the mean of B‖φ(x') − φ̂‖, without the square",
                ),
            ];
            let hint = slips
                .iter()
                .find(|(v, _)| (got - v).abs() <= 1e-9 * v.abs().max(1.0))
                .map_or(String::new(), |(_, what)| format!(" — yours equals {what}"));
            Ok((got, expected, total, hint))
        })();
        let (got, expected, total, hint) = match outcome {
            Ok(v) => v,
            Err(e) => {
                return CheckReport {
                    exercise: name,
                    cases: case + 1,
                    first_failure: Some(format!("the checker could not set up a case: {e}")),
                }
            }
        };
        let agrees = (got - expected).abs() <= 1e-9 * expected.abs().max(1.0);
        if !agrees {
            return CheckReport {
                exercise: name,
                cases: case + 1,
                first_failure: Some(format!(
                    "case {case}: {n} states, {na} actions, {k} blocks, d = {d}, B = {b:.3}, \
                     n = {total} transitions: yours {got}, expected {expected}{hint}"
                )),
            };
        }
    }
    CheckReport {
        exercise: name,
        cases,
        first_failure: None,
    }
}

/// A student's PAML loss: `(true MDP, model MDP, π) ↦ ‖∇_z J_P(π) − ∇_z J_P̂(π)‖²` for a
/// tabular softmax policy with logits `z` (the model MDP has the true rewards, discount and start).
pub type PamlLossFn =
    dyn Fn(&crate::env::tabular::FiniteMdp, &crate::env::tabular::FiniteMdp, &DMatrix<f64>) -> f64;

/// Checks a student's PAML loss against [`crate::mbrl::paml::paml_loss`] on 40 random cases —
/// random MDPs of 3–10 states and 2–3 actions, `γ ∈ [0.5, 0.95]`, softmax block models (tabular
/// or aggregated) with random logits, random softmax policies — to a relative tolerance of 1e-9.
/// A wrong answer is compared with the usual slips, step by step (the norm without the square,
/// the normalized visitation `d = (1 − γ) η` in place of `η`, `Q` in place of the advantage, the
/// factor `π(a|x)` dropped) and the report names the first step that matches.
pub fn check_paml_loss(student: &PamlLossFn) -> CheckReport {
    use crate::exact::{logit_gradient, policy_evaluation, q_from_v, state_visitation};
    use crate::mbrl::model_class::BlockClass;
    use crate::mbrl::paml::{paml_loss, softmax_policy, SoftmaxBlockModel};
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(2029);
    let name = "PAML loss".to_string();
    let cases = 40;
    for case in 0..cases {
        let n = rng.random_range(3..=10);
        let na = rng.random_range(2..=3);
        let gamma = rng.random_range(0.5..0.95);
        let k = if case % 2 == 0 {
            n
        } else {
            rng.random_range(1..=n)
        };
        let logits: Vec<DVector<f64>> = (0..n * na)
            .map(|_| DVector::from_fn(k, |_, _| rng.random_range(-2.0..2.0)))
            .collect();
        let z = DMatrix::from_fn(n, na, |_, _| rng.random_range(-1.5..1.5));
        let outcome = (|| -> crate::Result<(f64, f64, String)> {
            let mdp = crate::env::tabular::FiniteMdp::random(n, na, gamma, 4000 + case as u64)?;
            let class = BlockClass::contiguous(n, k)?;
            let model = SoftmaxBlockModel::from_logits(&class, na, logits.clone())?;
            let model_mdp = model.to_mdp(&mdp)?;
            let pi = softmax_policy(&z);
            let target = logit_gradient(&mdp, &pi)?;
            let expected = paml_loss(&model, &mdp, &pi, &target)?;
            let got = student(&mdp, &model_mdp, &pi);
            // The usual slips: the gradient built with one step changed, in both MDPs.
            let variant =
                |m: &crate::env::tabular::FiniteMdp, step: usize| -> crate::Result<DMatrix<f64>> {
                    let v = policy_evaluation(m, &pi)?;
                    let q = q_from_v(m, &v)?;
                    let eta = state_visitation(m, &pi)?;
                    Ok(DMatrix::from_fn(n, na, |x, a| {
                        let weight = if step == 1 {
                            (1.0 - gamma) * eta[x]
                        } else {
                            eta[x]
                        };
                        let adv = if step == 2 {
                            q[(x, a)]
                        } else {
                            q[(x, a)] - v[x]
                        };
                        let prob = if step == 3 { 1.0 } else { pi[(x, a)] };
                        weight * prob * adv
                    }))
                };
            let mut slips = vec![(
                expected.sqrt(),
                "the norm ‖·‖ without the square".to_string(),
            )];
            for (step, what) in [
                (1, "the normalized visitation d = (1 − γ) η in place of η"),
                (2, "Q(x,a) in place of the advantage Q(x,a) − V(x)"),
                (3, "the gradient without the factor π(a|x)"),
            ] {
                let l = (variant(&model_mdp, step)? - variant(&mdp, step)?).norm_squared();
                slips.push((l, what.to_string()));
            }
            let hint = slips
                .iter()
                .find(|(v, _)| (got - v).abs() <= 1e-9 * v.abs().max(1e-12))
                .map_or(String::new(), |(_, what)| format!(" — yours equals {what}"));
            Ok((got, expected, hint))
        })();
        let (got, expected, hint) = match outcome {
            Ok(v) => v,
            Err(e) => {
                return CheckReport {
                    exercise: name,
                    cases: case + 1,
                    first_failure: Some(format!("the checker could not set up a case: {e}")),
                }
            }
        };
        // Relative 1e-9, with an absolute floor at 1e-15 for losses that are nearly 0 (a NaN
        // agrees with nothing).
        let agrees = (got - expected).abs() <= 1e-9 * expected.abs() + 1e-15;
        if !agrees {
            return CheckReport {
                exercise: name,
                cases: case + 1,
                first_failure: Some(format!(
                    "case {case}: {n} states, {na} actions, {k} blocks, γ = {gamma:.3}: yours \
                     {got}, expected {expected}{hint}"
                )),
            };
        }
    }
    CheckReport {
        exercise: name,
        cases,
        first_failure: None,
    }
}

#[cfg(test)]
mod tests {
    use super::check_pendulum_energy;

    /// The rod's energy about the pivot with the potential's zero at the pivot: what the robot's
    /// `energy()` computes, written independently from the physics.
    fn rod_energy(theta: f64, theta_dot: f64) -> f64 {
        let (m, l, g) = (1.0, 1.0, 9.8);
        0.5 * (m * l * l / 3.0) * theta_dot * theta_dot + m * g * (l / 2.0) * theta.cos()
    }

    #[test]
    fn pendulum_energy_checker_accepts_the_rod_and_explains_mistakes() {
        let report = check_pendulum_energy(rod_energy);
        assert!(report.passed(), "{report}");
        assert_eq!(report.cases, 100);

        // The inertia about the centre (m l²/12) instead of the pivot: right at rest, so the
        // first case that moves is the first failure, and the message names it.
        let centre = |th: f64, thd: f64| 0.5 * (1.0 / 12.0) * thd * thd + 9.8 * 0.5 * th.cos();
        let report = check_pendulum_energy(centre);
        let text = report.to_string();
        assert!(!report.passed());
        assert!(text.starts_with("✗ pendulum energy: case 2: θ ="), "{text}");
        assert!(
            text.contains("yours") && text.contains("expected"),
            "{text}"
        );
        assert!(!text.contains("constant"), "{text}");

        // The potential measured from the lowest point: off by m g l/2 = 4.9 J everywhere.
        let from_bottom = |th: f64, thd: f64| rod_energy(th, thd) + 4.9;
        let text = check_pendulum_energy(from_bottom).to_string();
        assert!(
            text.contains("case 0") && text.contains("constant"),
            "{text}"
        );

        // A point mass at the tip (the textbook pendulum) is wrong already upright at rest.
        let point_mass = |th: f64, thd: f64| 0.5 * thd * thd + 9.8 * th.cos();
        assert!(check_pendulum_energy(point_mass)
            .to_string()
            .contains("case 0"));
        assert!(!check_pendulum_energy(|_, _| f64::NAN).passed());
    }
}
