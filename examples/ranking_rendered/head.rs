//! A learned linear cost metric (`examples/cost_head.rs`) scored on the
//! same candidates: `1 - cos(W x, W goal)` with `x` the four cells of a 2 x 2
//! grid concatenated, on the rendered end views (perfect dynamics) and on a
//! model's predictions (`WMNAV_HEAD=FILE`).

use wmnav_learn::model_inputs::pool_grid;
use wmnav_planner::cost_head::CostHead;
use wmnav_planner::metrics::spearman;

use crate::model::{final_predictions, Scored};
use crate::rendered::{Candidates, RenderedWindow};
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
        if let Some(s) = scored {
            let (preds, goal) = final_predictions(s, window, &cands.plans)?;
            let m = costs(head, &preds, &goal);
            self.model.push(spearman(&cands.truth, &m));
            self.fidelity.push(spearman(&r, &m));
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
    }
}
