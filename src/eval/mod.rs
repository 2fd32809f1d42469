//! Evaluation of a suite: runs its episodes headless in parallel workers,
//! appends each result to `results.jsonl` as it ends (a rerun resumes and
//! duplicates nothing), and writes the reports and pictures.

pub mod merge;
pub mod paired;
pub mod regress;
mod results_file;

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{mpsc, Arc};

use anyhow::Context;
use serde::{Deserialize, Serialize};
use wmnav_renderer::{Renderer, RendererConfig, TopDownMap};
use wmnav_scenes::{Episode, OccupancyGrid};

pub use results_file::{read_results, ResultsFileError};

use crate::agent::{make_agent, Agent, AgentSpec};
use crate::episode::{run_lockstep, EpisodeResult, EpisodeRun, EpisodeSettings, LockstepLane};
use crate::report::chart::success_chart_svg;
use crate::report::pictures::{episode_map, frame_strip};
use crate::report::Report;
use crate::suite::{RunKey, Shard, Suite};

/// Map resolution of episode pictures, pixels per metre.
pub const MAP_PPM: f64 = 24.0;

/// How to run a suite.
#[derive(Clone, Debug)]
pub struct EvalOptions {
    /// The agent (the suite's unless overridden).
    pub agent: AgentSpec,
    /// Which shard.
    pub shard: Shard,
    /// Parallel workers, each with its own renderer.
    pub jobs: usize,
    /// Episodes each worker runs in lockstep (one render submission and one
    /// agent call per step for all of them); results do not depend on it.
    pub batch: usize,
    /// Output folder.
    pub out: PathBuf,
    /// Write a map and a frame strip per episode.
    pub pictures: bool,
    /// Show a progress bar on stderr.
    pub progress: bool,
    /// When the folder holds results of other inputs (program, suite,
    /// scenes, agent, model), discard them and rerun instead of refusing.
    pub rerun_stale: bool,
}

/// What a run folder was made with: everything its results depend on. A
/// rerun into the same folder must match it (docs/evaluation.md "Resuming").
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunManifest {
    /// Suite name.
    pub suite: String,
    /// Agent and settings.
    pub agent: AgentSpec,
    /// Episode settings (executor, camera, simulator).
    pub settings: EpisodeSettings,
    /// Scene names in suite order.
    pub scenes: Vec<String>,
    /// Every run of the whole suite, in order.
    pub suite_runs: Vec<(String, String, u64)>,
    /// The shard this folder holds.
    pub shard: Shard,
    /// The program: version and a hash of the executable (a rebuild with
    /// other code is another program).
    #[serde(default)]
    pub program: String,
    /// Content hash of the suite file.
    #[serde(default)]
    pub suite_hash: String,
    /// Content hash of each scene file, in suite order: `(scene, hash)`.
    #[serde(default)]
    pub scene_hashes: Vec<(String, String)>,
    /// Content hash of the `wm` agent's model (weights, trainer.json, stop.json).
    #[serde(default)]
    pub model_hash: Option<String>,
}

/// A 64-bit FNV-1a hash of byte slices, in hex (identity, not security).
pub fn content_hash<'a>(parts: impl IntoIterator<Item = &'a [u8]>) -> String {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for part in parts {
        for b in part {
            h ^= *b as u64;
            h = h.wrapping_mul(0x0100_0000_01b3);
        }
        h = (h ^ 0xff).wrapping_mul(0x0100_0000_01b3);
    }
    format!("{h:016x}")
}

fn file_hash(path: &Path) -> anyhow::Result<String> {
    let bytes = std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))?;
    Ok(content_hash([bytes.as_slice()]))
}

/// This program: its version and a hash of its executable (computed once).
pub fn program_identity() -> String {
    static ID: std::sync::OnceLock<String> = std::sync::OnceLock::new();
    ID.get_or_init(|| {
        let exe = std::env::current_exe()
            .ok()
            .and_then(|p| std::fs::read(p).ok())
            .map_or_else(|| "unknown".to_string(), |b| content_hash([b.as_slice()]));
        format!("wmnav {} (executable {exe})", env!("CARGO_PKG_VERSION"))
    })
    .clone()
}

