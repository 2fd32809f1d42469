//! The training loop of every recipe: batches of windows from a source,
//! the phase's loss, AdamW with clipping, and checkpoints that resume
//! exactly (weights, optimiser moments, step; all sampling is seeded by the
//! step).

use std::path::Path;

use candle_core::{DType, Device, Result, Tensor};
use candle_nn::{VarBuilder, VarMap};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::act_negatives::ActNegatives;
use super::config::{PredictorConfig, PredictorKind};
use super::losses::{
    info_nce, mcr_loss, permuted_negatives, plan_negatives, planning_cost, pool,
    pooled_direction_loss, prior_plans, rollout_loss, shifted_negatives, steps_loss,
    temporal_orders,
};
use super::perturb::{ar1_noise, perturb, trajectory_distance, MCR_RHO, MCR_SIGMAS};
use super::recipe::{phase_at, schedule_scaled, Objective, Phase, Preset, Recipe};
use super::Predictor;
use crate::nn::{AdamW, AdamWConfig};
use crate::se2::Action;

/// A batch of training windows.
pub struct WindowBatch {
    /// Ground-truth seed `[B, C, N, D]`.
    pub context: Tensor,
    /// Actions between the seed frames `[B, C - 1, 4]`.
    pub past: Tensor,
    /// Actions from the last seed frame on `[B, K, 4]`.
    pub plan: Tensor,
    /// The K frames that follow `[B, K, N, D]`; the last is MCR's goal.
    pub targets: Tensor,
}

/// Where training windows come from (the feature cache, or synthetic data in tests).
pub trait WindowSource {
    /// `batch` windows with horizon `k`, chosen deterministically from `seed`.
    fn sample(&mut self, batch: usize, k: usize, seed: u64) -> Result<WindowBatch>;
}

/// What a checkpoint says about its run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrainerState {
    /// Recipe.
    pub recipe: Recipe,
    /// Preset.
    pub preset: Preset,
    /// Predictor.
    pub config: PredictorConfig,
    /// Optimiser.
    pub optimizer: AdamWConfig,
    /// Steps done.
    pub step: usize,
    /// Seed of sampling and perturbations.
    pub seed: u64,
    /// Encoder whose features the model predicts.
    pub encoder: String,
    /// InfoNCE negatives per element (None: B - 1, as the paper).
    pub act_negatives: Option<usize>,
    /// Where ACT's negatives come from (cyclic shifts across the batch, the
    /// paper's; permutations of each element's own plan; or draws from
    /// CEM's prior). Written as the flags `act_permutation` and
    /// `act_prior` (see [`ActNegatives`]).
    #[serde(flatten)]
    pub act_negative_kind: ActNegatives,
    /// Weight of the InfoNCE term in the ACT objective (the paper's
    /// lambda_act = 0.25, appendix "ACT Hyperparameters"; kept out of
    /// trainer.json at that value, so runs made before it was a setting
    /// read back with it).
    #[serde(
        default = "paper_act_weight",
        skip_serializing_if = "is_paper_act_weight"
    )]
    pub act_weight: f64,
    /// What the MCR phase ranks by: the paper's perturbation distance
    /// (false), or the candidates' end-pose distance to the recorded end
    /// pose, over perturbations and draws from CEM's prior (true; see
    /// [`McrEndPose`]).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub mcr_end_pose: bool,
    /// The MCR phase also ranks the idle plan (no displacement for the K
    /// steps) and anchors its rollout to the last context frame, which is
    /// exact: the scene is static and the actions are the displacements
    /// carried out, so a robot that does not move sees the same view. A
    /// choice the paper leaves open (see [`IDLE_ACTION`]).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub mcr_idle: bool,
    /// Weight of the pooled-direction term
    /// ([`super::losses::pooled_direction_loss`]) added to the rollout and
    /// MCR-anchor losses (0: the paper's loss alone).
    #[serde(default, skip_serializing_if = "crate::is_zero")]
    pub pool_weight: f64,
    /// Share of each batch drawn evenly over the classes of the windows'
    /// recorded motion (backing, still, in place, fast, turning, cruising;
    /// `wmnav_learn::motion`), the rest uniformly over every window (0: every
    /// window uniformly, the paper's). A choice the paper leaves open: the
    /// noisy oracle rarely drives the edges of the motion, where the
    /// privileged pose predictor's plans lose most of their degrees
    /// (docs/table1.md "Training the edges of the motion").
    #[serde(default, skip_serializing_if = "crate::is_zero")]
    pub balance_motion: f64,
    /// Every phase's steps times this (1: the preset's schedule).
    #[serde(default = "one")]
    pub schedule_scale: f64,
    /// Every phase's learning rate times this (1: the preset's schedule).
    #[serde(default = "one")]
    pub lr_scale: f64,
    /// The datasets it was trained on (the main one first).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub training_data: Vec<String>,
    /// Fingerprint of the encoder weights whose features it was trained on
    /// (`Encoder::fingerprint`); None for runs made before it was kept.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub encoder_fingerprint: Option<String>,
}

