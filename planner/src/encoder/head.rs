//! `tiny-dino-head`: tiny-dino's tokens pooled to 2 x 2 cells (or the
//! square grid the head's width implies: 4 x 4 for `W` `[128, 2048]`), concatenated
//! and projected by a learned cost head `W` (`crate::cost_head`, trained by
//! `examples/cost_head.rs` so that `1 - cos(W x, W goal)` follows the
//! distance between the poses two frames were taken at). One token of
//! `W`'s output width per frame: a predictor on these features predicts
//! only what the goal cost reads (docs/table1.md "A predictor in the cost
//! head's space"). Not the paper's encoder; the ViT under it is frozen and
//! the head is trained on recorded frames with their poses as labels
//! (odometry on a real robot), never an input.

use std::path::{Path, PathBuf};

use candle_core::{DType, Tensor};

use super::{pool_grid, Encoder, EncoderError, Features, ImageBatch};
use crate::cost_head::CostHead;

/// The cells the shipped head (models/tiny-dino-head) reads.
pub const HEAD_CELLS: (usize, usize) = (2, 2);

/// A head encoder over tiny-dino: its name, the environment variable that
/// overrides its file (`models/<name>/head.safetensors` otherwise) and the
/// cells its head must read (`None`: any square grid, read from the
/// head's width).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct HeadSpec {
    /// The encoder name, as stored with caches and models.
    pub name: &'static str,
    /// The variable naming its head file.
    pub env: &'static str,
    /// The cells its head reads, where fixed.
    pub cells: Option<(usize, usize)>,
}

/// The head encoders: `tiny-dino-head` (models/tiny-dino-head reads
/// [`HEAD_CELLS`]; another head of any square grid through `--weights` or
/// its variable) and `tiny-dino-head-4x4` (4 x 4 cells only).
pub const HEAD_ENCODERS: [HeadSpec; 2] = [
    HeadSpec {
        name: "tiny-dino-head",
        env: "WMNAV_TINY_DINO_HEAD",
        cells: None,
    },
    HeadSpec {
        name: "tiny-dino-head-4x4",
        env: "WMNAV_TINY_DINO_HEAD_4X4",
        cells: Some((4, 4)),
    },
];

impl HeadSpec {
    /// The cells a head of input width `inp` over features of width `dim`
    /// reads under this encoder ([`head_cells`]), refused where the
    /// encoder's cells are fixed and the head reads others.
    pub fn cells_of(&self, inp: usize, dim: usize) -> Result<(usize, usize), String> {
        let cells = head_cells(inp, dim)?;
        match self.cells {
            Some(want) if want != cells => Err(format!(
                "{} reads {} x {} cells but this head reads {} x {}; pass a head trained \
                 with COST_HEAD_GRID={} (examples/cost_head.rs) or use the encoder tiny-dino-head",
                self.name, want.0, want.1, cells.0, cells.1, want.0
            )),
            _ => Ok(cells),
        }
    }
}

/// The head encoder named `name`, if it is one.
pub fn head_spec(name: &str) -> Option<HeadSpec> {
    HEAD_ENCODERS.iter().copied().find(|h| h.name == name)
}

/// Where the `tiny-dino-head` head is looked for when no file is given
/// ([`head_path`]).
pub fn tiny_dino_head_path() -> PathBuf {
    head_path(HEAD_ENCODERS[0].name)
}

/// Where the head of the encoder `name` (one of [`HEAD_ENCODERS`]) is
/// looked for when no file is given: its environment variable, then
/// `models/<name>/head.safetensors` under the working directory, then
/// under the repository this was built from.
pub fn head_path(name: &str) -> PathBuf {
    let var = head_spec(name).map_or(HEAD_ENCODERS[0].env, |h| h.env);
    if let Some(p) = std::env::var_os(var) {
        return PathBuf::from(p);
    }
    let rel = PathBuf::from(format!("models/{name}/head.safetensors"));
    if rel.exists() {
        return rel;
    }
    let built = Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join(&rel);
    if built.exists() {
        built
    } else {
        rel
    }
}

