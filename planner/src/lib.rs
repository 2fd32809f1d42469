//! wmnav's planning side. It knows nothing of the simulator or the renderer:
//! it sees images, feature tensors and action vectors only.
//!
//! Now: SE(2) body-frame actions and their dead reckoning (`se2`), the
//! unicycle prior that CEM samples from and the random agent drives with
//! (`unicycle_prior`), and the frozen encoders (`encoder`). To come (issues
//! 6-7): the world model, its losses and training, CEM and the offline metrics.

pub mod encoder;
pub mod se2;
pub mod unicycle_prior;
pub mod wm;

pub use se2::{Action, Waypoint};
pub use unicycle_prior::UnicyclePrior;
