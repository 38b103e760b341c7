//! Finite MDPs and exact dynamic programming: Bellman equations, optimality, visitation,
//! Monte-Carlo agreement with the env, JSON loading and env protocol.

use nalgebra::{DMatrix, DVector};
use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use rlbook::env::tabular::{FiniteMdp, FiniteMdpSpec};
use rlbook::env::{Action, Env, TimeLimit};
use rlbook::exact::{
    bellman_optimality_backup, discounted_visitation, expected_return, greedy_policy,
    policy_evaluation, policy_iteration, policy_matrix_and_reward, q_from_v, q_star,
    uniform_policy, validate_policy, value_iteration,
};
use rlbook::Error;

const DATA: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/mdp");

fn load(file: &str) -> FiniteMdp {
    FiniteMdp::from_json_file(format!("{DATA}/{file}")).unwrap()
}

/// The example files plus a few random MDPs.
fn mdps() -> Vec<FiniteMdp> {
    vec![
        load("two_state.json"),
        load("chain5.json"),
        load("schema_example.json"),
        FiniteMdp::random(6, 3, 0.9, 1).unwrap(),
        FiniteMdp::random(10, 4, 0.99, 2).unwrap(),
        FiniteMdp::random(3, 2, 0.0, 3).unwrap(),
    ]
}

/// A random stochastic policy (rows from normalized exponentials).
fn random_policy(mdp: &FiniteMdp, seed: u64) -> DMatrix<f64> {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let mut pi = DMatrix::from_fn(mdp.n_states(), mdp.n_actions(), |_, _| {
        -(1.0 - rng.random::<f64>()).ln()
    });
    for mut row in pi.row_iter_mut() {
        let s = row.sum();
        row /= s;
    }
    pi
}

#[test]
fn example_files_load_with_expected_shapes() {
    let two = load("two_state.json");
    assert_eq!((two.n_states(), two.n_actions(), two.gamma()), (2, 2, 0.9));
    assert_eq!(two.name(), "two-state");
    assert_eq!(two.id(), "two-state");
    assert!(two.terminal_states().is_empty());
    assert_eq!(two.p(1, 1, 0), 0.7);
    assert_eq!(two.reward(1, 0), 1.0);

    let chain = load("chain5.json");
    assert_eq!((chain.n_states(), chain.n_actions()), (5, 2));
    assert_eq!(chain.terminal_states(), vec![4]);
    assert!(chain.is_terminal(4) && !chain.is_terminal(3));
    assert_eq!(chain.initial(), &[1.0, 0.0, 0.0, 0.0, 0.0]);
    assert!(chain.description().unwrap().contains("chain"));

    let ex = load("schema_example.json");
    assert_eq!(ex.gamma(), 1.0);
    // Terminal rows are absorbing with zero reward.
    for a in 0..ex.n_actions() {
        assert_eq!(ex.p(2, a, 2), 1.0);
        assert_eq!(ex.reward(2, a), 0.0);
    }
}

#[test]
fn json_round_trip_preserves_the_mdp() {
    for mdp in mdps() {
        let back = FiniteMdp::from_json_str(&mdp.to_json_string()).unwrap();
        assert_eq!(back.to_spec(), mdp.to_spec(), "{}", mdp.name());
    }
}

#[test]
fn random_mdp_is_deterministic_in_its_seed() {
    let a = FiniteMdp::random(5, 3, 0.9, 42).unwrap().to_spec();
    let b = FiniteMdp::random(5, 3, 0.9, 42).unwrap().to_spec();
    let c = FiniteMdp::random(5, 3, 0.9, 43).unwrap().to_spec();
    assert_eq!(a, b);
    assert_ne!(a.transitions, c.transitions);
}

