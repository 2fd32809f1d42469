//! Outdoor grounds: grass with paths and a plaza, buildings, trees, benches,
//! fences and signs, with varied materials.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::indoor::stray_free_cells;
use super::palette::{distinct, hsv};
use super::{cm, GenConfig};
use crate::colour::Colour;
use crate::geometry::Shape;
use crate::occupancy::OccupancyConfig;
use crate::scene::{
    Bounds, BoxObstacle, Crown, Cylinder, FloorKind, FloorRegion, Landmark, Material, Pattern,
    Scene, SceneKind, Wall,
};

const FENCE_H: f64 = 1.2;
const FENCE_T: f64 = 0.1;

/// A straight path strip: centre line and width.
struct Strip {
    a: [f64; 2],
    b: [f64; 2],
    width: f64,
}

impl Strip {
    fn shape(&self) -> Shape {
        let d = [self.b[0] - self.a[0], self.b[1] - self.a[1]];
        Shape::Obb {
            center: [(self.a[0] + self.b[0]) / 2.0, (self.a[1] + self.b[1]) / 2.0],
            half: [d[0].hypot(d[1]) / 2.0, self.width / 2.0],
            yaw: d[1].atan2(d[0]),
        }
    }
}

pub(super) fn generate(cfg: &GenConfig) -> Scene {
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed ^ 0x0d00_0000);
    let [w, h] = cfg.size;
    let mut scene = Scene::new(
        &format!("outdoor-{}", cfg.seed),
        SceneKind::Outdoor,
        Bounds {
            min: [0.0, 0.0],
            max: [w, h],
        },
    );
    scene.description = format!(
        "Generated outdoor ground (seed {}, density {}).",
        cfg.seed, cfg.density
    );
    // Every step draws from the one RNG in this order, so a seed writes the
    // same bytes as before the steps were split out.
    place_lighting(&mut rng, &mut scene);
    add_materials(&mut rng, &mut scene);
    place_perimeter_fence(&mut scene, w, h);
    let walks = place_walkways(&mut rng, &mut scene, w, h);
    let mut conn = Connectivity::new(&scene);
    let area = w * h;
    place_buildings(
        &mut rng,
        &mut scene,
        &walks,
        &mut conn,
        cfg.density * area / 150.0,
    );
    place_trees(
        &mut rng,
        &mut scene,
        &walks,
        &mut conn,
        cfg.density * area / 30.0,
    );
    place_benches(&mut rng, &mut scene, &walks, &mut conn, cfg.density);
    place_signs(&mut rng, &mut scene, &walks);
    place_fences(
        &mut rng,
        &mut scene,
        &walks,
        &mut conn,
        cfg.density * area / 300.0,
    );
    scene
}

/// The sun's direction and the sky's colour.
fn place_lighting(rng: &mut ChaCha8Rng, scene: &mut Scene) {
    let sun_az: f64 = rng.random_range(0.0..std::f64::consts::TAU);
    scene.lighting.sun_direction = [cm(sun_az.cos() * 0.6), cm(sun_az.sin() * 0.6), 0.8];
    scene.lighting.sky_zenith = hsv(
        rng.random_range(0.55..0.62),
        rng.random_range(0.4..0.65),
        0.8,
    );
}

