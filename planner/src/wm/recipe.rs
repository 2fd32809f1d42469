//! Training recipes (paper appendix B, tables 2-3): which losses, which
//! rollout horizon, batch and learning rate at each step, and presets that
//! scale the step counts and batch while keeping the schedule's shape.

use serde::{Deserialize, Serialize};

use super::config::{PredictorConfig, PredictorKind};

/// A recipe by name.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Recipe {
    /// Teacher forcing (rollout K = 1), 20k steps at 5e-4, batch 64.
    #[serde(rename = "tf")]
    Tf,
    /// TF, then the MCR phase.
    #[serde(rename = "tf+mcr")]
    TfMcr,
    /// Rollout loss with the K 2 -> 8 counter-curriculum (table 3).
    #[serde(rename = "base")]
    Base,
    /// Base, then 1k MCR steps at 1e-5, K = 8, batch 8.
    #[serde(rename = "mcr")]
    Mcr,
    /// Base's curriculum plus 0.25 InfoNCE after a 100-step warm-up.
    #[serde(rename = "act")]
    Act,
    /// ACT, then the MCR phase.
    #[serde(rename = "act+mcr")]
    ActMcr,
    /// The DINO-WM baseline: its predictor, teacher forcing, plain L2.
    #[serde(rename = "dinowm")]
    DinoWm,
}

/// Every recipe name.
pub const RECIPE_NAMES: [&str; 7] = ["tf", "tf+mcr", "base", "mcr", "act", "act+mcr", "dinowm"];

impl std::str::FromStr for Recipe {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Ok(match s {
            "tf" => Recipe::Tf,
            "tf+mcr" => Recipe::TfMcr,
            "base" => Recipe::Base,
            "mcr" => Recipe::Mcr,
            "act" => Recipe::Act,
            "act+mcr" => Recipe::ActMcr,
            "dinowm" => Recipe::DinoWm,
            _ => {
                return Err(format!(
                    "unknown recipe {s:?}: use one of {}",
                    RECIPE_NAMES.join(", ")
                ))
            }
        })
    }
}

impl std::fmt::Display for Recipe {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let i = [
            Recipe::Tf,
            Recipe::TfMcr,
            Recipe::Base,
            Recipe::Mcr,
            Recipe::Act,
            Recipe::ActMcr,
            Recipe::DinoWm,
        ]
        .iter()
        .position(|r| r == self)
        .expect("listed");
        f.write_str(RECIPE_NAMES[i])
    }
}

/// Which loss a phase trains with.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Objective {
    /// Rollout loss (eq. 4); K = 1 is teacher forcing.
    Rollout,
    /// Rollout loss + 0.25 InfoNCE after the warm-up (appendix B.6).
    RolloutAct,
    /// Rollout anchor + MCR ranking (eq. 6).
    Mcr,
    /// Plain L2, teacher forcing (the DINO-WM baseline).
    L2,
}

/// One phase of a schedule.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Phase {
    /// Steps in the phase.
    pub steps: usize,
    /// Rollout horizon K.
    pub k: usize,
    /// Batch size.
    pub batch: usize,
    /// Learning rate at the start of the phase (after its warm-up).
    pub lr: f64,
    /// Learning rate at its end, reached by a half cosine from `lr`
    /// (equal to `lr`: constant, as the paper's phases).
    #[serde(default)]
    pub lr_end: f64,
    /// Steps of linear warm-up from 0 to `lr` at the start of the phase.
    #[serde(default)]
    pub warmup: usize,
    /// Loss.
    pub objective: Objective,
}

impl Phase {
    /// The learning rate at step `s` of this phase (0-based).
    pub fn lr_at(&self, s: usize) -> f64 {
        if s < self.warmup {
            return self.lr * (s + 1) as f64 / self.warmup as f64;
        }
        let span = self.steps.saturating_sub(self.warmup).max(1) as f64;
        let u = ((s - self.warmup) as f64 / span).clamp(0.0, 1.0);
        self.lr_end + (self.lr - self.lr_end) * 0.5 * (1.0 + (std::f64::consts::PI * u).cos())
    }
}

/// A preset: predictor size and schedule.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Preset {
    /// The paper's sizes and step counts.
    Paper,
    /// Small enough for 2 CPU cores, with a schedule of its own
    /// ([`cpu_schedule`]), chosen by a measured sweep (docs/training.md).
    Cpu,
}

