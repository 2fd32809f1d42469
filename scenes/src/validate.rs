//! Semantic validation of a scene: references, geometry, episodes and reachability.

use std::collections::HashSet;

use crate::footprint::Footprint;
use crate::geometry::{obstacles, Obstacle};
use crate::occupancy::{OccupancyConfig, OccupancyGrid};
use crate::problem::{ItemPath, Problem};
use crate::scene::{Pose, Scene, SceneKind, SCENE_FORMAT};
use crate::shortest_path::{shortest_path, PathError};

/// Largest scene side accepted, metres; keeps occupancy grids bounded.
pub const MAX_SCENE_SIDE: f64 = 200.0;

/// Most obstacles (walls, boxes, cylinders, landmarks) a scene may hold:
/// keeps its render buffers far below any device's buffer limit (the
/// library's largest scene has a few hundred).
pub const MAX_OBSTACLES: usize = 20_000;

/// Largest `max_steps` of an episode (a 0.5 s step: about 14 hours).
pub const MAX_EPISODE_STEPS: u32 = 100_000;

/// Longest scene name or episode id.
pub const MAX_NAME_LEN: usize = 64;

/// Why `name` cannot name a scene or an episode, if it cannot: names become
/// folder and file names of reports, so they are 1-64 characters of ASCII
/// letters, digits, `_`, `-` and `.`, not starting with `.` (no `/`, no `..`).
pub fn name_problem(name: &str) -> Option<String> {
    if name.is_empty() {
        return Some("is empty".into());
    }
    if name.len() > MAX_NAME_LEN {
        return Some(format!(
            "is {} characters long (at most {MAX_NAME_LEN})",
            name.len()
        ));
    }
    if name.starts_with('.') {
        return Some(format!("{name:?} starts with '.'"));
    }
    if let Some(c) = name
        .chars()
        .find(|c| !(c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.')))
    {
        return Some(format!("{name:?} contains {c:?}"));
    }
    None
}

/// Largest success distance accepted, metres.
pub const MAX_SUCCESS_DISTANCE: f64 = 10.0;

/// The first problem of success thresholds, if any: `(field, message, fix)`.
/// Shared by scene files and suite `[task]` overrides.
pub fn task_problem(distance: f64, heading_deg: f64) -> Option<(&'static str, String, String)> {
    if !(distance.is_finite() && distance > 0.0 && distance <= MAX_SUCCESS_DISTANCE) {
        return Some((
            "success_distance",
            format!("success_distance is {}", show(distance)),
            format!("use a distance in (0, {MAX_SUCCESS_DISTANCE}] metres (default 0.5)"),
        ));
    }
    if !(heading_deg.is_finite() && heading_deg > 0.0 && heading_deg <= 180.0) {
        return Some((
            "success_heading_deg",
            format!("success_heading_deg is {}", show(heading_deg)),
            "use degrees in (0, 180] (default 30)".into(),
        ));
    }
    None
}

/// The fix for a bad name.
const NAME_FIX: &str =
    "use 1-64 ASCII letters, digits, '_', '-' or '.', not starting with '.' (names become folder names of reports)";

/// What validation checks poses against.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ValidateConfig {
    /// The robot body.
    pub footprint: Footprint,
    /// The grid used for reachability and geodesic distances.
    pub occupancy: OccupancyConfig,
}

/// Every problem of a scene; empty when the scene is valid. Geometry-dependent
/// checks (footprints, reachability, tiers) run only when the geometry itself is sound.
pub fn validate(scene: &Scene, config: &ValidateConfig) -> Vec<Problem> {
    let mut p = Vec::new();
    check_header(scene, &mut p);
    check_materials(scene, &mut p);
    check_geometry(scene, &mut p);
    check_episode_fields(scene, &mut p);
    if p.is_empty() {
        check_episode_geometry(scene, config, &mut p);
    }
    p
}

/// A number for a message: plain when moderate, scientific when huge or
/// tiny (1e300 does not print as 301 digits).
pub fn show(v: f64) -> String {
    if v.is_finite() && v != 0.0 && !(1e-4..1e6).contains(&v.abs()) {
        format!("{v:e}")
    } else {
        format!("{v}")
    }
}

fn finite(v: &[f64]) -> bool {
    v.iter().all(|x| x.is_finite())
}

fn check_header(s: &Scene, p: &mut Vec<Problem>) {
    if s.format != SCENE_FORMAT {
        p.push(Problem::new(
            ItemPath::key("format"),
            format!("unsupported format {:?}", s.format),
            format!("write format = \"{SCENE_FORMAT}\""),
        ));
    }
    if let Some(why) = name_problem(&s.name) {
        p.push(Problem::new(
            ItemPath::key("name"),
            format!("the scene name {why}"),
            NAME_FIX,
        ));
    }
    let count = s.walls.len() + s.boxes.len() + s.cylinders.len() + s.landmarks.len();
    if count > MAX_OBSTACLES {
        p.push(Problem::new(
            ItemPath::key("walls"),
            format!("the scene holds {count} obstacles (walls, boxes, cylinders, landmarks), more than {MAX_OBSTACLES}"),
            "split the scene or merge obstacles",
        ));
    }
    let b = &s.bounds;
    if !finite(&[b.min[0], b.min[1], b.max[0], b.max[1]]) {
        p.push(Problem::new(
            ItemPath::key("bounds"),
            "bounds are not finite numbers",
            "use finite metres",
        ));
    } else if b.width() <= 1.0 || b.depth() <= 1.0 {
        p.push(Problem::new(
            ItemPath::key("bounds"),
            format!(
                "bounds are {:.2} m x {:.2} m: max must exceed min by more than 1 m",
                b.width(),
                b.depth()
            ),
            "make max larger than min on both axes",
        ));
    } else if b.width() > MAX_SCENE_SIDE || b.depth() > MAX_SCENE_SIDE {
        p.push(Problem::new(
            ItemPath::key("bounds"),
            format!(
                "bounds are {:.0} m x {:.0} m, more than {MAX_SCENE_SIDE} m on a side",
                b.width(),
                b.depth()
            ),
            "split the scene into smaller ones",
        ));
    }
    let t = &s.task;
    if let Some((field, message, fix)) = task_problem(t.success_distance, t.success_heading_deg) {
        p.push(Problem::new(
            ItemPath::key("task").field(field),
            message,
            fix,
        ));
    }
    let l = &s.lighting;
    if !finite(&l.sun_direction) || l.sun_direction.iter().all(|v| *v == 0.0) {
        p.push(Problem::new(
            ItemPath::key("lighting").field("sun_direction"),
            "sun_direction must be a finite, non-zero vector",
            "e.g. sun_direction = [0.4, 0.3, 0.85]",
        ));
    }
    for (name, v) in [("sun_intensity", l.sun_intensity), ("ambient", l.ambient)] {
        if !(v.is_finite() && v >= 0.0) {
            p.push(Problem::new(
                ItemPath::key("lighting").field(name),
                format!("{name} is {}", show(v)),
                "use a non-negative number",
            ));
        }
    }
}

fn check_materials(s: &Scene, p: &mut Vec<Problem>) {
    for (name, m) in &s.materials {
        if !(m.scale.is_finite() && m.scale > 0.0) {
            p.push(Problem::new(
                ItemPath::key("materials").field(name).field("scale"),
                format!("material {name:?} has scale {}", show(m.scale)),
                "use a positive pattern period in metres",
            ));
        }
    }
    let mut check = |path: ItemPath, name: &str| {
        if !s.materials.contains_key(name) {
            let known: Vec<&str> = s.materials.keys().map(String::as_str).collect();
            p.push(Problem::new(
                path,
                format!("unknown material {name:?}"),
                format!(
                    "define [materials.{name}] or use one of: {}",
                    known.join(", ")
                ),
            ));
        }
    };
    check(ItemPath::key("floor"), &s.floor);
    match (&s.ceiling, s.kind) {
        (Some(c), _) => check(ItemPath::key("ceiling"), c),
        (None, SceneKind::Indoor) => {}
        (None, SceneKind::Outdoor) => {}
    }
    for (i, w) in s.walls.iter().enumerate() {
        check(ItemPath::item("walls", i).field("material"), &w.material);
        if let Some(b) = &w.back_material {
            check(ItemPath::item("walls", i).field("back_material"), b);
        }
    }
    for (i, b) in s.boxes.iter().enumerate() {
        check(ItemPath::item("boxes", i).field("material"), &b.material);
    }
    for (i, c) in s.cylinders.iter().enumerate() {
        check(
            ItemPath::item("cylinders", i).field("material"),
            &c.material,
        );
        if let Some(crown) = &c.crown {
            check(
                ItemPath::item("cylinders", i)
                    .field("crown")
                    .field("material"),
                &crown.material,
            );
        }
    }
    for (i, l) in s.landmarks.iter().enumerate() {
        check(
            ItemPath::item("landmarks", i).field("material"),
            &l.material,
        );
    }
    for (i, f) in s.floors.iter().enumerate() {
        check(ItemPath::item("floors", i).field("material"), &f.material);
    }
}

fn positive(p: &mut Vec<Problem>, path: ItemPath, what: &str, v: f64) {
    if !(v.is_finite() && v > 0.0) {
        p.push(Problem::new(
            path,
            format!("{what} is {}", show(v)),
            format!("make {what} a positive number of metres"),
        ));
    } else if v > MAX_SCENE_SIDE {
        p.push(Problem::new(
            path,
            format!(
                "{what} is {} m, more than the largest scene side ({MAX_SCENE_SIDE} m)",
                show(v)
            ),
            format!("make {what} at most {MAX_SCENE_SIDE} m"),
        ));
    }
}

/// How far geometry may reach outside the bounds, metres (walls on the
/// boundary, trees beyond a fence).
pub const GEOMETRY_MARGIN: f64 = 10.0;

fn check_geometry(s: &Scene, p: &mut Vec<Problem>) {
    let b = &s.bounds;
    let far = |pt: [f64; 2]| {
        pt[0] < b.min[0] - GEOMETRY_MARGIN
            || pt[0] > b.max[0] + GEOMETRY_MARGIN
            || pt[1] < b.min[1] - GEOMETRY_MARGIN
            || pt[1] > b.max[1] + GEOMETRY_MARGIN
    };
    let mut outside = |at: ItemPath, pt: [f64; 2]| {
        if finite(&pt) && finite(&[b.min[0], b.min[1], b.max[0], b.max[1]]) && far(pt) {
            p.push(Problem::new(
                at,
                format!(
                    "point {pt:?} lies more than {GEOMETRY_MARGIN} m outside the bounds {:?}..{:?}",
                    b.min, b.max
                ),
                "move it inside the bounds or widen them",
            ));
        }
    };
    for (i, w) in s.walls.iter().enumerate() {
        outside(ItemPath::item("walls", i), w.from);
        outside(ItemPath::item("walls", i), w.to);
    }
    for (i, x) in s.boxes.iter().enumerate() {
        outside(ItemPath::item("boxes", i), x.center);
    }
    for (i, c) in s.cylinders.iter().enumerate() {
        outside(ItemPath::item("cylinders", i), c.center);
    }
    for (i, l) in s.landmarks.iter().enumerate() {
        outside(ItemPath::item("landmarks", i), l.center);
    }
    for (i, f) in s.floors.iter().enumerate() {
        for v in &f.polygon {
            outside(ItemPath::item("floors", i).field("polygon"), *v);
        }
    }
    for (i, w) in s.walls.iter().enumerate() {
        let at = ItemPath::item("walls", i);
        if !finite(&[w.from[0], w.from[1], w.to[0], w.to[1]]) {
            p.push(Problem::new(
                at.clone(),
                "wall end points are not finite",
                "use finite coordinates",
            ));
        } else if w.length() < 0.05 {
            p.push(Problem::new(
                at.clone(),
                format!(
                    "wall from {:?} to {:?} is {:.3} m long",
                    w.from,
                    w.to,
                    w.length()
                ),
                "make the wall at least 0.05 m long or delete it",
            ));
        }
        positive(p, at.clone().field("thickness"), "thickness", w.thickness);
        positive(p, at.field("height"), "height", w.height);
    }
    for (i, b) in s.boxes.iter().enumerate() {
        let at = ItemPath::item("boxes", i);
        if !finite(&[b.center[0], b.center[1], b.yaw_deg]) {
            p.push(Problem::new(
                at.clone(),
                "box centre or yaw is not finite",
                "use finite numbers",
            ));
        }
        positive(p, at.clone().field("size"), "size[0]", b.size[0]);
        positive(p, at.clone().field("size"), "size[1]", b.size[1]);
        positive(p, at.field("height"), "height", b.height);
    }
    for (i, c) in s.cylinders.iter().enumerate() {
        let at = ItemPath::item("cylinders", i);
        if !finite(&c.center) {
            p.push(Problem::new(
                at.clone(),
                "cylinder centre is not finite",
                "use finite coordinates",
            ));
        }
        positive(p, at.clone().field("radius"), "radius", c.radius);
        positive(p, at.clone().field("height"), "height", c.height);
        if let Some(crown) = &c.crown {
            positive(
                p,
                at.clone().field("crown").field("radius"),
                "crown radius",
                crown.radius,
            );
            positive(
                p,
                at.field("crown").field("height"),
                "crown height",
                crown.height,
            );
        }
    }
    for (i, l) in s.landmarks.iter().enumerate() {
        let at = ItemPath::item("landmarks", i);
        if !finite(&[l.center[0], l.center[1], l.yaw_deg, l.elevation]) || l.elevation < 0.0 {
            p.push(Problem::new(
                at.clone(),
                "landmark centre, yaw or elevation is not a finite number (elevation must be >= 0)",
                "use finite numbers and a non-negative elevation",
            ));
        }
        positive(p, at.clone().field("width"), "width", l.width);
        positive(p, at.field("height"), "height", l.height);
    }
    for (i, f) in s.floors.iter().enumerate() {
        let at = ItemPath::item("floors", i).field("polygon");
        if f.polygon.len() < 3 {
            p.push(Problem::new(
                at,
                format!("floor polygon has {} vertices", f.polygon.len()),
                "give at least three [x, y] vertices",
            ));
        } else if !f.polygon.iter().all(|v| finite(v)) {
            p.push(Problem::new(
                at,
                "floor polygon has non-finite vertices",
                "use finite coordinates",
            ));
        } else if polygon_area(&f.polygon).abs() < 1e-4 {
            p.push(Problem::new(
                at,
                "floor polygon has zero area",
                "spread its vertices apart",
            ));
        }
    }
}

/// Signed area of a polygon (positive when counter-clockwise).
pub fn polygon_area(poly: &[[f64; 2]]) -> f64 {
    let n = poly.len();
    (0..n)
        .map(|i| {
            let (a, b) = (poly[i], poly[(i + 1) % n]);
            a[0] * b[1] - b[0] * a[1]
        })
        .sum::<f64>()
        / 2.0
}

fn check_episode_fields(s: &Scene, p: &mut Vec<Problem>) {
    let mut seen = HashSet::new();
    for (i, e) in s.episodes.iter().enumerate() {
        let at = ItemPath::item("episodes", i);
        if let Some(why) = name_problem(&e.id) {
            p.push(Problem::new(
                at.clone().field("id"),
                format!("episode id {why}"),
                NAME_FIX,
            ));
        } else if !seen.insert(e.id.as_str()) {
            p.push(Problem::new(
                at.clone().field("id"),
                format!("duplicate episode id {:?}", e.id),
                "give every episode of the scene a unique id",
            ));
        }
        for (name, pose) in [("start", e.start), ("goal", e.goal)] {
            if !finite(&[pose.x, pose.y, pose.yaw_deg]) {
                p.push(Problem::new(
                    at.clone().field(name),
                    format!("{name} pose is not finite"),
                    "use finite numbers",
                ));
            }
        }
        match e.max_steps {
            Some(0) => p.push(Problem::new(
                at.field("max_steps"),
                "max_steps is 0",
                "allow at least one step, or omit it",
            )),
            Some(n) if n > MAX_EPISODE_STEPS => p.push(Problem::new(
                at.field("max_steps"),
                format!("max_steps is {n}, more than {MAX_EPISODE_STEPS}"),
                format!("allow at most {MAX_EPISODE_STEPS} steps"),
            )),
            _ => {}
        }
    }
}

fn check_episode_geometry(s: &Scene, cfg: &ValidateConfig, p: &mut Vec<Problem>) {
    if s.episodes.is_empty() {
        return;
    }
    let obs = obstacles(s);
    let grid = OccupancyGrid::build(s, &cfg.occupancy);
    let near_grid = s
        .episodes
        .iter()
        .any(|e| e.tier == crate::scene::Tier::Near)
        .then(|| near_grid(s, &cfg.occupancy));
    for (i, e) in s.episodes.iter().enumerate() {
        let at = ItemPath::item("episodes", i);
        let mut placed = true;
        for (name, pose) in [("start", e.start), ("goal", e.goal)] {
            if let Some(problem) =
                pose_problem(s, &obs, &cfg.footprint, pose, at.clone().field(name))
            {
                p.push(problem);
                placed = false;
            }
        }
        if !placed {
            continue;
        }
        if e.tier == crate::scene::Tier::Near {
            if let Some(why) = crate::scene::near_view_problem(e.start, e.goal) {
                p.push(Problem::new(
                    at.clone().field("goal"),
                    why,
                    "move the goal into the start view, or set tier = \"short\"",
                ));
            } else if !near_grid
                .as_ref()
                .is_some_and(|g| g.segment_free(e.start.xy(), e.goal.xy()))
            {
                p.push(Problem::new(
                    at.clone().field("goal"),
                    format!(
                        "the straight segment from start to goal passes within {} m of an obstacle",
                        crate::scene::NEAR_SEGMENT_CLEARANCE.max(cfg.occupancy.inflation)
                    ),
                    "a near goal needs a clear straight drive: move it, or set tier = \"short\"",
                ));
            }
        }
        match shortest_path(&grid, e.start.xy(), e.goal.xy()) {
            Ok(path) => {
                let (lo, hi) = e.tier.distance_range();
                if path.length < lo || path.length > hi {
                    let fix = match crate::scene::Tier::for_distance(path.length) {
                        Some(t) => format!("set tier = \"{}\" or move the goal", t.as_str()),
                        None => "move the goal so the distance falls in a tier".to_string(),
                    };
                    p.push(Problem::new(
                        at.field("tier"),
                        format!(
                            "geodesic distance {:.2} m is outside the {} tier's {lo}-{hi} m",
                            path.length,
                            e.tier.as_str()
                        ),
                        fix,
                    ));
                }
            }
            Err(err) => {
                let which = if err == PathError::StartBlocked {
                    "start"
                } else {
                    "goal"
                };
                p.push(Problem::new(
                    at.field(which),
                    format!("goal unreachable: {err} (robot clearance {} m)", cfg.occupancy.inflation),
                    format!(
                        "move the {which} into the free space of the start, or open a passage at least {:.2} m wide",
                        2.0 * cfg.occupancy.inflation
                    ),
                ));
            }
        }
    }
}

/// The grid a near episode's straight segment must be free on: obstacles
/// grown by [`crate::scene::NEAR_SEGMENT_CLEARANCE`] (or more, if the
/// validation grid grows them more).
pub fn near_grid(s: &Scene, occupancy: &crate::occupancy::OccupancyConfig) -> OccupancyGrid {
    let cfg = crate::occupancy::OccupancyConfig {
        inflation: occupancy
            .inflation
            .max(crate::scene::NEAR_SEGMENT_CLEARANCE),
        ..*occupancy
    };
    OccupancyGrid::build(s, &cfg)
}

/// Why the robot cannot stand at `pose`, if it cannot: outside the bounds or overlapping an obstacle.
pub fn pose_problem(
    s: &Scene,
    obs: &[Obstacle],
    fp: &Footprint,
    pose: Pose,
    at: ItemPath,
) -> Option<Problem> {
    let body = fp.at(pose.x, pose.y, pose.yaw(), 0.0);
    let where_ = format!("({:.2}, {:.2}, {:.0} deg)", pose.x, pose.y, pose.yaw_deg);
    if !body.inside_rect(s.bounds.min, s.bounds.max) {
        return Some(Problem::new(
            at,
            format!(
                "the robot's footprint at {where_} leaves the bounds {:?}..{:?}",
                s.bounds.min, s.bounds.max
            ),
            "move the pose inside the bounds, at least 0.6 m from their edges",
        ));
    }
    obs.iter().find(|o| o.shape.intersects(&body)).map(|o| {
        Problem::new(
            at,
            format!(
                "the robot's footprint ({} x {} m) at {where_} overlaps {}",
                fp.length, fp.width, o.source
            ),
            "move the pose into free space or turn it so the body clears the obstacle",
        )
    })
}
