//! Physics of the robot in small scenes built in code: straight driving,
//! turning in place, collisions with walls, determinism.

use wmnav_scenes::{Bounds, Colour, Material, Scene, SceneKind, Wall};
use wmnav_sim::{Pose2, RobotConfig, SimConfig, SimWorld, VelocityCommand};

fn open_room() -> Scene {
    let mut s = Scene::new(
        "open",
        SceneKind::Indoor,
        Bounds {
            min: [0.0, 0.0],
            max: [20.0, 20.0],
        },
    );
    s.materials
        .insert("red".into(), Material::solid(Colour::rgb(200, 30, 30)));
    s
}

fn room_with_wall_at_x(x: f64) -> Scene {
    let mut s = open_room();
    s.walls.push(Wall {
        from: [x, 2.0],
        to: [x, 18.0],
        thickness: 0.2,
        height: 2.5,
        material: "red".into(),
        back_material: None,
    });
    s
}

fn instant_config() -> SimConfig {
    SimConfig {
        robot: RobotConfig {
            max_linear_accel: 1e6,
            max_angular_accel: 1e6,
            ..RobotConfig::default()
        },
        ..SimConfig::default()
    }
}

fn drive(world: &mut SimWorld, cmd: VelocityCommand, steps: usize) -> Vec<wmnav_sim::StepReport> {
    (0..steps).map(|_| world.step(cmd)).collect()
}

#[test]
fn straight_one_metre_per_second_for_two_seconds_moves_two_metres() {
    let scene = open_room();
    let mut w = SimWorld::new(&scene, Pose2::new(5.0, 10.0, 0.0), instant_config());
    let reports = drive(&mut w, VelocityCommand::new(1.0, 0.0), 4);
    let p = w.pose();
    assert!((p.x - 7.0).abs() < 0.02, "x = {}", p.x);
    assert!((p.y - 10.0).abs() < 0.02, "y = {}", p.y);
    assert!(p.yaw.abs() < 1e-3, "yaw = {}", p.yaw);
    assert!(reports.iter().all(|r| !r.collided));
    let travelled: f64 = reports.iter().map(|r| r.distance).sum();
    assert!((travelled - 2.0).abs() < 0.02, "{travelled}");
}

#[test]
fn acceleration_limit_shortens_the_run_by_the_ramp() {
    let scene = open_room();
    let cfg = SimConfig::default();
    let mut w = SimWorld::new(&scene, Pose2::new(5.0, 10.0, 0.0), cfg);
    drive(&mut w, VelocityCommand::new(1.0, 0.0), 4);
    // Ramping 0 -> 1 m/s at a m/s^2 loses 1 / (2a) metres.
    let expected = 2.0 - 1.0 / (2.0 * cfg.robot.max_linear_accel);
    assert!(
        (w.pose().x - 5.0 - expected).abs() < 0.02,
        "x = {}",
        w.pose().x
    );
}

#[test]
fn speed_is_clamped_to_the_limit() {
    let scene = open_room();
    let mut w = SimWorld::new(&scene, Pose2::new(5.0, 10.0, 0.0), instant_config());
    drive(&mut w, VelocityCommand::new(5.0, 0.0), 2);
    assert!((w.pose().x - 6.0).abs() < 0.02, "x = {}", w.pose().x);
}

#[test]
fn turning_in_place_rotates_without_moving() {
    let scene = open_room();
    let mut w = SimWorld::new(&scene, Pose2::new(10.0, 10.0, 0.0), instant_config());
    drive(&mut w, VelocityCommand::new(0.0, 1.0), 2);
    let p = w.pose();
    assert!((p.yaw - 1.0).abs() < 0.02, "yaw = {}", p.yaw);
    assert!(
        (p.x - 10.0).abs() < 0.01 && (p.y - 10.0).abs() < 0.01,
        "{p:?}"
    );
    // Heading now 1 rad: driving forward goes along it, with no lateral slip.
    drive(&mut w, VelocityCommand::new(1.0, 0.0), 2);
    let q = w.pose();
    assert!(
        (q.x - (10.0 + 1.0f64.cos())).abs() < 0.02 && (q.y - (10.0 + 1.0f64.sin())).abs() < 0.02,
        "{q:?}"
    );
}

#[test]
fn driving_into_a_wall_collides_and_stops_at_it() {
    let scene = room_with_wall_at_x(5.0);
    let mut w = SimWorld::new(&scene, Pose2::new(2.0, 10.0, 0.0), SimConfig::default());
    let reports = drive(&mut w, VelocityCommand::new(1.0, 0.0), 12);
    let first = reports
        .iter()
        .position(|r| r.collided)
        .expect("a collision is reported");
    assert!(reports[first].contacts_started >= 1);
    assert_eq!(reports[first].touched, vec!["walls[0]".to_string()]);
    // The front of the body (0.495 m ahead of its centre) rests at the wall face (x = 4.9).
    let x = w.pose().x;
    assert!(x <= 4.9 - 0.495 + 0.01, "passed into the wall: x = {x}");
    assert!(
        x >= 4.9 - 0.495 - 0.05,
        "stopped short of the wall: x = {x}"
    );
    // Still pushing: it never passes through.
    drive(&mut w, VelocityCommand::new(1.0, 0.0), 10);
    assert!(w.pose().x <= 4.9 - 0.495 + 0.01);
    assert!(w.in_contact());
}

#[test]
fn bounds_are_walls() {
    let scene = open_room();
    let mut w = SimWorld::new(&scene, Pose2::new(18.0, 10.0, 0.0), SimConfig::default());
    let reports = drive(&mut w, VelocityCommand::new(1.0, 0.0), 8);
    assert!(reports
        .iter()
        .any(|r| r.touched.contains(&"bounds".to_string())));
    assert!(w.pose().x <= 20.0 - 0.495 + 0.01);
}

