//! The offline candidate ranking (docs/planning.md) with perfect dynamics:
//! per window of a dataset's test split, 64 draws from CEM's prior are
//! dead-reckoned from the recorded pose, the view where each ends is
//! rendered and encoded, and the planning cost `1 - cos(pool(enc(end)),
//! pool(enc(goal frame)))` is ranked against the true end-pose distance to
//! the recorded goal pose (position + 0.5 m/rad of heading), as
//! `offline-eval` ranks a learned predictor's cost. It says how well an
//! encoder's own geometry orders CEM's candidates: what `cem-render` plans
//! with. Windows: every 8th frame from the 4th of each test trajectory,
//! goal 6 steps ahead, the first N in manifest order.
//!
//! Besides the paper's pooled cost it scores three variants of the same
//! rendered features (per-cell cost on 2 x 2 and 4 x 4 cells, and the
//! pooled cost centred on the window's candidates' mean).
//!
//! With a MODEL (a `wmnav train` run whose encoder is ENCODER, with its
//! feature cache in the dataset) it also scores the same candidates with the
//! model's predicted cost from the cached context, and prints the cost
//! fidelity: the Spearman of the model's cost with the rendered cost, the
//! part of the ranking the learned predictor keeps.
//!
//! With more model directories after MODEL it also scores their ensemble:
//! the mean of every model's predicted cost for the same candidates, its
//! ranking, fidelity and spread ratio (a cheap test of whether the models'
//! errors are independent enough for an ensemble to plan better).
//!
//! `WMNAV_SPLIT=train|val` scores another split, `WMNAV_K=k` another horizon,
//! `WMNAV_OMEGA_STD=w` candidates from a prior with another yaw-rate spread,
//! `WMNAV_CONTEXT=still` a context of the current frame alone (padded as an
//! episode's first step is).
//!
//! `cargo run --release --example ranking_rendered -- data/default [N] [ENCODER] [MODEL [MODEL...]]`

use candle_core::{Device, Tensor};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use wmnav::record::{Dataset, Split};
use wmnav_learn::model_inputs::{context_tensors, load_pooled_split, pool_grid, PooledSplit};
use wmnav_planner::encoder::load_encoder;
use wmnav_planner::latent_planner::plan_costs_of;
use wmnav_planner::metrics::{bootstrap_mean_ci, spearman};
use wmnav_planner::se2::{dead_reckon, relative_action};
use wmnav_planner::{Action, GoalCost, UnicyclePrior, WorldModel};
use wmnav_renderer::{CameraConfig, Renderer, RendererConfig, RgbImage};
use wmnav_scenes::{parse_scene, Pose2};

const DRAWS: usize = 64;
const METRES_PER_RADIAN: f64 = 0.5;
/// Gains on the predicted change from the current frame, scored as costs.
const GAINS: [f64; 4] = [1.0, 1.5, 2.0, 3.0];

/// One way to score a candidate's rendered end view against the goal view.
struct Variant {
    label: &'static str,
    /// Cells of the cost: `(1, 1)` is the paper's pooled vector; more cells
    /// average the per-cell `1 - cos`.
    cells: (usize, usize),
    /// Subtract the mean over the window's candidates before comparing.
    centred: bool,
}

