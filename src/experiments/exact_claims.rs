//! Chapter 3's claims measured instead of asserted: the variance of the trajectory importance
//! ratio grows exponentially with the horizon, the performance-difference lemma and TRPO's lower
//! bound hold exactly on finite MDPs, and a fixed natural step overshoots where TRPO's line
//! search holds.

use std::path::{Path, PathBuf};

use nalgebra::DMatrix;
use rand::SeedableRng;
use rand_xoshiro::Xoshiro256PlusPlus;
use rayon::prelude::*;

use crate::env::tabular::FiniteMdp;
use crate::error::{check_at_least, Error, Result};
use crate::exact::{policy_evaluation, q_from_v, state_visitation, validate_policy};
use crate::experiments::common::{save_figure, save_text};
use crate::experiments::frontiers::random_logits;
use crate::mbrl::paml::softmax_policy;
use crate::pg::npg::{NaturalConfig, NaturalStep};
use crate::pg::reinforce::{Reinforce, ReinforceConfig, UpdateRule};
use crate::pg::trpo::TrustRegionConfig;
use crate::plot::{learning_curves, Curve, Figure};
use crate::stats;

/// The MDP of this module's exact measurements: [`FiniteMdp::random`] with 6 states, 3 actions,
/// `γ = 0.9`, seed 3.
pub fn claims_mdp() -> Result<FiniteMdp> {
    FiniteMdp::random(6, 3, 0.9, 3)
}

// ANCHOR: ratio_moments
/// The exact second moments `E_π[W_T²]` of the trajectory importance ratio
/// `W_T = Π_{t<T} π'(a_t|s_t)/π(a_t|s_t)` under the behaviour policy `π`, for `T = 0..=horizon`:
///
/// ```text
/// E_π[W_T²] = νᵀ M^T 1,   M(s, s') = Σ_a π'(a|s)² / π(a|s) · P(s'|s,a),
/// ```
///
/// because each step multiplies `W²` by `ρ² = (π'/π)²` and the expectation over `a ~ π` of
/// `ρ²` times what follows is a row of `M`. `E_π[W_T] = 1` for every `T`, so
/// `Var_π[W_T] = E_π[W_T²] − 1`; `M`'s spectral radius is the per-step growth factor (for one
/// state, `1 + χ²(π'‖π)`, chapter 3's exercise 6). A terminal state ends the products
/// (`M(t, t) = 1`). Errors unless both are policies for `mdp` and `π' > 0` only where `π > 0`.
pub fn ratio_second_moments(
    mdp: &FiniteMdp,
    behaviour: &DMatrix<f64>,
    target: &DMatrix<f64>,
    horizon: usize,
) -> Result<Vec<f64>> {
    validate_policy(mdp, behaviour)?;
    validate_policy(mdp, target)?;
    let n = mdp.n_states();
    let mut m = DMatrix::zeros(n, n);
    for s in 0..n {
        if mdp.is_terminal(s) {
            m[(s, s)] = 1.0;
            continue;
        }
        for a in 0..mdp.n_actions() {
            let (b, t) = (behaviour[(s, a)], target[(s, a)]);
            if t == 0.0 {
                continue;
            }
            if b == 0.0 {
                return Err(Error::invalid(
                    format!("behaviour[{s}][{a}]"),
                    b,
                    "must be positive where the target policy is",
                ));
            }
            for s2 in 0..n {
                m[(s, s2)] += t * t / b * mdp.p(s, a, s2);
            }
        }
    }
    let nu = nalgebra::DVector::from_column_slice(mdp.initial());
    let mut u = nalgebra::DVector::from_element(n, 1.0);
    let mut out = vec![nu.dot(&u)];
    for _ in 0..horizon {
        u = &m * u;
        out.push(nu.dot(&u));
    }
    Ok(out)
}
// ANCHOR_END: ratio_moments

