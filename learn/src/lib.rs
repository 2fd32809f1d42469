//! wmnav's learning side: everything that reads the recorded dataset and
//! never touches the simulator or the renderer (this crate does not depend
//! on them, so the compiler keeps it so).
//!
//! - [`dataset`]: the `wmnav-dataset/1` files and the reader that cuts them
//!   into windows;
//! - [`features`]: the per-encoder feature caches;
//! - [`model_inputs`]: pooling, context building and goal encoding, the one
//!   code path shared by training, offline evaluation and the closed-loop
//!   agent;
//! - [`train`], [`pretrain`], [`reach_train`]: training runs (world models,
//!   tiny-dino, reach-vit) with logs, checkpoints and resume; [`interrupt`]
//!   the stop request (Ctrl-C) `train` checks between steps;
//! - [`motion`]: the classes of what the robot did over a window (backing,
//!   still, in place, fast, turning, cruising);
//! - [`offline`], [`probe`], [`stop_calibration`]: offline evaluation of
//!   planners, the encoder probe and the STOP threshold.
//!
//! The networks, losses and CEM themselves are in `wmnav-planner`.
//!
//! Read a recorded dataset and cut its first trajectory into training
//! windows:
//!
//! ```no_run
//! use wmnav_learn::dataset::{windows, Dataset, Split, WindowSpec};
//!
//! let ds = Dataset::open(std::path::Path::new("data/default")).unwrap();
//! let meta = ds.manifest(Split::Train).unwrap().trajectories.remove(0);
//! let traj = ds.load(&meta).unwrap();
//! let spec = WindowSpec { context: 3, future: 5, goal_offset: 5, stride: 1 };
//! println!("{} windows in {}", windows(&traj, spec).len(), meta.file);
//! ```

pub mod bench;
pub mod dataset;
pub mod error_calibration;
pub mod features;
pub mod input_error;
pub mod interrupt;
pub mod machine;
pub mod model_inputs;
pub mod motion;
pub mod offline;
pub mod pretrain;
pub mod probe;
pub mod progress;
pub mod reach_train;
pub mod stats;
pub mod stop_calibration;
pub mod train;
pub mod train_curve;
