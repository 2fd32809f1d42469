//! Reading a dataset: split manifests, trajectories, alignment checks and
//! training windows (S context frames with their actions, K future frames
//! and a goal frame).

use std::path::{Path, PathBuf};

use anyhow::Context;
use wmnav_planner::Action;

use super::format::{
    read_trajectory, Split, SplitManifest, Trajectory, TrajectoryMeta, DATASET_FORMAT,
};
use super::trajectory_path;
use crate::input_error::InputError;

/// A recorded dataset folder.
#[derive(Clone, Debug)]
pub struct Dataset {
    /// Its folder.
    pub root: PathBuf,
}

/// An action that does not carry its pose to the next one.
#[derive(Debug, thiserror::Error)]
#[error("{file}: action {t} moves pose {t} to within {error:.2e} of pose {next}, beyond the tolerance {tolerance:.0e}", next = t + 1)]
pub struct AlignmentError {
    /// Trajectory file.
    pub file: String,
    /// Step.
    pub t: usize,
    /// Position or heading error (m or rad).
    pub error: f64,
    /// Tolerance.
    pub tolerance: f64,
}

/// The shape of a training window.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct WindowSpec {
    /// Context frames S (paper: 4).
    pub context: usize,
    /// Future frames K.
    pub future: usize,
    /// The goal frame is this many steps after the last context frame (at least `future`).
    pub goal_offset: usize,
    /// Step between window starts.
    pub stride: usize,
}

/// One training window: frame indices into its trajectory and the actions between them.
#[derive(Clone, Debug, PartialEq)]
pub struct Window {
    /// First context frame.
    pub start: usize,
    /// Context frame indices (S).
    pub context_frames: Vec<usize>,
    /// The action after each context frame (S), the last one leading to the first future frame.
    pub context_actions: Vec<[f32; 4]>,
    /// Future frame indices (K).
    pub future_frames: Vec<usize>,
    /// The actions between future frames (K - 1).
    pub future_actions: Vec<[f32; 4]>,
    /// Goal frame index.
    pub goal_frame: usize,
}

impl Dataset {
    /// Opens a dataset folder.
    pub fn open(root: &Path) -> anyhow::Result<Dataset> {
        if !root.join("dataset.json").exists() {
            return Err(InputError(format!(
                "{}: no dataset.json: record one with `wmnav record --out {}`",
                root.display(),
                root.display()
            ))
            .into());
        }
        Ok(Dataset {
            root: root.to_path_buf(),
        })
    }

    /// The manifest of a split.
    pub fn manifest(&self, split: Split) -> anyhow::Result<SplitManifest> {
        let p = self.root.join(format!("manifest-{}.json", split.as_str()));
        let text = std::fs::read_to_string(&p).with_context(|| {
            format!(
                "cannot read {}: the recording did not finish; rerun it to resume",
                p.display()
            )
        })?;
        let m: SplitManifest = serde_json::from_str(&text)
            .with_context(|| format!("{} is not a split manifest", p.display()))?;
        if m.format != DATASET_FORMAT {
            anyhow::bail!("{}: unsupported format {:?}", p.display(), m.format);
        }
        Ok(m)
    }

    /// Reads one trajectory.
    pub fn load(&self, meta: &TrajectoryMeta) -> anyhow::Result<Trajectory> {
        Ok(read_trajectory(&trajectory_path(&self.root, meta))?)
    }
}

/// Checks that applying action t to pose t gives pose t + 1 within `tolerance` (m and rad).
pub fn check_alignment(t: &Trajectory, tolerance: f64) -> Result<(), AlignmentError> {
    for (i, a) in t.actions.iter().enumerate() {
        let [x, y, th] = t.poses[i];
        let act = Action::from_array([a[0] as f64, a[1] as f64, a[2] as f64, a[3] as f64]);
        let (s, c) = th.sin_cos();
        let pred = [
            x + c * act.dx - s * act.dy,
            y + s * act.dx + c * act.dy,
            th + act.dtheta(),
        ];
        let next = t.poses[i + 1];
        let dth = wmnav_scenes::wrap_angle(pred[2] - next[2]).abs();
        let err = (pred[0] - next[0]).hypot(pred[1] - next[1]).max(dth);
        if err > tolerance {
            return Err(AlignmentError {
                file: t.meta.file.clone(),
                t: i,
                error: err,
                tolerance,
            });
        }
    }
    Ok(())
}

/// The windows of a trajectory.
pub fn windows(t: &Trajectory, spec: WindowSpec) -> Vec<Window> {
    let (s, k) = (spec.context, spec.future);
    let g = spec.goal_offset.max(k);
    let frames = t.poses.len();
    let mut out = Vec::new();
    if s == 0 || k == 0 || frames < s + g {
        return out;
    }
    let mut start = 0;
    while start + s - 1 + g < frames {
        let last = start + s - 1;
        out.push(Window {
            start,
            context_frames: (start..=last).collect(),
            context_actions: (start..=last).map(|i| t.actions[i]).collect(),
            future_frames: (last + 1..=last + k).collect(),
            future_actions: (last + 1..last + k).map(|i| t.actions[i]).collect(),
            goal_frame: last + g,
        });
        start += spec.stride.max(1);
    }
    out
}