/// The idle action: no displacement (`dx = dy = 0`, heading change 0 as
/// `sin = 0`, `cos = 1`), what a robot that stands still carries out.
pub const IDLE_ACTION: [f32; 4] = [0.0, 0.0, 0.0, 1.0];

fn one() -> f64 {
    1.0
}

/// The paper's lambda_act (appendix "ACT Hyperparameters": the InfoNCE term's
/// weight, after a 100-step warm-up, temperature 0.1).
pub const PAPER_ACT_WEIGHT: f64 = 0.25;

fn paper_act_weight() -> f64 {
    PAPER_ACT_WEIGHT
}

fn is_paper_act_weight(w: &f64) -> bool {
    *w == PAPER_ACT_WEIGHT
}

/// The end-pose MCR target (a choice the paper leaves open; not its eq. 5
/// labels): besides the perturbations of the recorded plan, the phase ranks
/// [`McrEndPose::PRIOR_DRAWS`] draws from CEM's default prior, the
/// candidates CEM itself compares, and every candidate's distance is where
/// it ends against where the recorded plan ends (position error plus
/// [`McrEndPose::METRES_PER_RADIAN`] x heading error, from the actions
/// alone: odometry, nothing privileged), times [`McrEndPose::SCALE`] so
/// eq. 5's margins stay within the cost's range.
pub struct McrEndPose;

impl McrEndPose {
    /// Prior draws per element.
    pub const PRIOR_DRAWS: usize = 4;
    /// Heading weight of the end-pose distance.
    pub const METRES_PER_RADIAN: f64 = 0.5;
    /// Distance scale before eq. 5's margins (0.5 x |d_i - d_j|, at least 0.02).
    pub const SCALE: f64 = 0.1;

    /// The scaled end-pose distance between two plans.
    pub fn distance(a: &[Action], b: &[Action]) -> f64 {
        let (Some(ea), Some(eb)) = (
            crate::se2::dead_reckon(a).last().copied(),
            crate::se2::dead_reckon(b).last().copied(),
        ) else {
            return 0.0;
        };
        let heading = (ea.theta - eb.theta)
            .sin()
            .atan2((ea.theta - eb.theta).cos());
        Self::SCALE * ((ea.x - eb.x).hypot(ea.y - eb.y) + Self::METRES_PER_RADIAN * heading.abs())
    }
}

/// One step's figures.
#[derive(Clone, Debug, Serialize)]
pub struct StepLog {
    /// Global step (after it).
    pub step: usize,
    /// Phase index.
    pub phase: usize,
    /// Training loss.
    pub loss: f64,
    /// Rollout horizon.
    pub k: usize,
    /// Batch.
    pub batch: usize,
    /// Learning rate.
    pub lr: f64,
    /// Gradient norm before clipping.
    pub grad_norm: f64,
}

/// A model being trained.
pub struct Trainer {
    /// The run's state.
    pub state: TrainerState,
    varmap: VarMap,
    model: Box<dyn Predictor>,
    opt: AdamW,
    phases: Vec<Phase>,
}

