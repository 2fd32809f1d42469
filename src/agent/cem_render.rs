//! The `cem-render` agent, for diagnosis only: CEM exactly as the `wm`
//! agent runs it, but each candidate is scored by dead-reckoning it from the
//! true pose (perfect dynamics), **rendering** the view where it ends and
//! encoding that view with a real image encoder: `1 - cos(pool(enc(end)),
//! pool(enc(goal image)))`, the `wm` agent's planning cost (paper section
//! 3.4, eq. 7). It is the `wm` agent with a perfect predictor and the image
//! encoder it names, so it separates what an encoder's cost can reach from
//! what a learned predictor loses: `cem-dynamics` is the same with the
//! privileged `pose` features instead of an encoder. Privileged (reads the
//! true pose and the scene, to render the candidates' end views).
//!
//! Every candidate costs one render and one encoder pass, so it is slow with
//! the paper's search (128 samples x 6 iterations = 768 views a step); the
//! docs run it with a smaller search and `cem-dynamics` with the same one as
//! its control.

use std::path::PathBuf;

use candle_core::Device;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use wmnav_planner::cost_head::CostHead;
use wmnav_planner::encoder::{load_encoder, Encoder};
use wmnav_planner::se2::dead_reckon;
use wmnav_planner::{Action, Cem, CemConfig, UnicyclePrior, Waypoint};
use wmnav_renderer::{CameraConfig, Renderer, RgbImage};
use wmnav_scenes::Pose2;
use wmnav_scenes::Scene;

use super::{Agent, Decision, EpisodeStart, Observation};

/// Settings of the `cem-render` agent.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CemRenderConfig {
    /// CEM settings (defaults: the paper's, as for `wm`).
    pub cem: CemConfig,
    /// The image encoder by name (`pixels`, `random-vit`, `tiny-dino`,
    /// `reach-vit`, `dinov2-vits14`).
    pub encoder: String,
    /// Its weights file, where it has one (default: the encoder's own default).
    pub encoder_weights: Option<PathBuf>,
    /// A learned metric on the 2 x 2 cells of the encoder's tokens
    /// (`wmnav_planner::cost_head`) the cost reads instead of the pooled
    /// cosine, as the `wm` agent's `cost_head` setting does for predictions
    /// (`false`: none, as there).
    #[serde(deserialize_with = "super::wm::path_or_false")]
    pub cost_head: Option<PathBuf>,
}

impl Default for CemRenderConfig {
    fn default() -> Self {
        CemRenderConfig {
            cem: CemConfig::default(),
            encoder: "tiny-dino".to_string(),
            encoder_weights: None,
            cost_head: None,
        }
    }
}

