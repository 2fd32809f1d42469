//! `wmnav train-reach-encoder` end to end on a tiny recorded dataset: it
//! trains, logs its validation, checkpoints, resumes exactly, exports a
//! `reach-vit` that `wmnav encode` loads; bad input exits 2 naming the fix.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use candle_core::Device;
use wmnav::features::{cache_dir, read_meta};
use wmnav::record::{record, Dataset, RecordConfig, RecordKind, Split};
use wmnav_planner::encoder::{load_encoder, random_vit_weights, VitConfig};

fn wmnav<S: AsRef<std::ffi::OsStr>>(args: &[S]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_wmnav"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args(args)
        .output()
        .expect("wmnav runs")
}

fn temp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("wmnav-reach-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// A small ViT in DINOv2's layout (64 wide, one block, 32 px input).
fn init_weights(dir: &Path) -> PathBuf {
    let cfg = VitConfig {
        dim: 64,
        depth: 1,
        heads: 1,
        patch: 8,
        pos_grid: 4,
        image_size: 32,
    };
    std::fs::create_dir_all(dir).unwrap();
    let p = dir.join("init.safetensors");
    candle_core::safetensors::save(&random_vit_weights(&cfg, 1, &Device::Cpu).unwrap(), &p)
        .unwrap();
    p
}

fn train(data: &Path, init: &Path, out: &Path, extra: &[&str]) -> Output {
    let mut args: Vec<String> = vec![
        "train-reach-encoder".into(),
        "--data".into(),
        data.display().to_string(),
        "--init".into(),
        init.display().to_string(),
        "--out".into(),
        out.display().to_string(),
        "--frames-per-scene".into(),
        "4".into(),
        "--val-every".into(),
        "2".into(),
        "--checkpoint-every".into(),
        "2".into(),
    ];
    args.extend(extra.iter().map(|s| s.to_string()));
    wmnav(&args)
}

#[test]
fn trains_resumes_exports_and_encodes() {
    let data = temp("data");
    let mut cfg = RecordConfig::new(RecordKind::Mixed, 10, 1, 6, 1);
    cfg.camera.width = 48;
    cfg.camera.height = 48;
    record(&cfg, &data, false).unwrap();
    let init = init_weights(&temp("init"));
    let (a, b) = (temp("a"), temp("b"));

    // Interrupted after 2 of 4 steps, then resumed; and straight through.
    let o = train(&data, &init, &a, &["--steps", "4", "--max-steps", "2"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = train(&data, &init, &a, &["--steps", "4"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("--resume"), "{}", stderr(&o));
    let o = train(&data, &init, &a, &["--resume"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = train(&data, &init, &b, &["--steps", "4"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let wa = std::fs::read(a.join("weights.safetensors")).unwrap();
    let wb = std::fs::read(b.join("weights.safetensors")).unwrap();
    assert!(wa == wb, "a resumed run differs from an uninterrupted one");
    assert!(
        wa != std::fs::read(&init).unwrap(),
        "training changed nothing"
    );

    // The log has the 4 steps and the validations (the val split has scenes).
    let log = std::fs::read_to_string(b.join("log.jsonl")).unwrap();
    let lines: Vec<serde_json::Value> = log
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.iter().filter(|l| l.get("loss").is_some()).count(), 4);
    let vals: Vec<_> = lines
        .iter()
        .filter(|l| l.get("val_spearman").is_some())
        .collect();
    assert_eq!(
        vals.iter()
            .map(|l| l["step"].as_u64().unwrap())
            .collect::<Vec<_>>(),
        [0, 2, 4]
    );
    let card: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(b.join("encoder.json")).unwrap()).unwrap();
    assert_eq!(card["encoder"], "reach-vit");
    assert_eq!(card["steps"], 4);
    let ds = Dataset::open(&data).unwrap();
    let train_frames: usize = ds
        .manifest(Split::Train)
        .unwrap()
        .trajectories
        .iter()
        .map(|t| t.steps + 1)
        .sum();
    assert_eq!(card["frames"], train_frames);

    // The export loads as reach-vit and encodes the dataset.
    let weights = b.join("weights.safetensors");
    let enc = load_encoder("reach-vit", Some(&weights), &Device::Cpu).unwrap();
    let o = wmnav(&[
        "encode",
        "--encoder",
        "reach-vit",
        "--weights",
        weights.to_str().unwrap(),
        "--data",
        data.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let first = &ds.manifest(Split::Train).unwrap().trajectories[0];
    let meta = read_meta(&cache_dir(&data, "reach-vit").join(&first.file)).unwrap();
    assert_eq!((meta.grid, meta.dim), ((4, 4), 64));
    assert_eq!(meta.fingerprint, enc.fingerprint());

    // Bad input: exit 2, naming the fix.
    let o = train(&data, &data.join("nope.safetensors"), &temp("c"), &[]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("--init"), "{}", stderr(&o));
    let o = train(&data, &init, &temp("d"), &["--lr", "0"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("learning rate"), "{}", stderr(&o));
    let o = train(&data, &data.join("dataset.json"), &temp("e"), &[]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    for d in [data, a, b, init.parent().unwrap().to_path_buf()] {
        std::fs::remove_dir_all(d).ok();
    }
}
