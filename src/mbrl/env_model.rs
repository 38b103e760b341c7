//! A learned model of a continuous MDP — the "Model Learning: MLE" box of the lecture — and the
//! env that plays it, so that any model-free learner can plan in it (Dyna's imagined samples).
//!
//! The model predicts the change of the observation and the reward from the observation and the
//! (clipped) action:
//!
//! ```text
//! x = [s, a]        y = [s' − s, r]        ŷ = f(x),    ŝ' = s + ŷ[..d],    r̂ = ŷ[d]
//! ```
//!
//! Two model classes, both fitted by least squares, i.e. the maximum-likelihood estimate under
//! the Gaussian model `y ~ N(f(x), σ² I)` with a fixed variance (`−log p = ‖y − f(x)‖²/(2σ²)` +
//! const, so maximising the likelihood is minimising the squared error):
//!
//! - [`LinearModel`]: `f(x) = W [s, a, 1]`, the exact least-squares solution (SVD);
//! - [`MlpModel`]: `f` an MLP ([`crate::nn::Mlp`]) trained by Adam on minibatches of the squared
//!   error of standardised targets (each output divided by its standard deviation over the data —
//!   the Gaussian MLE with a fixed per-output variance `σ_j²` equal to that spread).
//!
//! [`ModelEnv`] turns a model into an [`Env`]: each episode starts from a state the agent really
//! visited (the lecture's `X̃ ~ ν̃`), runs for a fixed imagined horizon, and takes its reward from
//! the model or from the known reward function ([`RewardSource`]). [`World::True`] puts the true
//! simulator behind the same interface — the "perfect model" that bounds what any learned model
//! can give. [`k_step_errors`] measures how open-loop predictions drift from the truth as the
//! model is iterated (`ρP̂ᵏ` against `ρPᵏ`, the lecture's distribution mismatch).

use nalgebra::{DMatrix, DVector};
use rand::{RngExt, SeedableRng};

use crate::env::{self, stepped_after_done, Action, Env, Space, StepOutcome};
use crate::error::{check_at_least, check_positive, Error, Result};
use crate::nn::{Activation, Mlp};
use crate::optim::Adam;
use crate::policy::MlpPolicy;
use crate::rollout::{run_episode, PolicyActor, States, Trajectory};
use crate::Rng;

// ANCHOR: transitions
/// Real transitions `(s, a, r, s')`, with the true env's internal state at `s` (which only the
/// "perfect model" uses, to restart the simulator there).
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Transitions {
    /// Observations `s`.
    pub obs: Vec<Vec<f64>>,
    /// Actions `a`, clipped into the action box (what the env applied).
    pub actions: Vec<Vec<f64>>,
    /// Rewards `r`.
    pub rewards: Vec<f64>,
    /// Next observations `s'`.
    pub next_obs: Vec<Vec<f64>>,
    /// The env's internal state at `s` ([`Env::state`]).
    pub states: Vec<Vec<f64>>,
}
// ANCHOR_END: transitions

impl Transitions {
    /// Number of transitions.
    pub fn len(&self) -> usize {
        self.rewards.len()
    }

    /// True if there are none.
    pub fn is_empty(&self) -> bool {
        self.rewards.is_empty()
    }

    /// Appends one transition.
    pub fn push(&mut self, obs: &[f64], action: &[f64], reward: f64, next: &[f64], state: &[f64]) {
        self.obs.push(obs.to_vec());
        self.actions.push(action.to_vec());
        self.rewards.push(reward);
        self.next_obs.push(next.to_vec());
        self.states.push(state.to_vec());
    }

    /// Appends every transition of `other`.
    pub fn extend(&mut self, other: &Transitions) {
        self.obs.extend_from_slice(&other.obs);
        self.actions.extend_from_slice(&other.actions);
        self.rewards.extend_from_slice(&other.rewards);
        self.next_obs.extend_from_slice(&other.next_obs);
        self.states.extend_from_slice(&other.states);
    }

