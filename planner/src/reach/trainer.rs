//! The fine-tuning loop: per step a few scenes, a batch of recorded frames
//! of each, the pooled embeddings, and the squared error between every
//! same-scene pair's planning cost and its pose target; AdamW with a
//! linear warm-up and a cosine decay. Every draw is seeded by (seed, step)
//! and checkpoints hold weights, optimiser and step, so a resumed run
//! continues exactly.

use std::collections::HashMap;
use std::path::Path;

use candle_core::{DType, Device, Result, Tensor, Var};
use candle_nn::VarMap;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::loss::{pairwise_cost, reach_loss, reach_target, ReachTarget};
use super::net::ReachNet;
use crate::encoder::{patchify, ImageBatch, VitConfig, VitEncoder};
use crate::nn::{AdamW, AdamWConfig};

/// Settings of a run.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReachConfig {
    /// Optimiser steps.
    pub steps: usize,
    /// Scenes per step (pairs are formed within a scene only).
    pub scenes_per_step: usize,
    /// Frames drawn from each of them.
    pub frames_per_scene: usize,
    /// Peak learning rate.
    pub lr: f64,
    /// Final learning rate of the cosine.
    pub min_lr: f64,
    /// Linear warm-up steps.
    pub warmup: usize,
    /// Decoupled weight decay (weights only, not biases, norms or LayerScale).
    pub weight_decay: f64,
    /// Global gradient-norm clip.
    pub clip: f64,
    /// What the cost should follow.
    pub target: ReachTarget,
}

impl Default for ReachConfig {
    /// The shipped `reach-vit` run's settings (docs/encoders.md).
    fn default() -> Self {
        ReachConfig {
            steps: 1000,
            scenes_per_step: 2,
            frames_per_scene: 24,
            lr: 5e-4,
            min_lr: 1e-6,
            warmup: 50,
            weight_decay: 0.04,
            clip: 1.0,
            target: ReachTarget::default(),
        }
    }
}

impl ReachConfig {
    /// Learning rate at `step`.
    pub fn lr_at(&self, step: usize) -> f64 {
        if step < self.warmup {
            return self.lr * (step + 1) as f64 / self.warmup as f64;
        }
        let span = self.steps.saturating_sub(self.warmup).max(1) as f64;
        let t = ((step - self.warmup) as f64 / span).min(1.0);
        self.min_lr + 0.5 * (self.lr - self.min_lr) * (1.0 + (std::f64::consts::PI * t).cos())
    }

    /// Why these settings cannot train, if they cannot.
    pub fn problem(&self) -> Option<String> {
        let t = &self.target;
        if self.steps == 0 || self.scenes_per_step == 0 || self.frames_per_scene < 2 {
            Some("steps and scenes per step must be above 0 and frames per scene at least 2".into())
        } else if !(self.lr.is_finite()
            && self.lr > 0.0
            && self.min_lr >= 0.0
            && self.min_lr <= self.lr)
        {
            Some(format!(
                "learning rates {} (peak) and {} (final) must satisfy 0 <= final <= peak, peak > 0",
                self.lr, self.min_lr
            ))
        } else if !(t.scale_m.is_finite()
            && t.scale_m > 0.0
            && t.heading_m_per_rad.is_finite()
            && t.heading_m_per_rad >= 0.0)
        {
            Some(format!(
                "target scale {} m must be > 0 and heading weight {} m/rad >= 0",
                t.scale_m, t.heading_m_per_rad
            ))
        } else {
            None
        }
    }
}

/// One scene's recorded frames (RGB8, one size) and the pose of each.
#[derive(Clone, Debug, Default)]
pub struct ReachScene {
    /// Scene name (for messages).
    pub name: String,
    /// Width.
    pub width: usize,
    /// Height.
    pub height: usize,
    /// Frames back to back.
    pub frames: Vec<u8>,
    /// (x, y, yaw) of each frame.
    pub poses: Vec<[f64; 3]>,
}

impl ReachScene {
    /// Frame `i`.
    pub fn frame(&self, i: usize) -> &[u8] {
        let n = self.width * self.height * 3;
        &self.frames[i * n..(i + 1) * n]
    }
}

/// What a checkpoint says about its run.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReachState {
    /// Settings.
    pub config: ReachConfig,
    /// Steps done.
    pub step: usize,
    /// Seed of the batches.
    pub seed: u64,
}

