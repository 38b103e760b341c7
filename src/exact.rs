//! Exact dynamic programming on a [`FiniteMdp`]: the ground truth that sampled algorithms are
//! checked against.
//!
//! # Conventions
//!
//! - A (stochastic) policy is an `N × A` matrix `π` with `π[(s, a)] = π(a|s)`; every row is a
//!   probability vector (entries in `[0, 1]`, summing to 1 within `1e-9`). Functions taking a
//!   policy check this and return [`Error::Invalid`] naming `pi` otherwise.
//! - Values are length-`N` column vectors, `Q` tables are `N × A` matrices.
//! - **Terminal states.** [`FiniteMdp`] stores each terminal state `t` as an absorbing self-loop
//!   with zero reward (`P(t|t,a) = 1`, `R(t,a) = 0`). So `P_π` is a proper stochastic matrix and
//!   `d_π` sums to 1; values are fixed at `V(t) = 0` and `Q(t,·) = 0` (no reward is ever collected
//!   after termination), which also makes the undiscounted case `γ = 1` well posed whenever every
//!   state reaches a terminal state.

use nalgebra::{DMatrix, DVector};

use crate::env::tabular::FiniteMdp;
use crate::error::{Error, Result};

/// Tolerance for a policy row to sum to 1.
const ROW_TOL: f64 = 1e-9;

/// Checks that `pi` is an `N × A` stochastic matrix for `mdp`.
///
/// Errors name the entry or row, e.g. `pi[3] = [0.5, 0.4]: each row must sum to 1 ...`.
pub fn validate_policy(mdp: &FiniteMdp, pi: &DMatrix<f64>) -> Result<()> {
    let (n, na) = (mdp.n_states(), mdp.n_actions());
    if pi.shape() != (n, na) {
        return Err(Error::invalid(
            "pi",
            format!("{}×{} matrix", pi.nrows(), pi.ncols()),
            format!("must be n_states × n_actions = {n}×{na}"),
        ));
    }
    for s in 0..n {
        for a in 0..na {
            let q = pi[(s, a)];
            if !(q.is_finite() && (0.0..=1.0).contains(&q)) {
                return Err(Error::invalid(
                    format!("pi[{s}][{a}]"),
                    q,
                    "must be a probability in [0, 1]",
                ));
            }
        }
        let sum = pi.row(s).sum();
        if (sum - 1.0).abs() > ROW_TOL {
            let row: Vec<String> = pi.row(s).iter().map(|x| format!("{x}")).collect();
            return Err(Error::invalid(
                format!("pi[{s}]"),
                format!("[{}]", row.join(", ")),
                format!("each row must sum to 1 within {ROW_TOL:e} (this one sums to {sum})"),
            ));
        }
    }
    Ok(())
}

/// The uniform policy `π(a|s) = 1/A`.
pub fn uniform_policy(mdp: &FiniteMdp) -> DMatrix<f64> {
    let na = mdp.n_actions();
    DMatrix::from_element(mdp.n_states(), na, 1.0 / na as f64)
}

/// The Markov chain and reward a policy induces:
///
/// ```text
/// P_π(s, s') = Σ_a π(a|s) P(s'|s,a),        r_π(s) = Σ_a π(a|s) R(s,a)
/// ```
///
/// Rows of terminal states are the absorbing self-loop `e_t` with `r_π(t) = 0`.
pub fn policy_matrix_and_reward(
    mdp: &FiniteMdp,
    pi: &DMatrix<f64>,
) -> Result<(DMatrix<f64>, DVector<f64>)> {
    validate_policy(mdp, pi)?;
    let n = mdp.n_states();
    let mut p_pi = DMatrix::zeros(n, n);
    let mut r_pi = DVector::zeros(n);
    for a in 0..mdp.n_actions() {
        let pa = mdp.transition_matrix(a);
        for s in 0..n {
            let w = pi[(s, a)];
            if w == 0.0 {
                continue;
            }
            r_pi[s] += w * mdp.reward(s, a);
            for s2 in 0..n {
                p_pi[(s, s2)] += w * pa[(s, s2)];
            }
        }
    }
    Ok((p_pi, r_pi))
}

