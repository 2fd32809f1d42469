//! `wmnav offline-eval` (paper section 4.3): plans with CEM on recorded
//! test windows whose goal is the frame K = 6 steps ahead, and compares the
//! plan's waypoints with the recorded ones (AOE, MAOE, ADE, MADE); plus the
//! cost-monotonicity diagnostic: over perturbed versions of the recorded
//! action sequence, the Spearman correlation between the trajectory's
//! deviation from the recorded one and the model's planning cost (a
//! monotone cost, correlation 1, is the paper's thesis).
//!
//! Beside the models, control rows that any learned model must beat (one
//! draw from CEM's prior, the prior's mean motion straight ahead, CEM on a
//! null cost) and a privileged reference (the one constant-speed arc that
//! ends at the recorded end point). Every column has a bootstrap 95 %
//! interval over the windows, whose per-window figures are kept. Each model
//! also gets the world-model diagnostics on fixed K = 8 windows of the split
//! (`wm::diagnostics`) and two CEM figures: the spread of the cost over the
//! first iteration's candidates, and how often CEM's plan is cheaper under
//! the model than the recorded actions (if it is, the cost landscape is
//! wrong about the data; if not, the search falls short).

pub mod by_motion;
pub mod heading;
pub mod paired;
pub mod plots;
pub mod reference;
pub mod unscored;

use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;

use anyhow::Context;
use candle_core::{Device, Tensor};
use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use wmnav_planner::cost_head::CostHead;
use wmnav_planner::encoder::PoseEncoder;
use wmnav_planner::error_cost::ErrorCost;
use wmnav_planner::latent_planner::{model_name, plan_costs_with};
use wmnav_planner::metrics::{
    bootstrap_mean_ci, mean_errors, spearman, trajectory_errors, MeanErrors, TrajectoryErrors,
};
use wmnav_planner::se2::{dead_reckon, relative_action};
use wmnav_planner::unicycle_prior::gaussian;
use wmnav_planner::wm::diagnostics::{diagnose, Diagnostics};
use wmnav_planner::wm::losses::steps_loss;
use wmnav_planner::wm::perturb::{ar1_noise, perturb, trajectory_distance, MCR_RHO};
use wmnav_planner::wm::Predictor;
use wmnav_planner::{Action, Cem, CemConfig, GoalCost, LatentPlanner, Waypoint, WorldModel};

use crate::dataset::{Dataset, Split, Trajectory};
use crate::input_error::InputError;
use crate::machine::MachineInfo;
use crate::model_inputs::{context_tensors, load_pooled_split, PooledSplit};
use crate::motion::Motion;
use crate::train::{FeatureWindows, VAL_K};
use heading::HeadingFigures;
use paired::{paired_differences, paired_table, PairedDifference};
use reference::{ReferencePlanner, ReferenceWindow};

/// Noise scales of the perturbed sequences of the monotonicity diagnostic
/// (the MCR scales 0.05 / 0.15 / 0.35 and three more), two draws each.
pub const MONOTONICITY_SIGMAS: [f64; 6] = [0.05, 0.1, 0.15, 0.25, 0.35, 0.5];

/// Candidate ranking: how many sequences are drawn from CEM's prior (the
/// distribution of its first iteration's candidates) per window. Each is
/// scored by the model's planning cost and by where it truly ends: its
/// dead-reckoned end pose against the recorded goal pose, position error
/// plus [`RANKING_METRES_PER_RADIAN`] x heading error. The Spearman of the
/// two is what CEM's first elite choice rests on; a model whose costs rank
/// the candidates as their end poses do has a usable landscape whatever
/// its rollout loss.
pub const RANKING_DRAWS: usize = 64;

/// Metres of position error one radian of heading error counts as in the
/// candidate ranking's true distance (the reach-vit target's weight).
pub const RANKING_METRES_PER_RADIAN: f64 = 0.5;

/// Rows `--controls` adds after the models: four controls and references
/// plus the privileged `cem-dynamics` (see [`control_rows`]).
pub const CONTROL_ROWS: usize = 5;

/// What to evaluate.
#[derive(Clone, Debug)]
pub struct OfflineOptions {
    /// Dataset folder (with feature caches of the models' encoders).
    pub data: PathBuf,
    /// Split to evaluate on.
    pub split: Split,
    /// Model folders; each gets a row and a colour.
    pub models: Vec<PathBuf>,
    /// Windows evaluated (a seeded sample of all windows of the split).
    pub windows: usize,
    /// Step between window starts within a trajectory.
    pub stride: usize,
    /// Seed of the window sample, CEM and the perturbations.
    pub seed: u64,
    /// CEM settings; the horizon is K.
    pub cem: CemConfig,
    /// Which predictions the planning cost reads (the `wm` agent's `goal_cost`).
    pub goal_cost: GoalCost,
    /// Windows to draw (the paper's Figure 3) and use for the cost landscapes.
    pub plot: usize,
    /// Output folder.
    pub out: PathBuf,
    /// Add the control rows (one prior draw, straight ahead, null-cost CEM)
    /// and the privileged end-point-arc reference.
    pub controls: bool,
    /// How each model row plans, in the order of `models`: the caller
    /// resolves it as the closed loop does (the paper's defaults, the
    /// model's `planner.toml`, the user's `--set`). Empty: every model
    /// plans with `cem` and `goal_cost`, which the control rows always use.
    pub model_planning: Vec<Planning>,
}

/// How one row plans: CEM's settings and the cost it reads.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Planning {
    /// CEM settings; the horizon must be the evaluation's K.
    pub cem: CemConfig,
    /// Which predictions the cost reads.
    pub goal_cost: GoalCost,
    /// The stretch of each prediction's change before it is scored
    /// (`PlanRequest::change_scale`; 1: the paper's cost).
    #[serde(default = "unit_scale")]
    pub change_scale: f64,
    /// A learned metric the cost reads instead of the pooled cosine (the
    /// `wm` agent's `cost_head` setting, `wmnav_planner::cost_head`; None:
    /// the paper's cost).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cost_head: Option<PathBuf>,
    /// The model's own error priced on top of the cost (the `wm` agent's
    /// `error_cost` setting, `wmnav_planner::error_cost`; empty: none).
    #[serde(default, skip_serializing_if = "ErrorCost::is_empty")]
    pub error_cost: ErrorCost,
}

fn unit_scale() -> f64 {
    1.0
}

