//! `wmnav render`: one view, a goal image or a top-down map, as PNG.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use clap::Args;
use wmnav_renderer::topdown::colours;
use wmnav_renderer::{CameraConfig, Renderer, RendererConfig, SensorNoise};
use wmnav_scenes::Pose2;
use wmnav_scenes::{load_scene, shortest_path, OccupancyGrid, ValidateConfig};

use super::InputError;

#[derive(Args, Debug)]
pub struct RenderArgs {
    /// Scene file.
    scene: PathBuf,
    /// Body pose X,Y,YAW (metres, metres, degrees) to render the camera view from.
    #[arg(long, value_parser = parse_pose, allow_hyphen_values = true)]
    pose: Option<[f64; 3]>,
    /// Render a top-down map instead of a view.
    #[arg(long)]
    map: bool,
    /// Episode id: with --map, draw its start, goal and shortest path; alone, render its goal image.
    #[arg(long)]
    episode: Option<String>,
    /// Image width, pixels.
    #[arg(long, default_value_t = 96)]
    width: u32,
    /// Image height, pixels.
    #[arg(long, default_value_t = 96)]
    height: u32,
    /// Horizontal field of view, degrees.
    #[arg(long, default_value_t = 90.0)]
    fov: f64,
    /// Map resolution, pixels per metre.
    #[arg(long, default_value_t = 24.0)]
    ppm: f64,
    /// Gaussian sensor noise, standard deviation in 8-bit levels (0 = off).
    #[arg(long, default_value_t = 0.0)]
    noise: f32,
    /// Seed of the sensor noise.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Output PNG.
    #[arg(short, long)]
    output: PathBuf,
}

fn parse_pose(s: &str) -> Result<[f64; 3], String> {
    let v: Vec<f64> = s
        .split(',')
        .map(|p| p.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|_| pose_help(s))?;
    match v[..] {
        [x, y, yaw] if v.iter().all(|f| f.is_finite()) => Ok([x, y, yaw]),
        _ => Err(pose_help(s)),
    }
}

fn pose_help(s: &str) -> String {
    format!("invalid pose {s:?}: write X,Y,YAW in metres and degrees, e.g. 2.5,3,90")
}

pub fn run(a: RenderArgs) -> anyhow::Result<ExitCode> {
    let scene = load_scene(&a.scene, &ValidateConfig::default())?;
    let episode = match &a.episode {
        Some(id) => Some(scene.episode(id).ok_or_else(|| {
            let ids: Vec<&str> = scene.episodes.iter().map(|e| e.id.as_str()).collect();
            InputError(format!(
                "{}: no episode {id:?}; the scene has: {}",
                a.scene.display(),
                ids.join(", ")
            ))
        })?),
        None => None,
    };
    if !(a.fov > 1.0 && a.fov < 179.0) {
        return Err(InputError(format!(
            "--fov {} is out of range: use 1 to 179 degrees",
            a.fov
        ))
        .into());
    }
    if !(a.ppm > 0.0 && a.ppm <= 200.0) {
        return Err(InputError(format!(
            "--ppm {} is out of range: use up to 200 pixels per metre",
            a.ppm
        ))
        .into());
    }
    let mut renderer = Renderer::new(RendererConfig::default())?;
    eprintln!("adapter: {}", renderer.adapter());
    renderer.upload_scene(&scene);
    let camera = CameraConfig {
        width: a.width,
        height: a.height,
        hfov_deg: a.fov,
        ..CameraConfig::default()
    };
    let mut image = if a.map {
        if a.pose.is_some() {
            return Err(InputError("give either --pose or --map, not both".into()).into());
        }
        let mut map = renderer.render_map(a.ppm)?;
        if let Some(e) = episode {
            let grid = OccupancyGrid::build(&scene, &Default::default());
            if let Ok(path) = shortest_path(&grid, e.start.xy(), e.goal.xy()) {
                map.polyline(&path.waypoints, 3.0, colours::PATH);
            }
            map.pose(e.start.xy(), e.start.yaw(), colours::START);
            map.pose(e.goal.xy(), e.goal.yaw(), colours::GOAL);
        }
        map.image
    } else {
        let pose =
            match (a.pose, episode) {
                (Some([x, y, yaw]), _) => Pose2::unwrapped(x, y, yaw.to_radians()),
                (None, Some(e)) => Pose2::view_of(&e.goal),
                (None, None) => return Err(InputError(
                    "say what to render: --pose X,Y,YAW, --episode ID (its goal image) or --map"
                        .into(),
                )
                .into()),
            };
        renderer.render_view(pose, &camera)?
    };
    if a.noise > 0.0 {
        SensorNoise {
            std_levels: a.noise,
            seed: a.seed,
        }
        .apply(&mut image, 0);
    }
    if let Some(dir) = a.output.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    }
    image.save_png(&a.output)?;
    println!(
        "wrote {} ({} x {})",
        a.output.display(),
        image.width,
        image.height
    );
    Ok(ExitCode::SUCCESS)
}
