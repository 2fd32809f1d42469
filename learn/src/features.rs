//! The feature cache: every frame of a dataset encoded once by a frozen
//! encoder, stored as f16 safetensors shards (one per trajectory) under
//! `DATA/features/ENCODER/`. Training reads the cache, never the images.

use std::path::{Path, PathBuf};

use anyhow::Context;
use candle_core::Tensor;
use half::f16;
use safetensors::tensor::{Dtype, TensorView};
use safetensors::SafeTensors;
use serde::{Deserialize, Serialize};
use wmnav_planner::encoder::{Encoder, ImageBatch};

use crate::dataset::{Dataset, Split, TrajectoryMeta};

/// What a cache shard says about itself.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FeatureMeta {
    /// Encoder name.
    pub encoder: String,
    /// Trajectory file the frames came from.
    pub trajectory: String,
    /// Frames.
    pub frames: usize,
    /// Patch grid (rows, cols).
    pub grid: (usize, usize),
    /// Feature dimension.
    pub dim: usize,
    /// The encoder's weights fingerprint (`Encoder::fingerprint`); empty in caches made before it was kept.
    #[serde(default)]
    pub fingerprint: String,
}

/// The cache folder of an encoder.
pub fn cache_dir(data: &Path, encoder: &str) -> PathBuf {
    data.join("features").join(encoder)
}

/// Writes one shard.
pub fn write_features(path: &Path, meta: &FeatureMeta, values: &[f32]) -> anyhow::Result<()> {
    let bytes: Vec<u8> = values
        .iter()
        .flat_map(|v| f16::from_f32(*v).to_le_bytes())
        .collect();
    let shape = vec![meta.frames, meta.grid.0 * meta.grid.1, meta.dim];
    let view = TensorView::new(Dtype::F16, shape, &bytes)?;
    let info =
        std::collections::HashMap::from([("wmnav".to_string(), serde_json::to_string(meta)?)]);
    let out = safetensors::serialize([("features", view)], Some(info))?;
    let tmp = path.with_extension("safetensors.tmp");
    std::fs::write(&tmp, out).with_context(|| format!("cannot write {}", tmp.display()))?;
    std::fs::rename(&tmp, path)?;
    Ok(())
}

/// Reads a shard's metadata only (its safetensors header).
pub fn read_meta(path: &Path) -> anyhow::Result<FeatureMeta> {
    use std::io::Read;
    let mut f =
        std::fs::File::open(path).with_context(|| format!("cannot read {}", path.display()))?;
    let mut len = [0u8; 8];
    f.read_exact(&mut len)?;
    let n = u64::from_le_bytes(len) as usize;
    anyhow::ensure!(n < 1 << 26, "{}: not a safetensors file", path.display());
    let mut header = vec![0u8; n];
    f.read_exact(&mut header)?;
    let v: serde_json::Value = serde_json::from_slice(&header)
        .with_context(|| format!("{}: unreadable safetensors header", path.display()))?;
    let text = v["__metadata__"]["wmnav"]
        .as_str()
        .with_context(|| format!("{}: no wmnav metadata", path.display()))?;
    Ok(serde_json::from_str(text)?)
}

/// Reads one shard as f32 values `[frames, N, D]` in row-major order.
pub fn read_features(path: &Path) -> anyhow::Result<(FeatureMeta, Vec<f32>)> {
    let meta = read_meta(path)?;
    let bytes = std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))?;
    let st = SafeTensors::deserialize(&bytes)?;
    let t = st.tensor("features")?;
    anyhow::ensure!(
        t.dtype() == Dtype::F16,
        "{}: features are {:?}, expected F16",
        path.display(),
        t.dtype()
    );
    let values = t
        .data()
        .chunks_exact(2)
        .map(|c| f16::from_le_bytes([c[0], c[1]]).to_f32())
        .collect();
    Ok((meta, values))
}

/// What `encode_dataset` did.
#[derive(Clone, Debug, Serialize)]
pub struct EncodeSummary {
    /// Shards written.
    pub written: usize,
    /// Shards already there.
    pub skipped: usize,
    /// Frames encoded.
    pub frames: usize,
    /// Seconds spent encoding.
    pub seconds: f64,
    /// Shards re-encoded because another encoder's weights made them.
    pub replaced: usize,
}

