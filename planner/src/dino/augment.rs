//! DINO's multi-crop views (Caron et al. 2021, section 3.1 and appendix):
//! random resized crops (global: a large share of the frame; local: a small
//! one), colour jitter, grey-scale, Gaussian blur and solarisation, on RGB8
//! frames, every choice drawn from the caller's seeded generator.

use rand::RngExt;
use rand_chacha::ChaCha8Rng;

use super::config::CropConfig;

/// One RGB8 square image, `size * size * 3` bytes.
#[derive(Clone, Debug, PartialEq)]
pub struct View {
    /// Side in pixels.
    pub size: usize,
    /// Pixels, row-major.
    pub data: Vec<u8>,
}

/// Which of DINO's per-view photometric settings apply (its two global views
/// differ: the first is always blurred, the second rarely, and only the
/// second is solarised).
#[derive(Clone, Copy, Debug)]
pub enum ViewKind {
    /// The first global view.
    Global1,
    /// The second global view.
    Global2,
    /// A local view.
    Local,
}

/// A random resized crop of an RGB8 `w x h` frame to `out x out` (bilinear):
/// area share in `scale`, aspect ratio log-uniform in [3/4, 4/3], as
/// torchvision's `RandomResizedCrop`.
pub fn random_resized_crop(
    frame: &[u8],
    (w, h): (usize, usize),
    out: usize,
    scale: (f64, f64),
    rng: &mut ChaCha8Rng,
) -> Vec<u8> {
    let area = (w * h) as f64;
    let (mut cw, mut ch) = (w as f64, h as f64);
    for _ in 0..10 {
        let s = rng.random_range(scale.0..=scale.1) * area;
        let r = rng.random_range((0.75f64).ln()..=(4.0f64 / 3.0).ln()).exp();
        let (tw, th) = ((s * r).sqrt(), (s / r).sqrt());
        if tw <= w as f64 && th <= h as f64 {
            (cw, ch) = (tw, th);
            break;
        }
    }
    let x0 = rng.random_range(0.0..=(w as f64 - cw).max(0.0));
    let y0 = rng.random_range(0.0..=(h as f64 - ch).max(0.0));
    let mut img = vec![0u8; out * out * 3];
    for y in 0..out {
        let sy = (y0 + (y as f64 + 0.5) * ch / out as f64 - 0.5).clamp(0.0, (h - 1) as f64);
        let (ya, fy) = (sy.floor() as usize, sy - sy.floor());
        let yb = (ya + 1).min(h - 1);
        for x in 0..out {
            let sx = (x0 + (x as f64 + 0.5) * cw / out as f64 - 0.5).clamp(0.0, (w - 1) as f64);
            let (xa, fx) = (sx.floor() as usize, sx - sx.floor());
            let xb = (xa + 1).min(w - 1);
            for c in 0..3 {
                let at = |yy: usize, xx: usize| frame[(yy * w + xx) * 3 + c] as f64;
                let v = (at(ya, xa) * (1.0 - fx) + at(ya, xb) * fx) * (1.0 - fy)
                    + (at(yb, xa) * (1.0 - fx) + at(yb, xb) * fx) * fy;
                img[(y * out + x) * 3 + c] = v.round().clamp(0.0, 255.0) as u8;
            }
        }
    }
    img
}