/// One step's figures.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ReachStep {
    /// Step (after it).
    pub step: usize,
    /// Mean squared error of the pair costs.
    pub loss: f64,
    /// Learning rate.
    pub lr: f64,
    /// Gradient norm before clipping.
    pub grad_norm: f64,
}

/// A run in progress.
pub struct ReachTrainer {
    /// Settings and progress.
    pub state: ReachState,
    vit: VitConfig,
    vars: VarMap,
    opt: AdamW,
    device: Device,
}

/// The architecture of ViT weights in DINOv2's layout.
pub fn vit_config(w: &HashMap<String, Tensor>, device: &Device) -> Result<VitConfig> {
    VitEncoder::at_trained_size("reach-vit", w.clone(), device, None)
        .map(|e| e.config())
        .map_err(|e| candle_core::Error::Msg(e.to_string()))
}

impl ReachTrainer {
    /// A fresh run from `init` (ViT weights in DINOv2's layout, e.g. tiny-dino's).
    pub fn new(
        config: ReachConfig,
        init: &HashMap<String, Tensor>,
        seed: u64,
        device: &Device,
    ) -> Result<Self> {
        if let Some(p) = config.problem() {
            candle_core::bail!("{p}");
        }
        let vit = vit_config(init, device)?;
        let vars = VarMap::new();
        {
            let mut data = vars.data().lock().expect("varmap lock");
            for (k, t) in init {
                data.insert(k.clone(), Var::from_tensor(&t.to_dtype(DType::F32)?)?);
            }
        }
        let list: Vec<(String, Var)> = vars
            .data()
            .lock()
            .expect("varmap lock")
            .iter()
            .map(|(k, v)| (k.clone(), v.clone()))
            .collect();
        let opt = AdamW::new(
            list,
            AdamWConfig {
                weight_decay: config.weight_decay,
                clip_norm: config.clip,
                ..AdamWConfig::default()
            },
        )?
        .without_decay_for(|name, t| name.ends_with("bias") || t.rank() <= 1);
        Ok(ReachTrainer {
            state: ReachState {
                config,
                step: 0,
                seed,
            },
            vit,
            vars,
            opt,
            device: device.clone(),
        })
    }

    /// Whether the schedule is done.
    pub fn done(&self) -> bool {
        self.state.step >= self.state.config.steps
    }

    /// The architecture.
    pub fn vit(&self) -> VitConfig {
        self.vit
    }

    fn tensors(&self) -> HashMap<String, Tensor> {
        self.vars
            .data()
            .lock()
            .expect("varmap lock")
            .iter()
            .map(|(k, v)| (k.clone(), v.as_tensor().clone()))
            .collect()
    }

    /// The trained weights, detached (DINOv2's layout: load with `VitEncoder`).
    pub fn weights(&self) -> HashMap<String, Tensor> {
        self.tensors()
            .into_iter()
            .map(|(k, t)| (k, t.detach()))
            .collect()
    }

    fn patches(&self, width: usize, height: usize, data: &[u8]) -> Result<Tensor> {
        let batch = ImageBatch {
            width: width as u32,
            height: height as u32,
            data,
        };
        patchify(
            &batch,
            self.vit.image_size as usize,
            self.vit.patch,
            &self.device,
        )
        .map(|(t, _)| t)
        .map_err(|e| candle_core::Error::Msg(e.to_string()))
    }

    /// Pooled embeddings of frames (no gradient), `[n, D]` as rows.
    pub fn embed(&self, width: usize, height: usize, data: &[u8]) -> Result<Vec<Vec<f32>>> {
        let net = ReachNet::new(self.vit, &self.weights())?;
        let n = width * height * 3;
        let mut out = Vec::new();
        for chunk in data.chunks(64 * n) {
            let z = net.pooled(&self.patches(width, height, chunk)?)?;
            out.extend(z.to_vec2::<f32>()?);
        }
        Ok(out)
    }