/// Grass, paths, plaza, fence, bark, benches, three leaf greens and five
/// building materials.
fn add_materials(rng: &mut ChaCha8Rng, scene: &mut Scene) {
    scene.materials.insert(
        "floor".into(),
        Material::patterned(
            Colour::rgb(0x5d, 0x8a, 0x3c),
            Colour::rgb(0x46, 0x6e, 0x2c),
            Pattern::Noise,
            0.35,
        ),
    );
    scene.materials.insert(
        "path".into(),
        Material::patterned(
            Colour::rgb(0xb5, 0xa8, 0x8e),
            Colour::rgb(0x96, 0x8a, 0x72),
            Pattern::Noise,
            0.15,
        ),
    );
    scene.materials.insert(
        "plaza".into(),
        Material::patterned(
            Colour::rgb(0xa8, 0xa8, 0xa4),
            Colour::rgb(0x88, 0x88, 0x86),
            Pattern::Checker,
            0.6,
        ),
    );
    scene.materials.insert(
        "fence".into(),
        Material::patterned(
            Colour::rgb(0x8c, 0x6a, 0x45),
            Colour::rgb(0x5e, 0x45, 0x2a),
            Pattern::Stripes,
            0.12,
        ),
    );
    scene.materials.insert(
        "bark".into(),
        Material::patterned(
            Colour::rgb(0x5a, 0x3f, 0x2a),
            Colour::rgb(0x3e, 0x2b, 0x1c),
            Pattern::Stripes,
            0.05,
        ),
    );
    scene.materials.insert(
        "bench".into(),
        Material::patterned(
            Colour::rgb(0x9b, 0x5b, 0x2e),
            Colour::rgb(0x6b, 0x3d, 0x1e),
            Pattern::Stripes,
            0.1,
        ),
    );
    for i in 0..3 {
        let g = hsv(
            0.25 + 0.05 * i as f64 + rng.random_range(-0.02..0.02),
            0.6,
            0.45 + 0.1 * i as f64,
        );
        scene.materials.insert(
            format!("leaves_{i}"),
            Material::patterned(g, g.scaled(0.65), Pattern::Noise, 0.25),
        );
    }
    let building_patterns = [
        Pattern::Bricks,
        Pattern::Stripes,
        Pattern::Checker,
        Pattern::Noise,
        Pattern::Solid,
    ];
    for i in 0..5 {
        scene.materials.insert(
            format!("building_{i}"),
            distinct(rng, i, (0.15, 0.55), (0.5, 0.85), &building_patterns),
        );
    }
}

/// The fence around the ground, counter-clockwise.
fn place_perimeter_fence(scene: &mut Scene, w: f64, h: f64) {
    let corners = [[0.0, 0.0], [w, 0.0], [w, h], [0.0, h]];
    for i in 0..4 {
        scene.walls.push(Wall {
            from: corners[i],
            to: corners[(i + 1) % 4],
            thickness: FENCE_T,
            height: FENCE_H,
            material: "fence".into(),
            back_material: None,
        });
    }
}

/// The paths and the plaza where they meet: what obstacles keep clear of.
struct Walkways {
    strips: Vec<Strip>,
    hub: [f64; 2],
    plaza: Shape,
    size: [f64; 2],
}

impl Walkways {
    /// Whether `s` grown by `margin` touches a path or the plaza.
    fn near(&self, s: &Shape, margin: f64) -> bool {
        let grown = grow(s, margin);
        self.strips.iter().any(|p| p.shape().intersects(&grown)) || self.plaza.intersects(&grown)
    }
}

/// Two or three straight strips crossing the ground, and a plaza where they meet.
fn place_walkways(rng: &mut ChaCha8Rng, scene: &mut Scene, w: f64, h: f64) -> Walkways {
    let mut strips = Vec::new();
    let hub = [
        cm(rng.random_range(0.35 * w..0.65 * w)),
        cm(rng.random_range(0.35 * h..0.65 * h)),
    ];
    let n_paths = rng.random_range(2..=3);
    for k in 0..n_paths {
        let ang = k as f64 * std::f64::consts::TAU / n_paths as f64 + rng.random_range(-0.4..0.4);
        let reach = w.max(h);
        let end = [
            (hub[0] + ang.cos() * reach).clamp(0.0, w),
            (hub[1] + ang.sin() * reach).clamp(0.0, h),
        ];
        strips.push(Strip {
            a: hub,
            b: [cm(end[0]), cm(end[1])],
            width: cm(rng.random_range(1.8..2.8)),
        });
    }
    for s in &strips {
        let Shape::Obb { center, half, yaw } = s.shape() else {
            unreachable!()
        };
        let (sn, cs) = yaw.sin_cos();
        let corner = |u: f64, v: f64| {
            [
                cm(center[0] + cs * u - sn * v),
                cm(center[1] + sn * u + cs * v),
            ]
        };
        scene.floors.push(FloorRegion {
            kind: FloorKind::Path,
            polygon: vec![
                corner(-half[0], -half[1]),
                corner(half[0], -half[1]),
                corner(half[0], half[1]),
                corner(-half[0], half[1]),
            ],
            material: "path".into(),
        });
    }
    let pr = cm(rng.random_range(2.5..4.0));
    scene.floors.push(FloorRegion {
        kind: FloorKind::Other,
        polygon: vec![
            [hub[0] - pr, hub[1] - pr],
            [hub[0] + pr, hub[1] - pr],
            [hub[0] + pr, hub[1] + pr],
            [hub[0] - pr, hub[1] + pr],
        ],
        material: "plaza".into(),
    });
    let plaza = Shape::Obb {
        center: hub,
        half: [pr, pr],
        yaw: 0.0,
    };
    Walkways {
        strips,
        hub,
        plaza,
        size: [w, h],
    }
}

