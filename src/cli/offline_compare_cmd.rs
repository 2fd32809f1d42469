//! `wmnav offline-compare`: two `offline-eval` reports' model rows, paired
//! window by window.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context;
use clap::Args;
use wmnav::offline::paired::{compare_reports, pairs_markdown, PAIRED_MEANING};
use wmnav::offline::OfflineReport;

use super::InputError;

#[derive(Args, Debug)]
pub struct OfflineCompareArgs {
    /// The earlier report: an `offline-eval --out` folder or its offline.json.
    first: PathBuf,
    /// The later report, scored on the same windows.
    second: PathBuf,
    /// Folder for compare.md and compare.json (default: print only).
    #[arg(long)]
    out: Option<PathBuf>,
}

/// offline.json of a folder, or the file itself.
fn read_report(p: &Path) -> anyhow::Result<OfflineReport> {
    let file = if p.is_dir() {
        p.join("offline.json")
    } else {
        p.to_path_buf()
    };
    let text = std::fs::read_to_string(&file).map_err(|e| {
        InputError(format!(
            "{}: cannot read it ({e}); pass an offline-eval --out folder or its offline.json",
            file.display()
        ))
    })?;
    serde_json::from_str(&text).map_err(|e| {
        InputError(format!(
            "{}: not an offline-eval report ({e}); pass an offline-eval --out folder or its offline.json",
            file.display()
        ))
        .into()
    })
}

pub fn run(a: OfflineCompareArgs) -> anyhow::Result<ExitCode> {
    let (first, second) = (read_report(&a.first)?, read_report(&a.second)?);
    let (l1, l2) = (
        a.first.display().to_string(),
        a.second.display().to_string(),
    );
    let pairs = compare_reports((&first, &l1), (&second, &l2))?;
    let md = format!(
        "# Offline comparison\n\nData `{}`, split `{}`, {} windows, K = {}, seed {}. Each model row \
         of `{l2}` against each model row of `{l1}`: {PAIRED_MEANING}\n\n{}",
        second.data,
        second.split,
        second.windows,
        second.horizon,
        second.seed,
        pairs_markdown([], &pairs)
    );
    print!("{md}");
    if let Some(out) = a.out {
        std::fs::create_dir_all(&out)
            .with_context(|| format!("cannot create {}", out.display()))?;
        std::fs::write(out.join("compare.md"), &md)
            .with_context(|| format!("cannot write {}", out.join("compare.md").display()))?;
        std::fs::write(
            out.join("compare.json"),
            serde_json::to_string_pretty(&pairs)?,
        )
        .with_context(|| format!("cannot write {}", out.join("compare.json").display()))?;
        eprintln!("written: {}", out.join("compare.md").display());
    }
    Ok(ExitCode::SUCCESS)
}
