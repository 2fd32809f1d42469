//! The AdaLN ViT predictor (paper section 3.2): patch tokens of C context
//! frames, RoPE over time and the 2D grid, a frame-causal attention mask, and
//! a small MLP mapping each frame's action to per-block shift, scale and gate
//! (AdaLN-Zero, as DiT) that modulate every block. Built from differentiable
//! ops only (softmax, layer norm and RoPE by composition) so every parameter
//! trains.

use candle_core::{DType, Device, Result, Tensor};
use candle_nn::{linear, Linear, VarBuilder};

use super::config::PredictorConfig;
use super::{repeat_batch, Predictor};
use crate::nn::{attend, lin, plain_layer_norm, split_qkv, Rope};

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
    /// Inference kernels (fused layer norm, softmax and RoPE; no backward pass).
    fused: bool,
    /// Unit scale and zero shift of the fused layer norm `[dim]`.
    ln_affine: (Tensor, Tensor),
    /// The action standardisation as `(mean, 1 / std)`, each `[1, 4]`.
    act_norm: Option<(Tensor, Tensor)>,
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
            ln_affine: (
                Tensor::ones(d, DType::F32, vb.device())?,
                Tensor::zeros(d, DType::F32, vb.device())?,
            ),
            act_norm: cfg
                .action_norm
                .map(|n| -> Result<(Tensor, Tensor)> {
                    Ok((
                        Tensor::from_vec(n.mean.to_vec(), (1, 4), vb.device())?,
                        Tensor::from_vec(n.std.map(|s| 1.0 / s).to_vec(), (1, 4), vb.device())?,
                    ))
                })
                .transpose()?,
            device: vb.device().clone(),
            cfg,
            fused: false,
        })
    }

    /// Uses candle's fused layer norm, softmax and RoPE kernels: the same
    /// numbers to float rounding, faster, but they cut gradients, so only
    /// for inference (the planner loads models this way; training never does).
    pub fn with_fused_kernels(mut self, fused: bool) -> Self {
        self.fused = fused;
        self
    }

    /// The device its weights live on.
    pub fn device(&self) -> &Device {
        &self.device
    }

    /// The configuration.
    pub fn config(&self) -> &PredictorConfig {
        &self.cfg
    }

    /// The layers, for the packed inference rollout (`fast_adaln`).
    pub(super) fn layers(&self) -> AdaLnLayers<'_> {
        AdaLnLayers {
            inp: &self.inp,
            act1: &self.act1,
            act2: &self.act2,
            blocks: self
                .blocks
                .iter()
                .map(|b| [&b.ada, &b.qkv, &b.proj, &b.fc1, &b.fc2])
                .collect(),
            final_ada: &self.final_ada,
            out: &self.out,
        }
    }
}

/// The predictor's layers by reference; per block `[ada, qkv, proj, fc1, fc2]`.
pub(super) struct AdaLnLayers<'a> {
    pub inp: &'a Linear,
    pub act1: &'a Linear,
    pub act2: &'a Linear,
    pub blocks: Vec<[&'a Linear; 5]>,
    pub final_ada: &'a Linear,
    pub out: &'a Linear,
}

/// Additive mask `[Fq * n, Fk * n]` for query frames `q0..q0 + fq` over key
/// frames `k0..k0 + fk` (absolute indices): a query sees a key when the key's
/// frame is not later and at most `window - 1` frames earlier. None when
/// every pair is allowed.
fn window_mask(
    (q0, fq): (usize, usize),
    (k0, fk): (usize, usize),
    n: usize,
    window: usize,
    device: &Device,
) -> Result<Option<Tensor>> {
    let sees = |qf: usize, kf: usize| kf <= qf && qf - kf < window;
    let all = (q0..q0 + fq).all(|qf| (k0..k0 + fk).all(|kf| sees(qf, kf)));
    if all {
        return Ok(None);
    }
    let (tq, tk) = (fq * n, fk * n);
    let v: Vec<f32> = (0..tq * tk)
        .map(|i| {
            if sees(q0 + (i / tk) / n, k0 + (i % tk) / n) {
                0.0
            } else {
                f32::NEG_INFINITY
            }
        })
        .collect();
    Tensor::from_vec(v, (tq, tk), device).map(Some)
}

