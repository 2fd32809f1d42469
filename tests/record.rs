//! The dataset recorder: determinism, alignment of actions and frames,
//! splits by scene, resuming.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::Command;

use wmnav::record::{
    check_alignment, record, windows, Dataset, RecordConfig, RecordKind, Split, WindowSpec,
};
use wmnav::renderer::{Renderer, RendererConfig};
use wmnav::scenes::Pose2;
use wmnav::scenes::{load_scene, ValidateConfig};

fn temp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("wmnav-record-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn small() -> RecordConfig {
    RecordConfig::new(RecordKind::Mixed, 3, 2, 24, 7)
}

/// `wmnav record` on one-trajectory, 4-step, 16-pixel data with `args` added.
fn record_cli(args: &[&std::ffi::OsStr]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_wmnav"))
        .args([
            "record",
            "--trajectories",
            "1",
            "--steps",
            "4",
            "--size",
            "16",
        ])
        .args(args)
        .output()
        .unwrap()
}

fn files(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut out = Vec::new();
    for sub in ["", "scenes", "trajectories"] {
        let d = dir.join(sub);
        let mut names: Vec<_> = std::fs::read_dir(&d)
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| p.is_file())
            .collect();
        names.sort();
        for p in names {
            out.push((
                p.strip_prefix(dir).unwrap().display().to_string(),
                std::fs::read(&p).unwrap(),
            ));
        }
    }
    out
}

