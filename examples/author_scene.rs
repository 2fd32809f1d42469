//! Author a small scene in code, validate it and write it as a file: the way
//! a user starts a new scene. Run with
//! `cargo run --release --example author_scene -- my_room.toml`,
//! then `wmnav scene check my_room.toml` and edit the file by hand.

use std::path::PathBuf;

use wmnav_scenes::generate::{sample_episodes, EpisodeConfig};
use wmnav_scenes::{
    validate, Bounds, BoxObstacle, Colour, Landmark, Material, Pattern, Scene, SceneKind,
    ValidateConfig, Wall,
};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let out = PathBuf::from(
        std::env::args()
            .nth(1)
            .unwrap_or_else(|| "my_room.toml".to_string()),
    );

    // An 10 x 8 m room split by a wall with a 1.3 m doorway.
    let mut scene = Scene::new(
        "my_room",
        SceneKind::Indoor,
        Bounds {
            min: [0.0, 0.0],
            max: [10.0, 8.0],
        },
    );
    scene.description =
        "Two rooms joined by a doorway, authored in examples/author_scene.rs.".into();
    scene.materials.insert(
        "brick".into(),
        Material::patterned(
            Colour::rgb(0xa8, 0x3c, 0x2e),
            Colour::rgb(0xd8, 0xc8, 0xb8),
            Pattern::Bricks,
            0.25,
        ),
    );
    scene.materials.insert(
        "paint".into(),
        Material::solid(Colour::rgb(0x7d, 0xa7, 0xd9)),
    );
    scene.materials.insert(
        "poster".into(),
        Material::patterned(
            Colour::rgb(0xff, 0xcc, 0x00),
            Colour::rgb(0x22, 0x22, 0x22),
            Pattern::Checker,
            0.1,
        ),
    );
    let wall = |from: [f64; 2], to: [f64; 2], material: &str| Wall {
        from,
        to,
        thickness: 0.15,
        height: 2.5,
        material: material.into(),
        back_material: None,
    };
    // Perimeter, counter-clockwise so the left face of each wall looks inside.
    scene.walls.push(wall([0.0, 0.0], [10.0, 0.0], "brick"));
    scene.walls.push(wall([10.0, 0.0], [10.0, 8.0], "paint"));
    scene.walls.push(wall([10.0, 8.0], [0.0, 8.0], "brick"));
    scene.walls.push(wall([0.0, 8.0], [0.0, 0.0], "paint"));
    // The dividing wall at x = 5 with a doorway centred at y = 4.
    scene.walls.push(wall([5.0, 0.0], [5.0, 3.275], "paint"));
    scene.walls.push(wall([5.0, 4.725], [5.0, 8.0], "paint"));
    scene.boxes.push(BoxObstacle {
        center: [8.0, 6.5],
        size: [1.6, 0.8],
        yaw_deg: 0.0,
        height: 0.75,
        material: "brick".into(),
    });
    scene.landmarks.push(Landmark {
        center: [9.9, 3.0],
        yaw_deg: 180.0,
        width: 1.0,
        height: 0.7,
        elevation: 1.0,
        material: "poster".into(),
    });

    // Let the sampler propose reachable episodes of both tiers.
    scene.episodes = sample_episodes(
        &scene,
        &EpisodeConfig {
            short: 4,
            long: 2,
            ..EpisodeConfig::default()
        },
        0,
    );

    let problems = validate(&scene, &ValidateConfig::default());
    if !problems.is_empty() {
        for p in &problems {
            eprintln!("{p}");
        }
        return Err(format!("{} problems", problems.len()).into());
    }
    std::fs::write(&out, scene.to_toml())?;
    println!(
        "wrote {} with {} episodes",
        out.display(),
        scene.episodes.len()
    );
    Ok(())
}
