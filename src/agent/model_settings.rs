//! The planner settings a world model ships with: `planner.toml` in the
//! model's folder.
//!
//! A model that plans best with settings other than the paper's (for
//! example without STOP, or with the cost's mean over the horizon) says so
//! in its folder, beside `stop.json`, so every command that names the model
//! (`wmnav demo`, `wmnav eval --model`, `wmnav episode`, a suite's
//! `[agent.settings]`) plans the way its figures were measured. The file
//! holds `format = "wmnav-planner/1"` and a `[settings]` table with the
//! `wm` agent's keys (docs/evaluation.md "Agents"), `model` excepted.
//! Settings given by the suite or `--set` win over the file's, key by key
//! (tables such as `cem` are merged, not replaced). Without the file the
//! agent's defaults are the paper's.

use std::path::{Path, PathBuf};

use super::AgentSpec;

/// The file's name inside a model folder.
pub const PLANNER_FILE: &str = "planner.toml";

/// The `format` line a planner file must carry.
pub const PLANNER_FORMAT: &str = "wmnav-planner/1";

/// A planner file that cannot be used.
#[derive(Debug, thiserror::Error)]
#[error("{path}: {message}; {fix}")]
pub struct PlannerFileError {
    /// The file.
    pub path: PathBuf,
    /// What is wrong.
    pub message: String,
    /// How to fix it.
    pub fix: String,
}

/// The `[settings]` of the model's planner.toml, or None where there is
/// none. The file sits beside the weights and `stop.json`: in the folder
/// `latent_planner::model_dir` finds (a model folder, or a `wmnav train`
/// run's checkpoint/).
pub fn model_planner_settings(model: &Path) -> Result<Option<toml::Table>, PlannerFileError> {
    let path = wmnav_planner::latent_planner::model_dir(model)
        .unwrap_or_else(|| model.to_path_buf())
        .join(PLANNER_FILE);
    if !path.exists() {
        return Ok(None);
    }
    let err = |message: String, fix: &str| PlannerFileError {
        path: path.clone(),
        message,
        fix: fix.to_string(),
    };
    let text = std::fs::read_to_string(&path).map_err(|e| {
        err(
            format!("cannot read it ({e})"),
            "check the file's permissions",
        )
    })?;
    let mut file: toml::Table = text.parse().map_err(|e: toml::de::Error| {
        err(
            format!("not valid TOML: {}", e.message().trim()),
            "fix the syntax (docs/evaluation.md \"A model's planner settings\")",
        )
    })?;
    match file.remove("format") {
        Some(toml::Value::String(f)) if f == PLANNER_FORMAT => {}
        other => {
            let got = other.map_or("nothing".to_string(), |v| v.to_string());
            return Err(err(
                format!("format is {got}, not {PLANNER_FORMAT:?}"),
                &format!("put format = \"{PLANNER_FORMAT}\" on the first line"),
            ));
        }
    }
    let mut settings = match file.remove("settings") {
        Some(toml::Value::Table(t)) => t,
        None => toml::Table::new(),
        Some(_) => {
            return Err(err(
                "settings is not a table".into(),
                "write the settings under a [settings] header",
            ))
        }
    };
    if let Some(k) = file.keys().next() {
        return Err(err(
            format!("unknown key {k:?}"),
            "a planner file holds only format and [settings]",
        ));
    }
    if settings.contains_key("model") {
        return Err(err(
            "[settings] names a model".into(),
            "remove it: the file belongs to the model whose folder holds it",
        ));
    }
    if let Some(dir) = path.parent() {
        for key in MODEL_RELATIVE_PATHS {
            if let Some(toml::Value::String(file)) = settings.get_mut(*key) {
                if Path::new(file.as_str()).is_relative() {
                    *file = dir.join(file.as_str()).to_string_lossy().into_owned();
                }
            }
        }
    }
    Ok(Some(settings))
}

/// Settings naming a file that a planner.toml may give relative to its own
/// folder (a file shipped beside the weights, such as `cost_head =
/// "whitening.safetensors"`); the same settings from a suite or `--set`
/// stay relative to the working directory.
const MODEL_RELATIVE_PATHS: &[&str] = &["cost_head"];

/// `overlay` over `base`, key by key; tables present in both are merged
/// the same way, anything else in `overlay` wins.
fn merged(mut base: toml::Table, overlay: &toml::Table) -> toml::Table {
    for (k, v) in overlay {
        match (base.get_mut(k), v) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => {
                *b = merged(std::mem::take(b), o);
            }
            _ => {
                base.insert(k.clone(), v.clone());
            }
        }
    }
    base
}