    /// Appends every step of a trajectory played with [`States::Record`]: `(s_t, a_t, r_t,
    /// s_{t+1})` with the action clipped into `space` and the env's state `x_t` at `s_t`.
    pub fn push_episode(&mut self, episode: &Trajectory, space: &Space) -> Result<()> {
        if episode.states.len() != episode.len() + 1 {
            return Err(Error::invalid(
                "trajectory states",
                format!(
                    "{} states for {} steps",
                    episode.states.len(),
                    episode.len()
                ),
                "must hold one state per step and the final one (play it with States::Record)",
            ));
        }
        for (t, next) in episode.next_obs().enumerate() {
            let action = clipped_action(&episode.actions[t], space);
            let (obs, reward, state) = (&episode.obs[t], episode.rewards[t], &episode.states[t]);
            self.push(obs, &action, reward, next, state);
        }
        Ok(())
    }

    /// The first `n` transitions.
    pub fn head(&self, n: usize) -> Transitions {
        let n = n.min(self.len());
        Transitions {
            obs: self.obs[..n].to_vec(),
            actions: self.actions[..n].to_vec(),
            rewards: self.rewards[..n].to_vec(),
            next_obs: self.next_obs[..n].to_vec(),
            states: self.states[..n].to_vec(),
        }
    }

    /// The transitions at `indices`, in that order.
    pub fn select(&self, indices: &[usize]) -> Transitions {
        let mut out = Transitions::default();
        for &i in indices {
            out.push(
                &self.obs[i],
                &self.actions[i],
                self.rewards[i],
                &self.next_obs[i],
                &self.states[i],
            );
        }
        out
    }

    /// Model inputs `x_i = [s_i, a_i]` as the columns of a matrix.
    fn inputs(&self) -> DMatrix<f64> {
        let d = self.obs[0].len() + self.actions[0].len();
        DMatrix::from_fn(d, self.len(), |k, i| {
            let s = &self.obs[i];
            if k < s.len() {
                s[k]
            } else {
                self.actions[i][k - s.len()]
            }
        })
    }

    /// Model targets `y_i = [s'_i − s_i, r_i]` as the columns of a matrix.
    fn targets(&self) -> DMatrix<f64> {
        let d = self.obs[0].len();
        DMatrix::from_fn(d + 1, self.len(), |k, i| {
            if k < d {
                self.next_obs[i][k] - self.obs[i][k]
            } else {
                self.rewards[i]
            }
        })
    }
}

/// An action as the env applies it: a continuous action clipped into the box.
pub fn clipped_action(action: &Action, space: &Space) -> Vec<f64> {
    match (action, space) {
        (Action::Continuous(v), Space::Box { low, high }) => v
            .iter()
            .zip(low.iter().zip(high))
            .map(|(x, (lo, hi))| x.clamp(*lo, *hi))
            .collect(),
        (Action::Continuous(v), _) => v.clone(),
        (Action::Discrete(a), _) => vec![*a as f64],
    }
}

/// Plays `episodes` real episodes with `policy` (episode `i` from `reset(seed + i)`, actions
/// `a ~ π(·|s)` drawn from `rng`) and records every transition; returns them with each episode's
/// undiscounted return.
pub fn record_transitions(
    env: &mut dyn Env,
    policy: &MlpPolicy,
    episodes: usize,
    seed: u64,
    rng: &mut Rng,
) -> Result<(Transitions, Vec<f64>)> {
    let mut data = Transitions::default();
    let mut returns = Vec::with_capacity(episodes);
    let space = env.action_space();
    for i in 0..episodes {
        let mut actor = PolicyActor::new(policy, rng);
        let seed = Some(seed.wrapping_add(i as u64));
        let episode = run_episode(env, seed, &mut actor, States::Record)?;
        data.push_episode(&episode, &space)?;
        returns.push(episode.total_reward());
    }
    Ok((data, returns))
}

