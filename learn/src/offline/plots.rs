//! Pictures of the offline evaluation, as SVG: per window the start and goal
//! frames beside the recorded and planned trajectories in the robot frame
//! (the paper's Figure 3), and per model the cost landscape (planning cost
//! against trajectory deviation over perturbed sequences).

use std::fmt::Write as _;

use wmnav_planner::Waypoint;

use super::paired::{labeller, PairedDifference, PairedFigure, Verdict};
use super::{ModelOffline, PlotWindow};

/// One colour per model, in order (the recorded trajectory is black).
pub const MODEL_COLOURS: [&str; 10] = [
    "#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#17becf",
    "#bcbd22", "#7f7f7f",
];

fn colour(i: usize) -> &'static str {
    MODEL_COLOURS[i % MODEL_COLOURS.len()]
}

fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

/// Standard base64 of `bytes` (for PNGs embedded as data URIs).
pub fn base64(bytes: &[u8]) -> String {
    const T: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut s = String::with_capacity(bytes.len().div_ceil(3) * 4);
    for c in bytes.chunks(3) {
        let b = [c[0], *c.get(1).unwrap_or(&0), *c.get(2).unwrap_or(&0)];
        let n = (u32::from(b[0]) << 16) | (u32::from(b[1]) << 8) | u32::from(b[2]);
        for (i, shift) in [18, 12, 6, 0].iter().enumerate() {
            if i <= c.len() {
                s.push(T[((n >> shift) & 63) as usize] as char);
            } else {
                s.push('=');
            }
        }
    }
    s
}

fn png_data_uri((w, h, rgb): &(u32, u32, Vec<u8>)) -> anyhow::Result<String> {
    let img = image::RgbImage::from_raw(*w, *h, rgb.clone())
        .ok_or_else(|| anyhow::anyhow!("frame of the wrong size"))?;
    let mut png = std::io::Cursor::new(Vec::new());
    img.write_to(&mut png, image::ImageFormat::Png)?;
    Ok(format!("data:image/png;base64,{}", base64(png.get_ref())))
}