/// Keeps the free ground connected: an addition that cuts off part of it
/// (more than 5 stray free cells) is refused.
struct Connectivity {
    occ: OccupancyConfig,
    stray: usize,
}

impl Connectivity {
    fn new(scene: &Scene) -> Self {
        let occ = OccupancyConfig {
            resolution: 0.2,
            inflation: 0.45,
        };
        let stray = stray_free_cells(scene, &occ);
        Connectivity { occ, stray }
    }

    /// Applies `add`; false if it cut off part of the ground (the caller undoes it).
    fn try_add(&mut self, scene: &mut Scene, add: &dyn Fn(&mut Scene)) -> bool {
        add(scene);
        let now = stray_free_cells(scene, &self.occ);
        if now > self.stray + 5 {
            false
        } else {
            self.stray = now;
            true
        }
    }
}

/// About `target` buildings off the walkways, each with a mural on the face
/// looking at the hub.
fn place_buildings(
    rng: &mut ChaCha8Rng,
    scene: &mut Scene,
    walks: &Walkways,
    conn: &mut Connectivity,
    target: f64,
) {
    let [w, h] = walks.size;
    let hub = walks.hub;
    let n_buildings = target.round() as usize;
    let mut placed = 0;
    for _ in 0..n_buildings * 10 {
        if placed >= n_buildings {
            break;
        }
        let size = [
            cm(rng.random_range(3.5..9.0f64).min(w / 3.0)),
            cm(rng.random_range(3.5..9.0f64).min(h / 3.0)),
        ];
        let c = [
            cm(rng.random_range(size[0] / 2.0 + 1.0..w - size[0] / 2.0 - 1.0)),
            cm(rng.random_range(size[1] / 2.0 + 1.0..h - size[1] / 2.0 - 1.0)),
        ];
        let shape = Shape::Obb {
            center: c,
            half: [size[0] / 2.0, size[1] / 2.0],
            yaw: 0.0,
        };
        if walks.near(&shape, 1.0) || overlaps_any(scene, &shape, 2.0) {
            continue;
        }
        let b = BoxObstacle {
            center: c,
            size,
            yaw_deg: 0.0,
            height: cm(rng.random_range(3.5..9.0)),
            material: format!("building_{}", rng.random_range(0..5)),
        };
        let snapshot = scene.boxes.len();
        if conn.try_add(scene, &|s| s.boxes.push(b.clone())) {
            placed += 1;
            // A mural on the building face looking at the hub.
            let face = if (hub[0] - c[0]).abs() * size[1] > (hub[1] - c[1]).abs() * size[0] {
                if hub[0] > c[0] {
                    ([c[0] + size[0] / 2.0 + 0.02, c[1]], 0.0)
                } else {
                    ([c[0] - size[0] / 2.0 - 0.02, c[1]], 180.0)
                }
            } else if hub[1] > c[1] {
                ([c[0], c[1] + size[1] / 2.0 + 0.02], 90.0)
            } else {
                ([c[0], c[1] - size[1] / 2.0 - 0.02], -90.0)
            };
            let name = format!("mural_{placed}");
            let hue = rng.random_range(0.0..1.0);
            scene.materials.insert(
                name.clone(),
                Material::patterned(
                    hsv(hue, 0.8, 0.9),
                    hsv(hue + 0.5, 0.6, 0.3),
                    [Pattern::Checker, Pattern::Stripes][rng.random_range(0..2)],
                    cm(rng.random_range(0.15..0.4)),
                ),
            );
            scene.landmarks.push(Landmark {
                center: [cm(face.0[0]), cm(face.0[1])],
                yaw_deg: face.1,
                width: cm(rng.random_range(1.2..2.5)),
                height: cm(rng.random_range(1.0..1.8)),
                elevation: cm(rng.random_range(0.6..1.2)),
                material: name,
            });
        } else {
            scene.boxes.truncate(snapshot);
        }
    }
}

