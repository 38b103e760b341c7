// Worked solutions of lab 7 (notebooks/07_paml.ipynb).

// SOLUTION: my_paml_loss
/// `‖∇_z J_P(π) − ∇_z J_P̂(π)‖²` with `∂J/∂z(x,a) = η(x) π(a|x) (Q(x,a) − V(x))` in each MDP.
pub fn my_paml_loss(
    mdp: &rlbook::env::tabular::FiniteMdp,
    model: &rlbook::env::tabular::FiniteMdp,
    pi: &nalgebra::DMatrix<f64>,
) -> f64 {
    use rlbook::exact::{policy_evaluation, q_from_v, state_visitation};
    let grad = |m: &rlbook::env::tabular::FiniteMdp| {
        let v = policy_evaluation(m, pi).expect("a valid policy");
        let q = q_from_v(m, &v).expect("V has N entries");
        let eta = state_visitation(m, pi).expect("a valid policy");
        nalgebra::DMatrix::from_fn(pi.nrows(), pi.ncols(), |x, a| {
            eta[x] * pi[(x, a)] * (q[(x, a)] - v[x])
        })
    };
    (grad(model) - grad(mdp)).norm_squared()
}
// SOLUTION_END: my_paml_loss

// SOLUTION: my_paml_gradient
/// The PAML loss and its gradient in the logits. With `M = I − γ P̂_π`, `c = 2 (g − target)`:
/// `α(x) = Σ_a c π A`, `β(x,a) = c π η`, `ρ(y) = γ Σ β P̂(y|·) − Σ_a β(y,a)`, `u = M⁻¹α`,
/// `v = M⁻ᵀρ`; then `∂L/∂P̂(y|x,a) = γ [β V(y) + π (η(x) u(y) + v(x) V(y))]`, averaged over
/// each block and chained through the softmax, `q_k (h_k − qᵀh)`.
pub fn my_paml_gradient(
    model: &rlbook::mbrl::paml::SoftmaxBlockModel,
    mdp: &rlbook::env::tabular::FiniteMdp,
    pi: &nalgebra::DMatrix<f64>,
    target: &nalgebra::DMatrix<f64>,
) -> rlbook::Result<(f64, Vec<nalgebra::DVector<f64>>)> {
    use nalgebra::{DMatrix, DVector};
    use rlbook::exact::{policy_evaluation, policy_matrix_and_reward, q_from_v, state_visitation};
    let m_mdp = model.to_mdp(mdp)?;
    let (n, na, gamma) = (mdp.n_states(), mdp.n_actions(), mdp.gamma());
    // The model's gradient g = η π (Q − V) and what it is made of.
    let v = policy_evaluation(&m_mdp, pi)?;
    let q = q_from_v(&m_mdp, &v)?;
    let eta = state_visitation(&m_mdp, pi)?;
    let g = DMatrix::from_fn(n, na, |x, a| eta[x] * pi[(x, a)] * (q[(x, a)] - v[x]));
    let loss = (&g - target).norm_squared();
    let c = (&g - target) * 2.0;
    // The coefficients of dη, dQ and dV in dL.
    let alpha = DVector::from_fn(n, |x, _| {
        (0..na)
            .map(|a| c[(x, a)] * pi[(x, a)] * (q[(x, a)] - v[x]))
            .sum()
    });
    let beta = DMatrix::from_fn(n, na, |x, a| c[(x, a)] * pi[(x, a)] * eta[x]);
    let mut rho = DVector::from_fn(n, |y, _| -beta.row(y).sum());
    for x in 0..n {
        for a in 0..na {
            for y in 0..n {
                rho[y] += gamma * beta[(x, a)] * m_mdp.p(x, a, y);
            }
        }
    }
    // The two extra solves with the evaluation's matrix M = I − γ P̂_π.
    let (p_pi, _) = policy_matrix_and_reward(&m_mdp, pi)?;
    let m = DMatrix::identity(n, n) - gamma * p_pi;
    let singular = || rlbook::Error::invalid("model", "singular I − γ P̂_π", "must be invertible");
    let u = m.clone().lu().solve(&alpha).ok_or_else(singular)?;
    let w = m.transpose().lu().solve(&rho).ok_or_else(singular)?;
    let class = model.class();
    let grad = (0..n * na)
        .map(|i| {
            let (x, a) = (i / na, i % na);
            // h_k = Σ_{y ∈ k} ∂L/∂P̂(y|x,a) / |k|.
            let mut h = DVector::zeros(class.n_blocks());
            let mut size = vec![0.0; class.n_blocks()];
            for y in 0..n {
                let k = class.block_of(y);
                h[k] += gamma * (beta[(x, a)] * v[y] + pi[(x, a)] * (eta[x] * u[y] + w[x] * v[y]));
                size[k] += 1.0;
            }
            for (hk, s) in h.iter_mut().zip(&size) {
                *hk /= s;
            }
            // Through the softmax: ∂L/∂w_k = q_k (h_k − qᵀh).
            let qx = model.q(x, a);
            let mean = qx.dot(&h);
            qx.zip_map(&h, |qk, hk| qk * (hk - mean))
        })
        .collect();
    Ok((loss, grad))
}
// SOLUTION_END: my_paml_gradient
