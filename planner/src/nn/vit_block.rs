//! The pre-norm ViT block of the networks that train encoders (DINO
//! self-distillation, reach-vit), over tensors named as DINOv2's
//! checkpoints, and the linear map that resizes a position grid.

use candle_core::{Result, Tensor};
use candle_nn::Linear;

use super::{attend, layer_norm, lin, split_qkv};
use crate::encoder::resize_positions;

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
    /// Block `i` of the tensors `get` finds by name (`blocks.{i}.norm1.weight`, ...),
    /// with `ls1.gamma` and `ls2.gamma` if `layer_scale`.
    pub fn load(get: &dyn Fn(&str) -> Result<Tensor>, i: usize, layer_scale: bool) -> Result<Self> {
        let k = |s: &str| format!("blocks.{i}.{s}");
        let pair = |s: &str| -> Result<(Tensor, Tensor)> {
            Ok((get(&format!("{s}.weight"))?, get(&format!("{s}.bias"))?))
        };
        let dense = |s: &str| -> Result<Linear> {
            let (w, b) = pair(s)?;
            Ok(Linear::new(w, Some(b)))
        };
        let gain = |s: &str| layer_scale.then(|| get(&k(s))).transpose();
        Ok(VitBlock {
            norm1: pair(&k("norm1"))?,
            qkv: dense(&k("attn.qkv"))?,
            proj: dense(&k("attn.proj"))?,
            ls1: gain("ls1.gamma")?,
            norm2: pair(&k("norm2"))?,
            fc1: dense(&k("mlp.fc1"))?,
            fc2: dense(&k("mlp.fc2"))?,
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
