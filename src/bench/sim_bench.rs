//! `wmnav bench sim`: physics throughput of one robot in a generated indoor
//! scene, and occupancy + shortest-path time for a 25 m episode.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use wmnav_scenes::generate::{generate, GenConfig};
use wmnav_scenes::{shortest_path, OccupancyConfig, OccupancyGrid, SceneKind};
use wmnav_sim::{Pose2, SimConfig, SimWorld, VelocityCommand};

use super::stats::{median, time_runs};
use crate::machine::MachineInfo;

/// Settings of the sim benchmark.
#[derive(Clone, Debug)]
pub struct SimBenchConfig {
    /// Seed of the generated scenes.
    pub seed: u64,
    /// Planner steps (0.5 s each) per timed run.
    pub steps: usize,
    /// Timed runs; the median is reported.
    pub repeats: usize,
}

impl Default for SimBenchConfig {
    fn default() -> Self {
        SimBenchConfig {
            seed: 0,
            steps: 400,
            repeats: 5,
        }
    }
}

/// The figures.
#[derive(Clone, Debug, Serialize)]
pub struct SimBenchReport {
    /// Where it ran.
    pub machine: MachineInfo,
    /// Scene used for physics.
    pub physics_scene: String,
    /// Colliders in it.
    pub physics_obstacles: usize,
    /// Median physics ticks (1/60 s) per second of wall time.
    pub physics_ticks_per_s: f64,
    /// Median planner steps (30 ticks) per second.
    pub planner_steps_per_s: f64,
    /// Scene used for the path benchmark.
    pub path_scene: String,
    /// Geodesic length of the benchmarked episode, m.
    pub path_length_m: f64,
    /// Occupancy grid cells.
    pub grid_cells: usize,
    /// Median time to build the occupancy grid, ms.
    pub occupancy_ms: f64,
    /// Median A* + smoothing time, ms.
    pub shortest_path_ms: f64,
}

/// Runs the benchmark.
pub fn run(cfg: &SimBenchConfig) -> anyhow::Result<SimBenchReport> {
    let scene = generate(&GenConfig::new(SceneKind::Indoor, cfg.seed))?;
    let ep = scene
        .episodes
        .first()
        .ok_or_else(|| anyhow::anyhow!("generated scene has no episodes"))?;
    let start = Pose2::from_scene(&ep.start);
    // Varied commands, including into walls, so contacts are exercised.
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
    let cmds: Vec<VelocityCommand> = (0..cfg.steps)
        .map(|_| VelocityCommand::new(rng.random_range(-0.3..1.0), rng.random_range(-1.5..1.5)))
        .collect();
    let sim_cfg = SimConfig::default();
    let mut world = SimWorld::new(&scene, start, sim_cfg);
    let runs = time_runs(cfg.repeats, || {
        world.reset(start);
        for c in &cmds {
            world.step(*c);
        }
    });
    let secs = median(runs);
    let steps_per_s = cfg.steps as f64 / secs;

    // A 25 m episode needs a bigger plan: the pair of free cells whose geodesic is closest to 25 m.
    let mut big = GenConfig::new(SceneKind::Indoor, cfg.seed);
    big.size = [30.0, 20.0];
    big.episodes.short = 0;
    big.episodes.long = 40;
    let path_scene = generate(&big)?;
    let occ = OccupancyConfig::default();
    let grid = OccupancyGrid::build(&path_scene, &occ);
    let best = path_scene
        .episodes
        .iter()
        .filter_map(|e| {
            shortest_path(&grid, e.start.xy(), e.goal.xy())
                .ok()
                .map(|p| (e, p.length))
        })
        .min_by(|a, b| (a.1 - 25.0).abs().total_cmp(&(b.1 - 25.0).abs()))
        .ok_or_else(|| anyhow::anyhow!("no long episode in the path benchmark scene"))?;
    let (a, b) = (best.0.start.xy(), best.0.goal.xy());
    let occupancy_ms = median(time_runs(cfg.repeats, || {
        OccupancyGrid::build(&path_scene, &occ)
    })) * 1e3;
    let shortest_path_ms = median(time_runs(cfg.repeats, || shortest_path(&grid, a, b))) * 1e3;
    Ok(SimBenchReport {
        machine: MachineInfo::detect(),
        physics_scene: scene.name.clone(),
        physics_obstacles: scene.obstacle_count(),
        physics_ticks_per_s: steps_per_s * sim_cfg.ticks_per_step() as f64,
        planner_steps_per_s: steps_per_s,
        path_scene: format!("{} ({} x {} m)", path_scene.name, big.size[0], big.size[1]),
        path_length_m: best.1,
        grid_cells: grid.cols() * grid.rows(),
        occupancy_ms,
        shortest_path_ms,
    })
}

impl std::fmt::Display for SimBenchReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(f, "machine: {}", self.machine)?;
        writeln!(
            f,
            "physics  {} ({} obstacles): {:.0} ticks/s = {:.0} planner steps/s (median)",
            self.physics_scene,
            self.physics_obstacles,
            self.physics_ticks_per_s,
            self.planner_steps_per_s
        )?;
        write!(
            f,
            "paths    {}: occupancy grid ({} cells) {:.1} ms, shortest path of {:.1} m {:.2} ms (median)",
            self.path_scene, self.grid_cells, self.occupancy_ms, self.path_length_m, self.shortest_path_ms
        )
    }
}
