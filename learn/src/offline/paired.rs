//! Paired differences between offline rows: a model row against every
//! control and reference row and against the model rows before it, and
//! every other privileged reference against the end-point arc, over the
//! windows both rows scored.
//!
//! Two rows' intervals overlapping does not mean they are level: every
//! row is scored on the same windows, and most of a row's spread is the
//! windows' own difficulty, which a paired difference cancels. The
//! per-window difference `row - other` (negative: the row's plans are
//! closer to the recorded path) is bootstrapped over the windows with the
//! report's seed, as the rows' own intervals are. "Beats a control" in
//! issue 13's sense is then a paired interval below zero.

use std::collections::HashMap;

use serde::{Deserialize, Serialize};

use super::{bootstrap_mean_ci, row_label, ModelOffline, OfflineReport, RowKind, RESAMPLES};
use crate::input_error::InputError;

/// The mean of a per-window difference and its bootstrap 95 % interval.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct PairedFigure {
    /// Mean over the windows of `row - other`.
    pub mean: f64,
    /// Percentile-bootstrap 95 % interval of that mean.
    pub interval: (f64, f64),
    /// Windows both rows have the figure on (AOE is undefined where
    /// neither waypoint of any step has a direction).
    pub windows: usize,
}

impl PairedFigure {
    /// Where the interval lies against zero.
    pub fn verdict(&self) -> Verdict {
        match self.interval {
            (_, hi) if hi < 0.0 => Verdict::Below,
            (lo, _) if lo > 0.0 => Verdict::Above,
            _ => Verdict::Level,
        }
    }
}

/// A paired interval against zero.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Verdict {
    /// The whole interval is below zero: the row beats the other.
    Below,
    /// The interval contains zero: not resolved.
    Level,
    /// The whole interval is above zero: the other beats the row.
    Above,
}

/// One row against another.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PairedDifference {
    /// The model row (its `name`).
    pub row: String,
    /// The row it is compared with.
    pub other: String,
    /// AOE difference, degrees (None when no window has both AOEs).
    pub aoe: Option<PairedFigure>,
    /// ADE difference, m.
    pub ade: Option<PairedFigure>,
}

/// The privileged reference every other reference row is paired with:
/// the constant-speed arc to the recorded end point (offline-eval's row).
pub const ARC_ROW: &str = "end-point arc";

/// Every model row against every control and reference row and against
/// the model rows listed before it, in the report's row order; then every
/// other reference row (a perfect predictor: `cem-dynamics`, a
/// `--render-reference`) against the [`ARC_ROW`], what issue 13's pose line
/// is read against.
pub fn paired_differences(rows: &[ModelOffline], seed: u64) -> Vec<PairedDifference> {
    let mut out = Vec::new();
    for (i, row) in rows.iter().enumerate() {
        if row.kind != RowKind::Model {
            continue;
        }
        let earlier = rows[..i].iter().filter(|o| o.kind == RowKind::Model);
        let others = rows.iter().filter(|o| o.kind != RowKind::Model);
        for other in earlier.chain(others) {
            out.push(pair(row, other, seed));
        }
    }
    if let Some(arc) = rows
        .iter()
        .find(|r| r.kind == RowKind::Reference && r.name == ARC_ROW)
    {
        for r in rows
            .iter()
            .filter(|r| r.kind == RowKind::Reference && r.name != ARC_ROW)
        {
            out.push(pair(r, arc, seed));
        }
    }
    out
}

/// `row - other` over the windows both scored, matched by window label.
pub fn pair(row: &ModelOffline, other: &ModelOffline, seed: u64) -> PairedDifference {
    let theirs: HashMap<&str, _> = other
        .per_window
        .iter()
        .map(|w| (w.window.as_str(), w.errors))
        .collect();
    let (mut aoe, mut ade) = (Vec::new(), Vec::new());
    for w in &row.per_window {
        let Some(o) = theirs.get(w.window.as_str()) else {
            continue;
        };
        ade.push(w.errors.ade - o.ade);
        if let (Some(a), Some(b)) = (w.errors.aoe, o.aoe) {
            aoe.push(a - b);
        }
    }
    let figure = |d: Vec<f64>| {
        (!d.is_empty()).then(|| PairedFigure {
            mean: d.iter().sum::<f64>() / d.len() as f64,
            interval: bootstrap_mean_ci(&d, RESAMPLES, seed),
            windows: d.len(),
        })
    };
    PairedDifference {
        row: row.name.clone(),
        other: other.name.clone(),
        aoe: figure(aoe),
        ade: figure(ade),
    }
}

