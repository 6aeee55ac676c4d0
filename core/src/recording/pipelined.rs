//! The recorder on threads of its own: the run hands its messages over in batches and goes
//! on simulating while one thread encodes each batch's JSON and another frames MCAP and
//! compresses (the two halves of the recorder's work, so three threads share two cores
//! evenly). The recorder sees exactly the calls it would see on the run's thread, with the
//! same JSON, in the same order, so the file is byte-for-byte the single-threaded one
//! (docs/RULES.md §3; tested below).

use super::writer::{RecordRunError, Recorder};
use crate::runtime::RunOutcome;
use crate::sink::{Sink, SinkError};
use formlog_schemas::Message;
use std::io::{Seek, Write};
use std::path::PathBuf;
use std::sync::mpsc::{sync_channel, Receiver, SyncSender};
use std::thread::JoinHandle;

/// Messages per hand-over: one channel operation per batch, not per message.
pub const BATCH: usize = 512;
/// Batches in flight at each of the two hand-overs (run to encoder, encoder to writer): the
/// run waits (never drops) when the recorder is this far behind, so memory stays bounded
/// (at most 2 × 8 queued and one batch in each thread: about 10 k messages and their JSON).
const IN_FLIGHT: usize = 8;

type Batch = Vec<(u64, u64, Message)>;
/// A batch and its messages' JSON, one after another: message `i` ends at `ends[i]`.
struct Encoded {
    batch: Batch,
    json: Vec<u8>,
    ends: Vec<usize>,
}
/// What the recorder's thread gives back: the recorder and its first error.
type Finished<W> = (Recorder<W>, Result<(), SinkError>);

/// A [`Recorder`] written from another thread. Create with [`Pipelined::start`], hand it
/// to a run as its sink, then [`Pipelined::finish_run`].
pub struct Pipelined<W: Write + Seek + Send + 'static> {
    batch: Batch,
    batch_len: usize,
    tx: Option<SyncSender<Batch>>,
    writer: Option<JoinHandle<Finished<W>>>,
    encoder: Option<JoinHandle<()>>,
    path: PathBuf,
}

/// Encodes each batch's JSON and passes it on; stops when the recorder has stopped (its
/// receiver dropped), which the run then sees at its next hand-over.
fn encode_batches(rx: Receiver<Batch>, tx: SyncSender<Encoded>) {
    for batch in rx {
        let mut json = Vec::with_capacity(batch.len() * 256);
        let mut ends = Vec::with_capacity(batch.len());
        for (_, _, m) in &batch {
            m.write_json(&mut json);
            ends.push(json.len());
        }
        if tx.send(Encoded { batch, json, ends }).is_err() {
            return;
        }
    }
}

fn write_batches<W: Write + Seek>(mut recorder: Recorder<W>, rx: Receiver<Encoded>) -> Finished<W> {
    for Encoded { batch, json, ends } in rx {
        let mut start = 0;
        for ((log, publish, m), end) in batch.iter().zip(ends) {
            if let Err(e) = recorder.record_encoded(*log, *publish, m, &json[start..end]) {
                // Dropping the receiver tells the encoder, and through it the run.
                return (recorder, Err(e));
            }
            start = end;
        }
    }
    (recorder, Ok(()))
}

