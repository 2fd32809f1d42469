//! A learned model's predicted cost of the same candidates, and how it
//! compares with the rendered cost: ranking, fidelity, spread, where the
//! predictions go, by turn, by distance driven, against standing still,
//! under gains on the predicted change, and the ensemble of several models.

use candle_core::{Device, Tensor};
use wmnav_learn::model_inputs::{context_tensors, PooledSplit};
use wmnav_planner::latent_planner::plan_costs_of;
use wmnav_planner::metrics::spearman;
use wmnav_planner::se2::Action;
use wmnav_planner::{GoalCost, WorldModel};

use crate::rendered::{Candidates, RenderedWindow};
use crate::vectors::{argmin, centred_cost, dot, mean, pooled_sum, std_dev, unit, unit_pool};
use crate::Show;

/// Gains on the predicted change from the current frame, scored as costs.
const GAINS: [f64; 4] = [1.0, 1.5, 2.0, 3.0];

/// A model (with its cached features at its grid) and its ensemble partners.
pub struct Scored<'a> {
    pub model: &'a WorldModel,
    pub cached: &'a PooledSplit,
    pub members: &'a [(WorldModel, PooledSplit)],
    /// The training split's mean pooled unit vector (for the centred costs).
    pub train_mean: &'a [f64],
    /// Give the model the current frame alone (`WMNAV_CONTEXT=still`).
    pub still_context: bool,
}

/// Per-window figures, one entry per window in each list.
#[derive(Default)]
pub struct ModelScores {
    rho: Vec<f64>,
    fidelity: Vec<f64>,
    spread_ratio: Vec<f64>,
    pooled_err: Vec<f64>,
    copy_err: Vec<f64>,
    rendered_spread: Vec<f64>,
    /// [candle rollout check, centred on the training mean, on the
    /// candidates' mean, projection on the goal's centred direction, per cell].
    alt: [Vec<f64>; 5],
    cell_fidelity: Vec<f64>,
    /// [low half, high half] of the turns x [rendered ranking, model ranking, fidelity].
    by_turn: [[Vec<f64>; 3]; 2],
    median_turn: Vec<f64>,
    /// [Spearman(rendered cost, distance), Spearman(model cost, distance),
    /// distance of the rendered cost's cheapest, of the model's, of the truth's].
    by_distance: [Vec<f64>; 5],
    /// The share of the candidates cheaper than standing still: [rendered, model].
    beat_idle: [Vec<f64>; 2],
    /// Mean cosines over a window's candidates: [prediction to its own
    /// rendered end view, prediction to the recorded future, rendered end
    /// view to the recorded future, current frame to the recorded future,
    /// prediction to the current frame, rendered end view to the current frame].
    pull: [Vec<f64>; 6],
    /// Per gain: [ranking, fidelity].
    gains: [[Vec<f64>; 2]; GAINS.len()],
    ens_rho: Vec<f64>,
    ens_fidelity: Vec<f64>,
    ens_spread: Vec<f64>,
}

