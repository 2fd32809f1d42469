//! A learned linear metric for the planning cost: `1 - cos(W x, W goal)`
//! with `x` a frame's grid tokens concatenated (`[N * D]`), instead of the
//! paper's `1 - cos(pool(x), pool(goal))` (section 3.4, eq. 7). `W` is
//! trained on recorded frames so that the cost follows the distance between
//! the poses two frames were taken at (`examples/cost_head.rs`); the
//! mean-pooling head, `W = [I ... I] / N`, gives the paper's cost exactly.
//! Not the paper's; measured in docs/table1.md.

use std::path::{Path, PathBuf};

use candle_core::Device;

/// A cost head that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum CostHeadError {
    /// The file does not load.
    #[error("{}: cannot read the cost head: {message}", file.display())]
    Read {
        /// The file.
        file: PathBuf,
        /// Why.
        message: String,
    },
    /// The head does not read this model's frames.
    #[error(
        "{}: the cost head reads {inp} values per frame but the model's frames have {want} ({tokens} tokens of {dim}); train it on this model's grid and encoder",
        file.display()
    )]
    Shape {
        /// The file.
        file: PathBuf,
        /// The head's input width.
        inp: usize,
        /// Values per frame of the model.
        want: usize,
        /// Tokens per frame.
        tokens: usize,
        /// Feature width.
        dim: usize,
    },
}

/// `W [out, in]`, held transposed.
#[derive(Clone, Debug, PartialEq)]
pub struct CostHead {
    /// `W` transposed (`inp x out`, row-major): [`CostHead::project`] walks
    /// it column by column, adding into every output at once.
    wt: Vec<f32>,
    out: usize,
    inp: usize,
}

impl CostHead {
    /// A head from its weights `w` (`out x inp`, row-major).
    pub fn new(w: Vec<f32>, out: usize, inp: usize) -> Self {
        assert_eq!(w.len(), out * inp, "W is out x in");
        let mut wt = vec![0f32; w.len()];
        for r in 0..out {
            for j in 0..inp {
                wt[j * out + r] = w[r * inp + j];
            }
        }
        CostHead { wt, out, inp }
    }

    /// The head whose cost is the paper's pooled cosine: the mean over `tokens` tokens of width `dim`.
    pub fn mean_pool(tokens: usize, dim: usize) -> Self {
        let inp = tokens * dim;
        let mut w = vec![0f32; dim * inp];
        for r in 0..dim {
            for t in 0..tokens {
                w[r * inp + t * dim + r] = 1.0 / tokens as f32;
            }
        }
        CostHead::new(w, dim, inp)
    }

    /// Loads `w` from a safetensors file and checks that it reads frames
    /// of `tokens x dim`.
    pub fn load(file: &Path, tokens: usize, dim: usize) -> Result<Self, CostHeadError> {
        let head = Self::load_any(file)?;
        if head.inp != tokens * dim {
            return Err(CostHeadError::Shape {
                file: file.to_path_buf(),
                inp: head.inp,
                want: tokens * dim,
                tokens,
                dim,
            });
        }
        Ok(head)
    }

    /// Loads `w` from a safetensors file, whatever it reads.
    pub fn load_any(file: &Path) -> Result<Self, CostHeadError> {
        let read = |message: String| CostHeadError::Read {
            file: file.to_path_buf(),
            message,
        };
        let t =
            candle_core::safetensors::load(file, &Device::Cpu).map_err(|e| read(e.to_string()))?;
        let w = t
            .get("w")
            .ok_or_else(|| read("no tensor `w` in it".into()))?;
        let (out, inp) = w
            .dims2()
            .map_err(|_| read(format!("`w` is {:?}, not out x in", w.dims())))?;
        let w = w
            .to_dtype(candle_core::DType::F32)
            .and_then(|w| w.flatten_all()?.to_vec1())
            .map_err(|e| read(e.to_string()))?;
        Ok(CostHead::new(w, out, inp))
    }

    /// Writes `w` to a safetensors file (what [`CostHead::load`] reads).
    pub fn save(&self, file: &Path) -> candle_core::Result<()> {
        candle_core::Tensor::from_vec(self.weights(), (self.out, self.inp), &Device::Cpu)?
            .save_safetensors("w", file)
    }

