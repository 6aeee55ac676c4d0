//! What `formlog info` reports about a recording: from the summary section when there is
//! one (a few small reads, fast on any size), otherwise by one streaming scan.

use super::reader::{
    parse_message, read_indexed_metadata, read_summary, Item, RecordingMeta, RecordingReader,
};
use super::{EndInfo, LogError, RunInfo, END_METADATA, RUN_METADATA};
use crate::metrics::{MetricsAccumulator, RunMetrics};
use formlog_schemas::MessageKind;
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::Path;

/// One topic of a recording.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct TopicInfo {
    /// Topic name.
    pub topic: String,
    /// Schema name.
    pub schema: String,
    /// Messages on it.
    pub count: u64,
}

/// A recording's summary.
#[derive(Debug, Clone, Serialize)]
pub struct Inspection {
    /// File size, bytes.
    pub size_bytes: u64,
    /// True when read from the summary section; false when scanned.
    pub from_summary: bool,
    /// First message log time, ns.
    pub start_ns: Option<u64>,
    /// Last message log time, ns.
    pub end_ns: Option<u64>,
    /// Messages.
    pub message_count: u64,
    /// Chunks (from the summary; `None` when scanned).
    pub chunk_count: Option<u64>,
    /// Topics, sorted by name.
    pub topics: Vec<TopicInfo>,
    /// `formlog.run`, `None` for an MCAP formlog did not write.
    pub run: Option<RunInfo>,
    /// `formlog.end`, `None` when the recorder did not finish.
    pub end: Option<EndInfo>,
    /// The run's metrics (from `formlog.end`, or computed by scanning).
    pub metrics: Option<RunMetrics>,
}

/// True for the messages the metrics are computed from.
fn counts_for_metrics(kind: Option<MessageKind>) -> bool {
    matches!(
        kind,
        Some(
            MessageKind::VelocityCommand
                | MessageKind::TriggerDecision
                | MessageKind::TruePose
                | MessageKind::NetworkEvent
        )
    )
}

/// Inspects a recording.
pub fn inspect(path: &Path) -> Result<Inspection, LogError> {
    let size_bytes = std::fs::metadata(path).map_err(|e| LogError::io(path, e))?.len();
    if let Some(summary) = read_summary(path)? {
        let records = read_indexed_metadata(path, &summary)?;
        let meta = RecordingMeta::from_records(path, &records)?;
        let stats = summary.stats.clone().unwrap_or_default();
        let mut topics: Vec<TopicInfo> = summary
            .channels
            .iter()
            .map(|(id, c)| TopicInfo {
                topic: c.topic.clone(),
                schema: c.schema.as_ref().map(|s| s.name.clone()).unwrap_or_default(),
                count: stats.channel_message_counts.get(id).copied().unwrap_or(0),
            })
            .collect();
        topics.sort_by(|a, b| a.topic.cmp(&b.topic));
        let (start_ns, end_ns) = if stats.message_count > 0 {
            (Some(stats.message_start_time), Some(stats.message_end_time))
        } else {
            (None, None)
        };
        let mut inspection = Inspection {
            size_bytes,
            from_summary: true,
            start_ns,
            end_ns,
            message_count: stats.message_count,
            chunk_count: Some(stats.chunk_count as u64),
            topics,
            metrics: meta.end.as_ref().map(|e| e.metrics.clone()),
            run: meta.run,
            end: meta.end,
        };
        if inspection.run.is_some() && inspection.metrics.is_none() {
            inspection.metrics = Some(scan(path)?.metrics.expect("formlog scan computes metrics"));
        }
        return Ok(inspection);
    }
    scan(path)
}

/// The distance error of a run against the true poses an emulator recorded (`formlog
/// emulate --truth`): d_RMS and d_L2 per robot from its `formlog.TruePose` messages alone.
pub fn truth_metrics(path: &Path) -> Result<RunMetrics, LogError> {
    crate::recording::reader::require_whole(path)?;
    let mut reader = RecordingReader::open(path)?;
    let mut metrics = MetricsAccumulator::new();
    while let Some(item) = reader.next() {
        if let Item::Message { channel, data, .. } = item? {
            if channel.kind == Some(MessageKind::TruePose) {
                metrics.add(&parse_message(path, channel, data)?);
            }
        }
    }
    Ok(metrics.finish())
}

/// Inspects by reading every record.
pub fn scan(path: &Path) -> Result<Inspection, LogError> {
    let size_bytes = std::fs::metadata(path).map_err(|e| LogError::io(path, e))?.len();
    let mut reader = RecordingReader::open(path)?;
    let mut counts: BTreeMap<(String, String), u64> = BTreeMap::new();
    let mut metrics = MetricsAccumulator::new();
    let mut records = BTreeMap::new();
    let (mut start, mut end, mut total) = (None::<u64>, None::<u64>, 0u64);
    while let Some(item) = reader.next() {
        match item? {
            Item::Message { channel, header, data } => {
                total += 1;
                start = Some(start.map_or(header.log_time, |s| s.min(header.log_time)));
                end = Some(end.map_or(header.log_time, |e| e.max(header.log_time)));
                *counts.entry((channel.topic.clone(), channel.schema_name.clone())).or_insert(0) += 1;
                if counts_for_metrics(channel.kind) {
                    metrics.add(&parse_message(path, channel, data)?);
                }
            }
            Item::Metadata(m) if m.name == RUN_METADATA || m.name == END_METADATA => {
                records.insert(m.name, m.metadata);
            }
            _ => {}
        }
    }
    let meta = RecordingMeta::from_records(path, &records)?;
    let topics =
        counts.into_iter().map(|((topic, schema), count)| TopicInfo { topic, schema, count }).collect();
    let is_formlog = meta.run.is_some();
    Ok(Inspection {
        size_bytes,
        from_summary: false,
        start_ns: start,
        end_ns: end,
        message_count: total,
        chunk_count: None,
        topics,
        run: meta.run,
        end: meta.end,
        metrics: is_formlog.then(|| metrics.finish()),
    })
}
