//! Can the planning cost read a trained predictor's *predictions* so that
//! it ranks the candidates CEM compares by where they end?
//!
//! offline-eval says the learned cost prefers another plan than the
//! recorded one on almost every window, training windows included ("CEM
//! plan cheaper than recorded" 98 %), and ranks CEM's prior draws by their
//! true end-pose distance to the goal at a Spearman of about 0.5: the
//! predictions carry where a candidate ends, but the cost reads them in a
//! metric fitted on recorded frames (the encoder's head) or on the
//! residual's spread (the whitening head), never on the decision CEM makes
//! with it. This fits that metric: a linear head `W` (started at MODEL's
//! own `planner.toml` cost head, or the identity) such that the cost CEM
//! minimises, `1 - cos(W x, W goal)` averaged over the horizon's
//! predictions as the shipped `goal_cost = "mean"` does, orders each
//! window's candidates (64 draws from CEM's prior,
//! `CemConfig::default().prior`) as their dead-reckoned end poses order
//! by distance to the recorded goal pose (position + 0.5 m per radian of
//! heading, the candidate ranking's distance). The loss is listwise: the
//! cross-entropy of `softmax(-cost / t)` (`t` learned) against
//! `softmax(-distance / 0.25 m)`. Poses are training labels only (odometry
//! on a real robot); the cost still reads images alone.
//!
//! It prints, for every dataset named, the mean per-window Spearman of the
//! cost with the end-pose distance and the distance of the candidate the
//! cost ranks cheapest (what CEM acts on), for the starting head and the
//! fitted one, with bootstrap 95 % intervals and the fitted head's paired
//! difference, and writes the head to OUT (safetensors `w`, what `--set
//! cost_head=` reads). The fit uses the windows of the TRAIN datasets, a
//! tenth of them held out to report on; EVAL datasets are only scored.
//! Measured in docs/table1.md ("A cost head fitted on the predictions for
//! CEM's choice"): the draw CEM acts on does not move.
//!
//! `cargo run --release --example ranking_head -- MODEL OUT STEPS LR[,LR...] WINDOWS TRAIN[,TRAIN...] [EVAL[,EVAL...]]`
//! with each dataset `DIR:SPLIT` (e.g. `data/extra3:train`); with several
//! learning rates each fit starts from the same head and writes `OUT.i`.
//! Seeded; the same command writes the same head. It refuses to fit when
//! its cost differs from the planner's (`plan_costs_with`) on a dataset's
//! first window.

use std::path::Path;

use candle_core::{DType, Device, Tensor, Var};
use rand::seq::SliceRandom;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use wmnav::record::Split;
use wmnav_learn::error_calibration::model_split_windows;
use wmnav_learn::offline::RANKING_METRES_PER_RADIAN;
use wmnav_planner::cost_head::CostHead;
use wmnav_planner::latent_planner::{actions_tensor, plan_costs_with};
use wmnav_planner::metrics::{bootstrap_mean_ci, spearman};
use wmnav_planner::nn::{AdamW, AdamWConfig};
use wmnav_planner::se2::dead_reckon;
use wmnav_planner::{Action, CemConfig, GoalCost};

/// Candidates per window, drawn from CEM's prior.
const CANDIDATES: usize = 64;
/// The target's temperature: distances this far apart differ by a factor e.
const TARGET_TEMPERATURE_M: f64 = 0.25;
/// The learning rate of the cost's log-temperature.
const TEMPERATURE_RATE: f64 = 0.02;
/// Windows per optimiser step.
const BATCH: usize = 32;

/// One dataset's windows: every candidate's predictions, the goal and the distances.
struct Windows {
    name: String,
    /// `[W, CANDIDATES, K, F]` predictions, flat.
    preds: Vec<f32>,
    /// `[W, F]` goal frames, flat.
    goals: Vec<f32>,
    /// `[W, CANDIDATES]` end-pose distances to the goal pose, flat.
    dist: Vec<f32>,
    n: usize,
    k: usize,
    f: usize,
}

impl Windows {
    fn preds_of(&self, idx: &[usize], dev: &Device) -> candle_core::Result<Tensor> {
        let per = CANDIDATES * self.k * self.f;
        let v: Vec<f32> = idx
            .iter()
            .flat_map(|&i| self.preds[i * per..(i + 1) * per].iter().copied())
            .collect();
        Tensor::from_vec(v, (idx.len(), CANDIDATES, self.k, self.f), dev)
    }

