//! DINOv2-style ViT, implemented faithfully to Meta's reference: weights in
//! Meta's key layout (`patch_embed.proj`, `cls_token`, `pos_embed`,
//! `blocks.{i}.{norm1, attn.qkv, attn.proj, ls1.gamma, norm2, mlp.fc1,
//! mlp.fc2, ls2.gamma}`, `norm`), LayerNorm eps 1e-6, exact (erf) GELU,
//! bicubic interpolation of the position embedding (offset 0.1, as the hub
//! models), ImageNet normalisation, any batch size. It returns the patch
//! tokens after the final norm.

use std::collections::HashMap;
use std::path::Path;

use candle_core::{DType, Device, Module, Tensor};
use candle_nn::{LayerNorm, Linear};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::{bicubic_resize, normalise_features, Encoder, EncoderError, Features, ImageBatch};

/// Architecture of a ViT.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct VitConfig {
    /// Token width.
    pub dim: usize,
    /// Transformer blocks.
    pub depth: usize,
    /// Attention heads.
    pub heads: usize,
    /// Patch side, pixels.
    pub patch: usize,
    /// Side of the position-embedding grid it was trained with.
    pub pos_grid: usize,
    /// Input side images are resized to (a multiple of `patch`).
    pub image_size: u32,
}

impl VitConfig {
    /// DINOv2 ViT-S/14: 384 wide, 12 blocks, 6 heads, 37 x 37 position grid (518 px).
    pub fn vits14() -> Self {
        VitConfig {
            dim: 384,
            depth: 12,
            heads: 6,
            patch: 14,
            pos_grid: 37,
            image_size: 224,
        }
    }
    /// The `random-vit` baseline: ViT-S/14's architecture at 98 px input, untrained.
    pub fn random_vit() -> Self {
        VitConfig {
            image_size: 98,
            ..VitConfig::vits14()
        }
    }
}

struct Block {
    norm1: LayerNorm,
    qkv: Linear,
    proj: Linear,
    ls1: Tensor,
    norm2: LayerNorm,
    fc1: Linear,
    fc2: Linear,
    ls2: Tensor,
}

/// A ViT encoder (DINOv2 or the random baseline).
pub struct VitEncoder {
    name: String,
    fingerprint: String,
    cfg: VitConfig,
    patch_w: Tensor,
    patch_b: Tensor,
    cls: Tensor,
    pos: Vec<f32>,
    blocks: Vec<Block>,
    norm: LayerNorm,
    device: Device,
}

/// Seeded random weights in Meta's layout (truncated-normal-like 0.02 init,
/// LayerScale 1): the `random-vit` baseline, and synthetic test checkpoints.
pub fn random_vit_weights(
    cfg: &VitConfig,
    seed: u64,
    device: &Device,
) -> candle_core::Result<HashMap<String, Tensor>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut normal = |shape: &[usize], std: f32| {
        let n: usize = shape.iter().product();
        let v: Vec<f32> = (0..n)
            .map(|_| (crate::unicycle_prior::gaussian(&mut rng) as f32).clamp(-2.0, 2.0) * std)
            .collect();
        Tensor::from_vec(v, shape, device)
    };
    let d = cfg.dim;
    let mut w = HashMap::new();
    w.insert("cls_token".to_string(), normal(&[1, 1, d], 0.02)?);
    w.insert(
        "pos_embed".to_string(),
        normal(&[1, 1 + cfg.pos_grid * cfg.pos_grid, d], 0.02)?,
    );
    w.insert(
        "patch_embed.proj.weight".to_string(),
        normal(&[d, 3, cfg.patch, cfg.patch], 0.02)?,
    );
    w.insert(
        "patch_embed.proj.bias".to_string(),
        Tensor::zeros(d, DType::F32, device)?,
    );
    for i in 0..cfg.depth {
        let k = |s: &str| format!("blocks.{i}.{s}");
        for n in ["norm1", "norm2"] {
            w.insert(
                k(&format!("{n}.weight")),
                Tensor::ones(d, DType::F32, device)?,
            );
            w.insert(
                k(&format!("{n}.bias")),
                Tensor::zeros(d, DType::F32, device)?,
            );
        }
        w.insert(k("attn.qkv.weight"), normal(&[3 * d, d], 0.02)?);
        w.insert(
            k("attn.qkv.bias"),
            Tensor::zeros(3 * d, DType::F32, device)?,
        );
        w.insert(k("attn.proj.weight"), normal(&[d, d], 0.02)?);
        w.insert(k("attn.proj.bias"), Tensor::zeros(d, DType::F32, device)?);
        w.insert(k("mlp.fc1.weight"), normal(&[4 * d, d], 0.02)?);
        w.insert(k("mlp.fc1.bias"), Tensor::zeros(4 * d, DType::F32, device)?);
        w.insert(k("mlp.fc2.weight"), normal(&[d, 4 * d], 0.02)?);
        w.insert(k("mlp.fc2.bias"), Tensor::zeros(d, DType::F32, device)?);
        w.insert(k("ls1.gamma"), Tensor::ones(d, DType::F32, device)?);
        w.insert(k("ls2.gamma"), Tensor::ones(d, DType::F32, device)?);
    }
    w.insert(
        "norm.weight".to_string(),
        Tensor::ones(d, DType::F32, device)?,
    );
    w.insert(
        "norm.bias".to_string(),
        Tensor::zeros(d, DType::F32, device)?,
    );
    Ok(w)
}

