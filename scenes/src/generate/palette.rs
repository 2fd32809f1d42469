//! Random but distinctive materials for generated scenes.

use rand::RngExt;
use rand_chacha::ChaCha8Rng;

use crate::colour::Colour;
use crate::scene::{Material, Pattern};

/// Colour from hue, saturation, value in 0..1.
pub fn hsv(h: f64, s: f64, v: f64) -> Colour {
    let h6 = (h.rem_euclid(1.0)) * 6.0;
    let c = v * s;
    let x = c * (1.0 - (h6 % 2.0 - 1.0).abs());
    let (r, g, b) = match h6 as u32 {
        0 => (c, x, 0.0),
        1 => (x, c, 0.0),
        2 => (0.0, c, x),
        3 => (0.0, x, c),
        4 => (x, 0.0, c),
        _ => (c, 0.0, x),
    };
    let m = v - c;
    let q = |u: f64| ((u + m) * 255.0).round().clamp(0.0, 255.0) as u8;
    Colour::rgb(q(r), q(g), q(b))
}

/// The `i`-th of a family of materials with well-spread hues (golden-ratio steps).
pub fn distinct(
    rng: &mut ChaCha8Rng,
    i: usize,
    sat: (f64, f64),
    val: (f64, f64),
    patterns: &[Pattern],
) -> Material {
    let hue = (rng.random_range(0.0..1.0) * 0.1 + i as f64 * 0.618_034).rem_euclid(1.0);
    let s = rng.random_range(sat.0..sat.1);
    let v = rng.random_range(val.0..val.1);
    let pattern = patterns[rng.random_range(0..patterns.len())];
    let base = hsv(hue, s, v);
    let secondary = match pattern {
        Pattern::Bricks => hsv(hue, s * 0.3, (v * 1.2).min(1.0)),
        _ => hsv(
            hue + rng.random_range(-0.08..0.08),
            s,
            v * rng.random_range(0.55..0.8),
        ),
    };
    let scale: f64 = match pattern {
        Pattern::Bricks => rng.random_range(0.15..0.3),
        Pattern::Checker => rng.random_range(0.2..0.6),
        Pattern::Stripes => rng.random_range(0.1..0.4),
        Pattern::Noise => rng.random_range(0.1..0.5),
        Pattern::Solid => 0.5,
    };
    Material::patterned(base, secondary, pattern, super::cm(scale.max(0.05)))
}
