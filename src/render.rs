//! Drawing env states: one frame per state, an episode as a GIF animation.
//!
//! The classic-control envs are drawn from their internal state the way gymnasium's renderers
//! draw them (a cart with a hinged pole; a pendulum from its pivot; a two-link chain with the goal
//! height marked). The rapier robots ([`crate::env::robots`]) are drawn from their bodies' poses:
//! each reports its links as [`Shape2d`]s, drawn here by [`draw_shapes`]. Frames are bitmaps (or
//! SVG, [`robot_frame_svg`]); the GIF is written through a temporary file and renamed, so a failed
//! render leaves nothing half-written, and [`Gif`] shows one inline in a notebook.

use std::path::Path;

use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;

use crate::env::robots::{self, Robot, Shape2d, View};
use crate::error::{Error, Result};
use crate::plot::Figure;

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
        || robots::robot_by_id(env_id).is_some()
}

/// Milliseconds per GIF frame for the env `env_id`: its control step times [`frame_stride`], so
/// a GIF plays in real time.
pub fn frame_ms(env_id: &str) -> u32 {
    match env_id {
        "Pendulum-v1" | "RapierPendulum-v0" => 50,
        "Acrobot-v1" | "RapierAcrobot-v0" => 200,
        // 5 control steps of 8 ms per frame (see frame_stride).
        "RapierHopper-v0" => 40,
        _ => 20,
    }
}

/// Every how many states [`episode_gif`] draws a frame: 1, except for the hopper, whose 8 ms
/// control step is below what GIF viewers play (they slow frames under 20 ms down to 100 ms),
/// so its animation shows every 5th state at 40 ms — real time, and a fifth of the file.
pub fn frame_stride(env_id: &str) -> usize {
    match env_id {
        "RapierHopper-v0" => 5,
        _ => 1,
    }
}

/// A world-coordinate view of `area`: `half_width` metres either side of `center`, y up.
fn world_view<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, view: View) -> World<DB> {
    let (w, h) = area.dim_in_pixel();
    let half_height = view.half_width * h as f64 / w as f64;
    let [cx, cy] = view.center;
    area.clone()
        .apply_coord_spec(Cartesian2d::<RangedCoordf64, RangedCoordf64>::new(
            (cx - view.half_width)..(cx + view.half_width),
            (cy + half_height)..(cy - half_height),
            (0..w as i32, 0..h as i32),
        ))
}

/// A drawing area in world coordinates (metres, y up).
type World<DB> = DrawingArea<DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// A polyline through `points` (world coordinates), `width` pixels wide.
fn stroke<DB: DrawingBackend>(
    a: &World<DB>,
    points: Vec<(f64, f64)>,
    color: RGBColor,
    width: u32,
) -> std::result::Result<(), String> {
    a.draw(&PathElement::new(points, color.stroke_width(width)))
        .map_err(|e| e.to_string())
}

/// A filled disc at `center` (world coordinates), `radius` pixels across.
fn dot<DB: DrawingBackend>(
    a: &World<DB>,
    center: (f64, f64),
    radius: i32,
    color: RGBColor,
) -> std::result::Result<(), String> {
    a.draw(&Circle::new(center, radius, color.filled()))
        .map_err(|e| e.to_string())
}

/// Draws a robot's shapes onto `area` (cleared to white), `view` filling the area.
pub fn draw_shapes<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    shapes: &[Shape2d],
    view: View,
) -> std::result::Result<(), String> {
    area.fill(&WHITE).map_err(|e| e.to_string())?;
    let a = world_view(area, view);
    let px_per_m = area.dim_in_pixel().0 as f64 / (2.0 * view.half_width);
    for shape in shapes {
        match *shape {
            Shape2d::Segment {
                a: p,
                b: q,
                width,
                color,
            } => {
                let c = RGBColor(color[0], color[1], color[2]);
                let w = ((width * px_per_m).round() as u32).max(1);
                stroke(&a, vec![(p[0], p[1]), (q[0], q[1])], c, w)?;
            }
            Shape2d::Box {
                center,
                half_extents,
                angle,
                color,
            } => {
                let (s, co) = angle.sin_cos();
                let corner = |sx: f64, sy: f64| {
                    let (x, y) = (sx * half_extents[0], sy * half_extents[1]);
                    (center[0] + co * x - s * y, center[1] + s * x + co * y)
                };
                let pts = vec![
                    corner(-1.0, -1.0),
                    corner(1.0, -1.0),
                    corner(1.0, 1.0),
                    corner(-1.0, 1.0),
                ];
                let c = RGBColor(color[0], color[1], color[2]);
                a.draw(&Polygon::new(pts, c.filled()))
                    .map_err(|e| e.to_string())?;
            }
            Shape2d::Circle {
                center,
                radius,
                color,
            } => {
                let c = RGBColor(color[0], color[1], color[2]);
                let r = ((radius * px_per_m).round() as i32).max(1);
                dot(&a, (center[0], center[1]), r, c)?;
            }
        }
    }
    Ok(())
}

/// One frame of a live robot as an SVG figure (shown inline by evcxr, or saved for the book).
pub fn robot_frame_svg(robot: &dyn Robot) -> Result<Figure> {
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, FRAME_SIZE).into_drawing_area();
        draw_shapes(&root, &robot.shapes(), robot.view())
            .map_err(|e| render_err(Path::new("<svg>"), e))?;
        root.present()
            .map_err(|e| render_err(Path::new("<svg>"), e))?;
    }
    Ok(Figure { svg })
}

