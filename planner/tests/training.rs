//! Training: every recipe steps and lowers nothing to NaN, checkpoints
//! round-trip to identical outputs, and a resumed run equals an uninterrupted one.

use candle_core::{Device, Result, Tensor};
use wmnav_planner::nn::AdamWConfig;
use wmnav_planner::wm::recipe::{Preset, Recipe, RECIPE_NAMES};
use wmnav_planner::wm::trainer::{
    Trainer, TrainerState, WindowBatch, WindowSource, PAPER_ACT_WEIGHT,
};
use wmnav_planner::wm::{ActNegatives, PredictorConfig, PredictorKind};

/// Windows of a point moving along random directions, seen through a fixed random feature map.
struct Synthetic;

fn uniform(n: usize, seed: u64) -> Vec<f32> {
    let mut s = seed | 1;
    (0..n)
        .map(|_| {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            ((s >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
        })
        .collect()
}

impl WindowSource for Synthetic {
    fn sample(&mut self, batch: usize, k: usize, seed: u64) -> Result<WindowBatch> {
        synthetic(batch, k, uniform(batch, seed))
    }
}

/// [`Synthetic`] whose point always moves fast (speeds 2-3 in either
/// direction): no window stands still, so idle is never in its data.
struct AlwaysMoving;

impl WindowSource for AlwaysMoving {
    fn sample(&mut self, batch: usize, k: usize, seed: u64) -> Result<WindowBatch> {
        let steps = uniform(batch, seed)
            .into_iter()
            .map(|u| u.signum() * (2.0 + u.abs()))
            .collect();
        synthetic(batch, k, steps)
    }
}

fn synthetic(batch: usize, k: usize, steps: Vec<f32>) -> Result<WindowBatch> {
    {
        let (c, n, d) = (3, 4, 8);
        let basis = Tensor::from_vec(uniform(n * d, 99), (n, d), &Device::Cpu)?;
        debug_assert_eq!(steps.len(), batch);
        let mut feats = Vec::new();
        let mut acts = Vec::new();
        for &st in &steps {
            let frames = (0..c + k)
                .map(|t| (basis.clone() * (st as f64 * t as f64 * 0.3))?.sin())
                .collect::<Result<Vec<_>>>()?;
            feats.push(Tensor::stack(&frames, 0)?);
            let a: Vec<f32> = (0..c + k - 1)
                .flat_map(|_| [0.3 * st, 0.0, 0.0, 1.0])
                .collect();
            acts.push(Tensor::from_vec(a, (c + k - 1, 4), &Device::Cpu)?);
        }
        let (f, a) = (Tensor::stack(&feats, 0)?, Tensor::stack(&acts, 0)?);
        Ok(WindowBatch {
            context: f.narrow(1, 0, c)?,
            past: a.narrow(1, 0, c - 1)?,
            plan: a.narrow(1, c - 1, k)?,
            targets: f.narrow(1, c, k)?,
        })
    }
}

fn state(recipe: Recipe) -> TrainerState {
    let kind = if recipe == Recipe::DinoWm {
        PredictorKind::DinoWm
    } else {
        PredictorKind::AdaLn
    };
    TrainerState {
        recipe,
        preset: Preset::Cpu,
        config: PredictorConfig {
            kind,
            feat_dim: 8,
            grid: (2, 2),
            context: 3,
            dim: 16,
            depth: 1,
            heads: 2,
            mlp_ratio: 2,
            action_embed: 10,
            delta: false,
            action_norm: None,
        },
        optimizer: AdamWConfig::default(),
        step: 0,
        seed: 5,
        encoder: "synthetic".into(),
        act_negatives: Some(3),
        act_negative_kind: ActNegatives::Cyclic,
        act_weight: PAPER_ACT_WEIGHT,
        mcr_end_pose: false,
        mcr_idle: false,
        pool_weight: 0.0,
        balance_motion: 0.0,
        schedule_scale: 1.0,
        lr_scale: 1.0,
        training_data: Vec::new(),
        encoder_fingerprint: None,
    }
}

fn outputs(t: &Trainer) -> Vec<f32> {
    let b = Synthetic.sample(2, 2, 1234).unwrap();
    t.model()
        .rollout(&b.context, &b.past, &b.plan)
        .unwrap()
        .flatten_all()
        .unwrap()
        .to_vec1()
        .unwrap()
}

#[test]
fn every_recipe_trains_a_step() {
    for name in RECIPE_NAMES {
        let recipe: Recipe = name.parse().unwrap();
        let mut t = Trainer::new(state(recipe), &Device::Cpu).unwrap();
        // Enter each recipe's last phase (MCR, or ACT past its warm-up) as well as its first.
        let total = t.total_steps();
        for start in [0, total - 1] {
            t.set_step(start);
            let log = t.train_step(&mut Synthetic).unwrap().unwrap();
            assert!(
                log.loss.is_finite() && log.grad_norm.is_finite(),
                "{name}: {log:?}"
            );
        }
        assert!(t.done());
        assert!(t.train_step(&mut Synthetic).unwrap().is_none());
    }
}

#[test]
fn act_with_permutation_or_prior_negatives_trains_otherwise_than_cyclic() {
    // The first step of the cpu schedule's second phase (K = 4), past the 100-step warm-up.
    let second = wmnav_planner::wm::recipe::schedule(Recipe::Act, Preset::Cpu)[0].steps;
    assert!(second > 100);
    let run = |kind: ActNegatives| {
        let mut s = state(Recipe::Act);
        s.act_negative_kind = kind;
        let mut t = Trainer::new(s, &Device::Cpu).unwrap();
        t.set_step(second);
        let mut losses = Vec::new();
        for _ in 0..3 {
            let log = t.train_step(&mut Synthetic).unwrap().unwrap();
            assert!(log.loss.is_finite() && log.k == 4, "{log:?}");
            losses.push(log.loss);
        }
        (losses, outputs(&t))
    };
    let (cyclic, cyclic_out) = run(ActNegatives::Cyclic);
    let (permuted, permuted_out) = run(ActNegatives::Permutation);
    let (prior, prior_out) = run(ActNegatives::Prior);
    // Each flag reaches the loss: the same model, data and steps train otherwise.
    assert_ne!(cyclic, permuted);
    assert_ne!(cyclic_out, permuted_out);
    assert_ne!(cyclic, prior);
    assert_ne!(permuted, prior);
    assert_ne!(cyclic_out, prior_out);
    // And the permutations and prior draws come from the seed: a second run is the same.
    assert_eq!(run(ActNegatives::Permutation), (permuted, permuted_out));
    assert_eq!(run(ActNegatives::Prior), (prior, prior_out));
    // trainer.json keeps the flags earlier runs wrote: prior negatives only
    // when chosen, and a record with both set is refused when read.
    let json = serde_json::to_value(state(Recipe::Act)).unwrap();
    assert!(json.get("act_prior").is_none(), "{json}");
    assert_eq!(json["act_permutation"], false, "{json}");
    let mut s = state(Recipe::Act);
    s.act_negative_kind = ActNegatives::Prior;
    let back: TrainerState = serde_json::from_value(serde_json::to_value(&s).unwrap()).unwrap();
    assert_eq!(back, s);
    let mut both = serde_json::to_value(&s).unwrap();
    both["act_permutation"] = true.into();
    let err = serde_json::from_value::<TrainerState>(both).unwrap_err();
    assert!(err.to_string().contains("not both"), "{err}");
}

/// An ACT trainer after a few steps, so that the zero-initialised action
/// pathway is open and different plans predict differently.
fn act_trainer_with_open_actions() -> Trainer {
    let mut t = Trainer::new(state(Recipe::Act), &Device::Cpu).unwrap();
    for _ in 0..5 {
        t.train_step(&mut Synthetic).unwrap();
    }
    t
}

#[test]
fn plan_negatives_are_each_plans_own_rollout() {
    use wmnav_planner::wm::losses::{plan_negatives, prior_plans};
    let t = act_trainer_with_open_actions();
    let (bsz, k, n) = (3, 3, 2);
    let b = Synthetic.sample(bsz, k, 78).unwrap();
    let prior = wmnav_planner::unicycle_prior::UnicyclePrior::default();
    let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(4);
    let plans = prior_plans(&prior, &mut rng, n * bsz, k, &Device::Cpu).unwrap();
    let m = t.model();
    let batched = plan_negatives(m, (&b.context, &b.past), &plans).unwrap();
    assert_eq!(batched.dims(), &[bsz, n, 8]);
    for j in 0..n {
        let own = plans.narrow(0, j * bsz, bsz).unwrap();
        let one = last_pooled(&m.rollout(&b.context, &b.past, &own).unwrap());
        let negative = batched.narrow(1, j, 1).unwrap().squeeze(1).unwrap();
        let diff = max_abs_diff(&one, &negative);
        assert!(diff < 1e-5, "negative {j}: {diff}");
    }
    // The two draws end apart, and a plan count that is not a multiple of the windows is refused.
    let (a, c) = (
        batched.narrow(1, 0, 1).unwrap().squeeze(1).unwrap(),
        batched.narrow(1, 1, 1).unwrap().squeeze(1).unwrap(),
    );
    assert!(max_abs_diff(&a, &c) > 1e-6);
    assert!(plan_negatives(m, (&b.context, &b.past), &plans.narrow(0, 0, 4).unwrap()).is_err());
}

#[test]
fn act_weight_scales_the_infonce_term_and_is_kept_with_the_run() {
    let phases = wmnav_planner::wm::recipe::schedule(Recipe::Act, Preset::Cpu);
    let (phase, step) = (&phases[1], phases[0].steps);
    assert!(step > 100, "past the InfoNCE warm-up");
    let b = Synthetic.sample(4, phase.k, 77).unwrap();
    let loss = |w: f64| {
        let mut s = state(Recipe::Act);
        s.act_weight = w;
        // The same seed: the same initial weights for every weight.
        let t = Trainer::new(s, &Device::Cpu).unwrap();
        t.loss(&b, phase, step).unwrap().to_scalar::<f32>().unwrap() as f64
    };
    let (none, paper, one) = (loss(0.0), loss(PAPER_ACT_WEIGHT), loss(1.0));
    // The InfoNCE term is positive and enters linearly with its weight.
    assert!(paper > none, "{paper} vs {none}");
    let term = one - none;
    assert!(
        ((paper - none) - PAPER_ACT_WEIGHT * term).abs() < 1e-4 * term.max(1e-3),
        "{none} {paper} {one}"
    );
    // Saved with the run when it is not the paper's; a run saved before the
    // setting existed (no field) reads back with the paper's weight.
    let mut s = state(Recipe::Act);
    s.act_weight = 1.0;
    let json = serde_json::to_value(&s).unwrap();
    assert_eq!(json["act_weight"], 1.0);
    let paper_json = serde_json::to_value(state(Recipe::Act)).unwrap();
    assert!(paper_json.get("act_weight").is_none());
    let back: TrainerState = serde_json::from_value(paper_json).unwrap();
    assert_eq!(back.act_weight, PAPER_ACT_WEIGHT);
}

#[test]
fn permutation_negatives_are_the_windows_own_plans_reordered() {
    use wmnav_planner::wm::losses::{permuted_negatives, temporal_orders};
    let t = act_trainer_with_open_actions();
    let (bsz, k, n) = (5, 3, 2);
    let mut b = Synthetic.sample(bsz, k, 77).unwrap();
    // Synthetic windows repeat one action; make every step of a plan differ.
    let ramp: Vec<f32> = (0..bsz * k)
        .flat_map(|i| [0.1 * (i % k) as f32, 0.05 * (i % k) as f32, 0.0, 0.0])
        .collect();
    b.plan = (&b.plan + Tensor::from_vec(ramp, (bsz, k, 4), &Device::Cpu).unwrap()).unwrap();
    let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(3);
    let orders = temporal_orders(bsz, k, n, &mut rng);
    for order in &orders {
        for o in order {
            let mut sorted = o.clone();
            sorted.sort();
            assert_eq!(sorted, vec![0, 1, 2], "{o:?} is not a permutation");
            assert_ne!(o, &vec![0, 1, 2], "the recorded order is the positive");
        }
    }
    let m = t.model();
    let batched = permuted_negatives(m, (&b.context, &b.past, &b.plan), &orders).unwrap();
    assert_eq!(batched.dims(), &[bsz, n, 8]);
    let plan: Vec<Vec<Vec<f32>>> = b.plan.to_vec3().unwrap();
    for (j, order) in orders.iter().enumerate() {
        let reordered: Vec<f32> = order
            .iter()
            .enumerate()
            .flat_map(|(e, o)| {
                o.iter()
                    .flat_map(|&s| plan[e][s].clone())
                    .collect::<Vec<_>>()
            })
            .collect();
        let reordered = Tensor::from_vec(reordered, (bsz, k, 4), &Device::Cpu).unwrap();
        let one = last_pooled(&m.rollout(&b.context, &b.past, &reordered).unwrap());
        let negative = batched.narrow(1, j, 1).unwrap().squeeze(1).unwrap();
        let diff = max_abs_diff(&one, &negative);
        assert!(diff < 1e-5, "negative {j}: {diff}");
    }
    // Another order of the same actions ends elsewhere.
    let pos = last_pooled(&m.rollout(&b.context, &b.past, &b.plan).unwrap());
    let first = batched.narrow(1, 0, 1).unwrap().squeeze(1).unwrap();
    assert!(max_abs_diff(&pos, &first) > 1e-6);
}

#[test]
fn a_resumed_run_equals_an_uninterrupted_one() {
    let dir = std::env::temp_dir().join(format!("wmnav-train-resume-{}", std::process::id()));
    let mut a = Trainer::new(state(Recipe::Mcr), &Device::Cpu).unwrap();
    for _ in 0..6 {
        a.train_step(&mut Synthetic).unwrap();
    }
    let mut b = Trainer::new(state(Recipe::Mcr), &Device::Cpu).unwrap();
    for _ in 0..3 {
        b.train_step(&mut Synthetic).unwrap();
    }
    b.save(&dir).unwrap();
    // A checkpoint reloads to the same outputs.
    let mut c = Trainer::load(&dir, &Device::Cpu).unwrap();
    assert_eq!(outputs(&b), outputs(&c));
    assert_eq!(c.state.step, 3);
    for _ in 0..3 {
        c.train_step(&mut Synthetic).unwrap();
    }
    assert_eq!(outputs(&a), outputs(&c));
    // And training changed the model.
    let fresh = Trainer::new(state(Recipe::Mcr), &Device::Cpu).unwrap();
    assert_ne!(outputs(&fresh), outputs(&a));
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The pooled last prediction `[B, D]` of a rollout `[B, K, N, D]`.
fn last_pooled(pred: &Tensor) -> Tensor {
    let k = pred.dim(1).unwrap();
    wmnav_planner::wm::losses::pool(&pred.narrow(1, k - 1, 1).unwrap().squeeze(1).unwrap()).unwrap()
}

/// The largest absolute difference of two tensors of one shape.
fn max_abs_diff(a: &Tensor, b: &Tensor) -> f32 {
    (a - b)
        .unwrap()
        .abs()
        .unwrap()
        .max_all()
        .unwrap()
        .to_scalar::<f32>()
        .unwrap()
}

#[test]
fn act_negatives_in_one_rollout_equal_one_rollout_per_shift() {
    use wmnav_planner::wm::losses::shifted_negatives;
    let mut t = Trainer::new(state(Recipe::Act), &Device::Cpu).unwrap();
    // A few steps, so that the zero-initialised action pathway is open.
    for _ in 0..5 {
        t.train_step(&mut Synthetic).unwrap();
    }
    let b = Synthetic.sample(5, 3, 77).unwrap();
    let m = t.model();
    let n = 3;
    let batched = shifted_negatives(m, (&b.context, &b.past, &b.plan), n).unwrap();
    assert_eq!(batched.dims(), &[5, n, 8]);
    let negative = |s: usize| batched.narrow(1, s - 1, 1).unwrap().squeeze(1).unwrap();
    for s in 1..=n {
        let shifted = Tensor::cat(
            &[
                b.plan.narrow(0, s, 5 - s).unwrap(),
                b.plan.narrow(0, 0, s).unwrap(),
            ],
            0,
        )
        .unwrap();
        let one = last_pooled(&m.rollout(&b.context, &b.past, &shifted).unwrap());
        let diff = max_abs_diff(&one, &negative(s));
        assert!(diff < 1e-5, "shift {s}: {diff}");
    }
    // The negatives differ from the positive (the plans are not all the same).
    let pos = last_pooled(&m.rollout(&b.context, &b.past, &b.plan).unwrap());
    assert!(max_abs_diff(&pos, &negative(1)) > 1e-6);
}

/// Mean squared error of the model's rollout under the idle plan against
/// the last context frame held for every step (what a robot that does not
/// move sees), on a fixed batch.
fn idle_error(t: &Trainer) -> f32 {
    let b = AlwaysMoving.sample(8, 2, 777).unwrap();
    let (bsz, k) = (b.plan.dim(0).unwrap(), b.plan.dim(1).unwrap());
    let idle: Vec<f32> = wmnav_planner::wm::trainer::IDLE_ACTION.repeat(bsz * k);
    let idle = Tensor::from_vec(idle, (bsz, k, 4), &Device::Cpu).unwrap();
    let pred = t.model().rollout(&b.context, &b.past, &idle).unwrap();
    let c = b.context.dim(1).unwrap();
    let still = b
        .context
        .narrow(1, c - 1, 1)
        .unwrap()
        .broadcast_as(pred.shape())
        .unwrap();
    (pred - still)
        .unwrap()
        .sqr()
        .unwrap()
        .mean_all()
        .unwrap()
        .to_scalar()
        .unwrap()
}

#[test]
fn mcr_with_the_idle_plan_learns_that_standing_still_keeps_the_view() {
    let run = |idle: bool| {
        let mut s = state(Recipe::Mcr);
        s.mcr_idle = idle;
        // Predicting the change from the last frame (the shipped setting): the
        // model starts as a copy of it, and the data teaches it that plans move.
        s.config.delta = true;
        s.lr_scale = 30.0; // the MCR phase's learning rate is set for a trained model
        let mut t = Trainer::new(s, &Device::Cpu).unwrap();
        let total = t.total_steps();
        t.set_step(total - 60);
        let before = idle_error(&t);
        while t.train_step(&mut AlwaysMoving).unwrap().is_some() {}
        (before, idle_error(&t))
    };
    let (before, plain) = run(false);
    let (same_init, with_idle) = run(true);
    assert_eq!(before, same_init, "both runs start from the same weights");
    eprintln!(
        "idle rollout error: {with_idle} with the idle plan, {plain} without (from {before})"
    );
    assert!(
        with_idle < 0.5 * plain,
        "idle rollout error: {with_idle} with the idle plan, {plain} without (from {before})"
    );
}