impl ModelScores {
    /// Scores the window at `current` of trajectory `ti` with horizon `k`.
    pub fn add(
        &mut self,
        s: &Scored<'_>,
        (ti, current, k): (usize, usize, usize),
        cands: &Candidates,
        rendered: &RenderedWindow,
    ) -> anyhow::Result<()> {
        let (m, per) = (s.model, s.cached);
        let truth = &cands.truth;
        let rendered_cost = rendered.pooled_cost();
        let (cost, ctx, past, recorded) =
            predicted_costs(m, per, (ti, current, k), &cands.plans, s.still_context)?;
        let goal = per.frame(ti, current + k)?;
        let last = per.frame(ti, current)?;
        let last_sum = pooled_sum(&last.flatten_all()?.to_vec1::<f32>()?, per.d);
        self.rho.push(spearman(truth, &cost));
        if !s.members.is_empty() {
            let mut sum = cost.clone();
            for (mm, mc) in s.members {
                let (c, ..) =
                    predicted_costs(mm, mc, (ti, current, k), &cands.plans, s.still_context)?;
                sum.iter_mut().zip(&c).for_each(|(s, x)| *s += x);
            }
            self.ens_rho.push(spearman(truth, &sum));
            self.ens_fidelity.push(spearman(rendered_cost, &sum));
            let n = (s.members.len() + 1) as f64;
            self.ens_spread
                .push(std_dev(&sum) / n / std_dev(rendered_cost).max(1e-12));
        }
        // The same predictions scored other ways.
        let plan_t = {
            let v: Vec<f32> = cands
                .plans
                .iter()
                .flat_map(|p| p.iter().flat_map(|a| a.to_array().map(|x| x as f32)))
                .collect();
            Tensor::from_vec(v, (cands.plans.len(), k, 4), &Device::Cpu)?
        };
        let pred = m.predictor.rollout_shared(&ctx, &past, &plan_t)?;
        let finals: Vec<f32> = pred.narrow(1, k - 1, 1)?.flatten_all()?.to_vec1()?;
        let preds: Vec<Vec<f64>> = finals
            .chunks(per.frame_len())
            .map(|f| unit_pool(f, per.d))
            .collect();
        let goal_v = goal.flatten_all()?.to_vec1::<f32>()?;
        let g = unit_pool(&goal_v, per.d);
        self.add_pull(rendered, &preds, &g, &last_sum, cands.plans.len());
        let cand_mu: Vec<f64> = (0..per.d)
            .map(|k| preds.iter().map(|p| p[k]).sum::<f64>() / preds.len() as f64)
            .collect();
        let mu = s.train_mean.to_vec();
        for (vi, centre) in [None, Some(&mu), Some(&cand_mu)].into_iter().enumerate() {
            let c: Vec<f64> = preds
                .iter()
                .map(|p| centred_cost(p, &g, centre, false))
                .collect();
            self.alt[vi].push(spearman(truth, &c));
        }
        let c: Vec<f64> = preds
            .iter()
            .map(|p| centred_cost(p, &g, Some(&mu), true))
            .collect();
        self.alt[3].push(spearman(truth, &c));
        // Per cell of the model's grid: the mean of each cell's 1 - cos.
        let c: Vec<f64> = finals
            .chunks(per.frame_len())
            .map(|f| {
                f.chunks(per.d)
                    .zip(goal_v.chunks(per.d))
                    .map(|(a, b)| 1.0 - dot(&unit_pool(a, per.d), &unit_pool(b, per.d)))
                    .sum::<f64>()
                    / per.n as f64
            })
            .collect();
        self.alt[4].push(spearman(truth, &c));
        self.cell_fidelity.push(spearman(rendered.cell_cost(), &c));
        let final_sums: Vec<Vec<f64>> = finals
            .chunks(per.frame_len())
            .map(|f| pooled_sum(f, per.d))
            .collect();
        for (&gain, [r, f]) in GAINS.iter().zip(&mut self.gains) {
            let c: Vec<f64> = final_sums
                .iter()
                .map(|p| {
                    let scaled: Vec<f64> = p
                        .iter()
                        .zip(&last_sum)
                        .map(|(x, n)| n + gain * (x - n))
                        .collect();
                    centred_cost(&scaled, &g, None, false)
                })
                .collect();
            r.push(spearman(truth, &c));
            f.push(spearman(rendered_cost, &c));
        }
        // The pooled error (the cost's own metric) of the model's K-th
        // prediction under the recorded actions, and of copying the last frame.
        let costs_of = |plan: Vec<Action>| -> candle_core::Result<f64> {
            Ok(plan_costs_of(
                m.predictor.as_ref(),
                &ctx,
                &past,
                &goal,
                &[plan],
                GoalCost::Final,
            )?[0])
        };
        self.pooled_err.push(costs_of(recorded)?);
        let copy =
            wmnav_planner::wm::losses::planning_cost(&last.unsqueeze(0)?, &goal.unsqueeze(0)?)?;
        let copy = f64::from(copy.to_vec1::<f32>()?[0]);
        self.copy_err.push(copy);
        // Standing still: its rendered end view is the current frame.
        let idle = costs_of(vec![Action::IDLE; k])?;
        let share =
            |xs: &[f64], x: f64| xs.iter().filter(|&&c| c < x).count() as f64 / xs.len() as f64;
        self.beat_idle[0].push(share(rendered_cost, copy));
        self.beat_idle[1].push(share(&cost, idle));
        self.fidelity.push(spearman(rendered_cost, &cost));
        let mut order: Vec<usize> = (0..cands.plans.len()).collect();
        order.sort_by(|&a, &b| cands.turns[a].total_cmp(&cands.turns[b]));
        self.median_turn
            .push(cands.turns[order[order.len() / 2]].to_degrees());
        for (half, idx) in order.chunks(cands.plans.len().div_ceil(2)).enumerate() {
            let pick = |xs: &[f64]| idx.iter().map(|&i| xs[i]).collect::<Vec<f64>>();
            let (t, r, m) = (pick(truth), pick(rendered_cost), pick(&cost));
            self.by_turn[half][0].push(spearman(&t, &r));
            self.by_turn[half][1].push(spearman(&t, &m));
            self.by_turn[half][2].push(spearman(&r, &m));
        }
        self.spread_ratio
            .push(std_dev(&cost) / std_dev(rendered_cost).max(1e-12));
        self.rendered_spread.push(std_dev(rendered_cost));
        let driven = &cands.driven;
        self.by_distance[0].push(spearman(rendered_cost, driven));
        self.by_distance[1].push(spearman(&cost, driven));
        for (slot, xs) in [(2, rendered_cost), (3, &cost[..]), (4, &truth[..])] {
            self.by_distance[slot].push(driven[argmin(xs)]);
        }
        Ok(())
    }