// ANCHOR: linear_model
/// `ŷ = W [s, a, 1]`: the least-squares (Gaussian maximum-likelihood) linear model of
/// `y = [s' − s, r]`.
///
/// `W = argmin Σ_i ‖y_i − W φ_i‖²` with `φ_i = [s_i, a_i, 1]`, solved by the SVD of the design
/// matrix `Φ` (rows `φ_iᵀ`), `Wᵀ = Φ⁺ Y`, which is exact up to rounding when the data come from
/// a linear system and stays defined when `Φ` is rank-deficient.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LinearModel {
    /// `(d + 1) × (d + m + 1)`: rows are `Δs` components then `r`; columns `s`, `a`, 1.
    pub w: DMatrix<f64>,
}

impl LinearModel {
    /// Fits `W` to `data` by least squares; returns the training mean squared error per sample
    /// (summed over the outputs).
    pub fn fit(data: &Transitions) -> Result<(LinearModel, f64)> {
        check_at_least("transitions", data.len(), 1)?;
        let x = data.inputs();
        let y = data.targets();
        let n = data.len();
        let phi = DMatrix::from_fn(n, x.nrows() + 1, |i, k| {
            if k < x.nrows() {
                x[(k, i)]
            } else {
                1.0
            }
        });
        let wt = phi
            .clone()
            .svd(true, true)
            .solve(&y.transpose(), 1e-12)
            .map_err(|e| Error::invalid("least squares", e, "needs a solvable design matrix"))?;
        let residual = &phi * &wt - y.transpose();
        let mse = residual.norm_squared() / n as f64;
        Ok((LinearModel { w: wt.transpose() }, mse))
    }

    /// `ŷ = W [s, a, 1]`.
    pub fn predict(&self, obs: &[f64], action: &[f64]) -> DVector<f64> {
        let phi = DVector::from_iterator(
            self.w.ncols(),
            obs.iter()
                .chain(action)
                .copied()
                .chain(std::iter::once(1.0)),
        );
        &self.w * phi
    }
}
// ANCHOR_END: linear_model

/// How [`MlpModel`] is trained.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MlpModelConfig {
    /// Hidden-layer widths (tanh).
    pub hidden: Vec<usize>,
    /// Adam's step size.
    pub learning_rate: f64,
    /// Minibatch size.
    pub batch_size: usize,
    /// Gradient steps per call of [`MlpModel::fit`] (the network is warm-started between calls,
    /// as Dyna refits it after every batch of real data).
    pub steps_per_fit: usize,
}

impl Default for MlpModelConfig {
    fn default() -> Self {
        MlpModelConfig {
            hidden: vec![64, 64],
            learning_rate: 1e-3,
            batch_size: 128,
            steps_per_fit: 300,
        }
    }
}

impl MlpModelConfig {
    /// Checks every field.
    pub fn validate(&self) -> Result<()> {
        check_positive("model learning_rate", self.learning_rate)?;
        check_at_least("model batch_size", self.batch_size, 1)?;
        check_at_least("model steps_per_fit", self.steps_per_fit, 1)?;
        if let Some(i) = self.hidden.iter().position(|&h| h == 0) {
            return Err(Error::invalid(
                format!("model hidden[{i}]"),
                0,
                "must be at least 1",
            ));
        }
        Ok(())
    }
}

// ANCHOR: mlp_model
/// `ŷ = μ_y + σ_y ⊙ f_θ((x − μ_x) / σ_x)`: an MLP on standardised inputs predicting standardised
/// targets `y = [s' − s, r]`.
///
/// [`MlpModel::fit`] takes Adam steps on minibatches `B` of
/// `L(θ) = (1/2|B|) Σ_{i∈B} Σ_j ((y_ij − μ_j)/σ_j − f_θ(x̄_i)_j)²`, the negative log-likelihood of
/// `y ~ N(ŷ, diag σ²)` up to constants. The scalings are recomputed from all the data at every
/// fit, so they follow the state distribution as the policy improves.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MlpModel {
    /// The network on standardised inputs and targets.
    pub net: Mlp,
    /// Its optimizer (kept across fits: the network is warm-started).
    pub optimizer: Adam,
    /// Training settings.
    pub config: MlpModelConfig,
    x_mean: DVector<f64>,
    x_std: DVector<f64>,
    y_mean: DVector<f64>,
    y_std: DVector<f64>,
    rng: Rng,
}

