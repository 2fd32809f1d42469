//! `wmnav encode` and `wmnav encoder-probe`.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Args;
use wmnav::features::{cache_dir, encode_dataset, encode_poses, pooled, read_features};
use wmnav::probe::{probe, ProbeFrame, ProbeRow};
use wmnav::record::{Dataset, Split};
use wmnav_planner::encoder::load_encoder;

use super::InputError;

#[derive(Args, Debug)]
pub struct EncodeArgs {
    /// Encoder: pixels, random-vit, tiny-dino, tiny-dino-head (tiny-dino under
    /// the learned cost head of models/tiny-dino-head), tiny-dino-head-4x4
    /// (under models/tiny-dino-head-4x4's, on 4 x 4 cells), reach-vit or
    /// dinov2-vits14; or the privileged `pose` (features of the recorded true
    /// poses, for diagnosis).
    #[arg(long)]
    encoder: String,
    /// Dataset folder written by `wmnav record`.
    #[arg(long)]
    data: PathBuf,
    /// Weights of tiny-dino, reach-vit or dinov2-vits14 (safetensors, Meta's
    /// layout); for tiny-dino-head and tiny-dino-head-4x4, the head file.
    #[arg(long)]
    weights: Option<PathBuf>,
    /// Frames per forward pass.
    #[arg(long, default_value_t = 32)]
    batch: usize,
}

#[derive(Args, Debug)]
pub struct ProbeArgs {
    /// Dataset folder.
    #[arg(long)]
    data: PathBuf,
    /// Encoders to compare (each needs `wmnav encode` first).
    #[arg(long, num_args = 1.., default_values_t = vec!["pixels".to_string()])]
    encoder: Vec<String>,
    /// Held-out split.
    #[arg(long, default_value = "test")]
    split: Split,
    /// Frame pairs for the correlations.
    #[arg(long, default_value_t = 4000)]
    pairs: usize,
    /// Retrieval queries (every held-out frame once when at least their number).
    #[arg(long, default_value_t = 500)]
    queries: usize,
    /// Seed of the sampling.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Print JSON.
    #[arg(long)]
    json: bool,
}

pub fn encode(a: EncodeArgs) -> anyhow::Result<ExitCode> {
    let ds = Dataset::open(&a.data)?;
    if a.encoder == "pose" {
        let s = encode_poses(&ds, true)?;
        println!(
            "wrote privileged pose features of {} trajectories ({} already cached, {} rewritten as another layout made them), {} frames in {:.1} s into {}",
            s.written,
            s.skipped,
            s.replaced,
            s.frames,
            s.seconds,
            cache_dir(&a.data, "pose").display()
        );
        return Ok(ExitCode::SUCCESS);
    }
    let enc = load_encoder(&a.encoder, a.weights.as_deref(), &candle_core::Device::Cpu)
        .map_err(|e| InputError(e.to_string()))?;
    let s = encode_dataset(&ds, enc.as_ref(), a.batch, true)?;
    println!(
        "encoded {} trajectories ({} already cached, {} re-encoded as other weights made them), {} frames in {:.1} s ({:.0} frames/s) into {}",
        s.written,
        s.skipped,
        s.replaced,
        s.frames,
        s.seconds,
        s.frames as f64 / s.seconds.max(1e-9),
        cache_dir(&a.data, &enc.name()).display()
    );
    Ok(ExitCode::SUCCESS)
}

pub fn encoder_probe(a: ProbeArgs) -> anyhow::Result<ExitCode> {
    let ds = Dataset::open(&a.data)?;
    let m = ds.manifest(a.split)?;
    if m.trajectories.is_empty() {
        return Err(InputError(format!(
            "the {} split of {} is empty: record more scenes",
            a.split.as_str(),
            a.data.display()
        ))
        .into());
    }
    let mut rows: Vec<ProbeRow> = Vec::new();
    for name in &a.encoder {
        let dir = cache_dir(&a.data, name);
        let mut frames = Vec::new();
        for (ti, t) in m.trajectories.iter().enumerate() {
            let shard = dir.join(&t.file);
            if !shard.exists() {
                return Err(InputError(format!(
                    "{}: no cached features; run `wmnav encode --encoder {name} --data {}`",
                    shard.display(),
                    a.data.display()
                ))
                .into());
            }
            let (fm, values) = read_features(&shard)?;
            let traj = ds.load(t)?;
            let scene = m.scenes.iter().position(|s| *s == t.scene).unwrap_or(0);
            for (step, e) in pooled(&values, fm.frames, fm.grid.0 * fm.grid.1, fm.dim)
                .into_iter()
                .enumerate()
            {
                frames.push(ProbeFrame {
                    scene,
                    trajectory: ti,
                    step,
                    pose: traj.poses[step],
                    embedding: e,
                });
            }
        }
        rows.push(probe(name, &frames, a.pairs, a.queries, a.seed));
    }
    if a.json {
        println!("{}", serde_json::to_string_pretty(&rows)?);
        return Ok(ExitCode::SUCCESS);
    }
    println!(
        "{:<16} {:>7} {:>18} {:>17} {:>8} {:>10} {:>9} {:>28}",
        "encoder",
        "pairs",
        "spearman position",
        "spearman heading",
        "queries",
        "retrieval",
        "possible",
        "goal-cost monotonicity [CI]"
    );
    for r in &rows {
        println!(
            "{:<16} {:>7} {:>18.3} {:>17.3} {:>8} {:>9.1}% {:>8.1}% {:>12.3} [{:.3}, {:.3}] n={}",
            r.encoder,
            r.pairs,
            r.spearman_position,
            r.spearman_heading,
            r.queries,
            100.0 * r.retrieval_accuracy,
            100.0 * r.retrieval_possible,
            r.goal_cost_monotonicity,
            r.goal_cost_monotonicity_ci.0,
            r.goal_cost_monotonicity_ci.1,
            r.goal_cost_windows
        );
    }
    Ok(ExitCode::SUCCESS)
}
