//! The physics world of one scene and one robot: static colliders for every
//! obstacle and the scene's bounds, the robot as a dynamic body whose
//! velocity is set every tick (a unicycle: no lateral slip), 60 Hz ticks
//! inside each 0.5 s planner step, collisions from rapier's contact events.

use std::collections::HashMap;
use std::sync::Mutex;

use rapier2d::prelude::*;
use serde::{Deserialize, Serialize};
use wmnav_scenes::geometry::{obstacles, ObstacleSource, Shape};
use wmnav_scenes::Scene;

use crate::command::{limited, VelocityCommand};
use crate::odometry::{Odometry, OdometryNoise};
use crate::pose::Pose2;
use crate::robot::RobotConfig;

/// A contact is a collision when the solver removes at least this much
/// approach speed (m/s) from the body.
pub const COLLISION_SPEED: f64 = 0.01;

/// Simulator settings.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimConfig {
    /// The robot.
    pub robot: RobotConfig,
    /// Physics rate, Hz (DESIGN.md: 60).
    pub physics_hz: u32,
    /// Duration of one planner step, s (DESIGN.md: 0.5).
    pub step_dt: f64,
    /// Odometry noise model.
    pub odometry_noise: OdometryNoise,
    /// Seed of the odometry noise.
    pub seed: u64,
}

impl Default for SimConfig {
    fn default() -> Self {
        SimConfig {
            robot: RobotConfig::default(),
            physics_hz: 60,
            step_dt: 0.5,
            odometry_noise: OdometryNoise::default(),
            seed: 0,
        }
    }
}

impl SimConfig {
    /// Physics ticks in one planner step.
    pub fn ticks_per_step(&self) -> u32 {
        ((self.step_dt * self.physics_hz as f64).round() as u32).max(1)
    }
}

/// What happened during one planner step.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StepReport {
    /// True pose at the end of the step.
    pub pose: Pose2,
    /// Odometry estimate at the end of the step.
    pub odometry: Pose2,
    /// Whether the body touched an obstacle during the step.
    pub collided: bool,
    /// Contacts that began during the step (rapier `CollisionEvent::Started`).
    pub contacts_started: u32,
    /// What was touched, as scene paths (`walls[3]`, `bounds`).
    pub touched: Vec<String>,
    /// Distance travelled by the body centre, m.
    pub distance: f64,
}

/// Collects the robot's contact-start events during a tick.
#[derive(Default)]
struct ContactEvents {
    started: Mutex<Vec<(ColliderHandle, ColliderHandle)>>,
}

impl EventHandler for ContactEvents {
    fn handle_collision_event(
        &self,
        _: &RigidBodySet,
        _: &ColliderSet,
        event: CollisionEvent,
        _: Option<&ContactPair>,
    ) {
        if let CollisionEvent::Started(a, b, _) = event {
            self.started.lock().expect("event lock").push((a, b));
        }
    }
    fn handle_contact_force_event(
        &self,
        _: Real,
        _: &RigidBodySet,
        _: &ColliderSet,
        _: &ContactPair,
        _: Real,
    ) {
    }
    fn handle_soft_body_tear_event(&self, _: &SoftBodySet, _: &SoftBodyTearEvent) {}
}

/// The simulated robot in its scene.
pub struct SimWorld {
    world: PhysicsWorld,
    body: RigidBodyHandle,
    collider: ColliderHandle,
    sources: HashMap<ColliderHandle, String>,
    config: SimConfig,
    velocity: VelocityCommand,
    odometry: Odometry,
    events: ContactEvents,
}

