//! The simulated robot: a rapier2d world built from a scene, the Husky-like
//! body driven as a unicycle, collisions from contact events, and odometry.
//!
//! `sim` never renders. The occupancy grid and shortest paths live in
//! `wmnav_scenes` (scene geometry, needed by validation and generators); they
//! are re-exported here for the users of the simulator.

pub mod command;
pub mod odometry;
pub mod pose;
pub mod robot;
pub mod world;

pub use command::VelocityCommand;
pub use odometry::{Odometry, OdometryNoise};
pub use pose::Pose2;
pub use robot::RobotConfig;
pub use wmnav_scenes::occupancy::{OccupancyConfig, OccupancyGrid};
pub use wmnav_scenes::shortest_path::{shortest_path, GeodesicPath, PathError};
pub use world::{SimConfig, SimWorld, StepReport};
