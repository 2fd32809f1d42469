//! The episode runner: reset, render the goal image, then step (render, act,
//! execute, physics, collisions, termination) until an end reason.
//!
//! An episode in progress is an [`EpisodeStepper`]; [`run_episode`] steps
//! one, [`run_lockstep`] a batch of them together: each step renders every
//! running episode's view in one submission and asks their agents in one
//! [`Agent::act_batch`] call (the `wm` agent plans them in one rollout).
//! An episode's result does not depend on the batch (tested): each has its
//! own simulator, seed and agent, the renderer draws a view the same alone
//! or in a batch (`BatchLayout::Layers`), and batched agents must decide
//! as they would alone.

use std::time::Instant;

use serde::{Deserialize, Serialize};
use wmnav_renderer::{CameraConfig, RenderError, Renderer, RgbImage, SensorNoise};
use wmnav_scenes::{shortest_path, Episode, OccupancyGrid, Scene};
use wmnav_sim::{Pose2, SimConfig, SimWorld};

use super::measures::{Measure, MeasureStart, StepOutcome, Tallies};
use super::{classify, EndReason, EpisodeEnd, EpisodeResult, StepRecord, StopTiming};
use crate::agent::{Agent, Decision, EpisodeStart, Observation, PrivilegedState};
use crate::executor::{execute, ExecutorKind};
use crate::scoring::{soft_spl, spl};
use wmnav_planner::Action;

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
    let mut ep = EpisodeStepper::start(
        scene,
        grid,
        episode,
        agent,
        renderer,
        settings,
        seed,
        keep_frames,
    )?;
    while let Some(view) = ep.view() {
        let frame = if ep.renders() {
            let t = Instant::now();
            let f = renderer.render_view(view, &settings.camera)?;
            ep.render_s += t.elapsed().as_secs_f64();
            f
        } else {
            RgbImage::new(0, 0, [0, 0, 0])
        };
        ep.observe(frame);
        let t = Instant::now();
        let decision = agent.act(&ep.observation());
        ep.agent_s += t.elapsed().as_secs_f64();
        ep.apply(decision);
    }
    ep.finish(agent, renderer)
}

/// One lane of a lockstep batch: an episode and its agent.
pub struct LockstepLane<'a> {
    /// The episode.
    pub episode: &'a Episode,
    /// Its own agent (fresh for the episode).
    pub agent: Box<dyn Agent>,
    /// Its per-run seed.
    pub seed: u64,
    /// Its user measures (none for the built-in scoring only).
    pub measures: Vec<Box<dyn Measure>>,
}

