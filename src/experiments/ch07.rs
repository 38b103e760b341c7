//! Chapter 7 experiments on finite MDPs: PAML against MLE in closed loop with exact gradients,
//! and the comparison MLE vs VAML vs IterVAML vs PAML. The task is chapter 6's 20-state chain
//! (our own instance, [`crate::experiments::ch06::chain`]) with its tabular (matched) and
//! aggregated (5 blocks of 4, mismatched) classes.
//!
//! - **Closed loop** ([`closed_loop`]): start from a random tabular softmax policy; every
//!   iteration fits the model for the current policy, then takes [`PG_STEPS`] exact
//!   policy-gradient steps *computed in the model*, and records the policy's *true* `J`. MLE's
//!   model, fitted on population counts (`n(x,a,x') ∝ P(x'|x,a)`), does not depend on the policy,
//!   so it is fitted once; PAML's is refitted to the true gradient at the current policy,
//!   warm-started from the previous fit. Run `r` draws its initial policy from
//!   [`run_seed`]`(seed, r)`, the same for every method.
//! - **Comparison** ([`comparison`]): each method's final policy by its true return. The
//!   value-based methods plan as in chapter 6 (value iteration in the MLE and VAML models, greedy;
//!   IterVAML's greedy `Q_K`), on population counts; the policy-gradient planners (MLE, VAML and
//!   PAML models, and the true model as the reference) run the closed loop.

use nalgebra::DMatrix;
use rand::RngExt;
use rayon::prelude::*;

use crate::env::tabular::FiniteMdp;
use crate::error::Result;
use crate::exact::{expected_return, greedy_policy, logit_gradient};
use crate::experiments::ch05::{mean_se, run_seed};
use crate::experiments::ch06::{
    chain, chain_classes, chain_features, learned_values, Method, CHAIN_FEATURES, CHAIN_STATES,
    ITERVAML_ITERATIONS,
};
use crate::mbrl::model::{BlockClass, TransitionCounts};
use crate::mbrl::paml::{fit_paml, softmax_policy, PamlFitConfig, SoftmaxBlockModel};
use crate::mbrl::vaml::fit_vaml;
use crate::plot::{learning_curves, Curve, Figure};

/// Outer iterations (model fit + policy steps) of the closed loop.
pub const ITERATIONS: usize = 40;
/// Policy-gradient steps in the model per outer iteration.
pub const PG_STEPS: usize = 1;
/// The policy's learning rate on its logits, `z ← z + lr ∇_z J_P̂`.
pub const PG_LR: f64 = 5.0;
/// PAML's gradient-descent steps per refit (warm-started, so a few dozen suffice to follow the
/// policy).
pub const PAML_FIT_STEPS: usize = 40;
/// PAML's first fit of a run starts from the (floored) MLE, further from the target than a warm
/// start, and gets this many steps.
pub const PAML_FIRST_FIT_STEPS: usize = 400;
/// The floor PAML's first logits put under the MLE's zeros (`w = ln max(q̂_MLE, 0.01)`), so
/// every block starts reachable (a logit at `−∞` would have a zero gradient forever).
pub const PAML_START_FLOOR: f64 = 0.01;
/// The initial policy's logits are uniform in `[−INIT_SCALE, INIT_SCALE]`.
pub const INIT_SCALE: f64 = 1.0;
/// Runs (initial policies) of the figures and the table.
pub const RUNS: usize = 10;

/// Where the policy-gradient planner gets its gradient.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Planner {
    /// In the class's MLE model, fitted once.
    Mle,
    /// In the class's VAML model (chapter 6's features), fitted once.
    Vaml,
    /// In a PAML model refitted for every policy.
    Paml,
    /// In the true MDP (the reference: what every model tries to reproduce).
    TrueModel,
}

impl Planner {
    /// The name in figures and tables.
    pub fn label(self) -> &'static str {
        match self {
            Planner::Mle => "MLE",
            Planner::Vaml => "VAML",
            Planner::Paml => "PAML",
            Planner::TrueModel => "true model",
        }
    }
}

