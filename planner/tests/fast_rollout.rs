//! The packed planning rollout (`wm::fast_adaln`) against the candle
//! predictor it is packed from: the same predictions and costs to float
//! rounding, and byte-identical costs for a query whatever it is batched with.

use candle_core::{DType, Device, Tensor};
use candle_nn::{VarBuilder, VarMap};
use wmnav_planner::latent_planner::{plan_costs_batch, PlanRequest};
use wmnav_planner::wm::config::ActionNorm;
use wmnav_planner::wm::fast_adaln::{FastAdaLn, PackedAdaLn, Query};
use wmnav_planner::wm::losses::planning_cost;
use wmnav_planner::wm::{AdaLnPredictor, Predictor, PredictorConfig, PredictorKind};
use wmnav_planner::GoalCost;

fn values(n: usize, seed: u64, scale: f32) -> Vec<f32> {
    let mut s = seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) | 1;
    (0..n)
        .map(|_| {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (((s >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0) * scale
        })
        .collect()
}

fn tensor(shape: &[usize], seed: u64) -> Tensor {
    let n = shape.iter().product();
    Tensor::from_vec(values(n, seed, 1.0), shape, &Device::Cpu).unwrap()
}

/// A predictor whose every weight (the zero-initialised AdaLN layers too)
/// is random, so every block mixes frames and uses its action.
fn random_model(cfg: PredictorConfig) -> AdaLnPredictor {
    let map = VarMap::new();
    let vb = VarBuilder::from_varmap(&map, DType::F32, &Device::Cpu);
    let m = AdaLnPredictor::new(cfg, vb).unwrap();
    // By name: `VarMap` is a hash map, whose order changes from process to
    // process, and each variable's seed must not.
    let mut vars: Vec<(String, candle_core::Var)> = map
        .data()
        .lock()
        .unwrap()
        .iter()
        .map(|(k, v)| (k.clone(), v.clone()))
        .collect();
    vars.sort_by(|a, b| a.0.cmp(&b.0));
    for (i, (_, v)) in vars.iter().enumerate() {
        let dims = v.dims().to_vec();
        let fan_in = *dims.last().unwrap() as f32;
        let n = dims.iter().product();
        let t = Tensor::from_vec(
            values(n, 100 + i as u64, 1.5 / fan_in.sqrt()),
            dims,
            &Device::Cpu,
        )
        .unwrap();
        v.set(&t).unwrap();
    }
    m
}

fn configs() -> Vec<PredictorConfig> {
    let small = PredictorConfig {
        kind: PredictorKind::AdaLn,
        feat_dim: 8,
        grid: (2, 2),
        context: 3,
        dim: 24,
        depth: 2,
        heads: 2,
        mlp_ratio: 2,
        action_embed: 10,
        delta: false,
        action_norm: None,
    };
    // The shipped model's shape (head width 32: RoPE parts 12, 10, 10).
    let shipped = PredictorConfig {
        feat_dim: 40,
        context: 4,
        dim: 128,
        depth: 2,
        heads: 4,
        mlp_ratio: 4,
        delta: true,
        action_norm: Some(ActionNorm {
            mean: [0.25, 0.0, 0.0, 0.94],
            std: [0.2, 0.05, 0.3, 0.08],
        }),
        ..small
    };
    // One context frame (`wmnav train --context 1`): no shared frames, no past actions.
    let one_frame = PredictorConfig {
        context: 1,
        ..shipped
    };
    vec![small, shipped, one_frame]
}

/// A tensor's values, flat.
fn flat(t: &Tensor) -> Vec<f32> {
    t.flatten_all().unwrap().to_vec1::<f32>().unwrap()
}

/// Plans as the packed rollout's flat `[B * H * 4]` buffer.
fn plan_values(plans: &[Vec<wmnav_planner::Action>]) -> Vec<f32> {
    plans
        .iter()
        .flat_map(|p| p.iter().flat_map(|a| a.to_array().map(|x| x as f32)))
        .collect()
}

fn max_diff(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f32::max)
}

