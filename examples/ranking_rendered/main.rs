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
//! episode's first step is), `WMNAV_HEAD=FILE` a learned linear cost metric
//! on 2 x 2 cells (`examples/cost_head.rs`) on the rendered views and the
//! model's predictions.
//!
//! `cargo run --release --example ranking_rendered -- data/default [N] [ENCODER] [MODEL [MODEL...]]`

mod head;
mod model;
mod rendered;
mod vectors;

use candle_core::Device;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use wmnav::record::{Dataset, Split};
use wmnav_learn::model_inputs::load_pooled_split;
use wmnav_planner::encoder::load_encoder;
use wmnav_planner::metrics::{bootstrap_mean_ci, spearman};
use wmnav_planner::{UnicyclePrior, WorldModel};
use wmnav_renderer::{CameraConfig, Renderer, RendererConfig, RgbImage};
use wmnav_scenes::parse_scene;

use model::{ModelScores, Scored};
use rendered::{Candidates, RenderedWindow, DRAWS, VARIANTS};

/// Prints a figure's mean over windows with its bootstrap 95 % interval.
pub type Show = dyn Fn(&str, &[f64]);

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let Some(data) = args.get(1) else {
        anyhow::bail!("usage: ranking_rendered DATASET [WINDOWS] [ENCODER] [MODEL [MODEL...]]");
    };
    // WMNAV_K sets the horizon (6 by default): the goal is the frame K ahead.
    let k_env = std::env::var("WMNAV_K").ok();
    let k: usize = k_env.as_deref().map_or(Ok(6), str::parse)?;
    let windows: usize = args.get(2).map_or(Ok(128), |s| s.parse())?;
    let name = args.get(3).map_or("tiny-dino", |s| s.as_str());
    let ds = Dataset::open(std::path::Path::new(data))?;
    // WMNAV_SPLIT=train|val scores another split (the test split by default).
    let split = match std::env::var("WMNAV_SPLIT").as_deref() {
        Ok("train") => Split::Train,
        Ok("val") => Split::Val,
        _ => Split::Test,
    };
    let manifest = ds.manifest(split)?;
    // The model and the ensemble's other members, each with the cache at its own grid.
    let mut loaded: Vec<(WorldModel, wmnav_learn::model_inputs::PooledSplit)> = Vec::new();
    for dir in args.iter().skip(4) {
        let m = WorldModel::load(std::path::Path::new(dir), &Device::Cpu)?;
        anyhow::ensure!(
            m.state.encoder == name,
            "{} reads {:?}, not {name:?}",
            m.dir.display(),
            m.state.encoder
        );
        let cached = load_pooled_split(&ds, name, split, m.config().grid)?;
        loaded.push((m, cached));
    }
    // The training split's mean pooled unit vector (for the centred model costs).
    let train_mean: Vec<f64> = match loaded.first() {
        Some((m, _)) => {
            let tr = load_pooled_split(&ds, name, Split::Train, m.config().grid)?;
            let mut sum = vec![0f64; tr.d];
            let mut count = 0usize;
            for t in &tr.trajectories {
                for f in t.features.chunks(tr.frame_len()) {
                    let u = vectors::unit_pool(f, tr.d);
                    sum.iter_mut().zip(&u).for_each(|(s, x)| *s += x);
                    count += 1;
                }
            }
            sum.into_iter().map(|x| x / count.max(1) as f64).collect()
        }
        None => Vec::new(),
    };
    let scored = loaded
        .split_first()
        .map(|((model, cached), members)| Scored {
            model,
            cached,
            members,
            train_mean: &train_mean,
            still_context: std::env::var("WMNAV_CONTEXT").as_deref() == Ok("still"),
        });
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
    let mut scores = ModelScores::default();
    let head = match std::env::var("WMNAV_HEAD") {
        Ok(p) => Some(wmnav_planner::cost_head::CostHead::load(
            std::path::Path::new(&p),
            4,
            128,
        )?),
        Err(_) => None,
    };
    let mut head_scores = head::HeadScores::default();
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
            let cands =
                Candidates::draw(&prior, &mut rng, t.poses[current], t.poses[current + k], k);
            let goal_image = RgbImage {
                width: t.meta.camera.width,
                height: t.meta.camera.height,
                data: t.frames[(current + k) * frame..(current + k + 1) * frame].to_vec(),
            };
            let rendered = RenderedWindow::render(
                &mut renderer,
                &camera,
                encoder.as_ref(),
                &cands,
                goal_image,
            )?;
            for (r, cost) in rhos.iter_mut().zip(&rendered.costs) {
                r.push(spearman(&cands.truth, cost));
            }
            if let Some(s) = &scored {
                scores.add(s, (ti, current, k), &cands, &rendered)?;
            }
            if let Some(h) = &head {
                head_scores.add(h, scored.as_ref(), (ti, current, k), &cands, &rendered)?;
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
    if let Some(s) = &scored {
        scores.print(&s.model.dir.display().to_string(), s.members.len(), &show);
    }
    if head.is_some() {
        head_scores.print(&show);
    }
    Ok(())
}