/// The content hash of a `wm` agent's model folder, if the spec names one.
fn model_hash(agent: &AgentSpec) -> anyhow::Result<Option<String>> {
    let Some(model) = agent.settings.get("model").and_then(|v| v.as_str()) else {
        return Ok(None);
    };
    let Some(dir) = wmnav_planner::latent_planner::model_dir(Path::new(model)) else {
        return Ok(None);
    };
    let mut parts = Vec::new();
    for f in ["trainer.json", "weights.safetensors", "stop.json"] {
        let p = dir.join(f);
        if p.exists() {
            parts.push(std::fs::read(&p).with_context(|| format!("cannot read {}", p.display()))?);
        }
    }
    Ok(Some(content_hash(parts.iter().map(Vec::as_slice))))
}

impl RunManifest {
    /// The manifest of a suite run, with the hashes of its inputs.
    pub fn new(suite: &Suite, agent: &AgentSpec, shard: Shard) -> anyhow::Result<Self> {
        let base = suite.path.parent().unwrap_or(Path::new("."));
        Ok(RunManifest {
            suite: suite.file.name.clone(),
            agent: agent.clone(),
            settings: EpisodeSettings {
                executor: suite.file.executor,
                ..EpisodeSettings::default()
            },
            scenes: suite.scenes.iter().map(|s| s.name.clone()).collect(),
            suite_runs: suite
                .runs
                .iter()
                .map(|r| (r.scene.clone(), r.episode.clone(), r.seed))
                .collect(),
            shard,
            program: program_identity(),
            suite_hash: file_hash(&suite.path)?,
            scene_hashes: suite
                .file
                .scenes
                .iter()
                .zip(&suite.scenes)
                .map(|(e, s)| Ok((s.name.clone(), file_hash(&base.join(&e.file))?)))
                .collect::<anyhow::Result<_>>()?,
            model_hash: model_hash(agent)?,
        })
    }

    /// What differs from `other`, for people ("the program", "scene office", ...).
    pub fn differences(&self, other: &RunManifest) -> Vec<String> {
        let mut d = Vec::new();
        if self.suite != other.suite {
            d.push(format!("the suite ({:?} vs {:?})", self.suite, other.suite));
        }
        if self.agent != other.agent {
            d.push(format!(
                "the agent or its settings ({:?} vs {:?})",
                self.agent.name, other.agent.name
            ));
        }
        if self.settings != other.settings {
            d.push("the episode settings (executor, camera, simulator)".into());
        }
        if self.shard != other.shard {
            d.push(format!("the shard ({} vs {})", self.shard, other.shard));
        }
        if self.scenes != other.scenes || self.suite_runs != other.suite_runs {
            d.push("the suite's scenes or episodes".into());
        }
        if self.program != other.program {
            d.push(format!(
                "the program ({} vs {})",
                self.program, other.program
            ));
        }
        if self.suite_hash != other.suite_hash {
            d.push("the suite file's contents".into());
        }
        for (a, b) in self.scene_hashes.iter().zip(&other.scene_hashes) {
            if a != b {
                d.push(format!("scene file {}", a.0));
            }
        }
        if self.model_hash != other.model_hash {
            d.push("the model (weights, trainer.json or stop.json)".into());
        }
        d
    }

    /// The runs of this manifest's shard.
    pub fn shard_runs(&self) -> Vec<(String, String, u64)> {
        self.suite_runs
            .iter()
            .enumerate()
            .filter(|(i, _)| self.shard.contains(*i))
            .map(|(_, r)| r.clone())
            .collect()
    }

    /// Reads `DIR/run.json`.
    pub fn read(dir: &Path) -> anyhow::Result<Option<Self>> {
        let p = dir.join("run.json");
        if !p.exists() {
            return Ok(None);
        }
        let text =
            std::fs::read_to_string(&p).with_context(|| format!("cannot read {}", p.display()))?;
        Ok(Some(serde_json::from_str(&text).with_context(|| {
            format!("{} is not a wmnav run manifest", p.display())
        })?))
    }
}

