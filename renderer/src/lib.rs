//! Off-screen wgpu renderer for wmnav: first-person RGB views of the robot's
//! camera (batched), goal images, and top-down maps with trajectories drawn
//! on them. It never opens a window: backends are chosen explicitly (Vulkan,
//! Metal, DX12) so no display server is probed, and on machines without a
//! GPU it runs on Mesa's lavapipe software Vulkan driver.
//!
//! The renderer only reads scenes; it never simulates.
//!
//! Render an episode's goal image off-screen:
//!
//! ```
//! use wmnav_renderer::{CameraConfig, Renderer, RendererConfig};
//! use wmnav_scenes::{load_scene, ValidateConfig};
//!
//! let file = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenes/library/office.toml");
//! let scene = load_scene(&file, &ValidateConfig::default()).unwrap();
//! let mut renderer = Renderer::new(RendererConfig::default()).unwrap();
//! renderer.upload_scene(&scene);
//! let goal = renderer.render_goal(&scene.episodes[0], &CameraConfig::default()).unwrap();
//! assert_eq!((goal.width, goal.height), (96, 96));
//! assert!(goal.data.iter().any(|&v| v != goal.data[0]), "not a blank image");
//! ```

pub mod camera;
pub mod gpu;
pub mod image;
pub mod mesh;
pub mod noise;
pub mod renderer;
pub mod topdown;

pub use camera::CameraConfig;
pub use gpu::{AdapterReport, BackendChoice, CreateRendererError};
pub use image::{ImageFileError, RgbImage};
pub use noise::SensorNoise;
pub use renderer::{BatchLayout, RenderError, Renderer, RendererConfig};
pub use topdown::TopDownMap;
