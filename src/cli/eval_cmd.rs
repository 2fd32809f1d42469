//! `wmnav eval`, `wmnav merge`, `wmnav regress` and `wmnav episode`.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::Args;
use wmnav::agent::{make_agent, with_model_settings, AgentSpec};
use wmnav::episode::{run_episode, EpisodeSettings};
use wmnav::eval::regress::{compare, read_baseline, table, write_baseline};
use wmnav::eval::{evaluate, merge::merge, write_episode_folder, EvalOptions, MAP_PPM};
use wmnav::executor::ExecutorKind;
use wmnav::report::Report;
use wmnav::suite::{Shard, Suite};
use wmnav_renderer::Renderer;
use wmnav_scenes::{load_scene, OccupancyGrid, ValidateConfig};

use super::InputError;

#[derive(Args, Debug)]
pub struct EvalArgs {
    /// Suite file (e.g. scenes/suites/default.toml).
    #[arg(long)]
    suite: PathBuf,
    /// Agent to run instead of the suite's (its default settings).
    #[arg(long)]
    agent: Option<String>,
    /// World model for `--agent wm`: a `wmnav train` run folder or models/default.
    #[arg(long)]
    model: Option<PathBuf>,
    /// An agent setting KEY=VALUE over the suite's (VALUE is read as TOML:
    /// `--set goal_cost=mean --set stop=false --set cem.samples=64`); repeatable.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    set: Vec<String>,
    /// Run only shard I of N (1-based), e.g. 2/4; shards are independent and deterministic.
    #[arg(long, default_value = "1/1")]
    shard: Shard,
    /// Parallel workers, each with its own renderer (default: 2, or 1 for
    /// `wm`, whose planner uses both cores itself).
    #[arg(long)]
    jobs: Option<usize>,
    /// Episodes each worker runs in lockstep: one render submission and one
    /// agent call per step for all of them (results do not depend on it).
    #[arg(long, default_value_t = wmnav::eval::DEFAULT_BATCH)]
    batch: usize,
    /// Output folder; rerunning into it resumes.
    #[arg(long)]
    out: PathBuf,
    /// Skip the per-episode pictures.
    #[arg(long)]
    no_pictures: bool,
    /// When --out holds results of other inputs (another build of wmnav, an
    /// edited suite or scene, another model), discard them and rerun
    /// instead of refusing.
    #[arg(long)]
    rerun_stale: bool,
}

#[derive(Args, Debug)]
pub struct DemoArgs {
    /// World model (default: the one shipped in the repository).
    #[arg(long, default_value = "models/default")]
    model: PathBuf,
    /// Suite to run (default: the six shortest near episodes of the office).
    #[arg(long, default_value = "scenes/suites/demo.toml")]
    suite: PathBuf,
    /// Parallel workers.
    #[arg(long, default_value_t = 1)]
    jobs: usize,
    /// Episodes each worker runs in lockstep: one render submission and one
    /// agent call per step for all of them (results do not depend on it).
    #[arg(long, default_value_t = wmnav::eval::DEFAULT_BATCH)]
    batch: usize,
    /// Output folder (report.md, success chart, a map, frame strip per episode).
    #[arg(long, default_value = "out/demo")]
    out: PathBuf,
}

#[derive(Args, Debug)]
pub struct MergeArgs {
    /// Shard folders written by `wmnav eval --shard`.
    #[arg(required = true)]
    dirs: Vec<PathBuf>,
    /// Output folder.
    #[arg(long)]
    out: PathBuf,
}

#[derive(Args, Debug)]
pub struct CompareArgs {
    /// The first run: a `wmnav eval` output folder (or its results.jsonl).
    first: PathBuf,
    /// The second run, of the same suite's episodes.
    second: PathBuf,
    /// Also write the comparison here as JSON.
    #[arg(long)]
    json: Option<PathBuf>,
}

