//! Training losses (paper eq. 1-6, appendix B.6): the prediction loss, the
//! rollout loss, the MCR pairwise margin ranking, the cosine planning cost
//! and the action-contrastive InfoNCE. All differentiable.

use candle_core::{Result, Tensor, D};

use super::Predictor;

/// MCR's minimum margin (paper: 0.02) and gap scale (0.5).
pub const MCR_MIN_MARGIN: f64 = 0.02;
/// See [`MCR_MIN_MARGIN`].
pub const MCR_GAP_SCALE: f64 = 0.5;
/// Weight of the cosine term of the prediction loss (paper: 0.5).
pub const LAMBDA_COS: f64 = 0.5;

/// Cosine similarity along the last dimension.
pub fn cosine(a: &Tensor, b: &Tensor) -> Result<Tensor> {
    let dot = (a * b)?.sum(D::Minus1)?;
    let na = a.sqr()?.sum(D::Minus1)?.sqrt()?;
    let nb = b.sqr()?.sum(D::Minus1)?.sqrt()?;
    dot.div(&((na * nb)? + 1e-8)?)
}

/// Eq. 1, `||z^ - z||^2 + 0.5 (1 - cos(z^, z))`, with the squared error
/// averaged over patches and channels (MSE) and the cosine taken per patch
/// and averaged, so both terms are O(1) whatever the grid. Inputs `[..., N, D]`.
pub fn pred_loss(pred: &Tensor, target: &Tensor) -> Result<Tensor> {
    let mse = (pred - target)?.sqr()?.mean_all()?;
    let cos = cosine(pred, target)?.mean_all()?;
    mse + ((1.0 - cos)? * LAMBDA_COS)?
}

/// Eq. 3-4: unrolls `model` for K steps from the C-frame ground-truth seed
/// `context [B, C, N, D]` under `past [B, C - 1, 4]` and `plan [B, K, 4]`,
/// each step on its own previous outputs, against `targets [B, K, N, D]`.
pub fn rollout_loss(
    model: &dyn Predictor,
    context: &Tensor,
    past: &Tensor,
    plan: &Tensor,
    targets: &Tensor,
) -> Result<Tensor> {
    steps_loss(&model.rollout(context, past, plan)?, targets)
}

/// The prediction loss of each of K rolled-out steps `[B, K, N, D]` against
/// `targets`, averaged over steps (eq. 4).
pub fn steps_loss(pred: &Tensor, targets: &Tensor) -> Result<Tensor> {
    let k = pred.dim(1)?;
    let mut total = pred_loss(&pred.narrow(1, 0, 1)?, &targets.narrow(1, 0, 1)?)?;
    for i in 1..k {
        total = (total + pred_loss(&pred.narrow(1, i, 1)?, &targets.narrow(1, i, 1)?)?)?;
    }
    total / k as f64
}

/// The planning cost's own error of rolled-out predictions `[B, K, N, D]`
/// against `targets`: `1 - cos(pool(pred_k), pool(target_k))` averaged over
/// the batch and the K steps. The token losses of eq. 1 weigh every
/// channel of every cell alike; the goal cost reads only the pooled
/// direction, which this term weighs (a choice the paper leaves open,
/// measured in docs/training.md "Pooled-direction loss").
pub fn pooled_direction_loss(pred: &Tensor, targets: &Tensor) -> Result<Tensor> {
    let c = (pool(pred)? * pool(targets)?)?.sum(D::Minus1)?;
    1.0 - c.mean_all()?
}

/// `pool`: the l2-normalised mean over patches, `[..., N, D] -> [..., D]`.
pub fn pool(x: &Tensor) -> Result<Tensor> {
    let m = x.mean(D::Minus2)?;
    let n = m.sqr()?.sum_keepdim(D::Minus1)?.sqrt()?;
    m.broadcast_div(&(n + 1e-8)?)
}

/// Which predictions of a plan's rollout the planning cost reads.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum GoalCost {
    /// The final prediction only: `1 - cos(pool(x_H), pool(goal))` (paper
    /// section 3.4, eq. 7).
    #[default]
    Final,
    /// The mean of that cost over the H predictions: plans that reach the
    /// goal early and stay are cheaper, and the early predictions (the most
    /// accurate) weigh in. Not the paper's; a choice measured in
    /// docs/table1.md.
    Mean,
}

