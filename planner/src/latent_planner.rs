//! Planning with a trained world model (paper section 3.4): a predictor
//! loaded from a run folder for inference, and CEM over its latent rollouts
//! with the cosine cost against the goal's features. No pixels are decoded.

use std::path::{Path, PathBuf};

use candle_core::{DType, Device, Tensor};
use candle_nn::VarBuilder;
use rand_chacha::ChaCha8Rng;

use crate::cem::{Cem, CemConfig, CemConfigError, CemPlan};
use crate::cost_head::CostHead;
use crate::error_cost::ErrorCost;
use crate::se2::Action;
use crate::wm::fast_adaln::Query;
use crate::wm::losses::{planning_cost, GoalCost};
use crate::wm::trainer::TrainerState;
use crate::wm::{Predictor, PredictorConfig};

/// Why a model folder cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    /// Neither the folder nor its `checkpoint/` holds a model.
    #[error("{}: no world model here (expected trainer.json and weights.safetensors, or a run folder with checkpoint/); train one with `wmnav train`", .0.display())]
    Missing(PathBuf),
    /// `trainer.json` does not parse.
    #[error("{}: {message}", file.display())]
    Config {
        /// The file.
        file: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// The weights do not fit the configuration.
    #[error("{}: the weights do not match trainer.json: {message}", file.display())]
    Weights {
        /// The file.
        file: PathBuf,
        /// What candle said.
        message: String,
    },
    /// A bad CEM configuration.
    #[error(transparent)]
    Cem(#[from] CemConfigError),
}

/// A trained predictor for inference (weights as plain tensors: no gradient bookkeeping).
pub struct WorldModel {
    /// The predictor.
    pub predictor: Box<dyn Predictor>,
    /// What the run says about itself (recipe, preset, encoder, shape).
    pub state: TrainerState,
    /// The folder it was read from.
    pub dir: PathBuf,
}

impl WorldModel {
    /// Reads `dir/trainer.json` and `dir/weights.safetensors`, or the same
    /// under `dir/checkpoint/` (a `wmnav train` run folder), for planning
    /// on the packed rollout, or on candle alone when the environment
    /// variable `WMNAV_INFERENCE` is `candle` (to compare the two paths).
    pub fn load(dir: &Path, device: &Device) -> Result<Self, ModelError> {
        let path = match std::env::var("WMNAV_INFERENCE").as_deref() {
            Ok("candle") => InferencePath::Candle,
            _ => InferencePath::Packed,
        };
        Self::load_with(dir, device, path)
    }

    /// [`load`](Self::load) with a choice of inference path.
    pub fn load_with(dir: &Path, device: &Device, path: InferencePath) -> Result<Self, ModelError> {
        let dir = model_dir(dir).ok_or_else(|| ModelError::Missing(dir.to_path_buf()))?;
        let file = dir.join("trainer.json");
        let text = std::fs::read_to_string(&file).map_err(|e| ModelError::Config {
            file: file.clone(),
            message: e.to_string(),
        })?;
        let state: TrainerState = serde_json::from_str(&text).map_err(|e| ModelError::Config {
            file: file.clone(),
            message: format!("not a wmnav trainer state: {e}"),
        })?;
        let wfile = dir.join("weights.safetensors");
        let werr = |e: candle_core::Error| ModelError::Weights {
            file: wfile.clone(),
            message: e.to_string(),
        };
        let tensors = candle_core::safetensors::load(&wfile, device).map_err(werr)?;
        let vb = VarBuilder::from_tensors(tensors, DType::F32, device);
        let predictor = build_for_inference(state.config, vb, path).map_err(werr)?;
        Ok(WorldModel {
            predictor,
            state,
            dir,
        })
    }

    /// The predictor's shape.
    pub fn config(&self) -> &PredictorConfig {
        &self.state.config
    }
}

/// Where a model's `trainer.json` lives: `dir` itself or, for a `wmnav
/// train` run folder, `dir/checkpoint`; None when neither holds one.
pub fn model_dir(dir: &Path) -> Option<PathBuf> {
    [dir.to_path_buf(), dir.join("checkpoint")]
        .into_iter()
        .find(|d| d.join("trainer.json").exists())
}

/// A model's short name: its folder's name (None for paths like `..`).
pub fn model_name(dir: &Path) -> Option<String> {
    dir.file_name().map(|n| n.to_string_lossy().into_owned())
}

pub use crate::wm::build::{build, build_for_inference, InferencePath};

/// Action sequences as a tensor `[B, H, 4]`.
pub fn actions_tensor(plans: &[Vec<Action>], device: &Device) -> candle_core::Result<Tensor> {
    let h = plans.first().map_or(0, Vec::len);
    let v: Vec<f32> = plans
        .iter()
        .flat_map(|p| p.iter().flat_map(|a| a.to_array().map(|x| x as f32)))
        .collect();
    Tensor::from_vec(v, (plans.len(), h, 4), device)
}

/// The planning cost of each plan: `1 - cos(pool(final prediction), pool(goal))`
/// for `plans` rolled out from one context (`context [1, C, N, D]`,
/// `past [1, C - 1, 4]`) against `goal [N, D]`; all plans in one batch.
pub fn plan_costs(
    model: &dyn Predictor,
    context: &Tensor,
    past: &Tensor,
    goal: &Tensor,
    plans: &[Vec<Action>],
) -> candle_core::Result<Vec<f64>> {
    plan_costs_of(model, context, past, goal, plans, GoalCost::Final)
}

/// [`plan_costs`] with the given [`GoalCost`].
pub fn plan_costs_of(
    model: &dyn Predictor,
    context: &Tensor,
    past: &Tensor,
    goal: &Tensor,
    plans: &[Vec<Action>],
    cost: GoalCost,
) -> candle_core::Result<Vec<f64>> {
    plan_costs_with(model, (context, past, goal), plans, cost, (None, 1.0, None))
}

/// [`plan_costs_of`] read through a cost head (None: the pooled cosine)
/// with each prediction's change from the last context frame stretched by
/// `change_scale` before it is scored, and the model's own error priced on
/// top ([`PlanRequest::head`], [`PlanRequest::change_scale`],
/// [`PlanRequest::error`]).
pub fn plan_costs_with(
    model: &dyn Predictor,
    (context, past, goal): (&Tensor, &Tensor, &Tensor),
    plans: &[Vec<Action>],
    cost: GoalCost,
    (head, change_scale, error): (Option<&CostHead>, f64, Option<&ErrorCost>),
) -> candle_core::Result<Vec<f64>> {
    PlanRequest {
        context,
        past,
        goal,
        plans,
        cost,
        head,
        change_scale,
        error,
    }
    .costs(model)
}

/// One episode's candidates to score: its context (`[1, C, N, D]`), past
/// actions (`[1, C - 1, 4]`), goal (`[N, D]`) and plans (one horizon).
#[derive(Clone, Copy)]
pub struct PlanRequest<'a> {
    /// Context features.
    pub context: &'a Tensor,
    /// Actions between the context frames.
    pub past: &'a Tensor,
    /// Goal features.
    pub goal: &'a Tensor,
    /// Candidate plans.
    pub plans: &'a [Vec<Action>],
    /// Which predictions the cost reads.
    pub cost: GoalCost,
    /// A learned metric the cost reads instead of the pooled cosine
    /// ([`CostHead`]; None: the paper's).
    pub head: Option<&'a CostHead>,
    /// Each prediction `x` is scored as `z + s (x - z)`, `z` the last
    /// context frame: a predictor trained on the squared error predicts
    /// the mean of the changes it cannot tell apart, shorter than any one
    /// of them, and `s` > 1 stretches its change back before the cost
    /// compares it with a real goal frame. 1 (the paper's): as predicted.
    pub change_scale: f64,
    /// The model's own error priced on top of each candidate's cost
    /// ([`ErrorCost`]; None: the paper's cost alone).
    pub error: Option<&'a ErrorCost>,
}

