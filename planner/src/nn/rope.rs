//! Rotary position encoding over time and the 2D patch grid, built from
//! differentiable ops (candle's `rope_slow`) so gradients flow in training.

use candle_core::{Device, Result, Tensor};

/// cos/sin tables for one axis: `[T, d / 2]` for positions `pos` and a rotary width `d`.
fn tables(pos: &[f32], d: usize, device: &Device) -> Result<(Tensor, Tensor)> {
    let half = d / 2;
    let inv: Vec<f32> = (0..half)
        .map(|i| 1.0 / 10000f32.powf(2.0 * i as f32 / d as f32))
        .collect();
    let mut cos = Vec::with_capacity(pos.len() * half);
    let mut sin = Vec::with_capacity(pos.len() * half);
    for &p in pos {
        for &f in &inv {
            cos.push((p * f).cos());
            sin.push((p * f).sin());
        }
    }
    Ok((
        Tensor::from_vec(cos, (pos.len(), half), device)?,
        Tensor::from_vec(sin, (pos.len(), half), device)?,
    ))
}

/// Rotary tables for `frames x rows x cols` tokens with head width `hd`:
/// the head is split into three even parts rotated by frame, row and column.
pub struct Rope {
    parts: [usize; 3],
    tables: Vec<(Tensor, Tensor)>,
}

impl Rope {
    /// Tables for frames `first..first + frames` of a token layout
    /// (frame-major, then row, then column): the rotation depends on the
    /// absolute frame index, so keys cached at one step meet later queries at
    /// the right relative offset (what the KV cache relies on).
    pub fn from_frame(
        first: usize,
        frames: usize,
        rows: usize,
        cols: usize,
        hd: usize,
        device: &Device,
    ) -> Result<Self> {
        let third = (hd / 3) & !1;
        let parts = [hd - 2 * third, third, third];
        let n = frames * rows * cols;
        let mut axes = [
            Vec::with_capacity(n),
            Vec::with_capacity(n),
            Vec::with_capacity(n),
        ];
        for f in first..first + frames {
            for r in 0..rows {
                for c in 0..cols {
                    axes[0].push(f as f32);
                    axes[1].push(r as f32);
                    axes[2].push(c as f32);
                }
            }
        }
        let tables = (0..3)
            .map(|i| tables(&axes[i], parts[i], device))
            .collect::<Result<Vec<_>>>()?;
        Ok(Rope { parts, tables })
    }

    /// Applies the rotation to `x: [B, H, T, hd]` (T must match the layout).
    /// `fused` uses candle's one-kernel `rope` (no backward pass: inference
    /// only); otherwise the differentiable composition (`rope_slow`).
    pub fn apply(&self, x: &Tensor, fused: bool) -> Result<Tensor> {
        let mut out = Vec::with_capacity(3);
        let mut off = 0;
        for (i, &p) in self.parts.iter().enumerate() {
            let part = x.narrow(3, off, p)?.contiguous()?;
            let (cos, sin) = &self.tables[i];
            out.push(match (p >= 2, fused) {
                (false, _) => part,
                (true, true) => candle_nn::rotary_emb::rope(&part, cos, sin)?,
                (true, false) => candle_nn::rotary_emb::rope_slow(&part, cos, sin)?,
            });
            off += p;
        }
        Tensor::cat(&out, 3)
    }
}
