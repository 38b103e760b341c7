//! [`FiniteMdp`]: a finite MDP given by explicit tables, usable both as data for exact dynamic
//! programming ([`crate::exact`]) and as a steppable [`Env`].

use nalgebra::DMatrix;
use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

use crate::env::episode::Episode;
use crate::env::{Action, Env, EnvSnapshot, Space, StepOutcome};
use crate::error::{Error, Result};

/// Tolerance for "sums to 1" checks on probability rows.
const SUM_TOL: f64 = 1e-9;

/// The raw tables of a finite MDP, before validation.
///
/// [`FiniteMdp::new`] checks a spec and turns it into a [`FiniteMdp`]; [`FiniteMdp::to_spec`]
/// goes back. It is also the JSON file format documented on [`FiniteMdp`]: serde reads a file
/// into a spec (unknown fields refused), then [`FiniteMdp::new`] checks shapes and probabilities.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FiniteMdpSpec {
    /// Name, used as the env id.
    pub name: String,
    /// Free-text description (optional, ignored by the dynamics).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub description: Option<String>,
    /// Number of states `N ≥ 1`.
    pub n_states: usize,
    /// Number of actions `A ≥ 1`.
    pub n_actions: usize,
    /// Discount factor `γ ∈ [0, 1]`.
    pub gamma: f64,
    /// Initial distribution `ν`, `N` entries summing to 1.
    pub initial: Vec<f64>,
    /// `transitions[s][a][s2] = P(s2 | s, a)`: `N × A × N`, each innermost row summing to 1.
    pub transitions: Vec<Vec<Vec<f64>>>,
    /// `rewards[s][a] = R(s, a)`, the expected reward of taking `a` in `s`: `N × A`.
    pub rewards: Vec<Vec<f64>>,
    /// Terminal (absorbing) state indices; may be empty (or, in a file, absent or `null`).
    #[serde(default, deserialize_with = "null_as_empty")]
    pub terminal: Vec<usize>,
}

/// An absent or `null` list of terminal states is an empty one.
fn null_as_empty<'de, D: serde::Deserializer<'de>>(
    d: D,
) -> std::result::Result<Vec<usize>, D::Error> {
    Ok(<Option<Vec<usize>> as serde::Deserialize>::deserialize(d)?.unwrap_or_default())
}

/// A finite MDP with explicit dynamics `P(s'|s,a)`, expected rewards `R(s,a)`, an initial
/// distribution `ν`, a discount `γ` and optional terminal states.
///
/// # As data
///
/// The accessors [`p`](Self::p), [`reward`](Self::reward), [`initial`](Self::initial) and
/// [`gamma`](Self::gamma) give the tables that [`crate::exact`] solves exactly.
///
/// # As an environment
///
/// The observation is `[s as f64]` in `Discrete(n_states)`; actions are `Discrete(n_actions)`.
/// `reset` samples `s₀ ~ ν` with the env's own Xoshiro256++ RNG (`Some(seed)` reseeds it, `None`
/// continues the stream); `step(a)` samples `s' ~ P(·|s,a)` by inverse CDF, reports the expected
/// reward `R(s,a)` and sets `terminated` when `s'` is terminal. The env never truncates by itself:
/// wrap it in [`crate::env::TimeLimit`] when the MDP may run forever.
///
/// # Terminal states
///
/// A terminal state is absorbing: the episode ends on entering it. When an MDP is built, the
/// tables of every terminal state `t` are replaced by a zero-reward self-loop
/// (`P(t|t,a) = 1`, `R(t,a) = 0`), whatever the input gave for them, so the tables describe the
/// same process the env runs. The initial distribution must give terminal states probability 0.
///
/// # JSON schema
///
/// ```json
/// {
///   "name": "chain-5",                      // string, non-empty; the env id
///   "description": "optional free text",    // optional string
///   "n_states": 5,                          // integer N >= 1
///   "n_actions": 2,                         // integer A >= 1
///   "gamma": 0.95,                          // number in [0, 1]
///   "initial": [1, 0, 0, 0, 0],             // N probabilities summing to 1
///   "transitions": [                        // transitions[s][a][s'] = P(s'|s,a):
///     [[0.9, 0.1, 0, 0, 0], [0.1, 0.8, 0.1, 0, 0]],   // N lists of A rows of N probabilities,
///     ...                                              // each row summing to 1
///   ],
///   "rewards": [[-0.1, -0.1], ...],         // rewards[s][a] = R(s,a): N lists of A numbers
///   "terminal": [4]                         // optional list of distinct state indices < N
/// }
/// ```
///
/// (The `//` comments are for this page only: JSON has none.) Unknown fields are rejected, so a
/// misspelt field is reported instead of silently ignored. Probabilities must be finite and in
/// `[0, 1]`; "sums to 1" means within `1e-9`. Malformed or truncated text, a missing or unknown
/// field, or a value of the wrong type gives an [`Error::Json`] with the path to the field and
/// serde's line and column, e.g.
/// `mdp: transitions[0][1]: invalid type: integer `7`, expected a sequence at line 9 column 21`;
/// a document of the right types that breaks the rules above gives an [`Error::Invalid`] naming
/// the field, e.g.
/// `transitions[2][1] = [0.5, 0.4]: each row must sum to 1 within 1e-9 (this one sums to 0.9)`.
/// Examples live in `tests/data/mdp/`.
#[derive(Debug, Clone)]
pub struct FiniteMdp {
    name: String,
    description: Option<String>,
    n_states: usize,
    n_actions: usize,
    gamma: f64,
    initial: Vec<f64>,
    /// `p[a][(s, s2)] = P(s2 | s, a)`.
    p: Vec<DMatrix<f64>>,
    /// `r[(s, a)] = R(s, a)`.
    r: DMatrix<f64>,
    terminal: Vec<bool>,
    state: usize,
    episode: Episode,
}

