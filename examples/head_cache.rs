//! Writes a feature cache in the space of a learned cost head: every frame
//! of a dataset's tiny-dino cache pooled to the cells the head reads (2 x 2
//! for `W` `[128, 512]`, 4 x 4 for `[128, 2048]`, 8 x 8 for `[128, 8192]`), concatenated and
//! projected by the head `W` that `examples/cost_head.rs` trains, stored
//! as one token of 128 under the head encoder's name (grid 1 x 1). A predictor trained on
//! this cache predicts only what the head's goal cost reads
//! (docs/table1.md "A predictor in the cost head's space").
//!
//! `cargo run --release --example head_cache -- [--encoder NAME] HEAD.safetensors DATA...`
//!
//! `--encoder` names the cache (default `tiny-dino-head`; the 4 x 4 head
//! of models/tiny-dino-head-4x4 is cached as `tiny-dino-head-4x4`).

use wmnav_learn::features::{cache_dir, read_features, write_features, FeatureMeta};
use wmnav_planner::cost_head::CostHead;
use wmnav_planner::encoder::{head_fingerprint, head_spec, HeadEncoder, HEAD_ENCODERS};

fn main() -> anyhow::Result<()> {
    let mut args: Vec<String> = std::env::args().collect();
    let mut name = HeadEncoder::NAME.to_string();
    if args.get(1).is_some_and(|a| a == "--encoder") {
        anyhow::ensure!(args.len() > 2, "--encoder needs a name");
        name = args.remove(2);
        args.remove(1);
    }
    let spec = head_spec(&name).ok_or_else(|| {
        anyhow::anyhow!(
            "--encoder {name}: not a head encoder; use one of {}",
            HEAD_ENCODERS.map(|h| h.name).join(", ")
        )
    })?;
    anyhow::ensure!(
        args.len() >= 3,
        "usage: head_cache [--encoder NAME] HEAD.safetensors DATA [DATA...]"
    );
    let file = std::path::Path::new(&args[1]);
    let bytes = std::fs::read(file)?;
    let head = CostHead::load_any(file)?;
    for data in &args[2..] {
        let src = cache_dir(std::path::Path::new(data), "tiny-dino");
        let dst = cache_dir(std::path::Path::new(data), spec.name);
        std::fs::create_dir_all(&dst)?;
        let mut shards: Vec<_> = std::fs::read_dir(&src)?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x == "safetensors"))
            .collect();
        shards.sort();
        for shard in &shards {
            let (meta, values) = read_features(shard)?;
            let per = meta.grid.0 * meta.grid.1 * meta.dim;
            let cells = spec
                .cells_of(head.input_width(), meta.dim)
                .map_err(|e| anyhow::anyhow!("{}: {e}", file.display()))?;
            let mut out = Vec::with_capacity(meta.frames * head.output_width());
            for f in 0..meta.frames {
                let frame = &values[f * per..(f + 1) * per];
                out.extend(HeadEncoder::project_frame(
                    &head, frame, meta.grid, meta.dim, cells,
                ));
            }
            let m = FeatureMeta {
                encoder: spec.name.into(),
                grid: (1, 1),
                dim: head.output_width(),
                fingerprint: head_fingerprint(&meta.fingerprint, &bytes),
                ..meta
            };
            write_features(&dst.join(shard.file_name().unwrap()), &m, &out)?;
        }
        println!("{data}: {} shards -> {}", shards.len(), dst.display());
    }
    Ok(())
}
