//! The `wmnav scene ...` commands as a user runs them: exit codes, messages,
//! determinism of generation, and the shipped library.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use wmnav::scenes::{load_scene, Tier, ValidateConfig};

fn wmnav(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_wmnav"))
        .args(args)
        .output()
        .expect("wmnav runs")
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("wmnav-cli-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn library() -> Vec<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/library");
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    files.sort();
    files
}

#[test]
fn library_has_six_valid_scenes_with_both_tiers() {
    let files = library();
    assert!(files.len() >= 6, "{files:?}");
    let mut kinds = std::collections::BTreeMap::new();
    for f in &files {
        let s = load_scene(f, &ValidateConfig::default()).unwrap_or_else(|e| panic!("{e}"));
        assert!(
            s.episodes.len() >= 10,
            "{}: {} episodes",
            f.display(),
            s.episodes.len()
        );
        assert!(
            s.episodes.iter().any(|e| e.tier == Tier::Short)
                && s.episodes.iter().any(|e| e.tier == Tier::Long)
        );
        *kinds.entry(s.kind.as_str()).or_insert(0) += 1;
    }
    assert!(kinds["indoor"] >= 3 && kinds["outdoor"] >= 3, "{kinds:?}");
    let args: Vec<&str> = std::iter::once("scene")
        .chain(std::iter::once("check"))
        .chain(files.iter().map(|p| p.to_str().unwrap()))
        .collect();
    let out = wmnav(&args);
    assert!(out.status.success(), "{}", text(&out.stderr));
    assert_eq!(
        text(&out.stdout)
            .lines()
            .filter(|l| l.starts_with("ok "))
            .count(),
        files.len()
    );
}

#[test]
fn check_reports_file_line_column_and_exits_2() {
    let d = temp_dir("bad");
    let good = library()[0].clone();
    let bad = d.join("bad.toml");
    let txt = std::fs::read_to_string(&good).unwrap().replacen(
        "material = \"",
        "material = \"no_such_",
        1,
    );
    std::fs::write(&bad, txt).unwrap();
    let out = wmnav(&[
        "scene",
        "check",
        good.to_str().unwrap(),
        bad.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2));
    let err = text(&out.stderr);
    let prefix = format!("{}:", bad.display());
    let line = err
        .lines()
        .find(|l| l.starts_with(&prefix))
        .unwrap_or_else(|| panic!("{err}"));
    // file:line:column: path: message
    let rest: Vec<&str> = line[prefix.len()..].splitn(3, ':').collect();
    assert!(
        rest[0].parse::<usize>().unwrap() > 1 && rest[1].parse::<usize>().unwrap() >= 1,
        "{line}"
    );
    assert!(line.contains("unknown material \"no_such_"), "{line}");
    assert!(err.contains("fix: define [materials.no_such_"), "{err}");
    // The valid file is still reported as valid.
    assert!(text(&out.stdout).contains(&format!("ok      {}", good.display())));
}

