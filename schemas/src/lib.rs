//! formlog's log contract (docs/RULES.md §4): the message types every recording carries.
//!
//! Each type derives `JsonSchema`; the generated schemas are checked in under
//! `schemas/json/` and a test fails when the files and the types drift. All units are
//! SI (metres, radians, seconds); time fields are integer nanoseconds and end in `_ns`.
#![warn(missing_docs)]

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

#[macro_use]
pub mod catalogue;
pub mod end;
mod link;
pub mod wire;

pub use link::{ClockSample, CommandAck, DeviceCounts, LinkCounts};

/// Version of the log contract. Bump it on any change to a message type, a topic name or
/// the run metadata; readers refuse recordings with a newer version.
pub const FORMAT_VERSION: u32 = 4;

/// A robot's id: 1-based, R1..R3 as in the paper, written as a plain integer. The one
/// conversion to and from a 0-based index lives here, so no code adds or subtracts 1;
/// 0 is refused when a message is read.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(try_from = "u32", into = "u32")]
pub struct RobotId(u32);

impl RobotId {
    /// The id of the robot at 0-based position `index` in the scenario's list.
    pub fn from_index(index: usize) -> Self {
        RobotId(u32::try_from(index).expect("robot index fits u32") + 1)
    }
    /// The robot's 0-based position in the scenario's list.
    pub fn index(self) -> usize {
        (self.0 - 1) as usize
    }
    /// The id as written in messages and topic names.
    pub fn get(self) -> u32 {
        self.0
    }
}

/// A robot id of 0 in a message.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ZeroRobotId;

impl std::fmt::Display for ZeroRobotId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("robot ids start at 1")
    }
}

impl TryFrom<u32> for RobotId {
    type Error = ZeroRobotId;
    fn try_from(id: u32) -> Result<Self, ZeroRobotId> {
        if id == 0 {
            Err(ZeroRobotId)
        } else {
            Ok(RobotId(id))
        }
    }
}

impl From<RobotId> for u32 {
    fn from(id: RobotId) -> u32 {
        id.0
    }
}

impl std::fmt::Display for RobotId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}", self.0)
    }
}

// The schema of a plain u32, so the log contract's schemas read as before.
impl JsonSchema for RobotId {
    fn schema_name() -> String {
        u32::schema_name()
    }
    fn is_referenceable() -> bool {
        false
    }
    fn json_schema(gen: &mut schemars::gen::SchemaGenerator) -> schemars::schema::Schema {
        u32::json_schema(gen)
    }
}

catalogue! {
/// A planar pose.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema, Default)]
pub struct Pose2D {
    /// X position in the arena frame, metres.
    pub x: f64,
    /// Y position in the arena frame, metres.
    pub y: f64,
    /// Heading, radians, wrapped to (−π, π].
    pub theta: f64,
}
}

catalogue! {
/// A robot's reference: the pose it should be at and the feed-forward velocities.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema, Default)]
pub struct ReferenceState {
    /// Reference X position X_r, metres.
    pub x: f64,
    /// Reference Y position Y_r, metres.
    pub y: f64,
    /// Reference heading Θ_r, radians.
    pub theta: f64,
    /// Reference linear velocity v_r, m/s.
    pub v: f64,
    /// Reference angular velocity ω_r, rad/s.
    pub omega: f64,
}
}

catalogue! {
/// `formlog.CameraMeasurement` on `/camera_{c}/measurement`: a pose measured by a camera,
/// logged when it reached the Centre.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct CameraMeasurement {
    /// Camera that took the image (1-based).
    pub camera_id: u32,
    /// Robot measured (1-based, R1..R3 as in the paper).
    pub robot_id: RobotId,
    /// The request this measurement answers.
    pub request_id: u64,
    /// When the image was acquired, ns.
    pub acquired_at_ns: u64,
    /// Measured pose (metres, radians).
    pub pose: Pose2D,
}
}

