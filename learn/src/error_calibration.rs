//! The model's own error as a planning cost, fitted: `wmnav
//! calibrate-error` measures how far a trained predictor's t-step
//! predictions of the recorded actions land from the true frames, in the
//! planning cost's units (`u_t = 1 - cos(pool(p_t), pool(z_t))`), on fixed
//! windows of a split, and fits per step `u_t = a_t + b_t T_t + c_t D_t` on
//! the plan's summed absolute heading change `T_t` (rad) and summed
//! distance `D_t` (m) up to step t. The slopes are the `wm` agent's
//! `error_cost` setting (`wmnav_planner::error_cost`, which says why the
//! plug-in cost underprices a plan whose outcome the model cannot tell);
//! the fit is written beside the weights as `error.json`.

use std::path::Path;

use candle_core::Tensor;
use serde::{Deserialize, Serialize};
use wmnav_planner::error_cost::{summed_progress, ErrorCost};
use wmnav_planner::wm::losses::planning_cost;
use wmnav_planner::wm::trainer::WindowBatch;
use wmnav_planner::Action;

use crate::dataset::{Dataset, Split};
use crate::train::FeatureWindows;

/// File name of the fit in a model folder.
pub const ERROR_FILE: &str = "error.json";
/// Format tag of `error.json`.
pub const ERROR_FORMAT: &str = "wmnav-error/1";
/// Windows fitted on by default (fixed windows of the split, stride 8).
pub const ERROR_WINDOWS: usize = 1024;

/// One step's fit.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StepFit {
    /// The step, from 1.
    pub step: usize,
    /// Mean `u_t` over the windows.
    pub mean_error: f64,
    /// `a_t`.
    pub intercept: f64,
    /// `b_t`, per rad of summed absolute heading change.
    pub turn: f64,
    /// `c_t`, per metre of summed distance.
    pub dist: f64,
    /// Share of the variance of `u_t` the fit explains.
    pub r2: f64,
    /// Mean `u_t` of the windows whose plan turns less than 0.2 rad up to t.
    pub straight_error: Option<f64>,
    /// Mean `u_t` of the windows whose plan turns more than 0.6 rad up to t.
    pub turning_error: Option<f64>,
}

/// A model's fitted error and where it was measured.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ErrorFit {
    /// [`ERROR_FORMAT`].
    pub format: String,
    /// The dataset folder.
    pub data: String,
    /// Its split.
    pub split: String,
    /// Windows fitted on.
    pub windows: usize,
    /// The training step of the model fitted.
    pub model_step: usize,
    /// Per step, 1 to the horizon.
    pub steps: Vec<StepFit>,
}

impl ErrorFit {
    /// The planner's term: the turn slopes, and the distance slopes when
    /// `with_dist` (docs/planning.md says why the default leaves them out).
    pub fn error_cost(&self, with_dist: bool) -> ErrorCost {
        ErrorCost {
            turn: self.steps.iter().map(|s| s.turn).collect(),
            dist: if with_dist {
                self.steps.iter().map(|s| s.dist).collect()
            } else {
                Vec::new()
            },
        }
    }
}

/// Least squares of `y` on `[1, x1, x2]` (normal equations, Gauss-Jordan
/// with partial pivoting): the coefficients and R^2; None when the design
/// is singular (every plan alike).
pub fn least_squares(x: &[[f64; 2]], y: &[f64]) -> Option<([f64; 3], f64)> {
    let row = |v: &[f64; 2]| [1.0, v[0], v[1]];
    let mut a = [[0f64; 4]; 3];
    for (xi, yi) in x.iter().zip(y) {
        let r = row(xi);
        for i in 0..3 {
            for j in 0..3 {
                a[i][j] += r[i] * r[j];
            }
            a[i][3] += r[i] * yi;
        }
    }
    for col in 0..3 {
        let p = (col..3).max_by(|&i, &j| a[i][col].abs().total_cmp(&a[j][col].abs()))?;
        a.swap(col, p);
        let d = a[col][col];
        if d.abs() < 1e-9 * (1.0 + a[0][0]) {
            return None;
        }
        for v in a[col].iter_mut() {
            *v /= d;
        }
        let pivot = a[col];
        for (r, row) in a.iter_mut().enumerate() {
            if r != col {
                let f = row[col];
                for (v, p) in row.iter_mut().zip(pivot) {
                    *v -= f * p;
                }
            }
        }
    }
    let beta = [a[0][3], a[1][3], a[2][3]];
    let mean = y.iter().sum::<f64>() / y.len() as f64;
    let (mut res, mut tot) = (0f64, 0f64);
    for (xi, yi) in x.iter().zip(y) {
        res += (yi - (beta[0] + beta[1] * xi[0] + beta[2] * xi[1])).powi(2);
        tot += (yi - mean).powi(2);
    }
    Some((beta, if tot > 0.0 { 1.0 - res / tot } else { 0.0 }))
}