    /// `W` (`out x inp`, row-major), as it was given and is saved.
    pub fn weights(&self) -> Vec<f32> {
        let mut w = vec![0f32; self.wt.len()];
        for j in 0..self.inp {
            for r in 0..self.out {
                w[r * self.inp + j] = self.wt[j * self.out + r];
            }
        }
        w
    }

    /// Values per frame it reads.
    pub fn input_width(&self) -> usize {
        self.inp
    }

    /// Values per frame it gives.
    pub fn output_width(&self) -> usize {
        self.out
    }

    /// `W x` of one frame's tokens `[N * D]` (the `tiny-dino-head`
    /// encoder's features, `encoder::HeadEncoder`).
    ///
    /// Each output is the sum of its row's products in input order, as a
    /// plain dot product adds them (the same bits), but all outputs are
    /// accumulated together, one column of `W` at a time, so the adds are
    /// independent and vectorise: this is on the planner's hot path (every
    /// prediction of every candidate).
    pub fn project(&self, x: &[f32]) -> Vec<f32> {
        assert_eq!(x.len(), self.inp, "a frame of the head's width");
        let mut y = vec![0f32; self.out];
        for (col, &xj) in self.wt.chunks_exact(self.out).zip(x) {
            for (yr, &w) in y.iter_mut().zip(col) {
                *yr += w * xj;
            }
        }
        y
    }

    /// `W x / |W x|` of one frame's tokens `[N * D]`.
    pub fn embed(&self, x: &[f32]) -> Vec<f32> {
        let mut y = self.project(x);
        let norm = y.iter().map(|v| v * v).sum::<f32>().sqrt() + 1e-8;
        y.iter_mut().for_each(|v| *v /= norm);
        debug_assert_eq!(y.len(), self.out);
        y
    }

    /// The cost of a frame against an embedded goal ([`CostHead::embed`]).
    pub fn cost(&self, x: &[f32], goal: &[f32]) -> f64 {
        let e = self.embed(x);
        f64::from(1.0 - e.iter().zip(goal).map(|(a, b)| a * b).sum::<f32>())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_projection_adds_each_row_in_input_order() {
        let (out, inp) = (7, 37);
        let w: Vec<f32> = (0..out * inp).map(|i| (i as f32 * 0.37).sin()).collect();
        let x: Vec<f32> = (0..inp).map(|i| (i as f32 * 1.7).cos() * 3.0).collect();
        let head = CostHead::new(w.clone(), out, inp);
        let want: Vec<f32> = w
            .chunks(inp)
            .map(|r| r.iter().zip(&x).fold(0f32, |s, (a, b)| s + a * b))
            .collect();
        let got = head.project(&x);
        let bits = |v: &[f32]| v.iter().map(|f| f.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&got), bits(&want), "the same sums, bit for bit");
        assert_eq!(head.weights(), w, "W as it was given (what save writes)");
    }

    #[test]
    fn the_mean_pool_head_is_the_pooled_cosine() {
        let (n, d) = (4, 3);
        let x: Vec<f32> = (0..n * d).map(|i| (i as f32 * 0.7).sin()).collect();
        let g: Vec<f32> = (0..n * d).map(|i| (i as f32 * 1.3).cos()).collect();
        let pool = |v: &[f32]| -> Vec<f32> {
            let mut m = vec![0f32; d];
            for t in v.chunks(d) {
                m.iter_mut().zip(t).for_each(|(a, b)| *a += b);
            }
            let norm = m.iter().map(|v| v * v).sum::<f32>().sqrt();
            m.into_iter().map(|v| v / norm).collect()
        };
        let want = 1.0
            - pool(&x)
                .iter()
                .zip(pool(&g))
                .map(|(a, b)| a * b)
                .sum::<f32>();
        let h = CostHead::mean_pool(n, d);
        let got = h.cost(&x, &h.embed(&g));
        assert!((got - f64::from(want)).abs() < 1e-6, "{got} vs {want}");
        // Another head gives another cost.
        let mut w = h.weights();
        w[1] = 2.0;
        let other = CostHead::new(w, d, n * d);
        assert!((other.cost(&x, &other.embed(&g)) - got).abs() > 1e-3);
    }
}