    /// The mean cosines of [`ModelScores::pull`].
    fn add_pull(
        &mut self,
        rendered: &RenderedWindow,
        preds: &[Vec<f64>],
        g: &[f64],
        last_sum: &[f64],
        count: usize,
    ) {
        let (n, d) = (rendered.n, rendered.d);
        let views: Vec<Vec<f64>> = rendered
            .features
            .chunks(n * d)
            .map(|f| unit_pool(f, d))
            .collect();
        let (views, future) = views.split_at(count);
        let now = unit(last_sum.to_vec());
        let cosines = |xs: Vec<f64>| mean(&xs);
        self.pull[0].push(cosines(
            preds.iter().zip(views).map(|(p, r)| dot(p, r)).collect(),
        ));
        self.pull[1].push(cosines(preds.iter().map(|p| dot(p, g)).collect()));
        self.pull[2].push(cosines(views.iter().map(|r| dot(r, &future[0])).collect()));
        self.pull[3].push(dot(&now, g));
        self.pull[4].push(cosines(preds.iter().map(|p| dot(p, &now)).collect()));
        self.pull[5].push(cosines(views.iter().map(|r| dot(r, &now)).collect()));
    }

    /// Prints every figure with its bootstrap interval.
    pub fn print(&self, label: &str, members: usize, show: &Show) {
        show(&format!("  model {label}, predicted cost"), &self.rho);
        for (name, xs) in [
            "candle rollout, paper cost (check)",
            "centred on the training mean",
            "centred on the candidates' mean",
            "projection on the goal's centred direction",
            "per cell of its grid (mean of each cell's 1 - cos)",
        ]
        .iter()
        .zip(&self.alt)
        {
            show(&format!("  model, {name}"), xs);
        }
        show(
            &format!("  cost fidelity: Spearman(model cost, rendered cost), {label}"),
            &self.fidelity,
        );
        show(
            &format!(
                "  pooled error 1 - cos(pool(pred_K), pool(true_K)), recorded actions, {label}"
            ),
            &self.pooled_err,
        );
        show(
            "  the same for copying the last context frame",
            &self.copy_err,
        );
        show(
            "  the rendered cost's spread over the candidates (std)",
            &self.rendered_spread,
        );
        show(&format!("  cell-cost fidelity: Spearman(model per-cell cost, rendered 2x2-cell cost), {label}"), &self.cell_fidelity);
        show(
            &format!("  spread ratio: std(model cost) / std(rendered cost), {label}"),
            &self.spread_ratio,
        );
        for (name, xs) in [
            "cos(prediction, its own rendered end view)",
            "cos(prediction, the recorded future frame)",
            "cos(rendered end view, the recorded future frame)",
            "cos(current frame, the recorded future frame)",
            "cos(prediction, the current frame)",
            "cos(rendered end view, the current frame)",
        ]
        .iter()
        .zip(&self.pull)
        {
            show(&format!("  mean over candidates, {name}"), xs);
        }
        for (gain, [r, f]) in GAINS.iter().zip(&self.gains) {
            show(&format!("  predicted change x {gain}: ranking"), r);
            show("    cost fidelity", f);
        }
        show(
            "  the candidates' median |end heading change| (deg), split there",
            &self.median_turn,
        );
        for (half, name) in ["turning least", "turning most"].iter().enumerate() {
            let [r, m, f] = &self.by_turn[half];
            show(
                &format!("  the half of the candidates {name}: rendered ranking"),
                r,
            );
            show("    model ranking", m);
            show("    cost fidelity", f);
        }
        for (name, xs) in [
            "Spearman(rendered cost, distance driven)",
            "Spearman(model cost, distance driven)",
            "distance driven by the rendered cost's cheapest candidate (m)",
            "distance driven by the model's cheapest candidate (m)",
            "distance driven by the candidate nearest the goal pose (m)",
        ]
        .iter()
        .zip(&self.by_distance)
        {
            show(&format!("  {name}"), xs);
        }
        show(
            "  share of the candidates cheaper than standing still, rendered",
            &self.beat_idle[0],
        );
        show("    model", &self.beat_idle[1]);
        if members > 0 {
            let n = members + 1;
            show(
                &format!("  ensemble of {n} (mean predicted cost), ranking"),
                &self.ens_rho,
            );
            show(
                &format!("  ensemble of {n}, cost fidelity"),
                &self.ens_fidelity,
            );
            show(
                &format!("  ensemble of {n}, spread ratio"),
                &self.ens_spread,
            );
        }
    }
}

