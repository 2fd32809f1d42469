//! A request to stop a long run early, set from outside the loop (the
//! CLI's Ctrl-C handler) and read by the loop between steps.
//!
//! Process-wide, as the signal that sets it is: a training loop that sees
//! it saves a checkpoint at the step it has reached and returns, so a run
//! stopped by hand loses nothing and continues with `--resume`.

use std::sync::atomic::{AtomicBool, Ordering};

static REQUESTED: AtomicBool = AtomicBool::new(false);

/// Asks every loop that checks [`requested`] to stop after its current
/// step; returns whether a stop had already been asked for.
pub fn request() -> bool {
    REQUESTED.swap(true, Ordering::SeqCst)
}

/// Whether a stop has been asked for.
pub fn requested() -> bool {
    REQUESTED.load(Ordering::SeqCst)
}