catalogue! {
/// `formlog.MeasurementRequest` on `/centre/measurement_request`: the Centre asks the
/// camera network to acquire the listed robots at a given instant.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct MeasurementRequest {
    /// Unique, increasing id of the request.
    pub request_id: u64,
    /// Robots to measure (1-based ids, ascending).
    pub robot_ids: Vec<RobotId>,
    /// When the cameras must acquire the image, ns: t_s = t_k − τ_s − 2τ_t − τ_c − τ_r.
    pub acquire_at_ns: u64,
    /// The control update instant t_k this measurement is for, ns.
    pub for_update_at_ns: u64,
}
}

catalogue_enums! {
/// Phase of a UKF state record.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum UkfPhase {
    /// A prediction, used for a control decision.
    Predict,
    /// A correction with a camera measurement, at its acquisition time.
    Correct,
}
}

catalogue! {
/// `formlog.UkfState` on `/robot_{n}/ukf`: a UKF estimate of one robot's pose.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct UkfState {
    /// Robot (1-based).
    pub robot_id: RobotId,
    /// The instant the estimate is for, ns.
    pub stamp_ns: u64,
    /// "predict" (used for a decision) or "correct" (after a measurement).
    pub phase: UkfPhase,
    /// Estimated pose (metres, radians).
    pub mean: Pose2D,
    /// Covariance of (x, y, θ), row-major, m² / m·rad / rad².
    pub covariance: [f64; 9],
    /// True when the covariance lost positive definiteness and the fallback was used.
    pub fallback: bool,
}
}

catalogue_enums! {
/// Why a control update happened.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum TriggerReason {
    /// The first update of the run.
    Initial,
    /// The predicted Lyapunov function satisfied (26)/(27): V̇ ≥ 0 and V ≥ threshold.
    Lyapunov,
    /// No Lyapunov event within t_max: the update was forced at t_k + t_max.
    TMax,
    /// Periodic control: every Δ.
    Periodic,
    /// The previous update ran without a fresh measurement (it was lost, or never came):
    /// this one was brought forward to the earliest instant a new measurement could reach.
    Remeasure,
}
}

catalogue! {
/// `formlog.TriggerDecision` on `/centre/trigger`: one control update and the predicted
/// next one, with what it was computed from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct TriggerDecision {
    /// "periodic", "centralized" or "decentralized".
    pub strategy: String,
    /// Robots updated by this decision (1-based, ascending).
    pub robot_ids: Vec<RobotId>,
    /// The update instant t_k, ns.
    pub t_ns: u64,
    /// The predicted next update instant t_{k+1}, ns.
    pub next_t_ns: u64,
    /// Why this update happened ("initial", "lyapunov", "t_max", "periodic").
    pub reason: TriggerReason,
    /// Why the *next* update is scheduled when it is.
    pub next_reason: TriggerReason,
    /// Lyapunov threshold of the trigger: V0 (centralized) or V0/N (decentralized); dimensionless.
    pub threshold: f64,
    /// Lyapunov function at t_k on the estimate: V (10) or V_n (9); dimensionless.
    pub lyapunov: f64,
    /// Predicted Lyapunov function at t_{k+1}; dimensionless.
    pub predicted_next_lyapunov: f64,
    /// True when a fresh measurement of every robot of this update arrived in time
    /// (otherwise the update ran on the UKF prediction alone, Remark 5).
    pub measured: bool,
}
}

catalogue! {
/// `formlog.VelocityCommand` on `/robot_{n}/cmd_vel`: a velocity command sent to a robot.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct VelocityCommand {
    /// Robot (1-based).
    pub robot_id: RobotId,
    /// Linear velocity v (5), m/s.
    pub v: f64,
    /// Angular velocity ω (6), rad/s.
    pub omega: f64,
    /// The update instant t_k at which the robot should have reached the command, ns.
    pub effective_at_ns: u64,
    /// When the robot applies it, t_r = t_k − τ_r, ns.
    pub apply_at_ns: u64,
    /// The estimate the control law was evaluated on (metres, radians).
    pub state: Pose2D,
    /// The reference the control law was evaluated on.
    pub reference: ReferenceState,
    /// True when the robot has never been measured: the command only holds it still
    /// (v = ω = 0, `state` is the nominal initial pose) and is counted apart from control
    /// updates (`hold_updates`).
    pub hold: bool,
    /// True for the stop a live capture sends every robot on every way out (v = ω = 0):
    /// not a Centre output, so re-execution leaves it out.
    pub stop: bool,
}
}

