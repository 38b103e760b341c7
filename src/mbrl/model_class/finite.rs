//! Block models on finite state spaces: tabular and state aggregation, fitted by maximum
//! likelihood and by feature matching (least squares over the simplex).

use nalgebra::{DMatrix, DVector};

use crate::env::tabular::FiniteMdp;
use crate::error::{Error, Result};
use crate::Rng;

/// Transition counts `n(x, a, x')` of a finite MDP: the sufficient statistic of a batch of
/// transitions for every finite model here. Entries are `f64` so that "population data", counts
/// proportional to the true `P(x'|x,a)` ([`TransitionCounts::expected`]), use the same code as
/// samples.
#[derive(Debug, Clone, PartialEq)]
pub struct TransitionCounts {
    n_states: usize,
    n_actions: usize,
    /// `n(x, a, x')` at `(x · A + a) · N + x'`.
    counts: Vec<f64>,
}

impl TransitionCounts {
    /// No transitions yet.
    pub fn new(n_states: usize, n_actions: usize) -> Self {
        TransitionCounts {
            n_states,
            n_actions,
            counts: vec![0.0; n_states * n_actions * n_states],
        }
    }

    /// `per_pair` sampled transitions `X' ~ P(·|x,a)` from every pair `(x, a)` of `mdp` (a
    /// stratified design, so every pair is tried), drawn by inverse CDF from `rng`.
    pub fn sample(mdp: &FiniteMdp, per_pair: usize, rng: &mut Rng) -> Self {
        use rand::RngExt;
        let (n, na) = (mdp.n_states(), mdp.n_actions());
        let mut data = TransitionCounts::new(n, na);
        for x in 0..n {
            for a in 0..na {
                for _ in 0..per_pair {
                    let u: f64 = rng.random();
                    let mut cdf = 0.0;
                    // The last state catches the rounding of the CDF below 1.
                    let next = (0..n)
                        .find(|&s| {
                            cdf += mdp.p(x, a, s);
                            u < cdf
                        })
                        .unwrap_or(n - 1);
                    data.add(x, a, next, 1.0);
                }
            }
        }
        data
    }

    /// The population version of [`TransitionCounts::sample`]: `n(x, a, x') = per_pair ·
    /// P(x'|x,a)`, what the counts of `per_pair` samples per pair average to.
    pub fn expected(mdp: &FiniteMdp, per_pair: f64) -> Self {
        let (n, na) = (mdp.n_states(), mdp.n_actions());
        let mut data = TransitionCounts::new(n, na);
        for x in 0..n {
            for a in 0..na {
                for s in 0..n {
                    data.add(x, a, s, per_pair * mdp.p(x, a, s));
                }
            }
        }
        data
    }

    /// Records `weight` transitions `(x, a) → next`.
    pub fn add(&mut self, x: usize, a: usize, next: usize, weight: f64) {
        self.counts[(x * self.n_actions + a) * self.n_states + next] += weight;
    }

    /// `N`.
    pub fn n_states(&self) -> usize {
        self.n_states
    }

    /// `A`.
    pub fn n_actions(&self) -> usize {
        self.n_actions
    }

    /// `n(x, a, x')`.
    pub fn count(&self, x: usize, a: usize, next: usize) -> f64 {
        self.counts[(x * self.n_actions + a) * self.n_states + next]
    }

    /// The counts `n(x, a, ·)` of one pair, indexed by `x'`.
    pub fn row(&self, x: usize, a: usize) -> &[f64] {
        let start = (x * self.n_actions + a) * self.n_states;
        &self.counts[start..start + self.n_states]
    }

    /// `n(x, a) = Σ_{x'} n(x, a, x')`.
    pub fn tries(&self, x: usize, a: usize) -> f64 {
        self.row(x, a).iter().sum()
    }

    /// The number of transitions `n = Σ n(x, a, x')`.
    pub fn total(&self) -> f64 {
        self.counts.iter().sum()
    }

    /// [`TransitionCounts::total`], or an error if it is not positive (a loss averaged over no
    /// transitions is undefined).
    pub fn checked_total(&self) -> Result<f64> {
        let n = self.total();
        if n > 0.0 {
            Ok(n)
        } else {
            Err(Error::invalid(
                "data",
                n,
                "must hold at least one transition",
            ))
        }
    }
}

/// A partition of the states into blocks: the class of [`BlockModel`]s
/// `P̂_q(x'|x,a) = q_{x,a}(b(x')) / |b(x')|`.
#[derive(Debug, Clone, PartialEq)]
pub struct BlockClass {
    /// `b(x)` for every state.
    block_of: Vec<usize>,
    /// `|k|` for every block.
    sizes: Vec<usize>,
}

