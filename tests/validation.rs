//! Bad input, everywhere it enters, gets a clear error: one line that names the field, the value
//! and what is allowed — never a panic. Each case below is a distinct bad input; the test counts
//! them and requires at least 50.

mod common;

use common::{rlbook, stderr};
use nalgebra::DVector;
use rand::SeedableRng;
use rand_xoshiro::Xoshiro256PlusPlus;
use rlbook::env::tabular::FiniteMdp;
use rlbook::env::{make, Action, TimeLimit, VecEnv};
use rlbook::error::{Error, Result};
use rlbook::nn::{Activation, Mlp};
use rlbook::optim::{Adam, Sgd};
use rlbook::pg::reinforce::{Reinforce, ReinforceConfig};
use rlbook::plot::Curve;

/// Asserts that `r` is an error whose one-line message contains `needle`.
fn assert_clear<T>(label: &str, r: Result<T>, needle: &str) {
    let err = match r {
        Ok(_) => panic!("{label}: accepted"),
        Err(e) => e,
    };
    let msg = err.to_string();
    assert!(
        !msg.is_empty() && msg.lines().count() == 1,
        "{label}: {msg:?}"
    );
    assert!(
        msg.contains(needle),
        "{label}: {msg:?} should contain {needle:?}"
    );
    if let Error::Invalid { field, allowed, .. } = &err {
        assert!(!field.is_empty() && !allowed.is_empty(), "{label}: {msg}");
    }
}

fn config_cases() -> Vec<(&'static str, ReinforceConfig, &'static str)> {
    let d = ReinforceConfig::default;
    vec![
        (
            "negative lr",
            ReinforceConfig {
                learning_rate: -1e-3,
                ..d()
            },
            "learning_rate = -0.001: must be a finite number > 0",
        ),
        (
            "zero lr",
            ReinforceConfig {
                learning_rate: 0.0,
                ..d()
            },
            "learning_rate = 0",
        ),
        (
            "NaN lr",
            ReinforceConfig {
                learning_rate: f64::NAN,
                ..d()
            },
            "learning_rate = NaN",
        ),
        (
            "infinite lr",
            ReinforceConfig {
                learning_rate: f64::INFINITY,
                ..d()
            },
            "learning_rate = inf",
        ),
        (
            "zero adam eps",
            ReinforceConfig {
                adam_eps: 0.0,
                ..d()
            },
            "adam_eps = 0",
        ),
        (
            "gamma above 1",
            ReinforceConfig { gamma: 1.5, ..d() },
            "gamma = 1.5: must be in [0, 1]",
        ),
        (
            "negative gamma",
            ReinforceConfig { gamma: -0.1, ..d() },
            "gamma = -0.1",
        ),
        (
            "GAE lambda above 1",
            ReinforceConfig {
                gae_lambda: Some(1.2),
                ..rlbook::presets::trpo("cartpole")
            },
            "gae_lambda = 1.2: must be in [0, 1]",
        ),
        (
            "GAE lambda without advantages",
            ReinforceConfig {
                gae_lambda: Some(0.9),
                ..d()
            },
            "gae_lambda = 0.9: only applies to the advantage estimator",
        ),
        (
            "NaN gamma",
            ReinforceConfig {
                gamma: f64::NAN,
                ..d()
            },
            "gamma = NaN",
        ),
        (
            "zero batch",
            ReinforceConfig {
                episodes_per_batch: 0,
                ..d()
            },
            "episodes_per_batch = 0: must be at least 1",
        ),
        (
            "zero iterations",
            ReinforceConfig {
                iterations: 0,
                ..d()
            },
            "iterations = 0",
        ),
        (
            "zero step budget",
            ReinforceConfig {
                max_env_steps: Some(0),
                ..d()
            },
            "steps = 0",
        ),
        (
            "zero-width layer",
            ReinforceConfig {
                hidden: vec![0],
                ..d()
            },
            "hidden[0] = 0",
        ),
        (
            "zero-width second layer",
            ReinforceConfig {
                hidden: vec![32, 0],
                ..d()
            },
            "hidden[1] = 0",
        ),
        (
            "unknown env",
            ReinforceConfig {
                env: "mountaincar".into(),
                ..d()
            },
            "env = mountaincar: must be one of",
        ),
        (
            "empty env name",
            ReinforceConfig {
                env: String::new(),
                ..d()
            },
            "env = : must be one of",
        ),
    ]
}

