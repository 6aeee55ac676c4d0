//! Diff of two recordings: the channel schemas of each topic compared (`schemadiff`),
//! messages aligned per topic in order, every field and the log time compared (with optional
//! tolerances; angles and orientations as angles), metrics side by side, metadata apart.
//! Both files are read once ([`align`](super::align)), with a fixed memory budget.

use crate::analysis::align::{align, MEMORY_BUDGET};
use crate::analysis::schemadiff::{channel_schemas, schema_differences, SchemaDifference};
use crate::metrics::RunMetrics;
use crate::recording::inspect::inspect;
use crate::recording::jsondiff::{Comparison, Tolerance};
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

/// One robot's or the formation's figures in one file.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Figures {
    /// Control updates.
    pub updates: u64,
    /// d_RMS, m.
    pub d_rms_m: f64,
    /// d_L2, m·√s.
    pub d_l2_m: f64,
}

/// B − A of [`Figures`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct FiguresDelta {
    /// Updates of B less those of A.
    pub updates: i64,
    /// d_RMS, m.
    pub d_rms_m: f64,
    /// d_L2, m·√s.
    pub d_l2_m: f64,
}

/// One robot's (with its id) or the formation's figures in A and B, and B − A.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FiguresComparison {
    /// The robot's 1-based id; none for the formation.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub id: Option<u32>,
    /// In A.
    pub a: Figures,
    /// In B.
    pub b: Figures,
    /// B − A.
    pub delta: FiguresDelta,
}

impl FiguresComparison {
    fn new(id: Option<u32>, a: Figures, b: Figures) -> Self {
        let delta = FiguresDelta {
            updates: b.updates as i64 - a.updates as i64,
            d_rms_m: b.d_rms_m - a.d_rms_m,
            d_l2_m: b.d_l2_m - a.d_l2_m,
        };
        FiguresComparison { id, a, b, delta }
    }
}

/// A count in A and B, and B − A.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct CountComparison {
    /// In A.
    pub a: u64,
    /// In B.
    pub b: u64,
    /// B − A.
    pub delta: i64,
}

/// Metrics of both runs with B − A.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MetricsComparison {
    /// Per robot, in id order.
    pub robots: Vec<FiguresComparison>,
    /// The formation.
    pub formation: FiguresComparison,
    /// Wireless messages.
    pub wireless_messages: CountComparison,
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

/// Metrics of A and B with B − A.
pub fn compare_metrics(a: &RunMetrics, b: &RunMetrics) -> MetricsComparison {
    let robots = a
        .robots
        .iter()
        .zip(&b.robots)
        .map(|(ra, rb)| {
            let figures = |r: &crate::metrics::RobotMetrics| Figures {
                updates: r.updates,
                d_rms_m: r.d_rms_m,
                d_l2_m: r.d_l2_m,
            };
            FiguresComparison::new(Some(ra.id), figures(ra), figures(rb))
        })
        .collect();
    let formation = |m: &RunMetrics| Figures {
        updates: m.formation.updates,
        d_rms_m: m.formation.d_rms_m,
        d_l2_m: m.formation.d_l2_m,
    };
    MetricsComparison {
        robots,
        formation: FiguresComparison::new(None, formation(a), formation(b)),
        wireless_messages: CountComparison {
            a: a.wireless_messages,
            b: b.wireless_messages,
            delta: b.wireless_messages as i64 - a.wireless_messages as i64,
        },
    }
}
