//! Exit codes and how errors map to them.

use formlog_core::config::ConfigError;
use formlog_core::controller::trigger::UnknownStrategy;
use formlog_core::recording::LogError;

/// Documented exit codes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum Code {
    /// Success; for diff and replay: identical.
    Ok = 0,
    /// Differences found (diff, replay); also an unexpected failure.
    Different = 1,
    /// Usage or input error.
    Input = 2,
    /// Finished with data loss (recover).
    Lossy = 3,
    /// Stopped by Ctrl-C (the output is valid but ends early).
    Interrupted = 130,
}

/// An input error raised by the CLI itself (a bad flag value, a file that cannot be used).
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct InputError(pub String);

/// The exit code for an error: input errors anywhere in the chain give 2.
pub fn code_of(err: &anyhow::Error) -> Code {
    for cause in err.chain() {
        if cause.is::<ConfigError>() || cause.is::<UnknownStrategy>() || cause.is::<InputError>() {
            return Code::Input;
        }
        if let Some(e) = cause.downcast_ref::<formlog_core::recording::replay::ResimulationError>() {
            return match e {
                formlog_core::recording::replay::ResimulationError::Sink(_) => Code::Different,
                formlog_core::recording::replay::ResimulationError::Log(l) if !l.is_input_error() => {
                    Code::Different
                }
                _ => Code::Input,
            };
        }
        if let Some(e) = cause.downcast_ref::<LogError>() {
            return if e.is_input_error() { Code::Input } else { Code::Different };
        }
    }
    Code::Different
}

/// The error and its causes on one line.
pub fn one_line(err: &anyhow::Error) -> String {
    let parts: Vec<String> = err.chain().map(|c| c.to_string()).collect();
    let mut out: Vec<String> = Vec::new();
    for p in parts {
        if !out.iter().any(|o| o.contains(&p)) {
            out.push(p);
        }
    }
    out.join(": ").replace('\n', " ")
}
