//! `formlog import`: a lab's ROS 2 bag (MCAP storage) made a formlog recording of world
//! kind `imported` (docs/ROS2.md, "Import"). A mapping says which topic is each robot's
//! pose and each robot's `cmd_vel`, and when the experiment started; every pose becomes a
//! measurement, every change of command a command, and the scenario's formation gives
//! the references the metrics are measured against.

use super::decode::{self, Twist};
use super::frames::{arena_poses, isometry, PoseSample, RobotFrames, TfEvent};
use crate::config::limits::{MAX_IMPORT_BYTES, MAX_MAP_BYTES};
use crate::config::Config;
use crate::controller::trajectory::Formation;
use crate::metrics::{MetricsAccumulator, RunMetrics};
use crate::recording::{
    LogError, Provenance, RecordRunError, RunEnd, RunInfo, Session, SessionOptions, Threading, WorldKind,
};
use crate::sink::Sink;
use formlog_schemas::{CameraMeasurement, Message, Pose2D, RobotId, TruePose, VelocityCommand};
use serde::Deserialize;
use std::collections::BTreeMap;
use std::io::{Seek, Write};
use std::path::{Path, PathBuf};

/// `MAP.toml`: what each of the bag's topics is.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ImportMap {
    /// When the experiment started (the recording's t = 0), s since the Unix epoch; absent:
    /// the receive time of the bag's first mapped message.
    #[serde(default)]
    pub start_unix_s: Option<f64>,
    /// The strategy the lab's controller ran, as formlog names them: the captured row of
    /// `compare` (default periodic).
    #[serde(default = "periodic")]
    pub strategy: String,
    /// The frame the scenario's arena (its road and formation) is in: every pose is
    /// expressed in it through the bag's TF tree (`/tf` and `/tf_static`), whatever frame
    /// its message is in (a camera's, `odom`). Absent: each pose's chain of frames is
    /// composed to its root (a pose in a frame nothing places is taken as it is).
    #[serde(default)]
    pub arena_frame: Option<String>,
    /// One entry per robot of the scenario, in its order.
    pub robots: Vec<RobotTopics>,
}

/// A topic, or a list of topics.
fn one_or_many<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Vec<String>, D::Error> {
    #[derive(Deserialize)]
    #[serde(untagged)]
    enum OneOrMany {
        One(String),
        Many(Vec<String>),
    }
    Ok(match OneOrMany::deserialize(d)? {
        OneOrMany::One(t) => vec![t],
        OneOrMany::Many(ts) => ts,
    })
}

fn periodic() -> String {
    "periodic".into()
}

/// One robot's topics.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotTopics {
    /// Its pose: a `PoseStamped`, `PoseWithCovarianceStamped` or `Odometry` topic, or a
    /// `TFMessage` topic (`/tf`) with `frame`; or a list of such topics (one per camera
    /// that sees it), of which at least one must be in the bag.
    #[serde(deserialize_with = "one_or_many")]
    pub pose: Vec<String>,
    /// With a `/tf` pose topic: the child frame that is this robot.
    #[serde(default)]
    pub frame: Option<String>,
    /// Its velocity commands: a `Twist` or `TwistStamped` topic.
    pub cmd_vel: String,
}

impl ImportMap {
    /// Reads and checks `MAP.toml` for a scenario of `robots` robots.
    pub fn load(path: &Path, robots: usize) -> Result<ImportMap, ImportError> {
        let len = std::fs::metadata(path).map_err(|e| ImportError::io(path, e))?.len();
        if len > MAX_MAP_BYTES {
            return Err(ImportError::Map(format!(
                "{}: {len} bytes; a mapping file is at most {MAX_MAP_BYTES} bytes",
                path.display()
            )));
        }
        let text = std::fs::read_to_string(path).map_err(|e| ImportError::io(path, e))?;
        let map: ImportMap = toml::from_str(&text)
            .map_err(|e| ImportError::Map(format!("{}: {}", path.display(), e.message())))?;
        if map.robots.len() != robots {
            return Err(ImportError::Map(format!(
                "{}: {} [[robots]] entries, but the scenario has {robots} robots: give one \
                    per robot, in its order",
                path.display(),
                map.robots.len()
            )));
        }
        if let Some(s) = map.start_unix_s.filter(|s| !(s.is_finite() && *s >= 0.0)) {
            return Err(ImportError::Map(format!(
                "{}: start_unix_s = {s}: must be a time after the Unix epoch, in s",
                path.display()
            )));
        }
        map.strategy
            .parse::<crate::Strategy>()
            .map_err(|e| ImportError::Map(format!("{}: strategy: {e}", path.display())))?;
        Ok(map)
    }
}

