//! Predictor configurations, saved with the weights.

use serde::{Deserialize, Serialize};

/// Which predictor.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PredictorKind {
    /// The paper's AdaLN ViT with RoPE and a frame-causal mask (section 3.2).
    AdaLn,
    /// The DINO-WM baseline: learned absolute positions, a 10-d action
    /// embedding concatenated onto every patch, no AdaLN (section 4.2).
    DinoWm,
}

/// A predictor's shape.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PredictorConfig {
    /// Which predictor.
    pub kind: PredictorKind,
    /// Feature dimension of the encoder (D).
    pub feat_dim: usize,
    /// Patch grid (rows, cols) of the features the predictor sees.
    pub grid: (usize, usize),
    /// Context frames C (paper: 4).
    pub context: usize,
    /// Token width (paper: 384).
    pub dim: usize,
    /// Blocks (paper: 6).
    pub depth: usize,
    /// Attention heads (paper: 12).
    pub heads: usize,
    /// MLP width as a multiple of `dim`.
    pub mlp_ratio: usize,
    /// Action embedding width of the DINO-WM baseline (section 4.2: 10).
    pub action_embed: usize,
}

impl PredictorConfig {
    /// The paper's predictor (appendix B: 6 layers, dim 384, 12 heads, C = 4).
    pub fn paper(feat_dim: usize, grid: (usize, usize)) -> Self {
        PredictorConfig {
            kind: PredictorKind::AdaLn,
            feat_dim,
            grid,
            context: 4,
            dim: 384,
            depth: 6,
            heads: 12,
            mlp_ratio: 4,
            action_embed: 10,
        }
    }
    /// Tokens per frame.
    pub fn tokens(&self) -> usize {
        self.grid.0 * self.grid.1
    }
}