fn action_cases() -> Vec<(&'static str, &'static str, Action, &'static str)> {
    vec![
        (
            "cartpole index 2",
            "cartpole",
            Action::Discrete(2),
            "action = 2: must be in 0..2",
        ),
        (
            "cartpole huge index",
            "cartpole",
            Action::Discrete(usize::MAX),
            "must be in 0..2",
        ),
        (
            "cartpole vector",
            "cartpole",
            Action::Continuous(vec![0.5]),
            "must be an integer in 0..2",
        ),
        (
            "acrobot index 3",
            "acrobot",
            Action::Discrete(3),
            "action = 3: must be in 0..3",
        ),
        (
            "acrobot vector",
            "acrobot",
            Action::Continuous(vec![1.0, 0.0]),
            "must be an integer in 0..3",
        ),
        (
            "pendulum NaN torque",
            "pendulum",
            Action::Continuous(vec![f64::NAN]),
            "action[0] = NaN: must be finite",
        ),
        (
            "pendulum +inf torque",
            "pendulum",
            Action::Continuous(vec![f64::INFINITY]),
            "action[0] = inf",
        ),
        (
            "pendulum -inf torque",
            "pendulum",
            Action::Continuous(vec![f64::NEG_INFINITY]),
            "action[0] = -inf",
        ),
        (
            "pendulum empty action",
            "pendulum",
            Action::Continuous(vec![]),
            "must have 1 entries",
        ),
        (
            "pendulum two torques",
            "pendulum",
            Action::Continuous(vec![0.0, 0.0]),
            "must have 1 entries",
        ),
        (
            "pendulum index",
            "pendulum",
            Action::Discrete(0),
            "must be a vector of 1 numbers",
        ),
    ]
}

fn mdp_json_cases() -> Vec<(&'static str, String, &'static str)> {
    let valid = r#"{"name": "t", "n_states": 2, "n_actions": 1, "gamma": 0.9, "initial": [1.0, 0.0],
        "transitions": [[[0.5, 0.5]], [[0.0, 1.0]]], "rewards": [[1.0], [0.0]]}"#;
    assert!(FiniteMdp::from_json_str(valid).is_ok());
    vec![
        ("mdp: not JSON", "transitions please".into(), "mdp"),
        ("mdp: truncated", valid[..valid.len() / 2].into(), "EOF"),
        ("mdp: gamma 1.5", valid.replace("0.9", "1.5"), "gamma = 1.5"),
        (
            "mdp: row sums to 0.9",
            valid.replace("[0.5, 0.5]", "[0.5, 0.4]"),
            "transitions[0][0]",
        ),
        (
            "mdp: negative probability",
            valid.replace("[0.0, 1.0]]", "[-0.5, 1.5]]"),
            "transitions[1][0]",
        ),
        (
            "mdp: initial wrong length",
            valid.replace("[1.0, 0.0]", "[1.0]"),
            "initial",
        ),
        (
            "mdp: rewards wrong shape",
            valid.replace("[[1.0], [0.0]]", "[[1.0]]"),
            "rewards",
        ),
        (
            "mdp: zero states",
            valid.replace("\"n_states\": 2", "\"n_states\": 0"),
            "n_states",
        ),
        (
            "mdp: missing field",
            valid.replace("\"gamma\": 0.9,", ""),
            "gamma",
        ),
        (
            "mdp: string for a number",
            valid.replace("0.9", "\"high\""),
            "mdp: gamma: invalid type: string \"high\", expected f64 at line 1 column",
        ),
    ]
}

