//! The DINO training loop (Caron et al. 2021, Algorithm 1): per step, a
//! batch of frames, two global and several local views of each, the teacher
//! on the global views, the student on all of them, the multi-crop loss,
//! AdamW (clipped, weight decay on weights only), the teacher's EMA update
//! and the centre's. Every draw is seeded by (seed, step), and checkpoints
//! hold student, teacher, centre and optimiser, so a resumed run continues
//! exactly.

use std::collections::HashMap;
use std::path::Path;

use candle_core::{DType, Device, Result, Tensor, Var};
use candle_nn::VarMap;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::augment::{augment, ViewKind};
use super::config::{Centering, DinoConfig};
use super::loss::{dino_loss, ema, entropies, sinkhorn_probs, teacher_probs, update_center};
use super::net::{initial_weights, DinoNet};
use crate::encoder::{patchify, ImageBatch};
use crate::nn::{AdamW, AdamWConfig};

/// Frames to train on (RGB8, all of one size).
pub trait FrameSource {
    /// Number of frames.
    fn len(&self) -> usize;
    /// Whether there are none.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// (width, height).
    fn size(&self) -> (usize, usize);
    /// Frame `i`, `width * height * 3` bytes.
    fn frame(&self, i: usize) -> &[u8];
    /// The frames of the same recorded sequence as frame `i`, as a range of
    /// indices (for temporal views); the frame alone when unknown.
    fn sequence(&self, i: usize) -> std::ops::Range<usize> {
        i..i + 1
    }
}

/// Frames held in memory.
#[derive(Clone, Debug, Default)]
pub struct FrameSet {
    /// Width.
    pub width: usize,
    /// Height.
    pub height: usize,
    /// The frames back to back.
    pub data: Vec<u8>,
    /// Index of the first frame of each recorded sequence, ascending (empty: each frame alone).
    pub sequence_starts: Vec<usize>,
}

impl FrameSource for FrameSet {
    fn len(&self) -> usize {
        self.data.len() / (self.width * self.height * 3).max(1)
    }
    fn size(&self) -> (usize, usize) {
        (self.width, self.height)
    }
    fn frame(&self, i: usize) -> &[u8] {
        let n = self.width * self.height * 3;
        &self.data[i * n..(i + 1) * n]
    }
    fn sequence(&self, i: usize) -> std::ops::Range<usize> {
        let k = self.sequence_starts.partition_point(|&s| s <= i);
        if k == 0 {
            return i..i + 1;
        }
        let start = self.sequence_starts[k - 1];
        let end = self.sequence_starts.get(k).copied().unwrap_or(self.len());
        start..end
    }
}

/// What a checkpoint says about its run.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DinoState {
    /// Settings.
    pub config: DinoConfig,
    /// Steps done.
    pub step: usize,
    /// Seed of the initial weights, the batches and the views.
    pub seed: u64,
}

/// One step's figures.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct DinoStep {
    /// Step (after it).
    pub step: usize,
    /// DINO loss.
    pub loss: f64,
    /// Learning rate.
    pub lr: f64,
    /// Weight decay.
    pub weight_decay: f64,
    /// Teacher EMA momentum.
    pub momentum: f64,
    /// Teacher temperature.
    pub teacher_temp: f64,
    /// Gradient norm before clipping.
    pub grad_norm: f64,
    /// Mean entropy of the teacher's distributions (low: confident).
    pub teacher_entropy: f64,
    /// Entropy of the batch's mean teacher distribution (low: collapsed to one dimension).
    pub batch_entropy: f64,
}

/// A DINO run in progress.
pub struct DinoTrainer {
    /// Settings and progress.
    pub state: DinoState,
    student: VarMap,
    teacher: HashMap<String, Tensor>,
    center: Tensor,
    opt: AdamW,
    device: Device,
}

fn var_tensors(vm: &VarMap) -> HashMap<String, Tensor> {
    vm.data()
        .lock()
        .expect("varmap lock")
        .iter()
        .map(|(k, v)| (k.clone(), v.as_tensor().clone()))
        .collect()
}

fn build_optimizer(vm: &VarMap, cfg: &DinoConfig) -> Result<AdamW> {
    let vars: Vec<(String, Var)> = vm
        .data()
        .lock()
        .expect("varmap lock")
        .iter()
        .map(|(k, v)| (k.clone(), v.clone()))
        .collect();
    let opt = AdamW::new(
        vars,
        AdamWConfig {
            weight_decay: cfg.weight_decay.0,
            clip_norm: cfg.clip,
            ..AdamWConfig::default()
        },
    )?;
    // DINO decays weights only: no biases, no norms, nothing one-dimensional.
    Ok(opt.without_decay_for(|name, t| name.ends_with("bias") || t.rank() <= 1))
}

