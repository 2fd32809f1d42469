//! The world-model agent (paper section 3.4): encodes each frame with the
//! model's frozen encoder, keeps the last C frames and the actions it issued
//! as context, plans with CEM over latent rollouts against the goal image's
//! features every step (receding horizon; or every `execute_steps` steps,
//! carrying out that many actions of each plan), and hands the plan to the
//! executor, which carries out its first action. It says STOP when the
//! current frame's cost to the goal falls below the model's calibrated threshold (`stop.json`, see
//! `stop_calibration`) or the suite's `stop_cost`.
//!
//! Before C frames have been seen, the context repeats the first frame with
//! idle actions between the copies (the robot stood still before the
//! episode; training pads its windows at the start of a trajectory the
//! same way). The actions in the context are the displacements the robot's
//! odometry measured over each step (seeded noise, as on a real robot),
//! as the recorder stores them, not the commands: the guarded executor
//! scales or blocks commands and the acceleration limits shorten them.
//! Without odometry (a caller that gives none) the commanded action stands in.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, OnceLock};

use candle_core::{Device, Tensor};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use wmnav_planner::cost_head::CostHead;
use wmnav_planner::encoder::{load_encoder, Encoder, PoseEncoder, POSE_DIM, POSE_GRID};
use wmnav_planner::error_cost::ErrorCost;
use wmnav_planner::latent_planner::{model_name, plan_lockstep, PlanJob};
use wmnav_planner::{
    Action, CemConfig, CemPlan, GoalCost, LatentPlanner, UnicyclePrior, WorldModel,
};
use wmnav_renderer::RgbImage;

use super::{Agent, Decision, EpisodeStart, Observation};
use crate::model_inputs::model_features;
use crate::stop_calibration::{frame_goal_costs, StopCalibration};

/// Settings of the `wm` agent.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WmConfig {
    /// A `wmnav train` run folder, or a folder with trainer.json and weights.safetensors.
    pub model: PathBuf,
    /// CEM settings (defaults: the paper's).
    #[serde(default)]
    pub cem: CemConfig,
    /// Whether the agent may say STOP (the episode still ends when the
    /// robot reaches the goal region, unless the task says otherwise).
    #[serde(default = "default_stop")]
    pub stop: bool,
    /// STOP when the current frame's cost to the goal is below this; None:
    /// the threshold calibrated with the model (`stop.json`), or never
    /// when the model has none.
    #[serde(default)]
    pub stop_cost: Option<f64>,
    /// The encoder's weights file, for models trained on `tiny-dino` or
    /// `dinov2-vits14` features (default: where `load_encoder` looks).
    #[serde(default)]
    pub encoder_weights: Option<PathBuf>,
    /// Which predictions of a plan the cost reads: `final` (the paper's,
    /// section 3.4) or `mean` (the mean over the horizon).
    #[serde(default)]
    pub goal_cost: GoalCost,
    /// How many actions of a plan the robot carries out before the agent
    /// plans again: 1 (default) is the receding horizon of section 3.4 ("the
    /// best action from the final iteration is executed"); more commits to
    /// the plan as the paper's robot does (appendix "Real-World Robot
    /// Platform and Deployment Details": the plan becomes a waypoint that the
    /// navigation stack drives to before replanning). At most the CEM
    /// horizon. STOP is still checked on every frame.
    #[serde(default = "default_execute_steps")]
    pub execute_steps: usize,
    /// A learned linear metric the planning cost reads instead of the
    /// paper's pooled cosine (`wmnav_planner::cost_head`, made by
    /// `examples/cost_head.rs` or `examples/error_whitening.rs`); STOP
    /// keeps the pooled cost its threshold was calibrated on. None (or
    /// `false` in a settings table, to turn off a model's planner.toml
    /// head): the paper's cost.
    #[serde(default, deserialize_with = "path_or_false")]
    pub cost_head: Option<PathBuf>,
    /// The planning cost scores each prediction's change from the last
    /// context frame stretched by this factor (`z + s (x - z)`;
    /// `wmnav_planner::latent_planner::PlanRequest::change_scale`): a
    /// predictor trained on the squared error predicts a shorter change
    /// than any real one, and the model's own ratio of the two (the
    /// "change length" diagnostic of `wmnav offline-eval`) says by how
    /// much. 1 (default): the paper's cost, the prediction as it is.
    #[serde(default = "default_change_scale")]
    pub change_scale: f64,
    /// The model's own error priced on top of each candidate's cost
    /// (`wmnav_planner::error_cost`): per-step slopes on the plan's summed
    /// heading change (`turn`, per rad) and distance (`dist`, per m), as
    /// `wmnav calibrate-error` fits them on the training split.
    /// Empty (default): the paper's cost alone.
    #[serde(default)]
    pub error_cost: ErrorCost,
}