/// Why a bag cannot be imported. Each displays as one line naming the input.
#[derive(Debug, thiserror::Error)]
pub enum ImportError {
    /// A file cannot be read.
    #[error("{path}")]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// A sqlite3 bag, and this formlog was built without sqlite3.
    #[error(
        "{0}: a sqlite3 bag, and this formlog was built without sqlite3: install it with `cargo install --path cli --locked --features sqlite`, or convert the bag with `rosbags-convert --src BAG --dst OUT` (pip install rosbags) or `ros2 bag convert`"
    )]
    NoSqlite(String),
    /// A sqlite3 file that cannot be read as rosbag2 writes one.
    #[cfg(feature = "sqlite")]
    #[error(
        "{path}: not a readable rosbag2 sqlite3 file ({source}); `rosbags-convert --src BAG --dst OUT` \
        (pip install rosbags) or `ros2 bag convert` makes an MCAP bag of it"
    )]
    Sqlite {
        /// The file.
        path: PathBuf,
        /// Why.
        source: rusqlite::Error,
    },
    /// A compressed file or message that does not decompress within the limit.
    #[error("{path}: does not decompress as zstd within {MAX_IMPORT_BYTES} bytes ({why})")]
    Compressed {
        /// The file.
        path: PathBuf,
        /// Why.
        why: String,
    },
    /// No bag there.
    #[error("{0}: no storage file (.mcap, .db3, or either with .zstd): not a ROS 2 bag directory")]
    NoBag(String),
    /// A file where a bag directory belongs (a recording, or a bag's own .mcap file).
    #[error(
        "{0}: a file, not a bag: a ROS 2 bag is a directory holding metadata.yaml and its .mcap \
        files (as `formlog export --format ros2` writes one); give the directory"
    )]
    NotDirectory(String),
    /// Too large to read.
    #[error(
        "{path}: {bytes} bytes; import reads at most {MAX_IMPORT_BYTES} bytes of bag (the import size limit)"
    )]
    TooLarge {
        /// The bag.
        path: String,
        /// Its MCAP files' size.
        bytes: u64,
    },
    /// The bag's MCAP cannot be read.
    #[error("{path}: not a readable MCAP file")]
    Mcap {
        /// The file.
        path: PathBuf,
        /// Why.
        source: mcap::McapError,
    },
    /// The mapping does not fit the bag or the scenario.
    #[error("{0}")]
    Map(String),
    /// A message that cannot be taken.
    #[error("{topic} at {:.9} s (receive time): {what}", *receive_ns as f64 / 1e9)]
    Message {
        /// Its topic.
        topic: String,
        /// Its receive time, ns since the Unix epoch.
        receive_ns: u64,
        /// What is wrong.
        what: String,
    },
    /// Nothing to import.
    #[error("{0}")]
    Empty(String),
    /// The recording cannot be started.
    #[error(transparent)]
    Log(#[from] LogError),
    /// The recording cannot be written or finished.
    #[error(transparent)]
    Record(#[from] RecordRunError),
}

impl ImportError {
    fn io(path: &Path, source: std::io::Error) -> Self {
        ImportError::Io { path: path.to_path_buf(), source }
    }
}

/// What an import took from the bag.
#[derive(Debug, Clone, serde::Serialize)]
pub struct ImportReport {
    /// Poses taken, per robot.
    pub poses: Vec<u64>,
    /// Commands taken (changes of command), per robot.
    pub commands: Vec<u64>,
    /// The recording's t = 0, ns since the Unix epoch.
    pub start_unix_ns: u64,
    /// Its last message's time, ns after the start.
    pub end_ns: u64,
    /// Its metrics, against the scenario's formation.
    pub metrics: RunMetrics,
    /// What the frames suggest is wrong though the import went on: poses not planar in
    /// the arena frame, poses left out, odometry that nothing places.
    pub warnings: Vec<String>,
}

/// How a storage file of a bag holds its messages.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Storage {
    Mcap,
    Sqlite,
}

