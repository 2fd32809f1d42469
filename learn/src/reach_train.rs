//! `wmnav train-reach-encoder`: fine-tunes a ViT (by default the shipped
//! tiny-dino) so the planning cost on its pooled features follows the
//! distance between the recorded poses (`wmnav_planner::reach`), on the
//! training split of a dataset plus every split of extra datasets (other
//! scenes); held-out scenes are never seen. Exports the frozen encoder
//! (`weights.safetensors` in DINOv2's layout plus `encoder.json`), loadable
//! as `reach-vit`.

use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::Context;
use candle_core::Device;
use serde::{Deserialize, Serialize};
use wmnav_planner::metrics::spearman;
use wmnav_planner::reach::{pose_distance, ReachConfig, ReachScene, ReachStep, ReachTrainer};

use crate::dataset::{Dataset, Split};
use crate::input_error::InputError;
use crate::pretrain::{check_run_folder, export_encoder, saved_seconds};

/// What `train_reach` does.
#[derive(Clone, Debug)]
pub struct ReachOptions {
    /// Dataset folder: its training split trains, its val split validates.
    pub data: PathBuf,
    /// Further datasets whose every split trains (record them with another seed).
    pub extra: Vec<PathBuf>,
    /// Initial weights (DINOv2 layout), e.g. models/tiny-dino/weights.safetensors.
    pub init: PathBuf,
    /// Output folder.
    pub out: PathBuf,
    /// Settings of a fresh run.
    pub config: ReachConfig,
    /// Seed of the batches.
    pub seed: u64,
    /// Continue the run in `out`.
    pub resume: bool,
    /// Validate (and log) every N steps.
    pub val_every: usize,
    /// Checkpoint (and export) every N steps.
    pub checkpoint_every: usize,
    /// Stop after N steps of this call.
    pub max_steps: Option<usize>,
    /// Progress bar.
    pub progress: bool,
}

/// `encoder.json` of a reach-vit export.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ReachCard {
    /// Always `reach-vit`.
    pub encoder: String,
    /// Settings.
    pub config: ReachConfig,
    /// Steps trained.
    pub steps: usize,
    /// Seed.
    pub seed: u64,
    /// Weights it started from.
    pub init: String,
    /// Datasets trained on.
    pub data: Vec<String>,
    /// Scenes and frames trained on.
    pub scenes: usize,
    /// Frames trained on.
    pub frames: usize,
    /// Input side the encoder resizes frames to.
    pub image_size: usize,
    /// Validation Spearman(cost, pose distance) at the end.
    pub val_spearman: f64,
    /// Wall-clock seconds of training, summed over resumed calls.
    pub seconds: f64,
}

/// One log line of a validation.
#[derive(Clone, Debug, Serialize)]
struct ValLine {
    step: usize,
    /// Spearman(cost, pose distance with the heading term) over same-scene val pairs.
    val_spearman: f64,
    /// Spearman(cost, position distance).
    val_spearman_position: f64,
    /// Pairs.
    val_pairs: usize,
    /// The same on four training scenes (every 5th frame): the gap to the val figure is overfitting.
    train_spearman: f64,
    elapsed_s: f64,
}

/// Every frame of `splits` of a dataset, grouped by scene.
pub fn load_scenes(
    ds: &Dataset,
    splits: &[Split],
    every: usize,
) -> anyhow::Result<Vec<ReachScene>> {
    let mut by_scene: BTreeMap<String, ReachScene> = BTreeMap::new();
    for &split in splits {
        let m = ds.manifest(split)?;
        for t in &m.trajectories {
            let traj = ds.load(t)?;
            let (w, h) = (
                traj.meta.camera.width as usize,
                traj.meta.camera.height as usize,
            );
            let frames = traj.frames.len() / (w * h * 3).max(1);
            anyhow::ensure!(
                traj.poses.len() >= frames,
                "{}: {} poses for {frames} frames",
                t.file,
                traj.poses.len()
            );
            let s = by_scene
                .entry(t.scene.clone())
                .or_insert_with(|| ReachScene {
                    name: format!("{}:{}", ds.root.display(), t.scene),
                    width: w,
                    height: h,
                    ..ReachScene::default()
                });
            if (s.width, s.height) != (w, h) {
                return Err(InputError(format!(
                    "{}: frames of {w} x {h}, but earlier trajectories are {} x {}; record with one camera",
                    t.file, s.width, s.height
                ))
                .into());
            }
            for i in (0..frames).step_by(every.max(1)) {
                s.frames.extend_from_slice(traj.frame(i));
                s.poses.push(traj.poses[i]);
            }
        }
    }
    Ok(by_scene.into_values().collect())
}

