//! The one sink stack of every run: simulation, re-execution, resimulation, capture and the
//! emulator's truth all record through a [`RunSink`], which refuses a non-finite number
//! (JSON would write it as `null`), counts the run's metrics, then hands the message to the
//! caller's sink (a recorder, the figure series, nothing). The metrics it counted stay
//! readable when the run fails, so `formlog.end` has one source of counts on every path.

use crate::analysis::metrics::{MetricsAccumulator, RunMetrics};
use crate::finite;
use crate::sink::{Sink, SinkError};
use formlog_schemas::Message;
use std::path::PathBuf;

/// Guard, metrics, then `inner`.
pub struct RunSink<'a> {
    inner: &'a mut dyn Sink,
    metrics: MetricsAccumulator,
}

impl<'a> RunSink<'a> {
    /// The stack in front of `inner`.
    pub fn new(inner: &'a mut dyn Sink) -> Self {
        RunSink { inner, metrics: MetricsAccumulator::new() }
    }

    /// The metrics of every message that got through so far.
    pub fn metrics(&self) -> RunMetrics {
        self.metrics.finish()
    }
}

impl Sink for RunSink<'_> {
    fn record(&mut self, log_time_ns: u64, publish_time_ns: u64, m: &Message) -> Result<(), SinkError> {
        finite::check(log_time_ns, m).map_err(|e| SinkError { path: PathBuf::new(), source: Box::new(e) })?;
        self.metrics.add(m);
        self.inner.record(log_time_ns, publish_time_ns, m)
    }
    fn wants_world(&self) -> bool {
        self.inner.wants_world()
    }
}
