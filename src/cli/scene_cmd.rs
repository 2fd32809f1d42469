//! `wmnav scene gen | check | info | episodes`.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context;
use clap::{Args, Subcommand, ValueEnum};
use wmnav_scenes::generate::{
    generate_checked, number_after_existing, sample_episodes_checked, EpisodeConfig, GenConfig,
};
use wmnav_scenes::{
    load_scene, shortest_path, LoadSceneError, OccupancyGrid, Scene, SceneKind, Tier,
    ValidateConfig,
};

use wmnav::finishable::OracleCheck;

use super::InputError;

#[derive(Subcommand, Debug)]
pub enum SceneCommand {
    /// Generate a scene (with episodes of both tiers) and write it as a file.
    Gen(GenArgs),
    /// Validate scene files: one summary line per valid file, every problem of an invalid one; exit 2 if any is invalid.
    Check(CheckArgs),
    /// Describe one scene: geometry, thresholds and every episode with its geodesic distance.
    Info(InfoArgs),
    /// Sample episodes for a scene (e.g. one you authored) and print them as TOML, or append them to the file.
    Episodes(EpisodesArgs),
}

#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum KindArg {
    Indoor,
    Outdoor,
}

impl From<KindArg> for SceneKind {
    fn from(k: KindArg) -> Self {
        match k {
            KindArg::Indoor => SceneKind::Indoor,
            KindArg::Outdoor => SceneKind::Outdoor,
        }
    }
}

#[derive(Args, Debug)]
pub struct GenArgs {
    /// Indoor rooms and corridors, or outdoor grounds.
    #[arg(long, value_enum)]
    kind: KindArg,
    /// Seed of every random choice: the same seed writes the same bytes.
    #[arg(long)]
    seed: u64,
    /// Size in metres as WxH (default 16x12 indoors, 30x30 outdoors).
    #[arg(long, value_parser = parse_size)]
    size: Option<[f64; 2]>,
    /// Obstacle density from 0 to 1.
    #[arg(long, default_value_t = 0.5)]
    density: f64,
    /// Short-tier episodes to sample.
    #[arg(long, default_value_t = 8)]
    short: usize,
    /// Long-tier episodes to sample.
    #[arg(long, default_value_t = 4)]
    long: usize,
    /// Near-tier episodes to sample (1-3 m, goal in plain view).
    #[arg(long, default_value_t = 4)]
    near: usize,
    /// Output file.
    #[arg(short, long)]
    output: PathBuf,
}

#[derive(Args, Debug)]
pub struct CheckArgs {
    /// Scene files.
    #[arg(required = true)]
    files: Vec<PathBuf>,
}

#[derive(Args, Debug)]
pub struct InfoArgs {
    /// Scene file.
    file: PathBuf,
}

#[derive(Args, Debug)]
pub struct EpisodesArgs {
    /// Scene file.
    file: PathBuf,
    /// Short-tier episodes to sample.
    #[arg(long, default_value_t = 6)]
    short: usize,
    /// Long-tier episodes to sample.
    #[arg(long, default_value_t = 4)]
    long: usize,
    /// Near-tier episodes to sample (1-3 m, the goal in the start view and
    /// reachable by a clear straight drive; docs/scene-format.md).
    #[arg(long, default_value_t = 0)]
    near: usize,
    /// Seed of the sampling.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Append the episodes to the file (its comments and layout are kept) instead of printing them.
    #[arg(long)]
    append: bool,
}

fn parse_size(s: &str) -> Result<[f64; 2], String> {
    let bad = || format!("invalid size {s:?}: write it as WxH in metres, e.g. 16x12");
    let (w, h) = s.split_once(['x', 'X']).ok_or_else(bad)?;
    let w: f64 = w.trim().parse().map_err(|_| bad())?;
    let h: f64 = h.trim().parse().map_err(|_| bad())?;
    Ok([w, h])
}

pub fn run(cmd: SceneCommand) -> anyhow::Result<ExitCode> {
    match cmd {
        SceneCommand::Gen(a) => gen(a),
        SceneCommand::Check(a) => check(a),
        SceneCommand::Info(a) => info(a),
        SceneCommand::Episodes(a) => episodes(a),
    }
}

fn gen(a: GenArgs) -> anyhow::Result<ExitCode> {
    let mut cfg = GenConfig::new(a.kind.into(), a.seed);
    if let Some(size) = a.size {
        cfg.size = size;
    }
    cfg.density = a.density;
    cfg.episodes.short = a.short;
    cfg.episodes.long = a.long;
    cfg.episodes.near = a.near;
    let mut oracle = OracleCheck::new()?;
    let scene = generate_checked(&cfg, &mut |s, e| oracle.finishes(s, e))?;
    let problems = wmnav_scenes::validate(&scene, &ValidateConfig::default());
    anyhow::ensure!(
        problems.is_empty(),
        "internal error: the generator wrote an invalid scene: {problems:?}"
    );
    write_file(&a.output, &scene.to_toml())?;
    println!("wrote {}: {}", a.output.display(), summary(&scene));
    if oracle.rejected > 0 {
        println!(
            "({} sampled episodes the oracle does not finish were replaced)",
            oracle.rejected
        );
    }
    Ok(ExitCode::SUCCESS)
}

fn write_file(path: &Path, text: &str) -> anyhow::Result<()> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("cannot create folder {}", dir.display()))?;
    }
    std::fs::write(path, text).with_context(|| format!("cannot write {}", path.display()))
}

