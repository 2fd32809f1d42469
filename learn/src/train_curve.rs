//! The training curve of `wmnav train` runs, read from their `log.jsonl`:
//! the fixed-window validation diagnostics against steps and minutes, as a
//! markdown table and an SVG picture (`wmnav train-curve`; docs/training.md
//! "Reading a run's curve"), so a user can see where a run flattens and
//! pick a shorter schedule knowingly, or lay two recipes side by side.

use std::fmt::Write as _;
use std::path::Path;

use wmnav_planner::wm::diagnostics::Diagnostics;

use crate::input_error::InputError;
use crate::train::LogLine;

/// One validation point of a run.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CurvePoint {
    /// Step.
    pub step: usize,
    /// Phase.
    pub phase: usize,
    /// Training horizon of the step.
    pub k: usize,
    /// Learning rate of the step.
    pub lr: f64,
    /// Minutes of training up to the step, summed over every invocation
    /// of the run (each `--resume` restarts the log's clock).
    pub minutes: f64,
    /// The diagnostics on the run's fixed validation windows.
    pub diagnostics: Diagnostics,
}

/// A run's validation points, in step order.
#[derive(Clone, Debug, PartialEq)]
pub struct Curve {
    /// The run's name (its folder).
    pub name: String,
    /// The steps its log holds.
    pub steps: usize,
    /// Minutes of training over the whole log.
    pub minutes: f64,
    /// Its validation points.
    pub points: Vec<CurvePoint>,
}

/// Reads `run/log.jsonl`. A line cut off at the end (a run killed while
/// writing it) is skipped; any other line that is not a log line is an
/// [`InputError`] naming the file and the line.
pub fn read_curve(run: &Path) -> anyhow::Result<Curve> {
    let path = run.join("log.jsonl");
    let text = std::fs::read_to_string(&path).map_err(|e| {
        InputError(format!(
            "{}: {e} (pass a `wmnav train` run folder)",
            path.display()
        ))
    })?;
    let name = run
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| run.display().to_string());
    let n = text.lines().count();
    let (mut offset, mut last_elapsed, mut minutes) = (0.0, 0.0, 0.0);
    let (mut steps, mut points, mut bare) = (0, Vec::new(), 0);
    for (i, l) in text.lines().enumerate() {
        let line: LogLine = match serde_json::from_str(l) {
            Ok(v) => v,
            Err(_) if i + 1 == n && !text.ends_with('\n') => break,
            Err(e) => {
                return Err(InputError(format!(
                    "{}:{}: not a `wmnav train` log line ({e})",
                    path.display(),
                    i + 1
                ))
                .into())
            }
        };
        if line.elapsed_s < last_elapsed {
            // A new invocation (--resume): its clock starts again.
            offset += last_elapsed;
        }
        last_elapsed = line.elapsed_s;
        minutes = (offset + line.elapsed_s) / 60.0;
        steps = steps.max(line.step);
        if line.diagnostics.is_none() && line.val_loss.is_some() {
            bare += 1;
        }
        if let Some(d) = line.diagnostics {
            points.push(CurvePoint {
                step: line.step,
                phase: line.phase,
                k: line.k,
                lr: line.lr,
                minutes,
                diagnostics: d,
            });
        }
    }
    if points.is_empty() && bare > 0 {
        return Err(InputError(format!(
            "{}: {bare} validation lines without diagnostics: the log predates the fixed validation windows (2026-12), whose val_loss was drawn afresh each time and is not comparable; train the run again for a curve",
            path.display()
        ))
        .into());
    }
    if points.is_empty() {
        return Err(InputError(format!(
            "{}: no validation line (a run validates at step 1 and every --val-every steps on its val split; one without a val split has no curve)",
            path.display()
        ))
        .into());
    }
    Ok(Curve {
        name,
        steps,
        minutes,
        points,
    })
}

