//! Top-down maps for reports: the rendered orthographic image plus drawing of
//! trajectories, start and goal markers and collision marks in world units.

use crate::image::RgbImage;

/// Marker colours used across reports.
pub mod colours {
    /// Start pose.
    pub const START: [u8; 3] = [30, 200, 60];
    /// Goal pose.
    pub const GOAL: [u8; 3] = [230, 40, 40];
    /// Driven trajectory.
    pub const TRAJECTORY: [u8; 3] = [20, 120, 255];
    /// Shortest path.
    pub const PATH: [u8; 3] = [255, 255, 255];
    /// Collisions.
    pub const COLLISION: [u8; 3] = [255, 200, 0];
}

/// A top-down map image and the rectangle of the world it shows.
#[derive(Clone, Debug)]
pub struct TopDownMap {
    /// The picture; north (+y) up.
    pub image: RgbImage,
    min: [f64; 2],
    max: [f64; 2],
}

impl TopDownMap {
    /// Wraps an image showing `min..max`.
    pub fn new(image: RgbImage, min: [f64; 2], max: [f64; 2]) -> Self {
        TopDownMap { image, min, max }
    }

    /// Pixels per metre.
    pub fn scale(&self) -> f64 {
        self.image.width as f64 / (self.max[0] - self.min[0])
    }

    /// Pixel coordinates (x right, y down) of a world point.
    pub fn to_pixel(&self, p: [f64; 2]) -> [f64; 2] {
        let s = self.scale();
        [(p[0] - self.min[0]) * s, (self.max[1] - p[1]) * s]
    }

    /// A filled disc of `radius_px` at a world point.
    pub fn disc(&mut self, p: [f64; 2], radius_px: f64, c: [u8; 3]) {
        let q = self.to_pixel(p);
        let r = radius_px.ceil() as i64;
        for dy in -r..=r {
            for dx in -r..=r {
                if ((dx * dx + dy * dy) as f64) <= radius_px * radius_px {
                    self.image
                        .put(q[0].round() as i64 + dx, q[1].round() as i64 + dy, c);
                }
            }
        }
    }

    /// A line between world points, `width_px` thick.
    pub fn line(&mut self, a: [f64; 2], b: [f64; 2], width_px: f64, c: [u8; 3]) {
        let (pa, pb) = (self.to_pixel(a), self.to_pixel(b));
        let len = (pb[0] - pa[0]).hypot(pb[1] - pa[1]);
        let n = (len * 2.0).ceil().max(1.0) as usize;
        let r = (width_px / 2.0).max(0.5);
        let s = self.scale();
        for i in 0..=n {
            let t = i as f64 / n as f64;
            let q = [pa[0] + t * (pb[0] - pa[0]), pa[1] + t * (pb[1] - pa[1])];
            let w = [self.min[0] + q[0] / s, self.max[1] - q[1] / s];
            self.disc(w, r, c);
        }
    }

    /// A polyline through world points.
    pub fn polyline(&mut self, points: &[[f64; 2]], width_px: f64, c: [u8; 3]) {
        for w in points.windows(2) {
            self.line(w[0], w[1], width_px, c);
        }
    }

    /// A pose marker: a disc with a heading tick, outlined in black.
    pub fn pose(&mut self, p: [f64; 2], yaw: f64, c: [u8; 3]) {
        let s = self.scale();
        let r = (0.3 * s).max(4.0);
        let tip = [
            p[0] + yaw.cos() * 2.2 * r / s,
            p[1] + yaw.sin() * 2.2 * r / s,
        ];
        self.line(p, tip, (r / 2.0).max(2.0) + 2.0, [0, 0, 0]);
        self.line(p, tip, (r / 2.0).max(2.0), c);
        self.disc(p, r + 1.5, [0, 0, 0]);
        self.disc(p, r, c);
    }

    /// An X mark, e.g. where a collision happened.
    pub fn cross(&mut self, p: [f64; 2], c: [u8; 3]) {
        let d = 6.0 / self.scale();
        for (a, b) in [([-d, -d], [d, d]), ([-d, d], [d, -d])] {
            self.line(
                [p[0] + a[0], p[1] + a[1]],
                [p[0] + b[0], p[1] + b[1]],
                4.0,
                [0, 0, 0],
            );
            self.line(
                [p[0] + a[0], p[1] + a[1]],
                [p[0] + b[0], p[1] + b[1]],
                2.0,
                c,
            );
        }
    }
}
