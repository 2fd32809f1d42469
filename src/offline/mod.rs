//! `wmnav offline-eval` (paper section 4.3): plans with CEM on recorded
//! test windows whose goal is the frame K = 6 steps ahead, and compares the
//! plan's waypoints with the recorded ones (AOE, MAOE, ADE, MADE); plus the
//! cost-monotonicity diagnostic: over perturbed versions of the recorded
//! action sequence, the Spearman correlation between the trajectory's
//! deviation from the recorded one and the model's planning cost (a
//! monotone cost, correlation 1, is the paper's thesis).

pub mod plots;

use std::collections::HashMap;
use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use candle_core::{Device, Tensor};
use indicatif::{ProgressBar, ProgressStyle};
use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use wmnav_planner::latent_planner::{model_name, plan_costs};
use wmnav_planner::metrics::{mean_errors, spearman, trajectory_errors, MeanErrors};
use wmnav_planner::se2::{dead_reckon, relative_action};
use wmnav_planner::wm::perturb::{ar1_noise, perturb, trajectory_distance, MCR_RHO};
use wmnav_planner::{Action, CemConfig, LatentPlanner, Waypoint, WorldModel};

use crate::features::{cache_dir, read_features};
use crate::input_error::InputError;
use crate::machine::MachineInfo;
use crate::record::{Dataset, Split, Trajectory};
use crate::train::pool_grid;

/// Noise scales of the perturbed sequences of the monotonicity diagnostic
/// (the MCR scales 0.05 / 0.15 / 0.35 and three more), two draws each.
pub const MONOTONICITY_SIGMAS: [f64; 6] = [0.05, 0.1, 0.15, 0.25, 0.35, 0.5];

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
    /// Windows to draw (the paper's Figure 3) and use for the cost landscapes.
    pub plot: usize,
    /// Output folder.
    pub out: PathBuf,
    /// Add a `random` row: plans drawn from CEM's unicycle prior (no model).
    pub random_row: bool,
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
    /// AOE / MAOE (degrees), ADE / MADE (m), averaged over windows.
    pub errors: MeanErrors,
    /// Mean over windows of Spearman(deviation, cost) over the perturbed
    /// sequences (None for the random row, which has no cost).
    pub cost_monotonicity: Option<f64>,
    /// Fraction of windows where the recorded sequence gets the lowest cost of all perturbed ones.
    pub recorded_cheapest: Option<f64>,
    /// Median seconds per CEM plan.
    pub seconds_per_plan: f64,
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
    /// One row per model.
    pub models: Vec<ModelOffline>,
}

