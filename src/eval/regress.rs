//! `wmnav regress`: compares each scene's success rate with a baseline report
//! and names every scene that fell below the baseline's 95 % interval (less
//! the suite's tolerance).

use serde::Serialize;

use std::path::Path;

use crate::input_error::InputError;
use crate::report::Report;
use crate::suite::Suite;

/// One scene's comparison.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SceneComparison {
    /// Scene.
    pub scene: String,
    /// Baseline success rate.
    pub baseline_rate: f64,
    /// Baseline interval low end.
    pub baseline_low: f64,
    /// New success rate (None if the scene was not run).
    pub new_rate: Option<f64>,
    /// Whether it regressed.
    pub regressed: bool,
}

/// Compares a new report with a baseline.
pub fn compare(baseline: &Report, new: &Report, tolerance: f64) -> Vec<SceneComparison> {
    baseline
        .per_scene
        .iter()
        .map(|b| {
            let n = new
                .per_scene
                .iter()
                .find(|s| s.scene == b.scene)
                .map(|s| s.aggregate.success_rate);
            SceneComparison {
                scene: b.scene.clone(),
                baseline_rate: b.aggregate.success_rate,
                baseline_low: b.aggregate.success_ci_low,
                new_rate: n,
                regressed: n.is_none_or(|r| r < b.aggregate.success_ci_low - tolerance - 1e-12),
            }
        })
        .collect()
}

/// The comparison as a table for the terminal.
pub fn table(rows: &[SceneComparison]) -> String {
    let mut s = format!(
        "{:<16} {:>10} {:>14} {:>10}  {}\n",
        "scene", "baseline", "baseline low", "now", "verdict"
    );
    for r in rows {
        let now = r
            .new_rate
            .map_or("not run".to_string(), |v| format!("{:.1} %", 100.0 * v));
        s.push_str(&format!(
            "{:<16} {:>8.1} % {:>12.1} % {:>10}  {}\n",
            r.scene,
            100.0 * r.baseline_rate,
            100.0 * r.baseline_low,
            now,
            if r.regressed { "REGRESSED" } else { "ok" }
        ));
    }
    s
}

/// Reads the baseline `path` for `suite`: a report.json of the same suite
/// with figures for every scene of it (a scene it lacks would go unchecked).
/// Every problem is an input error naming the file and the fix.
pub fn read_baseline(path: &Path, suite: &Suite, suite_file: &Path) -> Result<Report, InputError> {
    let text = std::fs::read_to_string(path).map_err(|e| {
        InputError(format!(
            "{}: cannot read the baseline ({e}); create it with --update-baseline",
            path.display()
        ))
    })?;
    let b = serde_json::from_str::<Report>(&text)
        .map_err(|e| InputError(format!("{}: not a wmnav report.json: {e}", path.display())))?;
    if b.suite != suite.file.name {
        return Err(InputError(format!(
            "{}: a baseline of suite {:?}, not of {:?} ({}); pass that suite's baseline or make one with --update-baseline",
            path.display(),
            b.suite,
            suite.file.name,
            suite_file.display()
        )));
    }
    let missing: Vec<&str> = suite
        .scenes
        .iter()
        .map(|s| s.name.as_str())
        .filter(|n| !b.per_scene.iter().any(|p| p.scene == *n))
        .collect();
    if !missing.is_empty() {
        return Err(InputError(format!(
            "{}: the baseline has no figures for scene(s) {} of the suite, which would go unchecked; remake it with --update-baseline",
            path.display(),
            missing.join(", ")
        )));
    }
    Ok(b)
}

/// Writes `report` as the baseline `path` (its folder created).
pub fn write_baseline(path: &Path, report: &Report) -> anyhow::Result<()> {
    use anyhow::Context;
    if let Some(d) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(d).with_context(|| format!("cannot create {}", d.display()))?;
    }
    std::fs::write(path, serde_json::to_string_pretty(report)?)
        .with_context(|| format!("cannot write {}", path.display()))
}