/// Runs episodes of one scene in lockstep, at most `batch` at a time: when
/// one ends, the next waiting one joins. `done(index, run)` gets each
/// finished episode (its index in `lanes`) as soon as it ends. Every
/// episode's result equals what [`run_episode`] gives it with a
/// `BatchLayout::Layers` renderer.
#[allow(clippy::too_many_arguments)]
pub fn run_lockstep<E: From<RenderError>>(
    scene: &Scene,
    grid: &OccupancyGrid,
    lanes: Vec<LockstepLane<'_>>,
    renderer: &mut Renderer,
    settings: &EpisodeSettings,
    keep_frames: bool,
    batch: usize,
    mut done: impl FnMut(usize, EpisodeRun) -> Result<(), E>,
) -> Result<(), E> {
    let mut waiting = lanes.into_iter().enumerate();
    // Parallel lanes: the episode indices, their agents, their steppers.
    let (mut ids, mut agents, mut eps): (Vec<usize>, Vec<Box<dyn Agent>>, Vec<EpisodeStepper>) =
        Default::default();
    loop {
        while eps.len() < batch.max(1) {
            let Some((i, mut lane)) = waiting.next() else {
                break;
            };
            let ep = EpisodeStepper::start(
                scene,
                grid,
                lane.episode,
                lane.agent.as_mut(),
                renderer,
                settings,
                lane.seed,
                keep_frames,
            )?
            .with_measures(lane.measures);
            ids.push(i);
            agents.push(lane.agent);
            eps.push(ep);
        }
        if eps.is_empty() {
            return Ok(());
        }
        let views: Vec<Pose2> = eps
            .iter()
            .filter(|ep| ep.renders())
            .map(|ep| ep.view().expect("running episodes have a view"))
            .collect();
        let t = Instant::now();
        let mut frames = if views.is_empty() {
            Vec::new()
        } else {
            renderer.render_views(&views, &settings.camera)?
        }
        .into_iter();
        let share = t.elapsed().as_secs_f64() / views.len().max(1) as f64;
        for ep in eps.iter_mut() {
            if ep.renders() {
                ep.render_s += share;
                ep.observe(frames.next().expect("one frame per rendered view"));
            } else {
                ep.observe(RgbImage::new(0, 0, [0, 0, 0]));
            }
        }
        let t = Instant::now();
        let decisions = {
            let obs: Vec<Observation<'_>> = eps.iter().map(|ep| ep.observation()).collect();
            let (first, rest) = agents.split_first_mut().expect("non-empty");
            let mut peers: Vec<&mut dyn Agent> = rest
                .iter_mut()
                .map(|a| a.as_mut() as &mut dyn Agent)
                .collect();
            first.act_batch(&mut peers, &obs)
        };
        let share = t.elapsed().as_secs_f64() / eps.len() as f64;
        assert_eq!(decisions.len(), eps.len(), "one decision per episode");
        for (ep, d) in eps.iter_mut().zip(decisions) {
            ep.agent_s += share;
            ep.apply(d);
        }
        let mut k = 0;
        while k < eps.len() {
            if eps[k].view().is_none() {
                let (i, agent, ep) = (ids.remove(k), agents.remove(k), eps.remove(k));
                done(i, ep.finish(agent.as_ref(), renderer)?)?;
            } else {
                k += 1;
            }
        }
    }
}

/// An episode in progress: its simulator, log and clocks.
pub struct EpisodeStepper<'a> {
    scene: &'a Scene,
    grid: &'a OccupancyGrid,
    episode: &'a Episode,
    settings: EpisodeSettings,
    seed: u64,
    keep_frames: bool,
    /// Whether views are rendered: the agent reads frames or pictures are kept.
    renders: bool,
    privileged: bool,
    t0: Instant,
    sim: SimWorld,
    start: Pose2,
    goal: Pose2,
    goal_image: RgbImage,
    step: u32,
    limit: u32,
    finished: bool,
    frame: Option<RgbImage>,
    pose: Pose2,
    odometry: Option<Action>,
    last_odometry: [f64; 3],
    steps: Vec<StepRecord>,
    trajectory: Vec<Pose2>,
    frames: Vec<RgbImage>,
    tallies: Tallies,
    measures: Vec<Box<dyn Measure>>,
    end: EndReason,
    /// Seconds spent rendering this episode's views.
    pub render_s: f64,
    /// Seconds spent in its agent.
    pub agent_s: f64,
    physics_s: f64,
}