impl MlpModel {
    /// An untrained model for `obs_dim`-dimensional observations and `act_dim`-dimensional
    /// actions, initialised and minibatched from `seed`.
    pub fn new(obs_dim: usize, act_dim: usize, config: &MlpModelConfig, seed: u64) -> Result<Self> {
        config.validate()?;
        let mut rng = Rng::seed_from_u64(seed);
        let (n_in, n_out) = (obs_dim + act_dim, obs_dim + 1);
        let mut sizes = vec![n_in];
        sizes.extend_from_slice(&config.hidden);
        sizes.push(n_out);
        let net = Mlp::new(
            &sizes,
            Activation::Tanh,
            Activation::Identity,
            1.0,
            &mut rng,
        )?;
        let optimizer = Adam::new(net.n_params(), config.learning_rate, 1e-8)?;
        Ok(MlpModel {
            net,
            optimizer,
            config: config.clone(),
            x_mean: DVector::zeros(n_in),
            x_std: DVector::from_element(n_in, 1.0),
            y_mean: DVector::zeros(n_out),
            y_std: DVector::from_element(n_out, 1.0),
            rng,
        })
    }

    /// `config.steps_per_fit` Adam steps on minibatches of `data`; returns the mean over those
    /// steps of the minibatch loss `(1/|B|) Σ_i Σ_j (standardised residual)²`.
    pub fn fit(&mut self, data: &Transitions) -> Result<f64> {
        check_at_least("transitions", data.len(), 2)?;
        let x = data.inputs();
        let y = data.targets();
        let stats = |m: &DMatrix<f64>| {
            let mean = m.column_mean();
            let std = DVector::from_fn(m.nrows(), |k, _| {
                let v =
                    m.row(k).iter().map(|v| (v - mean[k]).powi(2)).sum::<f64>() / m.ncols() as f64;
                // A constant input or output (e.g. an unused action) must not divide by zero.
                v.sqrt().max(1e-6)
            });
            (mean, std)
        };
        (self.x_mean, self.x_std) = stats(&x);
        (self.y_mean, self.y_std) = stats(&y);
        let xs = self.standardise_inputs(&x);
        let ys = DMatrix::from_fn(y.nrows(), y.ncols(), |k, i| {
            (y[(k, i)] - self.y_mean[k]) / self.y_std[k]
        });
        let n = data.len();
        let b = self.config.batch_size.min(n);
        let mut theta = self.net.params();
        let mut total = 0.0;
        for _ in 0..self.config.steps_per_fit {
            let idx: Vec<usize> = (0..b).map(|_| self.rng.random_range(0..n)).collect();
            let xb = DMatrix::from_fn(xs.nrows(), b, |k, j| xs[(k, idx[j])]);
            let cache = self.net.forward_cached(&xb);
            let residual =
                DMatrix::from_fn(ys.nrows(), b, |k, j| cache.output[(k, j)] - ys[(k, idx[j])]);
            total += residual.norm_squared() / b as f64;
            let (grad, _) = self.net.backward(&cache, &(residual / b as f64));
            self.optimizer.step(&mut theta, &grad);
            self.net.set_params(&theta)?;
        }
        if theta.iter().any(|p| !p.is_finite()) {
            return Err(Error::NonFinite {
                quantity: "model parameter".to_string(),
                iteration: self.optimizer.steps() as usize,
            });
        }
        Ok(total / self.config.steps_per_fit as f64)
    }

    fn standardise_inputs(&self, x: &DMatrix<f64>) -> DMatrix<f64> {
        DMatrix::from_fn(x.nrows(), x.ncols(), |k, i| {
            (x[(k, i)] - self.x_mean[k]) / self.x_std[k]
        })
    }

    /// `ŷ = μ_y + σ_y ⊙ f_θ((x − μ_x)/σ_x)` for one `x = [s, a]`.
    pub fn predict(&self, obs: &[f64], action: &[f64]) -> DVector<f64> {
        let x: Vec<f64> = obs
            .iter()
            .chain(action)
            .enumerate()
            .map(|(k, v)| (v - self.x_mean[k]) / self.x_std[k])
            .collect();
        let f = self.net.forward_one(&x);
        DVector::from_fn(f.len(), |k, _| self.y_mean[k] + self.y_std[k] * f[k])
    }
}
// ANCHOR_END: mlp_model

