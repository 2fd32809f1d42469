//! The `reach-vit` encoder's training: a ViT (DINOv2's layout, usually
//! started from tiny-dino) fine-tuned so that the planning cost on its
//! features, `1 - cos(pool(a), pool(b))`, follows how far apart the two
//! views' poses are (issue 14, item 7: "objectives built for goal reaching
//! on the recorded trajectories", in the spirit of VIP, whose embedding
//! distance is trained to be a goal-reaching cost).
//!
//! Training reads the recorder's poses (the robot's ground truth while
//! recording); the trained encoder sees images only, as every encoder, and
//! is judged on scenes it never saw.

pub mod loss;
pub mod net;
pub mod trainer;

pub use loss::{pose_distance, reach_target, ReachTarget};
pub use net::ReachNet;
pub use trainer::{ReachConfig, ReachScene, ReachState, ReachStep, ReachTrainer};