/// Spearman of the embedding cost against the pose distance (with the
/// heading term, and position only) over every same-scene pair.
pub fn validate(
    trainer: &ReachTrainer,
    scenes: &[ReachScene],
) -> anyhow::Result<(f64, f64, usize)> {
    let (mut cost, mut dist, mut dpos) = (Vec::new(), Vec::new(), Vec::new());
    let hw = trainer.state.config.target.heading_m_per_rad;
    for s in scenes {
        let z = trainer.embed(s.width, s.height, &s.frames)?;
        let unit: Vec<Vec<f32>> = z
            .iter()
            .map(|v| {
                let n = v.iter().map(|x| x * x).sum::<f32>().sqrt().max(1e-12);
                v.iter().map(|x| x / n).collect()
            })
            .collect();
        for i in 0..unit.len() {
            for j in i + 1..unit.len() {
                let c: f32 = unit[i].iter().zip(&unit[j]).map(|(a, b)| a * b).sum();
                cost.push(1.0 - c as f64);
                dist.push(pose_distance(s.poses[i], s.poses[j], hw));
                dpos.push(pose_distance(s.poses[i], s.poses[j], 0.0));
            }
        }
    }
    Ok((spearman(&cost, &dist), spearman(&cost, &dpos), cost.len()))
}

fn export(trainer: &ReachTrainer, out: &Path, card: &ReachCard) -> anyhow::Result<()> {
    export_encoder(out, &trainer.weights(), card)
}

