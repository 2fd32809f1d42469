//! The oracle turns around in narrow corridors (issue 16: it used to rock
//! back and forth for 45 steps in a 1.8 m corridor): a goal behind the robot
//! in corridors 1.8 m and 1.5 m clear, on the robot's axis and off it, is
//! reached in a few steps without touching a wall or being blocked.

use std::path::Path;
use std::process::Command;

/// A straight corridor `clear` metres wide between the walls' faces (walls
/// 0.15 m thick), 12 m long, with two turn-around episodes.
fn corridor(clear: f64) -> String {
    let (south, north) = (0.1, 0.1 + 0.15 + clear);
    let mid = (south + north) / 2.0;
    let top = north + 0.15;
    format!(
        r##"format = "wmnav-scene/1"
name = "corridor"
kind = "indoor"
floor = "f"
walls = [
  {{ from = [0.0, {south}], to = [12.0, {south}], material = "w" }},
  {{ from = [12.0, {north}], to = [0.0, {north}], material = "w" }},
  {{ from = [0.1, 0.0], to = [0.1, {top}], material = "w" }},
  {{ from = [11.9, {top}], to = [11.9, 0.0], material = "w" }},
]

[bounds]
min = [0.0, 0.0]
max = [12.0, {top}]

[materials]
f = {{ colour = "#777777" }}
w = {{ colour = "#aa8866" }}

[[episodes]]
id = "behind"
tier = "short"
start = {{ x = 6.0, y = {mid}, yaw_deg = 0.0 }}
goal = {{ x = 2.5, y = {mid}, yaw_deg = 180.0 }}

[[episodes]]
id = "behind-offset"
tier = "short"
start = {{ x = 6.0, y = {low}, yaw_deg = 20.0 }}
goal = {{ x = 3.0, y = {high}, yaw_deg = 180.0 }}
"##,
        low = mid - 0.15,
        high = mid + 0.1,
    )
}

fn episode(scene: &Path, id: &str, out: &Path) -> serde_json::Value {
    let o = Command::new(env!("CARGO_BIN_EXE_wmnav"))
        .args(["episode", "--agent", "oracle", "--episode", id, "--scene"])
        .arg(scene)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_str(&std::fs::read_to_string(out.join("result.json")).unwrap()).unwrap()
}

#[test]
fn the_oracle_turns_around_in_corridors_of_1_8_and_1_5_metres() {
    let dir = std::env::temp_dir().join(format!("wmnav-corridor-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    for clear in [1.8, 1.5] {
        let scene = dir.join(format!("corridor-{clear}.toml"));
        std::fs::write(&scene, corridor(clear)).unwrap();
        for id in ["behind", "behind-offset"] {
            let r = episode(&scene, id, &dir.join(format!("{clear}-{id}")));
            let what = format!("{clear} m corridor, {id}: {r}");
            assert_eq!(r["success"], true, "{what}");
            assert_eq!(r["collisions"], 0, "{what}");
            assert_eq!(r["blocked_steps"], 0, "{what}");
            // A 180 deg turn at 1.5 rad/s is 5 steps of 0.5 s, the drive 6-7.
            assert!(r["steps"].as_u64().unwrap() <= 16, "{what}");
        }
    }
}
