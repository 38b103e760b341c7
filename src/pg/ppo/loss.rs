//! PPO's losses: the clipped surrogate and the value loss per sample, and one minibatch's loss
//! and gradient over the actor and the critic.

use nalgebra::{DMatrix, DVector};

use super::buffer::RolloutBuffer;
use super::config::PpoConfig;
use crate::nn::{Mlp, Real};
use crate::policy::{ActionDist, MlpPolicy};
use crate::stats;
use crate::value::ValueFunction;

/// A per-sample policy loss `(r, Â, ε) ↦ (ℓ, ∂ℓ/∂log π_θ(a|s))` of the probability ratio
/// `r = π_θ(a|s) / π_old(a|s)`, the (normalized) advantage `Â` and the clip range `ε`.
/// [`clipped_loss_and_grad`] is PPO's; [`super::Ppo::with_policy_loss`] runs with another.
pub type PolicyLoss = fn(ratio: f64, advantage: f64, clip: f64) -> (f64, f64);

// ANCHOR: clipped_objective
/// The per-sample clipped surrogate loss `−min(r Â, clip(r, 1−ε, 1+ε) Â)` and its derivative
/// with respect to `log π_θ(a|s)` (`∂r/∂log π = r`): `−Â r` where the unclipped term is the
/// smaller one, and **0** where the clip is active — a sample whose ratio is already outside
/// `[1 − ε, 1 + ε]` in the direction of its advantage pushes no further.
pub fn clipped_loss_and_grad(ratio: f64, advantage: f64, clip: f64) -> (f64, f64) {
    let unclipped = -advantage * ratio;
    let clipped = -advantage * ratio.clamp(1.0 - clip, 1.0 + clip);
    if unclipped >= clipped {
        (unclipped, -advantage * ratio)
    } else {
        (clipped, 0.0)
    }
}
// ANCHOR_END: clipped_objective

// ANCHOR: kl_objective
/// The per-sample surrogate `−r Â` of the adaptive-KL objective, and its derivative `−Â r` with
/// respect to `log π_θ(a|s)`; the clip range is not used. [`minibatch_loss_and_grad`] adds the
/// penalty `β KL(π_old(·|s) ‖ π_θ(·|s))` and its gradient, which need the whole distributions.
pub fn surrogate_loss_and_grad(ratio: f64, advantage: f64, _clip: f64) -> (f64, f64) {
    (-advantage * ratio, -advantage * ratio)
}

/// The penalty `β KL(π_old ‖ π_θ)` of one sample and its gradient with respect to `π_θ`'s
/// distribution parameters (logits: `β (p_θ − p_old)`; Gaussian `[μ, log σ]`:
/// `β [(μ_θ − μ_old)/σ_θ², 1 − (σ_old² + (μ_old − μ_θ)²)/σ_θ²]`).
pub fn kl_penalty_and_grad(old: &ActionDist, new: &ActionDist, beta: f64) -> (f64, Vec<f64>) {
    let grad = old.grad_kl_wrt_other(new);
    (
        beta * old.kl(new),
        grad.into_iter().map(|g| beta * g).collect(),
    )
}
// ANCHOR_END: kl_objective

/// A per-sample value loss `(V, V_old, R, clip) ↦ (ℓ, ∂ℓ/∂V)` of the critic's prediction `V`, the
/// rollout's `V_old`, the target `R` and the clip range (`None`: no clipping).
/// [`value_loss_and_grad`] is PPO's; [`super::Ppo::with_value_loss`] runs with another.
pub type ValueLoss = fn(v: f64, v_old: f64, target: f64, clip: Option<f64>) -> (f64, f64);

// ANCHOR: value_loss
/// The value loss `½ (V − R)²`, or with clipping `½ max((V − R)², (V_old + clip(V − V_old, ±ε) − R)²)`,
/// and its derivative with respect to `V`.
pub fn value_loss_and_grad(v: f64, v_old: f64, target: f64, clip: Option<f64>) -> (f64, f64) {
    let unclipped = (v - target).powi(2);
    match clip {
        None => (0.5 * unclipped, v - target),
        Some(eps) => {
            let v_clipped = v_old + (v - v_old).clamp(-eps, eps);
            let clipped = (v_clipped - target).powi(2);
            if unclipped >= clipped {
                (0.5 * unclipped, v - target)
            } else if (v - v_old).abs() <= eps {
                (0.5 * clipped, v_clipped - target)
            } else {
                (0.5 * clipped, 0.0)
            }
        }
    }
}
// ANCHOR_END: value_loss