impl<W: Write + Seek + Send + 'static> Pipelined<W> {
    /// Starts the recorder's thread; `path` is the file `recorder` writes, named in errors.
    pub fn start(recorder: Recorder<W>, path: impl Into<PathBuf>) -> Self {
        Self::with_batches_of(BATCH, recorder, path)
    }

    /// The same, handing messages over `batch_len` (≥ 1) at a time: 1 for a run paced to
    /// the wall clock, whose live view must not wait for a batch to fill.
    pub fn with_batches_of(batch_len: usize, recorder: Recorder<W>, path: impl Into<PathBuf>) -> Self {
        let batch_len = batch_len.max(1);
        let (tx, rx) = sync_channel(IN_FLIGHT);
        let (encoded_tx, encoded_rx) = sync_channel(IN_FLIGHT);
        let encoder = std::thread::spawn(move || encode_batches(rx, encoded_tx));
        let writer = std::thread::spawn(move || write_batches(recorder, encoded_rx));
        let batch = Vec::with_capacity(batch_len);
        Pipelined {
            batch,
            batch_len,
            tx: Some(tx),
            writer: Some(writer),
            encoder: Some(encoder),
            path: path.into(),
        }
    }

    /// Hands the current batch over; the recorder's error if it has stopped.
    fn hand_over(&mut self) -> Result<(), SinkError> {
        let batch = std::mem::replace(&mut self.batch, Vec::with_capacity(self.batch_len));
        let sent = self.tx.as_ref().is_some_and(|tx| tx.send(batch).is_ok());
        if sent {
            return Ok(());
        }
        match self.join() {
            (_, Err(e)) => Err(e),
            (_, Ok(())) => Err(SinkError { path: self.path.clone(), source: "the recorder stopped".into() }),
        }
    }

    fn join(&mut self) -> (Option<Recorder<W>>, Result<(), SinkError>) {
        self.tx = None;
        if let Some(e) = self.encoder.take() {
            e.join().expect("the encoder thread does not panic");
        }
        match self.writer.take() {
            Some(w) => {
                let (recorder, result) = w.join().expect("the recorder thread does not panic");
                (Some(recorder), result)
            }
            None => (None, Ok(())),
        }
    }

    /// Waits for every message to be written, then ends the recording as
    /// [`Recorder::finish_run`] does; also returns the messages written (viz topics included).
    /// A message refused on the recorder's thread comes back as it was raised
    /// ([`RecordRunError::Run`]), a failure to end the file as [`RecordRunError::Log`].
    pub fn finish_run(self, outcome: &RunOutcome) -> Result<(W, u64), RecordRunError> {
        let recorder = self.drain()?;
        let written = recorder.messages_written();
        Ok((recorder.finish_run(outcome)?, written))
    }

    /// Waits for every message to be written and gives the recorder back, to be finished
    /// by the caller (with an [`super::EndInfo`] of its own). The error is the one that
    /// stopped the recorder's thread, as it was raised (its file, its typed cause).
    pub fn drain(mut self) -> Result<Recorder<W>, SinkError> {
        let last = self.hand_over();
        let (recorder, result) = self.join();
        last.and(result)?;
        Ok(recorder.expect("joined once"))
    }
}

