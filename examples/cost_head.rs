//! Can a learned linear metric on the predictor's own features rank views
//! by where they were taken better than the paper's pooled cosine?
//!
//! The planning cost is `1 - cos(pool(x), pool(goal))` on the 2 x 2 grid of
//! tiny-dino features the predictor works on. This trains a linear head
//! `W` (the four cells concatenated, 512 -> 128, started at the pooled mean
//! so that step 0 *is* the paper's cost) such that `1 - cos(W x, W goal)`
//! follows the distance between the poses two frames were recorded at
//! (position + 0.5 m per radian of heading, the candidate ranking's
//! distance, through `1 - exp(-d / 2 m)`; loss one minus the Pearson
//! correlation per anchor, as `train-reach-encoder`), on pairs of frames of
//! one scene within 4 m and 120 deg of each other: the regime of CEM's
//! candidates around a near goal. Recorded poses are training labels only
//! (odometry / SLAM on a real robot), never an input.
//!
//! It prints, on the held-out test split of data/default (scenes no
//! training frame came from), the mean per-anchor Spearman of each cost with
//! the pose distance, for a random head (a control), the paper's pooled
//! cost and the trained head, with
//! bootstrap 95 % intervals, and writes the head to OUT (safetensors, `w`
//! `[128, 512]`, or `[128, 2048]` for 4 x 4 cells, `[128, 8192]` for 8 x 8).
//!
//! `cargo run --release --example cost_head -- OUT [STEPS] [LR] [DATA[:SPLIT,...]...]`
//!
//! The training data are the tiny-dino caches named after LR (a dataset
//! folder, optionally `:` and its splits, e.g. `data/library:train`); with
//! none, the shipped head's: `data/default:train data/extra`. A second
//! held-out dataset, `data/fresh`'s test split, is scored too where its
//! tiny-dino cache exists. `COST_HEAD_INIT=FILE` starts from a saved head
//! (with STEPS 0 it only scores that head); `COST_HEAD_RMS=R` rescales the
//! written head so its features have RMS R on the training frames.

use std::collections::HashMap;

use candle_core::{DType, Device, Tensor, Var};
use rand::seq::SliceRandom;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use wmnav::record::{Dataset, Split};
use wmnav_learn::model_inputs::load_pooled_split;
use wmnav_learn::offline::RANKING_METRES_PER_RADIAN;
use wmnav_planner::metrics::{bootstrap_mean_ci, spearman};
use wmnav_planner::nn::{AdamW, AdamWConfig};

/// Frames of one scene: features `[cells * 128]` and poses.
struct SceneFrames {
    feats: Vec<Vec<f32>>,
    poses: Vec<[f64; 3]>,
}

const RADIUS_M: f64 = 4.0;
const MAX_TURN: f64 = 2.094; // 120 deg
const CANDIDATES: usize = 32;
const ANCHORS: usize = 32;

/// Position and |heading| difference of two recorded poses.
fn pose_distance(a: &[f64; 3], b: &[f64; 3]) -> (f64, f64) {
    (
        (a[0] - b[0]).hypot(a[1] - b[1]),
        wmnav_scenes::wrap_angle(a[2] - b[2]).abs(),
    )
}

/// The cells the head reads: 2 x 2 (the shipped head), or `COST_HEAD_GRID=N` for N x N.
fn head_grid() -> (usize, usize) {
    let n = std::env::var("COST_HEAD_GRID")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(2);
    (n, n)
}

