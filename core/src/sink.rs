//! Message streams: the [`Sink`] every consumer of a run implements (a recorder, a
//! progress display, the figure series), and [`Metered`], which counts the run's metrics
//! once on the way through. Drivers, the recorder and replay all meet here, and none of
//! them imports another.

use crate::analysis::metrics::{MetricsAccumulator, RunMetrics};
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
    /// Run time reached `now_ns` (called once per Δ); for progress displays.
    fn progress(&mut self, _now_ns: u64) {}
    /// False when the sink only wants the Centre's messages (so replay without output
    /// skips decoding the world's).
    fn wants_world(&self) -> bool {
        true
    }
    /// True to stop the run early (Ctrl-C); checked at every grid instant, the run then
    /// ends before that instant as if its duration were reached.
    fn should_stop(&self) -> bool {
        false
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

/// Counts the run's metrics from every message passed on to `inner`: the one place they
/// are accumulated.
pub struct Metered<'a> {
    inner: &'a mut dyn Sink,
    metrics: MetricsAccumulator,
}

impl<'a> Metered<'a> {
    /// Wraps a sink.
    pub fn new(inner: &'a mut dyn Sink) -> Self {
        Metered { inner, metrics: MetricsAccumulator::new() }
    }
    /// The metrics of everything recorded so far.
    pub fn metrics(&self) -> RunMetrics {
        self.metrics.finish()
    }
}

impl Sink for Metered<'_> {
    fn record(&mut self, log_time_ns: u64, publish_time_ns: u64, message: &Message) -> Result<(), SinkError> {
        self.metrics.add(message);
        self.inner.record(log_time_ns, publish_time_ns, message)
    }
    fn progress(&mut self, now_ns: u64) {
        self.inner.progress(now_ns)
    }
    fn wants_world(&self) -> bool {
        self.inner.wants_world()
    }
    fn should_stop(&self) -> bool {
        self.inner.should_stop()
    }
}