/// One closed-loop run: the true `J` of the policy before the first and after every outer
/// iteration (`ITERATIONS + 1` values), and the model-fitting cost in loss evaluations
/// (0 for a model fitted in closed form).
#[derive(Debug, Clone, PartialEq)]
pub struct ClosedLoopRun {
    /// `J_P(π_t)`, `t = 0..=iterations`.
    pub true_return: Vec<f64>,
    /// PAML's loss evaluations over the run (0 for the other planners).
    pub fit_evaluations: usize,
    /// PAML's loss after each refit (empty for the other planners).
    pub paml_loss: Vec<f64>,
}

/// The initial policy logits of run `seed`: uniform in `[−INIT_SCALE, INIT_SCALE]`.
pub fn initial_logits(n_states: usize, n_actions: usize, seed: u64) -> DMatrix<f64> {
    let mut rng = crate::seeded(seed);
    DMatrix::from_fn(n_states, n_actions, |_, _| {
        INIT_SCALE * (2.0 * rng.random::<f64>() - 1.0)
    })
}

// ANCHOR: closed_loop
/// The closed loop on `mdp` with models from `class`: from the initial logits of `seed`, every
/// outer iteration (1) fits the model (PAML: [`fit_paml`] to the true `∇_z J_P(π)`, warm-started,
/// at most [`PAML_FIT_STEPS`] steps, [`PAML_FIRST_FIT_STEPS`] for the first), (2) takes
/// [`PG_STEPS`] steps `z ← z + PG_LR ∇_z J_P̂(π_z)` in the model, (3) records the true
/// `J_P(π_z)`. The MLE and VAML models are fitted on population counts.
pub fn closed_loop(
    mdp: &FiniteMdp,
    class: &BlockClass,
    planner: Planner,
    iterations: usize,
    seed: u64,
) -> Result<ClosedLoopRun> {
    let population = TransitionCounts::expected(mdp, 1.0);
    closed_loop_on(mdp, class, planner, &population, mdp, iterations, seed)
}

/// [`closed_loop`] with the models fitted on `data` and PAML's target gradient computed in
/// `gradient_world` (the true `mdp` for exact gradients, or e.g. the tabular MLE model of the
/// data for the data version). The true model's planner and the recorded returns use `mdp`.
pub fn closed_loop_on(
    mdp: &FiniteMdp,
    class: &BlockClass,
    planner: Planner,
    data: &TransitionCounts,
    gradient_world: &FiniteMdp,
    iterations: usize,
    seed: u64,
) -> Result<ClosedLoopRun> {
    let (n, na) = (mdp.n_states(), mdp.n_actions());
    let mle = class.fit_mle(data)?;
    let fixed_model = match planner {
        Planner::Mle => Some(mle.to_mdp(mdp)?),
        Planner::Vaml => {
            Some(fit_vaml(class, data, &chain_features(n, CHAIN_FEATURES))?.to_mdp(mdp)?)
        }
        Planner::TrueModel => Some(mdp.clone()),
        Planner::Paml => None,
    };
    let mut paml = SoftmaxBlockModel::from_model(&mle, na, PAML_START_FLOOR)?;
    let fit_config = |t: usize| PamlFitConfig {
        max_iters: if t == 0 {
            PAML_FIRST_FIT_STEPS
        } else {
            PAML_FIT_STEPS
        },
        ..PamlFitConfig::default()
    };
    let mut z = initial_logits(n, na, seed);
    let mut run = ClosedLoopRun {
        true_return: vec![expected_return(mdp, &softmax_policy(&z))?],
        fit_evaluations: 0,
        paml_loss: Vec::new(),
    };
    for t in 0..iterations {
        // (1) The model the planner uses for this iteration.
        let model_mdp = match &fixed_model {
            Some(m) => m.clone(),
            None => {
                let pi = softmax_policy(&z);
                let target = logit_gradient(gradient_world, &pi)?;
                let fit = fit_paml(&paml, mdp, &pi, &target, &fit_config(t))?;
                run.fit_evaluations += fit.evaluations;
                run.paml_loss
                    .push(*fit.losses.last().expect("a fit has a loss"));
                paml = fit.model;
                paml.to_mdp(mdp)?
            }
        };
        // (2) Policy-gradient steps computed in the model.
        for _ in 0..PG_STEPS {
            z += logit_gradient(&model_mdp, &softmax_policy(&z))? * PG_LR;
        }
        // (3) The policy's true return.
        run.true_return
            .push(expected_return(mdp, &softmax_policy(&z))?);
    }
    Ok(run)
}
// ANCHOR_END: closed_loop

