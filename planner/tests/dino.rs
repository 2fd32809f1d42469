//! DINO training of the tiny-dino encoder on a tiny model and tiny frames:
//! gradients reach every student parameter, the loss falls, a resumed run
//! continues exactly, the export loads as the frozen encoder with the same
//! features, and no gradient reaches that encoder when a world model trains
//! on its features.

use std::collections::HashMap;

use candle_core::{Device, Tensor};
use wmnav_planner::dino::net::DinoNet;
use wmnav_planner::dino::{DinoConfig, DinoTrainer, FrameSet};
use wmnav_planner::encoder::{patchify, Encoder, ImageBatch, VitEncoder};

fn tiny() -> DinoConfig {
    let mut c = DinoConfig::tiny();
    c.backbone.dim = 32;
    c.backbone.depth = 2;
    c.backbone.patch = 4;
    c.head.hidden = 32;
    c.head.bottleneck = 16;
    c.head.out = 64;
    c.crops.global_size = 16;
    c.crops.local_size = 8;
    c.crops.local_crops = 2;
    c.batch = 8;
    c.steps = 80;
    c.base_lr = 0.02;
    c
}

/// Sixteen 24 x 24 frames of four kinds (a bright square in one quadrant,
/// each on its own background hue), so views of one frame share structure.
fn frames() -> FrameSet {
    let n = 24;
    let mut data = Vec::new();
    for i in 0..16 {
        let q = i % 4;
        for y in 0..n {
            for x in 0..n {
                let inside = (y / 12 == q / 2) && (x / 12 == q % 2);
                let base = [(q * 60) as u8, (200 - q * 40) as u8, ((i * 13) % 256) as u8];
                let px = if inside {
                    [250, 250, 250]
                } else {
                    [
                        base[0],
                        base[1].wrapping_add((x * 3) as u8),
                        base[2].wrapping_add((y * 2) as u8),
                    ]
                };
                data.extend_from_slice(&px);
            }
        }
    }
    FrameSet {
        width: n,
        height: n,
        data,
        sequence_starts: Vec::new(),
    }
}

fn max_diff(a: &Tensor, b: &Tensor) -> f32 {
    (a - b)
        .unwrap()
        .abs()
        .unwrap()
        .flatten_all()
        .unwrap()
        .max(0)
        .unwrap()
        .to_scalar::<f32>()
        .unwrap()
}

#[test]
fn every_student_parameter_gets_a_gradient() {
    let dev = Device::Cpu;
    let cfg = tiny();
    let t = DinoTrainer::new(cfg, 1, &dev).unwrap();
    let w = t.student_weights();
    let net = DinoNet::new(&cfg, &w, &[cfg.crops.local_size / cfg.backbone.patch]).unwrap();
    let f = frames();
    let (x, g) = patchify(
        &ImageBatch {
            width: 24,
            height: 24,
            data: &f.data[..24 * 24 * 3 * 4],
        },
        16,
        4,
        &dev,
    )
    .unwrap();
    let (xl, gl) = patchify(
        &ImageBatch {
            width: 24,
            height: 24,
            data: &f.data[..24 * 24 * 3 * 4],
        },
        8,
        4,
        &dev,
    )
    .unwrap();
    // Both grid sizes, so the local position map is on the path too.
    let loss = (net
        .forward(&x, g)
        .unwrap()
        .sqr()
        .unwrap()
        .mean_all()
        .unwrap()
        + net
            .forward(&xl, gl)
            .unwrap()
            .sin()
            .unwrap()
            .mean_all()
            .unwrap())
    .unwrap();
    let grads = loss.backward().unwrap();
    let mut missing: Vec<&String> = w
        .iter()
        .filter(|(_, t)| {
            grads.get(t).is_none_or(|g| {
                g.abs()
                    .unwrap()
                    .sum_all()
                    .unwrap()
                    .to_scalar::<f32>()
                    .unwrap()
                    == 0.0
            })
        })
        .map(|(k, _)| k)
        .collect();
    missing.sort();
    assert!(missing.is_empty(), "no gradient reaches {missing:?}");
}

