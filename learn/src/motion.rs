//! What the robot did over a window's plan, as one of a few classes: the
//! edges of the recorded motion (standing, turning in place, backing up,
//! fast runs) against its middle. Offline evaluation breaks its rollout
//! loss and its planning errors down by these classes ("By the recorded
//! motion" in offline.md), and `wmnav train --balance-motion` draws its
//! windows evenly over them, so that the edges the noisy oracle rarely
//! drives are trained as often as its cruising.
//!
//! The thresholds are per planner step of the recorded actions (body-frame
//! displacements, `se2::Action`): at the default step of 0.5 s, a step of
//! [`FAST_STEP_M`] is 0.7 m/s and a turn of [`TURN_STEP_RAD`] 0.3 rad/s.

use serde::{Deserialize, Serialize};

/// A step moving less than this (m) on average stands or turns in place.
pub const STILL_STEP_M: f64 = 0.05;
/// A step moving at least this far (m) on average is a fast run.
pub const FAST_STEP_M: f64 = 0.35;
/// A mean heading change of at least this (rad a step) turns.
pub const TURN_STEP_RAD: f64 = 0.15;
/// A step whose forward displacement is below minus this (m) backs up.
pub const BACK_STEP_M: f64 = 0.005;

/// The class of a window's recorded plan (first match in this order).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Motion {
    /// Some step moves backwards by more than [`BACK_STEP_M`].
    Backing,
    /// Under [`STILL_STEP_M`] a step and under [`TURN_STEP_RAD`] of turn.
    Still,
    /// Under [`STILL_STEP_M`] a step, turning at least [`TURN_STEP_RAD`].
    InPlace,
    /// At least [`FAST_STEP_M`] a step.
    Fast,
    /// Moving, turning at least [`TURN_STEP_RAD`] a step.
    Turning,
    /// The rest: moving at a moderate speed, nearly straight.
    Cruising,
}

impl Motion {
    /// Every class, in report order.
    pub const ALL: [Motion; 6] = [
        Motion::Cruising,
        Motion::Turning,
        Motion::Fast,
        Motion::InPlace,
        Motion::Still,
        Motion::Backing,
    ];

    /// The class of a plan of recorded actions `(dx, dy, sin, cos)`; an
    /// empty plan stands still.
    pub fn of(plan: &[[f32; 4]]) -> Motion {
        if plan.is_empty() {
            return Motion::Still;
        }
        let n = plan.len() as f64;
        let mut step = 0.0;
        let mut turn = 0.0;
        let mut backs = false;
        for a in plan {
            let (dx, dy) = (f64::from(a[0]), f64::from(a[1]));
            step += dx.hypot(dy) / n;
            turn += f64::from(a[2]).atan2(f64::from(a[3])).abs() / n;
            backs |= dx < -BACK_STEP_M;
        }
        match () {
            _ if backs => Motion::Backing,
            _ if step < STILL_STEP_M && turn < TURN_STEP_RAD => Motion::Still,
            _ if step < STILL_STEP_M => Motion::InPlace,
            _ if step >= FAST_STEP_M => Motion::Fast,
            _ if turn >= TURN_STEP_RAD => Motion::Turning,
            _ => Motion::Cruising,
        }
    }

    /// Its name in reports and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Motion::Backing => "backing",
            Motion::Still => "still",
            Motion::InPlace => "in-place",
            Motion::Fast => "fast",
            Motion::Turning => "turning",
            Motion::Cruising => "cruising",
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use wmnav_planner::se2::Action;

    fn plan(v: f64, omega: f64) -> Vec<[f32; 4]> {
        let a = Action::from_unicycle(v, omega, 0.5).to_array();
        vec![a.map(|x| x as f32); 5]
    }

    #[test]
    fn each_class_is_what_its_name_says() {
        assert_eq!(Motion::of(&plan(0.5, 0.0)), Motion::Cruising);
        assert_eq!(Motion::of(&plan(0.5, 0.6)), Motion::Turning);
        assert_eq!(Motion::of(&plan(0.9, 0.6)), Motion::Fast);
        assert_eq!(Motion::of(&plan(0.0, 1.0)), Motion::InPlace);
        assert_eq!(Motion::of(&plan(0.0, 0.0)), Motion::Still);
        assert_eq!(Motion::of(&plan(-0.1, 0.0)), Motion::Backing);
        assert_eq!(Motion::of(&[]), Motion::Still);
        // One backing step is enough; the speed of the others does not matter.
        let mut p = plan(0.9, 0.0);
        p[2] = Action::from_unicycle(-0.05, 0.0, 0.5)
            .to_array()
            .map(|x| x as f32);
        assert_eq!(Motion::of(&p), Motion::Backing);
    }
}
