//! Training world models on the feature cache: windows sampled from cached
//! features (pooled to the predictor's grid), the `wmnav train` run folder
//! with its loss log and checkpoints.

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::Context;
use candle_core::Device;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use wmnav_planner::nn::AdamWConfig;
use wmnav_planner::wm::config::ActionNorm;
use wmnav_planner::wm::diagnostics::{diagnose, Diagnostics};
use wmnav_planner::wm::recipe::{schedule_scaled, Objective, Preset, Recipe};
use wmnav_planner::wm::trainer::{Trainer, TrainerState, WindowBatch, WindowSource};
use wmnav_planner::wm::{ActNegatives, PredictorKind};

use crate::dataset::{Dataset, Split};
use crate::input_error::InputError;
use crate::model_inputs::{load_pooled_split, PooledSplit};

/// Cached features of one split, pooled to a grid, with their actions:
/// where training windows come from ([`crate::model_inputs`] cuts them).
pub struct FeatureWindows {
    split: PooledSplit,
    context: usize,
    /// Share of each batch drawn evenly over the motion classes
    /// ([`FeatureWindows::set_balance_motion`]).
    balance_motion: f64,
    /// Per horizon K, the windows (trajectory, current frame) of each
    /// motion class that has any, built on first use.
    by_motion: std::collections::HashMap<usize, Vec<Vec<(usize, usize)>>>,
}

/// Seed of the fixed validation windows: the same windows in every run, so
/// two runs' figures are comparable.
pub const VAL_SEED: u64 = 0x7a1;
/// Horizon of the validation diagnostics (the K = 8, the longest of the curriculum).
pub const VAL_K: usize = 8;

impl FeatureWindows {
    /// Loads a split's cached features of `encoder`, pooled to `grid`.
    pub fn load(
        ds: &Dataset,
        encoder: &str,
        split: Split,
        grid: (usize, usize),
        context: usize,
    ) -> anyhow::Result<Self> {
        Ok(FeatureWindows::from_split(
            load_pooled_split(ds, encoder, split, grid)?,
            context,
        ))
    }

    /// Windows of an already loaded split.
    pub fn from_split(split: PooledSplit, context: usize) -> Self {
        FeatureWindows {
            split,
            context,
            balance_motion: 0.0,
            by_motion: Default::default(),
        }
    }

    /// Draw this share (in [0, 1]) of every batch evenly over the classes of
    /// the windows' recorded motion ([`crate::motion::Motion`]): a class
    /// first, uniformly among those that have windows, then a window of it;
    /// the rest uniformly over every window, as at 0 (the default, whose
    /// draws are unchanged by this option).
    pub fn set_balance_motion(&mut self, share: f64) {
        self.balance_motion = share;
    }

    /// Windows of each motion class at horizon `k` (those with any), over
    /// the trajectories long enough for it.
    fn motion_classes(&mut self, k: usize) -> &[Vec<(usize, usize)>] {
        let (split, c) = (&self.split, self.context);
        self.by_motion.entry(k).or_insert_with(|| {
            let mut of = vec![Vec::new(); crate::motion::Motion::ALL.len()];
            for (ti, t) in split.trajectories.iter().enumerate() {
                if t.frames <= c + k {
                    continue;
                }
                for cur in 0..t.frames - k {
                    let m = crate::motion::Motion::of(&t.actions[cur..cur + k]);
                    let i = crate::motion::Motion::ALL
                        .iter()
                        .position(|&x| x == m)
                        .expect("every class is in ALL");
                    of[i].push((ti, cur));
                }
            }
            of.retain(|v| !v.is_empty());
            of
        })
    }

    /// The fingerprint of the encoder weights that made the features (empty for old caches).
    pub fn fingerprint(&self) -> &str {
        &self.split.fingerprint
    }

    /// Feature dimension.
    pub fn dim(&self) -> usize {
        self.split.d
    }

    /// Trajectories loaded.
    pub fn len(&self) -> usize {
        self.split.trajectories.len()
    }

