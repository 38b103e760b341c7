//! A PPO minibatch to score: `n` samples drawn from one policy at random observations, with
//! random advantages, returns and old values, and the policy then moved away from the one that
//! drew them, so that ratios differ from 1.

use nalgebra::{DMatrix, DVector};
use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use rlbook::env::Action;
use rlbook::nn::Activation;
use rlbook::optim::OptimizerKind;
use rlbook::pg::ppo::RolloutBuffer;
use rlbook::policy::MlpPolicy;
use rlbook::value::ValueFunction;

/// The networks' sizes, where the observations lie and how far the policy moves.
pub struct Setting {
    /// Observation width.
    pub obs_dim: usize,
    /// Hidden widths of the actor and the critic.
    pub hidden: &'static [usize],
    /// A categorical head's number of actions.
    pub categories: usize,
    /// A Gaussian head's action width.
    pub act_dim: usize,
    /// Each observation entry is uniform in `[−obs_range, obs_range)`.
    pub obs_range: f64,
    /// Each parameter of the moved policy is the drawing policy's plus a uniform draw in
    /// `[−move_by, move_by)`.
    pub move_by: f64,
}

impl Setting {
    /// The moved policy (Gaussian head with `log σ = −0.5`, or categorical), a fresh critic and
    /// the buffer, all from `seed`.
    pub fn draw(
        &self,
        gaussian: bool,
        n: usize,
        seed: u64,
    ) -> (MlpPolicy, ValueFunction, RolloutBuffer) {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
        let (obs_dim, hidden) = (self.obs_dim, self.hidden);
        let policy = if gaussian {
            MlpPolicy::gaussian(
                obs_dim,
                self.act_dim,
                hidden,
                Activation::Tanh,
                -0.5,
                &mut rng,
            )
        } else {
            MlpPolicy::categorical(obs_dim, self.categories, hidden, Activation::Tanh, &mut rng)
        }
        .unwrap();
        let value =
            ValueFunction::new(obs_dim, hidden, OptimizerKind::Adam, 1e-3, &mut rng).unwrap();
        let mut buf = RolloutBuffer::new(obs_dim, 1, n);
        let r = self.obs_range;
        buf.obs = DMatrix::from_fn(obs_dim, n, |_, _| rng.random_range(-r..r));
        for k in 0..n {
            let d = policy.dist(buf.obs.column(k).as_slice());
            let a: Action = d.sample(&mut rng);
            buf.log_probs[k] = d.log_prob(&a);
            buf.actions[k] = a;
            buf.old_dists[k] = d;
            buf.advantages[k] = rng.random_range(-2.0..2.0);
            buf.returns[k] = rng.random_range(-1.0..1.0);
            buf.values[k] = rng.random_range(-1.0..1.0);
        }
        let mut moved = policy.clone();
        let theta = policy.params();
        let by = self.move_by;
        let step = DVector::from_fn(theta.len(), |i, _| theta[i] + rng.random_range(-by..by));
        moved.set_params(&step).unwrap();
        (moved, value, buf)
    }
}
