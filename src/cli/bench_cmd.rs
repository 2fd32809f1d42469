//! `wmnav bench ...`.

use std::process::ExitCode;

use clap::{Args, Subcommand};
use wmnav::bench::data_bench::{self, DataBenchReport};
use wmnav::bench::episode_bench::{self, EpisodeBenchConfig};
use wmnav::bench::render_bench::{self, RenderBenchConfig};
use wmnav::bench::sim_bench::{self, SimBenchConfig};
use wmnav::machine::MachineInfo;

#[derive(Subcommand, Debug)]
pub enum BenchCommand {
    /// Physics steps per second and occupancy + shortest-path time.
    Sim(SimArgs),
    /// Frames per second of batched views at 96x96 and 224x224, indoor and outdoor.
    Render(RenderArgs),
    /// Closed-loop steps/s and episodes/min of the oracle with 1 and 2 workers, split into render / physics / agent time.
    Episode(EpisodeArgs),
    /// Recording frames/s and disk bytes per frame at 96x96 and 224x224.
    Record(JsonArg),
    /// Encoding images/s per encoder at 96x96 and 224x224.
    Encode(JsonArg),
    /// Training samples/s per preset, recipe and phase, and peak memory.
    Train(TrainBenchArgs),
    /// Latency of one CEM replanning step at the paper's budget per preset and grid, FLOPs and GFLOP/s.
    Plan(PlanBenchArgs),
}

#[derive(Args, Debug)]
pub struct PlanBenchArgs {
    /// Print the figures as JSON.
    #[arg(long)]
    json: bool,
    /// Timed plans per configuration (after one warm-up).
    #[arg(long, default_value_t = 5)]
    plans: usize,
    /// Also measure the paper preset (dim 384, depth 6, 12 heads).
    #[arg(long)]
    paper: bool,
}

#[derive(Args, Debug)]
pub struct TrainBenchArgs {
    /// Print the figures as JSON.
    #[arg(long)]
    json: bool,
    /// Timed steps per phase.
    #[arg(long, default_value_t = 3)]
    steps: usize,
    /// Also measure the paper preset (slow on a CPU).
    #[arg(long)]
    paper: bool,
}

#[derive(Args, Debug)]
pub struct JsonArg {
    /// Print the figures as JSON.
    #[arg(long)]
    json: bool,
}

#[derive(Args, Debug)]
pub struct EpisodeArgs {
    /// Print the figures as JSON.
    #[arg(long)]
    json: bool,
    /// Suite to run.
    #[arg(long, default_value = "scenes/suites/default.toml")]
    suite: std::path::PathBuf,
    /// Agent instead of the suite's (e.g. `wm` with --model).
    #[arg(long)]
    agent: Option<String>,
    /// World model for `--agent wm`.
    #[arg(long)]
    model: Option<std::path::PathBuf>,
    /// Lockstep batch sizes to measure (repeatable; default 1 and 8).
    #[arg(long = "batch")]
    batch: Vec<usize>,
    /// Worker counts to measure (repeatable; default 1 and 2, or 1 for `wm`).
    #[arg(long = "jobs")]
    jobs: Vec<usize>,
    /// Also time agents that do not read frames (oracle, random) with every
    /// view rendered anyway.
    #[arg(long)]
    with_frames: bool,
    /// Only this shard of the suite, e.g. 1/6 (a quicker world-model run).
    #[arg(long, default_value = "1/1")]
    shard: wmnav::suite::Shard,
    /// Timed runs per configuration (the median is reported).
    #[arg(long, default_value_t = 3)]
    repeats: usize,
}

#[derive(Args, Debug)]
pub struct RenderArgs {
    /// Print the figures as JSON.
    #[arg(long)]
    json: bool,
    /// Seed of the generated scenes and poses.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Views per timed run.
    #[arg(long, default_value_t = 1024)]
    frames: usize,
    /// Views per submission.
    #[arg(long, default_value_t = 64)]
    batch: u32,
    /// Timed runs (the median is reported).
    #[arg(long, default_value_t = 5)]
    repeats: usize,
}

