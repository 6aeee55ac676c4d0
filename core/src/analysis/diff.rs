//! Diff of two recordings: the channel schemas of each topic compared (`schemadiff`),
//! messages aligned per topic in order, every field and the log time compared (with optional
//! tolerances; angles and orientations as angles), metrics side by side, metadata apart.
//! Both files are streamed; memory is bounded by how far their topics drift apart in time.

use crate::analysis::jsondiff::{field_deltas, first_difference_with, Comparison, Tolerance};
use crate::analysis::metrics::RunMetrics;
use crate::analysis::schemadiff::{channel_schemas, schema_differences, SchemaDifference};
use crate::recording::inspect::inspect;
use crate::recording::reader::{read_run_info, Item, RecordingReader};
use crate::recording::{LogError, RunInfo};
use rayon::prelude::*;
use serde::Serialize;
use serde_json::Value;
use std::collections::{BTreeMap, VecDeque};
use std::path::Path;

/// What to compare.
#[derive(Debug, Clone, Default)]
pub struct DiffOptions {
    /// Only these topics (all when empty).
    pub topics: Vec<String>,
    /// Number tolerance.
    pub tolerance: Tolerance,
    /// Field paths to skip (`state.x`, `covariance`; `log_time_ns` skips the log time).
    pub ignore: Vec<String>,
    /// Do not compare the channels' schemas.
    pub ignore_schemas: bool,
}

impl DiffOptions {
    /// How a pair of messages is compared: headings and orientations as angles.
    fn comparison(&self) -> Comparison<'_> {
        Comparison { tolerance: self.tolerance, ignore: &self.ignore, angles: true }
    }
}

/// The largest differences of one numeric field.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct FieldStats {
    /// max |a − b| (for an angle the wrapped difference, for an orientation the rotation
    /// angle between the two, radians).
    pub max_abs: f64,
    /// max |a − b| / max(|a|, |b|).
    pub max_rel: f64,
}

/// One topic of the diff.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct TopicDiff {
    /// Messages in A.
    pub count_a: u64,
    /// Messages in B.
    pub count_b: u64,
    /// Aligned pairs that differ, plus messages only one file has.
    pub differing: u64,
    /// Per numeric field (that differs somewhere), the largest differences.
    pub fields: BTreeMap<String, FieldStats>,
}

/// The first difference found, in log order.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FirstDivergence {
    /// Topic.
    pub topic: String,
    /// 0-based index of the message within its topic.
    pub index: u64,
    /// Log time (of A's message, or B's when A has none), ns.
    pub log_time_ns: u64,
    /// Dotted field path ("log_time_ns" for the time, "" when one file lacks the message).
    pub field: String,
    /// A's value.
    pub a: Value,
    /// B's value.
    pub b: Value,
}

/// A metadata key whose value differs.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MetadataDifference {
    /// The key of `formlog.run`.
    pub key: String,
    /// A's value.
    pub a: Value,
    /// B's value.
    pub b: Value,
}

/// Metrics of both runs with B − A.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MetricsComparison {
    /// Per robot: {id, a: {updates, d_rms_m, d_l2_m}, b: {...}, delta: {...}}.
    pub robots: Vec<Value>,
    /// The formation, same shape.
    pub formation: Value,
    /// Wireless messages: {a, b, delta}.
    pub wireless_messages: Value,
}

/// The outcome of a diff.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct DiffReport {
    /// Per topic.
    pub topics: BTreeMap<String, TopicDiff>,
    /// The first difference.
    pub first_divergence: Option<FirstDivergence>,
    /// Metrics side by side (both formlog recordings).
    pub metrics: Option<MetricsComparison>,
    /// `formlog.run` keys that differ (they do not change the verdict).
    pub metadata_differences: Vec<MetadataDifference>,
    /// Topics whose channel schemas differ (empty when schemas are ignored).
    pub schema_differences: Vec<SchemaDifference>,
}

