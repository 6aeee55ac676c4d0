//! The recorder on threads of its own: the run hands its messages over in batches and goes
//! on simulating while one thread encodes each batch's JSON and another frames MCAP and
//! compresses (the two halves of the recorder's work, so three threads share two cores
//! evenly). The recorder sees exactly the calls it would see on the run's thread, with the
//! same JSON, in the same order, so the file is byte-for-byte the single-threaded one
//! (docs/RULES.md §3; tested below).

use super::writer::Recorder;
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
/// to a run as its sink, [`Sink::finish`] it, then take the recorder back
/// ([`Pipelined::into_recorder`]) to end the file: what a [`super::Session`] does.
pub struct Pipelined<W: Write + Seek + Send + 'static> {
    batch: Batch,
    batch_len: usize,
    tx: Option<SyncSender<Batch>>,
    writer: Option<JoinHandle<Finished<W>>>,
    encoder: Option<JoinHandle<()>>,
    path: PathBuf,
    /// The recorder, back from its thread after [`Sink::finish`].
    finished: Option<Recorder<W>>,
    /// The error that stopped the recorder's thread, once taken: what every later call
    /// returns again.
    failure: Option<SinkError>,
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
    /// Starts the recorder's threads (`path` is the file `recorder` writes, named in
    /// errors), handing messages over `batch_len` (≥ 1) at a time: [`BATCH`], or 1 for a run
    /// paced to the wall clock, whose live view must not wait for a batch to fill.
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
            finished: None,
            failure: None,
        }
    }

    /// Hands the current batch over; the recorder's error if it has stopped.
    fn hand_over(&mut self) -> Result<(), SinkError> {
        let batch = std::mem::replace(&mut self.batch, Vec::with_capacity(self.batch_len));
        let sent = self.tx.as_ref().is_some_and(|tx| tx.send(batch).is_ok());
        if sent {
            return Ok(());
        }
        if let Some(f) = &self.failure {
            return Err(f.repeated());
        }
        let e = match self.join() {
            (_, Err(e)) => e,
            (_, Ok(())) => SinkError { path: self.path.clone(), source: "the recorder stopped".into() },
        };
        self.failure = Some(e.repeated());
        Err(e)
    }

    fn join(&mut self) -> (Option<Recorder<W>>, Result<(), SinkError>) {
        self.tx = None;
        if let Some(e) = self.encoder.take() {
            e.join().expect("the encoder thread does not panic");
        }
        match self.writer.take() {
            Some(w) => match w.join() {
                Ok((recorder, result)) => (Some(recorder), result),
                Err(_) => {
                    let source = "the recorder's thread panicked".into();
                    (None, Err(SinkError { path: self.path.clone(), source }))
                }
            },
            None => (None, Ok(())),
        }
    }

    /// The recorder, once [`Sink::finish`] has written everything handed over; `None`
    /// before, or when its thread stopped on an error (which `finish` returned).
    pub fn into_recorder(self) -> Option<Recorder<W>> {
        self.finished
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

    /// Hands the last batch over and waits for both threads; the error is the one that
    /// stopped the recorder's thread, as it was raised (its file, its typed cause).
    fn finish(&mut self) -> Result<(), SinkError> {
        let last = self.hand_over();
        let (recorder, result) = self.join();
        last.and(result)?;
        let Some(mut recorder) = recorder else {
            return Err(SinkError { path: self.path.clone(), source: "the recorder stopped".into() });
        };
        recorder.finish()?;
        self.finished = Some(recorder);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::recording::{RecordRunError, RunEnd, RunInfo, Session, SessionOptions, Threading};
    use crate::runtime::Runtime;
    use crate::{config, Strategy};
    use std::io::Cursor;

    fn session<W: Write + Seek + Send + 'static>(
        cfg: &config::Config,
        s: Strategy,
        out: W,
        threading: Threading,
    ) -> Session<W> {
        let info = RunInfo::simulation(cfg, s);
        Session::start("run.mcap", out, cfg, &info, SessionOptions::new(threading)).unwrap()
    }

    /// A simulated run of `cfg` recorded with `threading`: the file's bytes and its messages.
    fn recorded(cfg: &config::Config, s: Strategy, threading: Threading) -> (Vec<u8>, u64) {
        let mut session = session(cfg, s, Cursor::new(Vec::new()), threading);
        let out = crate::sim::run_on(cfg, s, &mut Runtime::simulated(), session.sink()).unwrap();
        let recorded = session.finish(RunEnd::of(&out)).unwrap();
        (recorded.file.into_inner(), recorded.messages)
    }

    #[test]
    fn the_file_is_byte_identical_to_the_single_threaded_one() {
        // 3 s of periodic paper-lab: several thousand messages, so many batches, a partial
        // last one, and several forced chunk closes.
        let cfg = config::load("paper-lab", &["run.duration=3".into()]).unwrap();
        for s in [Strategy::Periodic, Strategy::Centralized] {
            let (single, direct_written) = recorded(&cfg, s, Threading::Direct);
            // Batches of one too: a paced run's hand-over, every message through both threads.
            // A queued recorder (a capture's) writes the same bytes as well.
            let threadings = [
                Threading::Pipelined { batch: BATCH },
                Threading::Pipelined { batch: 1 },
                Threading::Queued { capacity: 100_000 },
            ];
            for threading in threadings {
                let (threaded, written) = recorded(&cfg, s, threading);
                assert_eq!(written, direct_written);
                assert!(direct_written > 2 * BATCH as u64, "{direct_written} messages");
                assert!(
                    single == threaded,
                    "{s}, {threading:?}: {} vs {} bytes",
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
        let mut piped = Session::start(
            "run.mcap",
            out,
            &cfg,
            &info,
            SessionOptions::new(Threading::Pipelined { batch: BATCH }),
        )
        .unwrap();
        let err = crate::sim::run_on(&cfg, Strategy::Periodic, &mut Runtime::simulated(), piped.sink())
            .unwrap_err();
        // The file, then the OS reason as the typed source: each said once.
        assert_eq!(err.to_string(), "run.mcap: cannot write");
        let io = err.source.downcast_ref::<crate::WriteFailed>().expect("the writer's io::Error");
        assert_eq!(io.0.to_string(), "no space left on device");
        assert_eq!(chain(&err), "run.mcap: cannot write: no space left on device");
        // Finishing after the failure says the same reason again, still a refused write.
        let Err(RecordRunError::Run(drained)) = piped.finish(RunEnd::at(0, true)) else {
            panic!("finishing a stopped recorder succeeded")
        };
        assert_eq!(chain(&drained), "run.mcap: cannot write: no space left on device");
        assert!(crate::WriteFailed::find(&drained).is_some(), "{drained:?}");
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
        let mut piped =
            session(&cfg, Strategy::Periodic, Cursor::new(Vec::new()), Threading::Pipelined { batch: BATCH });
        let stack = piped.sink();
        stack.record(1_000, 1_000, &pose(0.5)).unwrap();
        let err = stack.record(2_000, 2_000, &pose(f64::NAN)).unwrap_err();
        let nan = err.source.downcast_ref::<crate::finite::NonFinite>().expect("typed NonFinite");
        assert_eq!((nan.topic.as_str(), nan.field.as_str(), nan.at_ns), ("/robot_1/truth", "omega", 2_000));
        assert_eq!(
            chain(&err),
            "run stopped at 0.000 s: /robot_1/truth field `omega` is NaN (not a finite \
                number); the scenario's numbers overflow"
        );
        // Nothing failed on the recorder's thread: it drains, having written the finite pose
        // alone (no viz frame: one waits for a pose of each of the 3 robots).
        let recorded = piped.finish(RunEnd::at(2_000, true)).unwrap();
        assert_eq!(recorded.messages, 1);
    }
}
