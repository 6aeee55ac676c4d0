//! Shared output helpers: stdout that reports its errors, progress bars.

use indicatif::{ProgressBar, ProgressStyle};
use std::io::{IsTerminal, Write};

/// A progress bar on stderr when it is a terminal (never in --json mode); hidden otherwise.
pub(crate) fn progress_bar(len: u64, what: &str, json: bool) -> ProgressBar {
    if json || !std::io::stderr().is_terminal() {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::new(len);
    bar.set_style(
        ProgressStyle::with_template("{msg} [{bar:40}] {pos}/{len} ({eta})")
            .expect("valid template")
            .progress_chars("=> "),
    );
    bar.set_message(what.to_string());
    bar
}

/// A write to stdout failed (closed pipe, full disk). Carried inside the `io::Error` of the
/// failed write so `main` can tell it from a failing output file.
#[derive(Debug, thiserror::Error)]
#[error("stdout: {0}")]
pub(crate) struct StdoutError(std::io::Error);

/// Locked stdout whose errors are [`StdoutError`]s.
pub(crate) struct Stdout(std::io::StdoutLock<'static>);

/// Stdout, locked, for a streaming writer (wrap it in a `BufWriter` for many small writes).
pub(crate) fn stdout() -> Stdout {
    Stdout(std::io::stdout().lock())
}

fn tagged(e: std::io::Error) -> std::io::Error {
    std::io::Error::new(e.kind(), StdoutError(e))
}

impl Write for Stdout {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.0.write(buf).map_err(tagged)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        self.0.flush().map_err(tagged)
    }
}

/// Writes formatted text to stdout and flushes it, returning the error instead of panicking
/// as `print!` does; the macros [`out!`](crate::out) and [`outln!`](crate::outln) call it.
pub(crate) fn print(args: std::fmt::Arguments<'_>) -> std::io::Result<()> {
    let mut out = stdout();
    out.write_fmt(args)?;
    out.flush()
}

/// The stdout failure behind `err`, if a write to stdout is what failed.
pub(crate) fn stdout_failure(err: &anyhow::Error) -> Option<&std::io::Error> {
    err.chain().find_map(|c| {
        let io = c.downcast_ref::<std::io::Error>()?;
        io.get_ref().and_then(|inner| inner.downcast_ref::<StdoutError>()).map(|s| &s.0)
    })
}

/// `print!` that returns an `io::Result` (use with `?`).
#[macro_export]
macro_rules! out {
    ($($arg:tt)*) => { $crate::output::print(format_args!($($arg)*)) };
}

/// `println!` that returns an `io::Result` (use with `?`).
#[macro_export]
macro_rules! outln {
    ($($arg:tt)*) => { $crate::output::print(format_args!("{}\n", format_args!($($arg)*))) };
}
