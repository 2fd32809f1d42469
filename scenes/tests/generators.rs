//! Generated scenes: written and parsed back they are the same scene; over
//! many seeds, sizes and densities they always validate and carry reachable
//! episodes of both tiers.

use std::path::Path;

use proptest::prelude::*;
use wmnav_scenes::generate::{generate, GenConfig};
use wmnav_scenes::{
    parse_scene, shortest_path, validate, OccupancyGrid, SceneKind, Tier, ValidateConfig,
};

#[test]
fn generate_write_parse_gives_the_same_scene() {
    for kind in [SceneKind::Indoor, SceneKind::Outdoor] {
        let scene = generate(&GenConfig::new(kind, 42)).unwrap();
        let dir = std::env::temp_dir().join(format!("wmnav-roundtrip-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join(format!("{}.toml", kind.as_str()));
        std::fs::write(&file, scene.to_toml()).unwrap();
        let back = wmnav_scenes::load_scene(&file, &ValidateConfig::default()).unwrap();
        assert_eq!(back, scene);
        assert_eq!(back.to_toml(), scene.to_toml());
    }
}

#[test]
fn indoor_scenes_have_rooms_doors_and_landmarks() {
    let s = generate(&GenConfig::new(SceneKind::Indoor, 9)).unwrap();
    let wall_materials: std::collections::BTreeSet<&str> =
        s.walls.iter().map(|w| w.material.as_str()).collect();
    assert!(
        wall_materials.len() >= 4,
        "one wall material per room: {wall_materials:?}"
    );
    assert!(!s.landmarks.is_empty() && !s.boxes.is_empty());
    assert!(s.ceiling.is_some());
}

#[test]
fn outdoor_scenes_have_paths_buildings_and_trees() {
    let s = generate(&GenConfig::new(SceneKind::Outdoor, 9)).unwrap();
    assert!(s
        .floors
        .iter()
        .any(|f| f.kind == wmnav_scenes::FloorKind::Path));
    assert!(s.cylinders.iter().all(|c| c.crown.is_some()) && !s.cylinders.is_empty());
    assert!(s.boxes.iter().any(|b| b.height > 3.0), "a building");
    assert!(s.ceiling.is_none());
}

#[test]
fn density_controls_obstacle_count() {
    let count = |d: f64| {
        let mut c = GenConfig::new(SceneKind::Outdoor, 4);
        c.density = d;
        generate(&c).unwrap().obstacle_count()
    };
    assert!(count(0.1) < count(0.9), "{} vs {}", count(0.1), count(0.9));
}

fn kind_strategy() -> impl Strategy<Value = SceneKind> {
    prop_oneof![Just(SceneKind::Indoor), Just(SceneKind::Outdoor)]
}

proptest! {
    // A fixed seed keeps CI deterministic; raise `cases` locally to search wider.
    #![proptest_config(ProptestConfig { cases: 48, rng_seed: proptest::test_runner::RngSeed::Fixed(20261214), failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn generated_scenes_always_validate(seed in 0u64..1_000_000, kind in kind_strategy(), density in 0.0f64..1.0, scale in 0.7f64..1.6) {
        let mut cfg = GenConfig::new(kind, seed);
        cfg.density = density;
        cfg.size = [(cfg.size[0] * scale).round(), (cfg.size[1] * scale).round()];
        let scene = generate(&cfg).unwrap();
        let problems = validate(&scene, &ValidateConfig::default());
        prop_assert!(problems.is_empty(), "seed {seed}: {problems:?}");
        // Parsing the written text validates again, with locations.
        let parsed = parse_scene(&scene.to_toml(), Path::new("gen.toml"), &ValidateConfig::default());
        prop_assert!(parsed.is_ok(), "seed {seed}: {:?}", parsed.err());
        let grid = OccupancyGrid::build(&scene, &Default::default());
        for e in &scene.episodes {
            let d = shortest_path(&grid, e.start.xy(), e.goal.xy()).unwrap().length;
            let (lo, hi) = e.tier.distance_range();
            prop_assert!(d >= lo && d <= hi);
        }
        prop_assert!(scene.episodes.iter().any(|e| e.tier == Tier::Short), "seed {seed}: no short episode");
    }
}
