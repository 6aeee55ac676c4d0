//! `export --format ros2`: a formlog recording read once, front to back, each message
//! mapped and written as it is read (memory does not grow with the recording).

use super::bag::BagWriter;
use super::mapping::{Bag, Mapper, Source, LAST_STAMP_S};
use super::metadata::BagMetadata;
use super::metadata::RosDistro;
use super::writeback::WritebackFile;
use super::Ros2Error;
use crate::recording::readahead::ReadAhead;
use crate::recording::reader::{read_run_info_given, read_summary};
use crate::recording::{parse_message, Item, RunInfo};
use formlog_schemas::MessageKind;
use serde::Serialize;
use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;

/// How to export.
#[derive(Debug, Clone, Copy, Default)]
pub struct ExportOptions {
    /// Velocity commands as `geometry_msgs/msg/TwistStamped` (Jazzy's nav stack) instead
    /// of `geometry_msgs/msg/Twist`.
    pub stamped: bool,
    /// The distribution whose rosbag2 is to read the bag (its metadata's version and
    /// QoS form).
    pub distro: RosDistro,
}

/// One topic of the bag written.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct ExportedTopic {
    /// Its name.
    pub topic: String,
    /// Its ROS 2 type (`geometry_msgs/msg/PoseStamped`).
    pub type_name: String,
    /// Messages on it.
    pub count: u64,
}

/// What an export wrote.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct ExportReport {
    /// The MCAP file's name inside the bag directory (`NAME_0.mcap`).
    pub mcap_file: String,
    /// Messages read from the recording.
    pub read_messages: u64,
    /// Messages written to the bag (a true pose and a UKF state also become a `/tf`
    /// message each).
    pub written_messages: u64,
    /// The bag's topics, by name.
    pub topics: Vec<ExportedTopic>,
    /// Topics of the recording that have no ROS 2 counterpart (the derived `/viz/*`
    /// views, another program's channels), with their message counts.
    pub left_out: BTreeMap<String, u64>,
    /// The bag's first receive time, ns since the Unix epoch.
    pub start_ns: u64,
    /// From its first to its last receive time, ns.
    pub duration_ns: u64,
}

/// The name of the one MCAP file of a bag called `bag_name`, as rosbag2 names it.
pub fn mcap_file_name(bag_name: &str) -> String {
    format!("{bag_name}_0.mcap")
}

/// Writes the recording `input` as a rosbag2 bag into the directory `dir`, which must
/// exist and be empty: `metadata.yaml` and [`mcap_file_name`]`(bag_name)`, both synced.
/// `bag_name` is the name the directory will have (the caller writes into a temporary
/// directory and renames it).
pub fn export(
    input: &Path,
    dir: &Path,
    bag_name: &str,
    options: ExportOptions,
) -> Result<ExportReport, Ros2Error> {
    let summary = read_summary(input)?;
    let run = read_run_info_given(input, summary.as_ref())?;
    run.require_current(input)?;
    let last_log_ns = summary.as_ref().and_then(|s| s.stats.as_ref()).map_or(0, |s| s.message_end_time);
    check_time_limit(input, run.origin_unix_ns, last_log_ns)?;

    let file_name = mcap_file_name(bag_name);
    let path = dir.join(&file_name);
    let file = File::create_new(&path).map_err(|e| Ros2Error::io(&path, e))?;
    let out = BufWriter::with_capacity(64 << 10, WritebackFile::new(file));
    let mut bag = BagWriter::new(path.clone(), out, options.distro)?;
    let (read_messages, left_out) = copy_messages(input, &run, options, &mut bag)?;
    let (meta, out) = bag.finish(&file_name, custom_data(&run))?;
    let file = out.into_inner().map_err(|e| Ros2Error::io(&path, e.into_error()))?.into_file();
    file.sync_all().map_err(|e| Ros2Error::io(&path, e))?;
    write_metadata(dir, &meta)?;
    Ok(report(meta, read_messages, left_out))
}