#[derive(Args, Debug)]
pub struct RegressArgs {
    /// Suite file.
    #[arg(long)]
    suite: PathBuf,
    /// Baseline report.json.
    #[arg(long)]
    baseline: PathBuf,
    /// Write this run's report as the new baseline instead of comparing.
    #[arg(long)]
    update_baseline: bool,
    /// Agent to run instead of the suite's.
    #[arg(long)]
    agent: Option<String>,
    /// World model for `--agent wm`.
    #[arg(long)]
    model: Option<PathBuf>,
    /// An agent setting KEY=VALUE over the suite's (VALUE is read as TOML:
    /// `--set goal_cost=mean --set stop=false --set cem.samples=64`); repeatable.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    set: Vec<String>,
    /// Parallel workers (default: 2, or 1 for `wm`).
    #[arg(long)]
    jobs: Option<usize>,
    /// Episodes each worker runs in lockstep: one render submission and one
    /// agent call per step for all of them (results do not depend on it).
    #[arg(long, default_value_t = wmnav::eval::DEFAULT_BATCH)]
    batch: usize,
    /// Output folder of the run (default: out/regress-SUITE).
    #[arg(long)]
    out: Option<PathBuf>,
}

#[derive(Args, Debug)]
pub struct EpisodeArgs {
    /// Scene file.
    #[arg(long)]
    scene: PathBuf,
    /// Episode id.
    #[arg(long)]
    episode: String,
    /// Agent.
    #[arg(long, default_value = "oracle")]
    agent: String,
    /// World model for `--agent wm`: a `wmnav train` run folder or models/default.
    #[arg(long)]
    model: Option<PathBuf>,
    /// An agent setting KEY=VALUE over the suite's (VALUE is read as TOML:
    /// `--set goal_cost=mean --set stop=false --set cem.samples=64`); repeatable.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    set: Vec<String>,
    /// Executor.
    #[arg(long, value_enum, default_value = "guarded")]
    executor: ExecutorKind,
    /// Seed.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Output folder.
    #[arg(long)]
    out: PathBuf,
}

fn agent_spec(suite: &Suite, name: Option<&str>, model: Option<&std::path::Path>) -> AgentSpec {
    let spec = match name {
        Some(n) if n != suite.file.agent.name => AgentSpec::named(n),
        _ => suite.file.agent.clone(),
    };
    with_model(spec, model)
}

/// `--set KEY=VALUE` for each of `set`, over the model's planner settings
/// (its `planner.toml`, so run.json records what the agent plans with),
/// then validated by the agent.
pub fn with_settings(spec: AgentSpec, set: &[String]) -> Result<AgentSpec, InputError> {
    with_model_settings(&with_sets(spec, set)?).map_err(|e| InputError(e.to_string()))
}

/// `--set KEY=VALUE` for each of `set`, without the model's planner settings.
pub fn with_sets(mut spec: AgentSpec, set: &[String]) -> Result<AgentSpec, InputError> {
    for kv in set {
        spec.set(kv)
            .map_err(|e| InputError(format!("--set {kv:?}: {e}")))?;
    }
    Ok(spec)
}

/// `--model` sets the `model` setting of the agent.
pub fn with_model(spec: AgentSpec, model: Option<&std::path::Path>) -> AgentSpec {
    match model {
        Some(m) => spec.with_model(m),
        None => spec,
    }
}

fn print_summary(report: &Report, out: &std::path::Path) {
    let a = &report.overall;
    println!(
        "{}: {} episodes, success {:.1} % [{:.1}, {:.1}], SPL {:.3}, collision rate {:.1} %",
        report.suite,
        a.episodes,
        100.0 * a.success_rate,
        100.0 * a.success_ci_low,
        100.0 * a.success_ci_high,
        a.mean_spl,
        100.0 * a.collision_rate
    );
    println!("report: {}", out.join("report.md").display());
}

/// Workers: the flag, else 1 for the `wm` agent (its planner threads over
/// both cores) and 2 for the others.
fn default_jobs(jobs: Option<usize>, agent: &AgentSpec) -> usize {
    jobs.unwrap_or(if agent.name == "wm" { 1 } else { 2 })
}

fn check_counts(jobs: usize, batch: usize) -> Result<(), InputError> {
    if jobs == 0 || batch == 0 {
        return Err(InputError(format!(
            "--jobs and --batch must be at least 1 (got --jobs {jobs} --batch {batch})"
        )));
    }
    Ok(())
}