#[test]
fn the_packed_rollout_equals_the_candle_rollout() {
    for cfg in configs() {
        let m = random_model(cfg);
        let fast = FastAdaLn::new(&m).unwrap();
        let (c, n, fd, h, b) = (cfg.context, cfg.tokens(), cfg.feat_dim, 5, 37);
        let context = tensor(&[1, c, n, fd], 1);
        let past = tensor(&[1, c - 1, 4], 2);
        let plan = tensor(&[b, h, 4], 3);
        let want = m.rollout_shared(&context, &past, &plan).unwrap();
        let want_v = want.flatten_all().unwrap().to_vec1::<f32>().unwrap();
        let (cv, pv, plv) = (
            context.flatten_all().unwrap().to_vec1::<f32>().unwrap(),
            past.flatten_all().unwrap().to_vec1::<f32>().unwrap(),
            plan.flatten_all().unwrap().to_vec1::<f32>().unwrap(),
        );
        let q = Query {
            context: &cv,
            past: &pv,
            plans: &plv,
            horizon: h,
        };
        let got = fast.rollouts(&[q]).remove(0);
        let scale = want_v.iter().map(|v| v.abs()).fold(0.0, f32::max);
        let diff = max_diff(&got, &want_v);
        assert!(scale > 0.5, "a degenerate model ({scale})");
        assert!(
            diff < 1e-4 * scale,
            "dim {}: packed vs candle {diff} (scale {scale})",
            cfg.dim
        );
        // The action matters: another plan gives other predictions.
        let other = values(plv.len(), 9, 1.0);
        let moved = fast
            .rollouts(&[Query {
                plans: &other,
                ..Query {
                    context: &cv,
                    past: &pv,
                    plans: &plv,
                    horizon: h,
                }
            }])
            .remove(0);
        assert!(
            max_diff(&moved, &got) > 1e-2,
            "the rollout ignores its actions"
        );

        // Costs against a goal equal candle's planning cost of the last prediction.
        let goal = tensor(&[n, fd], 4);
        let gv = goal.flatten_all().unwrap().to_vec1::<f32>().unwrap();
        let last = want.narrow(1, h - 1, 1).unwrap().squeeze(1).unwrap();
        let want_c = planning_cost(
            &last,
            &goal
                .unsqueeze(0)
                .unwrap()
                .broadcast_as(last.dims())
                .unwrap(),
        )
        .unwrap()
        .to_vec1::<f32>()
        .unwrap();
        let got_c = fast
            .costs(
                &[Query {
                    context: &cv,
                    past: &pv,
                    plans: &plv,
                    horizon: h,
                }],
                &[&gv],
            )
            .remove(0);
        for (g, w) in got_c.iter().zip(&want_c) {
            assert!((g - f64::from(*w)).abs() < 1e-5, "cost {g} vs {w}");
        }
    }
}

#[test]
fn a_query_costs_the_same_bits_alone_and_in_any_batch() {
    let cfg = configs()[1];
    let m = random_model(cfg);
    let fast = FastAdaLn::new(&m).unwrap();
    let (c, n, fd, h) = (cfg.context, cfg.tokens(), cfg.feat_dim, 6);
    let ep = |seed: u64, b: usize| {
        (
            values(c * n * fd, seed, 1.0),
            values((c - 1) * 4, seed + 1, 1.0),
            values(b * h * 4, seed + 2, 1.0),
            values(n * fd, seed + 3, 1.0),
        )
    };
    let eps = [ep(10, 45), ep(20, 7), ep(30, 70)];
    type Ep = (Vec<f32>, Vec<f32>, Vec<f32>, Vec<f32>);
    fn query(e: &Ep, h: usize) -> Query<'_> {
        Query {
            context: &e.0,
            past: &e.1,
            plans: &e.2,
            horizon: h,
        }
    }
    let q = |e| query(e, h);
    let alone: Vec<Vec<f64>> = eps
        .iter()
        .map(|e| fast.costs(&[q(e)], &[&e.3]).remove(0))
        .collect();
    let together = fast.costs(
        &[q(&eps[2]), q(&eps[0]), q(&eps[1])],
        &[&eps[2].3, &eps[0].3, &eps[1].3],
    );
    assert_eq!(together[0], alone[2]);
    assert_eq!(together[1], alone[0]);
    assert_eq!(together[2], alone[1]);
    // Distinct episodes give distinct costs (the batch does not mix them up).
    assert_ne!(alone[0][..7], alone[1][..]);
}

