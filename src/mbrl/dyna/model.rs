//! The learned models of a finite MDP that Dyna plans with: `P̂(x'|x,a)` and `r̂(x,a)` from the
//! real transitions seen — the maximum-likelihood counts, or the last outcome seen.

use rand::RngExt;

use crate::Rng;

/// One transition as the model stores and replays it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Outcome {
    /// The reward `r`.
    pub reward: f64,
    /// The next state `x'`.
    pub next: usize,
    /// True if `x'` is terminal (no bootstrapping past it).
    pub terminal: bool,
}

/// A learned model of a finite MDP: `P̂(x'|x,a)` and `r̂(x,a)` from the real transitions seen.
pub trait TabularModel: Send + Sync {
    /// Records the real transition `(x, a) → outcome`.
    fn update(&mut self, x: usize, a: usize, outcome: Outcome);
    /// A simulated transition `x' ~ P̂(·|x,a)` with reward `r̂(x,a)`; `None` if `(x, a)` was
    /// never tried.
    fn sample(&self, x: usize, a: usize, rng: &mut Rng) -> Option<Outcome>;
    /// `P̂(next|x,a)` (0 for a pair never tried).
    fn p(&self, x: usize, a: usize, next: usize) -> f64;
    /// `r̂(x,a)` (0 for a pair never tried).
    fn r(&self, x: usize, a: usize) -> f64;
    /// How many times `(x, a)` was tried.
    fn count(&self, x: usize, a: usize) -> usize;
}

/// The maximum-likelihood model of the lecture:
/// `P̂(x'|x,a) = #{X'_i = x', X_i = x, A_i = a} / #{X_i = x, A_i = a}`, `r̂(x,a)` = the mean of
/// the rewards seen after `(x, a)`. Sampling draws `x'` from the empirical distribution (without
/// touching the random stream when only one outcome was ever seen, so on a deterministic world it
/// replays exactly as [`LastSeenModel`] does).
#[derive(Debug, Clone, PartialEq)]
pub struct MleModel {
    n_actions: usize,
    /// `#{X_i = x, A_i = a}` at index `x · A + a`.
    counts: Vec<usize>,
    /// The sum of the rewards seen after `(x, a)`.
    reward_sums: Vec<f64>,
    /// `(x', terminal, count)` for every outcome seen after `(x, a)`, in order of first sight.
    outcomes: Vec<Vec<(usize, bool, usize)>>,
}

impl MleModel {
    /// An empty model of `n_states × n_actions` pairs.
    pub fn new(n_states: usize, n_actions: usize) -> Self {
        MleModel {
            n_actions,
            counts: vec![0; n_states * n_actions],
            reward_sums: vec![0.0; n_states * n_actions],
            outcomes: vec![Vec::new(); n_states * n_actions],
        }
    }
}

impl TabularModel for MleModel {
    fn update(&mut self, x: usize, a: usize, o: Outcome) {
        let i = x * self.n_actions + a;
        self.counts[i] += 1;
        self.reward_sums[i] += o.reward;
        match self.outcomes[i]
            .iter_mut()
            .find(|(next, terminal, _)| (*next, *terminal) == (o.next, o.terminal))
        {
            Some((_, _, count)) => *count += 1,
            None => self.outcomes[i].push((o.next, o.terminal, 1)),
        }
    }

    fn sample(&self, x: usize, a: usize, rng: &mut Rng) -> Option<Outcome> {
        let i = x * self.n_actions + a;
        let seen = &self.outcomes[i];
        let (next, terminal) = match seen.as_slice() {
            [] => return None,
            [(next, terminal, _)] => (*next, *terminal),
            _ => {
                // The k-th of the `n` recorded transitions, k uniform: x' with probability P̂.
                let mut k = rng.random_range(0..self.counts[i]);
                let &(next, terminal, _) = seen
                    .iter()
                    .find(|(_, _, count)| {
                        let hit = k < *count;
                        k = k.saturating_sub(*count);
                        hit
                    })
                    .expect("the counts sum to the total");
                (next, terminal)
            }
        };
        Some(Outcome {
            reward: self.r(x, a),
            next,
            terminal,
        })
    }

    fn p(&self, x: usize, a: usize, next: usize) -> f64 {
        let i = x * self.n_actions + a;
        let hits: usize = self.outcomes[i]
            .iter()
            .filter(|(n, _, _)| *n == next)
            .map(|(_, _, c)| c)
            .sum();
        if self.counts[i] == 0 {
            0.0
        } else {
            hits as f64 / self.counts[i] as f64
        }
    }

    fn r(&self, x: usize, a: usize) -> f64 {
        let i = x * self.n_actions + a;
        if self.counts[i] == 0 {
            0.0
        } else {
            self.reward_sums[i] / self.counts[i] as f64
        }
    }

    fn count(&self, x: usize, a: usize) -> usize {
        self.counts[x * self.n_actions + a]
    }
}

/// Sutton & Barto's deterministic model for the mazes: `(x, a)` leads to the outcome last seen
/// after it (`P̂(x'|x,a) = 1` for that `x'`). In a world that changes, it forgets the old
/// outcome at once, where the maximum-likelihood model would average old and new.
#[derive(Debug, Clone, PartialEq)]
pub struct LastSeenModel {
    n_actions: usize,
    last: Vec<Option<Outcome>>,
    counts: Vec<usize>,
}

impl LastSeenModel {
    /// An empty model of `n_states × n_actions` pairs.
    pub fn new(n_states: usize, n_actions: usize) -> Self {
        LastSeenModel {
            n_actions,
            last: vec![None; n_states * n_actions],
            counts: vec![0; n_states * n_actions],
        }
    }
}

impl TabularModel for LastSeenModel {
    fn update(&mut self, x: usize, a: usize, outcome: Outcome) {
        let i = x * self.n_actions + a;
        self.last[i] = Some(outcome);
        self.counts[i] += 1;
    }

    fn sample(&self, x: usize, a: usize, _rng: &mut Rng) -> Option<Outcome> {
        self.last[x * self.n_actions + a]
    }

    fn p(&self, x: usize, a: usize, next: usize) -> f64 {
        match self.last[x * self.n_actions + a] {
            Some(o) if o.next == next => 1.0,
            _ => 0.0,
        }
    }

    fn r(&self, x: usize, a: usize) -> f64 {
        self.last[x * self.n_actions + a].map_or(0.0, |o| o.reward)
    }

    fn count(&self, x: usize, a: usize) -> usize {
        self.counts[x * self.n_actions + a]
    }
}

/// Which model Dyna learns.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
pub enum ModelKind {
    /// [`MleModel`]: counts → `P̂(x'|x,a)`, mean reward (the lecture's).
    Mle,
    /// [`LastSeenModel`]: the last outcome seen (Sutton & Barto's, for the mazes).
    #[cfg_attr(feature = "cli", value(alias = "last_seen"))]
    LastSeen,
}

crate::error::named_choice!(ModelKind, "model");

impl ModelKind {
    /// Both kinds.
    pub const ALL: [ModelKind; 2] = [ModelKind::Mle, ModelKind::LastSeen];

    /// `mle` or `last-seen`.
    pub fn name(self) -> &'static str {
        match self {
            ModelKind::Mle => "mle",
            ModelKind::LastSeen => "last-seen",
        }
    }

    /// An empty model of this kind.
    pub fn build(self, n_states: usize, n_actions: usize) -> Box<dyn TabularModel> {
        match self {
            ModelKind::Mle => Box::new(MleModel::new(n_states, n_actions)),
            ModelKind::LastSeen => Box::new(LastSeenModel::new(n_states, n_actions)),
        }
    }
}