impl Planning {
    /// A short description for reports: `128 x 6, 4 elites, final cost`
    /// plus whatever differs from the paper's CEM otherwise.
    pub fn describe(&self) -> String {
        let c = &self.cem;
        let paper = CemConfig::default();
        let mut s = format!(
            "{} x {}, {} elites, {} cost",
            c.samples,
            c.iterations,
            c.elites,
            match self.goal_cost {
                GoalCost::Final => "final",
                GoalCost::Mean => "horizon-mean",
            }
        );
        if c.execute != paper.execute {
            s += &format!(", execute {:?}", c.execute).to_lowercase();
        }
        if c.min_std != paper.min_std {
            s += &format!(", min_std {}", c.min_std);
        }
        if c.prior != paper.prior {
            s += ", own prior";
        }
        if c.turn_scale != paper.turn_scale {
            s += &format!(", turns x {}", c.turn_scale);
        }
        if self.change_scale != 1.0 {
            s += &format!(", change x {}", self.change_scale);
        }
        if let Some(head) = &self.cost_head {
            s += &format!(", cost head {}", head.display());
        }
        if !self.error_cost.is_empty() {
            s += ", error cost";
        }
        s
    }
}

impl OfflineOptions {
    /// How model `i` plans ([`OfflineOptions::model_planning`]).
    pub fn planning_of(&self, i: usize) -> Planning {
        self.model_planning.get(i).cloned().unwrap_or(Planning {
            cem: self.cem,
            goal_cost: self.goal_cost,
            change_scale: 1.0,
            cost_head: None,
            error_cost: ErrorCost::default(),
        })
    }
}

/// What a row is.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RowKind {
    /// A trained world model planning with CEM.
    Model,
    /// A control that uses no model: a learned model must beat it.
    Control,
    /// A privileged reference (reads the recorded end point).
    Reference,
}

/// Bootstrap 95 % intervals of a row's columns.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Intervals {
    /// AOE, degrees.
    pub aoe: (f64, f64),
    /// MAOE, degrees.
    pub maoe: (f64, f64),
    /// ADE, m.
    pub ade: (f64, f64),
    /// MADE, m.
    pub made: (f64, f64),
    /// Cost monotonicity (models only).
    pub cost_monotonicity: Option<(f64, f64)>,
    /// Candidate ranking (models only).
    #[serde(default)]
    pub candidate_ranking: Option<(f64, f64)>,
    /// The cheapest draw's true end-pose distance (models only).
    #[serde(default)]
    pub cheapest_draw: Option<(f64, f64)>,
}

/// One window's figures of one row.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct WindowFigures {
    /// Scene, trajectory index and current frame of the window.
    pub window: String,
    /// Errors of the plan.
    pub errors: TrajectoryErrors,
    /// Spearman(deviation, cost) over the perturbed sequences (models only).
    pub monotonicity: Option<f64>,
    /// Whether CEM's plan costs less under the model than the recorded actions.
    pub cem_beats_recorded: Option<bool>,
    /// Spearman(model cost, true end-pose distance to the goal) over
    /// [`RANKING_DRAWS`] draws from CEM's prior (models only).
    #[serde(default)]
    pub candidate_ranking: Option<f64>,
    /// The true end-pose distance (m + 0.5 m/rad) to the goal of the draw
    /// the model's cost ranks cheapest, and of the nearest draw (models only).
    #[serde(default)]
    pub cheapest_draw: Option<(f64, f64)>,
    /// Whether standing still for the horizon costs less under the model
    /// than the recorded actions (which reach the goal frame by definition;
    /// models only).
    #[serde(default)]
    pub idle_beats_recorded: Option<bool>,
    /// The plan's waypoints (dead-reckoned from its actions, relative to
    /// the window's current pose: x forward, y left, m; heading, rad).
    #[serde(default)]
    pub planned: Vec<Waypoint>,
    /// The recorded trajectory's waypoints, the same way.
    #[serde(default)]
    pub recorded: Vec<Waypoint>,
    /// What the robot did over the window's recorded plan.
    #[serde(default)]
    pub motion: Option<Motion>,
    /// The model's rollout loss (eq. 4) of the recorded plan over the
    /// horizon, and the same loss of copying the last context frame
    /// (models only).
    #[serde(default)]
    pub rollout: Option<(f64, f64)>,
}

#[cfg(test)]
impl WindowFigures {
    /// A window with its label and errors and no other figure (tests).
    pub(crate) fn bare(label: &str, errors: wmnav_planner::metrics::TrajectoryErrors) -> Self {
        WindowFigures {
            window: label.into(),
            errors,
            monotonicity: None,
            cem_beats_recorded: None,
            candidate_ranking: None,
            cheapest_draw: None,
            idle_beats_recorded: None,
            motion: None,
            rollout: None,
            planned: Vec::new(),
            recorded: Vec::new(),
        }
    }
}

/// One model's figures.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ModelOffline {
    /// Model folder.
    pub model: String,
    /// Short name (folder name).
    pub name: String,
    /// Recipe it was trained with.
    pub recipe: String,
    /// Encoder.
    pub encoder: String,
    /// Model, control or reference.
    pub kind: RowKind,
    /// Whether the row reads the true state (the `pose` encoder, the end-point arc).
    pub privileged: bool,
    /// AOE / MAOE (degrees), ADE / MADE (m), averaged over windows.
    pub errors: MeanErrors,
    /// Their bootstrap 95 % intervals.
    pub intervals: Intervals,
    /// Mean over windows of Spearman(deviation, cost) over the perturbed
    /// sequences (None for the random row, which has no cost).
    pub cost_monotonicity: Option<f64>,
    /// Mean over windows of the candidate ranking (models only; see [`RANKING_DRAWS`]).
    #[serde(default)]
    pub candidate_ranking: Option<f64>,
    /// Mean over windows of the true end-pose distance of the draw the
    /// cost ranks cheapest, and of the nearest draw (what CEM's choice could be).
    #[serde(default)]
    pub cheapest_draw: Option<(f64, f64)>,
    /// Fraction of windows where the recorded sequence gets the lowest cost of all perturbed ones.
    pub recorded_cheapest: Option<f64>,
    /// Fraction of windows where CEM's plan costs less under the model than the recorded actions.
    pub cem_beats_recorded: Option<f64>,
    /// Fraction of windows where standing still costs less under the model
    /// than the recorded actions: a cost that prefers not to move (the
    /// loop's "stopped short" failures).
    #[serde(default)]
    pub idle_beats_recorded: Option<f64>,
    /// Mean over windows of the cost's standard deviation over CEM's first-iteration candidates.
    pub cost_spread: Option<f64>,
    /// The world-model diagnostics on fixed K = 8 windows of the split.
    pub diagnostics: Option<Diagnostics>,
    /// Median seconds per CEM plan.
    pub seconds_per_plan: f64,
    /// How a model row planned (None: a control or reference, which plan
    /// with the report's settings).
    #[serde(default)]
    pub planning: Option<Planning>,
    /// Where its plans go against the recorded paths' headings (false
    /// turns, goal side, one-sided stops; [`heading`]). None for rows read
    /// from an offline.json older than the waypoints it needs.
    #[serde(default)]
    pub heading: Option<HeadingFigures>,
    /// Every window's figures.
    pub per_window: Vec<WindowFigures>,
}

