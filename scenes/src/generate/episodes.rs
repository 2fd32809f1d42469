//! Episode sampling for any scene, generated or authored: reachable start and
//! goal poses per tier, with near-straight episodes thinned out the way
//! Habitat's point-goal generator does, and near-tier goals in plain view.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::footprint::Footprint;
use crate::geometry::obstacles;
use crate::occupancy::{OccupancyConfig, OccupancyGrid};
use crate::problem::ItemPath;
use crate::scene::{near_view_problem, wrap_deg, Episode, Pose, Scene, Tier, NEAR_MAX_BEARING_DEG};
use crate::shortest_path::shortest_path;
use crate::validate::pose_problem;

/// How many episodes to sample and how.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EpisodeConfig {
    /// Episodes of the short tier (2-6 m).
    pub short: usize,
    /// Episodes of the long tier (6-25 m).
    pub long: usize,
    /// Episodes of the near tier (1-3 m, goal in plain view; sampled after
    /// the other tiers, so adding them leaves those unchanged).
    #[serde(default)]
    pub near: usize,
    /// Episodes whose geodesic / Euclidean distance ratio is below this are "near straight".
    pub straight_ratio: f64,
    /// Probability of keeping a near-straight episode (Habitat keeps few).
    pub keep_straight: f64,
    /// Clearance between the robot body and obstacles at start and goal (m).
    pub clearance: f64,
    /// Free floor the goal pose must look out on (m): the robot could drive
    /// this far straight ahead, so the goal image shows a place, not a wall.
    pub goal_view_clearance: f64,
    /// Short and long episodes must also be drivable with obstacles grown
    /// by this (m): start and goal where the robot can turn in place, and a
    /// path between them; the oracle plans at this clearance
    /// ([`crate::scene::PLANNING_CLEARANCE`]).
    #[serde(default = "default_planning_clearance")]
    pub planning_clearance: f64,
}

fn default_planning_clearance() -> f64 {
    crate::scene::PLANNING_CLEARANCE
}

impl Default for EpisodeConfig {
    fn default() -> Self {
        EpisodeConfig {
            short: 8,
            long: 4,
            near: 4,
            straight_ratio: 1.1,
            keep_straight: 0.3,
            clearance: 0.15,
            goal_view_clearance: 1.5,
            planning_clearance: crate::scene::PLANNING_CLEARANCE,
        }
    }
}

/// Longest path at the planning clearance accepted, as a multiple of the
/// geodesic distance (plus 0.5 m).
pub const MAX_DETOUR: f64 = 1.3;

/// Renames new episodes `{tier}-{nn}` with the lowest numbers the scene's
/// own episodes leave free, per tier in order, so appending them to the
/// scene file keeps every existing id (`wmnav scene episodes --append`).
pub fn number_after_existing(scene: &Scene, new: &mut [Episode]) {
    for tier in crate::Tier::ALL {
        let mut n = 0;
        for e in new.iter_mut().filter(|e| e.tier == tier) {
            while scene
                .episode(&format!("{}-{n:02}", tier.as_str()))
                .is_some()
            {
                n += 1;
            }
            e.id = format!("{}-{n:02}", tier.as_str());
            n += 1;
        }
    }
}

/// Samples episodes; fewer than asked when the scene has too little room for a tier.
/// Ids are `short-NN`, `long-NN` and `near-NN`, numbered from 0 per tier.
pub fn sample_episodes(scene: &Scene, cfg: &EpisodeConfig, seed: u64) -> Vec<Episode> {
    sample_episodes_checked(scene, cfg, seed, &mut |_, _| true)
}

/// A last test a sampled episode must pass, after every geometric one (for
/// instance: the privileged oracle, run in the simulator, finishes it). It
/// draws nothing from the sampler's random stream, so when it accepts every
/// episode the result equals [`sample_episodes`]'s.
pub type EpisodeCheck<'a> = &'a mut dyn FnMut(&Scene, &Episode) -> bool;

