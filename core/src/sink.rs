//! Message streams: the [`Sink`] every consumer of a run's messages implements (a
//! recorder, the figure series, nothing). A sink only takes data: time, stopping and
//! progress belong to the runtime ([`crate::runtime`]). Drivers, the recorder and replay all
//! meet here, and none of them imports another.

use formlog_schemas::Message;
use std::path::PathBuf;

/// A sink could not take a message; names the file and keeps the cause. With a file it
/// displays as `FILE: cannot write` and the cause is its source; without one (a message
/// refused before any file) it is transparent: the cause's own text and source.
#[derive(Debug)]
pub struct SinkError {
    /// The file being written (the name the user gave, not a temporary one); empty when
    /// the message was refused before any file ([`crate::runtime::Metered`], the guard in front of every run's sink).
    pub path: PathBuf,
    /// Why (an I/O error, an MCAP writer error, a [`crate::finite::NonFinite`]).
    pub source: Box<dyn std::error::Error + Send + Sync>,
}

impl std::fmt::Display for SinkError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.path.as_os_str().is_empty() {
            self.source.fmt(f)
        } else {
            write!(f, "{}: cannot write", self.path.display())
        }
    }
}

impl std::error::Error for SinkError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        if self.path.as_os_str().is_empty() {
            self.source.source()
        } else {
            Some(&*self.source)
        }
    }
}

/// The system refused to write a recording's file: no space left on the device, an I/O
/// error, a file-size limit. Whatever was written before stays in the file: the chunks
/// closed before the failure are whole, and `formlog recover` salvages them. Its text is the
/// OS reason alone (the file is named by the [`SinkError`] around it).
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct WriteFailed(pub std::io::Error);

impl WriteFailed {
    /// The first [`WriteFailed`] among `err` and its sources: whether a chain of errors
    /// ends in the disk refusing a write, and the OS error that refused it.
    pub fn find<'e>(err: &'e (dyn std::error::Error + 'static)) -> Option<&'e WriteFailed> {
        std::iter::successors(Some(err), |e| e.source()).find_map(|e| e.downcast_ref::<WriteFailed>())
    }
}

impl SinkError {
    /// This error again, for the calls after the one it was returned to (a recorder's
    /// thread stops at its first error, so every later message meets the same one): the
    /// same file and the same text, and still a [`WriteFailed`] when it was one.
    pub fn repeated(&self) -> SinkError {
        let source: Box<dyn std::error::Error + Send + Sync> = match WriteFailed::find(&*self.source) {
            Some(w) => Box::new(WriteFailed(std::io::Error::new(w.0.kind(), w.0.to_string()))),
            None => std::iter::successors(Some(&*self.source as &(dyn std::error::Error + 'static)), |e| {
                e.source()
            })
            .map(|e| e.to_string())
            .collect::<Vec<_>>()
            .join(": ")
            .into(),
        };
        SinkError { path: self.path.clone(), source }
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
    /// Waits until every message handed over is written (a sink on another thread drains
    /// it), then passes the call on to the sink behind it, so a stack flushes in order. The
    /// first error of any layer comes back. Nothing is recorded after it.
    fn finish(&mut self) -> Result<(), SinkError> {
        Ok(())
    }
}

/// A borrowed sink is a sink: a layer may hold the next one by reference.
impl<S: Sink + ?Sized> Sink for &mut S {
    fn record(&mut self, log_time_ns: u64, publish_time_ns: u64, message: &Message) -> Result<(), SinkError> {
        (**self).record(log_time_ns, publish_time_ns, message)
    }
    fn wants_world(&self) -> bool {
        (**self).wants_world()
    }
    fn finish(&mut self) -> Result<(), SinkError> {
        (**self).finish()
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