impl<'a> EpisodeStepper<'a> {
    /// Resets the simulator and the agent and renders the goal image.
    #[allow(clippy::too_many_arguments)]
    pub fn start(
        scene: &'a Scene,
        grid: &'a OccupancyGrid,
        episode: &'a Episode,
        agent: &mut dyn Agent,
        renderer: &mut Renderer,
        settings: &EpisodeSettings,
        seed: u64,
        keep_frames: bool,
    ) -> Result<Self, RenderError> {
        let t0 = Instant::now();
        let start = Pose2::from_scene(&episode.start);
        let goal = Pose2::from_scene(&episode.goal);
        let sim_cfg = SimConfig {
            seed,
            ..settings.sim
        };
        let sim = SimWorld::new(scene, start, sim_cfg);
        let renders = agent.reads_frames() || keep_frames;
        let t = Instant::now();
        let goal_image = if renders {
            renderer.render_goal(episode, &settings.camera)?
        } else {
            RgbImage::new(0, 0, [0, 0, 0])
        };
        let render_s = t.elapsed().as_secs_f64();
        let privileged = agent.privileged();
        agent.reset(&EpisodeStart {
            episode,
            scene: privileged.then_some(scene),
            seed,
            step_dt: sim_cfg.step_dt,
            camera: settings.camera,
        });
        let o = sim.odometry();
        let limit = episode.step_limit();
        Ok(EpisodeStepper {
            scene,
            grid,
            episode,
            settings: *settings,
            seed,
            keep_frames,
            renders,
            privileged,
            t0,
            pose: start,
            last_odometry: [o.x, o.y, o.yaw],
            sim,
            start,
            goal,
            goal_image,
            step: 0,
            limit,
            finished: limit == 0,
            frame: None,
            odometry: None,
            steps: Vec::new(),
            trajectory: vec![start],
            frames: Vec::new(),
            tallies: Tallies::default(),
            measures: Vec::new(),
            end: EndReason::StepLimit,
            render_s,
            agent_s: 0.0,
            physics_s: 0.0,
        })
    }

    /// Adds user measures (reset now, updated after every step, read into
    /// the result's `measures` map when the episode ends).
    pub fn with_measures(mut self, measures: Vec<Box<dyn Measure>>) -> Self {
        let start = MeasureStart {
            scene: self.scene,
            episode: self.episode,
            start: self.start,
            goal: self.goal,
        };
        for mut m in measures {
            m.reset(&start);
            self.measures.push(m);
        }
        self
    }

    /// Whether this episode's views are rendered (its agent reads frames,
    /// or frames are kept for pictures); otherwise `observe` takes an empty image.
    pub fn renders(&self) -> bool {
        self.renders
    }

    /// The pose to render this step's view from; None once the episode has ended.
    pub fn view(&self) -> Option<Pose2> {
        (!self.finished).then(|| self.sim.pose())
    }

    /// Takes this step's rendered view (sensor noise is added here) and the odometry.
    pub fn observe(&mut self, mut frame: RgbImage) {
        self.pose = self.sim.pose();
        self.odometry = (self.step > 0).then(|| {
            let o = self.sim.odometry();
            let now = [o.x, o.y, o.yaw];
            let a = wmnav_planner::se2::relative_action(self.last_odometry, now);
            self.last_odometry = now;
            a
        });
        if let Some(n) = self.settings.noise {
            n.apply(
                &mut frame,
                self.seed
                    .wrapping_mul(1_000_003)
                    .wrapping_add(self.step as u64),
            );
        }
        self.frame = Some(frame);
    }

