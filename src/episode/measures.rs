//! What an episode measures while it runs, in the manner of Habitat-Lab's
//! measures: each is reset when the episode starts, updated after every
//! step and read when it ends. The built-in tallies ([`Tallies`]) feed the
//! scored result ([`super::EpisodeResult`]); a user adds their own by
//! implementing [`Measure`] and handing it to
//! [`EpisodeStepper::with_measures`](super::EpisodeStepper::with_measures)
//! (or `eval::evaluate_measured`): its value lands in the result's
//! `measures` map under its name.
//!
//! ```
//! use wmnav::episode::{Measure, MeasureStart, StepOutcome};
//!
//! /// The largest turn rate commanded, rad/s.
//! #[derive(Default)]
//! struct PeakTurn(f64);
//!
//! impl Measure for PeakTurn {
//!     fn name(&self) -> String { "peak_turn_rad_s".into() }
//!     fn reset(&mut self, _start: &MeasureStart<'_>) { self.0 = 0.0; }
//!     fn update(&mut self, step: &StepOutcome<'_>) {
//!         self.0 = self.0.max(step.record.command[1].abs());
//!     }
//!     fn value(&self) -> f64 { self.0 }
//! }
//! ```

use wmnav_scenes::{Episode, Pose2, Scene};

use super::StepRecord;

/// What a measure is told when its episode starts.
pub struct MeasureStart<'a> {
    /// The scene.
    pub scene: &'a Scene,
    /// The episode.
    pub episode: &'a Episode,
    /// The start pose.
    pub start: Pose2,
    /// The goal pose.
    pub goal: Pose2,
}

/// One step as measures see it, after the physics ran.
pub struct StepOutcome<'a> {
    /// The step's log line (pose before the step, command, collisions, ...).
    pub record: &'a StepRecord,
    /// The pose after the step.
    pub pose: Pose2,
    /// Distance driven during the step, m (0 on STOP).
    pub driven: f64,
    /// Whether the pose before the step was in the goal region.
    pub was_in_goal: bool,
}

/// A user measure of an episode (Habitat-Lab's `Measure`).
pub trait Measure: Send {
    /// Its key in the result's `measures` map.
    fn name(&self) -> String;
    /// The episode starts.
    fn reset(&mut self, start: &MeasureStart<'_>);
    /// A step has been taken (also the STOP step, with nothing driven).
    fn update(&mut self, step: &StepOutcome<'_>);
    /// Its value when the episode has ended.
    fn value(&self) -> f64;
}

/// The built-in tallies every episode keeps for its result.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Tallies {
    /// Steps with a collision.
    pub collisions: u32,
    /// Where they happened.
    pub collision_points: Vec<[f64; 2]>,
    /// Steps where the guarded executor refused every fallback.
    pub blocked_steps: u32,
    /// Distance driven, m.
    pub path_length: f64,
    /// Whether the robot was ever in the goal region before a step.
    pub been_in_goal: bool,
}

impl Tallies {
    /// Adds one step.
    pub fn update(&mut self, step: &StepOutcome<'_>) {
        self.been_in_goal |= step.was_in_goal;
        self.path_length += step.driven;
        self.blocked_steps += step.record.blocked as u32;
        if step.record.collided {
            self.collisions += 1;
            self.collision_points.push(step.pose.xy());
        }
    }
}
