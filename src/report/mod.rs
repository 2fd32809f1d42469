//! Reports of an evaluation: `report.json` (machines), `report.md` (people)
//! and the per-scene success-rate chart with its intervals.

mod aggregate;
pub mod chart;
pub mod pictures;

pub use aggregate::Aggregate;

use std::collections::BTreeMap;
use std::fmt::Write as _;

use serde::{Deserialize, Serialize};

use crate::episode::{EpisodeResult, FailureClass, StopTiming};

/// The figures of one scene.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SceneRow {
    /// Scene name.
    pub scene: String,
    /// Its figures.
    #[serde(flatten)]
    pub aggregate: Aggregate,
}

/// The report of a suite run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Report {
    /// Suite name.
    pub suite: String,
    /// Agent as it names itself.
    pub agent: String,
    /// Whether the agent read privileged state.
    pub privileged: bool,
    /// Executor.
    pub executor: String,
    /// Shard of the suite this report covers (`1/1` for all).
    pub shard: String,
    /// All episodes.
    pub overall: Aggregate,
    /// Per tier.
    pub per_tier: BTreeMap<String, Aggregate>,
    /// Per scene, in suite order.
    pub per_scene: Vec<SceneRow>,
    /// Failed episodes per failure class (`crate::episode::FailureClass`, snake_case).
    #[serde(default)]
    pub failures: BTreeMap<FailureClass, usize>,
    /// Episodes per STOP timing (never, early, in goal, late).
    #[serde(default)]
    pub stops: BTreeMap<String, usize>,
}

impl Report {
    /// Builds the report; `scene_order` gives the suite's scene order.
    pub fn build(
        suite: &str,
        shard: &str,
        executor: &str,
        scene_order: &[String],
        results: &[EpisodeResult],
    ) -> Report {
        let mut per_tier = BTreeMap::new();
        for tier in wmnav_scenes::Tier::ALL {
            let rs: Vec<&EpisodeResult> = results.iter().filter(|r| r.tier == tier).collect();
            if !rs.is_empty() {
                per_tier.insert(tier.as_str().to_string(), Aggregate::of(rs));
            }
        }
        let per_scene = scene_order
            .iter()
            .filter_map(|s| {
                let rs: Vec<&EpisodeResult> = results.iter().filter(|r| &r.scene == s).collect();
                (!rs.is_empty()).then(|| SceneRow {
                    scene: s.clone(),
                    aggregate: Aggregate::of(rs),
                })
            })
            .collect();
        Report {
            suite: suite.to_string(),
            agent: results
                .first()
                .map_or_else(String::new, |r| r.agent.clone()),
            privileged: results.iter().any(|r| r.privileged),
            executor: executor.to_string(),
            shard: shard.to_string(),
            overall: Aggregate::of(results),
            per_tier,
            per_scene,
            failures: results
                .iter()
                .filter_map(|r| r.failure)
                .fold(BTreeMap::new(), |mut m, f| {
                    *m.entry(f).or_insert(0) += 1;
                    m
                }),
            stops: StopTiming::ALL
                .iter()
                .map(|t| {
                    let n = results.iter().filter(|r| r.stop == *t).count();
                    (t.label().to_string(), n)
                })
                .collect(),
        }
    }