/// Two `offline-eval` reports' model rows, paired window by window: every
/// model row of `second` against every model row of `first` (`wmnav
/// offline-compare`), the rows named `"{label} {name}"`. Both reports must
/// score the same windows: the same data, split, horizon, seed and number
/// of windows, and every window of `second`'s rows found in `first`'s
/// (the stride, which the report does not keep, shows there); otherwise an
/// [`InputError`] names what differs.
pub fn compare_reports(
    (first, first_label): (&OfflineReport, &str),
    (second, second_label): (&OfflineReport, &str),
) -> Result<Vec<PairedDifference>, InputError> {
    let same = [
        ("data", first.data.clone(), second.data.clone()),
        ("split", first.split.clone(), second.split.clone()),
        (
            "windows",
            first.windows.to_string(),
            second.windows.to_string(),
        ),
        (
            "horizon",
            first.horizon.to_string(),
            second.horizon.to_string(),
        ),
        ("seed", first.seed.to_string(), second.seed.to_string()),
    ];
    for (field, a, b) in same {
        if a != b {
            return Err(InputError(format!(
                "{second_label} and {first_label} score different windows: {field} is {b} in {second_label} and {a} in {first_label}; \
                 run offline-eval for both with the same --data, --split, --windows, --stride and --seed"
            )));
        }
    }
    let models = |r: &OfflineReport| -> Vec<ModelOffline> {
        r.models
            .iter()
            .filter(|m| m.kind == RowKind::Model)
            .cloned()
            .collect()
    };
    let (a, b) = (models(first), models(second));
    for (r, label) in [(&a, first_label), (&b, second_label)] {
        if r.is_empty() {
            return Err(InputError(format!(
                "{label} has no model row (only controls and references); compare reports of offline-eval --model runs"
            )));
        }
    }
    let known: std::collections::HashSet<&str> =
        a[0].per_window.iter().map(|w| w.window.as_str()).collect();
    let found = b[0]
        .per_window
        .iter()
        .filter(|w| known.contains(w.window.as_str()))
        .count();
    if found < b[0].per_window.len() {
        return Err(InputError(format!(
            "{second_label} and {first_label} score different windows ({found} of {} in common); \
             run offline-eval for both with the same --data, --split, --windows, --stride and --seed",
            b[0].per_window.len()
        )));
    }
    let mut out = Vec::new();
    for row in &b {
        for other in &a {
            let mut p = pair(row, other, second.seed);
            p.row = format!("{second_label} {}", p.row);
            p.other = format!("{first_label} {}", p.other);
            out.push(p);
        }
    }
    Ok(out)
}

/// offline.md's "Paired differences" section (empty without a model row
/// that has something to be paired with).
pub fn paired_table<'a>(
    rows: impl IntoIterator<Item = &'a ModelOffline>,
    pairs: &[PairedDifference],
) -> String {
    if pairs.is_empty() {
        return String::new();
    }
    format!(
        "\n## Paired differences\n\nEach model row against the model rows above it and every \
         control and reference row, then each other privileged reference against the end-point \
         arc: {PAIRED_MEANING}\n\n{}",
        pairs_markdown(rows, pairs)
    )
}

/// What every paired table's figures mean.
pub const PAIRED_MEANING: &str = "the mean over the windows both rows scored of the row's error \
    minus the other's (negative: the row's plans are closer to the recorded path), with a bootstrap \
    95 % interval over those windows. below / above: the whole interval is below / above zero; \
    level: it holds zero (not resolved). Windows: those both rows have the AOE on.";

/// Names a pair's row by its label among `rows` (privileged rows marked),
/// or by the name itself where `rows` has no such row.
pub fn labeller<'a>(rows: impl IntoIterator<Item = &'a ModelOffline>) -> impl Fn(&str) -> String {
    let label: HashMap<String, String> = rows
        .into_iter()
        .map(|m| (m.name.clone(), row_label(m)))
        .collect();
    move |n| label.get(n).cloned().unwrap_or_else(|| n.to_string())
}