/// Trains (or resumes) a run; returns the steps done by this call.
pub fn train_reach(opts: &ReachOptions) -> anyhow::Result<usize> {
    let started = std::time::Instant::now();
    let dev = Device::Cpu;
    let ckpt = opts.out.join("checkpoint");
    check_run_folder(&opts.out, "reach.json", opts.resume)?;
    let (mut trainer, mut seconds) = if opts.resume {
        let t = ReachTrainer::load(&ckpt, &dev)
            .with_context(|| format!("cannot load {}", ckpt.display()))?;
        (t, saved_seconds(&opts.out))
    } else {
        if let Some(p) = opts.config.problem() {
            return Err(InputError(format!("invalid reach-encoder settings: {p}")).into());
        }
        if !opts.init.exists() {
            return Err(InputError(format!(
                "{}: no initial weights; pass --init FILE (ViT weights in DINOv2's layout, e.g. models/tiny-dino/weights.safetensors)",
                opts.init.display()
            ))
            .into());
        }
        let w = candle_core::safetensors::load(&opts.init, &dev).map_err(|e| {
            InputError(format!(
                "{}: not a safetensors file of ViT weights: {e}",
                opts.init.display()
            ))
        })?;
        let t = ReachTrainer::new(opts.config, &w, opts.seed, &dev)
            .map_err(|e| InputError(format!("{}: {e}", opts.init.display())))?;
        (t, 0.0)
    };
    let ds = Dataset::open(&opts.data)?;
    let mut scenes = load_scenes(&ds, &[Split::Train], 1)?;
    for e in &opts.extra {
        scenes.extend(load_scenes(&Dataset::open(e)?, &Split::ALL, 1)?);
    }
    let frames: usize = scenes.iter().map(|s| s.poses.len()).sum();
    if frames == 0 {
        return Err(InputError(format!(
            "{}: no training frames; record more scenes",
            opts.data.display()
        ))
        .into());
    }
    // Every 5th val frame: about 130 per scene, the same frames every time.
    let val = load_scenes(&ds, &[Split::Val], 5)?;
    let train_probe: Vec<ReachScene> = scenes
        .iter()
        .take(4)
        .map(|s| {
            let n = s.width * s.height * 3;
            let keep: Vec<usize> = (0..s.poses.len()).step_by(5).collect();
            ReachScene {
                name: s.name.clone(),
                width: s.width,
                height: s.height,
                frames: keep
                    .iter()
                    .flat_map(|&i| s.frames[i * n..(i + 1) * n].to_vec())
                    .collect(),
                poses: keep.iter().map(|&i| s.poses[i]).collect(),
            }
        })
        .collect();
    std::fs::create_dir_all(&opts.out)?;
    let mut log = crate::pretrain::open_run_log(&opts.out, trainer.state.step)?;
    let cfg = trainer.state.config;
    let mut data: Vec<String> = vec![opts.data.display().to_string()];
    data.extend(opts.extra.iter().map(|e| e.display().to_string()));
    let mut last_val = f64::NAN;
    let log_val = |t: &ReachTrainer, log: &mut std::fs::File| -> anyhow::Result<f64> {
        if val.is_empty() {
            return Ok(f64::NAN);
        }
        let (rho, rho_pos, pairs) = validate(t, &val)?;
        let (train_rho, _, _) = validate(t, &train_probe)?;
        let line = ValLine {
            train_spearman: train_rho,
            step: t.state.step,
            val_spearman: rho,
            val_spearman_position: rho_pos,
            val_pairs: pairs,
            elapsed_s: started.elapsed().as_secs_f64(),
        };
        writeln!(log, "{}", serde_json::to_string(&line)?)?;
        Ok(rho)
    };
    if trainer.state.step == 0 {
        last_val = log_val(&trainer, &mut log)?;
    }
    let bar = crate::progress::task(cfg.steps as u64, "steps", opts.progress);
    bar.set_position(trainer.state.step as u64);
    let card = |t: &ReachTrainer, seconds: f64, val_spearman: f64| ReachCard {
        encoder: "reach-vit".into(),
        config: t.state.config,
        steps: t.state.step,
        seed: t.state.seed,
        init: opts.init.display().to_string(),
        data: data.clone(),
        scenes: scenes.len(),
        frames,
        image_size: t.vit().image_size as usize,
        val_spearman,
        seconds,
    };
    let mut done = 0;
    while !trainer.done() && opts.max_steps.is_none_or(|m| done < m) {
        let t0 = std::time::Instant::now();
        let s: ReachStep = trainer.train_step(&scenes)?;
        let dt = t0.elapsed().as_secs_f64();
        seconds += dt;
        #[derive(Serialize)]
        struct Line<'a> {
            #[serde(flatten)]
            step: &'a ReachStep,
            frames_per_s: f64,
            elapsed_s: f64,
        }
        let line = Line {
            step: &s,
            frames_per_s: (cfg.scenes_per_step * cfg.frames_per_scene) as f64 / dt,
            elapsed_s: started.elapsed().as_secs_f64(),
        };
        writeln!(log, "{}", serde_json::to_string(&line)?)?;
        done += 1;
        if !s.loss.is_finite() {
            anyhow::bail!(
                "step {}: the loss is {}; lower --lr (the last checkpoint in {} is intact)",
                s.step,
                s.loss,
                ckpt.display()
            );
        }
        if s.step.is_multiple_of(opts.val_every.max(1)) || trainer.done() {
            last_val = log_val(&trainer, &mut log)?;
        }
        bar.inc(1);
        bar.set_message(format!(
            "loss {:.4} val rho {:.3} {:.1} frames/s",
            s.loss, last_val, line.frames_per_s
        ));
        if s.step.is_multiple_of(opts.checkpoint_every.max(1)) {
            trainer.save(&ckpt)?;
            export(&trainer, &opts.out, &card(&trainer, seconds, last_val))?;
        }
    }
    trainer.save(&ckpt)?;
    export(&trainer, &opts.out, &card(&trainer, seconds, last_val))?;
    bar.finish_and_clear();
    Ok(done)
}
