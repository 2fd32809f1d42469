//! Whether a world model learned its dynamics and uses its actions: its
//! K-step rollout loss on a fixed set of windows beside two references
//! (copying the last context frame; the same model under actions shuffled
//! across the batch), and how far its predictions move when only the
//! actions change (idle, straight, turning), relative to the true
//! frame-to-frame change of the features.
//!
//! A model has learned its dynamics where its loss is well below the
//! copy-last reference, and uses its actions where the shuffled loss is
//! well above its own and the action sensitivity is clearly above zero (an
//! AdaLN-Zero model that ignores its actions scores exactly 0).

use candle_core::{Result, Tensor};
use serde::{Deserialize, Serialize};

use super::losses::steps_loss;
use super::trainer::WindowBatch;
use super::Predictor;
use crate::se2::Action;

/// Forward speed of the `straight` and `turning` probe sequences, m/s.
pub const PROBE_SPEED: f64 = 0.5;
/// Yaw rate of the `turning` probe sequence, rad/s.
pub const PROBE_YAW_RATE: f64 = 1.0;

/// The diagnostics of one model on one fixed set of windows.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Diagnostics {
    /// Rollout horizon K.
    pub k: usize,
    /// Windows.
    pub windows: usize,
    /// The model's rollout loss (eq. 4) at K.
    pub loss: f64,
    /// The same loss of predicting the last context frame at every step.
    pub copy_last_loss: f64,
    /// The model's rollout loss with every window's actions (past and plan)
    /// taken from the next window of the batch (a cyclic shift: no window
    /// keeps its own).
    pub shuffled_loss: f64,
    /// Mean over the pairs of (idle, straight, turning) of the RMS
    /// difference between the K-th predictions, divided by the RMS true
    /// frame-to-frame change of the features in the same windows.
    pub action_sensitivity: f64,
    /// Change length: the mean over windows of the K-th prediction's
    /// distance from the last context frame over the mean of the true K-th
    /// frame's (below 1: the model predicts less change than there is, as
    /// a squared-error predictor does where it cannot tell outcomes apart;
    /// the `wm` agent's `change_scale` can stretch it back by 1 / this).
    /// None in logs older than the figure.
    #[serde(default)]
    pub change_ratio: Option<f64>,
}

impl Diagnostics {
    /// `1 - loss / copy_last_loss`: the share of the copy-last error removed.
    pub fn gain_over_copy(&self) -> f64 {
        1.0 - self.loss / self.copy_last_loss
    }

    /// `shuffled_loss / loss - 1`: how much worse the model is under foreign actions.
    pub fn shuffle_penalty(&self) -> f64 {
        self.shuffled_loss / self.loss - 1.0
    }
}

/// `n` copies of one action as a `[b, n, 4]` tensor.
fn constant_plan(a: Action, b: usize, n: usize, like: &Tensor) -> Result<Tensor> {
    let v: Vec<f32> = (0..b * n)
        .flat_map(|_| a.to_array().map(|x| x as f32))
        .collect();
    Tensor::from_vec(v, (b, n, 4), like.device())
}

/// The batch's rows shifted by one (row i gets row i + 1's values).
fn shift_rows(t: &Tensor) -> Result<Tensor> {
    let b = t.dim(0)?;
    if b < 2 {
        return Ok(t.clone());
    }
    Tensor::cat(&[t.narrow(0, 1, b - 1)?, t.narrow(0, 0, 1)?], 0)
}

fn rms(t: &Tensor) -> Result<f64> {
    Ok(t.sqr()?.mean_all()?.sqrt()?.to_scalar::<f32>()? as f64)
}

/// The diagnostics of `model` on `batch` (its plan length is K; `dt` is the step time, s).
pub fn diagnose(model: &dyn Predictor, batch: &WindowBatch, dt: f64) -> Result<Diagnostics> {
    let (b, k) = (batch.plan.dim(0)?, batch.plan.dim(1)?);
    let c = batch.context.dim(1)?;
    let scalar = |t: Tensor| -> Result<f64> { Ok(t.to_scalar::<f32>()? as f64) };
    let pred = model.rollout(&batch.context, &batch.past, &batch.plan)?;
    let loss = scalar(steps_loss(&pred, &batch.targets)?)?;
    let last = batch.context.narrow(1, c - 1, 1)?;
    let copy = last.repeat((1, k, 1, 1))?;
    let copy_last_loss = scalar(steps_loss(&copy, &batch.targets)?)?;
    let shuffled = model.rollout(
        &batch.context,
        &shift_rows(&batch.past)?,
        &shift_rows(&batch.plan)?,
    )?;
    let shuffled_loss = scalar(steps_loss(&shuffled, &batch.targets)?)?;
    // Action sensitivity: the same contexts under three plans.
    let probes = [
        Action::IDLE,
        Action::from_unicycle(PROBE_SPEED, 0.0, dt),
        Action::from_unicycle(PROBE_SPEED, PROBE_YAW_RATE, dt),
    ];
    let finals: Vec<Tensor> = probes
        .iter()
        .map(|&a| {
            let p = model.rollout(
                &batch.context,
                &batch.past,
                &constant_plan(a, b, k, &batch.plan)?,
            )?;
            p.narrow(1, k - 1, 1)
        })
        .collect::<Result<_>>()?;
    let mut moved = 0.0;
    for (i, j) in [(0, 1), (0, 2), (1, 2)] {
        moved += rms(&(&finals[i] - &finals[j])?)? / 3.0;
    }
    // Per window, the distance of the K-th frame from the last context frame.
    let spread = |x: &Tensor| -> Result<f64> {
        let d = (x.narrow(1, k - 1, 1)?.squeeze(1)? - last.squeeze(1)?)?;
        let per: Vec<f32> = d.sqr()?.flatten_from(1)?.sum(1)?.sqrt()?.to_vec1()?;
        Ok(per.iter().map(|v| f64::from(*v)).sum::<f64>() / per.len().max(1) as f64)
    };
    let change_ratio = spread(&pred)? / spread(&batch.targets)?.max(1e-12);
    let seq = Tensor::cat(&[&last, &batch.targets], 1)?;
    let step_change = rms(&(seq.narrow(1, 1, k)? - seq.narrow(1, 0, k)?)?)?;
    Ok(Diagnostics {
        k,
        windows: b,
        loss,
        copy_last_loss,
        shuffled_loss,
        action_sensitivity: moved / step_change.max(1e-12),
        change_ratio: Some(change_ratio),
    })
}