impl BlockClass {
    /// The class from the block of each state; blocks must be numbered `0..K` with none empty.
    pub fn new(block_of: Vec<usize>) -> Result<Self> {
        let k = block_of.iter().max().map_or(0, |&b| b + 1);
        let mut sizes = vec![0; k];
        for &b in &block_of {
            sizes[b] += 1;
        }
        if let Some(empty) = sizes.iter().position(|&s| s == 0) {
            return Err(Error::invalid(
                "block_of",
                format!("{block_of:?}"),
                format!("blocks must be numbered 0..K with none empty (block {empty} is)"),
            ));
        }
        if block_of.is_empty() {
            return Err(Error::invalid("block_of", "[]", "needs at least one state"));
        }
        Ok(BlockClass { block_of, sizes })
    }

    /// One state per block: the unconstrained tabular class.
    pub fn tabular(n_states: usize) -> Self {
        BlockClass {
            block_of: (0..n_states).collect(),
            sizes: vec![1; n_states],
        }
    }

    /// State aggregation into `n_blocks` runs of consecutive states, as equal in size as
    /// possible (the first `N mod K` blocks one state larger).
    pub fn contiguous(n_states: usize, n_blocks: usize) -> Result<Self> {
        if n_blocks == 0 || n_blocks > n_states {
            return Err(Error::invalid(
                "n_blocks",
                n_blocks,
                format!("must be in 1..={n_states} (the number of states)"),
            ));
        }
        let block_of = (0..n_states).map(|x| x * n_blocks / n_states).collect();
        BlockClass::new(block_of)
    }

    /// `N`.
    pub fn n_states(&self) -> usize {
        self.block_of.len()
    }

    /// `K`.
    pub fn n_blocks(&self) -> usize {
        self.sizes.len()
    }

    /// `b(x)`.
    pub fn block_of(&self, x: usize) -> usize {
        self.block_of[x]
    }

    /// The `K × d` matrix of block means of the features, row `k` = `(1/|k|) Σ_{x' ∈ k} φ(x')`,
    /// from the `N × d` feature table `phi`: `E_{P̂_q}[φ(X')|x,a] = Mᵀ q_{x,a}` for this `M`.
    pub fn block_means(&self, phi: &DMatrix<f64>) -> DMatrix<f64> {
        let mut m = DMatrix::zeros(self.n_blocks(), phi.ncols());
        for (x, &b) in self.block_of.iter().enumerate() {
            for j in 0..phi.ncols() {
                m[(b, j)] += phi[(x, j)] / self.sizes[b] as f64;
            }
        }
        m
    }

    fn check_data(&self, data: &TransitionCounts) -> Result<()> {
        if data.n_states() != self.n_states() {
            return Err(Error::invalid(
                "data",
                format!("{} states", data.n_states()),
                format!("must have the class's {} states", self.n_states()),
            ));
        }
        Ok(())
    }

    /// The model that puts `q_{x,a}(k) = |k| / N` on every block: the uniform next state, what a
    /// pair with no data gets.
    fn uniform_q(&self) -> DVector<f64> {
        let n = self.n_states() as f64;
        DVector::from_iterator(self.n_blocks(), self.sizes.iter().map(|&s| s as f64 / n))
    }

    /// The model with `q_{x,a} = fit(x · A + a, n(x, a, ·), n(x, a))` for every pair tried, and
    /// the uniform next state for every pair never tried (the losses here split over pairs).
    fn per_pair(
        &self,
        data: &TransitionCounts,
        fit: impl Fn(usize, &[f64], f64) -> DVector<f64>,
    ) -> BlockModel {
        let na = data.n_actions();
        let q = (0..self.n_states() * na)
            .map(|i| {
                let (x, a) = (i / na, i % na);
                let tries = data.tries(x, a);
                if tries > 0.0 {
                    fit(i, data.row(x, a), tries)
                } else {
                    self.uniform_q()
                }
            })
            .collect();
        BlockModel {
            class: self.clone(),
            n_actions: na,
            q,
        }
    }

    // ANCHOR: block_mle
    /// The maximum-likelihood model: `q̂_{x,a}(k) = n(x, a, k) / n(x, a)`, the fraction of the
    /// tries of `(x, a)` that landed in block `k` (uniform next state for a pair never tried).
    pub fn fit_mle(&self, data: &TransitionCounts) -> Result<BlockModel> {
        self.check_data(data)?;
        Ok(self.per_pair(data, |_, row, tries| {
            let mut q = DVector::zeros(self.n_blocks());
            for (next, &c) in row.iter().enumerate() {
                q[self.block_of[next]] += c / tries;
            }
            q
        }))
    }
    // ANCHOR_END: block_mle

