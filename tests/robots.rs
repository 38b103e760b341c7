//! Physics checks of the rapier robots: the env contract, bitwise reproducibility, agreement of
//! the rapier cart-pole with gymnasium's analytic CartPole, energy conservation of an unactuated
//! pendulum, joint limits, and the hopper's contact with the ground and its fall condition.

mod common;

use rand::SeedableRng;
use rand_xoshiro::Xoshiro256PlusPlus;
use rlbook::env::checker::random_action;
use rlbook::env::classic::CartPole;
use rlbook::env::robots::{RapierCartPole, RapierHopper, RapierPendulum, RapierReacher};
use rlbook::env::{check_env, make, Action, Env, ENV_NAMES};

fn robot_names() -> impl Iterator<Item = &'static str> {
    ENV_NAMES
        .iter()
        .map(|(s, _)| *s)
        .filter(|s| s.starts_with("robot-"))
}

#[test]
fn every_robot_passes_the_checker() {
    let mut n = 0;
    for name in robot_names() {
        let mut env = make(name).unwrap();
        check_env(env.as_mut(), 1500).unwrap_or_else(|e| panic!("{name}: {e}"));
        n += 1;
    }
    assert!(n >= 6, "only {n} robots registered");
}

/// Observations and rewards of `episodes` episodes under random actions from a fixed stream.
fn trace(env: &mut dyn Env, seed: u64, episodes: usize) -> Vec<(Vec<f64>, f64)> {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(99);
    let space = env.action_space();
    let mut out = vec![(env.reset(Some(seed)), 0.0)];
    for _ in 0..episodes {
        loop {
            let s = env.step(&random_action(&space, &mut rng)).unwrap();
            out.push((s.obs, s.reward));
            if s.terminated || s.truncated {
                break;
            }
        }
        out.push((env.reset(None), 0.0));
    }
    out
}

#[test]
fn runs_are_bitwise_reproducible_from_the_seed() {
    for name in robot_names() {
        let mut a = make(name).unwrap();
        let mut b = make(name).unwrap();
        // b has a different history: many resets and steps before the seeded run.
        trace(b.as_mut(), 1234, 3);
        let ta = trace(a.as_mut(), 7, 3);
        let tb = trace(b.as_mut(), 7, 3);
        // Bitwise: compare the bits, so that even -0.0 vs 0.0 or NaN would differ.
        let bits = |t: &[(Vec<f64>, f64)]| -> Vec<u64> {
            t.iter()
                .flat_map(|(o, r)| o.iter().chain(std::iter::once(r)).map(|x| x.to_bits()))
                .collect()
        };
        assert_eq!(bits(&ta), bits(&tb), "{name}");
        // And a different seed gives a different run.
        let tc = trace(a.as_mut(), 8, 1);
        assert_ne!(ta[0].0, tc[0].0, "{name}");
    }
}

