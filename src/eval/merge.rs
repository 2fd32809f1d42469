//! `wmnav merge`: combines the folders of independent shards into one run,
//! refusing duplicate episodes, missing episodes and mismatched settings
//! (modelled on the CARLA leaderboard's merge of statistics).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::Context;

use super::{picture_dir, read_results, write_reports, RunManifest};
use crate::episode::EpisodeResult;
use crate::input_error::InputError;
use crate::suite::Shard;

/// Merges shard folders into `out`; returns the merged results.
pub fn merge(dirs: &[PathBuf], out: &Path) -> anyhow::Result<super::Evaluation> {
    if dirs.is_empty() {
        return Err(InputError("give at least one run folder to merge".into()).into());
    }
    let same = |a: &Path, b: &Path| match (a.canonicalize(), b.canonicalize()) {
        (Ok(x), Ok(y)) => x == y,
        _ => a == b,
    };
    if let Some(d) = dirs.iter().find(|d| same(d, out)) {
        return Err(InputError(format!(
            "--out {} is one of the folders to merge ({}): merging would overwrite its results; choose a new folder",
            out.display(),
            d.display()
        ))
        .into());
    }
    let mut first: Option<(PathBuf, RunManifest)> = None;
    let mut by_key: BTreeMap<(String, String, u64), (PathBuf, EpisodeResult)> = BTreeMap::new();
    let mut pictures = false;
    for dir in dirs {
        let manifest = RunManifest::read(dir)?.ok_or_else(|| {
            InputError(format!(
                "{}: no run.json: not a wmnav eval folder",
                dir.display()
            ))
        })?;
        if let Some((d0, m0)) = &first {
            let same = RunManifest {
                shard: m0.shard,
                ..manifest.clone()
            } == *m0;
            if !same {
                let what = if m0.suite != manifest.suite {
                    format!("suite {:?} vs {:?}", m0.suite, manifest.suite)
                } else if m0.agent != manifest.agent {
                    format!("agent {:?} vs {:?}", m0.agent.name, manifest.agent.name)
                } else {
                    "episode settings or suite contents".to_string()
                };
                return Err(InputError(format!(
                    "{} and {} were run with different settings: {what}",
                    d0.display(),
                    dir.display()
                ))
                .into());
            }
        } else {
            first = Some((dir.clone(), manifest.clone()));
        }
        let results = read_results(&dir.join("results.jsonl"))?;
        pictures |= dir.join("episodes").exists();
        for r in results {
            if let Some((other, _)) = by_key.get(&r.key()) {
                return Err(InputError(format!(
                    "episode {}/{} seed {} is in both {} and {}",
                    r.scene,
                    r.episode,
                    r.seed,
                    other.display(),
                    dir.display()
                ))
                .into());
            }
            by_key.insert(r.key(), (dir.clone(), r));
        }
    }
    let (_, manifest) = first.expect("at least one folder");
    let missing: Vec<String> = manifest
        .suite_runs
        .iter()
        .filter(|k| !by_key.contains_key(*k))
        .map(|(s, e, seed)| format!("{s}/{e} seed {seed}"))
        .collect();
    if !missing.is_empty() {
        let shown: Vec<&str> = missing.iter().take(10).map(String::as_str).collect();
        return Err(InputError(format!(
            "{} of {} episodes are missing (not finished, or a shard not given): {}{}",
            missing.len(),
            manifest.suite_runs.len(),
            shown.join(", "),
            if missing.len() > 10 { ", ..." } else { "" }
        ))
        .into());
    }
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    let merged = RunManifest {
        shard: Shard::ALL,
        ..manifest
    };
    std::fs::write(out.join("run.json"), serde_json::to_string_pretty(&merged)?)?;
    let mut lines = String::new();
    let mut results = Vec::new();
    for key in &merged.suite_runs {
        let (dir, r) = &by_key[key];
        lines.push_str(&serde_json::to_string(r)?);
        lines.push('\n');
        let src = picture_dir(dir, &r.scene, &r.episode, r.seed);
        if src.exists() {
            let dst = picture_dir(out, &r.scene, &r.episode, r.seed);
            std::fs::create_dir_all(&dst)?;
            for f in std::fs::read_dir(&src)? {
                let f = f?;
                std::fs::copy(f.path(), dst.join(f.file_name()))?;
            }
        }
        results.push(r.clone());
    }
    std::fs::write(out.join("results.jsonl"), lines)?;
    let report = write_reports(out, &merged, &results, pictures)?;
    Ok(super::Evaluation { results, report })
}