impl SimWorld {
    /// Builds the world of `scene` with the robot at `start`.
    pub fn new(scene: &Scene, start: Pose2, config: SimConfig) -> Self {
        let mut world = PhysicsWorld::new();
        world.gravity = Vector::ZERO;
        world.integration_parameters.dt = 1.0 / config.physics_hz as Real;
        let mut sources = HashMap::new();
        for o in obstacles(scene) {
            let collider = match o.shape {
                Shape::Obb { center, half, yaw } => {
                    ColliderBuilder::cuboid(half[0] as Real, half[1] as Real).position(Pose::new(
                        Vector::new(center[0] as Real, center[1] as Real),
                        yaw as Real,
                    ))
                }
                Shape::Circle { center, radius } => ColliderBuilder::ball(radius as Real)
                    .translation(Vector::new(center[0] as Real, center[1] as Real)),
            };
            let h = world.insert_collider(collider.friction(0.0), None);
            sources.insert(h, source_name(o.source));
        }
        // The bounds: one metre thick slabs just outside the playable rectangle.
        let b = scene.bounds;
        let (cx, cy) = ((b.min[0] + b.max[0]) / 2.0, (b.min[1] + b.max[1]) / 2.0);
        let (hw, hd) = (b.width() / 2.0 + 1.0, b.depth() / 2.0 + 1.0);
        let slabs = [
            (cx, b.min[1] - 0.5, hw, 0.5),
            (cx, b.max[1] + 0.5, hw, 0.5),
            (b.min[0] - 0.5, cy, 0.5, hd),
            (b.max[0] + 0.5, cy, 0.5, hd),
        ];
        for (x, y, hx, hy) in slabs {
            let h = world.insert_collider(
                ColliderBuilder::cuboid(hx as Real, hy as Real)
                    .translation(Vector::new(x as Real, y as Real)),
                None,
            );
            sources.insert(h, "bounds".to_string());
        }
        let fp = config.robot.footprint;
        let area = (fp.length * fp.width) as Real;
        let (body, collider) = world.insert(
            RigidBodyBuilder::dynamic()
                .pose(Pose::new(
                    Vector::new(start.x as Real, start.y as Real),
                    start.yaw as Real,
                ))
                .can_sleep(false)
                .ccd_enabled(true),
            ColliderBuilder::cuboid((fp.length / 2.0) as Real, (fp.width / 2.0) as Real)
                .density(config.robot.mass as Real / area)
                .friction(0.0)
                .active_events(ActiveEvents::COLLISION_EVENTS),
        );
        // Build the broad phase now, so shape casts see the obstacles before the first step.
        world.detect_collisions(&(), &());
        SimWorld {
            world,
            body,
            collider,
            sources,
            config,
            velocity: VelocityCommand::STOP,
            odometry: Odometry::new(start, config.odometry_noise, config.seed),
            events: ContactEvents::default(),
        }
    }

    /// The settings.
    pub fn config(&self) -> &SimConfig {
        &self.config
    }

    /// True pose of the body.
    pub fn pose(&self) -> Pose2 {
        let p = self.world.bodies[self.body].position();
        Pose2::new(
            p.translation.x as f64,
            p.translation.y as f64,
            p.rotation.angle() as f64,
        )
    }

    /// The odometry estimate.
    pub fn odometry(&self) -> Pose2 {
        self.odometry.pose()
    }

    /// The velocity the drive currently delivers.
    pub fn velocity(&self) -> VelocityCommand {
        self.velocity
    }

    /// Teleports the robot, at rest, and restarts odometry there.
    pub fn reset(&mut self, pose: Pose2) {
        let rb = &mut self.world.bodies[self.body];
        rb.set_position(
            Pose::new(
                Vector::new(pose.x as Real, pose.y as Real),
                pose.yaw as Real,
            ),
            true,
        );
        rb.set_linvel(Vector::ZERO, true);
        rb.set_angvel(0.0, true);
        self.velocity = VelocityCommand::STOP;
        self.odometry = Odometry::new(pose, self.config.odometry_noise, self.config.seed);
        // Refresh contacts at the new pose without moving anything.
        self.world.detect_collisions(&(), &());
    }

    /// Whether the body touches any obstacle now.
    pub fn in_contact(&self) -> bool {
        self.touching().next().is_some()
    }

