//! A learned linear cost metric (`examples/cost_head.rs`) scored on the
//! same candidates: `1 - cos(W x, W goal)` with `x` the four cells of a 2 x 2
//! grid concatenated, on the rendered end views (perfect dynamics) and on a
//! model's predictions (`WMNAV_HEAD=FILE`).

use wmnav_learn::model_inputs::pool_grid;
use wmnav_planner::cost_head::CostHead;
use wmnav_planner::metrics::spearman;

use crate::model::{final_predictions, Scored};
use crate::rendered::{Candidates, RenderedWindow};
use crate::vectors::argmin;
use crate::Show;

/// The head's cost of each candidate's cells against the goal's.
fn costs(head: &CostHead, cands: &[Vec<f32>], goal: &[f32]) -> Vec<f64> {
    let g = head.embed(goal);
    cands.iter().map(|c| head.cost(c, &g)).collect()
}

/// Per window: the head's ranking on rendered views and on the model's
/// predictions, and the model head cost's fidelity to the rendered head cost.
#[derive(Default)]
pub struct HeadScores {
    rendered: Vec<f64>,
    model: Vec<f64>,
    fidelity: Vec<f64>,
    /// The true end-pose distance (m + 0.5 m/rad) of the cheapest candidate
    /// under: [rendered pooled, rendered head, model pooled, model head,
    /// the nearest candidate, the median candidate].
    cheapest: [Vec<f64>; 6],
}

impl HeadScores {
    pub fn add(
        &mut self,
        head: &CostHead,
        scored: Option<&Scored<'_>>,
        window: (usize, usize, usize),
        cands: &Candidates,
        rendered: &RenderedWindow,
    ) -> anyhow::Result<()> {
        let (n, d) = (rendered.n, rendered.d);
        let cells: Vec<Vec<f32>> = rendered
            .features
            .chunks(n * d)
            .map(|f| pool_grid(f, rendered.grid, d, (2, 2)))
            .collect();
        let (goal, ends) = cells.split_last().expect("goal frame");
        let r = costs(head, ends, goal);
        self.rendered.push(spearman(&cands.truth, &r));
        let truth_of = |c: &[f64]| cands.truth[argmin(c)];
        self.cheapest[0].push(truth_of(rendered.pooled_cost()));
        self.cheapest[1].push(truth_of(&r));
        let mut sorted = cands.truth.clone();
        sorted.sort_by(f64::total_cmp);
        self.cheapest[4].push(sorted[0]);
        self.cheapest[5].push(sorted[sorted.len() / 2]);
        if let Some(s) = scored {
            let (preds, goal) = final_predictions(s, window, &cands.plans)?;
            let m = costs(head, &preds, &goal);
            self.model.push(spearman(&cands.truth, &m));
            self.fidelity.push(spearman(&r, &m));
            let pooled = costs(&CostHead::mean_pool(4, s.cached.d), &preds, &goal);
            self.cheapest[2].push(truth_of(&pooled));
            self.cheapest[3].push(truth_of(&m));
        }
        Ok(())
    }

    pub fn print(&self, show: &Show) {
        show(
            "  learned head (WMNAV_HEAD), rendered end views: ranking",
            &self.rendered,
        );
        if !self.model.is_empty() {
            show("  learned head, model predictions: ranking", &self.model);
            show(
                "  learned head, cost fidelity (model vs rendered)",
                &self.fidelity,
            );
        }
        let labels = [
            "rendered, pooled (paper)",
            "rendered, learned head",
            "model, pooled (paper)",
            "model, learned head",
            "the nearest candidate (best possible)",
            "the median candidate",
        ];
        for (label, v) in labels.iter().zip(&self.cheapest) {
            if !v.is_empty() {
                show(
                    &format!(
                        "  end-pose distance (m + 0.5 m/rad) of the cheapest candidate, {label}"
                    ),
                    v,
                );
            }
        }
    }
}
