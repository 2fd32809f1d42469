//! Where the plans go: the offline rows' headings against the recorded
//! path's, from each window's waypoints (`WindowFigures::planned` and
//! `recorded`). AOE mixes three different mistakes; these figures take
//! them apart:
//!
//! - **false turns**: of the windows whose goal lies straight ahead (the
//!   recorded end point within [`AHEAD_DEG`] of the current heading and at
//!   least [`MIN_END_M`] away), the share whose plan ends more than
//!   [`TURN_DEG`] off the heading (a cost that sees a turn where there is
//!   none; driving straight ahead never does this);
//! - **goal side**: of the windows whose goal lies to one side (more than
//!   [`TURN_DEG`] off the heading, at least [`MIN_END_M`] away), the share
//!   whose plan ends more than [`SIDE_DEG`] to that side (straight ahead
//!   scores 0 here);
//! - **first step to the side**: of the same side windows, the share whose
//!   plan's first step turns more than [`FIRST_TURN_DEG`] toward the goal's
//!   side: the one action of the plan the closed loop carries out before it
//!   plans again (docs/table1.md "Which offline figure follows the loop":
//!   it ordered six planner settings' loop results where AOE did not);
//! - **paths behind the start**: the windows whose recorded waypoints (those
//!   at least `MIN_WAYPOINT_NORM` from the start) lie on average more than
//!   [`BEHIND_DEG`] off the heading, their mean AOE and their part of the
//!   row's AOE (their summed AOE over every window with one): the noisy
//!   oracle turns in place and backs up a few centimetres there, which
//!   CEM's forward-only prior cannot drive, so even a perfect predictor
//!   scores badly on them (docs/table1.md "The pose line");
//! - **AOE by the goal's bearing**: the mean AOE of the windows whose goal
//!   lies ahead and of those whose goal lies to one side (as above), and
//!   their parts of the row's AOE: where a row loses to straight ahead
//!   (which scores a few degrees on the first and most on the second) and
//!   where it gains (the windows of paths behind the start left out, so
//!   that the three parts and the rest add up to the row's AOE);
//! - **end bearing fit**: over the windows whose goal lies at least
//!   [`MIN_END_M`] away and whose plan moves at least [`MIN_PLAN_M`] (paths
//!   behind left out), the correlation r of the plan's end bearing with
//!   the recorded one and the least-squares slope of the recorded bearing
//!   on the planned one: the turn scale (`cem.turn_scale`) that makes the
//!   plan's bearing the best linear guess of the goal's (docs/table1.md
//!   "Shrinking the planned turns");
//! - **one-sided stops**: the share of steps where the plan stands still
//!   (its waypoint within `metrics::MIN_WAYPOINT_NORM` of the start) while
//!   the robot drove, which the orientation error counts as 90 degrees.

use serde::{Deserialize, Serialize};
use wmnav_planner::metrics::{bootstrap_mean_ci, MIN_WAYPOINT_NORM};
use wmnav_planner::Waypoint;

use super::WindowFigures;

/// A goal within this bearing (degrees) of the current heading lies ahead.
pub const AHEAD_DEG: f64 = 10.0;
/// A plan ending more than this bearing (degrees) off the heading turned; a
/// goal beyond it lies to one side.
pub const TURN_DEG: f64 = 20.0;
/// A plan ending more than this bearing (degrees) to the goal's side went its way.
pub const SIDE_DEG: f64 = 5.0;
/// A plan whose first step turns more than this (degrees) toward the goal's
/// side starts its way.
pub const FIRST_TURN_DEG: f64 = 2.0;
/// Recorded waypoints more than this bearing (degrees) off the heading, on
/// average, lie behind the start.
pub const BEHIND_DEG: f64 = 90.0;
/// Goals nearer than this (m) have no clear bearing and are left out.
pub const MIN_END_M: f64 = 0.3;
/// Plans ending nearer than this (m) have no clear bearing and are left
/// out of the end bearing fit.
pub const MIN_PLAN_M: f64 = 0.05;