/// One storage file of a bag.
#[derive(Debug, Clone)]
struct BagFile {
    path: PathBuf,
    storage: Storage,
    /// Compressed whole (rosbag2's `compression_mode: file`, `.zstd` after the name).
    zstd: bool,
}

/// The bag's storage files (MCAP or sqlite3, each maybe zstd-compressed whole), sorted by
/// name, refusing one past the size limit.
fn bag_files(dir: &Path) -> Result<Vec<BagFile>, ImportError> {
    if dir.is_file() {
        return Err(ImportError::NotDirectory(dir.display().to_string()));
    }
    let entries = std::fs::read_dir(dir).map_err(|e| ImportError::io(dir, e))?;
    let mut files = Vec::new();
    for e in entries {
        let path = e.map_err(|e| ImportError::io(dir, e))?.path();
        let name = path.file_name().and_then(|n| n.to_str()).unwrap_or_default();
        let (stem, zstd) = match name.strip_suffix(".zstd") {
            Some(stem) => (stem, true),
            None => (name, false),
        };
        let storage = match Path::new(stem).extension().and_then(|x| x.to_str()) {
            Some("mcap") => Storage::Mcap,
            Some("db3") => Storage::Sqlite,
            _ => continue,
        };
        files.push(BagFile { path, storage, zstd });
    }
    let name = dir.display().to_string();
    if files.is_empty() {
        return Err(ImportError::NoBag(name));
    }
    files.sort_by(|a, b| a.path.cmp(&b.path));
    let mut bytes = 0;
    for f in &files {
        bytes += std::fs::metadata(&f.path).map_err(|e| ImportError::io(&f.path, e))?.len();
    }
    if bytes > MAX_IMPORT_BYTES {
        return Err(ImportError::TooLarge { path: name, bytes });
    }
    Ok(files)
}

/// zstd's frame magic, which a CDR message (its encapsulation header `00 01` or `00 00`
/// first) never starts with: how a message compressed by rosbag2 (`compression_mode:
/// message`) is told apart.
const ZSTD_MAGIC: [u8; 4] = [0x28, 0xb5, 0x2f, 0xfd];

/// `bytes` decompressed when they are a zstd frame, else as they are; at most
/// [`MAX_IMPORT_BYTES`] out (errors name `path`).
fn inflated<'a>(
    path: &Path,
    bytes: std::borrow::Cow<'a, [u8]>,
) -> Result<std::borrow::Cow<'a, [u8]>, ImportError> {
    if !bytes.starts_with(&ZSTD_MAGIC) {
        return Ok(bytes);
    }
    let why = |why: String| ImportError::Compressed { path: path.to_path_buf(), why };
    // Streamed, so that memory grows with what the frame holds, not with the limit.
    let mut out = Vec::new();
    let decoder = zstd::stream::read::Decoder::new(&bytes[..]).map_err(|e| why(e.to_string()))?;
    std::io::Read::read_to_end(&mut std::io::Read::take(decoder, MAX_IMPORT_BYTES + 1), &mut out)
        .map_err(|e| why(e.to_string()))?;
    if out.len() as u64 > MAX_IMPORT_BYTES {
        return Err(why("it inflates past the limit".into()));
    }
    Ok(std::borrow::Cow::Owned(out))
}

/// What a mapped message is for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Role {
    Pose(usize),
    Command(usize),
}

/// How far after its receive time a `TwistStamped`'s stamp may be and still say when the
/// command applies, ns. A controller that schedules its commands ahead (formlog's Centre,
/// whose export stamps each with its instant to apply) does so by its delays, tens to
/// hundreds of ms; a stamp at or before the receive time (a controller stamping when it
/// sent) or further ahead says nothing of it, and the command applies when received.
const COMMAND_LEAD_NS: u64 = 1_000_000_000;

/// One mapped message of the bag.
struct Taken {
    receive_ns: u64,
    role: Role,
    topic: String,
    /// The message's stamp (ns since the Unix epoch), when it has one after the epoch: a
    /// pose's acquisition; a `TwistStamped`'s, when it is after its receive time, the
    /// instant it applies (see [`COMMAND_LEAD_NS`]).
    stamp_ns: Option<u64>,
    value: [f64; 3],
}