/// The seed of one run, derived from the suite seed and the episode's identity
/// so that it does not depend on sharding, ordering or workers.
pub fn run_seed(scene: &str, episode: &str, seed: u64) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325 ^ seed.wrapping_mul(0x9e37_79b9_7f4a_7c15);
    for b in scene.bytes().chain([0u8]).chain(episode.bytes()) {
        h ^= b as u64;
        h = h.wrapping_mul(0x100_0000_01b3);
    }
    h
}

/// The picture folder of a run.
pub fn picture_dir(out: &Path, scene: &str, episode: &str, seed: u64) -> PathBuf {
    out.join("episodes")
        .join(scene)
        .join(format!("{episode}-s{seed}"))
}

/// Per-worker state: a renderer and the scene it holds.
struct Worker {
    renderer: Renderer,
    scene: Option<usize>,
    grid: Option<OccupancyGrid>,
    map: Option<TopDownMap>,
}

impl Worker {
    fn prepare(&mut self, suite: &Suite, index: usize, pictures: bool) -> anyhow::Result<()> {
        if self.scene != Some(index) {
            let scene = &suite.scenes[index];
            self.renderer.upload_scene(scene);
            self.grid = Some(OccupancyGrid::build(scene, &Default::default()));
            self.map = if pictures {
                Some(self.renderer.render_map(MAP_PPM)?)
            } else {
                None
            };
            self.scene = Some(index);
        }
        Ok(())
    }
}

fn write_pictures(
    out: &Path,
    base: &TopDownMap,
    suite: &Suite,
    key: &RunKey,
    run: &EpisodeRun,
) -> anyhow::Result<()> {
    let scene = &suite.scenes[key.scene_index];
    let episode = scene
        .episode(&key.episode)
        .expect("run keys name existing episodes");
    for name in [&key.scene, &key.episode] {
        if let Some(why) = wmnav_scenes::name_problem(name) {
            anyhow::bail!(
                "cannot write pictures under {}: the name {why}",
                out.display()
            );
        }
    }
    let dir = picture_dir(out, &key.scene, &key.episode, key.seed);
    write_map_and_frames(&dir, base, episode, run)
}

/// The map (start, goal, trajectory, collisions on the top-down view) and
/// the frame strip (start, goal image, final view) of an episode, as
/// `map.png` and `frames.png` in `dir` (created).
pub fn write_map_and_frames(
    dir: &Path,
    base: &TopDownMap,
    episode: &Episode,
    run: &EpisodeRun,
) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    episode_map(base, episode, run)
        .image
        .save_png(&dir.join("map.png"))?;
    if let (Some(first), Some(last)) = (run.frames.first(), run.frames.last()) {
        frame_strip(first, &run.goal_image, last, 192).save_png(&dir.join("frames.png"))?;
    }
    Ok(())
}

/// Everything `wmnav episode` writes for one episode into `dir`: the map and
/// frame strip, the goal image (`goal.png`), an animation (`episode.gif`),
/// the per-step log (`steps.jsonl`) and the result (`result.json`).
pub fn write_episode_folder(
    dir: &Path,
    base: &TopDownMap,
    episode: &Episode,
    run: &EpisodeRun,
) -> anyhow::Result<()> {
    write_map_and_frames(dir, base, episode, run)?;
    run.goal_image.save_png(&dir.join("goal.png"))?;
    crate::report::pictures::write_gif(&dir.join("episode.gif"), base, episode, run, 192)
        .context("cannot write episode.gif")?;
    let mut log = String::new();
    for s in &run.steps {
        log.push_str(&serde_json::to_string(s)?);
        log.push('\n');
    }
    let p = dir.join("steps.jsonl");
    std::fs::write(&p, log).with_context(|| format!("cannot write {}", p.display()))?;
    let p = dir.join("result.json");
    std::fs::write(&p, serde_json::to_string_pretty(&run.result)?)
        .with_context(|| format!("cannot write {}", p.display()))
}

/// Builds a fresh agent for each episode.
pub type AgentFactory<'a> = dyn Fn() -> anyhow::Result<Box<dyn Agent>> + Sync + 'a;

