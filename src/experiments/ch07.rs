//! Chapter 7 experiments on finite MDPs: PAML against MLE in closed loop with exact gradients,
//! and the comparison MLE vs VAML vs IterVAML vs PAML. The task is the 20-state chain of
//! chapters 6 and 7 (our own instance, [`crate::env::tabular::chain()`]) with its tabular
//! (matched) and aggregated (5 blocks of 4, mismatched) classes.
//!
//! - **Closed loop** ([`closed_loop_sweep`], the loop itself is [`ClosedLoop`]): start from a
//!   random tabular softmax policy; every iteration fits the model for the current policy, then
//!   takes [`PgSettings::steps`] exact policy-gradient steps *computed in the model*
//!   ([`PG_STEPS`](crate::mbrl::paml::PG_STEPS) in the figures), and records the
//!   policy's *true* `J`. MLE's model, fitted on population counts (`n(x,a,x') ∝ P(x'|x,a)`),
//!   does not depend on the policy, so it is fitted once; PAML's is refitted to the true gradient
//!   at the current policy, warm-started from the previous fit. Run `r` draws its initial policy
//!   from [`run_seed`](crate::experiments::common::run_seed)`(seed, r)`, the same for every method.
//! - **Comparison** ([`comparison`]): each method's final policy by its true return. The
//!   value-based methods plan as in chapter 6 (value iteration in the MLE and VAML models, greedy;
//!   IterVAML's greedy `Q_K`), on population counts; the policy-gradient planners (MLE, VAML and
//!   PAML models, and the true model as the reference) run the closed loop.

use std::path::{Path, PathBuf};

use crate::env::tabular::{chain, chain_features, FiniteMdp, CHAIN_FEATURES, CHAIN_STATES};
use crate::error::Result;
use crate::exact::{expected_return, greedy_policy};
use crate::experiments::common::{
    chain_classes, learned_values, save_figure, save_text, seeded_runs, Method,
};
use crate::mbrl::itervaml::CHAIN_ITERATIONS as ITERVAML_ITERATIONS;
use crate::mbrl::model_class::{BlockClass, TransitionCounts};
use crate::mbrl::paml::{ClosedLoop, ClosedLoopRun, PgSettings, Planner, CHAIN_ITERATIONS};
use crate::plot::{learning_curves, Curve, Figure};
use crate::stats::mean_se;

/// Runs (initial policies) of the figures and the table.
pub const RUNS: usize = 10;

/// `runs` closed-loop runs of `planner` (run `r` from [`run_seed`](crate::experiments::common::run_seed)`(seed, r)`), in parallel
/// without the thread count changing a bit, with the chapter's planner settings.
pub fn closed_loop_runs(
    class: &BlockClass,
    planner: Planner,
    iterations: usize,
    runs: usize,
    seed: u64,
) -> Result<Vec<ClosedLoopRun>> {
    closed_loop_runs_with(
        class,
        planner,
        iterations,
        runs,
        seed,
        PgSettings::default(),
    )
}

/// [`closed_loop_runs`] with the planner's settings `pg` (steps per model fit, learning rate).
pub fn closed_loop_runs_with(
    class: &BlockClass,
    planner: Planner,
    iterations: usize,
    runs: usize,
    seed: u64,
    pg: PgSettings,
) -> Result<Vec<ClosedLoopRun>> {
    pg.validate()?;
    let mdp = chain();
    let task =
        ClosedLoop::exact(&mdp, class, chain_features(CHAIN_STATES, CHAIN_FEATURES)).with_pg(pg);
    seeded_runs(runs, seed, |s| task.run(planner, iterations, s))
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
    /// The planner's settings the runs used.
    pub pg: PgSettings,
}

/// The closed loop of every planner in `planners` with each of the chain's classes, with the
/// chapter's planner settings.
pub fn closed_loop_sweep(
    planners: &[Planner],
    iterations: usize,
    runs: usize,
    seed: u64,
) -> Result<Vec<ClosedLoopCell>> {
    closed_loop_sweep_with(planners, iterations, runs, seed, PgSettings::default())
}