const MEAN: [f32; 3] = [0.485, 0.456, 0.406];
const STD: [f32; 3] = [0.229, 0.224, 0.225];

/// A square grid of `m x m` position vectors (`d` each) resized to `gh x gw`
/// as DINOv2's `interpolate_pos_encoding` (bicubic, with its offset of 0.1);
/// the grid itself when the sizes match.
pub fn resize_positions(pos: &[f32], m: usize, d: usize, (gh, gw): (usize, usize)) -> Vec<f32> {
    if gh == m && gw == m {
        return pos.to_vec();
    }
    let scale_h = (gh as f64 + 0.1) / m as f64;
    let scale_w = (gw as f64 + 0.1) / m as f64;
    bicubic_resize(pos, (m, m), d, (gh, gw), (scale_h, scale_w))
}

/// Images resized (bilinear, half-pixel centres; the identity at `size`) to
/// `size x size`, ImageNet-normalised and cut into `p x p` patches:
/// `[B, (size / p)^2, 3 * p * p]`, channel-major within a patch as the
/// patch-embedding convolution's weight. Returns the grid side too.
pub fn patchify(
    batch: &ImageBatch<'_>,
    size: usize,
    p: usize,
    device: &Device,
) -> Result<(Tensor, usize), EncoderError> {
    let (w, h) = (batch.width as usize, batch.height as usize);
    if w == 0 || h == 0 {
        return Err(EncoderError::Input {
            width: batch.width,
            height: batch.height,
            message: "empty image".into(),
        });
    }
    let s = size;
    let g = s / p;
    let b = batch.len();
    let mut out = vec![0f32; b * g * g * 3 * p * p];
    for i in 0..b {
        let img = &batch.data[i * w * h * 3..(i + 1) * w * h * 3];
        for y in 0..g * p {
            let sy = ((y as f32 + 0.5) * h as f32 / s as f32 - 0.5).clamp(0.0, (h - 1) as f32);
            let (y0, fy) = (sy.floor() as usize, sy - sy.floor());
            let y1 = (y0 + 1).min(h - 1);
            for x in 0..g * p {
                let sx = ((x as f32 + 0.5) * w as f32 / s as f32 - 0.5).clamp(0.0, (w - 1) as f32);
                let (x0, fx) = (sx.floor() as usize, sx - sx.floor());
                let x1 = (x0 + 1).min(w - 1);
                let (gy, gx, py, px) = (y / p, x / p, y % p, x % p);
                let base = ((i * g + gy) * g + gx) * 3 * p * p;
                for c in 0..3 {
                    let at = |yy: usize, xx: usize| img[(yy * w + xx) * 3 + c] as f32 / 255.0;
                    let v = (at(y0, x0) * (1.0 - fx) + at(y0, x1) * fx) * (1.0 - fy)
                        + (at(y1, x0) * (1.0 - fx) + at(y1, x1) * fx) * fy;
                    out[base + c * p * p + py * p + px] = (v - MEAN[c]) / STD[c];
                }
            }
        }
    }
    Ok((Tensor::from_vec(out, (b, g * g, 3 * p * p), device)?, g))
}

