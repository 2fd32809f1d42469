//! CEM's prior candidates for one window, dead-reckoned from the recorded
//! pose, their end views rendered and encoded, and the rendered costs.

use wmnav_learn::model_inputs::pool_grid;
use wmnav_planner::se2::{dead_reckon, relative_action, Action};
use wmnav_planner::UnicyclePrior;
use wmnav_renderer::{CameraConfig, Renderer, RgbImage};
use wmnav_scenes::Pose2;

/// Candidates per window.
pub const DRAWS: usize = 64;
/// Heading error weight of the end-pose distance (m/rad).
const METRES_PER_RADIAN: f64 = 0.5;

/// One way to score a candidate's rendered end view against the goal view.
pub struct Variant {
    pub label: &'static str,
    /// Cells of the cost: `(1, 1)` is the paper's pooled vector; more cells
    /// average the per-cell `1 - cos`.
    pub cells: (usize, usize),
    /// Subtract the mean over the window's candidates before comparing.
    pub centred: bool,
}

pub const VARIANTS: [Variant; 4] = [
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

/// One window's candidates and what they truly do.
pub struct Candidates {
    /// The plans.
    pub plans: Vec<Vec<Action>>,
    /// The true end-pose distance of each to the recorded goal pose
    /// (position + 0.5 m/rad of heading).
    pub truth: Vec<f64>,
    /// |end heading change| (rad).
    pub turns: Vec<f64>,
    /// Distance driven over the horizon (m).
    pub driven: Vec<f64>,
    /// World end poses.
    pub ends: Vec<Pose2>,
}

impl Candidates {
    /// `DRAWS` draws from `prior` of `k` steps from the recorded pose `s`,
    /// scored against the recorded pose `k` steps later, `g`.
    pub fn draw(
        prior: &UnicyclePrior,
        rng: &mut rand_chacha::ChaCha8Rng,
        s: [f64; 3],
        g: [f64; 3],
        k: usize,
    ) -> Self {
        let goal_rel = relative_action(s, g);
        let plans: Vec<Vec<Action>> = (0..DRAWS).map(|_| prior.sample(rng, k)).collect();
        let mut ends = Vec::with_capacity(DRAWS);
        let mut turns = Vec::with_capacity(DRAWS);
        let mut truth = Vec::with_capacity(DRAWS);
        let driven: Vec<f64> = plans
            .iter()
            .map(|c| c.iter().map(|a| a.dx.hypot(a.dy)).sum())
            .collect();
        for c in &plans {
            let e = *dead_reckon(c).last().expect("horizon >= 1");
            turns.push(e.theta.abs());
            let (sy, cy) = s[2].sin_cos();
            ends.push(Pose2::new(
                s[0] + cy * e.x - sy * e.y,
                s[1] + sy * e.x + cy * e.y,
                s[2] + e.theta,
            ));
            let dh = wmnav_scenes::wrap_angle(e.theta - goal_rel.dtheta());
            truth.push((e.x - goal_rel.dx).hypot(e.y - goal_rel.dy) + METRES_PER_RADIAN * dh.abs());
        }
        Candidates {
            plans,
            truth,
            turns,
            driven,
            ends,
        }
    }
}

/// The candidates' end views and the recorded goal frame through the encoder.
pub struct RenderedWindow {
    /// Features of the candidates' end views and, last, the goal frame
    /// (`DRAWS + 1` frames of `n x d`).
    pub features: Vec<f32>,
    /// The encoder's token grid, tokens per frame and width.
    pub grid: (usize, usize),
    pub n: usize,
    pub d: usize,
    /// Per variant of [`VARIANTS`], the candidates' costs.
    pub costs: Vec<Vec<f64>>,
}

impl RenderedWindow {
    /// Renders and encodes the candidates' end views beside `goal_image`.
    pub fn render(
        renderer: &mut Renderer,
        camera: &CameraConfig,
        encoder: &dyn wmnav_planner::encoder::Encoder,
        cands: &Candidates,
        goal_image: RgbImage,
    ) -> anyhow::Result<Self> {
        let mut images = renderer.render_views(&cands.ends, camera)?;
        images.push(goal_image);
        let refs: Vec<&RgbImage> = images.iter().collect();
        let (features, grid, [_, n, d]) = wmnav::agent::encode_frames(encoder, &refs)
            .map_err(anyhow::Error::msg)?
            .expect("images");
        let costs = VARIANTS
            .iter()
            .map(|variant| variant_costs(&features, grid, (n, d), variant))
            .collect();
        Ok(RenderedWindow {
            features,
            grid,
            n,
            d,
            costs,
        })
    }

    /// The paper's pooled cost of each candidate.
    pub fn pooled_cost(&self) -> &[f64] {
        &self.costs[0]
    }

    /// The 2 x 2 per-cell cost of each candidate.
    pub fn cell_cost(&self) -> &[f64] {
        &self.costs[1]
    }
}

/// The cost of each of the first `b - 1` images' tokens against the last's
/// (the goal), `v` holding `b` frames of an `h x w` grid of `d`-vectors.
pub fn variant_costs(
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
