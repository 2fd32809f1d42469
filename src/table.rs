//! `wmnav table1`: the layout of the paper's Table 1 on the testbed. Rows:
//! the seven recipes TF, TF+MCR, Base, MCR, ACT, ACT+MCR and DINO-WM (one
//! trained run each, `RUNS/<recipe>`), plus the random and oracle agents.
//! Columns: the offline metrics AOE, MAOE, ADE, MADE on the test split
//! (`offline-eval`, with its cost-monotonicity diagnostic) and the
//! closed-loop success rate, SPL and collision rate on a suite.

use std::path::PathBuf;

use serde::Serialize;
use wmnav_planner::latent_planner::model_dir;
use wmnav_planner::wm::recipe::RECIPE_NAMES;

use crate::agent::AgentSpec;
use crate::eval::{evaluate, EvalOptions};
use crate::input_error::InputError;
use crate::machine::MachineInfo;
use crate::offline::paired::{paired_differences, paired_table, PairedDifference};
use crate::offline::{offline_eval, ModelOffline, OfflineOptions};
use crate::suite::{Shard, Suite};

/// How to build the table.
#[derive(Clone, Debug)]
pub struct TableOptions {
    /// Folder holding one run per recipe (`RUNS/tf`, `RUNS/mcr`, ...).
    pub runs: PathBuf,
    /// Offline evaluation settings (models and out are filled in here).
    pub offline: OfflineOptions,
    /// Closed-loop suite.
    pub suite: PathBuf,
    /// Which part of the suite (the closed loop of seven models is long on a CPU).
    pub shard: Shard,
    /// Workers of the closed loop.
    pub jobs: usize,
    /// Closed-loop episodes in lockstep per worker.
    pub batch: usize,
    /// Leave out recipes whose run is missing instead of failing.
    pub allow_missing: bool,
    /// More model folders to add as rows after the recipes (e.g. a
    /// privileged `pose`-encoder run, the ceiling of perfect perception).
    pub extra: Vec<PathBuf>,
    /// Only the offline columns (no closed loop).
    pub offline_only: bool,
    /// Output folder.
    pub out: PathBuf,
}

/// Closed-loop figures of one row.
#[derive(Clone, Debug, Serialize)]
pub struct ClosedLoop {
    /// Episodes run.
    pub episodes: usize,
    /// Success rate.
    pub success_rate: f64,
    /// Its 95 % Wilson interval.
    pub success_ci: (f64, f64),
    /// Mean SPL.
    pub spl: f64,
    /// Mean SoftSPL (progress towards the goal, also for failures).
    pub soft_spl: f64,
    /// Fraction of episodes with a collision.
    pub collision_rate: f64,
}

/// One row.
#[derive(Clone, Debug, Serialize)]
pub struct TableRow {
    /// Row label.
    pub name: String,
    /// Offline figures (None for the oracle: it is the reference).
    pub offline: Option<ModelOffline>,
    /// Closed-loop figures (None where not run: `--offline-only`, or an
    /// offline-only control such as straight ahead).
    pub closed_loop: Option<ClosedLoop>,
}

/// The table.
#[derive(Clone, Debug, Serialize)]
pub struct Table {
    /// Where it was measured.
    pub machine: MachineInfo,
    /// Data and split of the offline columns.
    pub data: String,
    /// Split.
    pub split: String,
    /// Offline windows.
    pub windows: usize,
    /// Seed.
    pub seed: u64,
    /// Suite and shard of the closed-loop columns.
    pub suite: String,
    /// Shard.
    pub shard: String,
    /// Recipes left out (no run).
    pub missing: Vec<String>,
    /// Rows in the paper's order.
    pub rows: Vec<TableRow>,
    /// Every model row against the model rows above it and every control
    /// and reference row, paired over the offline windows
    /// (`offline::paired`): what "beats a control" is read off.
    pub paired: Vec<PairedDifference>,
}

