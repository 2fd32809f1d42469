//! `wmnav bench plan`: latency of one replanning step at the paper's CEM
//! budget (128 candidates x 6 iterations, horizon 6, context 4) per preset
//! and token grid, the FLOPs of one plan, and the achieved GFLOP/s beside
//! this machine's measured matmul peak. Weights are seeded (latency does not
//! depend on training); features are random of the random-vit width.

use std::fmt;
use std::time::Instant;

use candle_core::{Device, Tensor};
use serde::Serialize;
use wmnav_planner::cost_head::CostHead;
use wmnav_planner::latent_planner::{
    plan_lockstep, InferencePath, LatentPlanner, PlanJob, WorldModel,
};
use wmnav_planner::nn::AdamWConfig;
use wmnav_planner::wm::packed_linear::kernel_isa;
use wmnav_planner::wm::recipe::{Preset, Recipe};
use wmnav_planner::wm::trainer::{Trainer, TrainerState, PAPER_ACT_WEIGHT};
use wmnav_planner::wm::{PredictorConfig, PredictorKind};
use wmnav_planner::{Action, CemConfig, GoalCost, UnicyclePrior};

use super::noise::normal;
use crate::machine::MachineInfo;
use crate::stats::median;

/// One measured configuration.
#[derive(Clone, Debug, Serialize)]
pub struct PlanRow {
    /// Preset.
    pub preset: String,
    /// Token grid (rows x cols).
    pub grid: String,
    /// Width, depth, heads.
    pub shape: String,
    /// Inference path: `packed` (the planner's default) or `candle`.
    pub path: String,
    /// Feature width of a frame's token.
    pub feat_dim: usize,
    /// What the cost reads: `pooled` (the paper's, final prediction) or
    /// `head` (models/default's: a `2D x D` cost head on every prediction
    /// of the horizon, `goal_cost = "mean"`).
    pub cost: String,
    /// Episodes planned in lockstep per call (their candidates in one rollout).
    pub batch: usize,
    /// Median seconds per plan of one episode (a lockstep call's time / batch).
    pub seconds_per_plan: f64,
    /// Fastest and slowest of the timed plans.
    pub min_s: f64,
    /// See `min_s`.
    pub max_s: f64,
    /// Floating-point operations of one plan (matmuls and attention; analytic).
    pub gflop_per_plan: f64,
    /// Achieved GFLOP/s.
    pub gflops: f64,
    /// Timed plans.
    pub plans: usize,
}

/// The figures.
#[derive(Clone, Debug, Serialize)]
pub struct PlanBenchReport {
    /// Where.
    pub machine: MachineInfo,
    /// The CEM budget.
    pub cem: CemConfig,
    /// Measured f32 matmul peak of candle on this machine (1024^3, median), GFLOP/s.
    pub matmul_peak_gflops: f64,
    /// The instruction set of the packed rollout's kernel here.
    pub kernel: String,
    /// Rows.
    pub rows: Vec<PlanRow>,
}

/// FLOPs of one `advance` of `b` sequences by `f` frames over `keys` key frames.
fn advance_flops(cfg: &PredictorConfig, b: usize, f: usize, keys: usize) -> f64 {
    let (d, n, fd) = (cfg.dim as f64, cfg.tokens() as f64, cfg.feat_dim as f64);
    let (b, f, keys) = (b as f64, f as f64, keys as f64);
    let tokens = b * f * n;
    let r = cfg.mlp_ratio as f64;
    let per_block = 2.0 * b * f * d * 6.0 * d
        + 2.0 * tokens * d * 3.0 * d
        + 2.0 * 2.0 * tokens * keys * n * d
        + 2.0 * tokens * d * d
        + 2.0 * 2.0 * tokens * d * r * d;
    2.0 * tokens * fd * d
        + 2.0 * b * f * (4.0 * d + d * d)
        + cfg.depth as f64 * per_block
        + 2.0 * b * f * d * 2.0 * d
        + 2.0 * tokens * d * fd
}

