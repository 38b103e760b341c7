//! Training that meets NaN or infinity stops and says where: the iteration and the quantity
//! (observation, reward, parameter) — and leaves the agent and the files already written as they
//! were.

mod common;

use common::{rlbook, rlbook_ok, stderr, TempDir};
use rlbook::env::{make, Action, Env, Space, StepOutcome};
use rlbook::error::{Error, Result};
use rlbook::pg::reinforce::{Reinforce, ReinforceConfig};

/// CartPole that starts emitting a NaN observation or reward after `healthy_steps` steps.
struct Poisoned {
    inner: Box<dyn Env>,
    healthy_steps: usize,
    steps: usize,
    poison_reward: bool,
}

impl Env for Poisoned {
    fn id(&self) -> &str {
        "Poisoned"
    }
    fn observation_space(&self) -> Space {
        self.inner.observation_space()
    }
    fn action_space(&self) -> Space {
        self.inner.action_space()
    }
    fn reset_into(&mut self, seed: Option<u64>, obs: &mut [f64]) {
        self.inner.reset_into(seed, obs)
    }
    fn step_into(&mut self, action: &Action, obs: &mut [f64]) -> Result<StepOutcome> {
        let mut out = self.inner.step_into(action, obs)?;
        self.steps += 1;
        if self.steps > self.healthy_steps {
            if self.poison_reward {
                out.reward = f64::NAN;
            } else {
                obs[1] = f64::INFINITY;
            }
        }
        Ok(out)
    }
    fn state(&self) -> Vec<f64> {
        self.inner.state()
    }
    fn set_state(&mut self, state: &[f64]) -> Result<()> {
        self.inner.set_state(state)
    }
    fn observe(&self, obs: &mut [f64]) {
        self.inner.observe(obs)
    }
}

fn stops_at(poison_reward: bool) -> (Error, usize) {
    let config = ReinforceConfig {
        episodes_per_batch: 4,
        ..ReinforceConfig::default()
    };
    let env = Poisoned {
        inner: make("cartpole").unwrap(),
        healthy_steps: 300,
        steps: 0,
        poison_reward,
    };
    let mut agent = Reinforce::with_env(&config, Box::new(env)).unwrap();
    loop {
        let before = agent.state.clone();
        match agent.update() {
            Ok(_) => continue,
            Err(e) => {
                assert!(agent.state == before, "a failed update changes nothing");
                return (e, before.iteration);
            }
        }
    }
}

#[test]
fn a_non_finite_observation_or_reward_is_named_with_its_iteration() {
    for (poison_reward, quantity) in [(false, "observation"), (true, "reward")] {
        let (err, iteration) = stops_at(poison_reward);
        assert!(iteration > 0, "some updates succeed before the poison");
        match &err {
            Error::NonFinite {
                quantity: q,
                iteration: i,
            } => {
                assert_eq!(q, quantity);
                assert_eq!(*i, iteration);
            }
            other => panic!("unexpected error {other}"),
        }
        assert_eq!(
            err.to_string(),
            format!(
                "training stopped at iteration {iteration}: the {quantity} became NaN or infinite"
            )
        );
    }
}

#[test]
fn an_exploding_parameter_is_caught_before_it_is_stored() {
    let config = ReinforceConfig {
        learning_rate: 1.7e308,
        ..ReinforceConfig::default()
    };
    let mut agent = Reinforce::new(&config).unwrap();
    let before = agent.state.clone();
    let err = agent.update().unwrap_err().to_string();
    assert_eq!(
        err,
        "training stopped at iteration 0: the parameter became NaN or infinite"
    );
    assert!(agent.state == before, "a failed update changes nothing");
}

#[test]
fn a_failed_cli_run_leaves_earlier_files_intact() {
    let dir = TempDir::new("nan-guard");
    rlbook_ok(&["train", "reinforce", "--iters", "3", "--out", dir.arg()]);
    let read = |f: &str| std::fs::read(dir.join(f)).unwrap();
    let before: Vec<Vec<u8>> = ["metrics.csv", "summary.json", "checkpoint.json"]
        .iter()
        .map(|f| read(f))
        .collect();
    let o = rlbook(&[
        "train",
        "reinforce",
        "--lr",
        "1.7e308",
        "--checkpoint-every",
        "1",
        "--out",
        dir.arg(),
    ]);
    assert!(!o.status.success());
    let err = stderr(&o);
    assert_eq!(
        err.trim_end(),
        "error: training stopped at iteration 0: the parameter became NaN or infinite"
    );
    let after: Vec<Vec<u8>> = ["metrics.csv", "summary.json", "checkpoint.json"]
        .iter()
        .map(|f| read(f))
        .collect();
    assert_eq!(before, after, "the earlier run's files are untouched");
    let leftovers = std::fs::read_dir(dir.path()).unwrap().count();
    assert_eq!(leftovers, 3, "no temporary files left behind");
}