impl FiniteMdp {
    /// Validates `spec` and builds the MDP (see the type docs for the rules and for how terminal
    /// states are handled). The env's RNG starts from seed 0 until the first seeded `reset`.
    pub fn new(spec: FiniteMdpSpec) -> Result<Self> {
        let FiniteMdpSpec {
            name,
            description,
            n_states: n,
            n_actions: na,
            gamma,
            initial,
            transitions,
            rewards,
            terminal,
        } = spec;

        if name.trim().is_empty() {
            return Err(Error::invalid(
                "name",
                format!("{name:?}"),
                "must be non-empty",
            ));
        }
        crate::error::check_at_least("n_states", n, 1)?;
        crate::error::check_at_least("n_actions", na, 1)?;
        crate::error::check_in_range("gamma", gamma, 0.0, 1.0)?;

        // Terminal states.
        let mut is_terminal = vec![false; n];
        for (i, &t) in terminal.iter().enumerate() {
            if t >= n {
                return Err(Error::invalid(
                    format!("terminal[{i}]"),
                    t,
                    format!("must be a state index in 0..{n} (n_states = {n})"),
                ));
            }
            if is_terminal[t] {
                return Err(Error::invalid(
                    format!("terminal[{i}]"),
                    t,
                    "each terminal state must be listed once",
                ));
            }
            is_terminal[t] = true;
        }

        // Initial distribution.
        check_len("initial", initial.len(), n, "n_states")?;
        check_distribution("initial", &initial)?;
        for (s, &q) in initial.iter().enumerate() {
            if is_terminal[s] && q > 0.0 {
                return Err(Error::invalid(
                    format!("initial[{s}]"),
                    q,
                    format!("state {s} is terminal, so its initial probability must be 0"),
                ));
            }
        }

        // Transitions.
        check_len("transitions", transitions.len(), n, "n_states")?;
        let mut p = vec![DMatrix::zeros(n, n); na];
        for (s, per_action) in transitions.iter().enumerate() {
            check_len(
                &format!("transitions[{s}]"),
                per_action.len(),
                na,
                "n_actions",
            )?;
            for (a, row) in per_action.iter().enumerate() {
                let field = format!("transitions[{s}][{a}]");
                check_len(&field, row.len(), n, "n_states")?;
                check_distribution(&field, row)?;
                for (s2, &q) in row.iter().enumerate() {
                    p[a][(s, s2)] = q;
                }
            }
        }

        // Rewards.
        check_len("rewards", rewards.len(), n, "n_states")?;
        let mut r = DMatrix::zeros(n, na);
        for (s, row) in rewards.iter().enumerate() {
            check_len(&format!("rewards[{s}]"), row.len(), na, "n_actions")?;
            for (a, &x) in row.iter().enumerate() {
                if !x.is_finite() {
                    return Err(Error::invalid(
                        format!("rewards[{s}][{a}]"),
                        x,
                        "must be a finite number",
                    ));
                }
                r[(s, a)] = x;
            }
        }

        // Terminal states become zero-reward self-loops.
        for t in (0..n).filter(|&t| is_terminal[t]) {
            for (a, pa) in p.iter_mut().enumerate() {
                pa.row_mut(t).fill(0.0);
                pa[(t, t)] = 1.0;
                r[(t, a)] = 0.0;
            }
        }

        Ok(FiniteMdp {
            name,
            description,
            n_states: n,
            n_actions: na,
            gamma,
            initial,
            p,
            r,
            terminal: is_terminal,
            state: 0,
            episode: Episode::default(),
        })
    }

