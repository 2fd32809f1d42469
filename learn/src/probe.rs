//! `wmnav encoder-probe`: how well an encoder's embedding geometry follows
//! the robot's pose on held-out frames. For pairs of frames of the same scene,
//! the Spearman correlation between embedding cosine distance and position
//! distance (and heading difference); and goal retrieval: is the nearest
//! embedding's pose within 0.5 m and 30 deg of the query's. And the goal
//! cost along the recorded trajectories (what a perfect predictor would
//! hand CEM): for every frame t of a trajectory with 12 frames after it,
//! the goal frame t + 6 and the frames t..=t + 12 around it, the Spearman
//! correlation between the paper's planning cost (1 - cosine of the pooled
//! embeddings) and the pose distance to the goal (metres + 0.5 x heading
//! difference in radians), averaged, with a bootstrap 95 % interval.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

pub use wmnav_planner::metrics::spearman;

/// One held-out frame: its scene, trajectory, step, pose and pooled embedding.
pub struct ProbeFrame {
    /// Scene index.
    pub scene: usize,
    /// Trajectory index (global).
    pub trajectory: usize,
    /// Step within the trajectory.
    pub step: usize,
    /// Pose (x, y, yaw).
    pub pose: [f64; 3],
    /// l2-normalised pooled embedding.
    pub embedding: Vec<f32>,
}

/// The probe's figures for one encoder.
#[derive(Clone, Debug, Serialize)]
pub struct ProbeRow {
    /// Encoder.
    pub encoder: String,
    /// Pairs used for the correlations.
    pub pairs: usize,
    /// Spearman(cosine distance, position distance).
    pub spearman_position: f64,
    /// Spearman(cosine distance, heading difference).
    pub spearman_heading: f64,
    /// Queries used for retrieval.
    pub queries: usize,
    /// Fraction whose nearest embedding (same scene, not within 3 steps of the
    /// same trajectory) has a pose within 0.5 m and 30 deg.
    pub retrieval_accuracy: f64,
    /// Fraction of the queries for which any candidate has such a pose: the
    /// accuracy a perfect embedding would reach.
    pub retrieval_possible: f64,
    /// Mean Spearman(goal cost, pose distance to the goal) along the trajectories.
    pub goal_cost_monotonicity: f64,
    /// Its bootstrap 95 % interval over the windows.
    pub goal_cost_monotonicity_ci: (f64, f64),
    /// Windows of that figure.
    pub goal_cost_windows: usize,
}

/// Frames before and after the goal in the goal-cost windows.
pub const GOAL_OFFSET: usize = 6;

/// Spearman(cost, pose distance) of every goal-cost window (see the module doc).
pub fn goal_cost_monotonicity(frames: &[ProbeFrame]) -> Vec<f64> {
    use std::collections::BTreeMap;
    let mut by_traj: BTreeMap<usize, Vec<&ProbeFrame>> = BTreeMap::new();
    for f in frames {
        by_traj.entry(f.trajectory).or_default().push(f);
    }
    let mut out = Vec::new();
    for fs in by_traj.values_mut() {
        fs.sort_by_key(|f| f.step);
        // Only runs of consecutive steps.
        for t in 0..fs.len().saturating_sub(2 * GOAL_OFFSET) {
            let w = &fs[t..=t + 2 * GOAL_OFFSET];
            if w[2 * GOAL_OFFSET].step != w[0].step + 2 * GOAL_OFFSET {
                continue;
            }
            let g = w[GOAL_OFFSET];
            let (mut cost, mut dist) = (Vec::new(), Vec::new());
            for (i, f) in w.iter().enumerate() {
                if i == GOAL_OFFSET {
                    continue;
                }
                let dot: f64 = f
                    .embedding
                    .iter()
                    .zip(&g.embedding)
                    .map(|(a, b)| (a * b) as f64)
                    .sum();
                cost.push(1.0 - dot);
                let dh = wmnav_scenes::wrap_angle(f.pose[2] - g.pose[2]).abs();
                dist.push((f.pose[0] - g.pose[0]).hypot(f.pose[1] - g.pose[1]) + 0.5 * dh);
            }
            out.push(spearman(&cost, &dist));
        }
    }
    out
}

