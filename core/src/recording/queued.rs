//! A sink on its own thread behind a bounded queue, so the control loop never waits on the
//! disk. A full queue is an error (the capture then stops safely), never a silent drop.

use crate::sink::{Sink, SinkError};
use formlog_schemas::Message;
use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::mpsc::{sync_channel, Receiver, SyncSender, TrySendError};
use std::sync::Arc;
use std::thread::JoinHandle;

/// The queue's length: about 5 s of a periodic capture's messages (≈ 1800 per second).
pub const QUEUE_CAPACITY: usize = 10_000;

type Item = (u64, u64, Message);

/// `inner` written from another thread; messages keep their order.
pub struct QueuedSink<S: Sink + Send + 'static> {
    tx: Option<SyncSender<Item>>,
    writer: Option<JoinHandle<(S, Result<(), SinkError>)>>,
    queued: Arc<AtomicUsize>,
    high_water: usize,
    path: PathBuf,
    /// The inner sink, back from the writer after [`Sink::finish`].
    finished: Option<S>,
    /// The writer's error, once taken: what every later call returns again.
    failure: Option<SinkError>,
}

/// The queue is full: the disk cannot keep up.
#[derive(Debug, thiserror::Error)]
#[error("the recorder's queue is full ({0} messages waiting): the disk cannot keep up; the capture stops")]
pub struct QueueFull(pub usize);

impl<S: Sink + Send + 'static> QueuedSink<S> {
    /// Starts the writer thread for `inner` (which writes `path`, named in errors).
    pub fn start(inner: S, path: PathBuf, capacity: usize) -> Self {
        let (tx, rx) = sync_channel(capacity);
        let queued = Arc::new(AtomicUsize::new(0));
        let counter = Arc::clone(&queued);
        let writer = std::thread::spawn(move || write_all(inner, rx, &counter));
        QueuedSink {
            tx: Some(tx),
            writer: Some(writer),
            queued,
            high_water: 0,
            path,
            finished: None,
            failure: None,
        }
    }

    /// The most messages ever waiting at once.
    pub fn high_water(&self) -> usize {
        self.high_water
    }

    /// The inner sink, once [`Sink::finish`] has written everything queued; `None` before,
    /// or when the writer stopped on an error (which `finish` returned).
    pub fn into_inner(self) -> Option<S> {
        self.finished
    }

    /// The error that stopped the writer: as it was raised the first time it is asked for,
    /// then [`SinkError::repeated`] for every later call (a write after it, `finish`).
    fn writer_error(&mut self) -> SinkError {
        self.tx = None;
        if let Some(f) = &self.failure {
            return f.repeated();
        }
        let e = match self.writer.take().map(JoinHandle::join) {
            Some(Ok((_, Err(e)))) => e,
            Some(Err(_)) => {
                SinkError { path: self.path.clone(), source: "the recorder's thread panicked".into() }
            }
            _ => SinkError { path: self.path.clone(), source: "the recorder stopped".into() },
        };
        self.failure = Some(e.repeated());
        e
    }
}

fn write_all<S: Sink>(mut inner: S, rx: Receiver<Item>, queued: &AtomicUsize) -> (S, Result<(), SinkError>) {
    for (log, publish, m) in rx {
        queued.fetch_sub(1, Ordering::Relaxed);
        if let Err(e) = inner.record(log, publish, &m) {
            return (inner, Err(e));
        }
    }
    (inner, Ok(()))
}

