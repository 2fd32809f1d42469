//! wmnav: a headless closed-loop testbed for image-goal navigation with
//! latent world models. This root crate wires the member crates together and
//! holds the orchestration the CLI runs (benchmarks now; episodes, recording
//! and evaluation as they arrive).

pub mod bench;
pub mod machine;

pub use wmnav_renderer as renderer;
pub use wmnav_scenes as scenes;
pub use wmnav_sim as sim;
