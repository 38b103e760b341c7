//! A finite MDP seen through features: the observation of state `s` is the row `φ(s)` of a
//! feature table, so an MLP or linear policy can act on it.
//!
//! One-hot features (`φ(s) = e_s`) give the tabular softmax policy `π(a|s) ∝ exp(θ_{s,a})`;
//! features that cannot tell states apart — Sutton & Barto's short corridor — give a policy that
//! must act the same everywhere.

use nalgebra::DMatrix;

use super::FiniteMdp;
use crate::env::{Action, Env, EnvSnapshot, Space, StepOutcome};
use crate::error::{Error, Result};

/// A [`FiniteMdp`] whose observation is `φ(s)` instead of the index `s`.
#[derive(Debug, Clone)]
pub struct Featurized {
    mdp: FiniteMdp,
    features: DMatrix<f64>,
}

impl Featurized {
    /// Observes `φ(s)` = row `s` of `features` (`n_states × F`, finite entries).
    pub fn new(mdp: FiniteMdp, features: DMatrix<f64>) -> Result<Self> {
        if features.nrows() != mdp.n_states() || features.ncols() == 0 {
            return Err(Error::invalid(
                "features",
                format!("{}×{}", features.nrows(), features.ncols()),
                format!(
                    "must be {} × F with F ≥ 1 (one row per state)",
                    mdp.n_states()
                ),
            ));
        }
        if features.iter().any(|x| !x.is_finite()) {
            return Err(Error::invalid(
                "features",
                "non-finite entry",
                "must be finite",
            ));
        }
        Ok(Featurized { mdp, features })
    }

    /// One-hot features `φ(s) = e_s`.
    pub fn one_hot(mdp: FiniteMdp) -> Self {
        let n = mdp.n_states();
        Featurized {
            mdp,
            features: DMatrix::identity(n, n),
        }
    }

    /// The underlying MDP (for the exact solvers).
    pub fn mdp(&self) -> &FiniteMdp {
        &self.mdp
    }

    /// The feature table `Φ` (`n_states × F`).
    pub fn features(&self) -> &DMatrix<f64> {
        &self.features
    }

    fn write_features(&self, s: usize, obs: &mut [f64]) {
        for (o, v) in obs.iter_mut().zip(self.features.row(s).iter()) {
            *o = *v;
        }
    }
}

impl Env for Featurized {
    fn id(&self) -> &str {
        self.mdp.id()
    }
    fn observation_space(&self) -> Space {
        let col = |j: usize, f: fn(f64, f64) -> f64, init: f64| {
            self.features.column(j).iter().fold(init, |a, &b| f(a, b))
        };
        let f = self.features.ncols();
        Space::Box {
            low: (0..f).map(|j| col(j, f64::min, f64::INFINITY)).collect(),
            high: (0..f)
                .map(|j| col(j, f64::max, f64::NEG_INFINITY))
                .collect(),
        }
    }
    fn action_space(&self) -> Space {
        self.mdp.action_space()
    }
    fn reset_into(&mut self, seed: Option<u64>, obs: &mut [f64]) {
        let mut s = [0.0];
        self.mdp.reset_into(seed, &mut s);
        self.write_features(s[0] as usize, obs);
    }
    fn step_into(&mut self, action: &Action, obs: &mut [f64]) -> Result<StepOutcome> {
        let mut s = [0.0];
        let out = self.mdp.step_into(action, &mut s)?;
        self.write_features(s[0] as usize, obs);
        Ok(out)
    }
    fn state(&self) -> Vec<f64> {
        self.mdp.state()
    }
    fn set_state(&mut self, state: &[f64]) -> Result<()> {
        self.mdp.set_state(state)
    }
    fn observe(&self, obs: &mut [f64]) {
        self.write_features(self.mdp.current_state(), obs);
    }
    fn max_episode_steps(&self) -> Option<usize> {
        self.mdp.max_episode_steps()
    }
    fn snapshot(&self) -> Result<EnvSnapshot> {
        self.mdp.snapshot()
    }
    fn restore(&mut self, snapshot: &EnvSnapshot) -> Result<()> {
        self.mdp.restore(snapshot)
    }
}

/// The episode cap of the short corridor: as `p → 0` or `p → 1` an episode never ends, so
/// [`crate::env::make`] truncates it here.
pub const SHORT_CORRIDOR_MAX_STEPS: usize = 1000;

/// Sutton & Barto's short corridor (Example 13.1): states 0, 1, 2 and the goal 3; reward −1 per
/// step; `left` (action 0) and `right` (action 1) move as named except in state 1, where they are
/// reversed; left in state 0 stays. The observation is the constant feature `[1]` — the states
/// look the same, so a policy can only choose one probability `p` of going right.
pub fn short_corridor() -> Featurized {
    let mut t = vec![vec![vec![0.0; 4]; 2]; 4];
    t[0][0][0] = 1.0; // left in 0: bump the wall
    t[0][1][1] = 1.0;
    t[1][0][2] = 1.0; // reversed
    t[1][1][0] = 1.0;
    t[2][0][1] = 1.0;
    t[2][1][3] = 1.0;
    t[3][0][3] = 1.0;
    t[3][1][3] = 1.0;
    let spec = super::FiniteMdpSpec {
        name: "ShortCorridor".into(),
        description: Some("Sutton & Barto (2018), Example 13.1".into()),
        n_states: 4,
        n_actions: 2,
        gamma: 1.0,
        initial: vec![1.0, 0.0, 0.0, 0.0],
        transitions: t,
        rewards: vec![
            vec![-1.0, -1.0],
            vec![-1.0, -1.0],
            vec![-1.0, -1.0],
            vec![0.0, 0.0],
        ],
        terminal: vec![3],
    };
    let mdp = FiniteMdp::new(spec).expect("the short corridor is a valid MDP");
    Featurized::new(mdp, DMatrix::from_element(4, 1, 1.0)).expect("constant features are valid")
}

/// The exact value of the start state when every state goes right with probability `p`:
/// `v(p) = (2p − 4) / (p (1 − p))`, maximal (≈ −11.6) near `p ≈ 0.59`.
pub fn short_corridor_value(p: f64) -> f64 {
    (2.0 * p - 4.0) / (p * (1.0 - p))
}
