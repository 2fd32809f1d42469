//! Offline planning metrics (paper section 4.3, DESIGN.md "Metrics"): the
//! K-step plan's waypoints against the ground truth's, both as positions
//! relative to the current pose.
//!
//! Per step t: the orientation error is `acos(cos_sim(pred_t, gt_t))` in
//! degrees between the two waypoint position vectors, and the displacement
//! error the L2 distance in metres. AOE / ADE average them over the steps,
//! MAOE / MADE take the worst step; each is then averaged over samples.
//! A step where both waypoints are within 1 cm of the start has no
//! direction and is left out of the orientation figures (a step where only
//! one is counts as 90 degrees).

use serde::{Deserialize, Serialize};

use crate::se2::Waypoint;

/// Below this length (m) a waypoint has no direction.
pub const MIN_WAYPOINT_NORM: f64 = 0.01;

/// One sample's errors.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TrajectoryErrors {
    /// Mean orientation error over steps, degrees (None when no step has a direction).
    pub aoe: Option<f64>,
    /// Worst orientation error, degrees.
    pub maoe: Option<f64>,
    /// Mean displacement error, m.
    pub ade: f64,
    /// Worst displacement error, m.
    pub made: f64,
}

/// The orientation error of one step, degrees; None when neither waypoint has a direction.
pub fn orientation_error_deg(pred: &Waypoint, gt: &Waypoint) -> Option<f64> {
    let (np, ng) = (pred.x.hypot(pred.y), gt.x.hypot(gt.y));
    match (np >= MIN_WAYPOINT_NORM, ng >= MIN_WAYPOINT_NORM) {
        (false, false) => None,
        (true, true) => {
            let c = ((pred.x * gt.x + pred.y * gt.y) / (np * ng)).clamp(-1.0, 1.0);
            Some(c.acos().to_degrees())
        }
        _ => Some(90.0),
    }
}

/// The errors of one plan against its ground truth (same number of steps).
pub fn trajectory_errors(pred: &[Waypoint], gt: &[Waypoint]) -> TrajectoryErrors {
    assert_eq!(
        pred.len(),
        gt.len(),
        "plan and ground truth differ in length"
    );
    assert!(!pred.is_empty(), "empty trajectories");
    let d: Vec<f64> = pred
        .iter()
        .zip(gt)
        .map(|(p, g)| (p.x - g.x).hypot(p.y - g.y))
        .collect();
    let o: Vec<f64> = pred
        .iter()
        .zip(gt)
        .filter_map(|(p, g)| orientation_error_deg(p, g))
        .collect();
    TrajectoryErrors {
        aoe: (!o.is_empty()).then(|| o.iter().sum::<f64>() / o.len() as f64),
        maoe: o.iter().copied().reduce(f64::max),
        ade: d.iter().sum::<f64>() / d.len() as f64,
        made: d.iter().copied().fold(0.0, f64::max),
    }
}

/// Sample means of AOE, MAOE, ADE, MADE (orientation over samples that have one).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct MeanErrors {
    /// Mean AOE, degrees.
    pub aoe: f64,
    /// Mean MAOE, degrees.
    pub maoe: f64,
    /// Mean ADE, m.
    pub ade: f64,
    /// Mean MADE, m.
    pub made: f64,
    /// Samples.
    pub samples: usize,
}

/// Averages per-sample errors.
pub fn mean_errors(errs: &[TrajectoryErrors]) -> MeanErrors {
    let mean = |v: Vec<f64>| {
        if v.is_empty() {
            f64::NAN
        } else {
            v.iter().sum::<f64>() / v.len() as f64
        }
    };
    MeanErrors {
        aoe: mean(errs.iter().filter_map(|e| e.aoe).collect()),
        maoe: mean(errs.iter().filter_map(|e| e.maoe).collect()),
        ade: mean(errs.iter().map(|e| e.ade).collect()),
        made: mean(errs.iter().map(|e| e.made).collect()),
        samples: errs.len(),
    }
}

