//! PAML in closed loop with exact gradients on any finite MDP and [`BlockClass`]: every outer
//! iteration fits the model for the current policy, then takes [`PgSettings::steps`] exact
//! policy-gradient steps *computed in the model* ([`policy_gradient_step`], [`PG_STEPS`] by
//! default), and records the policy's *true* `J`. The
//! planners differ only in the model they plan in ([`Planner`]): MLE's and VAML's, fitted once
//! (on population counts they do not depend on the policy), PAML's, refitted to the target
//! gradient at every policy and warm-started from the previous fit, or the true MDP.
//! [`run_on_chain`] is the chapter's run on the 20-state chain ([`crate::env::tabular::chain()`]).

use nalgebra::DMatrix;
use rand::RngExt;

use super::{
    fit_paml_with, paml_loss_and_gradient, softmax_policy, PamlFitConfig, PamlGradientFn,
    SoftmaxBlockModel,
};
use crate::env::tabular::CHAIN_STATES;
use crate::env::tabular::{chain, chain_features, FiniteMdp, CHAIN_BLOCKS, CHAIN_FEATURES};
use crate::error::{check_at_least, check_positive, Result};
use crate::exact::{expected_return, logit_gradient};
use crate::mbrl::model_class::{BlockClass, TransitionCounts};
use crate::mbrl::vaml::fit_vaml;

/// Policy-gradient steps in the model per outer iteration, by default ([`PgSettings::steps`]).
pub const PG_STEPS: usize = 1;
/// The policy's learning rate on its logits, `z ← z + lr ∇_z J_P̂`, by default
/// ([`PgSettings::lr`]).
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
/// Outer iterations of the chapter's closed loop on the chain.
pub const CHAIN_ITERATIONS: usize = 40;

/// The planner's settings: `steps` policy-gradient steps `z ← z + lr ∇_z J_P̂(π_z)` in the model
/// per outer iteration (per model fit). [`PgSettings::default`] is the chapter's, [`PG_STEPS`]
/// and [`PG_LR`].
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct PgSettings {
    /// Policy-gradient steps per model fit (at least 1).
    pub steps: usize,
    /// The learning rate on the logits (positive).
    pub lr: f64,
}

impl Default for PgSettings {
    fn default() -> Self {
        PgSettings {
            steps: PG_STEPS,
            lr: PG_LR,
        }
    }
}

impl PgSettings {
    /// Checks both fields; the error names the field, the value and what is allowed.
    pub fn validate(&self) -> Result<()> {
        check_at_least("pg_steps", self.steps, 1)?;
        check_positive("pg_lr", self.lr)
    }
}

/// A planner step, `(model MDP, logits z, lr) ↦ z'`: what [`ClosedLoop::run_with_step`] applies
/// [`PgSettings::steps`] times per outer iteration.
pub type PlannerStepFn = dyn Fn(&FiniteMdp, &DMatrix<f64>, f64) -> Result<DMatrix<f64>>;

// ANCHOR: policy_gradient_step
/// One exact policy-gradient step on the logits of a tabular softmax policy, computed in
/// `model`: `z' = z + lr ∇_z J_P̂(π_z)`, with `∂J/∂z(x,a) = η(x) π(a|x) (Q(x,a) − V(x))`
/// ([`logit_gradient`]) in the model's MDP.
pub fn policy_gradient_step(model: &FiniteMdp, z: &DMatrix<f64>, lr: f64) -> Result<DMatrix<f64>> {
    Ok(z + logit_gradient(model, &softmax_policy(z))? * lr)
}
// ANCHOR_END: policy_gradient_step

/// Where the policy-gradient planner gets its gradient.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Planner {
    /// In the class's MLE model, fitted once.
    Mle,
    /// In the class's VAML model ([`ClosedLoop::vaml_features`]), fitted once.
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
/// iteration (`iterations + 1` values), and the model-fitting cost in loss evaluations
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

