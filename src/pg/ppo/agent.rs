//! The PPO agent: its state between updates, and [`Ppo::update`], CleanRL's loop body top to
//! bottom.

use std::time::Instant;

use nalgebra::{DMatrix, DVector};
use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_xoshiro::Xoshiro256PlusPlus;

use super::buffer::RolloutBuffer;
use super::checkpoint::PpoState;
use super::config::{PolicyObjective, PpoConfig};
use super::loss::{
    clipped_loss_and_grad, minibatch_loss_and_grad, minibatch_loss_and_grad_on,
    surrogate_loss_and_grad, value_loss_and_grad, EpochStats, MinibatchStats, PolicyLoss,
    SampleLosses, ValueLoss,
};
use super::run::{PpoLog, PpoRun, TrainedPolicy};
use crate::env::normalize::{RewardScale, RunningNorm};
use crate::env::{self, Action, VecEnv, VecStep};
use crate::error::{Error, Result};
use crate::linalg::all_finite;
use crate::nn::{Activation, Mlp, Precision};
use crate::optim::{clip_grad_norm, linear_anneal, Adam};
use crate::policy::{ActionDist, MlpPolicy};
use crate::stats;
use crate::value::ValueFunction;

/// A PPO run in progress: its state, its vectorized envs and its rollout buffer.
///
/// ```no_run
/// # fn main() -> rlbook::Result<()> {
/// use rlbook::pg::ppo::{Ppo, PpoConfig};
/// let mut agent = Ppo::new(&PpoConfig::default())?;
/// while !agent.is_done() {
///     let log = agent.update()?;
///     println!("{} steps: return {:.1}", log.env_steps, log.mean_return);
/// }
/// # Ok(())
/// # }
/// ```
pub struct Ppo {
    pub(super) state: PpoState,
    compute: Compute,
    scratch: RolloutScratch,
    pub(super) envs: VecEnv,
    pub(super) buffer: RolloutBuffer,
    pub(super) policy_loss: PolicyLoss,
    pub(super) value_loss: ValueLoss,
    pub(super) running_since: Instant,
}

/// The networks PPO's passes run through ([`PpoConfig::precision`]): the actor's and the
/// critic's own, or copies of them in `f32` that follow the `f64` parameters Adam keeps.
enum Compute {
    F64,
    F32 { actor: Mlp<f32>, critic: Mlp<f32> },
}

impl Compute {
    fn new(precision: Precision, policy: &MlpPolicy, value: &ValueFunction) -> Self {
        match precision {
            Precision::F64 => Compute::F64,
            Precision::F32 => Compute::F32 {
                actor: policy.net.cast(),
                critic: value.net.cast(),
            },
        }
    }

    /// `π(·|s)` for every column of `obs`, into `dists` ([`MlpPolicy::dists_into_on`]).
    fn dists(&self, policy: &MlpPolicy, obs: &DMatrix<f64>, dists: &mut Vec<ActionDist>) {
        match self {
            Compute::F64 => policy.dists_into_on(&policy.net, obs, dists),
            Compute::F32 { actor, .. } => {
                policy.dists_into_on(actor, &obs.map(|v| v as f32), dists)
            }
        }
    }

    /// `V(s)` for every column of `obs`.
    fn values(&self, value: &ValueFunction, obs: &DMatrix<f64>) -> Vec<f64> {
        match self {
            Compute::F64 => value.predict(obs),
            Compute::F32 { critic, .. } => ValueFunction::predict_on(critic, obs),
        }
    }

    /// One minibatch's loss and gradient ([`minibatch_loss_and_grad`]) through these networks.
    fn minibatch(
        &self,
        policy: &MlpPolicy,
        value: &ValueFunction,
        buffer: &RolloutBuffer,
        mb: &[usize],
        config: &PpoConfig,
        losses: SampleLosses,
    ) -> (DVector<f64>, MinibatchStats) {
        match self {
            Compute::F64 => minibatch_loss_and_grad(policy, value, buffer, mb, config, losses),
            Compute::F32 { actor, critic } => {
                minibatch_loss_and_grad_on(policy, (actor, critic), buffer, mb, config, losses)
            }
        }
    }

