//! `wmnav encoder-probe`: how well an encoder's embedding geometry follows
//! the robot's pose on held-out frames. For pairs of frames of the same scene,
//! the Spearman correlation between embedding cosine distance and position
//! distance (and heading difference); and goal retrieval: is the nearest
//! embedding's pose within 0.5 m and 30 deg of the query's.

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
        dh.push(wmnav_sim::pose::wrap_angle(a.pose[2] - b.pose[2]).abs());
    }
    let mut hits = 0;
    let mut possible = 0;
    let mut asked = 0;
    let close = |a: &ProbeFrame, b: &ProbeFrame| {
        let dpos = (b.pose[0] - a.pose[0]).hypot(b.pose[1] - a.pose[1]);
        let dhead = wmnav_sim::pose::wrap_angle(b.pose[2] - a.pose[2])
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
    ProbeRow {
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
    fn spearman_of_known_orderings() {
        assert!((spearman(&[1.0, 2.0, 3.0, 4.0], &[10.0, 20.0, 30.0, 40.0]) - 1.0).abs() < 1e-12);
        assert!((spearman(&[1.0, 2.0, 3.0, 4.0], &[4.0, 3.0, 2.0, 1.0]) + 1.0).abs() < 1e-12);
        // Monotone but not linear is still 1.
        assert!((spearman(&[1.0, 2.0, 3.0, 4.0], &[1.0, 8.0, 27.0, 64.0]) - 1.0).abs() < 1e-12);
        // Hand-computed with a tie: ranks (1, 2.5, 2.5, 4) against (1, 2, 3, 4): 0.9487.
        assert!((spearman(&[1.0, 2.0, 2.0, 3.0], &[1.0, 2.0, 3.0, 4.0]) - 0.948_683).abs() < 1e-5);
    }
}