/// One line: kind, size, obstacles, episodes per tier, geodesic range.
fn summary(scene: &Scene) -> String {
    let grid = OccupancyGrid::build(scene, &Default::default());
    let d: Vec<f64> = scene
        .episodes
        .iter()
        .filter_map(|e| {
            shortest_path(&grid, e.start.xy(), e.goal.xy())
                .ok()
                .map(|p| p.length)
        })
        .collect();
    let count = |t: Tier| scene.episodes.iter().filter(|e| e.tier == t).count();
    let range = if d.is_empty() {
        "no episodes".to_string()
    } else {
        let lo = d.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = d.iter().copied().fold(0.0, f64::max);
        format!("geodesic {lo:.1}-{hi:.1} m")
    };
    format!(
        "{} {}, {:.0} x {:.0} m, {} obstacles, {} landmarks, {} episodes ({} short, {} long, {} near), {range}",
        scene.name,
        scene.kind.as_str(),
        scene.bounds.width(),
        scene.bounds.depth(),
        scene.obstacle_count(),
        scene.landmarks.len(),
        scene.episodes.len(),
        count(Tier::Short),
        count(Tier::Long),
        count(Tier::Near),
    )
}

fn check(a: CheckArgs) -> anyhow::Result<ExitCode> {
    let mut invalid = 0;
    for f in &a.files {
        match load_scene(f, &ValidateConfig::default()) {
            Ok(scene) => println!("ok      {}: {}", f.display(), summary(&scene)),
            Err(e) => {
                invalid += 1;
                println!("invalid {}", f.display());
                eprintln!("{e}");
            }
        }
    }
    if invalid > 0 {
        eprintln!("{invalid} of {} scene files invalid", a.files.len());
        return Ok(ExitCode::from(2));
    }
    Ok(ExitCode::SUCCESS)
}

fn load(path: &Path) -> Result<Scene, LoadSceneError> {
    load_scene(path, &ValidateConfig::default())
}

fn info(a: InfoArgs) -> anyhow::Result<ExitCode> {
    let s = load(&a.file)?;
    let grid = OccupancyGrid::build(&s, &Default::default());
    println!("file        {}", a.file.display());
    println!("scene       {} ({})", s.name, s.kind.as_str());
    if !s.description.is_empty() {
        println!("about       {}", s.description);
    }
    println!(
        "bounds      {:?} .. {:?} ({:.1} x {:.1} m), {:.0} % free for the robot centre",
        s.bounds.min,
        s.bounds.max,
        s.bounds.width(),
        s.bounds.depth(),
        100.0 * grid.free_fraction()
    );
    println!(
        "elements    {} walls, {} boxes, {} cylinders, {} landmarks, {} floor regions, {} materials",
        s.walls.len(),
        s.boxes.len(),
        s.cylinders.len(),
        s.landmarks.len(),
        s.floors.len(),
        s.materials.len()
    );
    println!(
        "task        success within {} m and {} deg, end on collision: {}",
        s.task.success_distance, s.task.success_heading_deg, s.task.end_on_collision
    );
    println!("episodes    {}", s.episodes.len());
    println!(
        "  {:<12} {:<6} {:>22} {:>22} {:>8} {:>9} {:>6}",
        "id", "tier", "start (x, y, yaw)", "goal (x, y, yaw)", "euclid", "geodesic", "steps"
    );
    for e in &s.episodes {
        let geo = shortest_path(&grid, e.start.xy(), e.goal.xy()).map_or(f64::NAN, |p| p.length);
        let pose = |p: &wmnav_scenes::Pose| format!("({:.2}, {:.2}, {:.0})", p.x, p.y, p.yaw_deg);
        println!(
            "  {:<12} {:<6} {:>22} {:>22} {:>7.2}m {:>8.2}m {:>6}",
            e.id,
            e.tier.as_str(),
            pose(&e.start),
            pose(&e.goal),
            (e.goal.x - e.start.x).hypot(e.goal.y - e.start.y),
            geo,
            e.step_limit()
        );
    }
    Ok(ExitCode::SUCCESS)
}

fn episodes(a: EpisodesArgs) -> anyhow::Result<ExitCode> {
    let scene = load(&a.file)?;
    let cfg = EpisodeConfig {
        short: a.short,
        long: a.long,
        near: a.near,
        ..EpisodeConfig::default()
    };
    let mut oracle = OracleCheck::new()?;
    let mut eps = sample_episodes_checked(&scene, &cfg, a.seed, &mut |s, e| oracle.finishes(s, e));
    number_after_existing(&scene, &mut eps);
    if eps.len() < a.short + a.long + a.near {
        eprintln!(
            "warning: sampled {} of {} episodes: the scene has too little free space for the rest",
            eps.len(),
            a.short + a.long + a.near
        );
    }
    let text = wmnav_scenes::scene::episodes_to_toml(&eps);
    if !a.append {
        print!("{text}");
        return Ok(ExitCode::SUCCESS);
    }
    if eps.is_empty() {
        return Err(InputError(format!(
            "{}: no episode could be sampled; nothing appended",
            a.file.display()
        ))
        .into());
    }
    let mut f = std::fs::OpenOptions::new()
        .append(true)
        .open(&a.file)
        .with_context(|| format!("cannot open {} for appending", a.file.display()))?;
    write!(
        f,
        "\n# Episodes sampled by `wmnav scene episodes --seed {}`.\n{text}",
        a.seed
    )?;
    drop(f);
    let scene = load(&a.file).context("the file no longer validates after appending")?;
    println!(
        "appended {} episodes to {}: {}",
        eps.len(),
        a.file.display(),
        summary(&scene)
    );
    Ok(ExitCode::SUCCESS)
}