#[test]
fn policy_evaluation_satisfies_bellman_equation() {
    for mdp in mdps() {
        for pi in [
            uniform_policy(&mdp),
            random_policy(&mdp, 7),
            random_policy(&mdp, 8),
        ] {
            let v = policy_evaluation(&mdp, &pi).unwrap();
            let (p_pi, r_pi) = policy_matrix_and_reward(&mdp, &pi).unwrap();
            let residual = &v - (&r_pi + mdp.gamma() * &p_pi * &v);
            assert!(
                residual.amax() < 1e-10,
                "{}: {}",
                mdp.name(),
                residual.amax()
            );
            // Q from V averages back to V under the policy.
            let q = q_from_v(&mdp, &v).unwrap();
            let v_again = DVector::from_fn(mdp.n_states(), |s, _| q.row(s).dot(&pi.row(s)));
            assert!((&v_again - &v).amax() < 1e-10);
            for t in mdp.terminal_states() {
                assert_eq!(v[t], 0.0);
            }
        }
    }
}

#[test]
fn policy_matrix_rows_are_distributions() {
    for mdp in mdps() {
        let (p_pi, _) = policy_matrix_and_reward(&mdp, &random_policy(&mdp, 3)).unwrap();
        for row in p_pi.row_iter() {
            assert!((row.sum() - 1.0).abs() < 1e-12);
            assert!(row.iter().all(|&x| x >= 0.0));
        }
    }
}

#[test]
fn value_iteration_satisfies_optimality_and_matches_greedy_evaluation() {
    for mdp in mdps() {
        let tol = 1e-10;
        let (v_star, iters) = value_iteration(&mdp, tol, 1_000_000).unwrap();
        assert!(iters >= 1);
        let tv = bellman_optimality_backup(&mdp, &v_star).unwrap();
        assert!((&tv - &v_star).amax() < 1e-9, "{}", mdp.name());

        let q = q_star(&mdp, tol).unwrap();
        let pi = greedy_policy(&q);
        validate_policy(&mdp, &pi).unwrap();
        let v_greedy = policy_evaluation(&mdp, &pi).unwrap();
        assert!(
            (&v_greedy - &v_star).amax() < 1e-8,
            "{}: {}",
            mdp.name(),
            (&v_greedy - &v_star).amax()
        );

        let (pi_pi, v_pi, _) = policy_iteration(&mdp, 1000).unwrap();
        assert!((&v_pi - &v_star).amax() < 1e-8);
        assert!((policy_evaluation(&mdp, &pi_pi).unwrap() - &v_pi).amax() < 1e-12);
    }
}

#[test]
fn greedy_policy_wrt_q_star_is_not_improvable() {
    for mdp in mdps() {
        let pi = greedy_policy(&q_star(&mdp, 1e-11).unwrap());
        let v = policy_evaluation(&mdp, &pi).unwrap();
        let q = q_from_v(&mdp, &v).unwrap();
        for s in 0..mdp.n_states() {
            for a in 0..mdp.n_actions() {
                assert!(
                    q[(s, a)] <= v[s] + 1e-9,
                    "{}: Q({s},{a}) > V({s})",
                    mdp.name()
                );
            }
        }
        // And it is at least as good as any other policy tried.
        for seed in 0..5 {
            let other = policy_evaluation(&mdp, &random_policy(&mdp, seed)).unwrap();
            assert!(other.iter().zip(v.iter()).all(|(o, b)| *o <= b + 1e-9));
        }
    }
}

#[test]
fn greedy_policy_is_one_hot_with_low_index_ties() {
    let q = DMatrix::from_row_slice(3, 3, &[1.0, 3.0, 2.0, 5.0, 5.0, 0.0, -1.0, -2.0, -0.5]);
    let pi = greedy_policy(&q);
    let expected = DMatrix::from_row_slice(3, 3, &[0., 1., 0., 1., 0., 0., 0., 0., 1.]);
    assert_eq!(pi, expected);
}