#[test]
fn recording_is_deterministic_per_seed_and_resumes_exactly() {
    let (a, b) = (temp("a"), temp("b"));
    record(&small(), &a, false).unwrap();
    record(&small(), &b, false).unwrap();
    let fa = files(&a);
    assert_eq!(
        fa.len(),
        1 + 3 + 3 + 6,
        "{:?}",
        fa.iter().map(|f| &f.0).collect::<Vec<_>>()
    );
    assert_eq!(fa, files(&b));
    // Another seed, other data.
    let c = temp("c");
    let mut other = small();
    other.seed = 8;
    record(&other, &c, false).unwrap();
    assert_ne!(files(&c), fa);
    // Interrupt: lose two trajectories and the manifests, leave a torn temporary file.
    let traj = std::fs::read_dir(b.join("trajectories"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect::<Vec<_>>();
    std::fs::remove_file(&traj[0]).unwrap();
    std::fs::remove_file(&traj[3]).unwrap();
    std::fs::write(traj[0].with_extension("safetensors.tmp"), b"torn").unwrap();
    for s in ["train", "val", "test"] {
        std::fs::remove_file(b.join(format!("manifest-{s}.json"))).unwrap();
    }
    let s = record(&small(), &b, false).unwrap();
    assert_eq!((s.written, s.skipped), (2, 4));
    let _ = std::fs::remove_file(traj[0].with_extension("safetensors.tmp"));
    assert_eq!(files(&b), fa);
}

/// Mean |forward speed| and the share of steps turning faster than 1 rad/s,
/// over every split's trajectories of a dataset.
fn action_stats(dir: &Path) -> (f64, f64, usize) {
    let (mut v, mut fast, mut n) = (0.0, 0usize, 0usize);
    for actions in trajectory_actions(dir) {
        for a in actions {
            v += f64::from(a[0]).abs() / 0.5;
            fast += usize::from((f64::from(a[2]).atan2(f64::from(a[3])) / 0.5).abs() > 1.0);
            n += 1;
        }
    }
    (v / n as f64, fast as f64 / n as f64, n)
}

/// The recorded actions of every trajectory of every split of a dataset.
fn trajectory_actions(dir: &Path) -> Vec<Vec<[f32; 4]>> {
    let ds = Dataset::open(dir).unwrap();
    let mut out = Vec::new();
    for split in [Split::Train, Split::Val, Split::Test] {
        for meta in &ds.manifest(split).unwrap().trajectories {
            out.push(ds.load(meta).unwrap().actions);
        }
    }
    out
}

#[test]
fn exploration_segments_are_seeded_and_change_the_actions() {
    let (a, b, off) = (temp("explore-a"), temp("explore-b"), temp("explore-off"));
    let mut cfg = small();
    cfg.noise.p_explore = 0.3;
    record(&cfg, &a, false).unwrap();
    record(&cfg, &b, false).unwrap();
    assert_eq!(
        files(&a),
        files(&b),
        "the same seed records the same exploration"
    );
    record(&small(), &off, false).unwrap();
    let (fa, foff) = (files(&a), files(&off));
    // The trajectories differ; the scenes (drawn before any driving) do not.
    let under = |f: &[(String, Vec<u8>)], folder: &str| -> Vec<Vec<u8>> {
        f.iter()
            .filter(|x| x.0.starts_with(folder))
            .map(|x| x.1.clone())
            .collect()
    };
    assert_ne!(under(&fa, "trajectories"), under(&foff, "trajectories"));
    assert_eq!(under(&fa, "scenes"), under(&foff, "scenes"));
    let text = std::fs::read_to_string(a.join("dataset.json")).unwrap();
    assert!(text.contains("\"p_explore\": 0.3"), "{text}");
    let text = std::fs::read_to_string(off.join("dataset.json")).unwrap();
    assert!(
        !text.contains("p_explore"),
        "p = 0 writes dataset.json as before: {text}"
    );
    // The open-loop prior draws are slower on average than the oracle's
    // driving (v_mean 0.5 m/s, blocked near walls); both turn.
    let ((va, _, na), (voff, _, noff)) = (action_stats(&a), action_stats(&off));
    assert_eq!(na, noff);
    assert!(
        (va - voff).abs() > 0.01,
        "exploration changed the speeds: {va} vs {voff}"
    );
    for d in [a, b, off] {
        let _ = std::fs::remove_dir_all(d);
    }
}

/// Runs of at least `len` consecutive steps that move backwards (dx below
/// -1 mm), the backward steps and all steps, over every split's
/// trajectories of a dataset.
fn backward_runs(dir: &Path, len: usize) -> (usize, usize, usize) {
    let (mut runs, mut back, mut steps) = (0, 0, 0);
    for actions in trajectory_actions(dir) {
        let mut run = 0;
        for a in actions {
            steps += 1;
            if a[0] < -1e-3 {
                back += 1;
                run += 1;
                runs += usize::from(run == len);
            } else {
                run = 0;
            }
        }
    }
    (runs, back, steps)
}

#[test]
fn reversing_segments_are_seeded_and_back_up_for_whole_horizons() {
    let (a, b, off) = (temp("reverse-a"), temp("reverse-b"), temp("reverse-off"));
    let mut cfg = RecordConfig::new(RecordKind::Mixed, 3, 2, 64, 7);
    cfg.noise.p_reverse = 0.1;
    record(&cfg, &a, false).unwrap();
    record(&cfg, &b, false).unwrap();
    assert_eq!(
        files(&a),
        files(&b),
        "the same seed records the same reversing"
    );
    record(
        &RecordConfig::new(RecordKind::Mixed, 3, 2, 64, 7),
        &off,
        false,
    )
    .unwrap();
    let text = std::fs::read_to_string(a.join("dataset.json")).unwrap();
    assert!(text.contains("\"p_reverse\": 0.1"), "{text}");
    let text = std::fs::read_to_string(off.join("dataset.json")).unwrap();
    assert!(
        !text.contains("p_reverse"),
        "p = 0 writes dataset.json as before: {text}"
    );
    // The noisy oracle alone backs up in bursts of one to three steps; the
    // segments back up for a whole CEM horizon (six steps; the first may
    // still roll forwards under the acceleration limit, a speed drawn at 0
    // ends a run). Measured on this data: runs of five or more 8 against 1,
    // backward steps 110 against 45 of 384.
    let ((ra, ba, na), (roff, boff, noff)) = (backward_runs(&a, 5), backward_runs(&off, 5));
    assert_eq!(na, noff);
    assert!(
        ra >= 4 && ra > 3 * roff,
        "reversing runs of five or more steps: {ra} with segments, {roff} without, in {na} steps"
    );
    assert!(
        2 * ba > 3 * boff,
        "steps backwards: {ba} with segments, {boff} without, of {na}"
    );
    for d in [a, b, off] {
        let _ = std::fs::remove_dir_all(d);
    }
}

#[test]
fn splits_are_disjoint_by_scene_and_exclude_the_library() {
    let d = temp("splits");
    let mut cfg = RecordConfig::new(RecordKind::Indoor, 6, 1, 8, 3);
    cfg.camera.width = 32;
    cfg.camera.height = 32;
    record(&cfg, &d, false).unwrap();
    let ds = Dataset::open(&d).unwrap();
    let mut seen = BTreeSet::new();
    let library: BTreeSet<String> = [
        "office",
        "apartment",
        "warehouse",
        "park",
        "campus",
        "parking_lot",
    ]
    .map(String::from)
    .into();
    let mut counts = Vec::new();
    for split in Split::ALL {
        let m = ds.manifest(split).unwrap();
        counts.push(m.scenes.len());
        for s in &m.scenes {
            assert!(seen.insert(s.clone()), "scene {s} in two splits");
            assert!(!library.contains(s));
        }
        for t in &m.trajectories {
            assert!(m.scenes.contains(&t.scene) && t.split == split);
        }
    }
    assert_eq!(counts, vec![4, 1, 1]);
}

#[test]
fn windows_align_actions_and_frames() {
    let d = temp("windows");
    record(&small(), &d, false).unwrap();
    let ds = Dataset::open(&d).unwrap();
    let meta = ds.manifest(Split::Train).unwrap().trajectories[0].clone();
    let mut t = ds.load(&meta).unwrap();
    assert_eq!(
        (t.poses.len(), t.actions.len(), t.collisions.len()),
        (25, 24, 24)
    );
    check_alignment(&t, 1e-4).unwrap();
    // The frames are the camera's views of the poses.
    let scene = load_scene(&d.join(&meta.scene_file), &ValidateConfig::default()).unwrap();
    let mut r = Renderer::new(RendererConfig::default()).unwrap();
    r.upload_scene(&scene);
    let views: Vec<Pose2> = t
        .poses
        .iter()
        .map(|p| Pose2::unwrapped(p[0], p[1], p[2]))
        .collect();
    let again = r
        .render_views(&views, &wmnav::record::camera_config(&meta.camera))
        .unwrap();
    for (i, img) in again.iter().enumerate() {
        assert!(
            img.data == t.frame(i),
            "frame {i} is not the view of pose {i}"
        );
    }
    let spec = WindowSpec {
        context: 4,
        future: 3,
        goal_offset: 6,
        stride: 5,
    };
    let ws = windows(&t, spec);
    assert_eq!(ws.len(), 4); // starts 0, 5, 10, 15: the last needs frame 15 + 3 + 6 = 24.
    for w in &ws {
        assert_eq!(w.context_frames, (w.start..w.start + 4).collect::<Vec<_>>());
        assert_eq!(w.future_frames, vec![w.start + 4, w.start + 5, w.start + 6]);
        assert_eq!(w.goal_frame, w.start + 3 + 6);
        for (i, a) in w.context_actions.iter().enumerate() {
            assert_eq!(*a, t.actions[w.context_frames[i]]);
        }
        assert_eq!(w.future_actions.len(), 2);
    }
    // The check fails on a tampered action.
    t.actions[5][0] += 0.01;
    let e = check_alignment(&t, 1e-4).unwrap_err();
    assert_eq!(e.t, 5);
}

#[test]
fn record_command_refuses_other_settings_in_the_same_folder() {
    let d = temp("cli");
    let run = |seed: &str| {
        record_cli(&[
            "--scenes".as_ref(),
            "1".as_ref(),
            "--seed".as_ref(),
            seed.as_ref(),
            "--out".as_ref(),
            d.as_os_str(),
        ])
    };
    let o = run("1");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stdout).contains("recorded 1 trajectories"));
    let o = run("2");
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("recorded with other settings"));
    // A probability outside [0, 1]: exit 2, the flag and the range named.
    for flag in ["--explore", "--reverse"] {
        let o = record_cli(&[
            flag.as_ref(),
            "1.5".as_ref(),
            "--out".as_ref(),
            temp("cli-bad").as_os_str(),
        ]);
        assert_eq!(o.status.code(), Some(2), "{flag}");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains(flag) && err.contains("[0, 1]"), "{err}");
    }
}

