//! One recording session: the only way a run becomes a recording. Every verb that records —
//! record, capture, emulate's truth, replay `--out`, resimulation, golden, import — starts a
//! [`Session`] with the run's [`RunInfo`] and [`SessionOptions`], hands its
//! [`Session::sink`] to the driver, and ends it with [`Session::finish`], which flushes the
//! stack in order (guard and metrics, the recorder's threads, the MCAP writer) and writes
//! `formlog.end` from the metrics the stack itself counted.
//!
//! ```text
//! driver ─▶ Metered (finite guard, metrics) ─▶ [Pipelined | Queued] ─▶ Recorder (+ tap) ─▶ W
//! ```

use super::pipelined::Pipelined;
use super::queued::QueuedSink;
use super::tap::Tap;
use super::writer::{RecordRunError, Recorder};
use super::{EndInfo, LogError, RunInfo};
use crate::metrics::RunMetrics;
use crate::runtime::{Metered, RunOutcome, RunSink};
use crate::sink::{Sink, SinkError};
use formlog_schemas::end::{FieldReport, LiveViewStats};
use formlog_schemas::Message;
use std::io::{Seek, Write};
use std::path::PathBuf;

/// Where the recorder runs relative to the run's loop. The bytes written are the same for
/// each (docs/RULES.md §3); only when a message reaches the disk differs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Threading {
    /// On the run's thread: re-execution, resimulation, golden, import, emulate's truth.
    Direct,
    /// JSON encoding and MCAP framing on two threads of their own, handed over `batch`
    /// messages at a time (≥ 1); the run waits when they fall behind: a simulation.
    Pipelined {
        /// Messages per hand-over: [`super::BATCH`], or 1 for a run paced to the wall clock.
        batch: usize,
    },
    /// Behind a bounded queue on a thread of its own; a full queue stops the run, and the
    /// run never waits on the disk: a live capture.
    Queued {
        /// Messages that may wait at once ([`super::QUEUE_CAPACITY`]).
        capacity: usize,
    },
}

/// How a session records: its threading and an optional live view's tap.
pub struct SessionOptions {
    threading: Threading,
    tap: Option<Box<dyn Tap>>,
}

impl SessionOptions {
    /// A recorder with the given threading and no tap.
    pub fn new(threading: Threading) -> Self {
        SessionOptions { threading, tap: None }
    }

    /// Also hands every channel and message to `tap` (a live view) as it is written; the
    /// tap runs on the recorder's thread, so the run's loop never waits on it.
    pub fn tapped(mut self, tap: Option<Box<dyn Tap>>) -> Self {
        self.tap = tap;
        self
    }
}

/// The layers between the guard and the recorder, as the options chose them.
enum Stack<W: Write + Seek + Send + 'static> {
    Direct(Recorder<W>),
    Pipelined(Pipelined<W>),
    Queued(QueuedSink<Recorder<W>>),
}

impl<W: Write + Seek + Send + 'static> Stack<W> {
    /// The recorder, once [`Sink::finish`] returned `Ok`.
    fn into_recorder(self) -> Option<Recorder<W>> {
        match self {
            Stack::Direct(r) => Some(r),
            Stack::Pipelined(p) => p.into_recorder(),
            Stack::Queued(q) => q.into_inner(),
        }
    }

    fn as_sink(&mut self) -> &mut dyn Sink {
        match self {
            Stack::Direct(r) => r,
            Stack::Pipelined(p) => p,
            Stack::Queued(q) => q,
        }
    }
}

impl<W: Write + Seek + Send + 'static> Sink for Stack<W> {
    fn record(&mut self, log_time_ns: u64, publish_time_ns: u64, m: &Message) -> Result<(), SinkError> {
        self.as_sink().record(log_time_ns, publish_time_ns, m)
    }
    fn finish(&mut self) -> Result<(), SinkError> {
        self.as_sink().finish()
    }
}

/// How a run ended, as the session's caller knows it: everything of `formlog.end` but the
/// metrics, which the session counted itself.
#[derive(Debug, Clone, Default)]
pub struct RunEnd {
    /// Run time reached, ns: what the recording covers.
    pub end_ns: u64,
    /// True when the run was stopped early (Ctrl-C, a failure).
    pub interrupted: bool,
    /// A live capture's report (tick lateness, the queue's high-water mark, the link).
    pub field: Option<FieldReport>,
    /// A live view's counts.
    pub live_view: Option<LiveViewStats>,
}

impl RunEnd {
    /// A run that reached `end_ns`, stopped early or not.
    pub fn at(end_ns: u64, interrupted: bool) -> Self {
        RunEnd { end_ns, interrupted, ..RunEnd::default() }
    }

