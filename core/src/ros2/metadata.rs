//! A bag's `metadata.yaml`, laid out as ROS 2 Jazzy's rosbag2 writes it (yaml-cpp's block
//! style, version 9: QoS profiles as a list with named policies). The layout is fixed and
//! every value is a number or a name formlog made, so it is written directly; a string that
//! is not a plain identifier is double-quoted and escaped.

use std::collections::BTreeMap;
use std::fmt::Write;

/// The rosbag2 metadata version Jazzy writes.
pub(crate) const ROSBAG2_VERSION: u32 = 9;

/// The distribution whose types, hashes and metadata layout the bag follows.
pub(crate) const ROS_DISTRO: &str = "jazzy";

/// One topic of the bag.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct TopicEntry {
    pub(crate) name: String,
    pub(crate) type_name: String,
    pub(crate) type_hash: String,
    pub(crate) count: u64,
}

/// What `metadata.yaml` says of a bag of one MCAP file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct BagMetadata {
    /// The MCAP file's name inside the bag directory.
    pub(crate) file_name: String,
    /// The earliest receive time, ns since the Unix epoch.
    pub(crate) start_ns: u64,
    /// From the earliest to the latest receive time, ns.
    pub(crate) duration_ns: u64,
    /// Sorted by name.
    pub(crate) topics: Vec<TopicEntry>,
    /// `custom_data`: formlog's run metadata.
    pub(crate) custom_data: BTreeMap<String, String>,
}

impl BagMetadata {
    /// Every message of the bag.
    pub(crate) fn message_count(&self) -> u64 {
        self.topics.iter().map(|t| t.count).sum()
    }

    /// `metadata.yaml`: the metadata under `rosbag2_bagfile_information`.
    pub(crate) fn file_text(&self) -> String {
        format!("rosbag2_bagfile_information:\n{}", self.body(2))
    }

    /// The metadata as the MCAP file's `rosbag2` record holds it (no outer key).
    pub(crate) fn serialized(&self) -> String {
        self.body(0)
    }

    fn body(&self, indent: usize) -> String {
        let p = " ".repeat(indent);
        let mut o = String::new();
        let mut line = |depth: usize, text: &str| {
            o.push_str(&p);
            o.push_str(&" ".repeat(depth));
            o.push_str(text);
            o.push('\n');
        };
        line(0, &format!("version: {ROSBAG2_VERSION}"));
        line(0, "storage_identifier: mcap");
        line(0, "duration:");
        line(2, &format!("nanoseconds: {}", self.duration_ns));
        line(0, "starting_time:");
        line(2, &format!("nanoseconds_since_epoch: {}", self.start_ns));
        line(0, &format!("message_count: {}", self.message_count()));
        if self.topics.is_empty() {
            line(0, "topics_with_message_count: []");
        } else {
            line(0, "topics_with_message_count:");
        }
        for t in &self.topics {
            line(2, "- topic_metadata:");
            line(6, &format!("name: {}", scalar(&t.name)));
            line(6, &format!("type: {}", scalar(&t.type_name)));
            line(6, "serialization_format: cdr");
            line(6, "offered_qos_profiles:");
            for q in qos_yaml().lines() {
                line(8, q);
            }
            line(6, &format!("type_description_hash: {}", scalar(&t.type_hash)));
            line(4, &format!("message_count: {}", t.count));
        }
        line(0, "compression_format: \"\"");
        line(0, "compression_mode: \"\"");
        line(0, "relative_file_paths:");
        line(2, &format!("- {}", scalar(&self.file_name)));
        line(0, "files:");
        line(2, &format!("- path: {}", scalar(&self.file_name)));
        line(4, "starting_time:");
        line(6, &format!("nanoseconds_since_epoch: {}", self.start_ns));
        line(4, "duration:");
        line(6, &format!("nanoseconds: {}", self.duration_ns));
        line(4, &format!("message_count: {}", self.message_count()));
        if self.custom_data.is_empty() {
            line(0, "custom_data: ~");
        } else {
            line(0, "custom_data:");
        }
        for (k, v) in &self.custom_data {
            line(2, &format!("{}: {}", scalar(k), quoted(v)));
        }
        line(0, &format!("ros_distro: {ROS_DISTRO}"));
        o.pop(); // yaml-cpp ends on the last value, without a newline
        o
    }
}

/// The QoS profile every topic is offered with, as a YAML list (no trailing newline): what a ROS 2 publisher reports through the graph (history and
/// depth unknown, reliable, volatile, no deadline, lifespan or lease: rmw's infinite
/// duration), as `ros2 bag record` stores it.
pub(crate) fn qos_yaml() -> String {
    const INFINITE: [&str; 2] = ["sec: 9223372036", "nsec: 854775807"];
    let mut lines = vec!["- history: unknown".to_string()];
    let mut push = |depth: usize, text: &str| lines.push(format!("{}{text}", " ".repeat(depth)));
    push(2, "depth: 0");
    push(2, "reliability: reliable");
    push(2, "durability: volatile");
    for (key, policy) in [("deadline", None), ("lifespan", None), ("liveliness", Some("automatic"))] {
        match policy {
            Some(value) => push(2, &format!("{key}: {value}")),
            None => {
                push(2, &format!("{key}:"));
                INFINITE.iter().for_each(|l| push(4, l));
            }
        }
    }
    push(2, "liveliness_lease_duration:");
    INFINITE.iter().for_each(|l| push(4, l));
    push(2, "avoid_ros_namespace_conventions: false");
    lines.join("\n")
}

/// A plain scalar when `s` is an identifier-like name (letters, digits, `_ / . -`, not
/// starting with `-`), otherwise double-quoted.
fn scalar(s: &str) -> String {
    let plain = !s.is_empty()
        && !s.starts_with('-')
        && s.chars().all(|c| c.is_ascii_alphanumeric() || matches!(c, '_' | '/' | '.' | '-'));
    if plain {
        s.to_string()
    } else {
        quoted(s)
    }
}

/// A YAML double-quoted string: `\` and `"` escaped, control characters as `\xNN`.
fn quoted(s: &str) -> String {
    let mut out = String::with_capacity(s.len() + 2);
    out.push('"');
    for c in s.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            c if (c as u32) < 0x20 || c as u32 == 0x7f => {
                let _ = write!(out, "\\x{:02x}", c as u32);
            }
            c => out.push(c),
        }
    }
    out.push('"');
    out
}
