//! Chapter 5: Dyna-Q's planning loop and the tabular maximum-likelihood model.

use nalgebra::DMatrix;

use super::CheckReport;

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
