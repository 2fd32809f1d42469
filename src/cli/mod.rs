//! Flag definitions and dispatch of every `wmnav` subcommand.

mod bench_cmd;
mod curve_cmd;
mod encode_cmd;
mod error_cmd;
mod eval_cmd;
mod input_error;
mod offline_cmd;
mod offline_compare_cmd;
mod pretrain_cmd;
pub mod progress_bars;
mod reach_cmd;
mod record_cmd;
mod render_cmd;
mod scene_cmd;
mod stop_cmd;
mod table_cmd;
mod train_cmd;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

pub use input_error::{is_input_error, InputError};

/// Headless closed-loop testbed for image-goal navigation with latent world models.
#[derive(Parser, Debug)]
#[command(name = "wmnav", version, about, propagate_version = true)]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Generate, check and inspect scene files.
    #[command(subcommand)]
    Scene(scene_cmd::SceneCommand),
    /// Run the shipped world model on near episodes of a library scene and write a report with pictures.
    Demo(eval_cmd::DemoArgs),
    /// Run a suite's episodes headless and score them (results.jsonl, report.md, pictures).
    Eval(eval_cmd::EvalArgs),
    /// Merge the folders of independent shards into one run.
    Merge(eval_cmd::MergeArgs),
    /// Run a suite and compare each scene's success rate with a baseline; exit 1 on a regression.
    Regress(eval_cmd::RegressArgs),
    /// Compare two finished runs of the same episodes, episode by episode (exact McNemar test per scene and overall).
    Compare(eval_cmd::CompareArgs),
    /// Run one episode and write its pictures, GIF and per-step log.
    Episode(eval_cmd::EpisodeArgs),
    /// Record a trajectory dataset (frames, poses, actions) from generated scenes or scene files.
    Record(record_cmd::RecordArgs),
    /// Encode every frame of a dataset once with a frozen encoder into the feature cache.
    Encode(encode_cmd::EncodeArgs),
    /// Train the tiny-dino encoder by DINO self-distillation on a dataset's training frames.
    PretrainEncoder(pretrain_cmd::PretrainArgs),
    /// Fine-tune a ViT (default: tiny-dino) so its planning cost follows the distance between recorded poses: the reach-vit encoder.
    TrainReachEncoder(reach_cmd::ReachArgs),
    /// Compare encoders on held-out frames: embedding vs pose distance correlations and goal retrieval.
    EncoderProbe(encode_cmd::ProbeArgs),
    /// Train a world model on a feature cache with a recipe (tf, tf+mcr, base, mcr, act, act+mcr, dinowm).
    Train(train_cmd::TrainArgs),
    /// Draw and tabulate training runs' validation curves (loss against minutes and steps, with the copy-last and shuffled-action references) from their log.jsonl.
    TrainCurve(curve_cmd::CurveArgs),
    /// Calibrate a world model's STOP threshold on recorded trajectories (writes stop.json into the model folder).
    CalibrateStop(stop_cmd::StopArgs),
    /// Fit a world model's own error against how much a plan turns and drives (error.json): the `wm` agent's `error_cost` setting.
    CalibrateError(error_cmd::ErrorArgs),
    /// Plan on recorded test windows and compare with the recorded trajectory: AOE, MAOE, ADE, MADE, cost monotonicity.
    OfflineEval(offline_cmd::OfflineArgs),
    /// Pair two offline-eval reports of the same windows, model row by model row (AOE and ADE differences with bootstrap intervals).
    OfflineCompare(offline_compare_cmd::OfflineCompareArgs),
    /// The paper's Table 1 on the testbed: offline metrics and closed-loop success for every recipe, random and oracle.
    Table1(table_cmd::TableArgs),
    /// Render a first-person view, an episode's goal image, or a top-down map to PNG.
    Render(render_cmd::RenderArgs),
    /// Measure throughput (figures go in docs/benchmarks.md).
    #[command(subcommand)]
    Bench(bench_cmd::BenchCommand),
}

/// Runs one parsed command line.
pub fn run(cli: Cli) -> anyhow::Result<ExitCode> {
    match cli.command {
        Command::Scene(c) => scene_cmd::run(c),
        Command::Bench(c) => bench_cmd::run(c),
        Command::Render(a) => render_cmd::run(a),
        Command::Eval(a) => eval_cmd::eval(a),
        Command::Demo(a) => eval_cmd::demo(a),
        Command::Record(a) => record_cmd::run(a),
        Command::Train(a) => train_cmd::run(a),
        Command::TrainCurve(a) => curve_cmd::run(a),
        Command::Encode(a) => encode_cmd::encode(a),
        Command::EncoderProbe(a) => encode_cmd::encoder_probe(a),
        Command::PretrainEncoder(a) => pretrain_cmd::run(a),
        Command::TrainReachEncoder(a) => reach_cmd::run(a),
        Command::Merge(a) => eval_cmd::merge_cmd(a),
        Command::Regress(a) => eval_cmd::regress(a),
        Command::Compare(a) => eval_cmd::compare_runs(a),
        Command::Episode(a) => eval_cmd::episode(a),
        Command::OfflineEval(a) => offline_cmd::run(a),
        Command::OfflineCompare(a) => offline_compare_cmd::run(a),
        Command::CalibrateStop(a) => stop_cmd::run(a),
        Command::CalibrateError(a) => error_cmd::run(a),
        Command::Table1(a) => table_cmd::run(a),
    }
}
