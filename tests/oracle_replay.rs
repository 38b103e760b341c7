//! The classic-control envs against gymnasium 1.4 recordings (`tests/data/oracle`), plus the
//! env contract: seeding, spaces, invalid actions, stepping after the end.
//!
//! Run with `cargo test --test oracle_replay -- --nocapture` to see the deviations.

use std::path::{Path, PathBuf};

use rlbook::env::classic::{Acrobot, CartPole, Pendulum};
use rlbook::env::make;
use rlbook::env::{Action, Env};
use rlbook::oracle::{parse_actions, replay};
use serde_json::Value;

const TOL: f64 = 1e-9;

fn oracle_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/oracle")
}

fn oracle_files() -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(oracle_dir())
        .expect("tests/data/oracle exists")
        .map(|e| e.expect("readable entry").path())
        .filter(|p| p.extension().is_some_and(|x| x == "json"))
        .collect();
    files.sort();
    files
}

fn floats(v: &Value) -> Vec<f64> {
    v.as_array()
        .expect("array")
        .iter()
        .map(|x| x.as_f64().expect("number"))
        .collect()
}

fn max_abs_dev(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len(), "length mismatch");
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

#[derive(Debug, Default)]
struct Deviation {
    state: f64,
    obs: f64,
    reward: f64,
}

fn check_file(path: &Path) -> Deviation {
    let name = path.file_name().unwrap().to_string_lossy().to_string();
    let text = std::fs::read_to_string(path).expect("readable oracle file");
    let doc: Value = serde_json::from_str(&text).expect("oracle JSON");
    let env_id = doc["env_id"].as_str().expect("env_id");
    let initial_state = floats(&doc["initial_state"]);
    let env = make(env_id).expect("known env id");
    assert_eq!(
        env.max_episode_steps(),
        doc["max_episode_steps"].as_u64().map(|m| m as usize),
        "{name}: time limit"
    );
    let actions = parse_actions(&doc["actions"].to_string(), &env.action_space())
        .expect("oracle actions parse");
    let rows = replay(env_id, &initial_state, &actions).expect("replay succeeds");
    let steps = doc["steps"].as_array().expect("steps");
    assert_eq!(rows.len(), steps.len(), "{name}: number of steps");

    // The observation of the initial state, as the recording reports it.
    let mut probe = make(env_id).unwrap();
    probe.reset(Some(0));
    probe.set_state(&initial_state).unwrap();
    let mut obs0 = vec![0.0; probe.observation_space().dim()];
    probe.observe(&mut obs0);
    let mut dev = Deviation {
        obs: max_abs_dev(&obs0, &floats(&doc["initial_obs"])),
        ..Deviation::default()
    };
    assert!(dev.obs <= TOL, "{name}: initial obs off by {:e}", dev.obs);

    for (row, step) in rows.iter().zip(steps) {
        let t = row.t;
        assert_eq!(t as u64, step["t"].as_u64().unwrap(), "{name}: t");
        let ctx = format!("{name} t={t}");
        assert_eq!(
            row.episode_step as u64,
            step["episode_step"].as_u64().unwrap(),
            "{ctx}: episode_step"
        );
        // The row echoes the action in the oracle's own encoding.
        let echoed = serde_json::to_value(row).unwrap();
        assert_eq!(echoed["action"], step["action"], "{ctx}: action");
        for flag in ["terminated", "truncated", "reset_after"] {
            assert_eq!(echoed[flag], step[flag], "{ctx}: {flag}");
        }
        let d_state = max_abs_dev(&row.state, &floats(&step["state"]));
        let d_obs = max_abs_dev(&row.obs, &floats(&step["obs"]));
        let d_reward = (row.reward - step["reward"].as_f64().unwrap()).abs();
        assert!(
            d_state <= TOL,
            "{ctx}: state {:?} vs {}: off by {d_state:e}",
            row.state,
            step["state"]
        );
        assert!(
            d_obs <= TOL,
            "{ctx}: obs {:?} vs {}: off by {d_obs:e}",
            row.obs,
            step["obs"]
        );
        assert!(
            d_reward <= TOL,
            "{ctx}: reward {} vs {}: off by {d_reward:e}",
            row.reward,
            step["reward"]
        );
        dev.state = dev.state.max(d_state);
        dev.obs = dev.obs.max(d_obs);
        dev.reward = dev.reward.max(d_reward);
    }
    // The recordings carry their own summary counts; the replay must agree with them too.
    let count = |flag: &str| {
        rows.iter()
            .filter(|r| serde_json::to_value(r).unwrap()[flag] == true)
            .count()
    };
    assert_eq!(
        count("terminated") as u64,
        doc["n_terminated"].as_u64().unwrap(),
        "{name}"
    );
    assert_eq!(
        count("truncated") as u64,
        doc["n_truncated"].as_u64().unwrap(),
        "{name}"
    );
    println!(
        "{name:<26} {env_id:<12} steps {:>3}  max |Δstate| {:.3e}  max |Δobs| {:.3e}  max |Δreward| {:.3e}",
        rows.len(),
        dev.state,
        dev.obs,
        dev.reward
    );
    dev
}