/// `max_s KL(π(·|s) ‖ π'(·|s))` over the non-terminal states (`+∞` if `π'` misses an action `π`
/// takes).
pub fn max_kl(mdp: &FiniteMdp, pi: &DMatrix<f64>, pi_new: &DMatrix<f64>) -> f64 {
    live_states(mdp)
        .map(|s| {
            (0..mdp.n_actions())
                .filter(|&a| pi[(s, a)] > 0.0)
                .map(|a| pi[(s, a)] * (pi[(s, a)] / pi_new[(s, a)]).ln())
                .sum::<f64>()
        })
        .fold(0.0, f64::max)
}

/// `max_s D_TV(π(·|s), π'(·|s)) = max_s ½ Σ_a |π(a|s) − π'(a|s)|` over the non-terminal states.
pub fn max_tv(mdp: &FiniteMdp, pi: &DMatrix<f64>, pi_new: &DMatrix<f64>) -> f64 {
    live_states(mdp)
        .map(|s| {
            0.5 * (0..mdp.n_actions())
                .map(|a| (pi[(s, a)] - pi_new[(s, a)]).abs())
                .sum::<f64>()
        })
        .fold(0.0, f64::max)
}

fn live_states(mdp: &FiniteMdp) -> impl Iterator<Item = usize> + '_ {
    (0..mdp.n_states()).filter(|&s| !mdp.is_terminal(s))
}

/// One row of the trajectory-ratio table: a policy pair and its variance at several horizons.
#[derive(Debug, Clone, PartialEq)]
pub struct RatioCurve {
    /// The scale of the logit perturbation from `π` to `π'`.
    pub perturbation: f64,
    /// [`max_kl`]`(π, π')`.
    pub max_kl: f64,
    /// `Var_π[W_T]` for `T = 0..=horizon`.
    pub variance: Vec<f64>,
}

/// The horizons the trajectory-ratio table reports (500 is CartPole's episode).
pub const RATIO_HORIZONS: [usize; 5] = [1, 10, 50, 100, 500];

/// The logit perturbations of the trajectory-ratio figure.
pub const RATIO_PERTURBATIONS: [f64; 3] = [0.05, 0.2, 0.5];

/// `Var_π[W_T]` up to `horizon` on [`claims_mdp`] for a behaviour policy with `N(0, 1)` logits
/// and targets whose logits differ by `N(0, p²)` noise, one per `p` of `perturbations` (seeded
/// by `seed`).
pub fn ratio_curves(perturbations: &[f64], horizon: usize, seed: u64) -> Result<Vec<RatioCurve>> {
    let mdp = claims_mdp()?;
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let z = random_logits(&mdp, 1.0, &mut rng);
    let pi = softmax_policy(&z);
    let noise = random_logits(&mdp, 1.0, &mut rng);
    perturbations
        .iter()
        .map(|&p| {
            let target = softmax_policy(&(&z + &noise * p));
            let moments = ratio_second_moments(&mdp, &pi, &target, horizon)?;
            Ok(RatioCurve {
                perturbation: p,
                max_kl: max_kl(&mdp, &pi, &target),
                variance: moments.iter().map(|m| m - 1.0).collect(),
            })
        })
        .collect()
}

/// `log₁₀ Var[W_T]` against `T`, one line per policy pair.
pub fn ratio_figure(curves: &[RatioCurve]) -> Result<Figure> {
    let lines = curves
        .iter()
        .map(|c| {
            let x: Vec<f64> = (1..c.variance.len()).map(|t| t as f64).collect();
            let y: Vec<f64> = c.variance[1..].iter().map(|v| v.log10()).collect();
            Curve::new(format!("max KL(π‖π′) = {:.4}", c.max_kl), x, vec![y])
        })
        .collect::<Result<Vec<_>>>()?;
    learning_curves(
        "Variance of the trajectory importance ratio Π π′/π (exact, 6-state MDP)",
        "horizon T",
        "log₁₀ Var[W_T]",
        &lines,
    )
}