    fn goals_of(&self, idx: &[usize], dev: &Device) -> candle_core::Result<Tensor> {
        let v: Vec<f32> = idx
            .iter()
            .flat_map(|&i| self.goals[i * self.f..(i + 1) * self.f].iter().copied())
            .collect();
        Tensor::from_vec(v, (idx.len(), self.f), dev)
    }

    fn dist_of(&self, idx: &[usize], dev: &Device) -> candle_core::Result<Tensor> {
        let v: Vec<f32> = idx
            .iter()
            .flat_map(|&i| {
                self.dist[i * CANDIDATES..(i + 1) * CANDIDATES]
                    .iter()
                    .copied()
            })
            .collect();
        Tensor::from_vec(v, (idx.len(), CANDIDATES), dev)
    }
}

/// `DIR:SPLIT`.
fn parse_dataset(s: &str) -> anyhow::Result<(String, Split)> {
    let (dir, split) = s.rsplit_once(':').ok_or_else(|| {
        anyhow::anyhow!("{s:?}: name a dataset as DIR:SPLIT, e.g. data/extra3:train")
    })?;
    let split: Split = split.parse().map_err(|e| anyhow::anyhow!("{s:?}: {e}"))?;
    Ok((dir.to_string(), split))
}

/// Every window's candidates rolled out by the model.
fn collect(
    wm: &wmnav_planner::WorldModel,
    w0: &Tensor,
    model: &Path,
    (dir, split): &(String, Split),
    windows: usize,
    seed: u64,
) -> anyhow::Result<Windows> {
    let cem = CemConfig::default();
    let k = cem.horizon;
    let batch = model_split_windows(wm, model, Path::new(dir), *split, windows, k)?;
    let b = batch.plan.dim(0)?;
    let plans = batch.plan.to_vec3::<f32>()?;
    let kk = batch.targets.dim(1)?;
    let f = batch.targets.dim(2)? * batch.targets.dim(3)?;
    let goals: Vec<f32> = batch
        .targets
        .narrow(1, kk - 1, 1)?
        .flatten_all()?
        .to_vec1()?;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (mut preds, mut dist) = (Vec::new(), Vec::new());
    let t0 = std::time::Instant::now();
    for (i, plan) in plans.iter().enumerate() {
        let recorded: Vec<Action> = plan
            .iter()
            .map(|a| Action::from_array([0, 1, 2, 3].map(|j| f64::from(a[j]))))
            .collect();
        // The goal pose: where the recorded plan ends (the goal frame's pose).
        let goal = *dead_reckon(&recorded).last().expect("a horizon");
        let mut cands = Vec::with_capacity(CANDIDATES);
        while cands.len() < CANDIDATES {
            cands.push(cem.prior.sample(&mut rng, k));
        }
        for c in &cands {
            let end = *dead_reckon(c).last().expect("a horizon");
            let d = (end.x - goal.x).hypot(end.y - goal.y)
                + RANKING_METRES_PER_RADIAN
                    * wmnav_scenes::wrap_angle(end.theta - goal.theta).abs();
            dist.push(d as f32);
        }
        let ctx = batch.context.narrow(0, i, 1)?;
        let past = batch.past.narrow(0, i, 1)?;
        let p = wm
            .predictor
            .rollout_shared(&ctx, &past, &actions_tensor(&cands, &Device::Cpu)?)?;
        if i == 0 {
            // The cost fitted here is the planner's, through its own path.
            let goal_t = batch
                .targets
                .narrow(0, 0, 1)?
                .narrow(1, kk - 1, 1)?
                .squeeze(1)?
                .squeeze(0)?;
            let (o, inp) = w0.dims2()?;
            let head = CostHead::new(w0.flatten_all()?.to_vec1()?, o, inp);
            let planner = plan_costs_with(
                wm.predictor.as_ref(),
                (&ctx, &past, &goal_t),
                &cands,
                GoalCost::Mean,
                (Some(&head), 1.0, None),
            )?;
            let here = costs(
                w0,
                &p.reshape((1, CANDIDATES, k, f))?,
                &goal_t.reshape((1, f))?,
            )?
            .flatten_all()?
            .to_vec1::<f32>()?;
            let gap = planner
                .iter()
                .zip(&here)
                .map(|(a, b)| (a - f64::from(*b)).abs())
                .fold(0.0, f64::max);
            anyhow::ensure!(
                gap < 1e-4,
                "{dir}: the fitted cost differs from the planner's by {gap:.2e} on the first window"
            );
        }
        preds.extend(p.flatten_all()?.to_vec1::<f32>()?);
        if (i + 1) % 256 == 0 {
            eprintln!(
                "{dir}: {} of {b} windows ({:.0} s)",
                i + 1,
                t0.elapsed().as_secs_f64()
            );
        }
    }
    Ok(Windows {
        name: format!("{dir} {}", split.as_str()),
        preds,
        goals,
        dist,
        n: b,
        k,
        f,
    })
}

