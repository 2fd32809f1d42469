//! Executors: turn the first action of a plan into the wheel command held for
//! one step. `direct` tracks the waypoint; `guarded` is the stand-in for the
//! paper's Nav2 stage (appendix C): it sweeps the body along the motion with
//! parry2d shape casts (through the step and the braking after it) and falls
//! back to 75 %, 50 %, 25 %, 10 % of it before declaring the waypoint blocked,
//! in which case the robot brakes to a stop.

use serde::{Deserialize, Serialize};
use wmnav_planner::Action;
use wmnav_sim::{RobotConfig, SimWorld, VelocityCommand};

/// Which executor.
#[derive(
    Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize, clap::ValueEnum,
)]
#[serde(rename_all = "lowercase")]
pub enum ExecutorKind {
    /// Track the waypoint, no safety.
    Direct,
    /// Check the motion against obstacles, shorten it or refuse it.
    #[default]
    Guarded,
}

impl ExecutorKind {
    /// Lowercase name.
    pub fn as_str(self) -> &'static str {
        match self {
            ExecutorKind::Direct => "direct",
            ExecutorKind::Guarded => "guarded",
        }
    }
}

/// Fractions of the waypoint the guarded executor tries, in order (paper appendix C).
pub const GUARDED_FRACTIONS: [f64; 5] = [1.0, 0.75, 0.5, 0.25, 0.1];

/// Margin around the body kept by the guarded executor's sweep, m.
pub const GUARD_MARGIN: f64 = 0.05;

/// What the executor decided.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Execution {
    /// The command held for the step.
    pub command: VelocityCommand,
    /// Fraction of the waypoint executed (0 when blocked).
    pub fraction: f64,
    /// Whether the guarded executor refused every fallback.
    pub blocked: bool,
}

/// The arc of `action` as a command within the robot's limits, keeping its curvature.
pub fn command_for(action: &Action, dt: f64, robot: &RobotConfig) -> VelocityCommand {
    let (v, w) = action.to_unicycle(dt);
    let k = 1f64
        .min(robot.max_linear_speed / v.abs().max(1e-12))
        .min(robot.max_angular_speed / w.abs().max(1e-12));
    VelocityCommand::new(v * k, w * k)
}

/// Decides the command for one step.
pub fn execute(kind: ExecutorKind, sim: &SimWorld, action: &Action) -> Execution {
    let cfg = sim.config();
    let dt = cfg.step_dt;
    match kind {
        ExecutorKind::Direct => Execution {
            command: command_for(action, dt, &cfg.robot),
            fraction: 1.0,
            blocked: false,
        },
        ExecutorKind::Guarded => {
            for &k in &GUARDED_FRACTIONS {
                let command = command_for(&action.scaled(k), dt, &cfg.robot);
                if sim
                    .first_contact_along(command, GUARD_MARGIN, true)
                    .is_none()
                {
                    return Execution {
                        command,
                        fraction: k,
                        blocked: false,
                    };
                }
            }
            Execution {
                command: VelocityCommand::STOP,
                fraction: 0.0,
                blocked: true,
            }
        }
    }
}
