//! The settings of a DINO run. Numbers are those of DINO (Caron et al. 2021,
//! "Emerging Properties in Self-Supervised Vision Transformers", section 4
//! "Implementation details" and `main_dino.py`'s defaults) unless a comment
//! says why ours differ; the architecture is scaled down for 96 x 96 frames
//! and two CPU cores.

use serde::{Deserialize, Serialize};

/// The backbone: a DINOv2-layout ViT (so the frozen encoder is a `VitEncoder`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BackboneConfig {
    /// Token width; heads = width / 64 (ViT-S's head size).
    pub dim: usize,
    /// Transformer blocks.
    pub depth: usize,
    /// Patch side in pixels. 8: a 96 px frame at the encoder's 64 px input is an 8 x 8 grid.
    pub patch: usize,
}

impl BackboneConfig {
    /// Attention heads (head size 64, as ViT-S; at least one).
    pub fn heads(&self) -> usize {
        (self.dim / 64).max(1)
    }
}

/// The projection head (DINO section 3.1: a 3-layer MLP, hidden 2048,
/// bottleneck 256, l2-normalised, then a weight-normalised linear layer to K
/// = 65,536 dimensions). Ours is narrower to match the backbone.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HeadConfig {
    /// Hidden width (DINO: 2048).
    pub hidden: usize,
    /// Bottleneck (DINO: 256).
    pub bottleneck: usize,
    /// Output dimension K (DINO: 65,536; ours 256: with K = 2,048 and
    /// batches of 32 the teacher stayed near uniform, entropy 6.7 of 7.6, in
    /// pilots; at 256 it sharpened, docs/encoders.md).
    pub out: usize,
}

/// Multi-crop and photometric augmentation (DINO's `DataAugmentationDINO`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CropConfig {
    /// Side of a global view (DINO: 224 of ImageNet images; ours: 64 of 96 px frames).
    pub global_size: usize,
    /// Area share of a global crop (DINO: 0.4 to 1).
    pub global_scale: (f64, f64),
    /// Local views per frame (DINO: 8; ours 6, for CPU time).
    pub local_crops: usize,
    /// Side of a local view (DINO: 96 of 224; ours: 32 of 64).
    pub local_size: usize,
    /// Area share of a local crop (DINO: 0.05 to 0.4).
    pub local_scale: (f64, f64),
    /// Probability of colour jitter (DINO: 0.8).
    pub jitter_p: f64,
    /// Brightness jitter (DINO: 0.4).
    pub brightness: f64,
    /// Contrast jitter (DINO: 0.4).
    pub contrast: f64,
    /// Saturation jitter (DINO: 0.2).
    pub saturation: f64,
    /// Hue jitter in turns (DINO: 0.1).
    pub hue: f64,
    /// Probability of grey-scale (DINO: 0.2).
    pub grey_p: f64,
    /// Horizontal flips (DINO: yes). Off by default: a navigation encoder
    /// must tell a left turn from a right one, and mirrored views would teach
    /// it that they look alike.
    pub flip: bool,
    /// Temporal views (ours; 0: off, DINO's views of one image): the second
    /// global view is taken from a frame up to this many steps away in the
    /// same recorded trajectory, so nearby poses are what the teacher and
    /// student must agree on.
    #[serde(default)]
    pub temporal_offset: usize,
}

impl Default for CropConfig {
    fn default() -> Self {
        CropConfig {
            global_size: 64,
            global_scale: (0.4, 1.0),
            local_crops: 6,
            local_size: 32,
            local_scale: (0.05, 0.4),
            jitter_p: 0.8,
            brightness: 0.4,
            contrast: 0.4,
            saturation: 0.2,
            hue: 0.1,
            grey_p: 0.2,
            flip: false,
            temporal_offset: 0,
        }
    }
}

/// How the teacher's outputs are centred before sharpening.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Centering {
    /// DINO's: subtract an EMA of the batch-mean logits (momentum `center_momentum`).
    Ema,
    /// DINOv2's Sinkhorn-Knopp normalisation of the batch (3 iterations).
    SinkhornKnopp,
}

/// Which token the projection head reads.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum HeadInput {
    /// DINO's: the class token.
    Cls,
    /// The mean of the patch tokens (what the world model and the probe use).
    MeanPatch,
}