/// Spearman's rank correlation (average ranks for ties); 0 when either side
/// is constant or there are fewer than two pairs (no ordering to follow).
pub fn spearman(a: &[f64], b: &[f64]) -> f64 {
    fn ranks(v: &[f64]) -> Vec<f64> {
        let mut idx: Vec<usize> = (0..v.len()).collect();
        idx.sort_by(|&i, &j| v[i].total_cmp(&v[j]));
        let mut r = vec![0.0; v.len()];
        let mut i = 0;
        while i < idx.len() {
            let mut j = i;
            while j + 1 < idx.len() && v[idx[j + 1]] == v[idx[i]] {
                j += 1;
            }
            let avg = (i + j) as f64 / 2.0 + 1.0;
            for &k in &idx[i..=j] {
                r[k] = avg;
            }
            i = j + 1;
        }
        r
    }
    let (ra, rb) = (ranks(a), ranks(b));
    let n = ra.len() as f64;
    if n < 2.0 {
        return 0.0;
    }
    let (ma, mb) = (ra.iter().sum::<f64>() / n, rb.iter().sum::<f64>() / n);
    let cov: f64 = ra.iter().zip(&rb).map(|(x, y)| (x - ma) * (y - mb)).sum();
    let va: f64 = ra.iter().map(|x| (x - ma).powi(2)).sum();
    let vb: f64 = rb.iter().map(|y| (y - mb).powi(2)).sum();
    if va == 0.0 || vb == 0.0 {
        0.0
    } else {
        cov / (va * vb).sqrt()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn wp(x: f64, y: f64) -> Waypoint {
        Waypoint { x, y, theta: 0.0 }
    }

    #[test]
    fn errors_of_hand_built_trajectories() {
        // Ground truth straight ahead 0.5 m per step; the plan veers left 45 degrees at step 2.
        let gt = [wp(0.5, 0.0), wp(1.0, 0.0)];
        let pred = [wp(0.5, 0.0), wp(1.0, 1.0)];
        let e = trajectory_errors(&pred, &gt);
        assert!((e.aoe.unwrap() - 22.5).abs() < 1e-9, "{e:?}");
        assert!((e.maoe.unwrap() - 45.0).abs() < 1e-9);
        assert!((e.ade - 0.5).abs() < 1e-12);
        assert!((e.made - 1.0).abs() < 1e-12);
        // A plan that goes backwards: 180 degrees, 1 m off at step 1.
        let back = trajectory_errors(&[wp(-0.5, 0.0)], &[wp(0.5, 0.0)]);
        assert!((back.maoe.unwrap() - 180.0).abs() < 1e-6);
        assert!((back.made - 1.0).abs() < 1e-12);
        // Standing still against standing still: no direction, no displacement.
        let still = trajectory_errors(&[wp(0.0, 0.0)], &[wp(0.0, 0.0)]);
        assert_eq!(still.aoe, None);
        assert_eq!(still.ade, 0.0);
        // Only one of them moves: 90 degrees.
        assert_eq!(
            orientation_error_deg(&wp(0.0, 0.0), &wp(1.0, 0.0)),
            Some(90.0)
        );
        let m = mean_errors(&[e, back, still]);
        assert!((m.aoe - (22.5 + 180.0) / 2.0).abs() < 1e-6, "{m:?}");
        assert!((m.ade - 0.5).abs() < 1e-12);
        assert_eq!(m.samples, 3);
    }
}

/// A percentile-bootstrap 95 % interval of the mean of `values`
/// (`resamples` resamples with replacement, seeded); (NaN, NaN) when empty.
pub fn bootstrap_mean_ci(values: &[f64], resamples: usize, seed: u64) -> (f64, f64) {
    use rand::{RngExt, SeedableRng};
    if values.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ 0xb007);
    let n = values.len();
    let mut means: Vec<f64> = (0..resamples.max(1))
        .map(|_| (0..n).map(|_| values[rng.random_range(0..n)]).sum::<f64>() / n as f64)
        .collect();
    means.sort_by(f64::total_cmp);
    let at = |q: f64| means[((q * (means.len() - 1) as f64).round() as usize).min(means.len() - 1)];
    (at(0.025), at(0.975))
}

#[cfg(test)]
mod bootstrap_tests {
    use super::*;

    #[test]
    fn the_bootstrap_interval_holds_the_mean_and_narrows_with_more_samples() {
        let few: Vec<f64> = (0..20).map(|i| (i % 5) as f64).collect();
        let many: Vec<f64> = (0..500).map(|i| (i % 5) as f64).collect();
        let (a, b) = bootstrap_mean_ci(&few, 1000, 1);
        let (c, d) = bootstrap_mean_ci(&many, 1000, 1);
        assert!(a < 2.0 && 2.0 < b && c < 2.0 && 2.0 < d);
        assert!(d - c < (b - a) / 2.0, "[{a}, {b}] vs [{c}, {d}]");
        assert_eq!(bootstrap_mean_ci(&few, 1000, 1), (a, b), "seeded");
        assert!(bootstrap_mean_ci(&[], 10, 0).0.is_nan());
    }
}
