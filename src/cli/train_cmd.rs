//! `wmnav train`.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Args;
use wmnav::interrupt;
use wmnav::train::{train, TrainOptions};
use wmnav_planner::wm::recipe::{Preset, Recipe};
use wmnav_planner::wm::ActNegatives;

use super::InputError;

#[derive(Args, Debug)]
pub struct TrainArgs {
    /// Recipe: tf, tf+mcr, base, mcr, act, act+mcr, dinowm.
    #[arg(long)]
    recipe: String,
    /// Preset: cpu or paper.
    #[arg(long, default_value = "cpu")]
    preset: String,
    /// Dataset folder with a feature cache (train split trains, val split validates).
    #[arg(long)]
    data: PathBuf,
    /// Another dataset (recorded with another seed) whose every split is
    /// added to the training windows; repeatable.
    #[arg(long = "extra-data")]
    extra_data: Vec<PathBuf>,
    /// Encoder whose cache to train on.
    #[arg(long, default_value = "random-vit")]
    encoder: String,
    /// Run folder.
    #[arg(long)]
    out: PathBuf,
    /// Continue the run in --out.
    #[arg(long)]
    resume: bool,
    /// Start from another run's weights (MCR from Base).
    #[arg(long)]
    from: Option<PathBuf>,
    /// Predictor grid RxC; features are average-pooled to it.
    #[arg(long, default_value = "2x2")]
    grid: String,
    /// Context frames the predictor reads (the paper's S = 4; a resumed run
    /// keeps its own; docs/training.md "One context frame").
    #[arg(long, default_value_t = 4)]
    context: usize,
    /// Predictor width instead of the preset's (cpu 128, paper 384; a
    /// multiple of 32, heads of width 32).
    #[arg(long)]
    width: Option<usize>,
    /// Predictor depth (blocks) instead of the preset's (cpu 4, paper 6).
    #[arg(long)]
    depth: Option<usize>,
    /// Seed.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Validation loss every N steps.
    #[arg(long, default_value_t = 100)]
    val_every: usize,
    /// Checkpoint every N steps.
    #[arg(long, default_value_t = 100)]
    checkpoint_every: usize,
    /// Stop after N steps of this invocation (resume later with --resume).
    #[arg(long)]
    max_steps: Option<usize>,
    /// ACT negatives: `cyclic` (other elements' plans), `permutation` (the
    /// plan's steps reordered) or `prior` (plans drawn from CEM's prior).
    #[arg(long, default_value = "cyclic")]
    act_negatives: String,
    /// Weight of ACT's InfoNCE term (the paper's lambda_act, appendix "ACT
    /// Hyperparameters": 0.25); only for --recipe act or act+mcr.
    #[arg(long, default_value_t = wmnav_planner::wm::trainer::PAPER_ACT_WEIGHT)]
    act_weight: f64,
    /// What the MCR phase ranks by: `perturbation` (the paper's eq. 5 labels)
    /// or `end-pose` (perturbations and draws from CEM's prior, ranked by
    /// where they end against the recorded plan's end; docs/training.md).
    #[arg(long, default_value = "perturbation")]
    mcr_target: String,
    /// The MCR phase also ranks the idle plan (standing still for the horizon)
    /// and anchors its rollout to the last context frame, the view a robot
    /// that does not move keeps (docs/training.md "The idle plan in MCR").
    #[arg(long)]
    mcr_idle: bool,
    /// Weight of a pooled-direction term added to the rollout loss: 1 - cos of the
    /// pooled prediction and target, the planning cost's own error (0: the paper's
    /// loss; docs/training.md "Pooled-direction loss")
    #[arg(long, default_value_t = 0.0)]
    pool_weight: f64,
    /// Share of each batch drawn evenly over the classes of the recorded motion
    /// (backing, still, in place, fast, turning, cruising; learn/src/motion.rs), the
    /// rest uniformly: trains the edges the noisy oracle rarely drives as often as
    /// its cruising (0: uniform windows, the paper's; docs/table1.md "Training the
    /// edges of the motion")
    #[arg(long, default_value_t = 0.0)]
    balance_motion: f64,
    /// Multiply every phase's steps (e.g. 5 for a longer run than the preset's).
    #[arg(long, default_value_t = 1.0)]
    schedule_scale: f64,
    /// Multiply every phase's learning rate (for sweeps; saved with the run).
    #[arg(long, default_value_t = 1.0)]
    lr_scale: f64,
    /// What the AdaLN predictor outputs: `delta` (the change from the last
    /// frame, starting as a copy of it) or `absolute` (the features, as the paper).
    #[arg(long, default_value = "delta", value_parser = ["delta", "absolute"])]
    predict: String,
    /// Standardise the action inputs by the training split's mean and std (`on`) or feed them raw (`off`).
    #[arg(long, default_value = "on", value_parser = ["on", "off"])]
    action_norm: String,
    /// Windows of the fixed validation set the diagnostics are computed on.
    #[arg(long, default_value_t = 64)]
    val_windows: usize,
}