impl PlanRequest<'_> {
    /// This request's costs alone ([`plan_costs_batch`] of one).
    pub fn costs(&self, model: &dyn Predictor) -> candle_core::Result<Vec<f64>> {
        Ok(plan_costs_batch(model, std::slice::from_ref(self))?.remove(0))
    }
}

/// [`plan_costs`] of several episodes at once: with the packed rollout all
/// their candidates go through one batched rollout (each with its own
/// shared context and goal); otherwise one candle rollout per request.
/// A request's costs do not depend on what it is batched with.
pub fn plan_costs_batch(
    model: &dyn Predictor,
    requests: &[PlanRequest<'_>],
) -> candle_core::Result<Vec<Vec<f64>>> {
    let mut costs = predicted_costs_batch(model, requests)?;
    for (r, c) in requests.iter().zip(&mut costs) {
        if let Some(e) = r.error.filter(|e| !e.is_empty()) {
            for (c, p) in c.iter_mut().zip(r.plans) {
                *c += e.price(p, r.cost);
            }
        }
    }
    Ok(costs)
}

/// [`plan_costs_batch`] without the [`PlanRequest::error`] term: the goal
/// cost of the predicted features alone.
fn predicted_costs_batch(
    model: &dyn Predictor,
    requests: &[PlanRequest<'_>],
) -> candle_core::Result<Vec<Vec<f64>>> {
    if requests.is_empty() {
        return Ok(Vec::new());
    }
    // A longer context than the model reads (a caller that builds one
    // context for several models) is cut to the model's last C frames.
    let c = model.context();
    let own: Vec<(Tensor, Tensor)> = requests
        .iter()
        .map(|r| -> candle_core::Result<_> {
            let have = r.context.dim(1)?;
            if have > c {
                Ok((
                    r.context.narrow(1, have - c, c)?,
                    r.past.narrow(1, have - c, c - 1)?,
                ))
            } else {
                Ok((r.context.clone(), r.past.clone()))
            }
        })
        .collect::<candle_core::Result<_>>()?;
    let requests: Vec<PlanRequest<'_>> = requests
        .iter()
        .zip(&own)
        .map(|(r, (context, past))| PlanRequest {
            context,
            past,
            ..*r
        })
        .collect();
    let requests = requests.as_slice();
    if let Some(fast) = model.packed() {
        let flat = |t: &Tensor| t.flatten_all()?.to_vec1::<f32>();
        type Flat = (Vec<f32>, Vec<f32>, Vec<f32>, Vec<f32>);
        let data: Vec<Flat> = requests
            .iter()
            .map(|r| -> candle_core::Result<_> {
                let plan: Vec<f32> = r
                    .plans
                    .iter()
                    .flat_map(|p| p.iter().flat_map(|a| a.to_array().map(|x| x as f32)))
                    .collect();
                Ok((flat(r.context)?, flat(r.past)?, plan, flat(r.goal)?))
            })
            .collect::<candle_core::Result<_>>()?;
        let queries: Vec<Query<'_>> = data
            .iter()
            .zip(requests)
            .map(|(d, r)| Query {
                context: &d.0,
                past: &d.1,
                plans: &d.2,
                horizon: r.plans.first().map_or(1, Vec::len),
            })
            .collect();
        let goals: Vec<&[f32]> = data.iter().map(|d| d.3.as_slice()).collect();
        let kinds: Vec<GoalCost> = requests.iter().map(|r| r.cost).collect();
        let heads: Vec<Option<&CostHead>> = requests.iter().map(|r| r.head).collect();
        let scales: Vec<f32> = requests.iter().map(|r| r.change_scale as f32).collect();
        return Ok(fast.costs_with(&queries, &goals, &kinds, &heads, &scales));
    }
    requests
        .iter()
        .map(|r| {
            let plan = actions_tensor(r.plans, r.context.device())?;
            let h = plan.dim(1)?;
            let pred = model.rollout_shared(r.context, r.past, &plan)?;
            let goal_head = match r.head {
                Some(h) => Some(h.embed(&r.goal.flatten_all()?.to_vec1::<f32>()?)),
                None => None,
            };
            let c = r.context.dim(1)?;
            let z = r.context.narrow(1, c - 1, 1)?.squeeze(1)?;
            let cost_at = |k: usize| -> candle_core::Result<Vec<f64>> {
                let mut x = pred.narrow(1, k, 1)?.squeeze(1)?;
                if r.change_scale != 1.0 {
                    let z = z.broadcast_as(x.dims())?;
                    x = (&z + ((&x - &z)? * r.change_scale)?)?;
                }
                if let (Some(h), Some(g)) = (r.head, &goal_head) {
                    let v = x.flatten_all()?.to_vec1::<f32>()?;
                    return Ok(v.chunks(h.input_width()).map(|f| h.cost(f, g)).collect());
                }
                let goal = r.goal.unsqueeze(0)?.broadcast_as(x.dims())?;
                Ok(planning_cost(&x, &goal)?
                    .to_vec1::<f32>()?
                    .into_iter()
                    .map(f64::from)
                    .collect())
            };
            match r.cost {
                GoalCost::Final => cost_at(h - 1),
                GoalCost::Mean => {
                    let mut sum = vec![0f64; plan.dim(0)?];
                    for k in 0..h {
                        for (s, c) in sum.iter_mut().zip(cost_at(k)?) {
                            *s += c;
                        }
                    }
                    Ok(sum.into_iter().map(|s| s / h as f64).collect())
                }
            }
        })
        .collect()
}

/// CEM over a world model's rollouts.
pub struct LatentPlanner {
    cem: Cem,
    cost: GoalCost,
    head: Option<std::sync::Arc<CostHead>>,
    change_scale: f64,
    error: ErrorCost,
}

impl LatentPlanner {
    /// A planner with these CEM settings.
    pub fn new(config: CemConfig) -> Result<Self, CemConfigError> {
        Ok(LatentPlanner {
            cem: Cem::new(config)?,
            cost: GoalCost::Final,
            head: None,
            change_scale: 1.0,
            error: ErrorCost::default(),
        })
    }

    /// The same planner pricing the model's own error on top of each
    /// candidate's cost ([`ErrorCost`]; empty: the paper's cost alone).
    pub fn with_error_cost(mut self, error: ErrorCost) -> Self {
        self.error = error;
        self
    }

    /// The same planner scoring each prediction's change stretched by
    /// `scale` ([`PlanRequest::change_scale`]; 1: the paper's cost).
    pub fn with_change_scale(mut self, scale: f64) -> Self {
        self.change_scale = scale;
        self
    }

    /// The same planner scoring with a learned metric ([`CostHead`]) instead of the pooled cosine.
    pub fn with_cost_head(mut self, head: Option<std::sync::Arc<CostHead>>) -> Self {
        self.head = head;
        self
    }

    /// The same planner with another goal cost (default: the paper's final-prediction cost).
    pub fn with_goal_cost(mut self, cost: GoalCost) -> Self {
        self.cost = cost;
        self
    }

    /// Which predictions its cost reads.
    pub fn goal_cost(&self) -> GoalCost {
        self.cost
    }

    /// The CEM settings.
    pub fn config(&self) -> &CemConfig {
        self.cem.config()
    }

    /// Forgets the warm start (a new episode).
    pub fn reset(&mut self) {
        self.cem.reset();
    }

    /// The robot carries out `steps` more actions of the last plan before
    /// the next search ([`Cem::skip`]).
    pub fn skip(&mut self, steps: usize) {
        self.cem.skip(steps);
    }

    /// A plan from the context (`context [1, C, N, D]`, `past [1, C - 1, 4]`) to `goal [N, D]`.
    pub fn plan(
        &mut self,
        model: &dyn Predictor,
        rng: &mut ChaCha8Rng,
        context: &Tensor,
        past: &Tensor,
        goal: &Tensor,
    ) -> candle_core::Result<CemPlan> {
        let (cost, head, change_scale) = (self.cost, self.head.as_deref(), self.change_scale);
        let error = Some(&self.error);
        self.cem.plan(rng, |plans| {
            PlanRequest {
                context,
                past,
                goal,
                plans,
                cost,
                head,
                change_scale,
                error,
            }
            .costs(model)
        })
    }
}

/// One episode of a lockstep plan: its planner, its random stream and what it plans from.
pub struct PlanJob<'a> {
    /// The episode's planner (its warm start).
    pub planner: &'a mut LatentPlanner,
    /// The episode's random stream.
    pub rng: &'a mut ChaCha8Rng,
    /// Context features `[1, C, N, D]`.
    pub context: &'a Tensor,
    /// Actions between the context frames `[1, C - 1, 4]`.
    pub past: &'a Tensor,
    /// Goal features `[N, D]`.
    pub goal: &'a Tensor,
}

/// Plans for several episodes in lockstep: every CEM iteration scores all
/// their candidates in one [`plan_costs_batch`]. Each episode's plan is the
/// one [`LatentPlanner::plan`] gives it alone (same draws, same costs).
/// The planners must share one horizon.
pub fn plan_lockstep(
    model: &dyn Predictor,
    jobs: &mut [PlanJob<'_>],
) -> candle_core::Result<Vec<CemPlan>> {
    let mut searches: Vec<_> = jobs.iter().map(|j| j.planner.cem.begin()).collect();
    while !searches.iter().all(|s| s.done()) {
        let candidates: Vec<Vec<Vec<Action>>> = searches
            .iter_mut()
            .zip(jobs.iter_mut())
            .map(|(s, j)| {
                if s.done() {
                    Vec::new()
                } else {
                    s.candidates(j.rng)
                }
            })
            .collect();
        let active: Vec<usize> = (0..jobs.len()).filter(|&i| !searches[i].done()).collect();
        let requests: Vec<PlanRequest<'_>> = active
            .iter()
            .map(|&i| PlanRequest {
                context: jobs[i].context,
                past: jobs[i].past,
                goal: jobs[i].goal,
                plans: &candidates[i],
                cost: jobs[i].planner.cost,
                head: jobs[i].planner.head.as_deref(),
                change_scale: jobs[i].planner.change_scale,
                error: Some(&jobs[i].planner.error),
            })
            .collect();
        let costs = plan_costs_batch(model, &requests)?;
        for (&i, c) in active.iter().zip(costs) {
            searches[i].update(&c);
        }
    }
    Ok(searches
        .into_iter()
        .zip(jobs.iter_mut())
        .map(|(s, j)| j.planner.cem.finish(s))
        .collect())
}
