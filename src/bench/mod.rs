//! Benchmarks run by `wmnav bench ...`: they measure, they never assert.

pub mod data_bench;
pub mod episode_bench;
pub mod plan_bench;
pub mod render_bench;
pub mod sim_bench;
pub mod stats;
pub mod train_bench;