#[derive(Args, Debug)]
pub struct SimArgs {
    /// Print the figures as JSON.
    #[arg(long)]
    json: bool,
    /// Seed of the generated scenes.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Planner steps per timed run.
    #[arg(long, default_value_t = 400)]
    steps: usize,
    /// Timed runs (the median is reported).
    #[arg(long, default_value_t = 5)]
    repeats: usize,
}

pub fn run(cmd: BenchCommand) -> anyhow::Result<ExitCode> {
    match cmd {
        BenchCommand::Sim(a) => {
            if a.steps == 0 || a.repeats == 0 {
                return Err(
                    super::InputError("--steps and --repeats must be at least 1".into()).into(),
                );
            }
            let report = sim_bench::run(&SimBenchConfig {
                seed: a.seed,
                steps: a.steps,
                repeats: a.repeats,
            })?;
            if a.json {
                println!("{}", serde_json::to_string_pretty(&report)?);
            } else {
                println!("{report}");
            }
        }
        BenchCommand::Record(a) => {
            let report = DataBenchReport {
                machine: MachineInfo::detect(),
                record: data_bench::bench_record(&[96, 224])?,
                encode: Vec::new(),
                dinov2_weights: String::new(),
            };
            print_report(&report, a.json)?;
        }
        BenchCommand::Encode(a) => {
            let (encode, note) = data_bench::bench_encode(&[96, 224], 16, 3)?;
            let report = DataBenchReport {
                machine: MachineInfo::detect(),
                record: Vec::new(),
                encode,
                dinov2_weights: note,
            };
            print_report(&report, a.json)?;
        }
        BenchCommand::Train(a) => {
            if a.steps == 0 {
                return Err(super::InputError("--steps must be at least 1".into()).into());
            }
            let report = wmnav::bench::train_bench::run(a.steps, a.paper)?;
            print_report(&report, a.json)?;
        }
        BenchCommand::Plan(a) => {
            if a.plans == 0 {
                return Err(super::InputError("--plans must be at least 1".into()).into());
            }
            let report = wmnav::bench::plan_bench::run(a.plans, a.paper)?;
            print_report(&report, a.json)?;
        }
        BenchCommand::Episode(a) => {
            if a.repeats == 0 || a.batch.contains(&0) || a.jobs.contains(&0) {
                return Err(super::InputError(
                    "--repeats, --batch and --jobs must be at least 1".into(),
                )
                .into());
            }
            let wm = a.agent.as_deref() == Some("wm");
            let cfg = EpisodeBenchConfig {
                suite: a.suite,
                agent: a.agent.map(|n| {
                    super::eval_cmd::with_model(
                        wmnav::agent::AgentSpec::named(&n),
                        a.model.as_deref(),
                    )
                }),
                jobs: if a.jobs.is_empty() {
                    if wm {
                        vec![1]
                    } else {
                        vec![1, 2]
                    }
                } else {
                    a.jobs
                },
                batches: if a.batch.is_empty() {
                    vec![1, 8]
                } else {
                    a.batch
                },
                shard: a.shard,
                with_frames: a.with_frames,
                repeats: a.repeats,
            };
            let report = episode_bench::run(&cfg)?;
            if a.json {
                println!("{}", serde_json::to_string_pretty(&report)?);
            } else {
                println!("{report}");
            }
        }
        BenchCommand::Render(a) => {
            if a.frames == 0 || a.repeats == 0 || a.batch == 0 {
                return Err(super::InputError(
                    "--frames, --batch and --repeats must be at least 1".into(),
                )
                .into());
            }
            let cfg = RenderBenchConfig {
                seed: a.seed,
                frames: a.frames,
                batch: a.batch,
                repeats: a.repeats,
                ..Default::default()
            };
            let report = render_bench::run(&cfg)?;
            if a.json {
                println!("{}", serde_json::to_string_pretty(&report)?);
            } else {
                println!("{report}");
            }
        }
    }
    Ok(ExitCode::SUCCESS)
}

fn print_report<T: serde::Serialize + std::fmt::Display>(
    report: &T,
    json: bool,
) -> anyhow::Result<()> {
    if json {
        println!("{}", serde_json::to_string_pretty(report)?);
    } else {
        println!("{report}");
    }
    Ok(())
}