fn closed_loop(
    suite: &Suite,
    agent: AgentSpec,
    opts: &TableOptions,
    name: &str,
) -> anyhow::Result<ClosedLoop> {
    let out = opts.out.join("closed-loop").join(name.replace('+', "-"));
    log::info!("closed loop: {name} -> {}", out.display());
    let evaluation = evaluate(
        suite,
        &EvalOptions {
            agent,
            shard: opts.shard,
            jobs: opts.jobs,
            batch: opts.batch,
            out: out.clone(),
            pictures: false,
            progress: true,
            rerun_stale: true,
        },
    )?;
    let r = evaluation.report;
    Ok(ClosedLoop {
        episodes: r.overall.episodes,
        success_rate: r.overall.success_rate,
        success_ci: (r.overall.success_ci_low, r.overall.success_ci_high),
        spl: r.overall.mean_spl,
        soft_spl: r.overall.mean_soft_spl,
        collision_rate: r.overall.collision_rate,
    })
}

/// Runs every part (the closed-loop folders resume) and writes `table1.md` and `table1.json`.
pub fn build_table(opts: &TableOptions) -> anyhow::Result<Table> {
    let mut present: Vec<(String, PathBuf)> = Vec::new();
    let mut missing = Vec::new();
    // RECIPE_NAMES is in the paper's row order.
    for r in RECIPE_NAMES {
        let dir = opts.runs.join(r);
        if model_dir(&dir).is_some() {
            present.push((r.to_string(), dir));
        } else {
            missing.push(r.to_string());
        }
    }
    if !missing.is_empty() && !opts.allow_missing {
        return Err(InputError(format!(
            "{}: no run for {}; train each with `wmnav train --recipe R --data DATA --out {}/R` \
             (mcr, tf+mcr and act+mcr with --from the run they extend), or pass --allow-missing",
            opts.runs.display(),
            missing.join(", "),
            opts.runs.display()
        ))
        .into());
    }
    if present.is_empty() {
        return Err(InputError(format!(
            "{}: no trained run of any recipe",
            opts.runs.display()
        ))
        .into());
    }
    for dir in &opts.extra {
        if model_dir(dir).is_none() {
            return Err(InputError(format!(
                "{}: no world model here (trainer.json and weights.safetensors, or a run folder)",
                dir.display()
            ))
            .into());
        }
        let name = wmnav_planner::latent_planner::model_name(dir)
            .unwrap_or_else(|| dir.display().to_string());
        present.push((name, dir.clone()));
    }
    let suite = Suite::load(&opts.suite)?;
    std::fs::create_dir_all(&opts.out)?;
    // Each model plans offline as it does in the loop below: its
    // planner.toml over the paper's settings.
    let model_planning = present
        .iter()
        .map(|(_, d)| {
            let c = crate::agent::resolved_wm_config(&AgentSpec::named("wm").with_model(d))?;
            Ok(crate::offline::Planning {
                cem: c.cem,
                goal_cost: c.goal_cost,
                change_scale: c.change_scale,
                cost_head: c.cost_head,
                error_cost: c.error_cost,
            })
        })
        .collect::<anyhow::Result<Vec<_>>>()?;
    let offline_opts = OfflineOptions {
        models: present.iter().map(|(_, d)| d.clone()).collect(),
        out: opts.out.join("offline"),
        controls: true,
        model_planning,
        ..opts.offline.clone()
    };
    let offline = match previous_offline(&offline_opts) {
        Some(r) => {
            log::info!(
                "offline: reusing {} (same models, data, windows and seed)",
                offline_opts.out.join("offline.json").display()
            );
            r
        }
        None => offline_eval(&offline_opts)?,
    };
    let mut rows = Vec::new();
    let run_loop = |spec: AgentSpec, name: &str| -> anyhow::Result<Option<ClosedLoop>> {
        if opts.offline_only {
            return Ok(None);
        }
        closed_loop(&suite, spec, opts, name).map(Some)
    };
    for (i, (name, dir)) in present.iter().enumerate() {
        let mut spec = AgentSpec::named("wm");
        spec.settings.insert(
            "model".into(),
            toml::Value::String(dir.display().to_string()),
        );
        rows.push(TableRow {
            name: crate::offline::row_label(&offline.models[i]),
            offline: Some(offline.models[i].clone()),
            closed_loop: run_loop(spec, name)?,
        });
    }
    // The controls and the reference follow the models in the offline report.
    for m in &offline.models[present.len()..] {
        // The rows with an agent of their own also run the closed loop.
        let closed_loop = match m.name.as_str() {
            "random" | "cem-dynamics" => run_loop(AgentSpec::named(&m.name), &m.name)?,
            _ => None,
        };
        rows.push(TableRow {
            name: crate::offline::row_label(m),
            offline: Some(m.clone()),
            closed_loop,
        });
    }
    rows.push(TableRow {
        name: "oracle (privileged)".into(),
        offline: None,
        closed_loop: run_loop(AgentSpec::named("oracle"), "oracle")?,
    });
    let table = Table {
        machine: MachineInfo::detect(),
        data: offline.data.clone(),
        split: offline.split.clone(),
        windows: offline.windows,
        seed: offline.seed,
        suite: suite.file.name.clone(),
        shard: format!("{}/{}", opts.shard.index, opts.shard.count),
        missing,
        rows,
        // Computed again rather than read: a reused offline.json from
        // before the pairs existed has none.
        paired: paired_differences(&offline.models, offline.seed),
    };
    std::fs::write(
        opts.out.join("table1.json"),
        serde_json::to_string_pretty(&table)?,
    )?;
    std::fs::write(opts.out.join("table1.md"), markdown(&table))?;
    Ok(table)
}