/// `[B, CANDIDATES]` costs: `1 - cos(W x, W goal)` averaged over the horizon.
fn costs(w: &Tensor, preds: &Tensor, goals: &Tensor) -> candle_core::Result<Tensor> {
    let (b, c, k, f) = preds.dims4()?;
    let unit = |x: &Tensor| -> candle_core::Result<Tensor> {
        let n = (x.sqr()?.sum_keepdim(1)? + 1e-12)?.sqrt()?;
        x.broadcast_div(&n)
    };
    let x = unit(&preds.reshape((b * c * k, f))?.matmul(&w.t()?)?)?;
    let g = unit(&goals.matmul(&w.t()?)?)?;
    let o = g.dim(1)?;
    let x = x.reshape((b, c * k, o))?;
    let cos = x.broadcast_mul(&g.unsqueeze(1)?)?.sum(2)?;
    cos.reshape((b, c, k))?.mean(2)?.affine(-1.0, 1.0)
}

/// Row-wise log-softmax, differentiable (the row maximum is a constant).
fn log_softmax(x: &Tensor) -> candle_core::Result<Tensor> {
    let m = x.max_keepdim(1)?.detach();
    let s = x.broadcast_sub(&m)?;
    let lse = s.exp()?.sum_keepdim(1)?.log()?;
    s.broadcast_sub(&lse)
}

/// The mean listwise cross-entropy of the cost's softmax against the distances'.
fn loss(
    w: &Tensor,
    log_t: &Tensor,
    preds: &Tensor,
    goals: &Tensor,
    dist: &Tensor,
) -> candle_core::Result<Tensor> {
    let c = costs(w, preds, goals)?;
    let q = log_softmax(&c.broadcast_div(&log_t.exp()?)?.neg()?)?;
    let p = log_softmax(&dist.affine(-1.0 / TARGET_TEMPERATURE_M, 0.0)?)?.exp()?;
    (p * q)?.sum(1)?.mean(0)?.neg()
}

/// Per-window Spearman of the cost with the distance, and the distance of the cheapest candidate.
fn score(
    w: &Tensor,
    set: &Windows,
    idx: &[usize],
    dev: &Device,
) -> anyhow::Result<(Vec<f64>, Vec<f64>)> {
    let (mut rank, mut cheapest) = (Vec::new(), Vec::new());
    for chunk in idx.chunks(64) {
        let c =
            costs(w, &set.preds_of(chunk, dev)?, &set.goals_of(chunk, dev)?)?.to_vec2::<f32>()?;
        for (row, &i) in c.iter().zip(chunk) {
            let d: Vec<f64> = set.dist[i * CANDIDATES..(i + 1) * CANDIDATES]
                .iter()
                .map(|&x| f64::from(x))
                .collect();
            let cost: Vec<f64> = row.iter().map(|&x| f64::from(x)).collect();
            rank.push(spearman(&d, &cost));
            let j = (0..CANDIDATES)
                .min_by(|&a, &b| cost[a].total_cmp(&cost[b]))
                .expect("candidates");
            cheapest.push(d[j]);
        }
    }
    Ok((rank, cheapest))
}

