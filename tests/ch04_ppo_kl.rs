//! Chapter 4 — PPO's adaptive-KL variant (Schulman et al. 2017, §4), checked piece by piece:
//!
//! - the per-sample penalty `β KL(π_old ‖ π_θ)`, backpropagated through the actor with the
//!   surrogate `−r Â`, has the gradient central finite differences of the logged loss give,
//!   for a categorical and for a diagonal-Gaussian policy (whose `log σ` is a parameter too);
//! - β follows the rule after every update — doubled above `1.5 d_targ`, halved below
//!   `d_targ/1.5`, kept otherwise — and the clipped objective logs no β but the same measured KL;
//! - the objective is a named choice whose default is the clipped one, configurations saved
//!   before it existed read back as clipped, and a bad target or β₀ is refused naming the field.

use common::minibatch::Setting;
use rlbook::pg::ppo::{
    minibatch_loss_and_grad, surrogate_loss_and_grad, value_loss_and_grad, PolicyObjective, Ppo,
    PpoConfig, SampleLosses,
};
use rlbook::policy::MlpPolicy;

mod common;

/// Small networks (3 inputs, 8 hidden units, 4 actions or 2 action dimensions), the policy moved
/// by up to ±0.3 per parameter.
const SMALL: Setting = Setting {
    obs_dim: 3,
    hidden: &[8],
    categories: 4,
    act_dim: 2,
    obs_range: 1.0,
    move_by: 0.3,
};

/// The adaptive-KL objective's per-sample losses with penalty weight `kl_beta`.
fn losses(kl_beta: Option<f64>) -> SampleLosses {
    SampleLosses {
        policy: surrogate_loss_and_grad,
        value: value_loss_and_grad,
        kl_beta,
    }
}

fn check_penalty_gradient(gaussian: bool) {
    let (policy, value, buf) = SMALL.draw(gaussian, 24, 5);
    let config = PpoConfig {
        norm_adv: false,
        ent_coef: 0.0,
        ..PpoConfig::default()
    };
    let beta = 3.0;
    let mb: Vec<usize> = (0..buf.len()).collect();
    let loss_at = |p: &MlpPolicy| {
        let (_, s) = minibatch_loss_and_grad(p, &value, &buf, &mb, &config, losses(Some(beta)));
        s.policy_loss.iter().sum::<f64>() / mb.len() as f64
    };
    let (grad, stats) =
        minibatch_loss_and_grad(&policy, &value, &buf, &mb, &config, losses(Some(beta)));
    // The penalty is really there: the policy moved, so each sample's KL is positive and the
    // logged loss exceeds the bare surrogate.
    let (_, bare) = minibatch_loss_and_grad(&policy, &value, &buf, &mb, &config, losses(None));
    for (with, without) in stats.policy_loss.iter().zip(&bare.policy_loss) {
        assert!(with > without, "penalty {with} − {without} must be > 0");
    }
    let theta = policy.params();
    let h = 1e-6;
    let mut worst: f64 = 0.0;
    for i in 0..theta.len() {
        let shifted = |delta: f64| {
            let mut p = policy.clone();
            let mut t = theta.clone();
            t[i] += delta;
            p.set_params(&t).unwrap();
            loss_at(&p)
        };
        let fd = (shifted(h) - shifted(-h)) / (2.0 * h);
        let err = (grad[i] - fd).abs() / (1.0 + fd.abs());
        worst = worst.max(err);
    }
    // Central differences at h = 1e-6 are accurate to ~h² ≈ 1e-12 plus rounding ≈ ε/h ≈ 1e-10.
    assert!(
        worst < 1e-6,
        "gaussian = {gaussian}: worst relative error {worst:e}"
    );
}

#[test]
fn kl_penalized_loss_has_the_finite_difference_gradient_categorical() {
    check_penalty_gradient(false);
}

#[test]
fn kl_penalized_loss_has_the_finite_difference_gradient_gaussian() {
    check_penalty_gradient(true);
}