impl WmConfig {
    /// The settings a suite gets when it names only `model`: the paper's
    /// CEM and cost, STOP on, one action per plan, no cost head.
    pub fn new(model: impl Into<PathBuf>) -> Self {
        WmConfig {
            model: model.into(),
            cem: CemConfig::default(),
            stop: default_stop(),
            stop_cost: None,
            encoder_weights: None,
            goal_cost: GoalCost::default(),
            execute_steps: default_execute_steps(),
            cost_head: None,
            change_scale: default_change_scale(),
            error_cost: ErrorCost::default(),
        }
    }
}

/// A file path, or `false` for none (TOML has no null, and a suite or
/// `--set cost_head=false` must be able to turn off a planner.toml's file).
pub(crate) fn path_or_false<'de, D: serde::Deserializer<'de>>(
    d: D,
) -> Result<Option<PathBuf>, D::Error> {
    struct PathOrFalse;
    impl serde::de::Visitor<'_> for PathOrFalse {
        type Value = Option<PathBuf>;
        fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
            f.write_str("a cost head file's path, or false for the paper's cost")
        }
        fn visit_str<E: serde::de::Error>(self, v: &str) -> Result<Self::Value, E> {
            Ok(Some(PathBuf::from(v)))
        }
        fn visit_unit<E: serde::de::Error>(self) -> Result<Self::Value, E> {
            Ok(None)
        }
        fn visit_none<E: serde::de::Error>(self) -> Result<Self::Value, E> {
            Ok(None)
        }
        fn visit_bool<E: serde::de::Error>(self, v: bool) -> Result<Self::Value, E> {
            if v {
                Err(E::custom(
                    "cost_head = true names no file: give the head's path, or false for the paper's cost",
                ))
            } else {
                Ok(None)
            }
        }
    }
    d.deserialize_any(PathOrFalse)
}

fn default_change_scale() -> f64 {
    1.0
}

fn default_stop() -> bool {
    true
}

fn default_execute_steps() -> usize {
    1
}

/// A model and its encoder, loaded once per process and shared by every
/// episode and worker that names the same folder.
pub struct LoadedModel {
    /// The world model.
    pub model: WorldModel,
    /// Its frozen encoder.
    pub encoder: FrameEncoder,
    /// Its STOP calibration, if the folder has one.
    pub stop: Option<StopCalibration>,
}

/// Where the agent's features come from.
pub enum FrameEncoder {
    /// An image encoder (every non-privileged model).
    Image(Box<dyn Encoder>),
    /// The privileged `pose` encoder: features of the true pose, so the
    /// agent is privileged (reads the true state) and reports mark it.
    Pose(PoseEncoder),
}

impl FrameEncoder {
    fn fingerprint(&self) -> String {
        match self {
            FrameEncoder::Image(e) => e.fingerprint(),
            FrameEncoder::Pose(p) => p.fingerprint(),
        }
    }
    fn dim(&self) -> usize {
        match self {
            FrameEncoder::Image(e) => e.dim(),
            FrameEncoder::Pose(_) => POSE_DIM,
        }
    }
}

