//! Suite files with settings that make no sense are refused at load with a
//! message naming the file and the setting (and `wmnav eval` exits 2, no panic).

use std::path::{Path, PathBuf};
use std::process::Command;

use wmnav::suite::Suite;

fn temp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("wmnav-suite-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A suite of two office episodes with `agent` (a TOML table body), `extra`
/// top-level lines and `entry` lines in the scene entry.
fn suite(dir: &Path, name: &str, agent: &str, extra: &str, entry: &str) -> PathBuf {
    let office = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/library/office.toml");
    let text = format!(
        "format = \"wmnav-suite/1\"\nname = \"v\"\nexecutor = \"guarded\"\n{extra}\n\n\
         [agent]\n{agent}\n\n[[scenes]]\nfile = {office:?}\n{entry}\n"
    );
    let p = dir.join(format!("{name}.toml"));
    std::fs::write(&p, text).unwrap();
    p
}

fn refused(p: &Path, fragment: &str) {
    let e = Suite::load(p)
        .expect_err("the suite was accepted")
        .to_string();
    assert!(e.starts_with(&p.display().to_string()), "{e}");
    assert!(e.contains(fragment), "{e:?} lacks {fragment:?}");
}

#[test]
fn bad_agent_settings_thresholds_seeds_and_entries_are_refused_with_the_file_named() {
    let dir = temp("bad");
    let eps = "episodes = [\"near-00\", \"near-01\"]";
    let oracle = |s: &str| format!("name = \"oracle\"\nsettings = {{ {s} }}");
    let cases = [
        (oracle("lookahead = nan"), "", eps.to_string(), "lookahead = NaN"),
        (oracle("lookahead = -3.0"), "", eps.into(), "lookahead = -3"),
        (oracle("max_speed = 1e9"), "", eps.into(), "max_speed = 1e9"),
        (oracle("clearance = -0.1"), "", eps.into(), "clearance"),
        (
            "name = \"random\"\nsettings = { prior = { v_mean = 0.5, v_std = nan, omega_std = 0.7, rho = 0.5, v_max = 1.0, omega_max = 1.5, dt = 0.5 } }".into(),
            "",
            eps.into(),
            "prior.v_std",
        ),
        (
            "name = \"cem-dynamics\"\nsettings = { cem = { samples = 0 } }".into(),
            "",
            eps.into(),
            "samples 0",
        ),
        (
            "name = \"wm\"\nsettings = { model = \"m\", cem = { horizon = 100000 } }".into(),
            "",
            eps.into(),
            "horizon",
        ),
        (
            "name = \"wm\"\nsettings = { model = \"m\", stop_cost = inf }".into(),
            "",
            eps.into(),
            "stop_cost",
        ),
        (
            "name = \"wm\"\nsettings = { model = \"m\", change_scale = 0.0 }".into(),
            "",
            eps.into(),
            "change_scale = 0",
        ),
        (
            "name = \"wm\"\nsettings = { model = \"m\", error_cost = { turn = [0.1, nan] } }".into(),
            "",
            eps.into(),
            "error_cost.turn = NaN",
        ),
        (
            "name = \"wm\"\nsettings = { model = \"m\", error_cost = { turns = [0.1] } }".into(),
            "",
            eps.into(),
            "turns",
        ),
        ("name = \"oracle\"".into(), "seeds = [0, 0]", eps.into(), "seed 0 is listed twice"),
        (
            "name = \"oracle\"".into(),
            "[task]\nsuccess_distance = 1e9",
            eps.into(),
            "success_distance",
        ),
        (
            "name = \"oracle\"".into(),
            "[task]\nsuccess_heading_deg = 0.0",
            eps.into(),
            "success_heading_deg",
        ),
        (
            "name = \"oracle\"".into(),
            "",
            format!("{eps}\ntiers = [\"near\"]"),
            "both tiers and episodes",
        ),
    ];
    for (i, (agent, extra, entry, fragment)) in cases.iter().enumerate() {
        let p = suite(&dir, &format!("case{i}"), agent, extra, entry);
        refused(&p, fragment);
    }
    // The CLI turns it into exit code 2 with the message, not a panic.
    let p = suite(&dir, "cli", &oracle("lookahead = nan"), "", eps);
    let o = Command::new(env!("CARGO_BIN_EXE_wmnav"))
        .args(["eval", "--suite", p.to_str().unwrap(), "--out"])
        .arg(dir.join("out"))
        .output()
        .unwrap();
    assert_eq!(
        o.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(String::from_utf8_lossy(&o.stderr).contains("lookahead = NaN"));
}

#[test]
fn a_wm_suite_without_a_model_loads_so_the_command_line_can_give_one() {
    let dir = temp("wm");
    let p = suite(&dir, "wm", "name = \"wm\"", "", "episodes = [\"near-00\"]");
    Suite::load(&p).unwrap();
    let p = suite(
        &dir,
        "ok",
        "name = \"oracle\"\nsettings = { lookahead = 1.0 }",
        "seeds = [0, 1]",
        "tiers = [\"near\"]",
    );
    assert_eq!(Suite::load(&p).unwrap().runs.len(), 24);
}

/// `--set KEY=VALUE` overrides an agent setting on the command line, with
/// the same validation as the suite's settings.
#[test]
fn set_overrides_agent_settings_and_is_validated() {
    let run = |set: &[&str]| {
        let office = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/library/office.toml");
        let out = temp(&format!("set-{}", set.len()));
        let mut args: Vec<String> = [
            "episode",
            "--scene",
            office.to_str().unwrap(),
            "--episode",
            "near-00",
            "--agent",
            "oracle",
            "--out",
            out.to_str().unwrap(),
        ]
        .iter()
        .map(|s| s.to_string())
        .collect();
        for s in set {
            args.push("--set".into());
            args.push(s.to_string());
        }
        Command::new(env!("CARGO_BIN_EXE_wmnav"))
            .args(&args)
            .output()
            .unwrap()
    };
    let ok = run(&["lookahead=0.9", "max_speed=0.5"]);
    assert!(
        ok.status.success(),
        "{}",
        String::from_utf8_lossy(&ok.stderr)
    );
    for (set, fragment) in [
        (&["lookahead=nan"][..], "lookahead = NaN"),
        (&["lookahead=-3.0"], "lookahead = -3"),
        (&["bogus=1"], "bogus"),
        (&["lookahead"], "KEY=VALUE"),
        (&["max_speed=0.5", "max_speed.x=1"], "not a table"),
    ] {
        let o = run(set);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "--set {set:?}: {err}");
        assert!(
            err.contains(fragment),
            "--set {set:?}: {err:?} lacks {fragment:?}"
        );
    }
}
