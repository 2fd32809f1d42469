//! The per-scene success-rate chart: bars with 95 % Wilson intervals, as SVG.

use std::fmt::Write as _;

use super::Report;

/// The chart as an SVG document.
pub fn success_chart_svg(report: &Report) -> String {
    let rows = &report.per_scene;
    let (left, top, bar_h, gap, width) = (150.0, 40.0, 22.0, 10.0, 420.0);
    let height = top + rows.len() as f64 * (bar_h + gap) + 40.0;
    let total = left + width + 40.0;
    let mut s = String::new();
    let _ = writeln!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{total}" height="{height}" font-family="sans-serif" font-size="13">"#
    );
    let _ = writeln!(s, r#"<rect width="100%" height="100%" fill="white"/>"#);
    let _ = writeln!(
        s,
        r#"<text x="{left}" y="22" font-size="15">Success rate per scene, suite {} ({})</text>"#,
        esc(&report.suite),
        esc(&report.agent)
    );
    for k in 0..=4 {
        let x = left + width * k as f64 / 4.0;
        let _ = writeln!(
            s,
            r##"<line x1="{x}" y1="{top}" x2="{x}" y2="{}" stroke="#ddd"/>"##,
            height - 30.0
        );
        let _ = writeln!(
            s,
            r#"<text x="{x}" y="{}" text-anchor="middle">{}%</text>"#,
            height - 14.0,
            25 * k
        );
    }
    for (i, r) in rows.iter().enumerate() {
        let y = top + i as f64 * (bar_h + gap);
        let a = &r.aggregate;
        let _ = writeln!(
            s,
            r#"<text x="{}" y="{}" text-anchor="end">{}</text>"#,
            left - 8.0,
            y + bar_h * 0.7,
            esc(&r.scene)
        );
        let _ = writeln!(
            s,
            r##"<rect x="{left}" y="{y}" width="{:.1}" height="{bar_h}" fill="#4c8bd6"/>"##,
            width * a.success_rate
        );
        let (lo, hi) = (
            left + width * a.success_ci_low,
            left + width * a.success_ci_high,
        );
        let mid = y + bar_h / 2.0;
        let _ = writeln!(
            s,
            r#"<line x1="{lo:.1}" y1="{mid}" x2="{hi:.1}" y2="{mid}" stroke="black" stroke-width="2"/>"#
        );
        for x in [lo, hi] {
            let _ = writeln!(
                s,
                r#"<line x1="{x:.1}" y1="{}" x2="{x:.1}" y2="{}" stroke="black" stroke-width="2"/>"#,
                y + 4.0,
                y + bar_h - 4.0
            );
        }
        let _ = writeln!(
            s,
            r#"<text x="{}" y="{}">{}/{}</text>"#,
            left + width + 6.0,
            y + bar_h * 0.7,
            a.successes,
            a.episodes
        );
    }
    s.push_str("</svg>\n");
    s
}

fn esc(t: &str) -> String {
    t.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}