catalogue! {
/// `formlog.RejectedDatagram` on `/network/rejected` (field runs): a datagram refused
/// before it could reach the Centre.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct RejectedDatagram {
    /// When it arrived, ns on the Centre's clock.
    pub at_ns: u64,
    /// The address it came from ("ip:port").
    pub sender: String,
    /// Why: "oversized", "malformed", "version", "unknown_sender", "session", "replayed",
    /// "forbidden_kind", "out_of_range", "unsigned", "bad_signature".
    pub reason: String,
    /// What exactly was wrong, in words.
    pub detail: String,
    /// Its first bytes (at most 64), hex.
    pub first_bytes: String,
    /// Its length, bytes.
    pub length: u64,
}
}

catalogue! {
/// `formlog.Reference` on `/robot_{n}/reference`: a robot's reference at a control update.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Reference {
    /// Robot (1-based).
    pub robot_id: RobotId,
    /// The instant of the reference, ns.
    pub stamp_ns: u64,
    /// The reference pose and velocities.
    pub reference: ReferenceState,
}
}

catalogue! {
/// `formlog.TruePose` on `/robot_{n}/truth` (simulation only): the simulated robot's
/// true pose and velocities, every Δ.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct TruePose {
    /// Robot (1-based).
    pub robot_id: RobotId,
    /// Sample instant, ns.
    pub stamp_ns: u64,
    /// True pose (metres, radians).
    pub pose: Pose2D,
    /// Actual linear velocity, m/s.
    pub v: f64,
    /// Actual angular velocity, rad/s.
    pub omega: f64,
    /// The robot's reference at the same instant.
    pub reference: ReferenceState,
    /// Distance error d (2) between the true pose and the reference, metres.
    pub distance_error: f64,
}
}

catalogue_enums! {
/// Kind of a wireless message.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum NetworkMessageKind {
    /// Centre → cameras: a measurement request.
    Request,
    /// Camera → Centre: a measurement.
    Measurement,
    /// Centre → robot: a velocity command.
    Command,
}
}

catalogue! {
/// `formlog.NetworkEvent` on `/network/events` (simulation only): one wireless message.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct NetworkEvent {
    /// What the message carried.
    pub kind: NetworkMessageKind,
    /// Unique id of the message in this run.
    pub message_id: u64,
    /// Robot concerned (for a request: the first robot of the request).
    pub robot_id: RobotId,
    /// When it was sent, ns.
    pub sent_at_ns: u64,
    /// When it was delivered, ns; null when it was lost.
    #[schemars(required, schema_with = "nullable_ns")]
    pub delivered_at_ns: Option<u64>,
}
}

catalogue_enums! {
/// What kind of input the Centre was handed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum InputKind {
    /// The run starts: the Centre requests its first measurements.
    Start,
    /// The clock reached (or passed) the instant of a due decision.
    Tick,
    /// A camera measurement reached the Centre.
    Measurement,
}
}

catalogue! {
/// `formlog.CentreInput` on `/centre/input`: one input of the Centre, recorded before the
/// Centre processed it. The sequence of these records is the whole of what the Centre saw:
/// re-execution feeds exactly them, in this order, to a fresh Centre.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct CentreInput {
    /// Position in the order the Centre processed its inputs, from 1 without gaps.
    pub seq: u64,
    /// Centre-clock time the input was handed over, ns from the run's origin.
    pub at_ns: u64,
    /// Start, tick or measurement.
    pub kind: InputKind,
    /// For a tick: how long after the earliest due decision it was handed over, ns (0 when
    /// on time; a live driver that woke up late records its lateness here). Null otherwise.
    #[schemars(required, schema_with = "nullable_ns")]
    pub late_ns: Option<u64>,
    /// For a measurement: a copy of the `formlog.CameraMeasurement` logged just before this
    /// record. Null otherwise.
    pub measurement: Option<CameraMeasurement>,
}
}