/// Builds the user measures of each episode (`episode::Measure`).
pub type MeasureFactory<'a> = dyn Fn() -> Vec<Box<dyn crate::episode::Measure>> + Sync + 'a;

/// The default lockstep batch (`--batch`): eight episodes per step, about
/// where batched rendering and planning stop gaining (docs/benchmarks.md).
pub const DEFAULT_BATCH: usize = 8;

/// The renderer of evaluation workers: one layer per view, so a view is the
/// same bits alone or in a lockstep batch ([`RendererConfig::batch_invariant`]).
pub fn eval_renderer_config() -> RendererConfig {
    RendererConfig::batch_invariant()
}

/// Work units: runs of one scene, in suite order; a scene's runs are split
/// when there are fewer scenes than workers.
fn work_units(todo: &[RunKey], jobs: usize) -> Vec<Vec<RunKey>> {
    let mut groups: Vec<Vec<RunKey>> = Vec::new();
    for k in todo {
        match groups.last_mut() {
            Some(g) if g[0].scene_index == k.scene_index => g.push(k.clone()),
            _ => groups.push(vec![k.clone()]),
        }
    }
    let parts = jobs.div_ceil(groups.len().max(1)).max(1);
    groups
        .into_iter()
        .flat_map(|g| {
            let size = g.len().div_ceil(parts).max(1);
            g.chunks(size).map(<[RunKey]>::to_vec).collect::<Vec<_>>()
        })
        .collect()
}

/// Runs one unit (runs of one scene) in lockstep on a worker, writes each
/// finished run's pictures, and hands it to `done`.
fn run_unit(
    worker: &mut Worker,
    suite: &Suite,
    make: &AgentFactory<'_>,
    measures: &MeasureFactory<'_>,
    unit: &[RunKey],
    opts: &EvalOptions,
    done: &mut dyn FnMut(EpisodeRun) -> anyhow::Result<()>,
) -> anyhow::Result<()> {
    let Some(first) = unit.first() else {
        return Ok(());
    };
    worker.prepare(suite, first.scene_index, opts.pictures)?;
    let scene = &suite.scenes[first.scene_index];
    let settings = EpisodeSettings {
        executor: suite.file.executor,
        ..EpisodeSettings::default()
    };
    let lanes = unit
        .iter()
        .map(|key| {
            Ok(LockstepLane {
                episode: scene
                    .episode(&key.episode)
                    .expect("run keys name existing episodes"),
                agent: make()?,
                measures: measures(),
                seed: run_seed(&key.scene, &key.episode, key.seed),
            })
        })
        .collect::<anyhow::Result<Vec<_>>>()?;
    let grid = worker.grid.as_ref().expect("prepared");
    let map = worker.map.as_ref();
    run_lockstep(
        scene,
        grid,
        lanes,
        &mut worker.renderer,
        &settings,
        opts.pictures,
        opts.batch,
        |i, mut run: EpisodeRun| -> anyhow::Result<()> {
            // Results are keyed by the suite seed, not the derived per-run seed.
            run.result.seed = unit[i].seed;
            if let Some(map) = map {
                write_pictures(&opts.out, map, suite, &unit[i], &run)?;
            }
            done(run)
        },
    )
}

/// What an evaluation gives: every result of the shard, in suite order, and
/// the report written from them (`report.json`, `report.md`).
#[derive(Clone, Debug)]
pub struct Evaluation {
    /// Results in the suite's order.
    pub results: Vec<EpisodeResult>,
    /// Their report.
    pub report: Report,
}

/// Runs (or resumes) a suite shard into `opts.out` with a built-in agent
/// named by `opts.agent`; returns all results of the shard and their report.
pub fn evaluate(suite: &Suite, opts: &EvalOptions) -> anyhow::Result<Evaluation> {
    make_agent(&opts.agent).map_err(|e| crate::input_error::InputError(e.to_string()))?;
    evaluate_with(suite, opts, &|| Ok(make_agent(&opts.agent)?))
}

