//! Attention and the layers around it, written with differentiable ops
//! (candle's fused layer norm and softmax have no backward pass) unless a
//! call asks for the fused inference kernels: shared by the AdaLN and
//! DINO-WM predictors and by the networks that train encoders (DINO,
//! reach-vit).

use candle_core::{Result, Tensor, D};
use candle_nn::{Linear, Module};

use super::Rope;

/// Layer norm without affine parameters, by composition (differentiable).
pub fn plain_layer_norm(x: &Tensor) -> Result<Tensor> {
    let mean = x.mean_keepdim(D::Minus1)?;
    let xc = x.broadcast_sub(&mean)?;
    let var = xc.sqr()?.mean_keepdim(D::Minus1)?;
    xc.broadcast_div(&(var + 1e-6)?.sqrt()?)
}

/// Layer norm with affine parameters `(weight, bias)`, by composition.
pub fn layer_norm(x: &Tensor, (w, b): &(Tensor, Tensor)) -> Result<Tensor> {
    plain_layer_norm(x)?.broadcast_mul(w)?.broadcast_add(b)
}

/// A linear layer on `[..., in]` as one 2-D matmul over all leading indices
/// (candle's `Linear` broadcasts its weight over a 3-D input instead). On
/// the plan benchmark the two were equally fast; kept because every model,
/// the shipped one included, was trained through it.
pub fn lin(l: &Linear, x: &Tensor) -> Result<Tensor> {
    let dims = x.dims();
    if dims.len() <= 2 {
        return l.forward(x);
    }
    let last = dims[dims.len() - 1];
    let rows = x.elem_count() / last;
    let y = l.forward(&x.reshape((rows, last))?)?;
    let mut out = dims.to_vec();
    *out.last_mut().expect("non-empty") = y.dim(1)?;
    y.reshape(out)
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
    let (q, k, v) = split_qkv(qkv, h, heads, rope, false)?;
    attend(&q, &k, &v, Some(mask), false)
}

/// q, k, v `[B, heads, T, hd]` of `h: [B, T, d]`, q and k rotated by `rope`
/// (candle's fused RoPE when `fused`, inference only). Shared by the
/// predictors and the encoders' training networks.
pub fn split_qkv(
    qkv: &Linear,
    h: &Tensor,
    heads: usize,
    rope: Option<&Rope>,
    fused: bool,
) -> Result<(Tensor, Tensor, Tensor)> {
    let (b, t, d) = h.dims3()?;
    let hd = d / heads;
    let qkv = lin(qkv, h)?
        .reshape((b, t, 3, heads, hd))?
        .permute((2, 0, 3, 1, 4))?;
    let (mut q, mut k, v) = (
        qkv.get(0)?.contiguous()?,
        qkv.get(1)?.contiguous()?,
        qkv.get(2)?.contiguous()?,
    );
    if let Some(r) = rope {
        q = r.apply(&q, fused)?;
        k = r.apply(&k, fused)?;
    }
    Ok((q, k, v))
}

/// Scaled dot-product attention of `q [B, H, Tq, hd]` over `k, v [B, H, Tk, hd]`
/// with an optional additive mask `[Tq, Tk]`; `[B, Tq, H * hd]`. `fused` uses
/// candle's one-kernel softmax (no backward pass: inference only).
pub fn attend(
    q: &Tensor,
    k: &Tensor,
    v: &Tensor,
    mask: Option<&Tensor>,
    fused: bool,
) -> Result<Tensor> {
    let (b, heads, tq, hd) = q.dims4()?;
    let mut att = (q.matmul(&k.t()?)? * (hd as f64).powf(-0.5))?;
    if let Some(m) = mask {
        att = att.broadcast_add(m)?;
    }
    let att = if fused {
        candle_nn::ops::softmax_last_dim(&att)?
    } else {
        candle_nn::ops::softmax(&att, D::Minus1)?
    };
    att.matmul(v)?.transpose(1, 2)?.reshape((b, tq, heads * hd))
}
