//! The MCAP recorder: a [`Sink`] that writes every message of a run.

use super::tap::Tap;
use super::{
    EndInfo, LogError, RunInfo, END_METADATA, RUN_METADATA, SCENARIO_ATTACHMENT, VIZ_ESTIMATE, VIZ_REFERENCE,
    VIZ_TRUTH,
};
use crate::sink::{Sink, SinkError, WriteFailed};
use formlog_schemas::foxglove::{Pose, PosesInFrame, Time};
use formlog_schemas::{Message, Pose2D};
use mcap::records::{MessageHeader, Metadata};
use mcap::{Attachment, WriteOptions, Writer};
use std::borrow::Cow;
use std::collections::BTreeMap;
use std::io::{Seek, Write};
use std::path::PathBuf;

/// Log time between forced chunk closes: a killed recorder loses at most this much (and
/// the gap to the next message, which closes the chunk).
pub const CHUNK_PERIOD_NS: u64 = 1_000_000_000;

/// A capture's chunk period: half a second, so that with the link's records on the Centre's
/// clock (a clock probe per device every 250 ms, the counts every second), which close the
/// chunk even when the Centre itself is quiet, a SIGKILL loses under a second.
pub const FIELD_CHUNK_PERIOD_NS: u64 = 500_000_000;

/// Period of the Foxglove pose topics, ns: 10 Hz is plenty for the 3D panel (the
/// formlog topics keep every sample).
pub const VIZ_PERIOD_NS: u64 = 100_000_000;

/// How often a recording of `world` closes its chunk, in log time.
fn chunk_period_ns(world: super::WorldKind) -> u64 {
    match world {
        super::WorldKind::Field => FIELD_CHUNK_PERIOD_NS,
        _ => CHUNK_PERIOD_NS,
    }
}

/// The MCAP options of every formlog recording.
pub fn write_options() -> WriteOptions {
    WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .compression_level(1)
        // Single-threaded compression: the bytes must not depend on the machine's cores.
        .compression_threads(0)
        .chunk_size(Some(4 * 1024 * 1024))
        .profile("formlog")
}

/// Writes a run to MCAP: the bottom of a [`super::Session`]'s stack, which creates it and
/// ends it.
pub(crate) struct Recorder<W: Write + Seek> {
    path: PathBuf,
    writer: Writer<W>,
    schemas: BTreeMap<&'static str, u16>,
    channels: BTreeMap<String, u16>,
    sequences: BTreeMap<u16, u32>,
    /// Channel ids of formlog messages by [`Message::topic_key`].
    by_key: BTreeMap<(u8, u32), u16>,
    buf: Vec<u8>,
    written: u64,
    next_chunk_close_ns: u64,
    /// [`CHUNK_PERIOD_NS`], or [`FIELD_CHUNK_PERIOD_NS`] for a capture.
    chunk_period_ns: u64,
    robots: usize,
    estimates: Vec<Option<Pose2D>>,
    truth_batch: Vec<Pose>,
    reference_batch: Vec<Pose>,
    /// A live view's tap; `None` (no tee at all) without `--live-view`.
    tap: Option<Box<dyn Tap>>,
    /// A field run has no true poses: the view shows estimates and references instead,
    /// every [`VIZ_PERIOD_NS`] of log time (until a true pose shows up).
    field_viz: Option<FieldViz>,
}

/// The latest reference of each robot and when the next field view is due.
struct FieldViz {
    references: Vec<Option<Pose2D>>,
    next_ns: u64,
}

/// A failed MCAP write as a [`SinkError`] naming `path`: an I/O failure keeps the OS reason
/// (file too large, no space left on device) as a [`WriteFailed`], not mcap's generic
/// wrapper text, so the binary can tell a refused disk from any other failure.
fn write_error(path: &std::path::Path, e: mcap::McapError) -> SinkError {
    let source: Box<dyn std::error::Error + Send + Sync> = match e {
        mcap::McapError::Io(io) => Box::new(WriteFailed(io)),
        other => Box::new(other),
    };
    SinkError { path: path.to_path_buf(), source }
}

fn schema_json(name: &str) -> Vec<u8> {
    let (_, schema) =
        formlog_schemas::all_schemas().into_iter().find(|(n, _)| *n == name).expect("known schema");
    serde_json::to_vec(&schema).expect("schema serializes")
}

