//! Indoor floor plans: a binary space partition into rooms (sometimes with a
//! corridor), a doorway in every partition wall so all rooms connect, a
//! distinct wall material per room, furniture and posters.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::palette::{distinct, hsv};
use super::{cm, GenConfig};
use crate::colour::Colour;
use crate::geometry::Shape;
use crate::occupancy::{OccupancyConfig, OccupancyGrid};
use crate::scene::{
    Bounds, BoxObstacle, Cylinder, FloorKind, FloorRegion, Landmark, Material, Pattern, Scene,
    SceneKind, Wall,
};

const WALL_T: f64 = 0.15;
const WALL_H: f64 = 2.6;
/// Clear doorway width: the Husky (0.67 m) passes with 0.3 m to spare on each side.
const DOOR_W: f64 = 1.3;
const MIN_ROOM: f64 = 3.0;
const MAX_ROOM: f64 = 7.0;
const CORRIDOR_W: f64 = 2.0;

#[derive(Clone, Copy)]
struct Rect {
    x0: f64,
    y0: f64,
    x1: f64,
    y1: f64,
}

impl Rect {
    fn w(&self) -> f64 {
        self.x1 - self.x0
    }
    fn h(&self) -> f64 {
        self.y1 - self.y0
    }
}

struct Room {
    rect: Rect,
    corridor: bool,
    material: String,
}

/// A partition line `x = at` (axis 0) or `y = at` (axis 1) between two subtrees.
struct Split {
    axis: usize,
    at: f64,
    first: Vec<usize>,
    second: Vec<usize>,
}

struct Plan {
    rooms: Vec<Room>,
    splits: Vec<Split>,
}

impl Plan {
    fn partition(&mut self, rng: &mut ChaCha8Rng, r: Rect, depth: usize) -> Vec<usize> {
        let (w, h) = (r.w(), r.h());
        let axis = if w >= h { 0 } else { 1 };
        let long = w.max(h);
        let small = w <= MAX_ROOM && h <= MAX_ROOM;
        if long < 2.0 * MIN_ROOM + 0.2 || (small && (w * h < 24.0 || rng.random_bool(0.35))) {
            return vec![self.leaf(r, false)];
        }
        let lo = if axis == 0 { r.x0 } else { r.y0 };
        // A corridor through the middle of a large region, as office plans have.
        if depth == 0
            && long >= 2.0 * MIN_ROOM + CORRIDOR_W + 2.0
            && w.min(h) >= 6.0
            && rng.random_bool(0.6)
        {
            let at = cm(lo + rng.random_range(MIN_ROOM..long - MIN_ROOM - CORRIDOR_W));
            let (a, rest) = cut(r, axis, at);
            let (corr, b) = cut(rest, axis, at + CORRIDOR_W);
            let first = self.partition(rng, a, depth + 1);
            let corridor = self.leaf(corr, true);
            let second = self.partition(rng, b, depth + 1);
            self.splits.push(Split {
                axis,
                at,
                first: first.clone(),
                second: vec![corridor],
            });
            self.splits.push(Split {
                axis,
                at: at + CORRIDOR_W,
                first: vec![corridor],
                second: second.clone(),
            });
            return [first, vec![corridor], second].concat();
        }
        let at = cm(lo + rng.random_range(MIN_ROOM..long - MIN_ROOM));
        let (a, b) = cut(r, axis, at);
        let first = self.partition(rng, a, depth + 1);
        let second = self.partition(rng, b, depth + 1);
        self.splits.push(Split {
            axis,
            at,
            first: first.clone(),
            second: second.clone(),
        });
        [first, second].concat()
    }

    fn leaf(&mut self, rect: Rect, corridor: bool) -> usize {
        self.rooms.push(Room {
            rect,
            corridor,
            material: String::new(),
        });
        self.rooms.len() - 1
    }
}

fn cut(r: Rect, axis: usize, at: f64) -> (Rect, Rect) {
    if axis == 0 {
        (Rect { x1: at, ..r }, Rect { x0: at, ..r })
    } else {
        (Rect { y1: at, ..r }, Rect { y0: at, ..r })
    }
}

/// The span of `r` along the line of a split, if `r` touches the line from the given side.
fn touching(r: &Rect, axis: usize, at: f64, first_side: bool) -> Option<(f64, f64)> {
    let edge = match (axis, first_side) {
        (0, true) => r.x1,
        (0, false) => r.x0,
        (_, true) => r.y1,
        (_, false) => r.y0,
    };
    ((edge - at).abs() < 1e-6).then_some(if axis == 0 {
        (r.y0, r.y1)
    } else {
        (r.x0, r.x1)
    })
}