/// `runs` closed-loop runs of `planner` (run `r` from [`run_seed`]`(seed, r)`), in parallel
/// without the thread count changing a bit.
pub fn closed_loop_runs(
    class: &BlockClass,
    planner: Planner,
    iterations: usize,
    runs: usize,
    seed: u64,
) -> Result<Vec<ClosedLoopRun>> {
    let mdp = chain();
    (0..runs)
        .into_par_iter()
        .map(|r| closed_loop(&mdp, class, planner, iterations, run_seed(seed, r)))
        .collect()
}

/// The closed-loop runs of one class and planner.
#[derive(Debug, Clone)]
pub struct ClosedLoopCell {
    /// The class's name (`tabular` or `aggregated`).
    pub class: &'static str,
    /// The planner.
    pub planner: Planner,
    /// One run per initial policy.
    pub runs: Vec<ClosedLoopRun>,
}

/// The closed loop of every planner in `planners` with each of chapter 6's chain classes.
pub fn closed_loop_sweep(
    planners: &[Planner],
    iterations: usize,
    runs: usize,
    seed: u64,
) -> Result<Vec<ClosedLoopCell>> {
    let mut cells = Vec::new();
    for (name, class) in chain_classes() {
        for &planner in planners {
            cells.push(ClosedLoopCell {
                class: name,
                planner,
                runs: closed_loop_runs(&class, planner, iterations, runs, seed)?,
            });
        }
    }
    Ok(cells)
}

/// The true return after the last iteration, mean ± standard error over runs.
pub fn final_return(cell: &ClosedLoopCell) -> (f64, f64) {
    let last: Vec<f64> = cell
        .runs
        .iter()
        .map(|r| *r.true_return.last().expect("a run has a return"))
        .collect();
    mean_se(&last)
}

/// The closed-loop figure: true `J` against the outer iteration, mean ± one standard deviation
/// over runs, one curve per class and planner.
pub fn closed_loop_figure(cells: &[ClosedLoopCell], title: &str) -> Result<Figure> {
    let curves = cells
        .iter()
        .map(|c| {
            let x = (0..c.runs[0].true_return.len()).map(|t| t as f64).collect();
            let runs = c.runs.iter().map(|r| r.true_return.clone()).collect();
            Curve::new(format!("{} · {}", c.class, c.planner.label()), x, runs)
        })
        .collect::<Result<Vec<_>>>()?;
    learning_curves(
        title,
        &format!("outer iteration (model fit + {PG_STEPS} PG steps in the model)"),
        "true J(π)",
        &curves,
    )
}

/// The optimal return on the chain.
fn optimum(mdp: &FiniteMdp) -> Result<f64> {
    let q = crate::exact::q_star(mdp, 1e-10)?;
    expected_return(mdp, &greedy_policy(&q))
}

/// The closed-loop table: final true `J` per class and planner, mean ± standard error, with
/// PAML's fitting cost.
pub fn closed_loop_table(cells: &[ClosedLoopCell]) -> Result<String> {
    let j_star = optimum(&chain())?;
    let runs = cells.first().map_or(0, |c| c.runs.len());
    let iterations = cells.first().map_or(0, |c| c.runs[0].true_return.len() - 1);
    let mut t = format!(
        "Our own instance: chapter 6's 20-state chain, γ = 0.9, J* = {j_star:.4}. True return of \
         the policy after {iterations} outer iterations, each a model fit and then {PG_STEPS} \
         exact policy-gradient step(s) of learning rate {PG_LR} in the model; mean ± standard error over {runs} initial \
         policies (run r's logits from seed run_seed(1, r), the same for every planner).\n\n\
         | class | planner | J at start | final true J | model-fitting cost |\n\
         |---|---|---:|---:|---|\n"
    );
    for c in cells {
        let first: Vec<f64> = c.runs.iter().map(|r| r.true_return[0]).collect();
        let (j0, j0_se) = mean_se(&first);
        let (j, se) = final_return(c);
        t.push_str(&format!(
            "| {} | {} | {j0:.3} ± {j0_se:.3} | {j:.3} ± {se:.3} | {} |\n",
            c.class,
            c.planner.label(),
            fitting_cost(c)
        ));
    }
    Ok(t)
}