/// The rapier cart-pole against gymnasium's analytic CartPole from the same state and actions.
///
/// Same model: gymnasium's equations are the exact Lagrangian dynamics of a cart with a uniform
/// rod, which is what the multibody simulates. Different integrators: gymnasium takes one explicit
/// Euler step of τ = 0.02 s (`x' = x + τẋ`, `ẋ' = ẋ + τẍ`); rapier takes k semi-implicit Euler
/// substeps of τ/k, whose velocity update also uses the acceleration at the start but whose
/// positions advance with the updated velocities: `x' = x + τẋ + τ²ẍ·(k+1)/(2k)`. So each step
/// adds at most `τ² a_max` (k = 1) to the position gap, `|Δpos_N| ≤ N τ² a_max`, and the velocity
/// gap grows from it through the stiffness λ = ∂θ̈/∂θ ≈ g/(l(4/3 − m_p/M)) ≈ 16/s²:
/// `|Δvel_N| ≤ λ τ Σ_k |Δpos_k| ≤ λ τ³ a_max N²/2`. With a_max = 16 rad/s² (±10 N near upright)
/// and N = 10: positions ≤ 0.064, velocities ≤ 0.10. Worst cases (every step at a_max), so the
/// measured gaps sit below them.
#[test]
fn rapier_cartpole_agrees_with_the_analytic_cartpole() {
    let tau = CartPole::TAU;
    let n = 10;
    let a_max = 16.0;
    let pos_bound = n as f64 * tau * tau * a_max;
    let vel_bound = 16.0 * tau.powi(3) * a_max * (n * n) as f64 / 2.0;
    let mut worst = [0.0f64; 4];
    for (k, s0) in [
        [0.0, 0.0, 0.0, 0.0],
        [0.01, -0.02, 0.03, 0.04],
        [-0.04, 0.05, -0.05, 0.02],
    ]
    .iter()
    .enumerate()
    {
        let mut r = RapierCartPole::new();
        let mut c = CartPole::new();
        r.set_state(s0).unwrap();
        c.set_state(s0).unwrap();
        for t in 0..n {
            let a = Action::Discrete((t * 7 + k) / 3 % 2);
            r.step(&a).unwrap();
            c.step(&a).unwrap();
            let (sr, sc) = (r.state(), c.state());
            for i in 0..4 {
                worst[i] = worst[i].max((sr[i] - sc[i]).abs());
            }
        }
    }
    eprintln!(
        "max |rapier − analytic| over {n} steps [x, ẋ, θ, θ̇]: {worst:?} \
         (bounds {pos_bound}, {vel_bound})"
    );
    for (i, w) in worst.iter().enumerate() {
        let bound = if i % 2 == 0 { pos_bound } else { vel_bound };
        assert!(*w < bound, "state[{i}]: gap {w} > {bound}");
    }
}

/// An unactuated, frictionless pendulum over 10 s (200 steps of 0.05 s, 4 substeps of h =
/// 12.5 ms): rapier's semi-implicit Euler is symplectic, so the energy error oscillates with an
/// amplitude O(h ω) relative to the energy scale and does not drift; with ω ≈ √(3g/2l) ≈ 3.8/s,
/// h ω ≈ 5 %, and the observed amplitude is a quarter of that (1.3 %). We assert below 2 % of
/// m g l/2 (= 4.9 J) at every step of the 10 s.
#[test]
fn unactuated_pendulum_conserves_energy() {
    let mut p = RapierPendulum::new();
    p.set_state(&[2.0, 0.0]).unwrap();
    let e0 = p.energy();
    let scale = 1.0 * 9.8 * 0.5;
    let mut worst = 0.0f64;
    for _ in 0..200 {
        p.step(&Action::Continuous(vec![0.0])).unwrap();
        worst = worst.max((p.energy() - e0).abs() / scale);
    }
    eprintln!("pendulum energy: max |E − E0| / (m g l/2) over 10 s = {worst:.2e}");
    assert!(worst < 0.02, "relative energy drift {worst}");
}

/// The energy band of the unactuated pendulum over 10 s (as above) with `substeps` substeps.
fn energy_band(substeps: usize) -> f64 {
    let mut p = RapierPendulum::with_substeps(substeps).unwrap();
    p.set_state(&[2.0, 0.0]).unwrap();
    let e0 = p.energy();
    (0..200)
        .map(|_| {
            p.step(&Action::Continuous(vec![0.0])).unwrap();
            (p.energy() - e0).abs() / (9.8 * 0.5)
        })
        .fold(0.0, f64::max)
}

