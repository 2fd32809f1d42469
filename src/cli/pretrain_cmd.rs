//! `wmnav pretrain-encoder`.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Args;
use wmnav::pretrain::{pretrain, PretrainOptions};
use wmnav_planner::dino::{Centering, DinoConfig, HeadInput};

use super::InputError;

#[derive(Args, Debug)]
pub struct PretrainArgs {
    /// Dataset folder written by `wmnav record` (its training split is used).
    #[arg(long)]
    data: PathBuf,
    /// Output folder: weights.safetensors + encoder.json (the frozen encoder), log.jsonl, checkpoint/.
    #[arg(long)]
    out: PathBuf,
    /// Seed of the initial weights, the batches and the views.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Continue the run in --out (its own settings are kept).
    #[arg(long)]
    resume: bool,
    /// Optimiser steps (default: the shipped tiny-dino's).
    #[arg(long)]
    steps: Option<usize>,
    /// Frames per step.
    #[arg(long)]
    batch: Option<usize>,
    /// Backbone width (heads = width / 64).
    #[arg(long)]
    dim: Option<usize>,
    /// Backbone blocks.
    #[arg(long)]
    depth: Option<usize>,
    /// Local views per frame.
    #[arg(long)]
    local_crops: Option<usize>,
    /// Peak learning rate per 256 frames (DINO: 0.0005).
    #[arg(long)]
    base_lr: Option<f64>,
    /// Head output dimension K.
    #[arg(long)]
    out_dim: Option<usize>,
    /// What the projection head reads: `cls` (DINO's class token) or `mean-patch` (the mean patch token).
    #[arg(long)]
    head_input: Option<HeadInput>,
    /// Centring of the teacher's output: `ema` (DINO) or `sinkhorn-knopp` (DINOv2).
    #[arg(long)]
    centering: Option<Centering>,
    /// Teacher temperature (DINO: 0.04).
    #[arg(long)]
    teacher_temp: Option<f64>,
    /// Teacher EMA momentum at the start; it rises to 1 on a cosine (DINO: 0.996).
    #[arg(long)]
    momentum: Option<f64>,
    /// Probability of colour jitter per view (DINO: 0.8).
    #[arg(long)]
    jitter_p: Option<f64>,
    /// Probability of grey-scale per view (DINO: 0.2).
    #[arg(long)]
    grey_p: Option<f64>,
    /// Smallest area share of a global crop (DINO: 0.4).
    #[arg(long)]
    global_scale_min: Option<f64>,
    /// Temporal views: the second global view from a frame up to N steps away in the same trajectory (0: DINO's views of one frame).
    #[arg(long)]
    temporal_offset: Option<usize>,
    /// Area share of a local crop as MIN,MAX (DINO: 0.05,0.4).
    #[arg(long)]
    local_scale: Option<String>,
    /// Checkpoint and export every N steps.
    #[arg(long, default_value_t = 100)]
    checkpoint_every: usize,
    /// Stop after N steps of this call (resume later with --resume).
    #[arg(long)]
    max_steps: Option<usize>,
}

pub fn run(a: PretrainArgs) -> anyhow::Result<ExitCode> {
    let mut config = DinoConfig::tiny();
    let set = |field: &mut usize, v: Option<usize>| {
        if let Some(v) = v {
            *field = v;
        }
    };
    set(&mut config.steps, a.steps);
    set(&mut config.batch, a.batch);
    set(&mut config.backbone.dim, a.dim);
    set(&mut config.backbone.depth, a.depth);
    set(&mut config.head.out, a.out_dim);
    set(&mut config.crops.local_crops, a.local_crops);
    set(&mut config.crops.temporal_offset, a.temporal_offset);
    let setf = |field: &mut f64, v: Option<f64>| {
        if let Some(v) = v {
            *field = v;
        }
    };
    setf(&mut config.base_lr, a.base_lr);
    setf(&mut config.momentum.0, a.momentum);
    setf(&mut config.crops.jitter_p, a.jitter_p);
    setf(&mut config.crops.grey_p, a.grey_p);
    setf(&mut config.crops.global_scale.0, a.global_scale_min);
    if let Some(t) = a.teacher_temp {
        config.teacher_temp = (t, t);
    }
    if let Some(h) = a.head_input {
        config.head_input = h;
    }
    if let Some(c) = a.centering {
        config.centering = c;
    }
    if let Some(ls) = &a.local_scale {
        let bad = || {
            InputError(format!(
                "invalid --local-scale {ls:?}: write MIN,MAX with 0 < MIN <= MAX <= 1, e.g. 0.05,0.4"
            ))
        };
        let (lo, hi) = ls.split_once(',').ok_or_else(bad)?;
        config.crops.local_scale = (
            lo.trim().parse().map_err(|_| bad())?,
            hi.trim().parse().map_err(|_| bad())?,
        );
    }
    config
        .validate()
        .map_err(|e| InputError(format!("invalid DINO setting --{e}")))?;
    let steps = pretrain(&PretrainOptions {
        data: a.data,
        out: a.out.clone(),
        config,
        seed: a.seed,
        resume: a.resume,
        checkpoint_every: a.checkpoint_every,
        max_steps: a.max_steps,
        progress: true,
    })?;
    println!(
        "trained {steps} steps; encoder in {} (weights.safetensors, encoder.json); use it with --encoder tiny-dino --weights {}",
        a.out.display(),
        a.out.join("weights.safetensors").display()
    );
    Ok(ExitCode::SUCCESS)
}
