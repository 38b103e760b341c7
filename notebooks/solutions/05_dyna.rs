// Worked solutions of lab 5 (notebooks/05_dyna.ipynb).

// SOLUTION: my_planning
/// `p` planning updates: `X̃` uniform over the visited states, `Ã` uniform over the actions tried
/// there, `(r̃, X̃') ~ P̂(·|X̃, Ã)`, then the Q-learning update on the imagined transition.
pub fn my_planning(
    q: &mut nalgebra::DMatrix<f64>,
    inp: &rlbook::exercises::PlanningInputs,
    p: usize,
    rng: &mut rlbook::Rng,
) {
    use rand::RngExt;
    for _ in 0..p {
        let x = inp.visited[rng.random_range(0..inp.visited.len())];
        let a = inp.tried[x][rng.random_range(0..inp.tried[x].len())];
        let o = inp
            .model
            .sample(x, a, rng)
            .expect("a tried action has data");
        // No bootstrap past a terminal transition; otherwise the best action's value.
        let next = if o.terminal { 0.0 } else { q.row(o.next).max() };
        q[(x, a)] += inp.alpha * (o.reward + inp.gamma * next - q[(x, a)]);
    }
}
// SOLUTION_END: my_planning

// SOLUTION: my_mle_model
/// The maximum-likelihood model: counts `n(x,a)`, reward sums, and the outcomes seen after each
/// pair with their counts, so `P̂(x'|x,a) = n(x,a,x')/n(x,a)` and `r̂` is the mean reward.
pub struct MyMleModel {
    n_actions: usize,
    counts: Vec<usize>,
    reward_sums: Vec<f64>,
    /// `(x', terminal, count)` in order of first sight.
    outcomes: Vec<Vec<(usize, bool, usize)>>,
}

impl rlbook::mbrl::dyna::TabularModel for MyMleModel {
    fn update(&mut self, x: usize, a: usize, o: rlbook::mbrl::dyna::Outcome) {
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

    fn sample(
        &self,
        x: usize,
        a: usize,
        rng: &mut rlbook::Rng,
    ) -> Option<rlbook::mbrl::dyna::Outcome> {
        use rand::RngExt;
        let i = x * self.n_actions + a;
        let seen = &self.outcomes[i];
        let (next, terminal) = match seen.len() {
            0 => return None,
            // One outcome ever seen: no draw (a deterministic world replays without touching
            // the random stream).
            1 => (seen[0].0, seen[0].1),
            _ => {
                // The k-th of the n recorded transitions, k uniform: x' with probability P̂.
                let mut k = rng.random_range(0..self.counts[i]);
                let mut pick = seen[seen.len() - 1];
                for &outcome in seen {
                    if k < outcome.2 {
                        pick = outcome;
                        break;
                    }
                    k -= outcome.2;
                }
                (pick.0, pick.1)
            }
        };
        Some(rlbook::mbrl::dyna::Outcome {
            reward: self.r(x, a),
            next,
            terminal,
        })
    }

    fn p(&self, x: usize, a: usize, next: usize) -> f64 {
        let i = x * self.n_actions + a;
        if self.counts[i] == 0 {
            return 0.0;
        }
        let hits: usize = self.outcomes[i]
            .iter()
            .filter(|(n, _, _)| *n == next)
            .map(|(_, _, c)| c)
            .sum();
        hits as f64 / self.counts[i] as f64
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

/// An empty [`MyMleModel`] of `n_states × n_actions` pairs.
pub fn my_mle_model(
    n_states: usize,
    n_actions: usize,
) -> Box<dyn rlbook::mbrl::dyna::TabularModel> {
    Box::new(MyMleModel {
        n_actions,
        counts: vec![0; n_states * n_actions],
        reward_sums: vec![0.0; n_states * n_actions],
        outcomes: vec![Vec::new(); n_states * n_actions],
    })
}
// SOLUTION_END: my_mle_model