const VARIANTS: [Variant; 4] = [
    Variant {
        label: "pooled (paper)",
        cells: (1, 1),
        centred: false,
    },
    Variant {
        label: "2x2 cells",
        cells: (2, 2),
        centred: false,
    },
    Variant {
        label: "4x4 cells",
        cells: (4, 4),
        centred: false,
    },
    Variant {
        label: "pooled, centred on the candidates",
        cells: (1, 1),
        centred: true,
    },
];

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let Some(data) = args.get(1) else {
        anyhow::bail!("usage: ranking_rendered DATASET [WINDOWS] [ENCODER] [MODEL]");
    };
    // WMNAV_K sets the horizon (6 by default): the goal is the frame K ahead.
    let k_env = std::env::var("WMNAV_K").ok();
    let k: usize = k_env.as_deref().map_or(Ok(6), str::parse)?;
    let windows: usize = args.get(2).map_or(Ok(128), |s| s.parse())?;
    let name = args.get(3).map_or("tiny-dino", |s| s.as_str());
    let model = match args.get(4) {
        Some(dir) => Some(WorldModel::load(std::path::Path::new(dir), &Device::Cpu)?),
        None => None,
    };
    // The ensemble's other members, each with the cache at its own grid.
    let members: Vec<WorldModel> = args
        .iter()
        .skip(5)
        .map(|dir| WorldModel::load(std::path::Path::new(dir), &Device::Cpu))
        .collect::<Result<_, _>>()?;
    let ds = Dataset::open(std::path::Path::new(data))?;
    // WMNAV_SPLIT=train|val scores another split (the test split by default).
    let split = match std::env::var("WMNAV_SPLIT").as_deref() {
        Ok("train") => Split::Train,
        Ok("val") => Split::Val,
        _ => Split::Test,
    };
    let manifest = ds.manifest(split)?;
    let cached = match &model {
        Some(m) => {
            anyhow::ensure!(
                m.state.encoder == name,
                "the model reads {:?}, not {name:?}",
                m.state.encoder
            );
            Some(load_pooled_split(&ds, name, split, m.config().grid)?)
        }
        None => None,
    };
    let member_cached = members
        .iter()
        .map(|m| {
            anyhow::ensure!(
                m.state.encoder == name,
                "{} reads {:?}",
                m.dir.display(),
                m.state.encoder
            );
            load_pooled_split(&ds, name, split, m.config().grid)
        })
        .collect::<anyhow::Result<Vec<_>>>()?;
    let (mut ens_rho, mut ens_fidelity, mut ens_spread) = (Vec::new(), Vec::new(), Vec::new());
    // The training split's mean pooled unit vector (for the centred model costs).
    let train_mean: Option<Vec<f64>> = match &model {
        Some(m) => {
            let tr = load_pooled_split(&ds, name, Split::Train, m.config().grid)?;
            let mut sum = vec![0f64; tr.d];
            let mut count = 0usize;
            for t in &tr.trajectories {
                for f in t.features.chunks(tr.frame_len()) {
                    let u = unit_pool(f, tr.d);
                    sum.iter_mut().zip(&u).for_each(|(s, x)| *s += x);
                    count += 1;
                }
            }
            Some(sum.into_iter().map(|x| x / count.max(1) as f64).collect())
        }
        None => None,
    };
    let encoder = load_encoder(name, None, &Device::Cpu)?;
    let mut renderer = Renderer::new(RendererConfig::default())?;
    let camera = CameraConfig::default();
    // WMNAV_OMEGA_STD draws the candidates from a prior with another yaw-rate
    // spread (CEM's default 0.7 rad/s).
    let mut prior = UnicyclePrior::default();
    if let Ok(w) = std::env::var("WMNAV_OMEGA_STD") {
        prior.omega_std = w.parse()?;
    }
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let mut rhos: Vec<Vec<f64>> = vec![Vec::new(); VARIANTS.len()];
    let (mut model_rho, mut fidelity, mut spread_ratio) = (Vec::new(), Vec::new(), Vec::new());
    let (mut pooled_err, mut copy_err, mut rendered_spread) = (Vec::new(), Vec::new(), Vec::new());
    let mut alt: Vec<Vec<f64>> = vec![Vec::new(); 5];
    let mut cell_fidelity = Vec::new();
    // By how far a candidate turns: [low half, high half] x [rendered
    // ranking, model ranking, fidelity].
    let mut by_turn: [[Vec<f64>; 3]; 2] = Default::default();
    let mut median_turn = Vec::new();
    // How far the candidates drive: [Spearman(rendered cost, distance),
    // Spearman(model cost, distance), distance of the rendered cost's
    // cheapest candidate, of the model's cheapest, of the truth's].
    let mut by_distance: [Vec<f64>; 5] = Default::default();
    // Standing still for the horizon: the share of the candidates cheaper
    // than it, [rendered (its end view is the current frame), model].
    let mut beat_idle: [Vec<f64>; 2] = Default::default();
    // Mean cosines over a window's candidates: [prediction to its own rendered
    // end view, prediction to the recorded future, rendered end view to the
    // recorded future, current frame to the recorded future, prediction to
    // the current frame, rendered end view to the current frame].
    let mut pull: [Vec<f64>; 6] = Default::default();
    // The predicted change from the current frame scaled by a gain: [ranking,
    // fidelity] per gain.
    let mut gains: Vec<[Vec<f64>; 2]> = vec![Default::default(); GAINS.len()];
    let mut uploaded = String::new();
    'all: for (ti, meta) in manifest.trajectories.iter().enumerate() {
        let t = ds.load(meta)?;
        if uploaded != meta.scene {
            // The geometry only: the recorder's scene files may hold episodes
            // that today's stricter episode rules reject.
            let path = std::path::Path::new(data).join(&meta.scene_file);
            let text = std::fs::read_to_string(&path)?;
            let layout = text.split("[[episodes]]").next().unwrap_or_default();
            let scene = parse_scene(layout, &path, &Default::default())?;
            renderer.upload_scene(&scene);
            uploaded = meta.scene.clone();
        }
        let frame = (t.meta.camera.width * t.meta.camera.height * 3) as usize;
        let mut current = 3;
        while current + k <= t.meta.steps {
            if rhos[0].len() >= windows {
                break 'all;
            }
            let s = t.poses[current];
            let goal_rel = relative_action(s, t.poses[current + k]);
            let cands: Vec<Vec<Action>> = (0..DRAWS).map(|_| prior.sample(&mut rng, k)).collect();
            let mut ends = Vec::with_capacity(DRAWS);
            let mut turns = Vec::with_capacity(DRAWS);
            let mut truth = Vec::with_capacity(DRAWS);
            let driven: Vec<f64> = cands
                .iter()
                .map(|c| c.iter().map(|a| a.dx.hypot(a.dy)).sum())
                .collect();
            for c in &cands {
                let e = *dead_reckon(c).last().expect("horizon >= 1");
                turns.push(e.theta.abs());
                let (sy, cy) = s[2].sin_cos();
                ends.push(Pose2::new(
                    s[0] + cy * e.x - sy * e.y,
                    s[1] + sy * e.x + cy * e.y,
                    s[2] + e.theta,
                ));
                let dh = wmnav_scenes::wrap_angle(e.theta - goal_rel.dtheta());
                truth.push(
                    (e.x - goal_rel.dx).hypot(e.y - goal_rel.dy) + METRES_PER_RADIAN * dh.abs(),
                );
            }
            let mut images = renderer.render_views(&ends, &camera)?;
            images.push(RgbImage {
                width: t.meta.camera.width,
                height: t.meta.camera.height,
                data: t.frames[(current + k) * frame..(current + k + 1) * frame].to_vec(),
            });
            let refs: Vec<&RgbImage> = images.iter().collect();
            let (v, grid, [_, n, d]) = wmnav::agent::encode_frames(encoder.as_ref(), &refs)
                .map_err(anyhow::Error::msg)?
                .expect("images");
            let mut rendered_cost = Vec::new();
            let mut rendered_cells = Vec::new();
            for (vi, variant) in VARIANTS.iter().enumerate() {
                let cost = variant_costs(&v, grid, (n, d), variant);
                rhos[vi].push(spearman(&truth, &cost));
                match vi {
                    0 => rendered_cost = cost,
                    1 => rendered_cells = cost,
                    _ => {}
                }
            }
            if let (Some(m), Some(per)) = (&model, &cached) {
                let (cost, ctx, past, recorded) = predicted_costs(m, per, ti, current, k, &cands)?;
                let goal = per.frame(ti, current + k)?;
                let last = per.frame(ti, current)?;
                let last_sum = pooled_sum(&last.flatten_all()?.to_vec1::<f32>()?, per.d);
                model_rho.push(spearman(&truth, &cost));
                if !members.is_empty() {
                    let mut sum = cost.clone();
                    for (mm, mc) in members.iter().zip(&member_cached) {
                        let (c, ..) = predicted_costs(mm, mc, ti, current, k, &cands)?;
                        sum.iter_mut().zip(&c).for_each(|(s, x)| *s += x);
                    }
                    ens_rho.push(spearman(&truth, &sum));
                    ens_fidelity.push(spearman(&rendered_cost, &sum));
                    let n = (members.len() + 1) as f64;
                    ens_spread.push(std_dev(&sum) / n / std_dev(&rendered_cost).max(1e-12));
                }
                // The same predictions scored other ways.
                let plan_t = {
                    let v: Vec<f32> = cands
                        .iter()
                        .flat_map(|p| p.iter().flat_map(|a| a.to_array().map(|x| x as f32)))
                        .collect();
                    Tensor::from_vec(v, (cands.len(), k, 4), &Device::Cpu)?
                };
                let pred = m.predictor.rollout_shared(&ctx, &past, &plan_t)?;
                let finals: Vec<f32> = pred.narrow(1, k - 1, 1)?.flatten_all()?.to_vec1()?;
                let preds: Vec<Vec<f64>> = finals
                    .chunks(per.frame_len())
                    .map(|f| unit_pool(f, per.d))
                    .collect();
                let goal_v = goal.flatten_all()?.to_vec1::<f32>()?;
                let g = unit_pool(&goal_v, per.d);
                {
                    let rendered: Vec<Vec<f64>> =
                        v.chunks(n * d).map(|f| unit_pool(f, d)).collect();
                    let (views, future) = rendered.split_at(cands.len());
                    let now = unit(last_sum.clone());
                    let mean = |xs: Vec<f64>| xs.iter().sum::<f64>() / xs.len() as f64;
                    pull[0].push(mean(
                        preds.iter().zip(views).map(|(p, r)| dot(p, r)).collect(),
                    ));
                    pull[1].push(mean(preds.iter().map(|p| dot(p, &g)).collect()));
                    pull[2].push(mean(views.iter().map(|r| dot(r, &future[0])).collect()));
                    pull[3].push(dot(&now, &g));
                    pull[4].push(mean(preds.iter().map(|p| dot(p, &now)).collect()));
                    pull[5].push(mean(views.iter().map(|r| dot(r, &now)).collect()));
                }
                let mu = train_mean.as_ref().expect("model");
                let cand_mu: Vec<f64> = (0..per.d)
                    .map(|k| preds.iter().map(|p| p[k]).sum::<f64>() / preds.len() as f64)
                    .collect();
                for (vi, centre) in [None, Some(mu), Some(&cand_mu)].into_iter().enumerate() {
                    let c: Vec<f64> = preds
                        .iter()
                        .map(|p| centred_cost(p, &g, centre, false))
                        .collect();
                    alt[vi].push(spearman(&truth, &c));
                }
                let c: Vec<f64> = preds
                    .iter()
                    .map(|p| centred_cost(p, &g, Some(mu), true))
                    .collect();
                alt[3].push(spearman(&truth, &c));
                // Per cell of the model's grid: the mean of each cell's 1 - cos.
                let c: Vec<f64> = finals
                    .chunks(per.frame_len())
                    .map(|f| {
                        f.chunks(per.d)
                            .zip(goal_v.chunks(per.d))
                            .map(|(a, b)| {
                                let u = unit_pool(a, per.d);
                                let w = unit_pool(b, per.d);
                                1.0 - dot(&u, &w)
                            })
                            .sum::<f64>()
                            / per.n as f64
                    })
                    .collect();
                alt[4].push(spearman(&truth, &c));
                let final_sums: Vec<Vec<f64>> = finals
                    .chunks(per.frame_len())
                    .map(|f| pooled_sum(f, per.d))
                    .collect();
                for (&gain, [r, f]) in GAINS.iter().zip(&mut gains) {
                    let c: Vec<f64> = final_sums
                        .iter()
                        .map(|p| {
                            let scaled: Vec<f64> = p
                                .iter()
                                .zip(&last_sum)
                                .map(|(x, n)| n + gain * (x - n))
                                .collect();
                            centred_cost(&scaled, &g, None, false)
                        })
                        .collect();
                    r.push(spearman(&truth, &c));
                    f.push(spearman(&rendered_cost, &c));
                }
                cell_fidelity.push(spearman(&rendered_cells, &c));
                // The pooled error (the cost's own metric) of the model's K-th
                // prediction under the recorded actions, and of copying the last frame.
                pooled_err.push(
                    plan_costs_of(
                        m.predictor.as_ref(),
                        &ctx,
                        &past,
                        &goal,
                        &[recorded],
                        GoalCost::Final,
                    )?[0],
                );
                let copy = wmnav_planner::wm::losses::planning_cost(
                    &last.unsqueeze(0)?,
                    &goal.unsqueeze(0)?,
                )?;
                copy_err.push(f64::from(copy.to_vec1::<f32>()?[0]));
                let idle = plan_costs_of(
                    m.predictor.as_ref(),
                    &ctx,
                    &past,
                    &goal,
                    &[vec![Action::IDLE; k]],
                    GoalCost::Final,
                )?[0];
                let share = |xs: &[f64], x: f64| {
                    xs.iter().filter(|&&c| c < x).count() as f64 / xs.len() as f64
                };
                beat_idle[0].push(share(&rendered_cost, *copy_err.last().expect("pushed")));
                beat_idle[1].push(share(&cost, idle));
                fidelity.push(spearman(&rendered_cost, &cost));
                let mut order: Vec<usize> = (0..cands.len()).collect();
                order.sort_by(|&a, &b| turns[a].total_cmp(&turns[b]));
                median_turn.push(turns[order[order.len() / 2]].to_degrees());
                for (half, idx) in order.chunks(cands.len().div_ceil(2)).enumerate() {
                    let pick = |xs: &[f64]| idx.iter().map(|&i| xs[i]).collect::<Vec<f64>>();
                    let (t, r, m) = (pick(&truth), pick(&rendered_cost), pick(&cost));
                    by_turn[half][0].push(spearman(&t, &r));
                    by_turn[half][1].push(spearman(&t, &m));
                    by_turn[half][2].push(spearman(&r, &m));
                }
                spread_ratio.push(std_dev(&cost) / std_dev(&rendered_cost).max(1e-12));
                by_distance[0].push(spearman(&rendered_cost, &driven));
                by_distance[1].push(spearman(&cost, &driven));
                for (slot, xs) in [(2, &rendered_cost), (3, &cost), (4, &truth)] {
                    by_distance[slot].push(driven[argmin(xs)]);
                }
                rendered_spread.push(std_dev(&rendered_cost));
            }
            current += 8;
        }
    }
    let show = |label: &str, xs: &[f64]| {
        let mean = xs.iter().sum::<f64>() / xs.len().max(1) as f64;
        let (lo, hi) = bootstrap_mean_ci(xs, 2000, 0);
        println!("{label}: {mean:.3} [{lo:.3}, {hi:.3}]");
    };
    println!(
        "{name}: {} windows of {data}'s {} split, {DRAWS} prior draws each; candidate ranking (Spearman with the true end-pose distance):",
        rhos[0].len(),
        split.as_str()
    );
    for (variant, r) in VARIANTS.iter().zip(&rhos) {
        show(
            &format!("  rendered end views (perfect dynamics), {}", variant.label),
            r,
        );
    }
    if let Some(m) = &model {
        let label = m.dir.display();
        show(&format!("  model {label}, predicted cost"), &model_rho);
        for (label, xs) in [
            "candle rollout, paper cost (check)",
            "centred on the training mean",
            "centred on the candidates' mean",
            "projection on the goal's centred direction",
            "per cell of its grid (mean of each cell's 1 - cos)",
        ]
        .iter()
        .zip(&alt)
        {
            show(&format!("  model, {label}"), xs);
        }
        show(
            &format!("  cost fidelity: Spearman(model cost, rendered cost), {label}"),
            &fidelity,
        );
        show(
            &format!(
                "  pooled error 1 - cos(pool(pred_K), pool(true_K)), recorded actions, {label}"
            ),
            &pooled_err,
        );
        show("  the same for copying the last context frame", &copy_err);
        show(
            "  the rendered cost's spread over the candidates (std)",
            &rendered_spread,
        );
        show(&format!("  cell-cost fidelity: Spearman(model per-cell cost, rendered 2x2-cell cost), {label}"), &cell_fidelity);
        show(
            &format!("  spread ratio: std(model cost) / std(rendered cost), {label}"),
            &spread_ratio,
        );
        for (label, xs) in [
            "cos(prediction, its own rendered end view)",
            "cos(prediction, the recorded future frame)",
            "cos(rendered end view, the recorded future frame)",
            "cos(current frame, the recorded future frame)",
            "cos(prediction, the current frame)",
            "cos(rendered end view, the current frame)",
        ]
        .iter()
        .zip(&pull)
        {
            show(&format!("  mean over candidates, {label}"), xs);
        }
        for (gain, [r, f]) in GAINS.iter().zip(&gains) {
            show(&format!("  predicted change x {gain}: ranking"), r);
            show("    cost fidelity", f);
        }
        show(
            "  the candidates' median |end heading change| (deg), split there",
            &median_turn,
        );
        for (half, label) in ["turning least", "turning most"].iter().enumerate() {
            let [r, m, f] = &by_turn[half];
            show(
                &format!("  the half of the candidates {label}: rendered ranking"),
                r,
            );
            show("    model ranking", m);
            show("    cost fidelity", f);
        }
        for (label, xs) in [
            "Spearman(rendered cost, distance driven)",
            "Spearman(model cost, distance driven)",
            "distance driven by the rendered cost's cheapest candidate (m)",
            "distance driven by the model's cheapest candidate (m)",
            "distance driven by the candidate nearest the goal pose (m)",
        ]
        .iter()
        .zip(&by_distance)
        {
            show(&format!("  {label}"), xs);
        }
        show(
            "  share of the candidates cheaper than standing still, rendered",
            &beat_idle[0],
        );
        show("    model", &beat_idle[1]);
        if !members.is_empty() {
            let n = members.len() + 1;
            show(
                &format!("  ensemble of {n} (mean predicted cost), ranking"),
                &ens_rho,
            );
            show(&format!("  ensemble of {n}, cost fidelity"), &ens_fidelity);
            show(&format!("  ensemble of {n}, spread ratio"), &ens_spread);
        }
    }
    Ok(())
}