#[test]
fn replays_match_gymnasium_oracles() {
    let files = oracle_files();
    assert!(
        files.len() >= 5,
        "expected the five oracle files, found {files:?}"
    );
    let mut worst = Deviation::default();
    for f in &files {
        let d = check_file(f);
        worst.state = worst.state.max(d.state);
        worst.obs = worst.obs.max(d.obs);
        worst.reward = worst.reward.max(d.reward);
    }
    println!(
        "worst over all files: state {:.3e}, obs {:.3e}, reward {:.3e}",
        worst.state, worst.obs, worst.reward
    );
    assert!(worst.state <= TOL && worst.obs <= TOL && worst.reward <= TOL);
}

fn all_envs() -> Vec<Box<dyn Env>> {
    vec![
        Box::new(CartPole::new()),
        Box::new(Pendulum::new()),
        Box::new(Acrobot::new()),
    ]
}

fn valid_action(env: &dyn Env) -> Action {
    match env.id() {
        "Pendulum-v1" => Action::Continuous(vec![0.5]),
        _ => Action::Discrete(1),
    }
}

#[test]
fn same_seed_same_reset() {
    for mut env in all_envs() {
        let a = env.reset(Some(7));
        let later = env.reset(None);
        let b = env.reset(Some(7));
        assert_eq!(a, b, "{}: reset(Some(7)) twice", env.id());
        assert_ne!(a, later, "{}: reset(None) continues the stream", env.id());
        let c = env.reset(Some(8));
        assert_ne!(a, c, "{}: different seeds", env.id());
        // A fresh env with the same seed agrees too.
        let mut fresh = make(env.id()).unwrap();
        assert_eq!(fresh.reset(Some(7)), a, "{}: fresh env", env.id());
    }
}

#[test]
fn reset_observations_lie_in_the_observation_space() {
    for mut env in all_envs() {
        let space = env.observation_space();
        for seed in 0..200 {
            let obs = env.reset(Some(seed));
            assert!(
                space.contains(&obs),
                "{}: {obs:?} not in {}",
                env.id(),
                space.describe()
            );
            // And a few random steps stay inside.
            for _ in 0..5 {
                let step = env.step(&valid_action(env.as_ref())).unwrap();
                assert!(space.contains(&step.obs), "{}: {:?}", env.id(), step.obs);
                if step.terminated {
                    break;
                }
            }
        }
    }
}

#[test]
fn reset_distributions_are_gymnasiums() {
    let mut cp = CartPole::new();
    let mut pd = Pendulum::new();
    let mut ac = Acrobot::new();
    for seed in 0..500 {
        cp.reset(Some(seed));
        assert!(cp.state().iter().all(|x| (-0.05..0.05).contains(x)));
        pd.reset(Some(seed));
        let s = pd.state();
        assert!((-std::f64::consts::PI..std::f64::consts::PI).contains(&s[0]));
        assert!((-1.0..1.0).contains(&s[1]));
        ac.reset(Some(seed));
        for x in ac.state() {
            assert!((-0.1..=0.1).contains(&x));
            assert_eq!(x, x as f32 as f64, "acrobot reset state is float32");
        }
    }
}