/// A wall piece along a split line, between a room of the first and one of the second side.
struct Interval {
    lo: f64,
    hi: f64,
    first: usize,
    second: usize,
}

pub(super) fn generate(cfg: &GenConfig) -> Scene {
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed ^ 0x1d00_0000);
    let [w, h] = cfg.size;
    let name = format!("indoor-{}", cfg.seed);
    let mut scene = Scene::new(
        &name,
        SceneKind::Indoor,
        Bounds {
            min: [0.0, 0.0],
            max: [w, h],
        },
    );
    scene.description = format!(
        "Generated indoor floor plan (seed {}, density {}).",
        cfg.seed, cfg.density
    );
    scene.lighting.sun_direction = [0.2, 0.3, 1.0];
    scene.lighting.ambient = 0.55;
    scene.lighting.sun_intensity = 0.5;

    let mut plan = Plan {
        rooms: Vec::new(),
        splits: Vec::new(),
    };
    plan.partition(
        &mut rng,
        Rect {
            x0: 0.0,
            y0: 0.0,
            x1: w,
            y1: h,
        },
        0,
    );

    // Every step draws from the one RNG in this order, so a seed writes the
    // same bytes as before the steps were split out.
    add_materials(&mut rng, &mut scene, &mut plan);
    let doors = place_partition_walls(&mut rng, &mut scene, &plan);
    place_perimeter_walls(&mut scene, &plan, w, h);
    place_carpets(&mut rng, &mut scene, &plan);
    place_furniture(&mut scene, &plan, &doors, cfg.density, &mut rng);
    place_posters(&mut scene, &plan, &doors, &mut rng);
    scene
}

/// One wall material per room, a floor, a ceiling and four furniture materials.
fn add_materials(rng: &mut ChaCha8Rng, scene: &mut Scene, plan: &mut Plan) {
    let wall_patterns = [
        Pattern::Solid,
        Pattern::Stripes,
        Pattern::Bricks,
        Pattern::Noise,
        Pattern::Checker,
    ];
    for (i, room) in plan.rooms.iter_mut().enumerate() {
        let name = format!("wall_{i}");
        scene.materials.insert(
            name.clone(),
            distinct(rng, i, (0.25, 0.6), (0.55, 0.9), &wall_patterns),
        );
        room.material = name;
    }
    scene.materials.insert(
        "floor".into(),
        Material::patterned(
            Colour::rgb(0x9a, 0x7b, 0x56),
            Colour::rgb(0x7d, 0x60, 0x40),
            Pattern::Stripes,
            0.2,
        ),
    );
    scene.materials.insert(
        "ceiling".into(),
        Material::solid(Colour::rgb(0xee, 0xec, 0xe6)),
    );
    let furniture_patterns = [Pattern::Solid, Pattern::Noise, Pattern::Stripes];
    for i in 0..4 {
        scene.materials.insert(
            format!("furniture_{i}"),
            distinct(rng, i + 3, (0.2, 0.5), (0.3, 0.7), &furniture_patterns),
        );
    }
}