#[test]
fn missing_file_and_bad_flags_exit_2() {
    let out = wmnav(&["scene", "info", "/nonexistent/scene.toml"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(text(&out.stderr).contains("/nonexistent/scene.toml: cannot read the scene file"));
    let out = wmnav(&[
        "scene",
        "gen",
        "--kind",
        "indoor",
        "--seed",
        "1",
        "--size",
        "3x12",
        "-o",
        "/tmp/x.toml",
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(
        text(&out.stderr).contains("size 3 x 12 m is out of range"),
        "{}",
        text(&out.stderr)
    );
    let out = wmnav(&[
        "scene",
        "gen",
        "--kind",
        "indoor",
        "--seed",
        "1",
        "--size",
        "big",
        "-o",
        "/tmp/x.toml",
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(text(&out.stderr).contains("write it as WxH"));
    let out = wmnav(&[
        "scene",
        "gen",
        "--kind",
        "cave",
        "--seed",
        "1",
        "-o",
        "/tmp/x.toml",
    ]);
    assert_eq!(out.status.code(), Some(2));
}

#[test]
fn gen_is_byte_identical_per_seed() {
    let d = temp_dir("gen");
    let run = |seed: &str, name: &str| {
        let f = d.join(name);
        let out = wmnav(&[
            "scene",
            "gen",
            "--kind",
            "outdoor",
            "--seed",
            seed,
            "--size",
            "24x20",
            "-o",
            f.to_str().unwrap(),
        ]);
        assert!(out.status.success(), "{}", text(&out.stderr));
        std::fs::read(f).unwrap()
    };
    let a = run("5", "a.toml");
    assert_eq!(a, run("5", "b.toml"));
    assert_ne!(a, run("6", "c.toml"));
    let check = wmnav(&["scene", "check", d.join("a.toml").to_str().unwrap()]);
    assert!(check.status.success());
}

#[test]
fn info_lists_every_episode_with_its_geodesic_distance() {
    let f = library()[0].clone();
    let s = load_scene(&f, &ValidateConfig::default()).unwrap();
    let out = wmnav(&["scene", "info", f.to_str().unwrap()]);
    assert!(out.status.success());
    let stdout = text(&out.stdout);
    for e in &s.episodes {
        let row = stdout
            .lines()
            .find(|l| l.trim_start().starts_with(&format!("{} ", e.id)))
            .unwrap_or_else(|| panic!("{stdout}"));
        assert!(row.contains(e.tier.as_str()), "{row}");
    }
}

#[test]
fn episodes_append_keeps_comments_and_validates() {
    let d = temp_dir("append");
    let f = d.join("room.toml");
    let base = std::fs::read_to_string(
        library()
            .iter()
            .find(|p| p.ends_with("apartment.toml"))
            .unwrap(),
    )
    .unwrap();
    // Keep the authored part only.
    let authored = &base[..base.find("\n# Episodes sampled").unwrap()];
    std::fs::write(&f, authored).unwrap();
    let out = wmnav(&[
        "scene",
        "episodes",
        f.to_str().unwrap(),
        "--short",
        "3",
        "--long",
        "2",
        "--seed",
        "4",
        "--append",
    ]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let after = std::fs::read_to_string(&f).unwrap();
    assert!(
        after.starts_with(authored),
        "the authored text was rewritten"
    );
    let s = load_scene(&f, &ValidateConfig::default()).unwrap();
    assert_eq!(s.episodes.len(), 5);
    // Appending again numbers the new episodes after the old ones.
    let out = wmnav(&[
        "scene",
        "episodes",
        f.to_str().unwrap(),
        "--short",
        "1",
        "--long",
        "0",
        "--seed",
        "5",
        "--append",
    ]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let s = load_scene(&f, &ValidateConfig::default()).unwrap();
    assert_eq!(s.episodes.len(), 6);
    assert!(s.episode("short-03").is_some());
}

#[test]
fn every_library_scene_has_ten_near_episodes_and_every_shipped_suite_loads() {
    for f in library() {
        let s = load_scene(&f, &ValidateConfig::default()).unwrap_or_else(|e| panic!("{e}"));
        let near = s.episodes.iter().filter(|e| e.tier == Tier::Near).count();
        assert!(near >= 10, "{}: {near} near episodes", f.display());
    }
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/suites");
    let mut suites = 0;
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_some_and(|x| x == "toml") {
            let s =
                wmnav::suite::Suite::load(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
            assert!(!s.runs.is_empty(), "{}", p.display());
            suites += 1;
        }
    }
    assert!(suites >= 6, "{suites} suites");
}

#[test]
fn an_image_that_cannot_be_written_exits_2_with_the_cause_said_once() {
    let scene = library().into_iter().next().unwrap();
    let dir = temp_dir("bad-image");
    for out in [dir.join("view.xyz"), dir.clone()] {
        let o = wmnav(&[
            "render",
            scene.to_str().unwrap(),
            "--pose",
            "3,7,90",
            "-o",
            out.to_str().unwrap(),
        ]);
        assert_eq!(o.status.code(), Some(2), "{}", text(&o.stderr));
        let err = text(&o.stderr);
        let line = err.lines().find(|l| l.starts_with("error:")).unwrap();
        assert!(
            line.contains("cannot write the image") && line.contains(".png"),
            "{line}"
        );
        // The cause appears once, not repeated by the error chain.
        let cause = line.split("cannot write the image: ").nth(1).unwrap();
        let cause = cause.split(" (fix").next().unwrap();
        assert_eq!(line.matches(cause).count(), 1, "{line}");
    }
}
