//! Building a predictor of a configuration's kind, for training or for
//! planning (the latter with the fused inference kernels and, on CPU, the
//! packed rollout).

use candle_nn::VarBuilder;

use super::fast_adaln::PackedAdaLn;
use super::{AdaLnPredictor, DinoWmPredictor, Predictor, PredictorConfig, PredictorKind};

/// A predictor of `cfg`'s kind from `vb`.
pub fn build(cfg: PredictorConfig, vb: VarBuilder) -> candle_core::Result<Box<dyn Predictor>> {
    Ok(match cfg.kind {
        PredictorKind::AdaLn => Box::new(AdaLnPredictor::new(cfg, vb)?),
        PredictorKind::DinoWm => Box::new(DinoWmPredictor::new(cfg, vb)?),
    })
}

/// How a loaded model computes its planning rollouts.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum InferencePath {
    /// The AdaLN predictor's packed rollout on CPU buffers (`wm::fast_adaln`)
    /// where it applies (AdaLN, CPU), candle's fused kernels elsewhere.
    Packed,
    /// Candle with its fused inference kernels only (the reference the
    /// packed rollout is tested and benchmarked against).
    Candle,
}

/// A predictor for planning: the AdaLN predictor with its fused inference
/// kernels and, on [`InferencePath::Packed`], its packed rollout.
pub fn build_for_inference(
    cfg: PredictorConfig,
    vb: VarBuilder,
    path: InferencePath,
) -> candle_core::Result<Box<dyn Predictor>> {
    Ok(match cfg.kind {
        PredictorKind::AdaLn => {
            let p = AdaLnPredictor::new(cfg, vb)?.with_fused_kernels(true);
            match path {
                InferencePath::Packed if p.device().is_cpu() => Box::new(PackedAdaLn::new(p)?),
                InferencePath::Packed => Box::new(p),
                InferencePath::Candle => Box::new(p),
            }
        }
        PredictorKind::DinoWm => Box::new(DinoWmPredictor::new(cfg, vb)?),
    })
}
