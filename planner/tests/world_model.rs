//! The world model on synthetic tensors: every parameter gets a gradient,
//! rollouts equal repeated single steps (DINO-WM) or one pass over the
//! whole sequence (the AdaLN KV cache), batched rollouts equal per-sample ones, the frame-causal mask holds, the
//! MCR loss matches hand-computed values, AR(1) noise has its correlation,
//! and a tiny model overfits a tiny dataset.

use candle_core::{DType, Device, Tensor, Var};
use candle_nn::{Optimizer, ParamsAdamW, VarBuilder, VarMap};
use wmnav_planner::wm::losses::{
    info_nce, mcr_loss, planning_cost, pool, pooled_direction_loss, rollout_loss,
};
use wmnav_planner::wm::perturb::{ar1_noise, MCR_RHO};
use wmnav_planner::wm::trainer::seeded_init;
use wmnav_planner::wm::{
    AdaLnPredictor, DinoWmPredictor, Predictor, PredictorConfig, PredictorKind,
};

fn tiny(kind: PredictorKind) -> PredictorConfig {
    PredictorConfig {
        kind,
        feat_dim: 8,
        grid: (2, 2),
        context: 3,
        dim: 24,
        depth: 2,
        heads: 2,
        mlp_ratio: 2,
        action_embed: 10,
        delta: false,
        action_norm: None,
    }
}

fn build(cfg: PredictorConfig, map: &VarMap) -> Box<dyn Predictor> {
    let vb = VarBuilder::from_varmap(map, DType::F32, &Device::Cpu);
    let m: Box<dyn Predictor> = match cfg.kind {
        PredictorKind::AdaLn => Box::new(AdaLnPredictor::new(cfg, vb).unwrap()),
        PredictorKind::DinoWm => Box::new(DinoWmPredictor::new(cfg, vb).unwrap()),
    };
    // candle's own initialiser draws from an unseeded generator: without
    // this, every run of these tests checks different weights.
    seeded_init(map, 7, false).unwrap();
    m
}

