//! The dataset on disk (`wmnav-dataset/1`): one safetensors file per
//! trajectory with its frames, poses, actions and collision flags, the
//! scenes as TOML files, and a manifest per split. See docs/dataset-format.md.

use std::path::{Path, PathBuf};

use safetensors::tensor::{Dtype, TensorView};
use safetensors::SafeTensors;
use serde::{Deserialize, Serialize};

/// The format tag of datasets.
pub const DATASET_FORMAT: &str = "wmnav-dataset/1";

/// A split of the dataset; splits are by scene, never by frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Split {
    /// Training scenes.
    Train,
    /// Validation scenes.
    Val,
    /// Test scenes.
    Test,
}

impl Split {
    /// All splits.
    pub const ALL: [Split; 3] = [Split::Train, Split::Val, Split::Test];
    /// Lowercase name.
    pub fn as_str(self) -> &'static str {
        match self {
            Split::Train => "train",
            Split::Val => "val",
            Split::Test => "test",
        }
    }
}

impl std::str::FromStr for Split {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "train" => Ok(Split::Train),
            "val" => Ok(Split::Val),
            "test" => Ok(Split::Test),
            _ => Err(format!("unknown split {s:?}: use train, val or test")),
        }
    }
}

/// The robot camera a trajectory was recorded with, as its header stores it:
/// the fields of the renderer's `CameraConfig` (DESIGN.md "Robot and
/// camera"), copied by the recorder. The learning side reads only the image
/// size; the rest documents the data. Its own type so that this crate never
/// depends on the renderer.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraRecord {
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Horizontal field of view, degrees.
    pub hfov_deg: f64,
    /// Height of the optical centre above the floor, m.
    pub height_m: f64,
    /// How far ahead of the body centre the camera sits, m.
    pub mount_offset_m: f64,
    /// Near clipping plane, m.
    pub near_m: f64,
    /// Far clipping plane, m.
    pub far_m: f64,
}

/// What a trajectory file says about itself (stored in its header).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrajectoryMeta {
    /// File name inside `trajectories/`.
    pub file: String,
    /// Scene name.
    pub scene: String,
    /// Scene file, relative to the dataset folder.
    pub scene_file: String,
    /// Split of its scene.
    pub split: Split,
    /// Index of the trajectory within its scene.
    pub index: usize,
    /// Actions (frames are one more).
    pub steps: usize,
    /// Camera that took the frames.
    pub camera: CameraRecord,
    /// Seconds per step.
    pub step_dt: f64,
    /// Seed of the trajectory.
    pub seed: u64,
}

/// One recorded trajectory.
#[derive(Clone, Debug, PartialEq)]
pub struct Trajectory {
    /// Its description.
    pub meta: TrajectoryMeta,
    /// RGB8 frames, `steps + 1` of `height * width * 3` bytes, row-major.
    pub frames: Vec<u8>,
    /// World poses (x, y, yaw rad), one per frame.
    pub poses: Vec<[f64; 3]>,
    /// Body-frame actions (dx, dy, sin dtheta, cos dtheta) from frame t to t + 1.
    pub actions: Vec<[f32; 4]>,
    /// Whether step t collided.
    pub collisions: Vec<bool>,
}

impl Trajectory {
    /// Bytes of one frame.
    pub fn frame_len(&self) -> usize {
        (self.meta.camera.width * self.meta.camera.height * 3) as usize
    }
    /// Frame `t` as bytes.
    pub fn frame(&self, t: usize) -> &[u8] {
        let n = self.frame_len();
        &self.frames[t * n..(t + 1) * n]
    }
}

/// The manifest of one split.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SplitManifest {
    /// Always [`DATASET_FORMAT`].
    pub format: String,
    /// The split.
    pub split: Split,
    /// Scenes in it.
    pub scenes: Vec<String>,
    /// Its trajectories.
    pub trajectories: Vec<TrajectoryMeta>,
}

/// A dataset file that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum DatasetError {
    /// Unreadable or unwritable.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// Cause.
        source: std::io::Error,
    },
    /// Not a trajectory of this format.
    #[error("{}: not a {DATASET_FORMAT} trajectory: {message}", path.display())]
    Format {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
}

fn bytes_of<T: Copy>(v: &[T], f: impl Fn(&T) -> Vec<u8>) -> Vec<u8> {
    v.iter().flat_map(f).collect()
}