    /// One Adam step on (θ, φ), split where the actor's parameters (with its `log σ`) end: on
    /// one thread each, a network's part is updated, checked finite and given to what the next
    /// minibatch computes with — the actor and the critic themselves, or their `f32` copies and
    /// the policy's `log σ` (the `f64` networks then take theirs after the epochs). Returns
    /// whether every new parameter is finite (a part that is not is given to no network).
    fn adam_step(
        &mut self,
        adam: &mut Adam,
        policy: &mut MlpPolicy,
        value: &mut ValueFunction,
        params: &mut [f64],
        grad: &[f64],
    ) -> Result<bool> {
        let n_pi = policy.n_params();
        let (actor_ok, critic_ok) = match self {
            Compute::F64 => adam.step_split(
                params,
                grad,
                n_pi,
                |p| take_if_finite(p, |p| policy.set_params_from_slice(p)),
                |p| take_if_finite(p, |p| value.net.set_params_from_f64(p)),
            ),
            Compute::F32 { actor, critic } => {
                let n_net = actor.n_params();
                adam.step_split(
                    params,
                    grad,
                    n_pi,
                    |p| {
                        take_if_finite(p, |p| {
                            actor.set_params_from_f64(&p[..n_net])?;
                            policy.set_head_params_from_slice(&p[n_net..])
                        })
                    },
                    |p| take_if_finite(p, |p| critic.set_params_from_f64(p)),
                )
            }
        };
        Ok(actor_ok? && critic_ok?)
    }
}

/// `take(p)` if every entry of `p` is finite; whether it was.
fn take_if_finite(p: &[f64], take: impl FnOnce(&[f64]) -> Result<()>) -> Result<bool> {
    if !all_finite(p) {
        return Ok(false);
    }
    take(p)?;
    Ok(true)
}

/// Writes the flat parameters of the actor (with its `log σ`) and then the critic into them.
fn write_actor_critic(
    policy: &mut MlpPolicy,
    value: &mut ValueFunction,
    params: &[f64],
) -> Result<()> {
    let n_pi = policy.n_params();
    policy.set_params_from_slice(&params[..n_pi])?;
    value.net.set_params_from_f64(&params[n_pi..])
}

/// What one rollout step reuses instead of allocating: the observations the networks see, the
/// distributions and actions drawn, and what the envs report; and the updated policy's
/// distributions over the batch, for its KL.
struct RolloutScratch {
    obs: DMatrix<f64>,
    dists: Vec<ActionDist>,
    actions: Vec<Action>,
    step: VecStep,
    batch_dists: Vec<ActionDist>,
}

/// Reinitializes every layer with Gaussian `N(0, 1/fan_in)` weights and zero biases (the
/// "no orthogonal init" arm of the ablation).
fn gaussian_init(net: &mut crate::nn::Mlp, rng: &mut Xoshiro256PlusPlus) {
    use rand_distr::{Distribution, Normal};
    for layer in &mut net.layers {
        let fan_in = layer.w.ncols() as f64;
        let normal = Normal::new(0.0, 1.0 / fan_in.sqrt()).expect("positive std");
        layer.w = DMatrix::from_fn(layer.w.nrows(), layer.w.ncols(), |_, _| normal.sample(rng));
        layer.b.fill(0.0);
    }
}

