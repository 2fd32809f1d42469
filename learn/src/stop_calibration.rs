//! STOP for the `wm` agent: a threshold on the current frame's cost to the
//! goal (the planning cost `1 - cos(pool(frame), pool(goal))`, paper
//! section 3.4, applied to the observed frame instead of a prediction),
//! calibrated on recorded trajectories and stored with the model as
//! `stop.json`.
//!
//! Calibration pairs every recorded frame with the frames 1 to
//! [`STOP_MAX_GAP`] steps after it in the same trajectory and within
//! [`STOP_APPROACH_RADIUS`] of it, as if the later frame were the goal
//! image. A pair is positive when the two recorded poses
//! satisfy the task's success test (within `success_distance` and
//! `success_heading_deg`). The threshold is the largest cost at which the
//! pairs below it are positive at least [`STOP_PRECISION`] of the time: a
//! wrong STOP ends an episode as a failure, while a missed one only lets the
//! agent drive on. No such threshold (a cost that does not tell near from far)
//! is recorded as none, and the agent then never stops.

use std::path::Path;

use candle_core::{Device, Tensor};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::input_error::InputError;
use crate::model_inputs::PooledSplit;

/// File name of the calibration in a model folder.
pub const STOP_FILE: &str = "stop.json";
/// Format tag of `stop.json`.
pub const STOP_FORMAT: &str = "wmnav-stop/1";
/// Precision the threshold must keep on the calibration pairs.
pub const STOP_PRECISION: f64 = 0.95;
/// Largest step gap of a calibration pair (20 s at 0.5 s a step).
pub const STOP_MAX_GAP: usize = 40;
/// Largest distance between the two poses of a calibration pair (m): STOP
/// is decided while approaching a goal, so the pairs are those an approach
/// meets; far pairs are easy negatives that would flatter the precision
/// (with every pair, the threshold stopped a pose model short of the goal in
/// 33 of 72 near episodes).
pub const STOP_APPROACH_RADIUS: f64 = 2.0;
/// At most this many pairs are scored (drawn with the seed).
pub const STOP_MAX_PAIRS: usize = 20_000;
/// Fewest pairs below the threshold for the precision to count.
const MIN_BELOW: usize = 20;

/// A calibrated STOP threshold and how it was measured.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StopCalibration {
    /// [`STOP_FORMAT`].
    pub format: String,
    /// STOP when the current frame's cost to the goal is below this; None:
    /// no threshold reached the precision, never stop.
    pub threshold: Option<f64>,
    /// The precision the threshold was chosen to keep (`--precision`;
    /// [`STOP_PRECISION`] unless asked otherwise).
    #[serde(default = "default_target")]
    pub target_precision: f64,
    /// Positives among the pairs below the threshold.
    pub precision: f64,
    /// Share of the positive pairs below the threshold.
    pub recall: f64,
    /// Pairs scored.
    pub pairs: usize,
    /// Positive pairs among them.
    pub positives: usize,
    /// Success distance the pairs were labelled with (m).
    pub success_distance: f64,
    /// Success heading the pairs were labelled with (deg).
    pub success_heading_deg: f64,
    /// The dataset and split the pairs came from.
    pub data: String,
    /// Split name.
    pub split: String,
    /// Fingerprint of the features' encoder.
    pub encoder_fingerprint: String,
    /// Seed of the pair draw.
    pub seed: u64,
    /// Training step of the model it was calibrated for (a later model
    /// in the same folder must be recalibrated).
    pub model_step: usize,
}

fn default_target() -> f64 {
    STOP_PRECISION
}

