//! The network DINO trains: a ViT backbone in DINOv2's key layout (so the
//! frozen result loads as a `VitEncoder`) and DINO's projection head, built
//! from differentiable ops only (candle's fused layer norm and softmax have
//! no backward pass). Student and teacher are the same code over different
//! tensors.

use std::collections::HashMap;

use candle_core::{DType, Device, Result, Tensor, D};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::config::{DinoConfig, HeadInput};
use crate::nn::{layer_norm, lin, position_resize_matrix, Named, VitBlock};
use candle_nn::Linear;

/// The names and shapes of every trained tensor; backbone names as Meta's
/// DINOv2 checkpoints, head names as DINO's `DINOHead`.
pub fn parameter_shapes(cfg: &DinoConfig) -> Vec<(String, Vec<usize>)> {
    let (d, p) = (cfg.backbone.dim, cfg.backbone.patch);
    let g = cfg.crops.global_size / p;
    let mut v: Vec<(String, Vec<usize>)> = vec![
        ("cls_token".into(), vec![1, 1, d]),
        ("pos_embed".into(), vec![1, 1 + g * g, d]),
        ("patch_embed.proj.weight".into(), vec![d, 3, p, p]),
        ("patch_embed.proj.bias".into(), vec![d]),
    ];
    for i in 0..cfg.backbone.depth {
        let k = |s: &str| format!("blocks.{i}.{s}");
        for (name, shape) in [
            ("norm1.weight", vec![d]),
            ("norm1.bias", vec![d]),
            ("attn.qkv.weight", vec![3 * d, d]),
            ("attn.qkv.bias", vec![3 * d]),
            ("attn.proj.weight", vec![d, d]),
            ("attn.proj.bias", vec![d]),
            ("norm2.weight", vec![d]),
            ("norm2.bias", vec![d]),
            ("mlp.fc1.weight", vec![4 * d, d]),
            ("mlp.fc1.bias", vec![4 * d]),
            ("mlp.fc2.weight", vec![d, 4 * d]),
            ("mlp.fc2.bias", vec![d]),
        ] {
            v.push((k(name), shape));
        }
    }
    v.push(("norm.weight".into(), vec![d]));
    v.push(("norm.bias".into(), vec![d]));
    let h = cfg.head;
    for (name, i, o) in [
        ("head.mlp.0", d, h.hidden),
        ("head.mlp.2", h.hidden, h.hidden),
        ("head.mlp.4", h.hidden, h.bottleneck),
    ] {
        v.push((format!("{name}.weight"), vec![o, i]));
        v.push((format!("{name}.bias"), vec![o]));
    }
    v.push(("head.last_layer.weight_v".into(), vec![h.out, h.bottleneck]));
    v
}

/// Seeded initial weights as DINO draws them: truncated normal (std 0.02,
/// cut at 2 std) for weights, position and class tokens; zero biases; unit
/// layer-norm scales.
pub fn initial_weights(
    cfg: &DinoConfig,
    seed: u64,
    device: &Device,
) -> Result<HashMap<String, Tensor>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0xd1_0000);
    let mut out = HashMap::new();
    for (name, shape) in parameter_shapes(cfg) {
        let n: usize = shape.iter().product();
        let is_norm = name.contains("norm") && !name.starts_with("head");
        let t = if name.ends_with("bias") {
            Tensor::zeros(shape, DType::F32, device)?
        } else if is_norm {
            Tensor::ones(shape, DType::F32, device)?
        } else {
            let v: Vec<f32> = (0..n)
                .map(|_| (crate::unicycle_prior::gaussian(&mut rng).clamp(-2.0, 2.0) * 0.02) as f32)
                .collect();
            Tensor::from_vec(v, shape, device)?
        };
        out.insert(name, t);
    }
    Ok(out)
}

/// Student or teacher: backbone plus head over one set of tensors.
pub struct DinoNet {
    dim: usize,
    heads: usize,
    grid: usize,
    head_input: HeadInput,
    cls: Tensor,
    pos: Tensor,
    patch_w: Tensor,
    patch_b: Tensor,
    blocks: Vec<VitBlock>,
    norm: (Tensor, Tensor),
    head: [Linear; 3],
    last_v: Tensor,
    /// Per smaller grid side, the bicubic map from the trained position grid `[g * g, G * G]`.
    resize: HashMap<usize, Tensor>,
}

