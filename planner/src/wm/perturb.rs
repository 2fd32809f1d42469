//! Action perturbations for MCR (paper section 3.3.2, appendix B.4): AR(1)
//! Gaussian noise (rho 0.7) on (dx, dy, dtheta), and the dead-reckoned
//! trajectory distance between two action sequences.

use rand_chacha::ChaCha8Rng;

use crate::se2::{dead_reckon, Action};
use crate::unicycle_prior::gaussian;

/// MCR's noise levels (paper: 0.05, 0.15, 0.35, one sample each).
pub const MCR_SIGMAS: [f64; 3] = [0.05, 0.15, 0.35];
/// MCR's AR(1) correlation (paper: 0.7).
pub const MCR_RHO: f64 = 0.7;

/// AR(1) noise: `h` steps of 3 channels, stationary variance `sigma^2`, lag-1 correlation `rho`.
pub fn ar1_noise(rng: &mut ChaCha8Rng, h: usize, sigma: f64, rho: f64) -> Vec<[f64; 3]> {
    let innov = (1.0 - rho * rho).max(0.0).sqrt();
    let mut e = [gaussian(rng), gaussian(rng), gaussian(rng)];
    (0..h)
        .map(|t| {
            if t > 0 {
                for v in e.iter_mut() {
                    *v = rho * *v + innov * gaussian(rng);
                }
            }
            [sigma * e[0], sigma * e[1], sigma * e[2]]
        })
        .collect()
}

/// Actions with noise added to (dx, dy, dtheta).
pub fn perturb(actions: &[Action], noise: &[[f64; 3]]) -> Vec<Action> {
    actions
        .iter()
        .zip(noise)
        .map(|(a, n)| Action::new(a.dx + n[0], a.dy + n[1], a.dtheta() + n[2]))
        .collect()
}

/// Mean L2 distance between the dead-reckoned positions of two sequences.
pub fn trajectory_distance(a: &[Action], b: &[Action]) -> f64 {
    let (pa, pb) = (dead_reckon(a), dead_reckon(b));
    if pa.is_empty() {
        return 0.0;
    }
    pa.iter()
        .zip(&pb)
        .map(|(p, q)| (p.x - q.x).hypot(p.y - q.y))
        .sum::<f64>()
        / pa.len() as f64
}
