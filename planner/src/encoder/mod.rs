//! Frozen encoders (paper section 3.2): a batch of RGB8 images to patch
//! features `[B, N, D]` with their grid shape. `pixels` (patch means),
//! `random-vit` (a fixed-seed untrained ViT, the honest lower baseline),
//! `tiny-dino` (the testbed's own DINO-trained ViT, `wmnav pretrain-encoder`,
//! shipped in models/tiny-dino), `tiny-dino-head` (tiny-dino under a learned
//! cost head, shipped in models/tiny-dino-head) and `dinov2-vits14` (DINOv2
//! ViT-S/14 from Meta's safetensors weights).

mod bicubic;
mod grid_pool;
mod head;
mod pixels;
mod pose;
mod vit;

use std::path::{Path, PathBuf};

use candle_core::{Device, Tensor};

pub use bicubic::bicubic_resize;
pub use grid_pool::pool_grid;
pub use head::{
    head_cells, head_fingerprint, head_path, head_spec, tiny_dino_head_path, HeadEncoder, HeadSpec,
    HEAD_CELLS, HEAD_ENCODERS,
};
pub use pixels::PixelsEncoder;
pub use pose::{PoseEncoder, POSE_DIM, POSE_GRID, POSE_POINTS};
pub use vit::{patchify, random_vit_weights, resize_positions, VitConfig, VitEncoder};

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
    #[error("unknown encoder {0:?}: use one of pixels, random-vit, tiny-dino, tiny-dino-head, tiny-dino-head-4x4, reach-vit, dinov2-vits14 (or the privileged pose)")]
    Unknown(String),
    /// The privileged `pose` encoder reads poses, not images.
    #[error("the pose encoder is privileged: it computes features from the true pose, not from images (`wmnav encode --encoder pose` reads the recorded poses; the wm agent reads the true state)")]
    Privileged,
    /// The DINOv2 weights file is missing.
    #[error(
        "DINOv2 weights not found at {}: download Meta's ViT-S/14 checkpoint (dinov2_vits14_pretrain.pth from \
         https://github.com/facebookresearch/dinov2, or facebook/dinov2-small converted to Meta's key layout), \
         save it as safetensors and pass --weights FILE or set WMNAV_DINOV2_WEIGHTS",
        .0.display()
    )]
    MissingWeights(PathBuf),
    /// The tiny-dino weights file is missing.
    #[error(
        "tiny-dino weights not found at {}: the repository ships them as models/tiny-dino/weights.safetensors \
         (run from the repository root), or make them with `wmnav pretrain-encoder --data DIR --out DIR` \
         and pass --weights DIR/weights.safetensors or set WMNAV_TINY_DINO_WEIGHTS",
        .0.display()
    )]
    MissingTinyDino(PathBuf),
    /// A head encoder's head file is missing.
    #[error(
        "{name}'s cost head not found at {}: the repository ships it as models/{name}/head.safetensors \
         (run from the repository root), or make one with `cargo run --release --example cost_head -- OUT.safetensors` \
         and pass --weights OUT.safetensors or set {var}",
        file.display()
    )]
    MissingHead {
        /// The encoder.
        name: &'static str,
        /// Its environment variable.
        var: &'static str,
        /// Where it was looked for.
        file: PathBuf,
    },
    /// The tiny-dino-head head file does not load or does not fit tiny-dino.
    #[error("{}: cannot use it as a cost head over tiny-dino: {message}", file.display())]
    Head {
        /// The file.
        file: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// The reach-vit weights file is missing.
    #[error(
        "reach-vit weights not found at {}: the repository ships them as models/reach-vit/weights.safetensors \
         (run from the repository root), or make them with `wmnav train-reach-encoder --data DIR --out DIR` \
         and pass --weights DIR/weights.safetensors or set WMNAV_REACH_VIT_WEIGHTS",
        .0.display()
    )]
    MissingReachVit(PathBuf),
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
    /// Identifies the weights: two encoders with the same fingerprint give the
    /// same features. Stored with feature caches and trained models, so stale
    /// ones are noticed.
    fn fingerprint(&self) -> String {
        self.name()
    }
    /// Patch features of a batch; the ViT encoders layer-normalise them over D (paper section 3.2).
    fn encode(&self, batch: &ImageBatch<'_>) -> Result<Features, EncoderError>;
}

const FNV_OFFSET: u64 = 0xcbf2_9ce4_8422_2325;

/// 64-bit FNV-1a of `bytes` continued from state `h` (start at the offset basis).
fn fnv1a(h: u64, bytes: &[u8]) -> u64 {
    bytes
        .iter()
        .fold(h, |h, &b| (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3))
}

