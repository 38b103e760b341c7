//! Chapter 5 — model-based RL with Dyna. The lecture's and Sutton & Barto's claims, checked:
//!
//! - the mazes are S&B's: the Dyna maze's shortest path is 14 steps, and value iteration on the
//!   maze as a finite MDP agrees (`V*(start) = γ¹³`); the blocking maze's path grows from 10 to 16
//!   steps after 1000 steps, the shortcut maze's shrinks from 16 to 10 after 3000;
//! - the MLE model is the empirical frequency table and samples from it; the last-seen model is
//!   deterministic; on a deterministic maze the two give the same run, bit for bit;
//! - acting and planning use separate random streams, so the first episode — all of it, since
//!   every reward before the goal is 0 and `Q` stays 0 — is the same real trajectory for every
//!   number of planning steps;
//! - Figure 8.2: the first episode is a random walk (its mean over runs agrees with the exact
//!   expected hitting time, 868.7 steps); then the more planning the sooner the paths are near
//!   optimal — about episode 3 for p = 50, 5 for p = 5, 25 for p = 0 in the book;
//! - Figures 8.4 and 8.5: Dyna-Q+ collects more reward than Dyna-Q after the blocking maze
//!   changes, and only Dyna-Q+ finds the shortcut.
//!
//! Every sample comes from fixed seeds; the tolerances are multiples of standard errors computed
//! from the same samples, or the book's episode counts with the margins argued at each assert.

use rlbook::env::tabular::{FiniteMdp, GridMaze};
use rlbook::env::{Action, Env};
use rlbook::exact::value_iteration;
use rlbook::experiments::ch05::*;
use rlbook::experiments::common::run_seed;
use rlbook::mbrl::dyna::{
    DynaConfig, DynaQ, LastSeenModel, MleModel, ModelKind, Outcome, TabularModel, Transition,
};
use rlbook::seeded;
use rlbook::stats::mean_se;

/// Steps `env` with random actions for `steps` steps (restarting at the goal).
fn random_steps(env: &mut GridMaze, steps: usize) {
    let mut rng = seeded(0);
    env.reset(Some(0));
    for _ in 0..steps {
        let a = rand::RngExt::random_range(&mut rng, 0..4);
        if env.step(&Action::Discrete(a)).unwrap().terminated {
            env.reset(None);
        }
    }
}

#[test]
fn the_mazes_are_sutton_and_bartos() {
    let maze = GridMaze::dyna_maze();
    assert_eq!((maze.rows(), maze.cols()), (6, 9));
    assert_eq!(maze.start(), maze.state_of(2, 0));
    assert_eq!(maze.goal(), maze.state_of(0, 8));
    let walls: Vec<usize> = (0..54).filter(|&s| maze.is_wall(s)).collect();
    let expected: Vec<usize> = [(0, 7), (1, 2), (1, 7), (2, 2), (2, 7), (3, 2), (4, 5)]
        .iter()
        .map(|&(r, c)| maze.state_of(r, c))
        .collect();
    assert_eq!(walls, expected);
    assert_eq!(maze.shortest_path(), Some(14));
    // Exact: with reward 1 on entering the goal, V*(start) = γ^(L−1) for the shortest length L.
    let (v, _) = value_iteration(&maze.to_finite_mdp(0.95).unwrap(), 1e-12, 10_000).unwrap();
    assert!((v[maze.start()] - 0.95f64.powi(13)).abs() < 1e-10);
    // Bumping into a wall or the edge stays put; the goal pays 1 and ends the episode.
    assert_eq!(maze.next(maze.start(), 2), (maze.start(), 0.0, false));
    assert_eq!(maze.next(maze.state_of(1, 8), 0), (maze.goal(), 1.0, true));
    assert_eq!(
        maze.next(maze.state_of(2, 1), 3),
        (maze.state_of(2, 1), 0.0, false)
    );

    for (mut maze, before, after) in [
        (GridMaze::blocking_maze(), 10, 16),
        (GridMaze::shortcut_maze(), 16, 10),
    ] {
        let at = maze.change_at().unwrap();
        random_steps(&mut maze, at);
        assert_eq!(maze.shortest_path(), Some(before), "{}", maze.id());
        random_steps(&mut maze, at + 1);
        assert_eq!(maze.shortest_path(), Some(after), "{}", maze.id());
        // A seeded reset restarts the world.
        maze.reset(Some(1));
        assert_eq!(maze.shortest_path(), Some(before));
    }
}

