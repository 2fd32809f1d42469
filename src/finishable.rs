//! Whether the privileged oracle finishes an episode, in the simulator and
//! through the guarded executor exactly as an evaluation runs it: the
//! episode sampler's last check (`wmnav scene gen`, `wmnav scene episodes`),
//! so every sampled episode is one the upper-bound agent reaches and a
//! success rate below 100 % is the agent's, not the episode's.

use wmnav_renderer::{CreateRendererError, Renderer, RendererConfig};
use wmnav_scenes::{Episode, OccupancyGrid, Scene};

use crate::agent::{OracleAgent, OracleConfig};
use crate::episode::{run_episode, EpisodeSettings};

/// Runs the oracle on candidate episodes; counts what it rejected.
pub struct OracleCheck {
    renderer: Renderer,
    /// Episodes the oracle did not finish.
    pub rejected: usize,
}

impl OracleCheck {
    /// A check with its own renderer (the oracle reads no frames, so nothing
    /// is drawn; the episode runner takes one all the same).
    pub fn new() -> Result<Self, CreateRendererError> {
        Ok(OracleCheck {
            renderer: Renderer::new(RendererConfig::default())?,
            rejected: 0,
        })
    }

    /// Whether the oracle, with its default settings, the guarded executor
    /// and run seed 0, ends `episode` of `scene` in the goal region.
    pub fn finishes(&mut self, scene: &Scene, episode: &Episode) -> bool {
        let grid = OccupancyGrid::build(scene, &Default::default());
        let mut oracle = OracleAgent::new(OracleConfig::default());
        let run = run_episode(
            scene,
            &grid,
            episode,
            &mut oracle,
            &mut self.renderer,
            &EpisodeSettings::default(),
            0,
            false,
        );
        let ok = run.is_ok_and(|r| r.result.success);
        if !ok {
            self.rejected += 1;
        }
        ok
    }
}
