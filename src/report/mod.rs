//! Reports of an evaluation: `report.json` (machines), `report.md` (people)
//! and the per-scene success-rate chart with its intervals.

pub mod chart;
pub mod pictures;

use std::collections::BTreeMap;
use std::fmt::Write as _;

use serde::{Deserialize, Serialize};

use crate::episode::EpisodeResult;
use crate::scoring::Aggregate;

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
        for tier in [wmnav_scenes::Tier::Short, wmnav_scenes::Tier::Long] {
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
        md.push_str("\n## Episodes\n\n| scene | episode | seed | success | end | steps | SPL | final distance (m) | pictures |\n|---|---|---|---|---|---|---|---|---|\n");
        for r in results {
            let pics = if pictures {
                let d = format!("episodes/{}/{}-s{}", r.scene, r.episode, r.seed);
                format!("[map]({d}/map.png), [frames]({d}/frames.png)")
            } else {
                String::new()
            };
            let _ = writeln!(
                md,
                "| {} | {} | {} | {} | {} | {} | {:.3} | {:.2} | {pics} |",
                r.scene,
                r.episode,
                r.seed,
                if r.success { "yes" } else { "no" },
                r.end_reason.as_str(),
                r.steps,
                r.spl,
                r.final_distance
            );
        }
        md
    }
}
