//! The in-memory scene: the typed form of one `wmnav-scene/1` TOML file.
//!
//! Every struct rejects unknown fields, so a typo in a file is an error with
//! its line and column rather than a silently ignored key. Angles in files are
//! degrees (`yaw_deg`), everything else is SI (metres).

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::colour::Colour;

/// The format tag every scene file starts with.
pub const SCENE_FORMAT: &str = "wmnav-scene/1";

/// One scene: geometry, appearance, task thresholds and episodes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scene {
    /// Always [`SCENE_FORMAT`]; a file with another value is refused.
    pub format: String,
    /// Short stable name; seeds of everything random in an episode derive from it.
    pub name: String,
    /// Indoor scenes get a ceiling, outdoor scenes a sky.
    pub kind: SceneKind,
    /// Free text for people.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub description: String,
    /// The playable rectangle; the simulator walls it in.
    pub bounds: Bounds,
    /// Material of the ground outside every floor region.
    pub floor: String,
    /// Material of the ceiling (indoor scenes only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ceiling: Option<String>,
    /// Sky gradient and lights.
    #[serde(default)]
    pub lighting: Lighting,
    /// Task thresholds; each field may be overridden per file.
    #[serde(default)]
    pub task: TaskThresholds,
    /// Named materials, referenced by every drawn element.
    pub materials: BTreeMap<String, Material>,
    /// Wall segments (collide, drawn).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub walls: Vec<Wall>,
    /// Oriented boxes: furniture, buildings, benches (collide, drawn).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub boxes: Vec<BoxObstacle>,
    /// Upright cylinders: trees, pillars, posts (collide, drawn).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub cylinders: Vec<Cylinder>,
    /// Visual-only rectangles: posters, signs (drawn, never collide).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub landmarks: Vec<Landmark>,
    /// Floor polygons drawn over the base floor: paths, grass, carpet.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub floors: Vec<FloorRegion>,
    /// Navigation episodes in this scene.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub episodes: Vec<Episode>,
}

/// Indoor or outdoor.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SceneKind {
    /// Rooms and corridors under a ceiling.
    Indoor,
    /// Open ground under a sky.
    Outdoor,
}

impl SceneKind {
    /// The lowercase name used in files and on the command line.
    pub fn as_str(self) -> &'static str {
        match self {
            SceneKind::Indoor => "indoor",
            SceneKind::Outdoor => "outdoor",
        }
    }
}

/// An axis-aligned rectangle on the floor, in metres.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Bounds {
    /// Lower-left corner (x, y).
    pub min: [f64; 2],
    /// Upper-right corner (x, y).
    pub max: [f64; 2],
}

impl Bounds {
    /// Width along x.
    pub fn width(&self) -> f64 {
        self.max[0] - self.min[0]
    }
    /// Depth along y.
    pub fn depth(&self) -> f64 {
        self.max[1] - self.min[1]
    }
    /// Whether a point lies inside (boundary included).
    pub fn contains(&self, p: [f64; 2]) -> bool {
        p[0] >= self.min[0] && p[0] <= self.max[0] && p[1] >= self.min[1] && p[1] <= self.max[1]
    }
}

/// A base colour plus a procedural pattern, evaluated by the renderer.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Material {
    /// Base colour, `"#rrggbb"` (sRGB).
    pub colour: Colour,
    /// Second colour of the pattern; defaults to a darker base colour.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub secondary: Option<Colour>,
    /// Procedural pattern.
    #[serde(default)]
    pub pattern: Pattern,
    /// Pattern period in metres (checker square, stripe width, brick height, noise cell).
    #[serde(default = "default_pattern_scale")]
    pub scale: f64,
}

fn default_pattern_scale() -> f64 {
    0.5
}

