//! Each class of malformed scene file gives a message naming the place and a
//! fix. The cases are data: a change to a valid base file, then the expected
//! line, column and message fragment.

use std::path::Path;

use wmnav_scenes::{parse_scene, LoadSceneError, ValidateConfig};

const BASE: &str = r##"format = "wmnav-scene/1"
name = "fixture"
kind = "indoor"
floor = "grey"
ceiling = "grey"

[bounds]
min = [0.0, 0.0]
max = [12.0, 8.0]

[materials.grey]
colour = "#808080"

[materials.red]
colour = "#c03020"
pattern = "bricks"
scale = 0.25

[[walls]]
from = [6.0, 0.0]
to = [6.0, 5.0]
material = "red"

[[boxes]]
center = [9.0, 6.0]
size = [1.0, 1.0]
height = 0.8
material = "red"

[[episodes]]
id = "a"
tier = "short"
start = { x = 2.0, y = 2.0, yaw_deg = 0.0 }
goal = { x = 4.0, y = 6.0, yaw_deg = 90.0 }

[[episodes]]
id = "b"
tier = "long"
start = { x = 2.0, y = 2.0, yaw_deg = 0.0 }
goal = { x = 10.0, y = 2.0, yaw_deg = 0.0 }
"##;

/// Parses `BASE` with `from` replaced by `to` and checks the first reported
/// problem's line, column and message.
fn check(from: &str, to: &str, line: usize, column: usize, fragment: &str) {
    assert!(BASE.contains(from), "fixture lacks {from:?}");
    let text = BASE.replacen(from, to, 1);
    let err = parse_scene(&text, Path::new("fixture.toml"), &ValidateConfig::default())
        .expect_err("the malformed file was accepted");
    let (loc, msg) = match &err {
        LoadSceneError::Syntax {
            location, message, ..
        } => (*location, message.clone()),
        LoadSceneError::Invalid { problems, .. } => {
            let p = &problems[0];
            (
                p.location,
                format!(
                    "{}: {} (fix: {})",
                    p.problem.path, p.problem.message, p.problem.fix
                ),
            )
        }
        LoadSceneError::Io { .. } => panic!("unexpected io error"),
    };
    let shown = err.to_string();
    assert!(
        shown.starts_with(&format!("fixture.toml:{line}:{column}:")),
        "shown as {shown:?}"
    );
    assert_eq!((loc.line, loc.column), (line, column), "{msg}");
    assert!(msg.contains(fragment), "{msg:?} lacks {fragment:?}");
}

#[test]
fn base_fixture_is_valid() {
    let s = parse_scene(BASE, Path::new("fixture.toml"), &ValidateConfig::default()).unwrap();
    assert_eq!(s.episodes.len(), 2);
}

#[test]
fn syntax_error_has_line_and_column() {
    // The unclosed array runs on into the next table header, where the parser stops.
    check(
        "max = [12.0, 8.0]",
        "max = [12.0, 8.0",
        11,
        1,
        "TOML syntax error",
    );
}

#[test]
fn wrong_type_has_line_and_column() {
    check("height = 0.8", "height = \"tall\"", 27, 10, "invalid type");
}

#[test]
fn unknown_field_is_rejected() {
    check(
        "scale = 0.25",
        "scael = 0.25",
        17,
        1,
        "unknown field `scael`",
    );
}

#[test]
fn missing_field_is_named() {
    check("tier = \"short\"\n", "", 30, 1, "missing field `tier`");
}

#[test]
fn bad_colour_is_explained() {
    check(
        "colour = \"#c03020\"",
        "colour = \"red\"",
        15,
        10,
        "#rrggbb",
    );
}

#[test]
fn missing_or_other_format_is_refused() {
    check("format = \"wmnav-scene/1\"\n", "", 1, 1, "missing `format`");
    check(
        "format = \"wmnav-scene/1\"",
        "format = \"wmnav-scene/9\"",
        1,
        10,
        "unsupported scene format",
    );
}

#[test]
fn unknown_material_names_the_known_ones() {
    check(
        "to = [6.0, 5.0]\nmaterial = \"red\"",
        "to = [6.0, 5.0]\nmaterial = \"blue\"",
        22,
        12,
        "unknown material \"blue\"",
    );
    check(
        "to = [6.0, 5.0]\nmaterial = \"red\"",
        "to = [6.0, 5.0]\nmaterial = \"blue\"",
        22,
        12,
        "grey, red",
    );
}