/// The trajectory-ratio table: `Var[W_T]` at [`RATIO_HORIZONS`] for each pair.
pub fn ratio_table(curves: &[RatioCurve]) -> String {
    let mut out = String::from("| max KL(π‖π′) |");
    for t in RATIO_HORIZONS {
        out.push_str(&format!(" Var[W_T], T = {t} |"));
    }
    out.push_str(" growth per step at T = 500 |\n|---:|");
    out.push_str(&"---:|".repeat(RATIO_HORIZONS.len() + 1));
    out.push('\n');
    for c in curves {
        out.push_str(&format!("| {:.4} |", c.max_kl));
        for t in RATIO_HORIZONS {
            out.push_str(&format!(
                " {:.3e} |",
                c.variance.get(t).copied().unwrap_or(f64::NAN)
            ));
        }
        let n = c.variance.len();
        let growth = (c.variance[n - 1] + 1.0) / (c.variance[n - 2] + 1.0);
        out.push_str(&format!(" {growth:.6} |\n"));
    }
    out
}

/// The exact quantities of the performance-difference lemma and TRPO's bound for one pair.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SurrogateBound {
    /// `J(π') − J(π)`, from two policy evaluations.
    pub j_gain: f64,
    /// The lemma's right-hand side `Σ_s η_{π'}(s) Σ_a π'(a|s) A_π(s,a)`.
    pub pdl_gain: f64,
    /// The surrogate's gain `L_π(π') − J(π) = Σ_s η_π(s) Σ_a π'(a|s) A_π(s,a)`.
    pub surrogate_gain: f64,
    /// `ε = max_{s,a} |A_π(s,a)|`.
    pub epsilon: f64,
    /// `C = 4εγ/(1 − γ)²`.
    pub c: f64,
    /// [`max_kl`]`(π, π')`.
    pub max_kl: f64,
    /// [`max_tv`]`(π, π')`.
    pub max_tv: f64,
}

impl SurrogateBound {
    /// Schulman et al.'s lower bound on `J(π') − J(π)`: `L_π(π') − J(π) − C max_s KL`.
    pub fn kl_bound(&self) -> f64 {
        self.surrogate_gain - self.c * self.max_kl
    }

    /// The bound it comes from (Kakade & Langford's form): `L_π(π') − J(π) − C α²`,
    /// `α = max_s D_TV`, tighter since `α² ≤ ½ KL ≤ KL` (Pinsker).
    pub fn tv_bound(&self) -> f64 {
        self.surrogate_gain - self.c * self.max_tv * self.max_tv
    }
}

// ANCHOR: surrogate_bound
/// The exact gains of `π'` over `π` on `mdp` (`γ < 1`): the true one from policy evaluation, the
/// performance-difference lemma's with the new policy's discounted visits `η_{π'}`
/// ([`state_visitation`]), the surrogate's with the old policy's, and the bound's constants.
pub fn surrogate_bound(
    mdp: &FiniteMdp,
    pi: &DMatrix<f64>,
    pi_new: &DMatrix<f64>,
) -> Result<SurrogateBound> {
    let gamma = mdp.gamma();
    if gamma >= 1.0 {
        return Err(Error::invalid("gamma", gamma, "the bound needs gamma < 1"));
    }
    let nu = mdp.initial();
    let v = policy_evaluation(mdp, pi)?;
    let v_new = policy_evaluation(mdp, pi_new)?;
    let j = |v: &nalgebra::DVector<f64>| nu.iter().zip(v.iter()).map(|(p, x)| p * x).sum::<f64>();
    let adv = q_from_v(mdp, &v)? - DMatrix::from_fn(v.len(), mdp.n_actions(), |s, _| v[s]);
    let gain_under = |eta: &nalgebra::DVector<f64>| -> f64 {
        live_states(mdp)
            .map(|s| {
                eta[s]
                    * (0..mdp.n_actions())
                        .map(|a| pi_new[(s, a)] * adv[(s, a)])
                        .sum::<f64>()
            })
            .sum()
    };
    let epsilon = adv.amax();
    Ok(SurrogateBound {
        j_gain: j(&v_new) - j(&v),
        pdl_gain: gain_under(&state_visitation(mdp, pi_new)?),
        surrogate_gain: gain_under(&state_visitation(mdp, pi)?),
        epsilon,
        c: 4.0 * epsilon * gamma / ((1.0 - gamma) * (1.0 - gamma)),
        max_kl: max_kl(mdp, pi, pi_new),
        max_tv: max_tv(mdp, pi, pi_new),
    })
}
// ANCHOR_END: surrogate_bound