impl VitEncoder {
    /// Builds the encoder from weights in Meta's layout; the architecture is
    /// read from the tensor shapes. `image_size` is the input side images are
    /// resized to (rounded to the patch size).
    pub fn from_weights(
        name: &str,
        w: HashMap<String, Tensor>,
        image_size: u32,
        device: &Device,
        file: Option<&Path>,
    ) -> Result<Self, EncoderError> {
        Self::build(name, w, Some(image_size), device, file)
    }

    /// As `from_weights`, at the input size the weights were trained at: the
    /// position grid times the patch (tiny-dino's global views).
    pub fn at_trained_size(
        name: &str,
        w: HashMap<String, Tensor>,
        device: &Device,
        file: Option<&Path>,
    ) -> Result<Self, EncoderError> {
        Self::build(name, w, None, device, file)
    }

    fn build(
        name: &str,
        mut w: HashMap<String, Tensor>,
        image_size: Option<u32>,
        device: &Device,
        file: Option<&Path>,
    ) -> Result<Self, EncoderError> {
        let file = file
            .map(Path::to_path_buf)
            .unwrap_or_else(|| "(generated)".into());
        let layout = |message: String| EncoderError::Layout {
            file: file.clone(),
            message,
        };
        let depth = (0..)
            .take_while(|i| w.contains_key(&format!("blocks.{i}.norm1.weight")))
            .count();
        let fingerprint = format!("{name}-{}", super::fingerprint_tensors(&w)?);
        let mut take = |k: &str| {
            w.remove(k)
                .ok_or_else(|| layout(format!("missing tensor {k}")))
                .and_then(|t| t.to_dtype(DType::F32).map_err(EncoderError::from))
        };
        let cls = take("cls_token")?;
        let dim = *cls
            .dims()
            .last()
            .ok_or_else(|| layout("cls_token has no dimensions".into()))?;
        let patch_w = take("patch_embed.proj.weight")?;
        let dims = patch_w.dims().to_vec();
        if dims.len() != 4 || dims[0] != dim || dims[1] != 3 || dims[2] != dims[3] {
            return Err(layout(format!(
                "patch_embed.proj.weight has shape {dims:?}, expected [{dim}, 3, p, p]"
            )));
        }
        let patch = dims[2];
        let patch_w = patch_w
            .reshape((dim, 3 * patch * patch))?
            .t()?
            .contiguous()?;
        let patch_b = take("patch_embed.proj.bias")?;
        let pos = take("pos_embed")?;
        let n_pos = pos.dims()[1] - 1;
        let pos_grid = (n_pos as f64).sqrt().round() as usize;
        if pos_grid * pos_grid != n_pos {
            return Err(layout(format!(
                "pos_embed has {n_pos} patch positions, not a square grid"
            )));
        }
        let pos: Vec<f32> = pos.flatten_all()?.to_vec1()?;
        let ln = |take: &mut dyn FnMut(&str) -> Result<Tensor, EncoderError>,
                  k: &str|
         -> Result<LayerNorm, EncoderError> {
            Ok(LayerNorm::new(
                take(&format!("{k}.weight"))?,
                take(&format!("{k}.bias"))?,
                1e-6,
            ))
        };
        let lin = |take: &mut dyn FnMut(&str) -> Result<Tensor, EncoderError>,
                   k: &str|
         -> Result<Linear, EncoderError> {
            Ok(Linear::new(
                take(&format!("{k}.weight"))?,
                Some(take(&format!("{k}.bias"))?),
            ))
        };
        let mut blocks = Vec::new();
        for i in 0..depth {
            let k = |s: &str| format!("blocks.{i}.{s}");
            blocks.push(Block {
                norm1: ln(&mut take, &k("norm1"))?,
                qkv: lin(&mut take, &k("attn.qkv"))?,
                proj: lin(&mut take, &k("attn.proj"))?,
                ls1: take(&k("ls1.gamma"))?,
                norm2: ln(&mut take, &k("norm2"))?,
                fc1: lin(&mut take, &k("mlp.fc1"))?,
                fc2: lin(&mut take, &k("mlp.fc2"))?,
                ls2: take(&k("ls2.gamma"))?,
            });
        }
        if blocks.is_empty() {
            return Err(layout("no blocks.0.* tensors".into()));
        }
        let norm = ln(&mut take, "norm")?;
        let heads = (dim / 64).max(1);
        let size = image_size.map_or(pos_grid * patch, |s| (s as usize).div_ceil(patch) * patch);
        Ok(VitEncoder {
            fingerprint,
            name: name.to_string(),
            cfg: VitConfig {
                dim,
                depth: blocks.len(),
                heads,
                patch,
                pos_grid,
                image_size: size as u32,
            },
            patch_w,
            patch_b,
            cls,
            pos,
            blocks,
            norm,
            device: device.clone(),
        })
    }

