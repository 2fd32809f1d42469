//! `wmnav pretrain-encoder`: DINO self-distillation on a dataset's training
//! frames (held-out scenes are never seen), the run folder with its log and
//! checkpoint, and the frozen encoder it exports (`weights.safetensors` in
//! DINOv2's layout plus `encoder.json`), loadable as `tiny-dino`.

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::Context;
use candle_core::Device;
use serde::{Deserialize, Serialize};
use wmnav_planner::dino::{DinoConfig, DinoStep, DinoTrainer, FrameSet};

use crate::dataset::{Dataset, Split};
use crate::input_error::InputError;

/// What `pretrain` does.
#[derive(Clone, Debug)]
pub struct PretrainOptions {
    /// Dataset folder.
    pub data: PathBuf,
    /// Output folder (the encoder, its log and checkpoint).
    pub out: PathBuf,
    /// Settings of a fresh run (a resumed run keeps its own).
    pub config: DinoConfig,
    /// Seed.
    pub seed: u64,
    /// Continue the run in `out`.
    pub resume: bool,
    /// Checkpoint (and export) every N steps.
    pub checkpoint_every: usize,
    /// Stop after N steps of this call.
    pub max_steps: Option<usize>,
    /// Progress bar.
    pub progress: bool,
}

/// `encoder.json`: what made the exported encoder.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct EncoderCard {
    /// Always `tiny-dino`.
    pub encoder: String,
    /// The DINO settings.
    pub config: DinoConfig,
    /// Steps trained.
    pub steps: usize,
    /// Seed.
    pub seed: u64,
    /// Frames trained on (the training split).
    pub frames: usize,
    /// Dataset folder.
    pub data: String,
    /// Input side the encoder resizes frames to.
    pub image_size: usize,
    /// Wall-clock seconds of training, summed over resumed calls.
    pub seconds: f64,
}

/// Every frame of a split, in memory.
pub fn load_frames(ds: &Dataset, split: Split) -> anyhow::Result<FrameSet> {
    let m = ds.manifest(split)?;
    let mut set = FrameSet::default();
    for t in &m.trajectories {
        let traj = ds.load(t)?;
        let (w, h) = (
            traj.meta.camera.width as usize,
            traj.meta.camera.height as usize,
        );
        if set.data.is_empty() {
            (set.width, set.height) = (w, h);
        } else if (w, h) != (set.width, set.height) {
            return Err(InputError(format!(
                "{}: frames of {w} x {h}, but earlier trajectories are {} x {}; record the dataset with one camera",
                t.file, set.width, set.height
            ))
            .into());
        }
        set.sequence_starts
            .push(set.data.len() / (w * h * 3).max(1));
        set.data.extend_from_slice(&traj.frames);
    }
    Ok(set)
}

fn checkpoint_dir(out: &Path) -> PathBuf {
    out.join("checkpoint")
}

/// Writes an encoder export into `out`: `weights.safetensors` (through a
/// temporary file, so a reader never sees half a file) and `encoder.json`.
pub fn export_encoder(
    out: &Path,
    weights: &std::collections::HashMap<String, candle_core::Tensor>,
    card: &impl Serialize,
) -> anyhow::Result<()> {
    let tmp = out.join("weights.safetensors.tmp");
    candle_core::safetensors::save(weights, &tmp)?;
    std::fs::rename(&tmp, out.join("weights.safetensors"))?;
    std::fs::write(
        out.join("encoder.json"),
        serde_json::to_string_pretty(card)? + "\n",
    )?;
    Ok(())
}

/// A run folder's `log.jsonl`, opened for appending (created if absent):
/// one JSON line per logged step, kept across resumes. Lines past `step`
/// (the checkpoint the run starts from; 0 for a fresh run) are dropped
/// first: a run stopped between checkpoints logged steps it will train
/// again, and a resumed log holds every step once.
pub fn open_run_log(out: &Path, step: usize) -> std::io::Result<std::fs::File> {
    let path = out.join("log.jsonl");
    if let Ok(text) = std::fs::read_to_string(&path) {
        let kept: Vec<&str> = text
            .lines()
            .filter(|l| {
                serde_json::from_str::<serde_json::Value>(l)
                    .ok()
                    .and_then(|v| v.get("step")?.as_u64())
                    .is_some_and(|s| s <= step as u64)
            })
            .collect();
        if kept.len() != text.lines().count() {
            let tmp = out.join("log.jsonl.tmp");
            let mut body = kept.join("\n");
            if !body.is_empty() {
                body.push('\n');
            }
            std::fs::write(&tmp, body)?;
            std::fs::rename(&tmp, &path)?;
        }
    }
    std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(path)
}

