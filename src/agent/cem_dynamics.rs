//! The `cem-dynamics` agent, for diagnosis only: CEM exactly as the `wm`
//! agent runs it (same prior, budget, warm start, cost), but each candidate
//! is scored by dead-reckoning it from the true pose (perfect dynamics) and
//! comparing the privileged `pose` features of where it ends with the
//! goal's: `1 - cos(pool(features(end)), pool(features(goal)))`. It is the
//! `wm` agent with a perfect predictor and a perfect `pose` encoder, so it
//! separates what the cost and the search can reach from what the learned
//! predictor loses. Privileged (reads the true pose and the goal pose).

use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use wmnav_planner::encoder::PoseEncoder;
use wmnav_planner::se2::dead_reckon;
use wmnav_planner::{Cem, CemConfig, UnicyclePrior};

use super::{Agent, Decision, EpisodeStart, Observation};

/// Settings of the `cem-dynamics` agent.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CemDynamicsConfig {
    /// CEM settings (defaults: the paper's, as for `wm`).
    pub cem: CemConfig,
}

/// CEM on the true dynamics with the pose-feature cost.
pub struct CemDynamicsAgent {
    cem: Cem,
    encoder: PoseEncoder,
    rng: ChaCha8Rng,
}

impl CemDynamicsAgent {
    /// The agent; bad CEM counts are an error.
    pub fn new(config: CemDynamicsConfig) -> Result<Self, wmnav_planner::cem::CemConfigError> {
        Ok(CemDynamicsAgent {
            cem: Cem::new(config.cem)?,
            encoder: PoseEncoder::new(),
            rng: UnicyclePrior::rng(0),
        })
    }
}

impl Agent for CemDynamicsAgent {
    fn reads_frames(&self) -> bool {
        false
    }
    fn name(&self) -> String {
        "cem-dynamics (privileged: true pose, perfect dynamics)".to_string()
    }
    fn privileged(&self) -> bool {
        true
    }
    fn reset(&mut self, start: &EpisodeStart<'_>) {
        self.rng = UnicyclePrior::rng(start.seed);
        self.cem.reset();
    }
    fn act(&mut self, obs: &Observation<'_>) -> Decision {
        let Some(s) = obs.state else {
            return Decision::Stop;
        };
        let here = [s.pose.x, s.pose.y, s.pose.yaw];
        let encoder = &self.encoder;
        let goal = encoder.pooled([s.goal.x, s.goal.y, s.goal.yaw]);
        let score = |plans: &[Vec<wmnav_planner::Action>]| {
            Ok::<_, std::convert::Infallible>(
                plans
                    .iter()
                    .map(|p| {
                        let w = *dead_reckon(p).last().expect("non-empty plan");
                        encoder.cost_after(here, (w.x, w.y, w.theta), &goal)
                    })
                    .collect(),
            )
        };
        match self.cem.plan(&mut self.rng, score) {
            Ok(plan) => Decision::Plan(plan.actions),
            Err(never) => match never {},
        }
    }
}