/// Why the agent cannot be built.
#[derive(Debug, thiserror::Error)]
pub enum CemRenderError {
    /// Bad CEM counts.
    #[error(transparent)]
    Cem(#[from] wmnav_planner::cem::CemConfigError),
    /// The cost head does not load or does not fit the encoder.
    #[error(transparent)]
    CostHead(#[from] wmnav_planner::cost_head::CostHeadError),
    /// The encoder cannot be built.
    #[error("encoder {name:?}: {source}")]
    Encoder {
        /// The encoder name.
        name: String,
        /// Why.
        source: Box<wmnav_planner::encoder::EncoderError>,
    },
}

/// Pooled, unit-norm features of images (the planning cost's `pool`).
pub fn pooled_unit_features(
    encoder: &dyn Encoder,
    images: &[RgbImage],
) -> Result<Vec<Vec<f64>>, String> {
    let refs: Vec<&RgbImage> = images.iter().collect();
    let Some((v, _, [b, n, d])) = super::encode_frames(encoder, &refs)? else {
        return Ok(Vec::new());
    };
    Ok((0..b)
        .map(|i| {
            let mut m = vec![0.0f64; d];
            for t in 0..n {
                for (k, x) in m.iter_mut().enumerate() {
                    *x += f64::from(v[(i * n + t) * d + k]);
                }
            }
            let norm = m.iter().map(|x| x * x).sum::<f64>().sqrt() + 1e-8;
            m.iter_mut().for_each(|x| *x /= norm);
            m
        })
        .collect())
}

/// The unit vectors the cost compares: pooled (the paper's) or, with a
/// cost head, `W x / |W x|` of the tokens pooled to 2 x 2 cells.
fn unit_features(
    encoder: &dyn Encoder,
    head: Option<&CostHead>,
    images: &[RgbImage],
) -> Result<Vec<Vec<f64>>, String> {
    let Some(head) = head else {
        return pooled_unit_features(encoder, images);
    };
    let refs: Vec<&RgbImage> = images.iter().collect();
    let Some((v, grid, [_, n, d])) = super::encode_frames(encoder, &refs)? else {
        return Ok(Vec::new());
    };
    Ok(v.chunks(n * d)
        .map(|f| {
            let cells = crate::model_inputs::pool_grid(f, grid, d, (2, 2));
            head.embed(&cells).into_iter().map(f64::from).collect()
        })
        .collect())
}

/// The world pose of the view at `w`, a waypoint in the body frame of the
/// pose `here` (x, y, yaw): where a candidate's rendered view is taken.
pub fn view_pose(here: [f64; 3], w: &Waypoint) -> Pose2 {
    let (sn, cs) = here[2].sin_cos();
    Pose2::unwrapped(
        here[0] + cs * w.x - sn * w.y,
        here[1] + sn * w.x + cs * w.y,
        here[2] + w.theta,
    )
}

/// CEM on the true dynamics with a rendered-and-encoded cost.
pub struct CemRenderAgent {
    cem: Cem,
    encoder: Box<dyn Encoder>,
    head: Option<CostHead>,
    name: String,
    rng: ChaCha8Rng,
    renderer: Option<Renderer>,
    uploaded: Option<String>,
    camera: CameraConfig,
    goal: Option<Vec<f64>>,
    error_reported: bool,
}

impl CemRenderAgent {
    /// The agent; bad CEM counts or an encoder that cannot be built are errors.
    pub fn new(config: CemRenderConfig) -> Result<Self, CemRenderError> {
        let encoder = load_encoder(
            &config.encoder,
            config.encoder_weights.as_deref(),
            &Device::Cpu,
        )
        .map_err(|source| CemRenderError::Encoder {
            name: config.encoder.clone(),
            source: Box::new(source),
        })?;
        let head = match &config.cost_head {
            Some(f) => Some(CostHead::load(f, 4, encoder.dim())?),
            None => None,
        };
        Ok(CemRenderAgent {
            cem: Cem::new(config.cem)?,
            encoder,
            head,
            name: config.encoder,
            rng: UnicyclePrior::rng(0),
            renderer: None,
            uploaded: None,
            camera: CameraConfig::default(),
            goal: None,
            error_reported: false,
        })
    }

    fn upload(&mut self, scene: &Scene) -> Result<(), String> {
        let key = format!("{}:{}", scene.name, scene.episodes.len());
        if self.uploaded.as_deref() == Some(key.as_str()) {
            return Ok(());
        }
        if self.renderer.is_none() {
            let r = Renderer::new(wmnav_renderer::RendererConfig::batch_invariant())
                .map_err(|e| e.to_string())?;
            self.renderer = Some(r);
        }
        self.renderer
            .as_mut()
            .expect("created above")
            .upload_scene(scene);
        self.uploaded = Some(key);
        Ok(())
    }

    fn plan(&mut self, obs: &Observation<'_>) -> Result<Vec<Action>, String> {
        let s = obs
            .state
            .ok_or("the cem-render agent is privileged: it needs the true state")?;
        if self.goal.is_none() {
            let g = unit_features(
                self.encoder.as_ref(),
                self.head.as_ref(),
                std::slice::from_ref(obs.goal),
            )?;
            self.goal = g.into_iter().next();
        }
        let CemRenderAgent {
            cem,
            encoder,
            head,
            rng,
            renderer,
            camera,
            goal,
            ..
        } = self;
        let goal = goal.as_ref().ok_or("no goal features")?;
        let renderer = renderer.as_mut().ok_or("no scene uploaded")?;
        let here = [s.pose.x, s.pose.y, s.pose.yaw];
        let plan = cem.plan(rng, |plans: &[Vec<Action>]| {
            let views: Vec<Pose2> = plans
                .iter()
                .map(|p| view_pose(here, dead_reckon(p).last().expect("non-empty plan")))
                .collect();
            let images = renderer
                .render_views(&views, camera)
                .map_err(|e| e.to_string())?;
            let feats = unit_features(encoder.as_ref(), head.as_ref(), &images)?;
            Ok::<_, String>(
                feats
                    .iter()
                    .map(|e| 1.0 - e.iter().zip(goal).map(|(a, b)| a * b).sum::<f64>())
                    .collect(),
            )
        })?;
        Ok(plan.actions)
    }
}

impl Agent for CemRenderAgent {
    fn name(&self) -> String {
        format!(
            "cem-render {} (privileged: true pose, perfect dynamics, rendered candidates)",
            self.name
        )
    }
    fn privileged(&self) -> bool {
        true
    }
    fn reset(&mut self, start: &EpisodeStart<'_>) {
        self.rng = UnicyclePrior::rng(start.seed);
        self.cem.reset();
        self.goal = None;
        self.camera = start.camera;
        if let Some(scene) = start.scene {
            if let Err(e) = self.upload(scene) {
                log::error!("cem-render: cannot render the scene: {e}");
            }
        }
    }
    fn act(&mut self, obs: &Observation<'_>) -> Decision {
        match self.plan(obs) {
            Ok(actions) => Decision::Plan(actions),
            Err(e) => {
                if !self.error_reported {
                    log::error!("cem-render: {e}; the agent stops");
                    self.error_reported = true;
                }
                Decision::Stop
            }
        }
    }
}