/// Figure 3 for one window: start frame, goal frame, and the trajectories
/// (robot frame: forward is up, left is left; start at the origin).
pub fn trajectories_svg(w: &PlotWindow, names: &[String]) -> anyhow::Result<String> {
    let side: f64 = 192.0;
    let plot: f64 = 260.0;
    let legend_rows = (names.len() + 1).div_ceil(4) as f64;
    let (width, height) = (
        2.0 * side + plot + 60.0,
        (plot + 60.0).max(side + 60.0 + 18.0 * legend_rows + 20.0),
    );
    let mut s = String::new();
    let _ = writeln!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" font-family="sans-serif" font-size="12">"#
    );
    let _ = writeln!(s, r#"<rect width="100%" height="100%" fill="white"/>"#);
    let _ = writeln!(
        s,
        r#"<text x="10" y="18" font-size="14">{}</text>"#,
        esc(&w.caption)
    );
    for (i, (img, label)) in [(&w.start, "start"), (&w.goal, "goal (K steps ahead)")]
        .iter()
        .enumerate()
    {
        let x = 10.0 + i as f64 * (side + 10.0);
        let _ = writeln!(
            s,
            r#"<image x="{x}" y="30" width="{side}" height="{side}" href="{}" style="image-rendering:pixelated"/>"#,
            png_data_uri(img)?
        );
        let _ = writeln!(
            s,
            r#"<text x="{x}" y="{}">{label}</text>"#,
            30.0 + side + 16.0
        );
    }
    // Scale: fit every trajectory with a margin, at least +-1 m.
    let mut extent: f64 = 1.0;
    for p in w.plans.iter().chain(std::iter::once(&w.truth)) {
        for q in p {
            extent = extent.max(q.x.abs()).max(q.y.abs());
        }
    }
    let extent = extent * 1.15;
    let (ox, oy) = (2.0 * side + 40.0, 30.0);
    let to_px = |q: &Waypoint| -> (f64, f64) {
        // Robot x (forward) up, robot y (left) to the left.
        (
            ox + plot / 2.0 - q.y / extent * plot / 2.0,
            oy + plot / 2.0 - q.x / extent * plot / 2.0,
        )
    };
    let _ = writeln!(
        s,
        r##"<rect x="{ox}" y="{oy}" width="{plot}" height="{plot}" fill="none" stroke="#999"/>"##
    );
    let origin = Waypoint {
        x: 0.0,
        y: 0.0,
        theta: 0.0,
    };
    let (cx, cy) = to_px(&origin);
    let _ = writeln!(
        s,
        r##"<line x1="{ox}" y1="{cy}" x2="{}" y2="{cy}" stroke="#eee"/><line x1="{cx}" y1="{oy}" x2="{cx}" y2="{}" stroke="#eee"/>"##,
        ox + plot,
        oy + plot
    );
    let mut poly = |pts: &[Waypoint], col: &str, width: f64| {
        let mut d = format!("{cx:.1},{cy:.1}");
        for q in pts {
            let (x, y) = to_px(q);
            let _ = write!(d, " {x:.1},{y:.1}");
        }
        let _ = writeln!(
            s,
            r#"<polyline points="{d}" fill="none" stroke="{col}" stroke-width="{width}"/>"#
        );
        for q in pts {
            let (x, y) = to_px(q);
            let _ = writeln!(
                s,
                r#"<circle cx="{x:.1}" cy="{y:.1}" r="2.5" fill="{col}"/>"#
            );
        }
    };
    poly(&w.truth, "black", 3.0);
    for (i, p) in w.plans.iter().enumerate() {
        poly(p, colour(i), 2.0);
    }
    let _ = writeln!(s, r#"<circle cx="{cx}" cy="{cy}" r="4" fill="black"/>"#);
    let _ = writeln!(
        s,
        r#"<text x="{ox}" y="{}">robot frame, forward up, +-{extent:.1} m</text>"#,
        oy + plot + 16.0
    );
    // Legend under the frames: the recorded path, then one entry per model, four to a row.
    let (lx, mut ly) = (10.0, 30.0 + side + 40.0);
    let _ = writeln!(
        s,
        r#"<line x1="{lx}" y1="{ly}" x2="{}" y2="{ly}" stroke="black" stroke-width="3"/><text x="{}" y="{}">recorded</text>"#,
        lx + 20.0,
        lx + 26.0,
        ly + 4.0
    );
    for (i, n) in names.iter().enumerate() {
        let slot = i + 1;
        if slot % 4 == 0 {
            ly += 18.0;
        }
        let x = lx + (slot % 4) as f64 * 96.0;
        let _ = writeln!(
            s,
            r#"<line x1="{x}" y1="{ly}" x2="{}" y2="{ly}" stroke="{}" stroke-width="2"/><text x="{}" y="{}">{}</text>"#,
            x + 20.0,
            colour(i),
            x + 26.0,
            ly + 4.0,
            esc(n)
        );
    }
    s.push_str("</svg>\n");
    Ok(s)
}

/// Cost against deviation for one model's perturbed sequences.
pub fn landscape_svg(name: &str, points: &[(f64, f64)], rho: f64) -> String {
    let (left, top, w, h) = (70.0, 40.0, 400.0, 260.0);
    let xmax = points.iter().map(|p| p.0).fold(1e-6, f64::max);
    let (cmin, cmax) = points
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
            (a.min(p.1), b.max(p.1))
        });
    let (cmin, cmax) = if cmin.is_finite() && cmax > cmin {
        (cmin, cmax)
    } else {
        (0.0, 1.0)
    };
    let mut s = String::new();
    let _ = writeln!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{}" height="{}" font-family="sans-serif" font-size="12">"#,
        left + w + 20.0,
        top + h + 50.0
    );
    let _ = writeln!(s, r#"<rect width="100%" height="100%" fill="white"/>"#);
    let _ = writeln!(
        s,
        r#"<text x="{left}" y="16" font-size="14">Cost landscape of {}</text><text x="{left}" y="32">mean Spearman(deviation, cost) per window = {rho:.3}</text>"#,
        esc(name)
    );
    let _ = writeln!(
        s,
        r##"<rect x="{left}" y="{top}" width="{w}" height="{h}" fill="none" stroke="#999"/>"##
    );
    for k in 0..=4 {
        let f = k as f64 / 4.0;
        let x = left + w * f;
        let y = top + h - h * f;
        let _ = writeln!(
            s,
            r#"<text x="{x}" y="{}" text-anchor="middle">{:.2}</text><text x="{}" y="{}" text-anchor="end">{:.3}</text>"#,
            top + h + 16.0,
            xmax * f,
            left - 4.0,
            y + 4.0,
            cmin + (cmax - cmin) * f
        );
    }
    let _ = writeln!(
        s,
        r#"<text x="{}" y="{}" text-anchor="middle">trajectory deviation from the recorded sequence</text>"#,
        left + w / 2.0,
        top + h + 36.0
    );
    let _ = writeln!(
        s,
        r#"<text x="14" y="{}" transform="rotate(-90 14 {})" text-anchor="middle">cost minus the recorded sequence's cost</text>"#,
        top + h / 2.0,
        top + h / 2.0
    );
    for &(d, c) in points {
        let x = left + w * d / xmax;
        let y = top + h - h * (c - cmin) / (cmax - cmin);
        let _ = writeln!(
            s,
            r##"<circle cx="{x:.1}" cy="{y:.1}" r="2.5" fill="#1f77b4" fill-opacity="0.6"/>"##
        );
    }
    s.push_str("</svg>\n");
    s
}