/// The fitting cost of a closed-loop cell, as the table reports it.
fn fitting_cost(c: &ClosedLoopCell) -> String {
    match c.planner {
        Planner::Mle => "1 closed-form fit".into(),
        Planner::Vaml => vaml_cost(),
        Planner::TrueModel => "none (the true P)".into(),
        Planner::Paml => {
            let evals: Vec<f64> = c.runs.iter().map(|r| r.fit_evaluations as f64).collect();
            let iterations = c.runs[0].true_return.len() - 1;
            format!(
                "{iterations} refits, {:.0} loss+gradient evaluations",
                mean_se(&evals).0
            )
        }
    }
}

/// VAML's fitting cost on the chain: one least-squares problem on the simplex per pair.
fn vaml_cost() -> String {
    format!("1 fit ({} simplex least squares)", CHAIN_STATES * 2)
}

/// One row of the comparison: a method, how its policy is planned, and its true return.
#[derive(Debug, Clone)]
pub struct ComparisonRow {
    /// The class's name.
    pub class: &'static str,
    /// The model-learning method.
    pub method: &'static str,
    /// How its policy is obtained.
    pub planning: &'static str,
    /// The true return of each run's final policy (one value for the deterministic planners).
    pub returns: Vec<f64>,
    /// The model-fitting cost, in words.
    pub cost: String,
}

/// The comparison on the chain, both classes: MLE, VAML and IterVAML planned by value iteration
/// (greedy, chapter 6's [`learned_values`] on population counts), and MLE, VAML, PAML and the
/// true model planned by the closed-loop policy gradient (`cells`, from [`closed_loop_sweep`]).
pub fn comparison(cells: &[ClosedLoopCell]) -> Result<Vec<ComparisonRow>> {
    let mdp = chain();
    let population = TransitionCounts::expected(&mdp, 1.0);
    let features = chain_features(mdp.n_states(), CHAIN_FEATURES);
    let mut rows = Vec::new();
    for (name, class) in chain_classes() {
        for method in Method::ALL {
            let (_, q) = learned_values(&mdp, &class, method, &population, &features)?;
            let cost = match method {
                Method::Mle => "1 closed-form fit".to_string(),
                Method::Vaml => vaml_cost(),
                Method::IterVaml => format!("{ITERVAML_ITERATIONS} fits, one per iteration"),
            };
            rows.push(ComparisonRow {
                class: name,
                method: method.label(),
                planning: if method == Method::IterVaml {
                    "greedy in Q_K"
                } else {
                    "value iteration, greedy"
                },
                returns: vec![expected_return(&mdp, &greedy_policy(&q))?],
                cost,
            });
        }
        for c in cells.iter().filter(|c| c.class == name) {
            rows.push(ComparisonRow {
                class: name,
                method: c.planner.label(),
                planning: "policy gradient in the model",
                returns: c
                    .runs
                    .iter()
                    .map(|r| *r.true_return.last().expect("a run has a return"))
                    .collect(),
                cost: fitting_cost(c),
            });
        }
    }
    Ok(rows)
}

/// The comparison as a table (mean ± standard error where the planner starts from random
/// policies).
pub fn comparison_table(rows: &[ComparisonRow]) -> Result<String> {
    let j_star = optimum(&chain())?;
    let runs = rows.iter().map(|r| r.returns.len()).max().unwrap_or(0);
    let mut t = format!(
        "Our own instance: chapter 6's 20-state chain, γ = 0.9, J* = {j_star:.4}; every model \
         is fitted on population counts (n(x,a,x') ∝ P(x'|x,a)). Value-based planners: value \
         iteration in the model, then the greedy policy (deterministic). Policy-gradient \
         planners: {ITERATIONS} outer iterations of a model fit and {PG_STEPS} exact PG step(s) in the model, from \
         {runs} random initial policies (mean ± standard error).\n\n\
         | class | model learning | planning | true J of the final policy | model-fitting cost |\n\
         |---|---|---|---:|---|\n"
    );
    for r in rows {
        let j = if r.returns.len() == 1 {
            format!("{:.3}", r.returns[0])
        } else {
            let (m, se) = mean_se(&r.returns);
            format!("{m:.3} ± {se:.3}")
        };
        t.push_str(&format!(
            "| {} | {} | {} | {j} | {} |\n",
            r.class, r.method, r.planning, r.cost
        ));
    }
    Ok(t)
}

