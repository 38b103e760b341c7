//! Chapter 7, part B: MLE, VAML and PAML on our rotating linear system
//! ([`crate::mbrl::paml_linear::RotatingSystem`]), with REINFORCE planning in the model and the
//! exact true return of the policy after every round.
//!
//! Every seed runs every method from the same seed (their real data part ways after the first
//! plan); the seeds run in parallel without the thread count changing a bit of the result.

use rayon::prelude::*;

use std::path::{Path, PathBuf};

use nalgebra::DMatrix;

use crate::error::Result;
use crate::experiments::common::{save_figure, save_text};
use crate::stats::mean_se;

use crate::mbrl::paml_linear::{
    train, ModelFit, PamlLinearConfig, PamlLinearRun, RotatingSystem, ACT_DIM, RELEVANT,
};
use crate::plot::{learning_curves, Curve, Figure};

/// The figure's seeds.
pub const FIGURE_SEEDS: [u64; 8] = [1, 2, 3, 4, 5, 6, 7, 8];

/// Every method's runs, one per seed, in [`ModelFit::ALL`] order.
#[derive(Debug, Clone)]
pub struct Comparison {
    /// The settings.
    pub config: PamlLinearConfig,
    /// The seeds.
    pub seeds: Vec<u64>,
    /// `(method, one run per seed)`.
    pub runs: Vec<(ModelFit, Vec<PamlLinearRun>)>,
}

/// Runs [`train`] for every method and every seed.
pub fn compare(config: &PamlLinearConfig, seeds: &[u64]) -> Result<Comparison> {
    let runs = ModelFit::ALL
        .iter()
        .map(|&fit| {
            let per_seed = seeds
                .par_iter()
                .map(|&s| train(config, fit, s))
                .collect::<Result<Vec<_>>>()?;
            Ok((fit, per_seed))
        })
        .collect::<Result<Vec<_>>>()?;
    Ok(Comparison {
        config: config.clone(),
        seeds: seeds.to_vec(),
        runs,
    })
}

impl Comparison {
    /// The runs of one method.
    pub fn of(&self, fit: ModelFit) -> &[PamlLinearRun] {
        self.runs
            .iter()
            .find(|(f, _)| *f == fit)
            .map(|(_, r)| r.as_slice())
            .unwrap_or(&[])
    }

    /// The mean ± standard error over seeds of the paired difference `f(a's run) − f(b's run)`
    /// (both runs of a pair share their seed).
    pub fn paired(
        &self,
        a: ModelFit,
        b: ModelFit,
        f: impl Fn(&PamlLinearRun) -> f64,
    ) -> (f64, f64) {
        let d: Vec<f64> = self
            .of(a)
            .iter()
            .zip(self.of(b))
            .map(|(p, m)| f(p) - f(m))
            .collect();
        mean_se(&d)
    }

    /// One statistic of every run of a method.
    pub fn stat(&self, fit: ModelFit, f: impl Fn(&PamlLinearRun) -> f64) -> Vec<f64> {
        self.of(fit).iter().map(f).collect()
    }
}

/// The best linear gain and its return `J* = max_K J(K)`, by normalized gradient ascent on
/// the exact return ([`crate::mbrl::paml_linear::RotatingSystem::true_return`], a smooth
/// function of `K`) with central-difference gradients: 3000 steps of length `0.3 / (1 + ‖∇J‖)`
/// from `K = 0` (on the chapter's system they end where the central-difference gradient is 0).
pub fn optimal_gain(system: &RotatingSystem) -> (DMatrix<f64>, f64) {
    let h = 1e-6;
    let mut k = DMatrix::zeros(ACT_DIM, RELEVANT);
    for _ in 0..3000 {
        let grad = DMatrix::from_fn(ACT_DIM, RELEVANT, |r, c| {
            let (mut plus, mut minus) = (k.clone(), k.clone());
            plus[(r, c)] += h;
            minus[(r, c)] -= h;
            (system.true_return(&plus) - system.true_return(&minus)) / (2.0 * h)
        });
        let norm = grad.norm();
        k += grad * (0.3 / (1.0 + norm));
    }
    let j = system.true_return(&k);
    (k, j)
}