/// Exact policy evaluation by one linear solve:
///
/// ```text
/// V_π = r_π + γ P_π V_π   ⇔   V_π = (I − γ P_π)⁻¹ r_π
/// ```
///
/// Terminal states are handled by replacing their rows of the system with `V(t) = 0`, so the
/// returned `V_π` satisfies the Bellman equation above at every state (at a terminal state both
/// sides are 0). For `γ < 1` the system is always solvable. For `γ = 1` it is solvable iff every
/// state can reach a terminal state under `π`; otherwise this returns an error naming the first
/// state that never terminates.
pub fn policy_evaluation(mdp: &FiniteMdp, pi: &DMatrix<f64>) -> Result<DVector<f64>> {
    let (p_pi, r_pi) = policy_matrix_and_reward(mdp, pi)?;
    let (n, gamma) = (mdp.n_states(), mdp.gamma());
    if gamma >= 1.0 {
        check_reaches_terminal(mdp, &p_pi)?;
    }
    let mut a = DMatrix::identity(n, n) - gamma * &p_pi;
    let mut b = r_pi;
    for t in mdp.terminal_states() {
        a.row_mut(t).fill(0.0);
        a[(t, t)] = 1.0;
        b[t] = 0.0;
    }
    solve(a, &b, "policy evaluation")
}

/// The action values of a state-value vector (one Bellman backup):
///
/// ```text
/// Q(s,a) = R(s,a) + γ Σ_{s'} P(s'|s,a) V(s')
/// ```
///
/// with `Q(t,·) = 0` at terminal states. Errors unless `v` has `N` entries.
pub fn q_from_v(mdp: &FiniteMdp, v: &DVector<f64>) -> Result<DMatrix<f64>> {
    let (n, na, gamma) = (mdp.n_states(), mdp.n_actions(), mdp.gamma());
    if v.len() != n {
        return Err(Error::invalid(
            "v",
            format!("{} entries", v.len()),
            format!("must have n_states = {n} entries"),
        ));
    }
    let mut q = mdp.rewards().clone();
    for a in 0..na {
        let next = mdp.transition_matrix(a) * v;
        for s in 0..n {
            q[(s, a)] += gamma * next[s];
        }
    }
    for t in mdp.terminal_states() {
        q.row_mut(t).fill(0.0);
    }
    Ok(q)
}

/// The Bellman optimality operator:
///
/// ```text
/// (T V)(s) = max_a [ R(s,a) + γ Σ_{s'} P(s'|s,a) V(s') ]
/// ```
///
/// (0 at terminal states). `V*` is its fixed point.
pub fn bellman_optimality_backup(mdp: &FiniteMdp, v: &DVector<f64>) -> Result<DVector<f64>> {
    let q = q_from_v(mdp, v)?;
    Ok(DVector::from_iterator(
        q.nrows(),
        q.row_iter().map(|row| row.max()),
    ))
}

/// Value iteration `V_{k+1} = T V_k` from `V_0 = 0` (see [`bellman_optimality_backup`]).
///
/// Stops at the first `k` with `‖V_k − V_{k−1}‖_∞ ≤ tol (1 − γ)/γ`, which for `γ < 1` guarantees
/// `‖V_k − V*‖_∞ ≤ tol` (contraction bound); for `γ = 1` the threshold is `tol` itself. Returns
/// `(V_k, k)`. Errors if `tol` is not positive, `max_iters` is 0, or the threshold is not reached
/// within `max_iters` iterations (e.g. a `tol` below floating-point resolution, or `γ = 1` with
/// states that never terminate).
pub fn value_iteration(
    mdp: &FiniteMdp,
    tol: f64,
    max_iters: usize,
) -> Result<(DVector<f64>, usize)> {
    crate::error::check_positive("tol", tol)?;
    crate::error::check_at_least("max_iters", max_iters, 1)?;
    let gamma = mdp.gamma();
    let threshold = if gamma < 1.0 {
        tol * (1.0 - gamma) / gamma.max(f64::MIN_POSITIVE)
    } else {
        tol
    };
    let mut v = DVector::zeros(mdp.n_states());
    let mut delta = f64::INFINITY;
    for k in 1..=max_iters {
        let next = bellman_optimality_backup(mdp, &v)?;
        delta = (&next - &v).amax();
        v = next;
        if delta <= threshold {
            return Ok((v, k));
        }
    }
    Err(Error::invalid(
        "max_iters",
        max_iters,
        format!(
            "value iteration did not reach tol = {tol:e} (last change {delta:e}); \
             raise max_iters or tol"
        ),
    ))
}