/// One row's heading figures (each a share in [0, 1] with its bootstrap 95 %
/// interval over the windows or steps it counts).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct HeadingFigures {
    /// Windows whose goal lies ahead.
    pub ahead_windows: usize,
    /// Share of them whose plan turned.
    pub false_turns: Option<(f64, (f64, f64))>,
    /// Windows whose goal lies to one side.
    pub side_windows: usize,
    /// Share of them whose plan went to that side.
    pub goal_side: Option<(f64, (f64, f64))>,
    /// Share of them whose plan's first step turned toward that side (None
    /// in an offline.json written before it existed).
    #[serde(default)]
    pub first_step_side: Option<(f64, (f64, f64))>,
    /// Windows whose recorded path lies behind the start (0 in an
    /// offline.json written before it existed).
    #[serde(default)]
    pub behind_windows: usize,
    /// Their mean AOE (degrees) and their part of the row's mean AOE (their
    /// summed AOE over the number of windows with an AOE); None without such
    /// windows.
    #[serde(default)]
    pub behind_aoe: Option<(f64, f64)>,
    /// The mean AOE (degrees) of the windows whose goal lies ahead (paths
    /// behind the start left out) and their part of the row's mean AOE, as
    /// `behind_aoe` (None without such windows, or in an offline.json
    /// written before it existed).
    #[serde(default)]
    pub ahead_aoe: Option<(f64, f64)>,
    /// The same for the windows whose goal lies to one side.
    #[serde(default)]
    pub side_aoe: Option<(f64, f64)>,
    /// The correlation of the plans' end bearing with the recorded one and
    /// the least-squares slope of the recorded bearing on the planned one
    /// (None with fewer than 3 windows or a constant bearing, as driving
    /// straight ahead has, or in an offline.json written before it existed).
    #[serde(default)]
    pub bearing_fit: Option<(f64, f64)>,
    /// Share of all steps where the plan stood still and the robot drove.
    pub one_sided_stops: Option<(f64, (f64, f64))>,
}

/// The mean of these AOEs and their part of the mean over `with_aoe` windows.
fn aoe_part(aoes: &[f64], with_aoe: usize) -> Option<(f64, f64)> {
    (!aoes.is_empty()).then(|| {
        let sum: f64 = aoes.iter().sum();
        (sum / aoes.len() as f64, sum / with_aoe as f64)
    })
}

/// The correlation of `(x, y)` pairs and the least-squares slope of `y` on
/// `x` (None with fewer than 3 pairs or a constant `x` or `y`).
fn fit(pairs: &[(f64, f64)]) -> Option<(f64, f64)> {
    if pairs.len() < 3 {
        return None;
    }
    let n = pairs.len() as f64;
    let (mx, my) = pairs
        .iter()
        .fold((0.0, 0.0), |(a, b), &(x, y)| (a + x / n, b + y / n));
    let (mut sxx, mut syy, mut sxy) = (0.0, 0.0, 0.0);
    for &(x, y) in pairs {
        sxx += (x - mx) * (x - mx);
        syy += (y - my) * (y - my);
        sxy += (x - mx) * (y - my);
    }
    (sxx > 1e-12 && syy > 1e-12).then(|| (sxy / (sxx * syy).sqrt(), sxy / sxx))
}

/// The bearing (degrees, left positive) and distance (m) of a waypoint.
fn bearing(w: &Waypoint) -> (f64, f64) {
    (w.y.atan2(w.x).to_degrees(), w.x.hypot(w.y))
}