/// [`surrogate_bound`] along the logit segment `z_α = (1 − α) z + α z'`, `α = k/(points − 1)`.
pub fn bound_along_line(
    mdp: &FiniteMdp,
    z: &DMatrix<f64>,
    z_new: &DMatrix<f64>,
    points: usize,
) -> Result<Vec<(f64, SurrogateBound)>> {
    check_at_least("points", points, 2)?;
    let pi = softmax_policy(z);
    (0..points)
        .map(|k| {
            let alpha = k as f64 / (points - 1) as f64;
            let z_a = z * (1.0 - alpha) + z_new * alpha;
            Ok((alpha, surrogate_bound(mdp, &pi, &softmax_policy(&z_a))?))
        })
        .collect()
}

/// The bound figure's segment on [`claims_mdp`] at `γ = 0.5` (where `C = 8ε` keeps the bound on
/// the same scale as the gains): from a policy with `N(0, 1)` logits `z` to `z + ∇J/‖∇J‖`, a
/// unit step along the exact gradient, so that the surrogate rises.
pub fn bound_line(points: usize, seed: u64) -> Result<Vec<(f64, SurrogateBound)>> {
    let mdp = claims_mdp()?.with_gamma(0.5)?;
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let z = random_logits(&mdp, 1.0, &mut rng);
    let g = crate::exact::logit_gradient(&mdp, &softmax_policy(&z))?;
    let z_new = &z + &g * (1.0 / g.norm());
    bound_along_line(&mdp, &z, &z_new, points)
}

/// `J(π_α) − J(π)`, the surrogate's gain and the two bounds along [`bound_line`].
pub fn bound_figure(line: &[(f64, SurrogateBound)]) -> Result<Figure> {
    let x: Vec<f64> = line.iter().map(|(a, _)| *a).collect();
    let series = |label: &str, f: fn(&SurrogateBound) -> f64| {
        Curve::new(
            label,
            x.clone(),
            vec![line.iter().map(|(_, b)| f(b)).collect()],
        )
    };
    learning_curves(
        "Performance difference, TRPO's surrogate and its lower bounds (exact, γ = 0.5)",
        "α along the logit segment from π to π′",
        "gain over J(π)",
        &[
            series("J(π_α) − J(π)", |b| b.j_gain)?,
            series("L_π(π_α) − J(π) (surrogate)", |b| b.surrogate_gain)?,
            series("surrogate − C·max TV²", SurrogateBound::tv_bound)?,
            series("surrogate − C·max KL", SurrogateBound::kl_bound)?,
        ],
    )
}

/// The bound table: every fifth of the segment and the point where the KL bound is largest,
/// with every quantity.
pub fn bound_table(line: &[(f64, SurrogateBound)]) -> String {
    let mut out = String::from(
        "| α | J(π_α) − J(π) | PDL − (J(π_α) − J(π)) | surrogate gain | max KL | C | surrogate − C·max KL |\n\
         |---:|---:|---:|---:|---:|---:|---:|\n",
    );
    let step = (line.len() / 5).max(1);
    let best = (0..line.len())
        .max_by(|&i, &j| line[i].1.kl_bound().total_cmp(&line[j].1.kl_bound()))
        .unwrap_or(0);
    let rows = (0..line.len()).filter(|&i| i % step == 0 || i == best);
    for (a, b) in rows.map(|i| &line[i]) {
        out.push_str(&format!(
            "| {a:.2} | {:.5} | {:.1e} | {:.5} | {:.4} | {:.3} | {:.5} |\n",
            b.j_gain,
            b.pdl_gain - b.j_gain,
            b.surrogate_gain,
            b.max_kl,
            b.c,
            b.kl_bound()
        ));
    }
    out
}