impl WindowFigures {
    /// The figures of a plan that has no model cost (a control or a reference).
    fn of_plan(t: &Trajectory, w: &WindowRef, plan: &[Action], k: usize) -> Self {
        let (planned, recorded) = (dead_reckon(plan), truth_waypoints(t, w.current, k));
        WindowFigures {
            window: window_label(t, w),
            errors: trajectory_errors(&planned, &recorded),
            planned,
            recorded,
            monotonicity: None,
            cem_beats_recorded: None,
            candidate_ranking: None,
            cheapest_draw: None,
            idle_beats_recorded: None,
            motion: Some(Motion::of(&t.actions[w.current..w.current + k])),
            rollout: None,
        }
    }
}

/// Bootstrap resamples of the intervals.
const RESAMPLES: usize = 2000;

impl ModelOffline {
    /// A row from per-window figures.
    fn from_windows(
        (model, name, recipe, encoder): (String, String, String, String),
        (kind, privileged): (RowKind, bool),
        per_window: Vec<WindowFigures>,
        seed: u64,
    ) -> Self {
        let errs: Vec<TrajectoryErrors> = per_window.iter().map(|w| w.errors).collect();
        let ci = |v: Vec<f64>| bootstrap_mean_ci(&v, RESAMPLES, seed);
        let rhos: Vec<f64> = per_window.iter().filter_map(|w| w.monotonicity).collect();
        let ranks: Vec<f64> = per_window
            .iter()
            .filter_map(|w| w.candidate_ranking)
            .collect();
        let cheapest: Vec<(f64, f64)> = per_window.iter().filter_map(|w| w.cheapest_draw).collect();
        let beats: Vec<bool> = per_window
            .iter()
            .filter_map(|w| w.cem_beats_recorded)
            .collect();
        let idle: Vec<bool> = per_window
            .iter()
            .filter_map(|w| w.idle_beats_recorded)
            .collect();
        let share = |v: &[bool]| v.iter().filter(|b| **b).count() as f64 / v.len() as f64;
        let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
        ModelOffline {
            model,
            name,
            recipe,
            encoder,
            kind,
            privileged,
            errors: mean_errors(&errs),
            intervals: Intervals {
                aoe: ci(errs.iter().filter_map(|e| e.aoe).collect()),
                maoe: ci(errs.iter().filter_map(|e| e.maoe).collect()),
                ade: ci(errs.iter().map(|e| e.ade).collect()),
                made: ci(errs.iter().map(|e| e.made).collect()),
                cost_monotonicity: (!rhos.is_empty()).then(|| ci(rhos.clone())),
                candidate_ranking: (!ranks.is_empty()).then(|| ci(ranks.clone())),
                cheapest_draw: (!cheapest.is_empty())
                    .then(|| ci(cheapest.iter().map(|c| c.0).collect())),
            },
            cost_monotonicity: (!rhos.is_empty()).then(|| mean(&rhos)),
            candidate_ranking: (!ranks.is_empty()).then(|| mean(&ranks)),
            cheapest_draw: (!cheapest.is_empty()).then(|| {
                let (a, b): (Vec<f64>, Vec<f64>) = cheapest.iter().copied().unzip();
                (mean(&a), mean(&b))
            }),
            recorded_cheapest: None,
            cem_beats_recorded: (!beats.is_empty()).then(|| share(&beats)),
            idle_beats_recorded: (!idle.is_empty()).then(|| share(&idle)),
            cost_spread: None,
            diagnostics: None,
            seconds_per_plan: 0.0,
            planning: None,
            heading: HeadingFigures::of(&per_window, RESAMPLES, seed),
            per_window,
        }
    }
}

/// The whole evaluation.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct OfflineReport {
    /// Where.
    pub machine: MachineInfo,
    /// Dataset.
    pub data: String,
    /// Split.
    pub split: String,
    /// Windows evaluated.
    pub windows: usize,
    /// Horizon K.
    pub horizon: usize,
    /// Seed.
    pub seed: u64,
    /// Which predictions the controls' planning cost read (each model
    /// row's own is in its `planning`).
    #[serde(default)]
    pub goal_cost: GoalCost,
    /// How the control and reference rows plan.
    #[serde(default)]
    pub control_planning: Option<Planning>,
    /// One row per model.
    pub models: Vec<ModelOffline>,
    /// What the reference planners had to say (see [`ReferencePlanner::note`]).
    #[serde(default)]
    pub notes: Vec<String>,
    /// Every model row against the model rows before it and every control
    /// and reference row, paired over the windows ([`paired`]).
    #[serde(default)]
    pub paired: Vec<PairedDifference>,
}

/// A window: trajectory index and its current (last context) frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
struct WindowRef {
    traj: usize,
    current: usize,
}

/// What the plots need of one window.
pub struct PlotWindow {
    /// Scene and frame, for the caption.
    pub caption: String,
    /// The current frame (RGB8) and its size.
    pub start: (u32, u32, Vec<u8>),
    /// The goal frame.
    pub goal: (u32, u32, Vec<u8>),
    /// Recorded waypoints in the robot frame.
    pub truth: Vec<Waypoint>,
    /// Each model's planned waypoints.
    pub plans: Vec<Vec<Waypoint>>,
}

/// Per model, (deviation, cost minus the recorded sequence's cost) of every
/// perturbed sequence of the plotted windows.
pub type Landscape = Vec<(f64, f64)>;

fn frame_of(t: &Trajectory, i: usize) -> (u32, u32, Vec<u8>) {
    let n = t.frame_len();
    (
        t.meta.camera.width,
        t.meta.camera.height,
        t.frames[i * n..(i + 1) * n].to_vec(),
    )
}

fn action_of(a: [f32; 4]) -> Action {
    Action::from_array(a.map(f64::from))
}

/// Runs the evaluation, writes `offline.json`, `offline.md` and the plots into `opts.out`.
pub fn offline_eval(opts: &OfflineOptions) -> anyhow::Result<OfflineReport> {
    offline_eval_with(opts, &mut [])
}