impl DinoTrainer {
    /// A fresh run: student drawn from `seed`, teacher a copy of it, centre zero.
    pub fn new(config: DinoConfig, seed: u64, device: &Device) -> Result<Self> {
        if config.batch == 0 || config.steps == 0 {
            candle_core::bail!("DINO needs a batch and a number of steps above zero");
        }
        let p = config.backbone.patch;
        if !config.crops.global_size.is_multiple_of(p) || !config.crops.local_size.is_multiple_of(p)
        {
            candle_core::bail!(
                "crop sizes {} and {} must be multiples of the patch size {p}",
                config.crops.global_size,
                config.crops.local_size
            );
        }
        let w = initial_weights(&config, seed, device)?;
        let student = VarMap::new();
        {
            let mut data = student.data().lock().expect("varmap lock");
            for (k, t) in &w {
                data.insert(k.clone(), Var::from_tensor(t)?);
            }
        }
        let opt = build_optimizer(&student, &config)?;
        Ok(DinoTrainer {
            state: DinoState {
                config,
                step: 0,
                seed,
            },
            student,
            teacher: w,
            center: Tensor::zeros((1, config.head.out), DType::F32, device)?,
            opt,
            device: device.clone(),
        })
    }

    /// Whether the schedule is done.
    pub fn done(&self) -> bool {
        self.state.step >= self.state.config.steps
    }

    fn net(&self, w: &HashMap<String, Tensor>) -> Result<DinoNet> {
        let c = &self.state.config;
        DinoNet::new(c, w, &[c.crops.local_size / c.backbone.patch])
    }

    /// The student's tensors (tracked: gradients reach them).
    pub fn student_weights(&self) -> HashMap<String, Tensor> {
        var_tensors(&self.student)
    }

    /// The teacher's tensors.
    pub fn teacher_weights(&self) -> &HashMap<String, Tensor> {
        &self.teacher
    }

    /// The centre `[1, K]`.
    pub fn center(&self) -> &Tensor {
        &self.center
    }

    /// The frames and views of a step: global views `[2B, N, 3pp]` and local
    /// views `[L B, n, 3pp]`, view-major.
    fn views(&self, src: &dyn FrameSource, step: usize) -> Result<(Tensor, Option<Tensor>)> {
        let c = &self.state.config;
        let mut rng = ChaCha8Rng::seed_from_u64(
            self.state.seed ^ (step as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15),
        );
        let picks: Vec<usize> = (0..c.batch)
            .map(|_| rng.random_range(0..src.len()))
            .collect();
        let size = src.size();
        let mut globals = [Vec::new(), Vec::new()];
        let mut locals = vec![Vec::new(); c.crops.local_crops];
        for (b, &i) in picks.iter().enumerate() {
            let mut r = ChaCha8Rng::seed_from_u64(rng.random::<u64>() ^ b as u64);
            let f = src.frame(i);
            // Temporal views: the second global view from a frame up to
            // `temporal_offset` steps away in the same sequence.
            let other = if c.crops.temporal_offset > 0 {
                let seq = src.sequence(i);
                let lo = i.saturating_sub(c.crops.temporal_offset).max(seq.start);
                let hi = (i + c.crops.temporal_offset).min(seq.end - 1);
                r.random_range(lo..=hi)
            } else {
                i
            };
            globals[0].extend(augment(f, size, ViewKind::Global1, &c.crops, &mut r).data);
            globals[1]
                .extend(augment(src.frame(other), size, ViewKind::Global2, &c.crops, &mut r).data);
            for l in locals.iter_mut() {
                l.extend(augment(f, size, ViewKind::Local, &c.crops, &mut r).data);
            }
        }
        let patches = |data: Vec<u8>, s: usize| -> Result<Tensor> {
            let batch = ImageBatch {
                width: s as u32,
                height: s as u32,
                data: &data,
            };
            patchify(&batch, s, c.backbone.patch, &self.device)
                .map(|(t, _)| t)
                .map_err(|e| candle_core::Error::Msg(e.to_string()))
        };
        let g = patches(globals.concat(), c.crops.global_size)?;
        let l = if c.crops.local_crops > 0 {
            Some(patches(locals.concat(), c.crops.local_size)?)
        } else {
            None
        };
        Ok((g, l))
    }

