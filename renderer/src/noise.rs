//! Seeded sensor noise: additive Gaussian noise per channel, as in the
//! Gaussian noise model of Habitat's challenge sensor configs.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::image::RgbImage;

/// Additive Gaussian pixel noise.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SensorNoise {
    /// Standard deviation in 8-bit levels (0 = off).
    pub std_levels: f32,
    /// Seed; each frame mixes in its own key, so a frame's noise does not depend on batching.
    pub seed: u64,
}

impl SensorNoise {
    /// Adds noise to `img`; `frame_key` identifies the frame (e.g. the step index).
    pub fn apply(&self, img: &mut RgbImage, frame_key: u64) {
        if self.std_levels <= 0.0 {
            return;
        }
        let mut rng =
            ChaCha8Rng::seed_from_u64(self.seed ^ frame_key.wrapping_mul(0x9e37_79b9_7f4a_7c15));
        for v in img.data.iter_mut() {
            let u1: f32 = rng.random_range(f32::EPSILON..1.0);
            let u2: f32 = rng.random_range(0.0..1.0);
            let g = (-2.0 * u1.ln()).sqrt() * (std::f32::consts::TAU * u2).cos();
            *v = (*v as f32 + g * self.std_levels).round().clamp(0.0, 255.0) as u8;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn noise_is_seeded_and_has_the_set_spread() {
        let n = SensorNoise {
            std_levels: 8.0,
            seed: 3,
        };
        let mut a = RgbImage::new(64, 64, [128, 128, 128]);
        let mut b = a.clone();
        n.apply(&mut a, 1);
        n.apply(&mut b, 1);
        assert_eq!(a, b);
        let mut c = RgbImage::new(64, 64, [128, 128, 128]);
        n.apply(&mut c, 2);
        assert_ne!(a, c);
        let m = a.data.iter().map(|v| *v as f64).sum::<f64>() / a.data.len() as f64;
        let var = a.data.iter().map(|v| (*v as f64 - m).powi(2)).sum::<f64>() / a.data.len() as f64;
        assert!((m - 128.0).abs() < 0.5, "mean {m}");
        assert!((var.sqrt() - 8.0).abs() < 0.4, "std {}", var.sqrt());
    }
}
