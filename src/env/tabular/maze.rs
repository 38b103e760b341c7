//! [`GridMaze`]: Sutton & Barto's grid mazes (the Dyna maze of Example 8.1, the blocking and
//! shortcut mazes of Examples 8.2 and 8.3) as a steppable [`Env`] with discrete observations and
//! actions, and as a [`FiniteMdp`] for the exact solvers.

use std::collections::VecDeque;

use crate::env::{stepped_after_done, Action, Env, EnvSnapshot, Space, StepOutcome};
use crate::error::{Error, Result};

use super::{FiniteMdp, FiniteMdpSpec};

/// The four moves, in the order of their action indices: up, down, left, right.
pub const MAZE_ACTIONS: [&str; 4] = ["up", "down", "left", "right"];

/// A deterministic grid maze, written as rows of text: `.` a free cell, `#` a wall, `S` the start,
/// `G` the goal.
///
/// - **States**: the cell `(row, col)` (row 0 at the top) is state `row · cols + col`; the
///   observation is `[s]` in `Discrete(rows · cols)` (wall cells are states that are never
///   entered).
/// - **Actions**: `Discrete(4)` — up, down, left, right ([`MAZE_ACTIONS`]). A move into a wall or
///   off the grid leaves the state unchanged.
/// - **Reward**: `+1` on entering the goal, `0` otherwise; the episode terminates at the goal and
///   the next one starts again at `S`. There is no time limit.
/// - **A changing world** ([`GridMaze::with_change`]): after a given number of steps — counted
///   over all episodes since the last seeded reset — the walls become those of a second layout
///   (the blocking and shortcut mazes). An agent standing where a wall appears stays there and
///   moves out normally.
///
/// The maze uses no randomness; `reset(Some(seed))` restarts the world (its step count, so a
/// changing maze changes back), `reset(None)` starts the next episode in the same world.
#[derive(Debug, Clone, PartialEq)]
pub struct GridMaze {
    name: String,
    rows: usize,
    cols: usize,
    start: usize,
    goal: usize,
    walls: Vec<bool>,
    /// The walls as first built (restored by a seeded reset).
    initial_walls: Vec<bool>,
    /// `(after_steps, walls)`: the walls in force from the `after_steps`-th step on.
    change: Option<(usize, Vec<bool>)>,
    /// Steps taken since the last seeded reset (all episodes).
    steps: usize,
    state: usize,
    done: bool,
}

/// The blocking and shortcut mazes' layouts (S&B Figures 8.4 and 8.5): a wall across row 3 with
/// a gap on the right, on the left, or on both sides.
const GAP_RIGHT: [&str; 6] = [
    "........G",
    ".........",
    ".........",
    "########.",
    ".........",
    "...S.....",
];
const GAP_LEFT: [&str; 6] = [
    "........G",
    ".........",
    ".........",
    ".########",
    ".........",
    "...S.....",
];
const GAP_BOTH: [&str; 6] = [
    "........G",
    ".........",
    ".........",
    ".#######.",
    ".........",
    "...S.....",
];

/// A parsed layout: `(rows, cols, start, goal, walls)`.
type Layout = (usize, usize, usize, usize, Vec<bool>);

fn parse_layout(field: &str, layout: &[&str]) -> Result<Layout> {
    let rows = layout.len();
    let cols = layout.first().map_or(0, |r| r.chars().count());
    if rows == 0 || cols == 0 {
        return Err(Error::invalid(
            field,
            format!("{layout:?}"),
            "must have at least one row and one column",
        ));
    }
    let (mut start, mut goal) = (Vec::new(), Vec::new());
    let mut walls = vec![false; rows * cols];
    for (r, line) in layout.iter().enumerate() {
        if line.chars().count() != cols {
            return Err(Error::invalid(
                format!("{field}[{r}]"),
                format!("{line:?}"),
                format!("every row must have {cols} cells, like row 0"),
            ));
        }
        for (c, ch) in line.chars().enumerate() {
            let s = r * cols + c;
            match ch {
                '.' => {}
                '#' => walls[s] = true,
                'S' => start.push(s),
                'G' => goal.push(s),
                other => {
                    return Err(Error::invalid(
                        format!("{field}[{r}][{c}]"),
                        format!("{other:?}"),
                        "must be one of '.', '#', 'S', 'G'",
                    ))
                }
            }
        }
    }
    if start.len() != 1 || goal.len() != 1 {
        return Err(Error::invalid(
            field,
            format!("{layout:?}"),
            format!(
                "must hold exactly one 'S' and one 'G' (found {} and {})",
                start.len(),
                goal.len()
            ),
        ));
    }
    Ok((rows, cols, start[0], goal[0], walls))
}

