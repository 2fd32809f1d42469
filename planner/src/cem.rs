//! The Cross-Entropy Method over unicycle action sequences (paper section
//! 3.4, appendix B.5).
//!
//! The search distribution is a Gaussian over the per-step linear and angular
//! speeds `(v_t, omega_t)`, t < H. Each iteration draws `samples` sequences
//! as mean + std x AR(1) noise (the unicycle prior's correlation `rho`),
//! clamps them to the speed limits, converts them to 4-D SE(2) actions,
//! scores all of them in one call of the cost, and refits mean and std to
//! the `elites` cheapest. The first iteration's mean and std are the prior's
//! (or, with warm start, the previous plan shifted by one step). The plan
//! returned is the cheapest sequence of the final iteration (section 3.4:
//! "the best action from the final iteration is executed"), or with
//! `execute = mean` the final iteration's elite mean, which averages a noisy
//! learned cost's errors instead of picking the candidate it favours most.

use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::se2::Action;
use crate::unicycle_prior::UnicyclePrior;

/// CEM settings; the defaults are the paper's (appendix B.5).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CemConfig {
    /// Planning horizon H in steps (paper: 6).
    pub horizon: usize,
    /// Candidate sequences per iteration (paper: 128).
    pub samples: usize,
    /// Elites the Gaussian is refit to (paper: 4).
    pub elites: usize,
    /// Iterations (paper: 6).
    pub iterations: usize,
    /// Start from the previous plan shifted by one step (the receding horizon).
    pub warm_start: bool,
    /// Lower bound on the refit standard deviations (m/s and rad/s), so the
    /// search never collapses onto one sequence.
    pub min_std: f64,
    /// The sampling prior: initial mean and std, AR(1) rho, speed limits, step time.
    pub prior: UnicyclePrior,
    /// Which sequence the plan returns (paper: the best of the final iteration).
    pub execute: Execute,
    /// Keep driving straight ahead (the prior's mean motion, `(v_mean, 0)`
    /// at every step) unless the search's cheapest candidate beats it by
    /// more than this many first-iteration cost spreads ([`CemPlan::first_spread`]).
    /// Ours, 0 = off (the paper has no default plan; section 3.4): a learned
    /// cost that cannot tell a moderate turn from straight ahead within its
    /// own error then keeps the default instead of the turn its error
    /// favours, while a turn it prefers clearly is still taken. With a
    /// margin > 0 the straight plan is scored beside the final iteration's
    /// candidates (one more cost evaluation); it is never an elite, so the
    /// search and its warm start are the same as without it.
    pub straight_margin: f64,
    /// Multiplies the angular speeds of the plan a finished search returns
    /// (the executed sequence and the offline plan), in [0, 1]. Ours, 1 =
    /// off (the paper executes the search's plan as it is; section 3.4).
    /// A learned cost's turns are a noisy estimate of the turn the goal
    /// needs (docs/table1.md "Shrinking the planned turns"): where the plan's
    /// heading agrees with the recorded one at a correlation r well below
    /// 1, scaling its turns toward straight ahead lowers the expected
    /// heading error, as shrinking a noisy estimate toward its prior mean
    /// does. The search, its candidates and its warm start are unchanged.
    pub turn_scale: f64,
}

/// Which sequence of a finished search is the plan.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Execute {
    /// The cheapest candidate of the final iteration (paper section 3.4).
    #[default]
    Best,
    /// The mean of the final iteration's elites: under a noisy cost the
    /// cheapest candidate is mostly the one the cost's error favours most,
    /// and the elites' mean averages those errors out.
    Mean,
}

impl Default for CemConfig {
    fn default() -> Self {
        CemConfig {
            horizon: 6,
            samples: 128,
            elites: 4,
            iterations: 6,
            warm_start: true,
            min_std: 0.02,
            prior: UnicyclePrior::default(),
            execute: Execute::Best,
            straight_margin: 0.0,
            turn_scale: 1.0,
        }
    }
}