    /// Parses and validates an MDP from JSON text in the schema documented on [`FiniteMdp`].
    ///
    /// Text that is not JSON, or not of the schema's fields and types, gives
    /// `Error::Json { what: "mdp", .. }` with the path to the field; a table that breaks the rules
    /// (shapes, probabilities) gives an [`Error::Invalid`] naming the field.
    pub fn from_json_str(text: &str) -> Result<Self> {
        Self::parse(text, "mdp")
    }

    /// Reads `path` and parses it as [`from_json_str`](Self::from_json_str) does; JSON errors name
    /// the file, a missing or unreadable file gives [`Error::Io`].
    pub fn from_json_file(path: impl AsRef<std::path::Path>) -> Result<Self> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        Self::parse(&text, &path.display().to_string())
    }

    fn parse(text: &str, what: &str) -> Result<Self> {
        let mut de = serde_json::Deserializer::from_str(text);
        let spec: FiniteMdpSpec = serde_path_to_error::deserialize(&mut de).map_err(|e| {
            // The path of an error outside any field is ".".
            let path = match e.path().to_string() {
                p if p == "." => String::new(),
                p => p,
            };
            Error::json_at(what, path, e.into_inner())
        })?;
        de.end().map_err(|e| Error::json(what, e))?;
        Self::new(spec)
    }

    /// The tables as a [`FiniteMdpSpec`] (terminal rows already replaced by self-loops).
    pub fn to_spec(&self) -> FiniteMdpSpec {
        let (n, na) = (self.n_states, self.n_actions);
        FiniteMdpSpec {
            name: self.name.clone(),
            description: self.description.clone(),
            n_states: n,
            n_actions: na,
            gamma: self.gamma,
            initial: self.initial.clone(),
            transitions: (0..n)
                .map(|s| {
                    (0..na)
                        .map(|a| (0..n).map(|s2| self.p(s, a, s2)).collect())
                        .collect()
                })
                .collect(),
            rewards: (0..n)
                .map(|s| (0..na).map(|a| self.reward(s, a)).collect())
                .collect(),
            terminal: self.terminal_states(),
        }
    }

    /// The MDP as pretty-printed JSON that [`from_json_str`](Self::from_json_str) reads back.
    pub fn to_json_string(&self) -> String {
        serde_json::to_string_pretty(&self.to_spec()).expect("an MDP spec always serializes")
    }

    /// A random MDP for tests and experiments: every row `P(·|s,a)` and the initial distribution
    /// are drawn from a flat Dirichlet (normalized exponentials), rewards uniformly from
    /// `[-1, 1)`; no terminal states. The same arguments give the same MDP. Errors as
    /// [`new`](Self::new) does if `n_states` or `n_actions` is 0 or `gamma` is not in `[0, 1]`.
    pub fn random(n_states: usize, n_actions: usize, gamma: f64, seed: u64) -> Result<Self> {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
        let mut dirichlet = |k: usize| -> Vec<f64> {
            // -ln(1 - u) with u in [0, 1) is Exp(1) and finite.
            let w: Vec<f64> = (0..k)
                .map(|_| -(1.0 - rng.random::<f64>()).ln() + 1e-12)
                .collect();
            let total: f64 = w.iter().sum();
            w.iter().map(|x| x / total).collect()
        };
        let initial = dirichlet(n_states);
        let transitions = (0..n_states)
            .map(|_| (0..n_actions).map(|_| dirichlet(n_states)).collect())
            .collect();
        let rewards = (0..n_states)
            .map(|_| {
                (0..n_actions)
                    .map(|_| rng.random_range(-1.0..1.0))
                    .collect()
            })
            .collect();
        let spec = FiniteMdpSpec {
            name: format!("random-{n_states}x{n_actions}-seed{seed}"),
            description: None,
            n_states,
            n_actions,
            gamma,
            initial,
            transitions,
            rewards,
            terminal: Vec::new(),
        };
        FiniteMdp::new(spec)
    }

    /// The same MDP with discount `gamma` (checked to lie in `[0, 1]`).
    pub fn with_gamma(&self, gamma: f64) -> Result<Self> {
        crate::error::check_in_range("gamma", gamma, 0.0, 1.0)?;
        let mut m = self.clone();
        m.gamma = gamma;
        Ok(m)
    }

    /// The name (also the env id).
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The optional free-text description.
    pub fn description(&self) -> Option<&str> {
        self.description.as_deref()
    }

    /// Number of states `N`.
    pub fn n_states(&self) -> usize {
        self.n_states
    }

    /// Number of actions `A`.
    pub fn n_actions(&self) -> usize {
        self.n_actions
    }

    /// Discount factor `γ`.
    pub fn gamma(&self) -> f64 {
        self.gamma
    }

    /// Transition probability `P(s2 | s, a)`.
    ///
    /// # Panics
    ///
    /// If an index is out of range.
    pub fn p(&self, s: usize, a: usize, s2: usize) -> f64 {
        self.p[a][(s, s2)]
    }

    /// The `N × N` transition matrix of action `a`: entry `(s, s2)` is `P(s2 | s, a)`.
    ///
    /// # Panics
    ///
    /// If `a` is out of range.
    pub fn transition_matrix(&self, a: usize) -> &DMatrix<f64> {
        &self.p[a]
    }

    /// Expected reward `R(s, a)` (0 for terminal `s`).
    ///
    /// # Panics
    ///
    /// If an index is out of range.
    pub fn reward(&self, s: usize, a: usize) -> f64 {
        self.r[(s, a)]
    }

    /// The `N × A` reward table: entry `(s, a)` is `R(s, a)`.
    pub fn rewards(&self) -> &DMatrix<f64> {
        &self.r
    }

    /// Initial distribution `ν` (`N` entries summing to 1).
    pub fn initial(&self) -> &[f64] {
        &self.initial
    }

    /// True if `s` is a terminal (absorbing) state.
    ///
    /// # Panics
    ///
    /// If `s` is out of range.
    pub fn is_terminal(&self, s: usize) -> bool {
        self.terminal[s]
    }

    /// The terminal states, in increasing order.
    pub fn terminal_states(&self) -> Vec<usize> {
        (0..self.n_states).filter(|&s| self.terminal[s]).collect()
    }

    /// The current state of the env.
    pub fn current_state(&self) -> usize {
        self.state
    }
}