    // ANCHOR: block_feature_mean
    /// The model that matches the features' conditional mean best in least squares:
    ///
    /// ```text
    /// q_{x,a} = argmin_{q ∈ Δ_K}  Σ_{x'} n(x, a, x') ‖φ(x') − Mᵀ q‖²  =  argmin_{q ∈ Δ_K} ‖φ̄_{x,a} − Mᵀ q‖²
    /// ```
    ///
    /// (`M` = [`BlockClass::block_means`], `φ̄_{x,a}` = the mean of `φ(X'_i)` over the tries of
    /// `(x, a)`; the two objectives differ by a constant and the factor `n(x, a)`). `phi` is the
    /// `N × d` feature table. The minimizer need not be unique (e.g. `d < K − 1`); this returns
    /// the one [`simplex_least_squares`] finds from the MLE, so where the MLE already matches the
    /// features, the MLE. A pair never tried keeps the uniform next state.
    pub fn fit_feature_mean(
        &self,
        data: &TransitionCounts,
        phi: &DMatrix<f64>,
    ) -> Result<BlockModel> {
        self.check_data(data)?;
        if phi.nrows() != self.n_states() {
            return Err(Error::invalid(
                "phi",
                format!("{} rows", phi.nrows()),
                format!("must have one row per state ({})", self.n_states()),
            ));
        }
        let m = self.block_means(phi).transpose(); // d × K: q ↦ E_P̂[φ(X')]
        let mle = self.fit_mle(data)?;
        Ok(self.per_pair(data, |i, row, tries| {
            // φ̄_{x,a}: the empirical mean of φ(X') after (x, a).
            let mut target = DVector::zeros(phi.ncols());
            for (next, &c) in row.iter().enumerate() {
                target += phi.row(next).transpose() * (c / tries);
            }
            simplex_least_squares(&m, &target, &mle.q[i])
        }))
    }
    // ANCHOR_END: block_feature_mean
}

/// A fitted [`BlockClass`] model: `q_{x,a}` for every pair.
#[derive(Debug, Clone, PartialEq)]
pub struct BlockModel {
    class: BlockClass,
    n_actions: usize,
    /// `q_{x,a}` at `x · A + a`.
    q: Vec<DVector<f64>>,
}

impl BlockModel {
    /// The model with block probabilities `q[x · A + a] = q_{x,a}`: one vector of `K`
    /// probabilities (each in `[0, 1]`, summing to 1 within `1e-9`) per state-action pair.
    pub fn from_q(class: &BlockClass, n_actions: usize, q: Vec<DVector<f64>>) -> Result<Self> {
        let pairs = class.n_states() * n_actions;
        if q.len() != pairs {
            return Err(Error::invalid(
                "q",
                format!("{} rows", q.len()),
                format!("must have one per state-action pair ({pairs})"),
            ));
        }
        for (i, row) in q.iter().enumerate() {
            let valid = row.len() == class.n_blocks()
                && row.iter().all(|p| p.is_finite() && (0.0..=1.0).contains(p))
                && (row.sum() - 1.0).abs() <= 1e-9;
            if !valid {
                return Err(Error::invalid(
                    format!("q[{i}]"),
                    format!("{:?}", row.as_slice()),
                    format!(
                        "must be a probability vector over the class's {} blocks",
                        class.n_blocks()
                    ),
                ));
            }
        }
        Ok(BlockModel {
            class: class.clone(),
            n_actions,
            q,
        })
    }

    /// The class the model belongs to.
    pub fn class(&self) -> &BlockClass {
        &self.class
    }

    /// The block probabilities `q_{x,a}`.
    pub fn q(&self, x: usize, a: usize) -> &DVector<f64> {
        &self.q[x * self.n_actions + a]
    }

    /// `P̂(x'|x,a) = q_{x,a}(b(x')) / |b(x')|`.
    pub fn p(&self, x: usize, a: usize, next: usize) -> f64 {
        let b = self.class.block_of[next];
        self.q(x, a)[b] / self.class.sizes[b] as f64
    }

    /// The predicted feature mean `E_{P̂}[φ(X')|x,a] = Σ_{x'} P̂(x'|x,a) φ(x')` for the `N × d`
    /// feature table `phi`.
    pub fn feature_mean(&self, x: usize, a: usize, phi: &DMatrix<f64>) -> DVector<f64> {
        let mut mean = DVector::zeros(phi.ncols());
        for next in 0..self.class.n_states() {
            mean += phi.row(next).transpose() * self.p(x, a, next);
        }
        mean
    }

    /// `(P̂ V)(x, a) = Σ_{x'} P̂(x'|x,a) V(x')` for every pair, as an `N × A` matrix.
    pub fn expected_value(&self, v: &DVector<f64>) -> DMatrix<f64> {
        let n = self.class.n_states();
        let phi = DMatrix::from_column_slice(n, 1, v.as_slice());
        DMatrix::from_fn(n, self.n_actions, |x, a| self.feature_mean(x, a, &phi)[0])
    }