fn build(cfg: PredictorConfig, varmap: &VarMap, device: &Device) -> Result<Box<dyn Predictor>> {
    super::build::build(cfg, VarBuilder::from_varmap(varmap, DType::F32, device))
}

/// Re-draws every parameter from a seeded generator, as candle would draw it
/// (its CPU generator cannot be seeded): linear weights and biases uniform in
/// +-1/sqrt(fan_in), position tables N(0, 0.02), AdaLN-Zero layers left at
/// zero, and, for a predictor of the change (`delta`), the output layer at
/// zero too, so the untrained model copies the last frame. Tests that build a
/// predictor by hand call it too, so their weights do not change from run to run.
pub fn seeded_init(varmap: &VarMap, seed: u64, zero_out: bool) -> Result<()> {
    let data = varmap.data().lock().expect("varmap lock");
    let mut names: Vec<&String> = data.keys().collect();
    names.sort();
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x1417);
    for name in names {
        let var = &data[name];
        let dims = var.as_tensor().dims().to_vec();
        let n: usize = dims.iter().product();
        let is_ada = name.split('.').any(|p| p == "ada" || p == "final_ada");
        if is_ada {
            continue;
        }
        if zero_out && name.starts_with("out.") {
            var.set(&var.as_tensor().zeros_like()?)?;
            continue;
        }
        let values: Vec<f32> = if name.ends_with("pos") {
            (0..n)
                .map(|_| (crate::unicycle_prior::gaussian(&mut rng) * 0.02) as f32)
                .collect()
        } else {
            let fan_in = if name.ends_with("weight") {
                dims.get(1).copied().unwrap_or(1)
            } else {
                let w = name.trim_end_matches("bias").to_string() + "weight";
                data.get(&w)
                    .and_then(|t| t.as_tensor().dims().get(1).copied())
                    .unwrap_or(1)
            };
            let bound = 1.0 / (fan_in as f64).sqrt();
            (0..n)
                .map(|_| rand::RngExt::random_range(&mut rng, -bound..bound) as f32)
                .collect()
        };
        var.set(&Tensor::from_vec(values, dims, var.as_tensor().device())?)?;
    }
    Ok(())
}

fn named_vars(varmap: &VarMap) -> Vec<(String, candle_core::Var)> {
    varmap
        .data()
        .lock()
        .expect("varmap lock")
        .iter()
        .map(|(k, v)| (k.clone(), v.clone()))
        .collect()
}

impl Trainer {
    /// A fresh run; the initial weights follow `state.seed`.
    pub fn new(state: TrainerState, device: &Device) -> Result<Self> {
        let varmap = VarMap::new();
        let model = build(state.config, &varmap, device)?;
        let zero_out = state.config.delta && state.config.kind == PredictorKind::AdaLn;
        seeded_init(&varmap, state.seed, zero_out)?;
        let opt = AdamW::new(named_vars(&varmap), state.optimizer)?;
        let phases = schedule_scaled(state.recipe, state.preset, state.schedule_scale);
        Ok(Trainer {
            state,
            varmap,
            model,
            opt,
            phases,
        })
    }

    /// The model.
    pub fn model(&self) -> &dyn Predictor {
        self.model.as_ref()
    }

    /// Total steps of the recipe.
    pub fn total_steps(&self) -> usize {
        self.phases.iter().map(|p| p.steps).sum()
    }

    /// Whether the schedule is finished.
    pub fn done(&self) -> bool {
        self.state.step >= self.total_steps()
    }

    /// Starts the schedule at `step` (e.g. MCR from a Base checkpoint).
    pub fn set_step(&mut self, step: usize) {
        self.state.step = step;
    }

