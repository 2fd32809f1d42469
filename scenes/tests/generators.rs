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

    /// Near episodes meet their criterion, recomputed here from the poses
    /// and the grid rather than through the sampler's own check.
    #[test]
    fn near_episodes_have_the_goal_in_plain_view(seed in 0u64..1_000_000, kind in kind_strategy(), density in 0.0f64..1.0) {
        let mut cfg = GenConfig::new(kind, seed);
        cfg.density = density;
        cfg.episodes.near = 6;
        let scene = generate(&cfg).unwrap();
        let grid = OccupancyGrid::build(&scene, &wmnav_scenes::OccupancyConfig { inflation: 0.6, ..Default::default() });
        let near: Vec<_> = scene.episodes.iter().filter(|e| e.tier == Tier::Near).collect();
        prop_assert!(!near.is_empty(), "seed {seed}: no near episode");
        for e in near {
            let (s, g) = (e.start, e.goal);
            let bearing = (g.y - s.y).atan2(g.x - s.x).to_degrees() - s.yaw_deg;
            let bearing = (bearing + 540.0).rem_euclid(360.0) - 180.0;
            prop_assert!(bearing.abs() <= 40.0, "{}: goal {bearing:.1} deg off the start heading", e.id);
            let turn = (g.yaw_deg - s.yaw_deg + 540.0).rem_euclid(360.0) - 180.0;
            prop_assert!(turn.abs() <= 90.0, "{}: heading change {turn:.1} deg", e.id);
            prop_assert!(grid.segment_free(s.xy(), g.xy()), "{}: straight drive blocked", e.id);
            let euclid = (g.x - s.x).hypot(g.y - s.y);
            prop_assert!((1.0..=3.0).contains(&euclid), "{}: {euclid:.2} m away", e.id);
        }
    }
}

#[test]
fn a_near_episode_out_of_view_is_rejected_with_its_rule() {
    let mut scene = generate(&GenConfig::new(SceneKind::Outdoor, 3)).unwrap();
    let i = scene
        .episodes
        .iter()
        .position(|e| e.tier == Tier::Near)
        .expect("a near episode");
    // Turn the start around: the goal is now behind the robot.
    scene.episodes[i].start.yaw_deg =
        wmnav_scenes::wrap_deg(scene.episodes[i].start.yaw_deg + 180.0);
    let problems = validate(&scene, &ValidateConfig::default());
    assert!(
        problems
            .iter()
            .any(|p| p.message.contains("off the start heading")),
        "{problems:?}"
    );
}
