//! The recording policy: the privileged oracle driven with noise so that the
//! recorded actions cover what CEM will propose: AR(1) steering noise, random
//! intermediate goals (some next to obstacles, for near-misses), stops and
//! turns in place; with `--explore`, open-loop segments drawn from CEM's prior;
//! and, with `--reverse`, open-loop segments that back up for a whole horizon.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use wmnav_planner::unicycle_prior::gaussian;
use wmnav_planner::Action;
use wmnav_scenes::{Episode, OccupancyGrid, Pose, Scene, Tier};
use wmnav_sim::Pose2;

use crate::agent::{
    Agent, Decision, EpisodeStart, Observation, OracleAgent, OracleConfig, PrivilegedState,
};

/// Noise of the recording policy.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DriverNoise {
    /// Standard deviation of added forward speed, m/s.
    pub v_std: f64,
    /// Standard deviation of added yaw rate, rad/s.
    pub omega_std: f64,
    /// AR(1) correlation of the noise between steps.
    pub rho: f64,
    /// Per-step probability of stopping for 1-3 steps.
    pub p_stop: f64,
    /// Per-step probability of turning in place for 2-4 steps.
    pub p_turn: f64,
    /// Probability that an intermediate goal is picked next to an obstacle.
    pub p_near_miss: f64,
    /// Per-step probability of starting an exploration segment: a draw from
    /// CEM's default unicycle prior, [`EXPLORE_STEPS`] speed commands executed
    /// open loop (the guarded executor still keeps the robot off obstacles).
    /// It shows the model the outcomes of the candidates CEM compares, whatever
    /// the state, where the noisy oracle's actions follow from the state.
    /// 0 (the default) records exactly as before.
    #[serde(default, skip_serializing_if = "wmnav_planner::is_zero")]
    pub p_explore: f64,
    /// Per-step probability of starting a reversing segment: [`REVERSE_STEPS`]
    /// speed commands drawn from [`reverse_prior`] (backwards at up to the
    /// oracle's own -0.2 m/s, turning as CEM's prior does), executed open loop
    /// through the guarded executor. The noisy oracle backs up only in bursts
    /// of one to three steps; a planner allowed to back up
    /// (`cem.prior.v_min`) proposes whole horizons of it, which a model has to
    /// have seen. 0 (the default) records exactly as before.
    #[serde(default, skip_serializing_if = "wmnav_planner::is_zero")]
    pub p_reverse: f64,
}

/// Steps of an exploration segment (CEM's horizon, paper appendix B.5).
pub const EXPLORE_STEPS: usize = 6;

/// Steps of a reversing segment: one CEM horizon (paper appendix B.5).
pub const REVERSE_STEPS: usize = 6;

/// The speeds of a reversing segment: CEM's default prior (yaw rate ~ N(0,
/// 0.7) rad/s, AR(1) rho 0.5) with its forward speed replaced by v ~ N(-0.1,
/// 0.1) m/s clamped to [-0.2, 0], the recording policy's reversing range.
pub fn reverse_prior() -> wmnav_planner::UnicyclePrior {
    wmnav_planner::UnicyclePrior {
        v_mean: -0.1,
        v_std: 0.1,
        v_min: -0.2,
        v_max: 0.0,
        ..wmnav_planner::UnicyclePrior::default()
    }
}

impl Default for DriverNoise {
    fn default() -> Self {
        DriverNoise {
            v_std: 0.15,
            omega_std: 0.4,
            rho: 0.7,
            p_stop: 0.04,
            p_turn: 0.05,
            p_near_miss: 0.25,
            p_explore: 0.0,
            p_reverse: 0.0,
        }
    }
}

enum Mode {
    Follow,
    Stop(u32),
    Turn(u32, f64),
    /// The remaining speeds of an exploration or reversing segment, last first.
    OpenLoop(Vec<(f64, f64)>),
}

impl Mode {
    /// A segment that drives `speeds` in order, open loop.
    fn open_loop(mut speeds: Vec<(f64, f64)>) -> Mode {
        speeds.reverse();
        Mode::OpenLoop(speeds)
    }
}

/// The noisy oracle of one trajectory.
pub struct NoisyDriver<'a> {
    oracle: OracleAgent,
    grid: &'a OccupancyGrid,
    free: &'a [usize],
    near_free: &'a [usize],
    noise: DriverNoise,
    rng: ChaCha8Rng,
    goal: Option<Pose2>,
    since_progress: u32,
    best_distance: f64,
    mode: Mode,
    ev: f64,
    ew: f64,
    dt: f64,
}

