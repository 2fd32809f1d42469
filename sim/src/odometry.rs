//! Dead-reckoned odometry from the body's motion, with an optional seeded noise model.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::pose::Pose2;

/// Odometry noise: each tick's travelled distance and rotation are scaled by
/// `1 + N(0, std^2)`. Zero (the default) gives exact odometry.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OdometryNoise {
    /// Relative standard deviation of travelled distance.
    pub linear_std: f64,
    /// Relative standard deviation of rotation.
    pub angular_std: f64,
}

/// Integrates body-frame motion into an odometry pose.
#[derive(Clone, Debug)]
pub struct Odometry {
    pose: Pose2,
    noise: OdometryNoise,
    rng: ChaCha8Rng,
}

impl Odometry {
    /// Starts at `pose` with a noise model seeded by `seed`.
    pub fn new(pose: Pose2, noise: OdometryNoise, seed: u64) -> Self {
        Odometry {
            pose,
            noise,
            rng: ChaCha8Rng::seed_from_u64(seed),
        }
    }

    /// The current estimate.
    pub fn pose(&self) -> Pose2 {
        self.pose
    }

    /// Adds a motion measured between two true poses.
    pub fn integrate(&mut self, before: Pose2, after: Pose2) {
        // Body-frame increment of the true motion.
        let (s, c) = before.yaw.sin_cos();
        let dx = after.x - before.x;
        let dy = after.y - before.y;
        let fwd = c * dx + s * dy;
        let lat = -s * dx + c * dy;
        let dth = crate::pose::wrap_angle(after.yaw - before.yaw);
        let kl = 1.0 + self.noise.linear_std * gaussian(&mut self.rng);
        let ka = 1.0 + self.noise.angular_std * gaussian(&mut self.rng);
        let (fwd, lat, dth) = (fwd * kl, lat * kl, dth * ka);
        let (s, c) = self.pose.yaw.sin_cos();
        self.pose = Pose2::new(
            self.pose.x + c * fwd - s * lat,
            self.pose.y + s * fwd + c * lat,
            self.pose.yaw + dth,
        );
    }
}

/// A standard normal sample (Box-Muller), so the stream depends only on the seed.
pub(crate) fn gaussian(rng: &mut ChaCha8Rng) -> f64 {
    use rand::RngExt;
    let u1: f64 = rng.random_range(f64::EPSILON..1.0);
    let u2: f64 = rng.random_range(0.0..1.0);
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}
