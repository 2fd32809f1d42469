//! The `cem-render` reference row of `wmnav offline-eval --render-reference
//! ENCODER`: on each recorded window, CEM (the run's settings) on the true
//! dynamics, each candidate dead-reckoned from the recorded pose, the view
//! where it ends rendered in the window's scene and encoded with a real
//! image encoder; the cost is the `wm` agent's, `1 - cos(pool(enc(view)),
//! pool(enc(goal frame)))` (paper section 3.4, eq. 7), the goal frame the
//! recorded one K steps on. It is the closed loop's `cem-render` agent on
//! the offline windows: what a perfect predictor reaches with that
//! encoder's cost and this search, the ceiling of every model row on the
//! same encoder. Privileged (reads the recorded pose and the scene).
//!
//! One render and one encoder pass per candidate (768 a window with the
//! paper's 128 x 6; six times that with `--goal-cost mean`, which renders
//! every step). It also renders the recorded end pose once a window: the
//! cost of that view to the recorded goal frame is the render check (0 when
//! the renderer reproduces the recording exactly), kept in
//! [`RenderReference::render_check`] and in the report's notes.

use std::path::PathBuf;

use anyhow::Context;
use candle_core::Device;
use rand_chacha::ChaCha8Rng;
use wmnav_learn::offline::reference::{ReferencePlanner, ReferenceWindow};
use wmnav_planner::encoder::{load_encoder, Encoder};
use wmnav_planner::se2::dead_reckon;
use wmnav_planner::{Action, Cem, GoalCost};
use wmnav_renderer::{Renderer, RendererConfig, RgbImage};
use wmnav_scenes::Pose2;

use crate::agent::{pooled_unit_features, view_pose};
use crate::record::camera_config;

/// CEM on the true dynamics with a rendered-and-encoded cost, on recorded windows.
pub struct RenderReference {
    encoder: Box<dyn Encoder>,
    name: String,
    renderer: Renderer,
    uploaded: Option<PathBuf>,
    checks: Vec<f64>,
}

impl RenderReference {
    /// The reference for the encoder `name` (its default weights); the
    /// renderer is created here, so a machine without one fails early.
    pub fn new(name: &str) -> anyhow::Result<Self> {
        let encoder = load_encoder(name, None, &Device::Cpu)
            .with_context(|| format!("--render-reference {name}"))?;
        let renderer = Renderer::new(RendererConfig::batch_invariant())
            .context("--render-reference needs the renderer")?;
        Ok(RenderReference {
            encoder,
            name: name.to_string(),
            renderer,
            uploaded: None,
            checks: Vec::new(),
        })
    }

    /// Mean and largest, over the windows planned so far, cost of the
    /// rendered recorded end pose to the recorded goal frame (0: the
    /// renderer reproduces the recording; the cost a perfect plan gets).
    pub fn render_check(&self) -> Option<(f64, f64)> {
        (!self.checks.is_empty()).then(|| {
            let mean = self.checks.iter().sum::<f64>() / self.checks.len() as f64;
            (mean, self.checks.iter().copied().fold(0.0, f64::max))
        })
    }
}

fn cosine_cost(a: &[f64], goal: &[f64]) -> f64 {
    1.0 - a.iter().zip(goal).map(|(x, y)| x * y).sum::<f64>()
}

impl ReferencePlanner for RenderReference {
    fn name(&self) -> String {
        format!("cem-render {}", self.name)
    }

    fn encoder(&self) -> String {
        self.name.clone()
    }

    fn note(&self) -> Option<String> {
        let (mean, max) = self.render_check()?;
        Some(format!(
            "{}: render check: the recorded end pose rendered again costs {mean:.2e} on average \
             (largest {max:.2e}) against the recorded goal frame over {} windows (0: the renderer \
             reproduces the recording; the cost a perfect plan gets)",
            self.name(),
            self.checks.len()
        ))
    }

    fn plan(
        &mut self,
        w: &ReferenceWindow<'_>,
        cem: &mut Cem,
        rng: &mut ChaCha8Rng,
    ) -> anyhow::Result<Vec<Action>> {
        let t = w.traj;
        let file = w.data.join(&t.meta.scene_file);
        if self.uploaded.as_ref() != Some(&file) {
            let scene = wmnav_scenes::load_scene(&file, &Default::default())
                .with_context(|| format!("the scene of {}", t.meta.file))?;
            self.renderer.upload_scene(&scene);
            self.uploaded = Some(file);
        }
        let camera = camera_config(&t.meta.camera);
        let n = t.frame_len();
        let g = w.current + w.horizon;
        let goal_image = RgbImage {
            width: t.meta.camera.width,
            height: t.meta.camera.height,
            data: t.frames[g * n..(g + 1) * n].to_vec(),
        };
        let RenderReference {
            encoder,
            renderer,
            checks,
            ..
        } = self;
        let features = |images: &[RgbImage]| {
            pooled_unit_features(encoder.as_ref(), images).map_err(anyhow::Error::msg)
        };
        let goal = features(std::slice::from_ref(&goal_image))?
            .pop()
            .context("no goal features")?;
        let here = t.poses[w.current];
        let [gx, gy, gyaw] = t.poses[g];
        let check = renderer
            .render_views(&[Pose2::unwrapped(gx, gy, gyaw)], &camera)
            .context("render")?;
        checks.push(cosine_cost(&features(&check)?[0], &goal));
        let per_plan = match w.goal_cost {
            GoalCost::Final => 1,
            GoalCost::Mean => w.horizon,
        };
        let plan = cem.plan(rng, |plans: &[Vec<Action>]| -> anyhow::Result<Vec<f64>> {
            let views: Vec<Pose2> = plans
                .iter()
                .flat_map(|p| {
                    let path = dead_reckon(p);
                    let keep = path.len() - per_plan;
                    path.into_iter()
                        .skip(keep)
                        .map(move |q| view_pose(here, &q))
                })
                .collect();
            let images = renderer.render_views(&views, &camera).context("render")?;
            let feats = features(&images)?;
            Ok(feats
                .chunks(per_plan)
                .map(|c| c.iter().map(|f| cosine_cost(f, &goal)).sum::<f64>() / per_plan as f64)
                .collect())
        })?;
        Ok(plan.actions)
    }
}