/// Which model class Dyna learns.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ModelClass {
    /// [`LinearModel`] on `[s, a, 1]`.
    Linear,
    /// [`MlpModel`].
    Mlp,
}

impl ModelClass {
    /// `linear` or `mlp`.
    pub fn name(self) -> &'static str {
        match self {
            ModelClass::Linear => "linear",
            ModelClass::Mlp => "mlp",
        }
    }
}

/// A fitted model of either class.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LearnedModel {
    /// Linear least squares.
    Linear(LinearModel),
    /// An MLP trained by MSE (boxed: it is much larger than the linear model).
    Mlp(Box<MlpModel>),
}

impl LearnedModel {
    /// `(ŝ', r̂)` for one observation and (clipped) action.
    pub fn predict(&self, obs: &[f64], action: &[f64]) -> (Vec<f64>, f64) {
        let y = match self {
            LearnedModel::Linear(m) => m.predict(obs, action),
            LearnedModel::Mlp(m) => m.predict(obs, action),
        };
        let d = obs.len();
        let next = obs.iter().zip(y.iter()).map(|(s, dy)| s + dy).collect();
        (next, y[d])
    }

    /// Mean over `data` of `‖ŝ' − s'‖²` (next-observation error) and of `(r̂ − r)²`.
    pub fn one_step_mse(&self, data: &Transitions) -> (f64, f64) {
        let (mut obs_err, mut rew_err) = (0.0, 0.0);
        for i in 0..data.len() {
            let (next, r) = self.predict(&data.obs[i], &data.actions[i]);
            obs_err += next
                .iter()
                .zip(&data.next_obs[i])
                .map(|(p, t)| (p - t).powi(2))
                .sum::<f64>();
            rew_err += (r - data.rewards[i]).powi(2);
        }
        let n = data.len().max(1) as f64;
        (obs_err / n, rew_err / n)
    }
}

/// Fits (or refits, warm-starting an MLP) a model of class `class` to `data`.
pub fn fit_model(
    class: ModelClass,
    previous: Option<LearnedModel>,
    data: &Transitions,
    mlp: &MlpModelConfig,
    seed: u64,
) -> Result<LearnedModel> {
    check_at_least("transitions", data.len(), 2)?;
    Ok(match (class, previous) {
        (ModelClass::Linear, _) => LearnedModel::Linear(LinearModel::fit(data)?.0),
        (ModelClass::Mlp, Some(LearnedModel::Mlp(mut m))) => {
            m.fit(data)?;
            LearnedModel::Mlp(m)
        }
        (ModelClass::Mlp, _) => {
            let mut m = MlpModel::new(data.obs[0].len(), data.actions[0].len(), mlp, seed)?;
            m.fit(data)?;
            LearnedModel::Mlp(Box::new(m))
        }
    })
}

/// A known reward function `r(s, a)` of the observation and the clipped action.
pub type RewardFn = fn(&[f64], &[f64]) -> f64;

// ANCHOR: known_reward
/// The pendulum swing-up reward, a known function of the observation `[cos θ, sin θ, θ̇]` and the
/// clipped torque: `r = −(θ² + 0.1 θ̇² + 0.001 u²)` with `θ = atan2(sin θ, cos θ)` ∈ (−π, π]
/// (Pendulum-v1's and RapierPendulum-v0's, evaluated on the state before the step).
///
/// `atan2` only needs the direction of `(cos θ, sin θ)`, so it stays meaningful when a learned
/// model's prediction drifts off the unit circle.
pub fn pendulum_reward(obs: &[f64], action: &[f64]) -> f64 {
    let th = obs[1].atan2(obs[0]);
    let u = action[0];
    -(th * th + 0.1 * obs[2] * obs[2] + 0.001 * u * u)
}
// ANCHOR_END: known_reward