pub fn run(a: TrainArgs) -> anyhow::Result<ExitCode> {
    let recipe: Recipe = a.recipe.parse().map_err(InputError)?;
    let preset = match a.preset.as_str() {
        "cpu" => Preset::Cpu,
        "paper" => Preset::Paper,
        p => return Err(InputError(format!("unknown preset {p:?}: use cpu or paper")).into()),
    };
    let bad = || InputError(format!("invalid --grid {:?}: write RxC, e.g. 4x4", a.grid));
    let (r, c) = a.grid.split_once('x').ok_or_else(bad)?;
    let grid: (usize, usize) = (r.parse().map_err(|_| bad())?, c.parse().map_err(|_| bad())?);
    if grid.0 == 0 || grid.1 == 0 {
        return Err(bad().into());
    }
    if !(a.schedule_scale > 0.0 && a.schedule_scale.is_finite()) {
        return Err(InputError(format!(
            "--schedule-scale {}: must be a positive number",
            a.schedule_scale
        ))
        .into());
    }
    if !(a.lr_scale > 0.0 && a.lr_scale.is_finite()) {
        return Err(InputError(format!(
            "--lr-scale {}: must be a positive number",
            a.lr_scale
        ))
        .into());
    }
    let act_negative_kind: ActNegatives = a
        .act_negatives
        .parse()
        .map_err(|e| InputError(format!("--act-negatives: {e}")))?;
    // A flag of a term the recipe does not train would be ignored without a word.
    let has_act = matches!(recipe, Recipe::Act | Recipe::ActMcr);
    let has_mcr = matches!(recipe, Recipe::Mcr | Recipe::TfMcr | Recipe::ActMcr);
    if act_negative_kind != ActNegatives::Cyclic && !has_act {
        return Err(InputError(format!(
            "--act-negatives {}: recipe {recipe} has no InfoNCE term; use --recipe act or act+mcr",
            a.act_negatives
        ))
        .into());
    }
    if !(a.act_weight.is_finite() && a.act_weight >= 0.0) {
        return Err(InputError(format!(
            "--act-weight {}: use a finite weight >= 0 (the paper's is 0.25)",
            a.act_weight
        ))
        .into());
    }
    if a.act_weight != wmnav_planner::wm::trainer::PAPER_ACT_WEIGHT && !has_act {
        return Err(InputError(format!(
            "--act-weight: recipe {recipe} has no InfoNCE term; use --recipe act or act+mcr"
        ))
        .into());
    }
    if (a.mcr_target != "perturbation" || a.mcr_idle) && !has_mcr {
        return Err(InputError(format!(
            "--mcr-target / --mcr-idle: recipe {recipe} has no MCR phase; use --recipe mcr, tf+mcr or act+mcr"
        ))
        .into());
    }
    // A save cut off between its two renames leaves checkpoint.previous
    // only; `learn::train` restores it too, this says so.
    let ckpt = a.out.join("checkpoint");
    if a.resume
        && wmnav_planner::nn::recover_folder(&ckpt)
            .map_err(|e| anyhow::anyhow!("cannot restore {}.previous: {e}", ckpt.display()))?
    {
        eprintln!(
            "{}: restored from checkpoint.previous (a save was cut off between its renames)",
            ckpt.display()
        );
    }
    let opts = TrainOptions {
        recipe,
        preset,
        data: a.data,
        extra_data: a.extra_data,
        encoder: a.encoder,
        out: a.out.clone(),
        resume: a.resume,
        from: a.from,
        grid,
        context: a.context,
        width: a.width,
        depth: a.depth,
        seed: a.seed,
        val_every: a.val_every,
        checkpoint_every: a.checkpoint_every,
        max_steps: a.max_steps,
        act_negative_kind,
        act_weight: a.act_weight,
        balance_motion: a.balance_motion,
        pool_weight: if a.pool_weight.is_finite() && a.pool_weight >= 0.0 {
            a.pool_weight
        } else {
            return Err(InputError(format!(
                "--pool-weight {}: use a finite weight >= 0 (0 is the paper's loss)",
                a.pool_weight
            ))
            .into());
        },
        mcr_end_pose: match a.mcr_target.as_str() {
            "perturbation" => false,
            "end-pose" => true,
            o => {
                return Err(InputError(format!(
                    "unknown --mcr-target {o:?}: use perturbation (the paper's) or end-pose"
                ))
                .into())
            }
        },
        mcr_idle: a.mcr_idle,
        schedule_scale: a.schedule_scale,
        lr_scale: a.lr_scale,
        delta: a.predict == "delta",
        action_norm: a.action_norm == "on",
        val_windows: a.val_windows.max(1),
        progress: true,
    };
    // Ctrl-C stops after the current step with a checkpoint at it; a second
    // one quits at once (losing the steps since the last checkpoint).
    let _ = ctrlc::set_handler(|| {
        if interrupt::request() {
            std::process::exit(130);
        }
        eprintln!("\nCtrl-C: stopping after this step (press it again to quit at once)");
    });
    let steps = train(&opts)?;
    if interrupt::requested() {
        eprintln!(
            "interrupted after {steps} steps: checkpoint saved in {}; continue with the same command and --resume",
            a.out.join("checkpoint").display()
        );
        return Ok(ExitCode::from(130));
    }
    println!(
        "trained {steps} steps; run in {} (log.jsonl, checkpoint/)",
        a.out.display()
    );
    Ok(ExitCode::SUCCESS)
}