#[test]
fn authored_scene_files_are_recorded_by_name_and_a_bad_one_is_refused() {
    let d = temp("files");
    let lib = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/library");
    let run = |files: &[PathBuf], out: &Path| {
        let mut args: Vec<&std::ffi::OsStr> = Vec::new();
        for f in files {
            args.extend(["--scene-file".as_ref(), f.as_os_str()]);
        }
        args.extend(["--out".as_ref(), out.as_os_str()]);
        record_cli(&args)
    };
    let named = [lib.join("office.toml"), lib.join("park.toml")];
    let o = run(&named, &d);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let ds = Dataset::open(&d).unwrap();
    let mut scenes: Vec<String> = Split::ALL
        .iter()
        .flat_map(|&s| ds.manifest(s).unwrap().scenes)
        .collect();
    scenes.sort();
    assert_eq!(scenes, ["office", "park"]);
    // The recorded trajectory lies in the authored scene: its poses are
    // inside the office's bounds and its frames are the office's views.
    let office = load_scene(&named[0], &ValidateConfig::default()).unwrap();
    let t =
        wmnav::record::read_trajectory(&d.join("trajectories/office-t000.safetensors")).unwrap();
    for p in &t.poses {
        assert!(
            p[0] >= office.bounds.min[0] && p[0] <= office.bounds.max[0],
            "{p:?}"
        );
        assert!(
            p[1] >= office.bounds.min[1] && p[1] <= office.bounds.max[1],
            "{p:?}"
        );
    }
    // A file that is not a scene: exit 2, the file named.
    let bad = temp("bad-scene");
    std::fs::create_dir_all(&bad).unwrap();
    let file = bad.join("broken.toml");
    std::fs::write(&file, "name = \"broken\"\n[bounds\n").unwrap();
    let o = run(&[file], &bad.join("out"));
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("broken.toml:2:"));
    assert!(
        !bad.join("out").exists(),
        "nothing is written for a bad scene file"
    );
}
