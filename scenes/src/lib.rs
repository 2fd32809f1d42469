//! Scene files for wmnav: the versioned TOML format, its validation, the
//! occupancy grid and shortest paths of a scene, and the procedural generators.
//!
//! Geometry that validation and generation both need (obstacle shapes, the
//! robot footprint, occupancy, A*) lives here rather than in `sim`, so that a
//! scene can be checked and generated without a physics engine.
//!
//! Load and validate a library scene, then plan the geodesic of one of its
//! episodes on the occupancy grid:
//!
//! ```
//! use wmnav_scenes::{load_scene, shortest_path, OccupancyGrid, ValidateConfig};
//!
//! let file = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("library/office.toml");
//! let scene = load_scene(&file, &ValidateConfig::default()).expect("a valid scene");
//! let episode = &scene.episodes[0];
//! let grid = OccupancyGrid::build(&scene, &Default::default());
//! let path = shortest_path(
//!     &grid,
//!     [episode.start.x, episode.start.y],
//!     [episode.goal.x, episode.goal.y],
//! )
//! .expect("the episode is reachable");
//! assert!(path.length >= 0.0);
//! ```

pub mod colour;
pub mod footprint;
pub mod generate;
pub mod geometry;
pub mod load;
pub mod occupancy;
pub mod pose2;
pub mod problem;
pub mod scene;
pub mod shortest_path;
pub mod validate;

pub use colour::Colour;
pub use footprint::Footprint;
pub use load::{load_scene, parse_scene, LoadSceneError, LocatedProblem, Location};
pub use occupancy::{OccupancyConfig, OccupancyGrid};
pub use pose2::Pose2;
pub use problem::{ItemPath, Problem};
pub use scene::*;
pub use shortest_path::{shortest_path, GeodesicPath, PathError};
pub use validate::{name_problem, task_problem, validate, ValidateConfig};