impl Env for FiniteMdp {
    fn id(&self) -> &str {
        &self.name
    }

    fn observation_space(&self) -> Space {
        Space::Discrete { n: self.n_states }
    }

    fn action_space(&self) -> Space {
        Space::Discrete { n: self.n_actions }
    }

    fn reset_into(&mut self, seed: Option<u64>, obs: &mut [f64]) {
        let rng = self.episode.start(seed);
        self.state = sample(rng, self.initial.iter().copied());
        self.observe(obs);
    }

    fn step_into(&mut self, action: &Action, obs: &mut [f64]) -> Result<StepOutcome> {
        self.episode
            .check_step(&self.name, action, &self.action_space(), obs, 1)?;
        let a = match action {
            Action::Discrete(a) => *a,
            Action::Continuous(_) => unreachable!("validated as discrete"),
        };
        let s = self.state;
        let s2 = sample(&mut self.episode.rng, self.p[a].row(s).iter().copied());
        let reward = self.r[(s, a)];
        self.state = s2;
        self.observe(obs);
        Ok(self.episode.outcome(reward, self.terminal[s2]))
    }

    fn state(&self) -> Vec<f64> {
        vec![self.state as f64]
    }

    fn set_state(&mut self, state: &[f64]) -> Result<()> {
        self.state = super::state_index(state, self.n_states, |_| true, "an integer")?;
        self.episode.restart();
        Ok(())
    }

