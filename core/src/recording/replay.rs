//! Replay (DESIGN.md §5). Re-execution feeds a recording's logged inputs to a fresh
//! [`Centre`] built from its metadata and compares every output with the logged one;
//! resimulation rebuilds the world from the recording and closes the loop again with
//! another strategy or overrides (a counterfactual).
//!
//! Both stream the recording: memory stays flat whatever its length.

use crate::analysis::jsondiff::{first_difference, Tolerance};
use crate::config::{apply_override, Config, ConfigError};
use crate::controller::centre::{Centre, Emitted};
use crate::controller::trigger::Strategy;
use crate::recording::reader::{parse_message, read_run_info, Item, RecordingReader};
use crate::recording::{EndInfo, LogError, RunInfo, END_METADATA};
use crate::sim::engine::{self, RunOutcome, Sink, SinkError};
use formlog_schemas::{Message, UkfPhase};
use serde::Serialize;
use serde_json::Value;
use std::collections::BTreeMap;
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
    /// Camera measurements fed to the Centre.
    pub inputs: u64,
    /// The first divergence, in log order.
    pub first_divergence: Option<Divergence>,
    /// The end of the span the recording covers, ns (its `formlog.end`, else just past its
    /// last message).
    pub covered_until_ns: u64,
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

/// Tie-break of outputs at equal emission times, as in the engine: corrections made on a
/// measurement's arrival come before outputs of a decision.
const ARRIVAL: u8 = 0;
const DECISION: u8 = 1;

/// The schemas of the messages the Centre emits.
const CENTRE_OUTPUTS: [&str; 5] = [
    "formlog.MeasurementRequest",
    "formlog.UkfState",
    "formlog.TriggerDecision",
    "formlog.VelocityCommand",
    "formlog.Reference",
];

/// The recording's world and strategy, ready to rebuild a Centre or a world.
pub struct Source {
    /// Run metadata.
    pub run: RunInfo,
    /// The recorded configuration.
    pub config: Config,
    /// The recorded strategy.
    pub strategy: Strategy,
}

/// Reads the run metadata and configuration of a formlog recording.
pub fn source(path: &Path) -> Result<Source, LogError> {
    let run = read_run_info(path)?;
    let config = run.config(path)?;
    let strategy = run.strategy.parse().map_err(|e: crate::controller::trigger::UnknownStrategy| {
        LogError::BadMetadata { path: path.to_path_buf(), detail: e.to_string() }
    })?;
    Ok(Source { run, config, strategy })
}

struct Reexecution {
    centre: Centre,
    delta: u64,
    next_tick: u64,
    end_ns: u64,
    seq: u64,
    /// Replayed outputs not yet matched, per topic, by (emission time, tie-break, order).
    pending: BTreeMap<String, BTreeMap<(u64, u8, u64), Message>>,
}

impl Reexecution {
    fn keep(&mut self, outputs: Vec<Emitted>, order: u8) {
        for Emitted { at_ns, message } in outputs {
            self.seq += 1;
            self.pending.entry(message.topic()).or_default().insert((at_ns, order, self.seq), message);
        }
    }

    /// Runs the Centre's clock through every grid tick before (or up to) `t`.
    fn ticks_until(&mut self, t: u64, inclusive: bool) {
        while self.next_tick < self.end_ns && (self.next_tick < t || (inclusive && self.next_tick == t)) {
            let out = self.centre.on_tick(self.next_tick);
            self.keep(out, DECISION);
            self.next_tick += self.delta;
        }
    }

    /// True when a replayed output on `topic` is due at or before `t`.
    fn has_pending(&self, topic: &str, t: u64) -> bool {
        self.pending.get(topic).and_then(|m| m.first_key_value()).is_some_and(|(k, _)| k.0 <= t)
    }

    fn take(&mut self, topic: &str) -> Option<(u64, Message)> {
        let entry = self.pending.get_mut(topic)?.pop_first()?;
        Some((entry.0 .0, entry.1))
    }
}

fn to_value(m: &Message) -> Value {
    serde_json::from_slice(&m.to_json()).expect("messages are JSON")
}