/// Which figure of a pair a panel draws.
type FigureOf = fn(&PairedDifference) -> Option<PairedFigure>;

/// The paired differences ([`super::paired`]) as a forest plot: one line
/// per pair, the AOE difference (deg) on the left and the ADE difference
/// (m) on the right, the bootstrap 95 % interval as a bar and the mean as
/// a dot, zero dashed. A bar wholly below zero (the row beats the other)
/// is green, wholly above red, across zero grey. Rows are named by
/// [`labeller`] over `rows`.
pub fn paired_svg<'a>(
    rows: impl IntoIterator<Item = &'a ModelOffline>,
    pairs: &[PairedDifference],
) -> String {
    let label = labeller(rows);
    let (names_w, panel, row_h, top) = (360.0_f64, 260.0_f64, 20.0_f64, 48.0_f64);
    let (width, height) = (
        names_w + 2.0 * panel + 50.0,
        top + row_h * pairs.len() as f64 + 30.0,
    );
    let span = |f: FigureOf| {
        let m = pairs
            .iter()
            .filter_map(f)
            .map(|p| p.interval.0.abs().max(p.interval.1.abs()).max(p.mean.abs()))
            .filter(|v| v.is_finite())
            .fold(0.0_f64, f64::max);
        if m > 0.0 {
            1.08 * m
        } else {
            1.0
        }
    };
    let panels: [(&str, FigureOf, usize); 2] = [
        ("AOE difference (deg)", |p| p.aoe, 1),
        ("ADE difference (m)", |p| p.ade, 3),
    ];
    let mut s = String::new();
    let _ = writeln!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" font-family="sans-serif" font-size="12">"#
    );
    let _ = writeln!(s, r#"<rect width="100%" height="100%" fill="white"/>"#);
    let _ = writeln!(
        s,
        r#"<text x="10" y="18" font-size="14">Paired differences: row minus the other, bootstrap 95 % (left of zero: the row is closer to the recorded path)</text>"#
    );
    for (k, (title, get, digits)) in panels.iter().enumerate() {
        let x0 = names_w + 20.0 + k as f64 * (panel + 20.0);
        let r = span(*get);
        let x = |v: f64| x0 + panel / 2.0 + v / r * panel / 2.0;
        let bottom = top + row_h * pairs.len() as f64;
        let _ = writeln!(
            s,
            r#"<text x="{:.1}" y="38" text-anchor="middle">{}</text>"#,
            x0 + panel / 2.0,
            esc(title)
        );
        let _ = writeln!(
            s,
            r##"<line x1="{0:.1}" y1="{top:.1}" x2="{0:.1}" y2="{bottom:.1}" stroke="#444" stroke-dasharray="4 3"/>"##,
            x(0.0)
        );
        for (v, anchor) in [(-r, "start"), (r, "end")] {
            let _ = writeln!(
                s,
                r##"<text x="{:.1}" y="{:.1}" text-anchor="{anchor}" fill="#666">{:+.d$}</text>"##,
                x(v),
                bottom + 16.0,
                v,
                d = digits
            );
        }
        for (i, p) in pairs.iter().enumerate() {
            let Some(f) = get(p) else { continue };
            let y = top + row_h * (i as f64 + 0.5);
            let c = match f.verdict() {
                Verdict::Below => "#2ca02c",
                Verdict::Above => "#d62728",
                Verdict::Level => "#7f7f7f",
            };
            let _ = writeln!(
                s,
                r#"<line class="ci" x1="{:.1}" y1="{y:.1}" x2="{:.1}" y2="{y:.1}" stroke="{c}" stroke-width="3"/>"#,
                x(f.interval.0),
                x(f.interval.1)
            );
            let _ = writeln!(
                s,
                r#"<circle cx="{:.1}" cy="{y:.1}" r="4" fill="{c}"/>"#,
                x(f.mean)
            );
        }
    }
    for (i, p) in pairs.iter().enumerate() {
        let y = top + row_h * (i as f64 + 0.5) + 4.0;
        let _ = writeln!(
            s,
            r#"<text x="10" y="{y:.1}">{} − {}</text>"#,
            esc(&label(&p.row)),
            esc(&label(&p.other))
        );
    }
    s.push_str("</svg>\n");
    s
}

#[cfg(test)]
mod tests {
    use super::base64;

    #[test]
    fn base64_of_known_strings() {
        assert_eq!(base64(b""), "");
        assert_eq!(base64(b"f"), "Zg==");
        assert_eq!(base64(b"fo"), "Zm8=");
        assert_eq!(base64(b"foo"), "Zm9v");
        assert_eq!(base64(b"foobar"), "Zm9vYmFy");
    }
}