    fn observe(&self, obs: &mut [f64]) {
        obs[0] = self.state as f64;
    }

    fn snapshot(&self) -> Result<EnvSnapshot> {
        let (state, rng) = (vec![self.state as f64], Some(self.episode.rng.clone()));
        Ok(EnvSnapshot::base(
            &self.name,
            state,
            rng,
            self.episode.done,
            0,
        ))
    }

    fn restore(&mut self, snapshot: &EnvSnapshot) -> Result<()> {
        snapshot.check_base(&self.name)?;
        let state = super::state_index(&snapshot.state, self.n_states, |_| true, "an integer")?;
        let rng = snapshot.rng_of()?;
        (self.state, self.episode.rng, self.episode.done) = (state, rng, snapshot.done);
        Ok(())
    }
}

/// Inverse-CDF sample from `probs` (summing to 1) with `rng`; never returns a zero-probability
/// index.
fn sample(rng: &mut Xoshiro256PlusPlus, probs: impl Iterator<Item = f64>) -> usize {
    let u: f64 = rng.random();
    let mut cum = 0.0;
    let mut last_positive = 0;
    for (i, q) in probs.enumerate() {
        if q > 0.0 {
            cum += q;
            last_positive = i;
            if u < cum {
                return i;
            }
        }
    }
    // Round-off left `cum` slightly below 1 and `u` above it.
    last_positive
}

/// Errors unless a list has the length its field requires.
fn check_len(field: &str, len: usize, want: usize, want_name: &str) -> Result<()> {
    if len == want {
        Ok(())
    } else {
        Err(Error::invalid(
            field,
            entries(len),
            format!("must have {want_name} = {want} entries"),
        ))
    }
}

/// `"1 entry"`, `"3 entries"`.
fn entries(len: usize) -> String {
    if len == 1 {
        "1 entry".to_string()
    } else {
        format!("{len} entries")
    }
}

/// Errors unless `row` is a probability vector: finite entries in `[0, 1]` summing to 1.
fn check_distribution(field: &str, row: &[f64]) -> Result<()> {
    for (i, &q) in row.iter().enumerate() {
        if !(q.is_finite() && (0.0..=1.0).contains(&q)) {
            return Err(Error::invalid(
                format!("{field}[{i}]"),
                q,
                "must be a probability in [0, 1]",
            ));
        }
    }
    let sum: f64 = row.iter().sum();
    if (sum - 1.0).abs() > SUM_TOL {
        let what = if field == "initial" {
            "the initial distribution"
        } else {
            "each row"
        };
        return Err(Error::invalid(
            field,
            short_list(row),
            format!(
                "{what} must sum to 1 within {SUM_TOL:e} (this one sums to {})",
                short_num(sum)
            ),
        ));
    }
    Ok(())
}

/// A number with at most 12 decimals, trailing zeros trimmed (so `0.2 + 0.7` prints `0.9`).
fn short_num(x: f64) -> String {
    let s = format!("{x:.12}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    s.to_string()
}

/// A list for an error message, elided after 8 entries.
fn short_list(v: &[f64]) -> String {
    let mut parts: Vec<String> = v.iter().take(8).map(|&x| short_num(x)).collect();
    if v.len() > 8 {
        parts.push(format!("… ({} entries)", v.len()));
    }
    format!("[{}]", parts.join(", "))
}