/// The walls between rooms, each shared boundary with at least one doorway;
/// returns the doorway centres.
fn place_partition_walls(rng: &mut ChaCha8Rng, scene: &mut Scene, plan: &Plan) -> Vec<[f64; 2]> {
    let mut doors: Vec<[f64; 2]> = Vec::new();
    for split in &plan.splits {
        let mut intervals = Vec::new();
        for &a in &split.first {
            let Some(sa) = touching(&plan.rooms[a].rect, split.axis, split.at, true) else {
                continue;
            };
            for &b in &split.second {
                let Some(sb) = touching(&plan.rooms[b].rect, split.axis, split.at, false) else {
                    continue;
                };
                let (lo, hi) = (sa.0.max(sb.0), sa.1.min(sb.1));
                if hi - lo > 1e-6 {
                    intervals.push(Interval {
                        lo,
                        hi,
                        first: a,
                        second: b,
                    });
                }
            }
        }
        intervals.sort_by(|x, y| x.lo.total_cmp(&y.lo));
        let longest = (0..intervals.len()).max_by(|&i, &j| {
            (intervals[i].hi - intervals[i].lo).total_cmp(&(intervals[j].hi - intervals[j].lo))
        });
        let guaranteed = longest.filter(|_| rng.random_bool(0.5)).or(longest);
        let guaranteed = match guaranteed {
            Some(g) => {
                // Any interval long enough may carry the guaranteed door.
                let ok: Vec<usize> = (0..intervals.len())
                    .filter(|&i| intervals[i].hi - intervals[i].lo >= DOOR_W + 1.0)
                    .collect();
                if ok.is_empty() {
                    Some(g)
                } else {
                    Some(ok[rng.random_range(0..ok.len())])
                }
            }
            None => None,
        };
        for (i, iv) in intervals.iter().enumerate() {
            let len = iv.hi - iv.lo;
            let corridor = plan.rooms[iv.first].corridor || plan.rooms[iv.second].corridor;
            let want = Some(i) == guaranteed
                || (len >= DOOR_W + 1.0 && rng.random_bool(if corridor { 0.6 } else { 0.3 }));
            let door = want.then(|| {
                let margin = ((len - DOOR_W) / 2.0).clamp(0.0, 0.5);
                let (a, b) = (iv.lo + margin + DOOR_W / 2.0, iv.hi - margin - DOOR_W / 2.0);
                let c = if b > a {
                    rng.random_range(a..b)
                } else {
                    (iv.lo + iv.hi) / 2.0
                };
                cm(c)
            });
            let mut pieces = Vec::new();
            match door {
                Some(c) => {
                    let dw = DOOR_W.min(len - 0.1);
                    pieces.push((iv.lo, cm(c - dw / 2.0 - WALL_T / 2.0)));
                    pieces.push((cm(c + dw / 2.0 + WALL_T / 2.0), iv.hi));
                    doors.push(if split.axis == 0 {
                        [split.at, c]
                    } else {
                        [c, split.at]
                    });
                }
                None => pieces.push((iv.lo, iv.hi)),
            }
            for (lo, hi) in pieces {
                if hi - lo < 0.05 {
                    continue;
                }
                // The face on the left of from -> to looks into the first room.
                let (from, to) = if split.axis == 0 {
                    ([split.at, lo], [split.at, hi])
                } else {
                    ([hi, split.at], [lo, split.at])
                };
                scene.walls.push(Wall {
                    from,
                    to,
                    thickness: WALL_T,
                    height: WALL_H,
                    material: plan.rooms[iv.first].material.clone(),
                    back_material: Some(plan.rooms[iv.second].material.clone()),
                });
            }
        }
    }
    doors
}

/// The outer walls, counter-clockwise so their left face looks inside.
fn place_perimeter_walls(scene: &mut Scene, plan: &Plan, w: f64, h: f64) {
    for room in &plan.rooms {
        let r = room.rect;
        let m = &room.material;
        let mut edge = |from: [f64; 2], to: [f64; 2]| {
            scene.walls.push(Wall {
                from,
                to,
                thickness: WALL_T,
                height: WALL_H,
                material: m.clone(),
                back_material: None,
            });
        };
        if r.y0 <= 1e-6 {
            edge([r.x0, 0.0], [r.x1, 0.0]);
        }
        if (r.x1 - w).abs() <= 1e-6 {
            edge([w, r.y0], [w, r.y1]);
        }
        if (r.y1 - h).abs() <= 1e-6 {
            edge([r.x1, h], [r.x0, h]);
        }
        if r.x0 <= 1e-6 {
            edge([0.0, r.y1], [0.0, r.y0]);
        }
    }
}

/// Carpets in some of the rooms (not corridors).
fn place_carpets(rng: &mut ChaCha8Rng, scene: &mut Scene, plan: &Plan) {
    for (i, room) in plan.rooms.iter().enumerate() {
        if room.corridor || !rng.random_bool(0.4) {
            continue;
        }
        let r = room.rect;
        let inset = rng.random_range(0.4..0.9f64).min(r.w().min(r.h()) / 4.0);
        let name = format!("carpet_{i}");
        let hue = rng.random_range(0.0..1.0);
        scene.materials.insert(
            name.clone(),
            Material::patterned(
                hsv(hue, 0.5, 0.6),
                hsv(hue + 0.05, 0.5, 0.4),
                Pattern::Checker,
                cm(rng.random_range(0.3..0.7)),
            ),
        );
        scene.floors.push(FloorRegion {
            kind: FloorKind::Carpet,
            polygon: vec![
                [cm(r.x0 + inset), cm(r.y0 + inset)],
                [cm(r.x1 - inset), cm(r.y0 + inset)],
                [cm(r.x1 - inset), cm(r.y1 - inset)],
                [cm(r.x0 + inset), cm(r.y1 - inset)],
            ],
            material: name,
        });
    }
}