/// A model's predicted cost of each candidate for the window at `current`
/// of trajectory `ti` (context, past actions and goal built as
/// `offline-eval` builds them, the goal the frame `k` steps ahead), with the
/// context and past-action tensors and the recorded plan of the `k` steps.
fn predicted_costs(
    m: &WorldModel,
    per: &PooledSplit,
    ti: usize,
    current: usize,
    k: usize,
    cands: &[Vec<Action>],
) -> anyhow::Result<(Vec<f64>, Tensor, Tensor, Vec<Action>)> {
    let c = m.config().context;
    let win = per.window_at(ti, current, c, k).expect("window fits");
    let frames: Vec<Tensor> = win
        .context
        .chunks(per.frame_len())
        .map(|f| Tensor::from_vec(f.to_vec(), (per.n, per.d), &Device::Cpu))
        .collect::<candle_core::Result<_>>()?;
    let to_actions = |xs: &[[f32; 4]]| -> Vec<Action> {
        xs.iter()
            .map(|a| Action::from_array(a.map(f64::from)))
            .collect()
    };
    // WMNAV_CONTEXT=still gives the model the current frame alone, padded
    // as an episode's first step is (the robot stood still before).
    let (ctx, past) = if std::env::var("WMNAV_CONTEXT").as_deref() == Ok("still") {
        context_tensors(&frames[c - 1..], &[], c)?
    } else {
        context_tensors(&frames, &to_actions(&win.past), c)?
    };
    let goal = per.frame(ti, current + k)?;
    let cost = plan_costs_of(
        m.predictor.as_ref(),
        &ctx,
        &past,
        &goal,
        cands,
        GoalCost::Final,
    )?;
    Ok((cost, ctx, past, to_actions(&win.plan)))
}

