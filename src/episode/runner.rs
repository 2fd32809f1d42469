//! The episode runner: reset, render the goal image, then step (render, act,
//! execute, physics, collisions, termination) until an end reason.

use std::time::Instant;

use serde::{Deserialize, Serialize};
use wmnav_renderer::{CameraConfig, RenderError, Renderer, RgbImage, SensorNoise, ViewPose};
use wmnav_scenes::{shortest_path, Episode, OccupancyGrid, Scene};
use wmnav_sim::{Pose2, SimConfig, SimWorld};

use super::{classify, EndReason, EpisodeEnd, EpisodeResult, StepRecord, StopTiming};
use crate::agent::{Agent, Decision, EpisodeStart, Observation, PrivilegedState};
use crate::executor::{execute, ExecutorKind};
use crate::scoring::{soft_spl, spl};

/// How episodes run.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EpisodeSettings {
    /// Executor.
    pub executor: ExecutorKind,
    /// Robot camera.
    pub camera: CameraConfig,
    /// Simulator.
    pub sim: SimConfig,
    /// Optional sensor noise on every frame (not on the goal image).
    pub noise: Option<SensorNoise>,
}

impl Default for EpisodeSettings {
    fn default() -> Self {
        EpisodeSettings {
            executor: ExecutorKind::Guarded,
            camera: CameraConfig::default(),
            sim: SimConfig::default(),
            noise: None,
        }
    }
}

/// A finished episode with everything needed for its pictures.
pub struct EpisodeRun {
    /// The scored result.
    pub result: EpisodeResult,
    /// The per-step log.
    pub steps: Vec<StepRecord>,
    /// Poses from start to end (one more than steps).
    pub trajectory: Vec<Pose2>,
    /// Where collisions happened.
    pub collision_points: Vec<[f64; 2]>,
    /// The goal image.
    pub goal_image: RgbImage,
    /// Every frame the agent saw (when kept), then the final frame.
    pub frames: Vec<RgbImage>,
}