impl Preset {
    /// The predictor of this preset for features of width `feat_dim` on `grid`.
    pub fn predictor(
        self,
        kind: PredictorKind,
        feat_dim: usize,
        grid: (usize, usize),
    ) -> PredictorConfig {
        let paper = PredictorConfig {
            kind,
            ..PredictorConfig::paper(feat_dim, grid)
        };
        match self {
            Preset::Paper => paper,
            Preset::Cpu => PredictorConfig {
                dim: 128,
                depth: 4,
                heads: 4,
                ..paper
            },
        }
    }
}

/// The curriculum of table 3: K 2 -> 4 -> 6 -> 8, batch 128 -> 64 -> 32 -> 32,
/// lr 1e-4 -> 5e-5 -> 1e-5 -> 5e-6 over 0-2k / 2k-6k / 6k-10k / 10k-18k.
const CURRICULUM: [(usize, usize, usize, f64); 4] = [
    (2000, 2, 128, 1e-4),
    (4000, 4, 64, 5e-5),
    (4000, 6, 32, 1e-5),
    (8000, 8, 32, 5e-6),
];

/// The phases of a recipe under a preset.
pub fn schedule(recipe: Recipe, preset: Preset) -> Vec<Phase> {
    match preset {
        Preset::Paper => paper_schedule(recipe),
        Preset::Cpu => cpu_schedule(recipe),
    }
}

/// The paper's schedules (tables 2-3, appendix B), constant learning rate per phase.
fn paper_schedule(recipe: Recipe) -> Vec<Phase> {
    let constant = |steps, k, batch, lr, objective| Phase {
        steps,
        k,
        batch,
        lr,
        lr_end: lr,
        warmup: 0,
        objective,
    };
    let curriculum = |objective| {
        CURRICULUM
            .iter()
            .map(|&(n, k, b, lr)| constant(n, k, b, lr, objective))
            .collect::<Vec<_>>()
    };
    let tf = vec![constant(20_000, 1, 64, 5e-4, Objective::Rollout)];
    let mcr = constant(1000, 8, 8, 1e-5, Objective::Mcr);
    match recipe {
        Recipe::Tf => tf,
        Recipe::TfMcr => [tf, vec![mcr]].concat(),
        Recipe::Base => curriculum(Objective::Rollout),
        Recipe::Mcr => [curriculum(Objective::Rollout), vec![mcr]].concat(),
        Recipe::Act => curriculum(Objective::RolloutAct),
        Recipe::ActMcr => [curriculum(Objective::RolloutAct), vec![mcr]].concat(),
        Recipe::DinoWm => vec![constant(20_000, 1, 64, 5e-4, Objective::L2)],
    }
}

/// Steps of the cpu preset's main phase (Base's whole curriculum, TF, DINO-WM).
pub const CPU_STEPS: usize = 3000;
/// Batch of the cpu preset's main phase.
pub const CPU_BATCH: usize = 32;
/// Peak learning rate of the cpu preset's main phase (the sweep in docs/training.md).
pub const CPU_PEAK_LR: f64 = 1e-3;
/// Its final learning rate, as a fraction of the peak.
pub const CPU_FINAL_LR_FRACTION: f64 = 0.05;
/// Linear warm-up steps at the start of the main phase.
pub const CPU_WARMUP: usize = 150;
/// Steps of the cpu preset's MCR phase.
pub const CPU_MCR_STEPS: usize = 400;
/// Batch of the MCR phase (each window rolled out under 4 plans).
pub const CPU_MCR_BATCH: usize = 8;
/// Learning rate of the MCR phase (constant).
pub const CPU_MCR_LR: f64 = 1e-4;