/// Why a CEM configuration cannot run.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum CemConfigError {
    /// A count is zero or elites exceed samples.
    #[error("CEM needs horizon, samples, elites and iterations >= 1 and elites <= samples (got horizon {horizon}, samples {samples}, elites {elites}, iterations {iterations})")]
    Counts {
        /// Horizon.
        horizon: usize,
        /// Samples.
        samples: usize,
        /// Elites.
        elites: usize,
        /// Iterations.
        iterations: usize,
    },
    /// A setting out of its range.
    #[error("CEM setting {field} = {} is out of range: use a finite value in {range}", crate::unicycle_prior::show_number(*.value))]
    Range {
        /// The setting.
        field: String,
        /// Its value.
        value: f64,
        /// What is allowed.
        range: String,
    },
}

impl CemConfig {
    /// Largest horizon, samples and iterations accepted (far above any
    /// useful budget; they bound the memory of one plan).
    pub const MAX_HORIZON: usize = 1_000;
    /// See [`MAX_HORIZON`](Self::MAX_HORIZON).
    pub const MAX_SAMPLES: usize = 100_000;
    /// See [`MAX_HORIZON`](Self::MAX_HORIZON).
    pub const MAX_ITERATIONS: usize = 1_000;

    /// Checks the counts (at least 1, at most the `MAX_*` constants, elites
    /// <= samples) and that `min_std` and the prior are finite and in range.
    pub fn validate(&self) -> Result<(), CemConfigError> {
        let range = |(field, value, range): crate::unicycle_prior::RangeProblem, prefix: &str| {
            CemConfigError::Range {
                field: format!("{prefix}{field}"),
                value,
                range: range.to_string(),
            }
        };
        for (field, v, max) in [
            ("horizon", self.horizon, Self::MAX_HORIZON),
            ("samples", self.samples, Self::MAX_SAMPLES),
            ("iterations", self.iterations, Self::MAX_ITERATIONS),
        ] {
            if v > max {
                return Err(CemConfigError::Range {
                    field: field.into(),
                    value: v as f64,
                    range: format!("[1, {max}]"),
                });
            }
        }
        crate::unicycle_prior::check_ranges(&[
            (
                "min_std",
                self.min_std,
                (0.0..=10.0).contains(&self.min_std),
                "[0, 10]",
            ),
            (
                "straight_margin",
                self.straight_margin,
                (0.0..=100.0).contains(&self.straight_margin),
                "[0, 100]",
            ),
            (
                "turn_scale",
                self.turn_scale,
                (0.0..=1.0).contains(&self.turn_scale),
                "[0, 1]",
            ),
        ])
        .map_err(|r| range(r, ""))?;
        self.prior.validate().map_err(|r| range(r, "prior."))?;
        if self.horizon == 0
            || self.samples == 0
            || self.elites == 0
            || self.iterations == 0
            || self.elites > self.samples
        {
            return Err(CemConfigError::Counts {
                horizon: self.horizon,
                samples: self.samples,
                elites: self.elites,
                iterations: self.iterations,
            });
        }
        Ok(())
    }

    /// Cost evaluations per plan (samples x iterations, and the straight
    /// plan with a [`straight_margin`](Self::straight_margin)).
    pub fn evaluations(&self) -> usize {
        self.samples * self.iterations + usize::from(self.straight_margin > 0.0)
    }

    /// The prior's mean motion for the horizon: straight ahead at `v_mean`.
    pub fn straight(&self) -> Vec<(f64, f64)> {
        vec![(self.prior.v_mean, 0.0); self.horizon]
    }
}

/// A plan and how the search went.
#[derive(Clone, Debug, PartialEq)]
pub struct CemPlan {
    /// The sequence executed, as actions: the cheapest of the final
    /// iteration, or its elites' mean with [`Execute::Mean`].
    pub actions: Vec<Action>,
    /// The same as (v, omega) per step.
    pub velocities: Vec<(f64, f64)>,
    /// The cheapest candidate's cost (also with [`Execute::Mean`], whose
    /// sequence is not scored; STOP reads this).
    pub cost: f64,
    /// Per iteration, the mean cost of the elites (falls as CEM converges).
    pub elite_costs: Vec<f64>,
    /// Standard deviation of the cost over the first iteration's candidates:
    /// how much the cost tells the prior's samples apart.
    pub first_spread: f64,
    /// Whether the plan is straight ahead kept by
    /// [`CemConfig::straight_margin`] (false when the margin is 0).
    pub kept_straight: bool,
}