/// The decoders of the mapped topics: the type each topic's schema names.
fn decoder(map: &ImportMap, topic: &str, schema: &str) -> Result<Vec<Role>, ImportError> {
    let mut roles = Vec::new();
    for (i, r) in map.robots.iter().enumerate() {
        if r.pose.iter().any(|p| p == topic) {
            let ok = matches!(
                schema,
                "geometry_msgs/msg/PoseStamped"
                    | "geometry_msgs/msg/PoseWithCovarianceStamped"
                    | "nav_msgs/msg/Odometry"
                    | "tf2_msgs/msg/TFMessage"
            );
            if !ok {
                return Err(ImportError::Map(format!(
                    "{topic}: robot {}'s pose topic carries {schema}; allowed are \
                        geometry_msgs/msg/PoseStamped, PoseWithCovarianceStamped, \
                        nav_msgs/msg/Odometry and tf2_msgs/msg/TFMessage (with frame)",
                    i + 1
                )));
            }
            if schema == "tf2_msgs/msg/TFMessage" && r.frame.is_none() {
                return Err(ImportError::Map(format!(
                    "{topic}: robot {}'s pose is a /tf topic: give its child frame (frame = \"...\")",
                    i + 1
                )));
            }
            roles.push(Role::Pose(i));
        }
        if r.cmd_vel == topic {
            if !matches!(schema, "geometry_msgs/msg/Twist" | "geometry_msgs/msg/TwistStamped") {
                return Err(ImportError::Map(format!(
                    "{topic}: robot {}'s cmd_vel carries {schema}; allowed are \
                        geometry_msgs/msg/Twist and TwistStamped",
                    i + 1
                )));
            }
            roles.push(Role::Command(i));
        }
    }
    Ok(roles)
}

/// The topic a lab's static transforms are on (placing its cameras, its map).
const TF_STATIC: &str = "/tf_static";

/// What the bag's messages give before the frames are composed.
#[derive(Default)]
struct Read {
    /// Commands, and nothing else yet.
    taken: Vec<Taken>,
    poses: Vec<PoseSample>,
    transforms: Vec<TfEvent>,
    /// Every topic seen, with what it is for (nothing, for a topic no robot maps).
    roles: BTreeMap<String, Vec<Role>>,
}

/// Every mapped message of `files`, the poses placed in the arena frame, in receive-time
/// order; and the frames' warnings.
fn read_bag(files: &[BagFile], map: &ImportMap) -> Result<(Vec<Taken>, Vec<String>), ImportError> {
    let mut read = Read::default();
    for file in files {
        match file.storage {
            Storage::Mcap => read_mcap(file, map, &mut read)?,
            Storage::Sqlite => read_sqlite(file, map, &mut read)?,
        }
    }
    for r in &map.robots {
        let wanted = [r.pose.join(" or "), r.cmd_vel.clone()];
        let found = [r.pose.iter().any(|p| read.roles.contains_key(p)), read.roles.contains_key(&r.cmd_vel)];
        if let Some(k) = found.iter().position(|f| !f) {
            let known: Vec<&str> = read.roles.keys().map(String::as_str).collect();
            return Err(ImportError::Map(format!(
                "{}: no such topic in the bag (or it has no messages); its topics are {}",
                wanted[k],
                known.join(", ")
            )));
        }
    }
    let robots: Vec<RobotFrames> =
        map.robots.iter().map(|r| RobotFrames { frame: r.frame.as_deref(), pose_topics: &r.pose }).collect();
    let (placed, warnings) = arena_poses(&robots, map.arena_frame.as_deref(), read.poses, &read.transforms)
        .map_err(|e| ImportError::Map(e.to_string()))?;
    let mut taken = read.taken;
    taken.extend(placed.into_iter().map(|p| Taken {
        receive_ns: p.receive_ns,
        role: Role::Pose(p.robot),
        topic: p.topic,
        stamp_ns: p.stamp_ns,
        value: p.pose,
    }));
    if let Some(t) = taken.iter().find(|t| t.value.iter().any(|v| !v.is_finite())) {
        return Err(ImportError::Message {
            topic: t.topic.clone(),
            receive_ns: t.receive_ns,
            what: format!("a non-finite value ({:?}): a pose or command must be finite", t.value),
        });
    }
    taken.sort_by_key(|t| t.receive_ns);
    Ok((taken, warnings))
}