/// 64-bit FNV-1a of a byte string, in hex (the weights files' fingerprints).
pub fn fingerprint_bytes(bytes: &[u8]) -> String {
    format!("{:016x}", fnv1a(FNV_OFFSET, bytes))
}

/// A 64-bit FNV-1a hash of named tensors (sorted by name, f32 bits), in hex.
pub fn fingerprint_tensors(
    w: &std::collections::HashMap<String, Tensor>,
) -> candle_core::Result<String> {
    let mut names: Vec<&String> = w.keys().collect();
    names.sort();
    let mut h = FNV_OFFSET;
    let mut eat = |bytes: &[u8]| h = fnv1a(h, bytes);
    for n in names {
        eat(n.as_bytes());
        let v: Vec<f32> = w[n]
            .to_dtype(candle_core::DType::F32)?
            .flatten_all()?
            .to_vec1()?;
        for x in v {
            eat(&x.to_bits().to_le_bytes());
        }
    }
    Ok(format!("{h:016x}"))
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
pub const ENCODER_NAMES: [&str; 7] = [
    "pixels",
    "random-vit",
    "tiny-dino",
    "tiny-dino-head",
    "tiny-dino-head-4x4",
    "reach-vit",
    "dinov2-vits14",
];

/// Where `tiny-dino`'s weights are looked for when no file is given:
/// `$WMNAV_TINY_DINO_WEIGHTS`, then `models/tiny-dino/weights.safetensors`
/// under the working directory, then under the repository this was built from.
pub fn tiny_dino_weights_path() -> PathBuf {
    shipped_weights_path("WMNAV_TINY_DINO_WEIGHTS", "tiny-dino")
}

/// Where `reach-vit`'s weights are looked for when no file is given, as
/// [`tiny_dino_weights_path`]: `$WMNAV_REACH_VIT_WEIGHTS`, then
/// `models/reach-vit/weights.safetensors`.
pub fn reach_vit_weights_path() -> PathBuf {
    shipped_weights_path("WMNAV_REACH_VIT_WEIGHTS", "reach-vit")
}

fn shipped_weights_path(var: &str, name: &str) -> PathBuf {
    if let Some(p) = std::env::var_os(var) {
        return PathBuf::from(p);
    }
    let rel = PathBuf::from(format!("models/{name}/weights.safetensors"));
    let rel = rel.as_path();
    if rel.exists() {
        return rel.to_path_buf();
    }
    let built = Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join(rel);
    if built.exists() {
        built
    } else {
        rel.to_path_buf()
    }
}

/// Reads a safetensors file of ViT weights.
fn read_weights(
    path: &Path,
    device: &Device,
) -> Result<std::collections::HashMap<String, Tensor>, EncoderError> {
    candle_core::safetensors::load(path, device).map_err(|e| EncoderError::Layout {
        file: path.to_path_buf(),
        message: e.to_string(),
    })
}

/// Builds an encoder by name. `weights` is the weights file (for
/// `dinov2-vits14` default `$WMNAV_DINOV2_WEIGHTS`, then
/// `models/dinov2_vits14.safetensors`; for `tiny-dino-head` and `tiny-dino-head-4x4` the head file).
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
            let w = read_weights(&path, device)?;
            Ok(Box::new(VitEncoder::from_weights(
                "dinov2-vits14",
                w,
                224,
                device,
                Some(&path),
            )?))
        }
        "tiny-dino" => {
            let path = weights.map_or_else(tiny_dino_weights_path, Path::to_path_buf);
            if !path.exists() {
                return Err(EncoderError::MissingTinyDino(path));
            }
            let w = read_weights(&path, device)?;
            Ok(Box::new(VitEncoder::at_trained_size(
                "tiny-dino",
                w,
                device,
                Some(&path),
            )?))
        }
        "tiny-dino-head" | "tiny-dino-head-4x4" => {
            // `weights` names the head; tiny-dino comes from its own place.
            let spec = head_spec(name).expect("a head encoder's name");
            let path = weights.map_or_else(|| head_path(spec.name), Path::to_path_buf);
            if !path.exists() {
                return Err(EncoderError::MissingHead {
                    name: spec.name,
                    var: spec.env,
                    file: path,
                });
            }
            let base = load_encoder("tiny-dino", None, device)?;
            Ok(Box::new(HeadEncoder::new(spec.name, base, &path)?))
        }
        "reach-vit" => {
            let path = weights.map_or_else(reach_vit_weights_path, Path::to_path_buf);
            if !path.exists() {
                return Err(EncoderError::MissingReachVit(path));
            }
            let w = read_weights(&path, device)?;
            Ok(Box::new(VitEncoder::at_trained_size(
                "reach-vit",
                w,
                device,
                Some(&path),
            )?))
        }
        "pose" => Err(EncoderError::Privileged),
        other => Err(EncoderError::Unknown(other.to_string())),
    }
}