impl std::str::FromStr for Centering {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "ema" => Ok(Centering::Ema),
            "sinkhorn-knopp" => Ok(Centering::SinkhornKnopp),
            o => Err(format!(
                "unknown centering {o:?}: use ema or sinkhorn-knopp"
            )),
        }
    }
}

impl std::str::FromStr for HeadInput {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "cls" => Ok(HeadInput::Cls),
            "mean-patch" => Ok(HeadInput::MeanPatch),
            o => Err(format!("unknown head input {o:?}: use cls or mean-patch")),
        }
    }
}

/// Everything a DINO run needs; saved with its checkpoints.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DinoConfig {
    /// Backbone.
    pub backbone: BackboneConfig,
    /// Projection head.
    pub head: HeadConfig,
    /// Views.
    pub crops: CropConfig,
    /// Frames per step.
    pub batch: usize,
    /// Optimiser steps.
    pub steps: usize,
    /// Peak learning rate per 256 frames (DINO: lr = 0.0005 * batch / 256;
    /// ours 0.008: DINO's rule assumes 100 epochs, the shipped run has 2,000
    /// steps, and at 0.0005 the loss had not moved after 100 of them).
    pub base_lr: f64,
    /// Final learning rate of the cosine decay (DINO: 1e-6).
    pub min_lr: f64,
    /// Share of the steps with a linear learning-rate warm-up (DINO: 10 of 100 epochs).
    pub warmup: f64,
    /// Weight decay, cosine from the first to the second (DINO: 0.04 to 0.4).
    pub weight_decay: (f64, f64),
    /// Gradient-norm clip (DINO: 3.0).
    pub clip: f64,
    /// Share of the steps during which the head's last layer is frozen (DINO: the first of 100 epochs).
    pub freeze_last_layer: f64,
    /// Teacher EMA momentum, cosine from the first to the second (DINO: 0.996 to 1).
    pub momentum: (f64, f64),
    /// Student temperature (DINO: 0.1).
    pub student_temp: f64,
    /// Teacher temperature, linearly warmed from the first to the second over `teacher_temp_warmup` of the steps (DINO: 0.04 to 0.04 by default, 0.07 for long runs, over 30 epochs).
    pub teacher_temp: (f64, f64),
    /// Share of the steps over which the teacher temperature warms up (DINO: 30 of 100 epochs).
    pub teacher_temp_warmup: f64,
    /// Centre momentum (DINO: 0.9).
    pub center_momentum: f64,
    /// Centring of the teacher's outputs.
    pub centering: Centering,
    /// The token the head reads.
    pub head_input: HeadInput,
}

impl DinoConfig {
    /// Why these settings cannot train, naming the setting and the fix;
    /// `Ok` when they can.
    pub fn validate(&self) -> Result<(), String> {
        let positive = |name: &str, v: usize| {
            if v == 0 {
                Err(format!("{name} 0: must be at least 1"))
            } else {
                Ok(())
            }
        };
        positive("steps", self.steps)?;
        positive("batch", self.batch)?;
        positive("dim", self.backbone.dim)?;
        positive("depth", self.backbone.depth)?;
        positive("out-dim", self.head.out)?;
        let d = self.backbone.dim;
        if !d.is_multiple_of(64) && d > 64 {
            return Err(format!("dim {d}: use a multiple of 64 (heads are 64 wide)"));
        }
        let pos = |name: &str, v: f64| {
            if v > 0.0 && v.is_finite() {
                Ok(())
            } else {
                Err(format!("{name} {v}: must be a positive number"))
            }
        };
        pos("base-lr", self.base_lr)?;
        pos("teacher-temp", self.teacher_temp.0)?;
        pos("teacher-temp", self.teacher_temp.1)?;
        if !(0.0..1.0).contains(&self.momentum.0) {
            return Err(format!("momentum {}: must be in [0, 1)", self.momentum.0));
        }
        let c = &self.crops;
        for (name, v) in [
            ("jitter-p", c.jitter_p),
            ("grey-p", c.grey_p),
            ("global-scale-min", c.global_scale.0),
        ] {
            if !(0.0..=1.0).contains(&v) {
                return Err(format!("{name} {v}: must be in [0, 1]"));
            }
        }
        let (lo, hi) = c.local_scale;
        if !(lo > 0.0 && lo <= hi && hi <= 1.0) {
            return Err(format!(
                "local-scale {lo},{hi}: write MIN,MAX with 0 < MIN <= MAX <= 1, e.g. 0.05,0.4"
            ));
        }
        Ok(())
    }