/// [`offline_eval`] with caller-supplied reference rows after the controls
/// (see [`reference`]), each planned on the same windows from the same
/// per-window seeds as the controls.
pub fn offline_eval_with(
    opts: &OfflineOptions,
    references: &mut [Box<dyn ReferencePlanner>],
) -> anyhow::Result<OfflineReport> {
    if opts.models.is_empty() && !opts.controls && references.is_empty() {
        return Err(InputError(
            "give at least one --model, or --controls for the controls alone".into(),
        )
        .into());
    }
    let k = opts.cem.horizon;
    if !opts.model_planning.is_empty() && opts.model_planning.len() != opts.models.len() {
        return Err(InputError(format!(
            "{} planner settings for {} models: give one per model, or none",
            opts.model_planning.len(),
            opts.models.len()
        ))
        .into());
    }
    for (i, m) in opts.models.iter().enumerate() {
        let h = opts.planning_of(i).cem.horizon;
        if h != k {
            return Err(InputError(format!(
                "{}: its planner settings plan over {h} steps, the evaluation over K = {k}; \
                 every row is scored on the same windows, so set one horizon for all \
                 (--set cem.horizon={h}, or remove cem.horizon from the model's planner.toml)",
                m.display()
            ))
            .into());
        }
    }
    let ds = Dataset::open(&opts.data)?;
    let manifest = ds.manifest(opts.split)?;
    if manifest.trajectories.is_empty() {
        return Err(InputError(format!(
            "{}: the {} split has no trajectories",
            opts.data.display(),
            opts.split.as_str()
        ))
        .into());
    }
    let device = Device::Cpu;
    let models: Vec<WorldModel> = opts
        .models
        .iter()
        .map(|m| WorldModel::load(m, &device).map_err(|e| InputError(e.to_string()).into()))
        .collect::<anyhow::Result<_>>()?;
    // Each row's cost head as the `wm` agent loads it (checked against the
    // model's tokens and width), before any row is planned.
    let heads: Vec<Option<Arc<CostHead>>> = models
        .iter()
        .enumerate()
        .map(|(i, m)| match &opts.planning_of(i).cost_head {
            Some(file) => {
                let cfg = m.config();
                CostHead::load(file, cfg.tokens(), cfg.feat_dim)
                    .map(|h| Some(Arc::new(h)))
                    .map_err(|e| {
                        InputError(format!("{}: its cost_head: {e}", opts.models[i].display()))
                    })
            }
            None => Ok(None),
        })
        .collect::<Result<_, _>>()?;
    let trajs: Vec<Trajectory> = manifest
        .trajectories
        .iter()
        .map(|t| ds.load(t))
        .collect::<anyhow::Result<_>>()?;
    let c = models.iter().map(|m| m.config().context).max().unwrap_or(4);
    let all = sample_windows(opts, &trajs, c, k)?;
    let feats = pool_features(&ds, &models, opts.split)?;
    let plotted = opts.plot.min(all.len());
    let mut plot_windows: Vec<PlotWindow> = all[..plotted]
        .iter()
        .map(|w| {
            let t = &trajs[w.traj];
            PlotWindow {
                caption: window_label(t, w),
                start: frame_of(t, w.current),
                goal: frame_of(t, w.current + k),
                truth: truth_waypoints(t, w.current, k),
                plans: Vec::new(),
            }
        })
        .collect();
    let mut landscapes: Vec<Landscape> = Vec::new();
    let mut rows = Vec::new();
    std::fs::create_dir_all(&opts.out)
        .with_context(|| format!("cannot create {}", opts.out.display()))?;
    let short: Vec<String> = (0..models.len())
        .map(|mi| model_name(&opts.models[mi]).unwrap_or_else(|| format!("model{mi}")))
        .collect();
    for (mi, m) in models.iter().enumerate() {
        // Folder names that collide (runs/mcr and runs/td/mcr) are told apart by their path.
        let name = if short.iter().filter(|n| **n == short[mi]).count() > 1 {
            opts.models[mi].display().to_string()
        } else {
            short[mi].clone()
        };
        let per = &feats[&(m.state.encoder.clone(), m.config().grid)];
        let (row, landscape) = evaluate_model(
            opts,
            (mi, m, name, heads[mi].clone()),
            per,
            (&trajs, &all),
            &mut plot_windows,
        )?;
        landscapes.push(landscape);
        rows.push(row);
    }
    if opts.controls {
        rows.extend(control_rows(opts, &trajs, &all));
    }
    for r in references.iter_mut() {
        rows.push(reference_row(opts, r.as_mut(), &trajs, &all)?);
    }
    let report = OfflineReport {
        machine: MachineInfo::detect(),
        data: opts.data.display().to_string(),
        split: opts.split.as_str().to_string(),
        windows: all.len(),
        horizon: k,
        seed: opts.seed,
        goal_cost: opts.goal_cost,
        control_planning: Some(Planning {
            cem: opts.cem,
            goal_cost: opts.goal_cost,
            change_scale: 1.0,
            cost_head: None,
            error_cost: ErrorCost::default(),
        }),
        paired: paired_differences(&rows, opts.seed),
        models: rows,
        notes: references.iter().filter_map(|r| r.note()).collect(),
    };
    write_outputs(opts, &report, models.len(), &plot_windows, &landscapes)?;
    Ok(report)
}

/// The evaluated windows: every `stride`-th window of the split with `c`
/// context frames and `k` steps after, shuffled with the seed, the first
/// `opts.windows` kept.
fn sample_windows(
    opts: &OfflineOptions,
    trajs: &[Trajectory],
    c: usize,
    k: usize,
) -> anyhow::Result<Vec<WindowRef>> {
    let mut all: Vec<WindowRef> = Vec::new();
    for (ti, t) in trajs.iter().enumerate() {
        let mut cur = c - 1;
        while cur + k < t.poses.len() {
            all.push(WindowRef {
                traj: ti,
                current: cur,
            });
            cur += opts.stride.max(1);
        }
    }
    if all.is_empty() {
        return Err(InputError(format!(
            "{}: no trajectory of the {} split is long enough for {c} context frames and K = {k}",
            opts.data.display(),
            opts.split.as_str()
        ))
        .into());
    }
    all.shuffle(&mut ChaCha8Rng::seed_from_u64(opts.seed ^ 0x0ff1));
    all.truncate(opts.windows.max(1));
    Ok(all)
}

/// A split's pooled features by (encoder, grid).
type FeaturesByInput = HashMap<(String, (usize, usize)), PooledSplit>;

/// The split's features per (encoder, grid) the models need, pooled once,
/// as training pools them.
fn pool_features(
    ds: &Dataset,
    models: &[WorldModel],
    split: Split,
) -> anyhow::Result<FeaturesByInput> {
    let mut feats = FeaturesByInput::new();
    for m in models {
        let key = (m.state.encoder.clone(), m.config().grid);
        if let std::collections::hash_map::Entry::Vacant(e) = feats.entry(key.clone()) {
            let pooled = load_pooled_split(ds, &e.key().0, split, e.key().1)?;
            e.insert(pooled);
        }
        // The loop refuses an encoder whose weights the model was not trained on; so does offline.
        feats[&key].check_trained_on(
            &ds.root,
            &m.state.encoder,
            (&m.dir, m.state.encoder_fingerprint.as_deref()),
        )?;
    }
    Ok(feats)
}

