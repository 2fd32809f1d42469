//! Training world models on the feature cache: windows sampled from cached
//! features (pooled to the predictor's grid), the `wmnav train` run folder
//! with its loss log and checkpoints.

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::Context;
use candle_core::{Device, Tensor};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use wmnav_planner::wm::optim::AdamWConfig;
use wmnav_planner::wm::recipe::{schedule_scaled, Objective, Preset, Recipe};
use wmnav_planner::wm::trainer::{Trainer, TrainerState, WindowBatch, WindowSource};
use wmnav_planner::wm::PredictorKind;

use crate::features::{cache_dir, read_features};
use crate::input_error::InputError;
use crate::record::{Dataset, Split};

/// Cached features of one split, pooled to a grid, with their actions.
pub struct FeatureWindows {
    /// Per trajectory: features `[frames][N * D]` and actions `[frames - 1][4]`.
    trajectories: Vec<(Vec<f32>, Vec<[f32; 4]>, usize)>,
    n: usize,
    d: usize,
    context: usize,
    fingerprint: String,
}

/// Average-pools a `h x w` grid of `d`-vectors to `gh x gw` (bins by integer division).
pub fn pool_grid(
    src: &[f32],
    (h, w): (usize, usize),
    d: usize,
    (gh, gw): (usize, usize),
) -> Vec<f32> {
    let mut out = vec![0f32; gh * gw * d];
    let mut count = vec![0f32; gh * gw];
    for y in 0..h {
        for x in 0..w {
            let (by, bx) = (y * gh / h, x * gw / w);
            let o = (by * gw + bx) * d;
            for k in 0..d {
                out[o + k] += src[(y * w + x) * d + k];
            }
            count[by * gw + bx] += 1.0;
        }
    }
    for (i, c) in count.iter().enumerate() {
        for k in 0..d {
            out[i * d + k] /= c.max(1.0);
        }
    }
    out
}

impl FeatureWindows {
    /// Loads a split's cached features of `encoder`, pooled to `grid`.
    pub fn load(
        ds: &Dataset,
        encoder: &str,
        split: Split,
        grid: (usize, usize),
        context: usize,
    ) -> anyhow::Result<Self> {
        let dir = cache_dir(&ds.root, encoder);
        if !dir.exists() {
            return Err(InputError(format!("{}: no feature cache for encoder {encoder:?}; run `wmnav encode --encoder {encoder} --data {}`", dir.display(), ds.root.display())).into());
        }
        let m = ds.manifest(split)?;
        let mut trajectories = Vec::new();
        let mut d = 0;
        let mut fingerprint: Option<String> = None;
        for t in &m.trajectories {
            let shard = dir.join(&t.file);
            if !shard.exists() {
                return Err(InputError(format!("{}: missing from the cache; rerun `wmnav encode --encoder {encoder} --data {}`", shard.display(), ds.root.display())).into());
            }
            let (fm, values) = read_features(&shard)?;
            anyhow::ensure!(
                fm.encoder == encoder,
                "{}: features of {:?}, expected {encoder:?}",
                shard.display(),
                fm.encoder
            );
            match &fingerprint {
                None => fingerprint = Some(fm.fingerprint.clone()),
                Some(f) if *f != fm.fingerprint => {
                    return Err(InputError(format!(
                        "{}: made by other {encoder} weights than the rest of the cache; rerun `wmnav encode --encoder {encoder} --data {}`",
                        shard.display(),
                        ds.root.display()
                    ))
                    .into())
                }
                _ => {}
            }
            d = fm.dim;
            let per = fm.grid.0 * fm.grid.1 * fm.dim;
            let pooled: Vec<f32> = values
                .chunks(per)
                .flat_map(|f| pool_grid(f, fm.grid, fm.dim, grid))
                .collect();
            let actions = ds.load(t)?.actions;
            trajectories.push((pooled, actions, fm.frames));
        }
        Ok(FeatureWindows {
            trajectories,
            n: grid.0 * grid.1,
            d,
            context,
            fingerprint: fingerprint.unwrap_or_default(),
        })
    }

    /// The fingerprint of the encoder weights that made the features (empty for old caches).
    pub fn fingerprint(&self) -> &str {
        &self.fingerprint
    }

    /// Feature dimension.
    pub fn dim(&self) -> usize {
        self.d
    }

    /// Trajectories loaded.
    pub fn len(&self) -> usize {
        self.trajectories.len()
    }

