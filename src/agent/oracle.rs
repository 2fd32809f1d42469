//! The oracle: privileged shortest path plus pure pursuit, the upper bound
//! of the testbed.

use serde::{Deserialize, Serialize};
use wmnav_planner::Action;
use wmnav_scenes::geometry::{obstacles, Obstacle};
use wmnav_scenes::{shortest_path, Bounds, Footprint, OccupancyConfig, OccupancyGrid};
use wmnav_sim::pose::wrap_angle;
use wmnav_sim::Pose2;

use super::{Agent, Decision, EpisodeStart, Observation};

/// Pure-pursuit settings.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OracleConfig {
    /// Look-ahead distance along the path, m.
    pub lookahead: f64,
    /// Top speed, m/s.
    pub max_speed: f64,
    /// Top yaw rate, rad/s.
    pub max_turn: f64,
    /// Turn in place when the look-ahead point is further off the heading than this, degrees.
    pub turn_in_place_deg: f64,
    /// Within this distance of the goal, turn in place to the goal heading, m.
    pub arrive_radius: f64,
    /// Obstacle clearance of the planning grid, m (more than the validation grid's 0.45 so the body's corners clear walls).
    pub clearance: f64,
}

impl Default for OracleConfig {
    fn default() -> Self {
        OracleConfig {
            lookahead: 0.8,
            max_speed: 1.0,
            max_turn: 1.5,
            turn_in_place_deg: 45.0,
            arrive_radius: 0.25,
            clearance: wmnav_scenes::scene::PLANNING_CLEARANCE,
        }
    }
}

impl OracleConfig {
    /// Checks every setting is finite and in range.
    pub fn validate(&self) -> Result<(), wmnav_planner::unicycle_prior::RangeProblem> {
        let c = self;
        wmnav_planner::unicycle_prior::check_ranges(&[
            (
                "lookahead",
                c.lookahead,
                c.lookahead > 0.0 && c.lookahead <= 10.0,
                "(0, 10] m",
            ),
            (
                "max_speed",
                c.max_speed,
                c.max_speed > 0.0 && c.max_speed <= 10.0,
                "(0, 10] m/s",
            ),
            (
                "max_turn",
                c.max_turn,
                c.max_turn > 0.0 && c.max_turn <= 10.0,
                "(0, 10] rad/s",
            ),
            (
                "turn_in_place_deg",
                c.turn_in_place_deg,
                (0.0..=180.0).contains(&c.turn_in_place_deg),
                "[0, 180] degrees",
            ),
            (
                "arrive_radius",
                c.arrive_radius,
                (0.0..=5.0).contains(&c.arrive_radius),
                "[0, 5] m",
            ),
            (
                "clearance",
                c.clearance,
                (0.0..=2.0).contains(&c.clearance),
                "[0, 2] m",
            ),
        ])
    }
}

/// Privileged shortest path + pure pursuit.
pub struct OracleAgent {
    config: OracleConfig,
    grid: Option<OccupancyGrid>,
    fallback: Option<OccupancyGrid>,
    obstacles: Vec<Obstacle>,
    bounds: Option<Bounds>,
    dt: f64,
    last_pose: Option<Pose2>,
}

impl OracleAgent {
    /// An oracle with these settings.
    pub fn new(config: OracleConfig) -> Self {
        OracleAgent {
            config,
            grid: None,
            fallback: None,
            obstacles: Vec::new(),
            bounds: None,
            dt: 0.5,
            last_pose: None,
        }
    }

    fn path(&self, from: [f64; 2], to: [f64; 2]) -> Option<Vec<[f64; 2]>> {
        [&self.grid, &self.fallback]
            .into_iter()
            .flatten()
            .find_map(|g| shortest_path(g, from, to).ok())
            .map(|p| p.waypoints)
    }

    fn command(&self, pose: Pose2, goal: Pose2) -> (f64, f64) {
        let c = &self.config;
        let turn = |err: f64| (err / self.dt).clamp(-c.max_turn, c.max_turn);
        let d_goal = pose.distance(&goal);
        if d_goal <= c.arrive_radius {
            return (0.0, turn(wrap_angle(goal.yaw - pose.yaw)));
        }
        let Some(path) = self.path(pose.xy(), goal.xy()) else {
            // No path from here (e.g. pushed into an obstacle's clearance): head straight for the goal.
            let a = wrap_angle((goal.y - pose.y).atan2(goal.x - pose.x) - pose.yaw);
            return (0.0, turn(a));
        };
        // Follow the path closely where space is tight (doorways), cut corners in the open.
        let lookahead = self.clearance(pose.xy()).clamp(0.35, c.lookahead);
        let target = point_along(&path, lookahead);
        let (s, co) = pose.yaw.sin_cos();
        let (dx, dy) = (target[0] - pose.x, target[1] - pose.y);
        let (bx, by) = (co * dx + s * dy, -s * dx + co * dy);
        let alpha = by.atan2(bx);
        if alpha.abs() > c.turn_in_place_deg.to_radians() {
            return self.turn_towards(pose, target, alpha);
        }
        let l = bx.hypot(by).max(1e-6);
        let curvature = 2.0 * by / (l * l);
        // Slow down near the goal so one step does not overshoot it.
        let mut v = c.max_speed.min(d_goal / self.dt * 0.9).max(0.1);
        let mut w = v * curvature;
        if w.abs() > c.max_turn {
            v *= c.max_turn / w.abs();
            w = w.signum() * c.max_turn;
        }
        (v, w)
    }
}

