//! How an encoder's planning cost falls as a view approaches its goal, for
//! the near episodes of the library scenes: the pooled cost `1 - cos(pool(
//! enc(view)), pool(enc(goal view)))` of views on the straight segment from
//! the goal back toward the start (goal heading, 0-2 m from the goal), and of
//! views at the goal position turned 0-90 deg left and right. The success
//! region is 0.5 m and 30 deg: a cost that rises far more over 30 deg of
//! heading than over 0.5 m of distance steers a planner by heading and
//! leaves the last metre to noise. Printed: mean and median over episodes,
//! each episode's costs divided by its start view's cost (so scenes with
//! different contrast weigh alike), and the raw means.
//!
//! `cargo run --release --example cost_profile -- [ENCODER [RxC]]` (tiny-dino
//! by default; `pose` scores the privileged pose features of the same poses;
//! RxC averages the per-cell cost over that grid of cells instead of the
//! pooled vector's)

#[path = "ranking_rendered/vectors.rs"]
#[allow(dead_code)]
mod vectors;

use candle_core::Device;
use vectors::{dot, mean, unit_pool};
use wmnav_learn::model_inputs::pool_grid;
use wmnav_planner::encoder::{load_encoder, PoseEncoder, POSE_DIM};
use wmnav_renderer::{CameraConfig, Renderer, RendererConfig, RgbImage};
use wmnav_scenes::{load_scene, Pose2, Tier};

const DISTANCES: [f64; 8] = [0.0, 0.25, 0.5, 0.75, 1.0, 1.25, 1.5, 2.0];
const TURNS_DEG: [f64; 7] = [0.0, 10.0, 20.0, 30.0, 45.0, 60.0, 90.0];

fn main() -> anyhow::Result<()> {
    let name = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "tiny-dino".into());
    // The cost's cells: 1x1 is the paper's pooled vector; RxC averages the
    // per-cell 1 - cos.
    let cost_cells: (usize, usize) = match std::env::args().nth(2) {
        Some(g) => {
            let (r, c) = g
                .split_once('x')
                .ok_or_else(|| anyhow::anyhow!("cells as RxC, e.g. 2x2"))?;
            (r.parse()?, c.parse()?)
        }
        None => (1, 1),
    };
    // The privileged pose encoder reads the poses, every other one the views.
    let encoder = match name.as_str() {
        "pose" => None,
        _ => Some(load_encoder(&name, None, &Device::Cpu)?),
    };
    let pose_encoder = PoseEncoder::new();
    let mut renderer = Renderer::new(RendererConfig::default())?;
    let camera = CameraConfig::default();
    // Per episode: costs relative to the start view's, and raw.
    let (mut by_dist, mut by_turn) = (Vec::new(), Vec::new());
    let (mut raw_dist, mut raw_turn) = (Vec::new(), Vec::new());
    // Every library scene, in name order.
    let mut paths: Vec<std::path::PathBuf> = std::fs::read_dir("scenes/library")?
        .map(|e| e.map(|e| e.path()))
        .collect::<Result<_, _>>()?;
    paths.retain(|p| p.extension().is_some_and(|x| x == "toml"));
    paths.sort();
    for path in paths {
        let scene = load_scene(&path, &Default::default())?;
        renderer.upload_scene(&scene);
        for ep in scene.episodes.iter().filter(|e| e.tier == Tier::Near) {
            let g = Pose2::new(ep.goal.x, ep.goal.y, ep.goal.yaw_deg.to_radians());
            let s = Pose2::new(ep.start.x, ep.start.y, ep.start.yaw_deg.to_radians());
            let (dx, dy) = (s.x - g.x, s.y - g.y);
            let len = dx.hypot(dy).max(1e-9);
            let mut poses = vec![g, s];
            // Back toward the start, never past it.
            for d in DISTANCES {
                let d = d.min(len);
                poses.push(Pose2::new(g.x + dx / len * d, g.y + dy / len * d, g.yaw));
            }
            for t in TURNS_DEG {
                for sign in [1.0, -1.0] {
                    poses.push(Pose2::new(g.x, g.y, g.yaw + sign * t.to_radians()));
                }
            }
            // Per frame, per cell of the cost's grid, a unit vector.
            let cells: Vec<Vec<Vec<f64>>> = match &encoder {
                Some(encoder) => {
                    let images = renderer.render_views(&poses, &camera)?;
                    let refs: Vec<&RgbImage> = images.iter().collect();
                    let (v, grid, [_, n, d]) = wmnav::agent::encode_frames(encoder.as_ref(), &refs)
                        .map_err(anyhow::Error::msg)?
                        .expect("images");
                    v.chunks(n * d)
                        .map(|f| {
                            pool_grid(f, grid, d, cost_cells)
                                .chunks(d)
                                .map(|c| unit_pool(c, d))
                                .collect()
                        })
                        .collect()
                }
                None => poses
                    .iter()
                    .map(|p| {
                        vec![unit_pool(
                            &pose_encoder.features([p.x, p.y, p.yaw]),
                            POSE_DIM,
                        )]
                    })
                    .collect(),
            };
            let cost = |i: usize| {
                cells[i]
                    .iter()
                    .zip(&cells[0])
                    .map(|(a, b)| 1.0 - dot(a, b))
                    .sum::<f64>()
                    / cells[0].len() as f64
            };
            let start = cost(1).max(1e-9);
            let dist: Vec<f64> = (0..DISTANCES.len()).map(|i| cost(2 + i)).collect();
            let base = 2 + DISTANCES.len();
            let turn: Vec<f64> = (0..TURNS_DEG.len())
                .map(|i| 0.5 * (cost(base + 2 * i) + cost(base + 2 * i + 1)))
                .collect();
            by_dist.push(dist.iter().map(|c| c / start).collect::<Vec<_>>());
            by_turn.push(turn.iter().map(|c| c / start).collect::<Vec<_>>());
            raw_dist.push(dist);
            raw_turn.push(turn);
        }
    }
    println!(
        "{name}, cost on {}x{} cells: {} near episodes of the library; cost relative to the start view's (mean / median), raw mean",
        cost_cells.0,
        cost_cells.1,
        by_dist.len()
    );
    for (i, d) in DISTANCES.iter().enumerate() {
        let col: Vec<f64> = by_dist.iter().map(|r| r[i]).collect();
        let raw: Vec<f64> = raw_dist.iter().map(|r| r[i]).collect();
        println!(
            "  {d:4.2} m from the goal, goal heading: {:.3} / {:.3}, raw {:.4}",
            mean(&col),
            median(col.clone()),
            mean(&raw)
        );
    }
    for (i, t) in TURNS_DEG.iter().enumerate() {
        let col: Vec<f64> = by_turn.iter().map(|r| r[i]).collect();
        let raw: Vec<f64> = raw_turn.iter().map(|r| r[i]).collect();
        println!(
            "  at the goal, turned {t:2.0} deg: {:.3} / {:.3}, raw {:.4}",
            mean(&col),
            median(col.clone()),
            mean(&raw)
        );
    }
    Ok(())
}

fn median(mut xs: Vec<f64>) -> f64 {
    xs.sort_by(f64::total_cmp);
    xs[xs.len() / 2]
}
