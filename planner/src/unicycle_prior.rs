//! The unicycle kinematic prior (paper appendix B.5): forward speed and yaw
//! rate sequences with AR(1)-correlated Gaussian noise, converted to SE(2)
//! actions. CEM samples its candidates from it; the random agent drives with it.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::se2::Action;

/// Gaussian over (v, omega) per step with AR(1) correlation in time.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct UnicyclePrior {
    /// Mean forward speed, m/s.
    pub v_mean: f64,
    /// Standard deviation of forward speed, m/s.
    pub v_std: f64,
    /// Standard deviation of yaw rate, rad/s (mean 0).
    pub omega_std: f64,
    /// AR(1) correlation between consecutive steps (paper: 0.5).
    pub rho: f64,
    /// Speed limits the samples are clipped to (Husky: 1.0 m/s, 1.5 rad/s).
    pub v_max: f64,
    /// Lowest forward speed the samples are clipped to, m/s. 0, the
    /// default, plans forward only (the paper gives no lower limit); a
    /// negative value lets CEM back up, as the recording policy does (its
    /// noisy oracle's speeds are clipped to [-0.2, 1.0] m/s, so the data
    /// holds reversing steps that a forward-only search cannot propose).
    #[serde(skip_serializing_if = "crate::is_zero")]
    pub v_min: f64,
    /// Yaw-rate limit, rad/s.
    pub omega_max: f64,
    /// Step duration, s (DESIGN.md: 0.5).
    pub dt: f64,
}

/// A value of a setting outside its range: `(field, value, range)`.
pub type RangeProblem = (&'static str, f64, &'static str);

/// A number for a message: plain when moderate, in scientific notation when
/// huge or tiny (so 1e300 does not print as 301 digits).
pub fn show_number(v: f64) -> String {
    if v.is_finite() && v != 0.0 && !(1e-4..1e6).contains(&v.abs()) {
        format!("{v:e}")
    } else {
        format!("{v}")
    }
}

/// `Err` naming the first of `checks` whose value is not finite or fails its test.
pub fn check_ranges(
    checks: &[(&'static str, f64, bool, &'static str)],
) -> Result<(), RangeProblem> {
    for &(field, v, ok, range) in checks {
        if !(v.is_finite() && ok) {
            return Err((field, v, range));
        }
    }
    Ok(())
}

impl UnicyclePrior {
    /// Checks every field is finite and in range (speeds and limits
    /// positive and at most 10 m/s or rad/s, `v_min` in [-10, 0] m/s,
    /// standard deviations >= 0,
    /// `rho` in [-1, 1], `dt` in (0, 10] s).
    pub fn validate(&self) -> Result<(), RangeProblem> {
        let p = self;
        check_ranges(&[
            ("v_mean", p.v_mean, p.v_mean.abs() <= 10.0, "[-10, 10] m/s"),
            (
                "v_std",
                p.v_std,
                (0.0..=10.0).contains(&p.v_std),
                "[0, 10] m/s",
            ),
            (
                "omega_std",
                p.omega_std,
                (0.0..=10.0).contains(&p.omega_std),
                "[0, 10] rad/s",
            ),
            ("rho", p.rho, (-1.0..=1.0).contains(&p.rho), "[-1, 1]"),
            (
                "v_max",
                p.v_max,
                p.v_max > 0.0 && p.v_max <= 10.0,
                "(0, 10] m/s",
            ),
            (
                "v_min",
                p.v_min,
                (-10.0..=0.0).contains(&p.v_min),
                "[-10, 0] m/s",
            ),
            (
                "omega_max",
                p.omega_max,
                p.omega_max > 0.0 && p.omega_max <= 10.0,
                "(0, 10] rad/s",
            ),
            ("dt", p.dt, p.dt > 0.0 && p.dt <= 10.0, "(0, 10] s"),
        ])
    }
}

impl Default for UnicyclePrior {
    fn default() -> Self {
        UnicyclePrior {
            v_mean: 0.5,
            v_std: 0.35,
            omega_std: 0.7,
            rho: 0.5,
            v_max: 1.0,
            v_min: 0.0,
            omega_max: 1.5,
            dt: 0.5,
        }
    }
}

impl UnicyclePrior {
    /// Samples `horizon` (v, omega) pairs.
    pub fn sample_velocities(&self, rng: &mut ChaCha8Rng, horizon: usize) -> Vec<(f64, f64)> {
        let mean = vec![(self.v_mean, 0.0); horizon];
        let std = vec![(self.v_std, self.omega_std); horizon];
        self.sample_around(rng, &mean, &std)
    }

