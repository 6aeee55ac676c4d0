//! Replay (RULES.md §5). Re-execution feeds a recording's logged inputs to a fresh
//! [`Centre`] built from its metadata and compares every output with the logged one;
//! resimulation rebuilds the world from the recording and closes the loop again with
//! another strategy or overrides (a counterfactual).
//!
//! Re-execution knows nothing of how the inputs were produced: no engine rule, no tick
//! grid, no guess from the outputs' timing. The recording's `/centre/input` records are
//! the whole of what the Centre saw, in the order it saw them (RULES.md §1), so the same
//! code verifies a simulated run and a field capture. Both stream the recording: memory
//! stays flat whatever its length.

use crate::config::Config;
use crate::controller::centre::{Centre, Emitted};
use crate::controller::trigger::Strategy;
use crate::metrics::RunMetrics;
use crate::recording::jsondiff::{first_difference, Tolerance};
use crate::recording::readahead::ReadAhead;
use crate::recording::reader::{
    parse_message, read_run_info_given, read_summary, require_whole_given, ChannelInfo, Item,
};
use crate::recording::{EndInfo, LogError, RunInfo, WorldKind, END_METADATA};
use crate::runtime::RunSink;
use crate::sink::{Sink, SinkError};
use formlog_schemas::{CameraMeasurement, CentreInput, InputKind, Message, MessageKind};
use serde::Serialize;
use serde_json::Value;
use std::collections::{BTreeMap, VecDeque};
use std::path::Path;

/// The first output that differs between a recording and its replay.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Divergence {
    /// Topic of the message.
    pub topic: String,
    /// Log time of the logged message (or of the replayed one when the log has none), ns.
    pub log_time_ns: u64,
    /// Dotted field path; "log_time_ns" when only the time differs; "" for a missing message.
    pub field: String,
    /// The logged value (null when the log has no such message).
    pub logged: Value,
    /// The replayed value (null when the replay produced none).
    pub replayed: Value,
}

/// What a re-execution compared.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct ReplayReport {
    /// Centre outputs compared, per topic.
    pub compared: BTreeMap<String, u64>,
    /// Of those, the ones that differ (or are missing on one side), per topic.
    pub diverged: BTreeMap<String, u64>,
    /// Inputs fed to the Centre, per kind ("start", "tick", "measurement").
    pub inputs: BTreeMap<String, u64>,
    /// The first divergence, in log order.
    pub first_divergence: Option<Divergence>,
    /// The end of the span the recording covers, ns (its `formlog.end`, else just past its
    /// last message).
    pub covered_until_ns: u64,
    /// The metrics of the replayed stream (what `formlog.end` of a replayed copy holds).
    #[serde(skip)]
    pub metrics: RunMetrics,
}

impl ReplayReport {
    /// True when every output matched.
    pub fn identical(&self) -> bool {
        self.first_divergence.is_none()
    }

    fn diverge(&mut self, d: Divergence) {
        *self.diverged.entry(d.topic.clone()).or_insert(0) += 1;
        if self.first_divergence.is_none() {
            self.first_divergence = Some(d);
        }
    }
}

/// Why a re-execution could not run (differences are not errors: they are the report).
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    /// The recording cannot be read or used.
    #[error(transparent)]
    Log(#[from] LogError),
    /// The replayed copy could not be written.
    #[error(transparent)]
    Sink(#[from] SinkError),
    /// A recording that no Centre made: nothing to re-execute.
    #[error(
        "{path}: an {world} recording has no Centre inputs to re-execute (it holds poses and \
        commands only); formlog replay --strategy S --out CF.mcap resimulates it on its \
        calibrated world"
    )]
    NoCentre {
        /// The recording.
        path: String,
        /// Its world kind.
        world: &'static str,
    },
}

/// The schemas of the messages the Centre emits.
const CENTRE_OUTPUTS: [MessageKind; 6] = [
    MessageKind::MeasurementRequest,
    MessageKind::UkfState,
    MessageKind::TriggerDecision,
    MessageKind::VelocityCommand,
    MessageKind::Reference,
    MessageKind::RejectedInput,
];