/// Why the agent cannot be built.
#[derive(Debug, thiserror::Error)]
pub enum WmAgentError {
    /// Model folder problems.
    #[error(transparent)]
    Model(#[from] Box<wmnav_planner::ModelError>),
    /// Encoder problems.
    #[error("{model}: its encoder {encoder:?} cannot be built: {source}")]
    Encoder {
        /// The model folder.
        model: String,
        /// The encoder name.
        encoder: String,
        /// Why.
        source: Box<wmnav_planner::encoder::EncoderError>,
    },
    /// The encoder's weights are not those the model was trained on.
    #[error(
        "{model}: trained on features of {encoder} weights {trained}, but the {encoder} found now is {now}; \
         pass the weights it was trained with (`encoder_weights` in the suite's [agent.settings], or WMNAV_TINY_DINO_WEIGHTS) or retrain the model on a fresh `wmnav encode`"
    )]
    StaleEncoder {
        /// The model folder.
        model: String,
        /// The encoder name.
        encoder: String,
        /// Fingerprint at training time.
        trained: String,
        /// Fingerprint of the encoder loaded now.
        now: String,
    },
    /// The folder's stop.json cannot be read.
    #[error("{0}")]
    Stop(String),
    /// The cost head does not load or does not fit the model.
    #[error(transparent)]
    CostHead(#[from] wmnav_planner::cost_head::CostHeadError),
    /// `execute_steps` is outside 1..=horizon.
    #[error("execute_steps = {steps}: use 1 (replan every step, the paper's) up to the CEM horizon {horizon}")]
    ExecuteSteps {
        /// The setting.
        steps: usize,
        /// The CEM horizon.
        horizon: usize,
    },
    /// The encoder's width does not match the model's.
    #[error(
        "{model}: the model predicts {want}-d features but its encoder {encoder:?} gives {got}-d"
    )]
    Width {
        /// The model folder.
        model: String,
        /// The encoder.
        encoder: String,
        /// Model width.
        want: usize,
        /// Encoder width.
        got: usize,
    },
}

type Cache = Mutex<HashMap<(PathBuf, Option<PathBuf>), Arc<LoadedModel>>>;

/// Loads (or returns the already loaded) model of `dir` with its encoder.
pub fn load_model(dir: &Path, weights: Option<&Path>) -> Result<Arc<LoadedModel>, WmAgentError> {
    static CACHE: OnceLock<Cache> = OnceLock::new();
    let key = (
        dir.canonicalize().unwrap_or_else(|_| dir.to_path_buf()),
        weights.map(Path::to_path_buf),
    );
    let cache = CACHE.get_or_init(Default::default);
    if let Some(m) = cache.lock().expect("model cache").get(&key) {
        return Ok(m.clone());
    }
    let device = Device::Cpu;
    let model = WorldModel::load(dir, &device).map_err(Box::new)?;
    let name = model.state.encoder.clone();
    let encoder = if name == "pose" {
        FrameEncoder::Pose(PoseEncoder::new())
    } else {
        FrameEncoder::Image(load_encoder(&name, weights, &device).map_err(|source| {
            WmAgentError::Encoder {
                model: dir.display().to_string(),
                encoder: name.clone(),
                source: Box::new(source),
            }
        })?)
    };
    if let Some(trained) = &model.state.encoder_fingerprint {
        if *trained != encoder.fingerprint() {
            return Err(WmAgentError::StaleEncoder {
                model: dir.display().to_string(),
                encoder: name,
                trained: trained.clone(),
                now: encoder.fingerprint(),
            });
        }
    }
    if encoder.dim() != model.config().feat_dim {
        return Err(WmAgentError::Width {
            model: dir.display().to_string(),
            encoder: name,
            want: model.config().feat_dim,
            got: encoder.dim(),
        });
    }
    let stop = crate::stop_calibration::load(dir, model.state.step)
        .map_err(|e| WmAgentError::Stop(e.to_string()))?;
    let loaded = Arc::new(LoadedModel {
        model,
        encoder,
        stop,
    });
    cache
        .lock()
        .expect("model cache")
        .insert(key, loaded.clone());
    Ok(loaded)
}