/// The table of `pairs`, rows named by [`labeller`].
pub fn pairs_markdown<'a>(
    rows: impl IntoIterator<Item = &'a ModelOffline>,
    pairs: &[PairedDifference],
) -> String {
    let name = labeller(rows);
    let cell = |f: Option<PairedFigure>, digits: usize| {
        f.map_or("-".into(), |f| {
            let word = match f.verdict() {
                Verdict::Below => "below",
                Verdict::Level => "level",
                Verdict::Above => "above",
            };
            format!(
                "{:+.d$} [{:+.d$}, {:+.d$}] {word}",
                f.mean,
                f.interval.0,
                f.interval.1,
                d = digits
            )
        })
    };
    let mut s = String::from(
        "| row | against | AOE difference (deg) | ADE difference (m) | windows |\n|---|---|---|---|---|\n",
    );
    for p in pairs {
        s += &format!(
            "| {} | {} | {} | {} | {} |\n",
            name(&p.row),
            name(&p.other),
            cell(p.aoe, 1),
            cell(p.ade, 3),
            p.aoe.map_or(0, |f| f.windows)
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::super::WindowFigures;
    use super::*;
    use wmnav_planner::metrics::TrajectoryErrors;

    fn window(label: &str, aoe: Option<f64>, ade: f64) -> WindowFigures {
        let errors = TrajectoryErrors {
            aoe,
            maoe: aoe,
            ade,
            made: ade,
        };
        WindowFigures::bare(label, errors)
    }

    fn row(name: &str, kind: RowKind, windows: Vec<WindowFigures>) -> ModelOffline {
        let id = (name.into(), name.into(), "-".into(), "-".into());
        ModelOffline::from_windows(id, (kind, false), windows, 0)
    }

    /// Each pair as (row, other), in order.
    fn pair_names(pairs: &[PairedDifference]) -> Vec<(&str, &str)> {
        pairs
            .iter()
            .map(|p| (p.row.as_str(), p.other.as_str()))
            .collect()
    }

    #[test]
    fn a_row_better_on_every_window_is_below_and_windows_match_by_label() {
        // The control lists the windows in another order: a pairing by
        // position would subtract unrelated windows (the same mean here,
        // with an interval 70 deg wide).
        let labels = ["a", "b", "c", "d", "e", "f", "g", "h"];
        let hard: Vec<f64> = (0..8).map(|i| 10.0 * i as f64).collect();
        let model = row(
            "m",
            RowKind::Model,
            labels
                .iter()
                .zip(&hard)
                .map(|(l, h)| window(l, Some(h + 1.0), 0.1 * h + 0.1))
                .collect(),
        );
        let control = row(
            "straight",
            RowKind::Control,
            labels
                .iter()
                .zip(&hard)
                .rev()
                .map(|(l, h)| window(l, Some(h + 3.0), 0.1 * h + 0.3))
                .collect(),
        );
        let p = pair(&model, &control, 0);
        let aoe = p.aoe.expect("every window has an AOE");
        assert!((aoe.mean + 2.0).abs() < 1e-9, "{aoe:?}");
        assert!((aoe.interval.0 + 2.0).abs() < 1e-9 && (aoe.interval.1 + 2.0).abs() < 1e-9);
        assert_eq!(aoe.windows, 8);
        assert_eq!(aoe.verdict(), Verdict::Below);
        let ade = p.ade.expect("ade");
        assert!((ade.mean + 0.2).abs() < 1e-9, "{ade:?}");
        assert_eq!(ade.verdict(), Verdict::Below);
        // The unpaired intervals overlap (the windows' spread is 70 deg):
        // only the pairing resolves it.
        assert!(model.intervals.aoe.1 > control.intervals.aoe.0);
        // The other way round it is above.
        assert_eq!(
            pair(&control, &model, 0).aoe.unwrap().verdict(),
            Verdict::Above
        );
    }

    #[test]
    fn a_difference_of_either_sign_is_level_and_undefined_aoe_is_left_out() {
        let model = row(
            "m",
            RowKind::Model,
            vec![
                window("a", Some(10.0), 0.5),
                window("b", Some(30.0), 0.5),
                window("c", None, 0.5),
                window("d", Some(20.0), 0.5),
                window("only-mine", Some(0.0), 0.0),
            ],
        );
        let other = row(
            "random",
            RowKind::Control,
            vec![
                window("a", Some(20.0), 0.4),
                window("b", Some(20.0), 0.6),
                window("c", Some(5.0), 0.5),
                window("d", Some(20.0), 0.5),
            ],
        );
        let p = pair(&model, &other, 3);
        let aoe = p.aoe.unwrap();
        assert_eq!(
            aoe.windows, 3,
            "c has no AOE of the model's, only-mine no partner"
        );
        assert!(aoe.mean.abs() < 1e-9);
        assert_eq!(aoe.verdict(), Verdict::Level);
        let ade = p.ade.unwrap();
        assert_eq!(ade.windows, 4);
        assert_eq!(ade.verdict(), Verdict::Level);
    }

    fn report(seed: u64, rows: Vec<ModelOffline>) -> OfflineReport {
        OfflineReport {
            machine: crate::machine::MachineInfo::detect(),
            data: "data/default".into(),
            split: "test".into(),
            windows: 2,
            horizon: 6,
            seed,
            goal_cost: Default::default(),
            control_planning: None,
            models: rows,
            notes: Vec::new(),
            paired: Vec::new(),
        }
    }

    #[test]
    fn two_reports_are_paired_row_by_row_and_other_windows_are_refused() {
        let w = |d: f64| {
            vec![
                window("a", Some(1.0 + d), 0.1 + d),
                window("b", Some(2.0 + d), 0.2 + d),
            ]
        };
        let old = report(
            0,
            vec![
                row("default", RowKind::Model, w(0.0)),
                row("straight", RowKind::Control, w(9.0)),
            ],
        );
        let new = report(
            0,
            vec![
                row("default", RowKind::Model, w(-0.5)),
                row("act", RowKind::Model, w(1.0)),
            ],
        );
        let pairs = compare_reports((&old, "old"), (&new, "new")).unwrap();
        let names = pair_names(&pairs);
        assert_eq!(
            names,
            [("new default", "old default"), ("new act", "old default")],
            "controls are not paired"
        );
        assert!((pairs[0].aoe.unwrap().mean + 0.5).abs() < 1e-9);
        assert!((pairs[1].ade.unwrap().mean - 1.0).abs() < 1e-9);
        // Another seed: refused, naming the field.
        let other_seed = report(1, vec![row("default", RowKind::Model, w(0.0))]);
        let e = compare_reports((&old, "old"), (&other_seed, "new")).unwrap_err();
        assert!(
            e.0.contains("seed is 1 in new and 0 in old") && e.0.contains("--seed"),
            "{e}"
        );
        // The same header but other windows (another stride): refused.
        let moved = report(
            0,
            vec![row(
                "default",
                RowKind::Model,
                vec![window("a", Some(1.0), 0.1), window("c", Some(1.0), 0.1)],
            )],
        );
        let e = compare_reports((&old, "old"), (&moved, "new")).unwrap_err();
        assert!(e.0.contains("1 of 2 in common"), "{e}");
        // Controls alone: nothing to compare.
        let controls = report(0, vec![row("straight", RowKind::Control, w(0.0))]);
        let e = compare_reports((&controls, "old"), (&new, "new")).unwrap_err();
        assert!(e.0.contains("old has no model row"), "{e}");
    }

    #[test]
    fn every_model_row_is_paired_with_the_models_above_it_and_every_other_row() {
        let w = || vec![window("a", Some(1.0), 0.1), window("b", Some(2.0), 0.2)];
        let perfect = vec![window("a", Some(0.5), 0.1), window("b", Some(1.0), 0.2)];
        let rows = vec![
            row("first", RowKind::Model, w()),
            row("second", RowKind::Model, w()),
            row("straight", RowKind::Control, w()),
            row(ARC_ROW, RowKind::Reference, w()),
            row("cem-dynamics", RowKind::Reference, perfect),
        ];
        let pairs = paired_differences(&rows, 0);
        let names = pair_names(&pairs);
        assert_eq!(
            names,
            [
                ("first", "straight"),
                ("first", ARC_ROW),
                ("first", "cem-dynamics"),
                ("second", "first"),
                ("second", "straight"),
                ("second", ARC_ROW),
                ("second", "cem-dynamics"),
                ("cem-dynamics", ARC_ROW),
            ],
            "the other references against the arc, not the controls"
        );
        let reference = pairs.last().unwrap().aoe.unwrap();
        assert!((reference.mean + 0.75).abs() < 1e-9, "{reference:?}");
        let md = paired_table(&rows, &pairs);
        assert!(
            md.contains("| second | first | +0.0 [+0.0, +0.0] level |"),
            "{md}"
        );
        assert!(paired_table(&rows, &[]).is_empty());
    }
}