/// `windows` fixed windows of `horizon` steps of `data`'s `split` as the
/// model `wm` (loaded from `model`) reads them: its encoder's cache pooled
/// to its grid, checked to be the features it was trained on, its context.
/// What `calibrate-error` fits on (and `examples/error_whitening.rs`).
pub fn model_split_windows(
    wm: &wmnav_planner::WorldModel,
    model: &Path,
    data: &Path,
    split: Split,
    windows: usize,
    horizon: usize,
) -> anyhow::Result<WindowBatch> {
    let ds = Dataset::open(data)?;
    let cfg = *wm.config();
    let pooled = crate::model_inputs::load_pooled_split(&ds, &wm.state.encoder, split, cfg.grid)?;
    pooled.check_trained_on(
        data,
        &wm.state.encoder,
        (model, wm.state.encoder_fingerprint.as_deref()),
    )?;
    let source = FeatureWindows::from_split(pooled, cfg.context);
    source.fixed_windows(windows, horizon)?.ok_or_else(|| {
        crate::input_error::InputError(format!(
            "{}: the {} split has no window of {horizon} steps after a {}-frame context; \
             record longer trajectories or fit on another --split",
            data.display(),
            split.as_str(),
            cfg.context
        ))
        .into()
    })
}

/// Fits the model in `model` on `data`'s `split` over `windows` fixed
/// windows of `horizon` steps and writes `error.json` beside its weights.
pub fn calibrate_model(
    model: &Path,
    data: &Path,
    split: Split,
    windows: usize,
    horizon: usize,
) -> anyhow::Result<ErrorFit> {
    let wm = wmnav_planner::WorldModel::load(model, &candle_core::Device::Cpu)?;
    let batch = model_split_windows(&wm, model, data, split, windows, horizon)?;
    let b = batch.plan.dim(0)?;
    let pred = wm
        .predictor
        .rollout(&batch.context, &batch.past, &batch.plan)?;
    // Each window's [T_t, D_t] per step, as the planner's price reads a plan.
    let progress: Vec<Vec<[f64; 2]>> = batch
        .plan
        .to_vec3::<f32>()?
        .into_iter()
        .map(|w| {
            let plan: Vec<Action> = w
                .into_iter()
                .map(|a| Action::from_array([0, 1, 2, 3].map(|k| f64::from(a[k]))))
                .collect();
            summed_progress(&plan)
        })
        .collect();
    let mut steps = Vec::with_capacity(horizon);
    for t in 0..horizon {
        // The planning cost of the prediction against the true frame.
        let at = |x: &Tensor| x.narrow(1, t, 1)?.squeeze(1);
        let u: Vec<f64> = planning_cost(&at(&pred)?, &at(&batch.targets)?)?
            .to_vec1::<f32>()?
            .into_iter()
            .map(f64::from)
            .collect();
        let x: Vec<[f64; 2]> = progress.iter().map(|w| w[t]).collect();
        let Some((beta, r2)) = least_squares(&x, &u) else {
            return Err(crate::input_error::InputError(format!(
                "{}: every recorded plan of the {} split turns and drives alike up to step {}; \
                 the error's slopes cannot be fitted (fit on a split with varied driving)",
                data.display(),
                split.as_str(),
                t + 1
            ))
            .into());
        };
        let group = |keep: &dyn Fn(f64) -> bool| {
            let v: Vec<f64> = (0..b).filter(|&i| keep(x[i][0])).map(|i| u[i]).collect();
            (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
        };
        steps.push(StepFit {
            step: t + 1,
            mean_error: u.iter().sum::<f64>() / b as f64,
            intercept: beta[0],
            turn: beta[1],
            dist: beta[2],
            r2,
            straight_error: group(&|turn| turn < 0.2),
            turning_error: group(&|turn| turn > 0.6),
        });
    }
    let fit = ErrorFit {
        format: ERROR_FORMAT.to_string(),
        data: data.display().to_string(),
        split: split.as_str().to_string(),
        windows: b,
        model_step: wm.state.step,
        steps,
    };
    let path = wmnav_planner::latent_planner::model_dir(model)
        .unwrap_or_else(|| model.to_path_buf())
        .join(ERROR_FILE);
    std::fs::write(&path, serde_json::to_string_pretty(&fit)? + "\n")
        .map_err(|e| anyhow::anyhow!("cannot write {}: {e}", path.display()))?;
    Ok(fit)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn least_squares_recovers_a_plane_and_refuses_a_singular_design() {
        let x: Vec<[f64; 2]> = (0..50)
            .map(|i| [(i % 7) as f64 * 0.3, (i % 5) as f64 * 0.2 + 0.01 * i as f64])
            .collect();
        let y: Vec<f64> = x.iter().map(|v| 0.1 + 0.25 * v[0] - 0.05 * v[1]).collect();
        let (b, r2) = least_squares(&x, &y).unwrap();
        for (got, want) in b.iter().zip([0.1, 0.25, -0.05]) {
            assert!((got - want).abs() < 1e-9, "{b:?}");
        }
        assert!((r2 - 1.0).abs() < 1e-9);
        let same = vec![[0.5, 1.0]; 10];
        assert!(least_squares(&same, &[0.2; 10]).is_none());
    }
}