fn cli_cases(dir: &str) -> Vec<(Vec<String>, &'static str)> {
    let v = |a: &[&str]| a.iter().map(|s| s.to_string()).collect::<Vec<_>>();
    let missing = format!("{dir}/no-such-run");
    vec![
        (
            v(&["train", "reinforce", "--lr", "-1"]),
            "learning_rate = -1",
        ),
        (v(&["train", "reinforce", "--gamma", "2"]), "gamma = 2"),
        (
            v(&["train", "reinforce", "--episodes", "0"]),
            "episodes_per_batch = 0",
        ),
        (
            v(&["train", "reinforce", "--env", "lunar"]),
            "invalid value 'lunar' for '--env <ENV>' [possible values: cartpole,",
        ),
        (
            v(&["train", "reinforce", "--checkpoint-every", "0"]),
            "checkpoint_every = 0",
        ),
        (v(&["train", "reinforce", "--steps", "0"]), "steps = 0"),
        (
            v(&["train", "reinforce", "--resume", &missing]),
            "No such file",
        ),
        (
            v(&["train", "reinforce", "--resume", dir, "--seed", "3"]),
            "--seed = given with --resume",
        ),
        (v(&["eval", &missing]), "No such file"),
        (v(&["eval", dir, "--episodes", "0"]), "episodes = 0"),
        (
            v(&["eval", dir, "--render", "out.png"]),
            "must be a .gif path",
        ),
        (v(&["plot", &missing]), "No such file"),
        (
            v(&["plot", dir, "--metric", "happiness"]),
            "metric = happiness: must be one of",
        ),
        (v(&["plot"]), "required"),
        (
            v(&[
                "replay",
                "--env",
                "acrobot",
                "--state",
                "[0,0,0,0]",
                "--actions",
                "[3]",
            ]),
            "actions[0] = 3",
        ),
        (
            v(&[
                "replay",
                "--env",
                "acrobot",
                "--state",
                "[0,0,\"a\",0]",
                "--actions",
                "[1]",
            ]),
            "--state",
        ),
        (
            v(&[
                "replay",
                "--env",
                "pendulum",
                "--state",
                "[0, 1e999]",
                "--actions",
                "[1]",
            ]),
            "--state",
        ),
        (v(&["figures", "nope"]), "figure = nope"),
        (
            v(&["train", "ppo", "--gae-lambda", "1.5"]),
            "gae_lambda = 1.5",
        ),
        (
            v(&["train", "trpo", "--gae-lambda", "-0.5"]),
            "gae_lambda = -0.5",
        ),
        (v(&["train", "dyna-q", "--epsilon", "2"]), "epsilon = 2"),
        (
            v(&["train", "dyna-q", "--lr", "0"]),
            "alpha = 0: must be in (0, 1]",
        ),
        (
            v(&["train", "dyna-q", "--model", "gp"]),
            "invalid value 'gp' for '--model <MODEL>' [possible values: mle, last-seen]",
        ),
        (v(&["train", "dyna-q", "--kappa", "-1"]), "kappa = -1"),
        (v(&["train", "dyna-q", "--episodes", "0"]), "episodes = 0"),
        (
            v(&["train", "dyna-q", "--env", "cartpole"]),
            "needs discrete observations and actions",
        ),
        (
            v(&["train", "dyna-q", "--hidden", "4"]),
            "unexpected argument '--hidden'",
        ),
        (
            v(&["train", "dyna-q", "--resume", dir]),
            "unexpected argument '--resume'",
        ),
        (
            v(&["train", "reinforce", "--planning-steps", "5"]),
            "unexpected argument '--planning-steps'",
        ),
        (
            v(&["train", "dyna-q", "--env", "maze"]),
            "invalid value 'maze' for '--env <ENV>'",
        ),
    ]
}