impl DiffReport {
    /// True when no message and no schema differs.
    pub fn equivalent(&self) -> bool {
        self.first_divergence.is_none() && self.schema_differences.is_empty()
    }
}

struct Pending {
    log_time: u64,
    json: bool,
    raw: Vec<u8>,
}

impl Pending {
    /// The decoded message (null for a payload that is not JSON); decoded only when needed.
    fn value(&self) -> Value {
        if self.json {
            serde_json::from_slice(&self.raw).unwrap_or(Value::Null)
        } else {
            Value::Null
        }
    }
}

struct Side {
    reader: RecordingReader,
    done: bool,
    last_time: u64,
}

impl Side {
    /// Reads the next message and its topic.
    fn next(&mut self, topics: &[String]) -> Result<Option<(String, Pending)>, LogError> {
        while let Some(item) = self.reader.next() {
            if let Item::Message { channel, header, data } = item? {
                if !topics.is_empty() && !topics.contains(&channel.topic) {
                    continue;
                }
                self.last_time = header.log_time;
                let json = channel.message_encoding == "json";
                return Ok(Some((
                    channel.topic.clone(),
                    Pending { log_time: header.log_time, json, raw: data.to_vec() },
                )));
            }
        }
        self.done = true;
        Ok(None)
    }
}

/// Most messages one side may hold unmatched on a topic before that topic is set aside
/// and compared later in a pass of its own (two filtered readers in lockstep): memory stays
/// bounded however far two recordings drift apart.
const MAX_PENDING: usize = 2_000;

#[cfg(not(test))]
fn max_pending() -> usize {
    MAX_PENDING
}

// Tests set their own cap to exercise the set-aside pass on small files.
#[cfg(test)]
thread_local!(static TEST_CAP: std::cell::Cell<usize> = const { std::cell::Cell::new(MAX_PENDING) });
#[cfg(test)]
fn max_pending() -> usize {
    TEST_CAP.with(|c| c.get())
}

#[derive(Default)]
struct Alignment {
    a: BTreeMap<String, VecDeque<Pending>>,
    b: BTreeMap<String, VecDeque<Pending>>,
    index: BTreeMap<String, u64>,
    /// The first difference of each topic.
    firsts: BTreeMap<String, FirstDivergence>,
}

/// Compares two recordings.
pub fn diff(a: &Path, b: &Path, opts: &DiffOptions) -> Result<DiffReport, LogError> {
    let mut report = DiffReport::default();
    let run_a = optional_run(a)?;
    let run_b = optional_run(b)?;
    if let (Some(ra), Some(rb)) = (&run_a, &run_b) {
        report.metadata_differences = metadata_differences(ra, rb);
        let (ia, ib) = (inspect(a)?, inspect(b)?);
        if let (Some(ma), Some(mb)) = (ia.metrics, ib.metrics) {
            report.metrics = Some(compare_metrics(&ma, &mb));
        }
    }
    if !opts.ignore_schemas {
        report.schema_differences =
            schema_differences(&channel_schemas(a)?, &channel_schemas(b)?, &opts.topics);
    }
    let mut state = Alignment::default();
    let deferred = align(a, b, opts, &opts.topics, max_pending(), &mut report, &mut state)?;
    // Each set-aside topic reads both files again: the passes are independent, so they run
    // on every core, and their findings are merged in the order the topics were set aside.
    let passes: Vec<Result<(TopicDiff, Option<FirstDivergence>), LogError>> =
        deferred.par_iter().map(|topic| align_by_index(a, b, opts, topic)).collect();
    for (topic, pass) in deferred.into_iter().zip(passes) {
        let (entry, first) = pass?;
        if let Some(first) = first {
            note_first(&mut state.firsts, first);
        }
        report.topics.insert(topic, entry);
    }
    report.first_divergence =
        state.firsts.into_values().min_by(|x, y| (x.log_time_ns, &x.topic).cmp(&(y.log_time_ns, &y.topic)));
    Ok(report)
}