/// The spec with its model's planner settings under its own: for the `wm`
/// agent with a `model` whose folder holds `planner.toml`; any other spec
/// is returned as it is. Applying it twice gives the same spec.
pub fn with_model_settings(spec: &AgentSpec) -> Result<AgentSpec, PlannerFileError> {
    let model = match (spec.name.as_str(), spec.settings.get("model")) {
        ("wm", Some(toml::Value::String(m))) => PathBuf::from(m),
        _ => return Ok(spec.clone()),
    };
    Ok(match model_planner_settings(&model)? {
        Some(base) => AgentSpec {
            name: spec.name.clone(),
            settings: merged(base, &spec.settings),
        },
        None => spec.clone(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec_with(model: &Path, extra: &[&str]) -> AgentSpec {
        let mut s = AgentSpec::named("wm").with_model(model);
        for kv in extra {
            s.set(kv).unwrap();
        }
        s
    }

    /// A fresh model folder, with `text` as its planner.toml.
    fn folder(text: Option<&str>) -> PathBuf {
        use std::sync::atomic::{AtomicUsize, Ordering};
        static N: AtomicUsize = AtomicUsize::new(0);
        let d = std::env::temp_dir().join(format!(
            "wmnav-planner-file-{}-{}",
            std::process::id(),
            N.fetch_add(1, Ordering::Relaxed)
        ));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        if let Some(t) = text {
            std::fs::write(d.join(PLANNER_FILE), t).unwrap();
        }
        d
    }

    #[test]
    fn the_model_files_settings_come_under_the_specs_own() {
        let d = folder(Some(
            "format = \"wmnav-planner/1\"\n[settings]\nstop = false\ngoal_cost = \"mean\"\ncem = { warm_start = false, samples = 64 }\n",
        ));
        let s = with_model_settings(&spec_with(&d, &["cem.samples=32", "stop=true"])).unwrap();
        assert_eq!(s.settings["stop"].as_bool(), Some(true), "the spec wins");
        assert_eq!(
            s.settings["goal_cost"].as_str(),
            Some("mean"),
            "the file fills in"
        );
        let cem = s.settings["cem"].as_table().unwrap();
        assert_eq!(
            cem["samples"].as_integer(),
            Some(32),
            "tables merge key by key"
        );
        assert_eq!(cem["warm_start"].as_bool(), Some(false));
        assert_eq!(
            with_model_settings(&s).unwrap(),
            s,
            "applying twice changes nothing"
        );
    }

    #[test]
    fn without_a_file_or_for_another_agent_the_spec_is_unchanged() {
        let d = folder(None);
        let s = spec_with(&d, &["goal_cost=mean"]);
        assert_eq!(with_model_settings(&s).unwrap(), s);
        let e = folder(Some(
            "format = \"wmnav-planner/1\"\n[settings]\nstop = false\n",
        ));
        let r = AgentSpec::named("random").with_model(&e);
        assert_eq!(with_model_settings(&r).unwrap(), r);
    }

    #[test]
    fn a_files_cost_head_is_read_from_the_model_folder_and_false_turns_it_off() {
        let d = folder(Some(
            "format = \"wmnav-planner/1\"\n[settings]\ncost_head = \"head.safetensors\"\n",
        ));
        let own = with_model_settings(&spec_with(&d, &[])).unwrap();
        let want = d.join("head.safetensors");
        assert_eq!(own.settings["cost_head"].as_str(), want.to_str());
        let cfg = crate::agent::resolved_wm_config(&spec_with(&d, &[])).unwrap();
        assert_eq!(cfg.cost_head.as_deref(), Some(want.as_path()));
        // The spec's own path stays relative to the working directory.
        let set = with_model_settings(&spec_with(&d, &["cost_head=\"x.safetensors\""])).unwrap();
        assert_eq!(set.settings["cost_head"].as_str(), Some("x.safetensors"));
        // false restores the paper's cost; true names no file.
        let off = crate::agent::resolved_wm_config(&spec_with(&d, &["cost_head=false"])).unwrap();
        assert_eq!(off.cost_head, None);
        let e = crate::agent::resolved_wm_config(&spec_with(&d, &["cost_head=true"]))
            .unwrap_err()
            .to_string();
        assert!(e.contains("names no file"), "{e}");
    }

    #[test]
    fn a_bad_file_is_refused_naming_the_file_and_the_fix() {
        for (text, says) in [
            ("[settings]\nstop = false\n", "format"),
            (
                "format = \"wmnav-planner/1\"\nstop = false\n",
                "unknown key \"stop\"",
            ),
            (
                "format = \"wmnav-planner/1\"\n[settings]\nmodel = \"x\"\n",
                "names a model",
            ),
            (
                "format = \"wmnav-planner/1\"\n[settings\n",
                "not valid TOML",
            ),
        ] {
            let d = folder(Some(text));
            let e = with_model_settings(&spec_with(&d, &[]))
                .unwrap_err()
                .to_string();
            assert!(
                e.contains(PLANNER_FILE) && e.contains(says),
                "{text:?}: {e}"
            );
        }
    }
}