#[test]
fn loss_falls_and_the_teacher_does_not_collapse() {
    let dev = Device::Cpu;
    // Two global views and no photometric change: sixteen frames of four
    // kinds are then a task the tiny model can learn within a test's time.
    let mut cfg = tiny();
    cfg.crops.local_crops = 0;
    cfg.crops.jitter_p = 0.0;
    cfg.crops.grey_p = 0.0;
    cfg.steps = 400;
    let mut t = DinoTrainer::new(cfg, 2, &dev).unwrap();
    let f = frames();
    let logs: Vec<_> = (0..400).map(|_| t.train_step(&f).unwrap()).collect();
    let mean = |s: &[wmnav_planner::dino::DinoStep]| {
        s.iter().map(|l| l.loss).sum::<f64>() / s.len() as f64
    };
    // The centre starts at zero, so for its first steps (momentum 0.9) the
    // teacher is sharp on what every frame shares and the loss is
    // artificially low; it is measured from when the centre has caught up.
    let (first, last) = (mean(&logs[20..40]), mean(&logs[360..]));
    assert!(
        last < 0.85 * first,
        "the DINO loss did not fall: {first:.3} over steps 20-40, {last:.3} over the last 40"
    );
    // Not collapsed to one dimension: the batch's mean teacher distribution is spread.
    let end = logs.last().unwrap();
    assert!(end.batch_entropy > 1.0, "teacher collapsed: {end:?}");
    // And sharper than uniform per sample (log 64 = 4.16).
    assert!(end.teacher_entropy < 4.0, "teacher uniform: {end:?}");
}

