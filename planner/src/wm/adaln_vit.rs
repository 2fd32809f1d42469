//! The AdaLN ViT predictor (paper section 3.2): patch tokens of C context
//! frames, RoPE over time and the 2D grid, a frame-causal attention mask, and
//! a small MLP mapping each frame's action to per-block shift, scale and gate
//! (AdaLN-Zero, as DiT) that modulate every block. Built from differentiable
//! ops only (softmax, layer norm and RoPE by composition) so every parameter
//! trains.

use candle_core::{DType, Device, Result, Tensor, D};
use candle_nn::{linear, Linear, Module, VarBuilder};

use super::config::PredictorConfig;
use super::rope::Rope;
use super::Predictor;

struct Block {
    ada: Linear,
    qkv: Linear,
    proj: Linear,
    fc1: Linear,
    fc2: Linear,
}

/// The paper's predictor.
pub struct AdaLnPredictor {
    cfg: PredictorConfig,
    inp: Linear,
    act1: Linear,
    act2: Linear,
    blocks: Vec<Block>,
    final_ada: Linear,
    out: Linear,
    device: Device,
}

/// Layer norm without affine parameters, by composition (differentiable).
pub fn plain_layer_norm(x: &Tensor) -> Result<Tensor> {
    let mean = x.mean_keepdim(D::Minus1)?;
    let xc = x.broadcast_sub(&mean)?;
    let var = xc.sqr()?.mean_keepdim(D::Minus1)?;
    xc.broadcast_div(&(var + 1e-6)?.sqrt()?)
}

/// Additive frame-causal mask `[T, T]`: 0 where the key's frame is not after the query's, -inf elsewhere.
pub fn frame_causal_mask(frames: usize, per_frame: usize, device: &Device) -> Result<Tensor> {
    let t = frames * per_frame;
    let v: Vec<f32> = (0..t * t)
        .map(|i| {
            if (i % t) / per_frame <= (i / t) / per_frame {
                0.0
            } else {
                f32::NEG_INFINITY
            }
        })
        .collect();
    Tensor::from_vec(v, (t, t), device)
}

fn zero_linear(vb: &VarBuilder, i: usize, o: usize, name: &str) -> Result<Linear> {
    let vb = vb.pp(name);
    let w = vb.get_with_hints((o, i), "weight", candle_nn::Init::Const(0.0))?;
    let b = vb.get_with_hints(o, "bias", candle_nn::Init::Const(0.0))?;
    Ok(Linear::new(w, Some(b)))
}

