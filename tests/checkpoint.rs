//! Checkpoints and determinism: a resumed run is bitwise the uninterrupted one; a seed fixes a
//! run whatever the thread count; corrupt or incompatible checkpoints are refused clearly.

mod common;

use common::{checkpoint_state, metrics_without_wall, rlbook_ok, rlbook_with_env, TempDir};
use rlbook::checkpoint;
use rlbook::pg::reinforce::{IterationLog, Reinforce, ReinforceConfig};

/// Every logged number but the wall-clock time, as bits.
fn log_bits(logs: &[IterationLog]) -> Vec<[u64; 7]> {
    logs.iter()
        .map(|l| {
            [
                l.iteration as u64,
                l.env_steps as u64,
                l.mean_return.to_bits(),
                l.mean_length.to_bits(),
                l.grad_norm.to_bits(),
                l.entropy.to_bits(),
                l.loss.to_bits(),
            ]
        })
        .collect()
}

fn config(env: &str) -> ReinforceConfig {
    ReinforceConfig {
        env: env.into(),
        seed: 42,
        iterations: 12,
        episodes_per_batch: 5,
        ..ReinforceConfig::default()
    }
}

/// The same with a learned value baseline, whose network and optimizer are checkpointed too.
fn config_with_baseline(env: &str) -> ReinforceConfig {
    ReinforceConfig {
        estimator: rlbook::pg::estimators::Estimator::ValueBaseline,
        ..config(env)
    }
}

#[test]
fn resumed_run_is_bitwise_the_uninterrupted_run() {
    let configs = ["cartpole", "pendulum", "acrobot"]
        .iter()
        .map(|e| config(e))
        .chain([
            config_with_baseline("cartpole"),
            config_with_baseline("pendulum"),
        ]);
    for cfg in configs {
        let env = cfg.env.clone();
        let env = env.as_str();
        let mut straight = Reinforce::new(&cfg).unwrap();
        while !straight.is_done() {
            straight.update().unwrap();
        }

        let dir = TempDir::new(&format!("ckpt-{env}-{}", cfg.estimator.name()));
        let path = dir.join("checkpoint.json");
        let mut first = Reinforce::new(&cfg).unwrap();
        for _ in 0..5 {
            first.update().unwrap();
        }
        first.save(&path).unwrap();
        drop(first);
        let mut resumed = Reinforce::resume(&path).unwrap();
        assert_eq!(resumed.state.iteration, 5);
        while !resumed.is_done() {
            resumed.update().unwrap();
        }

        let a = straight.state.policy.params();
        let b = resumed.state.policy.params();
        assert!(
            a.iter()
                .zip(b.iter())
                .all(|(x, y)| x.to_bits() == y.to_bits()),
            "{env}: parameters differ"
        );
        assert_eq!(
            log_bits(&straight.state.logs),
            log_bits(&resumed.state.logs),
            "{env}"
        );
        assert!(straight.state.optimizer == resumed.state.optimizer);
        assert!(straight.state.value == resumed.state.value);
    }
}

#[test]
fn the_same_seed_gives_the_same_run_and_another_seed_another() {
    let run = |seed| {
        let mut a = Reinforce::new(&ReinforceConfig {
            seed,
            ..config("cartpole")
        })
        .unwrap();
        while !a.is_done() {
            a.update().unwrap();
        }
        (a.state.policy.params(), log_bits(&a.state.logs))
    };
    assert_eq!(run(7), run(7));
    assert_ne!(run(7).1, run(8).1);
}

fn cli_train(out: &TempDir, threads: &str, args: &[&str]) {
    let args: Vec<&str> = ["train"]
        .into_iter()
        .chain(args.iter().copied())
        .chain(["--out", out.arg()])
        .collect();
    let o = rlbook_with_env(&args, &[("RAYON_NUM_THREADS", threads)]);
    assert!(o.status.success(), "{args:?}: {}", common::stderr(&o));
}

fn checkpoint_params(dir: &TempDir) -> serde_json::Value {
    checkpoint_state(dir.path())["policy"].clone()
}