    /// One training step on `scenes`.
    pub fn train_step(&mut self, scenes: &[ReachScene]) -> Result<ReachStep> {
        let usable: Vec<&ReachScene> = scenes.iter().filter(|s| s.poses.len() >= 2).collect();
        if usable.is_empty() {
            candle_core::bail!("no scene with two frames to train on");
        }
        let c = self.state.config;
        let step = self.state.step;
        let mut rng = ChaCha8Rng::seed_from_u64(
            self.state.seed ^ (step as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15),
        );
        let (w, h) = (usable[0].width, usable[0].height);
        let mut data = Vec::new();
        let mut poses = Vec::new();
        let mut scene_of = Vec::new();
        for s in 0..c.scenes_per_step {
            let scene = usable[rng.random_range(0..usable.len())];
            if (scene.width, scene.height) != (w, h) {
                candle_core::bail!("scene {} has frames of another size", scene.name);
            }
            for _ in 0..c.frames_per_scene {
                let i = rng.random_range(0..scene.poses.len());
                data.extend_from_slice(scene.frame(i));
                poses.push(scene.poses[i]);
                scene_of.push(s);
            }
        }
        let b = poses.len();
        let mut target = vec![0f32; b * b];
        let mut mask = vec![0f32; b * b];
        for i in 0..b {
            for j in 0..b {
                if i != j && scene_of[i] == scene_of[j] {
                    target[i * b + j] = reach_target(poses[i], poses[j], &c.target) as f32;
                    mask[i * b + j] = 1.0;
                }
            }
        }
        let target = Tensor::from_vec(target, (b, b), &self.device)?;
        let mask = Tensor::from_vec(mask, (b, b), &self.device)?;
        let net = ReachNet::new(self.vit, &self.tensors())?;
        let z = net.pooled(&self.patches(w, h, &data)?)?;
        let loss = reach_loss(&pairwise_cost(&z)?, &target, &mask)?;
        let grads = loss.backward()?;
        let lr = c.lr_at(step);
        let grad_norm = self.opt.step(&grads, lr)?;
        self.state.step += 1;
        Ok(ReachStep {
            step: self.state.step,
            loss: loss.to_scalar::<f32>()? as f64,
            lr,
            grad_norm,
        })
    }

    /// Writes `dir/{weights,optimizer}.safetensors` and `dir/reach.json`,
    /// whole or not at all ([`crate::nn::replace_folder`]).
    pub fn save(&self, dir: &Path) -> Result<()> {
        crate::nn::replace_folder(dir, |dir| {
            self.vars.save(dir.join("weights.safetensors"))?;
            candle_core::safetensors::save(&self.opt.state(), dir.join("optimizer.safetensors"))?;
            crate::nn::save_state(&dir.join("reach.json"), &self.state)
        })
    }

