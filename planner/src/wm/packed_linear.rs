//! A linear layer for inference on plain `f32` rows, its weight packed once
//! into panels of 32 output columns (`y = x W^T + b`, candle's layout in).
//!
//! Every output element is one fused multiply-add chain over the inputs in
//! order, started from the bias, whatever the number of rows or how they
//! are grouped: a row's result never depends on the rows beside it (what
//! lockstep planning relies on to give byte-identical plans in any batch).
//! Three kernels, picked at run time: AVX-512 (8 rows x 32 columns in
//! registers), AVX2 + FMA (6 rows x 16 columns) and portable code; all three
//! compute each element as the same fused multiply-add chain, so they agree
//! to the bit.
//!
//! With `fast_adaln::FastAdaLn::advance`, the only `unsafe` of the workspace
//! (which denies it elsewhere): calling a `#[target_feature]` function after
//! the features were detected at run time, and the AVX-512 and AVX2 kernels'
//! loads and stores within asserted bounds.
#![allow(unsafe_code)]

/// Output columns per packed panel.
const NR: usize = 32;
/// Rows per register block (8 x 32 accumulators are 16 AVX-512 registers).
const MR: usize = 8;

/// A packed linear layer.
#[derive(Clone, Debug)]
pub struct PackedLinear {
    /// Inputs K.
    pub inputs: usize,
    /// Outputs N.
    pub outputs: usize,
    /// Panels `[ceil(N / 32)][K][32]`, zero-padded past N.
    panels: Vec<f32>,
    /// Bias `[ceil(N / 32) * 32]`, zero-padded.
    bias: Vec<f32>,
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Isa {
    Avx512,
    Avx2,
    Portable,
}

fn isa() -> Isa {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx512f")
            && std::arch::is_x86_feature_detected!("fma")
        {
            return Isa::Avx512;
        }
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
        {
            return Isa::Avx2;
        }
    }
    Isa::Portable
}

/// The instruction set the kernel runs on here (for benchmark reports).
pub fn kernel_isa() -> &'static str {
    match isa() {
        Isa::Avx512 => "avx512",
        Isa::Avx2 => "avx2+fma",
        Isa::Portable => "portable",
    }
}

impl PackedLinear {
    /// Packs `weight [N, K]` (row-major, candle's `Linear` layout) and `bias [N]`.
    pub fn new(weight: &[f32], bias: Option<&[f32]>, outputs: usize, inputs: usize) -> Self {
        assert_eq!(
            weight.len(),
            outputs * inputs,
            "weight is [outputs, inputs]"
        );
        let np = outputs.div_ceil(NR);
        let mut panels = vec![0f32; np * inputs * NR];
        for n in 0..outputs {
            let (p, j) = (n / NR, n % NR);
            for k in 0..inputs {
                panels[(p * inputs + k) * NR + j] = weight[n * inputs + k];
            }
        }
        let mut b = vec![0f32; np * NR];
        if let Some(bias) = bias {
            assert_eq!(bias.len(), outputs, "bias is [outputs]");
            b[..outputs].copy_from_slice(bias);
        }
        PackedLinear {
            inputs,
            outputs,
            panels,
            bias: b,
        }
    }