/// One model's row: a CEM plan and the cost monotonicity on every window,
/// the rollout diagnostics, and its cost landscape on the plotted windows
/// (whose plans go into `plot_windows`).
fn evaluate_model(
    opts: &OfflineOptions,
    (mi, m, name, head): (usize, &WorldModel, String, Option<Arc<CostHead>>),
    per: &PooledSplit,
    (trajs, all): (&[Trajectory], &[WindowRef]),
    plot_windows: &mut [PlotWindow],
) -> anyhow::Result<(ModelOffline, Landscape)> {
    let device = Device::Cpu;
    let planning = opts.planning_of(mi);
    let (cem_cfg, goal_cost, scale) = (planning.cem, planning.goal_cost, planning.change_scale);
    let score = Scoring {
        predictor: m.predictor.as_ref(),
        goal_cost,
        head: head.as_deref(),
        change_scale: scale,
        error: &planning.error_cost,
    };
    let k = cem_cfg.horizon;
    let plotted = plot_windows.len();
    let mc = m.config().context;
    let bar = crate::progress::task(all.len() as u64, "windows", true);
    bar.set_message(name.clone());
    let mut per_window = Vec::with_capacity(all.len());
    let mut cheapest = 0usize;
    let mut spreads = Vec::with_capacity(all.len());
    let mut times = Vec::with_capacity(all.len());
    let mut landscape = Landscape::new();
    for (wi, w) in all.iter().enumerate() {
        let t = &trajs[w.traj];
        let win = per
            .window_at(w.traj, w.current, mc, k)
            .expect("window fits");
        // The context as the agent builds it: frames and the actions between them.
        let nd = per.frame_len();
        let frames: Vec<Tensor> = win
            .context
            .chunks(nd)
            .map(|f| Tensor::from_vec(f.to_vec(), (per.n, per.d), &device))
            .collect::<candle_core::Result<_>>()?;
        let past: Vec<Action> = win.past.iter().map(|a| action_of(*a)).collect();
        let (ctx, past) = context_tensors(&frames, &past, mc)?;
        let goal = per.frame(w.traj, w.current + k)?;
        let mut planner = LatentPlanner::new(cem_cfg)?
            .with_goal_cost(goal_cost)
            .with_cost_head(head.clone())
            .with_change_scale(scale)
            .with_error_cost(planning.error_cost.clone());
        let mut rng = ChaCha8Rng::seed_from_u64(opts.seed ^ (wi as u64).wrapping_mul(0x9e37));
        let t0 = Instant::now();
        let plan = planner.plan(m.predictor.as_ref(), &mut rng, &ctx, &past, &goal)?;
        times.push(t0.elapsed().as_secs_f64());
        spreads.push(plan.first_spread);
        let pred = dead_reckon(&plan.actions);
        let truth = truth_waypoints(t, w.current, k);
        // Cost monotonicity over perturbations of the recorded sequence.
        let gt: Vec<Action> = win.plan.iter().map(|a| action_of(*a)).collect();
        let mut seqs = vec![gt.clone()];
        for &s in &MONOTONICITY_SIGMAS {
            for _ in 0..2 {
                seqs.push(perturb(&gt, &ar1_noise(&mut rng, k, s, MCR_RHO)));
            }
        }
        let dev: Vec<f64> = seqs.iter().map(|p| trajectory_distance(p, &gt)).collect();
        // The cost the search minimises (final or horizon-mean), so that
        // "CEM plan cheaper than recorded" compares like with like.
        let on = (&ctx, &past, &goal);
        let cost = score.costs(on, &seqs)?;
        if cost[1..].iter().all(|&x| x > cost[0]) {
            cheapest += 1;
        }
        let idle = score.costs(on, &[vec![Action::IDLE; k]])?[0];
        let (ranking, cheapest_draw) = candidate_ranking(
            &score,
            on,
            &(0..RANKING_DRAWS)
                .map(|_| cem_cfg.prior.sample(&mut rng, k))
                .collect::<Vec<_>>(),
            truth.last().expect("k >= 1"),
        )?;
        per_window.push(WindowFigures {
            window: window_label(t, w),
            errors: trajectory_errors(&pred, &truth),
            monotonicity: Some(spearman(&dev, &cost)),
            cem_beats_recorded: Some(plan.cost < cost[0]),
            idle_beats_recorded: Some(idle < cost[0]),
            candidate_ranking: Some(ranking),
            cheapest_draw: Some(cheapest_draw),
            planned: pred.clone(),
            recorded: truth,
            motion: Some(Motion::of(&win.plan)),
            rollout: Some(rollout_losses(
                m.predictor.as_ref(),
                (&ctx, &past),
                &win,
                per,
            )?),
        });
        if wi < plotted {
            plot_windows[wi].plans.push(pred);
            landscape.extend(dev.iter().copied().zip(cost.iter().map(|c| c - cost[0])));
        }
        bar.inc(1);
    }
    bar.finish_and_clear();
    let diagnostics = FeatureWindows::from_split(per.clone(), mc)
        .fixed_windows(opts.windows.max(1), VAL_K)?
        .map(|b| diagnose(m.predictor.as_ref(), &b, cem_cfg.prior.dt))
        .transpose()?;
    let mut row = ModelOffline::from_windows(
        (
            opts.models[mi].display().to_string(),
            name,
            m.state.recipe.to_string(),
            m.state.encoder.clone(),
        ),
        (RowKind::Model, m.state.encoder == "pose"),
        per_window,
        opts.seed,
    );
    row.recorded_cheapest = Some(cheapest as f64 / all.len() as f64);
    row.cost_spread = Some(spreads.iter().sum::<f64>() / spreads.len() as f64);
    row.diagnostics = diagnostics;
    row.seconds_per_plan = crate::stats::median(times);
    row.planning = Some(planning);
    Ok((row, landscape))
}

/// The rollout loss of `model` on a window's recorded plan (from the
/// context `on` built the agent's way) and of copying its last context
/// frame, both as the training loss (eq. 4) over the window's horizon.
fn rollout_losses(
    model: &dyn Predictor,
    (ctx, past): (&Tensor, &Tensor),
    win: &crate::model_inputs::Window,
    per: &PooledSplit,
) -> candle_core::Result<(f64, f64)> {
    let batch = per.batch(std::slice::from_ref(win))?;
    let pred = model.rollout(ctx, past, &batch.plan)?;
    let loss = |p: &Tensor| -> candle_core::Result<f64> {
        Ok(f64::from(
            steps_loss(p, &batch.targets)?.to_scalar::<f32>()?,
        ))
    };
    let c = ctx.dim(1)?;
    let copy = ctx.narrow(1, c - 1, 1)?.repeat((1, win.plan.len(), 1, 1))?;
    Ok((loss(&pred)?, loss(&copy)?))
}

