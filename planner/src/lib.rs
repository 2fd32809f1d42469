//! wmnav's planning side. It knows nothing of the simulator or the renderer:
//! it sees images, feature tensors and action vectors only.
//!
//! SE(2) body-frame actions and their dead reckoning (`se2`), the unicycle
//! prior that CEM samples from and the random agent drives with
//! (`unicycle_prior`), the frozen encoders (`encoder`), the world model with
//! its losses and training (`wm`), CEM (`cem`), planning with a world model
//! (`latent_planner`) and the offline metrics (`metrics`).
//!
//! CEM with the paper's settings over any cost of action sequences; here,
//! the distance of the dead-reckoned end point from a point 1.5 m ahead
//! (a world model's cost is `latent_planner::plan_costs`):
//!
//! ```
//! use wmnav_planner::se2::dead_reckon;
//! use wmnav_planner::{Cem, CemConfig, UnicyclePrior};
//!
//! let mut cem = Cem::new(CemConfig::default()).unwrap();
//! let mut rng = UnicyclePrior::rng(0);
//! let plan = cem
//!     .plan(&mut rng, |plans| {
//!         Ok::<_, ()>(
//!             plans
//!                 .iter()
//!                 .map(|p| {
//!                     let end = dead_reckon(p).pop().unwrap();
//!                     ((end.x - 1.5).powi(2) + end.y.powi(2)).sqrt()
//!                 })
//!                 .collect(),
//!         )
//!     })
//!     .unwrap();
//! let end = dead_reckon(&plan.actions).pop().unwrap();
//! assert!((end.x - 1.5).abs() < 0.3 && end.y.abs() < 0.3, "{end:?}");
//! ```

pub mod cem;
pub mod cost_head;
pub mod dino;
pub mod encoder;
pub mod error_cost;
pub mod latent_planner;
pub mod metrics;
pub mod nn;
pub mod reach;
pub mod se2;
pub mod unicycle_prior;
pub mod wm;

pub use cem::{Cem, CemConfig, CemPlan, CemSearch, Execute};
pub use latent_planner::{LatentPlanner, ModelError, WorldModel};
pub use se2::{Action, Waypoint};
pub use unicycle_prior::UnicyclePrior;
pub use wm::losses::GoalCost;

/// serde's `skip_serializing_if` for a setting whose default is 0: files
/// and reports written before the setting existed stay byte for byte the
/// same while it is left at 0.
pub fn is_zero(x: &f64) -> bool {
    *x == 0.0
}