    /// One training step.
    pub fn train_step(&mut self, src: &dyn FrameSource) -> Result<DinoStep> {
        if src.is_empty() {
            candle_core::bail!("no frames to train on");
        }
        let c = self.state.config;
        let step = self.state.step;
        let (g, l) = self.views(src, step)?;
        let (gs, ls) = (
            c.crops.global_size / c.backbone.patch,
            c.crops.local_size / c.backbone.patch,
        );
        let temp = c.teacher_temp_at(step);
        let t_logits = self.net(&self.teacher)?.forward(&g, gs)?.detach();
        let probs = match c.centering {
            Centering::Ema => [
                teacher_probs(&t_logits.narrow(0, 0, c.batch)?, &self.center, temp)?,
                teacher_probs(&t_logits.narrow(0, c.batch, c.batch)?, &self.center, temp)?,
            ],
            Centering::SinkhornKnopp => {
                let q = sinkhorn_probs(&t_logits, temp, 3)?;
                [q.narrow(0, 0, c.batch)?, q.narrow(0, c.batch, c.batch)?]
            }
        };
        let student_w = self.student_weights();
        let student = self.net(&student_w)?;
        let s_g = student.forward(&g, gs)?;
        let mut s_views = vec![s_g.narrow(0, 0, c.batch)?, s_g.narrow(0, c.batch, c.batch)?];
        if let Some(l) = &l {
            let s_l = student.forward(l, ls)?;
            for v in 0..c.crops.local_crops {
                s_views.push(s_l.narrow(0, v * c.batch, c.batch)?);
            }
        }
        let loss = dino_loss(&probs, &s_views, c.student_temp)?;
        let mut grads = loss.backward()?;
        if c.last_layer_frozen(step) {
            grads.remove(&student_w["head.last_layer.weight_v"]);
        }
        let (lr, wd) = (c.lr(step), c.weight_decay_at(step));
        self.opt.set_weight_decay(wd);
        let grad_norm = self.opt.step(&grads, lr)?;
        let m = c.momentum_at(step);
        for (k, t) in self.teacher.iter_mut() {
            *t = ema(t, &student_w[k], m)?;
        }
        self.center = update_center(&self.center, &t_logits, c.center_momentum)?;
        let (teacher_entropy, batch_entropy) = entropies(&Tensor::cat(&probs, 0)?)?;
        self.state.step += 1;
        Ok(DinoStep {
            step: self.state.step,
            loss: loss.to_scalar::<f32>()? as f64,
            lr,
            weight_decay: wd,
            momentum: m,
            teacher_temp: temp,
            grad_norm,
            teacher_entropy,
            batch_entropy,
        })
    }

    /// The frozen encoder: the teacher's backbone (DINO keeps the teacher) in
    /// DINOv2's layout, with unit LayerScale, detached from any graph.
    pub fn encoder_weights(&self) -> Result<HashMap<String, Tensor>> {
        let d = self.state.config.backbone.dim;
        let mut w: HashMap<String, Tensor> = self
            .teacher
            .iter()
            .filter(|(k, _)| !k.starts_with("head."))
            .map(|(k, t)| (k.clone(), t.detach()))
            .collect();
        for i in 0..self.state.config.backbone.depth {
            for s in ["ls1", "ls2"] {
                w.insert(
                    format!("blocks.{i}.{s}.gamma"),
                    Tensor::ones(d, DType::F32, &self.device)?,
                );
            }
        }
        Ok(w)
    }

    /// Writes `dir/{student,teacher,optimizer}.safetensors` and
    /// `dir/dino.json`, whole or not at all ([`crate::nn::replace_folder`]).
    pub fn save(&self, dir: &Path) -> Result<()> {
        crate::nn::replace_folder(dir, |dir| {
            self.student.save(dir.join("student.safetensors"))?;
            candle_core::safetensors::save(&self.teacher, dir.join("teacher.safetensors"))?;
            let mut opt = self.opt.state();
            opt.insert("center".into(), self.center.clone());
            candle_core::safetensors::save(&opt, dir.join("optimizer.safetensors"))?;
            crate::nn::save_state(&dir.join("dino.json"), &self.state)
        })
    }

    /// Reads a checkpoint written by `save`.
    pub fn load(dir: &Path, device: &Device) -> Result<Self> {
        let state: DinoState = crate::nn::load_state(&dir.join("dino.json"))?;
        let mut t = DinoTrainer::new(state.config, state.seed, device)?;
        t.student.load(dir.join("student.safetensors"))?;
        t.teacher = candle_core::safetensors::load(dir.join("teacher.safetensors"), device)?;
        let mut opt = candle_core::safetensors::load(dir.join("optimizer.safetensors"), device)?;
        t.center = opt.remove("center").ok_or_else(|| {
            candle_core::Error::Msg("optimizer.safetensors lacks the centre".into())
        })?;
        t.opt.load_state(&opt, state.step)?;
        t.state = state;
        Ok(t)
    }
}
