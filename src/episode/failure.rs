//! Why a failed episode failed, read from its step log, and when the agent
//! said STOP, so a report shows why a model fails and not only that it does.
//!
//! The classes are checked in the order below; the first that fits names
//! the failure (docs/evaluation.md "Failure classes" gives the same rules):
//!
//! 1. **blocked at an obstacle**: the episode ended by a collision, or the
//!    guarded executor refused at least a quarter of the steps;
//! 2. **stopped short**: the agent said STOP outside the goal region, or the
//!    robot stood still (under 0.15 m driven and 20 degrees turned) over the
//!    last third of the episode while still outside it;
//! 3. **wrong heading at the goal**: it ended within the success distance
//!    but outside the heading tolerance;
//! 4. **turning in place**: it ended less than 0.3 m from where it started
//!    after turning more than 90 degrees in all;
//! 5. **heading the wrong way**: it ended farther from the goal than it
//!    started (by more than 0.25 m);
//! 6. **oscillating**: the commanded speed or turn rate changed sign in at
//!    least a quarter of the steps (the plan keeps reversing);
//! 7. **too slow**: none of these; it made progress and ran out of steps.

use serde::{Deserialize, Serialize};
use wmnav_scenes::TaskThresholds;

use super::{EndReason, StepRecord};

/// Why a failed episode failed (module docs give the rules).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FailureClass {
    /// Collision, or the guarded executor blocked a quarter of the steps.
    Blocked,
    /// STOP outside the region, or standing still before reaching it.
    StoppedShort,
    /// At the goal position with the wrong heading.
    WrongHeading,
    /// Turned without getting anywhere.
    TurningInPlace,
    /// Ended farther from the goal than it started.
    WrongWay,
    /// The plan kept reversing.
    Oscillating,
    /// Progress, but the steps ran out.
    TooSlow,
}

impl FailureClass {
    /// Every class, in the order they are checked.
    pub const ALL: [FailureClass; 7] = [
        FailureClass::Blocked,
        FailureClass::StoppedShort,
        FailureClass::WrongHeading,
        FailureClass::TurningInPlace,
        FailureClass::WrongWay,
        FailureClass::Oscillating,
        FailureClass::TooSlow,
    ];

    /// The name reports use.
    pub fn label(self) -> &'static str {
        match self {
            FailureClass::Blocked => "blocked at an obstacle",
            FailureClass::StoppedShort => "stopped short",
            FailureClass::WrongHeading => "wrong heading at the goal",
            FailureClass::TurningInPlace => "turning in place",
            FailureClass::WrongWay => "heading the wrong way",
            FailureClass::Oscillating => "oscillating",
            FailureClass::TooSlow => "too slow",
        }
    }
}

/// When the agent said STOP, judged against the goal region.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StopTiming {
    /// The agent never said STOP (the episode ended otherwise).
    #[default]
    Never,
    /// STOP before the robot had been in the goal region.
    Early,
    /// STOP inside the goal region (only possible when the task does not end
    /// on reaching the region: `end_on_success = false`).
    InGoal,
    /// STOP outside the region after the robot had been inside it.
    Late,
}

impl StopTiming {
    /// Every timing.
    pub const ALL: [StopTiming; 4] = [
        StopTiming::Never,
        StopTiming::Early,
        StopTiming::InGoal,
        StopTiming::Late,
    ];

    /// The name reports use.
    pub fn label(self) -> &'static str {
        match self {
            StopTiming::Never => "never",
            StopTiming::Early => "early",
            StopTiming::InGoal => "in goal",
            StopTiming::Late => "late",
        }
    }
}

/// What `classify` reads besides the step log.
#[derive(Clone, Copy, Debug)]
pub struct EpisodeEnd {
    /// Why it ended.
    pub end: EndReason,
    /// Start pose (x, y, yaw rad).
    pub start: [f64; 3],
    /// Final pose (x, y, yaw rad).
    pub last: [f64; 3],
    /// Goal pose (x, y, yaw rad).
    pub goal: [f64; 3],
    /// Steps the guarded executor refused.
    pub blocked_steps: u32,
}