    /// `y [rows, N] = x [rows, K] W^T + b` into `y` (overwritten).
    pub fn forward(&self, x: &[f32], rows: usize, y: &mut [f32]) {
        assert!(x.len() >= rows * self.inputs && y.len() >= rows * self.outputs);
        match isa() {
            #[cfg(target_arch = "x86_64")]
            // SAFETY: the features were detected at run time.
            Isa::Avx512 => unsafe { forward_avx512(self, x, rows, y) },
            #[cfg(target_arch = "x86_64")]
            // SAFETY: the features were detected at run time.
            Isa::Avx2 => unsafe { forward_avx2(self, x, rows, y) },
            _ => forward_body(self, x, rows, y),
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512vl,fma,avx2")]
fn forward_avx512(l: &PackedLinear, x: &[f32], rows: usize, y: &mut [f32]) {
    let (k, n) = (l.inputs, l.outputs);
    for p in 0..n.div_ceil(NR) {
        let panel = &l.panels[p * k * NR..(p + 1) * k * NR];
        let bias: &[f32; NR] = l.bias[p * NR..(p + 1) * NR].try_into().expect("32 wide");
        let cols = (n - p * NR).min(NR);
        let mut r = 0;
        while r + MR <= rows {
            block_avx512::<MR>(x, r, k, panel, bias, y, n, p * NR, cols);
            r += MR;
        }
        while r < rows {
            block_avx512::<1>(x, r, k, panel, bias, y, n, p * NR, cols);
            r += 1;
        }
    }
}

/// [`block`] in AVX-512 registers: two 16-lane accumulators per row.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512vl,fma,avx2")]
#[inline]
#[allow(clippy::too_many_arguments)]
fn block_avx512<const R: usize>(
    x: &[f32],
    r0: usize,
    k: usize,
    panel: &[f32],
    bias: &[f32; NR],
    y: &mut [f32],
    n: usize,
    c0: usize,
    cols: usize,
) {
    use std::arch::x86_64::*;
    assert!(x.len() >= (r0 + R) * k && panel.len() >= k * NR);
    assert!(y.len() >= (r0 + R - 1) * n + c0 + cols && cols <= NR);
    let (xp, pp) = (x.as_ptr(), panel.as_ptr());
    // SAFETY: every offset below is within the lengths asserted above.
    unsafe {
        let b0 = _mm512_loadu_ps(bias.as_ptr());
        let b1 = _mm512_loadu_ps(bias.as_ptr().add(16));
        let mut acc0 = [b0; R];
        let mut acc1 = [b1; R];
        for kk in 0..k {
            let w0 = _mm512_loadu_ps(pp.add(kk * NR));
            let w1 = _mm512_loadu_ps(pp.add(kk * NR + 16));
            for i in 0..R {
                let a = _mm512_set1_ps(*xp.add((r0 + i) * k + kk));
                acc0[i] = _mm512_fmadd_ps(a, w0, acc0[i]);
                acc1[i] = _mm512_fmadd_ps(a, w1, acc1[i]);
            }
        }
        for i in 0..R {
            let out = y.as_mut_ptr().add((r0 + i) * n + c0);
            if cols == NR {
                _mm512_storeu_ps(out, acc0[i]);
                _mm512_storeu_ps(out.add(16), acc1[i]);
            } else {
                let mut tmp = [0f32; NR];
                _mm512_storeu_ps(tmp.as_mut_ptr(), acc0[i]);
                _mm512_storeu_ps(tmp.as_mut_ptr().add(16), acc1[i]);
                std::ptr::copy_nonoverlapping(tmp.as_ptr(), out, cols);
            }
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn forward_avx2(l: &PackedLinear, x: &[f32], rows: usize, y: &mut [f32]) {
    let (k, n) = (l.inputs, l.outputs);
    for p in 0..n.div_ceil(NR) {
        let panel = &l.panels[p * k * NR..(p + 1) * k * NR];
        let cols = (n - p * NR).min(NR);
        // A panel's 32 columns as two halves of 16 (the second only where
        // the layer has columns there).
        for half in 0..cols.div_ceil(HALF) {
            let c = half * HALF;
            let bias: &[f32; HALF] = l.bias[p * NR + c..p * NR + c + HALF]
                .try_into()
                .expect("16 wide");
            let (c0, width) = (p * NR + c, (cols - c).min(HALF));
            let mut r = 0;
            while r + MR_AVX2 <= rows {
                block_avx2::<MR_AVX2>(x, r, k, panel, c, bias, y, n, c0, width);
                r += MR_AVX2;
            }
            while r < rows {
                block_avx2::<1>(x, r, k, panel, c, bias, y, n, c0, width);
                r += 1;
            }
        }
    }
}

/// Columns per AVX2 register block (two 8-lane registers).
const HALF: usize = 16;
/// Rows per AVX2 register block: 6 x 2 accumulators, 2 weight registers and
/// a broadcast fill 15 of the 16 `ymm` registers (the usual AVX2 sgemm
/// shape; 8 x 32 accumulators, the AVX-512 block, would spill).
const MR_AVX2: usize = 6;

/// [`block`] for 16 columns of a panel (from column `c` of it) in AVX2
/// registers: the same fused multiply-add chain per element, so the same
/// bits as the other kernels.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[inline]
#[allow(clippy::too_many_arguments)]
fn block_avx2<const R: usize>(
    x: &[f32],
    r0: usize,
    k: usize,
    panel: &[f32],
    c: usize,
    bias: &[f32; HALF],
    y: &mut [f32],
    n: usize,
    c0: usize,
    cols: usize,
) {
    use std::arch::x86_64::*;
    assert!(x.len() >= (r0 + R) * k && panel.len() >= k * NR && c + HALF <= NR);
    assert!(y.len() >= (r0 + R - 1) * n + c0 + cols && cols <= HALF);
    let (xp, pp) = (x.as_ptr(), panel.as_ptr().wrapping_add(c));
    // SAFETY: every offset below is within the lengths asserted above
    // (`pp + kk * NR + 15 < panel + k * NR` as `c + 16 <= NR`).
    unsafe {
        let b0 = _mm256_loadu_ps(bias.as_ptr());
        let b1 = _mm256_loadu_ps(bias.as_ptr().add(8));
        let mut acc0 = [b0; R];
        let mut acc1 = [b1; R];
        for kk in 0..k {
            let w0 = _mm256_loadu_ps(pp.add(kk * NR));
            let w1 = _mm256_loadu_ps(pp.add(kk * NR + 8));
            for i in 0..R {
                let a = _mm256_set1_ps(*xp.add((r0 + i) * k + kk));
                acc0[i] = _mm256_fmadd_ps(a, w0, acc0[i]);
                acc1[i] = _mm256_fmadd_ps(a, w1, acc1[i]);
            }
        }
        for i in 0..R {
            let out = y.as_mut_ptr().add((r0 + i) * n + c0);
            if cols == HALF {
                _mm256_storeu_ps(out, acc0[i]);
                _mm256_storeu_ps(out.add(8), acc1[i]);
            } else {
                let mut tmp = [0f32; HALF];
                _mm256_storeu_ps(tmp.as_mut_ptr(), acc0[i]);
                _mm256_storeu_ps(tmp.as_mut_ptr().add(8), acc1[i]);
                std::ptr::copy_nonoverlapping(tmp.as_ptr(), out, cols);
            }
        }
    }
}

#[inline(always)]
fn forward_body(l: &PackedLinear, x: &[f32], rows: usize, y: &mut [f32]) {
    let (k, n) = (l.inputs, l.outputs);
    for p in 0..n.div_ceil(NR) {
        let panel = &l.panels[p * k * NR..(p + 1) * k * NR];
        let bias: &[f32; NR] = l.bias[p * NR..(p + 1) * NR].try_into().expect("32 wide");
        let cols = (n - p * NR).min(NR);
        let mut r = 0;
        while r + MR <= rows {
            block::<MR>(x, r, k, panel, bias, y, n, p * NR, cols);
            r += MR;
        }
        while r < rows {
            block::<1>(x, r, k, panel, bias, y, n, p * NR, cols);
            r += 1;
        }
    }
}

/// `R` rows from `r0` times one panel: per element, a fused multiply-add
/// chain over `k` in order from the bias (the same for every `R`).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn block<const R: usize>(
    x: &[f32],
    r0: usize,
    k: usize,
    panel: &[f32],
    bias: &[f32; NR],
    y: &mut [f32],
    n: usize,
    c0: usize,
    cols: usize,
) {
    let mut acc = [*bias; R];
    for kk in 0..k {
        let b: &[f32; NR] = panel[kk * NR..(kk + 1) * NR].try_into().expect("32 wide");
        for (i, a) in acc.iter_mut().enumerate() {
            let xv = x[(r0 + i) * k + kk];
            for j in 0..NR {
                a[j] = xv.mul_add(b[j], a[j]);
            }
        }
    }
    for (i, a) in acc.iter().enumerate() {
        let row = (r0 + i) * n + c0;
        y[row..row + cols].copy_from_slice(&a[..cols]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn data(n: usize, seed: u32) -> Vec<f32> {
        let mut s = seed.wrapping_mul(2_654_435_761) | 1;
        (0..n)
            .map(|_| {
                s ^= s << 13;
                s ^= s >> 17;
                s ^= s << 5;
                (s >> 8) as f32 / (1u32 << 24) as f32 - 0.5
            })
            .collect()
    }

    #[test]
    fn packed_linear_matches_a_plain_product_and_rows_do_not_depend_on_their_neighbours() {
        let (k, n, rows) = (37, 70, 19);
        let (w, b, x) = (data(n * k, 1), data(n, 2), data(rows * k, 3));
        let l = PackedLinear::new(&w, Some(&b), n, k);
        let mut y = vec![0f32; rows * n];
        l.forward(&x, rows, &mut y);
        for r in 0..rows {
            for c in 0..n {
                let want: f64 = b[c] as f64
                    + (0..k)
                        .map(|i| x[r * k + i] as f64 * w[c * k + i] as f64)
                        .sum::<f64>();
                assert!((y[r * n + c] as f64 - want).abs() < 1e-5, "{r},{c}");
            }
        }
        // Each row alone gives the same bits as in the block of 19.
        for r in [0, 7, 8, 18] {
            let mut one = vec![0f32; n];
            l.forward(&x[r * k..(r + 1) * k], 1, &mut one);
            assert_eq!(one, y[r * n..(r + 1) * n].to_vec(), "row {r}");
        }
    }

    /// Every kernel this CPU can run gives the portable kernel's bits, for
    /// row counts around each block height and widths that end inside a
    /// 16- and a 32-column block.
    #[test]
    fn every_kernel_gives_the_portable_bits() {
        for (k, n, rows) in [(37, 70, 19), (128, 384, 13), (5, 9, 6), (16, 16, 1)] {
            let (w, b, x) = (data(n * k, 4), data(n, 5), data(rows * k, 6));
            let l = PackedLinear::new(&w, Some(&b), n, k);
            let mut want = vec![0f32; rows * n];
            forward_body(&l, &x, rows, &mut want);
            #[cfg(target_arch = "x86_64")]
            {
                if std::arch::is_x86_feature_detected!("avx2")
                    && std::arch::is_x86_feature_detected!("fma")
                {
                    let mut y = vec![0f32; rows * n];
                    // SAFETY: the features were detected just above.
                    unsafe { forward_avx2(&l, &x, rows, &mut y) };
                    assert_eq!(y, want, "avx2 {k}x{n}x{rows}");
                }
                if std::arch::is_x86_feature_detected!("avx512f")
                    && std::arch::is_x86_feature_detected!("avx512vl")
                    && std::arch::is_x86_feature_detected!("fma")
                {
                    let mut y = vec![0f32; rows * n];
                    // SAFETY: the features were detected just above.
                    unsafe { forward_avx512(&l, &x, rows, &mut y) };
                    assert_eq!(y, want, "avx512 {k}x{n}x{rows}");
                }
            }
            let mut y = vec![0f32; rows * n];
            l.forward(&x, rows, &mut y);
            assert_eq!(y, want, "dispatched {k}x{n}x{rows} ({})", kernel_isa());
        }
    }
}