/// The cpu preset's schedules: not a scaled copy of the paper's, whose
/// learning rates were set for 18k steps at batch 128. One cosine from
/// [`CPU_PEAK_LR`] to 5 % of it after a linear warm-up over [`CPU_STEPS`]
/// steps at batch [`CPU_BATCH`]; Base splits it into the paper's K 2/4/6/8
/// counter-curriculum in the paper's proportions (2k/4k/4k/8k of 18k, one
/// cosine segment per phase); MCR phases are [`CPU_MCR_STEPS`] steps at a
/// constant [`CPU_MCR_LR`].
pub fn cpu_schedule(recipe: Recipe) -> Vec<Phase> {
    let floor = CPU_PEAK_LR * CPU_FINAL_LR_FRACTION;
    let cosine =
        |u: f64| floor + (CPU_PEAK_LR - floor) * 0.5 * (1.0 + (std::f64::consts::PI * u).cos());
    let whole = |k, objective| Phase {
        steps: CPU_STEPS,
        k,
        batch: CPU_BATCH,
        lr: CPU_PEAK_LR,
        lr_end: floor,
        warmup: CPU_WARMUP,
        objective,
    };
    let curriculum = |objective| {
        let total: usize = CURRICULUM.iter().map(|c| c.0).sum();
        let mut start = 0usize;
        CURRICULUM
            .iter()
            .enumerate()
            .map(|(i, &(n, k, _, _))| {
                let steps = (CPU_STEPS * n).div_ceil(total);
                let (u0, u1) = (
                    start as f64 / CPU_STEPS as f64,
                    (start + steps) as f64 / CPU_STEPS as f64,
                );
                start += steps;
                Phase {
                    steps,
                    k,
                    batch: CPU_BATCH,
                    lr: if i == 0 { CPU_PEAK_LR } else { cosine(u0) },
                    lr_end: cosine(u1.min(1.0)),
                    warmup: if i == 0 { CPU_WARMUP } else { 0 },
                    objective,
                }
            })
            .collect::<Vec<_>>()
    };
    let mcr = Phase {
        steps: CPU_MCR_STEPS,
        k: 8,
        batch: CPU_MCR_BATCH,
        lr: CPU_MCR_LR,
        lr_end: CPU_MCR_LR,
        warmup: 0,
        objective: Objective::Mcr,
    };
    match recipe {
        Recipe::Tf => vec![whole(1, Objective::Rollout)],
        Recipe::TfMcr => vec![whole(1, Objective::Rollout), mcr],
        Recipe::Base => curriculum(Objective::Rollout),
        Recipe::Mcr => [curriculum(Objective::Rollout), vec![mcr]].concat(),
        Recipe::Act => curriculum(Objective::RolloutAct),
        Recipe::ActMcr => [curriculum(Objective::RolloutAct), vec![mcr]].concat(),
        Recipe::DinoWm => vec![whole(1, Objective::L2)],
    }
}

/// The phases of a recipe with every phase's steps multiplied by `scale`
/// (longer or shorter schedules than the preset's; at least one step each).
pub fn schedule_scaled(recipe: Recipe, preset: Preset, scale: f64) -> Vec<Phase> {
    schedule(recipe, preset)
        .into_iter()
        .map(|p| Phase {
            steps: ((p.steps as f64 * scale).round() as usize).max(1),
            warmup: (p.warmup as f64 * scale).round() as usize,
            ..p
        })
        .collect()
}

/// The phase of a global step.
pub fn phase_at(phases: &[Phase], step: usize) -> Option<(usize, Phase)> {
    let mut start = 0;
    for (i, p) in phases.iter().enumerate() {
        if step < start + p.steps {
            return Some((i, *p));
        }
        start += p.steps;
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_paper_schedule_has_table_3_shape() {
        let s = schedule(Recipe::Mcr, Preset::Paper);
        assert_eq!(s.iter().map(|p| p.steps).sum::<usize>(), 19_000);
        assert_eq!(
            s.iter().map(|p| p.k).collect::<Vec<_>>(),
            vec![2, 4, 6, 8, 8]
        );
        assert_eq!(phase_at(&s, 1999).unwrap().1.k, 2);
        assert_eq!(phase_at(&s, 2000).unwrap().1.k, 4);
        assert_eq!(phase_at(&s, 18_500).unwrap().1.objective, Objective::Mcr);
        assert!(phase_at(&s, 19_000).is_none());
        assert!(s
            .iter()
            .all(|p| p.lr_at(0) == p.lr && p.lr_at(p.steps - 1) == p.lr));
        let cpu = schedule(Recipe::Base, Preset::Cpu);
        assert_eq!(
            cpu.iter().map(|p| p.k).collect::<Vec<_>>(),
            vec![2, 4, 6, 8]
        );
        assert!(cpu.iter().map(|p| p.steps).sum::<usize>() >= CPU_STEPS);
        // Warm-up, then one decreasing cosine across the curriculum's phases.
        assert!(cpu[0].lr_at(0) < cpu[0].lr_at(CPU_WARMUP));
        let lrs: Vec<f64> = cpu
            .iter()
            .flat_map(|p| (0..p.steps).map(move |s| p.lr_at(s)))
            .skip(CPU_WARMUP)
            .collect();
        assert!(
            lrs.windows(2).all(|w| w[1] <= w[0] + 1e-12),
            "not decreasing"
        );
        assert!((lrs[0] - CPU_PEAK_LR).abs() < 1e-9);
        assert!((lrs.last().unwrap() / CPU_PEAK_LR - CPU_FINAL_LR_FRACTION).abs() < 0.01);
        for r in RECIPE_NAMES {
            assert_eq!(r.parse::<Recipe>().unwrap().to_string(), r);
        }
        assert!("mrc".parse::<Recipe>().is_err());
    }
}
