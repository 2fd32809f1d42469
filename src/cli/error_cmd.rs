//! `wmnav calibrate-error`.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Args;
use wmnav::error_calibration::{calibrate_model, ERROR_FILE, ERROR_WINDOWS};
use wmnav::record::Split;

#[derive(Args, Debug)]
pub struct ErrorArgs {
    /// World model folder; error.json is written into it.
    #[arg(long)]
    model: PathBuf,
    /// Dataset folder with the model's feature cache.
    #[arg(long)]
    data: PathBuf,
    /// Split whose fixed windows the error is measured on (the training
    /// split by default: the val split stays for choosing settings).
    #[arg(long, value_enum, default_value = "train")]
    split: Split,
    /// Fixed windows to fit on (stride 8, as every diagnostic's).
    #[arg(long, default_value_t = ERROR_WINDOWS)]
    windows: usize,
    /// Plan steps fitted: the planner's horizon (the paper's CEM: 6).
    #[arg(long, default_value_t = 6)]
    horizon: usize,
    /// Also price the distance driven (off by default: docs/planning.md
    /// "The model's own error as a cost" measured it making the plans stop).
    #[arg(long)]
    with_dist: bool,
}

pub fn run(a: ErrorArgs) -> anyhow::Result<ExitCode> {
    if a.windows == 0 || a.horizon == 0 {
        return Err(super::InputError(format!(
            "--windows {} --horizon {}: both must be at least 1 (defaults {ERROR_WINDOWS} and 6)",
            a.windows, a.horizon
        ))
        .into());
    }
    let fit = calibrate_model(&a.model, &a.data, a.split, a.windows, a.horizon)?;
    println!(
        "{} windows of {} ({}); u_t = 1 - cos(prediction, true frame) of the recorded actions",
        fit.windows, fit.data, fit.split
    );
    println!("| step | mean u | intercept | per rad turned | per m driven | R^2 | u, turning < 0.2 rad | > 0.6 rad |");
    println!("|---|---|---|---|---|---|---|---|");
    let show = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.4}"));
    for s in &fit.steps {
        println!(
            "| {} | {:.4} | {:.4} | {:.4} | {:.4} | {:.3} | {} | {} |",
            s.step,
            s.mean_error,
            s.intercept,
            s.turn,
            s.dist,
            s.r2,
            show(s.straight_error),
            show(s.turning_error)
        );
    }
    let e = fit.error_cost(a.with_dist);
    let list = |v: &[f64]| {
        v.iter()
            .map(|x| format!("{x:.4}"))
            .collect::<Vec<_>>()
            .join(", ")
    };
    let mut setting = format!("error_cost = {{ turn = [{}]", list(&e.turn));
    if a.with_dist {
        setting += &format!(", dist = [{}]", list(&e.dist));
    }
    setting += " }";
    println!(
        "wrote {} beside the weights; the planner setting (planner.toml [settings], or --set error_cost.turn=[...]):",
        ERROR_FILE
    );
    println!("{setting}");
    Ok(ExitCode::SUCCESS)
}