/// Refuses, before any work, a recording whose last message would be stamped past
/// [`LAST_STAMP_S`] (a field run's origin plus its length).
fn check_time_limit(input: &Path, origin_unix_ns: u64, last_log_ns: u64) -> Result<(), Ros2Error> {
    let end = origin_unix_ns.saturating_add(last_log_ns);
    if end / 1_000_000_000 > LAST_STAMP_S {
        return Err(Ros2Error::EndsTooLate { input: input.to_path_buf(), unix_ns: end });
    }
    Ok(())
}

/// The kinds parsed on the reading thread: every kind but the UKF states, which are parsed
/// on the writing one, which balances the two cores (measured: bench/ros2_export.sh).
const PARSED_AHEAD: [MessageKind; MessageKind::ALL.len() - 1] = every_kind_but(MessageKind::UkfState);

/// [`MessageKind::ALL`] without `left_out`, in order.
const fn every_kind_but(left_out: MessageKind) -> [MessageKind; MessageKind::ALL.len() - 1] {
    let mut out = [left_out; MessageKind::ALL.len() - 1];
    let (mut i, mut n) = (0, 0);
    while i < MessageKind::ALL.len() {
        if MessageKind::ALL[i] as u8 != left_out as u8 {
            out[n] = MessageKind::ALL[i];
            n += 1;
        }
        i += 1;
    }
    assert!(n == out.len(), "left_out is one of the kinds, once");
    out
}

/// Reads every message of `input` into the bag; returns how many were read and the
/// topics left out.
fn copy_messages<W: Write + std::io::Seek>(
    input: &Path,
    run: &RunInfo,
    options: ExportOptions,
    bag: &mut BagWriter<W>,
) -> Result<(u64, BTreeMap<String, u64>), Ros2Error> {
    let mapper = Mapper::new(run.origin_unix_ns, options.stamped);
    let mut reader = ReadAhead::parsing(input, &PARSED_AHEAD)?;
    let mut read = 0;
    let mut left_out = BTreeMap::new();
    while let Some(item) = reader.next_parsed() {
        let (Item::Message { channel, header, data }, parsed) = item? else { continue };
        read += 1;
        if channel.kind.is_none() {
            *left_out.entry(channel.topic.clone()).or_insert(0) += 1;
            continue;
        }
        let message = parsed.unwrap_or_else(|| parse_message(input, channel, data))?;
        let src = Source { input, topic: &channel.topic, log_time_ns: header.log_time };
        let times = mapper.times(src, header.publish_time)?;
        mapper.map(&mut Bag { bag: &mut *bag, times }, src, &message)?;
    }
    Ok((read, left_out))
}

/// formlog's run metadata, kept in the bag's `custom_data` (`formlog.*` keys).
fn custom_data(run: &RunInfo) -> BTreeMap<String, String> {
    let mut out = BTreeMap::new();
    for (key, value) in run.to_metadata() {
        if key != "scenario" && key != "provenance" {
            out.insert(format!("formlog.{key}"), value);
        }
    }
    out
}

fn write_metadata(dir: &Path, meta: &BagMetadata) -> Result<(), Ros2Error> {
    let path = dir.join("metadata.yaml");
    let mut file = File::create_new(&path).map_err(|e| Ros2Error::io(&path, e))?;
    file.write_all(meta.file_text().as_bytes()).map_err(|e| Ros2Error::io(&path, e))?;
    file.sync_all().map_err(|e| Ros2Error::io(&path, e))
}

fn report(meta: BagMetadata, read_messages: u64, left_out: BTreeMap<String, u64>) -> ExportReport {
    ExportReport {
        written_messages: meta.message_count(),
        topics: meta
            .topics
            .iter()
            .map(|t| ExportedTopic { topic: t.name.clone(), type_name: t.type_name.clone(), count: t.count })
            .collect(),
        mcap_file: meta.file_name,
        read_messages,
        left_out,
        start_ns: meta.start_ns,
        duration_ns: meta.duration_ns,
    }
}