fn load(datasets: &[(&str, &[Split])], grid: (usize, usize)) -> anyhow::Result<Vec<SceneFrames>> {
    let mut scenes: HashMap<(usize, String), SceneFrames> = HashMap::new();
    for (di, (path, splits)) in datasets.iter().enumerate() {
        let ds = Dataset::open(std::path::Path::new(path))?;
        for &split in splits.iter() {
            let manifest = ds.manifest(split)?;
            let pooled = load_pooled_split(&ds, "tiny-dino", split, grid)?;
            let per = pooled.n * pooled.d;
            for (meta, t) in manifest.trajectories.iter().zip(&pooled.trajectories) {
                let s = scenes
                    .entry((di, meta.scene.clone()))
                    .or_insert_with(|| SceneFrames {
                        feats: Vec::new(),
                        poses: Vec::new(),
                    });
                for f in 0..t.frames {
                    s.feats.push(t.features[f * per..(f + 1) * per].to_vec());
                    s.poses.push(t.poses[f]);
                }
            }
        }
    }
    let mut v: Vec<_> = scenes.into_iter().collect();
    v.sort_by(|a, b| a.0.cmp(&b.0));
    Ok(v.into_iter().map(|(_, s)| s).collect())
}

/// Up to `m` frames of the scene near `anchor` (within the radius and turn), with their distances.
fn neighbours(s: &SceneFrames, anchor: usize, m: usize, rng: &mut ChaCha8Rng) -> Vec<(usize, f64)> {
    let mut near: Vec<(usize, f64)> = (0..s.poses.len())
        .filter(|&j| j != anchor)
        .filter_map(|j| {
            let (dp, dy) = pose_distance(&s.poses[anchor], &s.poses[j]);
            (dp <= RADIUS_M && dy <= MAX_TURN).then_some((j, dp + RANKING_METRES_PER_RADIAN * dy))
        })
        .collect();
    near.shuffle(rng);
    near.truncate(m);
    near
}

/// `1 - cos(W a, W b)` for one anchor against its candidates, as a tensor.
fn costs(w: &Tensor, anchor: &Tensor, cands: &Tensor) -> candle_core::Result<Tensor> {
    let a = anchor.matmul(&w.t()?)?; // [1, 128]
    let c = cands.matmul(&w.t()?)?; // [M, 128]
    let an = a.broadcast_div(&(a.sqr()?.sum_keepdim(1)? + 1e-8)?.sqrt()?)?;
    let cn = c.broadcast_div(&(c.sqr()?.sum_keepdim(1)? + 1e-8)?.sqrt()?)?;
    let cos = cn.broadcast_mul(&an)?.sum(1)?;
    cos.affine(-1.0, 1.0)
}

fn pearson_loss(x: &Tensor, y: &Tensor) -> candle_core::Result<Tensor> {
    let xc = x.broadcast_sub(&x.mean_all()?)?;
    let yc = y.broadcast_sub(&y.mean_all()?)?;
    let num = (&xc * &yc)?.sum_all()?;
    let den = ((xc.sqr()?.sum_all()? * yc.sqr()?.sum_all()?)? + 1e-12)?.sqrt()?;
    (num / den)?.affine(-1.0, 1.0)
}

fn frames_tensor(s: &SceneFrames, idx: &[usize], dev: &Device) -> candle_core::Result<Tensor> {
    let d = s.feats[0].len();
    let v: Vec<f32> = idx
        .iter()
        .flat_map(|&i| s.feats[i].iter().copied())
        .collect();
    Tensor::from_vec(v, (idx.len(), d), dev)
}