/// The optimal action values `Q*(s,a) = R(s,a) + γ Σ_{s'} P(s'|s,a) V*(s')`, from
/// [`value_iteration`] run to `tol` (so `‖Q − Q*‖_∞ ≤ γ tol`), with at most 10⁷ iterations.
pub fn q_star(mdp: &FiniteMdp, tol: f64) -> Result<DMatrix<f64>> {
    let (v, _) = value_iteration(mdp, tol, 10_000_000)?;
    q_from_v(mdp, &v)
}

/// The deterministic greedy policy `π(s) = argmax_a Q(s,a)` as a one-hot `N × A` matrix; ties go
/// to the lowest action index.
pub fn greedy_policy(q: &DMatrix<f64>) -> DMatrix<f64> {
    let mut pi = DMatrix::zeros(q.nrows(), q.ncols());
    for s in 0..q.nrows() {
        let mut best = 0;
        for a in 1..q.ncols() {
            if q[(s, a)] > q[(s, best)] {
                best = a;
            }
        }
        if q.ncols() > 0 {
            pi[(s, best)] = 1.0;
        }
    }
    pi
}

/// Howard's policy iteration: evaluate exactly ([`policy_evaluation`]), improve greedily
/// (`π'(s) = argmax_a Q_π(s,a)`), repeat until the policy is stable.
///
/// Starts from the policy greedy in `R`; a state keeps its action unless another is better by
/// more than `1e-12 (1 + |Q|)`, which rules out cycling between tied actions. Returns
/// `(π*, V*, improvement steps)`. Errors if `max_iters` steps do not suffice, or (for `γ = 1`) if
/// some visited policy never terminates from some state.
pub fn policy_iteration(
    mdp: &FiniteMdp,
    max_iters: usize,
) -> Result<(DMatrix<f64>, DVector<f64>, usize)> {
    crate::error::check_at_least("max_iters", max_iters, 1)?;
    let mut pi = greedy_policy(mdp.rewards());
    for k in 1..=max_iters {
        let v = policy_evaluation(mdp, &pi)?;
        let q = q_from_v(mdp, &v)?;
        let mut next = DMatrix::zeros(pi.nrows(), pi.ncols());
        let mut changed = false;
        for s in 0..q.nrows() {
            let current = (0..q.ncols()).find(|&a| pi[(s, a)] == 1.0).unwrap_or(0);
            let best = q.row(s).iter().enumerate().fold(
                current,
                |b, (a, &x)| {
                    if x > q[(s, b)] {
                        a
                    } else {
                        b
                    }
                },
            );
            let margin = 1e-12 * (1.0 + q[(s, best)].abs());
            let chosen = if q[(s, best)] - q[(s, current)] > margin {
                changed = true;
                best
            } else {
                current
            };
            next[(s, chosen)] = 1.0;
        }
        if !changed {
            return Ok((pi, v, k));
        }
        pi = next;
    }
    Err(Error::invalid(
        "max_iters",
        max_iters,
        "policy iteration did not converge; raise max_iters",
    ))
}

/// The normalized discounted state-visitation distribution
///
/// ```text
/// d_π(s) = (1 − γ) Σ_t γ^t Pr(s_t = s | s_0 ~ ν, π),   i.e.   d_πᵀ = (1 − γ) νᵀ (I − γ P_π)⁻¹
/// ```
///
/// computed by solving `(I − γ P_π)ᵀ d = (1 − γ) ν`. It satisfies `d = (1 − γ) ν + γ P_πᵀ d` and
/// sums to 1 (time spent in an absorbing terminal state after the episode ends is counted at that
/// state, which carries zero reward, so `J(π) = d_π · r_π / (1 − γ)`). Requires `γ < 1`: for
/// `γ = 1` the normalization `1 − γ` vanishes and this returns an error.
pub fn discounted_visitation(mdp: &FiniteMdp, pi: &DMatrix<f64>) -> Result<DVector<f64>> {
    let (p_pi, _) = policy_matrix_and_reward(mdp, pi)?;
    let (n, gamma) = (mdp.n_states(), mdp.gamma());
    if gamma >= 1.0 {
        return Err(Error::invalid(
            "gamma",
            gamma,
            "the discounted visitation distribution needs gamma < 1",
        ));
    }
    let a = (DMatrix::identity(n, n) - gamma * &p_pi).transpose();
    let nu = DVector::from_column_slice(mdp.initial());
    solve(a, &(nu * (1.0 - gamma)), "discounted visitation")
}