    /// The shipped `tiny-dino`'s settings: a ViT of width 128, 4 blocks, patch
    /// 8 (0.8 M parameters in the backbone), batch 32, sized to train in about
    /// an hour on two CPU cores (docs/encoders.md has the measurement).
    pub fn tiny() -> Self {
        DinoConfig {
            backbone: BackboneConfig {
                dim: 128,
                depth: 4,
                patch: 8,
            },
            head: HeadConfig {
                hidden: 512,
                bottleneck: 128,
                out: 256,
            },
            crops: CropConfig::default(),
            batch: 32,
            steps: 2000,
            base_lr: 0.008,
            min_lr: 1e-6,
            warmup: 0.1,
            weight_decay: (0.04, 0.4),
            clip: 3.0,
            freeze_last_layer: 0.01,
            momentum: (0.996, 1.0),
            student_temp: 0.1,
            teacher_temp: (0.04, 0.04),
            teacher_temp_warmup: 0.3,
            center_momentum: 0.9,
            centering: Centering::Ema,
            head_input: HeadInput::Cls,
        }
    }

    /// Peak learning rate: `base_lr * batch / 256` (DINO's linear scaling rule).
    pub fn peak_lr(&self) -> f64 {
        self.base_lr * self.batch as f64 / 256.0
    }

    /// Cosine from `a` at step 0 to `b` at the last step.
    fn cosine(&self, (a, b): (f64, f64), step: usize) -> f64 {
        let t = step as f64 / (self.steps.max(2) - 1) as f64;
        b + (a - b) * 0.5 * (1.0 + (std::f64::consts::PI * t.min(1.0)).cos())
    }

    /// Learning rate at a step: linear warm-up to the peak, then cosine to `min_lr`.
    pub fn lr(&self, step: usize) -> f64 {
        let warm = (self.warmup * self.steps as f64).round() as usize;
        if step < warm {
            return self.peak_lr() * (step + 1) as f64 / warm as f64;
        }
        let rest = DinoConfig {
            steps: self.steps - warm,
            ..*self
        };
        rest.cosine((self.peak_lr(), self.min_lr), step - warm)
    }

    /// Weight decay at a step.
    pub fn weight_decay_at(&self, step: usize) -> f64 {
        self.cosine(self.weight_decay, step)
    }

    /// Teacher EMA momentum at a step.
    pub fn momentum_at(&self, step: usize) -> f64 {
        self.cosine(self.momentum, step)
    }

    /// Teacher temperature at a step.
    pub fn teacher_temp_at(&self, step: usize) -> f64 {
        let warm = (self.teacher_temp_warmup * self.steps as f64).max(1.0);
        let t = (step as f64 / warm).min(1.0);
        self.teacher_temp.0 + (self.teacher_temp.1 - self.teacher_temp.0) * t
    }

    /// Whether the head's last layer is frozen at a step.
    pub fn last_layer_frozen(&self, step: usize) -> bool {
        (step as f64) < self.freeze_last_layer * self.steps as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn schedules_start_and_end_where_dino_says() {
        let c = DinoConfig {
            steps: 1000,
            ..DinoConfig::tiny()
        };
        assert!((c.momentum_at(0) - 0.996).abs() < 1e-12);
        assert!((c.momentum_at(999) - 1.0).abs() < 1e-12);
        assert!((c.weight_decay_at(0) - 0.04).abs() < 1e-12);
        assert!((c.weight_decay_at(999) - 0.4).abs() < 1e-12);
        // Warm-up: linear to the peak over the first 100 steps, then down to min_lr.
        assert!((c.lr(99) - c.peak_lr()).abs() < 1e-12);
        assert!(c.lr(0) < c.lr(50));
        assert!((c.lr(999) - c.min_lr).abs() < 1e-9);
        assert!((c.peak_lr() - 0.008 * 32.0 / 256.0).abs() < 1e-15);
        assert!(c.last_layer_frozen(9) && !c.last_layer_frozen(10));
        assert_eq!(c.backbone.heads(), 2);
    }
}
