//! Suite files (`wmnav-suite/1`, TOML): which scenes and episodes, which
//! agent with which settings, the executor, seeds and thresholds. A suite
//! expands to an ordered list of runs, the unit of sharding and resuming.

mod validated_scenes;

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use wmnav_scenes::{LoadSceneError, Scene, Tier};

use crate::agent::AgentSpec;
use crate::executor::ExecutorKind;

/// The format tag of suite files.
pub const SUITE_FORMAT: &str = "wmnav-suite/1";

/// A suite as written.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SuiteFile {
    /// Always [`SUITE_FORMAT`].
    pub format: String,
    /// Name, shown in reports.
    pub name: String,
    /// Free text.
    #[serde(default)]
    pub description: String,
    /// Agent and settings (the command line may override the agent).
    pub agent: AgentSpec,
    /// Executor.
    #[serde(default)]
    pub executor: ExecutorKind,
    /// Every episode runs once per seed.
    #[serde(default = "default_seeds")]
    pub seeds: Vec<u64>,
    /// Overrides of the scenes' task thresholds.
    #[serde(default)]
    pub task: TaskOverrides,
    /// Regression settings.
    #[serde(default)]
    pub regression: RegressionSettings,
    /// Scenes and which of their episodes.
    pub scenes: Vec<SuiteScene>,
}

fn default_seeds() -> Vec<u64> {
    vec![0]
}

/// Optional threshold overrides applied to every scene of the suite.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TaskOverrides {
    /// Metres.
    pub success_distance: Option<f64>,
    /// Degrees.
    pub success_heading_deg: Option<f64>,
    /// End on the first collision.
    pub end_on_collision: Option<bool>,
    /// End on reaching the goal region (false: only STOP succeeds).
    pub end_on_success: Option<bool>,
}

/// How `wmnav regress` judges a drop.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RegressionSettings {
    /// A scene regresses when its success rate falls below the baseline's
    /// 95 % interval low end minus this tolerance.
    #[serde(default)]
    pub tolerance: f64,
}

/// One scene of a suite.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SuiteScene {
    /// Scene file, relative to the suite file.
    pub file: PathBuf,
    /// Tiers to run (all when neither tiers nor episodes is given).
    #[serde(default)]
    pub tiers: Vec<Tier>,
    /// Episode ids to run.
    #[serde(default)]
    pub episodes: Vec<String>,
}

/// A loaded suite: scenes parsed, episodes selected.
#[derive(Clone, Debug)]
pub struct Suite {
    /// The file as written.
    pub file: SuiteFile,
    /// Where it was read from.
    pub path: PathBuf,
    /// Scenes with the thresholds overridden.
    pub scenes: Vec<Scene>,
    /// Runs in a fixed order.
    pub runs: Vec<RunKey>,
}

/// One run: an episode of a scene under a seed.
#[derive(Clone, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct RunKey {
    /// Index into `Suite::scenes`.
    pub scene_index: usize,
    /// Scene name.
    pub scene: String,
    /// Episode id.
    pub episode: String,
    /// Seed.
    pub seed: u64,
}

/// Why a suite could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum SuiteError {
    /// Unreadable.
    #[error("{}: cannot read the suite file: {source}", file.display())]
    Io {
        /// The file.
        file: PathBuf,
        /// Cause.
        source: std::io::Error,
    },
    /// Syntax, types, unknown fields.
    #[error("{}:{line}:{column}: {message}", file.display())]
    Syntax {
        /// The file.
        file: PathBuf,
        /// Line.
        line: usize,
        /// Column.
        column: usize,
        /// Message.
        message: String,
    },
    /// A semantic problem.
    #[error("{}: {message} (fix: {fix})", file.display())]
    Invalid {
        /// The file.
        file: PathBuf,
        /// What is wrong.
        message: String,
        /// How to fix it.
        fix: String,
    },
    /// A scene of the suite is invalid.
    #[error("{}: scene {}: {source}", file.display(), scene.display())]
    Scene {
        /// The suite.
        file: PathBuf,
        /// The scene entry.
        scene: PathBuf,
        /// Cause.
        source: LoadSceneError,
    },
}

