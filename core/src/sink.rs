//! Message streams: the [`Sink`] every consumer of a run's messages implements (a
//! recorder, the figure series, nothing). A sink only takes data: time, stopping and
//! progress belong to the runtime ([`crate::runtime`]). Drivers, the recorder and replay all
//! meet here, and none of them imports another.

use formlog_schemas::Message;
use std::path::PathBuf;

/// A sink could not take a message; names the file and keeps the cause.
#[derive(Debug, thiserror::Error)]
#[error("{}", describe(.path, .source.as_ref()))]
pub struct SinkError {
    /// The file being written (the name the user gave, not a temporary one); empty when
    /// the message was refused before any file ([`crate::finite::Guarded`]).
    pub path: PathBuf,
    /// Why (an I/O error, an MCAP writer error).
    #[source]
    pub source: Box<dyn std::error::Error + Send + Sync>,
}

fn describe(path: &std::path::Path, source: &(dyn std::error::Error + Send + Sync)) -> String {
    if path.as_os_str().is_empty() {
        source.to_string()
    } else {
        format!("{}: cannot write: {source}", path.display())
    }
}

/// Where a run's messages go. `log_time` is when the Centre received or emitted the
/// message (run time); `publish_time` the sender's stamp.
pub trait Sink {
    /// Takes one message.
    fn record(&mut self, log_time_ns: u64, publish_time_ns: u64, message: &Message) -> Result<(), SinkError>;
    /// False when the sink only wants the Centre's messages (so replay without output
    /// skips decoding the world's).
    fn wants_world(&self) -> bool {
        true
    }
}

/// A sink that keeps nothing.
pub struct NullSink;

impl Sink for NullSink {
    fn record(&mut self, _: u64, _: u64, _: &Message) -> Result<(), SinkError> {
        Ok(())
    }
    fn wants_world(&self) -> bool {
        false
    }
}