/// Calibrates the STOP threshold on `split` (module docs): the largest
/// cost whose pairs below it are at least `target` positive.
pub fn calibrate(
    split: &PooledSplit,
    success_distance: f64,
    success_heading_deg: f64,
    seed: u64,
    target: f64,
) -> candle_core::Result<StopCalibration> {
    let mut pairs: Vec<(usize, usize, usize)> = Vec::new();
    for (ti, t) in split.trajectories.iter().enumerate() {
        for i in 0..t.frames {
            for j in i + 1..(i + 1 + STOP_MAX_GAP).min(t.frames) {
                let (p, q) = (t.poses[i], t.poses[j]);
                if (p[0] - q[0]).hypot(p[1] - q[1]) <= STOP_APPROACH_RADIUS {
                    pairs.push((ti, i, j));
                }
            }
        }
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5709);
    if pairs.len() > STOP_MAX_PAIRS {
        // A partial Fisher-Yates draw, then manifest order for readability.
        for k in 0..STOP_MAX_PAIRS {
            let r = rng.random_range(k..pairs.len());
            pairs.swap(k, r);
        }
        pairs.truncate(STOP_MAX_PAIRS);
        pairs.sort_unstable();
    }
    let nd = split.frame_len();
    let mut a = Vec::with_capacity(pairs.len() * nd);
    let mut b = Vec::with_capacity(pairs.len() * nd);
    let mut positive = Vec::with_capacity(pairs.len());
    for &(ti, i, j) in &pairs {
        let t = &split.trajectories[ti];
        a.extend_from_slice(&t.features[i * nd..(i + 1) * nd]);
        b.extend_from_slice(&t.features[j * nd..(j + 1) * nd]);
        let (p, q) = (t.poses[i], t.poses[j]);
        let heading = wmnav_scenes::wrap_deg((p[2] - q[2]).to_degrees()).abs();
        positive.push(
            (p[0] - q[0]).hypot(p[1] - q[1]) <= success_distance && heading <= success_heading_deg,
        );
    }
    let shape = (pairs.len(), split.n, split.d);
    let costs = frame_goal_costs(
        &Tensor::from_vec(a, shape, &Device::Cpu)?,
        &Tensor::from_vec(b, shape, &Device::Cpu)?,
    )?;
    let positives = positive.iter().filter(|p| **p).count();
    let (threshold, precision, recall) = pick_threshold(&costs, &positive, positives, target);
    Ok(StopCalibration {
        format: STOP_FORMAT.to_string(),
        threshold,
        target_precision: target,
        precision,
        recall,
        pairs: pairs.len(),
        positives,
        success_distance,
        success_heading_deg,
        data: String::new(),
        split: String::new(),
        encoder_fingerprint: split.fingerprint.clone(),
        seed,
        model_step: 0,
    })
}

/// The STOP cost of frames `[P, N, D]` against goals `[P, N, D]`: the
/// planning cost, the one function the agent applies in the loop.
pub fn frame_goal_costs(frames: &Tensor, goals: &Tensor) -> candle_core::Result<Vec<f64>> {
    Ok(wmnav_planner::wm::losses::planning_cost(frames, goals)?
        .to_vec1::<f32>()?
        .into_iter()
        .map(f64::from)
        .collect())
}

/// The largest threshold keeping precision `target` with at least
/// [`MIN_BELOW`] pairs below it, with its precision and recall.
fn pick_threshold(
    costs: &[f64],
    positive: &[bool],
    positives: usize,
    target: f64,
) -> (Option<f64>, f64, f64) {
    let mut order: Vec<usize> = (0..costs.len()).collect();
    order.sort_by(|&x, &y| costs[x].total_cmp(&costs[y]));
    let mut best = None;
    let mut hits = 0usize;
    for (rank, &i) in order.iter().enumerate() {
        hits += positive[i] as usize;
        let below = rank + 1;
        let next = order.get(rank + 1).map(|&n| costs[n]);
        // A threshold can only sit between two distinct costs.
        if below >= MIN_BELOW
            && hits as f64 >= target * below as f64
            && next.is_none_or(|n| n > costs[i])
        {
            let t = next.map_or(costs[i], |n| 0.5 * (costs[i] + n));
            best = Some((
                t,
                hits as f64 / below as f64,
                hits as f64 / positives.max(1) as f64,
            ));
        }
    }
    match best {
        Some((t, p, r)) => (Some(t), p, r),
        None => (None, 0.0, 0.0),
    }
}

