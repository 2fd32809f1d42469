//! What the embedding is trained to reproduce: a bounded distance between
//! two poses, and the regression loss of the planning cost onto it.

use candle_core::{Result, Tensor, D};
use serde::{Deserialize, Serialize};

/// How two poses' distance is turned into the cost the embedding should give.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReachTarget {
    /// Metres one radian of heading difference counts as.
    pub heading_m_per_rad: f64,
    /// Distance (m) at which the target reaches 1 - 1/e of its maximum.
    pub scale_m: f64,
}

impl Default for ReachTarget {
    fn default() -> Self {
        ReachTarget {
            heading_m_per_rad: 0.5,
            scale_m: 2.0,
        }
    }
}

/// Position distance plus weighted heading difference (wrapped to [0, pi]), metres.
pub fn pose_distance(a: [f64; 3], b: [f64; 3], heading_m_per_rad: f64) -> f64 {
    let dp = ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt();
    let mut dh = (a[2] - b[2]).rem_euclid(std::f64::consts::TAU);
    if dh > std::f64::consts::PI {
        dh = std::f64::consts::TAU - dh;
    }
    dp + heading_m_per_rad * dh
}

/// The cost two views should have: `1 - exp(-d / scale)`, 0 for the same
/// pose, rising with the distance and saturating far away (so near poses,
/// where planning happens, get the resolution).
pub fn reach_target(a: [f64; 3], b: [f64; 3], t: &ReachTarget) -> f64 {
    1.0 - (-pose_distance(a, b, t.heading_m_per_rad) / t.scale_m).exp()
}

/// The planning cost between every pair of pooled embeddings `[B, D]`:
/// `1 - cos`, `[B, B]` (differentiable).
pub fn pairwise_cost(z: &Tensor) -> Result<Tensor> {
    let n = z
        .sqr()?
        .sum_keepdim(D::Minus1)?
        .sqrt()?
        .clamp(1e-12, f64::MAX)?;
    let u = z.broadcast_div(&n)?;
    let cos = u.matmul(&u.t()?)?;
    cos.affine(-1.0, 1.0)
}

/// One minus the Pearson correlation between the pairwise costs and the
/// targets over the pairs where `mask` is 1 (`[B, B]` each). Shift and
/// scale free: it asks for costs that rise with the target, not for their
/// magnitude (which the planner's argmin ignores and a STOP threshold is
/// calibrated to). A constant cost scores 1, the perfect order 0.
pub fn reach_loss(cost: &Tensor, target: &Tensor, mask: &Tensor) -> Result<Tensor> {
    let n = mask.sum_all()?.to_scalar::<f32>()?.max(1.0) as f64;
    let mean_target = (target * mask)?.sum_all()?.to_scalar::<f32>()? as f64 / n;
    let tc = ((target - mean_target)? * mask)?;
    let mean_cost = ((cost * mask)?.sum_all()? / n)?;
    let cc = (cost.broadcast_sub(&mean_cost)? * mask)?;
    let cov = (&cc * &tc)?.sum_all()?;
    let var_c = cc.sqr()?.sum_all()?;
    let var_t = tc.sqr()?.sum_all()?.to_scalar::<f32>()? as f64;
    let corr = (cov / (var_c * var_t)?.clamp(1e-24, f64::MAX)?.sqrt()?)?;
    corr.affine(-1.0, 1.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn distance_wraps_heading_and_grows_with_position() {
        let t = ReachTarget::default();
        assert!(pose_distance([0.0, 0.0, 3.1], [0.0, 0.0, -3.1], 1.0) < 0.1);
        assert!((pose_distance([0.0, 0.0, 0.0], [3.0, 4.0, 0.0], 0.5) - 5.0).abs() < 1e-12);
        let near = reach_target([0.0, 0.0, 0.0], [0.5, 0.0, 0.0], &t);
        let far = reach_target([0.0, 0.0, 0.0], [3.0, 0.0, 0.0], &t);
        assert!(near > 0.0 && near < far && far < 1.0);
        assert_eq!(reach_target([1.0, 2.0, 0.3], [1.0, 2.0, 0.3], &t), 0.0);
    }

    #[test]
    fn pairwise_cost_is_one_minus_cosine() {
        let dev = candle_core::Device::Cpu;
        let z = Tensor::new(&[[1f32, 0.0], [0.0, 2.0], [-1.0, 0.0]], &dev).unwrap();
        let c: Vec<Vec<f32>> = pairwise_cost(&z).unwrap().to_vec2().unwrap();
        assert!(
            c[0][0].abs() < 1e-6 && (c[0][1] - 1.0).abs() < 1e-6 && (c[0][2] - 2.0).abs() < 1e-6
        );
    }

    #[test]
    fn loss_ignores_scale_but_not_order() {
        let dev = candle_core::Device::Cpu;
        let t = Tensor::new(&[[0f32, 0.2, 0.6], [0.2, 0.0, 0.4], [0.6, 0.4, 0.0]], &dev).unwrap();
        let mask = (Tensor::ones((3, 3), candle_core::DType::F32, &dev).unwrap()
            - Tensor::eye(3, candle_core::DType::F32, &dev).unwrap())
        .unwrap();
        let l = |c: &Tensor| -> f32 { reach_loss(c, &t, &mask).unwrap().to_scalar().unwrap() };
        assert!(l(&(&t * 0.01).unwrap()) < 1e-5);
        assert!(l(&((&t * 3.0).unwrap() + 1.0).unwrap()) < 1e-5);
        let shuffled =
            Tensor::new(&[[0f32, 0.6, 0.2], [0.6, 0.0, 0.4], [0.2, 0.4, 0.0]], &dev).unwrap();
        assert!(l(&shuffled) > 0.5);
    }
}
