//! `wmnav bench render`: frames per second of batched first-person views in
//! generated indoor and outdoor scenes at 96x96 and 224x224, on the adapter
//! found, with the process's peak memory.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use wmnav_renderer::{AdapterReport, BatchLayout, CameraConfig, Renderer, RendererConfig};
use wmnav_scenes::generate::{generate, GenConfig};
use wmnav_scenes::Pose2;
use wmnav_scenes::{OccupancyGrid, Scene, SceneKind};

use super::stats::{median, time_runs};
use crate::machine::{peak_rss_mib, MachineInfo};

/// Settings of the render benchmark.
#[derive(Clone, Debug)]
pub struct RenderBenchConfig {
    /// Seed of the generated scenes and poses.
    pub seed: u64,
    /// Views per timed run.
    pub frames: usize,
    /// Views per submission.
    pub batch: u32,
    /// Timed runs; the median is reported.
    pub repeats: usize,
    /// Square image sizes to measure.
    pub sizes: Vec<u32>,
    /// Batch layouts to measure.
    pub layouts: Vec<BatchLayout>,
}

impl Default for RenderBenchConfig {
    fn default() -> Self {
        RenderBenchConfig {
            seed: 0,
            frames: 1024,
            batch: 64,
            repeats: 5,
            sizes: vec![96, 224],
            layouts: vec![BatchLayout::Tiles, BatchLayout::Layers],
        }
    }
}

/// One measured configuration.
#[derive(Clone, Debug, Serialize)]
pub struct RenderBenchRow {
    /// Scene name.
    pub scene: String,
    /// Triangles drawn per view.
    pub triangles: usize,
    /// Image side, pixels.
    pub size: u32,
    /// Views per submission.
    pub batch: u32,
    /// Batch layout.
    pub layout: BatchLayout,
    /// Median frames per second.
    pub frames_per_s: f64,
}

/// All figures.
#[derive(Clone, Debug, Serialize)]
pub struct RenderBenchReport {
    /// Where it ran.
    pub machine: MachineInfo,
    /// The adapter.
    pub adapter: AdapterReport,
    /// One row per scene and size.
    pub rows: Vec<RenderBenchRow>,
    /// Peak resident memory of the process, MiB.
    pub peak_rss_mib: Option<f64>,
}

fn random_poses(scene: &Scene, n: usize, seed: u64) -> Vec<Pose2> {
    let grid = OccupancyGrid::build(scene, &Default::default());
    let free: Vec<(usize, usize)> = (0..grid.rows())
        .flat_map(|r| (0..grid.cols()).map(move |c| (c, r)))
        .filter(|c| grid.is_free(*c))
        .collect();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|_| {
            let p = grid.center(free[rng.random_range(0..free.len())]);
            Pose2::unwrapped(
                p[0],
                p[1],
                rng.random_range(-std::f64::consts::PI..std::f64::consts::PI),
            )
        })
        .collect()
}

/// Runs the benchmark.
pub fn run(cfg: &RenderBenchConfig) -> anyhow::Result<RenderBenchReport> {
    let mut rows = Vec::new();
    let mut adapter = None;
    for &layout in &cfg.layouts {
        let mut renderer = Renderer::new(RendererConfig {
            max_views_per_submission: cfg.batch,
            layout,
            ..RendererConfig::default()
        })?;
        for kind in [SceneKind::Indoor, SceneKind::Outdoor] {
            let scene = generate(&GenConfig::new(kind, cfg.seed))?;
            renderer.upload_scene(&scene);
            let poses = random_poses(&scene, cfg.frames, cfg.seed);
            for &size in &cfg.sizes {
                let cam = CameraConfig {
                    width: size,
                    height: size,
                    ..CameraConfig::default()
                };
                renderer.render_views(&poses[..(cfg.batch as usize).min(cfg.frames)], &cam)?; // warm-up
                let mut failed = None;
                let runs = time_runs(cfg.repeats, || {
                    if let Err(e) = renderer.render_views(&poses, &cam) {
                        failed = Some(e);
                    }
                });
                if let Some(e) = failed {
                    return Err(e.into());
                }
                rows.push(RenderBenchRow {
                    scene: scene.name.clone(),
                    triangles: renderer.scene_triangles(),
                    size,
                    batch: cfg.batch,
                    layout,
                    frames_per_s: cfg.frames as f64 / median(runs),
                });
            }
        }
        adapter = Some(renderer.adapter().clone());
    }
    let adapter = adapter.ok_or_else(|| anyhow::anyhow!("no layout to measure"))?;
    Ok(RenderBenchReport {
        machine: MachineInfo::detect(),
        adapter,
        rows,
        peak_rss_mib: peak_rss_mib(),
    })
}

impl std::fmt::Display for RenderBenchReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(f, "machine: {}", self.machine)?;
        writeln!(f, "adapter: {}", self.adapter)?;
        writeln!(
            f,
            "{:<14} {:>9} {:>9} {:>6} {:>7} {:>10}",
            "scene", "triangles", "size", "batch", "layout", "frames/s"
        )?;
        for r in &self.rows {
            let layout = format!("{:?}", r.layout).to_lowercase();
            writeln!(
                f,
                "{:<14} {:>9} {:>9} {:>6} {:>7} {:>10.0}",
                r.scene,
                r.triangles,
                format!("{0}x{0}", r.size),
                r.batch,
                layout,
                r.frames_per_s
            )?;
        }
        match self.peak_rss_mib {
            Some(m) => write!(f, "peak resident memory: {m:.0} MiB"),
            None => write!(f, "peak resident memory: unknown"),
        }
    }
}
