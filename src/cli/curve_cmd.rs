//! `wmnav train-curve`.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use clap::Args;
use wmnav::train_curve::{curve_svg, curve_table, default_every, read_curve};

#[derive(Args, Debug)]
pub struct CurveArgs {
    /// `wmnav train` run folders (their log.jsonl); several are drawn in one picture.
    #[arg(required = true)]
    runs: Vec<PathBuf>,
    /// A table row every N steps (besides the first and last validation);
    /// default: about ten rows on round steps.
    #[arg(long)]
    every: Option<usize>,
    /// Folder for curve.svg and curve.md (default: the first run's folder).
    #[arg(long)]
    out: Option<PathBuf>,
}

pub fn run(a: CurveArgs) -> anyhow::Result<ExitCode> {
    let curves = a
        .runs
        .iter()
        .map(|r| read_curve(r))
        .collect::<anyhow::Result<Vec<_>>>()?;
    let mut md = String::new();
    for c in &curves {
        let every = a.every.unwrap_or_else(|| default_every(c));
        md.push_str(&format!(
            "### {}: {} steps, {:.1} minutes\n\n{}\n",
            c.name,
            c.steps,
            c.minutes,
            curve_table(c, every)
        ));
    }
    print!("{md}");
    let out = a.out.unwrap_or_else(|| a.runs[0].clone());
    std::fs::create_dir_all(&out).with_context(|| format!("cannot create {}", out.display()))?;
    let svg = out.join("curve.svg");
    std::fs::write(&svg, curve_svg(&curves))
        .with_context(|| format!("cannot write {}", svg.display()))?;
    std::fs::write(out.join("curve.md"), &md)
        .with_context(|| format!("cannot write {}", out.join("curve.md").display()))?;
    eprintln!("wrote {} and curve.md", svg.display());
    Ok(ExitCode::SUCCESS)
}
