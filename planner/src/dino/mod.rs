//! Self-distillation with no labels (DINO; Caron et al. 2021), to train the
//! testbed's own DINO-family encoder, `tiny-dino`, on recorded frames: a
//! student ViT and a teacher that is its exponential moving average, the
//! teacher's outputs centred and sharpened, multi-crop views, and the
//! cross-entropy between teacher and student distributions. The trained
//! teacher's backbone is saved in DINOv2's layout and then used frozen, as
//! every encoder (`encoder::VitEncoder`).

pub mod augment;
pub mod config;
pub mod loss;
pub mod net;
pub mod trainer;

pub use config::{BackboneConfig, Centering, CropConfig, DinoConfig, HeadConfig, HeadInput};
pub use trainer::{DinoState, DinoStep, DinoTrainer, FrameSet, FrameSource};