#[test]
fn the_mle_model_is_the_table_of_empirical_frequencies() {
    // Real transitions from a random stochastic MDP, counted here independently of the model.
    let mut mdp = FiniteMdp::random(4, 2, 0.9, 3).unwrap();
    let mut model = MleModel::new(4, 2);
    let mut counts = vec![[[0usize; 4]; 2]; 4];
    let mut rng = seeded(5);
    let mut s = mdp.reset(Some(9))[0] as usize;
    let steps = 20_000;
    for _ in 0..steps {
        let a = rand::RngExt::random_range(&mut rng, 0..2);
        let out = mdp.step(&Action::Discrete(a)).unwrap();
        let s2 = out.obs[0] as usize;
        model.update(
            s,
            a,
            Outcome {
                reward: out.reward,
                next: s2,
                terminal: out.terminated,
            },
        );
        counts[s][a][s2] += 1;
        s = s2;
    }
    for s in 0..4 {
        for a in 0..2 {
            let n: usize = counts[s][a].iter().sum();
            assert_eq!(model.count(s, a), n);
            // FiniteMdp pays the expected reward R(s,a), so the mean reward is exactly it.
            assert!((model.r(s, a) - mdp.reward(s, a)).abs() < 1e-12);
            let mut total = 0.0;
            for (s2, &c) in counts[s][a].iter().enumerate() {
                let p_hat = model.p(s, a, s2);
                assert_eq!(p_hat, c as f64 / n as f64);
                total += p_hat;
                // ...and it estimates P: within 4.5 binomial standard errors (Bonferroni over
                // the 32 entries at a family-wise level of 2e-4).
                let p = mdp.p(s, a, s2);
                let se = (p * (1.0 - p) / n as f64).sqrt();
                assert!((p_hat - p).abs() <= 4.5 * se + 1e-12, "P̂ {p_hat} vs P {p}");
            }
            assert!((total - 1.0).abs() < 1e-12);
            // Samples follow P̂: frequencies within 4.5 standard errors.
            let draws = 20_000;
            let mut freq = [0usize; 4];
            let mut plan = seeded(7);
            for _ in 0..draws {
                freq[model.sample(s, a, &mut plan).unwrap().next] += 1;
            }
            for (s2, &hits) in freq.iter().enumerate() {
                let p_hat = model.p(s, a, s2);
                let se = (p_hat * (1.0 - p_hat) / draws as f64).sqrt();
                let f = hits as f64 / draws as f64;
                assert!((f - p_hat).abs() <= 4.5 * se + 1e-12, "{f} vs P̂ {p_hat}");
            }
        }
    }
}

#[test]
fn the_last_seen_model_is_deterministic() {
    let mut model = LastSeenModel::new(3, 2);
    let mut rng = seeded(1);
    assert!(model.sample(0, 1, &mut rng).is_none());
    let first = Outcome {
        reward: 0.5,
        next: 2,
        terminal: false,
    };
    let last = Outcome {
        reward: 1.0,
        next: 1,
        terminal: true,
    };
    model.update(0, 1, first);
    model.update(0, 1, last);
    let before = rng.clone();
    for _ in 0..100 {
        assert_eq!(model.sample(0, 1, &mut rng), Some(last));
    }
    assert_eq!(rng, before, "sampling draws no random numbers");
    assert_eq!((model.p(0, 1, 1), model.p(0, 1, 2)), (1.0, 0.0));
    assert_eq!((model.r(0, 1), model.count(0, 1)), (1.0, 2));
}

/// The real transitions and the final `Q` of `episodes` episodes of `config` on the Dyna maze.
fn trajectory(config: &DynaConfig, episodes: usize) -> (Vec<Transition>, DynaQ) {
    let mut env = GridMaze::dyna_maze();
    let mut agent = DynaQ::for_env(config, &env).unwrap();
    let mut steps = Vec::new();
    while agent.logs().len() < episodes {
        steps.push(agent.step(&mut env).unwrap());
    }
    (steps, agent)
}