/// An encoder run folder's rules: resuming needs `checkpoint/MARKER`; a
/// fresh run refuses a folder that already holds a checkpoint.
pub fn check_run_folder(out: &Path, marker: &str, resume: bool) -> Result<(), InputError> {
    let ckpt = checkpoint_dir(out);
    if resume && !ckpt.join(marker).exists() {
        return Err(InputError(format!(
            "{}: nothing to resume (no checkpoint/{marker})",
            out.display()
        )));
    }
    if !resume && ckpt.exists() {
        return Err(InputError(format!(
            "{} already holds a run: pass --resume to continue it, or choose another --out",
            out.display()
        )));
    }
    Ok(())
}

/// The training seconds an earlier call recorded in `encoder.json` (0 when none).
pub fn saved_seconds(out: &Path) -> f64 {
    std::fs::read_to_string(out.join("encoder.json"))
        .ok()
        .and_then(|s| serde_json::from_str::<serde_json::Value>(&s).ok())
        .and_then(|v| v["seconds"].as_f64())
        .unwrap_or(0.0)
}

fn export(trainer: &DinoTrainer, out: &Path, card: &EncoderCard) -> anyhow::Result<()> {
    export_encoder(out, &trainer.encoder_weights()?, card)
}

/// Trains (or resumes) a DINO run; returns the steps done by this call.
pub fn pretrain(opts: &PretrainOptions) -> anyhow::Result<usize> {
    let ds = Dataset::open(&opts.data)?;
    let dev = Device::Cpu;
    let ckpt = checkpoint_dir(&opts.out);
    check_run_folder(&opts.out, "dino.json", opts.resume)?;
    let (mut trainer, mut seconds) = if opts.resume {
        let t = DinoTrainer::load(&ckpt, &dev)
            .with_context(|| format!("cannot load {}", ckpt.display()))?;
        (t, saved_seconds(&opts.out))
    } else {
        opts.config
            .validate()
            .map_err(|e| InputError(format!("invalid DINO setting {e}")))?;
        let t = DinoTrainer::new(opts.config, opts.seed, &dev)
            .map_err(|e| InputError(format!("invalid DINO settings: {e}")))?;
        (t, 0.0)
    };
    let frames = load_frames(&ds, Split::Train)?;
    if frames.data.is_empty() {
        return Err(InputError(format!(
            "{}: the training split has no frames; record more scenes",
            opts.data.display()
        ))
        .into());
    }
    std::fs::create_dir_all(&opts.out)?;
    let cfg = trainer.state.config;
    let total = cfg.steps;
    let bar = crate::progress::task(total as u64, "steps", opts.progress);
    bar.set_position(trainer.state.step as u64);
    let mut log = open_run_log(&opts.out, trainer.state.step)?;
    let card = |t: &DinoTrainer, seconds: f64| EncoderCard {
        encoder: "tiny-dino".into(),
        config: t.state.config,
        steps: t.state.step,
        seed: t.state.seed,
        frames: frames.data.len() / (frames.width * frames.height * 3),
        data: opts.data.display().to_string(),
        image_size: t.state.config.crops.global_size,
        seconds,
    };
    let mut done = 0;
    while !trainer.done() && opts.max_steps.is_none_or(|m| done < m) {
        let t0 = std::time::Instant::now();
        let s: DinoStep = trainer.train_step(&frames)?;
        let dt = t0.elapsed().as_secs_f64();
        seconds += dt;
        #[derive(Serialize)]
        struct Line<'a> {
            #[serde(flatten)]
            step: &'a DinoStep,
            frames_per_s: f64,
        }
        let line = Line {
            step: &s,
            frames_per_s: cfg.batch as f64 / dt,
        };
        writeln!(log, "{}", serde_json::to_string(&line)?)?;
        bar.inc(1);
        bar.set_message(format!(
            "loss {:.3} H(teacher) {:.2} H(mean) {:.2} {:.1} frames/s",
            s.loss, s.teacher_entropy, s.batch_entropy, line.frames_per_s
        ));
        done += 1;
        if !s.loss.is_finite() {
            anyhow::bail!(
                "step {}: the DINO loss is {}; lower --base-lr (the last checkpoint in {} is intact)",
                s.step,
                s.loss,
                ckpt.display()
            );
        }
        if s.step.is_multiple_of(opts.checkpoint_every.max(1)) {
            trainer.save(&ckpt)?;
            export(&trainer, &opts.out, &card(&trainer, seconds))?;
        }
    }
    trainer.save(&ckpt)?;
    export(&trainer, &opts.out, &card(&trainer, seconds))?;
    bar.finish_and_clear();
    Ok(done)
}
