//! Scores of one episode and of a rate: SPL and SoftSPL, and 95 % Wilson
//! intervals (DESIGN.md "Episodes and scoring"). Figures over a group of
//! episodes are `report::Aggregate`. Depends on nothing in the crate, so
//! the episode runner and the reports both use it.

/// Success weighted by path length (Anderson et al. 2018): `S * l / max(p, l)`.
pub fn spl(success: bool, shortest: f64, driven: f64) -> f64 {
    if !success || shortest <= 0.0 {
        return 0.0;
    }
    shortest / driven.max(shortest)
}

/// Habitat's SoftSPL: progress towards the goal instead of binary success,
/// `(1 - min(d_end / d_start, 1)) * l / max(p, l)`.
pub fn soft_spl(start_to_goal: f64, end_to_goal: f64, shortest: f64, driven: f64) -> f64 {
    if start_to_goal <= 0.0 || shortest <= 0.0 {
        return 0.0;
    }
    let progress = 1.0 - (end_to_goal / start_to_goal).min(1.0);
    progress * shortest / driven.max(shortest)
}

/// The 95 % Wilson score interval of `k` successes in `n` trials.
pub fn wilson_interval(k: usize, n: usize) -> (f64, f64) {
    if n == 0 {
        return (0.0, 1.0);
    }
    let z = 1.959_963_984_540_054_f64;
    let (nf, p) = (n as f64, k as f64 / n as f64);
    let denom = 1.0 + z * z / nf;
    let centre = (p + z * z / (2.0 * nf)) / denom;
    let half = z * (p * (1.0 - p) / nf + z * z / (4.0 * nf * nf)).sqrt() / denom;
    // At k = 0 and k = n the bounds are exactly 0 and 1; keep rounding out.
    let lo = if k == 0 {
        0.0
    } else {
        (centre - half).max(0.0)
    };
    let hi = if k == n {
        1.0
    } else {
        (centre + half).min(1.0)
    };
    (lo, hi)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spl_and_soft_spl_on_a_hand_built_case() {
        // Shortest path 4 m; the robot drove 5 m and succeeded.
        assert!((spl(true, 4.0, 5.0) - 0.8).abs() < 1e-12);
        assert_eq!(spl(false, 4.0, 5.0), 0.0);
        // A path shorter than the geodesic (the goal region is a disc) scores 1, not more.
        assert_eq!(spl(true, 4.0, 3.8), 1.0);
        // It ended 1 m from the goal having started 4 m away, after 6 m of driving.
        assert!((soft_spl(4.0, 1.0, 4.0, 6.0) - 0.75 * 4.0 / 6.0).abs() < 1e-12);
        // Moving away scores 0.
        assert_eq!(soft_spl(4.0, 5.0, 4.0, 6.0), 0.0);
    }

    #[test]
    fn wilson_interval_matches_known_values() {
        // 8 of 10: (0.490, 0.943).
        let (lo, hi) = wilson_interval(8, 10);
        assert!(
            (lo - 0.4902).abs() < 1e-3 && (hi - 0.9433).abs() < 1e-3,
            "{lo} {hi}"
        );
        let (lo, hi) = wilson_interval(0, 5);
        assert!(lo == 0.0 && (hi - 0.4345).abs() < 1e-3, "{hi}");
        let (lo, hi) = wilson_interval(10, 10);
        assert!((lo - 0.7225).abs() < 1e-3 && hi == 1.0, "{lo}");
    }
}
