//! The CLI's progress reports: one style for every long command, on stderr.
//! Libraries report through `wmnav::progress` tasks; this sink shows them,
//! as an indicatif bar on a terminal, and as a plain line at most every
//! [`LINE_EVERY`] when stderr is a file or a pipe (a run under `nohup`, a CI
//! log), where a bar would draw nothing.

use std::io::IsTerminal;
use std::sync::Mutex;
use std::time::{Duration, Instant};

use indicatif::{ProgressBar, ProgressStyle};
use wmnav::progress::{ProgressSink, TaskSink};

/// Shows every library task: a bar on a terminal, lines otherwise.
pub struct Bars {
    lines: bool,
}

impl Bars {
    /// Bars when stderr is a terminal, lines when it is not.
    pub fn for_stderr() -> Self {
        Bars {
            lines: !std::io::stderr().is_terminal(),
        }
    }
}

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

/// How often a task without a terminal prints its line.
pub const LINE_EVERY: Duration = Duration::from_secs(30);

/// A task reported as lines: `progress: 213/400 trajectories (53 %), 12:05
/// elapsed, eta 10:40; <message>`, the first after [`LINE_EVERY`], then at
/// most one per [`LINE_EVERY`] (the commands print their own summary at the
/// end, so a short task prints nothing).
struct Line {
    total: u64,
    unit: String,
    start: Instant,
    state: Mutex<LineState>,
}

struct LineState {
    done: u64,
    last: Instant,
    message: String,
}

impl Line {
    fn update(&self, change: impl FnOnce(&mut LineState)) {
        let mut s = self.state.lock().unwrap_or_else(|e| e.into_inner());
        change(&mut s);
        let now = Instant::now();
        if now.duration_since(s.last) >= LINE_EVERY {
            s.last = now;
            eprintln!(
                "{}",
                line_text(
                    s.done,
                    self.total,
                    &self.unit,
                    now.duration_since(self.start),
                    &s.message
                )
            );
        }
    }
}

impl TaskSink for Line {
    fn advance(&self, n: u64) {
        self.update(|s| s.done += n);
    }
    fn position(&self, done: u64) {
        self.update(|s| s.done = done);
    }
    fn message(&self, text: String) {
        self.update(|s| s.message = text);
    }
}

fn clock(d: Duration) -> String {
    let s = d.as_secs();
    if s >= 3600 {
        format!("{}:{:02}:{:02}", s / 3600, s / 60 % 60, s % 60)
    } else {
        format!("{}:{:02}", s / 60, s % 60)
    }
}

/// One progress line: done of total with the share, the time elapsed, the
/// time left at the rate so far (once something is done), and the task's
/// message if it has one.
fn line_text(done: u64, total: u64, unit: &str, elapsed: Duration, message: &str) -> String {
    let mut text = format!("progress: {done}/{total} {unit}");
    if let Some(share) = (done.min(total) * 100).checked_div(total) {
        text += &format!(" ({share} %)");
    }
    text += &format!(", {} elapsed", clock(elapsed));
    if done > 0 && done < total {
        let left = elapsed.mul_f64((total - done) as f64 / done as f64);
        text += &format!(", eta {}", clock(left));
    }
    if !message.is_empty() {
        text += &format!("; {message}");
    }
    text
}

impl ProgressSink for Bars {
    fn open(&self, total: u64, unit: &str) -> Box<dyn TaskSink> {
        if self.lines {
            let now = Instant::now();
            return Box::new(Line {
                total,
                unit: unit.to_string(),
                start: now,
                state: Mutex::new(LineState {
                    done: 0,
                    last: now,
                    message: String::new(),
                }),
            });
        }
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_line_says_how_far_how_long_and_how_long_left() {
        assert_eq!(
            line_text(
                100,
                400,
                "trajectories",
                Duration::from_secs(125),
                "outdoor-3"
            ),
            "progress: 100/400 trajectories (25 %), 2:05 elapsed, eta 6:15; outdoor-3"
        );
        // Nothing done yet: no rate, so no eta; long runs show hours.
        assert_eq!(
            line_text(0, 9006, "steps", Duration::from_secs(3725), ""),
            "progress: 0/9006 steps (0 %), 1:02:05 elapsed"
        );
        // Done, or an unknown total: no eta and no nonsense share.
        assert_eq!(
            line_text(5, 5, "episodes", Duration::from_secs(10), ""),
            "progress: 5/5 episodes (100 %), 0:10 elapsed"
        );
        assert_eq!(
            line_text(3, 0, "windows", Duration::from_secs(1), "x"),
            "progress: 3/0 windows, 0:01 elapsed; x"
        );
    }
}