    /// The Markdown report; `failures` lists (scene, episode, seed, end reason, picture folder).
    pub fn to_markdown(&self, results: &[EpisodeResult], pictures: bool) -> String {
        let mut md = String::new();
        let _ = writeln!(md, "# wmnav report: suite `{}`\n", self.suite);
        let privileged = if self.privileged { " (privileged)" } else { "" };
        let _ = writeln!(
            md,
            "Agent: **{}**{privileged}; executor: {}; shard {}.\n",
            self.agent, self.executor, self.shard
        );
        let row = |name: &str, a: &Aggregate| {
            format!(
                "| {name} | {} | {:.1} % [{:.1}, {:.1}] | {:.3} | {:.3} | {:.1} % | {:.1} |\n",
                a.episodes,
                100.0 * a.success_rate,
                100.0 * a.success_ci_low,
                100.0 * a.success_ci_high,
                a.mean_spl,
                a.mean_soft_spl,
                100.0 * a.collision_rate,
                a.mean_steps
            )
        };
        let header = "| | episodes | success [95 % Wilson] | SPL | SoftSPL | collision rate | mean steps |\n|---|---|---|---|---|---|---|\n";
        md.push_str("## Per scene\n\n");
        md.push_str(header);
        for s in &self.per_scene {
            md.push_str(&row(&s.scene, &s.aggregate));
        }
        md.push_str("\n![success rate per scene](success_rate.svg)\n\n## Overall\n\n");
        md.push_str(header);
        md.push_str(&row("all", &self.overall));
        for (t, a) in &self.per_tier {
            md.push_str(&row(&format!("tier {t}"), a));
        }
        let failed: usize = self.failures.values().sum();
        md.push_str("\n## Why episodes failed\n\n");
        if failed == 0 {
            md.push_str("No episode failed.\n");
        } else {
            md.push_str("Classes from each failed episode's step log (docs/evaluation.md \"Failure classes\"); the first rule that fits names it.\n\n| failure class | episodes | share of failures | examples |\n|---|---|---|---|\n");
            for (class, n) in &self.failures {
                let examples: Vec<String> = results
                    .iter()
                    .filter(|r| r.failure == Some(*class))
                    .take(4)
                    .map(|r| format!("{}/{}", r.scene, r.episode))
                    .collect();
                let _ = writeln!(
                    md,
                    "| {} | {n} | {:.0} % | {} |",
                    class.label(),
                    100.0 * *n as f64 / failed as f64,
                    examples.join(", ")
                );
            }
        }
        let parts: Vec<String> = StopTiming::ALL
            .iter()
            .map(|t| {
                format!(
                    "{} {}",
                    t.label(),
                    self.stops.get(t.label()).copied().unwrap_or(0)
                )
            })
            .collect();
        let _ = writeln!(
            md,
            "\nWhen the agent said STOP (episodes): {}. Early: outside the goal region before ever reaching it; in goal / late need a task with `end_on_success = false`.",
            parts.join(", ")
        );
        if pictures {
            let first_of = |ok: bool| results.iter().find(|r| r.success == ok);
            for (title, r) in [
                ("What a success looks like", first_of(true)),
                ("What a failure looks like", first_of(false)),
            ] {
                let Some(r) = r else { continue };
                let d = format!("episodes/{}/{}-s{}", r.scene, r.episode, r.seed);
                let why = r
                    .failure
                    .map_or(String::new(), |f| format!(", {}", f.label()));
                let _ = writeln!(
                    md,
                    "\n## {title}\n\n{} {} ({} steps, ended by {}{why}, final distance {:.2} m): the map (start green, goal red, trajectory blue) and the frames: start, goal image, final view.\n\n![map]({d}/map.png)\n\n![start, goal, final]({d}/frames.png)",
                    r.scene,
                    r.episode,
                    r.steps,
                    r.end_reason.as_str(),
                    r.final_distance
                );
            }
        }
        md.push_str("\n## Episodes\n\n| scene | episode | seed | success | end | failure | steps | SPL | final distance (m) | pictures |\n|---|---|---|---|---|---|---|---|---|---|\n");
        for r in results {
            let pics = if pictures {
                let d = format!("episodes/{}/{}-s{}", r.scene, r.episode, r.seed);
                format!("[map]({d}/map.png), [frames]({d}/frames.png)")
            } else {
                String::new()
            };
            let _ = writeln!(
                md,
                "| {} | {} | {} | {} | {} | {} | {} | {:.3} | {:.2} | {pics} |",
                r.scene,
                r.episode,
                r.seed,
                if r.success { "yes" } else { "no" },
                r.end_reason.as_str(),
                r.failure.map_or("", FailureClass::label),
                r.steps,
                r.spl,
                r.final_distance
            );
        }
        md
    }
}
