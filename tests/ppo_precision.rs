//! PPO with its networks in single precision (`PpoConfig::precision`): a minibatch's loss and
//! gradient through the `f32` copies of the actor and the critic agree with the `f64` ones to
//! single precision, for both heads and both objectives; `f64` stays the default, and a
//! configuration saved before the field existed reads back as `f64`. (That an `f32` run resumes
//! bitwise is in `tests/resume_ppo.rs`, that it does not depend on the thread count in
//! `tests/checkpoint.rs`.)

use common::minibatch::Setting;
use rlbook::nn::{Mlp, Precision};
use rlbook::pg::ppo::{
    clipped_loss_and_grad, minibatch_loss_and_grad, minibatch_loss_and_grad_on,
    value_loss_and_grad, PpoConfig, SampleLosses,
};

mod common;

/// CartPole-sized networks (4 inputs, 64-64 tanh, 2 actions or 1 action dimension), the policy
/// moved by up to ±0.05 per parameter.
const CARTPOLE_SIZED: Setting = Setting {
    obs_dim: 4,
    hidden: &[64, 64],
    categories: 2,
    act_dim: 1,
    obs_range: 2.0,
    move_by: 0.05,
};

/// The largest entry of `a − b` against the largest entry of `a`.
fn relative_gap(a: &[f64], b: &[f64]) -> f64 {
    let scale = a.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let gap = a
        .iter()
        .zip(b)
        .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
    gap / scale
}

fn check(gaussian: bool, kl_beta: Option<f64>) {
    let (policy, value, buf) = CARTPOLE_SIZED.draw(gaussian, 128, 3);
    let config = PpoConfig::default();
    let mb: Vec<usize> = (0..128).collect();
    let losses = SampleLosses {
        policy: clipped_loss_and_grad,
        value: value_loss_and_grad,
        kl_beta,
    };
    let (g64, s64) = minibatch_loss_and_grad(&policy, &value, &buf, &mb, &config, losses);
    let (actor, critic): (Mlp<f32>, Mlp<f32>) = (policy.net.cast(), value.net.cast());
    let (g32, s32) =
        minibatch_loss_and_grad_on(&policy, (&actor, &critic), &buf, &mb, &config, losses);
    // Parameters and inputs rounded to f32 (relative 6e-8 each) and 64- to 128-term sums in
    // f32: the gradient agrees to a few f32 roundings of its largest entry (1.9e-7 to 2.9e-7
    // in these four cases); the bound leaves a factor of 25 for other machines' kernels.
    let gap = relative_gap(g64.as_slice(), g32.as_slice());
    assert!(gap < 1e-5, "gradient: relative gap {gap:e}");
    assert!(gap > 0.0, "the f32 path must actually compute in f32");
    for (a, b, what) in [
        (&s64.policy_loss, &s32.policy_loss, "policy loss"),
        (&s64.value_loss, &s32.value_loss, "value loss"),
        (&s64.entropy, &s32.entropy, "entropy"),
    ] {
        let gap = relative_gap(a, b);
        assert!(gap < 1e-4, "{what}: relative gap {gap:e}");
    }
    assert_eq!(s64.clipped, s32.clipped, "the same samples clipped");
}

#[test]
fn a_categorical_minibatch_in_f32_agrees_with_f64() {
    check(false, None);
}

#[test]
fn a_gaussian_minibatch_in_f32_agrees_with_f64() {
    check(true, None);
}

#[test]
fn the_kl_penalized_minibatch_in_f32_agrees_with_f64() {
    check(false, Some(0.5));
    check(true, Some(0.5));
}

#[test]
fn f64_is_the_default_and_old_configurations_read_as_f64() {
    assert_eq!(PpoConfig::default().precision, Precision::F64);
    assert_eq!(PpoConfig::pendulum().precision, Precision::F64);
    let mut json = serde_json::to_value(PpoConfig {
        precision: Precision::F32,
        ..PpoConfig::default()
    })
    .unwrap();
    assert_eq!(json["precision"], "f32");
    json.as_object_mut().unwrap().remove("precision");
    let old: PpoConfig = serde_json::from_value(json).unwrap();
    assert_eq!(old.precision, Precision::F64);
    let err = "f16".parse::<Precision>().unwrap_err().to_string();
    assert!(
        err.contains("precision") && err.contains("f64, f32"),
        "{err}"
    );
    assert_eq!("f32".parse::<Precision>().unwrap(), Precision::F32);
}