impl OracleAgent {
    /// Distance from a point to the nearest obstacle or bound.
    fn clearance(&self, p: [f64; 2]) -> f64 {
        let mut d = self
            .obstacles
            .iter()
            .map(|o| o.shape.signed_distance(p))
            .fold(f64::INFINITY, f64::min);
        if let Some(b) = self.bounds {
            d = d
                .min(p[0] - b.min[0])
                .min(b.max[0] - p[0])
                .min(p[1] - b.min[1])
                .min(b.max[1] - p[1]);
        }
        d
    }

    fn body_clear(&self, p: Pose2) -> bool {
        let body = Footprint::HUSKY.at(p.x, p.y, p.yaw, crate::executor::GUARD_MARGIN + 0.01);
        !self.obstacles.iter().any(|o| o.shape.intersects(&body))
    }

    /// A large heading change. In the open, turn in place; where the body's
    /// corners would sweep into something (a corridor, a doorway), first
    /// shuffle forward or back along a short arc to where there is room.
    fn turn_towards(&self, pose: Pose2, target: [f64; 2], alpha: f64) -> (f64, f64) {
        let c = &self.config;
        let in_place = ((alpha / self.dt).clamp(-c.max_turn, c.max_turn), 0.0);
        // The guarded executor sweeps the body grown by its margin; turning in
        // place needs that box's circumscribed circle clear.
        let m = crate::executor::GUARD_MARGIN;
        let fp = Footprint::HUSKY;
        let swing = (fp.length / 2.0 + m).hypot(fp.width / 2.0 + m) + 0.03;
        let here = self.clearance(pose.xy());
        if here >= swing || self.obstacles.is_empty() {
            return (0.0, in_place.0);
        }
        self.shuffle(pose, target, alpha)
            .unwrap_or((0.0, in_place.0))
    }

    /// A short forward or backward arc that gains clearance and heads towards
    /// `target`, if one keeps the body clear.
    fn shuffle(&self, pose: Pose2, target: [f64; 2], alpha: f64) -> Option<(f64, f64)> {
        let here = self.clearance(pose.xy());
        let angle_to =
            |p: Pose2| wrap_angle((target[1] - p.y).atan2(target[0] - p.x) - p.yaw).abs();
        let mut best: Option<(f64, (f64, f64))> = None;
        for v in [0.3, -0.3] {
            for w in [-1.2, 0.0, 1.2] {
                let a = Action::from_unicycle(v, w, self.dt);
                let end = Pose2::new(
                    pose.x + pose.yaw.cos() * a.dx - pose.yaw.sin() * a.dy,
                    pose.y + pose.yaw.sin() * a.dx + pose.yaw.cos() * a.dy,
                    pose.yaw + a.dtheta(),
                );
                let half = Action::from_unicycle(v, w, self.dt / 2.0);
                let mid = Pose2::new(
                    pose.x + pose.yaw.cos() * half.dx - pose.yaw.sin() * half.dy,
                    pose.y + pose.yaw.sin() * half.dx + pose.yaw.cos() * half.dy,
                    pose.yaw + half.dtheta(),
                );
                if !self.body_clear(mid) || !self.body_clear(end) {
                    continue;
                }
                let score = (self.clearance(end.xy()) - here) + 0.3 * (alpha.abs() - angle_to(end));
                if best.is_none_or(|(b, _)| score > b) {
                    best = Some((score, (v, w)));
                }
            }
        }
        best.map(|(_, cmd)| cmd)
    }
}

/// The point `dist` metres along a polyline (its end if shorter).
fn point_along(path: &[[f64; 2]], dist: f64) -> [f64; 2] {
    let mut left = dist;
    for w in path.windows(2) {
        let seg = (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]);
        if seg >= left && seg > 0.0 {
            let t = left / seg;
            return [
                w[0][0] + t * (w[1][0] - w[0][0]),
                w[0][1] + t * (w[1][1] - w[0][1]),
            ];
        }
        left -= seg;
    }
    *path.last().unwrap_or(&[0.0, 0.0])
}

impl Agent for OracleAgent {
    fn reads_frames(&self) -> bool {
        false
    }
    fn name(&self) -> String {
        "oracle (privileged: true pose, scene map)".to_string()
    }
    fn privileged(&self) -> bool {
        true
    }
    fn reset(&mut self, start: &EpisodeStart<'_>) {
        self.dt = start.step_dt;
        self.grid = None;
        self.fallback = None;
        self.last_pose = None;
        if let Some(scene) = start.scene {
            let base = OccupancyConfig::default();
            self.grid = Some(OccupancyGrid::build(
                scene,
                &OccupancyConfig {
                    inflation: self.config.clearance,
                    ..base
                },
            ));
            self.fallback = Some(OccupancyGrid::build(scene, &base));
            self.obstacles = obstacles(scene);
            self.bounds = Some(scene.bounds);
        }
    }
    fn act(&mut self, obs: &Observation<'_>) -> Decision {
        let Some(state) = obs.state else {
            // Without the true state the oracle cannot act; reports name this agent privileged.
            return Decision::Stop;
        };
        // The executor refused the last step (no motion at all): shuffle out of the spot.
        let stuck = self.last_pose.is_some_and(|p| {
            p.distance(&state.pose) < 0.005 && p.heading_error(&state.pose) < 0.005
        });
        self.last_pose = Some(state.pose);
        let (v, w) = if stuck && state.pose.distance(&state.goal) > self.config.arrive_radius {
            let target = self
                .path(state.pose.xy(), state.goal.xy())
                .map_or(state.goal.xy(), |p| point_along(&p, 0.8));
            let alpha = wrap_angle(
                (target[1] - state.pose.y).atan2(target[0] - state.pose.x) - state.pose.yaw,
            );
            self.shuffle(state.pose, target, alpha)
                .unwrap_or_else(|| self.command(state.pose, state.goal))
        } else {
            self.command(state.pose, state.goal)
        };
        Decision::Plan(vec![Action::from_unicycle(v, w, self.dt)])
    }
}