impl HeadingFigures {
    /// The figures of these windows (None when no window keeps its waypoints).
    pub fn of(windows: &[WindowFigures], resamples: usize, seed: u64) -> Option<Self> {
        let kept: Vec<&WindowFigures> = windows
            .iter()
            .filter(|w| !w.planned.is_empty() && w.planned.len() == w.recorded.len())
            .collect();
        if kept.is_empty() {
            return None;
        }
        let (mut ahead, mut side, mut first, mut stops) =
            (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        let (mut behind, mut with_aoe) = (Vec::new(), 0usize);
        let (mut ahead_aoe, mut side_aoe) = (Vec::new(), Vec::new());
        let mut bearings = Vec::new();
        let still = |x: &Waypoint| x.x.hypot(x.y) < MIN_WAYPOINT_NORM;
        for w in kept {
            let (goal, goal_m) = bearing(w.recorded.last().expect("non-empty"));
            let (plan, plan_m) = bearing(w.planned.last().expect("non-empty"));
            let (sum, n) = w
                .recorded
                .iter()
                .filter(|g| !still(g))
                .fold((0.0, 0usize), |(s, n), g| (s + bearing(g).0.abs(), n + 1));
            let is_behind = n > 0 && sum / n as f64 > BEHIND_DEG;
            // The AOE of a window behind the start counts there alone.
            let aoe_unless_behind = w.errors.aoe.filter(|_| !is_behind);
            if goal_m >= MIN_END_M && plan_m >= MIN_PLAN_M && !is_behind {
                bearings.push((plan, goal));
            }
            if goal_m >= MIN_END_M && goal.abs() < AHEAD_DEG {
                ahead.push(f64::from(u8::from(plan.abs() > TURN_DEG)));
                ahead_aoe.extend(aoe_unless_behind);
            }
            if goal_m >= MIN_END_M && goal.abs() > TURN_DEG {
                side_aoe.extend(aoe_unless_behind);
                side.push(f64::from(u8::from(
                    plan.signum() == goal.signum() && plan.abs() > SIDE_DEG,
                )));
                let turn = w.planned[0].theta.to_degrees();
                first.push(f64::from(u8::from(
                    turn.signum() == goal.signum() && turn.abs() > FIRST_TURN_DEG,
                )));
            }
            if let Some(aoe) = w.errors.aoe {
                with_aoe += 1;
                if is_behind {
                    behind.push(aoe);
                }
            }
            for (p, g) in w.planned.iter().zip(&w.recorded) {
                stops.push(f64::from(u8::from(still(p) && !still(g))));
            }
        }
        let share = |v: &[f64]| {
            (!v.is_empty()).then(|| {
                (
                    v.iter().sum::<f64>() / v.len() as f64,
                    bootstrap_mean_ci(v, resamples, seed),
                )
            })
        };
        Some(HeadingFigures {
            ahead_windows: ahead.len(),
            false_turns: share(&ahead),
            side_windows: side.len(),
            goal_side: share(&side),
            first_step_side: share(&first),
            behind_windows: behind.len(),
            behind_aoe: aoe_part(&behind, with_aoe),
            ahead_aoe: aoe_part(&ahead_aoe, with_aoe),
            side_aoe: aoe_part(&side_aoe, with_aoe),
            bearing_fit: fit(&bearings),
            one_sided_stops: share(&stops),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use wmnav_planner::metrics::TrajectoryErrors;

    fn line(angle_deg: f64, step_m: f64) -> Vec<Waypoint> {
        let (s, c) = angle_deg.to_radians().sin_cos();
        (1..=6)
            .map(|t| Waypoint {
                x: c * step_m * t as f64,
                y: s * step_m * t as f64,
                theta: 0.0,
            })
            .collect()
    }

    fn window(plan: Vec<Waypoint>, recorded: Vec<Waypoint>) -> WindowFigures {
        WindowFigures {
            planned: plan,
            recorded,
            ..WindowFigures::bare("w", TrajectoryErrors::default())
        }
    }

    #[test]
    fn counts_false_turns_goal_sides_and_one_sided_stops() {
        let w = [
            // Goal ahead: one plan straight, one turned 40 degrees left.
            window(line(0.0, 0.25), line(2.0, 0.25)),
            window(line(40.0, 0.25), line(-3.0, 0.25)),
            // Goal 45 degrees right: one plan to the right, one to the left.
            window(line(-30.0, 0.25), line(-45.0, 0.25)),
            window(line(30.0, 0.25), line(-45.0, 0.25)),
            // Goal ahead but too near to count; the plan stands still.
            window(line(0.0, 0.0), line(0.0, 0.04)),
        ];
        let h = HeadingFigures::of(&w, 200, 0).unwrap();
        assert_eq!((h.ahead_windows, h.side_windows), (2, 2));
        assert_eq!(h.false_turns.unwrap().0, 0.5);
        assert_eq!(h.goal_side.unwrap().0, 0.5);
        // The test lines never turn the body: no first step goes its way...
        assert_eq!(h.first_step_side.unwrap().0, 0.0);
        // ...until the right-going plan's first step turns 10 degrees right.
        let mut turned = w.clone();
        turned[2].planned[0].theta = (-10f64).to_radians();
        let t = HeadingFigures::of(&turned, 200, 0).unwrap();
        assert_eq!(t.first_step_side.unwrap().0, 0.5);
        // No recorded path lies behind the start...
        assert_eq!((h.behind_windows, h.behind_aoe), (0, None));
        // ...until one window's robot turns back: its AOE is the part of
        // the row's mean it brings (the other windows' AOE are None here).
        let mut back = w.clone();
        back[1].recorded = line(150.0, 0.25);
        back[1].errors.aoe = Some(120.0);
        back[0].errors.aoe = Some(10.0);
        let b = HeadingFigures::of(&back, 200, 0).unwrap();
        assert_eq!(b.behind_windows, 1);
        assert_eq!(b.behind_aoe, Some((120.0, 60.0)));
        // The window ahead with an AOE is the other half of that mean; the
        // window behind ends 150 degrees off, a side window whose AOE counts
        // behind alone.
        assert_eq!(b.ahead_aoe, Some((10.0, 5.0)));
        assert_eq!(b.side_aoe, None);
        let mut sides = w.clone();
        sides[2].errors.aoe = Some(15.0);
        sides[3].errors.aoe = Some(75.0);
        sides[0].errors.aoe = Some(0.0);
        let d = HeadingFigures::of(&sides, 200, 0).unwrap();
        assert_eq!(d.side_aoe, Some((45.0, 30.0)));
        assert_eq!(d.ahead_aoe, Some((0.0, 0.0)));
        // 6 of 30 steps: the standing plan against a robot that drove 4 cm a step.
        assert!((h.one_sided_stops.unwrap().0 - 6.0 / 30.0).abs() < 1e-12);
        // Plans that turn twice as far as the recorded paths: r = 1 and a
        // fitted turn scale of 0.5 (the windows ahead, to the side and the
        // one too near to count, whose plan stands still).
        let doubled: Vec<WindowFigures> = [-30.0, -10.0, 0.0, 15.0, 40.0]
            .iter()
            .map(|&a| window(line(2.0 * a, 0.25), line(a, 0.25)))
            .chain([window(line(0.0, 0.0), line(5.0, 0.25))])
            .collect();
        let (r, slope) = HeadingFigures::of(&doubled, 200, 0)
            .unwrap()
            .bearing_fit
            .unwrap();
        assert!(
            (r - 1.0).abs() < 1e-9 && (slope - 0.5).abs() < 1e-9,
            "{r} {slope}"
        );
        // Straight ahead never turns and never reaches a side.
        let straight: Vec<WindowFigures> = w
            .iter()
            .map(|x| window(line(0.0, 0.25), x.recorded.clone()))
            .collect();
        let s = HeadingFigures::of(&straight, 200, 0).unwrap();
        assert_eq!(s.false_turns.unwrap().0, 0.0);
        assert_eq!(s.goal_side.unwrap().0, 0.0);
        assert_eq!(s.one_sided_stops.unwrap().0, 0.0);
        assert_eq!(s.bearing_fit, None, "a constant bearing has no fit");
        // Windows without waypoints (an old offline.json) give nothing.
        assert!(HeadingFigures::of(&[window(vec![], vec![])], 200, 0).is_none());
    }
}