/// An earlier offline evaluation in `opts.out` made with the same models,
/// data, split, windows and seed (the offline part resumes as the closed loop does).
fn previous_offline(opts: &OfflineOptions) -> Option<crate::offline::OfflineReport> {
    let text = std::fs::read_to_string(opts.out.join("offline.json")).ok()?;
    let r: crate::offline::OfflineReport = serde_json::from_str(&text).ok()?;
    let models: Vec<String> = opts
        .models
        .iter()
        .map(|m| m.display().to_string())
        .collect();
    let same = r.data == opts.data.display().to_string()
        && r.split == opts.split.as_str()
        && r.windows == opts.windows
        && r.seed == opts.seed
        && r.horizon == opts.cem.horizon
        && r.goal_cost == opts.goal_cost
        && r.models.len() == models.len() + crate::offline::CONTROL_ROWS
        && r.models
            .iter()
            .zip(&models)
            .enumerate()
            .all(|(i, (m, p))| &m.model == p && m.planning == Some(opts.planning_of(i)));
    same.then_some(r)
}

/// The table as Markdown.
pub fn markdown(t: &Table) -> String {
    use crate::offline::with_interval;
    let mut s = format!(
        "Offline: data `{}`, split `{}`, {} windows, K = 6, seed {}; brackets: bootstrap 95 % intervals. \
         Closed loop: suite `{}`, shard {}. {}.\n\n\
         | row | AOE (deg) | MAOE (deg) | ADE (m) | MADE (m) | cost monotonicity | SR [95 % CI] | SPL | SoftSPL | collisions | episodes |\n\
         |---|---|---|---|---|---|---|---|---|---|---|\n",
        t.data, t.split, t.windows, t.seed, t.suite, t.shard, t.machine
    );
    for r in &t.rows {
        let off = match &r.offline {
            Some(o) => format!(
                "{} | {} | {} | {} | {}",
                with_interval(o.errors.aoe, o.intervals.aoe, 1),
                with_interval(o.errors.maoe, o.intervals.maoe, 1),
                with_interval(o.errors.ade, o.intervals.ade, 3),
                with_interval(o.errors.made, o.intervals.made, 3),
                crate::offline::monotonicity_cell(o)
            ),
            None => "0 (reference) | 0 | 0 | 0 | -".into(),
        };
        let cl = match &r.closed_loop {
            Some(c) => format!(
                "{:.0} % [{:.0}, {:.0}] | {:.3} | {:.3} | {:.1} % | {}",
                100.0 * c.success_rate,
                100.0 * c.success_ci.0,
                100.0 * c.success_ci.1,
                c.spl,
                c.soft_spl,
                100.0 * c.collision_rate,
                c.episodes
            ),
            None => "- | - | - | - | -".into(),
        };
        s += &format!("| {} | {off} | {cl} |\n", r.name);
    }
    if !t.missing.is_empty() {
        s += &format!("\nNot trained (left out): {}.\n", t.missing.join(", "));
    }
    s += &paired_table(t.rows.iter().filter_map(|r| r.offline.as_ref()), &t.paired);
    s
}