/// One topic in a pass of its own: the n-th message of A against the n-th of B, read in
/// lockstep, so nothing is held whatever the two files' rates. Returns the topic's
/// findings and its first difference.
fn align_by_index(
    a: &Path,
    b: &Path,
    opts: &DiffOptions,
    topic: &str,
) -> Result<(TopicDiff, Option<FirstDivergence>), LogError> {
    let mut report = DiffReport::default();
    let mut firsts = BTreeMap::new();
    lockstep(a, b, opts, topic, &mut report, &mut firsts)?;
    Ok((report.topics.remove(topic).unwrap_or_default(), firsts.remove(topic)))
}

fn lockstep(
    a: &Path,
    b: &Path,
    opts: &DiffOptions,
    topic: &str,
    report: &mut DiffReport,
    firsts: &mut BTreeMap<String, FirstDivergence>,
) -> Result<(), LogError> {
    let only = [topic.to_string()];
    let mut sa = Side { reader: RecordingReader::open(a)?, done: false, last_time: 0 };
    let mut sb = Side { reader: RecordingReader::open(b)?, done: false, last_time: 0 };
    let check_time = !opts.ignore.iter().any(|i| i == "log_time_ns");
    let mut index = 0;
    loop {
        let na = if sa.done { None } else { sa.next(&only)? };
        let nb = if sb.done { None } else { sb.next(&only)? };
        let entry = report.topics.entry(topic.to_string()).or_default();
        let unmatched = match (na, nb) {
            (None, None) => return Ok(()),
            (Some((_, pa)), Some((_, pb))) => {
                entry.count_a += 1;
                entry.count_b += 1;
                compare_pair(report, firsts, topic, index, &pa, &pb, opts, check_time);
                None
            }
            (Some((_, pa)), None) => {
                entry.count_a += 1;
                Some((pa.log_time, pa.value(), Value::Null))
            }
            (None, Some((_, pb))) => {
                entry.count_b += 1;
                Some((pb.log_time, Value::Null, pb.value()))
            }
        };
        if let Some((log_time_ns, va, vb)) = unmatched {
            report.topics.get_mut(topic).expect("counted").differing += 1;
            let d = FirstDivergence {
                topic: topic.to_string(),
                index,
                log_time_ns,
                field: String::new(),
                a: va,
                b: vb,
            };
            note_first(firsts, d);
        }
        index += 1;
    }
}