impl<S: Sink + Send + 'static> Sink for QueuedSink<S> {
    fn record(&mut self, log_time_ns: u64, publish_time_ns: u64, m: &Message) -> Result<(), SinkError> {
        let Some(tx) = &self.tx else { return Err(self.writer_error()) };
        let waiting = self.queued.fetch_add(1, Ordering::Relaxed) + 1;
        match tx.try_send((log_time_ns, publish_time_ns, m.clone())) {
            Ok(()) => {
                self.high_water = self.high_water.max(waiting);
                Ok(())
            }
            Err(TrySendError::Full(_)) => {
                self.queued.fetch_sub(1, Ordering::Relaxed);
                Err(SinkError { path: self.path.clone(), source: Box::new(QueueFull(waiting - 1)) })
            }
            Err(TrySendError::Disconnected(_)) => Err(self.writer_error()),
        }
    }

    /// Waits for the writer to write everything queued, then finishes the inner sink; the
    /// writer's first error otherwise.
    fn finish(&mut self) -> Result<(), SinkError> {
        self.tx = None;
        let Some(writer) = self.writer.take() else { return Err(self.writer_error()) };
        let failed = |e: SinkError, me: &mut Self| {
            me.failure = Some(e.repeated());
            Err(e)
        };
        let Ok((mut inner, result)) = writer.join() else {
            let e = SinkError { path: self.path.clone(), source: "the recorder's thread panicked".into() };
            return failed(e, self);
        };
        if let Err(e) = result.and_then(|()| inner.finish()) {
            return failed(e, self);
        }
        self.finished = Some(inner);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use formlog_schemas::{InputKind, RejectedInput};
    use std::sync::mpsc::{channel, Sender};

    /// Keeps log times; blocks on `gate` before each message when given one.
    struct Slow {
        seen: Vec<u64>,
        gate: Option<Receiver<()>>,
        fail_at: Option<u64>,
    }

    impl Sink for Slow {
        fn record(&mut self, log: u64, _: u64, _: &Message) -> Result<(), SinkError> {
            if let Some(g) = &self.gate {
                let _ = g.recv();
            }
            if self.fail_at == Some(log) {
                return Err(SinkError { path: "x".into(), source: "disk full".into() });
            }
            self.seen.push(log);
            Ok(())
        }
    }

    fn msg() -> Message {
        Message::RejectedInput(RejectedInput {
            at_ns: 0,
            kind: InputKind::Tick,
            reason: String::new(),
            implausible: false,
        })
    }

    #[test]
    fn messages_arrive_in_order() {
        let mut q = QueuedSink::start(Slow { seen: vec![], gate: None, fail_at: None }, "x".into(), 1000);
        for t in 0..1000 {
            q.record(t, t, &msg()).unwrap();
        }
        q.finish().unwrap();
        assert_eq!(q.into_inner().unwrap().seen, (0..1000).collect::<Vec<_>>());
    }

    #[test]
    fn a_full_queue_is_an_error_not_a_drop() {
        let (open, gate): (Sender<()>, Receiver<()>) = channel();
        let mut q =
            QueuedSink::start(Slow { seen: vec![], gate: Some(gate), fail_at: None }, "run.mcap".into(), 2);
        q.record(0, 0, &msg()).unwrap();
        // The writer takes message 0 and waits at its gate; then 1 and 2 fill the queue.
        while q.queued.load(Ordering::Relaxed) > 0 {
            std::thread::yield_now();
        }
        q.record(1, 1, &msg()).unwrap();
        q.record(2, 2, &msg()).unwrap();
        let e = q.record(3, 3, &msg()).unwrap_err();
        assert_eq!(e.to_string(), "run.mcap: cannot write");
        assert!(e.source.to_string().contains("queue is full (2 messages waiting)"), "{}", e.source);
        assert_eq!(q.high_water(), 2);
        for _ in 0..3 {
            open.send(()).unwrap();
        }
        drop(open);
        q.finish().unwrap();
        assert_eq!(q.into_inner().unwrap().seen, [0, 1, 2], "what was accepted is written");
    }

    #[test]
    fn a_writer_error_comes_back() {
        let mut q = QueuedSink::start(Slow { seen: vec![], gate: None, fail_at: Some(3) }, "x".into(), 100);
        for t in 0..3 {
            q.record(t, t, &msg()).unwrap();
        }
        let _ = q.record(3, 3, &msg());
        let e = q.finish().expect_err("the writer's error");
        assert_eq!((e.to_string(), e.source.to_string()), ("x: cannot write".into(), "disk full".into()));
    }
}