/// `with_substeps` is the student's knob on the integrator: the default count gives the same
/// trajectory bit for bit as `new()`, more substeps (a smaller h) a narrower energy band, and
/// 0 substeps a one-line error.
#[test]
fn pendulum_substeps_are_a_parameter() {
    let run = |mut p: RapierPendulum| -> Vec<f64> {
        p.reset(Some(3));
        (0..50)
            .flat_map(|i| {
                let u = if i % 2 == 0 { 1.5 } else { -0.5 };
                p.step(&Action::Continuous(vec![u])).unwrap().obs
            })
            .collect()
    };
    let default = RapierPendulum::with_substeps(RapierPendulum::SUBSTEPS).unwrap();
    assert_eq!(default.substeps(), 4);
    assert_eq!(run(default), run(RapierPendulum::new()));
    let (one, four, sixteen) = (energy_band(1), energy_band(4), energy_band(16));
    eprintln!("pendulum energy band: 1 substep {one:.2e}, 4 {four:.2e}, 16 {sixteen:.2e}");
    assert!(one > four && four > sixteen, "{one} {four} {sixteen}");
    let err = RapierPendulum::with_substeps(0).err().unwrap().to_string();
    assert_eq!(err, "RapierPendulum substeps = 0: must be at least 1");
}

#[test]
fn reacher_elbow_limit_holds() {
    let mut r = RapierReacher::new();
    r.reset(Some(0));
    let mut worst = 0.0f64;
    for a in [1.0, -1.0] {
        for _ in 0..50 {
            let s = r.step(&Action::Continuous(vec![0.0, a]));
            let s = match s {
                Ok(s) => s,
                Err(_) => break,
            };
            let q2 = s.obs[3].atan2(s.obs[1]);
            worst = worst.max(q2.abs());
        }
        r.set_state(&r.state()).unwrap();
    }
    eprintln!(
        "reacher: max |q2| = {worst:.4} (limit {})",
        RapierReacher::ELBOW_LIMIT
    );
    assert!(
        worst <= RapierReacher::ELBOW_LIMIT + 0.02,
        "elbow at {worst}"
    );
    assert!(worst > 2.5, "the push did not reach the limit: {worst}");
}

/// Hip, knee and ankle of the hopper against their ranges under random full-scale torques
/// (±200 N·m, several times what holds the robot up) over whole episodes. Rapier's multibody
/// limits are velocity constraints with a soft position correction, so a joint driven into its
/// stop overshoots by the penetration of one substep before it is pushed back; we allow
/// [`HOPPER_LIMIT_TOLERANCE`] rad.
#[test]
fn hopper_joint_limits_hold_under_random_torques() {
    let mut h = RapierHopper::new();
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(5);
    let space = h.action_space();
    let ranges = [
        RapierHopper::HIP_KNEE_RANGE,
        RapierHopper::HIP_KNEE_RANGE,
        RapierHopper::ANKLE_RANGE,
    ];
    let mut worst = [0.0f64; 3];
    let mut reached = [[false; 2]; 3];
    let mut steps = 0;
    for ep in 0..40 {
        h.reset(Some(ep));
        loop {
            let s = h.step(&random_action(&space, &mut rng)).unwrap();
            steps += 1;
            for j in 0..3 {
                let q = s.obs[2 + j];
                let [lo, hi] = ranges[j];
                worst[j] = worst[j].max(lo - q).max(q - hi);
                reached[j][0] |= q < lo + 0.1;
                reached[j][1] |= q > hi - 0.1;
            }
            if s.terminated || s.truncated {
                break;
            }
        }
    }
    eprintln!(
        "hopper: worst limit overshoot [hip, knee, ankle] = {worst:?} rad over {steps} steps; \
         near limits {reached:?}"
    );
    for (j, w) in worst.iter().enumerate() {
        assert!(
            *w <= HOPPER_LIMIT_TOLERANCE,
            "joint {j} beyond its range by {w}"
        );
    }
    assert!(
        reached.iter().flatten().filter(|r| **r).count() >= 3,
        "the torques hardly moved the joints: {reached:?}"
    );
}

/// Allowed overshoot of a hopper joint beyond its range (rad, ≈ 3°).
const HOPPER_LIMIT_TOLERANCE: f64 = 0.05;