/// Calibrates the model in `model` on `data`'s `split` with the task's
/// default success test at precision `target` and writes `stop.json` next
/// to its weights.
pub fn calibrate_model(
    model: &Path,
    data: &Path,
    split: crate::dataset::Split,
    seed: u64,
    target: f64,
) -> anyhow::Result<StopCalibration> {
    let wm = wmnav_planner::WorldModel::load(model, &Device::Cpu)?;
    let ds = crate::dataset::Dataset::open(data)?;
    let pooled =
        crate::model_inputs::load_pooled_split(&ds, &wm.state.encoder, split, wm.config().grid)?;
    pooled.check_trained_on(
        data,
        &wm.state.encoder,
        (model, wm.state.encoder_fingerprint.as_deref()),
    )?;
    let task = wmnav_scenes::TaskThresholds::default();
    let mut c = calibrate(
        &pooled,
        task.success_distance,
        task.success_heading_deg,
        seed,
        target,
    )?;
    c.data = data.display().to_string();
    c.split = split.as_str().to_string();
    c.model_step = wm.state.step;
    save(model, &c)?;
    Ok(c)
}

/// Where a model folder keeps `stop.json`: beside its trainer.json (a run
/// folder's `checkpoint/`).
pub fn stop_path(dir: &Path) -> std::path::PathBuf {
    wmnav_planner::latent_planner::model_dir(dir)
        .unwrap_or_else(|| dir.to_path_buf())
        .join(STOP_FILE)
}

/// Writes `stop.json` into a model folder.
pub fn save(dir: &Path, c: &StopCalibration) -> anyhow::Result<()> {
    let path = stop_path(dir);
    std::fs::write(&path, serde_json::to_string_pretty(c)? + "\n")
        .map_err(|e| anyhow::anyhow!("cannot write {}: {e}", path.display()))
}

/// Reads a model folder's `stop.json`, if it has one; `step` is the
/// loaded model's training step, which the calibration must name.
pub fn load(dir: &Path, step: usize) -> anyhow::Result<Option<StopCalibration>> {
    let path = stop_path(dir);
    if !path.exists() {
        return Ok(None);
    }
    let text = std::fs::read_to_string(&path)
        .map_err(|e| anyhow::anyhow!("cannot read {}: {e}", path.display()))?;
    let c: StopCalibration = serde_json::from_str(&text).map_err(|e| {
        InputError(format!(
            "{}: not a STOP calibration ({e}); rerun `wmnav calibrate-stop --model {}`",
            path.display(),
            dir.display()
        ))
    })?;
    if c.format != STOP_FORMAT {
        return Err(InputError(format!(
            "{}: format {:?}, expected {STOP_FORMAT:?}; rerun `wmnav calibrate-stop --model {}`",
            path.display(),
            c.format,
            dir.display()
        ))
        .into());
    }
    if c.model_step != step {
        return Err(InputError(format!(
            "{}: calibrated for the model at step {}, but the model in the folder is at step {step}; rerun `wmnav calibrate-stop --model {}`",
            path.display(),
            c.model_step,
            dir.display()
        ))
        .into());
    }
    Ok(Some(c))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_threshold_keeps_the_precision() {
        // Costs 0..100; positives are the 30 cheapest and every 5th above.
        let costs: Vec<f64> = (0..100).map(|i| i as f64).collect();
        let positive: Vec<bool> = (0..100).map(|i| i < 30 || i % 5 == 0).collect();
        let n = positive.iter().filter(|p| **p).count();
        let (t, p, r) = pick_threshold(&costs, &positive, n, STOP_PRECISION);
        let t = t.expect("a threshold");
        let below: Vec<usize> = (0..100).filter(|&i| costs[i] < t).collect();
        let hits = below.iter().filter(|&&i| positive[i]).count();
        assert!(hits as f64 >= STOP_PRECISION * below.len() as f64);
        assert!((p - hits as f64 / below.len() as f64).abs() < 1e-12);
        assert!(r > 0.0 && r <= 1.0);
        // One more pair below would break it.
        let next = (0..100).find(|&i| costs[i] > t).unwrap();
        assert!(
            ((hits + positive[next] as usize) as f64) < STOP_PRECISION * (below.len() + 1) as f64
        );
        // A cost that does not separate the classes gets no threshold.
        let mixed: Vec<bool> = (0..100).map(|i| i % 2 == 0).collect();
        assert_eq!(pick_threshold(&costs, &mixed, 50, STOP_PRECISION).0, None);
        // A stricter precision gives a lower threshold that keeps it.
        let (strict, sp, sr) = pick_threshold(&costs, &positive, n, 0.99);
        let strict = strict.expect("a stricter threshold");
        assert!(
            strict < t && sp >= 0.99 && sr <= r,
            "{strict} {sp} {sr} against {t} {r}"
        );
    }
}
