//! The recorded dataset (`wmnav-dataset/1`, docs/dataset-format.md): its
//! files (`format`) and the reader that cuts them into training windows
//! (`reader`). The recorder that writes it lives with the testbed (it drives
//! the simulator and the renderer); everything that reads it is here.

mod format;
mod reader;

use std::path::{Path, PathBuf};

pub use format::{
    read_trajectory, write_trajectory, CameraRecord, DatasetError, Split, SplitManifest,
    Trajectory, TrajectoryMeta, DATASET_FORMAT,
};
pub use reader::{check_alignment, windows, AlignmentError, Dataset, Window, WindowSpec};

/// Where a dataset's trajectory files are.
pub fn trajectory_path(dataset: &Path, meta: &TrajectoryMeta) -> PathBuf {
    dataset.join("trajectories").join(&meta.file)
}
