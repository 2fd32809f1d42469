//! Agents by name, with their settings from a suite file or the command line.

use serde::{Deserialize, Serialize};

use super::model_settings::with_model_settings;
use super::{
    Agent, CemDynamicsAgent, CemDynamicsConfig, CemRenderAgent, CemRenderConfig, OracleAgent,
    OracleConfig, RandomAgent, RandomConfig, WmAgent, WmConfig,
};

/// The built-in agent names.
pub const AGENT_NAMES: [&str; 5] = ["oracle", "random", "wm", "cem-dynamics", "cem-render"];

/// An agent name and its settings (a TOML table whose keys depend on the agent).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AgentSpec {
    /// `oracle`, `random` or `wm` (the world model; needs `model` in its settings).
    pub name: String,
    /// Agent settings; unknown keys are errors.
    #[serde(default)]
    pub settings: toml::Table,
}

impl AgentSpec {
    /// An agent with default settings.
    pub fn named(name: &str) -> Self {
        AgentSpec {
            name: name.to_string(),
            settings: toml::Table::new(),
        }
    }

    /// The spec with its `model` setting (the world model's folder) set to `model`.
    pub fn with_model(mut self, model: &std::path::Path) -> Self {
        self.settings.insert(
            "model".into(),
            toml::Value::String(model.display().to_string()),
        );
        self
    }

    /// One setting from `KEY=VALUE` (the CLI's `--set`): VALUE is read as a
    /// TOML value (a bare word that is not one is taken as a string) and
    /// dotted keys reach into tables (`cem.samples=64`). Whether the
    /// setting exists and is in range is checked by [`check_agent`].
    pub fn set(&mut self, kv: &str) -> Result<(), SettingSyntax> {
        let (key, value) = kv.split_once('=').ok_or(SettingSyntax::NoEquals)?;
        let key = key.trim();
        let path: Vec<&str> = key.split('.').collect();
        if key.is_empty() || path.iter().any(|k| k.is_empty()) {
            return Err(SettingSyntax::EmptyName);
        }
        let value = value.trim();
        let parsed = format!("v = {value}")
            .parse::<toml::Table>()
            .ok()
            .and_then(|mut t| t.remove("v"))
            .unwrap_or_else(|| toml::Value::String(value.to_string()));
        let mut table = &mut self.settings;
        for k in &path[..path.len() - 1] {
            let entry = table
                .entry(k.to_string())
                .or_insert_with(|| toml::Value::Table(toml::Table::new()));
            table = entry
                .as_table_mut()
                .ok_or_else(|| SettingSyntax::NotATable(k.to_string()))?;
        }
        table.insert(path[path.len() - 1].to_string(), parsed);
        Ok(())
    }
}

/// A `KEY=VALUE` setting that cannot be read.
#[derive(Debug, PartialEq, thiserror::Error)]
pub enum SettingSyntax {
    /// No `=`.
    #[error("write KEY=VALUE, e.g. --set goal_cost=mean or --set cem.samples=64")]
    NoEquals,
    /// An empty key or key part.
    #[error("empty setting name")]
    EmptyName,
    /// A dotted key through a setting that is not a table.
    #[error("the agent setting {0:?} is not a table")]
    NotATable(String),
}