impl GoalCost {
    /// The name used in settings files.
    pub fn as_str(self) -> &'static str {
        match self {
            GoalCost::Final => "final",
            GoalCost::Mean => "mean",
        }
    }
}

/// The planning cost `1 - cos(pool(pred), pool(goal))` (paper section 3.4).
pub fn planning_cost(pred: &Tensor, goal: &Tensor) -> Result<Tensor> {
    let c = (pool(pred)? * pool(goal)?)?.sum(D::Minus1)?;
    1.0 - c
}

/// Eq. 5: mean over ordered pairs (d_i > d_j) of `max(0, m_ij + c_j - c_i)`
/// with `m_ij = max(0.02, 0.5 |d_i - d_j|)`. `costs` is `[B, M]` (a tensor,
/// differentiable); `dists[b][m]` the trajectory distances. Zero when no pair is ordered.
pub fn mcr_loss(costs: &Tensor, dists: &[Vec<f64>]) -> Result<Tensor> {
    let mut terms = Vec::new();
    for (b, d) in dists.iter().enumerate() {
        let cb = costs.get(b)?;
        for i in 0..d.len() {
            for j in 0..d.len() {
                if d[i] > d[j] {
                    let margin = MCR_MIN_MARGIN.max(MCR_GAP_SCALE * (d[i] - d[j]));
                    let t = ((cb.get(j)? - cb.get(i)?)? + margin)?.relu()?;
                    terms.push(t);
                }
            }
        }
    }
    if terms.is_empty() {
        return Tensor::zeros((), costs.dtype(), costs.device());
    }
    let n = terms.len() as f64;
    Tensor::stack(&terms, 0)?.sum_all()? / n
}

/// The ACT negatives (appendix B.6): the pooled final prediction `[B, n, D]`
/// of every window under the plans of the windows `1..=n` places further
/// along the batch (cyclic shifts: each scene under a foreign plan; `n < B`,
/// a larger `n` is an error). All
/// shifts go through one rollout of `n x B` elements, element-wise the same
/// rollouts as one per shift with larger and fewer matrix products.
pub fn shifted_negatives(
    model: &dyn Predictor,
    (context, past, plan): (&Tensor, &Tensor, &Tensor),
    n: usize,
) -> Result<Tensor> {
    let bsz = plan.dim(0)?;
    let k = plan.dim(1)?;
    let mut shifted = Vec::with_capacity(n);
    for s in 1..=n {
        shifted.push(Tensor::cat(
            &[plan.narrow(0, s, bsz - s)?, plan.narrow(0, 0, s)?],
            0,
        )?);
    }
    let repeat = |t: &Tensor| Tensor::cat(&vec![t; n], 0);
    let pred = model.rollout(
        &repeat(context)?,
        &repeat(past)?,
        &Tensor::cat(&shifted, 0)?,
    )?;
    let last = pool(&pred.narrow(1, k - 1, 1)?.squeeze(1)?)?;
    let d = last.dim(1)?;
    last.reshape((n, bsz, d))?.transpose(0, 1)?.contiguous()
}

/// The order-sensitive ACT negatives (appendix B.6's "temporal permutation
/// negatives"; appendix C and section 4.5 on why they degrade planning): the pooled final prediction `[B, n, D]` of every window
/// under `n` reorderings of its own plan, the same actions in another
/// order. `orders[j][e]` is negative `j`'s order of element `e`'s `K`
/// steps (from [`temporal_orders`]). Like [`shifted_negatives`], all
/// negatives go through one rollout of `n x B` elements.
pub fn permuted_negatives(
    model: &dyn Predictor,
    (context, past, plan): (&Tensor, &Tensor, &Tensor),
    orders: &[Vec<Vec<usize>>],
) -> Result<Tensor> {
    let (bsz, k, a) = plan.dims3()?;
    let n = orders.len();
    let mut index = Vec::with_capacity(n * bsz * k);
    for order in orders {
        if order.len() != bsz || order.iter().any(|o| o.len() != k) {
            candle_core::bail!("permuted_negatives: an order per element of {k} steps");
        }
        for (e, o) in order.iter().enumerate() {
            index.extend(o.iter().map(|&t| (e * k + t) as u32));
        }
    }
    let index = Tensor::from_vec(index, n * bsz * k, plan.device())?;
    let permuted = plan
        .reshape((bsz * k, a))?
        .index_select(&index, 0)?
        .reshape((n * bsz, k, a))?;
    plan_negatives(model, (context, past), &permuted)
}