/// FLOPs of one plan: per iteration the shared C - 1 context frames once,
/// then H single-frame steps of every candidate.
pub fn plan_flops(cfg: &PredictorConfig, cem: &CemConfig) -> f64 {
    let c = cfg.context;
    let shared = advance_flops(cfg, 1, c - 1, c - 1);
    let steps: f64 = (0..cem.horizon)
        .map(|_| advance_flops(cfg, cem.samples, 1, c))
        .sum();
    cem.iterations as f64 * (shared + steps)
}

/// Candle's f32 matmul rate on a 1024^3 product, median of 5, GFLOP/s.
pub fn matmul_peak() -> anyhow::Result<f64> {
    let n = 1024;
    let a = normal((n, n), 1.0, 1)?;
    let b = normal((n, n), 1.0, 2)?;
    a.matmul(&b)?;
    let times: Vec<f64> = (0..5)
        .map(|_| {
            let t = Instant::now();
            let _ = a.matmul(&b).expect("matmul");
            t.elapsed().as_secs_f64()
        })
        .collect();
    Ok(2.0 * (n as f64).powi(3) / median(times) / 1e9)
}

fn seeded_model(
    cfg: PredictorConfig,
    preset: Preset,
    path: InferencePath,
) -> anyhow::Result<WorldModel> {
    let state = TrainerState {
        recipe: Recipe::Mcr,
        preset,
        config: cfg,
        optimizer: AdamWConfig::default(),
        step: 0,
        seed: 0,
        encoder: "random-vit".into(),
        act_negatives: None,
        act_negative_kind: wmnav_planner::wm::ActNegatives::Cyclic,
        act_weight: PAPER_ACT_WEIGHT,
        mcr_end_pose: false,
        mcr_idle: false,
        pool_weight: 0.0,
        balance_motion: 0.0,
        schedule_scale: 1.0,
        lr_scale: 1.0,
        training_data: Vec::new(),
        encoder_fingerprint: None,
    };
    let dir = std::env::temp_dir().join(format!("wmnav-bench-plan-{}", std::process::id()));
    Trainer::new(state, &Device::Cpu)?.save(&dir)?;
    let m = WorldModel::load_with(&dir, &Device::Cpu, path)?;
    std::fs::remove_dir_all(&dir).ok();
    Ok(m)
}

