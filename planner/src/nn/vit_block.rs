//! The pre-norm ViT block of the networks that train encoders (DINO
//! self-distillation, reach-vit), over tensors named as DINOv2's
//! checkpoints, and the linear map that resizes a position grid.

use std::collections::HashMap;

use candle_core::{Result, Tensor};
use candle_nn::Linear;

use super::{attend, layer_norm, lin, split_qkv};
use crate::encoder::resize_positions;

/// A checkpoint's tensors by name, read into layers (a missing name is an error naming it).
pub struct Named<'a>(pub &'a HashMap<String, Tensor>);

impl Named<'_> {
    /// The tensor `k`.
    pub fn get(&self, k: &str) -> Result<Tensor> {
        self.0
            .get(k)
            .cloned()
            .ok_or_else(|| candle_core::Error::Msg(format!("missing tensor {k}")))
    }
    /// `k.weight` and `k.bias`.
    pub fn pair(&self, k: &str) -> Result<(Tensor, Tensor)> {
        Ok((
            self.get(&format!("{k}.weight"))?,
            self.get(&format!("{k}.bias"))?,
        ))
    }
    /// The linear layer `k` (weight and bias).
    pub fn dense(&self, k: &str) -> Result<Linear> {
        let (w, b) = self.pair(k)?;
        Ok(Linear::new(w, Some(b)))
    }
}

/// One block: `x + ls1 * proj(attn(norm1(x)))`, then
/// `x + ls2 * fc2(gelu(fc1(norm2(x))))`; the LayerScale gains `ls1`, `ls2`
/// only where the checkpoint has them (DINOv2's do; tiny-dino's training
/// network has none).
pub struct VitBlock {
    norm1: (Tensor, Tensor),
    qkv: Linear,
    proj: Linear,
    ls1: Option<Tensor>,
    norm2: (Tensor, Tensor),
    fc1: Linear,
    fc2: Linear,
    ls2: Option<Tensor>,
}

impl VitBlock {
    /// Block `i` of `w` (`blocks.{i}.norm1.weight`, ...), with `ls1.gamma`
    /// and `ls2.gamma` if `layer_scale`.
    pub fn load(w: &Named<'_>, i: usize, layer_scale: bool) -> Result<Self> {
        let k = |s: &str| format!("blocks.{i}.{s}");
        let gain = |s: &str| layer_scale.then(|| w.get(&k(s))).transpose();
        Ok(VitBlock {
            norm1: w.pair(&k("norm1"))?,
            qkv: w.dense(&k("attn.qkv"))?,
            proj: w.dense(&k("attn.proj"))?,
            ls1: gain("ls1.gamma")?,
            norm2: w.pair(&k("norm2"))?,
            fc1: w.dense(&k("mlp.fc1"))?,
            fc2: w.dense(&k("mlp.fc2"))?,
            ls2: gain("ls2.gamma")?,
        })
    }

    /// The block on tokens `[B, T, D]` with `heads` attention heads
    /// (differentiable ops throughout).
    pub fn forward(&self, x: &Tensor, heads: usize) -> Result<Tensor> {
        let scaled = |y: Tensor, g: &Option<Tensor>| match g {
            Some(g) => y.broadcast_mul(g),
            None => Ok(y),
        };
        let h = layer_norm(x, &self.norm1)?;
        let (q, k, v) = split_qkv(&self.qkv, &h, heads, None, false)?;
        let y = attend(&q, &k, &v, None, false)?;
        let x = (x + scaled(lin(&self.proj, &y)?, &self.ls1)?)?;
        let h = layer_norm(&x, &self.norm2)?;
        let m = lin(&self.fc2, &lin(&self.fc1, &h)?.gelu_erf()?)?;
        &x + scaled(m, &self.ls2)?
    }
}

/// `resize_positions` from a `grid x grid` position grid to `to x to` as a
/// matrix `[to * to, grid * grid]` (it is linear: resizing the identity
/// gives its matrix), row-major.
pub fn position_resize_matrix(grid: usize, to: usize) -> Vec<f32> {
    let n = grid * grid;
    let mut eye = vec![0f32; n * n];
    for i in 0..n {
        eye[i * n + i] = 1.0;
    }
    resize_positions(&eye, grid, n, (to, to))
}