/// About `target` trees (trunk and crown) off the walkways.
fn place_trees(
    rng: &mut ChaCha8Rng,
    scene: &mut Scene,
    walks: &Walkways,
    conn: &mut Connectivity,
    target: f64,
) {
    let [w, h] = walks.size;
    let n_trees = target.round() as usize;
    for _ in 0..n_trees * 4 {
        if scene.cylinders.len() >= n_trees {
            break;
        }
        let c = [
            cm(rng.random_range(1.0..w - 1.0)),
            cm(rng.random_range(1.0..h - 1.0)),
        ];
        let radius = cm(rng.random_range(0.15..0.35));
        let shape = Shape::Circle { center: c, radius };
        if walks.near(&shape, 0.6) || overlaps_any(scene, &shape, 1.2) {
            continue;
        }
        let t = Cylinder {
            center: c,
            radius,
            height: cm(rng.random_range(1.8..3.0)),
            material: "bark".into(),
            crown: Some(Crown {
                radius: cm(rng.random_range(1.0..2.0)),
                height: cm(rng.random_range(1.8..3.2)),
                material: format!("leaves_{}", rng.random_range(0..3)),
            }),
        };
        let n = scene.cylinders.len();
        if !conn.try_add(scene, &|s| s.cylinders.push(t.clone())) {
            scene.cylinders.truncate(n);
        }
    }
}

/// Benches beside the paths, about three per path at density 1.
fn place_benches(
    rng: &mut ChaCha8Rng,
    scene: &mut Scene,
    walks: &Walkways,
    conn: &mut Connectivity,
    density: f64,
) {
    let [w, h] = walks.size;
    let strips = &walks.strips;
    let n_benches = (density * strips.len() as f64 * 3.0).round() as usize;
    let mut benches = 0;
    for _ in 0..n_benches * 6 {
        if benches >= n_benches {
            break;
        }
        let s = &strips[rng.random_range(0..strips.len())];
        let t: f64 = rng.random_range(0.25..0.9);
        let d = [s.b[0] - s.a[0], s.b[1] - s.a[1]];
        let len = d[0].hypot(d[1]);
        let n = [-d[1] / len, d[0] / len];
        let side = if rng.random_bool(0.5) { 1.0 } else { -1.0 };
        let off = s.width / 2.0 + 0.7;
        let c = [
            cm(s.a[0] + t * d[0] + side * off * n[0]),
            cm(s.a[1] + t * d[1] + side * off * n[1]),
        ];
        let yaw = cm(d[1].atan2(d[0]).to_degrees());
        let b = BoxObstacle {
            center: c,
            size: [1.6, 0.5],
            yaw_deg: yaw,
            height: 0.45,
            material: "bench".into(),
        };
        let shape = Shape::Obb {
            center: c,
            half: [0.8, 0.25],
            yaw: yaw.to_radians(),
        };
        if !shape.inside_rect([1.0, 1.0], [w - 1.0, h - 1.0])
            || overlaps_any(scene, &shape, 1.0)
            || walks.near(&shape, 0.05)
        {
            continue;
        }
        let k = scene.boxes.len();
        if conn.try_add(scene, &|s| s.boxes.push(b.clone())) {
            benches += 1;
        } else {
            scene.boxes.truncate(k);
        }
    }
}

