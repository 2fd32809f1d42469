//! The trajectory dataset recorder: generates scenes (or loads authored scene
//! files), drives the noisy oracle through them, renders every pose in batches
//! and writes one safetensors file per trajectory. Splits are by scene;
//! resumable; deterministic per seed.

mod driver;

use std::path::Path;

use anyhow::Context;
use serde::{Deserialize, Serialize};
use wmnav_planner::se2::relative_action;
use wmnav_renderer::{CameraConfig, Renderer, RendererConfig};
use wmnav_scenes::generate::{generate, GenConfig};
use wmnav_scenes::{OccupancyGrid, Scene, SceneKind};
use wmnav_sim::{SimConfig, SimWorld};

pub use driver::{DriverNoise, NoisyDriver};
pub use wmnav_learn::dataset::{
    check_alignment, read_trajectory, trajectory_path, windows, write_trajectory, AlignmentError,
    CameraRecord, Dataset, DatasetError, Split, SplitManifest, Trajectory, TrajectoryMeta, Window,
    WindowSpec, DATASET_FORMAT,
};

use crate::executor::{execute, ExecutorKind};
use crate::input_error::InputError;

/// Which generator makes the scenes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RecordKind {
    /// Indoor floor plans only.
    Indoor,
    /// Outdoor grounds only.
    Outdoor,
    /// Alternating indoor and outdoor.
    Mixed,
}

/// What to record; saved as `dataset.json`, and a resumed run must match it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RecordConfig {
    /// Always [`DATASET_FORMAT`].
    pub format: String,
    /// Scene generator.
    pub kind: RecordKind,
    /// Number of generated scenes.
    pub scenes: usize,
    /// Trajectories per scene.
    pub trajectories: usize,
    /// Steps (actions) per trajectory; frames are one more.
    pub steps: usize,
    /// Seed of everything.
    pub seed: u64,
    /// Camera.
    pub camera: CameraConfig,
    /// Policy noise.
    pub noise: DriverNoise,
    /// Fractions of scenes for val and test (the rest is train).
    pub val_fraction: f64,
    /// See `val_fraction`.
    pub test_fraction: f64,
    /// Authored scene files to record in instead of generated scenes (then
    /// `scenes` is their count and `kind` is unused). Empty: generated.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub scene_files: Vec<std::path::PathBuf>,
}

impl RecordConfig {
    /// Defaults for the given counts.
    pub fn new(
        kind: RecordKind,
        scenes: usize,
        trajectories: usize,
        steps: usize,
        seed: u64,
    ) -> Self {
        RecordConfig {
            format: DATASET_FORMAT.to_string(),
            kind,
            scenes,
            trajectories,
            steps,
            seed,
            camera: CameraConfig::default(),
            noise: DriverNoise::default(),
            val_fraction: 0.1,
            test_fraction: 0.1,
            scene_files: Vec::new(),
        }
    }
}

/// The split of every scene: a seeded shuffle, then test, val, train. With
/// three or more scenes val and test get at least one each. (The library's
/// authored scenes are recorded only when named with `scene_files`.)
pub fn scene_splits(n: usize, val: f64, test: f64, seed: u64) -> Vec<Split> {
    use rand::seq::SliceRandom;
    use rand::SeedableRng;
    let mut order: Vec<usize> = (0..n).collect();
    order.shuffle(&mut rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ 0x5b17));
    let at_least = |f: f64| {
        if n >= 3 {
            ((n as f64 * f).round() as usize).max(1)
        } else {
            0
        }
    };
    let (n_test, n_val) = (at_least(test), at_least(val));
    let mut split = vec![Split::Train; n];
    for (rank, &i) in order.iter().enumerate() {
        split[i] = if rank < n_test {
            Split::Test
        } else if rank < n_test + n_val {
            Split::Val
        } else {
            Split::Train
        };
    }
    split
}

fn scene_config(cfg: &RecordConfig, i: usize) -> GenConfig {
    let kind = match cfg.kind {
        RecordKind::Indoor => SceneKind::Indoor,
        RecordKind::Outdoor => SceneKind::Outdoor,
        RecordKind::Mixed if i.is_multiple_of(2) => SceneKind::Indoor,
        RecordKind::Mixed => SceneKind::Outdoor,
    };
    let mut g = GenConfig::new(kind, cfg.seed.wrapping_mul(1000).wrapping_add(i as u64));
    g.episodes.short = 0;
    g.episodes.long = 0;
    g
}