/// A CEM planner with its warm-start memory.
#[derive(Clone, Debug)]
pub struct Cem {
    config: CemConfig,
    previous: Option<Vec<(f64, f64)>>,
}

impl Cem {
    /// A planner; see [`CemConfig::validate`].
    pub fn new(config: CemConfig) -> Result<Self, CemConfigError> {
        config.validate()?;
        Ok(Cem {
            config,
            previous: None,
        })
    }

    /// The settings.
    pub fn config(&self) -> &CemConfig {
        &self.config
    }

    /// Forgets the previous plan (a new episode).
    pub fn reset(&mut self) {
        self.previous = None;
    }

    /// Plans. `cost` scores a batch of action sequences (all candidates of
    /// one iteration at once) and returns one cost per sequence, lower is better.
    pub fn plan<E>(
        &mut self,
        rng: &mut ChaCha8Rng,
        mut cost: impl FnMut(&[Vec<Action>]) -> Result<Vec<f64>, E>,
    ) -> Result<CemPlan, E> {
        let mut search = self.begin();
        while !search.done() {
            let candidates = search.candidates(rng);
            let costs = cost(&candidates)?;
            search.update(&costs);
        }
        Ok(self.finish(search))
    }

    /// The robot carried out `steps` more actions of the last plan than the
    /// one the warm start assumes (an agent that commits to several steps of
    /// a plan): the next search starts that much further along it, the last
    /// step repeated.
    pub fn skip(&mut self, steps: usize) {
        if let Some(prev) = &mut self.previous {
            let (n, last) = (prev.len(), *prev.last().expect("plans are non-empty"));
            prev.drain(..steps.min(n));
            prev.resize(n, last);
        }
    }

    /// Starts a search (what `plan` does step by step, so that several
    /// searches can run in lockstep and score their candidates together).
    pub fn begin(&self) -> CemSearch {
        let c = self.config;
        let p = c.prior;
        let h = c.horizon;
        let mean: Vec<(f64, f64)> = match (&self.previous, c.warm_start) {
            (Some(prev), true) => {
                let last = *prev.last().expect("plans are non-empty");
                prev.iter().skip(1).copied().chain([last]).take(h).collect()
            }
            _ => c.straight(),
        };
        CemSearch {
            config: c,
            std: vec![(p.v_std, p.omega_std); h],
            best: (f64::INFINITY, mean.clone()),
            mean,
            elite_costs: Vec::with_capacity(c.iterations),
            first_spread: 0.0,
            straight_cost: None,
            iteration: 0,
            seqs: Vec::new(),
        }
    }

    /// The plan of a finished search; remembers it for the warm start.
    pub fn finish(&mut self, search: CemSearch) -> CemPlan {
        assert!(search.done(), "finish a search after its last iteration");
        let c = search.config;
        let kept_straight = search.straight_cost.is_some_and(|straight| {
            straight - search.best.0 <= c.straight_margin * search.first_spread
        });
        let mut velocities = match (kept_straight, c.execute) {
            (true, _) => c.straight(),
            (false, Execute::Best) => search.best.1,
            (false, Execute::Mean) => search.mean.clone(),
        };
        if c.turn_scale != 1.0 {
            for (_, omega) in &mut velocities {
                *omega *= c.turn_scale;
            }
        }
        self.previous = Some(search.mean);
        CemPlan {
            actions: to_actions(&velocities, c.prior.dt),
            velocities,
            cost: search.best.0,
            elite_costs: search.elite_costs,
            first_spread: search.first_spread,
            kept_straight,
        }
    }
}

/// One CEM search in progress: draw candidates, score them, update, until done.
#[derive(Clone, Debug)]
pub struct CemSearch {
    config: CemConfig,
    mean: Vec<(f64, f64)>,
    std: Vec<(f64, f64)>,
    best: (f64, Vec<(f64, f64)>),
    elite_costs: Vec<f64>,
    first_spread: f64,
    /// The straight plan's cost, scored with the final iteration.
    straight_cost: Option<f64>,
    iteration: usize,
    seqs: Vec<Vec<(f64, f64)>>,
}

