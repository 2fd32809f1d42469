//! wmnav: a headless closed-loop testbed for image-goal navigation with
//! latent world models. This root crate wires the member crates together and
//! holds the orchestration the CLI runs: agents, executors, the episode
//! runner, scoring, suites, evaluation, reports and benchmarks.

pub mod agent;
pub mod bench;
pub mod episode;
pub mod eval;
pub mod executor;
pub mod features;
pub mod input_error;
pub mod machine;
pub mod model_inputs;
pub mod offline;
pub mod pretrain;
pub mod probe;
pub mod progress;
pub mod reach_train;
pub mod record;
pub mod report;
pub mod scoring;
pub mod stop_calibration;
pub mod suite;
pub mod table;
pub mod train;

pub use wmnav_planner as planner;
pub use wmnav_renderer as renderer;
pub use wmnav_scenes as scenes;
pub use wmnav_sim as sim;