    /// The architecture read from the weights.
    pub fn config(&self) -> VitConfig {
        self.cfg
    }

    /// Position embedding for a `gh x gw` patch grid: the class position, then
    /// the patch positions bicubically resized from the trained grid (as DINOv2's
    /// `interpolate_pos_encoding`, with its offset of 0.1).
    fn position_embedding(&self, gh: usize, gw: usize) -> candle_core::Result<Tensor> {
        let (d, m) = (self.cfg.dim, self.cfg.pos_grid);
        let mut out = self.pos[..d].to_vec();
        out.extend(resize_positions(&self.pos[d..], m, d, (gh, gw)));
        Tensor::from_vec(out, (1, 1 + gh * gw, d), &self.device)
    }

    /// Resized, ImageNet-normalised patches `[B, N, 3 * p * p]`.
    fn patches(&self, batch: &ImageBatch<'_>) -> Result<(Tensor, usize, usize), EncoderError> {
        let (x, g) = patchify(
            batch,
            self.cfg.image_size as usize,
            self.cfg.patch,
            &self.device,
        )?;
        Ok((x, g, g))
    }

    /// The patch tokens after the final norm, `[B, N, D]`.
    pub fn forward(
        &self,
        batch: &ImageBatch<'_>,
    ) -> Result<(Tensor, (usize, usize)), EncoderError> {
        let (x, gh, gw) = self.patches(batch)?;
        let b = batch.len();
        let (d, heads) = (self.cfg.dim, self.cfg.heads);
        let hd = d / heads;
        let x = x
            .broadcast_matmul(&self.patch_w)?
            .broadcast_add(&self.patch_b)?;
        let cls = self.cls.broadcast_as((b, 1, d))?;
        let mut x =
            Tensor::cat(&[&cls, &x], 1)?.broadcast_add(&self.position_embedding(gh, gw)?)?;
        let t = 1 + gh * gw;
        let scale = (hd as f64).powf(-0.5);
        for blk in &self.blocks {
            let h = blk.norm1.forward(&x)?;
            let qkv = blk
                .qkv
                .forward(&h)?
                .reshape((b, t, 3, heads, hd))?
                .permute((2, 0, 3, 1, 4))?;
            let (q, k, v) = (
                qkv.get(0)?.contiguous()?,
                qkv.get(1)?.contiguous()?,
                qkv.get(2)?.contiguous()?,
            );
            let att = (q.matmul(&k.t()?)? * scale)?;
            let att = candle_nn::ops::softmax_last_dim(&att)?;
            let y = att.matmul(&v)?.transpose(1, 2)?.reshape((b, t, d))?;
            x = (x + blk.proj.forward(&y)?.broadcast_mul(&blk.ls1)?)?;
            let h = blk.norm2.forward(&x)?;
            let m = blk.fc2.forward(&blk.fc1.forward(&h)?.gelu_erf()?)?;
            x = (x + m.broadcast_mul(&blk.ls2)?)?;
        }
        let x = self.norm.forward(&x)?;
        Ok((x.narrow(1, 1, gh * gw)?, (gh, gw)))
    }
}