/// The next β the rule gives after an update of measured KL `d` with penalty weight `beta`.
fn rule(beta: f64, d: f64, target: f64) -> f64 {
    if d > 1.5 * target {
        2.0 * beta
    } else if d < target / 1.5 {
        beta / 2.0
    } else {
        beta
    }
}

#[test]
fn beta_follows_the_adaptive_rule_and_the_clipped_objective_logs_none() {
    // A target of the size of CartPole's updates at this learning rate, so that the KL lands
    // on both sides of the band.
    let config = PpoConfig {
        total_steps: 16 * 512,
        learning_rate: 1e-3,
        anneal_lr: false,
        objective: PolicyObjective::AdaptiveKl,
        kl_target: 2e-3,
        kl_beta0: 1.0,
        seed: 4,
        ..PpoConfig::default()
    };
    let mut agent = Ppo::new(&config).unwrap();
    while !agent.is_done() {
        agent.update().unwrap();
    }
    let logs = agent.logs();
    assert_eq!(logs[0].kl_beta, 1.0, "the first update uses β₀");
    let (mut up, mut down) = (0, 0);
    for w in logs.windows(2) {
        let next = rule(w[0].kl_beta, w[0].kl, config.kl_target);
        assert_eq!(w[1].kl_beta, next, "update {}", w[1].iteration);
        up += usize::from(next > w[0].kl_beta);
        down += usize::from(next < w[0].kl_beta);
    }
    assert!(
        up > 0 && down > 0,
        "both branches ran: {up} up, {down} down"
    );
    let last = logs.last().unwrap();
    assert_eq!(
        agent.state().kl_beta,
        rule(last.kl_beta, last.kl, config.kl_target),
        "the state carries the next update's β"
    );

    let clipped = PpoConfig {
        objective: PolicyObjective::Clipped,
        ..config
    };
    let mut agent = Ppo::new(&clipped).unwrap();
    agent.update().unwrap();
    let log = &agent.logs()[0];
    assert!(log.kl_beta.is_nan(), "the clipped objective has no β");
    assert!(log.kl.is_finite() && log.kl > 0.0, "kl = {}", log.kl);
}

#[test]
fn the_objective_is_a_named_choice_defaulting_to_clipped() {
    assert_eq!(PpoConfig::default().objective, PolicyObjective::Clipped);
    assert_eq!(PpoConfig::pendulum().objective, PolicyObjective::Clipped);
    for o in PolicyObjective::ALL {
        assert_eq!(o.to_string().parse::<PolicyObjective>().unwrap(), o);
    }
    assert_eq!(
        "adaptive_kl".parse::<PolicyObjective>().unwrap(),
        PolicyObjective::AdaptiveKl
    );
    let err = "kl".parse::<PolicyObjective>().unwrap_err().to_string();
    assert!(
        err.contains("objective") && err.contains("clipped, adaptive-kl"),
        "{err}"
    );
    // A configuration saved before the objective existed reads back as the clipped one.
    let mut json = serde_json::to_value(PpoConfig::pendulum()).unwrap();
    for key in ["objective", "kl_target", "kl_beta0"] {
        json.as_object_mut().unwrap().remove(key).unwrap();
    }
    let read: PpoConfig = serde_json::from_value(json).unwrap();
    assert_eq!(read, PpoConfig::pendulum());
}

#[test]
fn a_bad_target_or_beta_is_refused_naming_the_field() {
    for (config, field) in [
        (
            PpoConfig {
                kl_target: 0.0,
                ..PpoConfig::default()
            },
            "kl_target",
        ),
        (
            PpoConfig {
                kl_target: f64::NAN,
                ..PpoConfig::default()
            },
            "kl_target",
        ),
        (
            PpoConfig {
                kl_beta0: -1.0,
                ..PpoConfig::default()
            },
            "kl_beta0",
        ),
        (
            PpoConfig {
                kl_beta0: f64::INFINITY,
                ..PpoConfig::default()
            },
            "kl_beta0",
        ),
    ] {
        let err = Ppo::new(&config).err().expect("refused").to_string();
        assert!(err.contains(field) && !err.contains('\n'), "{err}");
    }
}
