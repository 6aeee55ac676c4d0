//! The one sink stack of every run: simulation, re-execution, resimulation, capture, import
//! and the emulator's truth all record through a [`Metered`] sink, which refuses a
//! non-finite number (JSON would write it as `null`), counts the run's metrics, then hands
//! the message to the sink behind it (a recording session's recorder, the figure series,
//! nothing). The metrics it counted stay readable when the run fails, so `formlog.end` has
//! one source of counts on every path.

use crate::finite;
use crate::metrics::{MetricsAccumulator, RunMetrics};
use crate::sink::{Sink, SinkError};
use formlog_schemas::Message;
use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

/// What a progress line shows while a run goes on, counted by the guard and readable from
/// another closure or thread (display only: the run's metrics are the guard's).
#[derive(Debug, Default)]
pub struct Progress {
    messages: AtomicU64,
    decisions: AtomicU64,
}

impl Progress {
    /// Messages that got through the guard so far.
    pub fn messages(&self) -> u64 {
        self.messages.load(Ordering::Relaxed)
    }

    /// Trigger decisions so far: formation updates, the metrics' convention.
    pub fn decisions(&self) -> u64 {
        self.decisions.load(Ordering::Relaxed)
    }

    fn count(&self, m: &Message) {
        self.messages.fetch_add(1, Ordering::Relaxed);
        if let Message::TriggerDecision(_) = m {
            self.decisions.fetch_add(1, Ordering::Relaxed);
        }
    }
}

/// Guard, metrics, then `inner`. A driver takes it as a [`RunSink`] (`inner` unsized to
/// `dyn Sink`), so a recording session can own one of a concrete type and still hand it to
/// any driver.
pub struct Metered<S: ?Sized> {
    metrics: MetricsAccumulator,
    progress: Option<Arc<Progress>>,
    inner: S,
}

/// What every driver writes its messages to: a [`Metered`] sink of any kind.
pub type RunSink<'a> = Metered<dyn Sink + 'a>;

impl<S> Metered<S> {
    /// The stack in front of `inner` (a sink, or a `&mut` of one).
    pub fn new(inner: S) -> Self {
        Metered { metrics: MetricsAccumulator::new(), progress: None, inner }
    }

    /// The sink behind the guard, given back.
    pub fn into_inner(self) -> S {
        self.inner
    }
}

impl<S: ?Sized> Metered<S> {
    /// The metrics of every message that got through so far.
    pub fn metrics(&self) -> RunMetrics {
        self.metrics.finish()
    }

    /// The sink behind the guard.
    pub fn inner(&self) -> &S {
        &self.inner
    }

    /// Counts for a progress line from now on, shared with the caller.
    pub fn progress(&mut self) -> Arc<Progress> {
        Arc::clone(self.progress.get_or_insert_with(Arc::default))
    }
}

impl<S: Sink + ?Sized> Sink for Metered<S> {
    fn record(&mut self, log_time_ns: u64, publish_time_ns: u64, m: &Message) -> Result<(), SinkError> {
        finite::check(log_time_ns, m).map_err(|e| SinkError { path: PathBuf::new(), source: Box::new(e) })?;
        self.metrics.add(m);
        if let Some(p) = &self.progress {
            p.count(m);
        }
        self.inner.record(log_time_ns, publish_time_ns, m)
    }
    fn wants_world(&self) -> bool {
        self.inner.wants_world()
    }
    fn finish(&mut self) -> Result<(), SinkError> {
        self.inner.finish()
    }
}