catalogue! {
/// `formlog.RejectedInput` on `/centre/rejected`: an input the Centre refused, with why.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct RejectedInput {
    /// When it was handed over, ns.
    pub at_ns: u64,
    /// What kind of input it was.
    pub kind: InputKind,
    /// Why it was refused, in words ("measurement of robot 7; the run has robots 1–3").
    pub reason: String,
    /// True for a well-formed measurement the Centre did not believe: outside the arena,
    /// or beyond the UKF's innovation gate (the scenario's `[safety]`); its filter was left
    /// untouched.
    pub implausible: bool,
}
}

/// Foxglove's well-known `foxglove.PosesInFrame` (JSON encoding), published alongside our
/// own topics so a recording opens in Foxglove's 3D panel.
pub mod foxglove {
    use schemars::JsonSchema;
    use serde::{Deserialize, Serialize};

    /// A timestamp as Foxglove expects it.
    #[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
    pub struct Time {
        /// Whole seconds.
        pub sec: u32,
        /// Nanoseconds within the second, 0..=999 999 999.
        pub nsec: u32,
    }

    impl Time {
        /// From integer nanoseconds.
        pub fn from_ns(ns: u64) -> Self {
            Time { sec: (ns / 1_000_000_000) as u32, nsec: (ns % 1_000_000_000) as u32 }
        }
    }

    /// A position, metres.
    #[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
    pub struct Vector3 {
        /// x, metres.
        pub x: f64,
        /// y, metres.
        pub y: f64,
        /// z, metres.
        pub z: f64,
    }

    /// An orientation as a unit quaternion.
    #[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
    pub struct Quaternion {
        /// x.
        pub x: f64,
        /// y.
        pub y: f64,
        /// z.
        pub z: f64,
        /// w.
        pub w: f64,
    }

    /// A pose in 3D.
    #[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
    pub struct Pose {
        /// Position, metres.
        pub position: Vector3,
        /// Orientation.
        pub orientation: Quaternion,
    }

    impl Pose {
        /// A planar pose (x, y in metres; heading θ in radians) on the ground plane.
        pub fn planar(x: f64, y: f64, theta: f64) -> Self {
            let half = 0.5 * theta;
            Pose {
                position: Vector3 { x, y, z: 0.0 },
                orientation: Quaternion { x: 0.0, y: 0.0, z: libm::sin(half), w: libm::cos(half) },
            }
        }
    }

    /// `foxglove.PosesInFrame`: an array of poses in one frame.
    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
    pub struct PosesInFrame {
        /// Timestamp of the poses.
        pub timestamp: Time,
        /// Frame of reference (formlog: "arena").
        pub frame_id: String,
        /// The poses, one per robot in id order.
        pub poses: Vec<Pose>,
    }
}

/// An instant in ns that may be null (the field itself is required).
fn nullable_ns(_: &mut schemars::gen::SchemaGenerator) -> schemars::schema::Schema {
    serde_json::from_value(serde_json::json!({"type": ["integer", "null"], "format": "uint64", "minimum": 0}))
        .expect("a valid schema")
}

/// A count that may be null (the field itself is required).
fn nullable_u64(_: &mut schemars::gen::SchemaGenerator) -> schemars::schema::Schema {
    serde_json::from_value(serde_json::json!({"type": ["integer", "null"], "format": "uint64", "minimum": 0}))
        .expect("a valid schema")
}

/// Every message type of the contract with its schema name, for schema generation: the
/// schema of each [`MessageKind`], then Foxglove's `foxglove.PosesInFrame` (the `/viz/*`
/// channels).
pub fn all_schemas() -> Vec<(&'static str, schemars::schema::RootSchema)> {
    let mut all = vec![("foxglove.PosesInFrame", schemars::schema_for!(foxglove::PosesInFrame))];
    all.extend(MessageKind::ALL.iter().map(|k| (k.schema_name(), k.json_schema())));
    all
}