/// Row-wise l2 normalisation (eps 1e-12 on the norm, as `F.normalize`).
pub fn l2_normalise(x: &Tensor) -> Result<Tensor> {
    let n = x
        .sqr()?
        .sum_keepdim(D::Minus1)?
        .sqrt()?
        .clamp(1e-12, f64::MAX)?;
    x.broadcast_div(&n)
}

impl DinoNet {
    /// The network over `w` (as `parameter_shapes` names them); `grids` are
    /// the smaller patch-grid sides it will see (the local views').
    pub fn new(cfg: &DinoConfig, w: &HashMap<String, Tensor>, grids: &[usize]) -> Result<Self> {
        let w = Named(w);
        let get = |k: &str| w.get(k);
        let pair = |k: &str| w.pair(k);
        let dense = |k: &str| w.dense(k);
        let (d, p) = (cfg.backbone.dim, cfg.backbone.patch);
        let grid = cfg.crops.global_size / p;
        let patch_w = get("patch_embed.proj.weight")?;
        let device = patch_w.device().clone();
        let blocks = (0..cfg.backbone.depth)
            .map(|i| VitBlock::load(&w, i, false))
            .collect::<Result<Vec<_>>>()?;
        let mut resize = HashMap::new();
        for &g in grids.iter().filter(|&&g| g != grid) {
            let m = position_resize_matrix(grid, g);
            resize.insert(g, Tensor::from_vec(m, (g * g, grid * grid), &device)?);
        }
        Ok(DinoNet {
            head_input: cfg.head_input,
            dim: d,
            heads: cfg.backbone.heads(),
            grid,
            cls: get("cls_token")?,
            pos: get("pos_embed")?.squeeze(0)?,
            patch_w: patch_w.reshape((d, 3 * p * p))?,
            patch_b: get("patch_embed.proj.bias")?,
            blocks,
            norm: pair("norm")?,
            head: [
                dense("head.mlp.0")?,
                dense("head.mlp.2")?,
                dense("head.mlp.4")?,
            ],
            last_v: get("head.last_layer.weight_v")?,
            resize,
        })
    }

    /// Every token after the final norm `[B, 1 + g * g, D]` (class token
    /// first) of patches `[B, g * g, 3 * p * p]`.
    pub fn tokens(&self, patches: &Tensor, g: usize) -> Result<Tensor> {
        let b = patches.dim(0)?;
        let d = self.dim;
        let x = patches
            .broadcast_matmul(&self.patch_w.t()?)?
            .broadcast_add(&self.patch_b)?;
        let cls_pos = self.pos.narrow(0, 0, 1)?;
        let mut patch_pos = self.pos.narrow(0, 1, self.grid * self.grid)?;
        if g != self.grid {
            let m = self.resize.get(&g).ok_or_else(|| {
                candle_core::Error::Msg(format!("no position map for a {g} x {g} grid"))
            })?;
            patch_pos = m.matmul(&patch_pos)?;
        }
        let cls = self.cls.broadcast_add(&cls_pos)?.broadcast_as((b, 1, d))?;
        let mut x = Tensor::cat(&[&cls, &x.broadcast_add(&patch_pos)?], 1)?;
        for blk in &self.blocks {
            x = blk.forward(&x, self.heads)?;
        }
        layer_norm(&x, &self.norm)
    }

    /// The token the head reads `[B, D]`: the class token after the final
    /// norm, or the mean of the patch tokens.
    pub fn backbone(&self, patches: &Tensor, g: usize) -> Result<Tensor> {
        let x = self.tokens(patches, g)?;
        match self.head_input {
            HeadInput::Cls => x.narrow(1, 0, 1)?.squeeze(1),
            HeadInput::MeanPatch => x.narrow(1, 1, g * g)?.mean(1),
        }
    }

    /// DINO's head on class tokens `[B, D]`: MLP (GELU), l2 normalisation,
    /// then the weight-normalised last layer (unit-norm rows, gain fixed at
    /// 1): logits `[B, K]`.
    pub fn head(&self, cls: &Tensor) -> Result<Tensor> {
        let h = lin(&self.head[0], cls)?.gelu_erf()?;
        let h = lin(&self.head[1], &h)?.gelu_erf()?;
        let z = l2_normalise(&lin(&self.head[2], &h)?)?;
        z.matmul(&l2_normalise(&self.last_v)?.t()?)
    }

    /// Head logits of patches.
    pub fn forward(&self, patches: &Tensor, g: usize) -> Result<Tensor> {
        self.head(&self.backbone(patches, g)?)
    }
}