/// The expected discounted return of `π` from the initial distribution:
///
/// ```text
/// J(π) = E[Σ_t γ^t r_t] = Σ_s ν(s) V_π(s)
/// ```
pub fn expected_return(mdp: &FiniteMdp, pi: &DMatrix<f64>) -> Result<f64> {
    let v = policy_evaluation(mdp, pi)?;
    Ok(mdp.initial().iter().zip(v.iter()).map(|(p, x)| p * x).sum())
}

// ANCHOR: state_visitation
/// The expected number of (discounted) visits of each state from the initial distribution,
///
/// ```text
/// η_π(s) = Σ_t γᵗ Pr(s_t = s) = [ν (I − γ P_π)⁻¹](s)   over non-terminal states, 0 at terminals,
/// ```
///
/// the unnormalized discounted state distribution of the policy gradient theorem (for `γ < 1`,
/// `η = d_π / (1 − γ)`). Terminal states are left out of the chain, which makes the episodic case
/// `γ = 1` well posed when every state reaches a terminal state.
pub fn state_visitation(mdp: &FiniteMdp, pi: &DMatrix<f64>) -> Result<DVector<f64>> {
    let (p_pi, _) = policy_matrix_and_reward(mdp, pi)?;
    if mdp.gamma() >= 1.0 {
        check_reaches_terminal(mdp, &p_pi)?;
    }
    let live: Vec<usize> = (0..mdp.n_states())
        .filter(|&s| !mdp.is_terminal(s))
        .collect();
    let k = live.len();
    let sub = DMatrix::from_fn(k, k, |i, j| p_pi[(live[i], live[j])]);
    let a = (DMatrix::identity(k, k) - mdp.gamma() * sub).transpose();
    let nu = DVector::from_fn(k, |i, _| mdp.initial()[live[i]]);
    let eta_live = solve(a, &nu, "state visitation")?;
    let mut eta = DVector::zeros(mdp.n_states());
    for (i, &s) in live.iter().enumerate() {
        eta[s] = eta_live[i];
    }
    Ok(eta)
}
// ANCHOR_END: state_visitation

// ANCHOR: logit_gradient
/// The policy gradient theorem for softmax logits: with `π(·|s) = softmax(z_s)`,
///
/// ```text
/// ∂J/∂z_{s,a} = η_π(s) π(a|s) A_π(s,a),   A_π = Q_π − V_π,
/// ```
///
/// returned as an `N × A` matrix (zero rows at terminal states).
pub fn logit_gradient(mdp: &FiniteMdp, pi: &DMatrix<f64>) -> Result<DMatrix<f64>> {
    let v = policy_evaluation(mdp, pi)?;
    let q = q_from_v(mdp, &v)?;
    let eta = state_visitation(mdp, pi)?;
    Ok(DMatrix::from_fn(mdp.n_states(), mdp.n_actions(), |s, a| {
        eta[s] * pi[(s, a)] * (q[(s, a)] - v[s])
    }))
}
// ANCHOR_END: logit_gradient

/// Errors unless every state reaches a terminal state with positive probability under `P_π`
/// (backward search from the terminal states).
fn check_reaches_terminal(mdp: &FiniteMdp, p_pi: &DMatrix<f64>) -> Result<()> {
    let n = mdp.n_states();
    let mut reaches: Vec<bool> = (0..n).map(|s| mdp.is_terminal(s)).collect();
    let mut frontier: Vec<usize> = mdp.terminal_states();
    while let Some(t) = frontier.pop() {
        for s in 0..n {
            if !reaches[s] && p_pi[(s, t)] > 0.0 {
                reaches[s] = true;
                frontier.push(s);
            }
        }
    }
    match reaches.iter().position(|&r| !r) {
        None => Ok(()),
        Some(s) => Err(Error::invalid(
            "gamma",
            mdp.gamma(),
            format!(
                "with gamma = 1 every state must reach a terminal state under the policy, \
                 but state {s} never does"
            ),
        )),
    }
}

/// LU solve of `a x = b`, with an error instead of a panic or non-finite output.
fn solve(a: DMatrix<f64>, b: &DVector<f64>, what: &str) -> Result<DVector<f64>> {
    match a.lu().solve(b) {
        Some(x) if x.iter().all(|v| v.is_finite()) => Ok(x),
        _ => Err(Error::invalid(
            what,
            "singular system",
            "the linear system (I − γ P_π) x = b has no unique solution",
        )),
    }
}
