//! Reference rows a caller plugs into `offline-eval`: a planner that needs
//! more than this crate has. The CLI's `--render-reference ENCODER` is one:
//! CEM on the true dynamics whose cost renders each candidate's end view and
//! encodes it with an image encoder (the closed loop's `cem-render` agent on
//! a recorded window), which needs the renderer, a crate this one does not
//! depend on. Such a row says what a perfect predictor reaches with that
//! encoder's cost and the same search, so a model row can be read against
//! its encoder's ceiling and not only against the controls.

use std::path::Path;

use rand_chacha::ChaCha8Rng;
use wmnav_planner::{Action, Cem, GoalCost};

use crate::dataset::Trajectory;

/// One recorded window as a reference planner sees it.
pub struct ReferenceWindow<'a> {
    /// The dataset folder (scene files are relative to it).
    pub data: &'a Path,
    /// The window's trajectory (frames, poses, its scene and camera).
    pub traj: &'a Trajectory,
    /// Index of the current frame; the goal is the frame `horizon` steps on.
    pub current: usize,
    /// K, the plan's length.
    pub horizon: usize,
    /// Which predictions the cost reads (the final view or the mean over the horizon).
    pub goal_cost: GoalCost,
}

/// A privileged planner that gets its own row (kind `reference`).
pub trait ReferencePlanner {
    /// The row's name.
    fn name(&self) -> String;
    /// The encoder column.
    fn encoder(&self) -> String;
    /// The plan for one window, searched with `cem` (the offline run's
    /// settings, reset) from `rng` (the window's seed, the controls' one).
    fn plan(
        &mut self,
        window: &ReferenceWindow<'_>,
        cem: &mut Cem,
        rng: &mut ChaCha8Rng,
    ) -> anyhow::Result<Vec<Action>>;
    /// A line for the report after every window is planned (a check the
    /// planner made), if it has one.
    fn note(&self) -> Option<String> {
        None
    }
}
