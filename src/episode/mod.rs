//! One closed-loop episode: its settings, its per-step log and its scored result.

mod failure;
mod measures;
mod runner;

pub use failure::{classify, EpisodeEnd, FailureClass, StopTiming};
pub use measures::{Measure, MeasureStart, StepOutcome, Tallies};
pub use runner::{
    run_episode, run_lockstep, EpisodeRun, EpisodeSettings, EpisodeStepper, LockstepLane,
};

use serde::{Deserialize, Serialize};

/// Why an episode ended (DESIGN.md "Episodes and scoring").
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EndReason {
    /// The robot reached the success region.
    Success,
    /// The agent said STOP.
    Stop,
    /// The robot touched an obstacle and the task ends on collision.
    Collision,
    /// The step limit ran out.
    StepLimit,
}

impl EndReason {
    /// snake_case name.
    pub fn as_str(self) -> &'static str {
        match self {
            EndReason::Success => "success",
            EndReason::Stop => "stop",
            EndReason::Collision => "collision",
            EndReason::StepLimit => "step_limit",
        }
    }
}

/// One scored episode: one line of `results.jsonl`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpisodeResult {
    /// Scene name.
    pub scene: String,
    /// Episode id.
    pub episode: String,
    /// Tier.
    pub tier: wmnav_scenes::Tier,
    /// Suite seed this run used.
    pub seed: u64,
    /// Agent name as it reports itself.
    pub agent: String,
    /// Whether the agent read privileged state.
    pub privileged: bool,
    /// Executor.
    pub executor: crate::executor::ExecutorKind,
    /// Success: in the goal region, no collision, within the step limit.
    pub success: bool,
    /// SPL.
    pub spl: f64,
    /// SoftSPL.
    pub soft_spl: f64,
    /// Steps with a collision.
    pub collisions: u32,
    /// Steps taken.
    pub steps: u32,
    /// Distance driven, m.
    pub path_length: f64,
    /// Geodesic start-goal distance, m.
    pub geodesic_distance: f64,
    /// Final distance to the goal position, m.
    pub final_distance: f64,
    /// Final heading error, degrees.
    pub final_heading_error_deg: f64,
    /// Steps where the guarded executor refused every fallback.
    pub blocked_steps: u32,
    /// Why it ended.
    pub end_reason: EndReason,
    /// Why it failed, from the step log (None for a success).
    #[serde(default)]
    pub failure: Option<FailureClass>,
    /// When the agent said STOP, against the goal region.
    #[serde(default)]
    pub stop: StopTiming,
    /// The values of the user measures the episode ran with, by name
    /// (`episode::Measure`); absent when there were none.
    #[serde(default, skip_serializing_if = "std::collections::BTreeMap::is_empty")]
    pub measures: std::collections::BTreeMap<String, f64>,
    /// Wall time of the episode, s (not part of the deterministic result).
    pub wall_time_s: f64,
    /// Time spent rendering, s.
    pub render_s: f64,
    /// Time spent in the agent, s.
    pub agent_s: f64,
    /// Time spent in physics and the executor, s.
    pub physics_s: f64,
}

impl EpisodeResult {
    /// The identity of the run within a suite: scene, episode, seed.
    pub fn key(&self) -> (String, String, u64) {
        (self.scene.clone(), self.episode.clone(), self.seed)
    }

    /// A copy with the timing fields zeroed, for comparing runs.
    pub fn without_timing(&self) -> Self {
        EpisodeResult {
            wall_time_s: 0.0,
            render_s: 0.0,
            agent_s: 0.0,
            physics_s: 0.0,
            ..self.clone()
        }
    }
}

/// One step of an episode, for the per-step log.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StepRecord {
    /// Step index.
    pub step: u32,
    /// Pose before the step (x, y, yaw rad).
    pub pose: [f64; 3],
    /// First action of the plan as (dx, dy, sin, cos), or None on STOP.
    pub action: Option<[f64; 4]>,
    /// Plan length.
    pub plan_len: usize,
    /// Command held (v, omega).
    pub command: [f64; 2],
    /// Fraction of the waypoint the executor ran.
    pub fraction: f64,
    /// Guarded executor refused the waypoint.
    pub blocked: bool,
    /// The body touched something during the step.
    pub collided: bool,
    /// What it touched.
    pub touched: Vec<String>,
    /// Distance to the goal after the step, m.
    pub distance_to_goal: f64,
}
