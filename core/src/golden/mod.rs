//! Golden-log regression: a directory whose `golden.toml` manifest lists entries (a scenario,
//! a strategy, an optional seed and overrides, and a sentence saying what the entry pins),
//! each with its recording `NAME.mcap`. An entry is checked by recording it afresh and
//! diffing the new recording against its golden one: messages, channel schemas and run
//! metadata. The `formlog golden` verbs and the project's own golden tests go through here.

pub(crate) mod check;
pub(crate) mod manifest;

pub use manifest::{append, read_text, scenario_reference};

pub use check::{compare, record, Verdict};
pub use manifest::{Entry, Manifest, MANIFEST};

use std::path::PathBuf;

/// A golden directory or entry that cannot be used. Displays as one line naming the
/// manifest (and the entry and key) or the recording.
#[derive(Debug, thiserror::Error)]
pub enum GoldenError {
    /// The manifest as a whole: unreadable, not TOML, too large, no entries.
    #[error("{path}: {detail}")]
    Manifest {
        /// The manifest file.
        path: PathBuf,
        /// What is wrong and what is allowed.
        detail: String,
    },
    /// One key of one entry.
    #[error("{path}: entry `{entry}`, key `{key}`: {detail}")]
    Entry {
        /// The manifest file.
        path: PathBuf,
        /// The entry's name (or `#N`, 1-based, when it has no usable name).
        entry: String,
        /// The key.
        key: String,
        /// What is wrong and what is allowed.
        detail: String,
    },
    /// A golden or fresh recording cannot be read or written.
    #[error(transparent)]
    Log(#[from] crate::recording::LogError),
    /// The fresh run stopped (a write failed, a value stopped being finite).
    #[error("entry `{entry}`")]
    Run {
        /// The entry's name.
        entry: String,
        /// Why.
        #[source]
        source: crate::sink::SinkError,
    },
}