impl Ppo {
    /// A fresh run: `config.num_envs` copies of `config.env` (copy `i` reset with seed
    /// `seed + i`), the actor and the critic initialized from `config.seed`.
    pub fn new(config: &PpoConfig) -> Result<Self> {
        config.validate()?;
        let running_since = Instant::now();
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(config.seed);
        let envs = Self::make_envs(config)?;
        let obs_space = envs.observation_space();
        let obs_dim = obs_space.dim();

        // Actor and critic: separate tanh networks, as in CleanRL.
        let mut policy = MlpPolicy::for_spaces(
            &obs_space,
            &envs.action_space(),
            &config.hidden,
            Activation::Tanh,
            &mut rng,
        )?;
        let mut value = ValueFunction::new(
            obs_dim,
            &config.hidden,
            crate::optim::OptimizerKind::Adam,
            config.learning_rate,
            &mut rng,
        )?;
        if !config.ortho_init {
            gaussian_init(&mut policy.net, &mut rng);
            gaussian_init(&mut value.net, &mut rng);
        }
        let n_params = policy.n_params() + value.net.n_params();
        let state = PpoState {
            adam: Adam::new(n_params, config.learning_rate, config.adam_eps)?,
            obs_norm: config.norm_obs.then(|| RunningNorm::new(obs_dim)),
            reward_scale: config
                .norm_reward
                .then(|| RewardScale::new(config.num_envs, config.gamma)),
            config: config.clone(),
            policy,
            value,
            rng,
            iteration: 0,
            env_steps: 0,
            episode_return: vec![0.0; config.num_envs],
            episode_length: vec![0; config.num_envs],
            kl_beta: config.kl_beta0,
            wall_s: 0.0,
            logs: Vec::new(),
        };
        Ok(Self::assemble(state, envs, running_since))
    }

    pub(super) fn make_envs(config: &PpoConfig) -> Result<VecEnv> {
        VecEnv::new(|| env::make(&config.env), config.num_envs, config.seed)
    }

    pub(super) fn assemble(state: PpoState, envs: VecEnv, running_since: Instant) -> Self {
        let obs_dim = envs.observation_space().dim();
        let buffer = RolloutBuffer::new(obs_dim, state.config.num_envs, state.config.num_steps);
        let policy_loss = match state.config.objective {
            PolicyObjective::Clipped => clipped_loss_and_grad,
            PolicyObjective::AdaptiveKl => surrogate_loss_and_grad,
        };
        let scratch = RolloutScratch {
            obs: DMatrix::zeros(obs_dim, state.config.num_envs),
            dists: Vec::with_capacity(state.config.num_envs),
            actions: Vec::with_capacity(state.config.num_envs),
            step: VecStep::default(),
            batch_dists: Vec::new(),
        };
        let compute = Compute::new(state.config.precision, &state.policy, &state.value);
        Ppo {
            state,
            compute,
            scratch,
            envs,
            buffer,
            policy_loss,
            value_loss: value_loss_and_grad,
            running_since,
        }
    }

    /// Runs with `loss` as the per-sample policy loss in place of the objective's
    /// ([`clipped_loss_and_grad`], or [`surrogate_loss_and_grad`] under the adaptive-KL
    /// objective, whose penalty is added to it either way), e.g. the unclipped surrogate `−r Â`
    /// for an ablation. The choice is not saved in a checkpoint: set it again after
    /// [`Ppo::resume`].
    pub fn with_policy_loss(mut self, loss: PolicyLoss) -> Self {
        self.policy_loss = loss;
        self
    }

    /// Runs with `loss` as the per-sample value loss in place of [`value_loss_and_grad`] (e.g. a
    /// student's clipped value loss, which must then train the critic exactly as PPO's does). Not
    /// saved in a checkpoint either: set it again after [`Ppo::resume`].
    pub fn with_value_loss(mut self, loss: ValueLoss) -> Self {
        self.value_loss = loss;
        self
    }

    /// The run's configuration.
    pub fn config(&self) -> &PpoConfig {
        &self.state.config
    }

    /// The state a checkpoint saves (besides the envs').
    pub fn state(&self) -> &PpoState {
        &self.state
    }

    /// One row per update so far.
    pub fn logs(&self) -> &[PpoLog] {
        &self.state.logs
    }

    /// Environment steps taken so far.
    pub fn env_steps(&self) -> usize {
        self.state.env_steps
    }