/// Colour jitter in torchvision's order (brightness, contrast, saturation,
/// hue), each factor drawn uniformly: brightness and contrast in
/// `1 +- strength`, saturation in `1 +- saturation`, hue a rotation of up to
/// `hue` turns in the YIQ chroma plane. Works on [0, 1] floats in place.
fn colour_jitter(px: &mut [f32], cfg: &CropConfig, rng: &mut ChaCha8Rng) {
    let b = rng.random_range(1.0 - cfg.brightness..=1.0 + cfg.brightness) as f32;
    let c = rng.random_range(1.0 - cfg.contrast..=1.0 + cfg.contrast) as f32;
    let s = rng.random_range(1.0 - cfg.saturation..=1.0 + cfg.saturation) as f32;
    let hue = rng.random_range(-cfg.hue..=cfg.hue) * std::f64::consts::TAU;
    for v in px.iter_mut() {
        *v = (*v * b).clamp(0.0, 1.0);
    }
    let grey = |p: &[f32]| 0.299 * p[0] + 0.587 * p[1] + 0.114 * p[2];
    let mean = px.chunks(3).map(grey).sum::<f32>() / (px.len() / 3).max(1) as f32;
    for v in px.iter_mut() {
        *v = ((*v - mean) * c + mean).clamp(0.0, 1.0);
    }
    let (sin, cos) = (hue.sin() as f32, hue.cos() as f32);
    for p in px.chunks_mut(3) {
        let g = grey(p);
        for v in p.iter_mut() {
            *v = ((*v - g) * s + g).clamp(0.0, 1.0);
        }
        // Hue: rotate the chroma (I, Q) of YIQ, keep the luma Y.
        let y = 0.299 * p[0] + 0.587 * p[1] + 0.114 * p[2];
        let i = 0.596 * p[0] - 0.274 * p[1] - 0.322 * p[2];
        let q = 0.211 * p[0] - 0.523 * p[1] + 0.312 * p[2];
        let (i, q) = (i * cos - q * sin, i * sin + q * cos);
        p[0] = (y + 0.956 * i + 0.621 * q).clamp(0.0, 1.0);
        p[1] = (y - 0.272 * i - 0.647 * q).clamp(0.0, 1.0);
        p[2] = (y - 1.106 * i + 1.703 * q).clamp(0.0, 1.0);
    }
}

/// Separable Gaussian blur of a square `n x n` RGB image in place (clamped borders).
fn gaussian_blur(px: &mut [f32], n: usize, sigma: f64) {
    let r = (3.0 * sigma).ceil() as isize;
    let k: Vec<f32> = (-r..=r)
        .map(|i| (-(i * i) as f64 / (2.0 * sigma * sigma)).exp() as f32)
        .collect();
    let sum: f32 = k.iter().sum();
    let k: Vec<f32> = k.iter().map(|v| v / sum).collect();
    let mut tmp = vec![0f32; px.len()];
    let clamp = |v: isize| v.clamp(0, n as isize - 1) as usize;
    for y in 0..n {
        for x in 0..n {
            for c in 0..3 {
                tmp[(y * n + x) * 3 + c] = (-r..=r)
                    .map(|i| k[(i + r) as usize] * px[(y * n + clamp(x as isize + i)) * 3 + c])
                    .sum();
            }
        }
    }
    for y in 0..n {
        for x in 0..n {
            for c in 0..3 {
                px[(y * n + x) * 3 + c] = (-r..=r)
                    .map(|i| k[(i + r) as usize] * tmp[(clamp(y as isize + i) * n + x) * 3 + c])
                    .sum();
            }
        }
    }
}