#[test]
fn on_a_deterministic_maze_mle_and_last_seen_give_the_same_run() {
    let mle = trajectory(
        &DynaConfig {
            model: ModelKind::Mle,
            ..maze_config(5)
        },
        10,
    );
    let last_seen = trajectory(&maze_config(5), 10);
    assert_eq!(mle.0, last_seen.0);
    assert_eq!(mle.1.q(), last_seen.1.q());
}

#[test]
fn planning_does_not_change_the_first_real_episode() {
    for seed in 1..=10 {
        let runs: Vec<(Vec<Transition>, DynaQ)> = PLANNING_STEPS
            .iter()
            .map(|&p| {
                trajectory(
                    &DynaConfig {
                        seed,
                        ..maze_config(p)
                    },
                    1,
                )
            })
            .collect();
        let (first, agent0) = &runs[0];
        // Until the goal the rewards are 0: Q stays all zero, whatever the planning.
        assert!(first[..first.len() - 1].iter().all(|t| t.reward == 0.0));
        assert_eq!(first.last().unwrap().reward, 1.0);
        // Without planning, the goal step made the episode's one nonzero update.
        assert_eq!(agent0.q().iter().filter(|&&q| q != 0.0).count(), 1);
        for (p, (steps, _)) in PLANNING_STEPS.iter().zip(&runs).skip(1) {
            assert_eq!(
                steps, first,
                "seed {seed}: p = {p} changed the first episode"
            );
        }
    }
}

#[test]
fn figure_8_2_planning_shortens_the_episodes() {
    let runs = 30;
    let results: Vec<(usize, Vec<Vec<usize>>)> = PLANNING_STEPS
        .iter()
        .map(|&p| (p, dyna_maze_runs(&maze_config(p), runs, 50, 1).unwrap()))
        .collect();
    // Common random numbers: every p has the same first episode in each run.
    for (_, r) in &results[1..] {
        let firsts = |r: &Vec<Vec<usize>>| r.iter().map(|x| x[0]).collect::<Vec<_>>();
        assert_eq!(firsts(r), firsts(&results[0].1));
    }
    // The first episode is a random walk of hundreds of steps: with more runs (first episodes
    // only), its mean agrees with the exact expected hitting time within 4 standard errors.
    let walk = random_walk_steps(&GridMaze::dyna_maze()).unwrap();
    assert!(walk > 500.0, "exact random walk {walk}");
    let firsts: Vec<f64> = dyna_maze_runs(&maze_config(0), 400, 1, 2)
        .unwrap()
        .iter()
        .map(|r| r[0] as f64)
        .collect();
    let (m, se) = mean_se(&firsts);
    assert!(
        (m - walk).abs() < 4.0 * se,
        "first episode {m:.1} ± {se:.1} vs exact {walk:.1}"
    );

    // The book's episode counts: near-optimal (< 20 steps on average) by about the 3rd episode
    // for p = 50, the 5th for p = 5, the 25th for p = 0. The margins: one episode for p = 50 and
    // three for p = 5 (30 runs give a standard error of about 0.5–1.5 steps at those episodes,
    // so the mean can cross 20 an episode or two from the book's), and 10 either side for p = 0,
    // whose mean creeps down to 20 with a standard error of 2–3 steps for tens of episodes.
    let first = |k: usize| first_episode_below(&mean_steps(&results[k].1), NEAR_OPTIMAL_STEPS);
    let (e0, e5, e50) = (first(0), first(1), first(2));
    println!("first episode under 20 steps: p=0 {e0:?}, p=5 {e5:?}, p=50 {e50:?}");
    assert!(e50.is_some_and(|e| (2..=4).contains(&e)), "p = 50: {e50:?}");
    assert!(e5.is_some_and(|e| (3..=8).contains(&e)), "p = 5: {e5:?}");
    assert!(e0.is_some_and(|e| (15..=35).contains(&e)), "p = 0: {e0:?}");

    // The ordering, paired by run, far outside the noise: total steps over episodes 2–10.
    let early = |k: usize| -> Vec<f64> {
        results[k]
            .1
            .iter()
            .map(|r| r[1..10].iter().sum::<usize>() as f64)
            .collect()
    };
    for (more, less) in [(2, 1), (1, 0)] {
        let gap: Vec<f64> = early(less)
            .iter()
            .zip(early(more))
            .map(|(a, b)| a - b)
            .collect();
        let (m, se) = mean_se(&gap);
        assert!(
            m > 5.0 * se,
            "p = {} vs p = {}: {m:.1} ± {se:.1} fewer steps",
            results[more].0,
            results[less].0
        );
    }
    // Clearly near optimal at the end: every p averages under 20 steps over episodes 41–50.
    for (p, r) in &results {
        let late: Vec<f64> = r
            .iter()
            .map(|x| x[40..].iter().sum::<usize>() as f64 / 10.0)
            .collect();
        let (m, se) = mean_se(&late);
        assert!(
            m + 4.0 * se < NEAR_OPTIMAL_STEPS,
            "p = {p}: {m:.1} ± {se:.1}"
        );
    }
}