/// The mean goal cost: the packed path, the candle path and the definition
/// (the mean over the horizon of each prediction's cost) agree, and it is
/// not the final cost.
#[test]
fn the_mean_goal_cost_is_the_same_on_both_paths() {
    use wmnav_planner::Action;
    let cfg = configs()[0];
    let m = random_model(cfg);
    let fast = FastAdaLn::new(&m).unwrap();
    let (c, n, fd, h) = (cfg.context, cfg.tokens(), cfg.feat_dim, 5);
    let context = tensor(&[1, c, n, fd], 1);
    let past = tensor(&[1, c - 1, 4], 2);
    let goal = tensor(&[n, fd], 3);
    let plans: Vec<Vec<Action>> = (0..9)
        .map(|i| {
            (0..h)
                .map(|k| {
                    Action::from_unicycle(
                        0.3 * (i % 4) as f64,
                        0.4 * (k as f64 - 2.0) + 0.1 * i as f64,
                        0.25,
                    )
                })
                .collect()
        })
        .collect();
    let req = |cost| PlanRequest {
        context: &context,
        past: &past,
        goal: &goal,
        plans: &plans,
        cost,
        head: None,
        change_scale: 1.0,
        error: None,
    };
    let candle_mean = plan_costs_batch(&m, &[req(GoalCost::Mean)])
        .unwrap()
        .remove(0);
    let (cv, pv, gv) = (flat(&context), flat(&past), flat(&goal));
    let plv = plan_values(&plans);
    let packed = |kind| {
        let q = Query {
            context: &cv,
            past: &pv,
            plans: &plv,
            horizon: h,
        };
        fast.costs_of(&[q], &[&gv], &[kind]).remove(0)
    };
    let packed_mean = packed(GoalCost::Mean);
    let candle_final = plan_costs_batch(&m, &[req(GoalCost::Final)])
        .unwrap()
        .remove(0);
    let packed_final = packed(GoalCost::Final);
    for (p, c) in packed_final.iter().zip(&candle_final) {
        assert!((p - c).abs() < 1e-5, "packed final {p} vs candle {c}");
    }
    // By definition, from the candle rollout.
    let plan_t = wmnav_planner::latent_planner::actions_tensor(&plans, &Device::Cpu).unwrap();
    let pred = m.rollout_shared(&context, &past, &plan_t).unwrap();
    for (b, (&cm, &pm)) in candle_mean.iter().zip(&packed_mean).enumerate() {
        let mut sum = 0.0;
        for k in 0..h {
            let x = pred
                .narrow(0, b, 1)
                .unwrap()
                .narrow(1, k, 1)
                .unwrap()
                .squeeze(1)
                .unwrap();
            let g = goal.unsqueeze(0).unwrap();
            sum += f64::from(planning_cost(&x, &g).unwrap().to_vec1::<f32>().unwrap()[0]);
        }
        assert!(
            (cm - sum / h as f64).abs() < 1e-6,
            "candle mean {cm} vs {}",
            sum / h as f64
        );
        assert!((pm - cm).abs() < 1e-5, "packed mean {pm} vs candle {cm}");
    }
    assert!(
        candle_mean
            .iter()
            .zip(&candle_final)
            .any(|(a, b)| (a - b).abs() > 1e-3),
        "the mean cost equals the final cost"
    );
}

/// A context longer than the model reads (one context built for several
/// models) is cut to the model's last frames, on both paths: a one-frame
/// model scores a four-frame context as its last frame alone.
#[test]
fn a_longer_context_is_cut_to_the_models_own() {
    use wmnav_planner::Action;
    let cfg = configs()[2];
    assert_eq!(cfg.context, 1);
    let (n, fd, h) = (cfg.tokens(), cfg.feat_dim, 4);
    let long = tensor(&[1, 4, n, fd], 1);
    let long_past = tensor(&[1, 3, 4], 2);
    let last = long.narrow(1, 3, 1).unwrap();
    let no_past = Tensor::zeros((1, 0, 4), DType::F32, &Device::Cpu).unwrap();
    let goal = tensor(&[n, fd], 3);
    let plans: Vec<Vec<Action>> = (0..5)
        .map(|i| {
            (0..h)
                .map(|k| Action::from_unicycle(0.2 * i as f64, 0.3 * k as f64 - 0.4, 0.5))
                .collect()
        })
        .collect();
    let req = |context, past| PlanRequest {
        context,
        past,
        goal: &goal,
        plans: &plans,
        cost: GoalCost::Final,
        head: None,
        change_scale: 1.0,
        error: None,
    };
    let first = long.narrow(1, 0, 1).unwrap();
    let candle = random_model(cfg);
    let packed = PackedAdaLn::new(random_model(cfg)).unwrap();
    for m in [&candle as &dyn Predictor, &packed] {
        let cut = plan_costs_batch(m, &[req(&long, &long_past)]).unwrap();
        let own = plan_costs_batch(m, &[req(&last, &no_past)]).unwrap();
        for (a, b) in cut[0].iter().zip(&own[0]) {
            assert!((a - b).abs() < 1e-6, "cut {a} vs own {b}");
        }
        // The first frame alone scores differently: the cut kept the last.
        let other = plan_costs_batch(m, &[req(&first, &no_past)]).unwrap();
        assert!(other[0]
            .iter()
            .zip(&own[0])
            .any(|(a, b)| (a - b).abs() > 1e-4));
    }
}