fn show(label: &str, set: &Windows, (rank, cheapest): &(Vec<f64>, Vec<f64>)) {
    let ci = |v: &[f64]| {
        let (lo, hi) = bootstrap_mean_ci(v, 2000, 0);
        format!(
            "{:.3} [{lo:.3}, {hi:.3}]",
            v.iter().sum::<f64>() / v.len() as f64
        )
    };
    println!(
        "  {label:<9} {:<28} {:>4} windows: ranking {}, cheapest draw {} m",
        set.name,
        rank.len(),
        ci(rank),
        ci(cheapest)
    );
}

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [model, out, steps, lr, windows, train, rest @ ..] = args.as_slice() else {
        anyhow::bail!(
            "usage: ranking_head MODEL OUT STEPS LR WINDOWS TRAIN[,TRAIN...] [EVAL[,EVAL...]]"
        );
    };
    let steps: usize = steps
        .parse()
        .map_err(|e| anyhow::anyhow!("STEPS {steps:?}: {e}"))?;
    let lrs: Vec<f64> = lr
        .split(',')
        .map(|x| x.parse().map_err(|e| anyhow::anyhow!("LR {x:?}: {e}")))
        .collect::<anyhow::Result<_>>()?;
    let windows: usize = windows
        .parse()
        .map_err(|e| anyhow::anyhow!("WINDOWS {windows:?}: {e}"))?;
    let train: Vec<(String, Split)> = train
        .split(',')
        .map(parse_dataset)
        .collect::<anyhow::Result<_>>()?;
    let eval: Vec<(String, Split)> = match rest.first() {
        Some(s) => s
            .split(',')
            .map(parse_dataset)
            .collect::<anyhow::Result<_>>()?,
        None => Vec::new(),
    };
    let dev = Device::Cpu;
    let model_dir = Path::new(model);
    let wm = wmnav_planner::WorldModel::load(model_dir, &dev)?;
    let f = wm.config().grid.0 * wm.config().grid.1 * wm.config().feat_dim;
    // The starting head: the model's own planner.toml cost head, or the identity.
    // (`cost_head` resolved against the model's folder, as the `wm` agent reads it.)
    let start = wmnav::agent::model_planner_settings(model_dir)?
        .and_then(|t| t.get("cost_head")?.as_str().map(std::path::PathBuf::from));
    let w0 = match &start {
        Some(file) => {
            let h = CostHead::load(
                file,
                wm.config().grid.0 * wm.config().grid.1,
                wm.config().feat_dim,
            )?;
            println!(
                "starting head: {} ({} x {})",
                file.display(),
                h.output_width(),
                h.input_width()
            );
            Tensor::from_vec(h.weights(), (h.output_width(), h.input_width()), &dev)?
        }
        None => {
            println!("starting head: the identity ({f} x {f})");
            Tensor::eye(f, DType::F32, &dev)?
        }
    };
    let sets: Vec<Windows> = train
        .iter()
        .enumerate()
        .map(|(i, d)| collect(&wm, &w0, model_dir, d, windows, 0x7a11 + i as u64))
        .collect::<anyhow::Result<_>>()?;
    let evals: Vec<Windows> = eval
        .iter()
        .enumerate()
        .map(|(i, d)| collect(&wm, &w0, model_dir, d, windows, 0xe7a1 + i as u64))
        .collect::<anyhow::Result<_>>()?;
    // A tenth of each training set's windows held out.
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let mut fit: Vec<(usize, usize)> = Vec::new();
    let mut held: Vec<Vec<usize>> = Vec::new();
    for (s, set) in sets.iter().enumerate() {
        let mut idx: Vec<usize> = (0..set.n).collect();
        idx.shuffle(&mut rng);
        let cut = set.n / 10;
        held.push(idx[..cut].to_vec());
        fit.extend(idx[cut..].iter().map(|&i| (s, i)));
    }
    // Every scored set with the windows it is scored on: the held-out tenth
    // of each training set, then every window of each eval set.
    let all: Vec<Vec<usize>> = evals.iter().map(|set| (0..set.n).collect()).collect();
    let scored: Vec<(&str, &Windows, &Vec<usize>)> = sets
        .iter()
        .zip(&held)
        .map(|(set, idx)| ("held out", set, idx))
        .chain(evals.iter().zip(&all).map(|(set, idx)| ("eval", set, idx)))
        .collect();
    println!("before (the starting head):");
    let before: Vec<(Vec<f64>, Vec<f64>)> = scored
        .iter()
        .map(|&(kind, set, idx)| {
            let b = score(&w0, set, idx, &dev)?;
            show(kind, set, &b);
            Ok(b)
        })
        .collect::<anyhow::Result<_>>()?;
    // A fitted head's scores, each paired against the starting head's on the same windows and draws.
    let report = |label: &str, w: &Tensor| -> anyhow::Result<()> {
        println!("{label}:");
        let diff = |a: &[f64], b: &[f64]| -> String {
            let d: Vec<f64> = a.iter().zip(b).map(|(x, y)| x - y).collect();
            let (lo, hi) = bootstrap_mean_ci(&d, 2000, 0);
            format!(
                "{:+.3} [{lo:+.3}, {hi:+.3}]",
                d.iter().sum::<f64>() / d.len() as f64
            )
        };
        for (&(kind, set, idx), b) in scored.iter().zip(&before) {
            let now = score(w, set, idx, &dev)?;
            show(kind, set, &now);
            println!(
                "            - the starting head: ranking {}, cheapest draw {} m",
                diff(&now.0, &b.0),
                diff(&now.1, &b.1)
            );
        }
        Ok(())
    };
    let held_loss = |w: &Tensor, log_t: &Tensor| -> anyhow::Result<f32> {
        let (mut sum, mut n) = (0f32, 0usize);
        for (s, set) in sets.iter().enumerate() {
            for chunk in held[s].chunks(64) {
                let l = loss(
                    w,
                    log_t,
                    &set.preds_of(chunk, &dev)?,
                    &set.goals_of(chunk, &dev)?,
                    &set.dist_of(chunk, &dev)?,
                )?;
                sum += l.to_scalar::<f32>()? * chunk.len() as f32;
                n += chunk.len();
            }
        }
        Ok(sum / n.max(1) as f32)
    };
    for (li, &lr) in lrs.iter().enumerate() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let w = Var::from_tensor(&w0)?;
        let log_t = Var::from_tensor(&Tensor::new(0.02f32.ln(), &dev)?)?;
        println!(
            "lr {lr}: held-out loss at the start {:.4}",
            held_loss(w.as_tensor(), log_t.as_tensor())?
        );
        let config = AdamWConfig {
            weight_decay: 0.0,
            ..AdamWConfig::default()
        };
        let mut opt = AdamW::new(vec![("w".into(), w.clone())], config)?;
        // The temperature only sets how sharp the cost's softmax is: its own, faster rate.
        let mut opt_t = AdamW::new(vec![("log_t".into(), log_t.clone())], config)?;
        let t0 = std::time::Instant::now();
        let mut recent = Vec::new();
        for step in 1..=steps {
            let mut total = Tensor::zeros((), DType::F32, &dev)?;
            // BATCH windows drawn over every training set, each set's scored together.
            let drawn: Vec<(usize, usize)> = (0..BATCH)
                .map(|_| fit[rng.random_range(0..fit.len())])
                .collect();
            for (s, set) in sets.iter().enumerate() {
                let idx: Vec<usize> = drawn
                    .iter()
                    .filter(|&&(si, _)| si == s)
                    .map(|&(_, i)| i)
                    .collect();
                if idx.is_empty() {
                    continue;
                }
                let l = loss(
                    w.as_tensor(),
                    log_t.as_tensor(),
                    &set.preds_of(&idx, &dev)?,
                    &set.goals_of(&idx, &dev)?,
                    &set.dist_of(&idx, &dev)?,
                )?;
                total = (total + l.affine(idx.len() as f64 / BATCH as f64, 0.0)?)?;
            }
            recent.push(total.to_scalar::<f32>()?);
            let grads = total.backward()?;
            let p = step as f64 / steps as f64;
            let sched = if p < 0.05 {
                p / 0.05
            } else {
                0.5 * (1.0 + (std::f64::consts::PI * (p - 0.05) / 0.95).cos())
            };
            opt.step(&grads, lr * sched)?;
            opt_t.step(&grads, TEMPERATURE_RATE * sched)?;
            if step % (steps / 10).max(1) == 0 {
                let m = recent.iter().sum::<f32>() / recent.len() as f32;
                println!(
                    "step {step}: loss {m:.4}, held out {:.4}, temperature {:.4} ({:.0} s)",
                    held_loss(w.as_tensor(), log_t.as_tensor())?,
                    log_t.as_tensor().exp()?.to_scalar::<f32>()?,
                    t0.elapsed().as_secs_f64()
                );
                recent.clear();
            }
        }
        report(&format!("after {steps} steps (lr {lr})"), w.as_tensor())?;
        let file = if lrs.len() == 1 {
            out.clone()
        } else {
            format!("{out}.{li}")
        };
        w.as_tensor().save_safetensors("w", &file)?;
        println!("wrote {file} (w {:?})", w.as_tensor().dims());
    }
    Ok(())
}
