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

/// Two-sided exact McNemar test of two agents on the same episodes: `b`
/// episodes only the first reached, `c` only the second. Under "neither is
/// better" each discordant episode goes either way with probability 1/2,
/// so the p-value is `min(1, 2 P(X <= min(b, c)))`, X ~ Binomial(b + c,
/// 1/2). Computed in log space, exact for any count a suite has.
pub fn mcnemar_exact_p(b: usize, c: usize) -> f64 {
    let n = b + c;
    if n == 0 {
        return 1.0;
    }
    let ln_fact = |m: usize| (1..=m).map(|i| (i as f64).ln()).sum::<f64>();
    let ln_n = ln_fact(n);
    let half = (n as f64) * std::f64::consts::LN_2;
    let tail: f64 = (0..=b.min(c))
        .map(|i| (ln_n - ln_fact(i) - ln_fact(n - i) - half).exp())
        .sum();
    (2.0 * tail).min(1.0)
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

    #[test]
    fn mcnemar_matches_the_binomial_tail() {
        // 0 against 6 discordant episodes: 2 / 2^6.
        assert!((mcnemar_exact_p(0, 6) - 2.0 / 64.0).abs() < 1e-12);
        // 5 against 9: 2 * sum_{i <= 5} C(14, i) / 2^14 = 0.4240.
        assert!((mcnemar_exact_p(5, 9) - 0.423_950_195_3).abs() < 1e-6);
        assert!((mcnemar_exact_p(9, 5) - mcnemar_exact_p(5, 9)).abs() < 1e-15);
        // Balanced or empty: no evidence either way.
        assert_eq!(mcnemar_exact_p(7, 7), 1.0);
        assert_eq!(mcnemar_exact_p(0, 0), 1.0);
        // Large counts stay finite: 100 against 140.
        let p = mcnemar_exact_p(100, 140);
        assert!(p > 0.005 && p < 0.02, "{p}");
    }
}
