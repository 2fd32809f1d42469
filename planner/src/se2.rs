//! Body-frame SE(2) actions (paper section 3.1): one action is the
//! displacement over one planner step as `(dx, dy, sin dtheta, cos dtheta)`;
//! dead-reckoning a plan gives waypoints relative to the current pose.

use serde::{Deserialize, Serialize};

/// One step's body-frame displacement: forward `dx`, left `dy` (m), and the
/// heading change as its sine and cosine.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Action {
    /// Forward displacement, m.
    pub dx: f64,
    /// Leftward displacement, m.
    pub dy: f64,
    /// sin of the heading change.
    pub sin_dtheta: f64,
    /// cos of the heading change.
    pub cos_dtheta: f64,
}

impl Action {
    /// From a displacement and a heading change in radians.
    pub fn new(dx: f64, dy: f64, dtheta: f64) -> Self {
        Action {
            dx,
            dy,
            sin_dtheta: dtheta.sin(),
            cos_dtheta: dtheta.cos(),
        }
    }

    /// Standing still.
    pub const IDLE: Action = Action {
        dx: 0.0,
        dy: 0.0,
        sin_dtheta: 0.0,
        cos_dtheta: 1.0,
    };

    /// The heading change in radians, in (-pi, pi].
    pub fn dtheta(&self) -> f64 {
        self.sin_dtheta.atan2(self.cos_dtheta)
    }

    /// As the 4-vector the world model reads.
    pub fn to_array(&self) -> [f64; 4] {
        [self.dx, self.dy, self.sin_dtheta, self.cos_dtheta]
    }

    /// From the 4-vector; the angle part is renormalised.
    pub fn from_array(a: [f64; 4]) -> Self {
        Action::new(a[0], a[1], a[2].atan2(a[3]))
    }

    /// The action of a unicycle holding forward speed `v` and yaw rate `omega` for `dt` seconds.
    pub fn from_unicycle(v: f64, omega: f64, dt: f64) -> Self {
        let th = omega * dt;
        if th.abs() < 1e-9 {
            return Action::new(v * dt, 0.0, 0.0);
        }
        let r = v / omega;
        Action::new(r * th.sin(), r * (1.0 - th.cos()), th)
    }

    /// The same motion scaled by `k` along its arc (used by the guarded executor's fallbacks).
    pub fn scaled(&self, k: f64) -> Self {
        let (v, omega) = self.to_unicycle(1.0);
        Action::from_unicycle(v * k, omega * k, 1.0)
    }

    /// The constant (v, omega) over `dt` whose arc ends at this action's
    /// position: the arc through `(dx, dy)` tangent to the current heading.
    /// Pure rotations (|(dx, dy)| < 1 cm) turn in place by `dtheta`.
    pub fn to_unicycle(&self, dt: f64) -> (f64, f64) {
        let d2 = self.dx * self.dx + self.dy * self.dy;
        if d2 < 1e-4 {
            return (0.0, self.dtheta() / dt);
        }
        if self.dy.abs() < 1e-9 {
            return (self.dx / dt, 0.0);
        }
        if self.dx < 0.0 {
            // Reversing along an arc mirrors driving forward: (v, w) -> (-v, -w) maps dx -> -dx.
            let mirrored = Action {
                dx: -self.dx,
                ..*self
            };
            let (v, w) = mirrored.to_unicycle(dt);
            return (-v, -w);
        }
        // Turning angle of the arc through the point, tangent at the origin.
        let arc = 2.0 * self.dy.atan2(self.dx);
        let curvature = 2.0 * self.dy / d2;
        let length = arc / curvature;
        (length / dt, arc / dt)
    }
}

/// A pose relative to the pose a plan starts from.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Waypoint {
    /// Forward, m.
    pub x: f64,
    /// Left, m.
    pub y: f64,
    /// Heading, radians.
    pub theta: f64,
}

/// Dead-reckons a plan: waypoint `t` is the pose after actions `0..=t`.
pub fn dead_reckon(actions: &[Action]) -> Vec<Waypoint> {
    let mut p = Waypoint {
        x: 0.0,
        y: 0.0,
        theta: 0.0,
    };
    actions
        .iter()
        .map(|a| {
            let (s, c) = p.theta.sin_cos();
            p = Waypoint {
                x: p.x + c * a.dx - s * a.dy,
                y: p.y + s * a.dx + c * a.dy,
                theta: p.theta + a.dtheta(),
            };
            p
        })
        .collect()
}

/// The body-frame action that moves pose `from` to pose `to` (world x, y, yaw).
pub fn relative_action(from: [f64; 3], to: [f64; 3]) -> Action {
    let (s, c) = from[2].sin_cos();
    let (dx, dy) = (to[0] - from[0], to[1] - from[1]);
    Action::new(c * dx + s * dy, -s * dx + c * dy, to[2] - from[2])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unicycle_round_trip() {
        for &(v, w) in &[(1.0, 0.0), (0.8, 0.9), (0.5, -1.4), (0.0, 1.0), (-0.3, 0.2)] {
            let a = Action::from_unicycle(v, w, 0.5);
            let (v2, w2) = a.to_unicycle(0.5);
            assert!(
                (v - v2).abs() < 1e-9 && (w - w2).abs() < 1e-9,
                "{v},{w} -> {v2},{w2}"
            );
        }
    }

    #[test]
    fn dead_reckoning_composes() {
        // Four quarter turns of a circle of radius 1 return to the start.
        let q = Action::from_unicycle(
            std::f64::consts::FRAC_PI_2,
            std::f64::consts::FRAC_PI_2,
            1.0,
        );
        let w = dead_reckon(&[q; 4]);
        assert!((w[0].x - 1.0).abs() < 1e-9 && (w[0].y - 1.0).abs() < 1e-9);
        assert!(w[3].x.abs() < 1e-9 && w[3].y.abs() < 1e-9);
        let r = relative_action(
            [1.0, 2.0, 0.5],
            [1.0 + 0.5f64.cos(), 2.0 + 0.5f64.sin(), 0.7],
        );
        assert!((r.dx - 1.0).abs() < 1e-9 && r.dy.abs() < 1e-9 && (r.dtheta() - 0.2).abs() < 1e-9);
    }
}
