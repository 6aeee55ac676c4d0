//! Diff of two recordings: the channel schemas of each topic compared (`schemadiff`),
//! messages aligned per topic in order, every field and the log time compared (with optional
//! tolerances; angles and orientations as angles), metrics side by side, metadata apart.
//! Both files are read once ([`align`](super::align)), with a fixed memory budget.

use crate::analysis::align::{align, MEMORY_BUDGET};
use crate::analysis::jsondiff::{Comparison, Tolerance};
use crate::analysis::metrics::RunMetrics;
use crate::analysis::schemadiff::{channel_schemas, schema_differences, SchemaDifference};
use crate::recording::inspect::inspect;
use crate::recording::reader::read_run_info;
use crate::recording::{LogError, RunInfo};
use serde::Serialize;
use serde_json::Value;
use std::collections::BTreeMap;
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
    pub(crate) fn comparison(&self) -> Comparison<'_> {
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
    let mut firsts = Vec::new();
    for (topic, (found, first)) in align(a, b, opts, MEMORY_BUDGET)? {
        report.topics.insert(topic, found);
        firsts.extend(first);
    }
    report.first_divergence =
        firsts.into_iter().min_by(|x, y| (x.log_time_ns, &x.topic).cmp(&(y.log_time_ns, &y.topic)));
    Ok(report)
}

fn optional_run(path: &Path) -> Result<Option<RunInfo>, LogError> {
    match read_run_info(path) {
        Ok(r) => Ok(Some(r)),
        Err(LogError::Foreign { .. }) => Ok(None),
        Err(e) => Err(e),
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