/// A sign beside each path of at least 6 m, facing back towards the hub.
fn place_signs(rng: &mut ChaCha8Rng, scene: &mut Scene, walks: &Walkways) {
    for (k, s) in walks.strips.iter().enumerate() {
        let d = [s.b[0] - s.a[0], s.b[1] - s.a[1]];
        let len = d[0].hypot(d[1]);
        if len < 6.0 {
            continue;
        }
        let t = rng.random_range(0.4..0.8);
        let n = [-d[1] / len, d[0] / len];
        let off = s.width / 2.0 + 0.4;
        let c = [
            cm(s.a[0] + t * d[0] + off * n[0]),
            cm(s.a[1] + t * d[1] + off * n[1]),
        ];
        let name = format!("sign_{k}");
        let hue = rng.random_range(0.0..1.0);
        scene.materials.insert(
            name.clone(),
            Material::patterned(
                hsv(hue, 0.9, 0.95),
                Colour::rgb(0xf4, 0xf4, 0xf4),
                Pattern::Stripes,
                0.1,
            ),
        );
        // Signs face back along the path towards the hub.
        scene.landmarks.push(Landmark {
            center: c,
            yaw_deg: cm((-d[1]).atan2(-d[0]).to_degrees()),
            width: 0.9,
            height: 0.6,
            elevation: 0.9,
            material: name,
        });
    }
}

/// About `target` interior fence runs, axis-aligned, off the walkways.
fn place_fences(
    rng: &mut ChaCha8Rng,
    scene: &mut Scene,
    walks: &Walkways,
    conn: &mut Connectivity,
    target: f64,
) {
    let [w, h] = walks.size;
    let n_fences = target.round() as usize;
    for _ in 0..n_fences * 6 {
        if scene.walls.len() >= 4 + n_fences {
            break;
        }
        let a = [
            cm(rng.random_range(2.0..w - 2.0)),
            cm(rng.random_range(2.0..h - 2.0)),
        ];
        let ang: f64 = [0.0, 90.0][rng.random_range(0..2)];
        let len = cm(rng.random_range(3.0..7.0));
        let b = [
            cm(a[0] + len * ang.to_radians().cos()),
            cm(a[1] + len * ang.to_radians().sin()),
        ];
        let wall = Wall {
            from: a,
            to: b,
            thickness: FENCE_T,
            height: FENCE_H,
            material: "fence".into(),
            back_material: None,
        };
        let shape = Shape::Obb {
            center: [(a[0] + b[0]) / 2.0, (a[1] + b[1]) / 2.0],
            half: [len / 2.0, FENCE_T / 2.0],
            yaw: ang.to_radians(),
        };
        if !shape.inside_rect([2.0, 2.0], [w - 2.0, h - 2.0])
            || walks.near(&shape, 0.5)
            || overlaps_any(scene, &shape, 1.5)
        {
            continue;
        }
        let k = scene.walls.len();
        if !conn.try_add(scene, &|s| s.walls.push(wall.clone())) {
            scene.walls.truncate(k);
        }
    }
}

fn grow(s: &Shape, m: f64) -> Shape {
    match *s {
        Shape::Obb { center, half, yaw } => Shape::Obb {
            center,
            half: [half[0] + m, half[1] + m],
            yaw,
        },
        Shape::Circle { center, radius } => Shape::Circle {
            center,
            radius: radius + m,
        },
    }
}

fn overlaps_any(scene: &Scene, s: &Shape, margin: f64) -> bool {
    let g = grow(s, margin);
    crate::geometry::obstacles(scene)
        .iter()
        .skip(4)
        .any(|o| o.shape.intersects(&g))
}
