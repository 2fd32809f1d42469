//! One path for what a world model is given: training windows, offline
//! evaluation and the closed-loop `wm` agent pool features, cut windows and
//! build the context with these functions, so the three cannot disagree.
//!
//! - An encoder's tokens become the model's features through
//!   [`model_features`] everywhere: rounded to the cache's precision (f16,
//!   as the cache stores them) and average-pooled to the model's grid. The
//!   closed loop rounds fresh tokens exactly as the cache did.
//! - A window at frame `current` is the C frames up to and including it,
//!   the C - 1 actions between them, the K actions from it and the K frames
//!   after it ([`window_at`]); the actions are the recorded displacements
//!   (in the closed loop: the displacements the robot's odometry measured).
//! - Fewer than C frames (an episode's first steps) are padded by repeating
//!   the first frame with idle actions ([`context_tensors`]).

use std::path::Path;

use candle_core::{Device, Tensor};
use half::f16;
use wmnav_planner::Action;

use crate::dataset::{Dataset, Split};
use crate::features::{cache_dir, read_features};
use crate::input_error::InputError;

pub use wmnav_planner::encoder::pool_grid;

/// What a model is given for one frame: the encoder's `h x w` grid of
/// `d`-vectors rounded to the cache's precision (f16, what `wmnav encode`
/// stores; idempotent on cached values) and then average-pooled to the
/// model's `gh x gw` grid. Training and offline evaluation (through the
/// cache) and the closed-loop agent (on fresh tokens) all call this, so
/// the agent sees the numbers training saw.
pub fn model_features(
    tokens: &[f32],
    from: (usize, usize),
    d: usize,
    to: (usize, usize),
) -> Vec<f32> {
    let mut rounded = tokens.to_vec();
    to_cache_precision(&mut rounded);
    pool_grid(&rounded, from, d, to)
}

/// Rounds features to the cache's precision (f16).
pub fn to_cache_precision(values: &mut [f32]) {
    for v in values {
        *v = f16::from_f32(*v).to_f32();
    }
}

/// One trajectory's pooled features and recorded actions.
#[derive(Clone, Debug)]
pub struct PooledTrajectory {
    /// Features `[frames][N * D]`, row-major.
    pub features: Vec<f32>,
    /// Actions `[frames - 1]`.
    pub actions: Vec<[f32; 4]>,
    /// The recorded world poses (x, y, yaw rad), one per frame: for
    /// calibrations that need ground truth (STOP), never a model input.
    pub poses: Vec<[f64; 3]>,
    /// Frames.
    pub frames: usize,
}

/// A split's cached features pooled to a grid.
#[derive(Clone, Debug)]
pub struct PooledSplit {
    /// In manifest order.
    pub trajectories: Vec<PooledTrajectory>,
    /// Tokens per frame.
    pub n: usize,
    /// Feature width.
    pub d: usize,
    /// The encoder fingerprint the cache records (empty for old caches).
    pub fingerprint: String,
}

impl PooledSplit {
    /// Whether a model trained on `trained` (its `encoder_fingerprint`) may
    /// read these features: made by other weights of its encoder, they are
    /// an input error naming the data, the model and the fix, as the `wm`
    /// agent's stale-encoder check is in the loop. Runs and caches made
    /// before fingerprints were kept pass.
    pub fn check_trained_on(
        &self,
        data: &Path,
        encoder: &str,
        (model, trained): (&Path, Option<&str>),
    ) -> Result<(), InputError> {
        match trained {
            Some(trained) if !self.fingerprint.is_empty() && self.fingerprint != trained => {
                Err(InputError(format!(
                    "{}: features of {encoder} weights {}, but the model {} was trained on {trained}; \
                     rerun `wmnav encode --encoder {encoder} --data {}` with the weights it was trained with, \
                     or evaluate a model trained on these features",
                    data.display(),
                    self.fingerprint,
                    model.display(),
                    data.display(),
                )))
            }
            _ => Ok(()),
        }
    }
}