#[test]
fn discounted_visitation_is_a_fixed_point_distribution() {
    for mdp in mdps().into_iter().filter(|m| m.gamma() < 1.0) {
        let pi = random_policy(&mdp, 11);
        let d = discounted_visitation(&mdp, &pi).unwrap();
        assert!((d.sum() - 1.0).abs() < 1e-10, "{}", mdp.name());
        assert!(d.iter().all(|&x| x >= -1e-14));
        let (p_pi, r_pi) = policy_matrix_and_reward(&mdp, &pi).unwrap();
        let nu = DVector::from_column_slice(mdp.initial());
        let g = mdp.gamma();
        let rhs = &nu * (1.0 - g) + g * p_pi.transpose() * &d;
        assert!((&d - rhs).amax() < 1e-10);
        // J = ν·V = d·r / (1 − γ).
        let j = expected_return(&mdp, &pi).unwrap();
        assert!((j - d.dot(&r_pi) / (1.0 - g)).abs() < 1e-9);
    }
}

#[test]
fn undiscounted_episodic_mdp_is_solvable() {
    let mdp = load("schema_example.json");
    let pi = uniform_policy(&mdp);
    let v = policy_evaluation(&mdp, &pi).unwrap();
    assert_eq!(v[2], 0.0);
    assert!(v[0].is_finite() && v[0] < 0.0 && v[1].is_finite() && v[1] < 0.0);
    let err = discounted_visitation(&mdp, &pi).unwrap_err().to_string();
    assert!(err.contains("gamma"), "{err}");
}

#[test]
fn exact_functions_reject_bad_inputs() {
    let mdp = load("two_state.json");
    let wrong_shape = DMatrix::from_element(3, 2, 0.5);
    let e = policy_evaluation(&mdp, &wrong_shape)
        .unwrap_err()
        .to_string();
    assert!(e.contains("pi") && e.contains("2×2"), "{e}");
    let bad_row = DMatrix::from_row_slice(2, 2, &[0.5, 0.4, 0.5, 0.5]);
    let e = expected_return(&mdp, &bad_row).unwrap_err().to_string();
    assert!(e.contains("pi[0]") && e.contains("sum to 1"), "{e}");
    let negative = DMatrix::from_row_slice(2, 2, &[1.5, -0.5, 0.5, 0.5]);
    let e = discounted_visitation(&mdp, &negative)
        .unwrap_err()
        .to_string();
    assert!(e.contains("pi[0][0]"), "{e}");
    let e = q_from_v(&mdp, &DVector::zeros(3)).unwrap_err().to_string();
    assert!(e.contains('v'), "{e}");
    assert!(value_iteration(&mdp, 0.0, 10).is_err());
    let e = value_iteration(&mdp, 1e-12, 3).unwrap_err().to_string();
    assert!(e.contains("max_iters"), "{e}");
    // γ = 1 without terminal states: policy evaluation has no solution.
    let undiscounted = mdp.with_gamma(1.0).unwrap();
    let e = policy_evaluation(&undiscounted, &uniform_policy(&undiscounted))
        .unwrap_err()
        .to_string();
    assert!(e.contains("gamma") && e.contains("terminal"), "{e}");
    assert!(mdp.with_gamma(1.5).is_err());
}

/// Discounted return of one episode of `env` under `pi`.
fn episode_return(
    env: &mut impl Env,
    pi: &DMatrix<f64>,
    gamma: f64,
    rng: &mut Xoshiro256PlusPlus,
) -> f64 {
    let mut obs = vec![0.0];
    env.observe(&mut obs);
    let (mut g, mut discount) = (0.0, 1.0);
    loop {
        let s = obs[0] as usize;
        let u: f64 = rng.random();
        let mut cum = 0.0;
        let mut a = pi.ncols() - 1;
        for (j, &w) in pi.row(s).iter().enumerate() {
            cum += w;
            if u < cum {
                a = j;
                break;
            }
        }
        let out = env.step_into(&Action::Discrete(a), &mut obs).unwrap();
        g += discount * out.reward;
        discount *= gamma;
        if out.done() {
            return g;
        }
    }
}

/// Mean and standard error of a sample.
fn mean_se(x: &[f64]) -> (f64, f64) {
    let n = x.len() as f64;
    let mean = x.iter().sum::<f64>() / n;
    let var = x.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0);
    (mean, (var / n).sqrt())
}

