//! CEM over a world model, on a synthetic predictor whose features are the
//! robot's pose: the planning cost is then a monotone function of the
//! distance to the goal pose, and the first planned action must head there.

use candle_core::{Device, Result, Tensor};
use wmnav_planner::latent_planner::plan_costs;
use wmnav_planner::se2::dead_reckon;
use wmnav_planner::wm::Predictor;
use wmnav_planner::{Action, CemConfig, LatentPlanner, UnicyclePrior};

/// Features `[x, y, 0, L]` per frame (one token): the next frame is the pose
/// moved by the action. With a large L, `1 - cos` grows with the distance.
struct PoseModel;

const L: f32 = 3.0;

impl Predictor for PoseModel {
    fn context(&self) -> usize {
        4
    }
    fn forward(&self, feats: &Tensor, actions: &Tensor) -> Result<Tensor> {
        let (b, c, n, d) = feats.dims4()?;
        let f = feats.flatten_all()?.to_vec1::<f32>()?;
        let a = actions.flatten_all()?.to_vec1::<f32>()?;
        let mut out = Vec::with_capacity(f.len());
        for i in 0..b * c {
            let (x, y, th) = (f[i * n * d], f[i * n * d + 1], f[i * n * d + 2]);
            let (dx, dy) = (a[i * 4], a[i * 4 + 1]);
            let dth = a[i * 4 + 2].atan2(a[i * 4 + 3]);
            let (s, co) = th.sin_cos();
            out.extend([x + co * dx - s * dy, y + s * dx + co * dy, th + dth, L]);
        }
        Tensor::from_vec(out, (b, c, n, d), feats.device())
    }
}

fn pose(x: f32, y: f32, th: f32) -> Tensor {
    Tensor::from_vec(vec![x, y, th, L], (1, 1, 4), &Device::Cpu).unwrap()
}

fn context() -> (Tensor, Tensor) {
    let frames: Vec<Tensor> = (0..4).map(|_| pose(0.0, 0.0, 0.0)).collect();
    let ctx = Tensor::stack(&frames, 1).unwrap(); // [1, 4, 1, 4]
    let idle: Vec<f32> = (0..3)
        .flat_map(|_| Action::IDLE.to_array().map(|v| v as f32))
        .collect();
    (
        ctx,
        Tensor::from_vec(idle, (1, 3, 4), &Device::Cpu).unwrap(),
    )
}

#[test]
fn cem_on_a_pose_model_heads_for_the_goal() {
    let (ctx, past) = context();
    for (gx, gy, turn) in [(2.0f32, 1.2f32, 1.0), (2.0, -1.2, -1.0)] {
        let goal = pose(gx, gy, 0.0).squeeze(0).unwrap();
        let mut planner = LatentPlanner::new(CemConfig::default()).unwrap();
        let plan = planner
            .plan(&PoseModel, &mut UnicyclePrior::rng(3), &ctx, &past, &goal)
            .unwrap();
        let first = plan.actions[0];
        assert!(
            first.dx > 0.05,
            "goal ({gx}, {gy}): first action does not move forward: {first:?}"
        );
        assert!(
            first.dtheta() * turn > 0.0,
            "goal ({gx}, {gy}): first action turns away: {first:?}"
        );
        let end = *dead_reckon(&plan.actions).last().unwrap();
        let miss = ((end.x - gx as f64).powi(2) + (end.y - gy as f64).powi(2)).sqrt();
        assert!(miss < 0.3, "goal ({gx}, {gy}): the plan ends {miss} m away");
    }
}

#[test]
fn the_cost_grows_with_the_distance_to_the_goal() {
    let (ctx, past) = context();
    let goal = pose(2.0, 0.0, 0.0).squeeze(0).unwrap();
    let plans: Vec<Vec<Action>> = [0.0, 0.2, 0.4, 0.6]
        .iter()
        .map(|&v| vec![Action::from_unicycle(v, 0.0, 0.5); 6])
        .collect();
    let costs = plan_costs(&PoseModel, &ctx, &past, &goal, &plans).unwrap();
    // End points at 0, 0.6, 1.2 and 1.8 m: ever closer to the goal at 2 m.
    assert!(costs.windows(2).all(|w| w[0] > w[1]), "{costs:?}");
}