/// A trajectory's features pooled to a grid: values `[frames][N * D]`, N, D.
type PooledTrajectory = (Vec<f32>, usize, usize);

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
    if opts.models.is_empty() {
        return Err(InputError("give at least one --model".into()).into());
    }
    let k = opts.cem.horizon;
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
    let trajs: Vec<Trajectory> = manifest
        .trajectories
        .iter()
        .map(|t| ds.load(t))
        .collect::<anyhow::Result<_>>()?;
    let c = models.iter().map(|m| m.config().context).max().unwrap_or(4);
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
    // Features per (encoder, grid), pooled once.
    let mut feats: HashMap<(String, (usize, usize)), Vec<PooledTrajectory>> = HashMap::new();
    for m in &models {
        let key = (m.state.encoder.clone(), m.config().grid);
        if feats.contains_key(&key) {
            continue;
        }
        let dir = cache_dir(&ds.root, &key.0);
        let mut per = Vec::with_capacity(trajs.len());
        for t in &manifest.trajectories {
            let shard = dir.join(&t.file);
            if !shard.exists() {
                return Err(InputError(format!(
                    "{}: no cached {} features; run `wmnav encode --encoder {} --data {}`",
                    shard.display(),
                    key.0,
                    key.0,
                    ds.root.display()
                ))
                .into());
            }
            let (fm, values) = read_features(&shard)?;
            let n_src = fm.grid.0 * fm.grid.1 * fm.dim;
            let pooled: Vec<f32> = values
                .chunks(n_src)
                .flat_map(|f| pool_grid(f, fm.grid, fm.dim, key.1))
                .collect();
            per.push((pooled, key.1 .0 * key.1 .1, fm.dim));
        }
        feats.insert(key, per);
    }
    let plotted = opts.plot.min(all.len());
    let mut plot_windows: Vec<PlotWindow> = all[..plotted]
        .iter()
        .map(|w| {
            let t = &trajs[w.traj];
            PlotWindow {
                caption: format!("{} #{} frame {}", t.meta.scene, t.meta.index, w.current),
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
        let mc = m.config().context;
        let bar = ProgressBar::new(all.len() as u64).with_style(
            ProgressStyle::with_template("{msg} [{bar:30}] {pos}/{len} windows, eta {eta}")
                .expect("template"),
        );
        bar.set_message(name.clone());
        let mut errs = Vec::with_capacity(all.len());
        let mut rhos = Vec::with_capacity(all.len());
        let mut cheapest = 0usize;
        let mut times = Vec::with_capacity(all.len());
        let mut landscape = Landscape::new();
        for (wi, w) in all.iter().enumerate() {
            let t = &trajs[w.traj];
            let (values, n, d) = &per[w.traj];
            let frame = |i: usize| -> candle_core::Result<Tensor> {
                Tensor::from_vec(
                    values[i * n * d..(i + 1) * n * d].to_vec(),
                    (*n, *d),
                    &device,
                )
            };
            let ctx_frames: Vec<Tensor> = (w.current + 1 - mc..=w.current)
                .map(frame)
                .collect::<candle_core::Result<_>>()?;
            let ctx = Tensor::stack(&ctx_frames, 0)?.unsqueeze(0)?;
            let past: Vec<f32> = (w.current + 1 - mc..w.current)
                .flat_map(|i| t.actions[i])
                .collect();
            let past = Tensor::from_vec(past, (1, mc - 1, 4), &device)?;
            let goal = frame(w.current + k)?;
            let mut planner = LatentPlanner::new(opts.cem)?;
            let mut rng = ChaCha8Rng::seed_from_u64(opts.seed ^ (wi as u64).wrapping_mul(0x9e37));
            let t0 = Instant::now();
            let plan = planner.plan(m.predictor.as_ref(), &mut rng, &ctx, &past, &goal)?;
            times.push(t0.elapsed().as_secs_f64());
            let pred = dead_reckon(&plan.actions);
            let truth = truth_waypoints(t, w.current, k);
            errs.push(trajectory_errors(&pred, &truth));
            // Cost monotonicity over perturbations of the recorded sequence.
            let gt: Vec<Action> = (w.current..w.current + k)
                .map(|i| action_of(t.actions[i]))
                .collect();
            let mut seqs = vec![gt.clone()];
            for &s in &MONOTONICITY_SIGMAS {
                for _ in 0..2 {
                    seqs.push(perturb(&gt, &ar1_noise(&mut rng, k, s, MCR_RHO)));
                }
            }
            let dev: Vec<f64> = seqs.iter().map(|p| trajectory_distance(p, &gt)).collect();
            let cost = plan_costs(m.predictor.as_ref(), &ctx, &past, &goal, &seqs)?;
            rhos.push(spearman(&dev, &cost));
            if cost[1..].iter().all(|&x| x > cost[0]) {
                cheapest += 1;
            }
            if wi < plotted {
                plot_windows[wi].plans.push(pred);
                landscape.extend(dev.iter().copied().zip(cost.iter().map(|c| c - cost[0])));
            }
            bar.inc(1);
        }
        bar.finish_and_clear();
        landscapes.push(landscape);
        rows.push(ModelOffline {
            model: opts.models[mi].display().to_string(),
            name,
            recipe: m.state.recipe.to_string(),
            encoder: m.state.encoder.clone(),
            errors: mean_errors(&errs),
            cost_monotonicity: Some(rhos.iter().sum::<f64>() / rhos.len() as f64),
            recorded_cheapest: Some(cheapest as f64 / all.len() as f64),
            seconds_per_plan: crate::bench::stats::median(times),
        });
    }
    if opts.random_row {
        let prior = opts.cem.prior;
        let errs: Vec<_> = all
            .iter()
            .enumerate()
            .map(|(wi, w)| {
                let mut rng =
                    ChaCha8Rng::seed_from_u64(opts.seed ^ (wi as u64).wrapping_mul(0x9e37));
                let pred = dead_reckon(&prior.sample(&mut rng, k));
                trajectory_errors(&pred, &truth_waypoints(&trajs[w.traj], w.current, k))
            })
            .collect();
        rows.push(ModelOffline {
            model: "-".into(),
            name: "random".into(),
            recipe: "-".into(),
            encoder: "-".into(),
            errors: mean_errors(&errs),
            cost_monotonicity: None,
            recorded_cheapest: None,
            seconds_per_plan: 0.0,
        });
    }
    let report = OfflineReport {
        machine: MachineInfo::detect(),
        data: opts.data.display().to_string(),
        split: opts.split.as_str().to_string(),
        windows: all.len(),
        horizon: k,
        seed: opts.seed,
        models: rows,
    };
    std::fs::write(
        opts.out.join("offline.json"),
        serde_json::to_string_pretty(&report)?,
    )?;
    std::fs::write(opts.out.join("offline.md"), markdown(&report))?;
    if plotted > 0 {
        let names: Vec<String> = report
            .models
            .iter()
            .take(models.len())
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
        for (m, l) in report.models.iter().zip(&landscapes) {
            std::fs::write(
                dir.join(format!(
                    "cost-landscape-{}.svg",
                    m.name.replace(['/', '\\'], "-")
                )),
                plots::landscape_svg(&m.name, l, m.cost_monotonicity.unwrap_or(f64::NAN)),
            )?;
        }
    }
    Ok(report)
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

/// The table as Markdown.
pub fn markdown(r: &OfflineReport) -> String {
    let mut s = format!(
        "# Offline evaluation\n\nData `{}`, split `{}`, {} windows, K = {}, seed {}; {}.\n\n\
         | model | recipe | AOE (deg) | MAOE (deg) | ADE (m) | MADE (m) | cost monotonicity (Spearman) | recorded cheapest | s/plan |\n\
         |---|---|---|---|---|---|---|---|---|\n",
        r.data, r.split, r.windows, r.horizon, r.seed, r.machine
    );
    for m in &r.models {
        s += &format!(
            "| {} | {} | {:.1} | {:.1} | {:.3} | {:.3} | {} | {} | {:.2} |\n",
            m.name,
            m.recipe,
            m.errors.aoe,
            m.errors.maoe,
            m.errors.ade,
            m.errors.made,
            m.cost_monotonicity
                .map_or("-".into(), |v| format!("{v:.3}")),
            m.recorded_cheapest
                .map_or("-".into(), |v| format!("{:.0} %", 100.0 * v)),
            m.seconds_per_plan
        );
    }
    s
}