#[test]
fn the_runs_do_not_depend_on_the_thread_count() {
    let config = maze_config(5);
    let parallel = dyna_maze_runs(&config, 8, 10, 3).unwrap();
    let single = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap()
        .install(|| dyna_maze_runs(&config, 8, 10, 3).unwrap());
    assert_eq!(parallel, single);
}

/// The after-change reward of Dyna-Q+ minus Dyna-Q, paired by run: `(mean, standard error)`.
fn plus_gain(experiment: &ChangingMaze, runs: usize) -> ((f64, f64), Vec<Vec<Vec<f64>>>) {
    let at = experiment.maze.change_at().unwrap();
    let curves: Vec<Vec<Vec<f64>>> = experiment
        .agents
        .iter()
        .map(|(_, c)| changing_maze_runs(experiment, c, runs, 1).unwrap())
        .collect();
    let after = |r: &Vec<f64>| r[r.len() - 1] - r[at - 1];
    let gap: Vec<f64> = curves[0]
        .iter()
        .zip(&curves[1])
        .map(|(q, plus)| after(plus) - after(q))
        .collect();
    (mean_se(&gap), curves)
}

#[test]
fn dyna_q_plus_adapts_to_the_blocking_maze_faster() {
    let experiment = blocking();
    let ((m, se), curves) = plus_gain(&experiment, 30);
    assert!(
        m > 4.0 * se,
        "Dyna-Q+ − Dyna-Q after the block: {m:.1} ± {se:.1}"
    );
    // Both find the new path: reward keeps coming after the change.
    for (k, c) in curves.iter().enumerate() {
        let after: Vec<f64> = c.iter().map(|r| r[r.len() - 1] - r[999]).collect();
        let (m, se) = mean_se(&after);
        assert!(m > 4.0 * se, "agent {k}: {m:.1} ± {se:.1} after the block");
    }
}

/// The number of greedy steps from the start to the goal under `agent`'s `Q` in `maze`'s current
/// walls, `None` if the greedy path loops.
fn greedy_path(agent: &DynaQ, maze: &GridMaze) -> Option<usize> {
    let mut s = maze.start();
    for steps in 1..=100 {
        let row = agent.q().row(s);
        let a = (0..4).max_by(|&a, &b| row[a].total_cmp(&row[b])).unwrap();
        let (s2, _, done) = maze.next(s, a);
        if done {
            return Some(steps);
        }
        s = s2;
    }
    None
}

#[test]
fn only_dyna_q_plus_finds_the_shortcut() {
    let experiment = shortcut();
    let ((m, se), _) = plus_gain(&experiment, 30);
    assert!(
        m > 5.0 * se,
        "Dyna-Q+ − Dyna-Q after the shortcut opens: {m:.1} ± {se:.1}"
    );
    // At the end, Dyna-Q+'s greedy path takes the shortcut (10 steps) and Dyna-Q's the old path
    // (16 steps), in nearly every run.
    let runs = 10;
    let mut lengths = [Vec::new(), Vec::new()];
    for (k, (_, config)) in experiment.agents.iter().enumerate() {
        for r in 0..runs {
            let mut env = experiment.maze.clone();
            let config = DynaConfig {
                seed: run_seed(1, r),
                ..config.clone()
            };
            let mut agent = DynaQ::for_env(&config, &env).unwrap();
            agent.run_steps(&mut env, experiment.steps).unwrap();
            lengths[k].push(greedy_path(&agent, &env));
        }
    }
    println!(
        "greedy paths at the end: Dyna-Q {:?}, Dyna-Q+ {:?}",
        lengths[0], lengths[1]
    );
    let count = |k: usize, len: usize| lengths[k].iter().filter(|&&l| l == Some(len)).count();
    assert!(count(0, 16) >= runs - 1, "Dyna-Q: {:?}", lengths[0]);
    assert!(count(1, 10) >= runs - 1, "Dyna-Q+: {:?}", lengths[1]);
}

