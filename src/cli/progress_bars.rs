//! The CLI's progress bars: one style for every long command, on stderr.
//! Libraries report through `wmnav::progress` tasks; this sink draws them.

use indicatif::{ProgressBar, ProgressStyle};
use wmnav::progress::{ProgressSink, TaskSink};

/// Draws every library task as an indicatif bar.
pub struct Bars;

struct Bar(ProgressBar);

impl TaskSink for Bar {
    fn advance(&self, n: u64) {
        self.0.inc(n);
    }
    fn position(&self, done: u64) {
        self.0.set_position(done);
    }
    fn message(&self, text: String) {
        self.0.set_message(text);
    }
    fn finish(&self) {
        self.0.finish_and_clear();
    }
}

impl ProgressSink for Bars {
    fn open(&self, total: u64, unit: &str) -> Box<dyn TaskSink> {
        let bar = ProgressBar::new(total);
        bar.set_style(
            ProgressStyle::with_template(&format!(
                "{{elapsed_precise}} [{{bar:30}}] {{pos}}/{{len}} {unit}, eta {{eta}} {{msg}}"
            ))
            .expect("valid template")
            .progress_chars("=> "),
        );
        Box::new(Bar(bar))
    }
}