/// The per-sample losses a minibatch is scored with: the policy loss `ℓ`, the value loss, and
/// the adaptive-KL objective's penalty weight β (`None`: no penalty).
#[derive(Debug, Clone, Copy)]
pub struct SampleLosses {
    /// `ℓ(r, Â, ε)`.
    pub policy: PolicyLoss,
    /// The value loss.
    pub value: ValueLoss,
    /// β of the penalty `β KL(π_old(·|s) ‖ π_θ(·|s))` added to each sample's `ℓ`.
    pub kl_beta: Option<f64>,
}

/// What each sample of one minibatch contributed, in minibatch order, so that an epoch's sums
/// add them one after the other ([`EpochStats::add`]).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct MinibatchStats {
    /// The policy loss `ℓ(r, Â, ε)` of each sample.
    pub policy_loss: Vec<f64>,
    /// The value loss of each sample (before the factor `vf_coef`).
    pub value_loss: Vec<f64>,
    /// The entropy `H(π_θ(·|s))` at each sample.
    pub entropy: Vec<f64>,
    /// `−log r` of each sample.
    pub old_approx_kl: Vec<f64>,
    /// `(r − 1) − log r` of each sample.
    pub approx_kl: Vec<f64>,
    /// Whether each sample's ratio left `[1 − ε, 1 + ε]`.
    pub clipped: Vec<bool>,
}

/// The sums of one epoch's per-sample diagnostics, over the minibatches so far.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct EpochStats {
    /// Σ policy loss.
    pub policy_loss: f64,
    /// Σ value loss.
    pub value_loss: f64,
    /// Σ entropy.
    pub entropy: f64,
    /// Σ `−log r`.
    pub old_approx_kl: f64,
    /// Σ `(r − 1) − log r`.
    pub approx_kl: f64,
    /// Number of clipped samples.
    pub clipped: f64,
    /// Number of samples.
    pub count: f64,
}

impl MinibatchStats {
    /// Empty, with room for `n` samples.
    pub fn with_capacity(n: usize) -> Self {
        MinibatchStats {
            policy_loss: Vec::with_capacity(n),
            value_loss: Vec::with_capacity(n),
            entropy: Vec::with_capacity(n),
            old_approx_kl: Vec::with_capacity(n),
            approx_kl: Vec::with_capacity(n),
            clipped: Vec::with_capacity(n),
        }
    }
}

impl EpochStats {
    /// Adds one minibatch's samples, in order.
    pub fn add(&mut self, mb: &MinibatchStats) {
        let sum = |acc: &mut f64, xs: &[f64]| xs.iter().for_each(|x| *acc += x);
        sum(&mut self.policy_loss, &mb.policy_loss);
        sum(&mut self.value_loss, &mb.value_loss);
        sum(&mut self.entropy, &mb.entropy);
        sum(&mut self.old_approx_kl, &mb.old_approx_kl);
        sum(&mut self.approx_kl, &mb.approx_kl);
        for &c in &mb.clipped {
            self.clipped += f64::from(u8::from(c));
        }
        self.count += mb.policy_loss.len() as f64;
    }

    /// The epoch's mean approximate KL `E[(r − 1) − log r]` so far (the target-KL test).
    pub fn approx_kl(&self) -> f64 {
        self.approx_kl / self.count
    }
}

/// One minibatch's loss and its gradient with respect to (θ, φ) through the policy's and the
/// value function's own networks ([`minibatch_loss_and_grad_on`] with `policy.net` and
/// `value.net`).
pub fn minibatch_loss_and_grad(
    policy: &MlpPolicy,
    value: &ValueFunction,
    buffer: &RolloutBuffer,
    mb: &[usize],
    config: &PpoConfig,
    losses: SampleLosses,
) -> (DVector<f64>, MinibatchStats) {
    let nets = (&policy.net, &value.net);
    minibatch_loss_and_grad_on(policy, nets, buffer, mb, config, losses)
}