#[test]
fn bad_configurations_are_rejected() {
    let bad = [
        (
            DynaConfig {
                alpha: 0.0,
                ..DynaConfig::default()
            },
            "alpha = 0: must be in (0, 1]",
        ),
        (
            DynaConfig {
                epsilon: 1.5,
                ..DynaConfig::default()
            },
            "epsilon = 1.5",
        ),
        (
            DynaConfig {
                kappa: -1.0,
                ..DynaConfig::default()
            },
            "kappa = -1",
        ),
    ];
    for (config, needle) in bad {
        let msg = DynaQ::new(&config, 4, 2).err().unwrap().to_string();
        assert!(msg.contains(needle), "{msg}");
    }
    let cartpole = rlbook::env::make("cartpole").unwrap();
    let msg = DynaQ::for_env(&DynaConfig::default(), cartpole.as_ref())
        .err()
        .unwrap()
        .to_string();
    assert!(msg.contains("discrete observations"), "{msg}");
}

// ---------------------------------------------------------------------------------------------
// Dyna with a learned continuous model. The claims checked below:
//
// - linear least squares on [s, a, 1] recovers an exactly linear system to rounding;
// - the pendulums' reward is the known function of the observation that the imagined rollouts
//   use, and the "perfect model" (the true simulator restarted at visited states) reproduces the
//   recorded real transitions bit for bit;
// - the MLP model's held-out one-step error falls with the amount of data;
// - open-loop k-step errors grow with k (errors compound: ρP̂ᵏ drifts from ρPᵏ);
// - at equal real samples, Dyna with the MLP model beats model-free TRPO on Pendulum-v1.

use rlbook::mbrl::dyna_continuous::{ContinuousDyna, ContinuousDynaConfig, DynaModel};
use rlbook::mbrl::env_model::{
    fit_model, pendulum_reward, record_transitions, LinearModel, MlpModelConfig, ModelClass,
    ModelEnv, RewardSource, Transitions, World,
};
use rlbook::pg::reinforce::Reinforce;

/// The chapter planner's initial policy on `env` for `seed` (what the first real batch of a
/// Dyna run is played with).
fn initial_policy(env: &str, seed: u64) -> rlbook::policy::MlpPolicy {
    let config = rlbook::pg::reinforce::ReinforceConfig {
        seed,
        ..rlbook::presets::dyna_planner(env)
    };
    Reinforce::with_env(&config, rlbook::env::make(env).unwrap())
        .unwrap()
        .state
        .policy
}

/// `episodes` real episodes of the initial policy, from reset seeds `seed..`.
fn pendulum_data(env: &str, seed: u64, episodes: usize) -> Transitions {
    let mut real = rlbook::env::make(env).unwrap();
    let policy = initial_policy(env, seed);
    record_transitions(real.as_mut(), &policy, episodes, seed, &mut seeded(seed))
        .unwrap()
        .0
}

