//! The DINOv2 implementation against a reference: a small random DINOv2 from
//! Hugging Face transformers (tests/data/make_dinov2_reference.py), exported
//! in Meta's layout. The patch tokens must match, and the position-embedding
//! resize must match PyTorch's bicubic interpolation with Meta's scale factors.

use std::path::Path;

use candle_core::Device;
use wmnav_planner::encoder::{bicubic_resize, ImageBatch, VitEncoder};

fn data(name: &str) -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(name)
}

#[test]
fn patch_tokens_match_the_reference_model() {
    let dev = Device::Cpu;
    let w = candle_core::safetensors::load(data("dinov2_tiny_weights.safetensors"), &dev).unwrap();
    let enc = VitEncoder::from_weights("dinov2", w, 56, &dev, None).unwrap();
    assert_eq!(
        (enc.config().dim, enc.config().depth, enc.config().pos_grid),
        (64, 2, 4)
    );
    let r =
        candle_core::safetensors::load(data("dinov2_tiny_reference.safetensors"), &dev).unwrap();
    let images: Vec<u8> = r["images"].flatten_all().unwrap().to_vec1().unwrap();
    let (tokens, grid) = enc
        .forward(&ImageBatch {
            width: 56,
            height: 56,
            data: &images,
        })
        .unwrap();
    assert_eq!(grid, (4, 4));
    let want = &r["tokens"];
    assert_eq!(tokens.dims(), want.dims());
    let diff = (tokens - want)
        .unwrap()
        .abs()
        .unwrap()
        .max_all()
        .unwrap()
        .to_scalar::<f32>()
        .unwrap();
    eprintln!("largest difference to the reference: {diff:e}");
    assert!(diff < 1e-4, "largest difference to the reference: {diff}");
}

#[test]
fn position_resize_matches_pytorch_bicubic() {
    let dev = Device::Cpu;
    let w = candle_core::safetensors::load(data("dinov2_tiny_weights.safetensors"), &dev).unwrap();
    let pos: Vec<f32> = w["pos_embed"].flatten_all().unwrap().to_vec1().unwrap();
    let r =
        candle_core::safetensors::load(data("dinov2_tiny_reference.safetensors"), &dev).unwrap();
    for n in [3usize, 5, 16] {
        let s = (n as f64 + 0.1) / 4.0;
        let ours = bicubic_resize(&pos[64..], (4, 4), 64, (n, n), (s, s));
        let want: Vec<f32> = r[&format!("pos_{n}")]
            .flatten_all()
            .unwrap()
            .to_vec1()
            .unwrap();
        let diff = ours
            .iter()
            .zip(&want)
            .map(|(a, b)| (a - b).abs())
            .fold(0f32, f32::max);
        eprintln!("{n} x {n}: largest difference {diff:e}");
        assert!(diff < 1e-5, "{n} x {n}: largest difference {diff}");
    }
}