/// The table's row spacing when none is given: about ten rows, on a
/// multiple of the run's validation spacing (`--val-every`).
pub fn default_every(curve: &Curve) -> usize {
    fn gcd(a: usize, b: usize) -> usize {
        if b == 0 {
            a
        } else {
            gcd(b, a % b)
        }
    }
    // Step 1 and the last point (a run's end or a Ctrl-C) may be off the grid.
    let inner = &curve.points[..curve.points.len().saturating_sub(1)];
    let grid = inner
        .iter()
        .filter(|p| p.step != 1)
        .fold(0, |g, p| gcd(g, p.step))
        .max(1);
    curve.steps.div_ceil(10).max(1).div_ceil(grid) * grid
}

/// Axis ticks: a step of 1, 2 or 5 times a power of ten giving at most six
/// intervals over `[lo, hi]`, and the range widened to whole steps.
fn nice_axis(lo: f64, hi: f64) -> (f64, f64, f64) {
    let span = (hi - lo).max(1e-9);
    let mag = 10f64.powf((span / 6.0).log10().floor());
    let step = [1.0, 2.0, 5.0, 10.0]
        .iter()
        .map(|m| m * mag)
        .find(|st| span / st <= 6.0)
        .unwrap_or(10.0 * mag);
    ((lo / step).floor() * step, (hi / step).ceil() * step, step)
}

/// The curve as a markdown table: the first validation point, every point
/// on a multiple of `every` steps, and the last.
pub fn curve_table(curve: &Curve, every: usize) -> String {
    let every = every.max(1);
    let last = curve.points.len() - 1;
    let mut s = String::from(
        "| step | phase | K | lr | minutes | val loss K = 8 | below copy-last | above with shuffled | action sensitivity | change length |\n|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for (i, p) in curve.points.iter().enumerate() {
        if i != 0 && i != last && p.step % every != 0 {
            continue;
        }
        let d = &p.diagnostics;
        let _ = writeln!(
            s,
            "| {} | {} | {} | {:.2e} | {:.1} | {:.4} | {:.0} % | {:.0} % | {:.2} | {} |",
            p.step,
            p.phase,
            p.k,
            p.lr,
            p.minutes,
            d.loss,
            100.0 * d.gain_over_copy(),
            100.0 * d.shuffle_penalty(),
            d.action_sensitivity,
            d.change_ratio.map_or("-".into(), |c| format!("{c:.3}"))
        );
    }
    s
}

/// One colour per run, in order.
const COLOURS: [&str; 6] = [
    "#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b",
];

fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

