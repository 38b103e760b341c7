//! The robot figures: for each rapier robot, the PPO and TRPO learning curves, the evaluation
//! table and an animation of PPO's policy, all from [`robots`]' public protocol.

use std::path::{Path, PathBuf};

use crate::error::Result;
use crate::experiments::common::{save_figure, save_text};
use crate::experiments::robots;

/// A robot's curves (`robot_X.svg`), table (`robot_X.md`) and the first evaluation episode of
/// PPO's seed-1 policy as an animation (`robot_X.gif`).
pub fn robot_figures(out: &Path, env_name: &str) -> Result<Vec<PathBuf>> {
    let task = robots::task(env_name)?;
    let runs = robots::train_all(&task)?;
    let stem = env_name.replace('-', "_");
    let shown = runs
        .iter()
        .find(|r| r.algorithm == "ppo" && r.seed == robots::SEEDS[0])
        .expect("train_all runs PPO on every seed");
    let id = crate::env::make(env_name)?.id().to_string();
    let gif = out.join(format!("{stem}.gif"));
    crate::render::episode_gif(
        &id,
        &shown.eval.first_episode_states,
        crate::render::frame_ms(&id),
        &gif,
    )?;
    Ok(vec![
        save_figure(
            out,
            &format!("{stem}.svg"),
            &robots::curves_figure(&task, &runs)?,
        )?,
        save_text(
            out,
            &format!("{stem}.md"),
            &robots::results_table(&task, &runs),
        )?,
        gif,
    ])
}

/// One figure generator per robot, each [`robot_figures`] of its env: the figure table holds
/// plain `fn(&Path)` generators, so the env name is bound here.
macro_rules! robot_generators {
    ($($name:ident => $env:literal),* $(,)?) => {$(
        #[doc = concat!("The book's `", stringify!($name), "` figures: [`robot_figures`] of `", $env, "`.")]
        pub fn $name(out: &Path) -> Result<Vec<PathBuf>> {
            robot_figures(out, $env)
        }
    )*};
}

robot_generators! {
    make_robot_cartpole => "robot-cartpole",
    make_robot_pendulum => "robot-pendulum",
    make_robot_acrobot => "robot-acrobot",
    make_robot_reacher => "robot-reacher",
    make_robot_hopper => "robot-hopper",
}