    /// True once [`PpoConfig::num_updates`] updates are done.
    pub fn is_done(&self) -> bool {
        self.state.iteration >= self.state.config.num_updates()
    }

    /// What the trained agent needs to act: the actor and its observation normalizer, frozen.
    pub fn trained_policy(&self) -> TrainedPolicy {
        TrainedPolicy {
            env: self.state.config.env.clone(),
            policy: self.state.policy.clone(),
            obs_norm: self.state.obs_norm.clone(),
        }
    }

    /// The finished (or interrupted) run: actor, critic, normalizer, logs and configuration.
    pub fn into_run(self) -> PpoRun {
        PpoRun {
            policy: self.state.policy,
            value: self.state.value,
            obs_norm: self.state.obs_norm,
            logs: self.state.logs,
            config: self.state.config,
        }
    }

    pub(super) fn wall_s(&self) -> f64 {
        self.state.wall_s + self.running_since.elapsed().as_secs_f64()
    }

    /// Normalizes `raw` with the observation normalizer, if there is one.
    fn normalized(&self, raw: DMatrix<f64>) -> DMatrix<f64> {
        match &self.state.obs_norm {
            Some(norm) => norm.apply(&raw),
            None => raw,
        }
    }

    // ANCHOR: rollout
    /// Runs `num_steps` steps in each env into the buffer (observations as the networks see them,
    /// actions, `log π_old`, rewards as learned, `V_old`, episode ends; an ended episode resets
    /// within the step). Returns the returns and lengths of the episodes that ended.
    fn rollout(&mut self) -> Result<(Vec<f64>, Vec<f64>)> {
        let s = &mut self.state;
        let buf = &mut self.buffer;
        let (obs, step) = (&mut self.scratch.obs, &mut self.scratch.step);
        let dists = &mut self.scratch.dists;
        let (mut finished_returns, mut finished_lengths) = (Vec::new(), Vec::new());
        buf.truncated_finals.clear();
        for t in 0..buf.n_steps {
            obs.copy_from_slice(self.envs.obs());
            if let Some(norm) = s.obs_norm.as_mut() {
                norm.update(&*obs);
                obs.column_iter_mut()
                    .for_each(|mut c| norm.apply_in_place(c.as_mut_slice()));
            }
            self.compute.dists(&s.policy, obs, dists);
            let acts = &mut self.scratch.actions;
            acts.clear();
            acts.extend(dists.iter().map(|d| d.sample(&mut s.rng)));
            self.envs.step_into(acts, step)?;
            let learned = s
                .reward_scale
                .as_mut()
                .map(|rs| rs.scale(&step.rewards, &step.terminated));
            for (e, dist) in dists.iter_mut().enumerate() {
                let k = buf.index(e, t);
                buf.obs.set_column(k, &obs.column(e));
                buf.log_probs[k] = dist.log_prob(&acts[e]);
                // The buffer keeps this distribution; its old one is refilled at the next step.
                std::mem::swap(&mut buf.old_dists[k], dist);
                buf.actions[k] = acts[e].clone();
                buf.rewards[k] = learned.as_ref().map_or(step.rewards[e], |r| r[e]);
                buf.ends[k] = step.done(e);
                buf.terminated[k] = step.terminated[e];
                s.episode_return[e] += step.rewards[e];
                s.episode_length[e] += 1;
                if buf.ends[k] {
                    finished_returns.push(s.episode_return[e]);
                    finished_lengths.push(s.episode_length[e] as f64);
                    s.episode_return[e] = 0.0;
                    s.episode_length[e] = 0;
                }
                if let Some(last) = step.truncated_final_obs(e)? {
                    buf.truncated_finals.push((k, last.to_vec()));
                }
            }
        }
        // V_old of every sample in one pass: the critic does not change during the rollout, and
        // each column of a network's output depends on its own input column alone.
        buf.values = self.compute.values(&s.value, &buf.obs);
        s.env_steps += buf.len();
        Ok((finished_returns, finished_lengths))
    }
    // ANCHOR_END: rollout