/// Re-executes a recording: its inputs into a fresh Centre, every output compared.
/// `sink` receives the replayed recording (logged world messages, replayed Centre outputs).
pub fn reexecute(path: &Path, sink: &mut dyn Sink) -> Result<ReplayReport, LogError> {
    let src = source(path)?;
    if src.run.world != "simulation" && src.run.world != "field" {
        return Err(LogError::BadMetadata {
            path: path.to_path_buf(),
            detail: format!("unknown world `{}`", src.run.world),
        });
    }
    let mut rx = Reexecution {
        centre: Centre::new(&src.config, src.strategy),
        delta: src.config.delta_ns(),
        next_tick: 0,
        end_ns: src.config.duration_ns(),
        seq: 0,
        pending: BTreeMap::new(),
    };
    let start = rx.centre.start(0);
    rx.keep(start, DECISION);
    let mut report = ReplayReport::default();
    let mut last_log = 0;
    let mut end: Option<EndInfo> = None;
    let sink_err = |e: SinkError| LogError::Write { path: path.to_path_buf(), detail: e.0 };
    let mut reader = RecordingReader::open(path)?;
    while let Some(item) = reader.next() {
        let (channel, header, data) = match item? {
            Item::Message { channel, header, data } => (channel, header, data),
            Item::Metadata(m) if m.name == END_METADATA => {
                end = EndInfo::from_metadata(&m.metadata);
                continue;
            }
            _ => continue,
        };
        let schema = channel.schema_name.as_str();
        let log = header.log_time;
        last_log = last_log.max(log);
        match schema {
            "formlog.CameraMeasurement" => {
                let logged = parse_message(path, channel, data)?;
                let Message::CameraMeasurement(m) = &logged else { unreachable!("parsed by schema") };
                rx.ticks_until(log, false);
                let out = rx.centre.on_measurement(log, m);
                rx.keep(out, ARRIVAL);
                report.inputs += 1;
                sink.record(log, header.publish_time, &logged).map_err(sink_err)?;
            }
            s if CENTRE_OUTPUTS.contains(&s) => {
                // Corrections happen on a measurement's arrival; everything else on a decision.
                let correction = s == "formlog.UkfState"
                    && matches!(parse_message(path, channel, data)?, Message::UkfState(u) if u.phase == UkfPhase::Correct);
                let topic = channel.topic.clone();
                if !correction {
                    // Ticks before this instant have run in the recording. The tick at this
                    // very instant runs after its measurements arrived: only when the output
                    // cannot have come from anything earlier (τ_c = 0).
                    rx.ticks_until(log, false);
                    if !rx.has_pending(&topic, log) {
                        rx.ticks_until(log, true);
                    }
                }
                *report.compared.entry(topic.clone()).or_insert(0) += 1;
                match rx.take(&topic) {
                    None => {
                        let logged: Value = serde_json::from_slice(data).unwrap_or(Value::Null);
                        report.diverge(Divergence {
                            topic,
                            log_time_ns: log,
                            field: String::new(),
                            logged,
                            replayed: Value::Null,
                        });
                        sink.record(log, header.publish_time, &parse_message(path, channel, data)?)
                            .map_err(sink_err)?;
                    }
                    Some((at, replayed)) => {
                        let bytes = replayed.to_json();
                        if at != log {
                            report.diverge(Divergence {
                                topic,
                                log_time_ns: log,
                                field: "log_time_ns".into(),
                                logged: log.into(),
                                replayed: at.into(),
                            });
                        } else if bytes != data {
                            // Equal bytes are equal messages (serialization is deterministic);
                            // otherwise the decoded values decide (a re-encoded log may order keys differently).
                            let lv: Value = serde_json::from_slice(data).unwrap_or(Value::Null);
                            let rv: Value = serde_json::from_slice(&bytes).expect("messages are JSON");
                            if let Some(d) = first_difference(&lv, &rv, Tolerance::EXACT, &[]) {
                                report.diverge(Divergence {
                                    topic,
                                    log_time_ns: log,
                                    field: d.path,
                                    logged: d.a,
                                    replayed: d.b,
                                });
                            }
                        }
                        sink.record(at, at, &replayed).map_err(sink_err)?;
                    }
                }
            }
            // World messages pass through to the replayed recording; viz is derived again.
            "formlog.TruePose" | "formlog.NetworkEvent" if sink.wants_world() => {
                sink.record(log, header.publish_time, &parse_message(path, channel, data)?)
                    .map_err(sink_err)?;
            }
            _ => {}
        }
    }
    // Outputs the replay made within the recorded span that the log does not have.
    let covered = end.map_or(last_log + 1, |e| e.end_ns);
    report.covered_until_ns = covered;
    rx.end_ns = rx.end_ns.min(covered);
    rx.ticks_until(covered, false);
    let leftovers: Vec<(String, u64, Message)> = std::mem::take(&mut rx.pending)
        .into_iter()
        .flat_map(|(topic, msgs)| msgs.into_iter().map(move |(k, m)| (topic.clone(), k.0, m)))
        .filter(|(_, at, _)| *at < covered)
        .collect();
    let mut leftovers = leftovers;
    leftovers.sort_by_key(|(_, at, _)| *at);
    for (topic, at, m) in leftovers {
        *report.compared.entry(topic.clone()).or_insert(0) += 1;
        report.diverge(Divergence {
            topic,
            log_time_ns: at,
            field: String::new(),
            logged: Value::Null,
            replayed: to_value(&m),
        });
    }
    Ok(report)
}

/// A counterfactual: why it could not run.
#[derive(Debug, thiserror::Error)]
pub enum ResimulationError {
    /// The recording cannot be used.
    #[error(transparent)]
    Log(#[from] LogError),
    /// An override does not apply.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// The recording has no world to rebuild.
    #[error("{0}: a field recording has no world configuration to resimulate; only re-execution (formlog replay FILE) is possible")]
    Field(String),
    /// The new recording could not be written.
    #[error("{0}")]
    Sink(#[from] SinkError),
}

/// The configuration of a counterfactual: the recorded one with `overrides` applied.
pub fn counterfactual_config(
    path: &Path,
    src: &Source,
    overrides: &[String],
) -> Result<Config, ResimulationError> {
    if src.run.world != "simulation" {
        return Err(ResimulationError::Field(path.display().to_string()));
    }
    let mut table: toml::Table = toml::Table::try_from(&src.config).expect("config is TOML");
    for o in overrides {
        apply_override(&mut table, o)?;
    }
    let source_name = format!("{} (recorded scenario)", path.display());
    let cfg = Config::deserialize_table(table)
        .map_err(|detail| ConfigError { source_name: source_name.clone(), detail })?;
    cfg.validate().map_err(|detail| ConfigError { source_name, detail })?;
    Ok(cfg)
}

/// Resimulates the recording's world with `strategy`, feeding `sink`.
pub fn resimulate(
    cfg: &Config,
    strategy: Strategy,
    sink: &mut dyn Sink,
) -> Result<RunOutcome, ResimulationError> {
    Ok(engine::run(cfg, strategy, sink)?)
}
