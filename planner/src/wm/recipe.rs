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
    /// Learning rate.
    pub lr: f64,
    /// Loss.
    pub objective: Objective,
}

/// A preset: predictor size and schedule scale.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Preset {
    /// The paper's sizes and step counts.
    Paper,
    /// Small enough for 2 CPU cores.
    Cpu,
}

impl Preset {
    /// (step scale, batch scale) applied to the paper's schedule.
    fn scale(self) -> (f64, f64) {
        match self {
            Preset::Paper => (1.0, 1.0),
            Preset::Cpu => (0.05, 0.25),
        }
    }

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
    let (ss, bs) = preset.scale();
    let steps = |n: usize| ((n as f64 * ss).round() as usize).max(1);
    let batch = |n: usize| ((n as f64 * bs).round() as usize).max(2);
    let curriculum = |objective| {
        CURRICULUM
            .iter()
            .map(|&(n, k, b, lr)| Phase {
                steps: steps(n),
                k,
                batch: batch(b),
                lr,
                objective,
            })
            .collect::<Vec<_>>()
    };
    let tf = vec![Phase {
        steps: steps(20_000),
        k: 1,
        batch: batch(64),
        lr: 5e-4,
        objective: Objective::Rollout,
    }];
    let mcr = Phase {
        steps: steps(1000),
        k: 8,
        batch: batch(8),
        lr: 1e-5,
        objective: Objective::Mcr,
    };
    match recipe {
        Recipe::Tf => tf,
        Recipe::TfMcr => [tf, vec![mcr]].concat(),
        Recipe::Base => curriculum(Objective::Rollout),
        Recipe::Mcr => [curriculum(Objective::Rollout), vec![mcr]].concat(),
        Recipe::Act => curriculum(Objective::RolloutAct),
        Recipe::ActMcr => [curriculum(Objective::RolloutAct), vec![mcr]].concat(),
        Recipe::DinoWm => vec![Phase {
            steps: steps(20_000),
            k: 1,
            batch: batch(64),
            lr: 5e-4,
            objective: Objective::L2,
        }],
    }
}

/// The phases of a recipe with every phase's steps multiplied by `scale`
/// (longer or shorter schedules than the preset's; at least one step each).
pub fn schedule_scaled(recipe: Recipe, preset: Preset, scale: f64) -> Vec<Phase> {
    schedule(recipe, preset)
        .into_iter()
        .map(|p| Phase {
            steps: ((p.steps as f64 * scale).round() as usize).max(1),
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
        let cpu = schedule(Recipe::Base, Preset::Cpu);
        assert_eq!(
            cpu.iter().map(|p| p.batch).collect::<Vec<_>>(),
            vec![32, 16, 8, 8]
        );
        for r in RECIPE_NAMES {
            assert_eq!(r.parse::<Recipe>().unwrap().to_string(), r);
        }
        assert!("mrc".parse::<Recipe>().is_err());
    }
}
