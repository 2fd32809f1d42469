//! `wmnav calibrate-stop`.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Args;
use wmnav::record::Split;
use wmnav::stop_calibration::{calibrate_model, stop_path, STOP_PRECISION};

#[derive(Args, Debug)]
pub struct StopArgs {
    /// World model folder; stop.json is written into it.
    #[arg(long)]
    model: PathBuf,
    /// Dataset folder with the model's feature cache.
    #[arg(long)]
    data: PathBuf,
    /// Split whose trajectories give the calibration pairs (never the test split's scenes by default).
    #[arg(long, value_enum, default_value = "val")]
    split: Split,
    /// Seed of the pair draw.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Precision the threshold keeps on the calibration pairs (a wrong STOP
    /// fails the episode); higher stops later and less often.
    #[arg(long, default_value_t = STOP_PRECISION)]
    precision: f64,
}

pub fn run(a: StopArgs) -> anyhow::Result<ExitCode> {
    if !(a.precision > 0.0 && a.precision <= 1.0) {
        return Err(super::InputError(format!(
            "--precision {}: use a share in (0, 1] (default {STOP_PRECISION})",
            a.precision
        ))
        .into());
    }
    let c = calibrate_model(&a.model, &a.data, a.split, a.seed, a.precision)?;
    match c.threshold {
        Some(t) => println!(
            "wrote {}: STOP below cost {t:.4} (precision {:.3} on {} {} pairs, recall {:.3}; {} positive)",
            stop_path(&a.model).display(),
            c.precision,
            c.pairs,
            c.split,
            c.recall,
            c.positives
        ),
        None => println!(
            "wrote {}: no cost threshold keeps precision {} on {} {} pairs ({} positive); the agent will not STOP",
            stop_path(&a.model).display(),
            a.precision,
            c.pairs,
            c.split,
            c.positives
        ),
    }
    Ok(ExitCode::SUCCESS)
}