/// Encodes images with the model's encoder and pools them to its grid:
/// `[N, D]` per image, rounded to the feature cache's precision (f16) as
/// training saw them (`model_inputs`).
pub fn encode_pooled(m: &LoadedModel, images: &[&RgbImage]) -> candle_core::Result<Vec<Tensor>> {
    let FrameEncoder::Image(encoder) = &m.encoder else {
        candle_core::bail!("the pose encoder reads poses, not images");
    };
    let Some((values, from, [b, n, d])) =
        super::encode_frames(encoder.as_ref(), images).map_err(candle_core::Error::Msg)?
    else {
        return Ok(Vec::new());
    };
    let grid = m.model.config().grid;
    (0..b)
        .map(|i| {
            let pooled = model_features(&values[i * n * d..(i + 1) * n * d], from, d, grid);
            Tensor::from_vec(pooled, (grid.0 * grid.1, d), &Device::Cpu)
        })
        .collect()
}

/// The privileged `pose` features of poses, pooled to the model's grid as
/// `encode_pooled` pools image features.
pub fn encode_poses(m: &LoadedModel, poses: &[[f64; 3]]) -> candle_core::Result<Vec<Tensor>> {
    let FrameEncoder::Pose(p) = &m.encoder else {
        candle_core::bail!("an image encoder reads images, not poses");
    };
    let grid = m.model.config().grid;
    poses
        .iter()
        .map(|pose| {
            let pooled = model_features(&p.features(*pose), POSE_GRID, POSE_DIM, grid);
            Tensor::from_vec(pooled, (grid.0 * grid.1, POSE_DIM), &Device::Cpu)
        })
        .collect()
}

pub use crate::model_inputs::context_tensors;

/// A step prepared for planning, or already decided (STOP).
enum Prepared {
    Decided(Decision),
    Plan { context: Tensor, past: Tensor },
}

/// The rest of a plan being carried out and how many of its actions are
/// still to be carried out before the next search.
#[derive(Default)]
struct Pending {
    rest: Vec<Action>,
    left: usize,
}

/// The world-model agent.
pub struct WmAgent {
    config: WmConfig,
    loaded: Arc<LoadedModel>,
    planner: LatentPlanner,
    rng: ChaCha8Rng,
    frames: Vec<Tensor>,
    actions: Vec<Action>,
    goal: Option<Tensor>,
    last_plan: Option<CemPlan>,
    /// The plan being carried out (`execute_steps` > 1).
    pending: Pending,
    error_reported: bool,
}

impl WmAgent {
    /// Loads the model (once per process) and builds the planner.
    pub fn new(config: WmConfig) -> Result<Self, WmAgentError> {
        if config.execute_steps == 0 || config.execute_steps > config.cem.horizon {
            return Err(WmAgentError::ExecuteSteps {
                steps: config.execute_steps,
                horizon: config.cem.horizon,
            });
        }
        let loaded = load_model(&config.model, config.encoder_weights.as_deref())?;
        let head = match &config.cost_head {
            Some(file) => {
                let cfg = loaded.model.config();
                Some(Arc::new(CostHead::load(file, cfg.tokens(), cfg.feat_dim)?))
            }
            None => None,
        };
        let planner = LatentPlanner::new(config.cem)
            .map_err(|e| Box::new(wmnav_planner::ModelError::from(e)))?
            .with_goal_cost(config.goal_cost)
            .with_cost_head(head)
            .with_change_scale(config.change_scale)
            .with_error_cost(config.error_cost.clone());
        Ok(WmAgent {
            config,
            loaded,
            planner,
            rng: UnicyclePrior::rng(0),
            frames: Vec::new(),
            actions: Vec::new(),
            goal: None,
            last_plan: None,
            pending: Pending::default(),
            error_reported: false,
        })
    }

    /// The plan of the last step (for pictures and diagnostics).
    pub fn last_plan(&self) -> Option<&CemPlan> {
        self.last_plan.as_ref()
    }

