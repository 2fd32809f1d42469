//! Planning with a trained world model (paper section 3.4): a predictor
//! loaded from a run folder for inference, and CEM over its latent rollouts
//! with the cosine cost against the goal's features. No pixels are decoded.

use std::path::{Path, PathBuf};

use candle_core::{DType, Device, Tensor};
use candle_nn::VarBuilder;
use rand_chacha::ChaCha8Rng;

use crate::cem::{Cem, CemConfig, CemConfigError, CemPlan};
use crate::se2::Action;
use crate::wm::losses::planning_cost;
use crate::wm::trainer::TrainerState;
use crate::wm::{AdaLnPredictor, DinoWmPredictor, Predictor, PredictorConfig, PredictorKind};

/// Why a model folder cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    /// Neither the folder nor its `checkpoint/` holds a model.
    #[error("{}: no world model here (expected trainer.json and weights.safetensors, or a run folder with checkpoint/); train one with `wmnav train`", .0.display())]
    Missing(PathBuf),
    /// `trainer.json` does not parse.
    #[error("{}: {message}", file.display())]
    Config {
        /// The file.
        file: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// The weights do not fit the configuration.
    #[error("{}: the weights do not match trainer.json: {message}", file.display())]
    Weights {
        /// The file.
        file: PathBuf,
        /// What candle said.
        message: String,
    },
    /// A bad CEM configuration.
    #[error(transparent)]
    Cem(#[from] CemConfigError),
}

/// A trained predictor for inference (weights as plain tensors: no gradient bookkeeping).
pub struct WorldModel {
    /// The predictor.
    pub predictor: Box<dyn Predictor>,
    /// What the run says about itself (recipe, preset, encoder, shape).
    pub state: TrainerState,
    /// The folder it was read from.
    pub dir: PathBuf,
}

impl WorldModel {
    /// Reads `dir/trainer.json` and `dir/weights.safetensors`, or the same
    /// under `dir/checkpoint/` (a `wmnav train` run folder).
    pub fn load(dir: &Path, device: &Device) -> Result<Self, ModelError> {
        let dir = model_dir(dir).ok_or_else(|| ModelError::Missing(dir.to_path_buf()))?;
        let file = dir.join("trainer.json");
        let text = std::fs::read_to_string(&file).map_err(|e| ModelError::Config {
            file: file.clone(),
            message: e.to_string(),
        })?;
        let state: TrainerState = serde_json::from_str(&text).map_err(|e| ModelError::Config {
            file: file.clone(),
            message: format!("not a wmnav trainer state: {e}"),
        })?;
        let wfile = dir.join("weights.safetensors");
        let werr = |e: candle_core::Error| ModelError::Weights {
            file: wfile.clone(),
            message: e.to_string(),
        };
        let tensors = candle_core::safetensors::load(&wfile, device).map_err(werr)?;
        let vb = VarBuilder::from_tensors(tensors, DType::F32, device);
        let predictor = build_for_inference(state.config, vb).map_err(werr)?;
        Ok(WorldModel {
            predictor,
            state,
            dir,
        })
    }

    /// The predictor's shape.
    pub fn config(&self) -> &PredictorConfig {
        &self.state.config
    }
}

/// Where a model's `trainer.json` lives: `dir` itself or, for a `wmnav
/// train` run folder, `dir/checkpoint`; None when neither holds one.
pub fn model_dir(dir: &Path) -> Option<PathBuf> {
    [dir.to_path_buf(), dir.join("checkpoint")]
        .into_iter()
        .find(|d| d.join("trainer.json").exists())
}

/// A model's short name: its folder's name (None for paths like `..`).
pub fn model_name(dir: &Path) -> Option<String> {
    dir.file_name().map(|n| n.to_string_lossy().into_owned())
}

/// A predictor of `cfg`'s kind from `vb`.
pub fn build(cfg: PredictorConfig, vb: VarBuilder) -> candle_core::Result<Box<dyn Predictor>> {
    Ok(match cfg.kind {
        PredictorKind::AdaLn => Box::new(AdaLnPredictor::new(cfg, vb)?),
        PredictorKind::DinoWm => Box::new(DinoWmPredictor::new(cfg, vb)?),
    })
}

/// A predictor for planning: the AdaLN predictor with its fused inference kernels.
pub fn build_for_inference(
    cfg: PredictorConfig,
    vb: VarBuilder,
) -> candle_core::Result<Box<dyn Predictor>> {
    Ok(match cfg.kind {
        PredictorKind::AdaLn => Box::new(AdaLnPredictor::new(cfg, vb)?.with_fused_kernels(true)),
        PredictorKind::DinoWm => Box::new(DinoWmPredictor::new(cfg, vb)?),
    })
}

/// Action sequences as a tensor `[B, H, 4]`.
pub fn actions_tensor(plans: &[Vec<Action>], device: &Device) -> candle_core::Result<Tensor> {
    let h = plans.first().map_or(0, Vec::len);
    let v: Vec<f32> = plans
        .iter()
        .flat_map(|p| p.iter().flat_map(|a| a.to_array().map(|x| x as f32)))
        .collect();
    Tensor::from_vec(v, (plans.len(), h, 4), device)
}

/// The planning cost of each plan: `1 - cos(pool(final prediction), pool(goal))`
/// for `plans` rolled out from one context (`context [1, C, N, D]`,
/// `past [1, C - 1, 4]`) against `goal [N, D]`; all plans in one batch.
pub fn plan_costs(
    model: &dyn Predictor,
    context: &Tensor,
    past: &Tensor,
    goal: &Tensor,
    plans: &[Vec<Action>],
) -> candle_core::Result<Vec<f64>> {
    let plan = actions_tensor(plans, context.device())?;
    let h = plan.dim(1)?;
    let pred = model.rollout_shared(context, past, &plan)?;
    let last = pred.narrow(1, h - 1, 1)?.squeeze(1)?;
    let goal = goal.unsqueeze(0)?.broadcast_as(last.dims())?;
    Ok(planning_cost(&last, &goal)?
        .to_vec1::<f32>()?
        .into_iter()
        .map(f64::from)
        .collect())
}

/// CEM over a world model's rollouts.
pub struct LatentPlanner {
    cem: Cem,
}

impl LatentPlanner {
    /// A planner with these CEM settings.
    pub fn new(config: CemConfig) -> Result<Self, CemConfigError> {
        Ok(LatentPlanner {
            cem: Cem::new(config)?,
        })
    }

    /// The CEM settings.
    pub fn config(&self) -> &CemConfig {
        self.cem.config()
    }

    /// Forgets the warm start (a new episode).
    pub fn reset(&mut self) {
        self.cem.reset();
    }

    /// A plan from the context (`context [1, C, N, D]`, `past [1, C - 1, 4]`) to `goal [N, D]`.
    pub fn plan(
        &mut self,
        model: &dyn Predictor,
        rng: &mut ChaCha8Rng,
        context: &Tensor,
        past: &Tensor,
        goal: &Tensor,
    ) -> candle_core::Result<CemPlan> {
        self.cem
            .plan(rng, |plans| plan_costs(model, context, past, goal, plans))
    }
}