#[test]
fn at_least_fifty_bad_inputs_get_clear_errors() {
    let mut count = 0;

    for (label, config, needle) in config_cases() {
        assert_clear(label, Reinforce::new(&config).map(|_| ()), needle);
        count += 1;
    }

    for (label, env, action, needle) in action_cases() {
        let mut e = make(env).unwrap();
        e.reset(Some(0));
        assert_clear(label, e.step(&action), needle);
        count += 1;
    }

    let mut cartpole = make("cartpole").unwrap();
    assert_clear(
        "state too short",
        cartpole.set_state(&[0.0, 0.0]),
        "state = [0.0, 0.0]: must have 4 entries",
    );
    assert_clear(
        "state NaN",
        cartpole.set_state(&[0.0, f64::NAN, 0.0, 0.0]),
        "state[1] = NaN: must be finite",
    );
    assert_clear(
        "step before reset",
        make("acrobot").unwrap().step(&Action::Discrete(0)),
        "reset",
    );
    count += 3;

    let mut rng = Xoshiro256PlusPlus::seed_from_u64(0);
    assert_clear("adam negative lr", Adam::new(3, -1.0, 1e-8), "lr = -1");
    assert_clear("adam zero eps", Adam::new(3, 1e-3, 0.0), "adam_eps = 0");
    assert_clear("sgd NaN lr", Sgd::new(f64::NAN), "lr = NaN");
    assert_clear(
        "mlp one size",
        Mlp::new(&[4], Activation::Tanh, Activation::Identity, 1.0, &mut rng),
        "layer sizes",
    );
    assert_clear(
        "mlp zero layer",
        Mlp::new(
            &[4, 0, 2],
            Activation::Tanh,
            Activation::Identity,
            1.0,
            &mut rng,
        ),
        "layer sizes[1] = 0",
    );
    let mut net = Mlp::new(
        &[2, 3, 1],
        Activation::Tanh,
        Activation::Identity,
        1.0,
        &mut rng,
    )
    .unwrap();
    assert_clear(
        "wrong parameter count",
        net.set_params(&DVector::zeros(5)),
        "params.len() = 5",
    );
    assert_clear(
        "time limit 0",
        TimeLimit::new(rlbook::env::classic::Pendulum::new(), 0).map(|_| ()),
        "max_episode_steps = 0",
    );
    assert_clear(
        "zero vector envs",
        VecEnv::new(|| make("cartpole"), 0, 0).map(|_| ()),
        "num_envs = 0",
    );
    let mut venv = VecEnv::new(|| make("cartpole"), 2, 0).unwrap();
    assert_clear(
        "vector env action count",
        venv.step(&[Action::Discrete(0)]),
        "actions.len() = 1",
    );
    assert_clear(
        "curve shape",
        Curve::new("c", vec![0.0], vec![vec![]]),
        "runs[0].len() = 0",
    );
    count += 10;

    for (label, text, needle) in mdp_json_cases() {
        assert_clear(label, FiniteMdp::from_json_str(&text), needle);
        count += 1;
    }

    // A real run to point eval and plot at.
    let dir = common::TempDir::new("validation");
    let dir_s = dir.arg().to_string();
    assert!(
        rlbook(&["train", "reinforce", "--iters", "2", "--out", &dir_s])
            .status
            .success()
    );
    for (args, needle) in cli_cases(&dir_s) {
        let refs: Vec<&str> = args.iter().map(String::as_str).collect();
        let o = rlbook(&refs);
        let err = stderr(&o);
        assert!(!o.status.success(), "{args:?} should fail");
        assert!(!err.contains("panicked"), "{args:?} panicked: {err}");
        assert_eq!(err.trim_end().lines().count(), 1, "{args:?}: {err:?}");
        assert!(
            err.contains(needle),
            "{args:?}: {err:?} should contain {needle:?}"
        );
        count += 1;
    }

    println!("{count} bad inputs, each rejected with a one-line error");
    assert!(count >= 50, "only {count} cases");
}