/// The kind of a formlog message: one variant per `formlog.*` message schema (each a
/// variant of [`Message`]). Code that picks or compares channels by schema matches on
/// this, so the schema names are written once, in [`MessageKind::schema_name`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum MessageKind {
    /// `formlog.CameraMeasurement`.
    CameraMeasurement,
    /// `formlog.MeasurementRequest`.
    MeasurementRequest,
    /// `formlog.UkfState`.
    UkfState,
    /// `formlog.TriggerDecision`.
    TriggerDecision,
    /// `formlog.VelocityCommand`.
    VelocityCommand,
    /// `formlog.Reference`.
    Reference,
    /// `formlog.TruePose`.
    TruePose,
    /// `formlog.NetworkEvent`.
    NetworkEvent,
    /// `formlog.CentreInput`.
    CentreInput,
    /// `formlog.RejectedInput`.
    RejectedInput,
    /// `formlog.RejectedDatagram`.
    RejectedDatagram,
    /// `formlog.CommandAck`.
    CommandAck,
    /// `formlog.ClockSample`.
    ClockSample,
    /// `formlog.LinkCounts`.
    LinkCounts,
}

impl MessageKind {
    /// Every kind, in the order of [`Message`]'s variants.
    pub const ALL: [MessageKind; 14] = [
        MessageKind::CameraMeasurement,
        MessageKind::MeasurementRequest,
        MessageKind::UkfState,
        MessageKind::TriggerDecision,
        MessageKind::VelocityCommand,
        MessageKind::Reference,
        MessageKind::TruePose,
        MessageKind::NetworkEvent,
        MessageKind::CentreInput,
        MessageKind::RejectedInput,
        MessageKind::RejectedDatagram,
        MessageKind::CommandAck,
        MessageKind::ClockSample,
        MessageKind::LinkCounts,
    ];

    /// The schema name a recording's channels carry (`formlog.CameraMeasurement`); also
    /// the file name of its JSON Schema under `schemas/json/`.
    pub fn schema_name(self) -> &'static str {
        match self {
            MessageKind::CameraMeasurement => "formlog.CameraMeasurement",
            MessageKind::MeasurementRequest => "formlog.MeasurementRequest",
            MessageKind::UkfState => "formlog.UkfState",
            MessageKind::TriggerDecision => "formlog.TriggerDecision",
            MessageKind::VelocityCommand => "formlog.VelocityCommand",
            MessageKind::Reference => "formlog.Reference",
            MessageKind::TruePose => "formlog.TruePose",
            MessageKind::NetworkEvent => "formlog.NetworkEvent",
            MessageKind::CentreInput => "formlog.CentreInput",
            MessageKind::RejectedInput => "formlog.RejectedInput",
            MessageKind::RejectedDatagram => "formlog.RejectedDatagram",
            MessageKind::CommandAck => "formlog.CommandAck",
            MessageKind::ClockSample => "formlog.ClockSample",
            MessageKind::LinkCounts => "formlog.LinkCounts",
        }
    }

    /// The kind of a channel's schema name; `None` for a schema that is not a formlog
    /// message (`foxglove.PosesInFrame`, another program's, or none at all).
    pub fn from_schema_name(name: &str) -> Option<Self> {
        MessageKind::ALL.into_iter().find(|k| k.schema_name() == name)
    }

    /// The JSON Schema of this kind's message type, generated from the Rust type.
    pub fn json_schema(self) -> schemars::schema::RootSchema {
        match self {
            MessageKind::CameraMeasurement => schemars::schema_for!(CameraMeasurement),
            MessageKind::MeasurementRequest => schemars::schema_for!(MeasurementRequest),
            MessageKind::UkfState => schemars::schema_for!(UkfState),
            MessageKind::TriggerDecision => schemars::schema_for!(TriggerDecision),
            MessageKind::VelocityCommand => schemars::schema_for!(VelocityCommand),
            MessageKind::Reference => schemars::schema_for!(Reference),
            MessageKind::TruePose => schemars::schema_for!(TruePose),
            MessageKind::NetworkEvent => schemars::schema_for!(NetworkEvent),
            MessageKind::CentreInput => schemars::schema_for!(CentreInput),
            MessageKind::RejectedInput => schemars::schema_for!(RejectedInput),
            MessageKind::RejectedDatagram => schemars::schema_for!(RejectedDatagram),
            MessageKind::CommandAck => schemars::schema_for!(CommandAck),
            MessageKind::ClockSample => schemars::schema_for!(ClockSample),
            MessageKind::LinkCounts => schemars::schema_for!(LinkCounts),
        }
    }
    /// The catalogue's shape of this kind's message type: its fields, in declaration order.
    pub fn shape(self) -> catalogue::Shape {
        match self {
            MessageKind::CameraMeasurement => <CameraMeasurement as catalogue::Value>::shape(),
            MessageKind::MeasurementRequest => <MeasurementRequest as catalogue::Value>::shape(),
            MessageKind::UkfState => <UkfState as catalogue::Value>::shape(),
            MessageKind::TriggerDecision => <TriggerDecision as catalogue::Value>::shape(),
            MessageKind::VelocityCommand => <VelocityCommand as catalogue::Value>::shape(),
            MessageKind::Reference => <Reference as catalogue::Value>::shape(),
            MessageKind::TruePose => <TruePose as catalogue::Value>::shape(),
            MessageKind::NetworkEvent => <NetworkEvent as catalogue::Value>::shape(),
            MessageKind::CentreInput => <CentreInput as catalogue::Value>::shape(),
            MessageKind::RejectedInput => <RejectedInput as catalogue::Value>::shape(),
            MessageKind::RejectedDatagram => <RejectedDatagram as catalogue::Value>::shape(),
            MessageKind::CommandAck => <CommandAck as catalogue::Value>::shape(),
            MessageKind::ClockSample => <ClockSample as catalogue::Value>::shape(),
            MessageKind::LinkCounts => <LinkCounts as catalogue::Value>::shape(),
        }
    }
}

