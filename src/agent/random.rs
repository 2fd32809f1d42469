//! The random agent: samples plans from the same unicycle prior CEM samples
//! from, and never stops. The lower bound of the testbed.

use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use wmnav_planner::UnicyclePrior;

use super::{Agent, Decision, EpisodeStart, Observation};

/// Settings of the random agent.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RandomConfig {
    /// The prior.
    pub prior: UnicyclePrior,
}

/// Plans drawn from the unicycle prior.
pub struct RandomAgent {
    config: RandomConfig,
    rng: ChaCha8Rng,
}

impl RandomAgent {
    /// A random agent.
    pub fn new(config: RandomConfig) -> Self {
        RandomAgent {
            config,
            rng: UnicyclePrior::rng(0),
        }
    }
}

impl Agent for RandomAgent {
    fn reads_frames(&self) -> bool {
        false
    }
    fn name(&self) -> String {
        "random".to_string()
    }
    fn reset(&mut self, start: &EpisodeStart<'_>) {
        self.rng = UnicyclePrior::rng(start.seed);
    }
    fn act(&mut self, _obs: &Observation<'_>) -> Decision {
        Decision::Plan(self.config.prior.sample(&mut self.rng, 6))
    }
}