pub fn eval(a: EvalArgs) -> anyhow::Result<ExitCode> {
    let suite = Suite::load(&a.suite)?;
    let agent = with_settings(
        agent_spec(&suite, a.agent.as_deref(), a.model.as_deref()),
        &a.set,
    )?;
    let jobs = default_jobs(a.jobs, &agent);
    check_counts(jobs, a.batch)?;
    evaluate_and_summarise(
        &suite,
        EvalOptions {
            agent,
            shard: a.shard,
            jobs,
            batch: a.batch,
            out: a.out.clone(),
            pictures: !a.no_pictures,
            progress: true,
            rerun_stale: a.rerun_stale,
        },
    )
}

/// Runs a suite, then prints the summary of its report.
fn evaluate_and_summarise(suite: &Suite, opts: EvalOptions) -> anyhow::Result<ExitCode> {
    threads_for(&opts);
    let report = evaluate(suite, &opts)?.report;
    print_summary(&report, &opts.out);
    Ok(ExitCode::SUCCESS)
}

/// Several workers planning at once: one candle thread each plans more
/// steps per second than workers sharing a multi-threaded pool (about 1.5x
/// on 2 cores, docs/benchmarks.md). Leaves an explicit RAYON_NUM_THREADS alone.
pub fn single_threaded_tensors() {
    if std::env::var_os("RAYON_NUM_THREADS").is_none() {
        // Before any tensor work: candle sizes its pool on first use.
        std::env::set_var("RAYON_NUM_THREADS", "1");
    }
}

/// One candle thread per worker when several workers run the world model.
fn threads_for(opts: &EvalOptions) {
    if opts.agent.name == "wm" && opts.jobs > 1 {
        single_threaded_tensors();
    }
}

/// `wmnav demo`: the world-model agent with the shipped model on the demo suite.
pub fn demo(a: DemoArgs) -> anyhow::Result<ExitCode> {
    if wmnav_planner::latent_planner::model_dir(&a.model).is_none() {
        return Err(InputError(format!(
            "{}: no world model there; run wmnav from the repository root (the default model is models/default) or pass --model RUN",
            a.model.display()
        ))
        .into());
    }
    let suite = Suite::load(&a.suite)?;
    check_counts(a.jobs, a.batch)?;
    let agent = with_settings(with_model(AgentSpec::named("wm"), Some(&a.model)), &[])?;
    println!(
        "demo: world model {} on {} episodes of suite {} ({} workers)",
        a.model.display(),
        suite.runs.len(),
        suite.file.name,
        a.jobs
    );
    evaluate_and_summarise(
        &suite,
        EvalOptions {
            agent,
            shard: Shard::ALL,
            jobs: a.jobs,
            batch: a.batch,
            out: a.out.clone(),
            pictures: true,
            progress: true,
            rerun_stale: true,
        },
    )
}

/// A run folder's results (or a results file named directly), as an input error naming the fix.
fn run_results(p: &Path) -> anyhow::Result<Vec<wmnav::episode::EpisodeResult>> {
    let file = if p.is_dir() {
        p.join("results.jsonl")
    } else {
        p.to_path_buf()
    };
    if !file.exists() {
        return Err(InputError(format!(
            "{}: no results.jsonl there; give a `wmnav eval` output folder or its results.jsonl",
            p.display()
        ))
        .into());
    }
    let results = wmnav::eval::read_results(&file).map_err(|e| InputError(e.to_string()))?;
    if results.is_empty() {
        return Err(InputError(format!("{}: no episode results yet", file.display())).into());
    }
    Ok(results)
}

pub fn compare_runs(a: CompareArgs) -> anyhow::Result<ExitCode> {
    let (first, second) = (run_results(&a.first)?, run_results(&a.second)?);
    let c = wmnav::eval::paired::paired(&first, &second);
    if c.overall.episodes == 0 {
        return Err(InputError(format!(
            "{} and {} share no episode (scene, episode and seed): compare runs of the same suite",
            a.first.display(),
            a.second.display()
        ))
        .into());
    }
    print!(
        "{}",
        wmnav::eval::paired::markdown(
            &c,
            &a.first.display().to_string(),
            &a.second.display().to_string()
        )
    );
    if let Some(j) = &a.json {
        std::fs::write(j, serde_json::to_string_pretty(&c)?)
            .map_err(|e| anyhow::anyhow!("cannot write {}: {e}", j.display()))?;
        println!("written: {}", j.display());
    }
    Ok(ExitCode::SUCCESS)
}

