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
//! `cargo run --release --example ranking_rendered -- data/default [N] [ENCODER]`

use candle_core::Device;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use wmnav::record::{Dataset, Split};
use wmnav_planner::encoder::load_encoder;
use wmnav_planner::metrics::{bootstrap_mean_ci, spearman};
use wmnav_planner::se2::{dead_reckon, relative_action};
use wmnav_planner::UnicyclePrior;
use wmnav_renderer::{CameraConfig, Renderer, RendererConfig, RgbImage};
use wmnav_scenes::{parse_scene, Pose2};

const DRAWS: usize = 64;
const K: usize = 6;
const METRES_PER_RADIAN: f64 = 0.5;

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let Some(data) = args.get(1) else {
        anyhow::bail!("usage: ranking_rendered DATASET [WINDOWS] [ENCODER]");
    };
    let windows: usize = args.get(2).map_or(Ok(128), |s| s.parse())?;
    let name = args.get(3).map_or("tiny-dino", |s| s.as_str());
    let ds = Dataset::open(std::path::Path::new(data))?;
    let manifest = ds.manifest(Split::Test)?;
    let encoder = load_encoder(name, None, &Device::Cpu)?;
    let mut renderer = Renderer::new(RendererConfig::default())?;
    let camera = CameraConfig::default();
    let prior = UnicyclePrior::default();
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let mut rhos = Vec::new();
    let mut uploaded = String::new();
    'all: for meta in &manifest.trajectories {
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
        while current + K <= t.meta.steps {
            if rhos.len() >= windows {
                break 'all;
            }
            let s = t.poses[current];
            let goal_rel = relative_action(s, t.poses[current + K]);
            let cands: Vec<_> = (0..DRAWS).map(|_| prior.sample(&mut rng, K)).collect();
            let mut ends = Vec::with_capacity(DRAWS);
            let mut truth = Vec::with_capacity(DRAWS);
            for c in &cands {
                let e = *dead_reckon(c).last().expect("K >= 1");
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
                data: t.frames[(current + K) * frame..(current + K + 1) * frame].to_vec(),
            });
            let f = wmnav::agent::pooled_unit_features(encoder.as_ref(), &images)
                .map_err(anyhow::Error::msg)?;
            let goal = &f[DRAWS];
            let cost: Vec<f64> = f[..DRAWS]
                .iter()
                .map(|e| 1.0 - e.iter().zip(goal).map(|(a, b)| a * b).sum::<f64>())
                .collect();
            rhos.push(spearman(&truth, &cost));
            current += 8;
        }
    }
    let mean = rhos.iter().sum::<f64>() / rhos.len().max(1) as f64;
    let (lo, hi) = bootstrap_mean_ci(&rhos, 2000, 0);
    println!(
        "{name}, rendered end views (perfect dynamics): candidate ranking {mean:.3} [{lo:.3}, {hi:.3}] over {} windows of {data}'s test split, {DRAWS} prior draws each",
        rhos.len()
    );
    Ok(())
}