    /// The loss of a phase's objective on a batch.
    pub fn loss(&self, b: &WindowBatch, phase: &Phase, step: usize) -> Result<Tensor> {
        let m = self.model.as_ref();
        match phase.objective {
            Objective::Rollout => {
                if self.state.pool_weight == 0.0 {
                    return rollout_loss(m, &b.context, &b.past, &b.plan, &b.targets);
                }
                let pred = m.rollout(&b.context, &b.past, &b.plan)?;
                self.with_pooled_term(steps_loss(&pred, &b.targets)?, &pred, &b.targets)
            }
            Objective::L2 => {
                let pred = m.rollout(&b.context, &b.past, &b.plan)?;
                (pred - &b.targets)?.sqr()?.mean_all()
            }
            Objective::RolloutAct => {
                let pred = m.rollout(&b.context, &b.past, &b.plan)?;
                let k = phase.k;
                let loss = steps_loss(&pred, &b.targets)?;
                if step < 100 {
                    return Ok(loss);
                }
                let bsz = b.plan.dim(0)?;
                let n_neg = self
                    .state
                    .act_negatives
                    .unwrap_or(bsz - 1)
                    .min(bsz - 1)
                    .max(1);
                let last = |p: &Tensor| p.narrow(1, k - 1, 1)?.squeeze(1);
                let positive = pool(&last(&pred)?)?;
                let goal = pool(&last(&b.targets)?)?;
                let windows = (&b.context, &b.past, &b.plan);
                let negs = match self.state.act_negative_kind {
                    ActNegatives::Prior => {
                        // Each window under plans drawn from CEM's prior, from the step's seed.
                        let mut rng = ChaCha8Rng::seed_from_u64(
                            self.state.seed ^ (step as u64).wrapping_mul(0x85eb_ca6b) ^ 0x9a1,
                        );
                        let prior = crate::unicycle_prior::UnicyclePrior::default();
                        let plans = prior_plans(&prior, &mut rng, n_neg * bsz, k, b.plan.device())?;
                        plan_negatives(m, (&b.context, &b.past), &plans)?
                    }
                    ActNegatives::Permutation => {
                        // Each window under reorderings of its own plan, drawn from the step's seed.
                        let mut rng = ChaCha8Rng::seed_from_u64(
                            self.state.seed ^ (step as u64).wrapping_mul(0x85eb_ca6b) ^ 0xac7,
                        );
                        let orders = temporal_orders(bsz, k, n_neg, &mut rng);
                        permuted_negatives(m, windows, &orders)?
                    }
                    ActNegatives::Cyclic => shifted_negatives(m, windows, n_neg)?,
                };
                loss + (info_nce(&goal, &positive, &negs, 0.1)? * self.state.act_weight)?
            }
            Objective::Mcr => {
                let bsz = b.plan.dim(0)?;
                let k = b.plan.dim(1)?;
                let plan: Vec<Vec<[f32; 4]>> = b
                    .plan
                    .to_vec3()?
                    .into_iter()
                    .map(|e| e.into_iter().map(|a| [a[0], a[1], a[2], a[3]]).collect())
                    .collect();
                let mut rng = ChaCha8Rng::seed_from_u64(
                    self.state.seed ^ (step as u64).wrapping_mul(0x9e37_79b9),
                );
                let end_pose = self.state.mcr_end_pose;
                let draws = if end_pose { McrEndPose::PRIOR_DRAWS } else { 0 };
                let prior = crate::unicycle_prior::UnicyclePrior::default();
                let gts: Vec<Vec<Action>> = plan
                    .iter()
                    .map(|seq| {
                        seq.iter()
                            .map(|a| {
                                Action::from_array([
                                    a[0] as f64,
                                    a[1] as f64,
                                    a[2] as f64,
                                    a[3] as f64,
                                ])
                            })
                            .collect()
                    })
                    .collect();
                let mut plans = vec![b.plan.clone()];
                let idle = usize::from(self.state.mcr_idle);
                let mut dists = vec![vec![0.0; MCR_SIGMAS.len() + draws + idle + 1]; bsz];
                for (si, &sigma) in MCR_SIGMAS.iter().enumerate() {
                    let mut rows = Vec::with_capacity(bsz * k * 4);
                    for (e, gt) in gts.iter().enumerate() {
                        let p = perturb(gt, &ar1_noise(&mut rng, k, sigma, MCR_RHO));
                        dists[e][si + 1] = if end_pose {
                            McrEndPose::distance(&p, gt)
                        } else {
                            trajectory_distance(&p, gt)
                        };
                        rows.extend(p.iter().flat_map(|a| a.to_array().map(|v| v as f32)));
                    }
                    plans.push(Tensor::from_vec(rows, (bsz, k, 4), b.plan.device())?);
                }
                for di in 0..draws {
                    let mut rows = Vec::with_capacity(bsz * k * 4);
                    for (e, gt) in gts.iter().enumerate() {
                        let p = prior.sample(&mut rng, k);
                        dists[e][MCR_SIGMAS.len() + 1 + di] = McrEndPose::distance(&p, gt);
                        rows.extend(p.iter().flat_map(|a| a.to_array().map(|v| v as f32)));
                    }
                    plans.push(Tensor::from_vec(rows, (bsz, k, 4), b.plan.device())?);
                }
                if idle == 1 {
                    let still = vec![Action::from_array(IDLE_ACTION.map(f64::from)); k];
                    for (e, gt) in gts.iter().enumerate() {
                        dists[e][MCR_SIGMAS.len() + 1 + draws] = if end_pose {
                            McrEndPose::distance(&still, gt)
                        } else {
                            trajectory_distance(&still, gt)
                        };
                    }
                    let rows = IDLE_ACTION.repeat(bsz * k);
                    plans.push(Tensor::from_vec(rows, (bsz, k, 4), b.plan.device())?);
                }
                let m_count = plans.len();
                let all = Tensor::cat(&plans, 0)?;
                let rep = |t: &Tensor| Tensor::cat(&vec![t.clone(); m_count], 0);
                let pred = m.rollout(&rep(&b.context)?, &rep(&b.past)?, &all)?;
                let gt_pred = pred.narrow(0, 0, bsz)?;
                let anchor =
                    self.with_pooled_term(steps_loss(&gt_pred, &b.targets)?, &gt_pred, &b.targets)?;
                let goal = b.targets.narrow(1, k - 1, 1)?.squeeze(1)?;
                let finals = pred.narrow(1, k - 1, 1)?.squeeze(1)?;
                let costs = planning_cost(&finals, &rep(&goal)?)?
                    .reshape((m_count, bsz))?
                    .t()?;
                let anchor = if idle == 1 {
                    // Standing still leaves the view as it is: the idle rollout's target
                    // is the last context frame at every step.
                    let c = b.context.dim(1)?;
                    let still = b
                        .context
                        .narrow(1, c - 1, 1)?
                        .broadcast_as(b.targets.shape())?;
                    let idle_pred = pred.narrow(0, (m_count - 1) * bsz, bsz)?;
                    (anchor + steps_loss(&idle_pred, &still.contiguous()?)?)?
                } else {
                    anchor
                };
                anchor + mcr_loss(&costs, &dists)?
            }
        }
    }