#[test]
fn invalid_actions_are_errors_not_panics() {
    let mut cp = CartPole::new();
    cp.reset(Some(0));
    let err = cp.step(&Action::Discrete(2)).unwrap_err().to_string();
    assert_eq!(err, "action = 2: must be in 0..2");
    assert!(cp.step(&Action::Continuous(vec![1.0])).is_err());

    let mut ac = Acrobot::new();
    ac.reset(Some(0));
    assert!(ac.step(&Action::Discrete(3)).is_err());
    assert!(ac.step(&Action::Continuous(vec![0.0])).is_err());
    assert!(ac.step(&Action::Discrete(2)).is_ok());

    let mut pd = Pendulum::new();
    pd.reset(Some(0));
    for bad in [
        Action::Continuous(vec![f64::NAN]),
        Action::Continuous(vec![f64::INFINITY]),
        Action::Continuous(vec![]),
        Action::Continuous(vec![0.0, 1.0]),
        Action::Discrete(0),
    ] {
        assert!(pd.step(&bad).is_err(), "{bad:?} accepted");
    }
    // Out-of-range torques are clipped, like gymnasium: 5 acts as 2.
    let mut a = Pendulum::new();
    let mut b = Pendulum::new();
    a.set_state(&[1.0, 0.5]).unwrap();
    b.set_state(&[1.0, 0.5]).unwrap();
    let sa = a.step(&Action::Continuous(vec![5.0])).unwrap();
    let sb = b.step(&Action::Continuous(vec![2.0])).unwrap();
    assert_eq!(sa, sb);
    // An invalid action leaves the env usable.
    assert!(pd.step(&Action::Continuous(vec![0.0])).is_ok());
}

#[test]
fn stepping_before_reset_or_after_termination_errors() {
    for mut env in all_envs() {
        let a = valid_action(env.as_ref());
        assert!(env.step(&a).is_err(), "{}: step before reset", env.id());
    }
    // CartPole: push right until the pole falls, then one more step.
    let mut cp = CartPole::new();
    cp.reset(Some(0));
    let mut terminated = false;
    for _ in 0..500 {
        if cp.step(&Action::Discrete(1)).unwrap().terminated {
            terminated = true;
            break;
        }
    }
    assert!(terminated);
    let err = cp.step(&Action::Discrete(1)).unwrap_err().to_string();
    assert!(
        err.contains("CartPole-v1") && err.contains("reset"),
        "{err}"
    );
    cp.reset(None);
    assert!(cp.step(&Action::Discrete(0)).is_ok());

    // Acrobot: a state just short of the line terminates on the next step.
    let mut ac = Acrobot::new();
    ac.set_state(&[std::f64::consts::PI, 0.0, 0.0, 0.0])
        .unwrap();
    assert!(ac.step(&Action::Discrete(1)).unwrap().terminated);
    assert!(ac.step(&Action::Discrete(1)).is_err());

    // Through the time limit: truncation also ends the episode.
    let mut pd = make("pendulum").unwrap();
    pd.reset(Some(0));
    for i in 1..=200 {
        let s = pd.step(&Action::Continuous(vec![0.0])).unwrap();
        assert_eq!(s.truncated, i == 200);
        assert!(!s.terminated);
    }
    assert!(pd.step(&Action::Continuous(vec![0.0])).is_err());
}

#[test]
fn set_state_validates() {
    let mut cp = CartPole::new();
    let err = cp.set_state(&[0.0; 3]).unwrap_err().to_string();
    assert!(
        err.starts_with("state = [0.0, 0.0, 0.0]: must have 4 entries"),
        "{err}"
    );
    let err = cp
        .set_state(&[0.0, f64::NAN, 0.0, 0.0])
        .unwrap_err()
        .to_string();
    assert_eq!(err, "state[1] = NaN: must be finite");
    assert!(Pendulum::new().set_state(&[0.0; 4]).is_err());
    assert!(Acrobot::new()
        .set_state(&[0.0, 0.0, f64::INFINITY, 0.0])
        .is_err());
    cp.set_state(&[0.1, 0.2, 0.03, 0.4]).unwrap();
    assert_eq!(cp.state(), vec![0.1, 0.2, 0.03, 0.4]);
}