/// What a closed loop runs on: the true MDP, the model class, the data the models are fitted on,
/// where PAML's target gradient comes from, and VAML's value features.
#[derive(Debug, Clone)]
pub struct ClosedLoop<'a> {
    /// The true MDP: the recorded returns are its, the true model's planner plans in it, and
    /// every model takes its rewards, discount and start.
    pub mdp: &'a FiniteMdp,
    /// The model class.
    pub class: &'a BlockClass,
    /// The transitions the MLE and VAML models (and PAML's first logits, from the MLE) are
    /// fitted on.
    pub data: TransitionCounts,
    /// Where PAML's target gradient `∇_z J(π)` is computed: `None` for the true `mdp` (exact
    /// gradients), or e.g. the tabular MLE model of the data for the data version.
    pub gradient_world: Option<FiniteMdp>,
    /// VAML's value class `F = {wᵀφ}`: the `N × d` feature table `φ`.
    pub vaml_features: DMatrix<f64>,
    /// The planner's steps per model fit and their learning rate.
    pub pg: PgSettings,
}

impl<'a> ClosedLoop<'a> {
    /// Exact gradients: the models fitted on population counts (`n(x,a,x') ∝ P(x'|x,a)`) and
    /// PAML's target the true `∇_z J_P(π)`.
    pub fn exact(mdp: &'a FiniteMdp, class: &'a BlockClass, vaml_features: DMatrix<f64>) -> Self {
        ClosedLoop {
            mdp,
            class,
            data: TransitionCounts::expected(mdp, 1.0),
            gradient_world: None,
            vaml_features,
            pg: PgSettings::default(),
        }
    }

    /// The same task with the planner's settings `pg` (validated when a run starts).
    pub fn with_pg(mut self, pg: PgSettings) -> Self {
        self.pg = pg;
        self
    }

    /// The closed loop of `planner` from the initial logits of `seed`: every outer iteration
    /// (1) fits the model (PAML: [`fit_paml`](super::fit_paml) to the target `∇_z J(π)`, warm-started, at most
    /// [`PAML_FIT_STEPS`] steps, [`PAML_FIRST_FIT_STEPS`] for the first), (2) takes
    /// [`PgSettings::steps`] steps `z ← z + lr ∇_z J_P̂(π_z)` in the model
    /// ([`policy_gradient_step`]), (3) records the true `J_P(π_z)`.
    pub fn run(&self, planner: Planner, iterations: usize, seed: u64) -> Result<ClosedLoopRun> {
        self.run_full(
            planner,
            iterations,
            seed,
            &paml_loss_and_gradient,
            &policy_gradient_step,
        )
    }

    /// [`ClosedLoop::run`] with PAML's fits made by [`fit_paml_with`] on `loss_and_gradient` in
    /// place of [`paml_loss_and_gradient`] (only [`Planner::Paml`] uses it).
    pub fn run_with(
        &self,
        planner: Planner,
        iterations: usize,
        seed: u64,
        loss_and_gradient: &PamlGradientFn,
    ) -> Result<ClosedLoopRun> {
        self.run_full(
            planner,
            iterations,
            seed,
            loss_and_gradient,
            &policy_gradient_step,
        )
    }

    /// [`ClosedLoop::run`] with every planner step made by `step` in place of
    /// [`policy_gradient_step`] (every planner uses it).
    pub fn run_with_step(
        &self,
        planner: Planner,
        iterations: usize,
        seed: u64,
        step: &PlannerStepFn,
    ) -> Result<ClosedLoopRun> {
        self.run_full(planner, iterations, seed, &paml_loss_and_gradient, step)
    }