impl Material {
    /// A solid material of one colour.
    pub fn solid(colour: Colour) -> Self {
        Material {
            colour,
            secondary: None,
            pattern: Pattern::Solid,
            scale: default_pattern_scale(),
        }
    }
    /// A patterned material.
    pub fn patterned(colour: Colour, secondary: Colour, pattern: Pattern, scale: f64) -> Self {
        Material {
            colour,
            secondary: Some(secondary),
            pattern,
            scale,
        }
    }
    /// The pattern's second colour, explicit or derived.
    pub fn secondary_colour(&self) -> Colour {
        self.secondary.unwrap_or_else(|| self.colour.scaled(0.6))
    }
}

/// Procedural surface patterns.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Pattern {
    /// One colour.
    #[default]
    Solid,
    /// Two-colour checkerboard.
    Checker,
    /// Vertical stripes on walls, stripes along x on floors.
    Stripes,
    /// Running-bond bricks with mortar in the secondary colour.
    Bricks,
    /// Value noise between the two colours.
    Noise,
}

/// Directional sun, ambient light and the sky gradient.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Lighting {
    /// Direction the light comes *from* (x, y, z; z up); normalised by the renderer.
    #[serde(default = "default_sun_direction")]
    pub sun_direction: [f64; 3],
    /// Directional light intensity.
    #[serde(default = "default_sun_intensity")]
    pub sun_intensity: f64,
    /// Ambient light intensity.
    #[serde(default = "default_ambient")]
    pub ambient: f64,
    /// Sky colour straight up (outdoor).
    #[serde(default = "default_sky_zenith")]
    pub sky_zenith: Colour,
    /// Sky colour at the horizon (outdoor).
    #[serde(default = "default_sky_horizon")]
    pub sky_horizon: Colour,
}

fn default_sun_direction() -> [f64; 3] {
    [0.4, 0.3, 0.85]
}
fn default_sun_intensity() -> f64 {
    0.7
}
fn default_ambient() -> f64 {
    0.45
}
fn default_sky_zenith() -> Colour {
    Colour::rgb(0x4a, 0x7f, 0xc8)
}
fn default_sky_horizon() -> Colour {
    Colour::rgb(0xcf, 0xe0, 0xf0)
}

impl Default for Lighting {
    fn default() -> Self {
        Lighting {
            sun_direction: default_sun_direction(),
            sun_intensity: default_sun_intensity(),
            ambient: default_ambient(),
            sky_zenith: default_sky_zenith(),
            sky_horizon: default_sky_horizon(),
        }
    }
}

/// When an episode counts as a success and when it ends (DESIGN.md "Episodes and scoring").
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TaskThresholds {
    /// Success when the robot ends within this distance of the goal position (metres).
    #[serde(default = "default_success_distance")]
    pub success_distance: f64,
    /// ... and within this heading error of the goal yaw (degrees).
    #[serde(default = "default_success_heading_deg")]
    pub success_heading_deg: f64,
    /// Whether the first collision ends the episode.
    #[serde(default = "default_end_on_collision")]
    pub end_on_collision: bool,
    /// Whether reaching the goal region ends the episode (DESIGN.md). With
    /// `false` only STOP, a collision or the step limit end it, and success
    /// asks the agent to STOP inside the region: a test of its STOP.
    #[serde(default = "default_end_on_success")]
    pub end_on_success: bool,
}

fn default_end_on_success() -> bool {
    true
}

fn default_success_distance() -> f64 {
    0.5
}
fn default_success_heading_deg() -> f64 {
    30.0
}
fn default_end_on_collision() -> bool {
    true
}

impl Default for TaskThresholds {
    fn default() -> Self {
        TaskThresholds {
            success_distance: default_success_distance(),
            success_heading_deg: default_success_heading_deg(),
            end_on_collision: default_end_on_collision(),
            end_on_success: default_end_on_success(),
        }
    }
}

/// A straight wall: a segment extruded to `height` with `thickness`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Wall {
    /// Start point of the centre line.
    pub from: [f64; 2],
    /// End point of the centre line.
    pub to: [f64; 2],
    /// Thickness in metres.
    #[serde(default = "default_wall_thickness")]
    pub thickness: f64,
    /// Height in metres.
    #[serde(default = "default_wall_height")]
    pub height: f64,
    /// Material of the face on the left of `from -> to` (and of both faces unless `back_material` is set).
    pub material: String,
    /// Material of the face on the right of `from -> to`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub back_material: Option<String>,
}

