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
    /// Predict the change from the last frame (`z_t + f(...)`, the output
    /// layer starting at zero so the untrained model copies the last frame)
    /// instead of the absolute features. The paper does not say; the AdaLN
    /// predictor only (the DINO-WM baseline stays absolute). False for runs
    /// made before it existed.
    #[serde(default)]
    pub delta: bool,
    /// Per-component standardisation of the action inputs `(dx, dy, sin,
    /// cos)`, measured on the training split (their spreads differ by almost
    /// an order of magnitude, and cos dtheta sits near a constant 1).
    /// None: raw actions, as runs made before it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub action_norm: Option<ActionNorm>,
}

/// Mean and standard deviation of each action component, applied as
/// `(a - mean) / std` before the action MLP.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ActionNorm {
    /// Means of dx, dy, sin dtheta, cos dtheta.
    pub mean: [f32; 4],
    /// Standard deviations (floored at 1e-3).
    pub std: [f32; 4],
}

impl ActionNorm {
    /// The mean and floored standard deviation of `actions`.
    pub fn measure(actions: &[[f32; 4]]) -> Self {
        let n = actions.len().max(1) as f64;
        let mut mean = [0f32; 4];
        let mut std = [0f32; 4];
        for c in 0..4 {
            let m = actions.iter().map(|a| a[c] as f64).sum::<f64>() / n;
            let v = actions
                .iter()
                .map(|a| (a[c] as f64 - m).powi(2))
                .sum::<f64>()
                / n;
            mean[c] = m as f32;
            std[c] = v.sqrt().max(1e-3) as f32;
        }
        ActionNorm { mean, std }
    }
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
            delta: false,
            action_norm: None,
        }
    }
    /// Tokens per frame.
    pub fn tokens(&self) -> usize {
        self.grid.0 * self.grid.1
    }
}