/// One planning episode of random features: context `[1, C, N, D]`, past
/// actions, goal `[N, D]` (seeds `seed..seed + 3`) and `count` plans of `h`
/// steps, plan `i` at speed `v * i` turning at `w0 - dw * k` in step `k`.
struct Episode {
    context: Tensor,
    past: Tensor,
    goal: Tensor,
    plans: Vec<Vec<wmnav_planner::Action>>,
}

fn episode(
    cfg: PredictorConfig,
    seed: u64,
    (count, h): (usize, usize),
    (v, w0, dw): (f64, f64, f64),
) -> Episode {
    let (c, n, fd) = (cfg.context, cfg.tokens(), cfg.feat_dim);
    Episode {
        context: tensor(&[1, c, n, fd], seed),
        past: tensor(&[1, c - 1, 4], seed + 1),
        goal: tensor(&[n, fd], seed + 2),
        plans: (0..count)
            .map(|i| {
                (0..h)
                    .map(|k| {
                        wmnav_planner::Action::from_unicycle(v * i as f64, w0 - dw * k as f64, 0.5)
                    })
                    .collect()
            })
            .collect(),
    }
}

/// A learned cost head: the mean-pooling head gives the paper's cost, and
/// any head scores the same on the packed and the candle paths.
#[test]
fn a_cost_head_scores_the_same_on_both_paths() {
    use wmnav_planner::cost_head::CostHead;
    let cfg = configs()[1];
    let (n, fd, h) = (cfg.tokens(), cfg.feat_dim, 5);
    let Episode {
        context,
        past,
        goal,
        plans,
    } = episode(cfg, 1, (7, h), (0.15, 0.5, 0.2));
    let pooled_head = CostHead::mean_pool(n, fd);
    let random_head = CostHead::new(values(24 * n * fd, 40, 0.3), 24, n * fd);
    let candle = random_model(cfg);
    let packed = PackedAdaLn::new(random_model(cfg)).unwrap();
    let fast = FastAdaLn::new(&candle).unwrap();
    let (cv, pv, gv) = (flat(&context), flat(&past), flat(&goal));
    let plv = plan_values(&plans);
    let query = || Query {
        context: &cv,
        past: &pv,
        plans: &plv,
        horizon: h,
    };
    for cost in [GoalCost::Final, GoalCost::Mean] {
        let req = |head| PlanRequest {
            context: &context,
            past: &past,
            goal: &goal,
            plans: &plans,
            cost,
            head,
            change_scale: 1.0,
            error: None,
        };
        for m in [&candle as &dyn Predictor, &packed] {
            let paper = plan_costs_batch(m, &[req(None)]).unwrap().remove(0);
            let pooled = plan_costs_batch(m, &[req(Some(&pooled_head))])
                .unwrap()
                .remove(0);
            for (a, b) in pooled.iter().zip(&paper) {
                assert!(
                    (a - b).abs() < 1e-5,
                    "{cost:?}: mean-pool head {a} vs paper {b}"
                );
            }
            let other = plan_costs_batch(m, &[req(Some(&random_head))])
                .unwrap()
                .remove(0);
            assert!(
                other.iter().zip(&paper).any(|(a, b)| (a - b).abs() > 1e-3),
                "another head, another cost"
            );
        }
        // The same weights on both paths.
        let on_candle = plan_costs_batch(&candle, &[req(Some(&random_head))])
            .unwrap()
            .remove(0);
        let on_packed = fast
            .costs_with(&[query()], &[&gv], &[cost], &[Some(&random_head)], &[1.0])
            .remove(0);
        for (a, b) in on_candle.iter().zip(&on_packed) {
            assert!((a - b).abs() < 1e-5, "{cost:?}: candle {a} vs packed {b}");
        }
    }
}