    /// `loss` plus the pooled-direction term at the run's weight.
    fn with_pooled_term(&self, loss: Tensor, pred: &Tensor, targets: &Tensor) -> Result<Tensor> {
        if self.state.pool_weight == 0.0 {
            return Ok(loss);
        }
        loss + (pooled_direction_loss(pred, targets)? * self.state.pool_weight)?
    }

    /// One optimisation step on a batch drawn from `src`; None when the schedule is done.
    pub fn train_step(&mut self, src: &mut dyn WindowSource) -> Result<Option<StepLog>> {
        let step = self.state.step;
        let Some((pi, phase)) = phase_at(&self.phases, step) else {
            return Ok(None);
        };
        let phase_start: usize = self.phases[..pi].iter().map(|p| p.steps).sum();
        let lr = phase.lr_at(step - phase_start) * self.state.lr_scale;
        let batch = src.sample(
            phase.batch,
            phase.k,
            self.state.seed ^ (step as u64).wrapping_mul(0x2545_f491_4f6c_dd1d),
        )?;
        let loss = self.loss(&batch, &phase, step)?;
        let grads = loss.backward()?;
        let grad_norm = self.opt.step(&grads, lr)?;
        self.state.step += 1;
        Ok(Some(StepLog {
            step: self.state.step,
            phase: pi,
            loss: loss.to_scalar::<f32>()? as f64,
            k: phase.k,
            batch: phase.batch,
            lr,
            grad_norm,
        }))
    }