/// The model's final predictions `[N * D]` for each candidate of the
/// window (the context built as [`predicted_costs`] builds it) and the
/// goal frame's cached features.
pub fn final_predictions(
    s: &Scored<'_>,
    (ti, current, k): (usize, usize, usize),
    plans: &[Vec<Action>],
) -> anyhow::Result<(Vec<Vec<f32>>, Vec<f32>)> {
    let (m, per) = (s.model, s.cached);
    let (_, ctx, past, _) = predicted_costs(m, per, (ti, current, k), plans, s.still_context)?;
    let v: Vec<f32> = plans
        .iter()
        .flat_map(|p| p.iter().flat_map(|a| a.to_array().map(|x| x as f32)))
        .collect();
    let plan_t = Tensor::from_vec(v, (plans.len(), k, 4), &Device::Cpu)?;
    let pred = m.predictor.rollout_shared(&ctx, &past, &plan_t)?;
    let finals: Vec<f32> = pred.narrow(1, k - 1, 1)?.flatten_all()?.to_vec1()?;
    let goal = per
        .frame(ti, current + k)?
        .flatten_all()?
        .to_vec1::<f32>()?;
    Ok((
        finals
            .chunks(per.frame_len())
            .map(<[f32]>::to_vec)
            .collect(),
        goal,
    ))
}

/// A model's predicted cost of each candidate for the window at `current`
/// of trajectory `ti` (context, past actions and goal built as
/// `offline-eval` builds them, the goal the frame `k` steps ahead), with the
/// context and past-action tensors and the recorded plan of the `k` steps.
/// With `still` the context is the current frame alone, padded as an
/// episode's first step is (the robot stood still before).
fn predicted_costs(
    m: &WorldModel,
    per: &PooledSplit,
    (ti, current, k): (usize, usize, usize),
    cands: &[Vec<Action>],
    still: bool,
) -> anyhow::Result<(Vec<f64>, Tensor, Tensor, Vec<Action>)> {
    let c = m.config().context;
    let win = per.window_at(ti, current, c, k).expect("window fits");
    let frames: Vec<Tensor> = win
        .context
        .chunks(per.frame_len())
        .map(|f| Tensor::from_vec(f.to_vec(), (per.n, per.d), &Device::Cpu))
        .collect::<candle_core::Result<_>>()?;
    let to_actions = |xs: &[[f32; 4]]| -> Vec<Action> {
        xs.iter()
            .map(|a| Action::from_array(a.map(f64::from)))
            .collect()
    };
    let (ctx, past) = if still {
        context_tensors(&frames[c - 1..], &[], c)?
    } else {
        context_tensors(&frames, &to_actions(&win.past), c)?
    };
    let goal = per.frame(ti, current + k)?;
    let cost = plan_costs_of(
        m.predictor.as_ref(),
        &ctx,
        &past,
        &goal,
        cands,
        GoalCost::Final,
    )?;
    Ok((cost, ctx, past, to_actions(&win.plan)))
}