/// The mapped messages of one MCAP file of the bag, into `read`.
fn read_mcap(file: &BagFile, map: &ImportMap, read: &mut Read) -> Result<(), ImportError> {
    let path = &file.path;
    let bytes = std::fs::read(path).map_err(|e| ImportError::io(path, e))?;
    let bytes = if file.zstd { inflated(path, bytes.into())? } else { bytes.into() };
    let merr = |source| ImportError::Mcap { path: path.clone(), source };
    for m in mcap::MessageStream::new(&bytes).map_err(merr)? {
        let m = m.map_err(merr)?;
        let schema = m.channel.schema.as_ref().map_or("", |s| s.name.as_str());
        read.message(map, path, &m.channel.topic, schema, m.log_time, m.data)?;
    }
    Ok(())
}

/// Without the `sqlite` feature a sqlite3 bag is refused, naming the feature.
#[cfg(not(feature = "sqlite"))]
fn read_sqlite(file: &BagFile, _: &ImportMap, _: &mut Read) -> Result<(), ImportError> {
    Err(ImportError::NoSqlite(file.path.display().to_string()))
}

/// The mapped messages of one sqlite3 file of the bag (rosbag2's tables `topics` and
/// `messages`), into `read`.
#[cfg(feature = "sqlite")]
fn read_sqlite(file: &BagFile, map: &ImportMap, read: &mut Read) -> Result<(), ImportError> {
    let path = &file.path;
    let serr = |source| ImportError::Sqlite { path: path.clone(), source };
    // rusqlite opens a path: a file compressed whole is inflated into a temporary one.
    let inflated_copy = if file.zstd {
        let bytes = std::fs::read(path).map_err(|e| ImportError::io(path, e))?;
        let bytes = inflated(path, bytes.into())?;
        let mut tmp = tempfile::NamedTempFile::new().map_err(|e| ImportError::io(path, e))?;
        tmp.write_all(&bytes).map_err(|e| ImportError::io(path, e))?;
        Some(tmp)
    } else {
        None
    };
    let at = inflated_copy.as_ref().map_or(path.as_path(), |t| t.path());
    let flags = rusqlite::OpenFlags::SQLITE_OPEN_READ_ONLY | rusqlite::OpenFlags::SQLITE_OPEN_NO_MUTEX;
    let db = rusqlite::Connection::open_with_flags(at, flags).map_err(serr)?;
    let mut topics: BTreeMap<i64, (String, String)> = BTreeMap::new();
    let mut stmt = db.prepare("SELECT id, name, type FROM topics").map_err(serr)?;
    let rows = stmt.query_map([], |r| Ok((r.get::<_, i64>(0)?, r.get(1)?, r.get(2)?))).map_err(serr)?;
    for row in rows {
        let (id, name, ty) = row.map_err(serr)?;
        topics.insert(id, (name, ty));
    }
    let mut stmt =
        db.prepare("SELECT topic_id, timestamp, data FROM messages ORDER BY timestamp, id").map_err(serr)?;
    let mut rows = stmt.query([]).map_err(serr)?;
    while let Some(row) = rows.next().map_err(serr)? {
        let (topic_id, stamp, data): (i64, i64, Vec<u8>) =
            (row.get(0).map_err(serr)?, row.get(1).map_err(serr)?, row.get(2).map_err(serr)?);
        let Some((topic, ty)) = topics.get(&topic_id) else { continue };
        let receive_ns = u64::try_from(stamp).unwrap_or(0);
        read.message(map, path, topic, ty, receive_ns, data.into())?;
    }
    Ok(())
}

impl Read {
    /// One message of the bag, on `topic` of type `schema`, received at `receive_ns`: its
    /// topic noted, and the message taken if it is mapped (decompressed first when
    /// rosbag2 compressed it alone).
    fn message(
        &mut self,
        map: &ImportMap,
        path: &Path,
        topic: &str,
        schema: &str,
        receive_ns: u64,
        data: std::borrow::Cow<'_, [u8]>,
    ) -> Result<(), ImportError> {
        if !self.roles.contains_key(topic) {
            self.roles.insert(topic.to_string(), decoder(map, topic, schema)?);
        }
        let roles = &self.roles[topic];
        let is_tf = schema == TF_MESSAGE;
        let wanted = (is_tf && topic == TF_STATIC) || !roles.is_empty();
        if !wanted {
            return Ok(());
        }
        let data = inflated(path, data)?;
        if is_tf {
            let m = decode::cdr::<decode::TfMessage>(&data)
                .ok_or_else(|| undecodable(topic, receive_ns, schema))?;
            let is_static = topic == TF_STATIC;
            self.transforms.push(TfEvent {
                receive_ns,
                topic: topic.into(),
                is_static,
                transforms: m.transforms,
            });
        }
        for &role in roles {
            match role {
                Role::Pose(_) if is_tf => {}
                Role::Pose(i) => self.poses.push(take_pose(i, topic, schema, receive_ns, &data)?),
                Role::Command(_) => self.taken.push(take_command(role, topic, schema, receive_ns, &data)?),
            }
        }
        Ok(())
    }
}