fn randn(shape: &[usize], seed: u64) -> Tensor {
    let n: usize = shape.iter().product();
    let mut s = seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) | 1;
    let v: Vec<f32> = (0..n)
        .map(|_| {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            ((s >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
        })
        .collect();
    Tensor::from_vec(v, shape, &Device::Cpu).unwrap()
}

fn max_abs(t: &Tensor) -> f32 {
    t.abs()
        .unwrap()
        .flatten_all()
        .unwrap()
        .max(0)
        .unwrap()
        .to_scalar::<f32>()
        .unwrap()
}

/// Every trainable parameter gets a non-zero gradient from `loss`, after one
/// optimiser step (AdaLN-Zero gates start at zero, which blocks the first gradient by design).
fn assert_all_gradients(kind: PredictorKind, loss: &dyn Fn(&dyn Predictor) -> Tensor) {
    let map = VarMap::new();
    let model = build(tiny(kind), &map);
    let vars: Vec<Var> = map.all_vars();
    let mut opt = candle_nn::AdamW::new(
        vars.clone(),
        ParamsAdamW {
            lr: 1e-2,
            ..Default::default()
        },
    )
    .unwrap();
    opt.backward_step(&loss(model.as_ref())).unwrap();
    let grads = loss(model.as_ref()).backward().unwrap();
    let data = map.data().lock().unwrap();
    for (name, var) in data.iter() {
        let g = grads
            .get(var.as_tensor())
            .unwrap_or_else(|| panic!("{kind:?}: no gradient for {name}"));
        assert!(max_abs(g) > 0.0, "{kind:?}: zero gradient for {name}");
        // The fused q, k, v projection: each third needs its own gradient, or an op
        // without a backward pass in the attention (softmax_last_dim, sdpa) would hide behind v.
        if name.ends_with("qkv.weight") {
            let rows = g.dim(0).unwrap() / 3;
            for (i, part) in ["q", "k", "v"].iter().enumerate() {
                assert!(
                    max_abs(&g.narrow(0, i * rows, rows).unwrap()) > 0.0,
                    "{kind:?}: zero gradient for the {part} rows of {name}"
                );
            }
        }
    }
}

#[test]
fn every_parameter_gets_a_gradient_under_every_loss() {
    let (c, n, d) = (3, 4, 8);
    let context = randn(&[2, c, n, d], 1);
    let past = randn(&[2, c - 1, 4], 2);
    let plan = randn(&[2, 3, 4], 3);
    let targets = randn(&[2, 3, n, d], 4);
    for kind in [PredictorKind::AdaLn, PredictorKind::DinoWm] {
        // Rollout loss (TF is K = 1, Base K > 1).
        assert_all_gradients(kind, &|m| {
            rollout_loss(m, &context, &past, &plan, &targets).unwrap()
        });
        // MCR: rollout anchor plus ranking over perturbed plans.
        assert_all_gradients(kind, &|m| {
            let goal = targets.narrow(1, 2, 1).unwrap().squeeze(1).unwrap();
            let costs: Vec<Tensor> = (0..3)
                .map(|i| {
                    let p = (plan.clone() + randn(&[2, 3, 4], 10 + i) * (0.1 * i as f64)).unwrap();
                    let fin = m
                        .rollout(&context, &past, &p)
                        .unwrap()
                        .narrow(1, 2, 1)
                        .unwrap()
                        .squeeze(1)
                        .unwrap();
                    planning_cost(&fin, &goal).unwrap()
                })
                .collect();
            let costs = Tensor::stack(&costs, 1).unwrap();
            let dists = vec![vec![0.3, 0.1, 0.0]; 2];
            (rollout_loss(m, &context, &past, &plan, &targets).unwrap()
                + mcr_loss(&costs, &dists).unwrap())
            .unwrap()
        });
        // The pooled-direction term alone (`--pool-weight`): it must reach every
        // parameter by itself, not only through the token loss beside it.
        assert_all_gradients(kind, &|m| {
            let pred = m.rollout(&context, &past, &plan).unwrap();
            pooled_direction_loss(&pred, &targets).unwrap()
        });
        // ACT: rollout plus InfoNCE against cyclically shifted action sequences.
        assert_all_gradients(kind, &|m| {
            let pos = pool(
                &m.rollout(&context, &past, &plan)
                    .unwrap()
                    .narrow(1, 2, 1)
                    .unwrap()
                    .squeeze(1)
                    .unwrap(),
            )
            .unwrap();
            let shifted = Tensor::cat(
                &[plan.narrow(0, 1, 1).unwrap(), plan.narrow(0, 0, 1).unwrap()],
                0,
            )
            .unwrap();
            let neg = pool(
                &m.rollout(&context, &past, &shifted)
                    .unwrap()
                    .narrow(1, 2, 1)
                    .unwrap()
                    .squeeze(1)
                    .unwrap(),
            )
            .unwrap();
            let goal = pool(&targets.narrow(1, 2, 1).unwrap().squeeze(1).unwrap()).unwrap();
            let act = info_nce(&goal, &pos, &neg.unsqueeze(1).unwrap(), 0.1).unwrap();
            (rollout_loss(m, &context, &past, &plan, &targets).unwrap() + (act * 0.25).unwrap())
                .unwrap()
        });
    }
}

fn trained_a_little(kind: PredictorKind) -> (VarMap, Box<dyn Predictor>) {
    // Non-zero AdaLN gates, so the tests below see a model that mixes frames.
    let map = VarMap::new();
    let model = build(tiny(kind), &map);
    let mut opt = candle_nn::AdamW::new(
        map.all_vars(),
        ParamsAdamW {
            lr: 5e-2,
            ..Default::default()
        },
    )
    .unwrap();
    let (ctx, past, plan, tg) = (
        randn(&[2, 3, 4, 8], 5),
        randn(&[2, 2, 4], 6),
        randn(&[2, 2, 4], 7),
        randn(&[2, 2, 4, 8], 8),
    );
    for _ in 0..3 {
        opt.backward_step(&rollout_loss(model.as_ref(), &ctx, &past, &plan, &tg).unwrap())
            .unwrap();
    }
    (map, model)
}

#[test]
fn a_dinowm_rollout_equals_repeated_single_steps() {
    let (_map, m) = trained_a_little(PredictorKind::DinoWm);
    let (context, past, plan) = (
        randn(&[2, 3, 4, 8], 11),
        randn(&[2, 2, 4], 12),
        randn(&[2, 5, 4], 13),
    );
    let rolled = m.rollout(&context, &past, &plan).unwrap();
    let mut frames: Vec<Tensor> = (0..3).map(|i| context.narrow(1, i, 1).unwrap()).collect();
    let mut acts: Vec<Tensor> = (0..2).map(|i| past.narrow(1, i, 1).unwrap()).collect();
    for h in 0..5 {
        acts.push(plan.narrow(1, h, 1).unwrap());
        let f = Tensor::cat(&frames[frames.len() - 3..], 1).unwrap();
        let a = Tensor::cat(&acts[acts.len() - 3..], 1).unwrap();
        let next = m.step(&f, &a).unwrap().unsqueeze(1).unwrap();
        let diff = max_abs(&(next.clone() - rolled.narrow(1, h, 1).unwrap()).unwrap());
        assert!(diff < 1e-5, "step {h}: {diff}");
        frames.push(next);
    }
}

fn trained_adaln() -> (VarMap, AdaLnPredictor) {
    let (map, _) = trained_a_little(PredictorKind::AdaLn);
    let vb = VarBuilder::from_varmap(&map, DType::F32, &Device::Cpu);
    (
        map.clone(),
        AdaLnPredictor::new(tiny(PredictorKind::AdaLn), vb).unwrap(),
    )
}

#[test]
fn the_cached_adaln_rollout_equals_one_pass_over_the_whole_sequence() {
    // The KV cache must be exact: feeding the rollout's own predictions back
    // as one long sequence (C-frame windowed mask, no cache) reproduces it.
    let (_map, m) = trained_adaln();
    let (context, past, plan) = (
        randn(&[2, 3, 4, 8], 11),
        randn(&[2, 2, 4], 12),
        randn(&[2, 5, 4], 13),
    );
    let rolled = m.rollout(&context, &past, &plan).unwrap();
    let first = m
        .step(
            &context,
            &Tensor::cat(&[&past, &plan.narrow(1, 0, 1).unwrap()], 1).unwrap(),
        )
        .unwrap();
    let d0 = max_abs(&(first - rolled.narrow(1, 0, 1).unwrap().squeeze(1).unwrap()).unwrap());
    assert!(d0 < 1e-5, "first step differs from step(): {d0}");
    let frames = Tensor::cat(&[&context, &rolled.narrow(1, 0, 4).unwrap()], 1).unwrap();
    let acts = Tensor::cat(&[&past, &plan], 1).unwrap();
    let whole = m.advance(&mut m.empty_cache(), &frames, &acts).unwrap();
    let diff = max_abs(&(whole.narrow(1, 2, 5).unwrap() - &rolled).unwrap());
    assert!(
        diff < 1e-4,
        "cached rollout differs from the one-pass computation by {diff}"
    );
    // The window bounds what a frame sees: with depth 2 and C = 3, frame 6
    // reaches back to frame 2 only, so changing frame 0 moves frame 2's output, not frame 6's.
    let changed = Tensor::cat(
        &[randn(&[2, 1, 4, 8], 14), frames.narrow(1, 1, 6).unwrap()],
        1,
    )
    .unwrap();
    let other = m.advance(&mut m.empty_cache(), &changed, &acts).unwrap();
    let near = max_abs(&(other.narrow(1, 2, 1).unwrap() - whole.narrow(1, 2, 1).unwrap()).unwrap());
    let far = max_abs(&(other.narrow(1, 6, 1).unwrap() - whole.narrow(1, 6, 1).unwrap()).unwrap());
    assert!(near > 1e-4, "frame 2 ignored frame 0 ({near})");
    assert!(far < 1e-6, "frame 6 saw frame 0 through the window ({far})");
}

#[test]
fn a_shared_context_rollout_equals_the_rollout_of_each_sample() {
    for kind in [PredictorKind::AdaLn, PredictorKind::DinoWm] {
        let (_map, m) = trained_a_little(kind);
        let (context, past, plan) = (
            randn(&[1, 3, 4, 8], 31),
            randn(&[1, 2, 4], 32),
            randn(&[5, 6, 4], 33),
        );
        let batched = m.rollout_shared(&context, &past, &plan).unwrap();
        assert_eq!(batched.dims(), &[5, 6, 4, 8]);
        for i in 0..5 {
            let one = m
                .rollout(&context, &past, &plan.narrow(0, i, 1).unwrap())
                .unwrap();
            let diff = max_abs(&(one - batched.narrow(0, i, 1).unwrap()).unwrap());
            assert!(diff < 1e-5, "{kind:?} sample {i}: {diff}");
        }
    }
}

#[test]
fn the_frame_causal_mask_is_respected() {
    for kind in [PredictorKind::AdaLn, PredictorKind::DinoWm] {
        let (_map, m) = trained_a_little(kind);
        let (feats, acts) = (randn(&[1, 3, 4, 8], 21), randn(&[1, 3, 4], 22));
        let out = m.forward(&feats, &acts).unwrap();
        // Change the last frame and its action: outputs at frames 0 and 1 must not move.
        let feats2 = Tensor::cat(
            &[feats.narrow(1, 0, 2).unwrap(), randn(&[1, 1, 4, 8], 23)],
            1,
        )
        .unwrap();
        let acts2 =
            Tensor::cat(&[acts.narrow(1, 0, 2).unwrap(), randn(&[1, 1, 4], 24)], 1).unwrap();
        let out2 = m.forward(&feats2, &acts2).unwrap();
        let early =
            max_abs(&(out.narrow(1, 0, 2).unwrap() - out2.narrow(1, 0, 2).unwrap()).unwrap());
        assert!(early < 1e-5, "{kind:?}: earlier outputs moved by {early}");
        let late =
            max_abs(&(out.narrow(1, 2, 1).unwrap() - out2.narrow(1, 2, 1).unwrap()).unwrap());
        assert!(
            late > 1e-3,
            "{kind:?}: the last output ignored its own frame"
        );
    }
}

#[test]
fn the_pooled_direction_loss_reads_only_the_pooled_direction() {
    let x = randn(&[2, 3, 4, 8], 21);
    let v = |t: Tensor| t.to_scalar::<f32>().unwrap();
    assert!(v(pooled_direction_loss(&x, &x).unwrap()).abs() < 1e-6);
    // Scaling the features keeps the pooled direction: no loss.
    assert!(v(pooled_direction_loss(&(x.clone() * 3.0).unwrap(), &x).unwrap()).abs() < 1e-6);
    // Permuting the cells keeps their mean: no loss, though every token differs.
    let swapped =
        Tensor::cat(&[x.narrow(2, 2, 2).unwrap(), x.narrow(2, 0, 2).unwrap()], 2).unwrap();
    assert!(v(rollout_like(&swapped, &x)) > 0.1);
    assert!(v(pooled_direction_loss(&swapped, &x).unwrap()).abs() < 1e-6);
    // Opposite pooled directions: the maximum, 2.
    let l = v(pooled_direction_loss(&x.neg().unwrap(), &x).unwrap());
    assert!((l - 2.0).abs() < 1e-5, "{l}");
}

fn rollout_like(pred: &Tensor, targets: &Tensor) -> Tensor {
    wmnav_planner::wm::losses::steps_loss(pred, targets).unwrap()
}

#[test]
fn mcr_loss_is_zero_when_ordered_and_matches_hand_computation() {
    let dev = Device::Cpu;
    // Costs already rise with distance by more than the margins: zero.
    let costs = Tensor::new(&[[0.1f32, 0.3, 0.8]], &dev).unwrap();
    let dists = vec![vec![0.0, 0.2, 0.6]];
    assert_eq!(
        mcr_loss(&costs, &dists)
            .unwrap()
            .to_scalar::<f32>()
            .unwrap(),
        0.0
    );
    // Pairs (i farther than j): (1,0) m = max(0.02, 0.1) = 0.1, term max(0, 0.1 + 0.5 - 0.4) = 0.2;
    // (2,0) m = 0.3, term max(0, 0.3 + 0.5 - 0.45) = 0.35; (2,1) m = 0.2, term max(0, 0.2 + 0.4 - 0.45) = 0.15.
    let costs = Tensor::new(&[[0.5f32, 0.4, 0.45]], &dev).unwrap();
    let dists = vec![vec![0.0, 0.2, 0.6]];
    let l = mcr_loss(&costs, &dists)
        .unwrap()
        .to_scalar::<f32>()
        .unwrap();
    assert!((l - (0.2 + 0.35 + 0.15) / 3.0).abs() < 1e-6, "{l}");
    // The minimum margin applies to near ties: d 0.01 apart needs a cost gap of 0.02.
    let costs = Tensor::new(&[[0.30f32, 0.31]], &dev).unwrap();
    let l = mcr_loss(&costs, &[vec![0.0, 0.01]])
        .unwrap()
        .to_scalar::<f32>()
        .unwrap();
    assert!((l - 0.01).abs() < 1e-6, "{l}");
}

#[test]
fn ar1_noise_has_the_set_correlation_and_scale() {
    let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(3);
    let (mut num, mut den, mut var, mut n) = (0.0, 0.0, 0.0, 0.0);
    for _ in 0..3000 {
        let e = ar1_noise(&mut rng, 8, 0.15, MCR_RHO);
        for t in 0..8 {
            var += e[t][0] * e[t][0];
            n += 1.0;
            if t > 0 {
                num += e[t][0] * e[t - 1][0];
                den += e[t - 1][0] * e[t - 1][0];
            }
        }
    }
    assert!((num / den - 0.7).abs() < 0.03, "rho {}", num / den);
    assert!(
        ((var / n).sqrt() - 0.15).abs() < 0.01,
        "sigma {}",
        (var / n).sqrt()
    );
}

#[test]
fn a_tiny_model_overfits_a_tiny_dataset() {
    // Features of a point moving on a line: frame t is a fixed random map of its position; actions are the steps.
    let (b, c, n, d, k) = (4, 3, 4, 8, 2);
    let basis = randn(&[n, d], 31);
    let mut feats = Vec::new();
    let mut acts = Vec::new();
    for i in 0..b {
        let step = 0.2 + 0.1 * i as f32;
        let frames: Vec<Tensor> = (0..c + k)
            .map(|t| {
                (basis.clone() * (step * t as f32) as f64)
                    .unwrap()
                    .sin()
                    .unwrap()
            })
            .collect();
        feats.push(Tensor::stack(&frames, 0).unwrap());
        let a: Vec<f32> = (0..c + k - 1).flat_map(|_| [step, 0.0, 0.0, 1.0]).collect();
        acts.push(Tensor::from_vec(a, (c + k - 1, 4), &Device::Cpu).unwrap());
    }
    let feats = Tensor::stack(&feats, 0).unwrap(); // [B, C + K, N, D]
    let acts = Tensor::stack(&acts, 0).unwrap(); // [B, C + K - 1, 4]
    let (context, targets) = (
        feats.narrow(1, 0, c).unwrap(),
        feats.narrow(1, c, k).unwrap(),
    );
    let (past, plan) = (
        acts.narrow(1, 0, c - 1).unwrap(),
        acts.narrow(1, c - 1, k).unwrap(),
    );
    let map = VarMap::new();
    let model = build(tiny(PredictorKind::AdaLn), &map);
    let mut opt = candle_nn::AdamW::new(
        map.all_vars(),
        ParamsAdamW {
            lr: 3e-3,
            weight_decay: 0.0,
            ..Default::default()
        },
    )
    .unwrap();
    let loss = |m: &dyn Predictor| rollout_loss(m, &context, &past, &plan, &targets).unwrap();
    let first = loss(model.as_ref()).to_scalar::<f32>().unwrap();
    for _ in 0..300 {
        opt.backward_step(&loss(model.as_ref())).unwrap();
    }
    let last = loss(model.as_ref()).to_scalar::<f32>().unwrap();
    assert!(last * 10.0 < first, "loss {first} -> {last}");
}

#[test]
fn the_fused_inference_kernels_give_the_same_rollout() {
    let (map, slow) = trained_adaln();
    let vb = VarBuilder::from_varmap(&map, DType::F32, &Device::Cpu);
    let fused = AdaLnPredictor::new(tiny(PredictorKind::AdaLn), vb)
        .unwrap()
        .with_fused_kernels(true);
    let (context, past, plan) = (
        randn(&[3, 3, 4, 8], 41),
        randn(&[3, 2, 4], 42),
        randn(&[3, 6, 4], 43),
    );
    let a = slow.rollout(&context, &past, &plan).unwrap();
    let b = fused.rollout(&context, &past, &plan).unwrap();
    let diff = max_abs(&(a.clone() - b).unwrap());
    assert!(diff < 1e-4, "fused kernels differ by {diff}");
    assert!(max_abs(&a) > 1e-2, "a degenerate rollout proves nothing");
}