/// Writes a trajectory atomically (temporary file, then rename).
pub fn write_trajectory(path: &Path, t: &Trajectory) -> Result<(), DatasetError> {
    let io = |source| DatasetError::Io {
        path: path.to_path_buf(),
        source,
    };
    let fmt = |e: safetensors::SafeTensorError| DatasetError::Format {
        path: path.to_path_buf(),
        message: e.to_string(),
    };
    let (h, w) = (t.meta.camera.height as usize, t.meta.camera.width as usize);
    let poses = bytes_of(&t.poses, |p| {
        p.iter().flat_map(|v| v.to_le_bytes()).collect()
    });
    let actions = bytes_of(&t.actions, |a| {
        a.iter().flat_map(|v| v.to_le_bytes()).collect()
    });
    let collisions: Vec<u8> = t.collisions.iter().map(|c| *c as u8).collect();
    let n = t.poses.len();
    let tensors = vec![
        (
            "actions",
            TensorView::new(Dtype::F32, vec![t.actions.len(), 4], &actions).map_err(fmt)?,
        ),
        (
            "collisions",
            TensorView::new(Dtype::U8, vec![collisions.len()], &collisions).map_err(fmt)?,
        ),
        (
            "frames",
            TensorView::new(Dtype::U8, vec![n, h, w, 3], &t.frames).map_err(fmt)?,
        ),
        (
            "poses",
            TensorView::new(Dtype::F64, vec![n, 3], &poses).map_err(fmt)?,
        ),
    ];
    // One metadata entry keeps the header byte-identical run to run.
    let meta = serde_json::to_string(&t.meta).expect("metadata serialises");
    let info = std::collections::HashMap::from([("wmnav".to_string(), meta)]);
    let bytes = safetensors::serialize(tensors, Some(info)).map_err(fmt)?;
    let tmp = path.with_extension("safetensors.tmp");
    std::fs::write(&tmp, bytes).map_err(io)?;
    std::fs::rename(&tmp, path).map_err(io)
}

/// Reads a trajectory.
pub fn read_trajectory(path: &Path) -> Result<Trajectory, DatasetError> {
    let bytes = std::fs::read(path).map_err(|source| DatasetError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let bad = |message: String| DatasetError::Format {
        path: path.to_path_buf(),
        message,
    };
    let (_, header) = SafeTensors::read_metadata(&bytes).map_err(|e| bad(e.to_string()))?;
    let meta_json = header
        .metadata()
        .as_ref()
        .and_then(|m| m.get("wmnav"))
        .ok_or_else(|| bad("no wmnav metadata".into()))?;
    let meta: TrajectoryMeta = serde_json::from_str(meta_json).map_err(|e| bad(e.to_string()))?;
    let st = SafeTensors::deserialize(&bytes).map_err(|e| bad(e.to_string()))?;
    let get = |name: &str, dtype: Dtype| {
        let t = st.tensor(name).map_err(|e| bad(format!("{name}: {e}")))?;
        if t.dtype() != dtype {
            return Err(bad(format!(
                "{name} is {:?}, expected {dtype:?}",
                t.dtype()
            )));
        }
        Ok(t)
    };
    let frames = get("frames", Dtype::U8)?;
    let poses = get("poses", Dtype::F64)?;
    let actions = get("actions", Dtype::F32)?;
    let collisions = get("collisions", Dtype::U8)?;
    let n = meta.steps + 1;
    let (h, w) = (meta.camera.height as usize, meta.camera.width as usize);
    if frames.shape() != [n, h, w, 3]
        || poses.shape() != [n, 3]
        || actions.shape() != [meta.steps, 4]
        || collisions.shape() != [meta.steps]
    {
        return Err(bad("tensor shapes do not match the metadata".into()));
    }
    let f64s = |d: &[u8]| {
        d.chunks_exact(8)
            .map(|c| f64::from_le_bytes(c.try_into().expect("8 bytes")))
            .collect::<Vec<_>>()
    };
    let f32s = |d: &[u8]| {
        d.chunks_exact(4)
            .map(|c| f32::from_le_bytes(c.try_into().expect("4 bytes")))
            .collect::<Vec<_>>()
    };
    Ok(Trajectory {
        frames: frames.data().to_vec(),
        poses: f64s(poses.data())
            .chunks_exact(3)
            .map(|c| [c[0], c[1], c[2]])
            .collect(),
        actions: f32s(actions.data())
            .chunks_exact(4)
            .map(|c| [c[0], c[1], c[2], c[3]])
            .collect(),
        collisions: collisions.data().iter().map(|b| *b != 0).collect(),
        meta,
    })
}