    /// The end a driver reported.
    pub fn of(outcome: &RunOutcome) -> Self {
        RunEnd::at(outcome.end_ns, outcome.interrupted)
    }
}

/// A finished recording: the writer (to be synced and committed by the caller) and what
/// was written.
pub struct Recorded<W> {
    /// The finished file's writer.
    pub file: W,
    /// Messages written, on every topic (the Foxglove topics included).
    pub messages: u64,
}

/// A run being recorded; see the module's documentation.
pub struct Session<W: Write + Seek + Send + 'static> {
    out: Metered<Stack<W>>,
    /// Counted beside the recorded messages when the caller derives them (an import's
    /// distances to the references it does not record); `None`: the guard's own metrics.
    metrics: Option<RunMetrics>,
}

impl<W: Write + Seek + Send + 'static> Session<W> {
    /// Opens the recording of a run of `cfg` into `out` (errors name `path`): header, run
    /// metadata `info`, the scenario attachment; then the recorder's threads.
    pub fn start(
        path: impl Into<PathBuf>,
        out: W,
        cfg: &crate::Config,
        info: &RunInfo,
        options: SessionOptions,
    ) -> Result<Self, LogError> {
        let path = path.into();
        let mut recorder = Recorder::new(path.clone(), out, info, &cfg.to_toml(), cfg.robots.len())?;
        if let Some(tap) = options.tap {
            recorder = recorder.with_tap(tap);
        }
        let stack = match options.threading {
            Threading::Direct => Stack::Direct(recorder),
            Threading::Pipelined { batch } => {
                Stack::Pipelined(Pipelined::with_batches_of(batch, recorder, path))
            }
            Threading::Queued { capacity } => Stack::Queued(QueuedSink::start(recorder, path, capacity)),
        };
        Ok(Session { out: Metered::new(stack), metrics: None })
    }

    /// What the driver writes every message of the run to.
    pub fn sink(&mut self) -> &mut RunSink<'static> {
        &mut self.out
    }

    /// Counts for a progress line while the run goes on.
    pub fn progress(&mut self) -> std::sync::Arc<crate::runtime::Progress> {
        self.out.progress()
    }

    /// The most messages ever waiting in a queued recorder's queue (0 for the others).
    pub fn high_water(&self) -> usize {
        match self.out.inner() {
            Stack::Queued(q) => q.high_water(),
            _ => 0,
        }
    }

    /// Writes `formlog.end` with `metrics` instead of the counted ones: for a recording whose
    /// metrics measure what it derives but does not record (an import's poses against the
    /// scenario's references).
    pub fn with_metrics(mut self, metrics: RunMetrics) -> Self {
        self.metrics = Some(metrics);
        self
    }

    /// Flushes the stack in order, then ends the file: `formlog.end` (`end` and the
    /// metrics) and the summary. A message refused on the recorder's thread comes back as
    /// it was raised ([`RecordRunError::Run`]), a failure to end the file as
    /// [`RecordRunError::Log`].
    pub fn finish(self, end: RunEnd) -> Result<Recorded<W>, RecordRunError> {
        self.finish_then(|| end)
    }

    /// [`Session::finish`] with an end that is known only once every message is written:
    /// a live view's counts, final only when its tap has seen the last message.
    pub fn finish_then(mut self, end: impl FnOnce() -> RunEnd) -> Result<Recorded<W>, RecordRunError> {
        self.out.finish()?;
        let end = end();
        let metrics = self.metrics.take().unwrap_or_else(|| self.out.metrics());
        let recorder =
            self.out.into_inner().into_recorder().expect("a finished stack gives its recorder back");
        let messages = recorder.messages_written();
        let RunEnd { end_ns, interrupted, field, live_view } = end;
        let info = EndInfo { end_ns, interrupted, metrics, field, live_view };
        Ok(Recorded { file: recorder.finish_with(info)?, messages })
    }
}

/// Records one simulated run of `cfg` with `strategy` into `out` (errors name `path`),
/// with `provenance` when it is derived from another recording: how `golden` and
/// resimulation record a run. Returns the finished writer and the run's outcome.
pub fn record_simulation<W: Write + Seek + Send + 'static>(
    path: &std::path::Path,
    out: W,
    cfg: &crate::Config,
    strategy: crate::Strategy,
    provenance: Option<super::Provenance>,
) -> Result<(W, RunOutcome), RecordRunError> {
    let mut info = RunInfo::simulation(cfg, strategy);
    info.provenance = provenance;
    let mut session = Session::start(path, out, cfg, &info, SessionOptions::new(Threading::Direct))?;
    let outcome =
        crate::sim::run_on(cfg, strategy, &mut crate::runtime::Runtime::simulated(), session.sink())?;
    Ok((session.finish(RunEnd::of(&outcome))?.file, outcome))
}