/// Why a recorded run failed: the recording itself (opening, finishing) or the run.
#[derive(Debug, thiserror::Error)]
pub enum RecordRunError {
    /// The recording could not be started or finished.
    #[error(transparent)]
    Log(#[from] LogError),
    /// The run stopped (a write failed, a non-finite number).
    #[error(transparent)]
    Run(#[from] SinkError),
}

impl<W: Write + Seek> Recorder<W> {
    /// Starts a recording: header, run metadata, the scenario attachment.
    pub fn new(
        path: impl Into<PathBuf>,
        out: W,
        info: &RunInfo,
        scenario_toml: &str,
        robots: usize,
    ) -> Result<Self, LogError> {
        let path = path.into();
        let werr = |e: mcap::McapError| LogError::Write { path: path.clone(), source: e };
        let mut writer = write_options().create(out).map_err(werr)?;
        writer
            .write_metadata(&Metadata { name: RUN_METADATA.into(), metadata: info.to_metadata() })
            .map_err(werr)?;
        writer
            .attach(&Attachment {
                log_time: 0,
                create_time: 0,
                name: SCENARIO_ATTACHMENT.into(),
                media_type: "application/toml".into(),
                data: Cow::Borrowed(scenario_toml.as_bytes()),
            })
            .map_err(werr)?;
        Ok(Recorder {
            path,
            writer,
            schemas: BTreeMap::new(),
            channels: BTreeMap::new(),
            sequences: BTreeMap::new(),
            by_key: BTreeMap::new(),
            buf: Vec::with_capacity(1024),
            written: 0,
            next_chunk_close_ns: chunk_period_ns(info.world),
            chunk_period_ns: chunk_period_ns(info.world),
            robots,
            estimates: vec![None; robots],
            truth_batch: Vec::with_capacity(robots),
            reference_batch: Vec::with_capacity(robots),
            tap: None,
            field_viz: (info.world == super::WorldKind::Field)
                .then(|| FieldViz { references: vec![None; robots], next_ns: 0 }),
        })
    }

    /// Also hands every channel and message to `tap` as it is written (before any message).
    pub fn with_tap(mut self, tap: Box<dyn Tap>) -> Self {
        self.tap = Some(tap);
        self
    }

    fn err(&self, e: mcap::McapError) -> SinkError {
        // An I/O failure keeps the OS reason (file too large, no space left on device), not
        // mcap's generic wrapper text.
        write_error(&self.path, e)
    }

    /// The channel of a topic, created (with its schema) on first use.
    fn channel(&mut self, topic: &str, schema: &'static str) -> Result<u16, SinkError> {
        if let Some(id) = self.channels.get(topic) {
            return Ok(*id);
        }
        let data = schema_json(schema);
        let schema_id = match self.schemas.get(schema) {
            Some(id) => *id,
            None => {
                let id = self.writer.add_schema(schema, "jsonschema", &data).map_err(|e| self.err(e))?;
                self.schemas.insert(schema, id);
                id
            }
        };
        let id =
            self.writer.add_channel(schema_id, topic, "json", &BTreeMap::new()).map_err(|e| self.err(e))?;
        if let Some(tap) = &mut self.tap {
            tap.channel(id, topic, schema, &data);
        }
        self.channels.insert(topic.to_string(), id);
        self.sequences.insert(id, 0);
        Ok(id)
    }

    /// Writes one JSON message on a topic (channel and schema created on first use).
    pub fn write_raw(
        &mut self,
        topic: &str,
        schema: &'static str,
        log_time_ns: u64,
        publish_time_ns: u64,
        data: &[u8],
    ) -> Result<(), SinkError> {
        let id = self.channel(topic, schema)?;
        self.write_on(id, log_time_ns, publish_time_ns, data)
    }

    fn write_on(
        &mut self,
        channel_id: u16,
        log_time_ns: u64,
        publish_time_ns: u64,
        data: &[u8],
    ) -> Result<(), SinkError> {
        if log_time_ns >= self.next_chunk_close_ns {
            // Close the chunk: everything before this second is on disk if we die now.
            self.writer.flush().map_err(|e| self.err(e))?;
            let period = self.chunk_period_ns;
            self.next_chunk_close_ns = (log_time_ns / period + 1) * period;
        }
        self.written += 1;
        let seq = self.sequences.get_mut(&channel_id).expect("channel added");
        *seq += 1;
        let header = MessageHeader {
            channel_id,
            sequence: *seq,
            log_time: log_time_ns,
            publish_time: publish_time_ns,
        };
        self.writer.write_to_known_channel(&header, data).map_err(|e| self.err(e))?;
        if let Some(tap) = &mut self.tap {
            tap.message(channel_id, log_time_ns, data);
        }
        Ok(())
    }

    fn write_viz(&mut self, topic: &str, t: u64, poses: Vec<Pose>) -> Result<(), SinkError> {
        let m = PosesInFrame { timestamp: Time::from_ns(t), frame_id: "arena".into(), poses };
        let data = serde_json::to_vec(&m).expect("viz serializes");
        self.write_raw(topic, "foxglove.PosesInFrame", t, t, &data)
    }

    /// A field run's view: every [`VIZ_PERIOD_NS`] of log time, the latest estimate and
    /// the reference of the latest update of every robot (once every robot has one).
    fn update_field_viz(&mut self, log_time_ns: u64, m: &Message) -> Result<(), SinkError> {
        if matches!(m, Message::TruePose(_)) {
            // True poses after all (a simulated run relabelled, replayed): they feed the view.
            self.field_viz = None;
        }
        let Some(f) = &mut self.field_viz else { return Ok(()) };
        if let Message::Reference(r) = m {
            if let Some(slot) = f.references.get_mut(r.robot_id.index()) {
                let p = &r.reference;
                *slot = Some(Pose2D { x: p.x, y: p.y, theta: p.theta });
            }
        }
        if log_time_ns < f.next_ns {
            return Ok(());
        }
        f.next_ns = (log_time_ns / VIZ_PERIOD_NS + 1) * VIZ_PERIOD_NS;
        let planar = |p: &Pose2D| Pose::planar(p.x, p.y, p.theta);
        let refs: Vec<Pose> = f.references.iter().flatten().map(planar).collect();
        let est: Vec<Pose> = self.estimates.iter().flatten().map(planar).collect();
        if est.len() == self.robots {
            self.write_viz(VIZ_ESTIMATE, log_time_ns, est)?;
        }
        if refs.len() == self.robots {
            self.write_viz(VIZ_REFERENCE, log_time_ns, refs)?;
        }
        Ok(())
    }

    /// Keeps the Foxglove view in step: every [`VIZ_PERIOD_NS`], after the last robot's
    /// truth, the true, estimated (latest) and reference poses of every robot.
    fn update_viz(&mut self, log_time_ns: u64, m: &Message) -> Result<(), SinkError> {
        match m {
            Message::UkfState(u) => {
                if let Some(e) = self.estimates.get_mut(u.robot_id.index()) {
                    *e = Some(u.mean);
                }
            }
            Message::TruePose(p) => {
                if !p.stamp_ns.is_multiple_of(VIZ_PERIOD_NS) {
                    return Ok(());
                }
                self.truth_batch.push(Pose::planar(p.pose.x, p.pose.y, p.pose.theta));
                self.reference_batch.push(Pose::planar(p.reference.x, p.reference.y, p.reference.theta));
                if p.robot_id.index() == self.robots - 1 && p.stamp_ns.is_multiple_of(VIZ_PERIOD_NS) {
                    let truth = std::mem::take(&mut self.truth_batch);
                    let reference = std::mem::take(&mut self.reference_batch);
                    self.write_viz(VIZ_TRUTH, log_time_ns, truth)?;
                    self.write_viz(VIZ_REFERENCE, log_time_ns, reference)?;
                    let est: Vec<Pose> =
                        self.estimates.iter().flatten().map(|e| Pose::planar(e.x, e.y, e.theta)).collect();
                    // One pose per robot in id order: only once every robot has an estimate.
                    if est.len() == self.robots {
                        self.write_viz(VIZ_ESTIMATE, log_time_ns, est)?;
                    }
                }
            }
            _ => {}
        }
        Ok(())
    }

    /// Messages written so far, on every topic.
    pub fn messages_written(&self) -> u64 {
        self.written
    }

    /// Ends the recording with the given end metadata and the summary section. A disk that
    /// refuses the last writes is a [`RecordRunError::Run`] with a [`WriteFailed`] cause, as
    /// during the run.
    pub(crate) fn finish_with(mut self, end: EndInfo) -> Result<W, RecordRunError> {
        let path = self.path.clone();
        let werr = |e: mcap::McapError| match e {
            mcap::McapError::Io(_) => RecordRunError::Run(write_error(&path, e)),
            other => RecordRunError::Log(LogError::Write { path: path.clone(), source: other }),
        };
        self.writer
            .write_metadata(&Metadata { name: END_METADATA.into(), metadata: end.to_metadata() })
            .map_err(werr)?;
        self.writer.finish().map_err(werr)?;
        Ok(self.writer.into_inner())
    }
}

impl<W: Write + Seek> Recorder<W> {
    /// Writes a message whose JSON (`message.write_json`) was encoded elsewhere: what
    /// [`Sink::record`] does after encoding, so the file is the same whoever encodes.
    pub fn record_encoded(
        &mut self,
        log_time_ns: u64,
        publish_time_ns: u64,
        message: &Message,
        json: &[u8],
    ) -> Result<(), SinkError> {
        let key = message.topic_key();
        let id = match self.by_key.get(&key) {
            Some(id) => *id,
            None => {
                let id = self.channel(&message.topic(), message.schema_name())?;
                self.by_key.insert(key, id);
                id
            }
        };
        self.write_on(id, log_time_ns, publish_time_ns, json)?;
        self.update_viz(log_time_ns, message)?;
        self.update_field_viz(log_time_ns, message)
    }
}

impl<W: Write + Seek> Sink for Recorder<W> {
    fn record(&mut self, log_time_ns: u64, publish_time_ns: u64, message: &Message) -> Result<(), SinkError> {
        let mut buf = std::mem::take(&mut self.buf);
        buf.clear();
        message.write_json(&mut buf);
        let written = self.record_encoded(log_time_ns, publish_time_ns, message, &buf);
        self.buf = buf;
        written
    }
}