/// offline.json, offline.md and the plots (trajectories of the plotted
/// windows, one cost landscape per model) under `opts.out`.
fn write_outputs(
    opts: &OfflineOptions,
    report: &OfflineReport,
    n_models: usize,
    plot_windows: &[PlotWindow],
    landscapes: &[Landscape],
) -> anyhow::Result<()> {
    std::fs::write(
        opts.out.join("offline.json"),
        serde_json::to_string_pretty(report)?,
    )?;
    std::fs::write(opts.out.join("offline.md"), markdown(report))?;
    if !report.paired.is_empty() {
        std::fs::write(
            opts.out.join("paired.svg"),
            plots::paired_svg(&report.models, &report.paired),
        )?;
    }
    if !plot_windows.is_empty() {
        let names: Vec<String> = report
            .models
            .iter()
            .take(n_models)
            .map(|m| m.name.clone())
            .collect();
        let dir = opts.out.join("plots");
        std::fs::create_dir_all(&dir)?;
        for (i, w) in plot_windows.iter().enumerate() {
            std::fs::write(
                dir.join(format!("trajectories-{i:02}.svg")),
                plots::trajectories_svg(w, &names)?,
            )?;
        }
        for (m, l) in report.models.iter().zip(landscapes) {
            std::fs::write(
                dir.join(format!(
                    "cost-landscape-{}.svg",
                    m.name.replace(['/', '\\'], "-")
                )),
                plots::landscape_svg(&m.name, l, m.cost_monotonicity.unwrap_or(f64::NAN)),
            )?;
        }
    }
    Ok(())
}

fn window_label(t: &Trajectory, w: &WindowRef) -> String {
    format!("{} #{} frame {}", t.meta.scene, t.meta.index, w.current)
}

/// The rows that use no model: one draw from CEM's prior (`random`), the
/// prior's mean motion (`straight`), CEM on a null cost (a fixed random
/// linear function of the candidates' actions, drawn per window), and the
/// privileged `end-point arc`: the one constant-speed arc that ends at the
/// recorded end point after K steps; and the privileged `cem-dynamics`: the
/// same CEM on the true dynamics with the `pose` features' cost (a perfect
/// predictor on a perfect encoder, what this search can reach).
fn control_rows(
    opts: &OfflineOptions,
    trajs: &[Trajectory],
    all: &[WindowRef],
) -> Vec<ModelOffline> {
    let k = opts.cem.horizon;
    let prior = opts.cem.prior;
    let figures = |plan: &dyn Fn(usize, &WindowRef) -> Vec<Action>| -> Vec<WindowFigures> {
        all.iter()
            .enumerate()
            .map(|(wi, w)| {
                let t = &trajs[w.traj];
                WindowFigures::of_plan(t, w, &plan(wi, w), k)
            })
            .collect()
    };
    let rng_of =
        |wi: usize| ChaCha8Rng::seed_from_u64(opts.seed ^ (wi as u64).wrapping_mul(0x9e37));
    let random = figures(&|wi, _| prior.sample(&mut rng_of(wi), k));
    let straight = figures(&|_, _| vec![Action::from_unicycle(prior.v_mean, 0.0, prior.dt); k]);
    let null = figures(&|wi, _| {
        let mut rng = rng_of(wi);
        let w: Vec<f64> = (0..k * 4).map(|_| gaussian(&mut rng)).collect();
        let mut cem = Cem::new(opts.cem).expect("validated");
        cem.plan(&mut rng, |plans: &[Vec<Action>]| -> Result<Vec<f64>, ()> {
            Ok(plans
                .iter()
                .map(|p| {
                    p.iter()
                        .flat_map(|a| a.to_array())
                        .zip(&w)
                        .map(|(x, c)| x * c)
                        .sum()
                })
                .collect())
        })
        .expect("infallible")
        .actions
    });
    let arc = figures(&|_, w| {
        let t = &trajs[w.traj];
        let end = relative_action(t.poses[w.current], t.poses[w.current + k]);
        let (v, omega) = end.to_unicycle(k as f64 * prior.dt);
        vec![Action::from_unicycle(v, omega, prior.dt); k]
    });
    // CEM on the true dynamics and the pose features' cost: what a perfect
    // predictor on a perfect encoder reaches with this search (the
    // `cem-dynamics` agent's cost, the goal the recorded pose K steps on).
    let pose = PoseEncoder::new();
    let perfect = figures(&|wi, w| {
        let t = &trajs[w.traj];
        let here = t.poses[w.current];
        let g = t.poses[w.current + k];
        let goal = pose.pooled(g);
        let cost_at = |p: &Waypoint| pose.cost_after(here, (p.x, p.y, p.theta), &goal);
        let mut rng = rng_of(wi);
        let mut cem = Cem::new(opts.cem).expect("validated");
        cem.plan(&mut rng, |plans: &[Vec<Action>]| -> Result<Vec<f64>, ()> {
            Ok(plans
                .iter()
                .map(|p| {
                    let path = dead_reckon(p);
                    match opts.goal_cost {
                        GoalCost::Final => cost_at(path.last().expect("k >= 1")),
                        GoalCost::Mean => path.iter().map(cost_at).sum::<f64>() / path.len() as f64,
                    }
                })
                .collect())
        })
        .expect("infallible")
        .actions
    });
    let row = |name: &str, kind, privileged, f| {
        ModelOffline::from_windows(
            ("-".into(), name.into(), "-".into(), "-".into()),
            (kind, privileged),
            f,
            opts.seed,
        )
    };
    vec![
        row("random", RowKind::Control, false, random),
        row("straight", RowKind::Control, false, straight),
        row("null-cost CEM", RowKind::Control, false, null),
        row(paired::ARC_ROW, RowKind::Reference, true, arc),
        row("cem-dynamics", RowKind::Reference, true, perfect),
    ]
}