impl GridMaze {
    /// Builds a maze from its rows (see the type docs for the characters). Errors name the
    /// offending row or cell.
    pub fn parse(name: &str, layout: &[&str]) -> Result<Self> {
        let (rows, cols, start, goal, walls) = parse_layout("layout", layout)?;
        Ok(GridMaze {
            name: name.to_string(),
            rows,
            cols,
            start,
            goal,
            initial_walls: walls.clone(),
            walls,
            change: None,
            steps: 0,
            state: start,
            done: true,
        })
    }

    /// The same maze whose walls become those of `layout` from step `after_steps` on (counted over
    /// all episodes). `layout` must have the same size, start and goal.
    pub fn with_change(mut self, after_steps: usize, layout: &[&str]) -> Result<Self> {
        let (rows, cols, start, goal, walls) = parse_layout("changed layout", layout)?;
        if (rows, cols, start, goal) != (self.rows, self.cols, self.start, self.goal) {
            return Err(Error::invalid(
                "changed layout",
                format!("{rows}×{cols}, start {start}, goal {goal}"),
                format!(
                    "must keep the maze's size, start and goal ({}×{}, start {}, goal {})",
                    self.rows, self.cols, self.start, self.goal
                ),
            ));
        }
        self.change = Some((after_steps, walls));
        Ok(self)
    }

    /// Sutton & Barto's Dyna maze (Example 8.1, Figure 8.2): 6 × 9, start (2, 0), goal (0, 8),
    /// seven wall cells; the shortest path takes 14 steps.
    pub fn dyna_maze() -> Self {
        Self::parse(
            "DynaMaze",
            &[
                ".......#G",
                "..#....#.",
                "S.#....#.",
                "..#......",
                ".....#...",
                ".........",
            ],
        )
        .expect("the Dyna maze layout is valid")
    }

    /// Sutton & Barto's blocking maze (Example 8.2, Figure 8.4): a wall across row 3 with a gap on
    /// the right; after 1000 steps the right gap closes and one opens on the left (a longer path).
    pub fn blocking_maze() -> Self {
        Self::changing("BlockingMaze", &GAP_RIGHT, 1000, &GAP_LEFT)
    }

    /// Sutton & Barto's shortcut maze (Example 8.3, Figure 8.5): a wall across row 3 with a gap on
    /// the left; after 3000 steps a second gap, a shortcut, opens on the right.
    pub fn shortcut_maze() -> Self {
        Self::changing("ShortcutMaze", &GAP_LEFT, 3000, &GAP_BOTH)
    }

    fn changing(name: &str, before: &[&str], after_steps: usize, after: &[&str]) -> Self {
        Self::parse(name, before)
            .and_then(|m| m.with_change(after_steps, after))
            .expect("the changing mazes' layouts are valid")
    }

    /// Number of rows.
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// Number of columns.
    pub fn cols(&self) -> usize {
        self.cols
    }

    /// The start state.
    pub fn start(&self) -> usize {
        self.start
    }

    /// The goal state.
    pub fn goal(&self) -> usize {
        self.goal
    }

    /// The state of cell `(row, col)`: `row · cols + col`.
    pub fn state_of(&self, row: usize, col: usize) -> usize {
        row * self.cols + col
    }

    /// True if state `s` is a wall in the walls now in force.
    pub fn is_wall(&self, s: usize) -> bool {
        self.walls[s]
    }

    /// Steps taken since the last seeded reset, over all episodes (the clock of a changing maze).
    pub fn steps(&self) -> usize {
        self.steps
    }

    /// The step from which the walls change, if they do.
    pub fn change_at(&self) -> Option<usize> {
        self.change.as_ref().map(|(t, _)| *t)
    }

    /// The dynamics under the walls now in force: `(s', r, terminated)` for action `a` in state
    /// `s`. Moving into a wall or off the grid leaves `s` unchanged; entering the goal pays 1.
    pub fn next(&self, s: usize, a: usize) -> (usize, f64, bool) {
        let (r, c) = (s / self.cols, s % self.cols);
        let (r2, c2) = match a {
            0 => (r.saturating_sub(1), c),
            1 => ((r + 1).min(self.rows - 1), c),
            2 => (r, c.saturating_sub(1)),
            _ => (r, (c + 1).min(self.cols - 1)),
        };
        let target = r2 * self.cols + c2;
        let s2 = if self.walls[target] { s } else { target };
        let at_goal = s2 == self.goal;
        (s2, if at_goal { 1.0 } else { 0.0 }, at_goal)
    }

    /// The length of the shortest path from the start to the goal under the walls now in force
    /// (breadth-first search), `None` if the goal cannot be reached.
    pub fn shortest_path(&self) -> Option<usize> {
        let mut dist = vec![usize::MAX; self.rows * self.cols];
        dist[self.start] = 0;
        let mut queue = VecDeque::from([self.start]);
        while let Some(s) = queue.pop_front() {
            if s == self.goal {
                return Some(dist[s]);
            }
            for a in 0..MAZE_ACTIONS.len() {
                let (s2, _, _) = self.next(s, a);
                if dist[s2] == usize::MAX {
                    dist[s2] = dist[s] + 1;
                    queue.push_back(s2);
                }
            }
        }
        None
    }