/// The final true return of a run.
pub fn final_return(run: &PamlLinearRun) -> f64 {
    *run.true_returns
        .last()
        .expect("at least the initial return")
}

/// The learning curves: the exact true return `J(K)` after every round, mean ± one standard
/// deviation over seeds, per method.
pub fn figure(cmp: &Comparison) -> Result<Figure> {
    let curves = cmp
        .runs
        .iter()
        .map(|(fit, runs)| {
            let xs = (0..=cmp.config.iterations).map(|i| i as f64).collect();
            Curve::new(
                fit.label(),
                xs,
                runs.iter().map(|r| r.true_returns.clone()).collect(),
            )
        })
        .collect::<Result<Vec<_>>>()?;
    learning_curves(
        &format!(
            "True return while planning in a learned model, D = {} (2 dimensions matter)",
            cmp.config.system.dim()
        ),
        "round (collect real episodes, fit the model, plan with REINFORCE in it)",
        "true return J(K) (exact)",
        &curves,
    )
}

/// The table: final true return and the last model's one-step MSE (all coordinates and the
/// relevant pair), mean ± standard error over seeds, and the paired differences VAML − MLE and
/// PAML − MLE.
pub fn table(cmp: &Comparison) -> String {
    let c = &cmp.config;
    let system = &c.system;
    let j0 = system.true_return(&DMatrix::zeros(ACT_DIM, RELEVANT));
    let (_, j_star) = optimal_gain(system);
    let mut t = format!(
        "Our own system (`RotatingSystem::new({})`): ρ = {}, ω = π/2, H = {}, policy noise σ_a = \
         {}. {} rounds of {} real episodes, PAML {} Adam steps on {} model episodes, {} REINFORCE \
         planning steps on {} model episodes each. The policy K = 0 has J = {j0:.2}; the best linear gain (gradient ascent on the exact J) has \
         J* = {j_star:.2}. Mean ± \
         standard error over {} seeds ({:?}); MSEs of the last model on {} fresh real episodes of \
         the final policy.\n\n\
         | model fit | final true return J(K) | one-step MSE, all coordinates | one-step MSE, relevant pair |\n\
         |---|---:|---:|---:|\n",
        system.dim(),
        system.rho,
        system.horizon,
        system.policy_std,
        c.iterations,
        c.real_episodes,
        c.paml_steps,
        c.model_episodes,
        c.planning_steps,
        c.planning_episodes,
        cmp.seeds.len(),
        cmp.seeds,
        c.real_episodes,
    );
    for &fit in &ModelFit::ALL {
        let (j, j_se) = mean_se(&cmp.stat(fit, final_return));
        let (m, m_se) = mean_se(&cmp.stat(fit, |r| r.mse_all));
        let (mr, mr_se) = mean_se(&cmp.stat(fit, |r| r.mse_relevant));
        t.push_str(&format!(
            "| {} | {j:.2} ± {j_se:.2} | {m:.3} ± {m_se:.3} | {mr:.3} ± {mr_se:.3} |\n",
            fit.label()
        ));
    }
    for fit in [ModelFit::Vaml, ModelFit::Paml] {
        let (dj, dj_se) = cmp.paired(fit, ModelFit::Mle, final_return);
        let (dm, dm_se) = cmp.paired(fit, ModelFit::Mle, |r| r.mse_all);
        let (dr, dr_se) = cmp.paired(fit, ModelFit::Mle, |r| r.mse_relevant);
        t.push_str(&format!(
            "| {} − MLE (paired by seed) | {dj:+.2} ± {dj_se:.2} | {dm:+.3} ± {dm_se:.3} | {dr:+.3} ± {dr_se:.3} |\n",
            fit.label()
        ));
    }
    t
}

/// The `paml_linear` figure and table: every method on [`FIGURE_SEEDS`] with the chapter's
/// settings.
pub(crate) fn make_paml_linear(out: &Path) -> Result<Vec<PathBuf>> {
    let cmp = compare(&PamlLinearConfig::default(), &FIGURE_SEEDS)?;
    Ok(vec![
        save_figure(out, "paml_linear.svg", &figure(&cmp)?)?,
        save_text(out, "paml_linear.md", &table(&cmp))?,
    ])
}