    fn touching(&self) -> impl Iterator<Item = ColliderHandle> + '_ {
        // Solver contacts include speculative ones up to the prediction
        // distance (2 cm) away. A collision is a contact in which the solver
        // had to take at least COLLISION_SPEED of approach speed out of the
        // body (impulse / mass), or actual overlap; passing an obstacle a
        // centimetre away is not one.
        let min_impulse = (COLLISION_SPEED * self.config.robot.mass) as Real;
        self.world
            .contact_pairs_with(self.collider)
            .filter(move |p| {
                p.has_any_active_contact()
                    && (p.total_impulse_magnitude() > min_impulse
                        || p.find_deepest_contact().is_some_and(|(_, c)| c.dist <= 0.0))
            })
            .map(move |p| {
                if p.collider1 == self.collider {
                    p.collider2
                } else {
                    p.collider1
                }
            })
    }

    /// Sweeps the body along the motion that holding `command` for one
    /// planner step would produce from the current state: tick by tick, with
    /// the drive's acceleration limits and the same per-tick translation +
    /// rotation that the physics integrates, measuring at every tick the signed
    /// distance (parry2d contact queries) from the body to every obstacle
    /// within reach. With `then_brake` the sweep goes on through braking to a
    /// standstill after the step, so an accepted step always leaves room to
    /// stop. The motion is clear when it keeps `margin` from every obstacle,
    /// or, for an obstacle already closer than that at the start, never gets
    /// closer to it than it already is (so a robot stopped next to a wall can
    /// turn or back away, but not press into it). Returns the time (s) of the
    /// first violation, or `None` when clear. One tick moves the body at most
    /// 1.7 cm, less than the margin and far less than any obstacle is thick.
    pub fn first_contact_along(
        &self,
        command: VelocityCommand,
        margin: f64,
        then_brake: bool,
    ) -> Option<f64> {
        let fp = self.config.robot.footprint;
        let r = &self.config.robot;
        let dt = 1.0 / self.config.physics_hz as f64;
        let step_ticks = self.config.ticks_per_step();
        // Enough ticks to brake from top speed and top yaw rate.
        let brake_ticks = if then_brake {
            ((r.max_linear_speed / r.max_linear_accel)
                .max(r.max_angular_speed / r.max_angular_accel)
                / dt)
                .ceil() as u32
                + 1
        } else {
            0
        };
        let body = rapier2d::parry::shape::Cuboid::new(Vector::new(
            (fp.length / 2.0) as Real,
            (fp.width / 2.0) as Real,
        ));
        let reach =
            r.max_linear_speed * (step_ticks + brake_ticks) as f64 * dt + fp.length / 2.0 + margin;
        let reach_box =
            rapier2d::parry::shape::Cuboid::new(Vector::new(reach as Real, reach as Real));
        let at = |p: Pose2| Pose::new(Vector::new(p.x as Real, p.y as Real), p.yaw as Real);
        let now = self.pose();
        let cap = margin as Real + 0.05;
        let own = QueryFilter::default().exclude_rigid_body(self.body);
        // Every obstacle within reach, with the clearance it must keep.
        let limits: Vec<(&Collider, Real)> = self
            .world
            .intersect_shape(
                Pose::new(Vector::new(now.x as Real, now.y as Real), 0.0),
                &reach_box,
                own,
            )
            .map(|(_, c)| {
                (
                    c,
                    signed_distance(&at(now), &body, c, cap).min(margin as Real) - 1e-3,
                )
            })
            .collect();
        let mut pose = now;
        let mut velocity = self.velocity;
        for k in 0..step_ticks + brake_ticks {
            let target = if k < step_ticks {
                command
            } else {
                VelocityCommand::STOP
            };
            velocity = limited(velocity, target, &self.config.robot, dt);
            let (s, c) = pose.yaw.sin_cos();
            pose = Pose2::new(
                pose.x + velocity.v * c * dt,
                pose.y + velocity.v * s * dt,
                pose.yaw + velocity.omega * dt,
            );
            if limits
                .iter()
                .any(|(col, min)| signed_distance(&at(pose), &body, col, cap) < *min)
            {
                return Some((k + 1) as f64 * dt);
            }
        }
        None
    }

    /// Runs one planner step (`step_dt` seconds of physics) holding `command`.
    pub fn step(&mut self, command: VelocityCommand) -> StepReport {
        let mut report = StepReport {
            pose: self.pose(),
            odometry: self.odometry(),
            collided: false,
            contacts_started: 0,
            touched: Vec::new(),
            distance: 0.0,
        };
        for _ in 0..self.config.ticks_per_step() {
            let before = self.pose();
            let (started, touched) = self.tick(command);
            let after = self.pose();
            report.distance += before.distance(&after);
            report.contacts_started += started;
            for t in touched {
                report.collided = true;
                if !report.touched.contains(&t) {
                    report.touched.push(t);
                }
            }
        }
        report.pose = self.pose();
        report.odometry = self.odometry();
        report
    }

    /// One physics tick; returns the contacts started and the names of what the body touches.
    fn tick(&mut self, command: VelocityCommand) -> (u32, Vec<String>) {
        let dt = 1.0 / self.config.physics_hz as f64;
        self.velocity = limited(self.velocity, command, &self.config.robot, dt);
        let before = self.pose();
        {
            let rb = &mut self.world.bodies[self.body];
            let (s, c) = before.yaw.sin_cos();
            let v = self.velocity.v;
            rb.set_linvel(Vector::new((v * c) as Real, (v * s) as Real), true);
            rb.set_angvel(self.velocity.omega as Real, true);
        }
        self.world.step_with_events(&(), &self.events);
        let after = self.pose();
        self.odometry.integrate(before, after);
        let started = {
            let mut ev = self.events.started.lock().expect("event lock");
            let n = ev
                .iter()
                .filter(|(a, b)| *a == self.collider || *b == self.collider)
                .count() as u32;
            ev.clear();
            n
        };
        let touched = self
            .touching()
            .map(|h| self.sources.get(&h).cloned().unwrap_or_default())
            .collect();
        (started, touched)
    }
}

/// Signed distance between the body at `pos` and a collider (negative when
/// they overlap), capped at `cap` when further apart than that.
fn signed_distance(
    pos: &Pose,
    body: &rapier2d::parry::shape::Cuboid,
    collider: &Collider,
    cap: Real,
) -> Real {
    rapier2d::parry::query::contact(pos, body, collider.position(), collider.shape(), cap)
        .ok()
        .flatten()
        .map_or(cap, |c| c.dist)
}

fn source_name(s: ObstacleSource) -> String {
    s.to_string()
}
