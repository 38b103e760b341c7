//! The env layer's contract: the checker on every env, the wrappers (time limit, reward shift,
//! episode statistics, NaN guard), the
//! vectorized env (auto-reset, per-copy seeding, parallel stepping bitwise equal to sequential),
//! and snapshots (a restored env, alone or vectorized, continues bitwise).

mod common;

use common::bits;
use rand::SeedableRng;
use rand_xoshiro::Xoshiro256PlusPlus;
use rlbook::env::checker::random_action;
use rlbook::env::tabular::FiniteMdp;
use rlbook::env::wrappers::Wrapper;
use rlbook::env::{
    check_env, make, Action, Env, NanGuard, RecordEpisodeStatistics, RewardShift, StepOutcome,
    TimeLimit, VecEnv, ENV_NAMES,
};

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
fn env_ids_parse_from_names_and_ids_and_build_their_env() {
    use rlbook::env::EnvId;
    assert_eq!(EnvId::ALL.len(), ENV_NAMES.len());
    for (id, (name, registry)) in EnvId::ALL.into_iter().zip(ENV_NAMES) {
        assert_eq!((id.name(), id.registry_id()), (*name, *registry));
        assert_eq!(id.to_string(), *registry);
        assert_eq!(name.parse::<EnvId>().unwrap(), id);
        assert_eq!(name.to_uppercase().parse::<EnvId>().unwrap(), id);
        assert_eq!(registry.parse::<EnvId>().unwrap(), id);
        assert_eq!(EnvId::from_registry_id(registry), Some(id));
        let env = id.make();
        assert_eq!(env.id(), *registry);
        assert_eq!(env.env_id(), Some(id));
        assert_eq!(id.is_robot(), name.starts_with("robot-"));
        let robot = rlbook::env::robots::robot(id);
        assert_eq!(
            robot.map(|r| r.id().to_string()),
            id.is_robot().then(|| registry.to_string())
        );
    }
    // Registry ids are exact; short names ignore case.
    assert!("cartpole-v1".parse::<EnvId>().is_err());
    let err = "mountaincar".parse::<EnvId>().unwrap_err().to_string();
    assert!(
        err.starts_with("env = mountaincar: must be one of cartpole, pendulum, acrobot,"),
        "{err}"
    );
    assert_eq!(err, make("mountaincar").err().unwrap().to_string());
    let mdp = FiniteMdp::random(3, 2, 0.9, 1).unwrap();
    assert_eq!(mdp.env_id(), None);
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
fn record_episode_statistics_closes_episodes_and_drops_the_one_a_reset_cuts() {
    let mut env = RecordEpisodeStatistics::new(make("cartpole").unwrap());
    env.reset(Some(0));
    assert_eq!(env.mean_return(), None);
    let mut lengths = vec![0];
    for _ in 0..100 {
        let s = env.step(&Action::Discrete(1)).unwrap();
        *lengths.last_mut().unwrap() += 1;
        if s.terminated || s.truncated {
            env.reset(None);
            lengths.push(0);
        }
    }
    lengths.pop();
    env.step(&Action::Discrete(1)).unwrap();
    env.reset(None);
    assert_eq!(env.lengths(), lengths.as_slice());
    // CartPole pays 1 per step.
    let returns: Vec<f64> = lengths.iter().map(|&l| l as f64).collect();
    assert_eq!(env.returns(), returns.as_slice());
    assert_eq!(env.mean_length(), env.mean_return());
    env.clear();
    assert!(env.returns().is_empty() && env.lengths().is_empty());
}

/// CartPole whose observation (or reward) turns non-finite after `healthy` steps: a wrapper that
/// writes only the step it changes.
struct Poisoned {
    inner: Box<dyn Env>,
    healthy: usize,
    steps: usize,
    reward: bool,
}

impl Wrapper for Poisoned {
    type Inner = Box<dyn Env>;
    fn inner(&self) -> &Box<dyn Env> {
        &self.inner
    }
    fn inner_mut(&mut self) -> &mut Box<dyn Env> {
        &mut self.inner
    }
    fn step_into(this: &mut Self, action: &Action, obs: &mut [f64]) -> rlbook::Result<StepOutcome> {
        let mut out = this.inner.step_into(action, obs)?;
        this.steps += 1;
        if this.steps > this.healthy {
            if this.reward {
                out.reward = f64::NAN;
            } else {
                obs[1] = f64::INFINITY;
            }
        }
        Ok(out)
    }
}

#[test]
fn the_nan_guard_names_the_quantity_and_the_step() {
    for (reward, quantity) in [(false, "observation[1]"), (true, "reward")] {
        let poisoned = Poisoned {
            inner: make("cartpole").unwrap(),
            healthy: 5,
            steps: 0,
            reward,
        };
        let mut env = NanGuard::new(poisoned);
        env.reset(Some(0));
        for _ in 0..5 {
            env.step(&Action::Discrete(0)).unwrap();
        }
        let err = env.step(&Action::Discrete(1)).unwrap_err().to_string();
        assert_eq!(
            err,
            format!(
                "training stopped at iteration 6: the {quantity} of CartPole-v1 became NaN or \
                 infinite"
            )
        );
    }
}

#[test]
fn wrappers_change_only_what_they_say() {
    let mut bare = make("pendulum").unwrap();
    let mut shifted = RewardShift::new(make("pendulum").unwrap(), 0.5).unwrap();
    let mut guarded = NanGuard::new(RecordEpisodeStatistics::new(make("pendulum").unwrap()));
    assert_eq!(shifted.id(), "Pendulum-v1");
    assert_eq!(guarded.max_episode_steps(), Some(200));
    assert_eq!(bare.reset(Some(4)), shifted.reset(Some(4)));
    assert_eq!(bare.reset(Some(4)), guarded.reset(Some(4)));
    for t in 0..200 {
        let a = Action::Continuous(vec![(t as f64 * 0.1).sin()]);
        let (b, s, g) = (
            bare.step(&a).unwrap(),
            shifted.step(&a).unwrap(),
            guarded.step(&a).unwrap(),
        );
        assert_eq!(bits(&b.obs), bits(&s.obs));
        assert_eq!(bits(&b.obs), bits(&g.obs));
        assert_eq!((b.reward + 0.5).to_bits(), s.reward.to_bits());
        assert_eq!(b.reward.to_bits(), g.reward.to_bits());
        assert_eq!((b.terminated, b.truncated), (g.terminated, g.truncated));
    }
    assert_eq!(guarded.inner().lengths(), &[200]);
    assert_eq!(bare.state(), shifted.state());
    let err = RewardShift::new(make("pendulum").unwrap(), f64::NAN)
        .err()
        .unwrap();
    assert_eq!(err.to_string(), "reward shift = NaN: must be finite");
}

#[test]
fn a_stack_of_wrappers_restores_bitwise() {
    let stack = || {
        NanGuard::new(RecordEpisodeStatistics::new(
            RewardShift::new(make("acrobot").unwrap(), -1.0).unwrap(),
        ))
    };
    let mut env = stack();
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(2);
    env.reset(Some(6));
    play(&mut env, &mut rng, 1200);
    let snapshot = through_json(&env.snapshot().unwrap());
    assert_eq!(snapshot.wrappers.len(), 3);
    let mut actions = rng.clone();
    let expected = play(&mut env, &mut rng, 600);
    let mut fresh = stack();
    fresh.restore(&snapshot).unwrap();
    assert!(play(&mut fresh, &mut actions, 600) == expected);
    assert_eq!(fresh.inner().returns(), env.inner().returns());
    assert!(!env.inner().returns().is_empty());
    // The layers must match: a stack without the statistics is refused.
    let mut other = NanGuard::new(make("acrobot").unwrap());
    let err = other.restore(&snapshot).unwrap_err().to_string();
    assert!(
        err.starts_with("snapshot wrapper = RecordEpisodeStatistics: must be TimeLimit"),
        "{err}"
    );
}

/// 600 vectorized steps of 4 copies of `name` (stepped in parallel or not) under random actions
/// from a fixed stream, as [`vec_play`] records them.
fn vec_trace(parallel: bool, name: &str) -> Vec<Vec<u64>> {
    let mut venv = VecEnv::new(|| make(name), 4, 10).unwrap();
    venv.set_parallel(parallel);
    vec_play(&mut venv, &mut Xoshiro256PlusPlus::seed_from_u64(1), 600)
}

#[test]
fn vec_env_parallel_is_bitwise_sequential() {
    for name in ["cartpole", "pendulum", "acrobot"] {
        assert_eq!(vec_trace(false, name), vec_trace(true, name), "{name}");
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

/// One step, as bits: observation (followed by the reset observation when the episode ended),
/// reward, terminated, truncated.
type StepBits = (Vec<u64>, u64, bool, bool);

/// Steps `env` with random actions from `rng`, resetting (without a seed) after every episode.
fn play(env: &mut dyn Env, rng: &mut Xoshiro256PlusPlus, steps: usize) -> Vec<StepBits> {
    let space = env.action_space();
    (0..steps)
        .map(|_| {
            let s = env.step(&random_action(&space, rng)).unwrap();
            let mut obs = bits(&s.obs);
            if s.terminated || s.truncated {
                obs.extend(bits(&env.reset(None)));
            }
            (obs, s.reward.to_bits(), s.terminated, s.truncated)
        })
        .collect()
}

/// A JSON round trip, as a checkpoint stores a snapshot.
fn through_json<T: serde::Serialize + serde::de::DeserializeOwned>(x: &T) -> T {
    serde_json::from_str(&serde_json::to_string(x).unwrap()).unwrap()
}

/// The robots restore exactly except the hopper, whose contacts carry solver state (warm-started
/// impulses, contact pairs) that its joint coordinates do not hold.
const NOT_SNAPSHOT: &[&str] = &["robot-hopper"];

#[test]
fn a_restored_env_continues_bitwise() {
    for (name, _) in ENV_NAMES {
        let mut env = make(name).unwrap();
        if NOT_SNAPSHOT.contains(name) {
            let err = env.snapshot().unwrap_err().to_string();
            assert!(err.contains("cannot be snapshot"), "{name}: {err}");
            continue;
        }
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(3);
        env.reset(Some(11));
        // Long enough for every env with a time limit to end episodes (Acrobot-v1 truncates at
        // 500), so that the snapshot holds an RNG stream that resets have advanced.
        let warmup = play(env.as_mut(), &mut rng, 700);
        let ended = warmup.iter().any(|s| s.2 || s.3);
        assert!(ended || env.max_episode_steps().is_none(), "{name}: no end");
        let snapshot = through_json(&env.snapshot().unwrap());
        let mut actions = rng.clone();
        let expected = play(env.as_mut(), &mut rng, 500);

        // A fresh env, never reset: everything it needs comes from the snapshot.
        let mut fresh = make(name).unwrap();
        fresh.restore(&snapshot).unwrap();
        assert_eq!(fresh.snapshot().unwrap(), snapshot, "{name}");
        let replayed = play(fresh.as_mut(), &mut actions, 500);
        assert!(replayed == expected, "{name}: the restored env diverges");
    }
}

#[test]
fn a_snapshot_after_the_last_step_keeps_the_episode_ended() {
    let mut env = make("cartpole").unwrap();
    env.reset(Some(0));
    while !env.step(&Action::Discrete(1)).unwrap().terminated {}
    let snapshot = env.snapshot().unwrap();
    let mut fresh = make("cartpole").unwrap();
    fresh.restore(&snapshot).unwrap();
    let err = fresh.step(&Action::Discrete(0)).unwrap_err().to_string();
    assert!(err.contains("after the episode ended"), "{err}");
    assert_eq!(fresh.reset(None), env.reset(None));
}

#[test]
fn a_snapshot_of_another_env_is_refused_and_changes_nothing() {
    let mut cartpole = make("cartpole").unwrap();
    cartpole.reset(Some(1));
    let snapshot = cartpole.snapshot().unwrap();
    let mut pendulum = make("pendulum").unwrap();
    pendulum.reset(Some(2));
    let before = pendulum.snapshot().unwrap();
    let err = pendulum.restore(&snapshot).unwrap_err().to_string();
    assert_eq!(
        err,
        "snapshot id = CartPole-v1: must be Pendulum-v1, the env it is restored into"
    );
    assert_eq!(pendulum.snapshot().unwrap(), before);

    // The time limit is part of the snapshot: a bare env or another limit is refused.
    let mut bare = rlbook::env::classic::CartPole::new();
    let err = bare.restore(&snapshot).unwrap_err().to_string();
    assert!(
        err.starts_with("snapshot wrapper = TimeLimit: is not a wrapper"),
        "{err}"
    );
    let mut other = TimeLimit::new(rlbook::env::classic::CartPole::new(), 100).unwrap();
    let err = other.restore(&snapshot).unwrap_err().to_string();
    assert_eq!(
        err,
        "snapshot TimeLimit max_steps = 500: must be 100, this env's limit"
    );
    let base = rlbook::env::classic::CartPole::new().snapshot().unwrap();
    let err = other.restore(&base).unwrap_err().to_string();
    assert!(
        err.starts_with("snapshot wrapper = none: must be TimeLimit"),
        "{err}"
    );

    // An env that keeps no snapshot says so.
    let err = rlbook::env::robots::RapierHopper::new()
        .snapshot()
        .unwrap_err()
        .to_string();
    assert!(
        err.starts_with("env = RapierHopper-v0: cannot be snapshot"),
        "{err}"
    );
}

/// Steps `venv` with random actions from `rng` and records everything each vectorized step
/// reports, as bits: observations, rewards, terminated and truncated flags, final observations.
fn vec_play(venv: &mut VecEnv, rng: &mut Xoshiro256PlusPlus, steps: usize) -> Vec<Vec<u64>> {
    let space = venv.action_space();
    (0..steps)
        .map(|_| {
            let actions: Vec<Action> = (0..venv.num_envs())
                .map(|_| random_action(&space, rng))
                .collect();
            let s = venv.step(&actions).unwrap();
            let mut out = bits(venv.obs());
            out.extend(bits(&s.rewards));
            out.extend(s.terminated.iter().chain(&s.truncated).map(|&b| b as u64));
            for f in s.final_obs.iter().flatten() {
                out.extend(bits(f));
            }
            out
        })
        .collect()
}

#[test]
fn a_restored_vec_env_continues_bitwise() {
    for name in ["cartpole", "pendulum", "acrobot"] {
        let mut venv = VecEnv::new(|| make(name), 3, 5).unwrap();
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(8);
        vec_play(&mut venv, &mut rng, 700);
        let snapshots = through_json(&venv.snapshot().unwrap());
        let mut actions = rng.clone();
        let obs = venv.obs().to_vec();
        let expected = vec_play(&mut venv, &mut rng, 500);

        let mut fresh = VecEnv::new(|| make(name), 3, 99).unwrap();
        fresh.restore(&snapshots).unwrap();
        assert_eq!(bits(fresh.obs()), bits(&obs), "{name}");
        let replayed = vec_play(&mut fresh, &mut actions, 500);
        assert!(replayed == expected, "{name}: the restored copies diverge");
    }
    let mut venv = VecEnv::new(|| make("cartpole"), 2, 0).unwrap();
    let snapshots = venv.snapshot().unwrap();
    let err = venv.restore(&snapshots[..1]).unwrap_err().to_string();
    assert_eq!(err, "snapshots.len() = 1: must equal num_envs = 2");
    // A refused copy leaves every copy as it was.
    let before = venv.snapshot().unwrap();
    let mut mixed = snapshots.clone();
    mixed[1] = make("pendulum").unwrap().snapshot().unwrap();
    assert!(venv.restore(&mixed).is_err());
    assert_eq!(venv.snapshot().unwrap(), before);
}

/// A wrapper that keeps state (a step count that it adds to the reward) but forgets to put it in
/// its snapshot.
struct Forgetful {
    inner: Box<dyn Env>,
    steps: usize,
}

impl Wrapper for Forgetful {
    type Inner = Box<dyn Env>;
    fn inner(&self) -> &Box<dyn Env> {
        &self.inner
    }
    fn inner_mut(&mut self) -> &mut Box<dyn Env> {
        &mut self.inner
    }
    fn step_into(this: &mut Self, action: &Action, obs: &mut [f64]) -> rlbook::Result<StepOutcome> {
        let mut out = this.inner.step_into(action, obs)?;
        this.steps += 1;
        out.reward += this.steps as f64;
        Ok(out)
    }
}

#[test]
fn the_checker_catches_a_snapshot_that_forgets_state() {
    let mut env = Forgetful {
        inner: make("cartpole").unwrap(),
        steps: 0,
    };
    let err = check_env(&mut env, 200).unwrap_err().to_string();
    assert_eq!(
        err,
        "CartPole-v1: env check failed: stepping after restore(snapshot()) differs from the first \
         time"
    );
}
