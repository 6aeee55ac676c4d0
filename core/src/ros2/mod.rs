//! ROS 2 (docs/ROS2.md): a formlog recording exported as a rosbag2 bag that ROS 2 Jazzy's
//! tools read — `metadata.yaml` and one MCAP file with the `ros2` profile, `ros2msg`
//! schemas and `cdr` messages.
//!
//! The standard types and formlog's own package `formlog_msgs` are one table
//! (`interfaces`), from which come the `.msg` files checked in under
//! `ros2/formlog_msgs/msg/`, each schema's complete definition (`definition`) and each
//! type's hash. `msgs` holds the standard messages' CDR layouts and `cdr` writes and reads
//! formlog_msgs from the message catalogue; `mapping` says what each formlog message
//! becomes (for a bag, or one message at a time: [`to_ros2`], [`from_ros2`]), `bag` writes
//! the MCAP file and `metadata` the YAML.

pub(crate) mod bag;
pub(crate) mod cdr;
pub(crate) mod decode;
pub(crate) mod definition;
pub(crate) mod export;
pub mod frames;
pub mod import;
pub(crate) mod interfaces;
pub mod live;
pub(crate) mod mapping;
pub(crate) mod metadata;
pub(crate) mod msgs;
pub(crate) mod writeback;

pub use cdr::DecodeError;
pub use export::{export, mcap_file_name, ExportOptions, ExportReport, ExportedTopic};
pub use import::{import, ImportError, ImportMap, ImportReport, References, RobotTopics};
pub use mapping::Ros2Payload;
pub use metadata::RosDistro;

use crate::recording::LogError;
use formlog_schemas::{Message, MessageKind};
use std::path::{Path, PathBuf};

/// The ROS 2 messages one formlog message becomes, each a whole CDR payload on its topic:
/// the export's own mapping, for a transport that publishes one message at a time.
/// `origin_unix_ns` is added to every stamp (a recording's run origin; 0 keeps run time);
/// `source` and `log_time_ns` only name the message in an error (a stamp past 2038).
pub fn to_ros2(
    m: &Message,
    options: ExportOptions,
    origin_unix_ns: u64,
    source: &Path,
    log_time_ns: u64,
) -> Result<Vec<Ros2Payload>, Ros2Error> {
    let topic = m.topic();
    let src = mapping::Source { input: source, topic: &topic, log_time_ns };
    mapping::Mapper::new(origin_unix_ns, options.stamped).to_ros2(src, m)
}

/// The formlog message of `kind` held in a payload of its `formlog_msgs` type (what
/// [`to_ros2`] gives for the kinds published that way; the kinds published as a standard
/// type hold only part of their message and are refused).
pub fn from_ros2(kind: MessageKind, payload: &[u8]) -> Result<Message, DecodeError> {
    mapping::from_ros2(kind, payload)
}

/// The ROS 2 package of formlog's own message types.
pub const FORMLOG_MSGS: &str = interfaces::FORMLOG_MSGS;

/// The `.msg` files of `formlog_msgs`, by file name (`TriggerDecision.msg`), as they are
/// checked in under `ros2/formlog_msgs/msg/` and as a bag's schemas hold them.
pub fn formlog_msgs_files() -> Vec<(String, String)> {
    interfaces::FORMLOG_TYPES.iter().map(|t| (format!("{}.msg", t.name), interfaces::msg_text(t))).collect()
}

/// Every type a bag's topics may carry, with its complete `ros2msg` definition (the schema
/// record's data) and its RIHS01 hash: for tests and documentation.
pub fn topic_types() -> Vec<(String, String, String)> {
    interfaces::TOPIC_TYPES
        .iter()
        .map(|t| (t.full_name(), definition::full_text(t), definition::rihs01(t)))
        .collect()
}

/// An export failed. Displays as one line naming the file; a variant with a `source`
/// says only its own part (the binary joins the chain).
#[derive(Debug, thiserror::Error)]
pub enum Ros2Error {
    /// The recording cannot be read (or is not a current formlog recording).
    #[error(transparent)]
    Log(#[from] LogError),
    /// A file of the bag cannot be written; the OS reason is the source.
    #[error("{path}")]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The bag's MCAP file cannot be written.
    #[error("{path}: cannot write")]
    Write {
        /// The file.
        path: PathBuf,
        /// Why.
        source: mcap::McapError,
    },
    /// A message's time does not fit a ROS 2 stamp.
    #[error(
        "{input}: {topic} at {:.9} s: {what} is {} s after the Unix epoch, past 2038-01-19 \
            03:14:07 UTC, the last second builtin_interfaces/msg/Time holds",
        *log_time_ns as f64 / 1e9,
        unix_ns / 1_000_000_000
    )]
    Stamp {
        /// The recording.
        input: PathBuf,
        /// The source message's topic.
        topic: String,
        /// Its log time, ns from the run's origin.
        log_time_ns: u64,
        /// Which of its times (`acquired_at_ns`, `the log time`, …).
        what: &'static str,
        /// That time, ns since the Unix epoch.
        unix_ns: u64,
    },
    /// The recording's last message (its origin plus its log time) is past what a ROS 2
    /// stamp holds: refused before any work.
    #[error(
        "{input}: the recording ends {} s after the Unix epoch, past 2038-01-19 03:14:07 \
            UTC, the last second builtin_interfaces/msg/Time holds",
        unix_ns / 1_000_000_000
    )]
    EndsTooLate {
        /// The recording.
        input: PathBuf,
        /// Its end, ns since the Unix epoch.
        unix_ns: u64,
    },
    /// A message could not be CDR-encoded (a sequence longer than CDR's `uint32` count).
    #[error("{topic}: cannot encode as CDR")]
    Encode {
        /// The bag's topic.
        topic: String,
        /// Why.
        source: cdr_encoding::Error,
    },
}

impl Ros2Error {
    pub(crate) fn io(path: &Path, source: std::io::Error) -> Self {
        Ros2Error::Io { path: path.to_path_buf(), source }
    }
}
