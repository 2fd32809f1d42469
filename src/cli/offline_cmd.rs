//! `wmnav offline-eval`.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Args;
use wmnav::offline::reference::ReferencePlanner;
use wmnav::offline::{offline_eval_with, OfflineOptions};
use wmnav::offline_render::RenderReference;
use wmnav::record::Split;
use wmnav_planner::CemConfig;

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
    /// CEM samples per iteration (default: the paper's 128).
    #[arg(long)]
    samples: Option<usize>,
    /// CEM iterations (default: the paper's 6).
    #[arg(long)]
    iterations: Option<usize>,
    /// CEM elites (default: the paper's 4).
    #[arg(long)]
    elites: Option<usize>,
    /// Which predictions the planning cost reads: the final one (the paper's) or the mean over the horizon.
    #[arg(long, value_enum, default_value = "final")]
    goal_cost: GoalCostArg,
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
    let paper = CemConfig::default();
    let cem = CemConfig {
        samples: a.samples.unwrap_or(paper.samples),
        iterations: a.iterations.unwrap_or(paper.iterations),
        elites: a.elites.unwrap_or(paper.elites),
        ..paper
    };
    cem.validate()
        .map_err(|e| InputError(format!("--samples / --iterations / --elites: {e}")))?;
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
            cem,
            goal_cost: a.goal_cost.into(),
            plot: a.plot,
            out: a.out.clone(),
            controls: a.controls,
        },
        &mut references,
    )?;
    print!("{}", wmnav::offline::markdown(&report));
    println!("written: {}", a.out.join("offline.md").display());
    Ok(ExitCode::SUCCESS)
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