/// Loads a split's cached features of `encoder`, pooled to `grid`, with
/// the recorded actions. Missing caches and mixed fingerprints are input errors.
pub fn load_pooled_split(
    ds: &Dataset,
    encoder: &str,
    split: Split,
    grid: (usize, usize),
) -> anyhow::Result<PooledSplit> {
    let dir = cache_dir(&ds.root, encoder);
    if !dir.exists() {
        return Err(InputError(format!(
            "{}: no feature cache for encoder {encoder:?}; run `wmnav encode --encoder {encoder} --data {}`",
            dir.display(),
            ds.root.display()
        ))
        .into());
    }
    let m = ds.manifest(split)?;
    let mut trajectories = Vec::new();
    let mut d = 0;
    let mut fingerprint: Option<String> = None;
    for t in &m.trajectories {
        let shard = dir.join(&t.file);
        if !shard.exists() {
            return Err(InputError(format!(
                "{}: missing from the cache; rerun `wmnav encode --encoder {encoder} --data {}`",
                shard.display(),
                ds.root.display()
            ))
            .into());
        }
        let (fm, values) = read_features(&shard)?;
        anyhow::ensure!(
            fm.encoder == encoder,
            "{}: features of {:?}, expected {encoder:?}",
            shard.display(),
            fm.encoder
        );
        match &fingerprint {
            None => fingerprint = Some(fm.fingerprint.clone()),
            Some(f) if *f != fm.fingerprint => {
                return Err(InputError(format!(
                    "{}: made by other {encoder} weights than the rest of the cache; rerun `wmnav encode --encoder {encoder} --data {}`",
                    shard.display(),
                    ds.root.display()
                ))
                .into())
            }
            _ => {}
        }
        d = fm.dim;
        let per = fm.grid.0 * fm.grid.1 * fm.dim;
        let features: Vec<f32> = values
            .chunks(per)
            .flat_map(|f| model_features(f, fm.grid, fm.dim, grid))
            .collect();
        let recorded = ds.load(t)?;
        trajectories.push(PooledTrajectory {
            features,
            actions: recorded.actions,
            poses: recorded.poses,
            frames: fm.frames,
        });
    }
    Ok(PooledSplit {
        trajectories,
        n: grid.0 * grid.1,
        d,
        fingerprint: fingerprint.unwrap_or_default(),
    })
}

/// A window of a trajectory: what one training sample or one offline plan is given.
#[derive(Clone, Debug, PartialEq)]
pub struct Window {
    /// The C context frames, `[C][N * D]`.
    pub context: Vec<f32>,
    /// The C - 1 actions between them.
    pub past: Vec<[f32; 4]>,
    /// The K actions from the last context frame on.
    pub plan: Vec<[f32; 4]>,
    /// The K frames after it, `[K][N * D]`.
    pub targets: Vec<f32>,
}

/// The idle action as the model reads it.
const IDLE: [f32; 4] = [0.0, 0.0, 0.0, 1.0];

impl PooledSplit {
    /// Tokens times width of one frame.
    pub fn frame_len(&self) -> usize {
        self.n * self.d
    }

    /// The window of trajectory `traj` whose last context frame is
    /// `current`, with C context frames and horizon K; None when the K
    /// frames after it are not in the trajectory. A window starting before
    /// frame 0 is padded as the closed loop pads an episode's first steps
    /// (the first frame repeated, idle actions between the copies: the
    /// robot stood still before the recording), so training sees the
    /// contexts the agent builds.
    pub fn window_at(&self, traj: usize, current: usize, c: usize, k: usize) -> Option<Window> {
        let t = self.trajectories.get(traj)?;
        if current + k >= t.frames {
            return None;
        }
        let nd = self.frame_len();
        let pad = (c - 1).saturating_sub(current);
        let first = (current + 1).saturating_sub(c);
        let mut context = Vec::with_capacity(c * nd);
        let mut past = Vec::with_capacity(c - 1);
        for _ in 0..pad {
            context.extend_from_slice(&t.features[..nd]);
        }
        past.extend(std::iter::repeat_n(IDLE, pad));
        context.extend_from_slice(&t.features[first * nd..(current + 1) * nd]);
        past.extend_from_slice(&t.actions[first..current]);
        Some(Window {
            context,
            past,
            plan: t.actions[current..current + k].to_vec(),
            targets: t.features[(current + 1) * nd..(current + 1 + k) * nd].to_vec(),
        })
    }