    /// `V_old` of the observations the envs are in now and of the truncated episodes' final
    /// observations, handed to [`RolloutBuffer::bootstrap`].
    fn bootstrap(&mut self) {
        let obs_dim = self.buffer.obs.nrows();
        let now = DMatrix::from_column_slice(obs_dim, self.buffer.n_envs, self.envs.obs());
        let value = &self.state.value;
        let last_values = self.compute.values(value, &self.normalized(now));
        let finals = &self.buffer.truncated_finals;
        let truncated_values = if finals.is_empty() {
            Vec::new()
        } else {
            let raw = DMatrix::from_fn(obs_dim, finals.len(), |i, j| finals[j].1[i]);
            self.compute.values(value, &self.normalized(raw))
        };
        self.buffer.bootstrap(&last_values, &truncated_values);
    }

    // ANCHOR: epochs
    /// `update_epochs` passes over the batch in shuffled minibatches, one clipped-norm Adam step
    /// on (θ, φ) each; stops early once an epoch's approximate KL exceeds `target_kl`. Returns
    /// the last epoch's sums and the number of epochs run.
    fn optimize(&mut self, iteration: usize) -> Result<(EpochStats, usize)> {
        let s = &mut self.state;
        let config = &s.config;
        let minibatch_size = self.buffer.len() / config.num_minibatches;
        let n_pi = s.policy.n_params();
        let mut params = DVector::from_iterator(
            n_pi + s.value.net.n_params(),
            s.policy
                .params()
                .iter()
                .chain(s.value.params().iter())
                .copied(),
        );
        let mut order: Vec<usize> = (0..self.buffer.len()).collect();
        let mut stats = EpochStats::default();
        let mut epochs = 0;
        let kl_beta = (config.objective == PolicyObjective::AdaptiveKl).then_some(s.kl_beta);
        for _ in 0..config.update_epochs {
            epochs += 1;
            order.shuffle(&mut s.rng);
            stats = EpochStats::default();
            for mb in order.chunks(minibatch_size) {
                let losses = SampleLosses {
                    policy: self.policy_loss,
                    value: self.value_loss,
                    kl_beta,
                };
                let (policy, value, buffer) = (&s.policy, &s.value, &self.buffer);
                let (mut grad, mb_stats) = self
                    .compute
                    .minibatch(policy, value, buffer, mb, config, losses);
                stats.add(&mb_stats);
                if let Some(max) = config.max_grad_norm {
                    clip_grad_norm(&mut grad, max);
                }
                let (p, g) = (params.as_mut_slice(), grad.as_slice());
                let (policy, value) = (&mut s.policy, &mut s.value);
                if !self.compute.adam_step(&mut s.adam, policy, value, p, g)? {
                    return Err(Error::NonFinite {
                        quantity: "parameter".into(),
                        iteration,
                    });
                }
            }
            if config.target_kl.is_some_and(|kl| stats.approx_kl() > kl) {
                break;
            }
        }
        write_actor_critic(&mut s.policy, &mut s.value, params.as_slice())?;
        Ok((stats, epochs))
    }
    // ANCHOR_END: epochs

    // ANCHOR: adapt_beta
    /// The mean `d = E[KL(π_old(·|s) ‖ π_θ(·|s))]` over the batch, exact per sample, of the
    /// policy the epochs left; under the adaptive-KL objective, β for the next update follows
    /// it (Schulman et al. 2017, §4): doubled if `d > 1.5 d_targ`, halved if `d < d_targ / 1.5`.
    /// Returns `d` and the β this update used (NaN for the clipped objective).
    fn adapt_beta(&mut self) -> (f64, f64) {
        let s = &mut self.state;
        let new = &mut self.scratch.batch_dists;
        self.compute.dists(&s.policy, &self.buffer.obs, new);
        let old = &self.buffer.old_dists;
        let kls: Vec<f64> = new.iter().zip(old).map(|(new, old)| old.kl(new)).collect();
        let d = stats::mean(&kls);
        if s.config.objective == PolicyObjective::Clipped {
            return (d, f64::NAN);
        }
        let used = s.kl_beta;
        let target = s.config.kl_target;
        if d > 1.5 * target {
            s.kl_beta = (2.0 * s.kl_beta).min(f64::MAX);
        } else if d < target / 1.5 {
            // Kept off 0, from which doubling could never bring it back.
            s.kl_beta = (s.kl_beta / 2.0).max(f64::MIN_POSITIVE);
        }
        (d, used)
    }
    // ANCHOR_END: adapt_beta

