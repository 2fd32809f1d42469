//! The agent interface of the closed loop, and the built-in agents.
//!
//! Each step an agent sees the current RGB frame and the goal image and
//! returns a plan of body-frame SE(2) actions (DESIGN.md "Actions") or STOP.
//! Privileged agents may also read the true state and the scene; they say so
//! in their name (`oracle*`) and `privileged()`, and reports mark them.

mod cem_dynamics;
mod cem_render;
mod model_settings;
mod oracle;
mod random;
mod registry;
mod wm;

pub use cem_dynamics::{CemDynamicsAgent, CemDynamicsConfig};
pub use cem_render::{
    pooled_unit_features, view_pose, CemRenderAgent, CemRenderConfig, CemRenderError,
};
pub use model_settings::{
    model_planner_settings, with_model_settings, PlannerFileError, PLANNER_FILE, PLANNER_FORMAT,
};
pub use oracle::{OracleAgent, OracleConfig};
pub use random::{RandomAgent, RandomConfig};
pub use registry::{
    check_agent, make_agent, resolved_wm_config, wm_config, AgentSpec, SettingSyntax, UnknownAgent,
    AGENT_NAMES,
};
pub use wm::{
    context_tensors, encode_pooled, encode_poses, load_model, FrameEncoder, LoadedModel, WmAgent,
    WmAgentError, WmConfig,
};

use wmnav_planner::Action;
use wmnav_renderer::{CameraConfig, RgbImage};
use wmnav_scenes::{Episode, Scene};
use wmnav_sim::Pose2;

/// What an agent is told when an episode starts.
pub struct EpisodeStart<'a> {
    /// The episode.
    pub episode: &'a Episode,
    /// The scene; only given to privileged agents.
    pub scene: Option<&'a Scene>,
    /// The episode's seed (derived from the suite seed and the episode key).
    pub seed: u64,
    /// Seconds per step.
    pub step_dt: f64,
    /// The robot camera the frames and the goal image are rendered with.
    pub camera: CameraConfig,
}

/// The true state, only given to privileged agents.
#[derive(Clone, Copy, Debug)]
pub struct PrivilegedState {
    /// The robot's true pose.
    pub pose: Pose2,
    /// The goal pose.
    pub goal: Pose2,
}

/// What an agent sees at one step.
pub struct Observation<'a> {
    /// Step index from 0.
    pub step: u32,
    /// The current first-person frame.
    pub frame: &'a RgbImage,
    /// The goal image, rendered at the goal pose with the same camera.
    pub goal: &'a RgbImage,
    /// The true state, for privileged agents only.
    pub state: Option<PrivilegedState>,
    /// The body-frame displacement the robot's odometry measured over the
    /// previous step (seeded noise; not the true motion); None at step 0.
    pub odometry: Option<Action>,
}

/// An agent's answer.
#[derive(Clone, Debug, PartialEq)]
pub enum Decision {
    /// A plan of body-frame actions; the executor carries out the first (receding horizon).
    Plan(Vec<Action>),
    /// The agent believes it has arrived.
    Stop,
}

/// A navigation agent.
pub trait Agent: Send {
    /// Name shown in reports; privileged agents include what they read.
    fn name(&self) -> String;
    /// Whether the agent reads the true state and the scene.
    fn privileged(&self) -> bool {
        false
    }
    /// Whether the agent looks at the frames and the goal image. One that
    /// does not (the oracle, `random`, `cem-dynamics`) lets the runner skip
    /// rendering when no pictures are kept; it is then handed an empty
    /// (0 x 0) image, so its decisions must not depend on it.
    fn reads_frames(&self) -> bool {
        true
    }
    /// Called once before the first step of each episode.
    fn reset(&mut self, start: &EpisodeStart<'_>);
    /// One decision per step.
    fn act(&mut self, obs: &Observation<'_>) -> Decision;

    /// Decisions for several episodes in lockstep: `self` decides for
    /// `obs[0]` and `peers[i]` for `obs[i + 1]` (each agent runs its own
    /// episode). The default asks each in turn, so any agent works in a
    /// lockstep batch; an agent that can decide together overrides it (the
    /// `wm` agent plans every episode in one batched rollout). Each decision
    /// must be the one `act` would give alone.
    fn act_batch(
        &mut self,
        peers: &mut [&mut dyn Agent],
        obs: &[Observation<'_>],
    ) -> Vec<Decision> {
        act_each(self, peers, obs)
    }

    /// The agent as `Any`, so an overriding `act_batch` can recognise peers
    /// of its own type; None (the default) for agents that do not batch.
    fn as_any_mut(&mut self) -> Option<&mut dyn std::any::Any> {
        None
    }
}

/// An encoder's patch tokens of a batch of frames as f32 values `[B, N, D]`
/// row-major, the patch grid, and `[B, N, D]`.
pub type FrameTokens = (Vec<f32>, (usize, usize), [usize; 3]);

/// Encodes same-sized frames in one batch; None for no frames.
pub fn encode_frames(
    encoder: &dyn wmnav_planner::encoder::Encoder,
    images: &[&RgbImage],
) -> Result<Option<FrameTokens>, String> {
    let Some(first) = images.first() else {
        return Ok(None);
    };
    let data: Vec<u8> = images.iter().flat_map(|i| i.data.iter().copied()).collect();
    let batch = wmnav_planner::encoder::ImageBatch {
        width: first.width,
        height: first.height,
        data: &data,
    };
    let f = encoder.encode(&batch).map_err(|e| e.to_string())?;
    let (b, n, d) = f.tokens.dims3().map_err(|e| e.to_string())?;
    let values = f
        .tokens
        .flatten_all()
        .and_then(|t| t.to_vec1::<f32>())
        .map_err(|e| e.to_string())?;
    Ok(Some((values, f.grid, [b, n, d])))
}

/// `first` acts on `obs[0]`, each of `peers` on the next: the default
/// `Agent::act_batch`, also the fallback of agents that batch.
pub fn act_each<A: Agent + ?Sized>(
    first: &mut A,
    peers: &mut [&mut dyn Agent],
    obs: &[Observation<'_>],
) -> Vec<Decision> {
    assert_eq!(peers.len() + 1, obs.len(), "one observation per agent");
    let mut out = Vec::with_capacity(obs.len());
    out.push(first.act(&obs[0]));
    for (p, o) in peers.iter_mut().zip(&obs[1..]) {
        out.push(p.act(o));
    }
    out
}
