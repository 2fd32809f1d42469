//! `wmnav bench train`: training samples per second per preset and recipe
//! phase on synthetic features of the random-vit shape (4 x 4 pooled grid,
//! D = 384), and the process's peak memory.

use std::time::Instant;

use candle_core::Device;
use serde::Serialize;
use wmnav_planner::nn::AdamWConfig;
use wmnav_planner::wm::recipe::{schedule, Preset, Recipe};
use wmnav_planner::wm::trainer::{
    Trainer, TrainerState, WindowBatch, WindowSource, PAPER_ACT_WEIGHT,
};
use wmnav_planner::wm::PredictorKind;

use super::noise::normal;
use crate::machine::{peak_rss_mib, MachineInfo};
use crate::stats::median;

struct Noise {
    n: usize,
    d: usize,
}

impl WindowSource for Noise {
    fn sample(&mut self, batch: usize, k: usize, seed: u64) -> candle_core::Result<WindowBatch> {
        let s = seed.wrapping_mul(4);
        Ok(WindowBatch {
            context: normal((batch, 4, self.n, self.d), 1.0, s)?,
            past: normal((batch, 3, 4), 0.3, s + 1)?,
            plan: normal((batch, k, 4), 0.3, s + 2)?,
            targets: normal((batch, k, self.n, self.d), 1.0, s + 3)?,
        })
    }
}

/// One measurement.
#[derive(Clone, Debug, Serialize)]
pub struct TrainRow {
    /// Preset.
    pub preset: String,
    /// Recipe.
    pub recipe: String,
    /// Phase index measured.
    pub phase: usize,
    /// Horizon K of the phase.
    pub k: usize,
    /// Batch of the phase.
    pub batch: usize,
    /// Median seconds per step.
    pub seconds_per_step: f64,
    /// Samples per second.
    pub samples_per_s: f64,
    /// Steps in the phase.
    pub phase_steps: usize,
}

/// The figures.
#[derive(Clone, Debug, Serialize)]
pub struct TrainBenchReport {
    /// Where.
    pub machine: MachineInfo,
    /// Rows.
    pub rows: Vec<TrainRow>,
    /// Estimated wall time of every phase of the cpu Base + MCR schedule from the measured step times, s.
    pub cpu_base_mcr_estimate_s: f64,
    /// Peak resident memory, MiB.
    pub peak_rss_mib: Option<f64>,
}

/// Runs the benchmark: `steps` timed steps per phase (after one warm-up).
pub fn run(steps: usize, paper: bool) -> anyhow::Result<TrainBenchReport> {
    let (n, d) = (16, 384);
    let mut rows = Vec::new();
    let mut presets = vec![Preset::Cpu];
    if paper {
        presets.push(Preset::Paper);
    }
    let mut estimate = 0.0;
    for preset in presets {
        // On a CPU the paper preset's ACT (127 negative rollouts per step) would take hours: left out.
        let recipes: &[Recipe] = match preset {
            Preset::Cpu => &[Recipe::Tf, Recipe::Mcr, Recipe::Act, Recipe::DinoWm],
            Preset::Paper => &[Recipe::Tf, Recipe::Mcr, Recipe::DinoWm],
        };
        let timed = if preset == Preset::Paper {
            1
        } else {
            steps.max(1)
        };
        for &recipe in recipes {
            let kind = if recipe == Recipe::DinoWm {
                PredictorKind::DinoWm
            } else {
                PredictorKind::AdaLn
            };
            let mut cfg = preset.predictor(kind, d, (4, 4));
            cfg.context = 4;
            let phases = schedule(recipe, preset);
            let mut start = 0;
            for (pi, ph) in phases.iter().enumerate() {
                let state = TrainerState {
                    recipe,
                    preset,
                    config: cfg,
                    optimizer: AdamWConfig::default(),
                    step: 0,
                    seed: 0,
                    encoder: "synthetic".into(),
                    act_negatives: if preset == Preset::Cpu { Some(7) } else { None },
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
                let mut t = Trainer::new(state, &Device::Cpu)?;
                // ACT's InfoNCE starts after 100 steps: measure past the warm-up.
                t.set_step(
                    start
                        + if recipe == Recipe::Act {
                            100.min(ph.steps - 1)
                        } else {
                            0
                        },
                );
                let mut src = Noise { n, d };
                t.train_step(&mut src)?;
                let mut times = Vec::new();
                for _ in 0..timed {
                    let s0 = t.state.step;
                    t.set_step(s0.min(start + ph.steps - 1));
                    let t0 = Instant::now();
                    t.train_step(&mut src)?;
                    times.push(t0.elapsed().as_secs_f64());
                }
                let sec = median(times);
                if preset == Preset::Cpu && recipe == Recipe::Mcr {
                    estimate += sec * ph.steps as f64;
                }
                rows.push(TrainRow {
                    preset: format!("{preset:?}").to_lowercase(),
                    recipe: recipe.to_string(),
                    phase: pi,
                    k: ph.k,
                    batch: ph.batch,
                    seconds_per_step: sec,
                    samples_per_s: ph.batch as f64 / sec,
                    phase_steps: ph.steps,
                });
                start += ph.steps;
            }
        }
    }
    Ok(TrainBenchReport {
        machine: MachineInfo::detect(),
        rows,
        cpu_base_mcr_estimate_s: estimate,
        peak_rss_mib: peak_rss_mib(),
    })
}

impl std::fmt::Display for TrainBenchReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(f, "machine: {}", self.machine)?;
        writeln!(
            f,
            "{:<7} {:<8} {:>5} {:>3} {:>6} {:>9} {:>10} {:>7}",
            "preset", "recipe", "phase", "K", "batch", "s/step", "samples/s", "steps"
        )?;
        for r in &self.rows {
            writeln!(
                f,
                "{:<7} {:<8} {:>5} {:>3} {:>6} {:>9.3} {:>10.1} {:>7}",
                r.preset,
                r.recipe,
                r.phase,
                r.k,
                r.batch,
                r.seconds_per_step,
                r.samples_per_s,
                r.phase_steps
            )?;
        }
        writeln!(
            f,
            "cpu base+mcr schedule, estimated from these step times: {:.0} s",
            self.cpu_base_mcr_estimate_s
        )?;
        match self.peak_rss_mib {
            Some(m) => write!(f, "peak resident memory: {m:.0} MiB"),
            None => write!(f, "peak resident memory: unknown"),
        }
    }
}
