//! Chapter 5: Dyna-Q's planning loop and the tabular maximum-likelihood model.

use nalgebra::DMatrix;
use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

use super::{failed, passed, CheckReport};
use crate::mbrl::dyna::{LastSeenModel, MleModel, Outcome, TabularModel};

/// What a student's Dyna-Q planning loop is given: the learned model, the states visited so far
/// (`ν̃`), the actions tried in each state, and the TD step size and discount.
pub struct PlanningInputs<'a> {
    /// The learned model `P̂, r̂`; `model.sample(x, a, rng)` draws `(r̃, X̃', terminal)`.
    pub model: &'a dyn crate::mbrl::dyna::TabularModel,
    /// The states visited so far.
    pub visited: &'a [usize],
    /// `tried[x]`: the actions tried in state `x` so far.
    pub tried: &'a [Vec<usize>],
    /// TD step size α.
    pub alpha: f64,
    /// Discount γ.
    pub gamma: f64,
}

/// The new value of one entry of `Q` from a model outcome (the checker's slips).
type UpdateOf<'a> = &'a dyn Fn(&Outcome) -> f64;

/// The signature of a student's planning loop: `p` planning updates on `q` (states × actions),
/// each drawing a state `x̃` from `visited`, an action `ã` from `tried[x̃]` and
/// `(r̃, x̃', terminal) = model.sample(x̃, ã, rng)`, then making the Q-learning update
/// `Q(x̃,ã) += α (r̃ + γ max_a' Q(x̃',a') − Q(x̃,ã))` (no bootstrap if the transition is terminal).
/// The order of the draws is the student's: the checker judges the loop by what it does to `Q`.
pub type PlanningFn = dyn Fn(&mut DMatrix<f64>, &PlanningInputs, usize, &mut crate::Rng);

/// A random known world for the planning checker: `visited` (a random non-empty subset of the
/// states, in random order), the tried actions of each, and a model with one or (if `stochastic`)
/// up to three outcomes per tried pair, some of them terminal into a visited state (so that
/// bootstrapping past a terminal transition changes the answer).
struct PlanningWorld {
    n_states: usize,
    n_actions: usize,
    visited: Vec<usize>,
    tried: Vec<Vec<usize>>,
    /// The outcomes recorded for `(x, a)` at `x · A + a`.
    outcomes: Vec<Vec<Outcome>>,
    model: MleModel,
}

impl PlanningWorld {
    fn random(rng: &mut Xoshiro256PlusPlus, stochastic: bool) -> Self {
        let n_states = rng.random_range(3..=8);
        let n_actions = rng.random_range(2..=4);
        let mut states: Vec<usize> = (0..n_states).collect();
        rand::seq::SliceRandom::shuffle(states.as_mut_slice(), rng);
        let visited: Vec<usize> = states[..rng.random_range(1..=n_states)].to_vec();
        let mut tried = vec![Vec::new(); n_states];
        let mut outcomes = vec![Vec::new(); n_states * n_actions];
        let mut model = MleModel::new(n_states, n_actions);
        for &x in &visited {
            let mut actions: Vec<usize> = (0..n_actions).collect();
            rand::seq::SliceRandom::shuffle(actions.as_mut_slice(), rng);
            tried[x] = actions[..rng.random_range(1..=n_actions)].to_vec();
            for &a in &tried[x] {
                let reward = rng.random_range(-1.0..1.0);
                let kinds = if stochastic {
                    rng.random_range(1..=3)
                } else {
                    1
                };
                for _ in 0..kinds {
                    let terminal = rng.random_bool(0.2);
                    let next = if terminal {
                        visited[rng.random_range(0..visited.len())]
                    } else {
                        rng.random_range(0..n_states)
                    };
                    let o = Outcome {
                        reward,
                        next,
                        terminal,
                    };
                    model.update(x, a, o);
                    outcomes[x * n_actions + a].push(o);
                }
            }
        }
        PlanningWorld {
            n_states,
            n_actions,
            visited,
            tried,
            outcomes,
            model,
        }
    }