    /// Whether nothing was loaded.
    pub fn is_empty(&self) -> bool {
        self.trajectories.is_empty()
    }
}

impl WindowSource for FeatureWindows {
    fn sample(&mut self, batch: usize, k: usize, seed: u64) -> candle_core::Result<WindowBatch> {
        let (c, n, d) = (self.context, self.n, self.d);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let long: Vec<usize> = (0..self.trajectories.len())
            .filter(|&i| self.trajectories[i].2 >= c + k)
            .collect();
        if long.is_empty() {
            candle_core::bail!("no trajectory has {} frames for context {c} and horizon {k}: record longer trajectories", c + k);
        }
        let (mut ctx, mut tgt, mut past, mut plan): (Vec<f32>, Vec<f32>, Vec<f32>, Vec<f32>) =
            (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        for _ in 0..batch {
            let (feats, acts, frames) = &self.trajectories[long[rng.random_range(0..long.len())]];
            let t = rng.random_range(0..=frames - (c + k));
            ctx.extend_from_slice(&feats[t * n * d..(t + c) * n * d]);
            tgt.extend_from_slice(&feats[(t + c) * n * d..(t + c + k) * n * d]);
            past.extend(acts[t..t + c - 1].iter().flatten());
            plan.extend(acts[t + c - 1..t + c - 1 + k].iter().flatten());
        }
        let dev = Device::Cpu;
        Ok(WindowBatch {
            context: Tensor::from_vec(ctx, (batch, c, n, d), &dev)?,
            past: Tensor::from_vec(past, (batch, c - 1, 4), &dev)?,
            plan: Tensor::from_vec(plan, (batch, k, 4), &dev)?,
            targets: Tensor::from_vec(tgt, (batch, k, n, d), &dev)?,
        })
    }
}

/// How to train.
#[derive(Clone, Debug)]
pub struct TrainOptions {
    /// Recipe.
    pub recipe: Recipe,
    /// Preset.
    pub preset: Preset,
    /// Dataset folder.
    pub data: PathBuf,
    /// Encoder of the cache.
    pub encoder: String,
    /// Run folder.
    pub out: PathBuf,
    /// Continue the run in `out`.
    pub resume: bool,
    /// Start from this run's weights (e.g. MCR from Base): the schedule skips to its last phase.
    pub from: Option<PathBuf>,
    /// Predictor grid (features are pooled to it).
    pub grid: (usize, usize),
    /// Seed.
    pub seed: u64,
    /// Validation every this many steps.
    pub val_every: usize,
    /// Checkpoint every this many steps.
    pub checkpoint_every: usize,
    /// Stop after this many steps of this invocation (None: the whole schedule).
    pub max_steps: Option<usize>,
    /// ACT negatives by temporal permutation instead of cyclic shift.
    pub act_permutation: bool,
    /// Every phase's steps times this (1: the preset's schedule).
    pub schedule_scale: f64,
    /// Progress bar.
    pub progress: bool,
}

/// One line of `log.jsonl`.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct LogLine {
    /// Step.
    pub step: usize,
    /// Phase.
    pub phase: usize,
    /// Training loss.
    pub loss: f64,
    /// Validation rollout loss (every `val_every` steps).
    pub val_loss: Option<f64>,
    /// Horizon.
    pub k: usize,
    /// Batch.
    pub batch: usize,
    /// Learning rate.
    pub lr: f64,
    /// Gradient norm before clipping.
    pub grad_norm: f64,
    /// Training samples per second of this step.
    pub samples_per_s: f64,
}

fn checkpoint_dir(run: &Path) -> PathBuf {
    run.join("checkpoint")
}