#[test]
fn a_resumed_run_continues_exactly() {
    let dev = Device::Cpu;
    let f = frames();
    let mut cfg = tiny();
    cfg.steps = 6;
    let mut straight = DinoTrainer::new(cfg, 3, &dev).unwrap();
    for _ in 0..6 {
        straight.train_step(&f).unwrap();
    }
    let mut first = DinoTrainer::new(cfg, 3, &dev).unwrap();
    for _ in 0..3 {
        first.train_step(&f).unwrap();
    }
    let dir = std::env::temp_dir().join(format!("wmnav-dino-resume-{}", std::process::id()));
    first.save(&dir).unwrap();
    let mut resumed = DinoTrainer::load(&dir, &dev).unwrap();
    assert_eq!(resumed.state.step, 3);
    for _ in 0..3 {
        resumed.train_step(&f).unwrap();
    }
    assert!(resumed.done());
    let (a, b) = (straight.teacher_weights(), resumed.teacher_weights());
    for (k, t) in a {
        assert_eq!(max_diff(t, &b[k]), 0.0, "teacher {k} differs after resume");
    }
    assert_eq!(max_diff(straight.center(), resumed.center()), 0.0);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn the_export_is_the_teachers_backbone_as_a_frozen_encoder() {
    let dev = Device::Cpu;
    let cfg = tiny();
    let mut t = DinoTrainer::new(cfg, 4, &dev).unwrap();
    let f = frames();
    for _ in 0..3 {
        t.train_step(&f).unwrap();
    }
    let enc = VitEncoder::from_weights("tiny-dino", t.encoder_weights().unwrap(), 16, &dev, None)
        .unwrap();
    assert_eq!(enc.config().dim, 32);
    let batch = ImageBatch {
        width: 24,
        height: 24,
        data: &f.data[..24 * 24 * 3 * 3],
    };
    let (tokens, grid) = enc.forward(&batch).unwrap();
    assert_eq!(grid, (4, 4));
    let teacher = DinoNet::new(&cfg, t.teacher_weights(), &[]).unwrap();
    let (x, g) = patchify(&batch, 16, 4, &dev).unwrap();
    let own = teacher.tokens(&x, g).unwrap().narrow(1, 1, 16).unwrap();
    let d = max_diff(&tokens, &own);
    assert!(
        d < 1e-4,
        "the frozen encoder's patch tokens differ from the teacher's by {d}"
    );
    // The student is not the teacher after training (the EMA lags).
    let s = t.student_weights();
    assert!(
        max_diff(
            &s["blocks.0.attn.qkv.weight"],
            &t.teacher_weights()["blocks.0.attn.qkv.weight"]
        ) > 0.0
    );
}

#[test]
fn no_gradient_reaches_the_encoder_during_world_model_training() {
    use wmnav_planner::wm::config::{PredictorConfig, PredictorKind};
    use wmnav_planner::wm::losses::rollout_loss;

    let dev = Device::Cpu;
    let cfg = tiny();
    let t = DinoTrainer::new(cfg, 5, &dev).unwrap();
    // Worst case: an encoder built straight from the student's tracked variables.
    let student: HashMap<String, Tensor> = t.student_weights();
    let mut w = t.encoder_weights().unwrap();
    for (k, v) in &student {
        if w.contains_key(k) {
            w.insert(k.clone(), v.clone());
        }
    }
    let enc = VitEncoder::from_weights("tiny-dino", w, 16, &dev, None).unwrap();
    let f = frames();
    // Five frames: C = 4 context frames and one target.
    let feats = enc
        .encode(&ImageBatch {
            width: 24,
            height: 24,
            data: &f.data[..24 * 24 * 3 * 5],
        })
        .unwrap()
        .tokens; // [5, 16, 32]
    let pcfg = PredictorConfig {
        kind: PredictorKind::AdaLn,
        feat_dim: 32,
        dim: 32,
        depth: 1,
        heads: 2,
        mlp_ratio: 2,
        grid: (4, 4),
        context: 4,
        action_embed: 10,
        delta: false,
        action_norm: None,
    };
    let varmap = candle_nn::VarMap::new();
    let model = wmnav_planner::latent_planner::build(
        pcfg,
        candle_nn::VarBuilder::from_varmap(&varmap, candle_core::DType::F32, &dev),
    )
    .unwrap();
    wmnav_planner::wm::trainer::seeded_init(&varmap, 3, false).unwrap();
    let context = feats.narrow(0, 0, 4).unwrap().unsqueeze(0).unwrap();
    let targets = feats.narrow(0, 4, 1).unwrap().unsqueeze(0).unwrap();
    let past = Tensor::ones((1, 3, 4), candle_core::DType::F32, &dev).unwrap();
    let plan = Tensor::ones((1, 1, 4), candle_core::DType::F32, &dev).unwrap();
    let loss = rollout_loss(model.as_ref(), &context, &past, &plan, &targets).unwrap();
    let grads = loss.backward().unwrap();
    let reached: Vec<&String> = student
        .iter()
        .filter(|(_, v)| grads.get(v).is_some())
        .map(|(k, _)| k)
        .collect();
    assert!(
        reached.is_empty(),
        "world-model gradients reached the encoder's {reached:?}"
    );
    // The predictor itself does train.
    let trained = varmap
        .data()
        .lock()
        .unwrap()
        .values()
        .filter(|v| grads.get(v.as_tensor()).is_some())
        .count();
    assert!(trained > 0, "no predictor parameter got a gradient");
}

#[test]
fn gradients_match_finite_differences() {
    use wmnav_planner::dino::loss::{cross_entropy, teacher_probs};
    let dev = Device::Cpu;
    let cfg = tiny();
    let t = DinoTrainer::new(cfg, 1, &dev).unwrap();
    let w0: HashMap<String, Tensor> = t.teacher_weights().clone();
    let f = frames();
    let batch = ImageBatch {
        width: 24,
        height: 24,
        data: &f.data[..24 * 24 * 3 * 8],
    };
    let (x, g) = patchify(&batch, 16, 4, &dev).unwrap();
    // A fixed target: the distribution of a teacher with scaled weights.
    let target = {
        let w: HashMap<String, Tensor> = w0
            .iter()
            .map(|(k, v)| (k.clone(), (v * 1.3).unwrap()))
            .collect();
        let n = DinoNet::new(&cfg, &w, &[]).unwrap();
        let zero = Tensor::zeros((1, cfg.head.out), candle_core::DType::F32, &dev).unwrap();
        teacher_probs(&n.forward(&x, g).unwrap(), &zero, 0.04).unwrap()
    };
    let loss_of = |w: &HashMap<String, Tensor>| -> Tensor {
        let n = DinoNet::new(&cfg, w, &[]).unwrap();
        cross_entropy(&target, &n.forward(&x, g).unwrap(), 0.1).unwrap()
    };
    let vars: HashMap<String, Tensor> = w0
        .iter()
        .map(|(k, v)| {
            (
                k.clone(),
                candle_core::Var::from_tensor(v)
                    .unwrap()
                    .as_tensor()
                    .clone(),
            )
        })
        .collect();
    let grads = loss_of(&vars).backward().unwrap();
    for name in [
        "cls_token",
        "patch_embed.proj.weight",
        "blocks.0.mlp.fc1.weight",
        "blocks.1.attn.qkv.weight",
        "blocks.0.norm1.weight",
        "head.mlp.0.weight",
    ] {
        let v = &w0[name];
        let flat: Vec<f32> = v.flatten_all().unwrap().to_vec1().unwrap();
        let an: Vec<f32> = grads
            .get(&vars[name])
            .unwrap()
            .flatten_all()
            .unwrap()
            .to_vec1()
            .unwrap();
        // The entry with the largest analytic gradient, where the check is meaningful.
        let idx = (0..an.len())
            .max_by(|&a, &b| an[a].abs().total_cmp(&an[b].abs()))
            .unwrap();
        let eps = 1e-2f32;
        let at = |d: f32| {
            let mut p = flat.clone();
            p[idx] += d;
            let mut w = w0.clone();
            w.insert(name.into(), Tensor::from_vec(p, v.shape(), &dev).unwrap());
            loss_of(&w).to_scalar::<f32>().unwrap()
        };
        let fd = (at(eps) - at(-eps)) / (2.0 * eps);
        let rel = (fd - an[idx]).abs() / an[idx].abs().max(1e-3);
        assert!(
            rel < 0.05,
            "{name}[{idx}]: analytic {} vs finite difference {fd}",
            an[idx]
        );
    }
}