/// The hopper dropped from its reset pose (foot 4 cm up) with zero torques, for 2 s (250 steps):
/// the foot lands and never sinks more than [`HOPPER_GROUND_TOLERANCE`] into the ground (rapier's
/// contacts are soft; we see under 1 mm). Left alone, the hopper does not stand: the passive
/// joints fold under gravity and the torso tips past 0.2 rad, so the episode terminates as
/// unhealthy within the 2 s (at step 58 for seed 0). After the termination the test keeps
/// simulating from the same state (`set_state` clears `done`) to check that the fallen robot lies
/// on the ground rather than through it.
#[test]
fn hopper_at_rest_lands_and_falls_over() {
    let mut h = RapierHopper::new();
    h.reset(Some(0));
    let zero = Action::Continuous(vec![0.0; 3]);
    let mut lowest = f64::INFINITY;
    let mut ended = None;
    for t in 0..250 {
        if ended.is_some() {
            h.set_state(&h.state()).unwrap();
        }
        let s = h.step(&zero).unwrap();
        lowest = lowest.min(h.foot_height());
        if s.terminated && ended.is_none() {
            ended = Some(t);
        }
    }
    let s = h.state();
    eprintln!(
        "hopper at rest: lowest foot point {lowest:.2e} m; terminated at step {ended:?}; \
         final z {:.3}, pitch {:.3}",
        s[1], s[2]
    );
    assert!(
        lowest >= -HOPPER_GROUND_TOLERANCE,
        "the foot sank {lowest} m into the ground"
    );
    let t = ended.expect("the unactuated hopper stood for 2 s");
    assert!(t > 20, "terminated at step {t}, before it could land");
    assert!(
        s[1] > 0.0 && s[1] < RapierHopper::MIN_Z,
        "final torso height {}",
        s[1]
    );
}

/// How far the hopper's foot may sink into the ground (m).
const HOPPER_GROUND_TOLERANCE: f64 = 0.005;

/// A random policy falls: every one of 20 episodes ends by termination (unhealthy) long before
/// the 1000-step limit.
#[test]
fn hopper_random_policy_falls() {
    let mut env = make("robot-hopper").unwrap();
    let space = env.action_space();
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(11);
    let mut lengths = Vec::new();
    for ep in 0..20 {
        env.reset(Some(ep));
        let mut n = 0;
        loop {
            let s = env.step(&random_action(&space, &mut rng)).unwrap();
            n += 1;
            if s.terminated || s.truncated {
                assert!(
                    s.terminated && !s.truncated,
                    "episode {ep} truncated after {n}"
                );
                break;
            }
        }
        lengths.push(n);
    }
    eprintln!("hopper random episode lengths: {lengths:?}");
    assert!(lengths.iter().all(|&n| n < 500), "{lengths:?}");
}

#[test]
fn robots_render_as_frames_and_gifs() {
    let dir = common::TempDir::new("robots-render");
    for name in robot_names() {
        let mut env = make(name).unwrap();
        assert!(rlbook::render::can_render(env.id()), "{name}");
        let mut states = vec![{
            env.reset(Some(1));
            env.state()
        }];
        let space = env.action_space();
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(3);
        for _ in 0..5 {
            let s = env.step(&random_action(&space, &mut rng)).unwrap();
            states.push(env.state());
            if s.terminated || s.truncated {
                break;
            }
        }
        let gif = dir.join(format!("{name}.gif"));
        rlbook::render::episode_gif(env.id(), &states, 20, &gif).unwrap();
        let bytes = std::fs::read(&gif).unwrap();
        assert_eq!(&bytes[..3], b"GIF", "{name}");
        let robot = rlbook::env::robots::robot_by_id(env.id()).unwrap();
        let svg = rlbook::render::robot_frame_svg(robot.as_ref()).unwrap().svg;
        assert!(svg.contains("<svg"), "{name}");
    }
}

// ---- Learning on the robots (the book's full results are `rlbook figures robot_*`) ----