/// One frame of a live robot written as a PNG file.
pub fn robot_frame_png(robot: &dyn Robot, path: &Path) -> Result<()> {
    let tmp = crate::io::temp_path_for(path)?;
    let result = (|| {
        let root = BitMapBackend::new(&tmp, FRAME_SIZE).into_drawing_area();
        draw_shapes(&root, &robot.shapes(), robot.view()).map_err(|e| render_err(path, e))?;
        root.present().map_err(|e| render_err(path, e))
    })();
    finish_atomic(&tmp, path, result)
}

/// Renames the finished temporary file onto `path`, or removes it if rendering failed.
fn finish_atomic(tmp: &Path, path: &Path, result: Result<()>) -> Result<()> {
    match result {
        Ok(()) => std::fs::rename(tmp, path).map_err(|e| Error::io(path, e)),
        Err(e) => {
            let _ = std::fs::remove_file(tmp);
            Err(e)
        }
    }
}

/// A GIF file's bytes, shown inline in a Jupyter notebook by evcxr (as `image/gif`).
#[derive(Debug, Clone, PartialEq)]
pub struct Gif {
    /// The GIF file's contents.
    pub bytes: Vec<u8>,
}

impl Gif {
    /// Reads a GIF written by [`episode_gif`].
    pub fn open(path: &Path) -> Result<Self> {
        Ok(Gif {
            bytes: std::fs::read(path).map_err(|e| Error::io(path, e))?,
        })
    }

    /// Shows the animation inline in a notebook run by the evcxr kernel.
    pub fn evcxr_display(&self) {
        println!(
            "EVCXR_BEGIN_CONTENT image/gif\n{}\nEVCXR_END_CONTENT",
            base64(&self.bytes)
        );
    }
}

/// Standard base64 with padding (what a notebook's `image/gif` output holds).
fn base64(bytes: &[u8]) -> String {
    const ALPHABET: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut out = String::with_capacity(bytes.len().div_ceil(3) * 4);
    for chunk in bytes.chunks(3) {
        let b = [
            chunk[0],
            *chunk.get(1).unwrap_or(&0),
            *chunk.get(2).unwrap_or(&0),
        ];
        let n = (b[0] as u32) << 16 | (b[1] as u32) << 8 | b[2] as u32;
        for (i, shift) in [18, 12, 6, 0].into_iter().enumerate() {
            if i <= chunk.len() {
                out.push(ALPHABET[(n >> shift) as usize & 63] as char);
            } else {
                out.push('=');
            }
        }
    }
    out
}

/// Draws one state of the env `env_id` onto `area`, in world coordinates chosen per env.
pub fn draw_state<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    env_id: &str,
    state: &[f64],
) -> std::result::Result<(), String> {
    if robots::robot_by_id(env_id).is_some() {
        let (shapes, view) = robots::shapes_at(env_id, state).map_err(|e| e.to_string())?;
        return draw_shapes(area, &shapes, view);
    }
    area.fill(&WHITE).map_err(|e| e.to_string())?;
    let view = |half_width: f64, y_center: f64| {
        world_view(
            area,
            View {
                center: [0.0, y_center],
                half_width,
            },
        )
    };
    let dark = RGBColor(60, 60, 60);
    let pole_color = RGBColor(202, 152, 101);
    match env_id {
        "CartPole-v1" => {
            let (x, theta) = (state[0], state[2]);
            let a = view(2.6, 0.4);
            stroke(&a, vec![(-2.4, 0.0), (2.4, 0.0)], dark, 1)?;
            a.draw(&Rectangle::new(
                [(x - 0.25, -0.075), (x + 0.25, 0.075)],
                dark.filled(),
            ))
            .map_err(|e| e.to_string())?;
            let tip = (x + theta.sin(), theta.cos());
            stroke(&a, vec![(x, 0.0), tip], pole_color, 8)?;
            dot(&a, (x, 0.0), 4, RGBColor(129, 132, 203))?;
        }
        "Pendulum-v1" => {
            let theta = state[0];
            let a = view(1.5, 0.0);
            let tip = (theta.sin(), theta.cos());
            stroke(&a, vec![(0.0, 0.0), tip], RGBColor(204, 77, 77), 14)?;
            dot(&a, (0.0, 0.0), 5, dark)?;
        }
        "Acrobot-v1" => {
            let (t1, t2) = (state[0], state[1]);
            let a = view(2.4, 0.0);
            stroke(&a, vec![(-2.2, 1.0), (2.2, 1.0)], dark, 1)?;
            let p1 = (t1.sin(), -t1.cos());
            let p2 = (p1.0 + (t1 + t2).sin(), p1.1 - (t1 + t2).cos());
            let link = RGBColor(0, 204, 204);
            stroke(&a, vec![(0.0, 0.0), p1], link, 10)?;
            stroke(&a, vec![p1, p2], link, 10)?;
            for p in [(0.0, 0.0), p1] {
                dot(&a, p, 5, RGBColor(204, 204, 0))?;
            }
        }
        other => return Err(format!("no renderer for env {other}")),
    }
    Ok(())
}

/// Writes the states of an episode as a GIF animation, `frame_ms` milliseconds per frame,
/// drawing every [`frame_stride`]-th state and always the last.
pub fn episode_gif(env_id: &str, states: &[Vec<f64>], frame_ms: u32, path: &Path) -> Result<()> {
    if !can_render(env_id) {
        return Err(Error::invalid(
            "render env",
            env_id,
            "must be CartPole-v1, Pendulum-v1, Acrobot-v1 or a Rapier robot",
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
        let stride = frame_stride(env_id);
        let last = states.len() - 1;
        for s in states
            .iter()
            .enumerate()
            .filter(|(i, _)| i % stride == 0 || *i == last)
            .map(|(_, s)| s)
        {
            draw_state(&root, env_id, s).map_err(|e| render_err(path, e))?;
            root.present().map_err(|e| render_err(path, e))?;
        }
        Ok(())
    })();
    finish_atomic(&tmp, path, result)
}