/// A recording opened once (its summary read once): its world and strategy, ready to
/// rebuild a Centre or a world.
pub struct Source {
    /// The recording.
    pub path: std::path::PathBuf,
    /// Run metadata.
    pub run: RunInfo,
    /// The recorded configuration.
    pub config: Config,
    /// The recorded strategy.
    pub strategy: Strategy,
}

/// Reads the run metadata and configuration of a formlog recording, which must be whole (a
/// truncated or corrupt file is refused here as by every verb that reads it all).
pub fn source(path: &Path) -> Result<Source, LogError> {
    let summary = read_summary(path)?;
    let run = read_run_info_given(path, summary.as_ref())?;
    require_whole_given(path, summary.as_ref())?;
    run.require_current(path)?;
    let config = run.config(path)?;
    let strategy = run.strategy.parse().map_err(|e: crate::controller::trigger::UnknownStrategy| {
        LogError::BadMetadata { path: path.to_path_buf(), detail: e.to_string() }
    })?;
    Ok(Source { path: path.to_path_buf(), run, config, strategy })
}

/// A logged camera measurement waiting for the input record that carries its copy.
struct LoggedMeasurement {
    topic: String,
    log_time_ns: u64,
    measurement: CameraMeasurement,
}

/// The state of one re-execution: a fresh Centre, its outputs not yet matched with the
/// log's, and the logged measurements not yet matched with their input records.
struct Reexecution {
    centre: Centre,
    /// Replayed outputs not yet matched, per topic, in the order the Centre made them:
    /// (emission time, message, its JSON).
    pending: BTreeMap<String, VecDeque<(u64, Message, Vec<u8>)>>,
    /// The logged camera measurement whose input record should come next: the recorder
    /// writes each record just after its message, so at most one waits.
    measurement: Option<LoggedMeasurement>,
    /// A field recording logs each output when it left (observed), not at its modelled
    /// emission instant: its outputs are matched per topic in order and by content, and
    /// the modelled instants are compared inside the messages (their `_ns` fields).
    observed_times: bool,
    report: ReplayReport,
}

/// Adds one to a per-topic (or per-kind) count; the key is allocated only the first time.
fn count(counts: &mut BTreeMap<String, u64>, key: &str) {
    match counts.get_mut(key) {
        Some(n) => *n += 1,
        None => {
            counts.insert(key.to_string(), 1);
        }
    }
}

fn to_value(m: &Message) -> Value {
    serde_json::from_slice(&m.to_json()).expect("messages are JSON")
}

impl Reexecution {
    fn keep(&mut self, outputs: Vec<Emitted>) {
        for Emitted { at_ns, output } in outputs {
            let message = output.into_message();
            let bytes = message.to_json();
            self.pending.entry(message.topic()).or_default().push_back((at_ns, message, bytes));
        }
    }

    fn diverge(&mut self, topic: &str, log_time_ns: u64, field: String, logged: Value, replayed: Value) {
        self.report.diverge(Divergence { topic: topic.to_string(), log_time_ns, field, logged, replayed });
    }

    /// Feeds one input record; a measurement's copy must agree with the logged message.
    fn feed(&mut self, input: &CentreInput, log_time_ns: u64) {
        count(&mut self.report.inputs, kind_name(input.kind));
        if input.at_ns != log_time_ns {
            let (a, b) = (log_time_ns.into(), input.at_ns.into());
            self.diverge(formlog_schemas::topics::CENTRE_INPUT, log_time_ns, "at_ns".into(), a, b);
        }
        if let Some(copy) = &input.measurement {
            self.check_copy(copy, log_time_ns);
        }
        let outputs = self.centre.handle(input);
        self.keep(outputs);
    }

    fn check_copy(&mut self, copy: &CameraMeasurement, input_time_ns: u64) {
        let logged = self.measurement.take();
        if logged.as_ref().is_some_and(|l| l.measurement == *copy && l.log_time_ns == input_time_ns) {
            return;
        }
        let fed = to_value(&Message::CameraMeasurement(copy.clone()));
        let Some(logged) = logged else {
            let topic = formlog_schemas::topics::CENTRE_INPUT;
            self.diverge(topic, input_time_ns, "measurement".into(), Value::Null, fed);
            return;
        };
        let lv = to_value(&Message::CameraMeasurement(logged.measurement));
        let (field, a, b) = match first_difference(&lv, &fed, Tolerance::EXACT, &[]) {
            Some(d) => (d.path, d.a, d.b),
            None => ("log_time_ns".into(), logged.log_time_ns.into(), input_time_ns.into()),
        };
        self.diverge(&logged.topic, logged.log_time_ns, field, a, b);
    }

