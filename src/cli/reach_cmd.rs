//! `wmnav train-reach-encoder`.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Args;
use wmnav::reach_train::{train_reach, ReachOptions};
use wmnav_planner::reach::ReachConfig;

#[derive(Args, Debug)]
pub struct ReachArgs {
    /// Dataset folder written by `wmnav record`: its training split trains, its val split validates.
    #[arg(long)]
    data: PathBuf,
    /// Another dataset whose every split trains (other scenes); repeatable.
    #[arg(long = "extra-data")]
    extra_data: Vec<PathBuf>,
    /// Weights to start from (a ViT in DINOv2's layout).
    #[arg(long, default_value = "models/tiny-dino/weights.safetensors")]
    init: PathBuf,
    /// Output folder: weights.safetensors + encoder.json (the frozen encoder), log.jsonl, checkpoint/.
    #[arg(long)]
    out: PathBuf,
    /// Seed of the batches.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Continue the run in --out (its own settings are kept).
    #[arg(long)]
    resume: bool,
    /// Optimiser steps.
    #[arg(long, default_value_t = ReachConfig::default().steps)]
    steps: usize,
    /// Peak learning rate (linear warm-up, then cosine).
    #[arg(long, default_value_t = ReachConfig::default().lr)]
    lr: f64,
    /// Frames drawn per scene and step.
    #[arg(long, default_value_t = ReachConfig::default().frames_per_scene)]
    frames_per_scene: usize,
    /// Scenes per step.
    #[arg(long, default_value_t = ReachConfig::default().scenes_per_step)]
    scenes_per_step: usize,
    /// Metres one radian of heading difference counts as in the target distance.
    #[arg(long, default_value_t = ReachConfig::default().target.heading_m_per_rad)]
    heading_weight: f64,
    /// Distance (m) at which the target cost reaches 63 % of its maximum.
    #[arg(long, default_value_t = ReachConfig::default().target.scale_m)]
    scale: f64,
    /// Validate every N steps (log.jsonl).
    #[arg(long, default_value_t = 100)]
    val_every: usize,
    /// Checkpoint and export every N steps.
    #[arg(long, default_value_t = 250)]
    checkpoint_every: usize,
    /// Stop after N steps of this call (resume later).
    #[arg(long)]
    max_steps: Option<usize>,
}

pub fn run(a: ReachArgs) -> anyhow::Result<ExitCode> {
    let mut config = ReachConfig {
        steps: a.steps,
        lr: a.lr,
        frames_per_scene: a.frames_per_scene,
        scenes_per_step: a.scenes_per_step,
        ..ReachConfig::default()
    };
    config.warmup = config.warmup.min(a.steps / 10).max(1);
    config.target.heading_m_per_rad = a.heading_weight;
    config.target.scale_m = a.scale;
    let steps = train_reach(&ReachOptions {
        data: a.data,
        extra: a.extra_data,
        init: a.init,
        out: a.out.clone(),
        config,
        seed: a.seed,
        resume: a.resume,
        val_every: a.val_every,
        checkpoint_every: a.checkpoint_every,
        max_steps: a.max_steps,
        progress: true,
    })?;
    println!(
        "trained {steps} steps; encoder in {} (weights.safetensors, encoder.json); use it with --encoder reach-vit --weights {}",
        a.out.display(),
        a.out.join("weights.safetensors").display()
    );
    Ok(ExitCode::SUCCESS)
}
