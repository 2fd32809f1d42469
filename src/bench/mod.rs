//! Benchmarks run by `wmnav bench ...`: they measure, they never assert.
//! Those of the learning side (training steps, planning) are in
//! `wmnav-learn` and re-exported here.

pub mod data_bench;
pub mod episode_bench;
pub mod render_bench;
pub mod sim_bench;

pub use wmnav_learn::bench::{plan_bench, train_bench};
pub use wmnav_learn::stats;