#[test]
fn monte_carlo_return_matches_policy_evaluation() {
    let episodes = 20_000;

    // Episodic chain: episodes end at the terminal state (a time limit that is never reached
    // in practice guards against a runaway loop; its bias bound is included below).
    let chain = load("chain5.json");
    let pi = random_policy(&chain, 5);
    let v = policy_evaluation(&chain, &pi).unwrap();
    let horizon = 2000;
    let mut env = TimeLimit::new(chain.clone(), horizon).unwrap();
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(99);
    env.reset(Some(2024));
    let returns: Vec<f64> = (0..episodes)
        .map(|_| {
            env.reset(None);
            episode_return(&mut env, &pi, chain.gamma(), &mut rng)
        })
        .collect();
    let (mean, se) = mean_se(&returns);
    let bias = chain.gamma().powi(horizon as i32) * 0.8 / (1.0 - chain.gamma());
    assert!(
        (mean - v[0]).abs() <= 4.0 * se + bias,
        "chain: MC {mean} ± {se} vs V(0) = {}",
        v[0]
    );
    // Start state 0 is deterministic, so J = V(0).
    assert!((expected_return(&chain, &pi).unwrap() - v[0]).abs() < 1e-12);

    // Continuing random MDP from a chosen start state, truncated where γ^H is negligible.
    let mdp = FiniteMdp::random(6, 3, 0.9, 17).unwrap();
    let pi = random_policy(&mdp, 6);
    let v = policy_evaluation(&mdp, &pi).unwrap();
    let horizon = 250;
    let bias = mdp.gamma().powi(horizon as i32) / (1.0 - mdp.gamma());
    let mut env = TimeLimit::new(mdp.clone(), horizon).unwrap();
    env.reset(Some(7));
    let s0 = 2;
    let returns: Vec<f64> = (0..episodes)
        .map(|_| {
            env.reset(None);
            env.set_state(&[s0 as f64]).unwrap();
            episode_return(&mut env, &pi, mdp.gamma(), &mut rng)
        })
        .collect();
    let (mean, se) = mean_se(&returns);
    assert!(
        (mean - v[s0]).abs() <= 4.0 * se + bias,
        "random: MC {mean} ± {se} vs V({s0}) = {}",
        v[s0]
    );

    // And J = ν·V from the sampled initial distribution.
    let j = expected_return(&mdp, &pi).unwrap();
    let returns: Vec<f64> = (0..episodes)
        .map(|_| {
            env.reset(None);
            episode_return(&mut env, &pi, mdp.gamma(), &mut rng)
        })
        .collect();
    let (mean, se) = mean_se(&returns);
    assert!(
        (mean - j).abs() <= 4.0 * se + bias,
        "J: MC {mean} ± {se} vs {j}"
    );
}

#[test]
fn initial_distribution_is_sampled_faithfully() {
    let mut mdp = FiniteMdp::random(4, 2, 0.9, 5).unwrap();
    let n = 40_000;
    let mut counts = [0usize; 4];
    mdp.reset(Some(1));
    for _ in 0..n {
        counts[mdp.reset(None)[0] as usize] += 1;
    }
    for (s, &c) in counts.iter().enumerate() {
        let p = mdp.initial()[s];
        let se = (p * (1.0 - p) / n as f64).sqrt();
        assert!(
            (c as f64 / n as f64 - p).abs() <= 4.0 * se + 1e-12,
            "state {s}"
        );
    }
}

fn trajectory(env: &mut impl Env, seed: u64, actions: &[usize]) -> Vec<(f64, f64, bool)> {
    let mut out = vec![(env.reset(Some(seed))[0], 0.0, false)];
    for &a in actions {
        let step = env.step(&Action::Discrete(a)).unwrap();
        out.push((step.obs[0], step.reward, step.terminated));
        if step.terminated || step.truncated {
            env.reset(None);
        }
    }
    out
}