/// Furniture kinds: (size x, size y, height).
const FURNITURE: [(f64, f64, f64); 6] = [
    (1.6, 0.8, 0.75), // table or desk
    (0.45, 1.8, 1.9), // shelf
    (2.0, 0.9, 0.85), // sofa
    (0.6, 0.6, 1.0),  // cabinet
    (1.2, 0.6, 0.9),  // sideboard
    (0.9, 0.9, 0.75), // small table
];

fn door_zone(doors: &[[f64; 2]], shape: &Shape, clearance: f64) -> bool {
    doors.iter().any(|d| shape.signed_distance(*d) < clearance)
}

fn place_furniture(
    scene: &mut Scene,
    plan: &Plan,
    doors: &[[f64; 2]],
    density: f64,
    rng: &mut ChaCha8Rng,
) {
    let occ = OccupancyConfig {
        resolution: 0.1,
        inflation: 0.45,
    };
    let mut stray = stray_free_cells(scene, &occ);
    for room in plan.rooms.iter().filter(|r| !r.corridor) {
        let r = room.rect;
        let count = (density * r.w() * r.h() / 7.0).round() as usize;
        let mut placed = 0;
        for _ in 0..count * 8 {
            if placed >= count {
                break;
            }
            let (sx, sy, height) = FURNITURE[rng.random_range(0..FURNITURE.len())];
            let against_wall = rng.random_bool(0.6);
            let inner = Rect {
                x0: r.x0 + WALL_T / 2.0 + 0.05,
                y0: r.y0 + WALL_T / 2.0 + 0.05,
                x1: r.x1 - WALL_T / 2.0 - 0.05,
                y1: r.y1 - WALL_T / 2.0 - 0.05,
            };
            let (center, size, yaw) = if against_wall {
                // Long side along a random wall of the room.
                let (long, short) = (sx.max(sy), sx.min(sy));
                match rng.random_range(0..4) {
                    0 => (
                        [
                            rng.random_range(inner.x0 + long / 2.0..inner.x1 - long / 2.0 + 1e-3),
                            inner.y0 + short / 2.0,
                        ],
                        [long, short],
                        0.0,
                    ),
                    1 => (
                        [
                            rng.random_range(inner.x0 + long / 2.0..inner.x1 - long / 2.0 + 1e-3),
                            inner.y1 - short / 2.0,
                        ],
                        [long, short],
                        0.0,
                    ),
                    2 => (
                        [
                            inner.x0 + short / 2.0,
                            rng.random_range(inner.y0 + long / 2.0..inner.y1 - long / 2.0 + 1e-3),
                        ],
                        [short, long],
                        0.0,
                    ),
                    _ => (
                        [
                            inner.x1 - short / 2.0,
                            rng.random_range(inner.y0 + long / 2.0..inner.y1 - long / 2.0 + 1e-3),
                        ],
                        [short, long],
                        0.0,
                    ),
                }
            } else {
                let c = [
                    rng.random_range(inner.x0 + 1.0..inner.x1 - 1.0 + 1e-3),
                    rng.random_range(inner.y0 + 1.0..inner.y1 - 1.0 + 1e-3),
                ];
                (c, [sx, sy], (rng.random_range(-20.0..20.0f64)).round())
            };
            let b = BoxObstacle {
                center: [cm(center[0]), cm(center[1])],
                size,
                yaw_deg: yaw,
                height,
                material: format!("furniture_{}", rng.random_range(0..4)),
            };
            let shape = Shape::Obb {
                center: b.center,
                half: [b.size[0] / 2.0, b.size[1] / 2.0],
                yaw: b.yaw_deg.to_radians(),
            };
            if !shape.inside_rect([inner.x0, inner.y0], [inner.x1, inner.y1])
                || door_zone(doors, &shape, 1.4)
            {
                continue;
            }
            let grown = Shape::Obb {
                center: b.center,
                half: [b.size[0] / 2.0 + 0.2, b.size[1] / 2.0 + 0.2],
                yaw: b.yaw_deg.to_radians(),
            };
            if crate::geometry::obstacles(scene)
                .iter()
                .filter(|o| matches!(o.source, crate::geometry::ObstacleSource::Box(_)))
                .any(|o| o.shape.intersects(&grown))
            {
                continue;
            }
            scene.boxes.push(b);
            let now = stray_free_cells(scene, &occ);
            // Reject a piece that cuts off part of the free space.
            if now > stray + 20 {
                scene.boxes.pop();
            } else {
                stray = now;
                placed += 1;
            }
        }
        // A potted plant in some room corners.
        if rng.random_bool(density * 0.5) {
            let c = [cm(r.x0 + 0.5), cm(r.y1 - 0.5)];
            let plant = Shape::Circle {
                center: c,
                radius: 0.25,
            };
            if !door_zone(doors, &plant, 1.4)
                && !crate::geometry::obstacles(scene)
                    .iter()
                    .any(|o| o.shape.intersects(&plant))
            {
                scene
                    .materials
                    .entry("plant_pot".into())
                    .or_insert_with(|| Material::solid(Colour::rgb(0x8a, 0x4b, 0x2f)));
                scene.materials.entry("foliage".into()).or_insert_with(|| {
                    Material::patterned(
                        Colour::rgb(0x3f, 0x8a, 0x3a),
                        Colour::rgb(0x2a, 0x5e, 0x27),
                        Pattern::Noise,
                        0.1,
                    )
                });
                scene.cylinders.push(Cylinder {
                    center: c,
                    radius: 0.25,
                    height: 0.5,
                    material: "plant_pot".into(),
                    crown: Some(crate::scene::Crown {
                        radius: 0.35,
                        height: 0.7,
                        material: "foliage".into(),
                    }),
                });
                let now = stray_free_cells(scene, &occ);
                if now > stray + 20 {
                    scene.cylinders.pop();
                } else {
                    stray = now;
                }
            }
        }
    }
}