    /// The rollout loss on a batch without training (validation).
    pub fn eval_loss(&self, b: &WindowBatch) -> Result<f64> {
        rollout_loss(
            self.model.as_ref(),
            &b.context,
            &b.past,
            &b.plan,
            &b.targets,
        )?
        .to_scalar::<f32>()
        .map(|v| v as f64)
    }

    /// Replaces the weights with those of a checkpoint folder (same predictor shape).
    pub fn copy_weights_from(&mut self, dir: &Path) -> Result<()> {
        self.varmap.load(dir.join("weights.safetensors"))
    }

    /// Writes `dir/weights.safetensors`, `dir/optimizer.safetensors` and
    /// `dir/trainer.json`, whole or not at all ([`crate::nn::replace_folder`]).
    pub fn save(&self, dir: &Path) -> Result<()> {
        crate::nn::replace_folder(dir, |dir| {
            self.varmap.save(dir.join("weights.safetensors"))?;
            candle_core::safetensors::save(&self.opt.state(), dir.join("optimizer.safetensors"))?;
            crate::nn::save_state(&dir.join("trainer.json"), &self.state)
        })
    }

    /// Reads a checkpoint written by `save`.
    pub fn load(dir: &Path, device: &Device) -> Result<Self> {
        let state: TrainerState = crate::nn::load_state(&dir.join("trainer.json"))?;
        let mut t = Trainer::new(state.clone(), device)?;
        t.varmap.load(dir.join("weights.safetensors"))?;
        let opt_state = candle_core::safetensors::load(dir.join("optimizer.safetensors"), device)?;
        t.opt.load_state(&opt_state, state.step)?;
        t.state = state;
        Ok(t)
    }
}

#[cfg(test)]
mod end_pose_tests {
    use super::*;

    #[test]
    fn the_end_pose_distance_reads_where_plans_end_not_how() {
        let dt = 0.5;
        let straight: Vec<Action> = (0..4)
            .map(|_| Action::from_unicycle(1.0, 0.0, dt))
            .collect();
        assert_eq!(McrEndPose::distance(&straight, &straight), 0.0);
        // The same end point by another path (a detour left and back): distance 0.
        let (l, r) = (
            Action::from_unicycle(1.0, 1.0, dt),
            Action::from_unicycle(1.0, -1.0, dt),
        );
        let zigzag = [l, r, r, l];
        let zz_end = *crate::se2::dead_reckon(&zigzag).last().unwrap();
        assert!(zz_end.theta.abs() < 1e-9 && zz_end.y.abs() < 1e-9);
        assert!(McrEndPose::distance(&zigzag, &zigzag) == 0.0);
        assert!(crate::wm::perturb::trajectory_distance(&zigzag, &straight) > 0.0);
        // Stopping half-way: 1 m short of the end, scaled.
        let half: Vec<Action> = (0..4)
            .map(|i| Action::from_unicycle(if i < 2 { 1.0 } else { 0.0 }, 0.0, dt))
            .collect();
        let d = McrEndPose::distance(&half, &straight);
        assert!((d - McrEndPose::SCALE * 1.0).abs() < 1e-9, "{d}");
        // A heading error alone counts METRES_PER_RADIAN per radian.
        let mut turned = straight.clone();
        turned.push(Action::from_unicycle(0.0, 1.0, dt));
        let mut still = straight.clone();
        still.push(Action::from_unicycle(0.0, 0.0, dt));
        let d = McrEndPose::distance(&turned, &still);
        let want = McrEndPose::SCALE * McrEndPose::METRES_PER_RADIAN * 0.5;
        assert!((d - want).abs() < 1e-9, "{d} vs {want}");
    }
}