/// The cost of each of the first `b - 1` images' tokens against the last's
/// (the goal), `v` holding `b` frames of an `h x w` grid of `d`-vectors.
fn variant_costs(
    v: &[f32],
    grid: (usize, usize),
    (n, d): (usize, usize),
    variant: &Variant,
) -> Vec<f64> {
    let frames = v.len() / (n * d);
    let feats: Vec<Vec<Vec<f64>>> = (0..frames)
        .map(|i| {
            pool_grid(&v[i * n * d..(i + 1) * n * d], grid, d, variant.cells)
                .chunks(d)
                .map(|c| c.iter().map(|&x| f64::from(x)).collect())
                .collect()
        })
        .collect();
    let cands = frames - 1;
    let cells = feats[0].len();
    let centre: Vec<Vec<f64>> = (0..cells)
        .map(|c| {
            (0..d)
                .map(|k| {
                    if variant.centred {
                        feats[..cands].iter().map(|f| f[c][k]).sum::<f64>() / cands as f64
                    } else {
                        0.0
                    }
                })
                .collect()
        })
        .collect();
    let goal = &feats[cands];
    feats[..cands]
        .iter()
        .map(|f| {
            (0..cells)
                .map(|c| {
                    let a: Vec<f64> = f[c].iter().zip(&centre[c]).map(|(x, m)| x - m).collect();
                    let b: Vec<f64> = goal[c].iter().zip(&centre[c]).map(|(x, m)| x - m).collect();
                    let na = a.iter().map(|x| x * x).sum::<f64>().sqrt() + 1e-12;
                    let nb = b.iter().map(|x| x * x).sum::<f64>().sqrt() + 1e-12;
                    1.0 - a.iter().zip(&b).map(|(x, y)| x * y).sum::<f64>() / (na * nb)
                })
                .sum::<f64>()
                / cells as f64
        })
        .collect()
}