// ANCHOR: minibatch_loss
/// One minibatch's loss and its gradient with respect to (θ, φ), the actor's parameters then
/// the critic's:
///
/// ```text
/// L = mean_B ℓ(r, Â, ε) − c_e mean_B H(π_θ(·|s)) + c_v mean_B ½ (V_φ(s) − R)²
/// ```
///
/// with `Â` normalized over the minibatch (sample standard deviation) if `norm_adv`, the value
/// loss clipped around the old values if `clip_vloss`, and `ℓ` and the value loss those of
/// `losses`. With `losses.kl_beta = Some(β)` each sample's `ℓ` also carries the penalty
/// `β KL(π_old(·|s) ‖ π_θ(·|s))` ([`kl_penalty_and_grad`], the adaptive-KL objective). `mb`
/// holds the minibatch's sample indices into `buffer`, whose advantages and returns must be
/// computed. `actor` and `critic` are the networks the passes run through: the policy's and
/// the value function's own, or their copies in `f32` ([`crate::nn::Precision`]); the losses
/// and the returned gradient are `f64` either way.
pub fn minibatch_loss_and_grad_on<T: Real>(
    policy: &MlpPolicy,
    (actor, critic): (&Mlp<T>, &Mlp<T>),
    buffer: &RolloutBuffer,
    mb: &[usize],
    config: &PpoConfig,
    losses: SampleLosses,
) -> (DVector<f64>, MinibatchStats) {
    let m = mb.len() as f64;
    let obs_dim = buffer.obs.nrows();
    let mb_obs = DMatrix::from_fn(obs_dim, mb.len(), |i, j| {
        T::cast_from_f64(buffer.obs[(i, mb[j])])
    });
    let mut adv: Vec<f64> = mb.iter().map(|&k| buffer.advantages[k]).collect();
    if config.norm_adv && adv.len() > 1 {
        let (mean, std) = (stats::mean(&adv), stats::std_sample(&adv));
        adv.iter_mut().for_each(|a| *a = (*a - mean) / (std + 1e-8));
    }
    // ANCHOR_END: minibatch_loss
    // ANCHOR: minibatch_grads
    let clip = config.clip_vloss.then_some(config.clip_coef);
    // Actor and critic are separate networks, so their gradients are computed on two threads
    // at once (the same arithmetic either way: bitwise deterministic).
    let ((grad_pi, mut samples), (grad_v, value_loss)) = rayon::join(
        // Actor: ∂/∂θ of mean(ℓ) − c_e · mean(H), per sample through its distribution.
        || {
            let mut s = MinibatchStats::with_capacity(mb.len());
            // The score and the entropy gradient of one sample at a time, reused.
            let (mut score, mut dh) = (Vec::new(), Vec::new());
            let grad = policy.backprop_dist_grads_on(actor, &mb_obs, |j, d: &ActionDist, g| {
                let k = mb[j];
                let log_ratio = d.log_prob(&buffer.actions[k]) - buffer.log_probs[k];
                let ratio = log_ratio.exp();
                let (loss, dloss_dlogp) = (losses.policy)(ratio, adv[j], config.clip_coef);
                s.entropy.push(d.entropy());
                s.old_approx_kl.push(-log_ratio);
                s.approx_kl.push((ratio - 1.0) - log_ratio);
                s.clipped.push((ratio - 1.0).abs() > config.clip_coef);
                score.resize(g.len(), 0.0);
                dh.resize(g.len(), 0.0);
                d.grad_log_prob_into(&buffer.actions[k], &mut score);
                d.grad_entropy_into(&mut dh);
                let Some(beta) = losses.kl_beta else {
                    s.policy_loss.push(loss);
                    for (g, (s, e)) in g.iter_mut().zip(score.iter().zip(&dh)) {
                        *g = (dloss_dlogp * s - config.ent_coef * e) / m;
                    }
                    return;
                };
                let (penalty, dpenalty) = kl_penalty_and_grad(&buffer.old_dists[k], d, beta);
                s.policy_loss.push(loss + penalty);
                let terms = score.iter().zip(&dh).zip(&dpenalty);
                for (g, ((s, e), p)) in g.iter_mut().zip(terms) {
                    *g = (dloss_dlogp * s + p - config.ent_coef * e) / m;
                }
            });
            (grad, s)
        },
        // ANCHOR_END: minibatch_grads
        // ANCHOR: minibatch_grads_critic
        // Critic: ∂/∂φ of c_v · mean(value loss).
        || {
            let cache = critic.forward_cached(&mb_obs);
            let mut value_losses = Vec::with_capacity(mb.len());
            let upstream = DMatrix::from_fn(1, mb.len(), |_, j| {
                let k = mb[j];
                let (l, g) = (losses.value)(
                    cache.output[(0, j)].cast_to_f64(),
                    buffer.values[k],
                    buffer.returns[k],
                    clip,
                );
                value_losses.push(l);
                T::cast_from_f64(config.vf_coef * g / m)
            });
            (critic.param_grad(&cache, &upstream), value_losses)
        },
    );
    samples.value_loss = value_loss;
    let mut grad = DVector::zeros(grad_pi.len() + grad_v.len());
    let (pi_part, v_part) = grad.as_mut_slice().split_at_mut(grad_pi.len());
    pi_part.copy_from_slice(grad_pi.as_slice());
    v_part
        .iter_mut()
        .zip(grad_v.iter())
        .for_each(|(g, v)| *g = v.cast_to_f64());
    (grad, samples)
}
// ANCHOR_END: minibatch_grads_critic