#[test]
fn thread_count_does_not_change_results() {
    let runs: [&[&str]; 6] = [
        &[
            "reinforce",
            "--iters",
            "8",
            "--episodes",
            "5",
            "--seed",
            "5",
        ],
        &["npg", "--iters", "3", "--seed", "5"],
        &["trpo", "--env", "pendulum", "--iters", "3", "--seed", "5"],
        &["ppo", "--steps", "1536", "--seed", "5"],
        &["ppo", "--env", "pendulum", "--steps", "6144", "--seed", "5"],
        &[
            "ppo",
            "--env",
            "pendulum",
            "--steps",
            "6144",
            "--seed",
            "5",
            "--precision",
            "f32",
        ],
    ];
    for (k, args) in runs.iter().enumerate() {
        let one = TempDir::new(&format!("ckpt-threads1-{k}"));
        let two = TempDir::new(&format!("ckpt-threads2-{k}"));
        cli_train(&one, "1", args);
        cli_train(&two, "2", args);
        assert_eq!(
            metrics_without_wall(one.path()),
            metrics_without_wall(two.path()),
            "{args:?}"
        );
        if args[0] != "ppo" {
            assert_eq!(checkpoint_params(&one), checkpoint_params(&two), "{args:?}");
        }
    }
}

#[test]
fn cli_resume_matches_an_uninterrupted_cli_run() {
    let full = TempDir::new("ckpt-cli-full");
    let part = TempDir::new("ckpt-cli-part");
    let run = |args: &[&str]| {
        rlbook_ok(args);
    };
    run(&[
        "train",
        "reinforce",
        "--iters",
        "10",
        "--seed",
        "9",
        "--out",
        full.arg(),
    ]);
    run(&[
        "train",
        "reinforce",
        "--iters",
        "4",
        "--seed",
        "9",
        "--out",
        part.arg(),
    ]);
    run(&[
        "train",
        "reinforce",
        "--resume",
        part.arg(),
        "--iters",
        "10",
    ]);
    assert_eq!(
        metrics_without_wall(full.path()),
        metrics_without_wall(part.path())
    );
    assert_eq!(checkpoint_params(&full), checkpoint_params(&part));
}

#[test]
fn corrupt_or_incompatible_checkpoints_are_refused_clearly() {
    let dir = TempDir::new("ckpt-corrupt");
    let good = dir.join("good.json");
    let mut agent = Reinforce::new(&config("cartpole")).unwrap();
    agent.update().unwrap();
    agent.save(&good).unwrap();
    let text = std::fs::read_to_string(&good).unwrap();
    let doc = common::read_json(&good);

    let edited = |name: &str, edit: &dyn Fn(&mut serde_json::Value)| {
        let mut d = doc.clone();
        edit(&mut d);
        let p = dir.join(name);
        std::fs::write(&p, d.to_string()).unwrap();
        p
    };
    let wrong_version = edited("v2.json", &|d| d["version"] = 2.into());
    let wrong_algo = edited("ppo.json", &|d| d["algorithm"] = "ppo".into());
    let wrong_format = edited("fmt.json", &|d| d["format"] = "pickle".into());
    let no_state = edited("nostate.json", &|d| {
        d.as_object_mut().unwrap().remove("state");
    });
    let bad_policy = edited("shape.json", &|d| {
        d["state"]["config"]["hidden"] = serde_json::json!([7]);
    });
    let bad_field = edited("field.json", &|d| d["state"]["iteration"] = "many".into());
    let truncated = dir.join("truncated.json");
    std::fs::write(&truncated, &text[..text.len() / 2]).unwrap();
    let missing = dir.join("missing.json");

    let cases = [
        (
            wrong_version,
            "version = 2: this rlbook reads checkpoint version 1",
        ),
        (
            wrong_algo,
            "algorithm = ppo: expected a reinforce checkpoint",
        ),
        (wrong_format, "must be \"rlbook-checkpoint\""),
        (no_state, "state = missing"),
        (bad_policy, "checkpoint policy"),
        (bad_field, "state"),
        (truncated, "EOF"),
        (missing, "No such file"),
    ];
    for (path, needle) in cases {
        let err = match Reinforce::resume(&path) {
            Ok(_) => panic!("{} was accepted", path.display()),
            Err(e) => e.to_string(),
        };
        assert!(err.contains(needle), "{}: {err}", path.display());
        assert_eq!(err.lines().count(), 1, "{err}");
    }
    assert!(Reinforce::resume(&good).is_ok());
    let (algo, _) = checkpoint::read(&good).unwrap();
    assert_eq!(algo, "reinforce");
}