/// An agent name or setting that does not exist.
#[derive(Debug, thiserror::Error)]
pub enum UnknownAgent {
    /// No such agent.
    #[error("unknown agent {0:?}: use one of {names}", names = AGENT_NAMES.join(", "))]
    Name(String),
    /// The world-model agent without a model.
    #[error("the wm agent needs a model: pass --model RUN (a `wmnav train` run folder, or models/default) or set `model` in the suite's [agent.settings]")]
    NoModel,
    /// The world-model agent's model cannot be loaded.
    #[error("agent \"wm\": {0}")]
    Model(#[from] Box<super::WmAgentError>),
    /// The model's planner.toml cannot be used.
    #[error("agent \"wm\": {0}")]
    PlannerFile(#[from] super::model_settings::PlannerFileError),
    /// Bad settings.
    #[error("agent {agent:?}: invalid settings: {message}")]
    Settings {
        /// The agent.
        agent: String,
        /// What serde said.
        message: String,
    },
}

fn settings<T: for<'de> Deserialize<'de>>(spec: &AgentSpec) -> Result<T, UnknownAgent> {
    toml::Value::Table(spec.settings.clone())
        .try_into()
        .map_err(|e: toml::de::Error| UnknownAgent::Settings {
            agent: spec.name.clone(),
            message: e.message().to_string(),
        })
}

fn out_of_range(
    spec: &AgentSpec,
    (field, value, range): wmnav_planner::unicycle_prior::RangeProblem,
) -> UnknownAgent {
    UnknownAgent::Settings {
        agent: spec.name.clone(),
        message: format!(
            "{field} = {} is out of range: use a finite value in {range}",
            wmnav_planner::unicycle_prior::show_number(value)
        ),
    }
}

fn cem_problem(spec: &AgentSpec, cem: &wmnav_planner::CemConfig) -> Result<(), UnknownAgent> {
    cem.validate().map_err(|e| UnknownAgent::Settings {
        agent: spec.name.clone(),
        message: format!("cem: {e}"),
    })
}

/// Checks a spec's name and settings (types, ranges, finiteness) without
/// building the agent: no model is loaded (its `planner.toml` is read,
/// [`with_model_settings`]). `make_agent` checks the same.
pub fn check_agent(spec: &AgentSpec) -> Result<(), UnknownAgent> {
    check_resolved(&with_model_settings(spec)?)
}

/// [`check_agent`] of a spec that already holds its model's planner settings.
fn check_resolved(spec: &AgentSpec) -> Result<(), UnknownAgent> {
    match spec.name.as_str() {
        "oracle" => settings::<OracleConfig>(spec)?
            .validate()
            .map_err(|r| out_of_range(spec, r)),
        "random" => settings::<RandomConfig>(spec)?
            .prior
            .validate()
            .map_err(|(f, v, r)| UnknownAgent::Settings {
                agent: spec.name.clone(),
                message: format!(
                    "prior.{f} = {} is out of range: use a finite value in {r}",
                    wmnav_planner::unicycle_prior::show_number(v)
                ),
            }),
        "wm" => {
            if !spec.settings.contains_key("model") {
                return Err(UnknownAgent::NoModel);
            }
            let c = settings::<WmConfig>(spec)?;
            cem_problem(spec, &c.cem)?;
            if !(c.change_scale.is_finite() && (0.1..=10.0).contains(&c.change_scale)) {
                return Err(out_of_range(
                    spec,
                    (
                        "change_scale",
                        c.change_scale,
                        "[0.1, 10] (1: the paper's cost; the model's change-length diagnostic gives 1 / ratio)",
                    ),
                ));
            }
            if let Some((key, v)) = c.error_cost.first_invalid() {
                return Err(out_of_range(
                    spec,
                    (
                        key,
                        v,
                        "(-inf, inf) (per-step slopes, as wmnav calibrate-error prints them)",
                    ),
                ));
            }
            match c.stop_cost {
                Some(v) if !(v.is_finite() && (-1.0..=3.0).contains(&v)) => Err(out_of_range(
                    spec,
                    ("stop_cost", v, "[-1, 3] (a cost 1 - cos lies in [0, 2])"),
                )),
                _ => Ok(()),
            }
        }
        "cem-dynamics" => cem_problem(spec, &settings::<CemDynamicsConfig>(spec)?.cem),
        "cem-render" => {
            let c = settings::<CemRenderConfig>(spec)?;
            cem_problem(spec, &c.cem)?;
            if !image_encoders().contains(&c.encoder.as_str()) {
                return Err(UnknownAgent::Settings {
                    agent: spec.name.clone(),
                    message: format!(
                        "encoder = {:?} is not an image encoder: use one of {}",
                        c.encoder,
                        image_encoders().join(", ")
                    ),
                });
            }
            Ok(())
        }
        other => Err(UnknownAgent::Name(other.to_string())),
    }
}

/// The `wm` agent's settings of `spec` as [`make_agent`] resolves them
/// (the model's `planner.toml` under the spec's own settings), checked,
/// without loading the model: how `offline-eval` plans a model row, so
/// that it plans as the closed loop does.
pub fn resolved_wm_config(spec: &AgentSpec) -> Result<WmConfig, UnknownAgent> {
    wm_config(&with_model_settings(spec)?)
}

/// The `wm` agent's settings of `spec` as written (no model file read), checked.
pub fn wm_config(spec: &AgentSpec) -> Result<WmConfig, UnknownAgent> {
    if spec.name != "wm" {
        return Err(UnknownAgent::Settings {
            agent: spec.name.clone(),
            message: "only the wm agent has a world model's planner settings".into(),
        });
    }
    check_resolved(spec)?;
    settings::<WmConfig>(spec)
}

fn image_encoders() -> Vec<&'static str> {
    wmnav_planner::encoder::ENCODER_NAMES
        .iter()
        .copied()
        .filter(|n| *n != "pose")
        .collect()
}

/// Builds the agent a spec names (after [`check_agent`]), the `wm` agent
/// with its model's planner settings under the spec's ([`with_model_settings`]).
pub fn make_agent(spec: &AgentSpec) -> Result<Box<dyn Agent>, UnknownAgent> {
    let spec = &with_model_settings(spec)?;
    check_resolved(spec)?;
    match spec.name.as_str() {
        "oracle" => Ok(Box::new(OracleAgent::new(settings::<OracleConfig>(spec)?))),
        "random" => Ok(Box::new(RandomAgent::new(settings::<RandomConfig>(spec)?))),
        "wm" => Ok(Box::new(
            WmAgent::new(settings::<WmConfig>(spec)?).map_err(Box::new)?,
        )),
        "cem-dynamics" => Ok(Box::new(
            CemDynamicsAgent::new(settings::<CemDynamicsConfig>(spec)?).map_err(|e| {
                UnknownAgent::Settings {
                    agent: spec.name.clone(),
                    message: e.to_string(),
                }
            })?,
        )),
        "cem-render" => Ok(Box::new(
            CemRenderAgent::new(settings::<CemRenderConfig>(spec)?).map_err(|e| {
                UnknownAgent::Settings {
                    agent: spec.name.clone(),
                    message: e.to_string(),
                }
            })?,
        )),
        other => Err(UnknownAgent::Name(other.to_string())),
    }
}
