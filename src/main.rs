//! The `wmnav` command line: parses flags, runs a command, maps failures to
//! exit codes (2 for bad input, 1 for anything else).

mod cli;

use std::process::ExitCode;

use clap::Parser;

/// mimalloc instead of the system allocator: candle allocates a fresh buffer
/// for every tensor op, and glibc's malloc returns the large ones to the OS
/// each time (mmap, page faults on reuse). DINO training runs 40 % faster
/// with mimalloc, same numbers (docs/benchmarks.md).
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn main() -> ExitCode {
    // Mesa's Vulkan loader asks libwayland for a display, which complains on
    // stderr when XDG_RUNTIME_DIR is unset (headless machines, CI). We never
    // use a display; point it at the temp dir to keep the output clean.
    if std::env::var_os("XDG_RUNTIME_DIR").is_none() {
        std::env::set_var("XDG_RUNTIME_DIR", std::env::temp_dir());
    }
    // Libraries never print: they log (`log`), and the CLI shows this
    // crate's records on stderr (other crates' records, e.g. wgpu's, are not shown).
    log::set_logger(&STDERR_LOGGER).expect("the only logger");
    log::set_max_level(log::LevelFilter::Info);
    // Libraries report progress through tasks; the CLI draws them as bars
    // (plain lines every 30 s when stderr is not a terminal).
    wmnav::progress::install(std::sync::Arc::new(cli::progress_bars::Bars::for_stderr()));
    let args = cli::Cli::parse();
    match cli::run(args) {
        Ok(code) => code,
        Err(err) => {
            eprintln!("error: {}", error_message(&err));
            if cli::is_input_error(&err) {
                ExitCode::from(2)
            } else {
                ExitCode::from(1)
            }
        }
    }
}

/// Prints the `wmnav` crates' log records on stderr, as plain lines
/// (warnings prefixed).
struct StderrLogger;

static STDERR_LOGGER: StderrLogger = StderrLogger;

impl log::Log for StderrLogger {
    fn enabled(&self, m: &log::Metadata<'_>) -> bool {
        m.target().starts_with("wmnav") && m.level() <= log::Level::Info
    }
    fn log(&self, r: &log::Record<'_>) {
        if self.enabled(r.metadata()) {
            match r.level() {
                log::Level::Error | log::Level::Warn => eprintln!("warning: {}", r.args()),
                _ => eprintln!("{}", r.args()),
            }
        }
    }
    fn flush(&self) {}
}

/// The error and its causes in one line, each cause once: a cause whose text
/// an outer message already quotes (typed errors often print their source)
/// is not repeated.
fn error_message(err: &anyhow::Error) -> String {
    let mut msg = String::new();
    for cause in err.chain() {
        let text = cause.to_string();
        if msg.is_empty() {
            msg = text;
        } else if !msg.contains(&text) {
            msg.push_str(": ");
            msg.push_str(&text);
        }
    }
    msg
}
