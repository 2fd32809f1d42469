//! The robot's rectangular footprint, used to check poses against obstacles.

use serde::{Deserialize, Serialize};

use crate::geometry::Shape;

/// The robot body seen from above: a rectangle centred on the body origin.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Footprint {
    /// Extent along the body's forward axis (m). Husky A200: 0.99 m (DESIGN.md "Robot and camera").
    pub length: f64,
    /// Extent along the body's left axis (m). Husky A200: 0.67 m.
    pub width: f64,
}

impl Footprint {
    /// The Clearpath Husky A200 used in the paper's deployment (appendix C).
    pub const HUSKY: Footprint = Footprint {
        length: 0.99,
        width: 0.67,
    };

    /// The footprint at a pose (x, y, yaw in radians), grown by `margin` on every side.
    pub fn at(&self, x: f64, y: f64, yaw: f64, margin: f64) -> Shape {
        Shape::Obb {
            center: [x, y],
            half: [self.length / 2.0 + margin, self.width / 2.0 + margin],
            yaw,
        }
    }

    /// Radius of the circle that holds the footprint whatever its heading.
    pub fn circumscribed_radius(&self) -> f64 {
        (self.length / 2.0).hypot(self.width / 2.0)
    }
}

impl Default for Footprint {
    fn default() -> Self {
        Footprint::HUSKY
    }
}