fn argmin(xs: &[f64]) -> usize {
    (0..xs.len())
        .min_by(|&a, &b| xs[a].total_cmp(&xs[b]))
        .expect("candidates")
}

fn std_dev(xs: &[f64]) -> f64 {
    let m = xs.iter().sum::<f64>() / xs.len().max(1) as f64;
    (xs.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / xs.len().max(1) as f64).sqrt()
}

/// The unit-norm mean of a frame's `n x d` tokens.
fn unit_pool(f: &[f32], d: usize) -> Vec<f64> {
    unit(pooled_sum(f, d))
}

/// The sum of a frame's `d`-vectors (the pooled vector up to its length).
fn pooled_sum(f: &[f32], d: usize) -> Vec<f64> {
    let mut m = vec![0f64; d];
    for t in f.chunks(d) {
        m.iter_mut().zip(t).for_each(|(s, &x)| *s += f64::from(x));
    }
    m
}

/// `v` scaled to unit length.
fn unit(v: Vec<f64>) -> Vec<f64> {
    let norm = v.iter().map(|x| x * x).sum::<f64>().sqrt() + 1e-12;
    v.into_iter().map(|x| x / norm).collect()
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// `1 - cos(p - c, g - c)`, or with `projection` minus the length of `p - c`
/// along the unit direction of `g - c`.
fn centred_cost(p: &[f64], g: &[f64], centre: Option<&Vec<f64>>, projection: bool) -> f64 {
    let zero = vec![0.0; p.len()];
    let c = centre.unwrap_or(&zero);
    let a: Vec<f64> = p.iter().zip(c).map(|(x, m)| x - m).collect();
    let b: Vec<f64> = g.iter().zip(c).map(|(x, m)| x - m).collect();
    let dot = a.iter().zip(&b).map(|(x, y)| x * y).sum::<f64>();
    let nb = b.iter().map(|x| x * x).sum::<f64>().sqrt() + 1e-12;
    if projection {
        return -dot / nb;
    }
    let na = a.iter().map(|x| x * x).sum::<f64>().sqrt() + 1e-12;
    1.0 - dot / (na * nb)
}