    /// Whether nothing was loaded.
    pub fn is_empty(&self) -> bool {
        self.split.trajectories.is_empty()
    }

    /// Adds another source's trajectories (same encoder weights and width).
    pub fn extend(&mut self, other: FeatureWindows, what: &str) -> anyhow::Result<()> {
        if other.split.d != self.split.d || other.split.n != self.split.n {
            return Err(InputError(format!(
                "{what}: features of width {} on {} tokens, but the main dataset's are {} on {}",
                other.split.d, other.split.n, self.split.d, self.split.n
            ))
            .into());
        }
        if other.split.fingerprint != self.split.fingerprint {
            return Err(InputError(format!(
                "{what}: encoded by other weights ({}) than the main dataset ({}); encode both with the same encoder",
                other.split.fingerprint, self.split.fingerprint
            ))
            .into());
        }
        self.split.trajectories.extend(other.split.trajectories);
        self.by_motion.clear();
        Ok(())
    }

    /// Every recorded action of the split (for the action standardisation).
    pub fn actions(&self) -> Vec<[f32; 4]> {
        self.split
            .trajectories
            .iter()
            .flat_map(|t| t.actions.iter().copied())
            .collect()
    }

    /// A fixed set of up to `count` full-context windows at horizon `k`:
    /// window starts every 8 frames of every trajectory, shuffled with
    /// [`VAL_SEED`], the first `count` kept. None when no window fits.
    pub fn fixed_windows(
        &self,
        count: usize,
        k: usize,
    ) -> candle_core::Result<Option<WindowBatch>> {
        use rand::seq::SliceRandom;
        let c = self.context;
        let mut refs = Vec::new();
        for (ti, t) in self.split.trajectories.iter().enumerate() {
            let mut cur = c - 1;
            while cur + k < t.frames {
                refs.push((ti, cur));
                cur += 8;
            }
        }
        refs.shuffle(&mut ChaCha8Rng::seed_from_u64(VAL_SEED));
        refs.truncate(count);
        if refs.is_empty() {
            return Ok(None);
        }
        let windows: Vec<_> = refs
            .iter()
            .filter_map(|&(ti, cur)| self.split.window_at(ti, cur, c, k))
            .collect();
        self.split.batch(&windows).map(Some)
    }
}

impl WindowSource for FeatureWindows {
    fn sample(&mut self, batch: usize, k: usize, seed: u64) -> candle_core::Result<WindowBatch> {
        let c = self.context;
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let long: Vec<usize> = (0..self.split.trajectories.len())
            .filter(|&i| self.split.trajectories[i].frames > c + k)
            .collect();
        if long.is_empty() {
            candle_core::bail!("no trajectory has {} frames for context {c} and horizon {k}: record longer trajectories", c + k + 1);
        }
        let share = self.balance_motion;
        if share > 0.0 {
            self.motion_classes(k);
        }
        let classes = self.by_motion.get(&k);
        let windows: Vec<_> = (0..batch)
            .map(|_| {
                let (ti, cur) = match classes {
                    Some(of) if share > 0.0 && rng.random::<f64>() < share => {
                        let class = &of[rng.random_range(0..of.len())];
                        class[rng.random_range(0..class.len())]
                    }
                    _ => {
                        let ti = long[rng.random_range(0..long.len())];
                        let frames = self.split.trajectories[ti].frames;
                        // Any current frame with K frames after it; the first C - 1
                        // are padded as the closed loop pads its first steps.
                        (ti, rng.random_range(0..frames - k))
                    }
                };
                self.split.window_at(ti, cur, c, k).expect("fits")
            })
            .collect();
        self.split.batch(&windows)
    }
}

