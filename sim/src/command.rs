//! Unicycle velocity commands and the limiter that applies speed and acceleration bounds.

use serde::{Deserialize, Serialize};

use crate::robot::RobotConfig;

/// Commanded body velocities: forward speed (m/s) and yaw rate (rad/s). A
/// unicycle has no lateral velocity.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct VelocityCommand {
    /// Forward speed, m/s (negative drives backwards).
    pub v: f64,
    /// Yaw rate, rad/s, counter-clockwise.
    pub omega: f64,
}

impl VelocityCommand {
    /// A command.
    pub fn new(v: f64, omega: f64) -> Self {
        VelocityCommand { v, omega }
    }
    /// Stand still.
    pub const STOP: VelocityCommand = VelocityCommand { v: 0.0, omega: 0.0 };
}

/// The velocity the drive actually delivers: the command clamped to the speed
/// limits, reached at no more than the acceleration limits.
pub(crate) fn limited(
    current: VelocityCommand,
    target: VelocityCommand,
    robot: &RobotConfig,
    dt: f64,
) -> VelocityCommand {
    let tv = target
        .v
        .clamp(-robot.max_linear_speed, robot.max_linear_speed);
    let tw = target
        .omega
        .clamp(-robot.max_angular_speed, robot.max_angular_speed);
    let dv = robot.max_linear_accel * dt;
    let dw = robot.max_angular_accel * dt;
    VelocityCommand {
        v: current.v + (tv - current.v).clamp(-dv, dv),
        omega: current.omega + (tw - current.omega).clamp(-dw, dw),
    }
}
