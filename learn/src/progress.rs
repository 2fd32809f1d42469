//! The one progress-bar style of every long command (on stderr; hidden when
//! a library caller asks for no progress).

use indicatif::{ProgressBar, ProgressStyle};

/// A bar over `total` items called `unit` (`steps`, `trajectories`); `extra`
/// goes between the count and the eta (e.g. `{per_sec}, `).
pub fn bar(total: u64, unit: &str, extra: &str, visible: bool) -> ProgressBar {
    let bar = if visible {
        ProgressBar::new(total)
    } else {
        ProgressBar::hidden()
    };
    bar.set_style(
        ProgressStyle::with_template(&format!(
            "{{elapsed_precise}} [{{bar:30}}] {{pos}}/{{len}} {unit}, {extra}eta {{eta}} {{msg}}"
        ))
        .expect("valid template")
        .progress_chars("=> "),
    );
    bar
}
