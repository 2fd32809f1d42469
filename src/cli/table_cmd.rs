//! `wmnav table1`.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Args;
use wmnav::offline::OfflineOptions;
use wmnav::record::Split;
use wmnav::suite::Shard;
use wmnav::table::{build_table, markdown, TableOptions};
use wmnav_planner::CemConfig;

use super::InputError;

#[derive(Args, Debug)]
pub struct TableArgs {
    /// Folder with one run per recipe: tf, tf+mcr, base, mcr, act, act+mcr, dinowm.
    #[arg(long, default_value = "runs")]
    runs: PathBuf,
    /// Dataset with the runs' feature cache (offline columns on its test split).
    #[arg(long, default_value = "data/default")]
    data: PathBuf,
    /// Suite of the closed-loop columns.
    #[arg(long, default_value = "scenes/suites/default.toml")]
    suite: PathBuf,
    /// Run only this shard of the suite in the closed loop, e.g. 1/3.
    #[arg(long, default_value = "1/1")]
    shard: Shard,
    #[command(flatten)]
    sample: super::offline_cmd::WindowArgs,
    /// Offline windows to draw (Figure 3 and cost landscapes).
    #[arg(long, default_value_t = 3)]
    plot: usize,
    /// Closed-loop workers.
    #[arg(long, default_value_t = 1)]
    jobs: usize,
    /// Closed-loop episodes each worker runs in lockstep.
    #[arg(long, default_value_t = wmnav::eval::DEFAULT_BATCH)]
    batch: usize,
    /// Leave out recipes without a run instead of failing.
    #[arg(long)]
    allow_missing: bool,
    /// Another model folder to add as a row after the recipes (repeatable),
    /// e.g. a privileged pose-encoder run.
    #[arg(long = "extra")]
    extra: Vec<PathBuf>,
    /// Only the offline columns; no closed loop.
    #[arg(long)]
    offline_only: bool,
    /// Output folder (table1.md, table1.json, offline/, closed-loop/); closed-loop runs resume.
    #[arg(long, default_value = "out/table1")]
    out: PathBuf,
}

pub fn run(a: TableArgs) -> anyhow::Result<ExitCode> {
    if a.jobs == 0 || a.batch == 0 || a.sample.windows == 0 {
        return Err(InputError("--jobs, --batch and --windows must be at least 1".into()).into());
    }
    if a.jobs > 1 {
        super::eval_cmd::single_threaded_tensors();
    }
    let table = build_table(&TableOptions {
        runs: a.runs,
        offline: OfflineOptions {
            data: a.data,
            split: Split::Test,
            models: Vec::new(),
            windows: a.sample.windows,
            stride: a.sample.stride,
            seed: a.sample.seed,
            cem: CemConfig::default(),
            goal_cost: Default::default(),
            plot: a.plot,
            out: PathBuf::new(),
            controls: true,
            model_planning: Vec::new(),
        },
        suite: a.suite,
        shard: a.shard,
        jobs: a.jobs,
        batch: a.batch,
        allow_missing: a.allow_missing,
        extra: a.extra,
        offline_only: a.offline_only,
        out: a.out.clone(),
    })?;
    print!("{}", markdown(&table));
    println!("written: {}", a.out.join("table1.md").display());
    Ok(ExitCode::SUCCESS)
}
