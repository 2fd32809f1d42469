//! wmnav: a headless closed-loop testbed for image-goal navigation with
//! latent world models. This root crate is the testbed: agents, executors,
//! the episode runner, scoring, suites, evaluation, reports, the dataset
//! recorder, benchmarks and the CLI. The learning side (dataset reader,
//! feature caches, training, offline evaluation) is the `wmnav-learn` crate,
//! re-exported here as [`learn`] and under its module names.
//!
//! Run one shard of a suite with the oracle and read its report (what
//! `wmnav eval` does):
//!
//! ```
//! use wmnav::agent::AgentSpec;
//! use wmnav::eval::{evaluate, EvalOptions};
//! use wmnav::suite::Suite;
//!
//! let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
//! let suite = Suite::load(&root.join("scenes/suites/near.toml")).unwrap();
//! let out = std::env::temp_dir().join(format!("wmnav-doc-{}", std::process::id()));
//! let run = evaluate(
//!     &suite,
//!     &EvalOptions {
//!         agent: AgentSpec::named("oracle"),
//!         shard: "1/36".parse().unwrap(),
//!         jobs: 1,
//!         batch: 2,
//!         out: out.clone(),
//!         pictures: false,
//!         progress: false,
//!         rerun_stale: false,
//!     },
//! )
//! .unwrap();
//! assert_eq!(run.report.overall.episodes, run.results.len());
//! assert!(run.results.iter().all(|r| r.success), "the oracle reaches near goals");
//! std::fs::remove_dir_all(out).ok();
//! ```

pub mod agent;
pub mod bench;
pub mod episode;
pub mod eval;
pub mod executor;
pub mod finishable;
pub mod offline_render;
pub mod record;
pub mod report;
pub mod scoring;
pub mod suite;
pub mod table;

// The learning side (crate `wmnav-learn`), under the paths the CLI and the
// tests have always used.
pub use wmnav_learn::{
    error_calibration, features, input_error, interrupt, machine, model_inputs, motion, offline,
    pretrain, probe, progress, reach_train, stop_calibration, train, train_curve,
};

pub use wmnav_learn as learn;
pub use wmnav_planner as planner;
pub use wmnav_renderer as renderer;
pub use wmnav_scenes as scenes;
pub use wmnav_sim as sim;