/// One augmented view of a frame (DINO's `DataAugmentationDINO`, without
/// horizontal flips; see `CropConfig::flip`).
pub fn augment(
    frame: &[u8],
    (w, h): (usize, usize),
    kind: ViewKind,
    cfg: &CropConfig,
    rng: &mut ChaCha8Rng,
) -> View {
    let (size, scale) = match kind {
        ViewKind::Global1 | ViewKind::Global2 => (cfg.global_size, cfg.global_scale),
        ViewKind::Local => (cfg.local_size, cfg.local_scale),
    };
    let crop = random_resized_crop(frame, (w, h), size, scale, rng);
    let mut px: Vec<f32> = crop.iter().map(|&v| v as f32 / 255.0).collect();
    if cfg.flip && rng.random_bool(0.5) {
        for y in 0..size {
            for x in 0..size / 2 {
                for c in 0..3 {
                    px.swap((y * size + x) * 3 + c, (y * size + size - 1 - x) * 3 + c);
                }
            }
        }
    }
    if rng.random_bool(cfg.jitter_p) {
        colour_jitter(&mut px, cfg, rng);
    }
    if rng.random_bool(cfg.grey_p) {
        for p in px.chunks_mut(3) {
            let g = 0.299 * p[0] + 0.587 * p[1] + 0.114 * p[2];
            p.fill(g);
        }
    }
    let blur_p = match kind {
        ViewKind::Global1 => 1.0,
        ViewKind::Global2 => 0.1,
        ViewKind::Local => 0.5,
    };
    if rng.random_bool(blur_p) {
        // DINO draws sigma in [0.1, 2] px at 224 px; scaled to this view's size.
        let s = rng.random_range(0.1..=2.0) * size as f64 / 224.0;
        if s > 0.05 {
            gaussian_blur(&mut px, size, s.max(0.1));
        }
    }
    if matches!(kind, ViewKind::Global2) && rng.random_bool(0.2) {
        for v in px.iter_mut() {
            if *v >= 0.5 {
                *v = 1.0 - *v;
            }
        }
    }
    View {
        size,
        data: px
            .iter()
            .map(|v| (v * 255.0).round().clamp(0.0, 255.0) as u8)
            .collect(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn frame(w: usize, h: usize) -> Vec<u8> {
        (0..w * h * 3)
            .map(|i| ((i * 7 + i / 31) % 256) as u8)
            .collect()
    }

    #[test]
    fn full_scale_crop_of_same_size_is_the_frame() {
        let f = frame(16, 16);
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        // Scale 1 and a square frame: the aspect ratio draw must give a full crop
        // for the area to fit, so some tries fail and the fallback is the frame.
        let c = random_resized_crop(&f, (16, 16), 16, (1.0, 1.0), &mut rng);
        let diff: i32 = c
            .iter()
            .zip(&f)
            .map(|(a, b)| (*a as i32 - *b as i32).abs())
            .max()
            .unwrap();
        assert!(
            diff <= 1,
            "a full crop at the same size resamples to itself, max diff {diff}"
        );
    }

    #[test]
    fn views_are_seeded_and_sized() {
        let f = frame(96, 96);
        let cfg = CropConfig::default();
        let a = augment(
            &f,
            (96, 96),
            ViewKind::Global1,
            &cfg,
            &mut ChaCha8Rng::seed_from_u64(3),
        );
        let b = augment(
            &f,
            (96, 96),
            ViewKind::Global1,
            &cfg,
            &mut ChaCha8Rng::seed_from_u64(3),
        );
        let c = augment(
            &f,
            (96, 96),
            ViewKind::Global1,
            &cfg,
            &mut ChaCha8Rng::seed_from_u64(4),
        );
        assert_eq!(a, b);
        assert_ne!(a, c);
        assert_eq!(a.data.len(), cfg.global_size * cfg.global_size * 3);
        let l = augment(
            &f,
            (96, 96),
            ViewKind::Local,
            &cfg,
            &mut ChaCha8Rng::seed_from_u64(3),
        );
        assert_eq!(l.size, cfg.local_size);
    }

    #[test]
    fn blur_keeps_a_flat_image_and_smooths_an_edge() {
        let n = 8;
        let mut flat = vec![0.25f32; n * n * 3];
        gaussian_blur(&mut flat, n, 1.0);
        assert!(flat.iter().all(|v| (v - 0.25).abs() < 1e-6));
        let mut edge: Vec<f32> = (0..n * n * 3)
            .map(|i| if (i / 3) % n < n / 2 { 0.0 } else { 1.0 })
            .collect();
        gaussian_blur(&mut edge, n, 1.0);
        let left = edge[(3 * n + n / 2 - 1) * 3];
        let right = edge[(3 * n + n / 2) * 3];
        assert!(left > 0.1 && right < 0.9 && left < right, "{left} {right}");
    }
}