fn default_wall_thickness() -> f64 {
    0.15
}
fn default_wall_height() -> f64 {
    2.5
}

impl Wall {
    /// Length of the centre line.
    pub fn length(&self) -> f64 {
        (self.to[0] - self.from[0]).hypot(self.to[1] - self.from[1])
    }
}

/// An oriented box standing on the floor.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoxObstacle {
    /// Centre on the floor (x, y).
    pub center: [f64; 2],
    /// Full extent along the box's own x and y axes.
    pub size: [f64; 2],
    /// Rotation about z, degrees counter-clockwise.
    #[serde(default)]
    pub yaw_deg: f64,
    /// Height in metres.
    pub height: f64,
    /// Material name.
    pub material: String,
}

/// An upright cylinder (a trunk, a pillar), optionally crowned (a tree).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Cylinder {
    /// Centre on the floor.
    pub center: [f64; 2],
    /// Radius of the trunk; the collider.
    pub radius: f64,
    /// Height of the trunk.
    pub height: f64,
    /// Material of the trunk.
    pub material: String,
    /// Optional crown drawn on top (visual only above the robot).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub crown: Option<Crown>,
}

/// A tree crown: a sphere-like shape centred above the trunk.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Crown {
    /// Horizontal radius.
    pub radius: f64,
    /// Vertical extent.
    pub height: f64,
    /// Material.
    pub material: String,
}

/// A visual-only rectangle (poster, sign) standing upright.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Landmark {
    /// Centre of the rectangle on the floor plan.
    pub center: [f64; 2],
    /// Direction the visible face looks towards, degrees.
    pub yaw_deg: f64,
    /// Width in metres.
    pub width: f64,
    /// Height in metres.
    pub height: f64,
    /// Height of the bottom edge above the floor.
    #[serde(default)]
    pub elevation: f64,
    /// Material.
    pub material: String,
}

/// What a floor region is, for people and for reports.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum FloorKind {
    /// A walkway or road.
    Path,
    /// Lawn.
    Grass,
    /// Indoor carpet or rug.
    Carpet,
    /// Tiles, concrete, asphalt, anything else.
    Other,
}

/// A polygon on the floor drawn with its own material.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FloorRegion {
    /// What it is.
    pub kind: FloorKind,
    /// Simple polygon, at least three vertices.
    pub polygon: Vec<[f64; 2]>,
    /// Material.
    pub material: String,
}

/// A pose on the floor as written in files.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Pose {
    /// x in metres.
    pub x: f64,
    /// y in metres.
    pub y: f64,
    /// Heading, degrees counter-clockwise from +x.
    pub yaw_deg: f64,
}

impl Pose {
    /// A pose from metres and degrees.
    pub fn new(x: f64, y: f64, yaw_deg: f64) -> Self {
        Pose { x, y, yaw_deg }
    }
    /// Heading in radians.
    pub fn yaw(&self) -> f64 {
        self.yaw_deg.to_radians()
    }
    /// Position.
    pub fn xy(&self) -> [f64; 2] {
        [self.x, self.y]
    }
}

/// Episode difficulty tier by geodesic start-goal distance (DESIGN.md "Episodes and scoring").
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Tier {
    /// Goal 2-6 m away: the paper's regime, within a few planning horizons.
    Short,
    /// Goal 6-25 m away.
    Long,
    /// Goal 1-3 m away in plain view: the straight segment from start to
    /// goal is clear and the goal's view overlaps the start view
    /// ([`near_view_problem`]); the regime of the paper's robot trials, where
    /// the goal image shares what the robot sees.
    Near,
}

/// Largest bearing of the goal position off the start heading for a near
/// episode (degrees): inside the 90 deg camera's field of view with a
/// 5 deg margin, so the goal spot is in the first frame.
pub const NEAR_MAX_BEARING_DEG: f64 = 40.0;
/// Largest difference between the start and goal headings of a near episode
/// (degrees): the two views look the same way, so they overlap.
pub const NEAR_MAX_HEADING_DIFF_DEG: f64 = 90.0;