/// One pass over both files, restricted to `topics` (all when empty). Returns the topics
/// set aside because one side ran more than `cap` messages ahead on them.
fn align(
    a: &Path,
    b: &Path,
    opts: &DiffOptions,
    topics: &[String],
    cap: usize,
    report: &mut DiffReport,
    state: &mut Alignment,
) -> Result<Vec<String>, LogError> {
    let mut sa = Side { reader: RecordingReader::open(a)?, done: false, last_time: 0 };
    let mut sb = Side { reader: RecordingReader::open(b)?, done: false, last_time: 0 };
    let check_time = !opts.ignore.iter().any(|i| i == "log_time_ns");
    let mut deferred: Vec<String> = Vec::new();
    while !(sa.done && sb.done) {
        // Advance the side that is behind in log time, so both stay close.
        let from_a = !sa.done && (sb.done || sa.last_time <= sb.last_time);
        let next = if from_a { sa.next(topics)? } else { sb.next(topics)? };
        let Some((topic, pending)) = next else { continue };
        if deferred.contains(&topic) {
            continue;
        }
        let entry = report.topics.entry(topic.clone()).or_default();
        let (mine, theirs) = if from_a {
            entry.count_a += 1;
            (&mut state.a, &mut state.b)
        } else {
            entry.count_b += 1;
            (&mut state.b, &mut state.a)
        };
        match theirs.get_mut(&topic).and_then(|d| d.pop_front()) {
            Some(other) => {
                let (pa, pb) = if from_a { (pending, other) } else { (other, pending) };
                let index = state.index.entry(topic.clone()).or_insert(0);
                let i = *index;
                *index += 1;
                compare_pair(report, &mut state.firsts, &topic, i, &pa, &pb, opts, check_time);
            }
            None if (if from_a { sb.done } else { sa.done }) => {
                // The other file has ended: this message can never be matched.
                let index = state.index.get(&topic).copied().unwrap_or(0)
                    + mine.get(&topic).map_or(0, |q| q.len() as u64);
                let (va, vb) =
                    if from_a { (pending.value(), Value::Null) } else { (Value::Null, pending.value()) };
                entry.differing += 1;
                let d = FirstDivergence {
                    topic: topic.clone(),
                    index,
                    log_time_ns: pending.log_time,
                    field: String::new(),
                    a: va,
                    b: vb,
                };
                note_first(&mut state.firsts, d);
            }
            None => {
                let queue = mine.entry(topic.clone()).or_default();
                queue.push_back(pending);
                if queue.len() > cap {
                    // Start this topic over in a pass of its own.
                    state.a.remove(&topic);
                    state.b.remove(&topic);
                    state.index.remove(&topic);
                    state.firsts.remove(&topic);
                    report.topics.remove(&topic);
                    deferred.push(topic);
                }
            }
        }
    }
    // Messages only one file has.
    for (queues, in_a) in [(std::mem::take(&mut state.a), true), (std::mem::take(&mut state.b), false)] {
        for (topic, left) in queues {
            for (k, p) in left.iter().enumerate() {
                let index = state.index.get(&topic).copied().unwrap_or(0) + k as u64;
                report.topics.get_mut(&topic).expect("counted").differing += 1;
                let (va, vb) = if in_a { (p.value(), Value::Null) } else { (Value::Null, p.value()) };
                let d = FirstDivergence {
                    topic: topic.clone(),
                    index,
                    log_time_ns: p.log_time,
                    field: String::new(),
                    a: va,
                    b: vb,
                };
                note_first(&mut state.firsts, d);
            }
        }
    }
    Ok(deferred)
}

fn optional_run(path: &Path) -> Result<Option<RunInfo>, LogError> {
    match read_run_info(path) {
        Ok(r) => Ok(Some(r)),
        Err(LogError::Foreign { .. }) => Ok(None),
        Err(e) => Err(e),
    }
}

/// Keeps, per topic, the difference at the lowest message index.
fn note_first(firsts: &mut BTreeMap<String, FirstDivergence>, d: FirstDivergence) {
    match firsts.get(&d.topic) {
        Some(f) if f.index <= d.index => {}
        _ => {
            firsts.insert(d.topic.clone(), d);
        }
    }
}

#[allow(clippy::too_many_arguments)] // one aligned pair and where its findings go
fn compare_pair(
    report: &mut DiffReport,
    firsts: &mut BTreeMap<String, FirstDivergence>,
    topic: &str,
    index: u64,
    a: &Pending,
    b: &Pending,
    opts: &DiffOptions,
    check_time: bool,
) {
    let entry = report.topics.get_mut(topic).expect("counted");
    let mut difference = None;
    if check_time && a.log_time != b.log_time {
        difference = Some(("log_time_ns".to_string(), Value::from(a.log_time), Value::from(b.log_time)));
    }
    if a.raw != b.raw {
        let (va, vb) = (a.value(), b.value());
        let cmp = opts.comparison();
        field_deltas(&va, &vb, &cmp, &mut |path, d| {
            if d.abs > 0.0 {
                let s = entry.fields.entry(path.to_string()).or_default();
                s.max_abs = s.max_abs.max(d.abs);
                s.max_rel = s.max_rel.max(d.relative());
            }
        });
        if difference.is_none() {
            let d = if va.is_null() && vb.is_null() {
                Some(("".to_string(), Value::Null, Value::Null)) // non-JSON payloads that differ
            } else {
                first_difference_with(&va, &vb, &cmp).map(|d| (d.path, d.a, d.b))
            };
            difference = d;
        }
    }
    if let Some((field, va, vb)) = difference {
        entry.differing += 1;
        let d =
            FirstDivergence { topic: topic.to_string(), index, log_time_ns: a.log_time, field, a: va, b: vb };
        note_first(firsts, d);
    }
}

