//! The simulated robot: a rapier2d world built from a scene, the Husky-like
//! body driven as a unicycle, collisions from contact events, and odometry.
//!
//! `sim` never renders. The occupancy grid and shortest paths are scene
//! geometry and live in `wmnav_scenes` (validation and the generators need
//! them); so does the pose, `wmnav_scenes::Pose2`, which this crate's API
//! takes and returns and so re-exports.
//!
//! Drive the robot for one step from an episode's start:
//!
//! ```
//! use wmnav_scenes::{load_scene, ValidateConfig};
//! use wmnav_sim::{Pose2, SimConfig, SimWorld, VelocityCommand};
//!
//! let file = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenes/library/office.toml");
//! let scene = load_scene(&file, &ValidateConfig::default()).unwrap();
//! let start = Pose2::from_scene(&scene.episodes[0].start);
//! let mut world = SimWorld::new(&scene, start, SimConfig::default());
//! let report = world.step(VelocityCommand { v: 0.5, omega: 0.0 });
//! assert!(!report.collided);
//! assert!((report.pose.x - start.x).hypot(report.pose.y - start.y) > 0.05);
//! ```

pub mod command;
pub mod odometry;
pub mod pose;
pub mod robot;
pub mod world;

pub use command::VelocityCommand;
pub use odometry::{Odometry, OdometryNoise};
pub use pose::Pose2;
pub use robot::RobotConfig;
pub use world::{SimConfig, SimWorld, StepReport};