    fn inputs(&self, alpha: f64, gamma: f64) -> PlanningInputs<'_> {
        PlanningInputs {
            model: &self.model,
            visited: &self.visited,
            tried: &self.tried,
            alpha,
            gamma,
        }
    }

    /// The fixed point of planning on a deterministic world: `Q(x,a) = r + γ [not terminal]
    /// max_b Q(x',b)` on the tried pairs, the others left at 0 (planning never updates them, and
    /// they enter the max as the zeros they start at). `bootstrap_terminal` and `same_action`
    /// give the fixed points of the two slips.
    fn fixed_point(&self, gamma: f64, bootstrap_terminal: bool, same_action: bool) -> DMatrix<f64> {
        let mut q = DMatrix::zeros(self.n_states, self.n_actions);
        for _ in 0..100_000 {
            let mut change: f64 = 0.0;
            for &x in &self.visited {
                for &a in &self.tried[x] {
                    let o = self.outcomes[x * self.n_actions + a][0];
                    let next = if o.terminal && !bootstrap_terminal {
                        0.0
                    } else if same_action {
                        q[(o.next, a)]
                    } else {
                        q.row(o.next).max()
                    };
                    let new = o.reward + gamma * next;
                    change = change.max((new - q[(x, a)]).abs());
                    q[(x, a)] = new;
                }
            }
            if change < 1e-15 {
                break;
            }
        }
        q
    }
}

