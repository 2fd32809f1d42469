//! How long library calls (recording, encoding, training, offline
//! evaluation, suite evaluation) report how far they got. The libraries never
//! draw anything: they open a [`Task`] and advance it; whoever runs them
//! installs a [`ProgressSink`] once per process (the `wmnav` CLI installs its
//! progress bars, one style for every command). Without a sink, or when the
//! caller asked for no progress, a task reports nothing.
//!
//! ```
//! use std::sync::atomic::{AtomicU64, Ordering};
//! use std::sync::Arc;
//! use wmnav_learn::progress::{self, ProgressSink, TaskSink};
//!
//! struct Count(Arc<AtomicU64>);
//! impl TaskSink for Count {
//!     fn advance(&self, n: u64) { self.0.fetch_add(n, Ordering::Relaxed); }
//! }
//! struct Counter(Arc<AtomicU64>);
//! impl ProgressSink for Counter {
//!     fn open(&self, _total: u64, _unit: &str) -> Box<dyn TaskSink> {
//!         Box::new(Count(self.0.clone()))
//!     }
//! }
//! let done = Arc::new(AtomicU64::new(0));
//! progress::install(Arc::new(Counter(done.clone())));
//! let task = progress::task(10, "steps", true);
//! task.inc(3);
//! task.finish_and_clear();
//! assert_eq!(done.load(Ordering::Relaxed), 3);
//! ```

use std::sync::{Arc, RwLock};

/// One running task as a sink sees it. Every method has a do-nothing default.
pub trait TaskSink: Send + Sync {
    /// `n` more items are done.
    fn advance(&self, _n: u64) {}
    /// `done` items are done (a resumed run starts part-way).
    fn position(&self, _done: u64) {}
    /// What the task is doing now (a scene, a loss, an episode's end).
    fn message(&self, _text: String) {}
    /// The task ended (finished or abandoned); the sink may clear its display.
    fn finish(&self) {}
}

/// Opens a [`TaskSink`] for each task a library starts.
pub trait ProgressSink: Send + Sync {
    /// A task over `total` items called `unit` (`steps`, `trajectories`,
    /// `episodes`, `windows`).
    fn open(&self, total: u64, unit: &str) -> Box<dyn TaskSink>;
}

static SINK: RwLock<Option<Arc<dyn ProgressSink>>> = RwLock::new(None);

/// Installs the process's progress sink (replacing any earlier one).
pub fn install(sink: Arc<dyn ProgressSink>) {
    *SINK.write().unwrap_or_else(|e| e.into_inner()) = Some(sink);
}

/// A task of `total` items called `unit`, reported to the installed sink if
/// `visible` (the caller's `progress` option) and a sink is installed.
pub fn task(total: u64, unit: &str, visible: bool) -> Task {
    let sink = if visible {
        SINK.read()
            .unwrap_or_else(|e| e.into_inner())
            .as_ref()
            .map(|s| s.open(total, unit))
    } else {
        None
    };
    Task { sink }
}

/// A running task; cheap to advance whether or not anyone listens.
pub struct Task {
    sink: Option<Box<dyn TaskSink>>,
}

impl Task {
    /// `n` more items are done.
    pub fn inc(&self, n: u64) {
        if let Some(s) = &self.sink {
            s.advance(n);
        }
    }
    /// `done` items are done (a resumed run starts part-way).
    pub fn set_position(&self, done: u64) {
        if let Some(s) = &self.sink {
            s.position(done);
        }
    }
    /// What the task is doing now.
    pub fn set_message(&self, text: impl Into<String>) {
        if let Some(s) = &self.sink {
            s.message(text.into());
        }
    }
    /// The task is over.
    pub fn finish_and_clear(&self) {
        if let Some(s) = &self.sink {
            s.finish();
        }
    }
}