/// The type of `/tf` and `/tf_static`.
const TF_MESSAGE: &str = "tf2_msgs/msg/TFMessage";

fn undecodable(topic: &str, receive_ns: u64, schema: &str) -> ImportError {
    ImportError::Message {
        topic: topic.into(),
        receive_ns,
        what: format!("does not decode as {schema} (CDR)"),
    }
}

/// Decodes one command of a mapped topic.
fn take_command(
    role: Role,
    topic: &str,
    schema: &str,
    receive_ns: u64,
    data: &[u8],
) -> Result<Taken, ImportError> {
    let undecodable = || undecodable(topic, receive_ns, schema);
    let (stamp, t): (Option<u64>, Twist) = if schema.ends_with("TwistStamped") {
        let m = decode::cdr::<decode::TwistStamped>(data).ok_or_else(undecodable)?;
        (m.header.stamp.unix_ns(), m.twist)
    } else {
        (None, decode::cdr::<Twist>(data).ok_or_else(undecodable)?)
    };
    Ok(Taken {
        receive_ns,
        role,
        topic: topic.into(),
        stamp_ns: stamp,
        value: [t.linear.x, t.angular.z, 0.0],
    })
}

/// Decodes one pose of a mapped `PoseStamped`, `PoseWithCovarianceStamped` or `Odometry`
/// topic, in its header's frame.
fn take_pose(
    robot: usize,
    topic: &str,
    schema: &str,
    receive_ns: u64,
    data: &[u8],
) -> Result<PoseSample, ImportError> {
    let undecodable = || undecodable(topic, receive_ns, schema);
    let (header, pose) = match schema {
        "geometry_msgs/msg/PoseStamped" => {
            let m = decode::cdr::<decode::PoseStamped>(data).ok_or_else(undecodable)?;
            (m.header, m.pose)
        }
        "geometry_msgs/msg/PoseWithCovarianceStamped" => {
            let m = decode::cdr::<decode::PoseWithCovarianceStamped>(data).ok_or_else(undecodable)?;
            (m.header, m.pose.pose)
        }
        _ => {
            let m = decode::cdr::<decode::Odometry>(data).ok_or_else(undecodable)?;
            (m.header, m.pose.pose)
        }
    };
    Ok(PoseSample {
        receive_ns,
        robot,
        topic: topic.into(),
        stamp_ns: header.stamp.unix_ns(),
        frame: header.frame_id,
        local: isometry(&pose),
        odometry: schema == "nav_msgs/msg/Odometry",
    })
}

/// How long the bag may hold no non-zero command after its first mapped message before it
/// is said to start with a pre-roll, ns.
const PRE_ROLL_NS: u64 = 1_000_000_000;

/// Without the map's `start_unix_s` the run starts at the first mapped message; a bag
/// whose robots are first commanded to move more than [`PRE_ROLL_NS`] later likely holds
/// a pre-roll, which the figures then count: said, with the bound on the true start.
fn pre_roll_warning(start: u64, window: &[&Taken]) -> Option<String> {
    let moving = |t: &&&Taken| matches!(t.role, Role::Command(_)) && (t.value[0] != 0.0 || t.value[1] != 0.0);
    let first_motion = window.iter().find(moving)?.receive_ns;
    (first_motion - start > PRE_ROLL_NS).then(|| {
        format!(
            "no robot is commanded to move for the first {:.2} s (a pre-roll?): its poses count in d_RMS from the bag's first message; the experiment started at or before {:.3} s Unix time (the first non-zero command): set start_unix_s in the map",
            (first_motion - start) as f64 * 1e-9,
            first_motion as f64 * 1e-9
        )
    })
}