/// Runs (or resumes) a suite shard with agents from `make` (one per episode):
/// how a user's own agent is evaluated. `opts.agent` names it in the run manifest.
pub fn evaluate_with(
    suite: &Suite,
    opts: &EvalOptions,
    make: &AgentFactory<'_>,
) -> anyhow::Result<Evaluation> {
    evaluate_measured(suite, opts, make, &Vec::new)
}

/// [`evaluate_with`], each episode also running the measures `measures`
/// builds: their values land in each result's `measures` map (results.jsonl).
/// Results resumed from an earlier run keep the measures they were run with.
pub fn evaluate_measured(
    suite: &Suite,
    opts: &EvalOptions,
    make: &AgentFactory<'_>,
    measures: &MeasureFactory<'_>,
) -> anyhow::Result<Evaluation> {
    std::fs::create_dir_all(&opts.out)
        .with_context(|| format!("cannot create {}", opts.out.display()))?;
    let manifest = RunManifest::new(suite, &opts.agent, opts.shard)?;
    let results_path = opts.out.join("results.jsonl");
    prepare_run_folder(opts, &manifest)?;
    let mut results = results_file::recover(&results_path)?;
    let (total, todo) = pending_runs(suite, opts, &manifest, &results)?;
    let bar = progress_bar(opts.progress, total as u64, results.len() as u64);
    let failure = run_workers(suite, opts, make, measures, &todo, &bar, &mut results)?;
    bar.finish_and_clear();
    if let Some(e) = failure {
        return Err(e.context(format!(
            "the run stopped; finished episodes are kept in {}",
            results_path.display()
        )));
    }
    let order: Vec<(String, String, u64)> = manifest.suite_runs.clone();
    results.sort_by_key(|r| order.iter().position(|k| *k == r.key()));
    let report = write_reports(&opts.out, &manifest, &results, opts.pictures)?;
    Ok(Evaluation { results, report })
}

/// Writes the run manifest into a new folder; in a folder of the same
/// inputs it does nothing (the run resumes); a folder of other inputs is
/// refused, or with `rerun_stale` emptied of its results and pictures.
fn prepare_run_folder(opts: &EvalOptions, manifest: &RunManifest) -> anyhow::Result<()> {
    let results_path = opts.out.join("results.jsonl");
    let write_manifest = || -> anyhow::Result<()> {
        let p = opts.out.join("run.json");
        std::fs::write(&p, serde_json::to_string_pretty(manifest)?)
            .with_context(|| format!("cannot write {}", p.display()))
    };
    match RunManifest::read(&opts.out)? {
        Some(old) if old != *manifest => {
            if !opts.rerun_stale {
                return Err(crate::input_error::InputError(format!(
                    "{} holds results of other inputs: {} changed; pass --rerun-stale to discard them and rerun, or choose another --out",
                    opts.out.display(),
                    old.differences(manifest).join(", ")
                ))
                .into());
            }
            // Stale: the old results go, the run starts over.
            if results_path.exists() {
                std::fs::remove_file(&results_path)
                    .with_context(|| format!("cannot remove {}", results_path.display()))?;
            }
            let pictures = opts.out.join("episodes");
            if pictures.exists() {
                std::fs::remove_dir_all(&pictures)
                    .with_context(|| format!("cannot remove {}", pictures.display()))?;
            }
            write_manifest()
        }
        Some(_) => Ok(()),
        None => write_manifest(),
    }
}

/// The shard's run count and the runs not yet in `results` (whose runs
/// must all belong to the shard).
fn pending_runs(
    suite: &Suite,
    opts: &EvalOptions,
    manifest: &RunManifest,
    results: &[EpisodeResult],
) -> anyhow::Result<(usize, Vec<RunKey>)> {
    let wanted: BTreeSet<(String, String, u64)> = manifest.shard_runs().into_iter().collect();
    if let Some(r) = results.iter().find(|r| !wanted.contains(&r.key())) {
        anyhow::bail!(
            "{}: episode {}/{} seed {} is not part of this suite shard",
            opts.out.join("results.jsonl").display(),
            r.scene,
            r.episode,
            r.seed
        );
    }
    let done: BTreeSet<(String, String, u64)> = results.iter().map(|r| r.key()).collect();
    let todo: Vec<RunKey> = suite
        .runs
        .iter()
        .enumerate()
        .filter(|(i, r)| {
            opts.shard.contains(*i) && !done.contains(&(r.scene.clone(), r.episode.clone(), r.seed))
        })
        .map(|(_, r)| r.clone())
        .collect();
    Ok((wanted.len(), todo))
}