/// One run of the overshoot comparison: per update, env steps, mean return and measured KL.
#[derive(Debug, Clone, PartialEq)]
pub struct StepRun {
    /// The method's label.
    pub label: String,
    /// The seed.
    pub seed: u64,
    /// Environment steps after each update.
    pub env_steps: Vec<f64>,
    /// The mean return of each update's batch.
    pub returns: Vec<f64>,
    /// The mean KL between the policies before and after each update (0 for a rejected step).
    pub kl: Vec<f64>,
    /// Updates whose line search shrank the step or rejected it (TRPO; 0 for NPG).
    pub shortened: usize,
}

/// The natural gradient's fixed step size of the overshoot comparison.
pub const FIXED_STEP: f64 = 0.01;

/// The radius δ of the overshoot comparison's KL-sized steps.
pub const OVERSHOOT_MAX_KL: f64 = 0.05;

/// The Fisher damping λ of the overshoot comparison's KL-sized steps: small, so that the
/// quadratic model `½ sᵀ(F + λI)s` is no longer the conservative overestimate of the KL that
/// chapter 3's λ = 0.1 makes it.
pub const OVERSHOOT_DAMPING: f64 = 0.001;

/// The overshoot comparison's methods on CartPole-v1, chapter 3's presets with a budget of
/// `steps` env steps: NPG with the fixed step `θ + α F⁻¹ĝ` ([`FIXED_STEP`], damping 0.1), and
/// NPG with the KL-sized step and TRPO, both at δ = [`OVERSHOOT_MAX_KL`] and λ =
/// [`OVERSHOOT_DAMPING`] — the same step, with and without the line search.
pub fn overshoot_configs(steps: usize) -> Vec<(String, ReinforceConfig)> {
    let with_steps = |c: ReinforceConfig| ReinforceConfig {
        max_env_steps: Some(steps),
        iterations: usize::MAX,
        ..c
    };
    let fixed = ReinforceConfig {
        update: UpdateRule::Natural(NaturalConfig {
            step: NaturalStep::Fixed {
                step_size: FIXED_STEP,
            },
            ..NaturalConfig::default()
        }),
        ..crate::presets::npg("cartpole")
    };
    let kl_sized = ReinforceConfig {
        update: UpdateRule::Natural(NaturalConfig {
            step: NaturalStep::Kl {
                max_kl: OVERSHOOT_MAX_KL,
            },
            damping: OVERSHOOT_DAMPING,
            ..NaturalConfig::default()
        }),
        ..crate::presets::npg("cartpole")
    };
    let trpo = ReinforceConfig {
        update: UpdateRule::TrustRegion(TrustRegionConfig {
            max_kl: OVERSHOOT_MAX_KL,
            damping: OVERSHOOT_DAMPING,
            ..TrustRegionConfig::default()
        }),
        ..crate::presets::trpo_chapter3("cartpole")
    };
    vec![
        (
            format!("NPG, fixed step α = {FIXED_STEP}"),
            with_steps(fixed),
        ),
        (
            format!("NPG, KL-sized step (δ = {OVERSHOOT_MAX_KL}, λ = {OVERSHOOT_DAMPING})"),
            with_steps(kl_sized),
        ),
        (
            format!("TRPO (δ = {OVERSHOOT_MAX_KL}, λ = {OVERSHOOT_DAMPING}, line search)"),
            with_steps(trpo),
        ),
    ]
}

/// Runs every configuration for every seed (in parallel; each run is deterministic).
pub fn overshoot_runs(
    configs: &[(String, ReinforceConfig)],
    seeds: &[u64],
) -> Result<Vec<StepRun>> {
    let jobs: Vec<(&String, &ReinforceConfig, u64)> = configs
        .iter()
        .flat_map(|(l, c)| seeds.iter().map(move |&s| (l, c, s)))
        .collect();
    jobs.par_iter()
        .map(|&(label, base, seed)| {
            let mut agent = Reinforce::new(&ReinforceConfig {
                seed,
                ..base.clone()
            })?;
            while !agent.is_done() {
                agent.update()?;
            }
            let logs = &agent.state.logs;
            Ok(StepRun {
                label: label.clone(),
                seed,
                env_steps: logs.iter().map(|l| l.env_steps as f64).collect(),
                returns: logs.iter().map(|l| l.mean_return).collect(),
                kl: logs.iter().map(|l| l.step.kl.unwrap_or(0.0)).collect(),
                shortened: logs
                    .iter()
                    .filter(|l| {
                        l.step.backtracks.unwrap_or(0) > 0 || l.step.accepted == Some(false)
                    })
                    .count(),
            })
        })
        .collect()
}