#[test]
fn degenerate_geometry_is_refused() {
    check(
        "to = [6.0, 5.0]",
        "to = [6.0, 0.01]",
        19,
        1,
        "walls[0]: wall from",
    );
    check(
        "size = [1.0, 1.0]",
        "size = [1.0, 0.0]",
        26,
        8,
        "size[1] is 0",
    );
}

#[test]
fn non_finite_geometry_is_refused() {
    check(
        "center = [9.0, 6.0]",
        "center = [9.0, nan]",
        24,
        1,
        "not finite",
    );
    check("to = [6.0, 5.0]", "to = [6.0, inf]", 19, 1, "not finite");
}

#[test]
fn duplicate_episode_ids_are_refused() {
    check(
        "id = \"b\"",
        "id = \"a\"",
        37,
        6,
        "duplicate episode id \"a\"",
    );
}

#[test]
fn pose_outside_bounds_is_refused() {
    check(
        "goal = { x = 4.0, y = 6.0",
        "goal = { x = 4.0, y = 7.9",
        34,
        8,
        "leaves the bounds",
    );
}

#[test]
fn pose_overlapping_an_obstacle_is_refused() {
    // The body is 0.99 m long: its nose at x = 2.5 + 0.495 reaches the wall's face at 5.925.
    check(
        "start = { x = 2.0, y = 2.0, yaw_deg = 0.0 }\ngoal = { x = 4.0",
        "start = { x = 5.5, y = 2.0, yaw_deg = 0.0 }\ngoal = { x = 4.0",
        33,
        9,
        "overlaps walls[0]",
    );
}

#[test]
fn unreachable_goal_is_refused() {
    // Close the gap above the wall: the right half becomes unreachable.
    check(
        "to = [6.0, 5.0]",
        "to = [6.0, 8.0]",
        40,
        8,
        "goal unreachable",
    );
}

#[test]
fn tier_must_match_the_geodesic_distance() {
    check(
        "tier = \"long\"",
        "tier = \"short\"",
        38,
        8,
        "set tier = \"long\"",
    );
}

#[test]
fn every_problem_is_reported_not_just_the_first() {
    let text = BASE.replacen("id = \"b\"", "id = \"a\"", 1).replacen(
        "material = \"red\"",
        "material = \"blue\"",
        1,
    );
    let Err(LoadSceneError::Invalid { problems, .. }) =
        parse_scene(&text, Path::new("f.toml"), &ValidateConfig::default())
    else {
        panic!("expected validation problems");
    };
    assert_eq!(problems.len(), 2, "{problems:?}");
}

#[test]
fn names_and_ids_that_would_leave_a_report_folder_are_refused() {
    check(
        "name = \"fixture\"",
        "name = \"a/../escape\"",
        2,
        8,
        "contains '/'",
    );
    check(
        "name = \"fixture\"",
        "name = \".hidden\"",
        2,
        8,
        "starts with '.'",
    );
    check("id = \"a\"", "id = \"a/../../b\"", 31, 6, "contains '/'");
    check("id = \"a\"", "id = \"a b\"", 31, 6, "contains ' '");
    let long = format!("id = \"{}\"", "x".repeat(65));
    check("id = \"a\"", &long, 31, 6, "at most 64");
}

#[test]
fn absurd_values_are_refused() {
    check(
        "[bounds]",
        "[task]\nsuccess_distance = 1e9\n\n[bounds]",
        8,
        20,
        "success_distance is 1e9",
    );
    check(
        "tier = \"short\"\n",
        "tier = \"short\"\nmax_steps = 4000000000\n",
        33,
        13,
        "more than 100000",
    );
    check(
        "center = [9.0, 6.0]",
        "center = [9.0, 6.0e6]",
        24,
        1,
        "outside the bounds",
    );
    check(
        "size = [1.0, 1.0]",
        "size = [1.0, 1e12]",
        26,
        8,
        "largest scene side",
    );
}

#[test]
fn a_scene_with_too_many_obstacles_is_refused_before_rendering() {
    let mut extra = String::new();
    for i in 0..20_001 {
        let (x, y) = (0.5 + (i % 100) as f64 * 0.1, 0.5 + (i / 100) as f64 * 0.03);
        extra.push_str(&format!(
            "\n[[boxes]]\ncenter = [{x:.2}, {y:.2}]\nsize = [0.05, 0.05]\nheight = 0.1\nmaterial = \"red\"\n"
        ));
    }
    let text = format!("{}{extra}", BASE.split("[[episodes]]").next().unwrap());
    let err = parse_scene(&text, Path::new("fixture.toml"), &ValidateConfig::default())
        .expect_err("a scene of 20,002 obstacles was accepted");
    assert!(err.to_string().contains("more than 20000"), "{err}");
}