impl AdaLnPredictor {
    /// A fresh predictor; parameters come from (and are registered in) `vb`.
    pub fn new(cfg: PredictorConfig, vb: VarBuilder) -> Result<Self> {
        let d = cfg.dim;
        let mut blocks = Vec::with_capacity(cfg.depth);
        for i in 0..cfg.depth {
            let b = vb.pp(format!("blocks.{i}"));
            blocks.push(Block {
                // AdaLN-Zero: the modulation starts at zero, so every block starts as the identity.
                ada: zero_linear(&b, d, 6 * d, "ada")?,
                qkv: linear(d, 3 * d, b.pp("qkv"))?,
                proj: linear(d, d, b.pp("proj"))?,
                fc1: linear(d, cfg.mlp_ratio * d, b.pp("fc1"))?,
                fc2: linear(cfg.mlp_ratio * d, d, b.pp("fc2"))?,
            });
        }
        Ok(AdaLnPredictor {
            inp: linear(cfg.feat_dim, d, vb.pp("inp"))?,
            act1: linear(4, d, vb.pp("act1"))?,
            act2: linear(d, d, vb.pp("act2"))?,
            final_ada: zero_linear(&vb, d, 2 * d, "final_ada")?,
            out: linear(d, cfg.feat_dim, vb.pp("out"))?,
            blocks,
            device: vb.device().clone(),
            cfg,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &PredictorConfig {
        &self.cfg
    }
}

/// Multi-head self-attention of `h: [B, T, d]` through a fused q/k/v
/// projection, with an additive `mask [T, T]` and optional RoPE on q and k;
/// the output before the attention's own output projection. Differentiable
/// (composed softmax).
pub fn self_attention(
    qkv: &Linear,
    h: &Tensor,
    heads: usize,
    mask: &Tensor,
    rope: Option<&Rope>,
) -> Result<Tensor> {
    let (b, t, d) = h.dims3()?;
    let hd = d / heads;
    let qkv = qkv
        .forward(h)?
        .reshape((b, t, 3, heads, hd))?
        .permute((2, 0, 3, 1, 4))?;
    let (mut q, mut k, v) = (
        qkv.get(0)?.contiguous()?,
        qkv.get(1)?.contiguous()?,
        qkv.get(2)?.contiguous()?,
    );
    if let Some(r) = rope {
        q = r.apply(&q)?;
        k = r.apply(&k)?;
    }
    let att = (q.matmul(&k.t()?)? * (hd as f64).powf(-0.5))?.broadcast_add(mask)?;
    let att = candle_nn::ops::softmax(&att, D::Minus1)?;
    att.matmul(&v)?.transpose(1, 2)?.reshape((b, t, d))
}

/// Splits `[B, T, k * d]` into k chunks of `[B, T, d]`.
fn chunks(x: &Tensor, k: usize) -> Result<Vec<Tensor>> {
    let d = x.dim(D::Minus1)? / k;
    (0..k).map(|i| x.narrow(D::Minus1, i * d, d)).collect()
}

impl Predictor for AdaLnPredictor {
    fn context(&self) -> usize {
        self.cfg.context
    }

    fn forward(&self, feats: &Tensor, actions: &Tensor) -> Result<Tensor> {
        let (b, c, n, fd) = feats.dims4()?;
        let d = self.cfg.dim;
        let (rows, cols) = self.cfg.grid;
        let x = self.inp.forward(&feats.reshape((b, c * n, fd))?)?;
        // One condition per frame, broadcast to that frame's tokens.
        let cond = self
            .act2
            .forward(&self.act1.forward(&actions.to_dtype(DType::F32)?)?.silu()?)?
            .silu()?;
        let per_token = |m: &Tensor, width: usize| -> Result<Tensor> {
            m.unsqueeze(2)?
                .broadcast_as((b, c, n, width))?
                .reshape((b, c * n, width))
        };
        let rope = Rope::new(c, rows, cols, d / self.cfg.heads, &self.device)?;
        let mask = frame_causal_mask(c, n, &self.device)?;
        let mut x = x;
        for blk in &self.blocks {
            let m = chunks(&per_token(&blk.ada.forward(&cond)?, 6 * d)?, 6)?;
            let h = plain_layer_norm(&x)?
                .broadcast_mul(&(m[1].clone() + 1.0)?)?
                .broadcast_add(&m[0])?;
            x = (x + blk
                .proj
                .forward(&self_attention(
                    &blk.qkv,
                    &h,
                    self.cfg.heads,
                    &mask,
                    Some(&rope),
                )?)?
                .broadcast_mul(&m[2])?)?;
            let h = plain_layer_norm(&x)?
                .broadcast_mul(&(m[4].clone() + 1.0)?)?
                .broadcast_add(&m[3])?;
            x = (x + blk
                .fc2
                .forward(&blk.fc1.forward(&h)?.gelu_erf()?)?
                .broadcast_mul(&m[5])?)?;
        }
        let m = chunks(&per_token(&self.final_ada.forward(&cond)?, 2 * d)?, 2)?;
        let h = plain_layer_norm(&x)?
            .broadcast_mul(&(m[1].clone() + 1.0)?)?
            .broadcast_add(&m[0])?;
        self.out.forward(&h)?.reshape((b, c, n, fd))
    }
}