#[test]
fn linear_least_squares_recovers_a_linear_system() {
    // s' = A s + B a + c and r = wᵀs + vᵀa + e, with 3-d states and 2-d actions drawn at random:
    // the model's targets Δs = (A − I) s + B a + c and r are exactly linear in [s, a, 1].
    let mut rng = seeded(3);
    let mut u = || rand::RngExt::random_range(&mut rng, -1.0..1.0);
    let a: Vec<Vec<f64>> = (0..3).map(|_| (0..3).map(|_| u()).collect()).collect();
    let b: Vec<Vec<f64>> = (0..3).map(|_| (0..2).map(|_| u()).collect()).collect();
    let c: Vec<f64> = (0..3).map(|_| u()).collect();
    let (w, v, e) = ([u(), u(), u()], [u(), u()], u());
    let mut data = Transitions::default();
    for _ in 0..200 {
        let s: Vec<f64> = (0..3).map(|_| 3.0 * u()).collect();
        let act: Vec<f64> = (0..2).map(|_| 2.0 * u()).collect();
        let next: Vec<f64> = (0..3)
            .map(|i| {
                (0..3).map(|j| a[i][j] * s[j]).sum::<f64>()
                    + b[i][0] * act[0]
                    + b[i][1] * act[1]
                    + c[i]
            })
            .collect();
        let r =
            w.iter().zip(&s).map(|(x, y)| x * y).sum::<f64>() + v[0] * act[0] + v[1] * act[1] + e;
        data.push(&s, &act, r, &next, &s);
    }
    let (model, train_mse) = LinearModel::fit(&data).unwrap();
    // Rows Δs₀..Δs₂, r; columns s₀..s₂, a₀, a₁, 1.
    let truth = nalgebra::DMatrix::from_fn(4, 6, |i, j| match (i, j) {
        (3, 0..=2) => w[j],
        (3, 3..=4) => v[j - 3],
        (3, _) => e,
        (_, 0..=2) => a[i][j] - if i == j { 1.0 } else { 0.0 },
        (_, 3..=4) => b[i][j - 3],
        (_, _) => c[i],
    });
    let max_err = (&model.w - &truth).amax();
    // The SVD solve is backward stable: the error is of order cond(Φ)·ε ≈ 10·2e-16 per entry of
    // targets of size ~10; 1e-10 leaves a wide margin, and any modelling mistake (a missing
    // bias column, a transposed block) gives an error of order 1.
    assert!(max_err < 1e-10, "largest coefficient error {max_err:e}");
    assert!(
        train_mse < 1e-20,
        "training MSE {train_mse:e} on exactly linear data"
    );
}

#[test]
fn the_pendulum_reward_is_known_and_the_true_world_replays_the_real_env() {
    for (env, tol) in [("pendulum", 1e-5), ("robot-pendulum", 1e-12)] {
        let data = pendulum_data(env, 5, 2);
        // Pendulum-v1 rounds its observations to f32 (relative 6e-8): θ = atan2(sin, cos) and θ̇
        // are off by ~1e-7, so θ² + 0.1 θ̇² (θ ≤ π, |θ̇| ≤ 8) by < 2·π·1e-7 + 0.2·8·5e-7 ≈ 1.5e-6;
        // the rapier pendulum's observations are f64, so only rounding of atan2 remains.
        let worst = (0..data.len())
            .map(|i| (pendulum_reward(&data.obs[i], &data.actions[i]) - data.rewards[i]).abs())
            .fold(0.0, f64::max);
        assert!(worst < tol, "{env}: known reward differs by {worst:e}");

        // The perfect model: the true env restarted at the visited state takes the recorded
        // action to the recorded next observation and reward, exactly.
        let real = rlbook::env::make(env).unwrap();
        let world = World::True(rlbook::env::make(env).unwrap());
        let mut imagined =
            ModelEnv::new(real.as_ref(), world, &data, 1, RewardSource::Known, None).unwrap();
        let mut hits = 0;
        for seed in 0..50 {
            let obs = imagined.reset(Some(seed));
            let i = data
                .obs
                .iter()
                .position(|o| *o == obs)
                .expect("a visited state");
            hits += 1;
            let step = imagined
                .step(&rlbook::env::Action::Continuous(data.actions[i].clone()))
                .unwrap();
            assert_eq!(step.obs, data.next_obs[i], "{env}: next observation at {i}");
            assert_eq!(step.reward, data.rewards[i], "{env}: reward at {i}");
            assert!(step.truncated, "the imagined horizon is 1");
        }
        assert_eq!(hits, 50);
    }
}