/// Validation loss at K = 8 against minutes (left) and steps (right), one
/// line per run, each run's copy-last reference dashed in its colour.
pub fn curve_svg(curves: &[Curve]) -> String {
    let (pw, ph, left, top, gap) = (380.0, 260.0, 70.0, 50.0, 90.0);
    let legend = 18.0 * curves.len() as f64;
    let ys = curves.iter().flat_map(|c| {
        c.points
            .iter()
            .flat_map(|p| [p.diagnostics.loss, p.diagnostics.copy_last_loss])
    });
    let (ymin, ymax) = ys.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), y| {
        (a.min(y), b.max(y))
    });
    let (ymin, ymax, ystep) = if ymin.is_finite() && ymax > ymin {
        nice_axis(ymin, ymax)
    } else {
        (0.0, 1.0, 0.25)
    };
    let minutes = nice_axis(0.0, curves.iter().map(|c| c.minutes).fold(1e-9, f64::max));
    let steps = nice_axis(
        0.0,
        curves.iter().map(|c| c.steps as f64).fold(1.0, f64::max),
    );
    let mut s = String::new();
    let _ = writeln!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{}" height="{}" font-family="sans-serif" font-size="12">"#,
        left + 2.0 * pw + gap + 20.0,
        top + ph + 50.0 + legend
    );
    let _ = writeln!(s, r#"<rect width="100%" height="100%" fill="white"/>"#);
    let _ = writeln!(
        s,
        r#"<text x="{left}" y="18" font-size="14">Validation rollout loss at K = 8 on each run's fixed windows (dashed: copying the last frame)</text>"#
    );
    let y_of = |v: f64| top + ph - ph * (v - ymin) / (ymax - ymin);
    let ydigits = (-ystep.log10().floor()).max(0.0) as usize;
    for (panel, (label, (_, xmax, xstep))) in [("minutes of training", minutes), ("step", steps)]
        .into_iter()
        .enumerate()
    {
        let x0 = left + panel as f64 * (pw + gap);
        let _ = writeln!(
            s,
            r##"<rect x="{x0}" y="{top}" width="{pw}" height="{ph}" fill="none" stroke="#999"/>"##
        );
        let xdigits = (-xstep.log10().floor()).max(0.0) as usize;
        for i in 0..=(xmax / xstep).round() as usize {
            let v = i as f64 * xstep;
            let _ = writeln!(
                s,
                r#"<text x="{:.1}" y="{}" text-anchor="middle">{v:.xdigits$}</text>"#,
                x0 + pw * v / xmax,
                top + ph + 16.0,
            );
        }
        for i in 0..=((ymax - ymin) / ystep).round() as usize {
            let v = ymin + i as f64 * ystep;
            let _ = writeln!(
                s,
                r##"<text x="{}" y="{:.1}" text-anchor="end">{v:.ydigits$}</text><line x1="{x0}" x2="{}" y1="{y:.1}" y2="{y:.1}" stroke="#eee"/>"##,
                x0 - 4.0,
                y_of(v) + 4.0,
                x0 + pw,
                y = y_of(v)
            );
        }
        let _ = writeln!(
            s,
            r#"<text x="{}" y="{}" text-anchor="middle">{label}</text>"#,
            x0 + pw / 2.0,
            top + ph + 34.0
        );
        for (ci, c) in curves.iter().enumerate() {
            let col = COLOURS[ci % COLOURS.len()];
            let x_of = |p: &CurvePoint| {
                let x = if panel == 0 { p.minutes } else { p.step as f64 };
                x0 + pw * x / xmax
            };
            let pts: Vec<String> = c
                .points
                .iter()
                .map(|p| format!("{:.1},{:.1}", x_of(p), y_of(p.diagnostics.loss)))
                .collect();
            let _ = writeln!(
                s,
                r#"<polyline points="{}" fill="none" stroke="{col}" stroke-width="1.5"/>"#,
                pts.join(" ")
            );
            let copy = c.points[0].diagnostics.copy_last_loss;
            let _ = writeln!(
                s,
                r#"<line x1="{x0}" x2="{}" y1="{y:.1}" y2="{y:.1}" stroke="{col}" stroke-dasharray="5 4"/>"#,
                x0 + pw,
                y = y_of(copy)
            );
        }
    }
    let _ = writeln!(
        s,
        r#"<text x="14" y="{}" transform="rotate(-90 14 {})" text-anchor="middle">val loss K = 8</text>"#,
        top + ph / 2.0,
        top + ph / 2.0
    );
    for (ci, c) in curves.iter().enumerate() {
        let y = top + ph + 56.0 + 18.0 * ci as f64;
        let last = c.points.last().expect("a curve has a point");
        let _ = writeln!(
            s,
            r#"<line x1="{left}" x2="{}" y1="{y}" y2="{y}" stroke="{}" stroke-width="3"/><text x="{}" y="{}">{}: {} steps, {:.1} min, last val loss {:.4} ({:.0} % below copy-last, {:.0} % above with shuffled actions)</text>"#,
            left + 24.0,
            COLOURS[ci % COLOURS.len()],
            left + 30.0,
            y + 4.0,
            esc(&c.name),
            c.steps,
            c.minutes,
            last.diagnostics.loss,
            100.0 * last.diagnostics.gain_over_copy(),
            100.0 * last.diagnostics.shuffle_penalty()
        );
    }
    s.push_str("</svg>\n");
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn line(step: usize, elapsed: f64, val: Option<f64>) -> String {
        let d = val.map(|v| Diagnostics {
            k: 8,
            windows: 4,
            loss: v,
            copy_last_loss: 2.0,
            shuffled_loss: 1.5 * v,
            action_sensitivity: 1.0,
            change_ratio: Some(0.75),
        });
        let l = LogLine {
            step,
            phase: 0,
            loss: 1.0,
            val_loss: val,
            diagnostics: d,
            elapsed_s: elapsed,
            k: 2,
            batch: 4,
            lr: 1e-3,
            grad_norm: 1.0,
            samples_per_s: 10.0,
        };
        serde_json::to_string(&l).unwrap()
    }

    fn run_with(name: &str, body: &str) -> std::path::PathBuf {
        let d = std::env::temp_dir().join(format!("wmnav-curve-{name}-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        std::fs::write(d.join("log.jsonl"), body).unwrap();
        d
    }

    #[test]
    fn minutes_add_up_over_resumed_invocations_and_a_torn_tail_is_skipped() {
        // Two invocations: 60 s then a resume whose clock starts again.
        let body = [
            line(1, 1.0, Some(1.0)),
            line(2, 60.0, Some(0.8)),
            line(3, 30.0, Some(0.6)),
            line(4, 90.0, None),
        ]
        .join("\n")
            + "\n{\"step\":5,\"pha";
        let c = read_curve(&run_with("resume", &body)).unwrap();
        assert_eq!(c.steps, 4);
        assert_eq!(
            c.points.iter().map(|p| p.step).collect::<Vec<_>>(),
            [1, 2, 3]
        );
        assert!(
            (c.points[2].minutes - 1.5).abs() < 1e-9,
            "{:?}",
            c.points[2]
        );
        assert!((c.minutes - 2.5).abs() < 1e-9, "{}", c.minutes);
        let t = curve_table(&c, 2);
        // Header, rule, and steps 1 (first), 2 (multiple of 2), 3 (last).
        assert_eq!(t.lines().count(), 5, "{t}");
        assert!(
            t.contains("| 3 | 0 | 2 | 1.00e-3 | 1.5 | 0.6000 | 70 % | 50 % | 1.00 | 0.750 |"),
            "{t}"
        );
        let svg = curve_svg(&[c]);
        assert_eq!(svg.matches("<polyline").count(), 2, "one line per panel");
    }

    #[test]
    fn a_bad_line_inside_the_log_is_named() {
        let body = [
            line(1, 1.0, Some(1.0)),
            "not json".into(),
            line(3, 2.0, None),
        ]
        .join("\n");
        let e = read_curve(&run_with("bad", &body)).unwrap_err();
        assert!(e.is::<InputError>());
        assert!(e.to_string().contains("log.jsonl:2"), "{e}");
        let e = read_curve(&run_with("noval", &line(1, 1.0, None))).unwrap_err();
        assert!(e.to_string().contains("no validation line"), "{e}");
        // A log from before the fixed validation windows: val_loss alone.
        let mut old: LogLine = serde_json::from_str(&line(1, 1.0, Some(1.0))).unwrap();
        old.diagnostics = None;
        let e = read_curve(&run_with("old", &serde_json::to_string(&old).unwrap())).unwrap_err();
        assert!(e.is::<InputError>());
        assert!(
            e.to_string().contains("predates the fixed validation"),
            "{e}"
        );
    }

    #[test]
    fn rows_fall_on_the_validation_grid() {
        let curve = |steps: usize, at: &[usize]| {
            let body: Vec<String> = at.iter().map(|&s| line(s, s as f64, Some(1.0))).collect();
            let mut c = read_curve(&run_with(&format!("grid{steps}"), &body.join("\n"))).unwrap();
            c.steps = steps;
            c
        };
        // Validation every 100 steps, and at the end (9,006): rows every 1,000.
        assert_eq!(default_every(&curve(9006, &[1, 100, 200, 300, 9006])), 1000);
        // 708 steps: about 71, on the grid of 100.
        assert_eq!(default_every(&curve(708, &[1, 100, 200, 700, 708])), 100);
        // Validation at every step.
        assert_eq!(default_every(&curve(40, &[1, 2, 3, 4])), 4);
        assert_eq!(nice_axis(0.0, 11.0), (0.0, 12.0, 2.0));
        assert_eq!(nice_axis(1.152, 1.753).2, 0.2);
    }
}