    /// Speed sequences `mean[t] + std[t] * e_t` with unit AR(1) noise e of
    /// this prior's rho, clamped to the limits (CEM's sampler; the prior
    /// itself is the constant mean and std).
    pub fn sample_around(
        &self,
        rng: &mut ChaCha8Rng,
        mean: &[(f64, f64)],
        std: &[(f64, f64)],
    ) -> Vec<(f64, f64)> {
        let innov = (1.0 - self.rho * self.rho).max(0.0).sqrt();
        let (mut ev, mut ew) = (gaussian(rng), gaussian(rng));
        (0..mean.len())
            .map(|t| {
                if t > 0 {
                    ev = self.rho * ev + innov * gaussian(rng);
                    ew = self.rho * ew + innov * gaussian(rng);
                }
                let v = (mean[t].0 + std[t].0 * ev).clamp(self.v_min, self.v_max);
                let w = (mean[t].1 + std[t].1 * ew).clamp(-self.omega_max, self.omega_max);
                (v, w)
            })
            .collect()
    }

    /// Samples a plan of `horizon` actions.
    pub fn sample(&self, rng: &mut ChaCha8Rng, horizon: usize) -> Vec<Action> {
        self.sample_velocities(rng, horizon)
            .into_iter()
            .map(|(v, w)| Action::from_unicycle(v, w, self.dt))
            .collect()
    }

    /// A seeded generator for this prior.
    pub fn rng(seed: u64) -> ChaCha8Rng {
        ChaCha8Rng::seed_from_u64(seed)
    }
}

/// A standard normal sample (Box-Muller).
pub fn gaussian(rng: &mut ChaCha8Rng) -> f64 {
    let u1: f64 = rng.random_range(f64::EPSILON..1.0);
    let u2: f64 = rng.random_range(0.0..1.0);
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_partial_prior_keeps_the_paper_values_it_does_not_name() {
        // `--set cem.prior.omega_std=0.35` gives a table with one key.
        let p: UnicyclePrior = serde_json::from_str(r#"{"omega_std": 0.35}"#).unwrap();
        assert_eq!(p.omega_std, 0.35);
        assert_eq!(
            UnicyclePrior {
                omega_std: UnicyclePrior::default().omega_std,
                ..p
            },
            UnicyclePrior::default()
        );
        assert!(serde_json::from_str::<UnicyclePrior>(r#"{"omega": 0.35}"#).is_err());
    }

    #[test]
    fn forward_only_by_default_and_backing_up_down_to_v_min() {
        let slow = UnicyclePrior {
            v_mean: 0.0,
            ..UnicyclePrior::default()
        };
        let speeds = |p: &UnicyclePrior| -> Vec<f64> {
            let mut rng = UnicyclePrior::rng(3);
            (0..200)
                .flat_map(|_| p.sample_velocities(&mut rng, 6))
                .map(|(v, _)| v)
                .collect()
        };
        let forward = speeds(&slow);
        assert!(forward.iter().all(|&v| v >= 0.0));
        let back = UnicyclePrior {
            v_min: -0.2,
            ..slow
        };
        assert!(back.validate().is_ok());
        let reversing = speeds(&back);
        assert!(reversing.iter().all(|&v| v >= -0.2));
        // About half the draws of a zero-mean speed are negative, and with
        // std 0.35 most of those are clipped at -0.2.
        let at_floor = reversing.iter().filter(|&&v| v == -0.2).count();
        let negative = reversing.iter().filter(|&&v| v < 0.0).count();
        assert!(negative > reversing.len() / 3, "{negative} negative");
        assert!(
            at_floor > 0 && at_floor < negative,
            "{at_floor} at the floor"
        );
        // A default prior serialises without the field (old settings files
        // and reports stay as they were); a positive v_min is refused.
        let json = serde_json::to_string(&UnicyclePrior::default()).unwrap();
        assert!(!json.contains("v_min"), "{json}");
        let bad = UnicyclePrior {
            v_min: 0.1,
            ..UnicyclePrior::default()
        };
        assert_eq!(bad.validate().unwrap_err().0, "v_min");
    }

    #[test]
    fn ar1_has_the_set_lag_one_correlation() {
        let p = UnicyclePrior {
            v_max: 100.0,
            omega_max: 100.0,
            ..UnicyclePrior::default()
        };
        let mut rng = UnicyclePrior::rng(1);
        let (mut num, mut den) = (0.0, 0.0);
        for _ in 0..4000 {
            let s = p.sample_velocities(&mut rng, 8);
            for t in 1..8 {
                num += s[t].1 * s[t - 1].1;
                den += s[t - 1].1 * s[t - 1].1;
            }
        }
        let rho = num / den;
        assert!((rho - 0.5).abs() < 0.03, "lag-1 correlation {rho}");
    }

    #[test]
    fn samples_respect_limits_and_seed() {
        let p = UnicyclePrior::default();
        let a = p.sample(&mut UnicyclePrior::rng(3), 6);
        let b = p.sample(&mut UnicyclePrior::rng(3), 6);
        assert_eq!(a, b);
        for s in p.sample_velocities(&mut UnicyclePrior::rng(4), 200) {
            assert!(s.0 >= 0.0 && s.0 <= 1.0 && s.1.abs() <= 1.5);
        }
    }
}
