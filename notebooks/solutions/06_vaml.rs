// Worked solutions of lab 6 (notebooks/06_vaml.ipynb).

// SOLUTION: my_vaml_loss
/// `(1/n) Σ n(x,a,x') B² ‖φ(x') − E_P̂[φ(X')|x,a]‖²`: the supremum of `|wᵀδ|²` over `‖w‖ ≤ B` is
/// `B² ‖δ‖²`.
pub fn my_vaml_loss(
    model: &rlbook::mbrl::model_class::BlockModel,
    data: &rlbook::mbrl::model_class::TransitionCounts,
    phi: &nalgebra::DMatrix<f64>,
    b: f64,
) -> f64 {
    let mut loss = 0.0;
    for x in 0..data.n_states() {
        for a in 0..data.n_actions() {
            // φ̂ = E_P̂[φ(X') | x, a]: the only thing the loss needs from the model
            let pred = model.feature_mean(x, a, phi);
            for (next, &c) in data.row(x, a).iter().enumerate() {
                loss += c * b * b * (phi.row(next).transpose() - &pred).norm_squared();
            }
        }
    }
    loss / data.total()
}
// SOLUTION_END: my_vaml_loss

// SOLUTION: my_itervaml_step
/// One IterVAML iteration: `V_k = max_a Q_k`, the model of the class fitted for `V_k` alone
/// (feature matching with the one feature `φ = V_k`), then the backup `Q_{k+1} = r + γ P̂_k V_k`
/// (0 at terminal states).
pub fn my_itervaml_step(
    mdp: &rlbook::env::tabular::FiniteMdp,
    class: &rlbook::mbrl::model_class::BlockClass,
    data: &rlbook::mbrl::model_class::TransitionCounts,
    q: &nalgebra::DMatrix<f64>,
) -> rlbook::Result<rlbook::mbrl::itervaml::IterVamlStep> {
    let v = nalgebra::DVector::from_iterator(q.nrows(), q.row_iter().map(|row| row.max()));
    let phi = nalgebra::DMatrix::from_column_slice(v.len(), 1, v.as_slice());
    let model = class.fit_feature_mean(data, &phi)?;
    let q = rlbook::exact::q_from_v(&model.to_mdp(mdp)?, &v)?;
    Ok(rlbook::mbrl::itervaml::IterVamlStep { model, v, q })
}
// SOLUTION_END: my_itervaml_step
