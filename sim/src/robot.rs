//! The Husky A200-like body: footprint, mass, speed and acceleration limits.

use serde::{Deserialize, Serialize};
use wmnav_scenes::Footprint;

/// Physical limits of the robot (DESIGN.md "Robot and camera").
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotConfig {
    /// Body rectangle, 0.99 x 0.67 m for the Husky A200.
    pub footprint: Footprint,
    /// Mass in kg (Husky A200: 50 kg).
    pub mass: f64,
    /// Maximum forward speed, m/s (Husky A200: 1.0).
    pub max_linear_speed: f64,
    /// Maximum yaw rate, rad/s (DESIGN.md: 1.5).
    pub max_angular_speed: f64,
    /// Linear acceleration limit, m/s^2 (3.0 as in Clearpath's husky_control config).
    pub max_linear_accel: f64,
    /// Angular acceleration limit, rad/s^2 (6.0 as in Clearpath's husky_control config).
    pub max_angular_accel: f64,
}

impl Default for RobotConfig {
    fn default() -> Self {
        RobotConfig {
            footprint: Footprint::HUSKY,
            mass: 50.0,
            max_linear_speed: 1.0,
            max_angular_speed: 1.5,
            max_linear_accel: 3.0,
            max_angular_accel: 6.0,
        }
    }
}