    /// The maze (under the walls now in force) as a [`FiniteMdp`] with discount `gamma`, for the
    /// exact solvers: the same states, actions, dynamics and rewards, the start as the initial
    /// state, the goal terminal. Wall cells, never entered, are listed as terminal too, so that
    /// exact solvers stay well posed at `γ = 1`.
    pub fn to_finite_mdp(&self, gamma: f64) -> Result<FiniteMdp> {
        let n = self.rows * self.cols;
        let na = MAZE_ACTIONS.len();
        let mut transitions = vec![vec![vec![0.0; n]; na]; n];
        let mut rewards = vec![vec![0.0; na]; n];
        for s in 0..n {
            for a in 0..na {
                let (s2, r, _) = self.next(s, a);
                transitions[s][a][s2] = 1.0;
                rewards[s][a] = r;
            }
        }
        let mut initial = vec![0.0; n];
        initial[self.start] = 1.0;
        let terminal = (0..n)
            .filter(|&s| s == self.goal || self.walls[s])
            .collect();
        FiniteMdp::new(FiniteMdpSpec {
            name: self.name.clone(),
            description: Some(format!("{} as a finite MDP", self.name)),
            n_states: n,
            n_actions: na,
            gamma,
            initial,
            transitions,
            rewards,
            terminal,
        })
    }

    /// The maze as text, one line per row (`#` walls, `S`, `G`, and `A` for the agent).
    pub fn render(&self) -> String {
        let mut text = String::new();
        for r in 0..self.rows {
            for c in 0..self.cols {
                let s = r * self.cols + c;
                text.push(if s == self.state && !self.done {
                    'A'
                } else if s == self.start {
                    'S'
                } else if s == self.goal {
                    'G'
                } else if self.walls[s] {
                    '#'
                } else {
                    '.'
                });
            }
            text.push('\n');
        }
        text
    }
}

impl Env for GridMaze {
    fn id(&self) -> &str {
        &self.name
    }

    fn observation_space(&self) -> Space {
        Space::Discrete {
            n: self.rows * self.cols,
        }
    }

    fn action_space(&self) -> Space {
        Space::Discrete {
            n: MAZE_ACTIONS.len(),
        }
    }

    fn reset_into(&mut self, seed: Option<u64>, obs: &mut [f64]) {
        if seed.is_some() {
            self.steps = 0;
            self.walls.clone_from(&self.initial_walls);
        }
        self.state = self.start;
        self.done = false;
        self.observe(obs);
    }

    fn step_into(&mut self, action: &Action, obs: &mut [f64]) -> Result<StepOutcome> {
        if self.done {
            return Err(stepped_after_done(&self.name));
        }
        action.validate(&self.action_space())?;
        let Action::Discrete(a) = *action else {
            unreachable!("validated as discrete")
        };
        if let Some((after, walls)) = &self.change {
            if self.steps == *after {
                self.walls.clone_from(walls);
            }
        }
        let (s2, reward, terminated) = self.next(self.state, a);
        self.steps += 1;
        self.state = s2;
        self.done = terminated;
        self.observe(obs);
        Ok(StepOutcome {
            reward,
            terminated,
            truncated: false,
        })
    }

    fn state(&self) -> Vec<f64> {
        vec![self.state as f64]
    }

    fn set_state(&mut self, state: &[f64]) -> Result<()> {
        let free = |s: usize| !self.walls[s] && s != self.goal;
        self.state =
            super::state_index(state, self.rows * self.cols, free, "a free, non-goal cell")?;
        self.done = false;
        Ok(())
    }

    fn observe(&self, obs: &mut [f64]) {
        obs[0] = self.state as f64;
    }

    /// The cell, the done flag and the step count (which decides the walls); no RNG.
    fn snapshot(&self) -> Result<EnvSnapshot> {
        let state = vec![self.state as f64];
        Ok(EnvSnapshot::base(
            &self.name, state, None, self.done, self.steps,
        ))
    }

    fn restore(&mut self, snapshot: &EnvSnapshot) -> Result<()> {
        snapshot.check_base(&self.name)?;
        // Any cell: the agent may stand where a wall appeared, or on the goal after the last step.
        let n = self.rows * self.cols;
        self.state = super::state_index(&snapshot.state, n, |_| true, "an integer")?;
        // The walls changed at the step counted `after`, so they are the second layout exactly
        // when more than `after` steps were taken.
        let walls = match &self.change {
            Some((after, walls)) if snapshot.clock > *after => walls,
            _ => &self.initial_walls,
        };
        self.walls.clone_from(walls);
        self.steps = snapshot.clock;
        self.done = snapshot.done;
        Ok(())
    }
}
