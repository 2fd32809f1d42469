//! The episode sampler and the oracle agree: every short episode sampled
//! for a generated scene is one the privileged oracle finishes (same
//! planning clearance, turning room at start and goal, no long detour, and
//! last the oracle itself run on each candidate in the simulator).
//! CI runs 13 scenes; docs/scene-format.md gives the count over 200.

use std::path::PathBuf;
use std::process::Command;

fn wmnav(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_wmnav"))
        .args(args)
        .output()
        .expect("wmnav runs")
}

#[test]
fn the_oracle_finishes_every_sampled_short_episode_of_generated_scenes() {
    let dir = std::env::temp_dir().join(format!("wmnav-oracle-sampled-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let mut suite = String::from(
        "format = \"wmnav-suite/1\"\nname = \"sampled\"\nseeds = [0]\n\n[agent]\nname = \"oracle\"\n",
    );
    // Six seeds of each kind, and indoor 6007, whose first short episode the
    // oracle did not finish before the sampler ran the oracle on every
    // candidate (it ended blocked at a doorway 5.7 m from the goal).
    let scenes = (100..106)
        .flat_map(|s| [("indoor", s), ("outdoor", s)])
        .chain([("indoor", 6007)]);
    {
        for (kind, seed) in scenes {
            let file: PathBuf = dir.join(format!("{kind}-{seed}.toml"));
            let o = wmnav(&[
                "scene",
                "gen",
                "--kind",
                kind,
                "--seed",
                &seed.to_string(),
                "--near",
                "0",
                "-o",
                file.to_str().unwrap(),
            ]);
            assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
            suite.push_str(&format!(
                "\n[[scenes]]\nfile = {:?}\ntiers = [\"short\"]\n",
                file.to_str().unwrap()
            ));
        }
    }
    let path = dir.join("suite.toml");
    std::fs::write(&path, suite).unwrap();
    let out = dir.join("out");
    let o = wmnav(&[
        "eval",
        "--suite",
        path.to_str().unwrap(),
        "--no-pictures",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = std::fs::read_to_string(out.join("results.jsonl")).unwrap();
    let rows: Vec<serde_json::Value> = text
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert!(
        rows.len() >= 60,
        "only {} short episodes sampled",
        rows.len()
    );
    let failed: Vec<String> = rows
        .iter()
        .filter(|r| r["success"] != true)
        .map(|r| format!("{}/{} ({})", r["scene"], r["episode"], r["failure"]))
        .collect();
    assert!(failed.is_empty(), "the oracle failed {failed:?}");
}
