//! Drawing env states: one frame per state, an episode as a GIF animation.
//!
//! The classic-control envs are drawn from their internal state the way gymnasium's renderers
//! draw them (a cart with a hinged pole; a pendulum from its pivot; a two-link chain with the goal
//! height marked). Frames are bitmaps; the GIF is written through a temporary file and renamed, so
//! a failed render leaves nothing half-written.

use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;

use crate::error::{Error, Result};

/// Frame size in pixels.
pub const FRAME_SIZE: (u32, u32) = (480, 320);

fn render_err(path: &Path, e: impl std::fmt::Display) -> Error {
    Error::Plot {
        path: path.display().to_string(),
        message: e.to_string(),
    }
}

/// True if [`draw_state`] knows how to draw the env with this id.
pub fn can_render(env_id: &str) -> bool {
    matches!(env_id, "CartPole-v1" | "Pendulum-v1" | "Acrobot-v1")
}

/// Draws one state of the env `env_id` onto `area`, in world coordinates chosen per env.
pub fn draw_state<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    env_id: &str,
    state: &[f64],
) -> std::result::Result<(), String> {
    area.fill(&WHITE).map_err(|e| e.to_string())?;
    let (w, h) = area.dim_in_pixel();
    let aspect = h as f64 / w as f64;
    let view = |half_width: f64, y_center: f64| {
        area.clone().apply_coord_spec(Cartesian2d::<
            plotters::coord::types::RangedCoordf64,
            plotters::coord::types::RangedCoordf64,
        >::new(
            -half_width..half_width,
            (y_center + half_width * aspect)..(y_center - half_width * aspect),
            (0..w as i32, 0..h as i32),
        ))
    };
    let e = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    let dark = RGBColor(60, 60, 60);
    let pole_color = RGBColor(202, 152, 101);
    match env_id {
        "CartPole-v1" => {
            let (x, theta) = (state[0], state[2]);
            let a = view(2.6, 0.4);
            a.draw(&PathElement::new(
                vec![(-2.4, 0.0), (2.4, 0.0)],
                dark.stroke_width(1),
            ))
            .map_err(e)?;
            a.draw(&Rectangle::new(
                [(x - 0.25, -0.075), (x + 0.25, 0.075)],
                dark.filled(),
            ))
            .map_err(e)?;
            let tip = (x + theta.sin(), theta.cos());
            a.draw(&PathElement::new(
                vec![(x, 0.0), tip],
                pole_color.stroke_width(8),
            ))
            .map_err(e)?;
            a.draw(&Circle::new((x, 0.0), 4, RGBColor(129, 132, 203).filled()))
                .map_err(e)?;
        }
        "Pendulum-v1" => {
            let theta = state[0];
            let a = view(1.5, 0.0);
            let tip = (theta.sin(), theta.cos());
            a.draw(&PathElement::new(
                vec![(0.0, 0.0), tip],
                RGBColor(204, 77, 77).stroke_width(14),
            ))
            .map_err(e)?;
            a.draw(&Circle::new((0.0, 0.0), 5, dark.filled()))
                .map_err(e)?;
        }
        "Acrobot-v1" => {
            let (t1, t2) = (state[0], state[1]);
            let a = view(2.4, 0.0);
            a.draw(&PathElement::new(
                vec![(-2.2, 1.0), (2.2, 1.0)],
                dark.stroke_width(1),
            ))
            .map_err(e)?;
            let p1 = (t1.sin(), -t1.cos());
            let p2 = (p1.0 + (t1 + t2).sin(), p1.1 - (t1 + t2).cos());
            let link = RGBColor(0, 204, 204);
            a.draw(&PathElement::new(
                vec![(0.0, 0.0), p1],
                link.stroke_width(10),
            ))
            .map_err(e)?;
            a.draw(&PathElement::new(vec![p1, p2], link.stroke_width(10)))
                .map_err(e)?;
            for p in [(0.0, 0.0), p1] {
                a.draw(&Circle::new(p, 5, RGBColor(204, 204, 0).filled()))
                    .map_err(e)?;
            }
        }
        other => return Err(format!("no renderer for env {other}")),
    }
    Ok(())
}

/// Writes the states of an episode as a GIF animation, `frame_ms` milliseconds per frame.
pub fn episode_gif(env_id: &str, states: &[Vec<f64>], frame_ms: u32, path: &Path) -> Result<()> {
    if !can_render(env_id) {
        return Err(Error::invalid(
            "render env",
            env_id,
            "must be one of CartPole-v1, Pendulum-v1, Acrobot-v1",
        ));
    }
    if states.is_empty() {
        return Err(Error::invalid(
            "states",
            0,
            "need at least one state to render",
        ));
    }
    let tmp = crate::io::temp_path_for(path)?;
    let result = (|| {
        let root = BitMapBackend::gif(&tmp, FRAME_SIZE, frame_ms)
            .map_err(|e| render_err(path, e))?
            .into_drawing_area();
        for s in states {
            draw_state(&root, env_id, s).map_err(|e| render_err(path, e))?;
            root.present().map_err(|e| render_err(path, e))?;
        }
        Ok(())
    })();
    match result {
        Ok(()) => std::fs::rename(&tmp, path).map_err(|e| Error::io(path, e)),
        Err(e) => {
            let _ = std::fs::remove_file(&tmp);
            Err(e)
        }
    }
}
