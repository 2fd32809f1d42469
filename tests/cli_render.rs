//! `wmnav render` as a user runs it: views, goal images, maps and bad input.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use wmnav::renderer::RgbImage;

fn wmnav(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_wmnav"))
        .args(args)
        .output()
        .expect("wmnav runs")
}

fn out_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("wmnav-render-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn scene(name: &str) -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("scenes/library")
        .join(name)
        .to_str()
        .unwrap()
        .to_string()
}

#[test]
fn renders_a_view_of_the_requested_size() {
    let d = out_dir("view");
    let png = d.join("view.png");
    let out = wmnav(&[
        "render",
        &scene("office.toml"),
        "--pose",
        "3,7,-30",
        "--width",
        "80",
        "--height",
        "60",
        "-o",
        png.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(String::from_utf8_lossy(&out.stderr).contains("adapter: "));
    let img = RgbImage::load_png(&png).unwrap();
    assert_eq!((img.width, img.height), (80, 60));
    // Not a blank frame.
    assert!(img.data.iter().any(|v| *v != img.data[0]));
}

#[test]
fn goal_image_and_map_of_an_episode() {
    let d = out_dir("episode");
    let goal = d.join("goal.png");
    let out = wmnav(&[
        "render",
        &scene("park.toml"),
        "--episode",
        "short-00",
        "-o",
        goal.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(RgbImage::load_png(&goal).unwrap().width, 96);
    let map = d.join("map.png");
    let out = wmnav(&[
        "render",
        &scene("park.toml"),
        "--map",
        "--episode",
        "short-00",
        "--ppm",
        "10",
        "-o",
        map.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let img = RgbImage::load_png(&map).unwrap();
    assert_eq!((img.width, img.height), (300, 260));
    // The start (green) and goal (red) markers are drawn.
    let has = |c: [u8; 3]| img.data.chunks(3).any(|p| p == c);
    assert!(has([30, 200, 60]) && has([230, 40, 40]));
}

#[test]
fn bad_input_exits_2_with_a_message() {
    let d = out_dir("bad");
    let png = d.join("x.png");
    let png = png.to_str().unwrap();
    let out = wmnav(&[
        "render",
        &scene("park.toml"),
        "--episode",
        "nope",
        "-o",
        png,
    ]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("no episode \"nope\"") && err.contains("short-00"),
        "{err}"
    );
    let out = wmnav(&["render", &scene("park.toml"), "--pose", "1,2", "-o", png]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("write X,Y,YAW"));
    let out = wmnav(&["render", &scene("park.toml"), "-o", png]);
    assert_eq!(out.status.code(), Some(2));
    let out = wmnav(&[
        "render",
        &scene("park.toml"),
        "--pose",
        "1,2,0",
        "--width",
        "0",
        "-o",
        png,
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("each side must be 1 to"));
    assert!(!Path::new(png).exists());
}
