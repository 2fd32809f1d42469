//! Benchmarks of the learning side (`wmnav bench train`, `wmnav bench plan`):
//! they measure, they never assert.

pub mod noise;
pub mod plan_bench;
pub mod train_bench;