    fn decide(&mut self, obs: &Observation<'_>) -> candle_core::Result<Decision> {
        match self.prepare(obs)? {
            Prepared::Decided(d) => Ok(d),
            Prepared::Plan { context, past } => {
                let goal = self.goal.as_ref().expect("goal encoded");
                let plan = self.planner.plan(
                    self.loaded.model.predictor.as_ref(),
                    &mut self.rng,
                    &context,
                    &past,
                    goal,
                )?;
                Ok(self.commit(plan))
            }
        }
    }

    /// Everything of a step before the plan: encode the frame (and the goal
    /// at the first step), update the context, check STOP.
    fn prepare(&mut self, obs: &Observation<'_>) -> candle_core::Result<Prepared> {
        let c = self.loaded.model.config().context;
        // What the previous step actually did, as the training data records it.
        if let (Some(last), Some(odo)) = (self.actions.last_mut(), obs.odometry) {
            *last = odo;
        }
        let encode = |goal: bool| -> candle_core::Result<Vec<Tensor>> {
            match &self.loaded.encoder {
                FrameEncoder::Image(_) if goal => {
                    encode_pooled(&self.loaded, &[obs.goal, obs.frame])
                }
                FrameEncoder::Image(_) => encode_pooled(&self.loaded, &[obs.frame]),
                FrameEncoder::Pose(_) => {
                    let Some(s) = obs.state else {
                        candle_core::bail!(
                            "a pose-encoder model needs the true state (a privileged agent)"
                        );
                    };
                    let p = |q: wmnav_sim::Pose2| [q.x, q.y, q.yaw];
                    if goal {
                        encode_poses(&self.loaded, &[p(s.goal), p(s.pose)])
                    } else {
                        encode_poses(&self.loaded, &[p(s.pose)])
                    }
                }
            }
        };
        if self.goal.is_none() {
            let mut both = encode(true)?;
            self.frames.push(both.pop().expect("two frames"));
            self.goal = both.pop();
        } else {
            self.frames.extend(encode(false)?);
        }
        // Keep what the context needs.
        if self.frames.len() > c {
            let drop = self.frames.len() - c;
            self.frames.drain(..drop);
            self.actions.drain(..drop);
        }
        let goal = self.goal.as_ref().expect("goal encoded");
        if let Some(threshold) = self.stop_threshold() {
            let now = self.frames.last().expect("a frame").unsqueeze(0)?;
            let cost = frame_goal_costs(&now, &goal.unsqueeze(0)?)?[0];
            if cost < threshold {
                return Ok(Prepared::Decided(Decision::Stop));
            }
        }
        if self.pending.left > 0 {
            // Still carrying out the last plan: hand on its rest.
            let rest = self.pending.rest.clone();
            self.pending.rest.remove(0);
            self.pending.left -= 1;
            self.actions.push(rest[0]);
            return Ok(Prepared::Decided(Decision::Plan(rest)));
        }
        let (context, past) = context_tensors(&self.frames, &self.actions, c)?;
        Ok(Prepared::Plan { context, past })
    }

    /// Records the plan of this step and hands it on.
    fn commit(&mut self, plan: CemPlan) -> Decision {
        self.actions.push(plan.actions[0]);
        let actions = plan.actions.clone();
        let left = (self.config.execute_steps - 1).min(actions.len() - 1);
        self.pending = Pending {
            rest: actions[1..].to_vec(),
            left,
        };
        self.planner.skip(left);
        self.last_plan = Some(plan);
        Decision::Plan(actions)
    }

    fn failed(&mut self, e: candle_core::Error) -> Decision {
        // Tensor errors here would be a bug, not bad input; end the episode visibly.
        if !self.error_reported {
            log::warn!("wm agent: planning failed, stopping the episode: {e}");
            self.error_reported = true;
        }
        Decision::Stop
    }

