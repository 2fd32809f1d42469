//! `wmnav offline-eval`.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::Args;
use wmnav::agent::{wm_config, AgentSpec};
use wmnav::offline::reference::ReferencePlanner;
use wmnav::offline::{offline_eval_with, OfflineOptions, Planning};
use wmnav::offline_render::RenderReference;
use wmnav::record::Split;

use super::eval_cmd::{with_sets, with_settings};
use super::InputError;

/// Which recorded windows the offline metrics use (shared with `table1`).
#[derive(Args, Debug)]
pub struct WindowArgs {
    /// Windows to evaluate (a seeded sample of the split's windows).
    #[arg(long, default_value_t = 64)]
    pub windows: usize,
    /// Step between window starts within a trajectory.
    #[arg(long, default_value_t = 8)]
    pub stride: usize,
    /// Seed of the window sample, CEM and the perturbations.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
}

#[derive(Args, Debug)]
pub struct OfflineArgs {
    /// World model folder (a `wmnav train` run or models/default); repeat to
    /// compare models. May be left out with `--controls` (the controls alone).
    #[arg(long = "model", required_unless_present_any = ["controls", "render_references"])]
    models: Vec<PathBuf>,
    /// Dataset folder with the models' feature caches.
    #[arg(long)]
    data: PathBuf,
    /// Split to evaluate on.
    #[arg(long, value_enum, default_value = "test")]
    split: Split,
    #[command(flatten)]
    sample: WindowArgs,
    /// Draw N windows (start and goal frames, recorded and planned trajectories) and the cost landscapes.
    #[arg(long, default_value_t = 0)]
    plot: usize,
    /// Output folder (offline.json, offline.md, plots/).
    #[arg(long)]
    out: PathBuf,
    /// Add the control rows (one draw from CEM's prior, straight ahead,
    /// CEM on a null cost) and the privileged references (the end-point
    /// arc, CEM on the true dynamics with the pose features' cost).
    #[arg(long, alias = "random")]
    controls: bool,
    /// A `wm` agent setting for every row, as `wmnav eval --set` takes it
    /// (`--set goal_cost=mean --set cem.samples=256`); repeatable. Offline
    /// planning reads `cem.*` and `goal_cost`. Each model row plans with
    /// the paper's settings, under its model's planner.toml, under these,
    /// as the closed loop does; the controls and references with the
    /// paper's under these.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    set: Vec<String>,
    /// CEM samples per iteration, every row (= --set cem.samples=N).
    #[arg(long)]
    samples: Option<usize>,
    /// CEM iterations, every row (= --set cem.iterations=N).
    #[arg(long)]
    iterations: Option<usize>,
    /// CEM elites, every row (= --set cem.elites=N).
    #[arg(long)]
    elites: Option<usize>,
    /// Which predictions the planning cost reads, every row (= --set
    /// goal_cost=...): the final one (the paper's) or the mean over the
    /// horizon. Default: the model's planner.toml, else final.
    #[arg(long, value_enum)]
    goal_cost: Option<GoalCostArg>,
    /// Add the privileged `cem-render ENCODER` reference row (repeatable):
    /// CEM on the true dynamics, each candidate's end view rendered in the
    /// window's scene and encoded with ENCODER (pixels, random-vit,
    /// tiny-dino, tiny-dino-head, reach-vit): what a perfect predictor
    /// reaches with that encoder's cost. One render and encoder pass per
    /// candidate (minutes for 128 windows).
    #[arg(long = "render-reference", value_name = "ENCODER")]
    render_references: Vec<String>,
}

pub fn run(a: OfflineArgs) -> anyhow::Result<ExitCode> {
    if a.sample.windows == 0 {
        return Err(InputError("--windows must be at least 1".into()).into());
    }
    if let Some(kv) = a
        .set
        .iter()
        .find(|kv| kv.split('=').next().is_some_and(|k| k.trim() == "model"))
    {
        return Err(InputError(format!(
            "--set {kv:?}: name the models with --model (each row plans with its own)"
        ))
        .into());
    }
    let mut sets = a.set.clone();
    sets.extend(a.samples.map(|n| format!("cem.samples={n}")));
    sets.extend(a.iterations.map(|n| format!("cem.iterations={n}")));
    sets.extend(a.elites.map(|n| format!("cem.elites={n}")));
    sets.extend(a.goal_cost.and_then(|g| {
        clap::ValueEnum::to_possible_value(&g).map(|v| format!("goal_cost={}", v.get_name()))
    }));
    let controls = planning_of(None, &sets)?;
    let model_planning = a
        .models
        .iter()
        .map(|m| planning_of(Some(m), &sets))
        .collect::<Result<Vec<_>, _>>()?;
    let mut renders = Vec::new();
    for e in &a.render_references {
        if e == "pose" {
            return Err(InputError(
                "--render-reference pose: pose features are not an image encoder; \
                 --controls already adds its perfect-predictor row (cem-dynamics)"
                    .into(),
            )
            .into());
        }
        renders.push(RenderReference::new(e).map_err(|e| InputError(format!("{e:#}")))?);
    }
    let mut references: Vec<Box<dyn ReferencePlanner>> = renders
        .into_iter()
        .map(|r| Box::new(r) as Box<dyn ReferencePlanner>)
        .collect();
    let report = offline_eval_with(
        &OfflineOptions {
            data: a.data,
            split: a.split,
            models: a.models,
            windows: a.sample.windows,
            stride: a.sample.stride,
            seed: a.sample.seed,
            cem: controls.cem,
            goal_cost: controls.goal_cost,
            plot: a.plot,
            out: a.out.clone(),
            controls: a.controls,
            model_planning,
        },
        &mut references,
    )?;
    print!("{}", wmnav::offline::markdown(&report));
    println!("written: {}", a.out.join("offline.md").display());
    Ok(ExitCode::SUCCESS)
}

/// How a row plans: the `wm` agent's settings with `sets` over the
/// model's planner.toml (a model row) or over the paper's (the controls:
/// `model` None), resolved and checked as `wmnav eval` does.
fn planning_of(model: Option<&Path>, sets: &[String]) -> Result<Planning, InputError> {
    let spec = AgentSpec::named("wm").with_model(model.unwrap_or(Path::new("-")));
    let config = match model {
        Some(m) => wm_config(&with_settings(spec, sets)?).map_err(|e| {
            InputError(format!(
                "{}: its planner settings (planner.toml under --set and the CEM flags): {e}",
                m.display()
            ))
        }),
        None => wm_config(&with_sets(spec, sets)?).map_err(|e| {
            InputError(format!(
                "the planner settings (--set, --samples, --iterations, --elites, --goal-cost): {e}"
            ))
        }),
    }?;
    Ok(Planning {
        cem: config.cem,
        goal_cost: config.goal_cost,
        change_scale: config.change_scale,
        cost_head: config.cost_head,
        error_cost: config.error_cost,
    })
}

/// `--goal-cost`.
#[derive(Clone, Copy, Debug, clap::ValueEnum)]
pub enum GoalCostArg {
    Final,
    Mean,
}

impl From<GoalCostArg> for wmnav_planner::GoalCost {
    fn from(a: GoalCostArg) -> Self {
        match a {
            GoalCostArg::Final => wmnav_planner::GoalCost::Final,
            GoalCostArg::Mean => wmnav_planner::GoalCost::Mean,
        }
    }
}
