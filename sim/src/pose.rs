//! The simulator's pose: the workspace's one runtime pose type, defined in
//! `wmnav-scenes` and part of this crate's API (`SimWorld::new` takes one).

pub use wmnav_scenes::{wrap_angle, Pose2};
