//! The ViT being fine-tuned, written with differentiable ops only (candle's
//! fused layer norm and softmax have no backward pass), over tensors named
//! as DINOv2's checkpoints (LayerScale included), so the trained weights
//! load as a `VitEncoder`. Its pooled output is exactly what the planner's
//! cost reads: the patch tokens after the final norm, layer-normalised over
//! D without affine parameters (`normalise_features`), averaged over the
//! patches.

use std::collections::HashMap;

use candle_core::{Result, Tensor};

use crate::encoder::{normalise_features, VitConfig};
use crate::nn::{layer_norm, position_resize_matrix, Named, VitBlock};

/// The network over one set of tensors.
pub struct ReachNet {
    cfg: VitConfig,
    cls: Tensor,
    pos: Tensor,
    patch_w: Tensor,
    patch_b: Tensor,
    blocks: Vec<VitBlock>,
    norm: (Tensor, Tensor),
    /// The linear map `VitEncoder` applies to the patch positions
    /// (`resize_positions` at the trained grid), as a matrix `[N, N]`.
    resize: Tensor,
}

impl ReachNet {
    /// The network of `cfg` over `w` (DINOv2 names, including `ls1.gamma`/`ls2.gamma`).
    pub fn new(cfg: VitConfig, w: &HashMap<String, Tensor>) -> Result<Self> {
        let w = Named(w);
        let get = |k: &str| w.get(k);
        let pair = |k: &str| w.pair(k);
        let (d, p) = (cfg.dim, cfg.patch);
        let blocks = (0..cfg.depth)
            .map(|i| VitBlock::load(&w, i, true))
            .collect::<Result<Vec<_>>>()?;
        let g = cfg.pos_grid;
        let n = g * g;
        let m = position_resize_matrix(g, g);
        let resize = Tensor::from_vec(m, (n, n), get("cls_token")?.device())?;
        Ok(ReachNet {
            resize,
            cfg,
            cls: get("cls_token")?,
            pos: get("pos_embed")?.squeeze(0)?,
            patch_w: get("patch_embed.proj.weight")?.reshape((d, 3 * p * p))?,
            patch_b: get("patch_embed.proj.bias")?,
            blocks,
            norm: pair("norm")?,
        })
    }

    /// Normalised patch tokens `[B, N, D]` of patches `[B, N, 3 p p]` cut at
    /// the trained input size (as `VitEncoder::encode` gives them).
    pub fn tokens(&self, patches: &Tensor) -> Result<Tensor> {
        let b = patches.dim(0)?;
        let d = self.cfg.dim;
        let g = self.cfg.pos_grid;
        if patches.dim(1)? != g * g {
            candle_core::bail!(
                "{} patches, but the network was trained on a {g} x {g} grid",
                patches.dim(1)?
            );
        }
        let x = patches
            .broadcast_matmul(&self.patch_w.t()?)?
            .broadcast_add(&self.patch_b)?;
        let cls = self
            .cls
            .broadcast_add(&self.pos.narrow(0, 0, 1)?)?
            .broadcast_as((b, 1, d))?;
        let patch_pos = self.resize.matmul(&self.pos.narrow(0, 1, g * g)?)?;
        let mut x = Tensor::cat(&[&cls, &x.broadcast_add(&patch_pos)?], 1)?;
        for blk in &self.blocks {
            x = blk.forward(&x, self.cfg.heads)?;
        }
        let x = layer_norm(&x, &self.norm)?;
        normalise_features(&x.narrow(1, 1, g * g)?)
    }

    /// The pooled embedding the planning cost compares, `[B, D]`.
    pub fn pooled(&self, patches: &Tensor) -> Result<Tensor> {
        self.tokens(patches)?.mean(1)
    }
}