/// The comparison figure for one class: the policy-gradient planners' true `J` over the outer
/// iterations (mean ± one standard deviation), and the value-based planners' final return as
/// flat lines.
pub fn comparison_figure(
    cells: &[ClosedLoopCell],
    rows: &[ComparisonRow],
    class: &str,
    title: &str,
) -> Result<Figure> {
    let mut curves = Vec::new();
    let mine: Vec<&ClosedLoopCell> = cells.iter().filter(|c| c.class == class).collect();
    let len = mine
        .first()
        .map_or(ITERATIONS + 1, |c| c.runs[0].true_return.len());
    let x: Vec<f64> = (0..len).map(|t| t as f64).collect();
    for c in &mine {
        let runs = c.runs.iter().map(|r| r.true_return.clone()).collect();
        curves.push(Curve::new(
            format!("{} · PG in the model", c.planner.label()),
            x.clone(),
            runs,
        )?);
    }
    for r in rows
        .iter()
        .filter(|r| r.class == class && r.returns.len() == 1)
    {
        curves.push(Curve::new(
            format!("{} · {}", r.method, r.planning),
            x.clone(),
            vec![vec![r.returns[0]; len]],
        )?);
    }
    learning_curves(title, "outer iteration", "true J(π)", &curves)
}

/// A `rlbook train paml` run: the closed loop on the chain from the initial policy of `seed`,
/// with a class of `blocks` contiguous blocks (20: tabular), `iterations` outer iterations, PAML
/// and MLE side by side.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct PamlRunConfig {
    /// Seed of the initial policy's logits.
    pub seed: u64,
    /// Blocks of the model class (1 to 20; 20 is the tabular class).
    pub blocks: usize,
    /// Outer iterations (model fit + [`PG_STEPS`] policy-gradient steps in the model).
    pub iterations: usize,
}

/// One outer iteration of a [`PamlRunConfig`] run, as `metrics.csv` records it.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct PamlLog {
    /// `t`, from 1 (row `t` is after the `t`-th model fit and policy step).
    pub iteration: usize,
    /// The true `J` of the PAML planner's policy.
    pub paml_return: f64,
    /// The true `J` of the MLE planner's policy (same initial policy).
    pub mle_return: f64,
    /// PAML's loss after this iteration's refit.
    pub paml_loss: f64,
}

/// Runs the closed loop on the chain as `config` says, PAML and MLE from the same initial policy,
/// and logs every outer iteration.
pub fn paml_chain_run(config: &PamlRunConfig) -> Result<Vec<PamlLog>> {
    crate::error::check_at_least("iterations", config.iterations, 1)?;
    let mdp = chain();
    let class = BlockClass::contiguous(CHAIN_STATES, config.blocks)?;
    let paml = closed_loop(&mdp, &class, Planner::Paml, config.iterations, config.seed)?;
    let mle = closed_loop(&mdp, &class, Planner::Mle, config.iterations, config.seed)?;
    Ok((0..config.iterations)
        .map(|t| PamlLog {
            iteration: t + 1,
            paml_return: paml.true_return[t + 1],
            mle_return: mle.true_return[t + 1],
            paml_loss: paml.paml_loss[t],
        })
        .collect())
}

/// The data version of the closed loop: `per_pair` sampled transitions per pair, drawn from
/// `seed` (which also draws the initial policy); MLE fitted on them, and PAML fitted to the
/// gradient in their tabular MLE model (the empirical `P̂`) instead of the true one. Returns the
/// `(MLE, PAML)` runs.
pub fn closed_loop_from_data(
    class: &BlockClass,
    per_pair: usize,
    iterations: usize,
    seed: u64,
) -> Result<(ClosedLoopRun, ClosedLoopRun)> {
    crate::error::check_at_least("per_pair", per_pair, 1)?;
    let mdp = chain();
    let data = TransitionCounts::sample(&mdp, per_pair, &mut crate::seeded(seed));
    let empirical = BlockClass::tabular(mdp.n_states())
        .fit_mle(&data)?
        .to_mdp(&mdp)?;
    let run = |planner| closed_loop_on(&mdp, class, planner, &data, &empirical, iterations, seed);
    Ok((run(Planner::Mle)?, run(Planner::Paml)?))
}