/// The failure class of an episode that did not succeed.
pub fn classify(end: &EpisodeEnd, steps: &[StepRecord], task: &TaskThresholds) -> FailureClass {
    let dist = |p: [f64; 3]| (p[0] - end.goal[0]).hypot(p[1] - end.goal[1]);
    let n = steps.len().max(1);
    if end.end == EndReason::Collision || end.blocked_steps as usize * 4 >= n {
        return FailureClass::Blocked;
    }
    let final_distance = dist(end.last);
    let in_distance = final_distance <= task.success_distance;
    // Standing still over the last third, measured on the poses before each step and the final one.
    let tail_from = steps.len() - steps.len() / 3;
    let (mut tail_path, mut tail_turn) = (0.0, 0.0);
    let mut prev: Option<[f64; 3]> = None;
    for p in steps[tail_from..].iter().map(|s| s.pose).chain([end.last]) {
        if let Some(q) = prev {
            tail_path += (p[0] - q[0]).hypot(p[1] - q[1]);
            tail_turn += wrap(p[2] - q[2]).abs();
        }
        prev = Some(p);
    }
    let stood_still = steps.len() >= 3 && tail_path < 0.15 && tail_turn < 0.35;
    if !in_distance && (end.end == EndReason::Stop || stood_still) {
        return FailureClass::StoppedShort;
    }
    if in_distance {
        return FailureClass::WrongHeading;
    }
    let moved = (end.last[0] - end.start[0]).hypot(end.last[1] - end.start[1]);
    let turned: f64 = steps
        .iter()
        .map(|s| s.pose[2])
        .chain([end.last[2]])
        .collect::<Vec<_>>()
        .windows(2)
        .map(|w| wrap(w[1] - w[0]).abs())
        .sum();
    if moved < 0.3 && turned > std::f64::consts::FRAC_PI_2 {
        return FailureClass::TurningInPlace;
    }
    if final_distance > dist(end.start) + 0.25 {
        return FailureClass::WrongWay;
    }
    let reversals = steps
        .windows(2)
        .filter(|w| {
            let flip = |a: f64, b: f64| a * b < 0.0 && a.abs().min(b.abs()) > 1e-3;
            flip(w[0].command[0], w[1].command[0]) || flip(w[0].command[1], w[1].command[1])
        })
        .count();
    if reversals * 4 >= n {
        return FailureClass::Oscillating;
    }
    FailureClass::TooSlow
}

fn wrap(a: f64) -> f64 {
    let w = (a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
    if w == -std::f64::consts::PI {
        std::f64::consts::PI
    } else {
        w
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn step(i: u32, pose: [f64; 3], command: [f64; 2]) -> StepRecord {
        StepRecord {
            step: i,
            pose,
            action: Some([0.0, 0.0, 0.0, 1.0]),
            plan_len: 6,
            command,
            fraction: 1.0,
            blocked: false,
            collided: false,
            touched: Vec::new(),
            distance_to_goal: 0.0,
        }
    }

    /// A log of `poses` (the last one is the final pose) with the given commands.
    fn run(poses: &[[f64; 3]], commands: &[[f64; 2]], end: EndReason) -> FailureClass {
        let steps: Vec<StepRecord> = poses[..poses.len() - 1]
            .iter()
            .zip(commands)
            .enumerate()
            .map(|(i, (p, c))| step(i as u32, *p, *c))
            .collect();
        let e = EpisodeEnd {
            end,
            start: poses[0],
            last: *poses.last().unwrap(),
            goal: [3.0, 0.0, 0.0],
            blocked_steps: 0,
        };
        classify(&e, &steps, &TaskThresholds::default())
    }

    #[test]
    fn each_rule_names_its_class() {
        let forward = |n: usize, v: f64| -> Vec<[f64; 3]> {
            (0..=n).map(|i| [i as f64 * v, 0.0, 0.0]).collect()
        };
        let go = vec![[0.5, 0.0]; 20];
        // Progress at 0.05 m a step: too slow.
        assert_eq!(
            run(&forward(20, 0.05), &go, EndReason::StepLimit),
            FailureClass::TooSlow
        );
        // A collision ends it.
        assert_eq!(
            run(&forward(5, 0.1), &go, EndReason::Collision),
            FailureClass::Blocked
        );
        // STOP 2 m out.
        assert_eq!(
            run(&forward(5, 0.2), &go, EndReason::Stop),
            FailureClass::StoppedShort
        );
        // At the spot, facing backwards.
        let mut at = forward(10, 0.29);
        at.last_mut().unwrap()[2] = 3.0;
        assert_eq!(
            run(&at, &go, EndReason::StepLimit),
            FailureClass::WrongHeading
        );
        // Spinning on the spot, 0.5 rad a step.
        let spin: Vec<[f64; 3]> = (0..=20).map(|i| [0.0, 0.0, wrap(i as f64 * 0.5)]).collect();
        assert_eq!(
            run(&spin, &vec![[0.0, 1.0]; 20], EndReason::StepLimit),
            FailureClass::TurningInPlace
        );
        // Driving away from the goal.
        assert_eq!(
            run(&forward(20, -0.1), &go, EndReason::StepLimit),
            FailureClass::WrongWay
        );
        // Forward and back every step, drifting slowly.
        let wobble: Vec<[f64; 3]> = (0..=20).map(|i| [i as f64 * 0.05, 0.0, 0.0]).collect();
        let flips: Vec<[f64; 2]> = (0..20)
            .map(|i| if i % 2 == 0 { [0.5, 0.3] } else { [-0.4, -0.3] })
            .collect();
        assert_eq!(
            run(&wobble, &flips, EndReason::StepLimit),
            FailureClass::Oscillating
        );
    }
}