#[test]
fn spaces_and_limits() {
    let ids: Vec<_> = ["cartpole", "pendulum", "acrobot"]
        .iter()
        .map(|n| {
            let env = make(n).unwrap();
            (
                env.id().to_string(),
                env.max_episode_steps(),
                env.action_space().describe(),
            )
        })
        .collect();
    assert_eq!(
        ids,
        vec![
            ("CartPole-v1".into(), Some(500), "Discrete(2)".into()),
            (
                "Pendulum-v1".into(),
                Some(200),
                "Box(low=[-2.0000], high=[2.0000])".into()
            ),
            ("Acrobot-v1".into(), Some(500), "Discrete(3)".into()),
        ]
    );
    assert_eq!(CartPole::new().max_episode_steps(), Some(500));
    assert_eq!(Pendulum::new().max_episode_steps(), Some(200));
    assert_eq!(Acrobot::new().max_episode_steps(), Some(500));
    let err = make("mountaincar").err().unwrap().to_string();
    // The list grows with every chapter's envs; the classic ones come first.
    assert!(
        err.starts_with("env = mountaincar: must be one of cartpole, pendulum, acrobot, "),
        "{err}"
    );
}

#[test]
fn parse_actions_reports_the_index() {
    let d2 = CartPole::new().action_space();
    assert_eq!(
        parse_actions("[0, 1, 1]", &d2).unwrap(),
        vec![
            Action::Discrete(0),
            Action::Discrete(1),
            Action::Discrete(1)
        ]
    );
    let err = parse_actions("[0, 1, 1, 2.5]", &d2)
        .unwrap_err()
        .to_string();
    assert_eq!(err, "actions[3] = 2.5: must be an integer in 0..2");
    let err = parse_actions("[0, 2]", &d2).unwrap_err().to_string();
    assert_eq!(err, "actions[1] = 2: must be an integer in 0..2");
    let err = parse_actions("[-1]", &d2).unwrap_err().to_string();
    assert_eq!(err, "actions[0] = -1: must be an integer in 0..2");
    assert!(parse_actions("[0, 1", &d2)
        .unwrap_err()
        .to_string()
        .starts_with("actions: "));
    assert!(parse_actions("{\"a\": 1}", &d2).is_err());

    let bx = Pendulum::new().action_space();
    assert_eq!(
        parse_actions("[0.5, [-3.0], 2]", &bx).unwrap(),
        vec![
            Action::Continuous(vec![0.5]),
            Action::Continuous(vec![-3.0]),
            Action::Continuous(vec![2.0])
        ]
    );
    let err = parse_actions("[0.5, [1, 2]]", &bx).unwrap_err().to_string();
    assert_eq!(
        err,
        "actions[1] = [1,2]: must be a number or an array of 1 number"
    );
    assert!(parse_actions("[\"x\"]", &bx).is_err());
}

#[test]
fn replay_rejects_bad_input_with_the_index() {
    let err = replay(
        "cartpole",
        &[0.0; 4],
        &[Action::Discrete(0), Action::Discrete(5)],
    )
    .unwrap_err()
    .to_string();
    assert_eq!(err, "actions[1] = 5: must be in 0..2");
    assert!(replay("cartpole", &[0.0; 3], &[]).is_err());
    assert!(replay("nope", &[0.0; 4], &[]).is_err());
}

#[test]
fn classic_envs_pass_the_env_checker() {
    for name in ["cartpole", "pendulum", "acrobot"] {
        let mut env = make(name).unwrap();
        rlbook::env::check_env(env.as_mut(), 2000).unwrap();
    }
}
