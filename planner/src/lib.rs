//! wmnav's planning side. It knows nothing of the simulator or the renderer:
//! it sees images, feature tensors and action vectors only.
//!
//! SE(2) body-frame actions and their dead reckoning (`se2`), the unicycle
//! prior that CEM samples from and the random agent drives with
//! (`unicycle_prior`), the frozen encoders (`encoder`), the world model with
//! its losses and training (`wm`), CEM (`cem`), planning with a world model
//! (`latent_planner`) and the offline metrics (`metrics`).

pub mod cem;
pub mod dino;
pub mod encoder;
pub mod latent_planner;
pub mod metrics;
pub mod reach;
pub mod se2;
pub mod unicycle_prior;
pub mod wm;

pub use cem::{Cem, CemConfig, CemPlan, CemSearch};
pub use latent_planner::{LatentPlanner, ModelError, WorldModel};
pub use se2::{Action, Waypoint};
pub use unicycle_prior::UnicyclePrior;
pub use wm::losses::GoalCost;
