//! `wmnav regress`: compares each scene's success rate with a baseline report
//! and names every scene that fell below the baseline's 95 % interval (less
//! the suite's tolerance).

use serde::Serialize;

use crate::report::Report;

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
