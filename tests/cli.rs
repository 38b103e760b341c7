//! The `rlbook` binary as a user runs it.

mod common;

use std::path::PathBuf;

use common::{
    assert_pause_and_resume_is_bitwise, assert_refused, metrics_without_wall, read_json, rlbook,
    stderr, stdout, TempDir,
};

#[test]
fn help_and_envs() {
    let o = rlbook(&["--help"]);
    assert!(o.status.success());
    for sub in ["train", "replay", "envs", "figures"] {
        assert!(stdout(&o).contains(sub), "help lists {sub}");
    }
    let o = rlbook(&["envs"]);
    assert!(o.status.success());
    let text = stdout(&o);
    assert!(text.contains("CartPole-v1") && text.contains("Discrete(2)"));
    assert!(text.contains("Pendulum-v1") && text.contains("Acrobot-v1"));
}

#[test]
fn train_reinforce_writes_metrics_and_summary() {
    let out = TempDir::new("cli-train");
    let o = rlbook(&[
        "train",
        "reinforce",
        "--env",
        "cartpole",
        "--iters",
        "4",
        "--seed",
        "3",
        "--out",
        out.arg(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let csv = std::fs::read_to_string(out.join("metrics.csv")).unwrap();
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(
        lines[0],
        "iteration,env_steps,mean_return,mean_length,grad_norm,entropy,loss,value_mse,kl,surrogate_gain,backtracks,cg_residual,cg_iterations,accepted,wall_s"
    );
    assert_eq!(lines.len(), 5, "one row per iteration");
    let summary = read_json(&out.join("summary.json"));
    for key in ["final_return", "env_steps", "wall_s", "seed", "config"] {
        assert!(summary.get(key).is_some(), "summary.json has {key}");
    }
    assert_eq!(summary["seed"], 3);
    assert_eq!(summary["config"]["iterations"], 4);
    // The same seed reproduces the same metrics (wall time aside).
    let again = TempDir::new("cli-train-again");
    let o = rlbook(&[
        "train",
        "reinforce",
        "--iters",
        "4",
        "--seed",
        "3",
        "--out",
        again.arg(),
    ]);
    assert!(o.status.success());
    assert_eq!(
        metrics_without_wall(out.path()),
        metrics_without_wall(again.path())
    );
}

#[test]
fn train_dyna_q_writes_one_row_per_episode_and_reproduces() {
    let run = |name: &str| {
        let out = TempDir::new(&format!("cli-{name}"));
        let o = rlbook(&[
            "train",
            "dyna-q",
            "--env",
            "dyna-maze",
            "--planning-steps",
            "5",
            "--episodes",
            "12",
            "--seed",
            "3",
            "--out",
            out.arg(),
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        assert!(stdout(&o).contains("dyna-q on dyna-maze"), "{}", stdout(&o));
        out
    };
    let (out, again) = (run("dyna"), run("dyna-again"));
    let csv = std::fs::read_to_string(out.join("metrics.csv")).unwrap();
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(lines[0], "episode,env_steps,return,length");
    assert_eq!(lines.len(), 13, "one row per episode");
    assert_eq!(
        csv,
        std::fs::read_to_string(again.join("metrics.csv")).unwrap()
    );
    let summary = read_json(&out.join("summary.json"));
    assert_eq!(summary["algorithm"], "dyna-q");
    assert_eq!(summary["seed"], 3);
    assert_eq!(summary["config"]["planning_steps"], 5);
    assert_eq!(summary["iterations"], 12);
}

#[test]
fn train_with_a_step_budget_stops_when_it_is_used() {
    let out = TempDir::new("cli-steps");
    let o = rlbook(&["train", "reinforce", "--steps", "3000", "--out", out.arg()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let summary = read_json(&out.join("summary.json"));
    let steps = summary["env_steps"].as_u64().unwrap();
    // It stops after the batch that crosses the budget (a batch is 20 episodes of ≤ 500 steps).
    assert!((3000..3000 + 20 * 500).contains(&steps), "{steps}");
}

#[test]
fn replay_reproduces_every_oracle_file() {
    for file in [
        "cartpole.json",
        "cartpole_truncation.json",
        "pendulum.json",
        "acrobot.json",
        "acrobot_truncation.json",
    ] {
        let path = format!("tests/data/oracle/{file}");
        let oracle: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
        let state = oracle["initial_state"].to_string();
        let o = rlbook(&[
            "replay",
            "--env",
            oracle["env_id"].as_str().unwrap(),
            "--state",
            &state,
            "--actions",
            &path,
        ]);
        assert!(o.status.success(), "{file}: {}", stderr(&o));
        let rows: Vec<serde_json::Value> = stdout(&o)
            .lines()
            .map(|l| serde_json::from_str(l).unwrap())
            .collect();
        let steps = oracle["steps"].as_array().unwrap();
        assert_eq!(rows.len(), steps.len(), "{file}");
        for (row, want) in rows.iter().zip(steps) {
            for key in [
                "terminated",
                "truncated",
                "reset_after",
                "episode_step",
                "t",
            ] {
                assert_eq!(row[key], want[key], "{file} t={} {key}", want["t"]);
            }
            for key in ["obs", "state"] {
                let got: Vec<f64> = serde_json::from_value(row[key].clone()).unwrap();
                let exp: Vec<f64> = serde_json::from_value(want[key].clone()).unwrap();
                for (g, e) in got.iter().zip(&exp) {
                    assert!(
                        (g - e).abs() <= 1e-9,
                        "{file} t={} {key}: {g} vs {e}",
                        want["t"]
                    );
                }
            }
            let (g, e) = (
                row["reward"].as_f64().unwrap(),
                want["reward"].as_f64().unwrap(),
            );
            assert!((g - e).abs() <= 1e-9);
        }
    }
    // Actions can also be given inline.
    let o = rlbook(&[
        "replay",
        "--env",
        "cartpole",
        "--state",
        "[0,0,0,0]",
        "--actions",
        "[1,0]",
    ]);
    assert!(o.status.success());
    assert_eq!(stdout(&o).lines().count(), 2);
}

#[test]
fn figures_can_be_listed_and_unknown_names_rejected() {
    let o = rlbook(&["figures", "--list"]);
    assert!(o.status.success());
    assert!(stdout(&o).contains("reinforce_cartpole"));
    let dir = TempDir::new("cli-fig");
    let out = dir.join("figures");
    let o = rlbook(&["figures", "nope", "--out", out.to_str().unwrap()]);
    assert!(!o.status.success());
    assert!(stderr(&o).starts_with("error: figure = nope: must be one of"));
    assert!(!out.exists(), "nothing written for a bad name");
}

/// Every bad input gives a non-zero exit and exactly one line on stderr, without a panic.
#[test]
fn bad_arguments_give_one_clear_line() {
    let cases: &[(&[&str], &str)] = &[
        (
            &["train", "reinforce", "--env", "mountaincar"],
            "invalid value 'mountaincar' for '--env <ENV>' [possible values: cartpole, pendulum,",
        ),
        (&["train", "reinforce", "--lr", "-1"], "learning_rate = -1"),
        (
            &["train", "reinforce", "--lr", "nan"],
            "learning_rate = NaN",
        ),
        (&["train", "reinforce", "--gamma", "1.5"], "gamma = 1.5"),
        (
            &["train", "reinforce", "--episodes", "0"],
            "episodes_per_batch = 0",
        ),
        (&["train", "reinforce", "--iters", "0"], "iterations = 0"),
        (&["train", "reinforce", "--hidden", "32,0"], "hidden[1] = 0"),
        (
            &["train", "reinforce", "--iters", "ten"],
            "invalid value 'ten'",
        ),
        (&["train", "sarsa"], "unrecognized subcommand 'sarsa'"),
        (&["train", "reinforce", "--bogus"], "unexpected argument"),
        (&["frobnicate"], "unrecognized subcommand"),
        (
            &[
                "replay",
                "--env",
                "cartpole",
                "--state",
                "[0,0,0]",
                "--actions",
                "[1]",
            ],
            "state",
        ),
        (
            &[
                "replay",
                "--env",
                "cartpole",
                "--state",
                "[0,0,",
                "--actions",
                "[1]",
            ],
            "--state",
        ),
        (
            &[
                "replay",
                "--env",
                "cartpole",
                "--state",
                "[0,0,0,0]",
                "--actions",
                "[2]",
            ],
            "actions[0] = 2",
        ),
        (
            &[
                "replay",
                "--env",
                "cartpole",
                "--state",
                "[0,0,0,0]",
                "--actions",
                "[1,",
            ],
            "actions",
        ),
        (
            &[
                "replay",
                "--env",
                "pendulum",
                "--state",
                "[0,0]",
                "--actions",
                "[\"x\"]",
            ],
            "actions[0]",
        ),
        (
            &[
                "replay",
                "--env",
                "nope",
                "--state",
                "[0]",
                "--actions",
                "[1]",
            ],
            "invalid value 'nope' for '--env <ENV>'",
        ),
    ];
    for (args, needle) in cases {
        assert_refused(args, needle);
    }
}

#[test]
fn eval_reports_mean_and_std_and_renders_a_gif() {
    let run = TempDir::new("cli-eval");
    let o = rlbook(&["train", "reinforce", "--iters", "3", "--out", run.arg()]);
    assert!(o.status.success());
    let gif = run.join("episode.gif");
    let o = rlbook(&[
        "eval",
        run.arg(),
        "--episodes",
        "5",
        "--seed",
        "2",
        "--render",
        gif.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = stdout(&o);
    assert!(
        text.contains("reinforce on CartPole-v1: return") && text.contains("over 5 episodes"),
        "{text}"
    );
    let bytes = std::fs::read(&gif).unwrap();
    assert_eq!(&bytes[..6], b"GIF89a");
    // Deterministic evaluation of the same checkpoint is repeatable.
    let det = |seed: &str| {
        stdout(&rlbook(&[
            "eval",
            run.arg(),
            "--episodes",
            "3",
            "--deterministic",
            "--seed",
            seed,
        ]))
    };
    assert_eq!(det("4"), det("4"));
}

#[test]
fn plot_overlays_seeds_as_a_band() {
    let base = TempDir::new("cli-plot");
    let dirs: Vec<PathBuf> = (1..=2).map(|s| base.join(format!("seed{s}"))).collect();
    for (s, d) in dirs.iter().enumerate() {
        let seed = (s + 1).to_string();
        let o = rlbook(&[
            "train",
            "reinforce",
            "--iters",
            "4",
            "--seed",
            &seed,
            "--out",
            d.to_str().unwrap(),
        ]);
        assert!(o.status.success());
    }
    let other = base.join("lr");
    assert!(rlbook(&[
        "train",
        "reinforce",
        "--iters",
        "4",
        "--lr",
        "0.02",
        "--out",
        other.to_str().unwrap()
    ])
    .status
    .success());
    let svg = base.join("plot.svg");
    let o = rlbook(&[
        "plot",
        dirs[0].to_str().unwrap(),
        dirs[1].to_str().unwrap(),
        other.to_str().unwrap(),
        "--x",
        "iteration",
        "--out",
        svg.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = std::fs::read_to_string(&svg).unwrap();
    assert!(
        text.contains("shaded: mean ± s.e. over 2 runs"),
        "the two seeds form one curve"
    );
    assert!(
        text.contains("learning_rate=0.02"),
        "curves that share a label are told apart"
    );
    assert!(text.contains("<polygon"));
}

#[test]
fn train_ppo_writes_its_diagnostics() {
    let out = TempDir::new("cli-ppo");
    let o = rlbook(&[
        "train",
        "ppo",
        "--steps",
        "1536",
        "--seed",
        "2",
        "--out",
        out.arg(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let csv = std::fs::read_to_string(out.join("metrics.csv")).unwrap();
    let header = csv.lines().next().unwrap();
    for column in [
        "approx_kl",
        "old_approx_kl",
        "clip_fraction",
        "explained_variance",
        "value_loss",
    ] {
        assert!(header.contains(column), "{header}");
    }
    assert_eq!(
        csv.lines().count(),
        1 + 3,
        "1536 steps = 3 updates of 4 × 128"
    );
}

#[test]
fn train_dyna_with_a_learned_model_writes_one_row_per_iteration_and_reproduces() {
    let run = |name: &str| {
        let out = TempDir::new(&format!("cli-{name}"));
        let o = rlbook(&[
            "train",
            "dyna",
            "--env",
            "pendulum",
            "--model",
            "linear",
            "--steps",
            "1200",
            "--planning-steps",
            "2",
            "--seed",
            "4",
            "--out",
            out.arg(),
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        assert!(
            stdout(&o).contains("dyna (linear model) on pendulum"),
            "{}",
            stdout(&o)
        );
        out
    };
    let (out, again) = (run("cdyna"), run("cdyna-again"));
    // Everything but the wall time reproduces.
    let lines = metrics_without_wall(out.path());
    assert_eq!(
        lines[0],
        "iteration,env_steps,mean_return,heldout_mse,imagined_return,imagined_steps"
    );
    // 1200 real steps in iterations of 2 episodes of 200 steps: 3 rows.
    assert_eq!(lines.len(), 4, "one row per iteration");
    assert!(lines[3].starts_with("2,1200,"), "{}", lines[3]);
    assert_eq!(lines, metrics_without_wall(again.path()));
    let summary = read_json(&out.join("summary.json"));
    assert_eq!(summary["algorithm"], "dyna");
    assert_eq!(summary["config"]["planner_updates"], 2);

    // Flags of other algorithms are refused by name.
    let o = rlbook(&["train", "dyna", "--kappa", "0.1"]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("--kappa"), "{}", stderr(&o));
    let o = rlbook(&["train", "trpo", "--horizon", "5"]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("--horizon"), "{}", stderr(&o));
    let o = rlbook(&["train", "dyna", "--reward", "learned"]);
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("[possible values: model, known]"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn train_paml_linear() {
    let out = TempDir::new("cli-paml-linear");
    let o = rlbook(&[
        "train",
        "paml-linear",
        "--model",
        "mle",
        "--iters",
        "2",
        "--seed",
        "3",
        "--out",
        out.arg(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stdout(&o).contains("paml-linear (MLE)"), "{}", stdout(&o));
    let csv = std::fs::read_to_string(out.join("metrics.csv")).unwrap();
    assert_eq!(csv.lines().next(), Some("round,true_return"));
    assert_eq!(
        csv.lines().count(),
        1 + 3,
        "the initial return and one row per round"
    );
    let summary = read_json(&out.join("summary.json"));
    assert_eq!(summary["algorithm"], "paml-linear");
    assert_eq!(summary["config"]["model"], "mle");
    assert_eq!(summary["config"]["closed_loop"]["iterations"], 2);

    // One-line refusals naming the flag or the value.
    for (args, names) in [
        (vec!["--kappa", "0.1"], "--kappa"),
        (
            vec!["--model", "linear"],
            "[possible values: mle, vaml, paml]",
        ),
        (vec!["--iters", "0"], "iterations"),
    ] {
        let o = rlbook(&[&["train", "paml-linear"][..], &args[..]].concat());
        assert!(!o.status.success());
        let err = stderr(&o);
        assert!(
            err.contains(names) && err.trim().lines().count() == 1,
            "{err}"
        );
    }
}

#[test]
fn each_algorithm_takes_only_its_own_flags() {
    for (args, needle) in [
        (&["train", "ppo", "--estimator", "rtg"][..], "'--estimator'"),
        (&["train", "reinforce", "--max-kl", "0.1"], "'--max-kl'"),
        (&["train", "dyna", "--kappa", "0.1"], "'--kappa'"),
        (&["train", "trpo", "--horizon", "5"], "'--horizon'"),
        (&["train", "itervaml", "--env", "cartpole"], "'--env'"),
        (&["train", "paml", "--episodes", "3"], "'--episodes'"),
        (
            &["train", "dyna-q", "--checkpoint-every", "5"],
            "'--checkpoint-every'",
        ),
        (
            &["train", "paml-linear", "--resume", "runs/x"],
            "'--resume'",
        ),
        (&["train", "itervaml", "--stop-at", "10"], "'--stop-at'"),
    ] {
        assert_refused(args, needle);
    }
}

#[test]
fn categorical_flags_list_their_choices() {
    for (args, needle) in [
        (
            &["train", "reinforce", "--estimator", "foo"][..],
            "[possible values: total, mean-baseline, optimal-baseline, rtg, rtg-time-baseline, baseline, advantage]",
        ),
        (
            &["train", "npg", "--optimizer", "rmsprop"],
            "[possible values: sgd, adam]",
        ),
        (
            &["train", "dyna-q", "--model", "gp"],
            "[possible values: mle, last-seen]",
        ),
        (
            &["train", "dyna", "--model", "gp"],
            "[possible values: linear, mlp, true]",
        ),
        (&["train", "ppo", "--norm-obs", "maybe"], "invalid value 'maybe'"),
        (
            &["train", "ppo", "--objective", "kl"],
            "[possible values: clipped, adaptive-kl]",
        ),
        (
            &["train", "dyna", "--env", "hopper"],
            "[possible values: cartpole, pendulum, acrobot, short-corridor, dyna-maze, \
             blocking-maze, shortcut-maze, robot-cartpole, robot-cartpole-continuous, \
             robot-pendulum, robot-acrobot, robot-reacher, robot-hopper]",
        ),
    ] {
        assert_refused(args, needle);
    }
    // The choices are the names the library parses.
    let o = rlbook(&["train", "reinforce", "--help"]);
    assert!(o.status.success());
    assert!(stdout(&o).contains("rtg-time-baseline"), "{}", stdout(&o));
    // Every env is listed with its registry id, which --env takes as well, in any case for
    // the short names.
    let text = stdout(&rlbook(&["train", "ppo", "--help"]));
    for id in rlbook::env::EnvId::ALL {
        let listed = text.lines().map(str::trim).any(|l| {
            l.strip_prefix(&format!("- {}:", id.name()))
                .is_some_and(|rest| rest.trim() == id.to_string())
        });
        assert!(listed, "{id} in {text}");
    }
    let out = TempDir::new("cli-env-id");
    for env in ["RapierPendulum-v0", "Robot-Pendulum"] {
        let o = rlbook(&[
            "train",
            "trpo",
            "--env",
            env,
            "--iters",
            "1",
            "--episodes",
            "1",
            "--out",
            out.arg(),
        ]);
        assert!(o.status.success(), "{env}: {}", stderr(&o));
        assert!(
            stdout(&o).contains("trpo on robot-pendulum"),
            "{}",
            stdout(&o)
        );
    }
}

#[test]
fn ppo_help_lists_only_ppo_flags() {
    let o = rlbook(&["train", "ppo", "--help"]);
    assert!(o.status.success());
    let text = stdout(&o);
    for flag in [
        "--steps",
        "--lr",
        "--gamma",
        "--gae-lambda",
        "--hidden",
        "--num-envs",
        "--num-steps",
        "--num-minibatches",
        "--update-epochs",
        "--clip-coef",
        "--ent-coef",
        "--vf-coef",
        "--max-grad-norm",
        "--target-kl",
        "--norm-obs",
        "--seed",
        "--out",
    ] {
        assert!(text.contains(flag), "ppo --help lists {flag}: {text}");
    }
    for flag in [
        "--estimator",
        "--max-kl",
        "--kappa",
        "--iters",
        "--episodes",
    ] {
        assert!(!text.contains(flag), "ppo --help does not list {flag}");
    }
}

#[test]
fn resume_refuses_configuration_flags_and_other_algorithms() {
    for (args, needle) in [
        (
            &["train", "trpo", "--resume", "runs/none", "--lr", "0.1"][..],
            "--lr = given with --resume",
        ),
        (
            &["train", "reinforce", "--resume", "runs/none", "--seed", "2"],
            "--seed = given with --resume",
        ),
        (
            &["train", "npg", "--resume", "runs/none", "--max-kl", "0.1"],
            "--max-kl = given with --resume",
        ),
    ] {
        assert_refused(args, needle);
    }
    let out = TempDir::new("cli-resume-other");
    let o = rlbook(&["train", "npg", "--iters", "1", "--out", out.arg()]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_refused(
        &["train", "trpo", "--resume", out.arg()],
        "algorithm = trpo: the run to resume is a npg run",
    );
}

#[test]
fn trpo_paused_and_resumed_equals_one_run() {
    assert_pause_and_resume_is_bitwise(
        "trpo",
        &["--env", "cartpole", "--steps", "3000", "--seed", "3"],
        "1500",
    );
}

#[test]
fn ppo_paused_and_resumed_equals_one_run_on_cartpole() {
    assert_pause_and_resume_is_bitwise(
        "ppo",
        &["--env", "cartpole", "--steps", "40000", "--seed", "3"],
        "20000",
    );
}

#[test]
fn ppo_paused_and_resumed_equals_one_run_on_pendulum() {
    assert_pause_and_resume_is_bitwise(
        "ppo",
        &["--env", "pendulum", "--steps", "40960", "--seed", "3"],
        "20480",
    );
}

#[test]
fn ppo_with_the_adaptive_kl_penalty_paused_and_resumed_equals_one_run() {
    // β changes after every update and lives in the checkpoint: a resumed run that lost it
    // would penalize with β₀ and part from the uninterrupted one.
    assert_pause_and_resume_is_bitwise(
        "ppo",
        &[
            "--env",
            "pendulum",
            "--objective",
            "adaptive-kl",
            "--kl-target",
            "0.01",
            "--steps",
            "40960",
            "--seed",
            "3",
        ],
        "20480",
    );
}

#[test]
fn ppo_refuses_a_bad_kl_target_or_beta_naming_the_field() {
    for (args, needle) in [
        (
            &[
                "train",
                "ppo",
                "--objective",
                "adaptive-kl",
                "--kl-target",
                "0",
            ][..],
            "kl_target = 0: must be a finite number > 0",
        ),
        (
            &["train", "ppo", "--kl-beta0", "-1"],
            "kl_beta0 = -1: must be a finite number > 0",
        ),
        (
            &["train", "ppo", "--kl-target", "NaN"],
            "kl_target = NaN: must be a finite number > 0",
        ),
    ] {
        assert_refused(args, needle);
    }
}

#[test]
fn ppo_help_documents_the_objectives() {
    let o = rlbook(&["train", "ppo", "--help"]);
    assert!(o.status.success());
    let text = stdout(&o);
    for flag in ["--objective", "adaptive-kl", "--kl-target", "--kl-beta0"] {
        assert!(text.contains(flag), "{flag} in {text}");
    }
}

#[test]
fn ppo_resume_refuses_a_budget_that_changes_the_learning_rate_schedule() {
    let out = TempDir::new("cli-ppo-anneal");
    let o = rlbook(&[
        "train",
        "ppo",
        "--steps",
        "2048",
        "--stop-at",
        "512",
        "--out",
        out.arg(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_refused(
        &["train", "ppo", "--resume", out.arg(), "--steps", "4096"],
        "total_steps = 4096",
    );
    assert_refused(
        &["train", "ppo", "--resume", out.arg(), "--ent-coef", "0"],
        "--ent-coef = given with --resume",
    );
    assert_refused(
        &["train", "reinforce", "--resume", out.arg()],
        "the run to resume is a ppo run",
    );
    // The paused run's policy evaluates.
    let o = rlbook(&["eval", out.arg(), "--episodes", "2"]);
    assert!(o.status.success(), "{}", stderr(&o));
}

#[test]
fn ppo_on_an_env_that_cannot_be_snapshot_saves_its_policy_for_eval() {
    let out = TempDir::new("cli-ppo-hopper");
    let o = rlbook(&[
        "train",
        "ppo",
        "--env",
        "robot-hopper",
        "--steps",
        "4096",
        "--checkpoint-every",
        "1",
        "--out",
        out.arg(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = rlbook(&["eval", out.arg(), "--episodes", "1"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stdout(&o).contains("ppo on RapierHopper-v0"),
        "{}",
        stdout(&o)
    );
    assert_refused(
        &["train", "ppo", "--resume", out.arg()],
        "holds only the trained policy",
    );
    assert_refused(
        &["train", "ppo", "--env", "robot-hopper", "--stop-at", "2048"],
        "--stop-at = robot-hopper: cannot resume",
    );
}

#[test]
fn dyna_paused_and_resumed_equals_one_run() {
    assert_pause_and_resume_is_bitwise(
        "dyna",
        &[
            "--env",
            "pendulum",
            "--model",
            "linear",
            "--steps",
            "2000",
            "--planning-steps",
            "2",
            "--seed",
            "3",
        ],
        "1000",
    );
    assert_refused(
        &["train", "dyna", "--resume", "runs/none", "--horizon", "5"],
        "--horizon = given with --resume",
    );
}

/// A reader that stops early (`rlbook envs | head -1`) ends the listing quietly: no panic on the
/// broken pipe.
#[cfg(unix)]
#[test]
fn a_closed_pipe_ends_the_output_quietly() {
    use std::process::{Command, Stdio};
    for args in [
        &["envs"][..],
        &["figures", "--list"],
        &["train", "ppo", "--help"],
    ] {
        let mut child = Command::new(env!("CARGO_BIN_EXE_rlbook"))
            .args(args)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("the rlbook binary runs");
        // Close the reading end at once: the process has not started printing yet (its start-up
        // alone takes far longer), so every write meets a closed pipe.
        drop(child.stdout.take());
        let out = child.wait_with_output().expect("rlbook ends");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(!stderr.contains("panicked"), "{args:?} panicked: {stderr}");
    }
}

/// `--pg-steps` and `--pg-lr` reach the PAML planner: the run is the library's closed loop with
/// those settings (not the default one), the summary records them, and a value out of range is
/// a one-line error naming it.
#[test]
fn train_paml_takes_the_planners_steps_and_learning_rate() {
    use rlbook::mbrl::paml::{run_on_chain, ChainRunConfig, PgSettings};
    let out = TempDir::new("cli-paml-pg");
    let o = rlbook(&[
        "train",
        "paml",
        "--iters",
        "3",
        "--blocks",
        "20",
        "--pg-steps",
        "3",
        "--pg-lr",
        "2.5",
        "--out",
        out.arg(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let summary = read_json(&out.join("summary.json"));
    assert_eq!(summary["config"]["pg"]["steps"], 3);
    assert_eq!(summary["config"]["pg"]["lr"], 2.5);
    let pg = PgSettings { steps: 3, lr: 2.5 };
    let config = |pg| ChainRunConfig {
        blocks: 20,
        iterations: 3,
        pg,
        ..ChainRunConfig::default()
    };
    let mine = run_on_chain(&config(pg)).unwrap();
    let default = run_on_chain(&config(PgSettings::default())).unwrap();
    assert_ne!(mine[2].paml_return, default[2].paml_return);
    let csv = std::fs::read_to_string(out.join("metrics.csv")).unwrap();
    let last: Vec<f64> = csv
        .lines()
        .nth(3)
        .unwrap()
        .split(',')
        .map(|v| v.parse().unwrap())
        .collect();
    assert!((last[1] - mine[2].paml_return).abs() <= 1e-12 * mine[2].paml_return.abs());

    for (flag, value, needle) in [
        ("--pg-steps", "0", "pg_steps = 0: must be at least 1"),
        ("--pg-lr", "0", "pg_lr = 0: must be a finite number > 0"),
        ("--pg-lr=-1", "", "pg_lr = -1: must be a finite number > 0"),
    ] {
        let out = TempDir::new("cli-paml-pg-refused");
        let mut args = vec!["train", "paml", "--iters", "1", "--out", out.arg(), flag];
        if !value.is_empty() {
            args.push(value);
        }
        let o = rlbook(&args);
        assert!(!o.status.success(), "{flag} {value} was accepted");
        let err = stderr(&o);
        assert!(
            err.contains(needle) && err.trim().lines().count() == 1,
            "{flag} {value}: {err}"
        );
    }
    let o = rlbook(&["train", "paml", "--help"]);
    assert!(stdout(&o).contains("--pg-steps") && stdout(&o).contains("--pg-lr"));
}