/// The known reward function of env `name` (for [`RewardSource::Known`]), if rlbook has one.
pub fn known_reward(name: &str) -> Option<RewardFn> {
    let id = env::make(name).ok()?.id().to_string();
    matches!(id.as_str(), "Pendulum-v1" | "RapierPendulum-v0").then_some(pendulum_reward as _)
}

/// Where an imagined step's reward comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
pub enum RewardSource {
    /// The model's own reward head `r̂(s, a)`.
    Model,
    /// The task's known reward function `r(s, a)` ([`known_reward`]): only the dynamics are
    /// learned.
    Known,
}

impl RewardSource {
    /// Both sources.
    pub const ALL: [RewardSource; 2] = [RewardSource::Model, RewardSource::Known];

    /// `model` or `known`.
    pub fn name(self) -> &'static str {
        match self {
            RewardSource::Model => "model",
            RewardSource::Known => "known",
        }
    }
}

crate::error::named_choice!(RewardSource, "reward");

/// What an imagined rollout steps: a learned model, or the true simulator restarted at the
/// visited state (the "perfect model").
pub enum World {
    /// A fitted model: `ŝ' = s + Δ̂s`.
    Learned(LearnedModel),
    /// The true env (reset, then moved to the start state with [`Env::set_state`]).
    True(Box<dyn Env>),
}

// ANCHOR: model_env
/// An [`Env`] that plays a model: Dyna's source of imagined experience.
///
/// `reset` draws a start state uniformly from states the agent really visited (the lecture's
/// `X̃ ~ ν̃`); `step` moves by the model, `ŝ' = s + Δ̂s(s, a)` with `a` clipped into the action
/// box, and truncates after `horizon` steps (imagined episodes are short: errors compound with
/// every model step). With [`World::True`] the same steps are taken by the real simulator.
pub struct ModelEnv {
    world: World,
    starts: Vec<(Vec<f64>, Vec<f64>)>,
    horizon: usize,
    reward: RewardSource,
    known: Option<RewardFn>,
    observation_space: Space,
    action_space: Space,
    obs: Vec<f64>,
    rng: Rng,
    elapsed: usize,
    done: bool,
}

impl ModelEnv {
    /// A model env for the real env `real` (its spaces and, with [`RewardSource::Known`], its
    /// reward function `known`), starting episodes from the `(observation, state)` pairs of
    /// `visited`.
    pub fn new(
        real: &dyn Env,
        world: World,
        visited: &Transitions,
        horizon: usize,
        reward: RewardSource,
        known: Option<RewardFn>,
    ) -> Result<Self> {
        check_at_least("visited states", visited.len(), 1)?;
        check_at_least("imagined horizon", horizon, 1)?;
        if reward == RewardSource::Known && known.is_none() && matches!(world, World::Learned(_)) {
            return Err(Error::invalid(
                "reward",
                "known",
                format!("{} has no known reward function; use model", real.id()),
            ));
        }
        Ok(ModelEnv {
            world,
            starts: visited
                .obs
                .iter()
                .cloned()
                .zip(visited.states.iter().cloned())
                .collect(),
            horizon,
            reward,
            known,
            observation_space: real.observation_space(),
            action_space: real.action_space(),
            obs: vec![0.0; real.observation_space().dim()],
            rng: Rng::seed_from_u64(0),
            elapsed: 0,
            done: true,
        })
    }
}

impl Env for ModelEnv {
    fn id(&self) -> &str {
        match self.world {
            World::Learned(_) => "ModelEnv",
            World::True(_) => "TrueModelEnv",
        }
    }
    fn observation_space(&self) -> Space {
        self.observation_space.clone()
    }
    fn action_space(&self) -> Space {
        self.action_space.clone()
    }

    fn reset_into(&mut self, seed: Option<u64>, obs: &mut [f64]) {
        if let Some(seed) = seed {
            self.rng = Rng::seed_from_u64(seed);
        }
        let (start_obs, start_state) = &self.starts[self.rng.random_range(0..self.starts.len())];
        self.obs.copy_from_slice(start_obs);
        if let World::True(env) = &mut self.world {
            env.reset(None);
            // The state came from this very env, so it is valid.
            env.set_state(start_state)
                .expect("a visited state of the same env");
            env.observe(&mut self.obs);
        }
        self.elapsed = 0;
        self.done = false;
        obs.copy_from_slice(&self.obs);
    }