/// Times `plans` plans (after one warm-up) per configuration: every grid
/// on the packed rollout with random-vit's width, the 2x2 grid also on
/// candle and in lockstep batches of 4 and 8 episodes, and models/default's
/// shape (one token of 128) with the paper's cost and with its cost head.
pub fn run(plans: usize, paper: bool) -> anyhow::Result<PlanBenchReport> {
    let cem = CemConfig::default();
    let packed = InferencePath::Packed;
    let (vit, shipped) = (384, 128);
    let (pooled, head) = (false, true);
    let mut configs = vec![
        (Preset::Cpu, (4, 4), packed, 1, vit, pooled),
        (Preset::Cpu, (2, 2), packed, 1, vit, pooled),
        (Preset::Cpu, (2, 2), InferencePath::Candle, 1, vit, pooled),
        (Preset::Cpu, (2, 2), packed, 4, vit, pooled),
        (Preset::Cpu, (2, 2), packed, 8, vit, pooled),
        (Preset::Cpu, (1, 2), packed, 1, vit, pooled),
        (Preset::Cpu, (1, 1), packed, 1, vit, pooled),
        (Preset::Cpu, (1, 1), packed, 1, shipped, pooled),
        (Preset::Cpu, (1, 1), packed, 1, shipped, head),
    ];
    if paper {
        configs.push((Preset::Paper, (4, 4), packed, 1, vit, pooled));
    }
    let mut rows = Vec::new();
    for (preset, grid, path, batch, d, with_head) in configs {
        let cfg = preset.predictor(PredictorKind::AdaLn, d, grid);
        let model = seeded_model(cfg, preset, path)?;
        let n = cfg.tokens();
        let c = cfg.context;
        let episodes: Vec<(Tensor, Tensor, Tensor)> = (0..batch as u64)
            .map(|e| -> anyhow::Result<_> {
                let context = normal((1, c, n, d), 1.0, 10 + 2 * e)?;
                let idle: Vec<f32> = (0..c - 1)
                    .flat_map(|_| Action::IDLE.to_array().map(|v| v as f32))
                    .collect();
                let past = Tensor::from_vec(idle, (1, c - 1, 4), &Device::Cpu)?;
                let goal = normal((n, d), 1.0, 11 + 2 * e)?;
                Ok((context, past, goal))
            })
            .collect::<anyhow::Result<_>>()?;
        // models/default's head: the shape `examples/error_whitening` MIX
        // writes (`2D x D`), seeded values (latency does not depend on them).
        let cost_head = with_head.then(|| {
            let w: Vec<f32> = (0..2 * d * d).map(|i| ((i as f32) * 0.618).sin()).collect();
            std::sync::Arc::new(CostHead::new(w, 2 * d, d))
        });
        let mut planners: Vec<LatentPlanner> = (0..batch)
            .map(|_| {
                LatentPlanner::new(cem).map(|p| match &cost_head {
                    Some(h) => p
                        .with_cost_head(Some(h.clone()))
                        .with_goal_cost(GoalCost::Mean),
                    None => p,
                })
            })
            .collect::<Result<_, _>>()?;
        let mut rngs: Vec<_> = (0..batch as u64).map(UnicyclePrior::rng).collect();
        let mut times = Vec::with_capacity(plans);
        for i in 0..=plans {
            let t = Instant::now();
            let mut jobs: Vec<PlanJob<'_>> = planners
                .iter_mut()
                .zip(rngs.iter_mut())
                .zip(&episodes)
                .map(|((planner, rng), (context, past, goal))| PlanJob {
                    planner,
                    rng,
                    context,
                    past,
                    goal,
                })
                .collect();
            plan_lockstep(model.predictor.as_ref(), &mut jobs)?;
            if i > 0 {
                times.push(t.elapsed().as_secs_f64() / batch as f64);
            }
        }
        let flops = plan_flops(&cfg, &cem);
        let med = median(times.clone());
        rows.push(PlanRow {
            preset: format!("{preset:?}").to_lowercase(),
            grid: format!("{}x{}", grid.0, grid.1),
            shape: format!("{}/{}/{}", cfg.dim, cfg.depth, cfg.heads),
            path: match path {
                InferencePath::Packed => "packed".into(),
                InferencePath::Candle => "candle".into(),
            },
            feat_dim: d,
            cost: if with_head { "head" } else { "pooled" }.into(),
            batch,
            seconds_per_plan: med,
            min_s: times.iter().copied().fold(f64::INFINITY, f64::min),
            max_s: times.iter().copied().fold(0.0, f64::max),
            gflop_per_plan: flops / 1e9,
            gflops: flops / med / 1e9,
            plans,
        });
    }
    Ok(PlanBenchReport {
        machine: MachineInfo::detect(),
        cem,
        matmul_peak_gflops: matmul_peak()?,
        kernel: kernel_isa().to_string(),
        rows,
    })
}

impl fmt::Display for PlanBenchReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "{}", self.machine)?;
        writeln!(
            f,
            "CEM: {} samples x {} iterations, horizon {}, {} elites; candle matmul peak {:.1} GFLOP/s; packed kernel {}",
            self.cem.samples,
            self.cem.iterations,
            self.cem.horizon,
            self.cem.elites,
            self.matmul_peak_gflops,
            self.kernel
        )?;
        writeln!(
            f,
            "{:<7} {:<5} {:<11} {:<7} {:>4} {:<6} {:>5} {:>10} {:>10} {:>10} {:>10} {:>8}",
            "preset",
            "grid",
            "d/depth/h",
            "path",
            "D",
            "cost",
            "batch",
            "ms/plan",
            "min ms",
            "max ms",
            "GFLOP",
            "GFLOP/s"
        )?;
        for r in &self.rows {
            writeln!(
                f,
                "{:<7} {:<5} {:<11} {:<7} {:>4} {:<6} {:>5} {:>10.1} {:>10.1} {:>10.1} {:>10.2} {:>8.1}",
                r.preset,
                r.grid,
                r.shape,
                r.path,
                r.feat_dim,
                r.cost,
                r.batch,
                r.seconds_per_plan * 1e3,
                r.min_s * 1e3,
                r.max_s * 1e3,
                r.gflop_per_plan,
                r.gflops
            )?;
        }
        Ok(())
    }
}
