//! `results.jsonl`: one scored episode per line, appended and flushed as each
//! episode ends, so that an interrupted run loses at most the line being written.

use std::io::Write;
use std::path::{Path, PathBuf};

use crate::episode::EpisodeResult;

/// A results file that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum ResultsFileError {
    /// Unreadable.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// Cause.
        source: std::io::Error,
    },
    /// A line in the middle is not a result.
    #[error("{}:{line}: not an episode result ({message}); the file was edited or mixes runs: move it away to start over", path.display())]
    Corrupt {
        /// The file.
        path: PathBuf,
        /// 1-based line.
        line: usize,
        /// Parser message.
        message: String,
    },
    /// The same episode twice.
    #[error("{}:{line}: episode {scene}/{episode} seed {seed} appears twice", path.display())]
    Duplicate {
        /// The file.
        path: PathBuf,
        /// 1-based line.
        line: usize,
        /// Scene.
        scene: String,
        /// Episode.
        episode: String,
        /// Seed.
        seed: u64,
    },
}

fn parse(
    path: &Path,
    text: &str,
    tolerate_torn_tail: bool,
) -> Result<(Vec<EpisodeResult>, bool), ResultsFileError> {
    let lines: Vec<&str> = text.split_inclusive('\n').collect();
    let mut out = Vec::new();
    let mut torn = false;
    let mut seen = std::collections::BTreeSet::new();
    for (i, raw) in lines.iter().enumerate() {
        let line = raw.trim();
        if line.is_empty() {
            continue;
        }
        match serde_json::from_str::<EpisodeResult>(line) {
            Ok(r) => {
                if !seen.insert(r.key()) {
                    let (scene, episode, seed) = r.key();
                    return Err(ResultsFileError::Duplicate {
                        path: path.to_path_buf(),
                        line: i + 1,
                        scene,
                        episode,
                        seed,
                    });
                }
                out.push(r);
            }
            // The last line of an interrupted run may be cut short.
            Err(_) if tolerate_torn_tail && i + 1 == lines.len() && !raw.ends_with('\n') => {
                torn = true
            }
            Err(e) => {
                return Err(ResultsFileError::Corrupt {
                    path: path.to_path_buf(),
                    line: i + 1,
                    message: e.to_string(),
                })
            }
        }
    }
    Ok((out, torn))
}

/// Reads a finished results file.
pub fn read_results(path: &Path) -> Result<Vec<EpisodeResult>, ResultsFileError> {
    let text = std::fs::read_to_string(path).map_err(|source| ResultsFileError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    Ok(parse(path, &text, false)?.0)
}

/// Reads the results of an earlier, possibly interrupted run (none if there
/// is no file) and drops a torn last line, rewriting the file without it.
pub fn recover(path: &Path) -> Result<Vec<EpisodeResult>, ResultsFileError> {
    if !path.exists() {
        return Ok(Vec::new());
    }
    let io = |source| ResultsFileError::Io {
        path: path.to_path_buf(),
        source,
    };
    let text = std::fs::read_to_string(path).map_err(io)?;
    let (results, torn) = parse(path, &text, true)?;
    if torn {
        let keep = &text[..text.rfind('\n').map_or(0, |i| i + 1)];
        let tmp = path.with_extension("jsonl.tmp");
        std::fs::write(&tmp, keep).map_err(io)?;
        std::fs::rename(&tmp, path).map_err(io)?;
    }
    Ok(results)
}

/// Appends results one line at a time.
pub struct Appender {
    file: std::fs::File,
}

impl Appender {
    /// Opens (creating) the file for appending.
    pub fn open(path: &Path) -> anyhow::Result<Self> {
        let file = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(path)
            .map_err(|source| ResultsFileError::Io {
                path: path.to_path_buf(),
                source,
            })?;
        Ok(Appender { file })
    }

    /// Writes one result line and flushes it to the OS.
    pub fn append(&mut self, r: &EpisodeResult) -> anyhow::Result<()> {
        let mut line = serde_json::to_string(r)?;
        line.push('\n');
        self.file.write_all(line.as_bytes())?;
        self.file.flush()?;
        Ok(())
    }
}