/// The authored scenes of a recording, every file loaded and validated
/// before anything is written.
fn load_scene_files(cfg: &RecordConfig) -> anyhow::Result<Vec<Scene>> {
    cfg.scene_files
        .iter()
        .map(|path| {
            wmnav_scenes::load_scene(path, &Default::default())
                .map_err(|e| InputError(e.to_string()).into())
        })
        .collect()
}

/// The `i`-th scene of a recording: an authored one, or generated.
fn scene_at(cfg: &RecordConfig, authored: &[Scene], i: usize) -> anyhow::Result<Scene> {
    match authored.get(i) {
        Some(scene) => Ok(scene.clone()),
        None => Ok(generate(&scene_config(cfg, i))?),
    }
}

/// What a recording run did.
#[derive(Clone, Debug, Serialize)]
pub struct RecordSummary {
    /// Trajectories written now.
    pub written: usize,
    /// Trajectories found finished from an earlier run.
    pub skipped: usize,
    /// Frames written now.
    pub frames: usize,
    /// Seconds spent.
    pub seconds: f64,
    /// Bytes of trajectory files written now.
    pub bytes: u64,
}

/// Records (or resumes) a dataset into `out`.
pub fn record(cfg: &RecordConfig, out: &Path, progress: bool) -> anyhow::Result<RecordSummary> {
    if !cfg.scene_files.is_empty() && cfg.scenes != cfg.scene_files.len() {
        return Err(InputError(format!(
            "{} scene files but scenes = {}: a recording of scene files has one scene per file",
            cfg.scene_files.len(),
            cfg.scenes
        ))
        .into());
    }
    if cfg.scenes == 0 || cfg.trajectories == 0 || cfg.steps == 0 {
        return Err(
            InputError("--scenes, --trajectories and --steps must be at least 1".into()).into(),
        );
    }
    let authored = load_scene_files(cfg)?;
    let t0 = std::time::Instant::now();
    std::fs::create_dir_all(out.join("trajectories"))
        .with_context(|| format!("cannot create {}", out.display()))?;
    std::fs::create_dir_all(out.join("scenes"))?;
    let cfg_path = out.join("dataset.json");
    if cfg_path.exists() {
        let old: RecordConfig = serde_json::from_str(&std::fs::read_to_string(&cfg_path)?)
            .with_context(|| format!("{} is not a wmnav dataset config", cfg_path.display()))?;
        if &old != cfg {
            return Err(InputError(format!(
                "{} holds a dataset recorded with other settings; resume only with the same flags, or choose another --out",
                out.display()
            ))
            .into());
        }
    } else {
        std::fs::write(&cfg_path, serde_json::to_string_pretty(cfg)?)?;
    }
    let splits = scene_splits(cfg.scenes, cfg.val_fraction, cfg.test_fraction, cfg.seed);
    let total = (cfg.scenes * cfg.trajectories) as u64;
    let bar = crate::progress::task(total, "trajectories", progress);
    let mut renderer = Renderer::new(RendererConfig::default())?;
    let mut summary = RecordSummary {
        written: 0,
        skipped: 0,
        frames: 0,
        seconds: 0.0,
        bytes: 0,
    };
    let mut manifests: Vec<SplitManifest> = Split::ALL
        .iter()
        .map(|&split| SplitManifest {
            format: DATASET_FORMAT.into(),
            split,
            scenes: Vec::new(),
            trajectories: Vec::new(),
        })
        .collect();
    for (i, &split) in splits.iter().enumerate() {
        let scene = scene_at(cfg, &authored, i)?;
        let scene_file = format!("scenes/{}.toml", scene.name);
        std::fs::write(out.join(&scene_file), scene.to_toml())?;
        let m = manifests
            .iter_mut()
            .find(|m| m.split == split)
            .expect("every split has a manifest");
        m.scenes.push(scene.name.clone());
        let mut prepared: Option<(OccupancyGrid, Vec<usize>, Vec<usize>)> = None;
        for j in 0..cfg.trajectories {
            let file = format!("{}-t{j:03}.safetensors", scene.name);
            let path = out.join("trajectories").join(&file);
            let seed = cfg.seed ^ ((i as u64) << 32) ^ (j as u64).wrapping_mul(0x9e37_79b9);
            let meta = TrajectoryMeta {
                file: file.clone(),
                scene: scene.name.clone(),
                scene_file: scene_file.clone(),
                split,
                index: j,
                steps: cfg.steps,
                camera: camera_record(&cfg.camera),
                step_dt: SimConfig::default().step_dt,
                seed,
            };
            if path.exists() {
                summary.skipped += 1;
                m.trajectories.push(meta);
                bar.inc(1);
                continue;
            }
            if prepared.is_none() {
                renderer.upload_scene(&scene);
                prepared = Some(free_cells(&scene));
            }
            let (grid, free, near) = prepared.as_ref().expect("prepared above");
            let traj =
                record_trajectory(&scene, grid, free, near, &mut renderer, cfg, meta.clone())?;
            write_trajectory(&path, &traj)?;
            summary.bytes += std::fs::metadata(&path).map_or(0, |m| m.len());
            summary.frames += traj.poses.len();
            summary.written += 1;
            m.trajectories.push(meta);
            bar.inc(1);
            bar.set_message(scene.name.clone());
        }
    }
    bar.finish_and_clear();
    for m in &manifests {
        std::fs::write(
            out.join(format!("manifest-{}.json", m.split.as_str())),
            serde_json::to_string_pretty(m)?,
        )?;
    }
    summary.seconds = t0.elapsed().as_secs_f64();
    Ok(summary)
}