/// The cheapest learned result, end to end: TRPO with the book's settings balances the rapier
/// cart-pole for the whole 500-step episode in every one of 20 deterministic evaluation
/// episodes (about 100k steps, a few seconds). Seeds 1–3 all score 500 in the book's table, so
/// this is not a lucky seed.
#[test]
fn trpo_balances_the_rapier_cartpole() {
    let task = rlbook::experiments::robots::task("robot-cartpole").unwrap();
    let run = rlbook::experiments::robots::train_trpo(&task, 1).unwrap();
    assert!(run.score.met, "{:?}", run.score);
    assert_eq!(
        run.score.measure, 1.0,
        "every evaluation episode lasts 500 steps"
    );
}

/// The reacher's target is stated against the random policy, so its reference must be what a
/// random arm does: far from the target (the workspace radius is 0.21 m), and reproducible.
#[test]
fn random_reacher_reference_distance_is_reproducible() {
    use rlbook::experiments::robots::random_reacher_distance;
    let d = random_reacher_distance().unwrap();
    assert_eq!(d, random_reacher_distance().unwrap());
    assert!(d > 0.05 && d < 0.42, "random final distance {d}");
}

/// Reward normalization divides by the running std of the discounted return, so it is blind to
/// the reward's scale: rewards ×1000 give the same scaled rewards. Not exactly from the first
/// step: the statistics start from gymnasium's prior (variance 1 with weight 1e-4), which shifts
/// the variance by about 1e-4 / (count · var) relative — below 1e-6 once 100 returns are in (50
/// steps of 2 envs), from where the test compares. A termination restarts the running return.
#[test]
fn reward_scale_is_invariant_to_the_reward_scale() {
    use rlbook::pg::ppo::RewardScale;
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(5);
    let (mut a, mut b) = (RewardScale::new(2, 0.99), RewardScale::new(2, 0.99));
    for t in 0..500 {
        let r: Vec<f64> = (0..2)
            .map(|_| rand::RngExt::random_range(&mut rng, -1.0..2.0))
            .collect();
        let done = [t % 37 == 36, t % 53 == 52];
        let big: Vec<f64> = r.iter().map(|x| x * 1000.0).collect();
        let (sa, sb) = (a.scale(&r, &done), b.scale(&big, &done));
        for (x, y) in sa.iter().zip(&sb).filter(|_| t >= 50) {
            assert!(
                (x - y).abs() <= 1e-6 * x.abs().max(1.0),
                "step {t}: {x} vs {y}"
            );
        }
        for e in 0..2 {
            if done[e] {
                assert_eq!(
                    a.returns[e], r[e],
                    "step {t}: the return restarts at the termination"
                );
            }
        }
    }
}

/// A PPO run's checkpoint holds the actor and its frozen observation normalizer: evaluating the
/// reloaded policy gives the same episodes, bit for bit.
#[test]
fn ppo_checkpoint_round_trips_for_evaluation() {
    use rlbook::pg::ppo::{train, PpoConfig, TrainedPolicy};
    let config = PpoConfig {
        total_steps: 4096,
        ..PpoConfig::mujoco("robot-reacher")
    };
    let trained = train(&config, &mut |_| {}).unwrap().trained_policy();
    assert!(trained.obs_norm.is_some());
    let dir = common::TempDir::new("robots-ppo-ckpt");
    let path = dir.join("checkpoint.json");
    rlbook::checkpoint::save(&path, "ppo", &trained).unwrap();
    let loaded: TrainedPolicy = rlbook::checkpoint::load(&path, "ppo").unwrap();
    assert_eq!(loaded, trained);
    let eval = |p: &TrainedPolicy| {
        let mut env = make("robot-reacher").unwrap();
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(3);
        p.evaluate(env.as_mut(), 2, 7, false, &mut rng).unwrap()
    };
    assert_eq!(eval(&loaded), eval(&trained));
}
