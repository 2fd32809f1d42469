//! Bicubic resampling of a grid of vectors with PyTorch's semantics
//! (`align_corners=False`, A = -0.75, clamped borders), as DINOv2 uses to
//! interpolate its position embedding.

/// Resizes `src` (`m_h x m_w` cells of `dim` values, row-major) to `out_h x
/// out_w`. The source coordinate of output cell `i` is `(i + 0.5) / scale - 0.5`
/// with the given per-axis scale (PyTorch's `scale_factor`).
pub fn bicubic_resize(
    src: &[f32],
    (m_h, m_w): (usize, usize),
    dim: usize,
    (out_h, out_w): (usize, usize),
    (scale_h, scale_w): (f64, f64),
) -> Vec<f32> {
    const A: f64 = -0.75;
    let cubic = |x: f64| {
        let x = x.abs();
        if x <= 1.0 {
            ((A + 2.0) * x - (A + 3.0)) * x * x + 1.0
        } else if x < 2.0 {
            ((A * x - 5.0 * A) * x + 8.0 * A) * x - 4.0 * A
        } else {
            0.0
        }
    };
    let taps = |i: usize, scale: f64, m: usize| -> [(usize, f64); 4] {
        let s = (i as f64 + 0.5) / scale - 0.5;
        let f = s.floor();
        let t = s - f;
        let w = [cubic(1.0 + t), cubic(t), cubic(1.0 - t), cubic(2.0 - t)];
        let mut out = [(0usize, 0.0); 4];
        for (k, o) in out.iter_mut().enumerate() {
            let idx = (f as i64 - 1 + k as i64).clamp(0, m as i64 - 1) as usize;
            *o = (idx, w[k]);
        }
        out
    };
    let mut out = vec![0f32; out_h * out_w * dim];
    for y in 0..out_h {
        let ty = taps(y, scale_h, m_h);
        for x in 0..out_w {
            let tx = taps(x, scale_w, m_w);
            let o = &mut out[(y * out_w + x) * dim..(y * out_w + x + 1) * dim];
            for &(sy, wy) in &ty {
                for &(sx, wx) in &tx {
                    let w = (wy * wx) as f32;
                    let s = &src[(sy * m_w + sx) * dim..(sy * m_w + sx + 1) * dim];
                    for (a, b) in o.iter_mut().zip(s) {
                        *a += w * b;
                    }
                }
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn identity_at_scale_one_and_keys_weights_between_samples() {
        let src: Vec<f32> = (0..16).map(|i| i as f32).collect();
        assert_eq!(bicubic_resize(&src, (4, 4), 1, (4, 4), (1.0, 1.0)), src);
        // x2 upsampling of a ramp samples it at s = x / 2 - 0.25. With A = -0.75 the
        // Keys kernel does not reproduce lines exactly: at offset 0.25 its weights
        // are (-0.10547, 0.87891, 0.26172, -0.03516), which give 0.29688, not 0.25.
        let ramp: Vec<f32> = (0..8).flat_map(|_| (0..8).map(|x| x as f32)).collect();
        let up = bicubic_resize(&ramp, (8, 8), 1, (16, 16), (2.0, 2.0));
        let row = &up[8 * 16..9 * 16];
        assert!((row[5] - 2.296875).abs() < 1e-5, "{row:?}");
        assert!((row[6] - 2.703125).abs() < 1e-5, "{row:?}");
    }

    #[test]
    fn constant_fields_stay_constant() {
        // The cubic weights sum to one at every offset, borders included.
        let src = vec![2.5f32; 37 * 37 * 3];
        let out = bicubic_resize(&src, (37, 37), 3, (7, 9), (7.1 / 37.0, 9.1 / 37.0));
        assert!(out.iter().all(|v| (v - 2.5).abs() < 1e-5));
    }
}
