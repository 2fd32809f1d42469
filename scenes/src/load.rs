//! Reading scene files: TOML syntax and type errors with file:line:column,
//! then semantic validation whose problems are located in the same file.

use std::fmt;
use std::path::{Path, PathBuf};

use toml::de::{DeTable, DeValue};

use crate::problem::{ItemPath, Problem, Segment};
use crate::scene::{Scene, SCENE_FORMAT};
use crate::validate::{validate, ValidateConfig};

/// A place in a text file, both 1-based.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Location {
    /// Line, from 1.
    pub line: usize,
    /// Column in characters, from 1.
    pub column: usize,
}

impl Location {
    /// The location of a byte offset in `text`.
    pub fn of_offset(text: &str, offset: usize) -> Self {
        let offset = offset.min(text.len());
        let before = &text[..offset];
        let line = before.matches('\n').count() + 1;
        let line_start = before.rfind('\n').map_or(0, |i| i + 1);
        Location {
            line,
            column: text[line_start..offset].chars().count() + 1,
        }
    }
}

/// A validation problem with its place in the file.
#[derive(Clone, Debug, PartialEq)]
pub struct LocatedProblem {
    /// What is wrong.
    pub problem: Problem,
    /// Where the offending element is written.
    pub location: Location,
}

/// Why a scene file could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum LoadSceneError {
    /// The file could not be read.
    #[error("{}: cannot read the scene file: {source}", file.display())]
    Io {
        /// The file.
        file: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// TOML syntax error, wrong type, missing or unknown field.
    #[error("{}:{}:{}: {message}", file.display(), location.line, location.column)]
    Syntax {
        /// The file.
        file: PathBuf,
        /// Where.
        location: Location,
        /// The parser's message plus a hint.
        message: String,
    },
    /// The file parsed but describes an invalid scene.
    #[error("{}", InvalidDisplay { file, problems })]
    Invalid {
        /// The file.
        file: PathBuf,
        /// Every problem found, in file order.
        problems: Vec<LocatedProblem>,
    },
}

struct InvalidDisplay<'a> {
    file: &'a Path,
    problems: &'a [LocatedProblem],
}

impl fmt::Display for InvalidDisplay<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, lp) in self.problems.iter().enumerate() {
            if i > 0 {
                writeln!(f)?;
            }
            write!(
                f,
                "{}:{}:{}: {}: {}\n    fix: {}",
                self.file.display(),
                lp.location.line,
                lp.location.column,
                lp.problem.path,
                lp.problem.message,
                lp.problem.fix
            )?;
        }
        Ok(())
    }
}

/// Reads, parses and validates a scene file.
pub fn load_scene(path: &Path, config: &ValidateConfig) -> Result<Scene, LoadSceneError> {
    let text = std::fs::read_to_string(path).map_err(|source| LoadSceneError::Io {
        file: path.to_path_buf(),
        source,
    })?;
    parse_scene(&text, path, config)
}

/// Parses and validates scene text; `file` names it in messages.
pub fn parse_scene(
    text: &str,
    file: &Path,
    config: &ValidateConfig,
) -> Result<Scene, LoadSceneError> {
    let syntax = |location: Location, message: String| LoadSceneError::Syntax {
        file: file.to_path_buf(),
        location,
        message,
    };
    let doc = DeTable::parse(text).map_err(|e| {
        let at = e.span().map_or(Location { line: 1, column: 1 }, |s| {
            Location::of_offset(text, s.start)
        });
        syntax(at, format!("TOML syntax error: {}", e.message().trim()))
    })?;
    let root_start = doc.span().start;
    let tree = DeValue::Table(doc.into_inner());
    // Check the version first: another version's fields would only confuse the reader.
    match tree.get("format") {
        None => {
            return Err(syntax(
                Location { line: 1, column: 1 },
                format!("missing `format` key: start the file with format = \"{SCENE_FORMAT}\""),
            ))
        }
        Some(v) if v.get_ref().as_str() != Some(SCENE_FORMAT) => {
            return Err(syntax(
                Location::of_offset(text, v.span().start),
                format!("unsupported scene format: this wmnav reads format = \"{SCENE_FORMAT}\""),
            ))
        }
        Some(_) => {}
    }
    let scene: Scene = toml::from_str(text).map_err(|e| {
        let at = e.span().map_or(Location { line: 1, column: 1 }, |s| {
            Location::of_offset(text, s.start)
        });
        syntax(at, type_error_message(e.message()))
    })?;
    let problems = validate(&scene, config);
    if problems.is_empty() {
        return Ok(scene);
    }
    let problems = problems
        .into_iter()
        .map(|problem| {
            let offset = span_of(&tree, &problem.path, root_start);
            LocatedProblem {
                location: Location::of_offset(text, offset),
                problem,
            }
        })
        .collect();
    Err(LoadSceneError::Invalid {
        file: file.to_path_buf(),
        problems,
    })
}

fn type_error_message(msg: &str) -> String {
    let msg = msg.trim();
    let hint = if msg.starts_with("unknown field") {
        "; check the spelling against docs/scene-format.md"
    } else if msg.starts_with("missing field") {
        "; add it (see docs/scene-format.md)"
    } else if msg.starts_with("invalid type: map") {
        "; a key written after a [table] header belongs to that table: put top-level lists such as walls = [...] above the first header"
    } else if msg.starts_with("invalid type") {
        "; numbers are floats like 1.0 or 1, poses are { x = .., y = .., yaw_deg = .. }"
    } else {
        ""
    };
    format!("{msg}{hint}")
}

/// Byte offset of the deepest element of `path` written in the document.
fn span_of(root: &DeValue<'_>, path: &ItemPath, root_start: usize) -> usize {
    let mut node = root;
    let mut offset = root_start;
    for seg in &path.0 {
        let next = match seg {
            Segment::Key(k) => node.get(k.as_str()),
            Segment::Index(i) => node.get(*i),
        };
        match next {
            Some(v) => {
                offset = v.span().start;
                node = v.get_ref();
            }
            None => break,
        }
    }
    offset
}