/// Mean per-anchor Spearman of the head's cost with the pose distance.
fn evaluate(w: &Tensor, scenes: &[SceneFrames], dev: &Device) -> anyhow::Result<Vec<f64>> {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let mut out = Vec::new();
    for s in scenes {
        for anchor in (3..s.poses.len()).step_by(8) {
            let near = neighbours(s, anchor, 64, &mut rng);
            if near.len() < 8 {
                continue;
            }
            let idx: Vec<usize> = near.iter().map(|p| p.0).collect();
            let c = costs(
                w,
                &frames_tensor(s, &[anchor], dev)?,
                &frames_tensor(s, &idx, dev)?,
            )?
            .to_vec1::<f32>()?;
            let c: Vec<f64> = c.into_iter().map(f64::from).collect();
            let d: Vec<f64> = near.iter().map(|p| p.1).collect();
            out.push(spearman(&c, &d));
        }
    }
    Ok(out)
}

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let Some(out) = args.get(1) else {
        anyhow::bail!("usage: cost_head OUT.safetensors [STEPS] [LR]");
    };
    let steps: usize = args.get(2).map_or(Ok(2000), |s| s.parse())?;
    let lr: f64 = args.get(3).map_or(Ok(1e-3), |s| s.parse())?;
    let dev = Device::Cpu;
    let specs: Vec<String> = if args.len() > 4 {
        args[4..].to_vec()
    } else {
        vec!["data/default:train".into(), "data/extra".into()]
    };
    let mut parsed: Vec<(String, Vec<Split>)> = Vec::new();
    for spec in &specs {
        let (path, splits) = match spec.split_once(':') {
            Some((p, s)) => (
                p.to_string(),
                s.split(',')
                    .map(|x| x.parse::<Split>().map_err(anyhow::Error::msg))
                    .collect::<anyhow::Result<Vec<_>>>()?,
            ),
            None => (spec.clone(), Split::ALL.to_vec()),
        };
        anyhow::ensure!(
            std::path::Path::new(&path).join("features/tiny-dino").is_dir(),
            "{path}: no tiny-dino cache; run `wmnav encode --encoder tiny-dino --data {path}` first"
        );
        parsed.push((path, splits));
    }
    let sources: Vec<(&str, &[Split])> = parsed
        .iter()
        .map(|(p, s)| (p.as_str(), s.as_slice()))
        .collect();
    println!("training data: {}", specs.join(", "));
    let grid = head_grid();
    let train = load(&sources, grid)?;
    let test = load(&[("data/default", &[Split::Test])], grid)?;
    let val = load(&[("data/default", &[Split::Val])], grid)?;
    let fresh = if std::path::Path::new("data/fresh/features/tiny-dino").is_dir() {
        Some(load(&[("data/fresh", &[Split::Test])], grid)?)
    } else {
        None
    };
    let frames: usize = train.iter().map(|s| s.poses.len()).sum();
    println!(
        "training scenes {}, frames {frames}; test scenes {}",
        train.len(),
        test.len()
    );
    // Start at the pooled mean: W0 = [I ... I] / cells.
    let (cells, d) = (grid.0 * grid.1, 128);
    let mut w0 = vec![0f32; d * cells * d];
    for r in 0..d {
        for c in 0..cells {
            w0[r * cells * d + c * d + r] = 1.0 / cells as f32;
        }
    }
    // `COST_HEAD_INIT=FILE` starts from a saved head instead (with STEPS 0:
    // scores that head on the held-out splits).
    let w = match std::env::var_os("COST_HEAD_INIT") {
        Some(f) => {
            let t = candle_core::safetensors::load(&f, &dev)?
                .remove("w")
                .ok_or_else(|| anyhow::anyhow!("{}: no tensor `w`", f.to_string_lossy()))?;
            anyhow::ensure!(
                t.dims() == [d, cells * d],
                "{}: `w` is {:?}, not [{d}, {}] ({} x {} cells; set COST_HEAD_GRID to the head's grid)",
                f.to_string_lossy(),
                t.dims(),
                cells * d,
                grid.0,
                grid.1
            );
            Var::from_tensor(&t)?
        }
        None => Var::from_vec(w0, (d, cells * d), &dev)?,
    };
    let show = |name: &str, v: &[f64]| {
        let m = v.iter().sum::<f64>() / v.len() as f64;
        let (lo, hi) = bootstrap_mean_ci(v, 1000, 0);
        println!("  {name}: {m:.3} [{lo:.3}, {hi:.3}] ({} anchors)", v.len());
    };
    // Control: a random head of the same shape (seeded), a metric that knows nothing of poses.
    let mut ctl = ChaCha8Rng::seed_from_u64(5);
    let random: Vec<f32> = (0..d * cells * d)
        .map(|_| ctl.random_range(-1.0f32..1.0) / (cells * d) as f32)
        .collect();
    let random = Tensor::from_vec(random, (d, cells * d), &dev)?;
    println!("control, a random head:");
    show("test", &evaluate(&random, &test, &dev)?);
    println!("before training (the paper's pooled cosine, or COST_HEAD_INIT):");
    show("test", &evaluate(w.as_tensor(), &test, &dev)?);
    show("val", &evaluate(w.as_tensor(), &val, &dev)?);
    if let Some(f) = &fresh {
        show("data/fresh test", &evaluate(w.as_tensor(), f, &dev)?);
    }
    let mut opt = AdamW::new(
        vec![("w".into(), w.clone())],
        AdamWConfig {
            weight_decay: 0.0,
            ..AdamWConfig::default()
        },
    )?;
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let t0 = std::time::Instant::now();
    let mut recent = Vec::new();
    for step in 1..=steps {
        let mut total = Tensor::zeros((), DType::F32, &dev)?;
        let mut used = 0;
        while used < ANCHORS {
            let s = &train[rng.random_range(0..train.len())];
            let anchor = rng.random_range(0..s.poses.len());
            let near = neighbours(s, anchor, CANDIDATES, &mut rng);
            if near.len() < 8 {
                continue;
            }
            let idx: Vec<usize> = near.iter().map(|p| p.0).collect();
            let target: Vec<f32> = near
                .iter()
                .map(|p| (1.0 - (-p.1 / 2.0).exp()) as f32)
                .collect();
            let c = costs(
                w.as_tensor(),
                &frames_tensor(s, &[anchor], &dev)?,
                &frames_tensor(s, &idx, &dev)?,
            )?;
            let t = Tensor::from_vec(target, idx.len(), &dev)?;
            total = (total + pearson_loss(&c, &t)?)?;
            used += 1;
        }
        let loss = (total / ANCHORS as f64)?;
        recent.push(loss.to_scalar::<f32>()?);
        let grads = loss.backward()?;
        // Cosine decay after a 5 % warm-up.
        let p = step as f64 / steps as f64;
        let f = if p < 0.05 {
            p / 0.05
        } else {
            0.5 * (1.0 + (std::f64::consts::PI * (p - 0.05) / 0.95).cos())
        };
        opt.step(&grads, lr * f)?;
        if step % (steps / 10).max(1) == 0 {
            let m = recent.iter().sum::<f32>() / recent.len() as f32;
            println!(
                "step {step}: loss {m:.4} ({:.0} s)",
                t0.elapsed().as_secs_f64()
            );
            recent.clear();
        }
    }
    println!("after {steps} steps (lr {lr}):");
    show("test", &evaluate(w.as_tensor(), &test, &dev)?);
    show("val", &evaluate(w.as_tensor(), &val, &dev)?);
    if let Some(f) = &fresh {
        show("data/fresh test", &evaluate(w.as_tensor(), f, &dev)?);
    }
    // The cost is blind to W's scale; the predictor's squared-error loss
    // is not. `COST_HEAD_RMS=R` rescales W so that its features on the
    // training frames have RMS R (the shipped head's are at 1.26 on
    // data/default), so that predictors trained on two heads see targets
    // of one size.
    let mut w = w.as_tensor().clone();
    if let Some(r) = std::env::var("COST_HEAD_RMS")
        .ok()
        .and_then(|v| v.parse::<f64>().ok())
    {
        let (mut sum, mut n) = (0f64, 0usize);
        for s in &train {
            for f in s.feats.iter().step_by(10) {
                let x = Tensor::from_slice(f, (1, f.len()), &dev)?;
                let y: Vec<f32> = x.matmul(&w.t()?)?.flatten_all()?.to_vec1()?;
                sum += y.iter().map(|&v| f64::from(v) * f64::from(v)).sum::<f64>();
                n += y.len();
            }
        }
        let now = (sum / n as f64).sqrt();
        println!("features' RMS on the training frames {now:.4}; rescaled to {r}");
        w = w.affine(r / now, 0.0)?;
    }
    w.save_safetensors("w", out)?;
    println!("wrote {out}");
    Ok(())
}
