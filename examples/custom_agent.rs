//! A user's own agent, plugged into the testbed and scored on a suite: the
//! way researchers evaluate their planner. It implements `Agent` (a few
//! lines) and runs through `evaluate_with`, which writes the same
//! `results.jsonl`, `report.md` and pictures as `wmnav eval`.
//!
//! `cargo run --release --example custom_agent -- [SUITE] [OUT]`
//! (defaults: scenes/suites/default.toml, out/custom_agent).

use std::path::PathBuf;

use wmnav::agent::{Agent, AgentSpec, Decision, EpisodeStart, Observation};
use wmnav::eval::{evaluate_with, EvalOptions};
use wmnav::planner::Action;
use wmnav::renderer::RgbImage;
use wmnav::suite::{Shard, Suite};

/// Image-only: drives forward, turns away from whichever half of the view is
/// darker (walls close by fill it), and stops when the view matches the goal image.
struct LookAndGo;

fn mean_brightness(img: &RgbImage, x0: u32, x1: u32) -> f64 {
    let mut sum = 0u64;
    for y in 0..img.height {
        for x in x0..x1 {
            sum += img.get(x, y).iter().map(|v| *v as u64).sum::<u64>();
        }
    }
    sum as f64 / ((x1 - x0) * img.height * 3) as f64
}

impl Agent for LookAndGo {
    fn name(&self) -> String {
        "look-and-go (example)".into()
    }
    fn reset(&mut self, _start: &EpisodeStart<'_>) {}
    fn act(&mut self, obs: &Observation<'_>) -> Decision {
        let (f, g) = (obs.frame, obs.goal);
        let diff = f.difference(g).map_or(255.0, |(_, mean)| mean);
        if diff < 6.0 {
            return Decision::Stop;
        }
        let half = f.width / 2;
        let turn = (mean_brightness(f, half, f.width) - mean_brightness(f, 0, half)) / 255.0;
        Decision::Plan(vec![Action::from_unicycle(
            0.5,
            (-4.0 * turn).clamp(-1.0, 1.0),
            0.5,
        )])
    }
}

fn main() -> anyhow::Result<()> {
    let mut args = std::env::args().skip(1);
    let suite_path = PathBuf::from(
        args.next()
            .unwrap_or_else(|| "scenes/suites/default.toml".into()),
    );
    let out = PathBuf::from(args.next().unwrap_or_else(|| "out/custom_agent".into()));
    let suite = Suite::load(&suite_path)?;
    let opts = EvalOptions {
        agent: AgentSpec::named("look-and-go"),
        shard: Shard::ALL,
        jobs: 2,
        batch: 1,
        out: out.clone(),
        pictures: true,
        progress: true,
        rerun_stale: false,
    };
    let results =
        evaluate_with(&suite, &opts, &|| Ok(Box::new(LookAndGo) as Box<dyn Agent>))?.results;
    let wins = results.iter().filter(|r| r.success).count();
    println!(
        "{}: {wins}/{} successes; report in {}",
        suite.file.name,
        results.len(),
        out.join("report.md").display()
    );
    Ok(())
}