impl Suite {
    /// Reads a suite and its scenes.
    pub fn load(path: &Path) -> Result<Suite, SuiteError> {
        let text = std::fs::read_to_string(path).map_err(|source| SuiteError::Io {
            file: path.to_path_buf(),
            source,
        })?;
        let file: SuiteFile = toml::from_str(&text).map_err(|e| {
            let at = wmnav_scenes::Location::of_offset(&text, e.span().map_or(0, |s| s.start));
            SuiteError::Syntax {
                file: path.to_path_buf(),
                line: at.line,
                column: at.column,
                message: e.message().trim().to_string(),
            }
        })?;
        let invalid = |message: String, fix: &str| SuiteError::Invalid {
            file: path.to_path_buf(),
            message,
            fix: fix.to_string(),
        };
        if file.format != SUITE_FORMAT {
            return Err(invalid(
                format!("unsupported format {:?}", file.format),
                &format!("write format = \"{SUITE_FORMAT}\""),
            ));
        }
        if file.scenes.is_empty() {
            return Err(invalid(
                "the suite lists no scenes".into(),
                "add [[scenes]] entries with file = \"...\"",
            ));
        }
        if file.seeds.is_empty() {
            return Err(invalid(
                "seeds is empty".into(),
                "give at least one seed, e.g. seeds = [0]",
            ));
        }
        if let Some(s) = file
            .seeds
            .iter()
            .enumerate()
            .find_map(|(i, s)| file.seeds[..i].contains(s).then_some(s))
        {
            return Err(invalid(
                format!("seed {s} is listed twice in seeds (its runs would count twice and narrow the interval)"),
                "list each seed once",
            ));
        }
        let t = &file.task;
        if t.success_distance.is_some() || t.success_heading_deg.is_some() {
            if let Some((field, message, fix)) = wmnav_scenes::task_problem(
                t.success_distance.unwrap_or(0.5),
                t.success_heading_deg.unwrap_or(30.0),
            ) {
                return Err(invalid(format!("[task] {field}: {message}"), &fix));
            }
        }
        match crate::agent::check_agent(&file.agent) {
            // The command line may supply the model (`--model`).
            Ok(()) | Err(crate::agent::UnknownAgent::NoModel) => {}
            Err(e) => {
                return Err(invalid(
                    format!("[agent]: {e}"),
                    "fix the agent's name or settings (docs/evaluation.md \"Agents\")",
                ))
            }
        }
        if let Some(e) = file
            .scenes
            .iter()
            .find(|e| !e.tiers.is_empty() && !e.episodes.is_empty())
        {
            return Err(invalid(
                format!(
                    "scene entry {} gives both tiers and episodes (one would be ignored)",
                    e.file.display()
                ),
                "give either tiers = [...] or episodes = [...] per scene entry",
            ));
        }
        let base = path.parent().unwrap_or(Path::new("."));
        let mut scenes = Vec::new();
        let mut runs = Vec::new();
        for entry in &file.scenes {
            let scene_path = base.join(&entry.file);
            let mut scene = validated_scenes::load_validated(&scene_path).map_err(|source| {
                SuiteError::Scene {
                    file: path.to_path_buf(),
                    scene: entry.file.clone(),
                    source,
                }
            })?;
            if let Some(d) = file.task.success_distance {
                scene.task.success_distance = d;
            }
            if let Some(h) = file.task.success_heading_deg {
                scene.task.success_heading_deg = h;
            }
            if let Some(c) = file.task.end_on_collision {
                scene.task.end_on_collision = c;
            }
            if let Some(c) = file.task.end_on_success {
                scene.task.end_on_success = c;
            }
            if scenes.iter().any(|s: &Scene| s.name == scene.name) {
                return Err(invalid(
                    format!("scene {:?} is listed twice", scene.name),
                    "list each scene once, with all its tiers or episodes",
                ));
            }
            for id in &entry.episodes {
                if scene.episode(id).is_none() {
                    let ids: Vec<&str> = scene.episodes.iter().map(|e| e.id.as_str()).collect();
                    return Err(invalid(
                        format!("scene {:?} has no episode {id:?}", scene.name),
                        &format!("use one of: {}", ids.join(", ")),
                    ));
                }
            }
            let chosen: Vec<&str> = scene
                .episodes
                .iter()
                .filter(|e| {
                    (entry.tiers.is_empty() && entry.episodes.is_empty())
                        || entry.tiers.contains(&e.tier)
                        || entry.episodes.contains(&e.id)
                })
                .map(|e| e.id.as_str())
                .collect();
            if chosen.is_empty() {
                return Err(invalid(
                    format!(
                        "no episode of scene {:?} matches the tiers {:?}",
                        scene.name, entry.tiers
                    ),
                    "check the tiers or list episode ids",
                ));
            }
            for &seed in &file.seeds {
                for id in &chosen {
                    runs.push(RunKey {
                        scene_index: scenes.len(),
                        scene: scene.name.clone(),
                        episode: id.to_string(),
                        seed,
                    });
                }
            }
            scenes.push(scene);
        }
        Ok(Suite {
            file,
            path: path.to_path_buf(),
            scenes,
            runs,
        })
    }
}

/// A shard `I/N` (1-based): runs whose position in the suite order is `I - 1` modulo `N`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    /// 1..=count.
    pub index: usize,
    /// Number of shards.
    pub count: usize,
}

impl Shard {
    /// The whole suite.
    pub const ALL: Shard = Shard { index: 1, count: 1 };

    /// Whether run number `i` belongs to this shard.
    pub fn contains(&self, i: usize) -> bool {
        i % self.count == self.index - 1
    }
}

impl std::str::FromStr for Shard {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let bad = || format!("invalid shard {s:?}: write I/N with 1 <= I <= N, e.g. 2/4");
        let (i, n) = s.split_once('/').ok_or_else(bad)?;
        let (index, count): (usize, usize) = (
            i.trim().parse().map_err(|_| bad())?,
            n.trim().parse().map_err(|_| bad())?,
        );
        if count == 0 || index == 0 || index > count {
            return Err(bad());
        }
        Ok(Shard { index, count })
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}