/// Free cells outside the largest free region: grows when an obstacle cuts a region off.
pub(super) fn stray_free_cells(scene: &Scene, occ: &OccupancyConfig) -> usize {
    OccupancyGrid::build(scene, occ).cells_outside_main_region()
}

fn place_posters(scene: &mut Scene, plan: &Plan, doors: &[[f64; 2]], rng: &mut ChaCha8Rng) {
    let mut n = 0;
    for room in &plan.rooms {
        let r = room.rect;
        let count = if room.corridor {
            2
        } else {
            rng.random_range(1..=2)
        };
        for _ in 0..count {
            for _attempt in 0..10 {
                let width = cm(rng.random_range(0.6..1.2));
                let side = rng.random_range(0..4);
                let off = WALL_T / 2.0 + 0.02;
                let (center, yaw) = match side {
                    0 => ([rng.random_range(r.x0 + 0.8..r.x1 - 0.8), r.y0 + off], 90.0),
                    1 => (
                        [rng.random_range(r.x0 + 0.8..r.x1 - 0.8), r.y1 - off],
                        -90.0,
                    ),
                    2 => ([r.x0 + off, rng.random_range(r.y0 + 0.8..r.y1 - 0.8)], 0.0),
                    _ => (
                        [r.x1 - off, rng.random_range(r.y0 + 0.8..r.y1 - 0.8)],
                        180.0,
                    ),
                };
                let center = [cm(center[0]), cm(center[1])];
                if doors.iter().any(|d| {
                    (d[0] - center[0]).hypot(d[1] - center[1]) < DOOR_W / 2.0 + width / 2.0 + 0.2
                }) {
                    continue;
                }
                let name = format!("poster_{n}");
                let hue = rng.random_range(0.0..1.0);
                let pattern =
                    [Pattern::Checker, Pattern::Stripes, Pattern::Noise][rng.random_range(0..3)];
                scene.materials.insert(
                    name.clone(),
                    Material::patterned(
                        hsv(hue, 0.85, 0.95),
                        hsv(hue + 0.45, 0.7, 0.35),
                        pattern,
                        cm(rng.random_range(0.08..0.25)),
                    ),
                );
                scene.landmarks.push(Landmark {
                    center,
                    yaw_deg: yaw,
                    width,
                    height: cm(rng.random_range(0.5..0.9)),
                    elevation: cm(rng.random_range(0.9..1.3)),
                    material: name,
                });
                n += 1;
                break;
            }
        }
    }
}
