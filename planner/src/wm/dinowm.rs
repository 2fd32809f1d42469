//! The DINO-WM baseline predictor (paper section 4.2): the same token input,
//! learned absolute position embeddings, each frame's action embedded to 10
//! dimensions and concatenated onto every patch, a frame-causal mask, no AdaLN.

use candle_core::{DType, Result, Tensor};
use candle_nn::{linear, Linear, VarBuilder};

use super::adaln_vit::frame_causal_mask;
use super::config::PredictorConfig;
use super::Predictor;
use crate::nn::{lin, plain_layer_norm, self_attention};

struct Block {
    qkv: Linear,
    proj: Linear,
    fc1: Linear,
    fc2: Linear,
}

/// The DINO-WM baseline.
pub struct DinoWmPredictor {
    cfg: PredictorConfig,
    act: Linear,
    inp: Linear,
    pos: Tensor,
    blocks: Vec<Block>,
    out: Linear,
}

impl DinoWmPredictor {
    /// A fresh baseline; parameters come from `vb`.
    pub fn new(cfg: PredictorConfig, vb: VarBuilder) -> Result<Self> {
        let d = cfg.dim;
        let blocks = (0..cfg.depth)
            .map(|i| {
                let b = vb.pp(format!("blocks.{i}"));
                Ok(Block {
                    qkv: linear(d, 3 * d, b.pp("qkv"))?,
                    proj: linear(d, d, b.pp("proj"))?,
                    fc1: linear(d, cfg.mlp_ratio * d, b.pp("fc1"))?,
                    fc2: linear(cfg.mlp_ratio * d, d, b.pp("fc2"))?,
                })
            })
            .collect::<Result<Vec<_>>>()?;
        let pos = vb.get_with_hints(
            (cfg.context * cfg.tokens(), d),
            "pos",
            candle_nn::Init::Randn {
                mean: 0.0,
                stdev: 0.02,
            },
        )?;
        Ok(DinoWmPredictor {
            act: linear(4, cfg.action_embed, vb.pp("act"))?,
            inp: linear(cfg.feat_dim + cfg.action_embed, d, vb.pp("inp"))?,
            out: linear(d, cfg.feat_dim, vb.pp("out"))?,
            pos,
            blocks,
            cfg,
        })
    }
}

impl Predictor for DinoWmPredictor {
    fn context(&self) -> usize {
        self.cfg.context
    }

    fn forward(&self, feats: &Tensor, actions: &Tensor) -> Result<Tensor> {
        let (b, c, n, fd) = feats.dims4()?;
        let a = lin(&self.act, &actions.to_dtype(DType::F32)?)?; // [B, C, 10]
        let a = a
            .unsqueeze(2)?
            .broadcast_as((b, c, n, self.cfg.action_embed))?;
        let x = Tensor::cat(&[feats, &a], 3)?.reshape((b, c * n, fd + self.cfg.action_embed))?;
        let mut x = lin(&self.inp, &x)?.broadcast_add(&self.pos.narrow(0, 0, c * n)?)?;
        let mask = frame_causal_mask(c, n, x.device())?;
        for blk in &self.blocks {
            let h = plain_layer_norm(&x)?;
            let y = self_attention(&blk.qkv, &h, self.cfg.heads, &mask, None)?;
            x = (x + lin(&blk.proj, &y)?)?;
            x = (x.clone()
                + lin(
                    &blk.fc2,
                    &lin(&blk.fc1, &plain_layer_norm(&x)?)?.gelu_erf()?,
                )?)?;
        }
        lin(&self.out, &plain_layer_norm(&x)?)?.reshape((b, c, n, fd))
    }
}
