//! The DINOv2 path loads a synthetic checkpoint of the real ViT-S/14 layout
//! from a safetensors file (no weights can be downloaded here), and says how
//! to get the real one when it is missing.

use candle_core::Device;
use wmnav_planner::encoder::{load_encoder, random_vit_weights, ImageBatch, VitConfig};

#[test]
fn loads_a_synthetic_vits14_file_and_encodes_batches() {
    let dev = Device::Cpu;
    let path =
        std::env::temp_dir().join(format!("wmnav-dinov2-{}.safetensors", std::process::id()));
    let w = random_vit_weights(&VitConfig::vits14(), 1, &dev).unwrap();
    candle_core::safetensors::save(&w, &path).unwrap();
    let enc = load_encoder("dinov2-vits14", Some(&path), &dev).unwrap();
    assert_eq!(enc.name(), "dinov2-vits14");
    assert_eq!(enc.dim(), 384);
    // Two 96 x 96 frames, resized to 224: a 16 x 16 grid, the position embedding interpolated from 37 x 37.
    let data: Vec<u8> = (0..2 * 96 * 96 * 3).map(|i| (i % 253) as u8).collect();
    let f = enc
        .encode(&ImageBatch {
            width: 96,
            height: 96,
            data: &data,
        })
        .unwrap();
    assert_eq!(f.tokens.dims(), &[2, 256, 384]);
    assert_eq!(f.grid, (16, 16));
    let v: Vec<f32> = f.tokens.flatten_all().unwrap().to_vec1().unwrap();
    assert!(v.iter().all(|x| x.is_finite()));
    std::fs::remove_file(&path).unwrap();
}

#[test]
fn a_missing_checkpoint_says_where_to_get_it() {
    let e = load_encoder(
        "dinov2-vits14",
        Some(std::path::Path::new("/nowhere/dinov2.safetensors")),
        &Device::Cpu,
    )
    .err()
    .unwrap();
    let msg = e.to_string();
    assert!(
        msg.contains("/nowhere/dinov2.safetensors") && msg.contains("facebookresearch/dinov2"),
        "{msg}"
    );
    assert!(load_encoder("clip", None, &Device::Cpu).is_err());
}