    /// A logged measurement arrived: the one before it, if still waiting, was never
    /// handed to the Centre.
    fn logged_measurement(&mut self, m: LoggedMeasurement) {
        self.uncarried();
        self.measurement = Some(m);
    }

    /// Reports the waiting logged measurement as one no input record carried.
    fn uncarried(&mut self) {
        if let Some(m) = self.measurement.take() {
            let logged = to_value(&Message::CameraMeasurement(m.measurement));
            self.diverge(&m.topic, m.log_time_ns, String::new(), logged, Value::Null);
        }
    }

    /// Compares one logged output with the replayed one emitted at the same instant on
    /// the same topic. The log holds outputs in the order they left the Centre, which a
    /// driver decides (a correction may leave between a decision and its outputs), so
    /// outputs are matched by emission time, and by content among equal times.
    fn compare(&mut self, channel: &ChannelInfo, log: u64, data: &[u8]) -> Option<(u64, Message)> {
        let topic = channel.topic.as_str();
        count(&mut self.report.compared, topic);
        if !self.pending.contains_key(topic) {
            self.pending.insert(topic.to_string(), VecDeque::new());
        }
        let queue = self.pending.get_mut(topic).expect("inserted above");
        let index = match self.observed_times {
            true => queue.iter().position(|(_, _, bytes)| bytes == data),
            false => queue
                .iter()
                .position(|(at, _, bytes)| *at == log && bytes == data)
                .or_else(|| queue.iter().position(|(at, _, _)| *at == log)),
        }
        .unwrap_or(0);
        let Some((at, replayed, bytes)) = queue.remove(index) else {
            let logged: Value = serde_json::from_slice(data).unwrap_or(Value::Null);
            self.diverge(topic, log, String::new(), logged, Value::Null);
            return None;
        };
        let at = if self.observed_times { log } else { at };
        if at != log {
            self.diverge(topic, log, "log_time_ns".into(), log.into(), at.into());
        } else if bytes != data {
            // Equal bytes are equal messages (serialization is deterministic); otherwise the
            // decoded values decide (a re-encoded log may order keys differently).
            let lv: Value = serde_json::from_slice(data).unwrap_or(Value::Null);
            let rv: Value = serde_json::from_slice(&bytes).expect("messages are JSON");
            if let Some(d) = first_difference(&lv, &rv, Tolerance::EXACT, &[]) {
                self.diverge(topic, log, d.path, d.a, d.b);
            }
        }
        Some((at, replayed))
    }

    /// What is left once the log is read: replayed outputs the log does not have, of those
    /// emitted before `missing_before`, and logged measurements no input carried.
    fn finish(mut self, covered: u64, missing_before: u64) -> ReplayReport {
        self.uncarried();
        let mut leftovers: Vec<(String, u64, Message)> = std::mem::take(&mut self.pending)
            .into_iter()
            .flat_map(|(topic, msgs)| msgs.into_iter().map(move |(at, m, _)| (topic.clone(), at, m)))
            .filter(|(_, at, _)| *at < missing_before)
            .collect();
        leftovers.sort_by_key(|(_, at, _)| *at);
        for (topic, at, m) in leftovers {
            *self.report.compared.entry(topic.clone()).or_insert(0) += 1;
            self.diverge(&topic, at, String::new(), Value::Null, to_value(&m));
        }
        self.report.covered_until_ns = covered;
        self.report
    }
}

fn kind_name(kind: InputKind) -> &'static str {
    match kind {
        InputKind::Start => "start",
        InputKind::Tick => "tick",
        InputKind::Measurement => "measurement",
    }
}