/// Trains (or resumes) a run; returns the steps done by this call.
pub fn train(opts: &TrainOptions) -> anyhow::Result<usize> {
    let ds = Dataset::open(&opts.data)?;
    let dev = Device::Cpu;
    let ckpt = checkpoint_dir(&opts.out);
    let context = 4;
    let mut trainer = if opts.resume {
        anyhow::ensure!(
            ckpt.join("trainer.json").exists(),
            InputError(format!(
                "{}: nothing to resume (no checkpoint/trainer.json)",
                opts.out.display()
            ))
        );
        let t = Trainer::load(&ckpt, &dev)
            .with_context(|| format!("cannot load {}", ckpt.display()))?;
        if t.state.recipe != opts.recipe || t.state.encoder != opts.encoder {
            return Err(InputError(format!(
                "{} was trained with recipe {} on {:?}; resume it with the same --recipe and --encoder",
                opts.out.display(),
                t.state.recipe,
                t.state.encoder
            ))
            .into());
        }
        t
    } else {
        if ckpt.exists() {
            return Err(InputError(format!(
                "{} already holds a run: pass --resume to continue it, or choose another --out",
                opts.out.display()
            ))
            .into());
        }
        let probe = FeatureWindows::load(&ds, &opts.encoder, Split::Val, opts.grid, context)
            .or_else(|_| {
                FeatureWindows::load(&ds, &opts.encoder, Split::Train, opts.grid, context)
            })?;
        let kind = if opts.recipe == Recipe::DinoWm {
            PredictorKind::DinoWm
        } else {
            PredictorKind::AdaLn
        };
        let mut cfg = opts.preset.predictor(kind, probe.dim(), opts.grid);
        cfg.context = context;
        let state = TrainerState {
            recipe: opts.recipe,
            preset: opts.preset,
            config: cfg,
            optimizer: AdamWConfig::default(),
            step: 0,
            seed: opts.seed,
            encoder: opts.encoder.clone(),
            act_negatives: if opts.preset == Preset::Cpu {
                Some(7)
            } else {
                None
            },
            act_permutation: opts.act_permutation,
            schedule_scale: opts.schedule_scale,
            encoder_fingerprint: Some(probe.fingerprint().to_string()).filter(|f| !f.is_empty()),
        };
        let mut t = Trainer::new(state, &dev)?;
        if let Some(from) = &opts.from {
            let src = Trainer::load(&checkpoint_dir(from), &dev)
                .with_context(|| format!("cannot load the run {}", from.display()))?;
            if src.state.encoder != opts.encoder || src.state.config != t.state.config {
                return Err(InputError(format!(
                    "{} was trained on {:?} with another predictor shape; --from needs the same encoder, preset and grid",
                    from.display(),
                    src.state.encoder
                ))
                .into());
            }
            t.copy_weights_from(&checkpoint_dir(from))?;
            // Continue the schedule at its MCR phase (the paper's MCR resumes from Base).
            let phases = schedule_scaled(opts.recipe, opts.preset, opts.schedule_scale);
            let skip: usize = match phases.last() {
                Some(p) if p.objective == Objective::Mcr => {
                    phases[..phases.len() - 1].iter().map(|p| p.steps).sum()
                }
                _ => 0,
            };
            t.set_step(skip);
        }
        std::fs::create_dir_all(&opts.out)?;
        std::fs::write(
            opts.out.join("config.json"),
            serde_json::to_string_pretty(&t.state)?,
        )?;
        t
    };
    let mut train_src = FeatureWindows::load(&ds, &opts.encoder, Split::Train, opts.grid, context)?;
    let mut val_src = FeatureWindows::load(&ds, &opts.encoder, Split::Val, opts.grid, context)
        .ok()
        .filter(|v| !v.is_empty());
    let total = trainer.total_steps();
    let bar = crate::progress::bar(total as u64, "steps", "", opts.progress);
    bar.set_position(trainer.state.step as u64);
    let mut log = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(opts.out.join("log.jsonl"))?;
    let mut done = 0;
    while !trainer.done() && opts.max_steps.is_none_or(|m| done < m) {
        let t0 = std::time::Instant::now();
        let Some(s) = trainer.train_step(&mut train_src)? else {
            break;
        };
        let sps = s.batch as f64 / t0.elapsed().as_secs_f64();
        let val_loss = match &mut val_src {
            Some(v) if s.step % opts.val_every.max(1) == 0 || trainer.done() => {
                let b = v.sample(16, s.k, opts.seed ^ 0x7a1 ^ s.step as u64)?;
                Some(trainer.eval_loss(&b)?)
            }
            _ => None,
        };
        let line = LogLine {
            step: s.step,
            phase: s.phase,
            loss: s.loss,
            val_loss,
            k: s.k,
            batch: s.batch,
            lr: s.lr,
            grad_norm: s.grad_norm,
            samples_per_s: sps,
        };
        writeln!(log, "{}", serde_json::to_string(&line)?)?;
        bar.inc(1);
        bar.set_message(format!("loss {:.4} K {} {:.0} samples/s", s.loss, s.k, sps));
        done += 1;
        if s.step % opts.checkpoint_every.max(1) == 0 {
            trainer.save(&ckpt)?;
        }
    }
    trainer.save(&ckpt)?;
    bar.finish_and_clear();
    Ok(done)
}