/// Learning curves of the overshoot comparison (mean ± s.e. over seeds, resampled on env steps).
pub fn overshoot_figure(runs: &[StepRun]) -> Result<Figure> {
    let mut labels: Vec<&str> = Vec::new();
    for r in runs {
        if !labels.contains(&r.label.as_str()) {
            labels.push(&r.label);
        }
    }
    let curves = labels
        .iter()
        .map(|l| {
            let xy: Vec<(Vec<f64>, Vec<f64>)> = runs
                .iter()
                .filter(|r| r.label == *l)
                .map(|r| (r.env_steps.clone(), r.returns.clone()))
                .collect();
            Curve::resampled(*l, &xy, 100)
        })
        .collect::<Result<Vec<_>>>()?;
    learning_curves(
        "A fixed natural step overshoots; TRPO's line search holds (CartPole-v1)",
        "environment steps",
        "mean episode return",
        &curves,
    )
}

/// The overshoot table: per run, the best and final returns (mean of the last 5 updates'
/// batches), the median and largest measured KL of a step, and how many updates the line search
/// shortened or rejected out of how many.
pub fn overshoot_table(runs: &[StepRun]) -> String {
    let mut out = String::from(
        "| method | seed | best batch return | final return (last 5 updates) | median step KL | largest step KL | steps shortened / updates |\n\
         |---|---:|---:|---:|---:|---:|---:|\n",
    );
    for r in runs {
        let last: Vec<f64> = r.returns.iter().rev().take(5).copied().collect();
        out.push_str(&format!(
            "| {} | {} | {:.1} | {:.1} | {:.4} | {:.4} | {} / {} |\n",
            r.label,
            r.seed,
            r.returns.iter().copied().fold(f64::NEG_INFINITY, f64::max),
            stats::mean(&last),
            stats::median(&r.kl),
            r.kl.iter().copied().fold(0.0, f64::max),
            r.shortened,
            r.kl.len()
        ));
    }
    out
}

/// The seeds of the overshoot figure.
pub const OVERSHOOT_SEEDS: [u64; 5] = [1, 2, 3, 4, 5];

/// The overshoot figure's budget of environment steps per run.
pub const OVERSHOOT_STEPS: usize = 60_000;

/// `rlbook figures importance_ratio_horizon`: `importance_ratio_horizon.svg` and `.md`.
pub fn make_importance_ratio_horizon(out: &Path) -> Result<Vec<PathBuf>> {
    let curves = ratio_curves(&RATIO_PERTURBATIONS, 500, 1)?;
    Ok(vec![
        save_figure(out, "importance_ratio_horizon.svg", &ratio_figure(&curves)?)?,
        save_text(out, "importance_ratio_horizon.md", &ratio_table(&curves))?,
    ])
}

/// `rlbook figures trpo_bound_exact`: `trpo_bound_exact.svg` and `.md`.
pub fn make_trpo_bound_exact(out: &Path) -> Result<Vec<PathBuf>> {
    let line = bound_line(41, 1)?;
    Ok(vec![
        save_figure(out, "trpo_bound_exact.svg", &bound_figure(&line)?)?,
        save_text(out, "trpo_bound_exact.md", &bound_table(&line))?,
    ])
}

/// `rlbook figures npg_overshoot`: `npg_overshoot.svg` and `.md`.
pub fn make_npg_overshoot(out: &Path) -> Result<Vec<PathBuf>> {
    let runs = overshoot_runs(&overshoot_configs(OVERSHOOT_STEPS), &OVERSHOOT_SEEDS)?;
    Ok(vec![
        save_figure(out, "npg_overshoot.svg", &overshoot_figure(&runs)?)?,
        save_text(out, "npg_overshoot.md", &overshoot_table(&runs))?,
    ])
}
