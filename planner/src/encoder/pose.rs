//! The privileged `pose` encoder, for diagnosis only: features computed
//! from the robot's true pose instead of its image, so a world model
//! trained on them shows what the predictor and CEM reach with perfect
//! perception (and so separates model and planner failures from encoder
//! failures). Never a default; reports mark it privileged like the oracle.
//!
//! Layout: a 2 x 2 token grid like a camera's, each token the random
//! Fourier features of the world position of one point in front of the
//! robot (row 0 far, row 1 near; column 0 left, column 1 right, see
//! [`POSE_POINTS`]), all tokens with the same frequencies. The inner
//! product of two such features approximates a Gaussian-mixture kernel
//! between the points (length scales [`POSE_LENGTH_SCALES`]), and so does
//! that of their means over tokens, which is what the planning cost
//! compares: the cost falls smoothly as position and heading approach the
//! goal's.

use crate::unicycle_prior::gaussian;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Feature width D.
pub const POSE_DIM: usize = 128;
/// Token grid (rows, cols).
pub const POSE_GRID: (usize, usize) = (2, 2);
/// The points (forward, left) in metres in the robot frame, one per token, row-major.
pub const POSE_POINTS: [(f64, f64); 4] = [(1.5, 0.75), (1.5, -0.75), (0.5, 0.5), (0.5, -0.5)];
/// Length scales (m) of the frequencies, used in turn.
pub const POSE_LENGTH_SCALES: [f64; 4] = [0.5, 1.0, 2.0, 4.0];
/// Seed of the frequencies and phases (fixed: the encoder has no weights file).
const POSE_SEED: u64 = 0x905e;

/// Random Fourier features of points ahead of the robot.
#[derive(Clone, Debug)]
pub struct PoseEncoder {
    /// Frequencies `[D][2]` (rad/m) and phases `[D]`.
    freqs: Vec<[f64; 2]>,
    phases: Vec<f64>,
}

impl Default for PoseEncoder {
    fn default() -> Self {
        Self::new()
    }
}

impl PoseEncoder {
    /// The encoder (always the same frequencies).
    pub fn new() -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(POSE_SEED);
        let mut freqs = Vec::with_capacity(POSE_DIM);
        let mut phases = Vec::with_capacity(POSE_DIM);
        for i in 0..POSE_DIM {
            let l = POSE_LENGTH_SCALES[i % POSE_LENGTH_SCALES.len()];
            freqs.push([gaussian(&mut rng) / l, gaussian(&mut rng) / l]);
            phases.push(rng.random_range(0.0..std::f64::consts::TAU));
        }
        PoseEncoder { freqs, phases }
    }

    /// Its name, as stored with feature caches and models.
    pub fn name(&self) -> &'static str {
        "pose"
    }

    /// Identifies the layout and frequencies.
    pub fn fingerprint(&self) -> String {
        "pose-rff-v1".into()
    }

    /// Features `[4 * D]` (tokens row-major) of the pose `(x, y, yaw)` in metres and radians.
    pub fn features(&self, pose: [f64; 3]) -> Vec<f32> {
        let (s, c) = pose[2].sin_cos();
        let mut out = Vec::with_capacity(POSE_POINTS.len() * POSE_DIM);
        for (f, l) in POSE_POINTS {
            let px = pose[0] + c * f - s * l;
            let py = pose[1] + s * f + c * l;
            for (w, b) in self.freqs.iter().zip(&self.phases) {
                out.push((std::f64::consts::SQRT_2 * (w[0] * px + w[1] * py + b).cos()) as f32);
            }
        }
        out
    }

    /// The planning cost's `pool` of a pose's features: their mean over
    /// tokens, scaled to unit norm (so `1 - dot` of two is the cost).
    pub fn pooled(&self, pose: [f64; 3]) -> Vec<f64> {
        let f = self.features(pose);
        let tokens = f.len() / POSE_DIM;
        let mut m: Vec<f64> = (0..POSE_DIM)
            .map(|k| {
                (0..tokens)
                    .map(|t| f64::from(f[t * POSE_DIM + k]))
                    .sum::<f64>()
                    / tokens as f64
            })
            .collect();
        let n = m.iter().map(|x| x * x).sum::<f64>().sqrt() + 1e-8;
        m.iter_mut().for_each(|x| *x /= n);
        m
    }

    /// The planning cost `1 - cos(pool(end), goal)` of the pose reached by
    /// moving `(dx, dy, dtheta)` in the robot frame of `from`; `goal` is a
    /// [`PoseEncoder::pooled`] vector. The cost of the `cem-dynamics`
    /// agent and offline reference (a perfect predictor on this encoder).
    pub fn cost_after(
        &self,
        from: [f64; 3],
        (dx, dy, dtheta): (f64, f64, f64),
        goal: &[f64],
    ) -> f64 {
        let (s, c) = from[2].sin_cos();
        let end = [
            from[0] + c * dx - s * dy,
            from[1] + s * dx + c * dy,
            from[2] + dtheta,
        ];
        1.0 - self
            .pooled(end)
            .iter()
            .zip(goal)
            .map(|(a, b)| a * b)
            .sum::<f64>()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pooled_cos(a: &[f32], b: &[f32]) -> f64 {
        let mean = |v: &[f32]| -> Vec<f64> {
            (0..POSE_DIM)
                .map(|k| (0..4).map(|t| v[t * POSE_DIM + k] as f64).sum::<f64>() / 4.0)
                .collect()
        };
        let (a, b) = (mean(a), mean(b));
        let dot: f64 = a.iter().zip(&b).map(|(x, y)| x * y).sum();
        let n = |v: &[f64]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
        dot / (n(&a) * n(&b))
    }

    #[test]
    fn the_pooled_similarity_falls_with_distance_and_heading() {
        let e = PoseEncoder::new();
        let goal = e.features([3.0, 2.0, 0.3]);
        assert_eq!(goal.len(), 4 * POSE_DIM);
        let sims: Vec<f64> = [0.0, 0.5, 1.0, 2.0, 3.0]
            .iter()
            .map(|d| pooled_cos(&e.features([3.0 - d, 2.0, 0.3]), &goal))
            .collect();
        assert!((sims[0] - 1.0).abs() < 1e-6);
        assert!(sims.windows(2).all(|w| w[1] < w[0]), "{sims:?}");
        let turned = pooled_cos(&e.features([3.0, 2.0, 0.3 + 1.0]), &goal);
        assert!(turned < 0.9, "a 1-rad heading change is visible: {turned}");
        // Deterministic: the same frequencies every time.
        assert_eq!(
            PoseEncoder::new().features([1.0, 2.0, 3.0]),
            e.features([1.0, 2.0, 3.0])
        );
    }
}