/// A frozen encoder followed by a cost head.
pub struct HeadEncoder {
    name: &'static str,
    base: Box<dyn Encoder>,
    head: CostHead,
    cells: (usize, usize),
    fingerprint: String,
}

impl HeadEncoder {
    /// The first head encoder's name, as stored with caches and models.
    pub const NAME: &'static str = HEAD_ENCODERS[0].name;

    /// `base` (tiny-dino) under the head in `file`, named `name` (one of
    /// [`HEAD_ENCODERS`]); the cells it reads follow from its width (`n x
    /// n` cells of the base's width). `tiny-dino-head` takes a head of
    /// any such width; the others only their own cells.
    pub fn new(
        name: &'static str,
        base: Box<dyn Encoder>,
        file: &Path,
    ) -> Result<Self, EncoderError> {
        let fail = |message: String| EncoderError::Head {
            file: file.to_path_buf(),
            message,
        };
        let head = CostHead::load_any(file).map_err(|e| fail(e.to_string()))?;
        let cells = match head_spec(name) {
            Some(spec) => spec.cells_of(head.input_width(), base.dim()),
            None => head_cells(head.input_width(), base.dim()),
        }
        .map_err(fail)?;
        let bytes = std::fs::read(file).map_err(|e| fail(e.to_string()))?;
        let fingerprint = head_fingerprint(&base.fingerprint(), &bytes);
        Ok(HeadEncoder {
            name,
            base,
            head,
            cells,
            fingerprint,
        })
    }

    /// One frame's feature: `W` of its `[N * D]` tokens rounded to the
    /// cache's precision (f16, as a cached tiny-dino frame is) and pooled
    /// to `cells` (the head's, [`head_cells`]). The same function makes a
    /// cache from a tiny-dino cache (`examples/head_cache.rs`) and encodes a
    /// fresh view.
    pub fn project_frame(
        head: &CostHead,
        tokens: &[f32],
        grid: (usize, usize),
        d: usize,
        cells: (usize, usize),
    ) -> Vec<f32> {
        let rounded: Vec<f32> = tokens
            .iter()
            .map(|&v| half::f16::from_f32(v).to_f32())
            .collect();
        head.project(&pool_grid(&rounded, grid, d, cells))
    }
}

/// The square grid of cells a head of input width `inp` reads over
/// features of width `dim`: 2 x 2 for 512 over 128, 4 x 4 for 2048, 8 x 8 for 8192.
pub fn head_cells(inp: usize, dim: usize) -> Result<(usize, usize), String> {
    let n = (1..=64).find(|n| n * n * dim == inp).ok_or_else(|| {
        format!(
            "the head reads {inp} values per frame, not a square grid of cells {dim} wide \
             (512 for 2 x 2, 2048 for 4 x 4, 8192 for 8 x 8); train it with examples/cost_head.rs"
        )
    })?;
    Ok((n, n))
}

/// The fingerprint of a head over a base encoder: the base's, `+head-`,
/// and a 64-bit FNV-1a of the head file's bytes.
pub fn head_fingerprint(base: &str, head_file_bytes: &[u8]) -> String {
    format!("{base}+head-{}", super::fingerprint_bytes(head_file_bytes))
}

impl Encoder for HeadEncoder {
    fn name(&self) -> String {
        self.name.into()
    }
    fn dim(&self) -> usize {
        self.head.output_width()
    }
    fn fingerprint(&self) -> String {
        self.fingerprint.clone()
    }
    fn encode(&self, batch: &ImageBatch<'_>) -> Result<Features, EncoderError> {
        let f = self.base.encode(batch)?;
        let (b, n, d) = f.tokens.dims3()?;
        let v: Vec<f32> = f.tokens.to_dtype(DType::F32)?.flatten_all()?.to_vec1()?;
        let out = self.head.output_width();
        let mut y = Vec::with_capacity(b * out);
        for frame in v.chunks(n * d) {
            y.extend(Self::project_frame(
                &self.head, frame, f.grid, d, self.cells,
            ));
        }
        Ok(Features {
            tokens: Tensor::from_vec(y, (b, 1, out), f.tokens.device())?,
            grid: (1, 1),
        })
    }
}