impl CemSearch {
    /// Whether every iteration has been scored.
    pub fn done(&self) -> bool {
        self.iteration >= self.config.iterations
    }

    /// This iteration's candidates: `samples` sequences drawn around the
    /// current mean and std (AR(1) noise, clamped), as actions; in the final
    /// iteration, with a [`CemConfig::straight_margin`], the straight plan
    /// after them.
    pub fn candidates(&mut self, rng: &mut ChaCha8Rng) -> Vec<Vec<Action>> {
        let c = self.config;
        self.seqs = (0..c.samples)
            .map(|_| c.prior.sample_around(rng, &self.mean, &self.std))
            .collect();
        if c.straight_margin > 0.0 && self.iteration + 1 == c.iterations {
            self.seqs.push(c.straight());
        }
        self.seqs
            .iter()
            .map(|s| to_actions(s, c.prior.dt))
            .collect()
    }

    /// Refits mean and std to the elites of the candidates' `costs`.
    pub fn update(&mut self, costs: &[f64]) {
        let c = self.config;
        let mut seqs = std::mem::take(&mut self.seqs);
        assert_eq!(costs.len(), seqs.len(), "one cost per candidate");
        let mut costs = costs;
        if seqs.len() > c.samples {
            // The straight plan: scored, never an elite.
            seqs.truncate(c.samples);
            self.straight_cost = Some(costs[c.samples]);
            costs = &costs[..c.samples];
        }
        if self.iteration == 0 {
            self.first_spread = mean_std(costs.iter().copied()).1;
        }
        let mut order: Vec<usize> = (0..seqs.len()).collect();
        order.sort_by(|&a, &b| costs[a].total_cmp(&costs[b]));
        let elites = &order[..c.elites];
        self.elite_costs
            .push(elites.iter().map(|&i| costs[i]).sum::<f64>() / c.elites as f64);
        self.best = (costs[order[0]], seqs[order[0]].clone());
        #[allow(clippy::needless_range_loop)]
        for t in 0..c.horizon {
            let (mv, sv) = mean_std(elites.iter().map(|&i| seqs[i][t].0));
            let (mw, sw) = mean_std(elites.iter().map(|&i| seqs[i][t].1));
            self.mean[t] = (mv, mw);
            self.std[t] = (sv.max(c.min_std), sw.max(c.min_std));
        }
        self.iteration += 1;
    }
}

/// Mean and (population) standard deviation.
fn mean_std(xs: impl Iterator<Item = f64> + Clone) -> (f64, f64) {
    let n = xs.clone().count() as f64;
    let m = xs.clone().sum::<f64>() / n;
    (m, (xs.map(|x| (x - m).powi(2)).sum::<f64>() / n).sqrt())
}

