//! `wmnav bench episode`: closed-loop throughput of an agent (the suite's,
//! the oracle on the default suite, or `wm` with a model) per worker count
//! and lockstep batch size, and where the time goes (render, physics +
//! executor, agent).

use std::path::PathBuf;
use std::time::Instant;

use serde::Serialize;

use super::stats::median;
use crate::eval::{evaluate, EvalOptions};
use crate::machine::MachineInfo;
use crate::suite::{Shard, Suite};

/// Settings.
#[derive(Clone, Debug)]
pub struct EpisodeBenchConfig {
    /// Suite to run.
    pub suite: PathBuf,
    /// Agent instead of the suite's.
    pub agent: Option<crate::agent::AgentSpec>,
    /// Worker counts to measure.
    pub jobs: Vec<usize>,
    /// Lockstep batch sizes to measure.
    pub batches: Vec<usize>,
    /// Which shard of the suite.
    pub shard: Shard,
    /// Also measure agents that do not read frames with every view rendered
    /// anyway (the loop as an image agent sees it).
    pub with_frames: bool,
    /// Timed runs per worker count (median reported).
    pub repeats: usize,
}

/// One worker count.
#[derive(Clone, Debug, Serialize)]
pub struct EpisodeBenchRow {
    /// Workers.
    pub jobs: usize,
    /// Episodes per lockstep batch.
    pub batch: usize,
    /// Whether every view was rendered (`rendered`) or skipped because the
    /// agent does not read frames (`skipped`).
    pub frames: String,
    /// Episodes run.
    pub episodes: usize,
    /// Steps run.
    pub steps: u64,
    /// Median wall time of the suite, s.
    pub wall_s: f64,
    /// Closed-loop steps per second of wall time.
    pub steps_per_s: f64,
    /// Episodes per minute of wall time.
    pub episodes_per_min: f64,
    /// Share of episode time spent rendering.
    pub render_share: f64,
    /// Share spent in physics and the executor.
    pub physics_share: f64,
    /// Share spent in the agent.
    pub agent_share: f64,
}

/// The figures.
#[derive(Clone, Debug, Serialize)]
pub struct EpisodeBenchReport {
    /// Where it ran.
    pub machine: MachineInfo,
    /// Suite name.
    pub suite: String,
    /// Agent.
    pub agent: String,
    /// One row per worker count.
    pub rows: Vec<EpisodeBenchRow>,
}

/// An agent that says it reads frames, so every view is rendered.
struct Looking(Box<dyn crate::agent::Agent>);

impl crate::agent::Agent for Looking {
    fn name(&self) -> String {
        self.0.name()
    }
    fn privileged(&self) -> bool {
        self.0.privileged()
    }
    fn reset(&mut self, start: &crate::agent::EpisodeStart<'_>) {
        self.0.reset(start)
    }
    fn act(&mut self, obs: &crate::agent::Observation<'_>) -> crate::agent::Decision {
        self.0.act(obs)
    }
}

/// Runs the benchmark.
pub fn run(cfg: &EpisodeBenchConfig) -> anyhow::Result<EpisodeBenchReport> {
    let suite = Suite::load(&cfg.suite)?;
    let mut rows = Vec::new();
    let mut agent = String::new();
    let spec = cfg
        .agent
        .clone()
        .unwrap_or_else(|| suite.file.agent.clone());
    crate::agent::make_agent(&spec).map_err(|e| crate::input_error::InputError(e.to_string()))?;
    let reads = crate::agent::make_agent(&spec)
        .map_err(|e| crate::input_error::InputError(e.to_string()))?
        .reads_frames();
    let looks: &[bool] = if reads || !cfg.with_frames {
        &[false]
    } else {
        &[false, true]
    };
    let configs: Vec<(usize, usize, bool)> = cfg
        .jobs
        .iter()
        .flat_map(|&j| {
            cfg.batches
                .iter()
                .flat_map(move |&b| looks.iter().map(move |&l| (j, b, l)))
        })
        .collect();
    for (jobs, batch, force) in configs {
        let mut walls = Vec::new();
        let mut last = Vec::new();
        for rep in 0..cfg.repeats.max(1) {
            let out = std::env::temp_dir().join(format!(
                "wmnav-bench-episode-{}-{jobs}-{batch}-{rep}",
                std::process::id()
            ));
            let _ = std::fs::remove_dir_all(&out);
            let opts = EvalOptions {
                agent: spec.clone(),
                shard: cfg.shard,
                jobs,
                batch,
                out: out.clone(),
                pictures: false,
                progress: false,
                rerun_stale: false,
            };
            let t = Instant::now();
            last = if force {
                crate::eval::evaluate_with(&suite, &opts, &|| {
                    Ok(Box::new(Looking(crate::agent::make_agent(&spec)?))
                        as Box<dyn crate::agent::Agent>)
                })?
                .results
            } else {
                evaluate(&suite, &opts)?.results
            };
            walls.push(t.elapsed().as_secs_f64());
            let _ = std::fs::remove_dir_all(&out);
        }
        let wall = median(walls);
        let steps: u64 = last.iter().map(|r| r.steps as u64).sum();
        let (render, physics, agent_t) = last.iter().fold((0.0, 0.0, 0.0), |a, r| {
            (a.0 + r.render_s, a.1 + r.physics_s, a.2 + r.agent_s)
        });
        let total = (render + physics + agent_t).max(1e-12);
        agent = last.first().map_or_else(String::new, |r| r.agent.clone());
        rows.push(EpisodeBenchRow {
            jobs,
            batch,
            frames: if reads || force {
                "rendered"
            } else {
                "skipped"
            }
            .to_string(),
            episodes: last.len(),
            steps,
            wall_s: wall,
            steps_per_s: steps as f64 / wall,
            episodes_per_min: last.len() as f64 / wall * 60.0,
            render_share: render / total,
            physics_share: physics / total,
            agent_share: agent_t / total,
        });
    }
    Ok(EpisodeBenchReport {
        machine: MachineInfo::detect(),
        suite: suite.file.name.clone(),
        agent,
        rows,
    })
}

impl std::fmt::Display for EpisodeBenchReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(f, "machine: {}", self.machine)?;
        writeln!(f, "suite {}, agent {}", self.suite, self.agent)?;
        writeln!(
            f,
            "{:>5} {:>6} {:>9} {:>9} {:>7} {:>8} {:>9} {:>12} {:>8} {:>8} {:>8}",
            "jobs",
            "batch",
            "frames",
            "episodes",
            "steps",
            "wall s",
            "steps/s",
            "episodes/min",
            "render",
            "physics",
            "agent"
        )?;
        for r in &self.rows {
            writeln!(
                f,
                "{:>5} {:>6} {:>9} {:>9} {:>7} {:>8.2} {:>9.1} {:>12.1} {:>7.0}% {:>7.0}% {:>7.0}%",
                r.jobs,
                r.batch,
                r.frames,
                r.episodes,
                r.steps,
                r.wall_s,
                r.steps_per_s,
                r.episodes_per_min,
                100.0 * r.render_share,
                100.0 * r.physics_share,
                100.0 * r.agent_share
            )?;
        }
        Ok(())
    }
}
