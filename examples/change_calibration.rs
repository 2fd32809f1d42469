//! How a trained predictor's K-step prediction relates to the true change of
//! the features, on fixed windows of a split, split by how much the recorded
//! path turns: the length of the predicted change `|p_K - z_0|` over the true
//! one `|z_K - z_0|` (below 1: the model predicts too little change), the
//! cosine between the two changes, and the planning cost (`1 - cos` of the
//! pooled vectors against the recorded goal `z_K`) of the recorded actions,
//! of standing still (the model's idle rollout) and of three probe plans
//! (0.5 m/s straight; the same turning at 1 rad/s left and right). A model
//! whose straight probe costs more than a turning probe on the windows whose
//! recorded path goes straight has a false-turn bias in its landscape
//! (docs/planning.md "Where the plans go").
//!
//! `cargo run --release --example change_calibration -- DATA MODEL [SPLIT [WINDOWS]]`
//! (split `val`, 256 windows by default)

use std::path::Path;

use candle_core::{Device, Tensor};
use wmnav_learn::dataset::{Dataset, Split};
use wmnav_learn::train::FeatureWindows;
use wmnav_planner::{Action, WorldModel};

const K: usize = 6;
const DT: f64 = 0.5;

fn rows(t: &Tensor) -> anyhow::Result<Vec<Vec<f32>>> {
    // [B, N, D] -> per row the mean over N (the pooled vector before normalising).
    let m = t.mean(1)?;
    Ok(m.to_vec2::<f32>()?)
}

fn norm(a: &[f32]) -> f64 {
    a.iter().map(|x| f64::from(*x).powi(2)).sum::<f64>().sqrt()
}

fn cos(a: &[f32], b: &[f32]) -> f64 {
    let d: f64 = a
        .iter()
        .zip(b)
        .map(|(x, y)| f64::from(*x) * f64::from(*y))
        .sum();
    d / (norm(a) * norm(b)).max(1e-12)
}

fn sub(a: &[f32], b: &[f32]) -> Vec<f32> {
    a.iter().zip(b).map(|(x, y)| x - y).collect()
}

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.len() < 2 {
        anyhow::bail!("usage: change_calibration DATA MODEL [SPLIT [WINDOWS]]");
    }
    let split: Split = args
        .get(2)
        .map_or("val", String::as_str)
        .parse()
        .map_err(|e: String| anyhow::anyhow!(e))?;
    let count: usize = args.get(3).map_or(Ok(256), |s| s.parse())?;
    let ds = Dataset::open(Path::new(&args[0]))?;
    let model = WorldModel::load(Path::new(&args[1]), &Device::Cpu)?;
    let cfg = *model.config();
    let windows = FeatureWindows::load(&ds, &model.state.encoder, split, cfg.grid, cfg.context)?;
    let Some(batch) = windows.fixed_windows(count, K)? else {
        anyhow::bail!("no window of {K} steps in this split");
    };
    let b = batch.plan.dim(0)?;
    let c = batch.context.dim(1)?;
    let p = model.predictor.as_ref();
    let last =
        |t: &Tensor| -> anyhow::Result<Vec<Vec<f32>>> { rows(&t.narrow(1, K - 1, 1)?.squeeze(1)?) };
    let z0 = rows(&batch.context.narrow(1, c - 1, 1)?.squeeze(1)?)?;
    let zk = last(&batch.targets)?;
    let rec = last(&p.rollout(&batch.context, &batch.past, &batch.plan)?)?;
    let probe = |a: Action| -> anyhow::Result<Vec<Vec<f32>>> {
        let v: Vec<f32> = (0..b * K)
            .flat_map(|_| a.to_array().map(|x| x as f32))
            .collect();
        let plan = Tensor::from_vec(v, (b, K, 4), &Device::Cpu)?;
        last(&p.rollout(&batch.context, &batch.past, &plan)?)
    };
    let idle = probe(Action::IDLE)?;
    let straight = probe(Action::from_unicycle(0.5, 0.0, DT))?;
    let left = probe(Action::from_unicycle(0.5, 1.0, DT))?;
    let right = probe(Action::from_unicycle(0.5, -1.0, DT))?;
    // How much each recorded plan turns: the summed heading change.
    let plan = batch.plan.to_vec3::<f32>()?;
    let turn: Vec<f64> = plan
        .iter()
        .map(|w| {
            w.iter()
                .map(|a| f64::from(a[2]).atan2(f64::from(a[3])))
                .sum::<f64>()
                .abs()
        })
        .collect();
    let groups: [(&str, f64, f64); 3] = [
        ("straight (< 0.2 rad)", 0.0, 0.2),
        ("some turn (0.2-0.6)", 0.2, 0.6),
        ("turning (> 0.6 rad)", 0.6, f64::INFINITY),
    ];
    println!(
        "{} windows of {} ({:?}), K = {K}; model {}",
        b, args[0], split, args[1]
    );
    println!("| recorded path | windows | change length ratio | change cosine | cost: recorded | idle | straight probe | left | right | straight probe cheapest of the three |");
    println!("|---|---|---|---|---|---|---|---|---|---|");
    for (name, lo, hi) in groups {
        let ix: Vec<usize> = (0..b).filter(|&i| turn[i] >= lo && turn[i] < hi).collect();
        if ix.is_empty() {
            continue;
        }
        let n = ix.len() as f64;
        let avg = |f: &dyn Fn(usize) -> f64| ix.iter().map(|&i| f(i)).sum::<f64>() / n;
        let cost = |x: &[Vec<f32>], i: usize| 1.0 - cos(&x[i], &zk[i]);
        // Ratio of the means (as the change-length diagnostic): a window
        // whose features barely change would blow up a mean of ratios.
        let ratio =
            avg(&|i| norm(&sub(&rec[i], &z0[i]))) / avg(&|i| norm(&sub(&zk[i], &z0[i]))).max(1e-12);
        let ccos = avg(&|i| cos(&sub(&rec[i], &z0[i]), &sub(&zk[i], &z0[i])));
        let best = avg(&|i| {
            let s = cost(&straight, i);
            f64::from(u8::from(s <= cost(&left, i) && s <= cost(&right, i)))
        });
        println!(
            "| {name} | {} | {ratio:.3} | {ccos:.3} | {:.4} | {:.4} | {:.4} | {:.4} | {:.4} | {:.0} % |",
            ix.len(),
            avg(&|i| cost(&rec, i)),
            avg(&|i| cost(&idle, i)),
            avg(&|i| cost(&straight, i)),
            avg(&|i| cost(&left, i)),
            avg(&|i| cost(&right, i)),
            100.0 * best
        );
    }
    Ok(())
}