    // ANCHOR: closed_loop
    /// [`ClosedLoop::run`] with PAML's fits made on `loss_and_gradient` and the planner's steps
    /// by `step`.
    fn run_full(
        &self,
        planner: Planner,
        iterations: usize,
        seed: u64,
        loss_and_gradient: &PamlGradientFn,
        step: &PlannerStepFn,
    ) -> Result<ClosedLoopRun> {
        self.pg.validate()?;
        let (mdp, class, data) = (self.mdp, self.class, &self.data);
        let gradient_world = self.gradient_world.as_ref().unwrap_or(mdp);
        let (n, na) = (mdp.n_states(), mdp.n_actions());
        let mle = class.fit_mle(data)?;
        let fixed_model = match planner {
            Planner::Mle => Some(mle.to_mdp(mdp)?),
            Planner::Vaml => Some(fit_vaml(class, data, &self.vaml_features)?.to_mdp(mdp)?),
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
        // ANCHOR_END: closed_loop
        // ANCHOR: closed_loop_iterations
        for t in 0..iterations {
            // (1) The model the planner uses for this iteration.
            let model_mdp = match &fixed_model {
                Some(m) => m.clone(),
                None => {
                    let pi = softmax_policy(&z);
                    let target = logit_gradient(gradient_world, &pi)?;
                    let fit =
                        fit_paml_with(&paml, mdp, &pi, &target, &fit_config(t), loss_and_gradient)?;
                    run.fit_evaluations += fit.evaluations;
                    run.paml_loss
                        .push(*fit.losses.last().expect("a fit has a loss"));
                    paml = fit.model;
                    paml.to_mdp(mdp)?
                }
            };
            // (2) Policy-gradient steps computed in the model.
            for _ in 0..self.pg.steps {
                z = step(&model_mdp, &z, self.pg.lr)?;
            }
            // (3) The policy's true return.
            run.true_return
                .push(expected_return(mdp, &softmax_policy(&z))?);
        }
        Ok(run)
    }
    // ANCHOR_END: closed_loop_iterations
}

/// A closed-loop run on the chain ([`chain()`]) from the initial policy of `seed`, with a class
/// of `blocks` contiguous blocks (20: tabular) and `iterations` outer iterations, PAML and MLE
/// side by side, both planning with `pg`.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ChainRunConfig {
    /// Seed of the initial policy's logits.
    pub seed: u64,
    /// Blocks of the model class (1 to 20; 20 is the tabular class).
    pub blocks: usize,
    /// Outer iterations (model fit + [`PgSettings::steps`] policy-gradient steps in the model).
    pub iterations: usize,
    /// The planner's steps per model fit and learning rate.
    pub pg: PgSettings,
}

impl Default for ChainRunConfig {
    /// Seed 1, the aggregated class ([`CHAIN_BLOCKS`] blocks), [`CHAIN_ITERATIONS`] iterations,
    /// the chapter's planner ([`PgSettings::default`]).
    fn default() -> Self {
        ChainRunConfig {
            seed: 1,
            blocks: CHAIN_BLOCKS,
            iterations: CHAIN_ITERATIONS,
            pg: PgSettings::default(),
        }
    }
}

/// One outer iteration of a [`ChainRunConfig`] run, as `metrics.csv` records it.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct ChainRunLog {
    /// `t`, from 1 (row `t` is after the `t`-th model fit and policy step).
    pub iteration: usize,
    /// The true `J` of the PAML planner's policy.
    pub paml_return: f64,
    /// The true `J` of the MLE planner's policy (same initial policy).
    pub mle_return: f64,
    /// PAML's loss after this iteration's refit.
    pub paml_loss: f64,
}

/// Runs the exact-gradient closed loop on the chain as `config` says, PAML and MLE from the same
/// initial policy, and logs every outer iteration.
pub fn run_on_chain(config: &ChainRunConfig) -> Result<Vec<ChainRunLog>> {
    crate::error::check_at_least("iterations", config.iterations, 1)?;
    let mdp = chain();
    let class = BlockClass::contiguous(CHAIN_STATES, config.blocks)?;
    let task = ClosedLoop::exact(&mdp, &class, chain_features(CHAIN_STATES, CHAIN_FEATURES))
        .with_pg(config.pg);
    let paml = task.run(Planner::Paml, config.iterations, config.seed)?;
    let mle = task.run(Planner::Mle, config.iterations, config.seed)?;
    Ok((0..config.iterations)
        .map(|t| ChainRunLog {
            iteration: t + 1,
            paml_return: paml.true_return[t + 1],
            mle_return: mle.true_return[t + 1],
            paml_loss: paml.paml_loss[t],
        })
        .collect())
}
