//! Seeded Gaussian tensors for the benchmarks' inputs. candle's
//! `Tensor::randn` draws from an unseeded generator; a benchmark's inputs
//! repeat from run to run like everything else (ARCHITECTURE.md).

use candle_core::{Device, Shape, Tensor};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use wmnav_planner::unicycle_prior::gaussian;

/// A CPU tensor of independent N(0, std^2) draws from `seed`.
pub fn normal(shape: impl Into<Shape>, std: f32, seed: u64) -> candle_core::Result<Tensor> {
    let shape = shape.into();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let v: Vec<f32> = (0..shape.elem_count())
        .map(|_| gaussian(&mut rng) as f32 * std)
        .collect();
    Tensor::from_vec(v, shape, &Device::Cpu)
}