/// Clearance the straight start-goal segment of a near episode keeps from
/// every obstacle (m): the oracle's planning clearance, wider than the
/// validation grid's 0.45 m, so the drive is straight for every planner.
pub const NEAR_SEGMENT_CLEARANCE: f64 = PLANNING_CLEARANCE;

/// The oracle's planning clearance, m: its grid grows obstacles by this, so
/// its path keeps the body's corners off the walls, and a robot centred on
/// a free cell can turn in place (the Husky's half diagonal is 0.598 m).
/// Sampled episodes must be drivable at this clearance (start, goal and a
/// path between them), so the upper-bound agent can finish every one.
pub const PLANNING_CLEARANCE: f64 = 0.6;

/// Why a start/goal pair is not a near episode's, if it is not: the goal
/// position must lie within [`NEAR_MAX_BEARING_DEG`] of the start heading
/// and the goal heading within [`NEAR_MAX_HEADING_DIFF_DEG`] of it. (The
/// clear straight segment, [`NEAR_SEGMENT_CLEARANCE`] from every obstacle,
/// is checked on an occupancy grid by the validator and the sampler; the
/// distance by the tier's range.)
pub fn near_view_problem(start: Pose, goal: Pose) -> Option<String> {
    let bearing = (goal.y - start.y).atan2(goal.x - start.x).to_degrees();
    let off = wrap_deg(bearing - start.yaw_deg).abs();
    if off > NEAR_MAX_BEARING_DEG {
        return Some(format!(
            "the goal lies {off:.0} deg off the start heading (a near goal must be within {NEAR_MAX_BEARING_DEG} deg, in the first view)"
        ));
    }
    let turn = wrap_deg(goal.yaw_deg - start.yaw_deg).abs();
    if turn > NEAR_MAX_HEADING_DIFF_DEG {
        return Some(format!(
            "the goal heading differs from the start heading by {turn:.0} deg (at most {NEAR_MAX_HEADING_DIFF_DEG} deg for a near goal, so the views overlap)"
        ));
    }
    None
}

/// An angle in radians wrapped to (-pi, pi].
pub fn wrap_angle(a: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    let w = (a + PI).rem_euclid(TAU) - PI;
    if w <= -PI {
        w + TAU
    } else {
        w
    }
}

/// An angle in degrees wrapped to (-180, 180].
pub fn wrap_deg(d: f64) -> f64 {
    let w = (d + 180.0).rem_euclid(360.0) - 180.0;
    if w == -180.0 {
        180.0
    } else {
        w
    }
}

impl Tier {
    /// Every tier, in file order (near last: it was added after the others).
    pub const ALL: [Tier; 3] = [Tier::Short, Tier::Long, Tier::Near];

    /// Geodesic distance range, metres, inclusive.
    pub fn distance_range(self) -> (f64, f64) {
        match self {
            Tier::Short => (2.0, 6.0),
            Tier::Long => (6.0, 25.0),
            Tier::Near => (1.0, 3.0),
        }
    }
    /// Step limit used when an episode gives none: room for detours and turns at 0.5 s per step
    /// (near: 10 s for at most 3 m and a 90 deg turn; the oracle needs 2-6 steps).
    pub fn default_max_steps(self) -> u32 {
        match self {
            Tier::Short => 60,
            Tier::Long => 200,
            Tier::Near => 20,
        }
    }
    /// The lowercase name used in files.
    pub fn as_str(self) -> &'static str {
        match self {
            Tier::Short => "short",
            Tier::Long => "long",
            Tier::Near => "near",
        }
    }
    /// The tier a geodesic distance falls in, if any (short or long first; near
    /// only below 2 m, since near also asks for a clear view).
    pub fn for_distance(d: f64) -> Option<Tier> {
        Tier::ALL.into_iter().find(|t| {
            let (lo, hi) = t.distance_range();
            d >= lo && d <= hi
        })
    }
}

