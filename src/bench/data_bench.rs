//! `wmnav bench record` and `wmnav bench encode`: recording frames per second
//! and disk bytes per frame; encoding images per second per encoder at 96x96
//! and 224x224.

use std::time::Instant;

use candle_core::Device;
use serde::Serialize;
use wmnav_planner::encoder::{
    load_encoder, random_vit_weights, Encoder, ImageBatch, VitConfig, VitEncoder,
};

use super::stats::median;
use crate::machine::MachineInfo;
use crate::record::{record, RecordConfig, RecordKind};

/// One recording measurement.
#[derive(Clone, Debug, Serialize)]
pub struct RecordRow {
    /// Image side.
    pub size: u32,
    /// Frames recorded.
    pub frames: usize,
    /// Frames per second (scene generation, driving, physics, rendering, writing).
    pub frames_per_s: f64,
    /// Bytes on disk per frame (frames, poses, actions, header).
    pub bytes_per_frame: f64,
}

/// One encoding measurement.
#[derive(Clone, Debug, Serialize)]
pub struct EncodeRow {
    /// Encoder.
    pub encoder: String,
    /// Input image side.
    pub size: u32,
    /// Batch.
    pub batch: usize,
    /// Median images per second.
    pub images_per_s: f64,
}

/// The figures.
#[derive(Clone, Debug, Serialize)]
pub struct DataBenchReport {
    /// Where.
    pub machine: MachineInfo,
    /// Recording.
    pub record: Vec<RecordRow>,
    /// Encoding.
    pub encode: Vec<EncodeRow>,
    /// How the DINOv2 figures were taken.
    pub dinov2_weights: String,
}

/// Measures recording.
pub fn bench_record(sizes: &[u32]) -> anyhow::Result<Vec<RecordRow>> {
    let mut rows = Vec::new();
    for &size in sizes {
        let out =
            std::env::temp_dir().join(format!("wmnav-bench-record-{}-{size}", std::process::id()));
        let _ = std::fs::remove_dir_all(&out);
        let mut cfg = RecordConfig::new(RecordKind::Mixed, 4, 4, 64, 0);
        cfg.camera.width = size;
        cfg.camera.height = size;
        let s = record(&cfg, &out, false)?;
        let _ = std::fs::remove_dir_all(&out);
        rows.push(RecordRow {
            size,
            frames: s.frames,
            frames_per_s: s.frames as f64 / s.seconds,
            bytes_per_frame: s.bytes as f64 / s.frames as f64,
        });
    }
    Ok(rows)
}

/// Measures encoding: every encoder at every size, median of `repeats` batches.
pub fn bench_encode(
    sizes: &[u32],
    batch: usize,
    repeats: usize,
) -> anyhow::Result<(Vec<EncodeRow>, String)> {
    let dev = Device::Cpu;
    let mut encoders: Vec<Box<dyn Encoder>> = vec![
        load_encoder("pixels", None, &dev)?,
        load_encoder("random-vit", None, &dev)?,
    ];
    // The shipped tiny-dino, when its weights are where load_encoder looks.
    if let Ok(e) = load_encoder("tiny-dino", None, &dev) {
        encoders.push(e);
    }
    let dinov2_note = match load_encoder("dinov2-vits14", None, &dev) {
        Ok(e) => {
            encoders.push(e);
            "the real checkpoint".to_string()
        }
        Err(_) => {
            // Same architecture and arithmetic as the real checkpoint.
            let w = random_vit_weights(&VitConfig::vits14(), 0, &dev)?;
            encoders.push(Box::new(VitEncoder::from_weights(
                "dinov2-vits14",
                w,
                224,
                &dev,
                None,
            )?));
            "a synthetic checkpoint of the ViT-S/14 layout (no weights here; same arithmetic)"
                .to_string()
        }
    };
    let mut rows = Vec::new();
    for e in &encoders {
        for &size in sizes {
            let data: Vec<u8> = (0..batch * (size * size * 3) as usize)
                .map(|i| (i * 31 % 251) as u8)
                .collect();
            let b = ImageBatch {
                width: size,
                height: size,
                data: &data,
            };
            e.encode(&b)?; // warm-up
            let mut times = Vec::new();
            for _ in 0..repeats.max(1) {
                let t = Instant::now();
                e.encode(&b)?;
                times.push(t.elapsed().as_secs_f64());
            }
            rows.push(EncodeRow {
                encoder: e.name(),
                size,
                batch,
                images_per_s: batch as f64 / median(times),
            });
        }
    }
    Ok((rows, dinov2_note))
}

impl std::fmt::Display for DataBenchReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(f, "machine: {}", self.machine)?;
        for r in &self.record {
            writeln!(
                f,
                "record {0}x{0}: {1} frames, {2:.0} frames/s, {3:.0} bytes/frame",
                r.size, r.frames, r.frames_per_s, r.bytes_per_frame
            )?;
        }
        for r in &self.encode {
            writeln!(
                f,
                "encode {:<14} {1}x{1} batch {2}: {3:.1} images/s",
                r.encoder, r.size, r.batch, r.images_per_s
            )?;
        }
        if !self.encode.is_empty() {
            write!(f, "dinov2-vits14 measured with {}", self.dinov2_weights)?;
        }
        Ok(())
    }
}