/// Runs one episode. `renderer` must hold `scene` (see `Renderer::upload_scene`);
/// `grid` is the scene's default occupancy grid, used for geodesic distances.
#[allow(clippy::too_many_arguments)]
pub fn run_episode(
    scene: &Scene,
    grid: &OccupancyGrid,
    episode: &Episode,
    agent: &mut dyn Agent,
    renderer: &mut Renderer,
    settings: &EpisodeSettings,
    seed: u64,
    keep_frames: bool,
) -> Result<EpisodeRun, RenderError> {
    let t0 = Instant::now();
    let start = Pose2::from_scene(&episode.start);
    let goal = Pose2::from_scene(&episode.goal);
    let task = scene.task;
    let sim_cfg = SimConfig {
        seed,
        ..settings.sim
    };
    let mut sim = SimWorld::new(scene, start, sim_cfg);
    let cam = settings.camera;
    let (mut render_s, mut agent_s, mut physics_s) = (0.0, 0.0, 0.0);
    let t = Instant::now();
    let goal_image = renderer.render_goal(episode, &cam)?;
    render_s += t.elapsed().as_secs_f64();
    let privileged = agent.privileged();
    agent.reset(&EpisodeStart {
        episode,
        scene: privileged.then_some(scene),
        seed,
        step_dt: sim_cfg.step_dt,
    });

    let geodesic = |p: [f64; 2]| {
        shortest_path(grid, p, goal.xy())
            .map(|g| g.length)
            .unwrap_or_else(|_| (p[0] - goal.x).hypot(p[1] - goal.y))
    };
    let shortest = geodesic(start.xy());
    let in_goal = |p: &Pose2| {
        p.distance(&goal) <= task.success_distance
            && p.heading_error(&goal).to_degrees() <= task.success_heading_deg
    };

    let mut steps = Vec::new();
    let mut trajectory = vec![start];
    let mut collision_points = Vec::new();
    let mut frames = Vec::new();
    let (mut collisions, mut blocked_steps, mut path_length) = (0u32, 0u32, 0.0);
    let limit = episode.step_limit();
    let mut end = EndReason::StepLimit;
    let mut been_in_goal = false;
    let odo_pose = |sim: &SimWorld| {
        let o = sim.odometry();
        [o.x, o.y, o.yaw]
    };
    let mut last_odometry = odo_pose(&sim);
    for step in 0..limit {
        let pose = sim.pose();
        let odometry = (step > 0).then(|| {
            let now = odo_pose(&sim);
            let a = wmnav_planner::se2::relative_action(last_odometry, now);
            last_odometry = now;
            a
        });
        let t = Instant::now();
        let mut frame = renderer.render_view(ViewPose::new(pose.x, pose.y, pose.yaw), &cam)?;
        if let Some(n) = settings.noise {
            n.apply(
                &mut frame,
                seed.wrapping_mul(1_000_003).wrapping_add(step as u64),
            );
        }
        render_s += t.elapsed().as_secs_f64();
        let t = Instant::now();
        let decision = agent.act(&Observation {
            step,
            frame: &frame,
            goal: &goal_image,
            state: privileged.then_some(PrivilegedState { pose, goal }),
            odometry,
        });
        agent_s += t.elapsed().as_secs_f64();
        if keep_frames {
            frames.push(frame);
        }
        if in_goal(&pose) {
            been_in_goal = true;
        }
        let Decision::Plan(plan) = decision else {
            steps.push(StepRecord {
                step,
                pose: [pose.x, pose.y, pose.yaw],
                action: None,
                plan_len: 0,
                command: [0.0, 0.0],
                fraction: 0.0,
                blocked: false,
                collided: false,
                touched: Vec::new(),
                distance_to_goal: pose.distance(&goal),
            });
            end = EndReason::Stop;
            break;
        };
        let action = plan.first().copied().unwrap_or(wmnav_planner::Action::IDLE);
        let t = Instant::now();
        let exec = execute(settings.executor, &sim, &action);
        let report = sim.step(exec.command);
        physics_s += t.elapsed().as_secs_f64();
        path_length += report.distance;
        blocked_steps += exec.blocked as u32;
        if report.collided {
            collisions += 1;
            collision_points.push(report.pose.xy());
        }
        trajectory.push(report.pose);
        steps.push(StepRecord {
            step,
            pose: [pose.x, pose.y, pose.yaw],
            action: Some(action.to_array()),
            plan_len: plan.len(),
            command: [exec.command.v, exec.command.omega],
            fraction: exec.fraction,
            blocked: exec.blocked,
            collided: report.collided,
            touched: report.touched.clone(),
            distance_to_goal: report.pose.distance(&goal),
        });
        if report.collided && task.end_on_collision {
            end = EndReason::Collision;
            break;
        }
        if task.end_on_success && in_goal(&report.pose) {
            end = EndReason::Success;
            break;
        }
    }
    let last = sim.pose();
    if keep_frames {
        let t = Instant::now();
        frames.push(renderer.render_view(ViewPose::new(last.x, last.y, last.yaw), &cam)?);
        render_s += t.elapsed().as_secs_f64();
    }
    let success =
        in_goal(&last) && collisions == 0 && matches!(end, EndReason::Success | EndReason::Stop);
    let stop = match end {
        EndReason::Stop if in_goal(&last) => StopTiming::InGoal,
        EndReason::Stop if been_in_goal => StopTiming::Late,
        EndReason::Stop => StopTiming::Early,
        _ => StopTiming::Never,
    };
    let failure = (!success).then(|| {
        classify(
            &EpisodeEnd {
                end,
                start: [start.x, start.y, start.yaw],
                last: [last.x, last.y, last.yaw],
                goal: [goal.x, goal.y, goal.yaw],
                blocked_steps,
            },
            &steps,
            &task,
        )
    });
    let result = EpisodeResult {
        scene: scene.name.clone(),
        episode: episode.id.clone(),
        tier: episode.tier,
        seed,
        agent: agent.name(),
        privileged,
        executor: settings.executor,
        success,
        spl: spl(success, shortest, path_length),
        soft_spl: soft_spl(shortest, geodesic(last.xy()), shortest, path_length),
        collisions,
        steps: steps.len() as u32,
        path_length,
        geodesic_distance: shortest,
        final_distance: last.distance(&goal),
        final_heading_error_deg: last.heading_error(&goal).to_degrees(),
        blocked_steps,
        end_reason: end,
        failure,
        stop,
        wall_time_s: t0.elapsed().as_secs_f64(),
        render_s,
        agent_s,
        physics_s,
    };
    Ok(EpisodeRun {
        result,
        steps,
        trajectory,
        collision_points,
        goal_image,
        frames,
    })
}