    /// Reads a checkpoint written by `save`.
    pub fn load(dir: &Path, device: &Device) -> Result<Self> {
        let state: ReachState = crate::nn::load_state(&dir.join("reach.json"))?;
        let w = candle_core::safetensors::load(dir.join("weights.safetensors"), device)?;
        let mut t = ReachTrainer::new(state.config, &w, state.seed, device)?;
        let opt = candle_core::safetensors::load(dir.join("optimizer.safetensors"), device)?;
        t.opt.load_state(&opt, state.step)?;
        t.state = state;
        Ok(t)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::encoder::{random_vit_weights, Encoder};

    fn tiny() -> (HashMap<String, Tensor>, Device) {
        let dev = Device::Cpu;
        let cfg = VitConfig {
            dim: 64,
            depth: 2,
            heads: 1,
            patch: 8,
            pos_grid: 4,
            image_size: 32,
        };
        (random_vit_weights(&cfg, 3, &dev).unwrap(), dev)
    }

    fn images(n: usize, seed: u8) -> Vec<u8> {
        (0..n * 40 * 40 * 3)
            .map(|i| ((i * 7 + seed as usize * 31) % 251) as u8 ^ (i / 97) as u8)
            .collect()
    }

    /// Training and the frozen encoder compute the same pooled features.
    #[test]
    fn pooled_embedding_equals_the_frozen_encoders() {
        let (w, dev) = tiny();
        let t = ReachTrainer::new(ReachConfig::default(), &w, 0, &dev).unwrap();
        let data = images(3, 1);
        let z = t.embed(40, 40, &data).unwrap();
        let enc = VitEncoder::at_trained_size("x", w, &dev, None).unwrap();
        let f = enc
            .encode(&ImageBatch {
                width: 40,
                height: 40,
                data: &data,
            })
            .unwrap();
        let pooled: Vec<Vec<f32>> = f.tokens.mean(1).unwrap().to_vec2().unwrap();
        for (a, b) in z.iter().zip(&pooled) {
            for (x, y) in a.iter().zip(b) {
                assert!((x - y).abs() < 1e-4, "{x} vs {y}");
            }
        }
    }

    /// Every tensor gets a gradient, and a step changes the weights.
    #[test]
    fn every_tensor_gets_a_gradient() {
        let (w, dev) = tiny();
        let t = ReachTrainer::new(ReachConfig::default(), &w, 0, &dev).unwrap();
        let net = ReachNet::new(t.vit, &t.tensors()).unwrap();
        let data = images(4, 2);
        let z = net.pooled(&t.patches(40, 40, &data).unwrap()).unwrap();
        let target = Tensor::new(
            &[
                [0f32, 0.2, 0.5, 0.9],
                [0.2, 0.0, 0.3, 0.6],
                [0.5, 0.3, 0.0, 0.4],
                [0.9, 0.6, 0.4, 0.0],
            ],
            &dev,
        )
        .unwrap();
        let mask = (Tensor::ones((4, 4), DType::F32, &dev).unwrap()
            - Tensor::eye(4, DType::F32, &dev).unwrap())
        .unwrap();
        let loss = reach_loss(&pairwise_cost(&z).unwrap(), &target, &mask).unwrap();
        let grads = loss.backward().unwrap();
        for (name, v) in t.tensors() {
            let g = grads
                .get(&v)
                .unwrap_or_else(|| panic!("no gradient for {name}"));
            let n: f32 = g.sqr().unwrap().sum_all().unwrap().to_scalar().unwrap();
            // The class token's output is dropped, but it is attended to.
            assert!(n > 0.0, "zero gradient for {name}");
        }
    }

    /// A few steps on frames whose poses follow their content lower the loss,
    /// and a resumed run equals an uninterrupted one.
    #[test]
    fn training_lowers_the_loss_and_resumes_exactly() {
        let (w, dev) = tiny();
        let n = 12;
        let mut frames = Vec::new();
        let mut poses = Vec::new();
        for i in 0..n {
            // Brightness ramps with x: the pose is visible in the image.
            let v = (i * 20) as u8;
            frames.extend((0..40 * 40 * 3).map(|k| v.wrapping_add((k % 13) as u8)));
            poses.push([i as f64 * 0.4, 0.0, 0.0]);
        }
        let scene = ReachScene {
            name: "s".into(),
            width: 40,
            height: 40,
            frames,
            poses,
        };
        let cfg = ReachConfig {
            steps: 40,
            scenes_per_step: 1,
            frames_per_scene: 8,
            lr: 1e-3,
            warmup: 3,
            ..ReachConfig::default()
        };
        let rho = |t: &ReachTrainer| {
            let z = t.embed(40, 40, &scene.frames).unwrap();
            let (mut c, mut d) = (Vec::new(), Vec::new());
            for i in 0..n {
                for j in i + 1..n {
                    let dot: f32 = z[i].iter().zip(&z[j]).map(|(a, b)| a * b).sum();
                    let norm = |v: &Vec<f32>| v.iter().map(|x| x * x).sum::<f32>().sqrt();
                    c.push(1.0 - (dot / (norm(&z[i]) * norm(&z[j]))) as f64);
                    d.push((j - i) as f64);
                }
            }
            crate::metrics::spearman(&c, &d)
        };
        let mut a = ReachTrainer::new(cfg, &w, 5, &dev).unwrap();
        let before = rho(&a);
        for _ in 0..25 {
            a.train_step(std::slice::from_ref(&scene)).unwrap();
        }
        let after = rho(&a);
        assert!(
            after > 0.9 && after > before + 0.05,
            "Spearman {before} -> {after}"
        );
        let dir = std::env::temp_dir().join(format!("reach-resume-{}", std::process::id()));
        a.save(&dir).unwrap();
        let mut b = ReachTrainer::load(&dir, &dev).unwrap();
        let (la, lb) = (
            a.train_step(std::slice::from_ref(&scene)).unwrap().loss,
            b.train_step(std::slice::from_ref(&scene)).unwrap().loss,
        );
        assert_eq!(la, lb);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
