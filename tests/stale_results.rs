//! A run folder remembers what its results depend on (program, suite and
//! scene contents, agent, model): resuming with changed inputs is refused
//! with exit 2 naming the change, `--rerun-stale` starts over, and
//! `regress` refuses baselines of another suite or missing scenes.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn wmnav(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_wmnav"))
        .args(args)
        .output()
        .expect("wmnav runs")
}

fn temp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("wmnav-stale-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// A copy of the office scene and a one-scene oracle suite on it, in `dir`.
fn setup(dir: &Path) -> (PathBuf, PathBuf) {
    let scene = dir.join("office.toml");
    std::fs::copy(root().join("scenes/library/office.toml"), &scene).unwrap();
    let suite = dir.join("suite.toml");
    std::fs::write(
        &suite,
        "format = \"wmnav-suite/1\"\nname = \"stale\"\nseeds = [0]\n\n[agent]\nname = \"oracle\"\n\n\
         [[scenes]]\nfile = \"office.toml\"\nepisodes = [\"near-00\", \"near-01\"]\n",
    )
    .unwrap();
    (scene, suite)
}

fn text(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

#[test]
fn changed_inputs_are_refused_on_resume_and_rerun_with_the_flag() {
    let dir = temp("resume");
    let (scene, suite) = setup(&dir);
    let out = dir.join("out");
    let run = |extra: &[&str]| {
        let mut args = vec![
            "eval",
            "--suite",
            suite.to_str().unwrap(),
            "--no-pictures",
            "--out",
        ];
        args.push(out.to_str().unwrap());
        args.extend_from_slice(extra);
        wmnav(&args)
    };
    assert!(run(&[]).status.success());
    // Same inputs: resumes (nothing to do) and succeeds.
    assert!(run(&[]).status.success());
    let manifest = std::fs::read_to_string(out.join("run.json")).unwrap();
    assert!(manifest.contains("\"program\": \"wmnav "), "{manifest}");
    assert!(manifest.contains("scene_hashes"));

    // An edited scene file (a comment is enough: the file is what is hashed).
    let mut s = std::fs::read_to_string(&scene).unwrap();
    s.push_str("\n# edited\n");
    std::fs::write(&scene, s).unwrap();
    let o = run(&[]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(text(&o).contains("scene file office"), "{}", text(&o));
    assert!(text(&o).contains("--rerun-stale"));
    // The old results are still there.
    assert_eq!(
        std::fs::read_to_string(out.join("results.jsonl"))
            .unwrap()
            .lines()
            .count(),
        2
    );

    // An edited suite file.
    let mut t = std::fs::read_to_string(&suite).unwrap();
    t.push_str("# edited\n");
    std::fs::write(&suite, t).unwrap();
    let o = run(&[]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        text(&o).contains("the suite file's contents"),
        "{}",
        text(&o)
    );

    // --rerun-stale discards and reruns.
    let o = run(&["--rerun-stale"]);
    assert!(o.status.success(), "{}", text(&o));
    assert_eq!(
        std::fs::read_to_string(out.join("results.jsonl"))
            .unwrap()
            .lines()
            .count(),
        2
    );
    assert!(run(&[]).status.success());
}

#[test]
fn regress_refuses_a_baseline_of_another_suite_or_one_missing_a_scene() {
    let dir = temp("regress");
    let (_, suite) = setup(&dir);
    // A baseline of another suite (the shipped default suite's).
    let other = root().join("scenes/suites/baselines/default-oracle.json");
    let o = wmnav(&[
        "regress",
        "--suite",
        suite.to_str().unwrap(),
        "--baseline",
        other.to_str().unwrap(),
        "--out",
        dir.join("r1").to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(
        text(&o).contains("a baseline of suite \"default\""),
        "{}",
        text(&o)
    );

    // A baseline of this suite without the office: the scene would go unchecked.
    let base = dir.join("base.json");
    let o = wmnav(&[
        "regress",
        "--suite",
        suite.to_str().unwrap(),
        "--baseline",
        base.to_str().unwrap(),
        "--update-baseline",
        "--out",
        dir.join("r2").to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&base).unwrap()).unwrap();
    v["per_scene"] = serde_json::Value::Array(Vec::new());
    std::fs::write(&base, v.to_string()).unwrap();
    let o = wmnav(&[
        "regress",
        "--suite",
        suite.to_str().unwrap(),
        "--baseline",
        base.to_str().unwrap(),
        "--out",
        dir.join("r3").to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(
        text(&o).contains("no figures for scene(s) office"),
        "{}",
        text(&o)
    );
}

#[test]
fn merge_refuses_to_write_over_one_of_its_inputs() {
    let dir = temp("merge");
    let (_, suite) = setup(&dir);
    let out = dir.join("out");
    let o = wmnav(&[
        "eval",
        "--suite",
        suite.to_str().unwrap(),
        "--no-pictures",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let before = std::fs::read_to_string(out.join("results.jsonl")).unwrap();
    let o = wmnav(&[
        "merge",
        out.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(
        text(&o).contains("one of the folders to merge"),
        "{}",
        text(&o)
    );
    assert_eq!(
        std::fs::read_to_string(out.join("results.jsonl")).unwrap(),
        before
    );
}