/// Imports the bag in `dir`, mapped by `map`, onto the scenario `cfg`, into the recording
/// `out` (errors name `out_path`). Returns the finished writer and what was taken.
pub fn import<W: Write + Seek + Send + 'static>(
    dir: &Path,
    cfg: &Config,
    map: &ImportMap,
    out_path: &Path,
    out: W,
) -> Result<(W, ImportReport), ImportError> {
    let files = bag_files(dir)?;
    let (taken, warnings) = read_bag(&files, map)?;
    let start = match map.start_unix_s {
        Some(s) => (s * 1e9).round() as u64,
        None => taken.first().map_or(0, |t| t.receive_ns),
    };
    let window: Vec<&Taken> = taken.iter().filter(|t| t.receive_ns >= start).collect();
    let mut warnings = warnings;
    if map.start_unix_s.is_none() {
        warnings.extend(pre_roll_warning(start, &window));
    }
    if window.is_empty() {
        return Err(ImportError::Empty(format!(
            "{}: no message of a mapped topic at or after the start ({start} ns Unix time): \
                check start_unix_s",
            dir.display()
        )));
    }
    // The recording's scenario lasts what the bag does (to the next grid instant), so that
    // a resimulation of it covers the same span (the window is in receive-time order).
    let span_ns = window.last().map_or(0, |t| t.receive_ns - start);
    let mut cfg = cfg.clone();
    cfg.run.duration = (span_ns.div_ceil(cfg.delta_ns()) * cfg.delta_ns()) as f64 * 1e-9;
    if let Err(e) = cfg.validate() {
        return Err(ImportError::Map(format!(
            "{}: the bag spans {:.3} s: {e}",
            dir.display(),
            span_ns as f64 * 1e-9
        )));
    }
    let cfg = &cfg;
    let strategy: crate::Strategy = map.strategy.parse().expect("checked by ImportMap::load");
    let mut info = RunInfo::field(cfg, strategy, start);
    info.world = WorldKind::Imported;
    let paths: Vec<PathBuf> = files.iter().map(|f| f.path.clone()).collect();
    info.provenance = Some(Provenance::of_files(&paths, &map.strategy, &[])?);
    let mut session = Session::start(out_path, out, cfg, &info, SessionOptions::new(Threading::Direct))?;
    let mut run = ImportRun::new(cfg, strategy, start);
    for t in window {
        run.take(t, session.sink())?;
    }
    let metrics = run.metrics();
    let report = ImportReport {
        poses: run.poses,
        commands: metrics.robots.iter().map(|r| r.updates).collect(),
        start_unix_ns: start,
        end_ns: span_ns,
        metrics: metrics.clone(),
        warnings,
    };
    // The distances are to references the recording derives but does not record.
    let recorded = session.with_metrics(metrics).finish(RunEnd::at(span_ns, false))?;
    Ok((recorded.file, report))
}

/// The scenario's formation as the references of an imported recording's poses: what its
/// metrics and its figures measure a pose against.
pub struct References(Formation);

impl References {
    /// The references of the scenario `cfg`.
    pub fn new(cfg: &Config) -> Self {
        References(Formation::new(&cfg.path, &cfg.robots))
    }

    /// Robot `index`'s reference at `t_ns` (from the start).
    fn reference(&self, index: usize, t_ns: u64) -> formlog_schemas::ReferenceState {
        self.0.reference(index, t_ns)
    }

    /// A measured pose as a sample of its robot's path: the pose at its acquisition, with
    /// the reference then and the distance error (2) to it.
    pub fn sample(&self, m: &CameraMeasurement) -> TruePose {
        let reference = self.reference(m.robot_id.index(), m.acquired_at_ns);
        let distance_error = crate::controller::control::errors(m.pose, &reference).d;
        TruePose {
            robot_id: m.robot_id,
            stamp_ns: m.acquired_at_ns,
            pose: m.pose,
            v: 0.0,
            omega: 0.0,
            reference,
            distance_error,
        }
    }
}

/// The recording being made: each robot's last pose and command, the metrics so far.
struct ImportRun {
    references: References,
    start: u64,
    last_pose: Vec<Pose2D>,
    last_command: Vec<Option<(f64, f64)>>,
    /// The trigger group (of the mapped strategy) of each robot.
    group_of: Vec<usize>,
    /// Per trigger group, the instant of its last decision and how many it took: a
    /// change of command more than Δ/2 after the group's last decision is a new one (a
    /// Centre sends one decision's commands to its robots microseconds apart).
    decisions: Vec<(Option<u64>, u64)>,
    delta_ns: u64,
    accumulator: MetricsAccumulator,
    poses: Vec<u64>,
}