#[test]
fn env_same_seed_same_trajectory() {
    let actions: Vec<usize> = (0..300).map(|i| (i * 7 + i / 3) % 3).collect();
    let mut a = FiniteMdp::random(8, 3, 0.9, 3).unwrap();
    let mut b = a.clone();
    let ta = trajectory(&mut a, 123, &actions);
    let tb = trajectory(&mut b, 123, &actions);
    assert_eq!(ta, tb);
    let tc = trajectory(&mut b, 124, &actions);
    assert_ne!(ta, tc);
    // A fresh reset with the same seed replays the stream.
    assert_eq!(trajectory(&mut a, 123, &actions), ta);
    for (obs, _, _) in &ta {
        assert!(a.observation_space().contains(&[*obs]));
    }
}

#[test]
fn env_rejects_invalid_actions_and_steps_after_termination() {
    let mut env = load("chain5.json");
    // Not reset yet.
    assert!(env.step(&Action::Discrete(0)).is_err());
    env.reset(Some(0));
    let e = env.step(&Action::Discrete(2)).unwrap_err().to_string();
    assert!(e.contains("action"), "{e}");
    assert!(env.step(&Action::Continuous(vec![0.0])).is_err());
    // Still usable after a rejected action.
    env.step(&Action::Discrete(1)).unwrap();

    // From state 3, keep moving right until the goal is reached.
    env.set_state(&[3.0]).unwrap();
    let mut steps = 0;
    loop {
        let st = env.step(&Action::Discrete(1)).unwrap();
        assert!(!st.truncated);
        steps += 1;
        if st.terminated {
            assert_eq!(st.obs, vec![4.0]);
            break;
        }
        assert!(steps < 10_000);
    }
    let e = env.step(&Action::Discrete(1)).unwrap_err();
    assert!(matches!(e, Error::EnvUsage { .. }), "{e}");
    assert!(env.set_state(&[5.0]).is_err());
    assert!(env.set_state(&[1.5]).is_err());
    assert!(env.set_state(&[1.0, 2.0]).is_err());
    env.set_state(&[1.0]).unwrap();
    assert_eq!(env.state(), vec![1.0]);
    assert_eq!(env.current_state(), 1);
    env.step(&Action::Discrete(0)).unwrap();
}

const VALID: &str = r#"{
  "name": "tiny",
  "n_states": 2,
  "n_actions": 2,
  "gamma": 0.9,
  "initial": [1.0, 0.0],
  "transitions": [
    [[0.5, 0.5], [0.0, 1.0]],
    [[0.0, 1.0], [0.0, 1.0]]
  ],
  "rewards": [[1.0, 0.0], [0.0, 0.0]],
  "terminal": [1]
}"#;

#[test]
fn valid_inline_json_loads() {
    let mdp = FiniteMdp::from_json_str(VALID).unwrap();
    assert_eq!(mdp.terminal_states(), vec![1]);
    let v = policy_evaluation(&mdp, &uniform_policy(&mdp)).unwrap();
    // V(0) = 0.5 + 0.9 * 0.25 * V(0)  ⇒  V(0) = 0.5 / 0.775.
    assert!((v[0] - 0.5 / 0.775).abs() < 1e-12);
}

