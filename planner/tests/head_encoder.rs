//! The `tiny-dino-head` encoder: tiny-dino's tokens under the shipped cost
//! head, one token per frame, the same numbers a cache made from a
//! tiny-dino cache holds (`HeadEncoder::project_frame`), and a clear error
//! when the head is missing.

use candle_core::Device;
use wmnav_planner::cost_head::CostHead;
use wmnav_planner::encoder::{load_encoder, EncoderError, HeadEncoder, ImageBatch, HEAD_CELLS};

fn images(n: usize, (w, h): (u32, u32)) -> Vec<u8> {
    let mut s = 0x9e37_79b9_u32;
    (0..n * (w * h * 3) as usize)
        .map(|i| {
            s = s.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            // Smooth-ish images: a gradient plus noise.
            ((i % 97) as u32 + (s >> 28)) as u8
        })
        .collect()
}

/// An encoder's features of `batch`, flattened.
fn features(enc: &dyn wmnav_planner::encoder::Encoder, batch: &ImageBatch<'_>) -> Vec<f32> {
    let t = enc.encode(batch).unwrap().tokens;
    t.flatten_all().unwrap().to_vec1().unwrap()
}

#[test]
fn the_head_encoder_is_the_projection_of_tiny_dinos_tokens() {
    let dev = Device::Cpu;
    let enc = load_encoder("tiny-dino-head", None, &dev).expect("the shipped head");
    let base = load_encoder("tiny-dino", None, &dev).unwrap();
    let (w, h) = (96, 72);
    let data = images(3, (w, h));
    let batch = ImageBatch {
        width: w,
        height: h,
        data: &data,
    };
    let f = enc.encode(&batch).unwrap();
    assert_eq!(f.grid, (1, 1));
    assert_eq!(f.tokens.dims3().unwrap(), (3, 1, enc.dim()));
    assert!(enc
        .fingerprint()
        .starts_with(&format!("{}+head-", base.fingerprint())));

    let head = CostHead::load(
        &wmnav_planner::encoder::tiny_dino_head_path(),
        HEAD_CELLS.0 * HEAD_CELLS.1,
        base.dim(),
    )
    .unwrap();
    let b = base.encode(&batch).unwrap();
    let (_, n, d) = b.tokens.dims3().unwrap();
    let tokens: Vec<f32> = b.tokens.flatten_all().unwrap().to_vec1().unwrap();
    let got: Vec<f32> = f.tokens.flatten_all().unwrap().to_vec1().unwrap();
    for (i, frame) in tokens.chunks(n * d).enumerate() {
        let want = HeadEncoder::project_frame(&head, frame, b.grid, d, HEAD_CELLS);
        assert_eq!(
            &got[i * want.len()..(i + 1) * want.len()],
            &want[..],
            "frame {i}"
        );
    }
    // Different images, different features.
    assert_ne!(got[..enc.dim()], got[enc.dim()..2 * enc.dim()]);
}