#[test]
fn reset_teleports_and_clears_velocity() {
    let scene = open_room();
    let mut w = SimWorld::new(&scene, Pose2::new(5.0, 5.0, 0.0), SimConfig::default());
    drive(&mut w, VelocityCommand::new(1.0, 0.5), 3);
    w.reset(Pose2::new(8.0, 8.0, 1.0));
    assert_eq!(w.velocity(), VelocityCommand::STOP);
    let p = w.pose();
    assert!((p.x - 8.0).abs() < 1e-5 && (p.y - 8.0).abs() < 1e-5 && (p.yaw - 1.0).abs() < 1e-5);
    assert_eq!(w.odometry(), Pose2::new(8.0, 8.0, 1.0));
}

fn run_commands(seed: u64) -> Vec<Pose2> {
    let scene = room_with_wall_at_x(12.0);
    let cfg = SimConfig {
        odometry_noise: wmnav_sim::OdometryNoise {
            linear_std: 0.05,
            angular_std: 0.05,
        },
        seed,
        ..SimConfig::default()
    };
    let mut w = SimWorld::new(&scene, Pose2::new(8.0, 9.0, 0.3), cfg);
    let cmds = [
        (1.0, 0.0),
        (0.8, 0.6),
        (0.5, -1.2),
        (1.0, 0.0),
        (1.0, 0.1),
        (-0.3, 0.9),
        (1.0, -0.4),
        (1.0, 0.0),
    ];
    let mut out = Vec::new();
    for _ in 0..3 {
        for &(v, om) in &cmds {
            let r = w.step(VelocityCommand::new(v, om));
            out.push(r.pose);
            out.push(r.odometry);
        }
    }
    out
}

#[test]
fn same_seed_and_commands_give_identical_poses() {
    let a = run_commands(11);
    let b = run_commands(11);
    assert_eq!(a, b);
    // The odometry noise follows the seed; the true poses do not depend on it.
    let c = run_commands(12);
    assert_ne!(a, c);
    let truth = |v: &[Pose2]| v.iter().step_by(2).copied().collect::<Vec<_>>();
    assert_eq!(truth(&a), truth(&c));
}

#[test]
fn odometry_without_noise_tracks_truth() {
    let scene = open_room();
    let mut w = SimWorld::new(&scene, Pose2::new(5.0, 5.0, 0.0), SimConfig::default());
    for _ in 0..6 {
        w.step(VelocityCommand::new(0.8, 0.4));
    }
    let (p, o) = (w.pose(), w.odometry());
    assert!(
        p.distance(&o) < 1e-4 && p.heading_error(&o) < 1e-4,
        "{p:?} vs {o:?}"
    );
}

/// FNV-1a over the bit patterns of the poses: stable across runs and platforms
/// with IEEE floats, unlike `DefaultHasher`.
fn digest(poses: &[Pose2]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for p in poses {
        for v in [p.x, p.y, p.yaw] {
            for b in v.to_bits().to_le_bytes() {
                h ^= b as u64;
                h = h.wrapping_mul(0x100_0000_01b3);
            }
        }
    }
    h
}

/// The committed digest of a fixed command sequence (rapier's determinism
/// check). It changes when the physics changes: a rapier upgrade, a new
/// controller, other limits. Then check the behaviour tests and update it.
#[test]
fn fixed_run_matches_committed_digest() {
    let d = digest(&run_commands(11));
    assert_eq!(d, EXPECTED_DIGEST, "physics changed: digest is {d:#018x}");
}

const EXPECTED_DIGEST: u64 = 0x7dc0_5930_7538_a117;

#[test]
fn sweep_finds_the_wall_ahead_and_clears_open_motion() {
    let scene = room_with_wall_at_x(5.0);
    let w = SimWorld::new(&scene, Pose2::new(3.0, 10.0, 0.0), SimConfig::default());
    // Half a second at up to 1 m/s from rest covers well under the 1.4 m to the wall face.
    assert_eq!(
        w.first_contact_along(VelocityCommand::new(1.0, 0.0), 0.05, false),
        None
    );
    // Turning away from the wall or driving back is clear too.
    assert_eq!(
        w.first_contact_along(VelocityCommand::new(-1.0, 0.5), 0.05, false),
        None
    );
    let w = SimWorld::new(&scene, Pose2::new(4.1, 10.0, 0.0), SimConfig::default());
    // Nose at 4.595, wall face at 4.9, margin 0.05: contact after about 0.25 m of travel.
    let t = w
        .first_contact_along(VelocityCommand::new(1.0, 0.0), 0.05, false)
        .expect("the wall is hit");
    assert!(t > 0.2 && t < 0.5, "time of impact {t}");
    // 0.455 m from the grown nose to the wall: a step from rest covers 0.33 m, braking adds 0.17 m.
    let w = SimWorld::new(&scene, Pose2::new(3.9, 10.0, 0.0), SimConfig::default());
    assert_eq!(
        w.first_contact_along(VelocityCommand::new(1.0, 0.0), 0.05, false),
        None
    );
    assert!(w
        .first_contact_along(VelocityCommand::new(1.0, 0.0), 0.05, true)
        .is_some());
    // The sweep predicts what the physics then does.
    let mut w2 = SimWorld::new(&scene, Pose2::new(4.1, 10.0, 0.0), SimConfig::default());
    assert!(w2.step(VelocityCommand::new(1.0, 0.0)).collided);
}