/// Runs `todo` on `opts.jobs` workers (each with its own renderer), appending
/// each result to results.jsonl and `results` as it ends. Returns the first
/// failure (the others stop after their current episode), or None.
fn run_workers(
    suite: &Suite,
    opts: &EvalOptions,
    make: &AgentFactory<'_>,
    measures: &MeasureFactory<'_>,
    todo: &[RunKey],
    bar: &crate::progress::Task,
    results: &mut Vec<EpisodeResult>,
) -> anyhow::Result<Option<anyhow::Error>> {
    let next = AtomicUsize::new(0);
    let stop = AtomicBool::new(false);
    let (tx, rx) = mpsc::channel::<anyhow::Result<EpisodeResult>>();
    let units = Arc::new(work_units(todo, opts.jobs.max(1)));
    let mut writer = results_file::Appender::open(&opts.out.join("results.jsonl"))?;
    let mut failure = None;
    std::thread::scope(|scope| {
        for _ in 0..opts.jobs.max(1).min(units.len().max(1)) {
            let tx = tx.clone();
            let (units, next, stop) = (Arc::clone(&units), &next, &stop);
            scope.spawn(move || {
                let mut worker = match Renderer::new(eval_renderer_config()) {
                    Ok(renderer) => Worker {
                        renderer,
                        scene: None,
                        grid: None,
                        map: None,
                    },
                    Err(e) => {
                        let _ = tx.send(Err(e.into()));
                        return;
                    }
                };
                while !stop.load(Ordering::Relaxed) {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    let Some(unit) = units.get(i) else { break };
                    let mut send = |run: EpisodeRun| -> anyhow::Result<()> {
                        tx.send(Ok(run.result))
                            .map_err(|_| anyhow::anyhow!("the evaluation stopped"))?;
                        if stop.load(Ordering::Relaxed) {
                            anyhow::bail!("the evaluation stopped");
                        }
                        Ok(())
                    };
                    if let Err(e) =
                        run_unit(&mut worker, suite, make, measures, unit, opts, &mut send)
                    {
                        let _ = tx.send(Err(e));
                        break;
                    }
                }
            });
        }
        drop(tx);
        for msg in rx {
            match msg {
                Ok(r) => {
                    if let Err(e) = writer.append(&r) {
                        failure.get_or_insert(e);
                        stop.store(true, Ordering::Relaxed);
                    }
                    bar.inc(1);
                    bar.set_message(format!(
                        "{} {}: {}",
                        r.scene,
                        r.episode,
                        r.end_reason.as_str()
                    ));
                    results.push(r);
                }
                Err(e) => {
                    if !stop.load(Ordering::Relaxed) {
                        failure.get_or_insert(e);
                    }
                    stop.store(true, Ordering::Relaxed);
                }
            }
        }
    });
    Ok(failure)
}

/// Writes `report.json`, `report.md` and `success_rate.svg`.
pub fn write_reports(
    out: &Path,
    manifest: &RunManifest,
    results: &[EpisodeResult],
    pictures: bool,
) -> anyhow::Result<Report> {
    let report = Report::build(
        &manifest.suite,
        &manifest.shard.to_string(),
        manifest.settings.executor.as_str(),
        &manifest.scenes,
        results,
    );
    std::fs::write(
        out.join("report.json"),
        serde_json::to_string_pretty(&report)?,
    )?;
    std::fs::write(out.join("report.md"), report.to_markdown(results, pictures))?;
    std::fs::write(out.join("success_rate.svg"), success_chart_svg(&report))?;
    Ok(report)
}

fn progress_bar(show: bool, total: u64, done: u64) -> crate::progress::Task {
    let task = crate::progress::task(total, "episodes", show);
    task.set_position(done);
    task
}