    /// The MDP with this model's dynamics and the rewards, discount, initial distribution and
    /// terminal states of `mdp` (the planner's view of the world).
    pub fn to_mdp(&self, mdp: &FiniteMdp) -> Result<FiniteMdp> {
        let n = self.class.n_states();
        if (mdp.n_states(), mdp.n_actions()) != (n, self.n_actions) {
            return Err(Error::invalid(
                "mdp",
                format!("{}×{}", mdp.n_states(), mdp.n_actions()),
                format!(
                    "must have the model's {n} states and {} actions",
                    self.n_actions
                ),
            ));
        }
        let mut spec = mdp.to_spec();
        spec.name = format!("{} (model)", spec.name);
        spec.transitions = (0..n)
            .map(|x| {
                (0..self.n_actions)
                    .map(|a| (0..n).map(|s| self.p(x, a, s)).collect())
                    .collect()
            })
            .collect();
        FiniteMdp::new(spec)
    }
}

/// The Euclidean projection of `v` onto the probability simplex `{q ≥ 0, Σ q = 1}` (sort the
/// entries, find the threshold `τ` with `Σ max(v − τ, 0) = 1`).
pub fn project_to_simplex(v: &DVector<f64>) -> DVector<f64> {
    let mut sorted: Vec<f64> = v.iter().copied().collect();
    sorted.sort_by(|a, b| b.total_cmp(a));
    let mut sum = 0.0;
    let mut tau = 0.0;
    for (j, &s) in sorted.iter().enumerate() {
        sum += s;
        let t = (sum - 1.0) / (j + 1) as f64;
        if s - t > 0.0 {
            tau = t;
        }
    }
    v.map(|x| (x - tau).max(0.0))
}

// ANCHOR: simplex_least_squares
/// `argmin_{q ∈ Δ_K} ½ ‖M q − b‖²` for a `d × K` matrix `M`, starting from `start ∈ Δ_K`.
///
/// - **One feature** (`d = 1`, IterVAML's case): the model's prediction `mᵀq` ranges over
///   `[min_k m_k, max_k m_k]`, so every `q` with `mᵀq = t* = clamp(b, min m, max m)` is a
///   minimizer. This returns the one that moves the least mass from `start`: mix `start` with
///   the vertex of the largest (or smallest) `m_k`, `q = (1 − λ) start + λ e_k`, with the `λ ∈
///   [0, 1]` that makes `mᵀq = t*` — exactly, and `start` itself when it already predicts `b`.
/// - **Several features**: accelerated projected gradient (FISTA) from `start`, with step `1/L`,
///   `L = λ_max(MᵀM)`, until an iteration would move `q` by less than `1e-13` (at most
///   5000 iterations). The objective is convex, so this approaches a minimizer; a `start` that is
///   already optimal is returned unchanged (its gradient step is projected straight back).
pub fn simplex_least_squares(
    m: &DMatrix<f64>,
    b: &DVector<f64>,
    start: &DVector<f64>,
) -> DVector<f64> {
    if m.nrows() == 1 {
        let row = m.row(0);
        let now = (row * start)[0];
        let (target, vertex) = if b[0] > now {
            let k = row.iter().enumerate().max_by(|x, y| x.1.total_cmp(y.1));
            (b[0], k.map(|(k, _)| k))
        } else if b[0] < now {
            let k = row.iter().enumerate().min_by(|x, y| x.1.total_cmp(y.1));
            (b[0], k.map(|(k, _)| k))
        } else {
            (now, None)
        };
        return match vertex {
            Some(k) if row[k] != now => {
                let lambda = ((target - now) / (row[k] - now)).clamp(0.0, 1.0);
                let mut q = start * (1.0 - lambda);
                q[k] += lambda;
                q
            }
            _ => start.clone(),
        };
    }
    let gram = m.transpose() * m;
    let lin = m.transpose() * b;
    let lipschitz = gram.clone().symmetric_eigen().eigenvalues.max();
    if lipschitz <= 0.0 {
        return start.clone();
    }
    let grad = |q: &DVector<f64>| &gram * q - &lin;
    let (mut q, mut y, mut t) = (start.clone(), start.clone(), 1.0f64);
    for _ in 0..5_000 {
        let next = project_to_simplex(&(&y - grad(&y) / lipschitz));
        // Stop before taking a step below the tolerance, so an optimal start stays bit-exact.
        if (&next - &q).amax() < 1e-13 {
            break;
        }
        let t_next = (1.0 + (1.0 + 4.0 * t * t).sqrt()) / 2.0;
        y = &next + (&next - &q) * ((t - 1.0) / t_next);
        q = next;
        t = t_next;
    }
    q
}
// ANCHOR_END: simplex_least_squares
