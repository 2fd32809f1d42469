//! Frozen encoders (paper section 3.2): a batch of RGB8 images to patch
//! features `[B, N, D]` with their grid shape. `pixels` (patch means),
//! `random-vit` (a fixed-seed untrained ViT, the honest lower baseline) and
//! `dinov2-vits14` (DINOv2 ViT-S/14 from Meta's safetensors weights).

mod bicubic;
mod pixels;
mod vit;

use std::path::{Path, PathBuf};

use candle_core::{Device, Tensor};

pub use bicubic::bicubic_resize;
pub use pixels::PixelsEncoder;
pub use vit::{random_vit_weights, VitConfig, VitEncoder};

/// A batch of RGB8 images of one size, row-major, `B * height * width * 3` bytes.
#[derive(Clone, Copy, Debug)]
pub struct ImageBatch<'a> {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// The pixels.
    pub data: &'a [u8],
}

impl ImageBatch<'_> {
    /// Images in the batch.
    pub fn len(&self) -> usize {
        self.data.len() / (self.width as usize * self.height as usize * 3).max(1)
    }
    /// Whether the batch is empty.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// Patch features of a batch.
#[derive(Clone, Debug)]
pub struct Features {
    /// `[B, N, D]`, f32.
    pub tokens: Tensor,
    /// Patch grid (rows, cols); N = rows * cols.
    pub grid: (usize, usize),
}

/// Why an encoder could not be built or run.
#[derive(Debug, thiserror::Error)]
pub enum EncoderError {
    /// Unknown encoder name.
    #[error("unknown encoder {0:?}: use one of pixels, random-vit, dinov2-vits14")]
    Unknown(String),
    /// The DINOv2 weights file is missing.
    #[error(
        "DINOv2 weights not found at {}: download Meta's ViT-S/14 checkpoint (dinov2_vits14_pretrain.pth from \
         https://github.com/facebookresearch/dinov2, or facebook/dinov2-small converted to Meta's key layout), \
         save it as safetensors and pass --weights FILE or set WMNAV_DINOV2_WEIGHTS",
        .0.display()
    )]
    MissingWeights(PathBuf),
    /// The weights file does not have the expected layout.
    #[error("{}: not a DINOv2 checkpoint in Meta's layout: {message}", file.display())]
    Layout {
        /// The file.
        file: PathBuf,
        /// What is missing or wrong.
        message: String,
    },
    /// The images cannot be encoded.
    #[error("cannot encode images of {width} x {height}: {message}")]
    Input {
        /// Width.
        width: u32,
        /// Height.
        height: u32,
        /// Why.
        message: String,
    },
    /// A tensor operation failed.
    #[error("tensor operation failed: {0}")]
    Candle(#[from] candle_core::Error),
}

/// A frozen image encoder.
pub trait Encoder: Send + Sync {
    /// Its name, as stored with feature caches.
    fn name(&self) -> String;
    /// Feature dimension D.
    fn dim(&self) -> usize;
    /// Patch features of a batch; the ViT encoders layer-normalise them over D (paper section 3.2).
    fn encode(&self, batch: &ImageBatch<'_>) -> Result<Features, EncoderError>;
}

/// Layer normalisation over the last dimension without affine parameters
/// (eps 1e-6): how every encoder's features are normalised before use.
pub fn normalise_features(x: &Tensor) -> candle_core::Result<Tensor> {
    let mean = x.mean_keepdim(candle_core::D::Minus1)?;
    let xc = x.broadcast_sub(&mean)?;
    let var = xc.sqr()?.mean_keepdim(candle_core::D::Minus1)?;
    xc.broadcast_div(&(var + 1e-6)?.sqrt()?)
}

/// The names `load_encoder` accepts.
pub const ENCODER_NAMES: [&str; 3] = ["pixels", "random-vit", "dinov2-vits14"];

/// Builds an encoder by name. `weights` is the DINOv2 safetensors file
/// (default: `$WMNAV_DINOV2_WEIGHTS`, then `models/dinov2_vits14.safetensors`).
pub fn load_encoder(
    name: &str,
    weights: Option<&Path>,
    device: &Device,
) -> Result<Box<dyn Encoder>, EncoderError> {
    match name {
        "pixels" => Ok(Box::new(PixelsEncoder::new(8, device.clone()))),
        "random-vit" => {
            let cfg = VitConfig::random_vit();
            let w = random_vit_weights(&cfg, 0, device)?;
            Ok(Box::new(VitEncoder::from_weights(
                "random-vit",
                w,
                cfg.image_size,
                device,
                None,
            )?))
        }
        "dinov2-vits14" => {
            let path = weights.map(Path::to_path_buf).unwrap_or_else(|| {
                std::env::var_os("WMNAV_DINOV2_WEIGHTS").map_or_else(
                    || PathBuf::from("models/dinov2_vits14.safetensors"),
                    PathBuf::from,
                )
            });
            if !path.exists() {
                return Err(EncoderError::MissingWeights(path));
            }
            let w = candle_core::safetensors::load(&path, device).map_err(|e| {
                EncoderError::Layout {
                    file: path.clone(),
                    message: e.to_string(),
                }
            })?;
            Ok(Box::new(VitEncoder::from_weights(
                "dinov2-vits14",
                w,
                224,
                device,
                Some(&path),
            )?))
        }
        other => Err(EncoderError::Unknown(other.to_string())),
    }
}