/// The row of a caller's reference planner: its plan for every window,
/// with the controls' per-window seeds.
fn reference_row(
    opts: &OfflineOptions,
    planner: &mut dyn ReferencePlanner,
    trajs: &[Trajectory],
    all: &[WindowRef],
) -> anyhow::Result<ModelOffline> {
    let k = opts.cem.horizon;
    let name = planner.name();
    let bar = crate::progress::task(all.len() as u64, "windows", true);
    bar.set_message(name.clone());
    let mut per_window = Vec::with_capacity(all.len());
    let mut times = Vec::with_capacity(all.len());
    for (wi, w) in all.iter().enumerate() {
        let t = &trajs[w.traj];
        // A fresh search and the controls' seed for every window.
        let mut rng = ChaCha8Rng::seed_from_u64(opts.seed ^ (wi as u64).wrapping_mul(0x9e37));
        let mut cem = Cem::new(opts.cem).map_err(|e| InputError(e.to_string()))?;
        let t0 = Instant::now();
        let plan = planner
            .plan(
                &ReferenceWindow {
                    data: &opts.data,
                    traj: t,
                    current: w.current,
                    horizon: k,
                    goal_cost: opts.goal_cost,
                },
                &mut cem,
                &mut rng,
            )
            .with_context(|| format!("{name}: window {}", window_label(t, w)))?;
        times.push(t0.elapsed().as_secs_f64());
        per_window.push(WindowFigures::of_plan(t, w, &plan, k));
        bar.inc(1);
    }
    bar.finish_and_clear();
    let mut row = ModelOffline::from_windows(
        ("-".into(), name, "-".into(), planner.encoder()),
        (RowKind::Reference, true),
        per_window,
        opts.seed,
    );
    row.seconds_per_plan = crate::stats::median(times);
    Ok(row)
}

/// How a model row scores candidate plans: the cost its CEM minimises.
struct Scoring<'a> {
    predictor: &'a dyn Predictor,
    goal_cost: GoalCost,
    head: Option<&'a CostHead>,
    change_scale: f64,
    error: &'a ErrorCost,
}

impl Scoring<'_> {
    /// The cost of each of `plans` from the context, past actions and goal `on`.
    fn costs(
        &self,
        on: (&Tensor, &Tensor, &Tensor),
        plans: &[Vec<Action>],
    ) -> candle_core::Result<Vec<f64>> {
        plan_costs_with(
            self.predictor,
            on,
            plans,
            self.goal_cost,
            (self.head, self.change_scale, Some(self.error)),
        )
    }
}

/// Spearman(model cost, true end-pose distance to `goal`) over `candidates`
/// (see [`RANKING_DRAWS`]), and the true distance of the candidate the cost
/// ranks cheapest and of the nearest candidate.
fn candidate_ranking(
    score: &Scoring<'_>,
    on: (&Tensor, &Tensor, &Tensor),
    candidates: &[Vec<Action>],
    goal_pose: &Waypoint,
) -> anyhow::Result<(f64, (f64, f64))> {
    let cost = score.costs(on, candidates)?;
    let truth: Vec<f64> = candidates
        .iter()
        .map(|c| {
            let end = *dead_reckon(c).last().expect("non-empty plan");
            (end.x - goal_pose.x).hypot(end.y - goal_pose.y)
                + RANKING_METRES_PER_RADIAN
                    * wmnav_scenes::wrap_angle(end.theta - goal_pose.theta).abs()
        })
        .collect();
    let cheapest = (0..cost.len())
        .min_by(|&a, &b| cost[a].total_cmp(&cost[b]))
        .expect("candidates");
    let nearest = truth.iter().copied().fold(f64::INFINITY, f64::min);
    Ok((spearman(&truth, &cost), (truth[cheapest], nearest)))
}

/// The recorded waypoints of frames `current + 1 ..= current + k` in the robot frame at `current`.
fn truth_waypoints(t: &Trajectory, current: usize, k: usize) -> Vec<Waypoint> {
    (1..=k)
        .map(|j| {
            let a = relative_action(t.poses[current], t.poses[current + j]);
            Waypoint {
                x: a.dx,
                y: a.dy,
                theta: a.dtheta(),
            }
        })
        .collect()
}

/// `value [lo, hi]` with `digits` decimals.
pub fn with_interval(v: f64, (lo, hi): (f64, f64), digits: usize) -> String {
    format!("{v:.digits$} [{lo:.digits$}, {hi:.digits$}]")
}

/// A row's cost monotonicity with its interval, or `-` for rows without a cost.
pub fn monotonicity_cell(m: &ModelOffline) -> String {
    match (m.cost_monotonicity, m.intervals.cost_monotonicity) {
        (Some(v), Some(ci)) => with_interval(v, ci, 3),
        _ => "-".into(),
    }
}

/// A row's label: its name, marked when it reads the true state.
pub fn row_label(m: &ModelOffline) -> String {
    if m.privileged {
        format!("{} (privileged)", m.name)
    } else {
        m.name.clone()
    }
}

/// Which planner settings each row used, under the main table.
fn planning_lines(r: &OfflineReport) -> String {
    let mut s = String::from("\nPlanner settings (CEM samples x iterations, elites, cost): ");
    let mut parts: Vec<String> = r
        .models
        .iter()
        .filter_map(|m| {
            m.planning
                .as_ref()
                .map(|p| format!("{} {}", row_label(m), p.describe()))
        })
        .collect();
    if let Some(p) = &r.control_planning {
        if r.models.iter().any(|m| m.planning.is_none()) {
            parts.push(format!("controls and references {}", p.describe()));
        }
    }
    if parts.is_empty() {
        return String::new();
    }
    s += &parts.join("; ");
    s += ".\n";
    s
}