/// [`sample_episodes`] keeping only the episodes `check` accepts; a rejected
/// one is replaced by the next draw, as any other rejected candidate.
pub fn sample_episodes_checked(
    scene: &Scene,
    cfg: &EpisodeConfig,
    seed: u64,
    check: EpisodeCheck<'_>,
) -> Vec<Episode> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0xe915_0de5);
    let grid = OccupancyGrid::build(scene, &OccupancyConfig::default());
    let planning = OccupancyGrid::build(
        scene,
        &OccupancyConfig {
            inflation: cfg.planning_clearance,
            ..OccupancyConfig::default()
        },
    );
    // Drivable at the planning clearance, and not by a detour much longer
    // than the geodesic the tier is judged by (a doorway open at 0.45 m but
    // closed at 0.6 m would send the oracle around and past the step limit).
    let drivable = |a: Pose, b: Pose, geodesic: f64| {
        planning.is_free_point(a.xy())
            && planning.is_free_point(b.xy())
            && shortest_path(&planning, a.xy(), b.xy())
                .is_ok_and(|p| p.length <= MAX_DETOUR * geodesic + 0.5)
    };
    let free = grid.main_region();
    if free.is_empty() {
        return Vec::new();
    }
    let obs = obstacles(scene);
    let fp = Footprint::HUSKY;
    let mut grown = scene.clone();
    grown.bounds.min = [
        scene.bounds.min[0] + cfg.clearance,
        scene.bounds.min[1] + cfg.clearance,
    ];
    grown.bounds.max = [
        scene.bounds.max[0] - cfg.clearance,
        scene.bounds.max[1] - cfg.clearance,
    ];
    let fits = |p: Pose| {
        let body = fp.at(p.x, p.y, p.yaw(), cfg.clearance);
        pose_problem(&grown, &[], &fp, p, ItemPath::root()).is_none()
            && !obs.iter().any(|o| o.shape.intersects(&body))
    };
    let random_pose = |rng: &mut ChaCha8Rng| {
        let i = free[rng.random_range(0..free.len())];
        let c = grid.center((i % grid.cols(), i / grid.cols()));
        Pose::new(
            super::cm(c[0]),
            super::cm(c[1]),
            rng.random_range(-179..=180) as f64,
        )
    };
    // The goal looks out on free floor, so its image shows a place, not a wall.
    let looks_out = |goal: Pose| {
        let ahead = [
            goal.x + cfg.goal_view_clearance * goal.yaw().cos(),
            goal.y + cfg.goal_view_clearance * goal.yaw().sin(),
        ];
        grid.segment_free(goal.xy(), ahead)
    };
    let mut out = Vec::new();
    for (tier, want) in [(Tier::Short, cfg.short), (Tier::Long, cfg.long)] {
        let (lo, hi) = tier.distance_range();
        let mut got = 0;
        for _ in 0..want * 400 {
            if got >= want {
                break;
            }
            let start = random_pose(&mut rng);
            let goal_xy = random_pose(&mut rng);
            let euclid = (goal_xy.x - start.x).hypot(goal_xy.y - start.y);
            if euclid > hi || euclid < lo * 0.5 {
                continue;
            }
            let Ok(path) = shortest_path(&grid, start.xy(), goal_xy.xy()) else {
                continue;
            };
            // Stay off the tier edges so re-validation with other grids agrees.
            if path.length < lo + 0.1 || path.length > hi - 0.1 {
                continue;
            }
            if path.length / euclid.max(1e-9) < cfg.straight_ratio
                && !rng.random_bool(cfg.keep_straight)
            {
                continue;
            }
            // The goal faces roughly the way the robot arrives, so the goal image shows what lies ahead.
            let n = path.waypoints.len();
            let (a, b) = (path.waypoints[n - 2], path.waypoints[n - 1]);
            let arrive = (b[1] - a[1]).atan2(b[0] - a[0]).to_degrees();
            let yaw = (arrive + rng.random_range(-30.0..30.0f64)).round();
            let goal = Pose::new(goal_xy.x, goal_xy.y, wrap_deg(yaw));
            if !fits(start)
                || !fits(goal)
                || !looks_out(goal)
                || !drivable(start, goal, path.length)
            {
                continue;
            }
            let episode = Episode {
                id: format!("{}-{:02}", tier.as_str(), got),
                tier,
                start,
                goal,
                max_steps: None,
            };
            if !check(scene, &episode) {
                continue;
            }
            out.push(episode);
            got += 1;
        }
    }
    // Near: the goal straight ahead within the start view, reached by a clear
    // straight drive, facing roughly the way the robot drives there.
    let (lo, hi) = Tier::Near.distance_range();
    let clear = crate::validate::near_grid(scene, &OccupancyConfig::default());
    let mut got = 0;
    for _ in 0..cfg.near * 400 {
        if got >= cfg.near {
            break;
        }
        let start = random_pose(&mut rng);
        let bearing = start.yaw_deg
            + rng.random_range(-NEAR_MAX_BEARING_DEG + 2.0..NEAR_MAX_BEARING_DEG - 2.0);
        let r = rng.random_range(lo + 0.1..hi - 0.1);
        let turn = rng.random_range(-30.0..30.0f64);
        let (bx, by) = (bearing.to_radians().cos(), bearing.to_radians().sin());
        let goal = Pose::new(
            super::cm(start.x + r * bx),
            super::cm(start.y + r * by),
            wrap_deg((bearing + turn).round()),
        );
        if near_view_problem(start, goal).is_some()
            || !clear.segment_free(start.xy(), goal.xy())
            || !fits(start)
            || !fits(goal)
        {
            continue;
        }
        let Ok(path) = shortest_path(&grid, start.xy(), goal.xy()) else {
            continue;
        };
        if path.length < lo + 0.05 || path.length > hi - 0.05 {
            continue;
        }
        if !looks_out(goal) {
            continue;
        }
        let episode = Episode {
            id: format!("near-{got:02}"),
            tier: Tier::Near,
            start,
            goal,
            max_steps: None,
        };
        if !check(scene, &episode) {
            continue;
        }
        out.push(episode);
        got += 1;
    }
    out
}