/// Checks a student's Dyna-Q planning loop by what it does to `Q`, whatever the order of its
/// random draws, on 40 random known worlds ([`PlanningInputs`] built from a model with the
/// outcomes recorded for each tried pair, some terminal; `α ∈ [0.5, 1]`, `γ ∈ [0.5, 0.9]`):
///
/// 1. **one update** (`p = 1`, 10 times from a random `Q`, with different random streams):
///    exactly one entry changes, it is a tried pair `(x, a)` of a visited state, and its new
///    value is `Q(x,a) + α (r̂ + γ max_b Q(x',b) − Q(x,a))` for an outcome `x'` recorded for
///    `(x, a)` (no `γ max` term for a terminal one), to 1e-12; `p = 0` changes nothing and
///    `p = 5` changes at most 5 entries, all tried;
/// 2. **convergence** (deterministic worlds, from `Q = 0`): after `p = 600 m (ln m + 1)` updates
///    on the `m` tried pairs, `Q` is within 1e-6 of the fixed point `Q(x,a) = r + γ max_b Q(x',b)`
///    (untried pairs stay 0). Why that `p` suffices: an update contracts its entry's error to at
///    most `(1 − α) e + αγ ‖e‖_∞`, so every round in which each pair is updated at least once
///    shrinks `‖e‖_∞` by `1 − α(1 − γ) ≤ 0.95`; from `‖e‖_∞ ≤ 1/(1 − γ) ≤ 10`, 1e-6 takes 315
///    rounds, and uniform draws cover the `m` pairs in about `m (ln m + 0.58)` updates a round.
///
/// The report names the slips: bootstrapping past a terminal transition, the target
/// `Q(x', a)` of the same action instead of the max, `α` left out (the target copied in), an
/// update of a pair never tried.
pub fn check_dyna_planning(student: &PlanningFn) -> CheckReport {
    let name = "Dyna-Q planning loop";
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(2501);
    let mut cases = 0;
    for world_case in 0..40 {
        let stochastic = world_case % 2 == 1;
        let world = PlanningWorld::random(&mut rng, stochastic);
        let alpha = rng.random_range(0.5..=1.0);
        let gamma = rng.random_range(0.5..0.9);
        let inputs = world.inputs(alpha, gamma);
        let na = world.n_actions;
        let q0 = DMatrix::from_fn(world.n_states, na, |_, _| rng.random_range(-1.0..1.0));
        let describe =
            format!(
            "world {world_case} ({} states, {na} actions, {} visited, {} model, α = {alpha:.3}, \
             γ = {gamma:.3})",
            world.n_states,
            world.visited.len(),
            if stochastic { "stochastic" } else { "deterministic" }
        );
        // 1. Single updates, and p = 0 and p = 5.
        for (trial, p) in (0..12).map(|t| (t, [1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 0, 5][t])) {
            cases += 1;
            let mut q = q0.clone();
            let mut stream = crate::seeded(9000 + 100 * world_case as u64 + trial as u64);
            student(&mut q, &inputs, p, &mut stream);
            if q.shape() != q0.shape() {
                return failed(
                    name,
                    cases,
                    format!(
                        "{describe}: your Q is {:?}, expected {:?}",
                        q.shape(),
                        q0.shape()
                    ),
                );
            }
            let changed: Vec<(usize, usize)> = (0..world.n_states)
                .flat_map(|x| (0..na).map(move |a| (x, a)))
                .filter(|&(x, a)| q[(x, a)].to_bits() != q0[(x, a)].to_bits())
                .collect();
            if let Some(&(x, a)) = changed.iter().find(|(x, a)| !world.tried[*x].contains(a)) {
                return failed(
                    name,
                    cases,
                    format!(
                        "{describe}, p = {p}: Q({x}, {a}) changed, but action {a} was never tried \
                         in state {x}: plan only from pairs the model has seen"
                    ),
                );
            }
            if changed.len() != p.min(1) && (p != 5 || changed.len() > 5) {
                return failed(
                    name,
                    cases,
                    format!(
                        "{describe}: p = {p} planning updates changed {} entries of Q{}",
                        changed.len(),
                        if p == 1 { ", expected exactly 1" } else { "" }
                    ),
                );
            }
            if p != 1 {
                continue;
            }
            let (x, a) = changed[0];
            let old = q0[(x, a)];
            let backed = |o: &Outcome, bootstrap_terminal: bool, same_action: bool| {
                let next = if o.terminal && !bootstrap_terminal {
                    0.0
                } else if same_action {
                    q0[(o.next, a)]
                } else {
                    q0.row(o.next).max()
                };
                o.reward + gamma * next
            };
            let seen = &world.outcomes[x * na + a];
            let matches = |f: &dyn Fn(&Outcome) -> f64| {
                seen.iter()
                    .any(|o| (q[(x, a)] - f(o)).abs() <= 1e-12 * f(o).abs().max(1.0))
            };
            if matches(&|o| old + alpha * (backed(o, false, false) - old)) {
                continue;
            }
            let slips: [(UpdateOf, &str); 3] = [
                (
                    &|o| old + alpha * (backed(o, true, false) - old),
                    "an update that bootstraps past a terminal transition (use r̃ alone there)",
                ),
                (
                    &|o| old + alpha * (backed(o, false, true) - old),
                    "the target r̃ + γ Q(x̃', ã) of the same action: Q-learning takes max_a' Q(x̃', a')",
                ),
                (
                    &|o| backed(o, false, false),
                    "the target itself: the step size α is left out",
                ),
            ];
            let hint = slips
                .iter()
                .find(|(f, _)| matches(*f))
                .map_or(String::new(), |(_, what)| format!(" — yours equals {what}"));
            return failed(
                name,
                cases,
                format!(
                    "{describe}, one update: Q({x}, {a}) went from {old} to {}, which no recorded \
                     outcome of ({x}, {a}) gives{hint}",
                    q[(x, a)]
                ),
            );
        }
        // 2. Convergence on the deterministic worlds.
        if stochastic {
            continue;
        }
        cases += 1;
        let m: usize = world.tried.iter().map(Vec::len).sum();
        let p = (600.0 * m as f64 * ((m as f64).ln() + 1.0)).ceil() as usize;
        let mut q = DMatrix::zeros(world.n_states, na);
        student(
            &mut q,
            &inputs,
            p,
            &mut crate::seeded(7000 + world_case as u64),
        );
        let distance = |target: &DMatrix<f64>| {
            if q.shape() == target.shape() {
                (&q - target).amax()
            } else {
                f64::INFINITY
            }
        };
        let fixed = world.fixed_point(gamma, false, false);
        let error = distance(&fixed);
        if error.is_nan() || error > 1e-6 {
            let hint = if distance(&world.fixed_point(gamma, true, false)) <= 1e-4 {
                " — yours converged to the values that bootstrap past terminal transitions"
            } else if distance(&world.fixed_point(gamma, false, true)) <= 1e-4 {
                " — yours converged to the fixed point of the same-action target Q(x̃', ã)"
            } else {
                ""
            };
            return failed(
                name,
                cases,
                format!(
                    "{describe}: after {p} planning updates from Q = 0, max |Q − Q*| = {error:.3e} \
                     (needs ≤ 1e-6){hint}"
                ),
            );
        }
    }
    passed(name, cases)
}

