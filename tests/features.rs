//! The feature cache round-trips, and the encode and probe commands run.

use std::path::PathBuf;
use std::process::Command;

use candle_core::Device;
use wmnav::features::{cache_dir, encode_dataset, read_features};
use wmnav::record::{record, Dataset, RecordConfig, RecordKind, Split};
use wmnav_planner::encoder::{load_encoder, ImageBatch};

fn temp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("wmnav-features-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

#[test]
fn the_cache_round_trips_in_f16() {
    let d = temp("cache");
    record(
        &RecordConfig::new(RecordKind::Indoor, 3, 1, 10, 2),
        &d,
        false,
    )
    .unwrap();
    let ds = Dataset::open(&d).unwrap();
    let enc = load_encoder("pixels", None, &Device::Cpu).unwrap();
    let s = encode_dataset(&ds, enc.as_ref(), 4, false).unwrap();
    assert_eq!((s.written, s.frames), (3, 33));
    // A second run finds everything cached.
    assert_eq!(
        encode_dataset(&ds, enc.as_ref(), 4, false).unwrap().skipped,
        3
    );
    let meta = ds.manifest(Split::Train).unwrap().trajectories[0].clone();
    let (fm, values) = read_features(&cache_dir(&d, "pixels").join(&meta.file)).unwrap();
    assert_eq!((fm.frames, fm.grid, fm.dim), (11, (12, 12), 3));
    let t = ds.load(&meta).unwrap();
    let direct = enc
        .encode(&ImageBatch {
            width: 96,
            height: 96,
            data: &t.frames,
        })
        .unwrap();
    let want: Vec<f32> = direct.tokens.flatten_all().unwrap().to_vec1().unwrap();
    assert_eq!(values.len(), want.len());
    let worst = values
        .iter()
        .zip(&want)
        .map(|(a, b)| (a - b).abs())
        .fold(0f32, f32::max);
    // f16 keeps about three decimal digits on values in [-1, 1].
    assert!(worst < 1e-3, "worst difference {worst}");
}

#[test]
fn encode_and_probe_commands_run_and_report() {
    let d = temp("cli");
    record(
        &RecordConfig::new(RecordKind::Mixed, 3, 2, 16, 4),
        &d,
        false,
    )
    .unwrap();
    let run = |args: &[&str]| {
        Command::new(env!("CARGO_BIN_EXE_wmnav"))
            .args(args)
            .output()
            .unwrap()
    };
    let o = run(&[
        "encode",
        "--encoder",
        "pixels",
        "--data",
        d.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = run(&[
        "encoder-probe",
        "--data",
        d.to_str().unwrap(),
        "--encoder",
        "pixels",
        "--json",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let rows: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let r = &rows[0];
    assert_eq!(r["encoder"], "pixels");
    let rho = r["spearman_position"].as_f64().unwrap();
    assert!((-1.0..=1.0).contains(&rho) && r["pairs"].as_u64().unwrap() > 100);
    // A probe of an encoder without a cache names the command to run.
    let o = run(&[
        "encoder-probe",
        "--data",
        d.to_str().unwrap(),
        "--encoder",
        "random-vit",
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("wmnav encode --encoder random-vit"));
    // A missing DINOv2 file is a clear input error.
    let o = run(&[
        "encode",
        "--encoder",
        "dinov2-vits14",
        "--weights",
        "/no/file.safetensors",
        "--data",
        d.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("DINOv2 weights not found"));
}