/// Free cells of the main region, and those of them next to obstacles.
fn free_cells(scene: &Scene) -> (OccupancyGrid, Vec<usize>, Vec<usize>) {
    let grid = OccupancyGrid::build(scene, &Default::default());
    let free = grid.main_region();
    let cols = grid.cols();
    let near: Vec<usize> = free
        .iter()
        .copied()
        .filter(|&i| {
            let (c, r) = (i % cols, i / cols);
            // A blocked cell 4 cells (20 cm) away: the clearance ring's edge.
            [(4i64, 0i64), (-4, 0), (0, 4), (0, -4)]
                .iter()
                .any(|(dc, dr)| {
                    let (cc, rr) = (c as i64 + dc, r as i64 + dr);
                    cc >= 0
                        && rr >= 0
                        && (cc as usize) < cols
                        && (rr as usize) < grid.rows()
                        && !grid.is_free((cc as usize, rr as usize))
                })
        })
        .collect();
    (grid, free, near)
}

fn record_trajectory(
    scene: &Scene,
    grid: &OccupancyGrid,
    free: &[usize],
    near: &[usize],
    renderer: &mut Renderer,
    cfg: &RecordConfig,
    meta: TrajectoryMeta,
) -> anyhow::Result<Trajectory> {
    let sim_cfg = SimConfig {
        seed: meta.seed,
        ..SimConfig::default()
    };
    let mut driver = NoisyDriver::new(
        scene,
        grid,
        free,
        near,
        cfg.noise,
        meta.seed,
        sim_cfg.step_dt,
    );
    let start = driver.random_pose();
    let mut sim = SimWorld::new(scene, start, sim_cfg);
    let mut poses = vec![start];
    let mut collisions = Vec::with_capacity(cfg.steps);
    for _ in 0..cfg.steps {
        let action = driver.next_action(sim.pose());
        let exec = execute(ExecutorKind::Guarded, &sim, &action);
        let report = sim.step(exec.command);
        poses.push(report.pose);
        collisions.push(report.collided);
    }
    // The policy is privileged: it needs no frames, so all poses render in batches.
    let images = renderer.render_views(&poses, &cfg.camera)?;
    let mut frames = Vec::with_capacity(images.len() * images[0].data.len());
    for img in &images {
        frames.extend_from_slice(&img.data);
    }
    let actions = poses
        .windows(2)
        .map(|w| {
            let a =
                relative_action([w[0].x, w[0].y, w[0].yaw], [w[1].x, w[1].y, w[1].yaw]).to_array();
            [a[0] as f32, a[1] as f32, a[2] as f32, a[3] as f32]
        })
        .collect();
    Ok(Trajectory {
        meta,
        frames,
        poses: poses.iter().map(|p| [p.x, p.y, p.yaw]).collect(),
        actions,
        collisions,
    })
}

/// The camera as a trajectory header records it.
pub fn camera_record(c: &CameraConfig) -> CameraRecord {
    CameraRecord {
        width: c.width,
        height: c.height,
        hfov_deg: c.hfov_deg,
        height_m: c.height_m,
        mount_offset_m: c.mount_offset_m,
        near_m: c.near_m,
        far_m: c.far_m,
    }
}

/// The renderer camera a trajectory header records (the inverse of [`camera_record`]).
pub fn camera_config(r: &CameraRecord) -> CameraConfig {
    CameraConfig {
        width: r.width,
        height: r.height,
        hfov_deg: r.hfov_deg,
        height_m: r.height_m,
        mount_offset_m: r.mount_offset_m,
        near_m: r.near_m,
        far_m: r.far_m,
    }
}