impl ImportRun {
    fn new(cfg: &Config, strategy: crate::Strategy, start: u64) -> Self {
        let n = cfg.robots.len();
        let groups = strategy.groups(n);
        let mut group_of = vec![0; n];
        for (g, robots) in groups.iter().enumerate() {
            for &i in robots {
                group_of[i] = g;
            }
        }
        ImportRun {
            references: References::new(cfg),
            start,
            last_pose: cfg
                .robots
                .iter()
                .map(|r| Pose2D { x: r.initial[0], y: r.initial[1], theta: r.initial[2] })
                .collect(),
            last_command: vec![None; n],
            decisions: vec![(None, 0); groups.len()],
            group_of,
            delta_ns: cfg.delta_ns(),
            accumulator: MetricsAccumulator::new(),
            poses: vec![0; n],
        }
    }

    /// Records one message: a pose as robot i's measurement (camera i's: the pose source
    /// of robot i), a changed command as a command.
    fn take(&mut self, t: &Taken, rec: &mut crate::runtime::RunSink<'_>) -> Result<(), ImportError> {
        let at = t.receive_ns - self.start;
        // A message the guard refused (no file named) is the bag's fault, said with its topic
        // and time; a write the file refused keeps its causes (the OS reason).
        let werr = |e: crate::sink::SinkError| match e.path.as_os_str().is_empty() {
            true => {
                ImportError::Message { topic: t.topic.clone(), receive_ns: t.receive_ns, what: e.to_string() }
            }
            false => ImportError::Record(RecordRunError::Run(e)),
        };
        match t.role {
            Role::Pose(i) => {
                // A stamp before the start (or none) cannot be the acquisition: the receive
                // time stands in.
                let acquired = t
                    .stamp_ns
                    .filter(|&s| s >= self.start && s <= t.receive_ns)
                    .map_or(at, |s| s - self.start);
                let pose = Pose2D {
                    x: t.value[0],
                    y: t.value[1],
                    theta: crate::controller::angle::wrap(t.value[2]),
                };
                let robot_id = RobotId::from_index(i);
                let m = CameraMeasurement {
                    camera_id: robot_id.get(),
                    robot_id,
                    request_id: 0,
                    acquired_at_ns: acquired,
                    pose,
                };
                self.accumulator.add(&Message::TruePose(self.references.sample(&m)));
                rec.record(at, acquired, &Message::CameraMeasurement(m)).map_err(werr)?;
                self.last_pose[i] = pose;
                self.poses[i] += 1;
            }
            Role::Command(i) => {
                let command = (t.value[0], t.value[1]);
                // A robot starts at rest: a lab's idle zeros before its first motion change
                // nothing, and are no update.
                if self.last_command[i].unwrap_or((0.0, 0.0)) == command {
                    return Ok(());
                }
                self.last_command[i] = Some(command);
                let apply_at = t
                    .stamp_ns
                    .filter(|&s| s >= t.receive_ns && s - t.receive_ns <= COMMAND_LEAD_NS)
                    .map_or(at, |s| s - self.start);
                let m = VelocityCommand {
                    robot_id: RobotId::from_index(i),
                    v: command.0,
                    omega: command.1,
                    effective_at_ns: at,
                    apply_at_ns: apply_at,
                    state: self.last_pose[i],
                    reference: self.references.reference(i, at),
                    hold: false,
                    stop: false,
                };
                let m = Message::VelocityCommand(m);
                rec.record(at, at, &m).map_err(werr)?;
                self.accumulator.add(&m);
                let (last, count) = &mut self.decisions[self.group_of[i]];
                if last.is_none_or(|l| at > l + self.delta_ns / 2) {
                    *last = Some(at);
                    *count += 1;
                }
            }
        }
        Ok(())
    }

    /// The metrics: distances from the poses; the formation's updates, the decisions the
    /// strategy took (per trigger group, its changes of command more than Δ/2 apart).
    fn metrics(&self) -> RunMetrics {
        let mut m = self.accumulator.finish();
        m.formation.updates = self.decisions.iter().map(|d| d.1).sum();
        m
    }
}
