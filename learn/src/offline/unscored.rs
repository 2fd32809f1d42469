//! offline.md's line under the main table naming the windows each row has
//! no AOE on. A plan whose waypoints and the recorded ones all lie within
//! 1 cm of the start has no direction on any step (`planner/src/metrics.rs`),
//! so the window leaves that row's AOE mean: where the recorded robot
//! stood still, a row that stands still too is not scored and a row that
//! moves scores 90 deg. Row means are then over different windows; the
//! paired differences are over the windows both rows score.

use super::{row_label, ModelOffline};

/// The windows of `m` with no AOE.
pub fn unscored(m: &ModelOffline) -> usize {
    m.per_window
        .iter()
        .filter(|w| w.errors.aoe.is_none())
        .count()
}

/// The line (with a leading blank line), or nothing when every row has an
/// AOE on every window.
pub fn unscored_line(rows: &[ModelOffline]) -> String {
    let parts: Vec<String> = rows
        .iter()
        .filter_map(|m| {
            let n = unscored(m);
            (n > 0).then(|| format!("{} {n}", row_label(m)))
        })
        .collect();
    if parts.is_empty() {
        return String::new();
    }
    format!(
        "\nWindows left out of a row's AOE (on every step both the plan's and the \
         record's waypoints within 1 cm of the start: the robot stood still and so did \
         the plan): {}. The row means are over different windows there; the paired \
         differences use the windows both rows score.\n",
        parts.join(", ")
    )
}

#[cfg(test)]
mod tests {
    use super::super::{RowKind, WindowFigures};
    use super::*;
    use wmnav_planner::metrics::TrajectoryErrors;

    fn row(name: &str, aoes: &[Option<f64>]) -> ModelOffline {
        let windows = aoes
            .iter()
            .enumerate()
            .map(|(i, &aoe)| {
                let errors = TrajectoryErrors {
                    aoe,
                    maoe: aoe,
                    ade: 0.1,
                    made: 0.1,
                };
                WindowFigures::bare(&format!("w{i}"), errors)
            })
            .collect();
        let id = (name.into(), name.into(), "-".into(), "-".into());
        ModelOffline::from_windows(id, (RowKind::Model, false), windows, 0)
    }

    #[test]
    fn names_each_row_with_windows_left_out_and_nothing_when_none_are() {
        let scored = row("straight", &[Some(10.0), Some(90.0), Some(20.0)]);
        let still = row("arc", &[Some(10.0), None, None]);
        assert_eq!(unscored(&still), 2);
        assert_eq!(unscored_line(std::slice::from_ref(&scored)), "");
        let line = unscored_line(&[scored, still]);
        assert!(line.contains("arc 2"), "{line}");
        assert!(!line.contains("straight"), "{line}");
    }
}