/// Runs the probe on frames.
pub fn probe(
    encoder: &str,
    frames: &[ProbeFrame],
    pairs: usize,
    queries: usize,
    seed: u64,
) -> ProbeRow {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let cos_d =
        |a: &[f32], b: &[f32]| 1.0 - a.iter().zip(b).map(|(x, y)| (x * y) as f64).sum::<f64>();
    let (mut de, mut dp, mut dh) = (Vec::new(), Vec::new(), Vec::new());
    let mut tries = 0;
    while de.len() < pairs && tries < pairs * 20 && frames.len() > 1 {
        tries += 1;
        let (i, j) = (
            rng.random_range(0..frames.len()),
            rng.random_range(0..frames.len()),
        );
        let (a, b) = (&frames[i], &frames[j]);
        if i == j || a.scene != b.scene {
            continue;
        }
        de.push(cos_d(&a.embedding, &b.embedding));
        dp.push((a.pose[0] - b.pose[0]).hypot(a.pose[1] - b.pose[1]));
        dh.push(wmnav_scenes::wrap_angle(a.pose[2] - b.pose[2]).abs());
    }
    let mut hits = 0;
    let mut possible = 0;
    let mut asked = 0;
    let close = |a: &ProbeFrame, b: &ProbeFrame| {
        let dpos = (b.pose[0] - a.pose[0]).hypot(b.pose[1] - a.pose[1]);
        let dhead = wmnav_scenes::wrap_angle(b.pose[2] - a.pose[2])
            .abs()
            .to_degrees();
        dpos <= 0.5 && dhead <= 30.0
    };
    // Every frame once when the budget allows, else a seeded sample.
    let query_ids: Vec<usize> = if queries >= frames.len() {
        (0..frames.len()).collect()
    } else {
        (0..queries)
            .map(|_| rng.random_range(0..frames.len()))
            .collect()
    };
    for &qi in &query_ids {
        let q = &frames[qi];
        let candidates = || {
            frames.iter().filter(|f| {
                f.scene == q.scene
                    && !(f.trajectory == q.trajectory && f.step.abs_diff(q.step) <= 3)
            })
        };
        let best = candidates().min_by(|a, b| {
            cos_d(&a.embedding, &q.embedding).total_cmp(&cos_d(&b.embedding, &q.embedding))
        });
        if let Some(b) = best {
            asked += 1;
            hits += close(q, b) as usize;
            possible += candidates().any(|f| close(q, f)) as usize;
        }
    }
    let goal = goal_cost_monotonicity(frames);
    ProbeRow {
        goal_cost_monotonicity: goal.iter().sum::<f64>() / goal.len().max(1) as f64,
        goal_cost_monotonicity_ci: wmnav_planner::metrics::bootstrap_mean_ci(&goal, 2000, seed),
        goal_cost_windows: goal.len(),
        encoder: encoder.to_string(),
        pairs: de.len(),
        spearman_position: spearman(&de, &dp),
        spearman_heading: spearman(&de, &dh),
        queries: asked,
        retrieval_accuracy: if asked == 0 {
            0.0
        } else {
            hits as f64 / asked as f64
        },
        retrieval_possible: if asked == 0 {
            0.0
        } else {
            possible as f64 / asked as f64
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(trajectory: usize, x: f64, e: [f32; 2]) -> ProbeFrame {
        ProbeFrame {
            scene: 0,
            trajectory,
            step: 10,
            pose: [x, 0.0, 0.0],
            embedding: e.to_vec(),
        }
    }

    #[test]
    fn retrieval_counts_hits_and_what_was_possible() {
        // Two pairs of frames 0.2 m apart, the pairs 5 m apart. When each
        // frame's nearest embedding is in the other pair, every query misses
        // though a hit was possible; when it is its partner, every query hits.
        let (e1, e2) = ([1.0, 0.0], [0.0, 1.0]);
        let crossed = vec![
            frame(0, 0.0, e1),
            frame(1, 0.2, e2),
            frame(2, 5.0, e1),
            frame(3, 5.2, e2),
        ];
        let r = probe("t", &crossed, 10, 4, 0);
        assert_eq!(r.queries, 4);
        assert_eq!((r.retrieval_accuracy, r.retrieval_possible), (0.0, 1.0));
        let paired = vec![
            frame(0, 0.0, e1),
            frame(1, 0.2, [0.99, 0.141]),
            frame(2, 5.0, e2),
            frame(3, 5.2, [0.141, 0.99]),
        ];
        let r = probe("t", &paired, 10, 4, 0);
        assert_eq!((r.retrieval_accuracy, r.retrieval_possible), (1.0, 1.0));
    }

    #[test]
    fn goal_cost_follows_an_embedding_that_follows_the_pose() {
        // A robot driving along x; the embedding turns with x (monotone cost),
        // or is constant noise-free in the second case (no ordering: 0).
        let along = |f: &dyn Fn(f64) -> [f32; 2]| -> Vec<ProbeFrame> {
            (0..20)
                .map(|i| ProbeFrame {
                    scene: 0,
                    trajectory: 0,
                    step: i,
                    pose: [0.25 * i as f64, 0.0, 0.0],
                    embedding: f(0.25 * i as f64).to_vec(),
                })
                .collect()
        };
        let turning = goal_cost_monotonicity(&along(&|x| {
            [(0.3 * x).cos() as f32, (0.3 * x).sin() as f32]
        }));
        assert_eq!(turning.len(), 20 - 12);
        // Monotone up to the ties between frames equally far before and after the goal.
        assert!(turning.iter().all(|r| *r > 0.98), "{turning:?}");
        let flat = goal_cost_monotonicity(&along(&|_| [1.0, 0.0]));
        assert!(flat.iter().all(|r| *r == 0.0), "{flat:?}");
    }

    #[test]
    fn spearman_of_known_orderings() {
        assert!((spearman(&[1.0, 2.0, 3.0, 4.0], &[10.0, 20.0, 30.0, 40.0]) - 1.0).abs() < 1e-12);
        assert!((spearman(&[1.0, 2.0, 3.0, 4.0], &[4.0, 3.0, 2.0, 1.0]) + 1.0).abs() < 1e-12);
        // Monotone but not linear is still 1.
        assert!((spearman(&[1.0, 2.0, 3.0, 4.0], &[1.0, 8.0, 27.0, 64.0]) - 1.0).abs() < 1e-12);
        // Hand-computed with a tie: ranks (1, 2.5, 2.5, 4) against (1, 2, 3, 4): 0.9487.
        assert!((spearman(&[1.0, 2.0, 2.0, 3.0], &[1.0, 2.0, 3.0, 4.0]) - 0.948_683).abs() < 1e-5);
    }
}
