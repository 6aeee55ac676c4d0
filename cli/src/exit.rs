//! Exit codes, as README.md's table and `formlog --help` state them (tests/exit_codes.rs
//! checks all three agree with the binary). Every failure is [`Code::Error`], whatever its
//! cause (usage, input, I/O); 1 is only ever "differences found", which is not an error.

/// Documented exit codes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub(crate) enum Code {
    /// Success; for replay, diff and golden check: identical (or equivalent); for recover:
    /// nothing lost.
    Ok = 0,
    /// Differences found (replay, diff, golden check), and nothing else.
    Different = 1,
    /// Any error: usage, input, I/O (one line on stderr names the input); for recover:
    /// not one complete message could be salvaged (no output is left).
    Error = 2,
    /// Finished with data loss: recover salvaged only part of the recording.
    Lossy = 3,
    /// A capture ended early because every camera or every robot fell silent for over 3 s:
    /// the robots were sent stops and the recording is valid up to there.
    DevicesLost = 4,
    /// An untrusted prediction: `compare` or `replay` of a field recording, with
    /// `--require-fit`, whose calibrated world failed its checks (the prediction is still
    /// printed, marked untrusted with its reasons).
    Untrusted = 5,
    /// Stopped by Ctrl-C, SIGTERM or SIGHUP (`record`: the output is valid but ends early;
    /// other verbs remove their unfinished outputs).
    Interrupted = 130,
}

/// An input error raised by the CLI itself (a bad flag value, a file that cannot be used).
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub(crate) struct InputError(pub String);

/// True for a closed pipe (the reader went away).
pub(crate) fn is_broken_pipe(e: &std::io::Error) -> bool {
    e.kind() == std::io::ErrorKind::BrokenPipe
}

/// The error and its causes on one line: see [`causes_line`].
pub(crate) fn one_line(err: &anyhow::Error) -> String {
    causes_line(err.as_ref())
}

/// An error and each of its sources, joined by `: ` on one line. Every error says only its
/// own part (a `source` is never repeated in its Display), so each cause appears once.
/// mcap's generic I/O wrapper ("I/O error from writing, or reading a compression stream")
/// is left out: the OS reason after it says more.
pub(crate) fn causes_line(err: &(dyn std::error::Error + 'static)) -> String {
    std::iter::successors(Some(err), |e| e.source())
        .filter(|c| !matches!(c.downcast_ref::<mcap::McapError>(), Some(mcap::McapError::Io(_))))
        .map(|c| c.to_string())
        .collect::<Vec<_>>()
        .join(": ")
        .replace('\n', " ")
}
