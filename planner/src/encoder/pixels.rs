//! The `pixels` encoder: mean RGB of each square patch, the image-space
//! baseline. Its features are mapped to [-1, 1] instead of layer-normalised:
//! normalising three channels per patch would erase brightness (a grey patch
//! would become all zeros).

use candle_core::{Device, Tensor};

use super::{Encoder, EncoderError, Features, ImageBatch};

/// Patch means of the image.
pub struct PixelsEncoder {
    patch: u32,
    device: Device,
}

impl PixelsEncoder {
    /// Patches of `patch x patch` pixels.
    pub fn new(patch: u32, device: Device) -> Self {
        PixelsEncoder {
            patch: patch.max(1),
            device,
        }
    }
}

impl Encoder for PixelsEncoder {
    fn name(&self) -> String {
        "pixels".into()
    }
    fn dim(&self) -> usize {
        3
    }
    fn encode(&self, batch: &ImageBatch<'_>) -> Result<Features, EncoderError> {
        let (w, h, p) = (
            batch.width as usize,
            batch.height as usize,
            self.patch as usize,
        );
        if w < p || h < p {
            return Err(EncoderError::Input {
                width: batch.width,
                height: batch.height,
                message: format!("smaller than one {p} x {p} patch"),
            });
        }
        let (gh, gw) = (h / p, w / p);
        let b = batch.len();
        let mut out = vec![0f32; b * gh * gw * 3];
        for i in 0..b {
            let img = &batch.data[i * w * h * 3..(i + 1) * w * h * 3];
            for gy in 0..gh {
                for gx in 0..gw {
                    let o =
                        &mut out[((i * gh + gy) * gw + gx) * 3..((i * gh + gy) * gw + gx + 1) * 3];
                    for y in gy * p..(gy + 1) * p {
                        for x in gx * p..(gx + 1) * p {
                            for c in 0..3 {
                                o[c] += img[(y * w + x) * 3 + c] as f32 / 255.0;
                            }
                        }
                    }
                    o.iter_mut()
                        .for_each(|v| *v = 2.0 * *v / (p * p) as f32 - 1.0);
                }
            }
        }
        let t = Tensor::from_vec(out, (b, gh * gw, 3), &self.device)?;
        Ok(Features {
            tokens: t,
            grid: (gh, gw),
        })
    }
}