/// The stretched change (`PlanRequest::change_scale`): each prediction `x`
/// is scored as `z + s (x - z)` with `z` the last context frame, the same on
/// both paths and for both goal costs; 1 is the paper's cost.
#[test]
fn a_stretched_change_scores_the_same_on_both_paths() {
    let cfg = configs()[1];
    let (c, h) = (cfg.context, 5);
    let Episode {
        context,
        past,
        goal,
        plans,
    } = episode(cfg, 11, (6, h), (0.1, 0.3, 0.15));
    let candle = random_model(cfg);
    let packed = PackedAdaLn::new(random_model(cfg)).unwrap();
    let plan_t = wmnav_planner::latent_planner::actions_tensor(&plans, &Device::Cpu).unwrap();
    let z = context.narrow(1, c - 1, 1).unwrap().squeeze(1).unwrap();
    for (cost, m) in [GoalCost::Final, GoalCost::Mean]
        .into_iter()
        .flat_map(|k| [(k, &candle as &dyn Predictor), (k, &packed)])
    {
        // Each model's own candle rollout (both from the same seeded init).
        let pred = m.rollout_shared(&context, &past, &plan_t).unwrap();
        let req = |change_scale| PlanRequest {
            context: &context,
            past: &past,
            goal: &goal,
            plans: &plans,
            cost,
            head: None,
            change_scale,
            error: None,
        };
        // By definition, from the candle rollout.
        let s = 1.6;
        let by_hand: Vec<f64> = (0..plans.len())
            .map(|b| {
                let at = |k: usize| {
                    let x = pred.get(b).unwrap().get(k).unwrap();
                    let x = (&z.squeeze(0).unwrap()
                        + ((&x - &z.squeeze(0).unwrap()).unwrap() * s).unwrap())
                    .unwrap();
                    planning_cost(&x.unsqueeze(0).unwrap(), &goal.unsqueeze(0).unwrap())
                        .unwrap()
                        .to_vec1::<f32>()
                        .unwrap()[0] as f64
                };
                match cost {
                    GoalCost::Final => at(h - 1),
                    GoalCost::Mean => (0..h).map(at).sum::<f64>() / h as f64,
                }
            })
            .collect();
        let paper = plan_costs_batch(m, &[req(1.0)]).unwrap().remove(0);
        let got = plan_costs_batch(m, &[req(s)]).unwrap().remove(0);
        for (a, b) in got.iter().zip(&by_hand) {
            let packed = m.packed().is_some();
            assert!(
                (a - b).abs() < 1e-5,
                "{cost:?} packed {packed}: {a} vs by hand {b}"
            );
        }
        assert!(
            paper
                .iter()
                .zip(&by_hand)
                .any(|(a, b)| (a - b).abs() > 1e-3),
            "{cost:?}: a stretch changes the cost"
        );
    }
}

/// The model's own error as a cost (`PlanRequest::error`): each candidate's
/// cost is the predicted cost plus its `ErrorCost::price`, on both paths
/// and for both goal costs, so a turning candidate pays more than a
/// straight one with the same predicted cost.
#[test]
fn the_error_cost_adds_its_price_on_both_paths() {
    use wmnav_planner::error_cost::ErrorCost;
    let cfg = configs()[1];
    let h = 5;
    let Episode {
        context,
        past,
        goal,
        plans,
    } = episode(cfg, 12, (6, h), (0.1, 0.3, 0.15));
    let candle = random_model(cfg);
    let packed = PackedAdaLn::new(random_model(cfg)).unwrap();
    let error = ErrorCost {
        turn: vec![0.3, 0.2, 0.1],
        dist: vec![0.05],
    };
    for cost in [GoalCost::Final, GoalCost::Mean] {
        for m in [&candle as &dyn Predictor, &packed] {
            let req = |error| PlanRequest {
                context: &context,
                past: &past,
                goal: &goal,
                plans: &plans,
                cost,
                head: None,
                change_scale: 1.0,
                error,
            };
            let paper = plan_costs_batch(m, &[req(None)]).unwrap().remove(0);
            let priced = plan_costs_batch(m, &[req(Some(&error))]).unwrap().remove(0);
            let mut moved = 0;
            for ((p, q), plan) in paper.iter().zip(&priced).zip(&plans) {
                let price = error.price(plan, cost);
                assert!(
                    (q - (p + price)).abs() < 1e-12,
                    "{cost:?}: {q} vs {p} + {price}"
                );
                moved += usize::from(price > 1e-3);
            }
            assert!(
                moved > plans.len() / 2,
                "{cost:?}: the candidates turn and drive"
            );
            // An empty term is the paper's cost exactly.
            let none = ErrorCost::default();
            assert_eq!(plan_costs_batch(m, &[req(Some(&none))]).unwrap()[0], paper);
        }
    }
}
