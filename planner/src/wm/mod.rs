//! The latent world model (paper sections 3.2-3.3): predictors over frozen
//! patch features, the training losses, recipes and the trainer.

pub mod act_negatives;
pub mod adaln_vit;
pub mod build;
pub mod config;
pub mod diagnostics;
pub mod dinowm;
pub mod fast_adaln;
pub mod losses;
pub mod packed_linear;
pub mod perturb;
pub mod recipe;
pub mod trainer;

use candle_core::{Result, Tensor};

pub use act_negatives::ActNegatives;
pub use adaln_vit::{AdaLnPredictor, KvCache};
pub use config::{PredictorConfig, PredictorKind};
pub use dinowm::DinoWmPredictor;

/// A next-frame predictor over patch features.
pub trait Predictor: Send + Sync {
    /// Teacher-forced step: from context features `[B, C, N, D]` and the
    /// action after each context frame `[B, C, 4]`, the prediction of the
    /// frame after each context frame `[B, C, N, D]` (position `c` sees
    /// frames `0..=c` only).
    fn forward(&self, feats: &Tensor, actions: &Tensor) -> Result<Tensor>;

    /// Context length C.
    fn context(&self) -> usize;

    /// The packed planning rollout on CPU buffers, when this predictor has
    /// one (`fast_adaln::PackedAdaLn`); planning then uses it.
    fn packed(&self) -> Option<&fast_adaln::FastAdaLn> {
        None
    }

    /// The next frame after the last context frame, `[B, N, D]`.
    fn step(&self, feats: &Tensor, actions: &Tensor) -> Result<Tensor> {
        let c = feats.dim(1)?;
        self.forward(feats, actions)?
            .narrow(1, c - 1, 1)?
            .squeeze(1)
    }

    /// The H-step rollout (paper eq. 2): each prediction is appended to the
    /// context buffer (the oldest frame leaves) before the next step.
    /// `context` is `[B, C, N, D]`, `past` the C - 1 actions between the
    /// context frames `[B, C - 1, 4]`, `plan` the H actions from the last
    /// context frame on `[B, H, 4]`. Returns the H predictions `[B, H, N, D]`.
    fn rollout(&self, context: &Tensor, past: &Tensor, plan: &Tensor) -> Result<Tensor> {
        let c = context.dim(1)?;
        let h = plan.dim(1)?;
        let mut frames = context.clone();
        let mut acts = Tensor::cat(&[past, &plan.narrow(1, 0, 1)?], 1)?;
        let mut out = Vec::with_capacity(h);
        for k in 0..h {
            let next = self.step(&frames, &acts)?.unsqueeze(1)?;
            if k + 1 < h {
                let a = plan.narrow(1, k + 1, 1)?;
                (frames, acts) = if c == 1 {
                    (next.clone(), a)
                } else {
                    (
                        Tensor::cat(&[&frames.narrow(1, 1, c - 1)?, &next], 1)?,
                        Tensor::cat(&[&acts.narrow(1, 1, c - 1)?, &a], 1)?,
                    )
                };
            }
            out.push(next);
        }
        Tensor::cat(&out, 1)
    }

    /// The rollout of `B` plans `[B, H, 4]` from one shared context
    /// (`context [1, C, N, D]`, `past [1, C - 1, 4]`), as CEM evaluates its
    /// candidates: equal to `rollout` on the context repeated B times, but a
    /// predictor may compute the shared part once.
    fn rollout_shared(&self, context: &Tensor, past: &Tensor, plan: &Tensor) -> Result<Tensor> {
        let b = plan.dim(0)?;
        self.rollout(&repeat_batch(context, b)?, &repeat_batch(past, b)?, plan)
    }
}

/// A batch-1 tensor `[1, ...]` repeated to `[b, ...]` (contiguous).
pub fn repeat_batch(t: &Tensor, b: usize) -> Result<Tensor> {
    let mut dims = t.dims().to_vec();
    dims[0] = b;
    t.broadcast_as(dims)?.contiguous()
}