/// [`closed_loop_sweep`] with the planner's settings `pg`, e.g.
/// `PgSettings { steps: 5, ..PgSettings::default() }` for five policy-gradient steps per fit.
pub fn closed_loop_sweep_with(
    planners: &[Planner],
    iterations: usize,
    runs: usize,
    seed: u64,
    pg: PgSettings,
) -> Result<Vec<ClosedLoopCell>> {
    let mut cells = Vec::new();
    for (name, class) in chain_classes() {
        for &planner in planners {
            cells.push(ClosedLoopCell {
                class: name,
                planner,
                runs: closed_loop_runs_with(&class, planner, iterations, runs, seed, pg)?,
                pg,
            });
        }
    }
    Ok(cells)
}

/// The planner's settings of the first cell (the default if there is none).
fn pg_of(cells: &[ClosedLoopCell]) -> PgSettings {
    cells.first().map_or(PgSettings::default(), |c| c.pg)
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

/// The closed-loop figure: true `J` against the outer iteration, mean ± one standard error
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
        &format!(
            "outer iteration (model fit + {} PG steps in the model)",
            pg_of(cells).steps
        ),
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
    let PgSettings {
        steps: pg_steps,
        lr: pg_lr,
    } = pg_of(cells);
    let mut t = format!(
        "Our own instance: chapter 6's 20-state chain, γ = 0.9, J* = {j_star:.4}. True return of \
         the policy after {iterations} outer iterations, each a model fit and then {pg_steps} \
         exact policy-gradient step(s) of learning rate {pg_lr} in the model; mean ± standard error over {runs} initial \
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
    /// The planner's settings for the policy-gradient planners (`None` for value iteration).
    pub pg: Option<PgSettings>,
}

/// The comparison on the chain, both classes: MLE, VAML and IterVAML planned by value iteration
/// (greedy, [`learned_values`] on population counts), and MLE, VAML, PAML and the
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
                pg: None,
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
                pg: Some(c.pg),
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
    let pg_steps = rows.iter().find_map(|r| r.pg).unwrap_or_default().steps;
    let mut t = format!(
        "Our own instance: chapter 6's 20-state chain, γ = 0.9, J* = {j_star:.4}; every model \
         is fitted on population counts (n(x,a,x') ∝ P(x'|x,a)). Value-based planners: value \
         iteration in the model, then the greedy policy (deterministic). Policy-gradient \
         planners: {CHAIN_ITERATIONS} outer iterations of a model fit and {pg_steps} exact PG step(s) in the model, from \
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
/// iterations (mean ± one standard error), and the value-based planners' final return as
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
        .map_or(CHAIN_ITERATIONS + 1, |c| c.runs[0].true_return.len());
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
    let task = ClosedLoop {
        mdp: &mdp,
        class,
        data,
        gradient_world: Some(empirical),
        vaml_features: chain_features(CHAIN_STATES, CHAIN_FEATURES),
        pg: PgSettings::default(),
    };
    Ok((
        task.run(Planner::Mle, iterations, seed)?,
        task.run(Planner::Paml, iterations, seed)?,
    ))
}

/// The `paml_closed_loop` figure and table: MLE, PAML and the true model, both classes.
pub(crate) fn make_paml_closed_loop(out: &Path) -> Result<Vec<PathBuf>> {
    let planners = [Planner::Mle, Planner::Paml, Planner::TrueModel];
    let cells = closed_loop_sweep(&planners, CHAIN_ITERATIONS, RUNS, 1)?;
    Ok(vec![
        save_figure(
            out,
            "paml_closed_loop.svg",
            &closed_loop_figure(
                &cells,
                "Closed loop with exact gradients on our 20-state chain: MLE vs PAML",
            )?,
        )?,
        save_text(out, "paml_closed_loop.md", &closed_loop_table(&cells)?)?,
    ])
}

/// The `daml_comparison` figure (aggregated class) and table (both classes).
pub(crate) fn make_daml_comparison(out: &Path) -> Result<Vec<PathBuf>> {
    let planners = [
        Planner::Mle,
        Planner::Vaml,
        Planner::Paml,
        Planner::TrueModel,
    ];
    let cells = closed_loop_sweep(&planners, CHAIN_ITERATIONS, RUNS, 1)?;
    let rows = comparison(&cells)?;
    Ok(vec![
        save_figure(
            out,
            "daml_comparison.svg",
            &comparison_figure(
                &cells,
                &rows,
                "aggregated",
                "True return on our 20-state chain, aggregated model: MLE vs VAML vs IterVAML vs PAML",
            )?,
        )?,
        save_text(out, "daml_comparison.md", &comparison_table(&rows)?)?,
    ])
}