/// One navigation episode.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Episode {
    /// Unique within the scene.
    pub id: String,
    /// Difficulty tier; must match the geodesic distance.
    pub tier: Tier,
    /// Where the robot starts.
    pub start: Pose,
    /// Where the goal image is taken and the robot must end.
    pub goal: Pose,
    /// Step limit (0.5 s each); defaults by tier.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_steps: Option<u32>,
}

impl Episode {
    /// The step limit, explicit or the tier's default.
    pub fn step_limit(&self) -> u32 {
        self.max_steps
            .unwrap_or_else(|| self.tier.default_max_steps())
    }
}

impl Scene {
    /// An empty scene with the given name, kind and bounds, one grey floor material and default lighting.
    pub fn new(name: &str, kind: SceneKind, bounds: Bounds) -> Self {
        let mut materials = BTreeMap::new();
        materials.insert(
            "floor".to_string(),
            Material::solid(Colour::rgb(0x80, 0x80, 0x80)),
        );
        let ceiling = (kind == SceneKind::Indoor).then(|| {
            materials.insert(
                "ceiling".to_string(),
                Material::solid(Colour::rgb(0xe8, 0xe8, 0xe4)),
            );
            "ceiling".to_string()
        });
        Scene {
            format: SCENE_FORMAT.to_string(),
            name: name.to_string(),
            kind,
            description: String::new(),
            bounds,
            floor: "floor".to_string(),
            ceiling,
            lighting: Lighting::default(),
            task: TaskThresholds::default(),
            materials,
            walls: Vec::new(),
            boxes: Vec::new(),
            cylinders: Vec::new(),
            landmarks: Vec::new(),
            floors: Vec::new(),
            episodes: Vec::new(),
        }
    }

    /// The scene as TOML text, the way it is written to files: episodes last,
    /// one compact block each.
    pub fn to_toml(&self) -> String {
        let mut rest = self.clone();
        rest.episodes.clear();
        // Serialising plain structs of numbers, strings and maps cannot fail.
        let body = toml::to_string_pretty(&rest).expect("scene serialises to TOML");
        format!(
            "# wmnav scene file: see docs/scene-format.md\n{body}\n{}",
            episodes_to_toml(&self.episodes)
        )
    }

    /// Number of colliding obstacles (walls, boxes, cylinders).
    pub fn obstacle_count(&self) -> usize {
        self.walls.len() + self.boxes.len() + self.cylinders.len()
    }

    /// The episode with this id.
    pub fn episode(&self, id: &str) -> Option<&Episode> {
        self.episodes.iter().find(|e| e.id == id)
    }
}

fn toml_float(v: f64) -> String {
    if v.is_nan() {
        "nan".to_string()
    } else if v.is_infinite() {
        if v > 0.0 {
            "inf".to_string()
        } else {
            "-inf".to_string()
        }
    } else {
        // Debug prints the shortest text that reads back to the same f64, always with a point.
        format!("{v:?}")
    }
}

fn pose_toml(p: &Pose) -> String {
    format!(
        "{{ x = {}, y = {}, yaw_deg = {} }}",
        toml_float(p.x),
        toml_float(p.y),
        toml_float(p.yaw_deg)
    )
}

/// Episodes as `[[episodes]]` blocks with inline poses, the compact form people read.
pub fn episodes_to_toml(episodes: &[Episode]) -> String {
    let mut out = String::new();
    for e in episodes {
        out.push_str("[[episodes]]\n");
        // Debug-quoting is valid TOML for ids of printable characters.
        out.push_str(&format!(
            "id = {:?}\ntier = \"{}\"\n",
            e.id,
            e.tier.as_str()
        ));
        out.push_str(&format!(
            "start = {}\ngoal = {}\n",
            pose_toml(&e.start),
            pose_toml(&e.goal)
        ));
        if let Some(m) = e.max_steps {
            out.push_str(&format!("max_steps = {m}\n"));
        }
        out.push('\n');
    }
    out
}