    /// Several `wm` agents of one model and horizon in lockstep: each
    /// prepares its step, then all plans come from one `plan_lockstep`
    /// (every candidate of every episode in one batched rollout per CEM
    /// iteration). Each agent's decision is the one it makes alone.
    fn decide_together(agents: &mut [&mut WmAgent], obs: &[Observation<'_>]) -> Vec<Decision> {
        let prepared: Vec<candle_core::Result<Prepared>> = agents
            .iter_mut()
            .zip(obs)
            .map(|(a, o)| a.prepare(o))
            .collect();
        let mut decisions: Vec<Option<Decision>> = vec![None; agents.len()];
        let mut inputs = Vec::new();
        for (i, p) in prepared.into_iter().enumerate() {
            match p {
                Ok(Prepared::Decided(d)) => decisions[i] = Some(d),
                Ok(Prepared::Plan { context, past }) => inputs.push((i, context, past)),
                Err(e) => decisions[i] = Some(agents[i].failed(e)),
            }
        }
        if !inputs.is_empty() {
            let model = agents[inputs[0].0].loaded.clone();
            let plans = {
                let mut jobs: Vec<PlanJob<'_>> = agents
                    .iter_mut()
                    .enumerate()
                    .filter(|(i, _)| inputs.iter().any(|(k, _, _)| k == i))
                    .zip(&inputs)
                    .map(|((_, a), (_, context, past))| {
                        let a: &mut WmAgent = a;
                        PlanJob {
                            planner: &mut a.planner,
                            rng: &mut a.rng,
                            context,
                            past,
                            goal: a.goal.as_ref().expect("goal encoded"),
                        }
                    })
                    .collect();
                plan_lockstep(model.model.predictor.as_ref(), &mut jobs)
            };
            match plans {
                Ok(plans) => {
                    for ((i, _, _), plan) in inputs.iter().zip(plans) {
                        decisions[*i] = Some(agents[*i].commit(plan));
                    }
                }
                Err(e) => {
                    for (i, _, _) in &inputs {
                        decisions[*i] =
                            Some(agents[*i].failed(candle_core::Error::Msg(e.to_string())));
                    }
                }
            }
        }
        decisions
            .into_iter()
            .map(|d| d.expect("every agent decided"))
            .collect()
    }

    /// The STOP threshold in force: the suite's `stop_cost`, else the
    /// model's calibration; none when STOP is off.
    pub fn stop_threshold(&self) -> Option<f64> {
        if !self.config.stop {
            return None;
        }
        self.config
            .stop_cost
            .or_else(|| self.loaded.stop.as_ref().and_then(|s| s.threshold))
    }
}

impl Agent for WmAgent {
    fn name(&self) -> String {
        let model = model_name(&self.config.model)
            .unwrap_or_else(|| self.config.model.display().to_string());
        if self.privileged() {
            format!("wm({model}, privileged pose)")
        } else {
            format!("wm({model})")
        }
    }
    fn privileged(&self) -> bool {
        matches!(self.loaded.encoder, FrameEncoder::Pose(_))
    }
    fn reset(&mut self, start: &EpisodeStart<'_>) {
        self.rng = UnicyclePrior::rng(start.seed);
        self.planner.reset();
        self.frames.clear();
        self.actions.clear();
        self.goal = None;
        self.last_plan = None;
        self.pending = Pending::default();
    }
    fn act(&mut self, obs: &Observation<'_>) -> Decision {
        match self.decide(obs) {
            Ok(d) => d,
            Err(e) => self.failed(e),
        }
    }

    fn act_batch(
        &mut self,
        peers: &mut [&mut dyn Agent],
        obs: &[Observation<'_>],
    ) -> Vec<Decision> {
        let model = Arc::clone(&self.loaded);
        let horizon = self.config.cem.horizon;
        let same: Option<Vec<&mut WmAgent>> = peers
            .iter_mut()
            .map(|p| {
                p.as_any_mut()
                    .and_then(|a| a.downcast_mut::<WmAgent>())
                    .filter(|w| Arc::ptr_eq(&w.loaded, &model) && w.config.cem.horizon == horizon)
            })
            .collect();
        match same {
            Some(rest) => {
                let mut all: Vec<&mut WmAgent> = std::iter::once(self).chain(rest).collect();
                WmAgent::decide_together(&mut all, obs)
            }
            None => super::act_each(self, peers, obs),
        }
    }

    fn as_any_mut(&mut self) -> Option<&mut dyn std::any::Any> {
        Some(self)
    }
}
