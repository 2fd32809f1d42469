//! A problem found in a scene: where it is, what is wrong and how to fix it.

use std::fmt;

/// One step of a path into a scene document, like `walls` or `[3]`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Segment {
    /// A table key.
    Key(String),
    /// An array index.
    Index(usize),
}

/// Where in a scene something is, e.g. `episodes[2].goal`.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct ItemPath(pub Vec<Segment>);

impl ItemPath {
    /// The document root.
    pub fn root() -> Self {
        ItemPath(Vec::new())
    }
    /// A top-level key.
    pub fn key(k: &str) -> Self {
        ItemPath(vec![Segment::Key(k.to_string())])
    }
    /// An element of a top-level array, e.g. `walls[3]`.
    pub fn item(k: &str, i: usize) -> Self {
        ItemPath(vec![Segment::Key(k.to_string()), Segment::Index(i)])
    }
    /// This path extended by a key.
    pub fn field(mut self, k: &str) -> Self {
        self.0.push(Segment::Key(k.to_string()));
        self
    }
}

impl fmt::Display for ItemPath {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.0.is_empty() {
            return f.write_str("(file)");
        }
        for (i, s) in self.0.iter().enumerate() {
            match s {
                Segment::Key(k) if i == 0 => write!(f, "{k}")?,
                Segment::Key(k) => write!(f, ".{k}")?,
                Segment::Index(n) => write!(f, "[{n}]")?,
            }
        }
        Ok(())
    }
}

/// A semantic problem of a scene.
#[derive(Clone, Debug, PartialEq)]
pub struct Problem {
    /// The element at fault.
    pub path: ItemPath,
    /// What is wrong, with the offending values.
    pub message: String,
    /// What to change.
    pub fix: String,
}

impl Problem {
    /// A problem at `path`.
    pub fn new(path: ItemPath, message: impl Into<String>, fix: impl Into<String>) -> Self {
        Problem {
            path,
            message: message.into(),
            fix: fix.into(),
        }
    }
}

impl fmt::Display for Problem {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {} (fix: {})", self.path, self.message, self.fix)
    }
}