    /// One PPO update: roll out, bootstrap, GAE, epochs of minibatch steps, log.
    ///
    /// Stops with [`Error::NonFinite`] naming the quantity (observation or reward, parameter)
    /// and the update; the run cannot continue after an error (the envs have moved on).
    pub fn update(&mut self) -> Result<&PpoLog> {
        // The update runs on a worker of rayon's pool, so that each minibatch's `rayon::join`
        // of the actor and the critic is a hand-off between workers, not a wake-up of a thread
        // waiting outside the pool.
        rayon::scope(|_| self.run_update())?;
        Ok(self.state.logs.last().expect("just pushed"))
    }

    // ANCHOR: ppo
    /// The update's steps, top to bottom.
    fn run_update(&mut self) -> Result<()> {
        let iteration = self.state.iteration;
        let config = &self.state.config;
        let lr = if config.anneal_lr {
            linear_anneal(config.learning_rate, iteration, config.num_updates())
        } else {
            config.learning_rate
        };
        self.state.adam.lr = lr;

        // 1. Roll out num_steps in each of the num_envs envs with the current policy.
        let (finished_returns, finished_lengths) = self.rollout()?;
        // 2. The value of what follows each step: V_old(s'), 0 after a termination,
        //    V_old(final obs) after a truncation, V_old(current obs) after the last step.
        self.bootstrap();
        let buf = &self.buffer;
        if buf.obs.iter().chain(&buf.rewards).any(|x| !x.is_finite()) {
            return Err(Error::NonFinite {
                quantity: "observation or reward".into(),
                iteration,
            });
        }
        // 3. GAE per env; the critic's fit before the update.
        let config = &self.state.config;
        self.buffer
            .compute_advantages(config.gamma, config.gae_lambda);
        let explained = stats::explained_variance(&self.buffer.values, &self.buffer.returns);
        // 4. Several epochs of minibatch steps on the clipped surrogate (or the penalized one).
        let (epoch, epochs) = self.optimize(iteration)?;
        // 5. How far the policy moved; the adaptive-KL objective's β follows it.
        let (kl, kl_beta) = self.adapt_beta();
        // 6. Log.
        let log = PpoLog {
            iteration,
            env_steps: self.state.env_steps,
            mean_return: stats::mean(&finished_returns),
            mean_length: stats::mean(&finished_lengths),
            learning_rate: lr,
            policy_loss: epoch.policy_loss / epoch.count,
            value_loss: epoch.value_loss / epoch.count,
            entropy: epoch.entropy / epoch.count,
            old_approx_kl: epoch.old_approx_kl / epoch.count,
            approx_kl: epoch.approx_kl / epoch.count,
            clip_fraction: epoch.clipped / epoch.count,
            kl,
            kl_beta,
            explained_variance: explained,
            epochs,
            wall_s: self.wall_s(),
        };
        self.state.iteration += 1;
        self.state.logs.push(log);
        Ok(())
    }
}
// ANCHOR_END: ppo

// ANCHOR: ppo_train
/// Trains PPO with `config`, calling `on_update` after every update.
pub fn train(config: &PpoConfig, on_update: &mut dyn FnMut(&PpoLog)) -> Result<PpoRun> {
    let mut agent = Ppo::new(config)?;
    while !agent.is_done() {
        on_update(agent.update()?);
    }
    Ok(agent.into_run())
}
// ANCHOR_END: ppo_train