#[test]
fn another_head_gives_other_features_and_another_fingerprint() {
    let dev = Device::Cpu;
    let shipped = load_encoder("tiny-dino-head", None, &dev).unwrap();
    let dir = std::env::temp_dir().join(format!("wmnav-head-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("mean.safetensors");
    CostHead::mean_pool(4, 128).save(&file).unwrap();
    let mean = load_encoder("tiny-dino-head", Some(&file), &dev).unwrap();
    assert_ne!(mean.fingerprint(), shipped.fingerprint());
    let data = images(1, (64, 48));
    let batch = ImageBatch {
        width: 64,
        height: 48,
        data: &data,
    };
    let a: Vec<f32> = features(&*shipped, &batch);
    let m: Vec<f32> = features(&*mean, &batch);
    let diff: f32 = a.iter().zip(&m).map(|(x, y)| (x - y).abs()).sum::<f32>() / a.len() as f32;
    assert!(diff > 1e-3, "mean |difference| {diff}");
    // The mean-pool head is the mean of the four cells: the frame's mean token.
    let base = load_encoder("tiny-dino", None, &dev).unwrap();
    let t: Vec<f32> = features(&*base, &batch);
    let n = t.len() / 128;
    let mean_token: Vec<f32> = (0..128)
        .map(|k| (0..n).map(|i| t[i * 128 + k]).sum::<f32>() / n as f32)
        .collect();
    let err = m
        .iter()
        .zip(&mean_token)
        .map(|(x, y)| (x - y).abs())
        .fold(0f32, f32::max);
    assert!(err < 1e-2, "max error {err} against the mean token");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_missing_head_names_the_file_and_the_fix() {
    let missing = std::path::Path::new("/nonexistent/head.safetensors");
    let err = match load_encoder("tiny-dino-head", Some(missing), &Device::Cpu) {
        Err(e) => e,
        Ok(_) => panic!("loaded a missing head"),
    };
    assert!(matches!(err, EncoderError::MissingHead { .. }), "{err}");
    let msg = err.to_string();
    assert!(
        msg.contains("/nonexistent/head.safetensors") && msg.contains("cost_head"),
        "{msg}"
    );
    // A file that is not a head of tiny-dino's width is refused by name.
    let dir = std::env::temp_dir().join(format!("wmnav-bad-head-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let narrow = dir.join("narrow.safetensors");
    CostHead::mean_pool(4, 16).save(&narrow).unwrap();
    let err = match load_encoder("tiny-dino-head", Some(&narrow), &Device::Cpu) {
        Err(e) => e,
        Ok(_) => panic!("loaded a head of the wrong width"),
    };
    assert!(matches!(err, EncoderError::Head { .. }), "{err}");
    let msg = err.to_string();
    assert!(
        msg.contains("narrow.safetensors") && msg.contains("64 values"),
        "{msg}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

/// The message `load_encoder(name, file)` refuses the head with.
fn refusal(name: &str, file: &std::path::Path) -> String {
    match load_encoder(name, Some(file), &Device::Cpu) {
        Err(e) => e.to_string(),
        Ok(_) => panic!("{name} took {}", file.display()),
    }
}

#[test]
fn a_wider_head_reads_a_finer_grid_of_cells() {
    // W [128, 2048] reads 4 x 4 cells of tiny-dino's 8 x 8 tokens: a head
    // that keeps only the first cell gives the mean of the top-left 2 x 2
    // tokens, not of the top-left quarter a 2 x 2 head would read.
    let dev = Device::Cpu;
    let dir = std::env::temp_dir().join(format!("wmnav-head-4x4-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("first-cell.safetensors");
    let (d, cells) = (128, 16);
    let mut w = vec![0f32; d * cells * d];
    for r in 0..d {
        w[r * cells * d + r] = 1.0;
    }
    CostHead::new(w, d, cells * d).save(&file).unwrap();
    let enc = load_encoder("tiny-dino-head", Some(&file), &dev).unwrap();
    let data = images(1, (64, 48));
    let batch = ImageBatch {
        width: 64,
        height: 48,
        data: &data,
    };
    let got = features(&*enc, &batch);
    let base = load_encoder("tiny-dino", None, &dev).unwrap();
    let t = features(&*base, &batch);
    assert_eq!(t.len(), 64 * d, "tiny-dino gives 8 x 8 tokens");
    let mean_of = |tokens: &[usize]| -> Vec<f32> {
        (0..d)
            .map(|k| tokens.iter().map(|&i| t[i * d + k]).sum::<f32>() / tokens.len() as f32)
            .collect()
    };
    let fine = mean_of(&[0, 1, 8, 9]);
    let coarse = mean_of(&[0, 1, 2, 3, 8, 9, 10, 11, 16, 17, 18, 19, 24, 25, 26, 27]);
    let err = |a: &[f32], b: &[f32]| {
        a.iter()
            .zip(b)
            .map(|(x, y)| (x - y).abs())
            .fold(0f32, f32::max)
    };
    assert!(
        err(&got, &fine) < 1e-2,
        "max error {} against the first 4 x 4 cell",
        err(&got, &fine)
    );
    assert!(err(&got, &coarse) > 1e-2, "it read the 2 x 2 cell instead");
    // A width that is no square grid of 128-wide cells is refused by name.
    let odd = dir.join("odd.safetensors");
    CostHead::new(vec![0.0; 128 * 384], 128, 384)
        .save(&odd)
        .unwrap();
    let msg = refusal("tiny-dino-head", &odd);
    assert!(
        msg.contains("odd.safetensors") && msg.contains("384 values"),
        "{msg}"
    );
    // The 4 x 4 encoder takes this head, and refuses a 2 x 2 one by name.
    let fine_enc = load_encoder("tiny-dino-head-4x4", Some(&file), &dev).unwrap();
    assert_eq!(fine_enc.name(), "tiny-dino-head-4x4");
    assert_eq!(features(&*fine_enc, &batch), got);
    let coarse_head = dir.join("coarse.safetensors");
    CostHead::mean_pool(4, 128).save(&coarse_head).unwrap();
    let msg = refusal("tiny-dino-head-4x4", &coarse_head);
    assert!(
        msg.contains("reads 4 x 4 cells") && msg.contains("2 x 2"),
        "{msg}"
    );
    // W [128, 8192] reads every one of the 8 x 8 tokens: a head that keeps
    // only the tenth cell gives token 9 itself (row 1, column 1).
    let token_head = dir.join("token-9.safetensors");
    let tokens = 64;
    let mut w = vec![0f32; d * tokens * d];
    for r in 0..d {
        w[r * tokens * d + 9 * d + r] = 1.0;
    }
    CostHead::new(w, d, tokens * d).save(&token_head).unwrap();
    let enc8 = load_encoder("tiny-dino-head", Some(&token_head), &dev).unwrap();
    let got8 = features(&*enc8, &batch);
    let token9 = mean_of(&[9]);
    assert!(
        err(&got8, &token9) < 1e-2,
        "max error {} against token 9",
        err(&got8, &token9)
    );
    assert!(err(&got8, &fine) > 1e-2, "it read the 4 x 4 cell instead");
    let missing = std::path::Path::new("/nonexistent/h4.safetensors");
    let msg = refusal("tiny-dino-head-4x4", missing);
    assert!(
        msg.contains("WMNAV_TINY_DINO_HEAD_4X4") && msg.contains("models/tiny-dino-head-4x4"),
        "{msg}"
    );
    std::fs::remove_dir_all(&dir).ok();
}