    /// What the agent sees this step (after [`observe`](Self::observe)).
    pub fn observation(&self) -> Observation<'_> {
        Observation {
            step: self.step,
            frame: self.frame.as_ref().expect("observe before deciding"),
            goal: &self.goal_image,
            state: self.privileged.then_some(PrivilegedState {
                pose: self.pose,
                goal: self.goal,
            }),
            odometry: self.odometry,
        }
    }

    fn in_goal(&self, p: &Pose2) -> bool {
        let task = self.scene.task;
        p.distance(&self.goal) <= task.success_distance
            && p.heading_error(&self.goal).to_degrees() <= task.success_heading_deg
    }

    /// Carries out the agent's decision: executor, physics, collisions, termination.
    pub fn apply(&mut self, decision: Decision) {
        let (step, pose, goal) = (self.step, self.pose, self.goal);
        let task = self.scene.task;
        let frame = self.frame.take().expect("observe before applying");
        if self.keep_frames {
            self.frames.push(frame);
        }
        let was_in_goal = self.in_goal(&pose);
        self.step += 1;
        let Decision::Plan(plan) = decision else {
            self.record(
                StepRecord {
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
                },
                pose,
                0.0,
                was_in_goal,
            );
            self.end = EndReason::Stop;
            self.finished = true;
            return;
        };
        let action = plan.first().copied().unwrap_or(Action::IDLE);
        let t = Instant::now();
        let exec = execute(self.settings.executor, &self.sim, &action);
        let report = self.sim.step(exec.command);
        self.physics_s += t.elapsed().as_secs_f64();
        self.trajectory.push(report.pose);
        self.record(
            StepRecord {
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
            },
            report.pose,
            report.distance,
            was_in_goal,
        );
        if report.collided && task.end_on_collision {
            self.end = EndReason::Collision;
            self.finished = true;
        } else if task.end_on_success && self.in_goal(&report.pose) {
            self.end = EndReason::Success;
            self.finished = true;
        } else if self.step >= self.limit {
            self.finished = true;
        }
    }

    /// Logs a step and updates the tallies and the measures.
    fn record(&mut self, record: StepRecord, pose: Pose2, driven: f64, was_in_goal: bool) {
        let outcome = StepOutcome {
            record: &record,
            pose,
            driven,
            was_in_goal,
        };
        self.tallies.update(&outcome);
        for m in &mut self.measures {
            m.update(&outcome);
        }
        self.steps.push(record);
    }

    /// Scores the ended episode (rendering its final frame when frames are kept).
    pub fn finish(
        mut self,
        agent: &dyn Agent,
        renderer: &mut Renderer,
    ) -> Result<EpisodeRun, RenderError> {
        let last = self.sim.pose();
        if self.keep_frames {
            let t = Instant::now();
            self.frames
                .push(renderer.render_view(last, &self.settings.camera)?);
            self.render_s += t.elapsed().as_secs_f64();
        }
        let result = score(&self, agent, last);
        Ok(EpisodeRun {
            result,
            steps: self.steps,
            trajectory: self.trajectory,
            collision_points: self.tallies.collision_points,
            goal_image: self.goal_image,
            frames: self.frames,
        })
    }
}

/// The scored result of an ended episode: success, SPL and SoftSPL on the
/// geodesic distances, the STOP timing and the failure class from the log.
fn score(ep: &EpisodeStepper<'_>, agent: &dyn Agent, last: Pose2) -> EpisodeResult {
    let (start, goal, end) = (ep.start, ep.goal, ep.end);
    let t = &ep.tallies;
    let geodesic = |p: [f64; 2]| {
        shortest_path(ep.grid, p, goal.xy())
            .map(|g| g.length)
            .unwrap_or_else(|_| (p[0] - goal.x).hypot(p[1] - goal.y))
    };
    let shortest = geodesic(start.xy());
    let in_goal = ep.in_goal(&last);
    let success =
        in_goal && t.collisions == 0 && matches!(end, EndReason::Success | EndReason::Stop);
    let stop = match end {
        EndReason::Stop if in_goal => StopTiming::InGoal,
        EndReason::Stop if t.been_in_goal => StopTiming::Late,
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
                blocked_steps: t.blocked_steps,
            },
            &ep.steps,
            &ep.scene.task,
        )
    });
    EpisodeResult {
        scene: ep.scene.name.clone(),
        episode: ep.episode.id.clone(),
        tier: ep.episode.tier,
        seed: ep.seed,
        agent: agent.name(),
        privileged: ep.privileged,
        executor: ep.settings.executor,
        success,
        spl: spl(success, shortest, t.path_length),
        soft_spl: soft_spl(shortest, geodesic(last.xy()), shortest, t.path_length),
        collisions: t.collisions,
        steps: ep.steps.len() as u32,
        path_length: t.path_length,
        geodesic_distance: shortest,
        final_distance: last.distance(&goal),
        final_heading_error_deg: last.heading_error(&goal).to_degrees(),
        blocked_steps: t.blocked_steps,
        end_reason: end,
        failure,
        stop,
        measures: ep.measures.iter().map(|m| (m.name(), m.value())).collect(),
        wall_time_s: ep.t0.elapsed().as_secs_f64(),
        render_s: ep.render_s,
        agent_s: ep.agent_s,
        physics_s: ep.physics_s,
    }
}