/// Keys and values of the most recent frames at every block, so a rollout
/// step computes only its new frame (the context's frames are not
/// recomputed). Exact: with the frame-causal, C-frame-window mask a frame's
/// keys and values never change once computed, and RoPE is applied at
/// absolute frame indices, whose differences are what attention sees.
#[derive(Clone, Debug)]
pub struct KvCache {
    /// Per block, keys and values `[B, heads, frames * N, hd]` (None before the first frame).
    layers: Vec<Option<(Tensor, Tensor)>>,
    /// Absolute index of the next frame.
    next_frame: usize,
    /// Frames held (at most C - 1).
    frames: usize,
}

impl KvCache {
    /// Frames seen so far.
    pub fn next_frame(&self) -> usize {
        self.next_frame
    }

    /// The same cache repeated `b` times along the batch (a cache of batch 1
    /// shared by every CEM candidate).
    pub fn repeat_batch(&self, b: usize) -> Result<KvCache> {
        let rep = |t: &Tensor| repeat_batch(t, b);
        Ok(KvCache {
            layers: self
                .layers
                .iter()
                .map(|l| {
                    l.as_ref()
                        .map(|(k, v)| Ok::<_, candle_core::Error>((rep(k)?, rep(v)?)))
                        .transpose()
                })
                .collect::<Result<_>>()?,
            next_frame: self.next_frame,
            frames: self.frames,
        })
    }
}

impl AdaLnPredictor {
    /// An empty cache for [`advance`](Self::advance).
    pub fn empty_cache(&self) -> KvCache {
        KvCache {
            layers: vec![None; self.cfg.depth],
            next_frame: 0,
            frames: 0,
        }
    }

    /// Feeds `F` new frames `feats [B, F, N, D]`, each with the action taken
    /// after it `actions [B, F, 4]`, after the frames already in `cache`;
    /// returns the prediction of the frame after each new frame `[B, F, N, D]`
    /// and keeps the last C - 1 frames' keys and values in the cache. A
    /// frame attends to itself and the C - 1 frames before it.
    pub fn advance(&self, cache: &mut KvCache, feats: &Tensor, actions: &Tensor) -> Result<Tensor> {
        let (b, f, n, fd) = feats.dims4()?;
        let d = self.cfg.dim;
        let heads = self.cfg.heads;
        let window = self.cfg.context;
        let (rows, cols) = self.cfg.grid;
        // Tokens as [B * F, N, d]: one row of modulation [B * F, 1, d] per
        // frame broadcasts over its N tokens (a fast path of candle's binary ops).
        let x = lin(&self.inp, &feats.reshape((b * f, n, fd))?)?;
        let mut a = actions.to_dtype(DType::F32)?.reshape((b * f, 4))?;
        if let Some((mean, inv_std)) = &self.act_norm {
            a = a.broadcast_sub(mean)?.broadcast_mul(inv_std)?;
        }
        let cond = lin(&self.act2, &lin(&self.act1, &a)?.silu()?)?.silu()?;
        let per_frame = |m: &Tensor, k: usize| -> Result<Vec<Tensor>> {
            (0..k)
                .map(|i| m.narrow(1, i * d, d)?.contiguous()?.reshape((b * f, 1, d)))
                .collect()
        };
        let q0 = cache.next_frame;
        let k0 = q0 - cache.frames;
        let rope = Rope::from_frame(q0, f, rows, cols, d / heads, &self.device)?;
        let mask = window_mask((q0, f), (k0, cache.frames + f), n, window, &self.device)?;
        let keep = (cache.frames + f).min(window.saturating_sub(1));
        let ln = |x: &Tensor| -> Result<Tensor> {
            if self.fused {
                candle_nn::ops::layer_norm(x, &self.ln_affine.0, &self.ln_affine.1, 1e-6)
            } else {
                plain_layer_norm(x)
            }
        };
        let mut x = x;
        for (blk, layer) in self.blocks.iter().zip(cache.layers.iter_mut()) {
            let m = per_frame(&lin(&blk.ada, &cond)?, 6)?;
            let h = ln(&x)?
                .broadcast_mul(&(m[1].clone() + 1.0)?)?
                .broadcast_add(&m[0])?;
            let h = h.reshape((b, f * n, d))?;
            let (q, k, v) = split_qkv(&blk.qkv, &h, heads, Some(&rope), self.fused)?;
            let (k, v) = match layer.take() {
                Some((pk, pv)) => (Tensor::cat(&[&pk, &k], 2)?, Tensor::cat(&[&pv, &v], 2)?),
                None => (k, v),
            };
            let y = attend(&q, &k, &v, mask.as_ref(), self.fused)?.reshape((b * f, n, d))?;
            let t = k.dim(2)?;
            *layer = (keep > 0)
                .then(|| -> Result<(Tensor, Tensor)> {
                    Ok((
                        k.narrow(2, t - keep * n, keep * n)?,
                        v.narrow(2, t - keep * n, keep * n)?,
                    ))
                })
                .transpose()?;
            x = (x + lin(&blk.proj, &y)?.broadcast_mul(&m[2])?)?;
            let h = ln(&x)?
                .broadcast_mul(&(m[4].clone() + 1.0)?)?
                .broadcast_add(&m[3])?;
            x = (x + lin(&blk.fc2, &lin(&blk.fc1, &h)?.gelu_erf()?)?.broadcast_mul(&m[5])?)?;
        }
        cache.next_frame += f;
        cache.frames = keep;
        let m = per_frame(&lin(&self.final_ada, &cond)?, 2)?;
        let h = ln(&x)?
            .broadcast_mul(&(m[1].clone() + 1.0)?)?
            .broadcast_add(&m[0])?;
        let y = lin(&self.out, &h)?.reshape((b, f, n, fd))?;
        if self.cfg.delta {
            // The change from each input frame (section 3.2 leaves it open).
            y + feats
        } else {
            Ok(y)
        }
    }
}

