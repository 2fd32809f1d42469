//! `wmnav pretrain-encoder` end to end on a tiny recorded dataset: it trains,
//! checkpoints, resumes, exports a `tiny-dino` that `wmnav encode` loads;
//! stale caches are re-encoded; bad input exits 2 with a message naming the
//! fix.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use candle_core::Device;
use wmnav::features::{cache_dir, encode_dataset, read_meta};
use wmnav::record::{record, Dataset, RecordConfig, RecordKind, Split};
use wmnav_planner::encoder::load_encoder;

fn wmnav<S: AsRef<std::ffi::OsStr>>(args: &[S]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_wmnav"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args(args)
        .output()
        .expect("wmnav runs")
}

fn temp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("wmnav-pretrain-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn dataset(name: &str) -> PathBuf {
    let d = temp(name);
    let mut cfg = RecordConfig::new(RecordKind::Mixed, 3, 1, 6, 1);
    cfg.camera.width = 48;
    cfg.camera.height = 48;
    record(&cfg, &d, false).unwrap();
    d
}

const TINY: [&str; 12] = [
    "--dim",
    "64",
    "--depth",
    "1",
    "--batch",
    "2",
    "--local-crops",
    "1",
    "--out-dim",
    "32",
    "--checkpoint-every",
    "2",
];

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn pretrain(data: &Path, out: &Path, extra: &[&str]) -> Output {
    let mut args: Vec<String> = vec![
        "pretrain-encoder".into(),
        "--data".into(),
        data.display().to_string(),
        "--out".into(),
        out.display().to_string(),
    ];
    args.extend(TINY.iter().map(|s| s.to_string()));
    args.extend(extra.iter().map(|s| s.to_string()));
    wmnav(&args)
}

#[test]
fn pretrain_resume_export_and_encode() {
    let data = dataset("run");
    let out = temp("run-out");
    let o = pretrain(&data, &out, &["--steps", "4", "--max-steps", "2"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let log = std::fs::read_to_string(out.join("log.jsonl")).unwrap();
    assert_eq!(log.lines().count(), 2);
    // Without --resume an existing run is refused; with it, the run finishes.
    let o = pretrain(&data, &out, &["--steps", "4"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("--resume"), "{}", stderr(&o));
    let o = pretrain(&data, &out, &["--resume"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let log = std::fs::read_to_string(out.join("log.jsonl")).unwrap();
    assert_eq!(log.lines().count(), 4);
    let card: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("encoder.json")).unwrap()).unwrap();
    assert_eq!(card["steps"], 4);
    assert_eq!(card["encoder"], "tiny-dino");
    // The frames it trained on are the training split's only.
    let ds = Dataset::open(&data).unwrap();
    let train_frames: usize = ds
        .manifest(Split::Train)
        .unwrap()
        .trajectories
        .iter()
        .map(|t| t.steps + 1)
        .sum();
    assert_eq!(card["frames"], train_frames);

    // The export loads as tiny-dino: 64-d features on an 8 x 8 grid of 64 px input.
    let weights = out.join("weights.safetensors");
    let enc = load_encoder("tiny-dino", Some(&weights), &Device::Cpu).unwrap();
    assert_eq!(enc.dim(), 64);
    let o = wmnav(&[
        "encode",
        "--encoder",
        "tiny-dino",
        "--weights",
        weights.to_str().unwrap(),
        "--data",
        data.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let first = &ds.manifest(Split::Train).unwrap().trajectories[0];
    let meta = read_meta(&cache_dir(&data, "tiny-dino").join(&first.file)).unwrap();
    assert_eq!((meta.grid, meta.dim), ((8, 8), 64));
    assert_eq!(meta.fingerprint, enc.fingerprint());
    std::fs::remove_dir_all(&data).ok();
    std::fs::remove_dir_all(&out).ok();
}

#[test]
fn a_cache_made_by_other_weights_is_encoded_again() {
    let data = dataset("stale");
    let (a, b) = (temp("stale-a"), temp("stale-b"));
    for (out, seed) in [(&a, "1"), (&b, "2")] {
        let o = pretrain(&data, out, &["--steps", "1", "--seed", seed]);
        assert!(o.status.success(), "{}", stderr(&o));
    }
    let ds = Dataset::open(&data).unwrap();
    let dev = Device::Cpu;
    let ea = load_encoder("tiny-dino", Some(&a.join("weights.safetensors")), &dev).unwrap();
    let eb = load_encoder("tiny-dino", Some(&b.join("weights.safetensors")), &dev).unwrap();
    assert_ne!(ea.fingerprint(), eb.fingerprint());
    let s = encode_dataset(&ds, ea.as_ref(), 8, false).unwrap();
    assert_eq!((s.written, s.replaced), (3, 0));
    assert_eq!(
        encode_dataset(&ds, ea.as_ref(), 8, false).unwrap().skipped,
        3
    );
    let s = encode_dataset(&ds, eb.as_ref(), 8, false).unwrap();
    assert_eq!((s.written, s.replaced, s.skipped), (3, 3, 0));
    for dir in [&data, &a, &b] {
        std::fs::remove_dir_all(dir).ok();
    }
}

#[test]
fn bad_input_exits_2_with_the_fix() {
    let out = temp("bad-out");
    let o = wmnav(&[
        "pretrain-encoder",
        "--data",
        "/nonexistent/wmnav-data",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("wmnav record"), "{}", stderr(&o));
    let data = dataset("bad");
    let o = pretrain(&data, &out, &["--resume"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("nothing to resume"), "{}", stderr(&o));
    let bare = |extra: &[&str]| {
        let mut args = vec![
            "pretrain-encoder",
            "--data",
            data.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        wmnav(&args)
    };
    let o = bare(&["--dim", "100"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("multiple of 64"), "{}", stderr(&o));
    let o = bare(&["--centering", "batchnorm"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("sinkhorn-knopp"), "{}", stderr(&o));
    let o = bare(&["--local-scale", "0.5,0.1"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("MIN,MAX"), "{}", stderr(&o));
    assert!(
        !out.join("checkpoint").exists(),
        "a refused run wrote a checkpoint"
    );
    // A missing weights file names where to get it.
    let o = wmnav(&[
        "encode",
        "--encoder",
        "tiny-dino",
        "--weights",
        "/nonexistent/w.safetensors",
        "--data",
        data.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("pretrain-encoder"), "{}", stderr(&o));
    std::fs::remove_dir_all(&data).ok();
}
