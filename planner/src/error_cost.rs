//! The model's own error as a planning cost: an additive price for a plan
//! whose outcome the predictor cannot tell.
//!
//! CEM scores a candidate by the cost of the predicted features, the
//! predictor's estimate of the mean frame; the frame the robot will see
//! differs from it by the model's error, and for unit vectors the expected
//! squared distance to the goal is the distance of the mean plus the error's
//! second moment (`E |z - g|^2 = |p - g|^2 + E |z - p|^2` for an error
//! without mean). A plan that turns brings views the context never showed,
//! so its error is larger than a straight drive's and the plug-in cost
//! underprices it. [`ErrorCost`] adds a linear model of that error, fitted
//! on the training split (`wmnav calibrate-error`): at step t,
//! `turn[t] * T_t + dist[t] * D_t`, with `T_t` the plan's summed absolute
//! heading change (rad) and `D_t` its summed distance (m) up to step t.
//! The paper has no such term (section 3.3 scores the predicted features
//! alone); it is off unless a model's planner settings turn it on.

use serde::{Deserialize, Serialize};

use crate::se2::Action;
use crate::wm::losses::GoalCost;

/// Per-step slopes of the model's error (the cost's units) on the plan's
/// turning and distance; a plan longer than the lists reuses their last
/// value. Empty lists: no term.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ErrorCost {
    /// Per rad of summed absolute heading change up to the step.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub turn: Vec<f64>,
    /// Per metre of summed distance up to the step.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub dist: Vec<f64>,
}

impl ErrorCost {
    /// The first slope that is not a finite number, with its setting's key.
    pub fn first_invalid(&self) -> Option<(&'static str, f64)> {
        let bad = |v: &[f64]| v.iter().copied().find(|x| !x.is_finite());
        bad(&self.turn)
            .map(|v| ("error_cost.turn", v))
            .or_else(|| bad(&self.dist).map(|v| ("error_cost.dist", v)))
    }

    /// Whether it adds nothing.
    pub fn is_empty(&self) -> bool {
        self.turn.is_empty() && self.dist.is_empty()
    }

    fn slope(v: &[f64], t: usize) -> f64 {
        v.get(t).or(v.last()).copied().unwrap_or(0.0)
    }

    /// The price of `plan`, read as the goal cost reads the predictions: at
    /// the last step ([`GoalCost::Final`]) or averaged over the steps
    /// ([`GoalCost::Mean`]).
    pub fn price(&self, plan: &[Action], kind: GoalCost) -> f64 {
        if self.is_empty() || plan.is_empty() {
            return 0.0;
        }
        let (mut sum, mut last) = (0.0, 0.0);
        for (t, [turn, dist]) in summed_progress(plan).into_iter().enumerate() {
            last = Self::slope(&self.turn, t) * turn + Self::slope(&self.dist, t) * dist;
            sum += last;
        }
        match kind {
            GoalCost::Final => last,
            GoalCost::Mean => sum / plan.len() as f64,
        }
    }
}

/// Per step t of `plan`, `[T_t, D_t]`: the summed absolute heading change
/// (rad) and the summed distance (m) of its actions up to and with t, what
/// the price reads and `wmnav calibrate-error` fits on.
pub fn summed_progress(plan: &[Action]) -> Vec<[f64; 2]> {
    plan.iter()
        .scan([0.0, 0.0], |[turn, dist], a| {
            *turn += a.dtheta().abs();
            *dist += a.dx.hypot(a.dy);
            Some([*turn, *dist])
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_turn_is_priced_by_its_heading_change_and_the_goal_cost_read() {
        let e = ErrorCost {
            turn: vec![0.1, 0.2],
            dist: vec![0.0],
        };
        let turn = vec![Action::from_unicycle(0.0, 1.0, 0.5); 3];
        // Summed heading 0.5, 1.0, 1.5 rad; slopes 0.1, 0.2, 0.2 (the last reused).
        assert!((e.price(&turn, GoalCost::Final) - 0.3).abs() < 1e-9);
        let mean = (0.05 + 0.2 + 0.3) / 3.0;
        assert!((e.price(&turn, GoalCost::Mean) - mean).abs() < 1e-9);
        let straight = vec![Action::from_unicycle(0.5, 0.0, 0.5); 3];
        assert_eq!(e.price(&straight, GoalCost::Final), 0.0);
        assert_eq!(ErrorCost::default().price(&turn, GoalCost::Final), 0.0);
    }
}