impl<W: Write + Seek + Send + 'static> Sink for Pipelined<W> {
    fn record(&mut self, log_time_ns: u64, publish_time_ns: u64, m: &Message) -> Result<(), SinkError> {
        self.batch.push((log_time_ns, publish_time_ns, m.clone()));
        if self.batch.len() == self.batch_len {
            self.hand_over()?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::recording::RunInfo;
    use crate::{config, Strategy};
    use std::io::Cursor;

    fn recorder(cfg: &config::Config, s: Strategy) -> Recorder<Cursor<Vec<u8>>> {
        let info = RunInfo::simulation(cfg, s);
        Recorder::new("run.mcap", Cursor::new(Vec::new()), &info, &cfg.to_toml(), cfg.robots.len()).unwrap()
    }

    #[test]
    fn the_file_is_byte_identical_to_the_single_threaded_one() {
        // 3 s of periodic paper-lab: several thousand messages, so many batches, a partial
        // last one, and several forced chunk closes.
        let cfg = config::load("paper-lab", &["run.duration=3".into()]).unwrap();
        for s in [Strategy::Periodic, Strategy::Centralized] {
            let mut direct = recorder(&cfg, s);
            let out = crate::sim::run(&cfg, s, &mut direct).unwrap();
            let direct_written = direct.messages_written();
            let single = direct.finish_run(&out).unwrap().into_inner();

            // Batches of one too: a paced run's hand-over, every message through both threads.
            for batch in [BATCH, 1] {
                let mut piped = Pipelined::with_batches_of(batch, recorder(&cfg, s), "run.mcap");
                let out = crate::sim::run(&cfg, s, &mut piped).unwrap();
                let (threaded, written) = piped.finish_run(&out).unwrap();
                assert_eq!(written, direct_written);
                assert!(direct_written > 2 * BATCH as u64, "{direct_written} messages");
                let threaded = threaded.into_inner();
                assert!(
                    single == threaded,
                    "{s}, batches of {batch}: {} vs {} bytes",
                    single.len(),
                    threaded.len()
                );
            }
        }
    }

    /// Accepts `room` bytes, then fails as a full disk does.
    struct Full {
        inner: Cursor<Vec<u8>>,
        room: usize,
    }
    impl Write for Full {
        fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
            if self.inner.get_ref().len() + buf.len() > self.room {
                return Err(std::io::Error::other("no space left on device"));
            }
            self.inner.write(buf)
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }
    impl Seek for Full {
        fn seek(&mut self, pos: std::io::SeekFrom) -> std::io::Result<u64> {
            self.inner.seek(pos)
        }
    }

    #[test]
    fn a_write_error_stops_the_run_with_the_recorders_reason() {
        let cfg = config::load("paper-lab", &["run.duration=20".into()]).unwrap();
        let info = RunInfo::simulation(&cfg, Strategy::Periodic);
        // Room for the header and the first chunks, not for 20 s of periodic messages.
        let out = Full { inner: Cursor::new(Vec::new()), room: 200_000 };
        let rec = Recorder::new("run.mcap", out, &info, &cfg.to_toml(), 3).unwrap();
        let mut piped = Pipelined::start(rec, "run.mcap");
        let err = crate::sim::run(&cfg, Strategy::Periodic, &mut piped).unwrap_err();
        // The file, then the OS reason as the typed source: each said once.
        assert_eq!(err.to_string(), "run.mcap: cannot write");
        let io = err.source.downcast_ref::<std::io::Error>().expect("the writer's io::Error");
        assert_eq!(io.to_string(), "no space left on device");
        assert_eq!(chain(&err), "run.mcap: cannot write: no space left on device");
        // Draining after the failure reports that the recorder had stopped.
        let drained = piped.drain().map(|_| ()).unwrap_err();
        assert_eq!(chain(&drained), "run.mcap: cannot write: the recorder stopped");
    }

    /// An error and its sources, joined as the binary prints them.
    fn chain(e: &(dyn std::error::Error + 'static)) -> String {
        std::iter::successors(Some(e), |e| e.source()).map(|e| e.to_string()).collect::<Vec<_>>().join(": ")
    }

    fn pose(omega: f64) -> Message {
        Message::TruePose(formlog_schemas::TruePose {
            robot_id: formlog_schemas::RobotId::from_index(0),
            stamp_ns: 0,
            pose: Default::default(),
            v: 0.0,
            omega,
            reference: Default::default(),
            distance_error: 0.0,
        })
    }

    #[test]
    fn a_non_finite_stop_before_the_pipelined_recorder_stays_a_non_finite_error() {
        let cfg = config::load("paper-sim", &[]).unwrap();
        let mut piped = Pipelined::start(recorder(&cfg, Strategy::Periodic), "run.mcap");
        let mut stack = crate::runtime::stack::RunSink::new(&mut piped);
        stack.record(1_000, 1_000, &pose(0.5)).unwrap();
        let err = stack.record(2_000, 2_000, &pose(f64::NAN)).unwrap_err();
        let nan = err.source.downcast_ref::<crate::finite::NonFinite>().expect("typed NonFinite");
        assert_eq!((nan.topic.as_str(), nan.field.as_str(), nan.at_ns), ("/robot_1/truth", "omega", 2_000));
        assert_eq!(
            chain(&err),
            "run stopped at 0.000 s: /robot_1/truth field `omega` is NaN (not a finite number); the scenario's numbers overflow"
        );
        // Nothing failed on the recorder's thread: it drains, having written the finite pose
        // alone (no viz frame: one waits for a pose of each of the 3 robots).
        let recorder = piped.drain().unwrap();
        assert_eq!(recorder.messages_written(), 1);
    }
}