impl std::fmt::Display for MessageKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.schema_name())
    }
}

/// Topic of the multi-robot messages (docs/RULES.md §4).
pub mod topics {
    /// Measurement requests from the Centre.
    pub const MEASUREMENT_REQUEST: &str = "/centre/measurement_request";
    /// Trigger decisions of the Centre.
    pub const TRIGGER: &str = "/centre/trigger";
    /// Wireless channel events (simulation).
    pub const NETWORK: &str = "/network/events";

    /// `/camera_{c}/measurement`.
    pub fn camera_measurement(camera_id: u32) -> String {
        format!("/camera_{camera_id}/measurement")
    }
    use super::RobotId;

    /// Inputs of the Centre, in the order it processed them.
    pub const CENTRE_INPUT: &str = "/centre/input";
    /// Inputs the Centre refused.
    pub const CENTRE_REJECTED: &str = "/centre/rejected";
    /// Datagrams refused before the Centre (field runs).
    pub const NETWORK_REJECTED: &str = "/network/rejected";
    /// Answered clock probes (field runs).
    pub const NETWORK_CLOCK: &str = "/network/clock";
    /// The link's datagram counts, once a second (field runs).
    pub const NETWORK_COUNTS: &str = "/network/counts";

    /// `/robot_{n}/ack`: what became of each command sent to robot n (field runs).
    pub fn ack(robot_id: RobotId) -> String {
        format!("/robot_{robot_id}/ack")
    }

    /// `/robot_{n}/ukf`.
    pub fn ukf(robot_id: RobotId) -> String {
        format!("/robot_{robot_id}/ukf")
    }
    /// `/robot_{n}/cmd_vel`.
    pub fn cmd_vel(robot_id: RobotId) -> String {
        format!("/robot_{robot_id}/cmd_vel")
    }
    /// `/robot_{n}/reference`.
    pub fn reference(robot_id: RobotId) -> String {
        format!("/robot_{robot_id}/reference")
    }
    /// `/robot_{n}/truth`.
    pub fn truth(robot_id: RobotId) -> String {
        format!("/robot_{robot_id}/truth")
    }
}

/// Any message of the log contract: what the engine hands to a recorder.
#[derive(Debug, Clone, PartialEq)]
pub enum Message {
    /// See [`CameraMeasurement`].
    CameraMeasurement(CameraMeasurement),
    /// See [`MeasurementRequest`].
    MeasurementRequest(MeasurementRequest),
    /// See [`UkfState`].
    UkfState(UkfState),
    /// See [`TriggerDecision`].
    TriggerDecision(TriggerDecision),
    /// See [`VelocityCommand`].
    VelocityCommand(VelocityCommand),
    /// See [`Reference`].
    Reference(Reference),
    /// See [`TruePose`].
    TruePose(TruePose),
    /// See [`NetworkEvent`].
    NetworkEvent(NetworkEvent),
    /// See [`CentreInput`].
    CentreInput(CentreInput),
    /// See [`RejectedInput`].
    RejectedInput(RejectedInput),
    /// See [`RejectedDatagram`].
    RejectedDatagram(RejectedDatagram),
    /// See [`CommandAck`].
    CommandAck(CommandAck),
    /// See [`ClockSample`].
    ClockSample(ClockSample),
    /// See [`LinkCounts`].
    LinkCounts(LinkCounts),
}

