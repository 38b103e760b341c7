//! A PPO run saved halfway, dropped, resumed from its checkpoint and finished is bitwise the
//! run that never stopped: every log field but the wall time, and the final actor, critic and
//! observation normalizer. Also what `set_total_steps` allows and refuses, and that
//! `load_trained_policy` reads the checkpoint for `rlbook eval`.

use std::path::PathBuf;

use rlbook::pg::ppo::{load_trained_policy, Ppo, PpoConfig, PpoLog, TrainedPolicy};

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("rlbook-resume-ppo-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Every field but `wall_s`, as bits (so that a NaN mean return of an update in which no
/// episode ended compares equal to itself).
fn log_bits(l: &PpoLog) -> Vec<u64> {
    vec![
        l.iteration as u64,
        l.env_steps as u64,
        l.mean_return.to_bits(),
        l.mean_length.to_bits(),
        l.learning_rate.to_bits(),
        l.policy_loss.to_bits(),
        l.value_loss.to_bits(),
        l.entropy.to_bits(),
        l.old_approx_kl.to_bits(),
        l.approx_kl.to_bits(),
        l.clip_fraction.to_bits(),
        l.kl.to_bits(),
        l.kl_beta.to_bits(),
        l.explained_variance.to_bits(),
        l.epochs as u64,
    ]
}

fn bits(v: &nalgebra::DVector<f64>) -> Vec<u64> {
    v.iter().map(|x| x.to_bits()).collect()
}

/// What an equality check compares: the logs, the actor, the critic and the normalizer, as bits.
#[derive(Debug, PartialEq)]
struct Outcome {
    logs: Vec<Vec<u64>>,
    policy: Vec<u64>,
    value: Vec<u64>,
    obs_norm: Option<Vec<u64>>,
}

fn outcome(agent: &Ppo) -> Outcome {
    let s = agent.state();
    Outcome {
        logs: agent.logs().iter().map(log_bits).collect(),
        policy: bits(&s.policy.params()),
        value: bits(&s.value.params()),
        obs_norm: s
            .obs_norm
            .as_ref()
            .map(|n| bits(&n.mean).into_iter().chain(bits(&n.var)).collect()),
    }
}

fn straight(config: &PpoConfig) -> Ppo {
    let mut agent = Ppo::new(config).unwrap();
    while !agent.is_done() {
        agent.update().unwrap();
    }
    agent
}

/// Saves after `stop` updates, drops the agent, resumes from the file and finishes.
fn interrupted(config: &PpoConfig, stop: usize, name: &str) -> Ppo {
    let path = temp_dir(name).join("checkpoint.json");
    {
        let mut agent = Ppo::new(config).unwrap();
        for _ in 0..stop {
            agent.update().unwrap();
        }
        agent.save(&path).unwrap();
    }
    let mut agent = Ppo::resume(&path).unwrap();
    assert_eq!(agent.logs().len(), stop);
    assert_eq!(agent.env_steps(), stop * config.num_envs * config.num_steps);
    while !agent.is_done() {
        agent.update().unwrap();
    }
    agent
}

fn assert_resume_is_bitwise(config: &PpoConfig, name: &str) {
    let updates = config.num_updates();
    assert!(updates >= 2, "{name}: needs at least two updates");
    let a = straight(config);
    let b = interrupted(config, updates / 2, name);
    assert_eq!(a.logs().len(), updates);
    let (oa, ob) = (outcome(&a), outcome(&b));
    assert_eq!(ob.logs.len(), updates);
    for (i, (la, lb)) in oa.logs.iter().zip(&ob.logs).enumerate() {
        assert_eq!(la, lb, "{name}: log of update {i} differs after resuming");
    }
    assert_eq!(oa.policy, ob.policy, "{name}: actor parameters differ");
    assert_eq!(oa.value, ob.value, "{name}: critic parameters differ");
    assert_eq!(
        oa.obs_norm, ob.obs_norm,
        "{name}: observation normalizer differs"
    );
    assert_eq!(a.state().adam, b.state().adam, "{name}: Adam state differs");
    assert_eq!(a.state().rng, b.state().rng, "{name}: RNG differs");
    assert_eq!(
        a.state().kl_beta.to_bits(),
        b.state().kl_beta.to_bits(),
        "{name}: the KL penalty's β differs"
    );
}

/// CleanRL's CartPole configuration (4 envs × 128 steps, annealed lr), 8 updates.
fn cartpole() -> PpoConfig {
    PpoConfig {
        total_steps: 8 * 512,
        seed: 7,
        ..PpoConfig::default()
    }
}

/// rl-zoo's Pendulum settings with a shorter rollout: 4 envs × 256 steps (so the save falls in
/// the middle of episodes, and every rollout truncates some), 4 updates.
fn pendulum() -> PpoConfig {
    PpoConfig {
        num_steps: 256,
        num_minibatches: 16,
        total_steps: 4 * 1024,
        seed: 11,
        ..PpoConfig::pendulum()
    }
}

#[test]
fn cartpole_resumes_bitwise() {
    assert_resume_is_bitwise(&cartpole(), "cartpole");
}

#[test]
fn pendulum_resumes_bitwise() {
    assert_resume_is_bitwise(&pendulum(), "pendulum");
}

#[test]
fn pendulum_with_the_adaptive_kl_penalty_resumes_bitwise() {
    let config = PpoConfig {
        objective: rlbook::pg::ppo::PolicyObjective::AdaptiveKl,
        ..pendulum()
    };
    assert_resume_is_bitwise(&config, "pendulum-kl");
}

#[test]
fn runs_in_single_precision_resume_bitwise() {
    // The f32 copies of the networks are rebuilt from the checkpoint's f64 parameters, which
    // they follow after every step of the run that never stopped.
    for (config, name) in [(cartpole(), "cartpole-f32"), (pendulum(), "pendulum-f32")] {
        let config = PpoConfig {
            precision: rlbook::nn::Precision::F32,
            ..config
        };
        assert_resume_is_bitwise(&config, name);
    }
}

#[test]
fn normalized_pendulum_resumes_bitwise() {
    // The robots' setting: CleanRL's continuous-action configuration, observations and rewards
    // normalized, one env, annealed lr; 4 updates of 512 steps.
    let config = PpoConfig {
        num_steps: 512,
        num_minibatches: 8,
        total_steps: 4 * 512,
        seed: 5,
        ..PpoConfig::mujoco("pendulum")
    };
    assert!(config.norm_obs && config.norm_reward && config.anneal_lr);
    assert_resume_is_bitwise(&config, "pendulum-normalized");
    // The normalizers did move: otherwise the test would not test them.
    let agent = straight(&config);
    let s = agent.state();
    assert!(s.obs_norm.as_ref().unwrap().count > 1.0);
    assert!(s.reward_scale.as_ref().unwrap().stats.count > 1.0);
}

#[test]
fn set_total_steps_is_refused_when_it_changes_the_annealing() {
    let config = cartpole();
    assert!(config.anneal_lr);
    let mut agent = Ppo::new(&config).unwrap();
    let err = agent.set_total_steps(16 * 512).unwrap_err().to_string();
    assert!(err.contains("total_steps"), "{err}");
    assert!(err.contains("anneal_lr"), "{err}");
    assert_eq!(agent.config().total_steps, 8 * 512);
    // The same number of updates keeps the schedule, so it is allowed.
    agent.set_total_steps(8 * 512 + 100).unwrap();
    assert_eq!(agent.config().num_updates(), 8);
    // A budget smaller than one rollout is invalid whatever the schedule.
    assert!(agent.set_total_steps(10).is_err());
}

#[test]
fn a_resumed_run_extended_without_annealing_is_the_longer_run() {
    let long = pendulum();
    let short = PpoConfig {
        total_steps: 2 * 1024,
        ..long.clone()
    };
    assert!(!long.anneal_lr);
    let path = temp_dir("extend").join("checkpoint.json");
    let mut first = Ppo::new(&short).unwrap();
    while !first.is_done() {
        first.update().unwrap();
    }
    first.save(&path).unwrap();
    drop(first);
    let mut resumed = Ppo::resume(&path).unwrap();
    assert!(resumed.is_done());
    resumed.set_total_steps(long.total_steps).unwrap();
    while !resumed.is_done() {
        resumed.update().unwrap();
    }
    let straight = straight(&long);
    assert_eq!(outcome(&resumed), outcome(&straight));
}

#[test]
fn eval_reads_the_checkpoint_and_the_older_policy_only_file() {
    let config = pendulum();
    let dir = temp_dir("eval");
    let mut agent = Ppo::new(&config).unwrap();
    agent.update().unwrap();
    let full = dir.join("checkpoint.json");
    agent.save(&full).unwrap();
    assert_eq!(load_trained_policy(&full).unwrap(), agent.trained_policy());
    // A checkpoint that holds only the trained policy, as `rlbook train ppo` wrote them.
    let old = dir.join("policy-only.json");
    rlbook::checkpoint::save(&old, "ppo", &agent.trained_policy()).unwrap();
    let loaded: TrainedPolicy = load_trained_policy(&old).unwrap();
    assert_eq!(loaded, agent.trained_policy());
    // Another algorithm's checkpoint is refused with the algorithm named.
    let other = dir.join("other.json");
    rlbook::checkpoint::save(&other, "reinforce", &agent.trained_policy()).unwrap();
    let err = load_trained_policy(&other).unwrap_err().to_string();
    assert!(err.contains("ppo"), "{err}");
}

#[test]
fn resume_refuses_a_checkpoint_whose_envs_do_not_match() {
    let config = cartpole();
    let dir = temp_dir("mismatch");
    let path = dir.join("checkpoint.json");
    let mut agent = Ppo::new(&config).unwrap();
    agent.update().unwrap();
    agent.save(&path).unwrap();
    let mut doc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    doc["state"]["state"]["config"]["num_envs"] = 3.into();
    std::fs::write(&path, doc.to_string()).unwrap();
    let err = Ppo::resume(&path).err().unwrap().to_string();
    assert!(err.contains("num_envs") || err.contains("envs"), "{err}");
}