/// Re-executes a recording: its recorded inputs, in order, into a fresh Centre; every
/// output compared with the logged one. `sink` receives the replayed recording (logged
/// world messages and inputs, replayed Centre outputs): a [`super::Session`]'s, or
/// `Metered::new(NullSink)` to only compare.
pub fn reexecute(src: &Source, sink: &mut RunSink<'_>) -> Result<ReplayReport, ReplayError> {
    let path = src.path.as_path();
    if matches!(src.run.world, WorldKind::Imported | WorldKind::Emulation) {
        return Err(ReplayError::NoCentre { path: path.display().to_string(), world: src.run.world.name() });
    }
    let mut rx = Reexecution {
        centre: Centre::new(&src.config, src.strategy),
        pending: BTreeMap::new(),
        measurement: None,
        observed_times: src.run.world == WorldKind::Field,
        report: ReplayReport::default(),
    };
    let mut last_log = 0;
    let mut end: Option<EndInfo> = None;
    // Decompression, and parsing the inputs, run ahead on another core; the items and
    // errors are the reader's and parse_message's, in file order.
    let mut reader = ReadAhead::parsing(path, PARSED_AHEAD)?;
    while let Some(item) = reader.next_parsed() {
        let (item, parsed) = item?;
        let parsed = |channel, data| parsed.unwrap_or_else(|| parse_message(path, channel, data));
        let (channel, header, data) = match item {
            Item::Message { channel, header, data } => (channel, header, data),
            Item::Metadata(m) if m.name == END_METADATA => {
                end = EndInfo::from_metadata(&m.metadata);
                continue;
            }
            _ => continue,
        };
        let log = header.log_time;
        last_log = last_log.max(log);
        match channel.kind {
            Some(MessageKind::CentreInput) => {
                let message = parsed(channel, data)?;
                if let Message::CentreInput(input) = &message {
                    rx.feed(input, log);
                }
                sink.record(log, header.publish_time, &message)?;
            }
            Some(MessageKind::CameraMeasurement) => {
                let message = parsed(channel, data)?;
                if let Message::CameraMeasurement(m) = &message {
                    let topic = channel.topic.clone();
                    rx.logged_measurement(LoggedMeasurement {
                        topic,
                        log_time_ns: log,
                        measurement: m.clone(),
                    });
                }
                sink.record(log, header.publish_time, &message)?;
            }
            // A capture's safety stops are the driver's, not the Centre's: passed through.
            Some(MessageKind::VelocityCommand) if is_safety_stop(path, channel, data)? => {
                sink.record(log, header.publish_time, &parse_message(path, channel, data)?)?;
            }
            Some(s) if CENTRE_OUTPUTS.contains(&s) => match rx.compare(channel, log, data) {
                Some((at, replayed)) => sink.record(at, at, &replayed)?,
                None => sink.record(log, header.publish_time, &parse_message(path, channel, data)?)?,
            },
            // World messages pass through to the replayed recording; viz is derived again.
            Some(
                MessageKind::TruePose
                | MessageKind::NetworkEvent
                | MessageKind::RejectedDatagram
                | MessageKind::CommandAck
                | MessageKind::ClockSample
                | MessageKind::LinkCounts,
            ) if sink.wants_world() => {
                sink.record(log, header.publish_time, &parse_message(path, channel, data)?)?;
            }
            _ => {}
        }
    }
    // A recording cut short (no `formlog.end`: killed, then recovered to its last whole
    // chunk) covers its last instant too, but may have lost the rest of that instant's
    // outputs with the next chunk: an output the log lacks is missing only before it.
    let (covered, missing_before) = end.map_or((last_log + 1, last_log), |e| (e.end_ns, e.end_ns));
    let mut report = rx.finish(covered, missing_before);
    report.metrics = sink.metrics();
    Ok(report)
}

/// The schemas re-execution parses every message of (it feeds them to the Centre), so
/// their parsing can move to the read-ahead thread.
const PARSED_AHEAD: &[MessageKind] = &[MessageKind::CentreInput, MessageKind::CameraMeasurement];

/// Whether a logged command is a capture's safety stop: its `stop` field read (the other
/// fields skipped), however the JSON is spaced or its keys ordered.
fn is_safety_stop(path: &Path, channel: &ChannelInfo, data: &[u8]) -> Result<bool, LogError> {
    #[derive(serde::Deserialize)]
    struct Stop {
        stop: bool,
    }
    match serde_json::from_slice::<Stop>(data) {
        Ok(s) => Ok(s.stop),
        // Not a command: parsing it whole says what is wrong with it.
        Err(_) => parse_message(path, channel, data).map(|_| false),
    }
}