/// `count` plans of `k` steps drawn from `prior`, as a `[count, K, 4]`
/// action tensor (the negatives of ACT with CEM-prior negatives,
/// `ActNegatives::Prior`, laid out for [`plan_negatives`]).
pub fn prior_plans(
    prior: &crate::unicycle_prior::UnicyclePrior,
    rng: &mut rand_chacha::ChaCha8Rng,
    count: usize,
    k: usize,
    device: &candle_core::Device,
) -> Result<Tensor> {
    let rows: Vec<f32> = (0..count)
        .flat_map(|_| prior.sample(rng, k))
        .flat_map(|a| a.to_array().map(|v| v as f32))
        .collect();
    Tensor::from_vec(rows, (count, k, 4), device)
}

/// The pooled final prediction `[B, n, D]` of every window under `n` other
/// plans, `plans [n x B, K, A]` (plan `j` of element `e` at row `j B + e`),
/// through one rollout of `n x B` elements: the negatives of
/// [`permuted_negatives`] and of ACT with CEM-prior negatives
/// (`ActNegatives::Prior`).
pub fn plan_negatives(
    model: &dyn Predictor,
    (context, past): (&Tensor, &Tensor),
    plans: &Tensor,
) -> Result<Tensor> {
    let bsz = context.dim(0)?;
    let (rows, k, _) = plans.dims3()?;
    if bsz == 0 || rows % bsz != 0 {
        candle_core::bail!("plan_negatives: {rows} plans for {bsz} windows");
    }
    let n = rows / bsz;
    let repeat = |t: &Tensor| Tensor::cat(&vec![t; n], 0);
    let pred = model.rollout(&repeat(context)?, &repeat(past)?, plans)?;
    let last = pool(&pred.narrow(1, k - 1, 1)?.squeeze(1)?)?;
    let d = last.dim(1)?;
    last.reshape((n, bsz, d))?.transpose(0, 1)?.contiguous()
}

/// `n` uniformly drawn reorderings of `k >= 2` steps for each of `bsz`
/// elements, none of them the identity (a negative in the recorded order
/// would be the positive). `[n][bsz][k]`.
pub fn temporal_orders(
    bsz: usize,
    k: usize,
    n: usize,
    rng: &mut impl rand::Rng,
) -> Vec<Vec<Vec<usize>>> {
    assert!(k >= 2, "a plan of {k} step(s) has no other order");
    (0..n)
        .map(|_| {
            (0..bsz)
                .map(|_| loop {
                    // Fisher-Yates.
                    let mut o: Vec<usize> = (0..k).collect();
                    for i in (1..k).rev() {
                        o.swap(i, rand::RngExt::random_range(rng, 0..=i));
                    }
                    if o.iter().enumerate().any(|(i, &t)| i != t) {
                        break o;
                    }
                })
                .collect()
        })
        .collect()
}

/// Eq. 7 (appendix B.6): InfoNCE with temperature `tau` over pooled,
/// l2-normalised vectors: `goal [B, D]`, `positive [B, D]`, `negatives [B, M, D]`.
pub fn info_nce(goal: &Tensor, positive: &Tensor, negatives: &Tensor, tau: f64) -> Result<Tensor> {
    let pos = ((goal * positive)?.sum_keepdim(D::Minus1)? / tau)?; // [B, 1]
    let neg = (negatives
        .broadcast_mul(&goal.unsqueeze(1)?)?
        .sum(D::Minus1)?
        / tau)?; // [B, M]
    let logits = Tensor::cat(&[&pos, &neg], 1)?;
    let lse = candle_nn::ops::log_softmax(&logits, D::Minus1)?;
    lse.narrow(1, 0, 1)?.mean_all()?.neg()
}