pub fn merge_cmd(a: MergeArgs) -> anyhow::Result<ExitCode> {
    let merged = merge(&a.dirs, &a.out)?;
    let report = merged.report;
    println!(
        "merged {} episodes from {} folders",
        merged.results.len(),
        a.dirs.len()
    );
    print_summary(&report, &a.out);
    Ok(ExitCode::SUCCESS)
}

pub fn regress(a: RegressArgs) -> anyhow::Result<ExitCode> {
    let suite = Suite::load(&a.suite)?;
    let baseline = if a.update_baseline {
        None
    } else {
        Some(read_baseline(&a.baseline, &suite, &a.suite)?)
    };
    let out = a
        .out
        .unwrap_or_else(|| PathBuf::from("out").join(format!("regress-{}", suite.file.name)));
    let agent = with_settings(
        agent_spec(&suite, a.agent.as_deref(), a.model.as_deref()),
        &a.set,
    )?;
    let jobs = default_jobs(a.jobs, &agent);
    check_counts(jobs, a.batch)?;
    let opts = EvalOptions {
        agent,
        shard: Shard::ALL,
        jobs,
        batch: a.batch,
        out: out.clone(),
        pictures: true,
        progress: true,
        rerun_stale: true,
    };
    threads_for(&opts);
    let report = evaluate(&suite, &opts)?.report;
    let Some(baseline) = baseline else {
        write_baseline(&a.baseline, &report)?;
        println!("wrote baseline {}", a.baseline.display());
        print_summary(&report, &out);
        return Ok(ExitCode::SUCCESS);
    };
    let rows = compare(&baseline, &report, suite.file.regression.tolerance);
    print!("{}", table(&rows));
    let regressed: Vec<&str> = rows
        .iter()
        .filter(|r| r.regressed)
        .map(|r| r.scene.as_str())
        .collect();
    if regressed.is_empty() {
        println!("no regression against {}", a.baseline.display());
        Ok(ExitCode::SUCCESS)
    } else {
        eprintln!(
            "regressed: {} (below the baseline's 95 % interval less tolerance {})",
            regressed.join(", "),
            suite.file.regression.tolerance
        );
        Ok(ExitCode::from(1))
    }
}

pub fn episode(a: EpisodeArgs) -> anyhow::Result<ExitCode> {
    let scene = load_scene(&a.scene, &ValidateConfig::default())?;
    let ep = scene.episode(&a.episode).ok_or_else(|| {
        let ids: Vec<&str> = scene.episodes.iter().map(|e| e.id.as_str()).collect();
        InputError(format!(
            "{}: no episode {:?}; the scene has: {}",
            a.scene.display(),
            a.episode,
            ids.join(", ")
        ))
    })?;
    let mut agent = make_agent(&with_settings(
        with_model(AgentSpec::named(&a.agent), a.model.as_deref()),
        &a.set,
    )?)
    .map_err(|e| InputError(e.to_string()))?;
    let mut renderer = Renderer::new(wmnav::eval::eval_renderer_config())?;
    eprintln!("adapter: {}", renderer.adapter());
    renderer.upload_scene(&scene);
    let grid = OccupancyGrid::build(&scene, &Default::default());
    let settings = EpisodeSettings {
        executor: a.executor,
        ..EpisodeSettings::default()
    };
    let run = run_episode(
        &scene,
        &grid,
        ep,
        agent.as_mut(),
        &mut renderer,
        &settings,
        a.seed,
        true,
    )?;
    let base = renderer.render_map(MAP_PPM)?;
    write_episode_folder(&a.out, &base, ep, &run)?;
    let r = &run.result;
    println!(
        "{} {}: {} after {} steps ({}), SPL {:.3}, final distance {:.2} m, heading error {:.0} deg",
        r.scene,
        r.episode,
        if r.success { "success" } else { "failure" },
        r.steps,
        r.end_reason.as_str(),
        r.spl,
        r.final_distance,
        r.final_heading_error_deg
    );
    println!("pictures and log: {}", a.out.display());
    Ok(ExitCode::SUCCESS)
}