/// The table as Markdown: the offline metrics with bootstrap 95 %
/// intervals, then the world-model diagnostics of every model row.
pub fn markdown(r: &OfflineReport) -> String {
    let mut s = format!(
        "# Offline evaluation\n\nData `{}`, split `{}`, {} windows, K = {}, seed {}; {}. \
         Brackets: bootstrap 95 % intervals over the windows.\n\n\
         | row | kind | recipe | encoder | AOE (deg) | MAOE (deg) | ADE (m) | MADE (m) | cost monotonicity (Spearman) | recorded cheapest | CEM plan cheaper than recorded | s/plan |\n\
         |---|---|---|---|---|---|---|---|---|---|---|---|\n",
        r.data, r.split, r.windows, r.horizon, r.seed, r.machine
    );
    for m in &r.models {
        let kind = match m.kind {
            RowKind::Model => "model",
            RowKind::Control => "control",
            RowKind::Reference => "reference",
        };
        s += &format!(
            "| {} | {kind} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {:.2} |\n",
            row_label(m),
            m.recipe,
            m.encoder,
            with_interval(m.errors.aoe, m.intervals.aoe, 1),
            with_interval(m.errors.maoe, m.intervals.maoe, 1),
            with_interval(m.errors.ade, m.intervals.ade, 3),
            with_interval(m.errors.made, m.intervals.made, 3),
            monotonicity_cell(m),
            m.recorded_cheapest
                .map_or("-".into(), |v| format!("{:.0} %", 100.0 * v)),
            m.cem_beats_recorded
                .map_or("-".into(), |v| format!("{:.0} %", 100.0 * v)),
            m.seconds_per_plan
        );
    }
    s += &unscored::unscored_line(&r.models);
    s += &planning_lines(r);
    s += &paired_table(&r.models, &r.paired);
    if !r.paired.is_empty() {
        s += "\nThe same as a picture: paired.svg (green: the interval below zero, red: above, grey: across it).\n";
    }
    let diag: Vec<&ModelOffline> = r
        .models
        .iter()
        .filter(|m| m.diagnostics.is_some())
        .collect();
    if !diag.is_empty() {
        let d0 = diag[0].diagnostics.expect("filtered");
        s += &format!(
            "\n## World-model diagnostics\n\nRollout loss at K = {} on {} fixed windows of the split \
             (the same windows for every model), against copying the last context frame and against \
             the same model under actions shifted across the batch; action sensitivity: RMS change of \
             the K-th prediction between idle, straight and turning plans over the RMS true \
             frame-to-frame change; change length: the K-th prediction's mean distance from the \
             last context frame over the true K-th frame's (below 1: too little change predicted). \
             Cost spread: std of the cost over CEM's first-iteration candidates. \
             Candidate ranking: Spearman of the cost with the true end-pose distance to the goal \
             (m + {} m/rad) over {} draws from CEM's prior per window, mean over the planned windows; \
             cheapest draw: that distance (m) of the draw the cost ranks cheapest, what CEM acts on, \
             against the nearest draw's (in brackets after it: the best any cost could pick). \
             Idle cheaper: windows where standing still for the horizon costs less than the recorded \
             actions, which end at the goal frame.\n\n\
             | model | rollout loss | copy last | below copy-last | shuffled actions | above with shuffled | action sensitivity | change length | cost spread | candidate ranking | cheapest draw (nearest) | idle cheaper than recorded |\n\
             |---|---|---|---|---|---|---|---|---|---|---|---|\n",
            d0.k, d0.windows, RANKING_METRES_PER_RADIAN, RANKING_DRAWS
        );
        for m in diag {
            let d = m.diagnostics.expect("filtered");
            s += &format!(
                "| {} | {:.4} | {:.4} | {:.0} % | {:.4} | {:.0} % | {:.3} | {} | {} | {} | {} | {} |\n",
                row_label(m),
                d.loss,
                d.copy_last_loss,
                100.0 * d.gain_over_copy(),
                d.shuffled_loss,
                100.0 * d.shuffle_penalty(),
                d.action_sensitivity,
                d.change_ratio.map_or("-".into(), |v| format!("{v:.3}")),
                m.cost_spread.map_or("-".into(), |v| format!("{v:.4}")),
                match (m.candidate_ranking, m.intervals.candidate_ranking) {
                    (Some(v), Some(ci)) => with_interval(v, ci, 3),
                    _ => "-".into(),
                },
                match (m.cheapest_draw, m.intervals.cheapest_draw) {
                    (Some((v, best)), Some(ci)) =>
                        format!("{} ({best:.3})", with_interval(v, ci, 3)),
                    _ => "-".into(),
                },
                m.idle_beats_recorded
                    .map_or("-".into(), |v| format!("{:.0} %", 100.0 * v)),
            );
        }
    }
    s += &heading_table(r);
    s += &by_motion::motion_table(r);
    if !r.notes.is_empty() {
        s += "\n## Notes\n\n";
        for n in &r.notes {
            s += &format!("- {n}\n");
        }
    }
    s
}

/// offline.md's "Where the plans go" table (empty when no row has the figures).
fn heading_table(r: &OfflineReport) -> String {
    let rows: Vec<(&ModelOffline, HeadingFigures)> = r
        .models
        .iter()
        .filter_map(|m| m.heading.map(|h| (m, h)))
        .collect();
    let Some((_, h0)) = rows.first() else {
        return String::new();
    };
    let cell = |v: Option<(f64, (f64, f64))>| {
        v.map_or("-".into(), |(v, (lo, hi))| {
            format!("{:.0} % [{:.0}, {:.0}]", 100.0 * v, 100.0 * lo, 100.0 * hi)
        })
    };
    let part = |v: Option<(f64, f64)>| {
        v.map_or("-".into(), |(mean, part)| format!("{mean:.1} ({part:.1})"))
    };
    let mut s = format!(
        "\n## Where the plans go\n\nFalse turns: of the {} windows whose recorded end point lies \
         within {} deg of the current heading (and at least {} m away), the share whose plan ends more \
         than {} deg off it. Goal side: of the {} windows whose end point lies more than {} deg to one \
         side, the share whose plan ends more than {} deg to that side. One-sided stops: steps where \
         the plan stands still while the robot drove (each counts 90 deg in AOE). First step to the \
         side: of the same side windows, the share whose plan's first step (the action the closed \
         loop carries out) turns more than {} deg toward it. Paths behind: the {} windows whose recorded \
         waypoints lie on average more than {} deg off the heading (the robot turned in place and \
         backed up), their mean AOE and (in brackets) the degrees they add to the row's mean AOE. Goals ahead / to \
         the side: the same for the windows of false turns and of goal side, those of paths behind left out. End \
         bearing: the correlation of the plan's end bearing with the recorded one and (in brackets) the \
         least-squares slope of the recorded bearing on the planned one, the turn scale (`cem.turn_scale`) \
         that makes the plan's bearing the best linear guess of the goal's. Brackets otherwise: bootstrap \
         95 %.\n\n| row | false turns | goal side | first step to the side | paths behind: AOE (part of the mean) | goals ahead: AOE (part) | goals to the side: AOE (part) | end bearing: r (fitted turn scale) | one-sided stops |\n|---|---|---|---|---|---|---|---|---|\n",
        h0.ahead_windows,
        heading::AHEAD_DEG,
        heading::MIN_END_M,
        heading::TURN_DEG,
        h0.side_windows,
        heading::TURN_DEG,
        heading::SIDE_DEG,
        heading::FIRST_TURN_DEG,
        h0.behind_windows,
        heading::BEHIND_DEG,
    );
    for (m, h) in rows {
        s += &format!(
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} |\n",
            row_label(m),
            cell(h.false_turns),
            cell(h.goal_side),
            cell(h.first_step_side),
            part(h.behind_aoe),
            part(h.ahead_aoe),
            part(h.side_aoe),
            h.bearing_fit
                .map_or("-".into(), |(r, slope)| format!("{r:.2} ({slope:.2})")),
            cell(h.one_sided_stops)
        );
    }
    s
}