impl Encoder for VitEncoder {
    fn name(&self) -> String {
        self.name.clone()
    }
    fn dim(&self) -> usize {
        self.cfg.dim
    }
    fn fingerprint(&self) -> String {
        self.fingerprint.clone()
    }
    fn encode(&self, batch: &ImageBatch<'_>) -> Result<Features, EncoderError> {
        let (tokens, grid) = self.forward(batch)?;
        Ok(Features {
            // Detached: an encoder is frozen, whatever tensors it was built from.
            tokens: normalise_features(&tokens)?.detach(),
            grid,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::D;

    /// max |a - b| over all elements.
    fn max_diff(a: &Tensor, b: &Tensor) -> f32 {
        (a - b)
            .unwrap()
            .abs()
            .unwrap()
            .max_all()
            .unwrap()
            .to_scalar::<f32>()
            .unwrap()
    }

    fn tiny() -> VitConfig {
        VitConfig {
            dim: 64,
            depth: 2,
            heads: 1,
            patch: 14,
            pos_grid: 4,
            image_size: 42,
        }
    }

    fn images(n: usize, w: u32, h: u32) -> Vec<u8> {
        (0..n * (w * h * 3) as usize)
            .map(|i| ((i * 37 + i / 97) % 251) as u8)
            .collect()
    }

    #[test]
    fn shapes_determinism_and_batch_invariance() {
        let dev = Device::Cpu;
        let w = random_vit_weights(&tiny(), 5, &dev).unwrap();
        let enc = VitEncoder::from_weights("t", w, 42, &dev, None).unwrap();
        assert_eq!(enc.config().depth, 2);
        let data = images(3, 40, 30);
        let batch = ImageBatch {
            width: 40,
            height: 30,
            data: &data,
        };
        let f = enc.encode(&batch).unwrap();
        assert_eq!(f.tokens.dims(), &[3, 9, 64]);
        assert_eq!(f.grid, (3, 3));
        let again = enc.encode(&batch).unwrap();
        assert_eq!(max_diff(&f.tokens, &again.tokens), 0.0);
        for i in 0..3 {
            let one = &data[i * 3600..(i + 1) * 3600];
            let single = enc
                .encode(&ImageBatch {
                    width: 40,
                    height: 30,
                    data: one,
                })
                .unwrap()
                .tokens;
            let d = max_diff(&f.tokens.get(i).unwrap(), &single.get(0).unwrap());
            assert!(d < 1e-4, "image {i}: batch and single differ by {d}");
        }
        // Different images give different features; features are normalised per token.
        let t0 = f.tokens.get(0).unwrap();
        let t1 = f.tokens.get(1).unwrap();
        assert!(
            (t0.clone() - t1)
                .unwrap()
                .abs()
                .unwrap()
                .mean_all()
                .unwrap()
                .to_scalar::<f32>()
                .unwrap()
                > 1e-3
        );
        let mean = t0
            .mean(D::Minus1)
            .unwrap()
            .abs()
            .unwrap()
            .max_all()
            .unwrap()
            .to_scalar::<f32>()
            .unwrap();
        assert!(mean < 1e-4);
    }

    #[test]
    fn layout_errors_name_the_tensor() {
        let dev = Device::Cpu;
        let mut w = random_vit_weights(&tiny(), 5, &dev).unwrap();
        w.remove("blocks.1.ls2.gamma");
        let e = VitEncoder::from_weights("t", w, 42, &dev, None)
            .err()
            .unwrap();
        assert!(
            e.to_string().contains("missing tensor blocks.1.ls2.gamma"),
            "{e}"
        );
    }
}
