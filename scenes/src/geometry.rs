//! Planar obstacle shapes derived from a scene, with the distance and overlap
//! tests that validation, occupancy grids and generators share.

use crate::scene::Scene;

/// A 2D shape on the floor plan.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Shape {
    /// An oriented rectangle.
    Obb {
        /// Centre.
        center: [f64; 2],
        /// Half extents along the rectangle's own axes.
        half: [f64; 2],
        /// Rotation, radians.
        yaw: f64,
    },
    /// A disc.
    Circle {
        /// Centre.
        center: [f64; 2],
        /// Radius.
        radius: f64,
    },
}

/// Which scene element an obstacle came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ObstacleSource {
    /// `walls[i]`.
    Wall(usize),
    /// `boxes[i]`.
    Box(usize),
    /// `cylinders[i]`.
    Cylinder(usize),
}

impl std::fmt::Display for ObstacleSource {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ObstacleSource::Wall(i) => write!(f, "walls[{i}]"),
            ObstacleSource::Box(i) => write!(f, "boxes[{i}]"),
            ObstacleSource::Cylinder(i) => write!(f, "cylinders[{i}]"),
        }
    }
}

/// One colliding element of a scene as a planar shape.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Obstacle {
    /// Its footprint on the floor.
    pub shape: Shape,
    /// The element it came from.
    pub source: ObstacleSource,
}

/// Every colliding element of a scene. Walls become rectangles whose ends are
/// extended by half the thickness so that corners close.
pub fn obstacles(scene: &Scene) -> Vec<Obstacle> {
    let mut out = Vec::with_capacity(scene.obstacle_count());
    for (i, w) in scene.walls.iter().enumerate() {
        let d = [w.to[0] - w.from[0], w.to[1] - w.from[1]];
        let len = d[0].hypot(d[1]);
        out.push(Obstacle {
            shape: Shape::Obb {
                center: [(w.from[0] + w.to[0]) / 2.0, (w.from[1] + w.to[1]) / 2.0],
                half: [len / 2.0 + w.thickness / 2.0, w.thickness / 2.0],
                yaw: d[1].atan2(d[0]),
            },
            source: ObstacleSource::Wall(i),
        });
    }
    for (i, b) in scene.boxes.iter().enumerate() {
        out.push(Obstacle {
            shape: Shape::Obb {
                center: b.center,
                half: [b.size[0] / 2.0, b.size[1] / 2.0],
                yaw: b.yaw_deg.to_radians(),
            },
            source: ObstacleSource::Box(i),
        });
    }
    for (i, c) in scene.cylinders.iter().enumerate() {
        out.push(Obstacle {
            shape: Shape::Circle {
                center: c.center,
                radius: c.radius,
            },
            source: ObstacleSource::Cylinder(i),
        });
    }
    out
}

impl Shape {
    /// Signed distance from a point to the shape (negative inside).
    pub fn signed_distance(&self, p: [f64; 2]) -> f64 {
        match *self {
            Shape::Circle { center, radius } => (p[0] - center[0]).hypot(p[1] - center[1]) - radius,
            Shape::Obb { center, half, yaw } => {
                let l = to_local(p, center, yaw);
                let dx = l[0].abs() - half[0];
                let dy = l[1].abs() - half[1];
                let outside = dx.max(0.0).hypot(dy.max(0.0));
                outside + dx.max(dy).min(0.0)
            }
        }
    }

    /// Axis-aligned bounding box `(min, max)`.
    pub fn aabb(&self) -> ([f64; 2], [f64; 2]) {
        match *self {
            Shape::Circle { center, radius } => (
                [center[0] - radius, center[1] - radius],
                [center[0] + radius, center[1] + radius],
            ),
            Shape::Obb { center, half, yaw } => {
                let (s, c) = yaw.sin_cos();
                let ex = (half[0] * c).abs() + (half[1] * s).abs();
                let ey = (half[0] * s).abs() + (half[1] * c).abs();
                (
                    [center[0] - ex, center[1] - ey],
                    [center[0] + ex, center[1] + ey],
                )
            }
        }
    }