#[test]
fn bad_json_is_rejected_naming_the_field() {
    let cases: Vec<(&str, String, &str)> = vec![
        ("truncated", VALID[..VALID.len() / 2].to_string(), "line"),
        (
            "truncated names field",
            VALID[..150].to_string(),
            "transitions",
        ),
        (
            "malformed",
            VALID.replace("\"gamma\": 0.9,", "\"gamma\": 0.9,,"),
            "line",
        ),
        ("not an object", "[1, 2, 3]".to_string(), "mdp"),
        (
            "missing field",
            VALID.replace("\"gamma\": 0.9,", ""),
            "gamma",
        ),
        (
            "unknown field",
            VALID.replace("\"rewards\"", "\"rewardz\""),
            "rewardz",
        ),
        (
            "transitions wrong shape (states)",
            VALID.replace(
                "[[0.5, 0.5], [0.0, 1.0]],\n    [[0.0, 1.0], [0.0, 1.0]]",
                "[[0.5, 0.5], [0.0, 1.0]]",
            ),
            "transitions = 1 entry: must have n_states = 2",
        ),
        (
            "transitions wrong shape (row length)",
            VALID.replace("[[0.5, 0.5], [0.0, 1.0]]", "[[0.5, 0.5], [0.0, 0.5, 0.5]]"),
            "transitions[0][1]",
        ),
        (
            "transitions not a list",
            VALID.replace("[[0.5, 0.5], [0.0, 1.0]]", "[[0.5, 0.5], 7]"),
            "transitions[0][1]",
        ),
        (
            "negative probability",
            VALID.replace("[[0.5, 0.5], [0.0, 1.0]]", "[[1.5, -0.5], [0.0, 1.0]]"),
            "transitions[0][0][0]",
        ),
        (
            "row not summing to 1",
            VALID.replace("[[0.5, 0.5], [0.0, 1.0]]", "[[0.5, 0.4], [0.0, 1.0]]"),
            "transitions[0][0]",
        ),
        ("gamma 1.5", VALID.replace("0.9,", "1.5,"), "gamma"),
        (
            "gamma as string",
            VALID.replace("0.9,", "\"NaN\","),
            "gamma",
        ),
        ("gamma huge", VALID.replace("0.9,", "1e400,"), "gamma"),
        (
            "probability huge",
            VALID.replace("[[0.5, 0.5], [0.0, 1.0]]", "[[1e999, 0.5], [0.0, 1.0]]"),
            "transitions",
        ),
        (
            "initial NaN literal",
            VALID.replace("[1.0, 0.0]", "[NaN, 0.0]"),
            "initial",
        ),
        (
            "initial wrong length",
            VALID.replace("[1.0, 0.0]", "[1.0]"),
            "initial",
        ),
        (
            "initial sums to 0.5",
            VALID.replace("[1.0, 0.0]", "[0.5, 0.0]"),
            "initial",
        ),
        (
            "initial on terminal",
            VALID.replace("[1.0, 0.0]", "[0.5, 0.5]"),
            "initial[1]",
        ),
        (
            "terminal out of range",
            VALID.replace("[1]\n", "[2]\n"),
            "terminal[0]",
        ),
        (
            "terminal duplicated",
            VALID.replace("[1]\n", "[1, 1]\n"),
            "terminal[1]",
        ),
        (
            "terminal negative",
            VALID.replace("[1]\n", "[-1]\n"),
            "terminal[0]",
        ),
        (
            "n_states 0",
            VALID.replace("\"n_states\": 2", "\"n_states\": 0"),
            "n_states",
        ),
        (
            "n_states fractional",
            VALID.replace("\"n_states\": 2", "\"n_states\": 2.5"),
            "n_states",
        ),
        (
            "n_actions mismatch",
            VALID.replace("\"n_actions\": 2", "\"n_actions\": 3"),
            "n_actions",
        ),
        (
            "reward wrong shape",
            VALID.replace("[[1.0, 0.0], [0.0, 0.0]]", "[[1.0, 0.0], [0.0]]"),
            "rewards[1]",
        ),
        (
            "reward not a number",
            VALID.replace("[[1.0, 0.0], [0.0, 0.0]]", "[[1.0, null], [0.0, 0.0]]"),
            "rewards[0][1]",
        ),
        ("name empty", VALID.replace("\"tiny\"", "\"\""), "name"),
        ("name not a string", VALID.replace("\"tiny\"", "3"), "name"),
    ];
    assert!(cases.len() >= 12);
    for (label, text, field) in &cases {
        match FiniteMdp::from_json_str(text) {
            Ok(_) => panic!("{label}: accepted"),
            Err(e) => {
                let msg = e.to_string();
                assert!(
                    msg.contains(field),
                    "{label}: {msg:?} does not name {field:?}"
                );
            }
        }
    }
    // Syntax errors are JSON errors with a position; schema errors are Invalid.
    let e = FiniteMdp::from_json_str(&cases[0].1).unwrap_err();
    assert!(
        matches!(&e, Error::Json { what, .. } if what == "mdp"),
        "{e}"
    );
    assert!(e.to_string().contains("column"), "{e}");
    let e = FiniteMdp::from_json_str(&VALID.replace("0.9,", "1.5,")).unwrap_err();
    assert_eq!(e.to_string(), "gamma = 1.5: must be in [0, 1]");
    let e = FiniteMdp::from_json_str(
        &VALID.replace("[[0.5, 0.5], [0.0, 1.0]]", "[[0.5, 0.5], [0.5, 0.4]]"),
    )
    .unwrap_err();
    assert_eq!(
        e.to_string(),
        "transitions[0][1] = [0.5, 0.4]: each row must sum to 1 within 1e-9 (this one sums to 0.9)"
    );
}