fn to_actions(seq: &[(f64, f64)], dt: f64) -> Vec<Action> {
    seq.iter()
        .map(|&(v, w)| Action::from_unicycle(v, w, dt))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::se2::dead_reckon;

    fn quadratic(target: (f64, f64)) -> impl FnMut(&[Vec<Action>]) -> Result<Vec<f64>, ()> {
        move |plans| {
            Ok(plans
                .iter()
                .map(|p| {
                    let w = *dead_reckon(p).last().unwrap();
                    (w.x - target.0).powi(2) + (w.y - target.1).powi(2)
                })
                .collect())
        }
    }

    #[test]
    fn cem_finds_the_minimum_of_a_quadratic_in_few_iterations() {
        // A reachable end point 2.0 m ahead and 0.8 m left after 6 steps of 0.5 s.
        let mut cem = Cem::new(CemConfig::default()).unwrap();
        let plan = cem
            .plan(&mut UnicyclePrior::rng(5), quadratic((2.0, 0.8)))
            .unwrap();
        assert!(plan.cost < 0.01, "cost {} after 6 iterations", plan.cost);
        assert!(
            plan.elite_costs.last().unwrap() < &(plan.elite_costs[0] * 0.2),
            "elite costs did not fall: {:?}",
            plan.elite_costs
        );
        // One iteration is not enough: the search, not the first draw, finds it.
        let mut one = Cem::new(CemConfig {
            iterations: 1,
            ..CemConfig::default()
        })
        .unwrap();
        let first = one
            .plan(&mut UnicyclePrior::rng(5), quadratic((2.0, 0.8)))
            .unwrap();
        assert!(
            first.cost > plan.cost * 3.0,
            "{} vs {}",
            first.cost,
            plan.cost
        );
    }

    #[test]
    fn execute_mean_returns_the_final_elites_mean() {
        // With `execute = mean` the plan is the final iteration's elite mean
        // (the centre the next warm start shifts), not its cheapest candidate.
        let cfg = CemConfig {
            execute: Execute::Mean,
            ..CemConfig::default()
        };
        let mut cem = Cem::new(cfg).unwrap();
        let mut rng = UnicyclePrior::rng(3);
        let plan = cem.plan(&mut rng, quadratic((2.0, 0.0))).unwrap();
        let centre = cem.previous.clone().unwrap();
        assert_eq!(plan.velocities, centre, "the plan is the final mean");
        let best = Cem::new(CemConfig::default())
            .unwrap()
            .plan(&mut UnicyclePrior::rng(3), quadratic((2.0, 0.0)))
            .unwrap();
        assert_ne!(plan.velocities, best.velocities, "mean and best differ");
        // Both reach the target: the mean of converged elites is a good plan.
        let end = *dead_reckon(&plan.actions).last().unwrap();
        assert!(
            (end.x - 2.0).hypot(end.y) < 0.15,
            "the elites' mean ends at ({:.2}, {:.2})",
            end.x,
            end.y
        );
        // The reported cost stays the cheapest candidate's.
        assert!(plan.cost <= *plan.elite_costs.last().unwrap());
    }

    #[test]
    fn cem_is_deterministic_per_seed_and_warm_starts() {
        let cfg = CemConfig::default();
        let a = Cem::new(cfg)
            .unwrap()
            .plan(&mut UnicyclePrior::rng(9), quadratic((1.5, -0.5)))
            .unwrap();
        let b = Cem::new(cfg)
            .unwrap()
            .plan(&mut UnicyclePrior::rng(9), quadratic((1.5, -0.5)))
            .unwrap();
        assert_eq!(a, b);
        // With warm start, the next search is centred on the final mean shifted by one step.
        let mut cem = Cem::new(cfg).unwrap();
        let mut rng = UnicyclePrior::rng(10);
        cem.plan(&mut rng, quadratic((2.0, 0.8))).unwrap();
        let prev = cem.previous.clone().unwrap();
        let mut first: Option<Vec<Vec<Action>>> = None;
        cem.plan(&mut rng, |plans: &[Vec<Action>]| -> Result<Vec<f64>, ()> {
            first.get_or_insert_with(|| plans.to_vec());
            quadratic((2.0, 0.8))(plans)
        })
        .unwrap();
        let first = first.unwrap();
        for t in 0..5 {
            let mean_w = first
                .iter()
                .map(|p| p[t].to_unicycle(cfg.prior.dt).1)
                .sum::<f64>()
                / first.len() as f64;
            assert!(
                (mean_w - prev[t + 1].1).abs() < 0.1,
                "step {t}: first-iteration mean omega {mean_w}, previous plan {}",
                prev[t + 1].1
            );
        }
    }

    #[test]
    fn skip_moves_the_warm_start_along_the_plan() {
        let cfg = CemConfig::default();
        let mut cem = Cem::new(cfg).unwrap();
        cem.plan(&mut UnicyclePrior::rng(4), quadratic((2.0, 0.8)))
            .unwrap();
        let prev = cem.previous.clone().unwrap();
        cem.skip(2);
        let mean = cem.begin().mean;
        // Three steps along (two skipped, one the receding horizon's), the last repeated.
        let want: Vec<_> = prev[3..].iter().copied().chain([prev[5]; 3]).collect();
        assert_eq!(mean, want);
        // Without a previous plan there is nothing to move.
        let mut fresh = Cem::new(cfg).unwrap();
        fresh.skip(2);
        assert_eq!(
            fresh.begin().mean,
            vec![(cfg.prior.v_mean, 0.0); cfg.horizon]
        );
    }

    #[test]
    fn straight_margin_keeps_straight_ahead_unless_clearly_beaten() {
        // A goal 1.5 m ahead and 0.15 m left: the search finds a slight left
        // arc; straight ahead (1.5 m in 3 s at 0.5 m/s) is nearly as good.
        let target = (1.5, 0.15);
        let plain = Cem::new(CemConfig::default())
            .unwrap()
            .plan(&mut UnicyclePrior::rng(6), quadratic(target))
            .unwrap();
        assert!(!plain.kept_straight);
        let straight_cost =
            quadratic(target)(&[to_actions(&CemConfig::default().straight(), 0.5)]).unwrap()[0];
        let gap = straight_cost - plain.cost;
        assert!(gap > 0.0, "the search beats straight ahead ({gap})");
        let with = |margin: f64, target| {
            Cem::new(CemConfig {
                straight_margin: margin,
                ..CemConfig::default()
            })
            .unwrap()
            .plan(&mut UnicyclePrior::rng(6), quadratic(target))
            .unwrap()
        };
        // The same search: a margin changes only which plan is executed.
        let tiny = with(1e-9, target);
        assert!(
            !tiny.kept_straight,
            "a gap of {gap} is beyond a tiny margin"
        );
        assert_eq!(tiny.velocities, plain.velocities);
        assert_eq!(tiny.elite_costs, plain.elite_costs);
        // A margin wider than the gap keeps straight ahead.
        let wide = with(gap / plain.first_spread * 1.5, target);
        assert!(wide.kept_straight);
        assert_eq!(wide.velocities, CemConfig::default().straight());
        assert_eq!(
            wide.cost, plain.cost,
            "the reported cost stays the cheapest candidate's"
        );
        // The same margin does not hold a goal that lies clearly to a side.
        let side = with(gap / plain.first_spread * 1.5, (1.0, 1.0));
        assert!(!side.kept_straight);
        assert!(
            side.velocities.iter().any(|&(_, w)| w > 0.1),
            "it turns left"
        );
        // Out of range is refused.
        assert!(Cem::new(CemConfig {
            straight_margin: -1.0,
            ..CemConfig::default()
        })
        .is_err());
    }

    #[test]
    fn turn_scale_shrinks_the_returned_turns_and_nothing_else() {
        let target = (1.0, 1.0);
        let plain_cfg = CemConfig::default();
        let shrunk_cfg = CemConfig {
            turn_scale: 0.4,
            ..plain_cfg
        };
        let (mut plain, mut shrunk) = (Cem::new(plain_cfg).unwrap(), Cem::new(shrunk_cfg).unwrap());
        let a = plain
            .plan(&mut UnicyclePrior::rng(3), quadratic(target))
            .unwrap();
        let b = shrunk
            .plan(&mut UnicyclePrior::rng(3), quadratic(target))
            .unwrap();
        assert!(a.velocities.iter().any(|&(_, w)| w > 0.1), "it turns left");
        // The same search: the speeds kept, every turn rate times 0.4.
        assert_eq!((a.cost, &a.elite_costs), (b.cost, &b.elite_costs));
        for (&(va, wa), &(vb, wb)) in a.velocities.iter().zip(&b.velocities) {
            assert_eq!(va, vb);
            assert!((wb - 0.4 * wa).abs() < 1e-12, "{wa} -> {wb}");
        }
        assert_eq!(b.actions, to_actions(&b.velocities, plain_cfg.prior.dt));
        // So the plan ends less far to the side, and the warm start keeps
        // the unscaled search.
        let (ea, eb) = (
            *dead_reckon(&a.actions).last().unwrap(),
            *dead_reckon(&b.actions).last().unwrap(),
        );
        assert!(eb.y.atan2(eb.x) < ea.y.atan2(ea.x), "{ea:?} {eb:?}");
        assert_eq!(plain.previous, shrunk.previous);
        // Out of range is refused.
        for bad in [-0.1, 1.5, f64::NAN] {
            assert!(Cem::new(CemConfig {
                turn_scale: bad,
                ..plain_cfg
            })
            .is_err());
        }
    }

    #[test]
    fn bad_counts_are_refused() {
        assert!(Cem::new(CemConfig {
            elites: 200,
            ..CemConfig::default()
        })
        .is_err());
        assert!(Cem::new(CemConfig {
            horizon: 0,
            ..CemConfig::default()
        })
        .is_err());
    }
}