    /// Whether two shapes overlap (touching counts), by the separating-axis test.
    pub fn intersects(&self, other: &Shape) -> bool {
        match (*self, *other) {
            (
                Shape::Circle {
                    center: a,
                    radius: ra,
                },
                Shape::Circle {
                    center: b,
                    radius: rb,
                },
            ) => (a[0] - b[0]).hypot(a[1] - b[1]) <= ra + rb,
            (obb @ Shape::Obb { .. }, Shape::Circle { center, radius })
            | (Shape::Circle { center, radius }, obb @ Shape::Obb { .. }) => {
                obb.signed_distance(center) <= radius
            }
            (
                Shape::Obb {
                    center: ca,
                    half: ha,
                    yaw: ya,
                },
                Shape::Obb {
                    center: cb,
                    half: hb,
                    yaw: yb,
                },
            ) => {
                let axes = [
                    ya,
                    ya + std::f64::consts::FRAC_PI_2,
                    yb,
                    yb + std::f64::consts::FRAC_PI_2,
                ];
                let d = [cb[0] - ca[0], cb[1] - ca[1]];
                axes.iter().all(|&ang| {
                    let axis = [ang.cos(), ang.sin()];
                    let proj = |half: [f64; 2], yaw: f64| {
                        let ux = [yaw.cos(), yaw.sin()];
                        let uy = [-yaw.sin(), yaw.cos()];
                        half[0] * dot(ux, axis).abs() + half[1] * dot(uy, axis).abs()
                    };
                    dot(d, axis).abs() <= proj(ha, ya) + proj(hb, yb)
                })
            }
        }
    }

    /// Whether every point of the shape lies inside the rectangle `min..max`.
    pub fn inside_rect(&self, min: [f64; 2], max: [f64; 2]) -> bool {
        let (lo, hi) = self.aabb();
        lo[0] >= min[0] && lo[1] >= min[1] && hi[0] <= max[0] && hi[1] <= max[1]
    }
}

fn dot(a: [f64; 2], b: [f64; 2]) -> f64 {
    a[0] * b[0] + a[1] * b[1]
}

fn to_local(p: [f64; 2], center: [f64; 2], yaw: f64) -> [f64; 2] {
    let (s, c) = yaw.sin_cos();
    let d = [p[0] - center[0], p[1] - center[1]];
    [c * d[0] + s * d[1], -s * d[0] + c * d[1]]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn obb_signed_distance() {
        let s = Shape::Obb {
            center: [1.0, 1.0],
            half: [1.0, 0.5],
            yaw: 0.0,
        };
        assert!((s.signed_distance([1.0, 1.0]) + 0.5).abs() < 1e-12);
        assert!((s.signed_distance([3.0, 1.0]) - 1.0).abs() < 1e-12);
        assert!((s.signed_distance([3.0, 2.5]) - 2f64.sqrt()).abs() < 1e-12);
        let r = Shape::Obb {
            center: [0.0, 0.0],
            half: [1.0, 0.5],
            yaw: std::f64::consts::FRAC_PI_2,
        };
        assert!((r.signed_distance([0.0, 2.0]) - 1.0).abs() < 1e-12);
    }

    #[test]
    fn separating_axis() {
        let a = Shape::Obb {
            center: [0.0, 0.0],
            half: [1.0, 1.0],
            yaw: 0.0,
        };
        let b = Shape::Obb {
            center: [2.5, 0.0],
            half: [1.0, 1.0],
            yaw: 0.0,
        };
        assert!(!a.intersects(&b));
        // Rotated 45 deg its corner reaches 1.41 from its centre: now they touch.
        let c = Shape::Obb {
            center: [2.3, 0.0],
            half: [1.0, 1.0],
            yaw: std::f64::consts::FRAC_PI_4,
        };
        assert!(a.intersects(&c));
        let circle = Shape::Circle {
            center: [1.6, 1.6],
            radius: 0.5,
        };
        assert!(!a.intersects(&circle));
        let circle = Shape::Circle {
            center: [1.3, 1.3],
            radius: 0.5,
        };
        assert!(a.intersects(&circle));
    }
}