    fn step_into(&mut self, action: &Action, obs: &mut [f64]) -> Result<StepOutcome> {
        action.validate(&self.action_space)?;
        if self.done {
            return Err(stepped_after_done(self.id()));
        }
        let a = clipped_action(action, &self.action_space);
        let reward = match &mut self.world {
            World::Learned(model) => {
                let (next, r_hat) = model.predict(&self.obs, &a);
                let r = match (self.reward, self.known) {
                    (RewardSource::Known, Some(r)) => r(&self.obs, &a),
                    _ => r_hat,
                };
                self.obs = next;
                r
            }
            World::True(env) => {
                let out = env.step_into(action, &mut self.obs)?;
                out.reward
            }
        };
        self.elapsed += 1;
        let truncated = self.elapsed >= self.horizon;
        self.done = truncated;
        obs.copy_from_slice(&self.obs);
        Ok(StepOutcome {
            reward,
            terminated: false,
            truncated,
        })
    }

    /// The model's state is its current observation.
    fn state(&self) -> Vec<f64> {
        self.obs.clone()
    }
    fn set_state(&mut self, state: &[f64]) -> Result<()> {
        if state.len() != self.obs.len() {
            return Err(Error::invalid(
                "model state",
                format!("{state:?}"),
                format!("must be an observation of {} numbers", self.obs.len()),
            ));
        }
        if matches!(self.world, World::True(_)) {
            return Err(Error::invalid(
                "model state",
                "an observation",
                "the true world restarts only at visited states",
            ));
        }
        self.obs.copy_from_slice(state);
        self.done = false;
        Ok(())
    }
    fn observe(&self, obs: &mut [f64]) {
        obs.copy_from_slice(&self.obs);
    }
    fn max_episode_steps(&self) -> Option<usize> {
        Some(self.horizon)
    }
}
// ANCHOR_END: model_env

// ANCHOR: k_step
/// Open-loop k-step prediction: for every real trajectory in `data` (consecutive transitions,
/// episodes of `episode_len` steps) and every start `t` with `t + k_max ≤ episode_len`, iterate the
/// model `ŝ_{t+j+1} = ŝ_{t+j} + Δ̂s(ŝ_{t+j}, a_{t+j})` from `ŝ_t = s_t` under the *recorded*
/// actions and compare with the true `s_{t+j+1}`.
///
/// Returns, for `k = 1..=k_max`, the mean of `‖ŝ_{t+k} − s_{t+k}‖²` over all starts — the gap
/// between `ρP̂ᵏ` and `ρPᵏ` seen along real trajectories.
pub fn k_step_errors(
    model: &LearnedModel,
    data: &Transitions,
    episode_len: usize,
    k_max: usize,
) -> Result<Vec<f64>> {
    check_at_least("k_max", k_max, 1)?;
    if episode_len < k_max || !data.len().is_multiple_of(episode_len) {
        return Err(Error::invalid(
            "episode_len",
            episode_len,
            format!(
                "must be ≥ k_max = {k_max} and divide the {} transitions",
                data.len()
            ),
        ));
    }
    let mut sums = vec![0.0; k_max];
    let mut count = 0usize;
    for e in 0..data.len() / episode_len {
        for t in 0..=(episode_len - k_max) {
            let i0 = e * episode_len + t;
            let mut s = data.obs[i0].clone();
            for (j, sum) in sums.iter_mut().enumerate() {
                let (next, _) = model.predict(&s, &data.actions[i0 + j]);
                s = next;
                let truth = &data.next_obs[i0 + j];
                *sum += s
                    .iter()
                    .zip(truth)
                    .map(|(p, q)| (p - q).powi(2))
                    .sum::<f64>();
            }
            count += 1;
        }
    }
    Ok(sums.into_iter().map(|s| s / count as f64).collect())
}
// ANCHOR_END: k_step