#[test]
fn missing_file_is_an_io_error() {
    let e = FiniteMdp::from_json_file(format!("{DATA}/no_such_file.json")).unwrap_err();
    assert!(matches!(e, Error::Io { .. }), "{e}");
}

#[test]
fn checked_constructor_reports_shapes() {
    let spec = FiniteMdp::from_json_str(VALID).unwrap().to_spec();
    let mut bad = spec.clone();
    bad.transitions[1].pop();
    let e = FiniteMdp::new(bad).unwrap_err().to_string();
    assert_eq!(
        e,
        "transitions[1] = 1 entry: must have n_actions = 2 entries"
    );
    let mut bad = spec.clone();
    bad.rewards.push(vec![0.0, 0.0]);
    let e = FiniteMdp::new(bad).unwrap_err().to_string();
    assert!(
        e.starts_with("rewards = 3 entries: must have n_states = 2"),
        "{e}"
    );
    let mut bad: FiniteMdpSpec = spec;
    bad.rewards[0][0] = f64::INFINITY;
    let e = FiniteMdp::new(bad).unwrap_err().to_string();
    assert!(e.contains("rewards[0][0]"), "{e}");
}

#[test]
fn file_errors_carry_the_field_path_and_serdes_error() {
    let e = FiniteMdp::from_json_str(&VALID.replace("[[0.5, 0.5], [0.0, 1.0]]", "[[0.5, 0.5], 7]"))
        .unwrap_err();
    match &e {
        Error::Json { what, path, .. } => {
            assert_eq!(what, "mdp");
            assert_eq!(path, "transitions[0][1]");
        }
        other => panic!("{other}"),
    }
    assert_eq!(
        e.to_string(),
        "mdp: transitions[0][1]: invalid type: integer `7`, expected a sequence at line 8 column 18"
    );
    let source = std::error::Error::source(&e).expect("serde_json's error is kept");
    let json = source
        .downcast_ref::<serde_json::Error>()
        .expect("a serde_json::Error");
    assert!(json.is_data() && json.line() == 8, "{json}");

    let e = FiniteMdp::from_json_str(&VALID.replace("\"rewards\"", "\"rewardz\""))
        .unwrap_err()
        .to_string();
    assert!(
        e.starts_with("mdp: rewardz: unknown field `rewardz`, expected one of `name`, "),
        "{e}"
    );
    let e = FiniteMdp::from_json_str(&format!("{VALID} {{}}"))
        .unwrap_err()
        .to_string();
    assert!(e == "mdp: trailing characters at line 13 column 3", "{e}");
    // An absent or null list of terminal states is an empty one.
    for text in [
        VALID.replace("\"terminal\": [1]", "\"terminal\": null"),
        VALID.replace(",\n  \"terminal\": [1]", ""),
    ] {
        let mdp = FiniteMdp::from_json_str(&text).unwrap();
        assert!(mdp.terminal_states().is_empty());
    }
}

#[test]
fn random_mdps_refuse_bad_arguments() {
    let e = FiniteMdp::random(0, 2, 0.9, 1).unwrap_err().to_string();
    assert_eq!(e, "n_states = 0: must be at least 1");
    let e = FiniteMdp::random(3, 0, 0.9, 1).unwrap_err().to_string();
    assert_eq!(e, "n_actions = 0: must be at least 1");
    let e = FiniteMdp::random(3, 2, 1.5, 1).unwrap_err().to_string();
    assert_eq!(e, "gamma = 1.5: must be in [0, 1]");
}
