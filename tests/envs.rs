//! The env layer's contract: the checker on every env, TimeLimit, episode statistics, and the
//! vectorized env (auto-reset, per-copy seeding, parallel stepping bitwise equal to sequential).

use rand::SeedableRng;
use rand_xoshiro::Xoshiro256PlusPlus;
use rlbook::env::checker::random_action;
use rlbook::env::tabular::FiniteMdp;
use rlbook::env::{check_env, make, Action, EpisodeStats, TimeLimit, VecEnv, ENV_NAMES};

#[test]
fn every_registered_env_passes_the_checker() {
    for (name, id) in ENV_NAMES {
        let mut env = make(name).unwrap();
        assert_eq!(env.id(), *id);
        check_env(env.as_mut(), 3000).unwrap_or_else(|e| panic!("{name}: {e}"));
        // The registry id works as well as the short name.
        assert!(make(id).is_ok());
    }
}

#[test]
fn finite_mdps_pass_the_checker() {
    let mdp = FiniteMdp::random(5, 3, 0.9, 4).unwrap();
    let mut env = TimeLimit::new(mdp, 50).unwrap();
    check_env(&mut env, 500).unwrap();
    let chain = FiniteMdp::from_json_file("tests/data/mdp/chain5.json").unwrap();
    let mut env = TimeLimit::new(chain, 100).unwrap();
    check_env(&mut env, 500).unwrap();
}

#[test]
fn time_limit_truncates_and_refuses_further_steps() {
    let mut env = make("pendulum").unwrap();
    env.reset(Some(0));
    for t in 1..=200 {
        let s = env.step(&Action::Continuous(vec![0.0])).unwrap();
        assert_eq!(s.truncated, t == 200, "step {t}");
        assert!(!s.terminated);
    }
    let err = env
        .step(&Action::Continuous(vec![0.0]))
        .unwrap_err()
        .to_string();
    assert!(err.contains("after the episode ended"), "{err}");
    assert!(TimeLimit::new(rlbook::env::classic::CartPole::new(), 0).is_err());
}

#[test]
fn episode_stats_close_episodes() {
    let mut stats = EpisodeStats::default();
    for (r, done) in [(1.0, false), (2.0, true), (5.0, true), (1.0, false)] {
        stats.record(r, done);
    }
    assert_eq!(stats.returns, vec![3.0, 5.0]);
    assert_eq!(stats.lengths, vec![2, 1]);
    assert_eq!(stats.mean_return(), Some(4.0));
}

/// Observations, rewards, terminated and truncated flags after one vectorized step.
type Record = (Vec<f64>, Vec<f64>, Vec<bool>, Vec<bool>);

/// Steps a vectorized env with random actions from a fixed stream and records everything.
fn vec_trace(parallel: bool, name: &str) -> Vec<Record> {
    let mut venv = VecEnv::new(|| make(name), 4, 10).unwrap();
    venv.set_parallel(parallel);
    let space = venv.action_space();
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(1);
    (0..600)
        .map(|_| {
            let actions: Vec<Action> = (0..4).map(|_| random_action(&space, &mut rng)).collect();
            let s = venv.step(&actions).unwrap();
            (venv.obs().to_vec(), s.rewards, s.terminated, s.truncated)
        })
        .collect()
}

#[test]
fn vec_env_parallel_is_bitwise_sequential() {
    for name in ["cartpole", "pendulum", "acrobot"] {
        let a = vec_trace(false, name);
        let b = vec_trace(true, name);
        let bits = |t: &[Record]| {
            t.iter()
                .flat_map(|(o, r, _, _)| o.iter().chain(r).map(|x| x.to_bits()).collect::<Vec<_>>())
                .collect::<Vec<u64>>()
        };
        assert_eq!(bits(&a), bits(&b), "{name}");
        assert!(a.iter().zip(&b).all(|(x, y)| x.2 == y.2 && x.3 == y.3));
    }
}

#[test]
fn vec_env_copies_have_their_own_seeded_streams_and_auto_reset() {
    let venv = VecEnv::new(|| make("cartpole"), 3, 7).unwrap();
    for i in 0..3 {
        let mut single = make("cartpole").unwrap();
        assert_eq!(venv.obs_of(i), single.reset(Some(7 + i as u64)).as_slice());
    }
    assert_ne!(venv.obs_of(0), venv.obs_of(1));

    // Always pushing right ends CartPole episodes quickly: each end reports the final
    // observation (outside the termination bounds) and continues with a fresh one.
    let mut venv = VecEnv::new(|| make("cartpole"), 2, 0).unwrap();
    let mut ends = 0;
    for _ in 0..100 {
        let s = venv
            .step(&[Action::Discrete(1), Action::Discrete(1)])
            .unwrap();
        for i in 0..2 {
            if s.terminated[i] {
                ends += 1;
                let last = s.final_obs[i].as_ref().expect("final observation kept");
                assert!(last[2].abs() > 0.2 || last[0].abs() > 2.4);
                assert!(venv.obs_of(i).iter().all(|x| x.abs() <= 0.05));
            } else {
                assert!(s.final_obs[i].is_none());
            }
        }
    }
    assert!(ends >= 4);
    let err = venv.step(&[Action::Discrete(1)]).unwrap_err().to_string();
    assert_eq!(err, "actions.len() = 1: must equal num_envs = 2");
}