fn metadata_differences(a: &RunInfo, b: &RunInfo) -> Vec<MetadataDifference> {
    let (ma, mb) = (a.to_metadata(), b.to_metadata());
    let mut keys: Vec<&String> = ma.keys().chain(mb.keys()).collect();
    keys.sort();
    keys.dedup();
    keys.into_iter()
        .filter(|k| ma.get(*k) != mb.get(*k))
        .map(|k| {
            let parse = |v: Option<&String>| {
                v.map_or(Value::Null, |s| {
                    serde_json::from_str(s).unwrap_or_else(|_| Value::String(s.clone()))
                })
            };
            MetadataDifference { key: k.clone(), a: parse(ma.get(k)), b: parse(mb.get(k)) }
        })
        .collect()
}

/// One robot's or the formation's figures in a file: (updates, d_RMS, d_L2).
type Figures = (u64, f64, f64);

fn side((updates_a, d_a, l2_a): Figures, (updates_b, d_b, l2_b): Figures) -> Value {
    serde_json::json!({
        "a": {"updates": updates_a, "d_rms_m": d_a, "d_l2_m": l2_a},
        "b": {"updates": updates_b, "d_rms_m": d_b, "d_l2_m": l2_b},
        "delta": {"updates": updates_b as i64 - updates_a as i64, "d_rms_m": d_b - d_a, "d_l2_m": l2_b - l2_a},
    })
}

/// Metrics of A and B with B − A.
pub fn compare_metrics(a: &RunMetrics, b: &RunMetrics) -> MetricsComparison {
    let robots = a
        .robots
        .iter()
        .zip(&b.robots)
        .map(|(ra, rb)| {
            let mut v = side((ra.updates, ra.d_rms_m, ra.d_l2_m), (rb.updates, rb.d_rms_m, rb.d_l2_m));
            v["id"] = ra.id.into();
            v
        })
        .collect();
    MetricsComparison {
        robots,
        formation: side(
            (a.formation.updates, a.formation.d_rms_m, a.formation.d_l2_m),
            (b.formation.updates, b.formation.d_rms_m, b.formation.d_l2_m),
        ),
        wireless_messages: serde_json::json!({
            "a": a.wireless_messages, "b": b.wireless_messages,
            "delta": b.wireless_messages as i64 - a.wireless_messages as i64,
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::recording::writer::Recorder;
    use crate::{config, Strategy};

    fn record(dir: &Path, name: &str, s: Strategy) -> std::path::PathBuf {
        let cfg = config::load("paper-lab", &["run.duration=3".into()]).unwrap();
        let path = dir.join(name);
        let file = std::io::BufWriter::new(std::fs::File::create(&path).unwrap());
        let info = crate::recording::RunInfo::simulation(&cfg, s);
        let mut rec = Recorder::new(&path, file, &info, &cfg.to_toml(), 3).unwrap();
        let out = crate::sim::run(&cfg, s, &mut rec).unwrap();
        rec.finish_run(&out).unwrap();
        path
    }

    #[test]
    fn topics_set_aside_give_the_same_report() {
        // Periodic against centralized: /centre/trigger runs hundreds of messages ahead in A.
        let dir = tempfile::tempdir().unwrap();
        let a = record(dir.path(), "a.mcap", Strategy::Periodic);
        let b = record(dir.path(), "b.mcap", Strategy::Centralized);
        let opts = DiffOptions::default();
        let whole = diff(&a, &b, &opts).unwrap();
        TEST_CAP.with(|c| c.set(5));
        let capped = diff(&a, &b, &opts).unwrap();
        TEST_CAP.with(|c| c.set(MAX_PENDING));
        assert_eq!(whole, capped);
        assert!(whole.topics["/centre/trigger"].count_a > 200 && !whole.equivalent());
    }
}