impl<'a> NoisyDriver<'a> {
    /// A driver in `scene`; `free` are the free cells of its main region and
    /// `near_free` those among them next to obstacles.
    pub fn new(
        scene: &'a Scene,
        grid: &'a OccupancyGrid,
        free: &'a [usize],
        near_free: &'a [usize],
        noise: DriverNoise,
        seed: u64,
        dt: f64,
    ) -> Self {
        let mut oracle = OracleAgent::new(OracleConfig::default());
        let dummy = Episode {
            id: "record".into(),
            tier: Tier::Short,
            start: Pose::new(0.0, 0.0, 0.0),
            goal: Pose::new(0.0, 0.0, 0.0),
            max_steps: None,
        };
        oracle.reset(&EpisodeStart {
            episode: &dummy,
            scene: Some(scene),
            seed,
            step_dt: dt,
            camera: wmnav_renderer::CameraConfig::default(),
        });
        NoisyDriver {
            oracle,
            grid,
            free,
            near_free,
            noise,
            rng: ChaCha8Rng::seed_from_u64(seed),
            goal: None,
            since_progress: 0,
            best_distance: f64::INFINITY,
            mode: Mode::Follow,
            ev: 0.0,
            ew: 0.0,
            dt,
        }
    }

    /// A random free pose of the main region.
    pub fn random_pose(&mut self) -> Pose2 {
        let near = !self.near_free.is_empty() && self.rng.random_bool(self.noise.p_near_miss);
        let cells = if near { self.near_free } else { self.free };
        let i = cells[self.rng.random_range(0..cells.len())];
        let c = self
            .grid
            .center((i % self.grid.cols(), i / self.grid.cols()));
        Pose2::new(
            c[0],
            c[1],
            self.rng
                .random_range(-std::f64::consts::PI..std::f64::consts::PI),
        )
    }

    /// The command for the next step from the true pose.
    pub fn next_action(&mut self, pose: Pose2) -> Action {
        let need_goal = match self.goal {
            None => true,
            Some(g) => pose.distance(&g) < 0.5 || self.since_progress > 8,
        };
        if need_goal {
            self.goal = Some(self.random_pose());
            self.since_progress = 0;
            self.best_distance = f64::INFINITY;
        }
        let goal = self.goal.expect("set above");
        let d = pose.distance(&goal);
        if d < self.best_distance - 0.05 {
            self.best_distance = d;
            self.since_progress = 0;
        } else {
            self.since_progress += 1;
        }
        if matches!(self.mode, Mode::Follow) {
            if self.rng.random_bool(self.noise.p_stop) {
                self.mode = Mode::Stop(self.rng.random_range(1..=3));
            } else if self.rng.random_bool(self.noise.p_turn) {
                let w = self.rng.random_range(0.5..1.5)
                    * if self.rng.random_bool(0.5) { 1.0 } else { -1.0 };
                self.mode = Mode::Turn(self.rng.random_range(2..=4), w);
            } else if self.noise.p_explore > 0.0 && self.rng.random_bool(self.noise.p_explore) {
                let prior = wmnav_planner::UnicyclePrior::default();
                self.mode = Mode::open_loop(prior.sample_velocities(&mut self.rng, EXPLORE_STEPS));
            } else if self.noise.p_reverse > 0.0 && self.rng.random_bool(self.noise.p_reverse) {
                let prior = reverse_prior();
                self.mode = Mode::open_loop(prior.sample_velocities(&mut self.rng, REVERSE_STEPS));
            }
        }
        let (v, w) = match self.mode {
            Mode::Stop(n) => {
                self.mode = if n > 1 {
                    Mode::Stop(n - 1)
                } else {
                    Mode::Follow
                };
                (0.0, 0.0)
            }
            Mode::Turn(n, w) => {
                self.mode = if n > 1 {
                    Mode::Turn(n - 1, w)
                } else {
                    Mode::Follow
                };
                (0.0, w)
            }
            Mode::OpenLoop(ref mut speeds) => {
                let vw = speeds.pop().unwrap_or((0.0, 0.0));
                if speeds.is_empty() {
                    self.mode = Mode::Follow;
                }
                vw
            }
            Mode::Follow => {
                let obs_frame = wmnav_renderer::RgbImage::new(1, 1, [0, 0, 0]);
                let decision = self.oracle.act(&Observation {
                    step: 0,
                    frame: &obs_frame,
                    goal: &obs_frame,
                    state: Some(PrivilegedState { pose, goal }),
                    odometry: None,
                });
                let a = match decision {
                    Decision::Plan(p) => p.first().copied().unwrap_or(Action::IDLE),
                    Decision::Stop => Action::IDLE,
                };
                let (v, w) = a.to_unicycle(self.dt);
                let innov = (1.0 - self.noise.rho * self.noise.rho).sqrt();
                self.ev = self.noise.rho * self.ev + innov * gaussian(&mut self.rng);
                self.ew = self.noise.rho * self.ew + innov * gaussian(&mut self.rng);
                (
                    (v + self.noise.v_std * self.ev).clamp(-0.2, 1.0),
                    (w + self.noise.omega_std * self.ew).clamp(-1.5, 1.5),
                )
            }
        };
        Action::from_unicycle(v, w, self.dt)
    }
}
