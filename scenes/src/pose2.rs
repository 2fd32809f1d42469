//! A planar pose in SI units (metres, radians): the one runtime pose of the
//! workspace. The simulator's state, the renderer's view and the episode's
//! true and goal poses are all this type; scene files write [`crate::Pose`]
//! (degrees, the authoring form) and the learning side stores `[x, y, yaw]`
//! arrays in its datasets.

use serde::{Deserialize, Serialize};

use crate::wrap_angle;

/// Position and heading on the floor; yaw counter-clockwise from +x, radians.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Pose2 {
    /// x in metres.
    pub x: f64,
    /// y in metres.
    pub y: f64,
    /// Heading in radians, wrapped to (-pi, pi].
    pub yaw: f64,
}

impl Pose2 {
    /// A pose; the yaw is wrapped.
    pub fn new(x: f64, y: f64, yaw: f64) -> Self {
        Pose2 {
            x,
            y,
            yaw: wrap_angle(yaw),
        }
    }
    /// A pose with the heading exactly as given, not wrapped. The renderer
    /// draws from these (it reads only the heading's sine and cosine), so a
    /// view is drawn from the very numbers it was asked for: wrapping moves
    /// an angle by an ulp or two, which can move a pixel.
    pub const fn unwrapped(x: f64, y: f64, yaw: f64) -> Self {
        Pose2 { x, y, yaw }
    }
    /// From a scene file pose (degrees); the yaw is wrapped.
    pub fn from_scene(p: &crate::Pose) -> Self {
        Pose2::new(p.x, p.y, p.yaw())
    }
    /// From a scene file pose (degrees), the heading as given
    /// ([`Pose2::unwrapped`]): the view a goal image is rendered from.
    pub fn view_of(p: &crate::Pose) -> Self {
        Pose2::unwrapped(p.x, p.y, p.yaw())
    }
    /// Distance between the positions.
    pub fn distance(&self, o: &Pose2) -> f64 {
        (self.x - o.x).hypot(self.y - o.y)
    }
    /// Absolute heading difference in radians, in [0, pi].
    pub fn heading_error(&self, o: &Pose2) -> f64 {
        wrap_angle(self.yaw - o.yaw).abs()
    }
    /// Position as an array.
    pub fn xy(&self) -> [f64; 2] {
        [self.x, self.y]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn wraps_angles() {
        assert!((wrap_angle(3.0 * PI) - PI).abs() < 1e-12);
        assert!((wrap_angle(-PI) - PI).abs() < 1e-12);
        assert!((wrap_angle(0.5) - 0.5).abs() < 1e-12);
        assert!(
            (Pose2::new(0.0, 0.0, 0.1).heading_error(&Pose2::new(0.0, 0.0, -0.1 + 2.0 * PI)) - 0.2)
                .abs()
                < 1e-12
        );
    }
}
