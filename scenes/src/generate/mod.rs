//! Procedural scene generators: ProcTHOR-like indoor floor plans and open
//! outdoor grounds, each with generated episodes of both tiers.
//!
//! Generation is a pure function of its [`GenConfig`]: the same config gives
//! a byte-identical file.

mod episodes;
mod indoor;
mod outdoor;
mod palette;

use serde::{Deserialize, Serialize};

pub use episodes::{
    number_after_existing, sample_episodes, sample_episodes_checked, EpisodeCheck, EpisodeConfig,
};

use crate::scene::{Scene, SceneKind};

/// What to generate.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GenConfig {
    /// Indoor rooms or outdoor grounds.
    pub kind: SceneKind,
    /// Width and depth in metres.
    pub size: [f64; 2],
    /// Obstacle density in 0..=1: furniture per room, or buildings, trees and benches per area.
    pub density: f64,
    /// Seed of every random choice.
    pub seed: u64,
    /// Episodes to sample.
    pub episodes: EpisodeConfig,
}

impl GenConfig {
    /// Defaults for a kind: 16 x 12 m indoors, 30 x 30 m outdoors, density 0.5.
    pub fn new(kind: SceneKind, seed: u64) -> Self {
        let size = match kind {
            SceneKind::Indoor => [16.0, 12.0],
            SceneKind::Outdoor => [30.0, 30.0],
        };
        GenConfig {
            kind,
            size,
            density: 0.5,
            seed,
            episodes: EpisodeConfig::default(),
        }
    }
}

/// Why a generator refused its config.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GenerateError {
    /// Size outside what the generator can lay out.
    #[error("size {w} x {h} m is out of range: use {min} to {max} m per side")]
    Size {
        /// Requested width.
        w: f64,
        /// Requested depth.
        h: f64,
        /// Smallest side.
        min: f64,
        /// Largest side.
        max: f64,
    },
    /// Density outside 0..=1.
    #[error("density {0} is out of range: use a number from 0 to 1")]
    Density(f64),
}

/// Generates a scene with its episodes.
pub fn generate(config: &GenConfig) -> Result<Scene, GenerateError> {
    generate_checked(config, &mut |_, _| true)
}

/// [`generate`] keeping only the episodes `check` accepts (see
/// [`sample_episodes_checked`]); the layout does not depend on `check`.
pub fn generate_checked(
    config: &GenConfig,
    check: EpisodeCheck<'_>,
) -> Result<Scene, GenerateError> {
    let [w, h] = config.size;
    let (min, max) = match config.kind {
        SceneKind::Indoor => (6.0, 60.0),
        SceneKind::Outdoor => (12.0, 120.0),
    };
    if !(w.is_finite() && h.is_finite() && (min..=max).contains(&w) && (min..=max).contains(&h)) {
        return Err(GenerateError::Size { w, h, min, max });
    }
    if !(0.0..=1.0).contains(&config.density) {
        return Err(GenerateError::Density(config.density));
    }
    let mut scene = match config.kind {
        SceneKind::Indoor => indoor::generate(config),
        SceneKind::Outdoor => outdoor::generate(config),
    };
    scene.episodes = sample_episodes_checked(&scene, &config.episodes, config.seed, check);
    Ok(scene)
}

/// Rounds to centimetres so generated files stay readable.
pub(crate) fn cm(x: f64) -> f64 {
    (x * 100.0).round() / 100.0
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::validate::{validate, ValidateConfig};

    #[test]
    fn the_episode_check_is_the_last_filter_and_draws_nothing() {
        let cfg = GenConfig::new(SceneKind::Indoor, 11);
        let plain = generate(&cfg).unwrap();
        // Accepting everything changes nothing.
        let all = generate_checked(&cfg, &mut |_, _| true).unwrap();
        assert_eq!(all.to_toml(), plain.to_toml());
        // Rejecting one episode replaces it by a later draw; ids stay contiguous.
        let first = plain.episodes[0].clone();
        let mut calls = 0;
        let checked = generate_checked(&cfg, &mut |_, e| {
            calls += 1;
            e.start != first.start
        })
        .unwrap();
        assert!(calls > plain.episodes.len());
        assert!(checked.episodes.iter().all(|e| e.start != first.start));
        assert_eq!(checked.episodes.len(), plain.episodes.len());
        assert_eq!(checked.episodes[0].id, first.id);
        assert_eq!(
            checked.walls, plain.walls,
            "the layout does not depend on the check"
        );
        // Rejecting everything leaves no episode.
        let none = generate_checked(&cfg, &mut |_, _| false).unwrap();
        assert!(none.episodes.is_empty());
    }

    #[test]
    fn same_seed_same_bytes_other_seed_other_scene() {
        for kind in [SceneKind::Indoor, SceneKind::Outdoor] {
            let a = generate(&GenConfig::new(kind, 7)).unwrap().to_toml();
            let b = generate(&GenConfig::new(kind, 7)).unwrap().to_toml();
            let c = generate(&GenConfig::new(kind, 8)).unwrap().to_toml();
            assert_eq!(a, b);
            assert_ne!(a, c);
        }
    }

    #[test]
    fn generated_scenes_validate_and_have_both_tiers() {
        for kind in [SceneKind::Indoor, SceneKind::Outdoor] {
            let s = generate(&GenConfig::new(kind, 3)).unwrap();
            let problems = validate(&s, &ValidateConfig::default());
            assert!(problems.is_empty(), "{kind:?}: {problems:?}");
            assert!(s.episodes.iter().any(|e| e.tier == crate::Tier::Short));
            assert!(s.episodes.iter().any(|e| e.tier == crate::Tier::Long));
        }
    }

    #[test]
    fn rejects_bad_config() {
        let mut c = GenConfig::new(SceneKind::Indoor, 1);
        c.size = [2.0, 12.0];
        assert!(matches!(generate(&c), Err(GenerateError::Size { .. })));
        c.size = [16.0, 12.0];
        c.density = 1.5;
        assert_eq!(generate(&c), Err(GenerateError::Density(1.5)));
    }
}