impl Predictor for AdaLnPredictor {
    fn context(&self) -> usize {
        self.cfg.context
    }

    fn forward(&self, feats: &Tensor, actions: &Tensor) -> Result<Tensor> {
        self.advance(&mut self.empty_cache(), feats, actions)
    }

    /// Eq. 2 with a KV cache: the context once, then one new frame per step.
    fn rollout(&self, context: &Tensor, past: &Tensor, plan: &Tensor) -> Result<Tensor> {
        let c = context.dim(1)?;
        let mut cache = self.empty_cache();
        let acts = if c > 1 {
            Tensor::cat(&[past, &plan.narrow(1, 0, 1)?], 1)?
        } else {
            plan.narrow(1, 0, 1)?
        };
        let first = self
            .advance(&mut cache, context, &acts)?
            .narrow(1, c - 1, 1)?;
        self.continue_rollout(cache, first, plan)
    }

    /// The context's first C - 1 frames are computed once for every candidate.
    fn rollout_shared(&self, context: &Tensor, past: &Tensor, plan: &Tensor) -> Result<Tensor> {
        let c = context.dim(1)?;
        let b = plan.dim(0)?;
        let mut shared = self.empty_cache();
        if c > 1 {
            self.advance(&mut shared, &context.narrow(1, 0, c - 1)?, past)?;
        }
        let mut cache = shared.repeat_batch(b)?;
        let last = repeat_batch(&context.narrow(1, c - 1, 1)?, b)?;
        let first = self.advance(&mut cache, &last, &plan.narrow(1, 0, 1)?)?;
        self.continue_rollout(cache, first, plan)
    }
}

impl AdaLnPredictor {
    /// Steps 2..H of a rollout whose first prediction `first [B, 1, N, D]` is done.
    fn continue_rollout(&self, mut cache: KvCache, first: Tensor, plan: &Tensor) -> Result<Tensor> {
        let h = plan.dim(1)?;
        let mut out = Vec::with_capacity(h);
        out.push(first);
        for k in 1..h {
            let next = self.advance(&mut cache, &out[k - 1], &plan.narrow(1, k, 1)?)?;
            out.push(next);
        }
        Tensor::cat(&out, 1)
    }
}
