//! `wmnav record`: record a trajectory dataset from generated scenes or
//! authored scene files.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Args, ValueEnum};
use wmnav::record::{record, RecordConfig, RecordKind};

#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum KindArg {
    Indoor,
    Outdoor,
    Mixed,
}

#[derive(Args, Debug)]
pub struct RecordArgs {
    /// Which generator makes the scenes.
    #[arg(long, value_enum, default_value = "mixed")]
    kind: KindArg,
    /// Generated scenes (split by scene into train / val / test).
    #[arg(long, default_value_t = 20)]
    scenes: usize,
    /// Trajectories per scene.
    #[arg(long, default_value_t = 10)]
    trajectories: usize,
    /// Steps per trajectory (0.5 s each).
    #[arg(long, default_value_t = 64)]
    steps: usize,
    /// Seed of everything.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Image side in pixels (96 by default; 224 for DINOv2).
    #[arg(long, default_value_t = 96)]
    size: u32,
    /// An authored scene file to record in (repeat for several); replaces the
    /// generated scenes (`--kind` and `--scenes` are then unused).
    #[arg(long = "scene-file", value_name = "FILE")]
    scene_files: Vec<PathBuf>,
    /// Per-step probability that the driver starts a 6-step exploration
    /// segment: a draw from CEM's prior executed open loop (0: the noisy
    /// oracle alone; docs/dataset-format.md).
    #[arg(long, default_value_t = 0.0)]
    explore: f64,
    /// Per-step probability that the driver starts a 6-step reversing
    /// segment: backwards at up to 0.2 m/s, turning, executed open loop (0:
    /// none; docs/dataset-format.md).
    #[arg(long, default_value_t = 0.0)]
    reverse: f64,
    /// Output folder; rerunning into it resumes.
    #[arg(long)]
    out: PathBuf,
}

pub fn run(a: RecordArgs) -> anyhow::Result<ExitCode> {
    let kind = match a.kind {
        KindArg::Indoor => RecordKind::Indoor,
        KindArg::Outdoor => RecordKind::Outdoor,
        KindArg::Mixed => RecordKind::Mixed,
    };
    let scenes = if a.scene_files.is_empty() {
        a.scenes
    } else {
        a.scene_files.len()
    };
    let mut cfg = RecordConfig::new(kind, scenes, a.trajectories, a.steps, a.seed);
    cfg.scene_files = a.scene_files;
    cfg.noise.p_explore = probability("--explore", a.explore, "no exploration")?;
    cfg.noise.p_reverse = probability("--reverse", a.reverse, "no reversing segments")?;
    if a.size == 0 || a.size > 1024 {
        return Err(super::InputError(format!(
            "--size {} is out of range: use 1 to 1024 pixels",
            a.size
        ))
        .into());
    }
    cfg.camera.width = a.size;
    cfg.camera.height = a.size;
    let s = record(&cfg, &a.out, true)?;
    println!(
        "recorded {} trajectories ({} already there), {} frames in {:.1} s ({:.0} frames/s), {:.0} bytes per frame on disk",
        s.written,
        s.skipped,
        s.frames,
        s.seconds,
        s.frames as f64 / s.seconds.max(1e-9),
        s.bytes as f64 / (s.frames.max(1)) as f64
    );
    println!("dataset: {}", a.out.display());
    Ok(ExitCode::SUCCESS)
}

/// `value` of `flag` when it is a probability; a message naming the flag,
/// the range and what 0 means otherwise.
fn probability(flag: &str, value: f64, zero: &str) -> Result<f64, super::InputError> {
    if (0.0..=1.0).contains(&value) {
        Ok(value)
    } else {
        Err(super::InputError(format!(
            "{flag} {value} is out of range: use a probability in [0, 1] (0: {zero})"
        )))
    }
}