impl Message {
    /// The topic this message is published on.
    pub fn topic(&self) -> String {
        match self {
            Message::CameraMeasurement(m) => topics::camera_measurement(m.camera_id),
            Message::MeasurementRequest(_) => topics::MEASUREMENT_REQUEST.to_string(),
            Message::UkfState(m) => topics::ukf(m.robot_id),
            Message::TriggerDecision(_) => topics::TRIGGER.to_string(),
            Message::VelocityCommand(m) => topics::cmd_vel(m.robot_id),
            Message::Reference(m) => topics::reference(m.robot_id),
            Message::TruePose(m) => topics::truth(m.robot_id),
            Message::NetworkEvent(_) => topics::NETWORK.to_string(),
            Message::CentreInput(_) => topics::CENTRE_INPUT.to_string(),
            Message::RejectedInput(_) => topics::CENTRE_REJECTED.to_string(),
            Message::RejectedDatagram(_) => topics::NETWORK_REJECTED.to_string(),
            Message::CommandAck(m) => topics::ack(m.robot_id),
            Message::ClockSample(_) => topics::NETWORK_CLOCK.to_string(),
            Message::LinkCounts(_) => topics::NETWORK_COUNTS.to_string(),
        }
    }

    /// A cheap key that identifies the message's topic: (kind, robot or camera id).
    pub fn topic_key(&self) -> (u8, u32) {
        match self {
            Message::CameraMeasurement(m) => (0, m.camera_id),
            Message::MeasurementRequest(_) => (1, 0),
            Message::UkfState(m) => (2, m.robot_id.get()),
            Message::TriggerDecision(_) => (3, 0),
            Message::VelocityCommand(m) => (4, m.robot_id.get()),
            Message::Reference(m) => (5, m.robot_id.get()),
            Message::TruePose(m) => (6, m.robot_id.get()),
            Message::NetworkEvent(_) => (7, 0),
            Message::CentreInput(_) => (8, 0),
            Message::RejectedInput(_) => (9, 0),
            Message::RejectedDatagram(_) => (10, 0),
            Message::CommandAck(m) => (11, m.robot_id.get()),
            Message::ClockSample(_) => (12, 0),
            Message::LinkCounts(_) => (13, 0),
        }
    }

    /// Appends the message as JSON to `out`.
    pub fn write_json(&self, out: &mut Vec<u8>) {
        let r = match self {
            Message::CameraMeasurement(m) => serde_json::to_writer(&mut *out, m),
            Message::MeasurementRequest(m) => serde_json::to_writer(&mut *out, m),
            Message::UkfState(m) => serde_json::to_writer(&mut *out, m),
            Message::TriggerDecision(m) => serde_json::to_writer(&mut *out, m),
            Message::VelocityCommand(m) => serde_json::to_writer(&mut *out, m),
            Message::Reference(m) => serde_json::to_writer(&mut *out, m),
            Message::TruePose(m) => serde_json::to_writer(&mut *out, m),
            Message::NetworkEvent(m) => serde_json::to_writer(&mut *out, m),
            Message::CentreInput(m) => serde_json::to_writer(&mut *out, m),
            Message::RejectedInput(m) => serde_json::to_writer(&mut *out, m),
            Message::RejectedDatagram(m) => serde_json::to_writer(&mut *out, m),
            Message::CommandAck(m) => serde_json::to_writer(&mut *out, m),
            Message::ClockSample(m) => serde_json::to_writer(&mut *out, m),
            Message::LinkCounts(m) => serde_json::to_writer(&mut *out, m),
        };
        r.expect("message types serialize infallibly")
    }