/// How to train.
#[derive(Clone, Debug)]
pub struct TrainOptions {
    /// Recipe.
    pub recipe: Recipe,
    /// Preset.
    pub preset: Preset,
    /// Dataset folder: its train split trains, its val split validates.
    pub data: PathBuf,
    /// More datasets whose every split is added to the training windows
    /// (recorded with other seeds, so their scenes are not the main dataset's).
    pub extra_data: Vec<PathBuf>,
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
    /// Context frames of a new run (the paper's S = 4, appendix B); a resumed
    /// run keeps its own.
    pub context: usize,
    /// Predictor width of a new run instead of the preset's (heads: width /
    /// 32, the head width of both presets).
    pub width: Option<usize>,
    /// Predictor depth (blocks) of a new run instead of the preset's.
    pub depth: Option<usize>,
    /// Seed.
    pub seed: u64,
    /// Validation every this many steps.
    pub val_every: usize,
    /// Checkpoint every this many steps.
    pub checkpoint_every: usize,
    /// Stop after this many steps of this invocation (None: the whole schedule).
    pub max_steps: Option<usize>,
    /// Where ACT's negatives come from (`TrainerState::act_negative_kind`).
    pub act_negative_kind: ActNegatives,
    /// The MCR phase ranks by end pose (`TrainerState::mcr_end_pose`).
    pub mcr_end_pose: bool,
    /// The MCR phase ranks and anchors the idle plan (`TrainerState::mcr_idle`).
    pub mcr_idle: bool,
    /// Weight of the pooled-direction loss term (`TrainerState::pool_weight`).
    pub pool_weight: f64,
    /// Weight of ACT's InfoNCE term (`TrainerState::act_weight`; the paper's 0.25).
    pub act_weight: f64,
    /// Share of each batch drawn evenly over the motion classes
    /// (`TrainerState::balance_motion`; 0: uniform windows, the paper's).
    pub balance_motion: f64,
    /// Every phase's steps times this (1: the preset's schedule).
    pub schedule_scale: f64,
    /// Every phase's learning rate times this (1: the preset's).
    pub lr_scale: f64,
    /// Predict the change from the last frame (AdaLN predictor).
    pub delta: bool,
    /// Standardise the action inputs by the training split's statistics.
    pub action_norm: bool,
    /// Windows of the fixed validation set.
    pub val_windows: usize,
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
    /// Validation rollout loss at K = 8 on the fixed validation windows
    /// (every `val_every` steps).
    pub val_loss: Option<f64>,
    /// The diagnostics on the same windows (copy-last and shuffled-action
    /// references, action sensitivity), with `val_loss`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub diagnostics: Option<Diagnostics>,
    /// Seconds since this invocation started.
    #[serde(default)]
    pub elapsed_s: f64,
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

/// A continuation that starts at the MCR phase (`act+mcr --from` an ACT
/// run) trains no InfoNCE term: the ACT settings its trainer.json records
/// are those of the weights it starts from, so they are the source run's.
/// Flags left at their defaults take the source's values; flags that name
/// other values than the source's are refused rather than written into a
/// record they do not describe.
fn carry_act_settings(
    state: &mut TrainerState,
    src: &TrainerState,
    opts: &TrainOptions,
    from: &Path,
) -> Result<(), InputError> {
    let has_act = |r: Recipe| matches!(r, Recipe::Act | Recipe::ActMcr);
    if !(has_act(state.recipe) && has_act(src.recipe)) {
        return Ok(());
    }
    let given = (opts.act_negative_kind, opts.act_weight);
    let source = (src.act_negative_kind, src.act_weight);
    let default = (
        ActNegatives::Cyclic,
        wmnav_planner::wm::trainer::PAPER_ACT_WEIGHT,
    );
    if given != default && given != source {
        return Err(InputError(format!(
            "--from {}: its weights were trained with --act-negatives {} --act-weight {}, and this run continues at the MCR phase, \
             which trains no InfoNCE term; drop --act-negatives and --act-weight (the source's are kept) or pass the source's",
            from.display(),
            src.act_negative_kind,
            src.act_weight
        )));
    }
    (state.act_negative_kind, state.act_weight) = source;
    Ok(())
}

fn checkpoint_dir(run: &Path) -> PathBuf {
    run.join("checkpoint")
}

/// The training windows: the main dataset's train split and every split of
/// each extra dataset.
fn training_windows(
    ds: &Dataset,
    opts: &TrainOptions,
    context: usize,
) -> anyhow::Result<FeatureWindows> {
    let mut w = FeatureWindows::load(ds, &opts.encoder, Split::Train, opts.grid, context)?;
    for extra in &opts.extra_data {
        let eds = Dataset::open(extra)?;
        for split in Split::ALL {
            let more = FeatureWindows::load(&eds, &opts.encoder, split, opts.grid, context)?;
            w.extend(more, &format!("{} ({})", extra.display(), split.as_str()))?;
        }
    }
    Ok(w)
}

/// Trains (or resumes) a run; returns the steps done by this call. When
/// [`crate::interrupt::requested`] (Ctrl-C in `wmnav train`) it stops after
/// the current step and saves the checkpoint at that step.
pub fn train(opts: &TrainOptions) -> anyhow::Result<usize> {
    // Checked before anything is read or written, so a wrong share leaves
    // no half-made run behind.
    if !(0.0..=1.0).contains(&opts.balance_motion) {
        return Err(InputError(format!(
            "--balance-motion {}: a share of the batch, from 0 (uniform windows) to 1 (every window drawn by motion class)",
            opts.balance_motion
        ))
        .into());
    }
    let ds = Dataset::open(&opts.data)?;
    let dev = Device::Cpu;
    let ckpt = checkpoint_dir(&opts.out);
    let resumed = if opts.resume {
        wmnav_planner::nn::recover_folder(&ckpt)
            .with_context(|| format!("cannot restore {}.previous", ckpt.display()))?;
        anyhow::ensure!(
            ckpt.join("trainer.json").exists(),
            InputError(format!(
                "{}: nothing to resume (no checkpoint/trainer.json)",
                opts.out.display()
            ))
        );
        Some(
            Trainer::load(&ckpt, &dev)
                .with_context(|| format!("cannot load {}", ckpt.display()))?,
        )
    } else {
        None
    };
    let context = resumed
        .as_ref()
        .map_or(opts.context, |t| t.state.config.context);
    if context == 0 {
        return Err(
            InputError("--context 0: the predictor needs at least one frame".into()).into(),
        );
    }
    let mut train_src = training_windows(&ds, opts, context)?;
    let mut trainer = if let Some(t) = resumed {
        if t.state.recipe != opts.recipe || t.state.encoder != opts.encoder {
            return Err(InputError(format!(
                "{} was trained with recipe {} on {:?}; resume it with the same --recipe and --encoder",
                opts.out.display(),
                t.state.recipe,
                t.state.encoder
            ))
            .into());
        }
        if opts.balance_motion != 0.0 && opts.balance_motion != t.state.balance_motion {
            return Err(InputError(format!(
                "{} was trained with --balance-motion {}; resume it without the flag or with the same share",
                opts.out.display(),
                t.state.balance_motion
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
        if let Some(w) = opts.width {
            if w == 0 || w % 32 != 0 {
                return Err(InputError(format!(
                    "--width {w}: use a multiple of 32 (heads of width 32, as both presets)"
                ))
                .into());
            }
            cfg.dim = w;
            cfg.heads = w / 32;
        }
        if let Some(d) = opts.depth {
            if d == 0 {
                return Err(InputError("--depth 0: the predictor needs a block".into()).into());
            }
            cfg.depth = d;
        }
        cfg.delta = opts.delta && kind == PredictorKind::AdaLn;
        if opts.action_norm {
            cfg.action_norm = Some(ActionNorm::measure(&train_src.actions()));
        }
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
            act_negative_kind: opts.act_negative_kind,
            act_weight: opts.act_weight,
            mcr_end_pose: opts.mcr_end_pose,
            mcr_idle: opts.mcr_idle,
            pool_weight: opts.pool_weight,
            balance_motion: opts.balance_motion,
            schedule_scale: opts.schedule_scale,
            lr_scale: opts.lr_scale,
            training_data: std::iter::once(&opts.data)
                .chain(&opts.extra_data)
                .map(|p| p.display().to_string())
                .collect(),
            encoder_fingerprint: Some(probe.fingerprint().to_string()).filter(|f| !f.is_empty()),
        };
        let mut t = Trainer::new(state, &dev)?;
        if let Some(from) = &opts.from {
            // A run folder (its checkpoint/) or a model folder such as models/default
            // (trainer.json and weights, no optimiser state): only the weights are taken.
            let dir = if checkpoint_dir(from).join("trainer.json").exists() {
                checkpoint_dir(from)
            } else {
                from.clone()
            };
            anyhow::ensure!(
                dir.join("trainer.json").exists() && dir.join("weights.safetensors").exists(),
                InputError(format!(
                    "--from {}: neither a run folder (checkpoint/trainer.json) nor a model folder (trainer.json and weights.safetensors)",
                    from.display()
                ))
            );
            let src_state: TrainerState = wmnav_planner::nn::load_state(&dir.join("trainer.json"))
                .with_context(|| format!("cannot read {}", dir.join("trainer.json").display()))?;
            if src_state.encoder != opts.encoder || src_state.config != t.state.config {
                return Err(InputError(format!(
                    "{} was trained on {:?} with another predictor shape; --from needs the same encoder, preset, grid and context",
                    from.display(),
                    src_state.encoder
                ))
                .into());
            }
            t.copy_weights_from(&dir)?;
            // Continue the schedule at its MCR phase (the paper's MCR resumes from Base).
            let phases = schedule_scaled(opts.recipe, opts.preset, opts.schedule_scale);
            let skip: usize = match phases.last() {
                Some(p) if p.objective == Objective::Mcr => {
                    phases[..phases.len() - 1].iter().map(|p| p.steps).sum()
                }
                _ => 0,
            };
            t.set_step(skip);
            if skip > 0 {
                carry_act_settings(&mut t.state, &src_state, opts, from)?;
            }
        }
        std::fs::create_dir_all(&opts.out)?;
        std::fs::write(
            opts.out.join("config.json"),
            serde_json::to_string_pretty(&t.state)?,
        )?;
        t
    };
    train_src.set_balance_motion(trainer.state.balance_motion);
    let val_batch = match FeatureWindows::load(&ds, &opts.encoder, Split::Val, opts.grid, context) {
        Ok(v) if !v.is_empty() => v.fixed_windows(opts.val_windows, VAL_K)?,
        _ => None,
    };
    let dt = wmnav_planner::UnicyclePrior::default().dt;
    let started = std::time::Instant::now();
    let total = trainer.total_steps();
    let bar = crate::progress::task(total as u64, "steps", opts.progress);
    bar.set_position(trainer.state.step as u64);
    let mut log = crate::pretrain::open_run_log(&opts.out, trainer.state.step)?;
    let mut done = 0;
    while !trainer.done() && opts.max_steps.is_none_or(|m| done < m) {
        let t0 = std::time::Instant::now();
        let Some(s) = trainer.train_step(&mut train_src)? else {
            break;
        };
        let sps = s.batch as f64 / t0.elapsed().as_secs_f64();
        let diagnostics = match &val_batch {
            Some(b) if s.step % opts.val_every.max(1) == 0 || trainer.done() || s.step == 1 => {
                Some(diagnose(trainer.model(), b, dt)?)
            }
            _ => None,
        };
        let line = LogLine {
            step: s.step,
            phase: s.phase,
            loss: s.loss,
            val_loss: diagnostics.map(|d| d.loss),
            diagnostics,
            elapsed_s: started.elapsed().as_secs_f64(),
            k: s.k,
            batch: s.batch,
            lr: s.lr,
            grad_norm: s.grad_norm,
            samples_per_s: sps,
        };
        writeln!(log, "{}", serde_json::to_string(&line)?)?;
        bar.inc(1);
        match diagnostics {
            Some(d) => bar.set_message(format!(
                "loss {:.4} K {} | val K8 {:.4} (copy {:.4}, shuffled {:.4}, sensitivity {:.2})",
                s.loss, s.k, d.loss, d.copy_last_loss, d.shuffled_loss, d.action_sensitivity
            )),
            None if s.step % 10 == 0 => {
                bar.set_message(format!("loss {:.4} K {} {:.0} samples/s", s.loss, s.k, sps))
            }
            None => {}
        }
        done += 1;
        if s.step % opts.checkpoint_every.max(1) == 0 {
            trainer.save(&ckpt)?;
        }
        if crate::interrupt::requested() {
            // Stopped by hand (Ctrl-C): the save below keeps this step.
            break;
        }
    }
    trainer.save(&ckpt)?;
    bar.finish_and_clear();
    // A finished model gets its STOP threshold from the validation scenes.
    if trainer.done() && val_batch.is_some() {
        crate::stop_calibration::calibrate_model(
            &opts.out,
            &opts.data,
            Split::Val,
            opts.seed,
            crate::stop_calibration::STOP_PRECISION,
        )?;
    }
    Ok(done)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model_inputs::PooledTrajectory;
    use crate::motion::Motion;
    use wmnav_planner::se2::Action;

    /// A split of `cruising` trajectories that cruise and one that turns in
    /// place, 30 frames each, one feature (the frame index).
    fn split(cruising: usize) -> PooledSplit {
        let traj = |v: f64, omega: f64| {
            let a = Action::from_unicycle(v, omega, 0.5)
                .to_array()
                .map(|x| x as f32);
            PooledTrajectory {
                features: (0..30).map(|i| i as f32).collect(),
                actions: vec![a; 29],
                poses: vec![[0.0; 3]; 30],
                frames: 30,
            }
        };
        let mut trajectories: Vec<_> = (0..cruising).map(|_| traj(0.5, 0.0)).collect();
        trajectories.push(traj(0.0, 1.0));
        PooledSplit {
            trajectories,
            n: 1,
            d: 1,
            fingerprint: String::new(),
        }
    }

    /// The share of in-place windows in a batch of 2,000.
    fn in_place_share(w: &mut FeatureWindows) -> f64 {
        let b = w.sample(2000, 4, 3).unwrap();
        let plans: Vec<f32> = b.plan.flatten_all().unwrap().to_vec1().unwrap();
        let n = plans
            .chunks(16)
            .filter(|p| {
                let steps: Vec<[f32; 4]> = p.chunks(4).map(|a| [a[0], a[1], a[2], a[3]]).collect();
                Motion::of(&steps) == Motion::InPlace
            })
            .count();
        n as f64 / 2000.0
    }

    #[test]
    fn balancing_by_motion_draws_the_rare_class_as_often_as_the_common_one() {
        let mut uniform = FeatureWindows::from_split(split(19), 4);
        let mut unset = FeatureWindows::from_split(split(19), 4);
        unset.set_balance_motion(0.0);
        // At 0 the draws are those of a source the option was never set on.
        let (a, b) = (
            uniform.sample(64, 4, 9).unwrap(),
            unset.sample(64, 4, 9).unwrap(),
        );
        let v = |t: &candle_core::Tensor| t.flatten_all().unwrap().to_vec1::<f32>().unwrap();
        assert_eq!(v(&a.context), v(&b.context));
        assert_eq!(v(&a.plan), v(&b.plan));
        // One trajectory in twenty turns in place: about 5 % of uniform draws,
        // about half of fully balanced ones (two classes), a quarter at 0.5.
        let u = in_place_share(&mut uniform);
        assert!((0.03..0.08).contains(&u), "{u}");
        let mut full = FeatureWindows::from_split(split(19), 4);
        full.set_balance_motion(1.0);
        let f = in_place_share(&mut full);
        assert!((0.45..0.55).contains(&f), "{f}");
        let mut half = FeatureWindows::from_split(split(19), 4);
        half.set_balance_motion(0.5);
        let h = in_place_share(&mut half);
        assert!((0.22..0.33).contains(&h), "{h}");
    }
}