#[test]
fn the_one_step_error_falls_with_data() {
    // Held-out MSE of ŝ' from n = 30, 100, 300 training transitions drawn at random from 50
    // episodes of the same policy, with the same number of Adam steps (1000) for every n, so
    // only the data differ. Seeds 1..=5; the held-out set is 5 other episodes.
    //
    // (Beyond about 1000 transitions the error levels off at the floor of the fixed training
    // budget — measured while writing this test: ln-MSE about −8 (seed spread ±0.5) at both 3000
    // and 10 000 —
    // so the claim is tested where the data, not the optimizer, limit the model.)
    let sizes = [30, 100, 300];
    let mlp = MlpModelConfig {
        steps_per_fit: 1000,
        ..MlpModelConfig::default()
    };
    let logs: Vec<Vec<f64>> = (1..=5u64)
        .map(|seed| {
            let train = pendulum_data("pendulum", 100 * seed, 50);
            let test = pendulum_data("pendulum", 100 * seed + 50, 5);
            // A random order of the training transitions (Fisher–Yates); the first n are used.
            let mut order: Vec<usize> = (0..train.len()).collect();
            let mut rng = seeded(seed);
            for i in (1..order.len()).rev() {
                order.swap(i, rand::RngExt::random_range(&mut rng, 0..=i));
            }
            sizes
                .iter()
                .map(|&n| {
                    let subset = train.select(&order[..n]);
                    let m = fit_model(ModelClass::Mlp, None, &subset, &mlp, seed).unwrap();
                    m.one_step_mse(&test).0.ln()
                })
                .collect()
        })
        .collect();
    for j in 0..sizes.len() - 1 {
        // Paired by seed: d = ln MSE(n_j) − ln MSE(n_{j+1}). The claim holds if the mean of d
        // exceeds 3.75 standard errors (the one-sided 99% point of Student's t with 4 degrees
        // of freedom), i.e. the decrease is not seed noise.
        let d: Vec<f64> = logs.iter().map(|l| l[j] - l[j + 1]).collect();
        let (m, se) = mean_se(&d);
        assert!(
            m > 3.75 * se && m > 0.0,
            "n = {} → {}: ln-MSE falls by {m:.3} ± {se:.3} (per seed {d:?})",
            sizes[j],
            sizes[j + 1]
        );
    }
}

#[test]
fn k_step_errors_grow_with_k() {
    // The mismatch figure's own experiment on 3 seeds: for both model classes and every seed the
    // open-loop error grows from k = 1 to 5 to 20, and by more than 10× overall — errors
    // compound. (Deterministic given the seeds; the figure's 5 seeds grow ×600 and ×4800 by
    // k = 30, so a factor of 10 is a loose floor, not a fitted number.)
    let m = model_mismatch("pendulum", &[1, 2, 3], 20).unwrap();
    for (label, runs) in &m.errors {
        for (s, e) in runs.iter().enumerate() {
            assert!(
                e[0] < e[4] && e[4] < e[19],
                "{label}, seed {}: k-step errors {:.2e}, {:.2e}, {:.2e} at k = 1, 5, 20",
                s + 1,
                e[0],
                e[4],
                e[19]
            );
            assert!(
                e[19] > 10.0 * e[0],
                "{label}, seed {}: growth {:.1}",
                s + 1,
                e[19] / e[0]
            );
        }
    }
    // The imagined states after k steps are those of real rollouts from the same starts under the
    // same action noise at k = 1 for a good model: the MLP's mean squared gap to the truth is
    // small at k = 1 and larger at k = 20.
    let gap = |k_index: usize, model: usize| {
        let (_, sets) = &m.states[k_index];
        let (truth, pred) = (&sets[0], &sets[model]);
        truth
            .iter()
            .zip(pred)
            .map(|(a, b)| (a.0 - b.0).powi(2) + (a.1 - b.1).powi(2))
            .sum::<f64>()
            / truth.len() as f64
    };
    assert!(
        gap(0, 2) < gap(2, 2),
        "MLP: k=1 gap {:e}, k=20 gap {:e}",
        gap(0, 2),
        gap(2, 2)
    );
    assert!(
        gap(0, 1) < gap(2, 1),
        "linear: k=1 gap {:e}, k=20 gap {:e}",
        gap(0, 1),
        gap(2, 1)
    );
}