    /// Hands the message to `v`, field by field (the walk of [`catalogue`]).
    pub fn accept<V: catalogue::Visitor + ?Sized>(&self, v: &mut V) {
        match self {
            Message::CameraMeasurement(m) => v.message(m),
            Message::MeasurementRequest(m) => v.message(m),
            Message::UkfState(m) => v.message(m),
            Message::TriggerDecision(m) => v.message(m),
            Message::VelocityCommand(m) => v.message(m),
            Message::Reference(m) => v.message(m),
            Message::TruePose(m) => v.message(m),
            Message::NetworkEvent(m) => v.message(m),
            Message::CentreInput(m) => v.message(m),
            Message::RejectedInput(m) => v.message(m),
            Message::RejectedDatagram(m) => v.message(m),
            Message::CommandAck(m) => v.message(m),
            Message::ClockSample(m) => v.message(m),
            Message::LinkCounts(m) => v.message(m),
        }
    }

    /// The kind of this message.
    pub fn kind(&self) -> MessageKind {
        match self {
            Message::CameraMeasurement(_) => MessageKind::CameraMeasurement,
            Message::MeasurementRequest(_) => MessageKind::MeasurementRequest,
            Message::UkfState(_) => MessageKind::UkfState,
            Message::TriggerDecision(_) => MessageKind::TriggerDecision,
            Message::VelocityCommand(_) => MessageKind::VelocityCommand,
            Message::Reference(_) => MessageKind::Reference,
            Message::TruePose(_) => MessageKind::TruePose,
            Message::NetworkEvent(_) => MessageKind::NetworkEvent,
            Message::CentreInput(_) => MessageKind::CentreInput,
            Message::RejectedInput(_) => MessageKind::RejectedInput,
            Message::RejectedDatagram(_) => MessageKind::RejectedDatagram,
            Message::CommandAck(_) => MessageKind::CommandAck,
            Message::ClockSample(_) => MessageKind::ClockSample,
            Message::LinkCounts(_) => MessageKind::LinkCounts,
        }
    }

    /// The schema name of this message (`formlog.*`): its kind's.
    pub fn schema_name(&self) -> &'static str {
        self.kind().schema_name()
    }

    /// The message as JSON bytes (the `json` message encoding).
    pub fn to_json(&self) -> Vec<u8> {
        let mut out = Vec::with_capacity(256);
        self.write_json(&mut out);
        out
    }

    /// Parses a message of the given kind from JSON bytes (the kind of a channel's schema
    /// name is [`MessageKind::from_schema_name`]).
    pub fn parse(kind: MessageKind, bytes: &[u8]) -> Result<Message, serde_json::Error> {
        Ok(match kind {
            MessageKind::CameraMeasurement => Message::CameraMeasurement(serde_json::from_slice(bytes)?),
            MessageKind::MeasurementRequest => Message::MeasurementRequest(serde_json::from_slice(bytes)?),
            MessageKind::UkfState => Message::UkfState(serde_json::from_slice(bytes)?),
            MessageKind::TriggerDecision => Message::TriggerDecision(serde_json::from_slice(bytes)?),
            MessageKind::VelocityCommand => Message::VelocityCommand(serde_json::from_slice(bytes)?),
            MessageKind::Reference => Message::Reference(serde_json::from_slice(bytes)?),
            MessageKind::TruePose => Message::TruePose(serde_json::from_slice(bytes)?),
            MessageKind::NetworkEvent => Message::NetworkEvent(serde_json::from_slice(bytes)?),
            MessageKind::CentreInput => Message::CentreInput(serde_json::from_slice(bytes)?),
            MessageKind::RejectedInput => Message::RejectedInput(serde_json::from_slice(bytes)?),
            MessageKind::RejectedDatagram => Message::RejectedDatagram(serde_json::from_slice(bytes)?),
            MessageKind::CommandAck => Message::CommandAck(serde_json::from_slice(bytes)?),
            MessageKind::ClockSample => Message::ClockSample(serde_json::from_slice(bytes)?),
            MessageKind::LinkCounts => Message::LinkCounts(serde_json::from_slice(bytes)?),
        })
    }
}
