//! Figures over a group of episodes: success rate with its 95 % Wilson
//! interval, mean SPL and SoftSPL, collision rate, mean steps.

use serde::{Deserialize, Serialize};

use crate::episode::EpisodeResult;
use crate::scoring::wilson_interval;

/// Figures over a group of episodes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Aggregate {
    /// Episodes.
    pub episodes: usize,
    /// Successful episodes.
    pub successes: usize,
    /// successes / episodes.
    pub success_rate: f64,
    /// 95 % Wilson interval, low end.
    pub success_ci_low: f64,
    /// 95 % Wilson interval, high end.
    pub success_ci_high: f64,
    /// Mean SPL.
    pub mean_spl: f64,
    /// Mean SoftSPL.
    pub mean_soft_spl: f64,
    /// Fraction of episodes with at least one collision.
    pub collision_rate: f64,
    /// Mean steps.
    pub mean_steps: f64,
}

impl Aggregate {
    /// Aggregates results.
    pub fn of<'a>(results: impl IntoIterator<Item = &'a EpisodeResult>) -> Self {
        let rs: Vec<&EpisodeResult> = results.into_iter().collect();
        let n = rs.len();
        let k = rs.iter().filter(|r| r.success).count();
        let mean = |f: &dyn Fn(&EpisodeResult) -> f64| {
            if n == 0 {
                0.0
            } else {
                rs.iter().map(|r| f(r)).sum::<f64>() / n as f64
            }
        };
        let (lo, hi) = wilson_interval(k, n);
        Aggregate {
            episodes: n,
            successes: k,
            success_rate: if n == 0 { 0.0 } else { k as f64 / n as f64 },
            success_ci_low: lo,
            success_ci_high: hi,
            mean_spl: mean(&|r| r.spl),
            mean_soft_spl: mean(&|r| r.soft_spl),
            collision_rate: mean(&|r| if r.collisions > 0 { 1.0 } else { 0.0 }),
            mean_steps: mean(&|r| r.steps as f64),
        }
    }
}