/// The signature of a student's model constructor: `(n_states, n_actions) ↦` an empty model.
pub type TabularModelFn = dyn Fn(usize, usize) -> Box<dyn TabularModel>;

/// Checks a student's tabular maximum-likelihood model, a [`TabularModel`] with
///
/// `P̂(x'|x,a) = n(x,a,x') / n(x,a)`,  `r̂(x,a)` = the mean reward seen after `(x, a)`,
///
/// and `sample` drawing `x' ~ P̂(·|x,a)` with reward `r̂(x,a)` (and `None` for a pair never tried),
/// against [`MleModel`] on 30 random streams of 0–300 transitions over 1–8 states and 1–3
/// actions (up to three outcomes per pair, some terminal). After a third, two thirds and all of
/// each stream, `count`, `r` and `p` must agree for every pair and next state to 1e-12. Then
/// `sample` is drawn 2000 times for every pair: every sample must carry `r̂(x,a)`, be an outcome
/// (next state and terminal flag) recorded for the pair, and each next state's frequency must lie
/// within 5 binomial standard errors `5 √(P̂(1 − P̂)/2000)` of `P̂` (a correct sampler fails this
/// with probability below 10⁻⁴ over the whole check). Names the slips: only the last outcome
/// kept ([`LastSeenModel`]), the last reward instead of the mean.
pub fn check_tabular_mle_model(student: &TabularModelFn) -> CheckReport {
    let name = "tabular MLE model";
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(2502);
    let cases = 30;
    for case in 0..cases {
        let n = rng.random_range(1..=8);
        let na = rng.random_range(1..=3);
        let length = if case == 0 {
            0
        } else {
            rng.random_range(1..=300)
        };
        // Each pair's possible outcomes, each with a fixed terminal flag.
        let choices: Vec<Vec<(usize, bool)>> = (0..n * na)
            .map(|_| {
                (0..rng.random_range(1..=3))
                    .map(|_| (rng.random_range(0..n), rng.random_bool(0.2)))
                    .collect()
            })
            .collect();
        let mut mine = student(n, na);
        let mut reference = MleModel::new(n, na);
        let mut last_seen = LastSeenModel::new(n, na);
        let mut last_reward = vec![f64::NAN; n * na];
        for t in 0..length {
            let (x, a) = (rng.random_range(0..n), rng.random_range(0..na));
            let options = &choices[x * na + a];
            let (next, terminal) = options[rng.random_range(0..options.len())];
            let reward = [-1.0, 0.0, 0.5, 2.0][rng.random_range(0..4)];
            let o = Outcome {
                reward,
                next,
                terminal,
            };
            mine.update(x, a, o);
            reference.update(x, a, o);
            last_seen.update(x, a, o);
            last_reward[x * na + a] = reward;
            let checkpoint = t + 1 == length || (t + 1) * 3 == length || (t + 1) * 3 == 2 * length;
            if !checkpoint {
                continue;
            }
            for x in 0..n {
                for a in 0..na {
                    let at = format!(
                        "case {case} ({n} states, {na} actions), after {} transitions",
                        t + 1
                    );
                    let (c, e) = (mine.count(x, a), reference.count(x, a));
                    if c != e {
                        return failed(
                            name,
                            case + 1,
                            format!("{at}: count({x}, {a}) is {c}, expected {e}"),
                        );
                    }
                    let (r, e) = (mine.r(x, a), reference.r(x, a));
                    if !super::close(r, e, 1e-12) {
                        let hint = if super::close(r, last_reward[x * na + a], 1e-12) {
                            " — yours is the last reward seen; r̂ is the mean of all of them"
                        } else {
                            ""
                        };
                        return failed(
                            name,
                            case + 1,
                            format!("{at}: r({x}, {a}) is {r}, expected {e}{hint}"),
                        );
                    }
                    for y in 0..n {
                        let (p, e) = (mine.p(x, a, y), reference.p(x, a, y));
                        if !super::close(p, e, 1e-12) {
                            let lossy = (0..n).all(|y| {
                                super::close(mine.p(x, a, y), last_seen.p(x, a, y), 1e-12)
                            });
                            let hint = if lossy {
                                " — yours keeps only the last outcome seen (LastSeenModel); P̂ \
                                 counts every one"
                            } else {
                                ""
                            };
                            return failed(
                                name,
                                case + 1,
                                format!("{at}: p({x}, {a}, {y}) is {p}, expected {e}{hint}"),
                            );
                        }
                    }
                }
            }
        }
        // Sampling.
        let mut stream = crate::seeded(8000 + case as u64);
        let draws = 2000;
        for x in 0..n {
            for a in 0..na {
                let at = format!("case {case}, sample({x}, {a})");
                if reference.count(x, a) == 0 {
                    if let Some(o) = mine.sample(x, a, &mut stream) {
                        return failed(
                            name,
                            case + 1,
                            format!("{at}: the pair was never tried, yet yours returned {o:?} (expected None)"),
                        );
                    }
                    continue;
                }
                let mut hits = vec![0usize; n];
                for _ in 0..draws {
                    let Some(o) = mine.sample(x, a, &mut stream) else {
                        return failed(
                            name,
                            case + 1,
                            format!("{at}: yours returned None for a tried pair"),
                        );
                    };
                    let recorded = choices[x * na + a].contains(&(o.next, o.terminal))
                        && o.next < n
                        && reference.p(x, a, o.next) > 0.0;
                    if !recorded {
                        return failed(
                            name,
                            case + 1,
                            format!("{at}: yours drew (next {}, terminal {}), never seen after this pair", o.next, o.terminal),
                        );
                    }
                    if !super::close(o.reward, reference.r(x, a), 1e-12) {
                        return failed(
                            name,
                            case + 1,
                            format!(
                                "{at}: a sample carries reward {}, expected r̂ = {}",
                                o.reward,
                                reference.r(x, a)
                            ),
                        );
                    }
                    hits[o.next] += 1;
                }
                for (y, &h) in hits.iter().enumerate() {
                    let p = reference.p(x, a, y);
                    let freq = h as f64 / draws as f64;
                    let tol = 5.0 * (p * (1.0 - p) / draws as f64).sqrt() + 1e-12;
                    if (freq - p).abs() > tol {
                        return failed(
                            name,
                            case + 1,
                            format!(
                                "{at}: next state {y} drawn with frequency {freq:.4} in {draws} draws, \
                                 P̂ = {p:.4} (allowed ±{tol:.4}, 5 standard errors)"
                            ),
                        );
                    }
                }
            }
        }
    }
    passed(name, cases)
}