    /// One frame's features as a `[N, D]` tensor.
    pub fn frame(&self, traj: usize, i: usize) -> candle_core::Result<Tensor> {
        let nd = self.frame_len();
        Tensor::from_vec(
            self.trajectories[traj].features[i * nd..(i + 1) * nd].to_vec(),
            (self.n, self.d),
            &Device::Cpu,
        )
    }

    /// Windows as a training batch (context `[B, C, N, D]`, past, plan, targets).
    pub fn batch(
        &self,
        windows: &[Window],
    ) -> candle_core::Result<wmnav_planner::wm::trainer::WindowBatch> {
        let b = windows.len();
        let c = windows.first().map_or(1, |w| w.past.len() + 1);
        let k = windows.first().map_or(1, |w| w.plan.len());
        let (n, d) = (self.n, self.d);
        let cat =
            |f: &dyn Fn(&Window) -> Vec<f32>| -> Vec<f32> { windows.iter().flat_map(f).collect() };
        let dev = Device::Cpu;
        Ok(wmnav_planner::wm::trainer::WindowBatch {
            context: Tensor::from_vec(cat(&|w| w.context.clone()), (b, c, n, d), &dev)?,
            past: Tensor::from_vec(
                cat(&|w| w.past.iter().flatten().copied().collect()),
                (b, c - 1, 4),
                &dev,
            )?,
            plan: Tensor::from_vec(
                cat(&|w| w.plan.iter().flatten().copied().collect()),
                (b, k, 4),
                &dev,
            )?,
            targets: Tensor::from_vec(cat(&|w| w.targets.clone()), (b, k, n, d), &dev)?,
        })
    }
}

/// The context tensors `[1, C, N, D]` and `[1, C - 1, 4]` from the frames
/// seen so far (oldest first, each `[N, D]`) and the actions between them;
/// fewer than C frames are padded by repeating the first with idle actions.
pub fn context_tensors(
    frames: &[Tensor],
    actions: &[Action],
    c: usize,
) -> candle_core::Result<(Tensor, Tensor)> {
    assert!(!frames.is_empty() && actions.len() + 1 == frames.len());
    let mut fs: Vec<Tensor> = Vec::with_capacity(c);
    let mut acts: Vec<Action> = Vec::with_capacity(c - 1);
    let pad = c.saturating_sub(frames.len());
    for _ in 0..pad {
        fs.push(frames[0].clone());
        acts.push(Action::IDLE);
    }
    let start = frames.len().saturating_sub(c);
    fs.extend(frames[start..].iter().cloned());
    acts.extend(actions[start..].iter().copied());
    let ctx = Tensor::stack(&fs, 0)?.unsqueeze(0)?;
    let v: Vec<f32> = acts
        .iter()
        .flat_map(|a| a.to_array().map(|x| x as f32))
        .collect();
    let past = Tensor::from_vec(v, (1, c - 1, 4), &Device::Cpu)?;
    Ok((ctx, past))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::features::{read_features, write_features, FeatureMeta};

    /// The agent's path (fresh tokens through `model_features`) gives the
    /// same numbers, bit for bit, as training's (tokens written to the f16
    /// cache, read back, through `model_features`), and not those of
    /// pooling first and rounding after.
    #[test]
    fn fresh_tokens_reach_the_model_as_cached_tokens_do() {
        let (grid, d, to) = ((4, 6), 5, (2, 2));
        let tokens: Vec<f32> = (0..grid.0 * grid.1 * d)
            .map(|i| ((i as f32) * 0.7311).sin() * 3.0 + 0.001 * i as f32)
            .collect();
        let dir = std::env::temp_dir().join(format!("wmnav-mi-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("t.safetensors");
        let meta = FeatureMeta {
            encoder: "test".into(),
            trajectory: "t".into(),
            frames: 1,
            grid,
            dim: d,
            fingerprint: "f".into(),
        };
        write_features(&path, &meta, &tokens).unwrap();
        let (_, cached) = read_features(&path).unwrap();
        std::fs::remove_dir_all(&dir).ok();
        let training = model_features(&cached, grid, d, to);
        let agent = model_features(&tokens, grid, d, to);
        assert_eq!(
            training.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
            agent.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
        );
        let mut pooled_then_rounded = pool_grid(&tokens, grid, d, to);
        to_cache_precision(&mut pooled_then_rounded);
        assert_ne!(
            pooled_then_rounded, training,
            "the order matters for these tokens"
        );
    }
}