/// Encodes every trajectory of every split into the cache (resumable: existing shards are kept).
pub fn encode_dataset(
    ds: &Dataset,
    encoder: &dyn Encoder,
    batch: usize,
    progress: bool,
) -> anyhow::Result<EncodeSummary> {
    let id = (encoder.name(), encoder.fingerprint());
    fill_cache(ds, &id, progress, |m, t| {
        let per = t.frame_len();
        let mut values = Vec::new();
        let mut grid = (0, 0);
        for chunk in t.frames.chunks(per * batch.max(1)) {
            let f = encoder.encode(&ImageBatch {
                width: m.camera.width,
                height: m.camera.height,
                data: chunk,
            })?;
            grid = f.grid;
            values.extend(f.tokens.flatten_all()?.to_vec1::<f32>()?);
        }
        Ok((values, grid, encoder.dim()))
    })
}

/// Writes the privileged `pose` features of every frame of the dataset
/// (computed from the recorded true poses, no images read) into the cache,
/// as `encode_dataset` does for image encoders.
pub fn encode_poses(ds: &Dataset, progress: bool) -> anyhow::Result<EncodeSummary> {
    use wmnav_planner::encoder::{PoseEncoder, POSE_DIM, POSE_GRID};
    let enc = PoseEncoder::new();
    let id = (enc.name().to_string(), enc.fingerprint());
    fill_cache(ds, &id, progress, |_, t| {
        let values = t.poses.iter().flat_map(|p| enc.features(*p)).collect();
        Ok((values, POSE_GRID, POSE_DIM))
    })
}

/// Features `(values, grid, dim)` of one trajectory.
type TrajectoryFeatures = (Vec<f32>, (usize, usize), usize);

/// The cache of `(name, fingerprint)` for every trajectory of every split:
/// a shard with the same fingerprint is kept, one made by other weights is
/// computed again by `features`.
fn fill_cache(
    ds: &Dataset,
    (name, fingerprint): &(String, String),
    progress: bool,
    mut features: impl FnMut(
        &TrajectoryMeta,
        &crate::dataset::Trajectory,
    ) -> anyhow::Result<TrajectoryFeatures>,
) -> anyhow::Result<EncodeSummary> {
    let dir = cache_dir(&ds.root, name);
    std::fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let metas: Vec<TrajectoryMeta> = Split::ALL
        .iter()
        .map(|s| ds.manifest(*s))
        .collect::<anyhow::Result<Vec<_>>>()?
        .into_iter()
        .flat_map(|m| m.trajectories)
        .collect();
    let bar = crate::progress::task(metas.len() as u64, "trajectories", progress);
    let t0 = std::time::Instant::now();
    let mut s = EncodeSummary {
        written: 0,
        skipped: 0,
        replaced: 0,
        frames: 0,
        seconds: 0.0,
    };
    for m in &metas {
        let path = dir.join(&m.file);
        if path.exists() {
            if read_meta(&path).is_ok_and(|meta| meta.fingerprint == *fingerprint) {
                s.skipped += 1;
                bar.inc(1);
                continue;
            }
            // Made by other weights under the same name: encode again.
            s.replaced += 1;
        }
        let t = ds.load(m)?;
        let (values, grid, dim) = features(m, &t)?;
        let meta = FeatureMeta {
            encoder: name.clone(),
            trajectory: m.file.clone(),
            frames: t.poses.len(),
            grid,
            dim,
            fingerprint: fingerprint.clone(),
        };
        write_features(&path, &meta, &values)?;
        s.written += 1;
        s.frames += t.poses.len();
        bar.inc(1);
        bar.set_message(m.scene.clone());
    }
    bar.finish_and_clear();
    s.seconds = t0.elapsed().as_secs_f64();
    Ok(s)
}

/// The l2-normalised mean over patches of each frame: `[frames, D]` rows.
pub fn pooled(values: &[f32], frames: usize, n: usize, d: usize) -> Vec<Vec<f32>> {
    (0..frames)
        .map(|f| {
            let mut v = vec![0f32; d];
            for p in 0..n {
                let row = &values[(f * n + p) * d..(f * n + p + 1) * d];
                for (a, b) in v.iter_mut().zip(row) {
                    *a += b;
                }
            }
            let norm = v.iter().map(|x| x * x).sum::<f32>().sqrt().max(1e-12);
            v.iter_mut().for_each(|x| *x /= norm);
            v
        })
        .collect()
}

/// Features of a shard as a tensor `[frames, N, D]` on the CPU.
pub fn features_tensor(meta: &FeatureMeta, values: Vec<f32>) -> candle_core::Result<Tensor> {
    Tensor::from_vec(
        values,
        (meta.frames, meta.grid.0 * meta.grid.1, meta.dim),
        &candle_core::Device::Cpu,
    )
}