#[test]
fn dyna_with_the_mlp_model_beats_model_free_trpo_at_equal_real_steps() {
    // The figure's Pendulum-v1 comparison on seeds 1..=3 at its budget, 10 000 real steps
    // (5 model-free TRPO updates; 25 Dyna iterations with 250 TRPO updates in the MLP model),
    // each final policy evaluated on 10 real episodes. What the figure shows robustly, over 5
    // seeds, is that every MLP seed (worst −786) beats every model-free seed (best −1208); at
    // 6000 real steps it does not hold for every seed (seed 2 had not learned yet: −1084 against
    // −1260), so the test uses the figure's budget. Checked: (1) the ranks — every Dyna run
    // beats every model-free run, which by chance alone has probability 1/20 for 3 against 3;
    // (2) each seed's gap exceeds 2 standard errors of the difference of its two 10-episode
    // evaluation means (one-sided ≈ 98%), so no pair is within evaluation noise.
    use rayon::prelude::*;
    let mlp = Some(DynaModel::Learned(ModelClass::Mlp));
    let jobs: Vec<(u64, Option<DynaModel>)> = [1u64, 2, 3]
        .iter()
        .flat_map(|&s| [(s, mlp), (s, None)])
        .collect();
    let runs: Vec<DynaPgRun> = jobs
        .par_iter()
        .map(|&(seed, model)| dyna_pg_run("pendulum", model, 10_000, seed).unwrap())
        .collect();
    let (dyna, free): (Vec<_>, Vec<_>) = runs.chunks(2).map(|p| (&p[0], &p[1])).unzip();
    let worst_dyna = dyna
        .iter()
        .map(|r| r.final_return)
        .fold(f64::INFINITY, f64::min);
    let best_free = free
        .iter()
        .map(|r| r.final_return)
        .fold(f64::NEG_INFINITY, f64::max);
    assert!(
        worst_dyna > best_free,
        "worst Dyna-MLP seed {worst_dyna:.1} vs best model-free seed {best_free:.1}"
    );
    for (k, (d, f)) in dyna.iter().zip(&free).enumerate() {
        let se = (f.final_se.powi(2) + d.final_se.powi(2)).sqrt();
        assert!(
            d.final_return - f.final_return > 2.0 * se,
            "seed {}: Dyna-MLP {:.1} ± {:.1} vs model-free {:.1} ± {:.1}",
            k + 1,
            d.final_return,
            d.final_se,
            f.final_return,
            f.final_se
        );
        assert_eq!(f.imagined_steps, 0);
        assert_eq!(
            d.imagined_steps,
            25 * 10 * 10 * 50,
            "25 iterations × 10 updates × 10 × 50"
        );
    }
}

#[test]
fn continuous_dyna_rejects_bad_settings() {
    let base = rlbook::presets::dyna("pendulum", DynaModel::Learned(ModelClass::Linear));
    let bad = [
        ContinuousDynaConfig {
            horizon: 0,
            ..base.clone()
        },
        ContinuousDynaConfig {
            real_episodes: 0,
            ..base.clone()
        },
        ContinuousDynaConfig {
            mlp: MlpModelConfig {
                batch_size: 0,
                ..MlpModelConfig::default()
            },
            ..base.clone()
        },
        // CartPole has no known reward function for the imagined rollouts.
        ContinuousDynaConfig {
            env: "cartpole".into(),
            ..base.clone()
        },
    ];
    for c in bad {
        assert!(ContinuousDyna::new(&c).is_err(), "accepted {c:?}");
    }
    assert!("gp".parse::<DynaModel>().is_err());
    assert_eq!("true".parse::<DynaModel>().unwrap(), DynaModel::True);
}

#[test]
fn every_choice_reads_back_its_name_and_a_wrong_name_lists_the_choices() {
    fn round_trip<T>(all: &[T], field: &str)
    where
        T: std::fmt::Display + std::str::FromStr<Err = rlbook::Error> + PartialEq + std::fmt::Debug,
    {
        let names: Vec<String> = all.iter().map(T::to_string).collect();
        for (choice, name) in all.iter().zip(&names) {
            assert_eq!(&name.parse::<T>().unwrap(), choice);
        }
        let msg = "nonsense".parse::<T>().unwrap_err().to_string();
        let expected = format!("{field} = nonsense: must be one of {}", names.join(", "));
        assert!(msg.contains(&expected), "{msg}");
    }
    round_trip(&ModelKind::ALL, "model");
    round_trip(&DynaModel::ALL, "model");
    round_trip(&RewardSource::ALL, "reward");
    round_trip(&rlbook::pg::estimators::Estimator::ALL, "estimator");
    // serde's snake_case spelling reads as the kebab-case name.
    assert_eq!(
        "last_seen".parse::<ModelKind>().unwrap(),
        ModelKind::LastSeen
    );
}
