//! `wmnav train` as a user runs it: a run folder with its log and
//! checkpoint, resuming, MCR from a Base run, and clear errors.

use std::path::PathBuf;
use std::process::{Command, Output};

use wmnav::features::encode_dataset;
use wmnav::record::{record, Dataset, RecordConfig, RecordKind};
use wmnav::train::LogLine;
use wmnav_planner::encoder::load_encoder;

fn wmnav(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_wmnav"))
        .args(args)
        .output()
        .unwrap()
}

/// The flags of a cpu-preset pixels run at 2 x 2 on `data`.
fn tiny_pixels(data: &str) -> [&str; 8] {
    [
        "--preset",
        "cpu",
        "--data",
        data,
        "--encoder",
        "pixels",
        "--grid",
        "2x2",
    ]
}

/// `wmnav train` with the shared flags, then this call's.
fn train(common: &[&str], extra: &[&str]) -> Output {
    let args: Vec<&str> = ["train"]
        .iter()
        .chain(common)
        .chain(extra)
        .copied()
        .collect();
    wmnav(&args)
}

fn temp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("wmnav-train-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// A small dataset with a pixels cache; each test gets its own folder (tests run in parallel).
fn dataset(name: &str) -> PathBuf {
    let d = temp(&format!("data-{name}"));
    let mut cfg = RecordConfig::new(RecordKind::Mixed, 3, 2, 20, 1);
    cfg.camera.width = 32;
    cfg.camera.height = 32;
    record(&cfg, &d, false).unwrap();
    let enc = load_encoder("pixels", None, &candle_core::Device::Cpu).unwrap();
    encode_dataset(&Dataset::open(&d).unwrap(), enc.as_ref(), 8, false).unwrap();
    d
}

fn log(run: &std::path::Path) -> Vec<LogLine> {
    std::fs::read_to_string(run.join("log.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

/// A run's config.json (the trainer state it started with).
fn config(run: &std::path::Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(run.join("config.json")).unwrap()).unwrap()
}

#[test]
fn train_resume_and_mcr_from_base() {
    let data = dataset("resume");
    let (base, mcr) = (temp("base"), temp("mcr"));
    let d = data.to_str().unwrap();
    let common = [&tiny_pixels(d)[..], &["--val-every", "2"]].concat();
    let run = |extra: &[&str]| train(&common, extra);
    let o = run(&[
        "--recipe",
        "base",
        "--out",
        base.to_str().unwrap(),
        "--max-steps",
        "3",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let l = log(&base);
    assert_eq!(l.iter().map(|x| x.step).collect::<Vec<_>>(), vec![1, 2, 3]);
    assert!(l.iter().all(|x| x.loss.is_finite() && x.k == 2));
    assert!(l[1].val_loss.is_some(), "validation loss every 2 steps");
    // The diagnostics are on fixed windows: the copy-last reference does not move.
    let d: Vec<_> = l.iter().filter_map(|x| x.diagnostics).collect();
    assert!(
        d.len() >= 2
            && d.iter()
                .all(|x| x.k == 8 && x.copy_last_loss == d[0].copy_last_loss)
    );
    assert!(
        base.join("checkpoint/weights.safetensors").exists() && base.join("config.json").exists()
    );
    // Again without --resume: refused, nothing lost.
    let o = run(&[
        "--recipe",
        "base",
        "--out",
        base.to_str().unwrap(),
        "--max-steps",
        "1",
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("pass --resume"));
    assert_eq!(log(&base).len(), 3);
    // A run killed between checkpoints has logged steps past its checkpoint
    // (here: step 4, and half a line cut off by the kill); resuming trains
    // them again and the log holds each step once.
    let text = std::fs::read_to_string(base.join("log.jsonl")).unwrap();
    let past = text
        .lines()
        .last()
        .unwrap()
        .replacen("\"step\":3", "\"step\":4", 1);
    assert!(past.contains("\"step\":4"), "{past}");
    std::fs::write(
        base.join("log.jsonl"),
        format!("{text}{past}\n{}", &past[..past.len() / 2]),
    )
    .unwrap();
    // And its last save was cut off between the two renames of
    // nn::replace_folder: only checkpoint.previous is left.
    std::fs::rename(base.join("checkpoint"), base.join("checkpoint.previous")).unwrap();
    let o = run(&[
        "--recipe",
        "base",
        "--out",
        base.to_str().unwrap(),
        "--max-steps",
        "2",
        "--resume",
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(err.contains("restored from checkpoint.previous"), "{err}");
    assert!(!base.join("checkpoint.previous").exists());
    assert_eq!(
        log(&base).iter().map(|x| x.step).collect::<Vec<_>>(),
        vec![1, 2, 3, 4, 5]
    );
    // Its curve: a table on stdout, curve.md and curve.svg; the validation
    // steps of both invocations, the minutes adding up over the resume.
    let pic = temp("curve");
    let o = wmnav(&[
        "train-curve",
        base.to_str().unwrap(),
        "--every",
        "2",
        "--out",
        pic.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let table = String::from_utf8_lossy(&o.stdout).to_string();
    let rows: Vec<Vec<&str>> = table
        .lines()
        .filter(|l| l.starts_with("| ") && !l.starts_with("| step"))
        .map(|l| l.split('|').map(str::trim).collect())
        .collect();
    let steps: Vec<&str> = rows.iter().map(|r| r[1]).collect();
    assert_eq!(steps, ["1", "2", "4"], "{table}");
    let minutes: Vec<f64> = rows.iter().map(|r| r[5].parse().unwrap()).collect();
    assert!(minutes.windows(2).all(|m| m[0] <= m[1]), "{table}");
    let svg = std::fs::read_to_string(pic.join("curve.svg")).unwrap();
    assert_eq!(svg.matches("<polyline").count(), 2, "{svg}");
    assert_eq!(
        std::fs::read_to_string(pic.join("curve.md")).unwrap(),
        table
    );
    // A folder without a log is named, exit 2.
    let o = wmnav(&["train-curve", pic.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("log.jsonl"));
    // MCR from the Base run starts at its MCR phase, K = 8.
    let o = run(&[
        "--recipe",
        "mcr",
        "--from",
        base.to_str().unwrap(),
        "--out",
        mcr.to_str().unwrap(),
        "--max-steps",
        "1",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let l = log(&mcr);
    assert_eq!((l[0].k, l[0].phase), (8, 4));
    assert!((l[0].lr - wmnav_planner::wm::recipe::CPU_MCR_LR).abs() < 1e-12);
}

#[test]
fn ctrl_c_saves_the_step_reached_and_the_run_resumes() {
    let data = dataset("ctrlc");
    let run = temp("ctrlc");
    let args = |extra: &[&str]| {
        let mut a = vec![
            "train",
            "--recipe",
            "base",
            "--data",
            data.to_str().unwrap(),
            "--encoder",
            "pixels",
            "--out",
            run.to_str().unwrap(),
            "--checkpoint-every",
            "100000",
            "--val-every",
            "100000",
        ];
        a.extend_from_slice(extra);
        a.into_iter().map(String::from).collect::<Vec<_>>()
    };
    let mut child = Command::new(env!("CARGO_BIN_EXE_wmnav"))
        .args(args(&[]))
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // Wait for a few logged steps (no checkpoint is due for 100,000), then Ctrl-C.
    let t0 = std::time::Instant::now();
    while std::fs::read_to_string(run.join("log.jsonl"))
        .map(|t| t.lines().count() < 3)
        .unwrap_or(true)
    {
        assert!(
            t0.elapsed().as_secs() < 300 && child.try_wait().unwrap().is_none(),
            "the run logged no steps"
        );
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let sent = Command::new("sh")
        .args(["-c", &format!("kill -INT {}", child.id())])
        .status()
        .unwrap();
    assert!(sent.success());
    let o = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(130), "{err}");
    assert!(err.contains("--resume"), "{err}");
    // The checkpoint is at the last logged step, not at a multiple of --checkpoint-every.
    let state: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(run.join("checkpoint/trainer.json")).unwrap(),
    )
    .unwrap();
    let steps: Vec<usize> = log(&run).iter().map(|x| x.step).collect();
    let reached = steps.len();
    assert!(reached >= 3, "{steps:?}");
    assert_eq!(steps, (1..=reached).collect::<Vec<_>>());
    assert_eq!(state["step"].as_u64(), Some(reached as u64), "{state}");
    // Resuming continues from that step: nothing trained twice or lost.
    let o = wmnav(
        &args(&["--resume", "--max-steps", "2"])
            .iter()
            .map(String::as_str)
            .collect::<Vec<_>>(),
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(
        log(&run).iter().map(|x| x.step).collect::<Vec<_>>(),
        (1..=reached + 2).collect::<Vec<_>>()
    );
}

#[test]
fn a_one_frame_context_and_another_width_train_and_are_kept() {
    let data = dataset("context");
    let run = temp("context1");
    let d = data.to_str().unwrap();
    let r = run.to_str().unwrap();
    let zero = temp("context0");
    let train = |out: &str, extra: &[&str]| {
        let mut args = vec![
            "train",
            "--recipe",
            "base",
            "--data",
            d,
            "--encoder",
            "pixels",
            "--out",
            out,
        ];
        args.extend_from_slice(extra);
        wmnav(&args)
    };
    let o = train(
        r,
        &["--context", "1", "--max-steps", "2", "--val-every", "1"],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let cfg = config(&run);
    assert_eq!(cfg["config"]["context"], 1, "{cfg}");
    let l = log(&run);
    assert!(l.iter().all(|x| x.loss.is_finite()), "{:?}", l);
    let diag = l[0].diagnostics.expect("diagnostics at step 1");
    assert!(
        diag.loss.is_finite() && diag.copy_last_loss > 0.0,
        "{diag:?}"
    );
    // Resuming without the flag keeps the run's one frame.
    let o = train(r, &["--max-steps", "1", "--resume"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(log(&run).len(), 3);
    // No frame at all is refused, naming the flag; so is a width the heads do not divide.
    let o = train(zero.to_str().unwrap(), &["--context", "0"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--context 0"));
    let o = train(zero.to_str().unwrap(), &["--width", "100"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("multiple of 32"));
    // Another width and depth are kept in the run.
    let wide = temp("wide");
    let o = train(
        wide.to_str().unwrap(),
        &["--width", "64", "--depth", "1", "--max-steps", "1"],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let cfg = config(&wide);
    let c = &cfg["config"];
    assert_eq!(
        (c["dim"].as_u64(), c["depth"].as_u64(), c["heads"].as_u64()),
        (Some(64), Some(1), Some(2)),
        "{cfg}"
    );
}

#[test]
fn act_mcr_from_an_act_run_keeps_its_act_settings() {
    // The MCR continuation trains no InfoNCE term: its record says what the
    // weights it starts from were trained with.
    let data = dataset("act-from");
    let (act, mcr, refused) = (temp("act-src"), temp("act-mcr"), temp("act-mcr-refused"));
    let d = data.to_str().unwrap();
    let common = tiny_pixels(d);
    let run = |extra: &[&str]| train(&common, extra);
    let a = act.to_str().unwrap();
    let o = run(&[
        "--recipe",
        "act",
        "--act-negatives",
        "prior",
        "--act-weight",
        "1.0",
        "--out",
        a,
        "--max-steps",
        "2",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = run(&[
        "--recipe",
        "act+mcr",
        "--from",
        a,
        "--out",
        mcr.to_str().unwrap(),
        "--max-steps",
        "1",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let c = config(&mcr);
    assert_eq!(c["act_weight"], 1.0, "{c}");
    assert_eq!(c["act_prior"], true, "{c}");
    assert_eq!(log(&mcr)[0].k, 8, "it continues at the MCR phase");
    // Other settings than the source's are refused, exit 2, naming both.
    let o = run(&[
        "--recipe",
        "act+mcr",
        "--from",
        a,
        "--act-weight",
        "0.5",
        "--out",
        refused.to_str().unwrap(),
        "--max-steps",
        "1",
    ]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("--act-negatives prior --act-weight 1") && err.contains("no InfoNCE term"),
        "{err}"
    );
}

#[test]
fn bad_input_is_named() {
    let data = dataset("bad");
    let out = temp("bad");
    let d = data.to_str().unwrap();
    let o = wmnav(&[
        "train",
        "--recipe",
        "mrc",
        "--data",
        d,
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("unknown recipe \"mrc\""));
    let o = wmnav(&[
        "train",
        "--recipe",
        "base",
        "--data",
        d,
        "--encoder",
        "random-vit",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("wmnav encode --encoder random-vit"));
    let o = wmnav(&[
        "train",
        "--recipe",
        "base",
        "--data",
        "/no/data",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    let o = wmnav(&[
        "train",
        "--recipe",
        "base",
        "--data",
        d,
        "--encoder",
        "pixels",
        "--grid",
        "4",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    // A flag of a term the recipe does not train is refused, not ignored.
    for (flag, value, recipe, said) in [
        (
            "--act-negatives",
            "permutation",
            "base",
            "recipe base has no InfoNCE term",
        ),
        (
            "--act-negatives",
            "prior",
            "tf+mcr",
            "--act-negatives prior: recipe tf+mcr has no InfoNCE term",
        ),
        (
            "--act-negatives",
            "shuffled",
            "act",
            "use cyclic, permutation or prior",
        ),
        (
            "--mcr-target",
            "end-pose",
            "tf",
            "recipe tf has no MCR phase",
        ),
        (
            "--act-weight",
            "1.0",
            "mcr",
            "recipe mcr has no InfoNCE term",
        ),
        (
            "--act-weight",
            "nan",
            "act",
            "--act-weight NaN: use a finite weight",
        ),
    ] {
        let o = wmnav(&[
            "train",
            "--recipe",
            recipe,
            "--data",
            d,
            flag,
            value,
            "--out",
            out.to_str().unwrap(),
        ]);
        assert_eq!(o.status.code(), Some(2), "{flag} {value} {recipe}");
        let e = String::from_utf8_lossy(&o.stderr);
        assert!(e.contains(said), "{e}");
    }
    assert!(!out.join("checkpoint").exists());
}

/// A trained model must use its actions: a small predictor trained for a few
/// hundred steps on a tiny recorded dataset (privileged pose features, so
/// no image encoder is needed) moves its predictions with the action
/// sequence, and does worse under shuffled actions; the untrained one
/// (AdaLN-Zero, delta output at zero) does neither.
#[test]
fn a_trained_model_uses_its_actions() {
    use candle_core::Device;
    use wmnav::train::FeatureWindows;
    use wmnav_planner::nn::AdamWConfig;
    use wmnav_planner::wm::config::{ActionNorm, PredictorConfig, PredictorKind};
    use wmnav_planner::wm::diagnostics::diagnose;
    use wmnav_planner::wm::recipe::{Preset, Recipe};
    use wmnav_planner::wm::trainer::{Trainer, TrainerState};

    let d = temp("data-actions");
    let mut cfg = RecordConfig::new(RecordKind::Mixed, 4, 4, 30, 3);
    cfg.camera.width = 32;
    cfg.camera.height = 32;
    record(&cfg, &d, false).unwrap();
    let ds = Dataset::open(&d).unwrap();
    wmnav::features::encode_poses(&ds, false).unwrap();
    let split = |s| FeatureWindows::load(&ds, "pose", s, (2, 2), 4).unwrap();
    let mut train = split(wmnav::record::Split::Train);
    // Held-out windows where there are any (the split of 4 scenes may leave val empty).
    let held = [wmnav::record::Split::Val, wmnav::record::Split::Test]
        .into_iter()
        .map(split)
        .find(|w| !w.is_empty())
        .unwrap();
    // Judged at the horizon it was trained on (the first phase of the curriculum, K = 2).
    let val = held.fixed_windows(32, 2).unwrap().unwrap();
    let state = TrainerState {
        recipe: Recipe::Base,
        preset: Preset::Cpu,
        config: PredictorConfig {
            kind: PredictorKind::AdaLn,
            feat_dim: train.dim(),
            grid: (2, 2),
            context: 4,
            dim: 32,
            depth: 2,
            heads: 2,
            mlp_ratio: 2,
            action_embed: 10,
            delta: true,
            action_norm: Some(ActionNorm::measure(&train.actions())),
        },
        optimizer: AdamWConfig::default(),
        step: 0,
        seed: 1,
        encoder: "pose".into(),
        act_negatives: None,
        act_negative_kind: wmnav_planner::wm::ActNegatives::Cyclic,
        act_weight: wmnav_planner::wm::trainer::PAPER_ACT_WEIGHT,
        mcr_end_pose: false,
        mcr_idle: false,
        pool_weight: 0.0,
        balance_motion: 0.0,
        schedule_scale: 1.0,
        lr_scale: 1.0,
        training_data: Vec::new(),
        encoder_fingerprint: None,
    };
    let mut t = Trainer::new(state, &Device::Cpu).unwrap();
    let seen = train.fixed_windows(32, 2).unwrap().unwrap();
    let before = diagnose(t.model(), &val, 0.5).unwrap();
    for _ in 0..300 {
        t.train_step(&mut train).unwrap().unwrap();
    }
    let after = diagnose(t.model(), &val, 0.5).unwrap();
    const THRESHOLD: f64 = 0.25;
    assert!(
        before.action_sensitivity < THRESHOLD,
        "untrained: {before:?}"
    );
    assert!(after.action_sensitivity > THRESHOLD, "trained: {after:?}");
    assert!(
        after.shuffle_penalty() > 0.05,
        "shuffled actions barely hurt: {after:?}"
    );
    eprintln!("untrained {before:?}\ntrained {after:?}");
    // An AdaLN-Zero delta model starts by predicting no change at all; the
    // trained one predicts a real part of it.
    let ratio = |d: &wmnav_planner::wm::diagnostics::Diagnostics| d.change_ratio.unwrap();
    assert!(ratio(&before) < 0.05, "untrained: {before:?}");
    assert!(ratio(&after) > 0.2, "trained: {after:?}");
    // It learned the dynamics of what it saw: below copying the last frame.
    let fit = diagnose(t.model(), &seen, 0.5).unwrap();
    eprintln!("training windows {fit:?}");
    assert!(fit.gain_over_copy() > 0.2, "{fit:?}");
}
