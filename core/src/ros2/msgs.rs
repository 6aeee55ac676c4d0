//! The messages of a bag as Rust values whose serde shape is their CDR layout (the plain
//! geometry ones, `Time` to `Pose`, read back too by `import`: decode.rs): fields in
//! the order of `interfaces.rs`, a `T[N]` as a tuple (no length), a `T[]` or `T[<=N]` as a
//! sequence (a `uint32` count first). `cdr-encoding` turns them into bytes; the tests
//! decode every one with the `rosbags` package's own CDR and type store.

use serde::ser::{SerializeSeq, SerializeTuple};
use serde::{Deserialize, Serialize, Serializer};

/// `builtin_interfaces/msg/Time`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub(crate) struct Time {
    pub(crate) sec: i32,
    pub(crate) nanosec: u32,
}

/// `std_msgs/msg/Header`.
#[derive(Debug, Serialize)]
pub(crate) struct Header<'a> {
    pub(crate) stamp: Time,
    pub(crate) frame_id: &'a str,
}

/// `geometry_msgs/msg/Point` and `geometry_msgs/msg/Vector3` (the same layout).
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
pub(crate) struct Xyz {
    pub(crate) x: f64,
    pub(crate) y: f64,
    pub(crate) z: f64,
}

/// `geometry_msgs/msg/Quaternion`.
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
pub(crate) struct Quaternion {
    pub(crate) x: f64,
    pub(crate) y: f64,
    pub(crate) z: f64,
    pub(crate) w: f64,
}

/// `geometry_msgs/msg/Pose`.
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
pub(crate) struct Pose {
    pub(crate) position: Xyz,
    pub(crate) orientation: Quaternion,
}

/// `geometry_msgs/msg/PoseStamped`.
#[derive(Debug, Serialize)]
pub(crate) struct PoseStamped<'a> {
    pub(crate) header: Header<'a>,
    pub(crate) pose: Pose,
}

/// A row-major 6 × 6 covariance: a `float64[36]`, written without a length.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Covariance6(pub(crate) [f64; 36]);

impl Serialize for Covariance6 {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut t = s.serialize_tuple(36)?;
        for v in &self.0 {
            t.serialize_element(v)?;
        }
        t.end()
    }
}

/// `geometry_msgs/msg/PoseWithCovariance`.
#[derive(Debug, Serialize)]
pub(crate) struct PoseWithCovariance {
    pub(crate) pose: Pose,
    pub(crate) covariance: Covariance6,
}

/// `geometry_msgs/msg/PoseWithCovarianceStamped`.
#[derive(Debug, Serialize)]
pub(crate) struct PoseWithCovarianceStamped<'a> {
    pub(crate) header: Header<'a>,
    pub(crate) pose: PoseWithCovariance,
}

/// `geometry_msgs/msg/Twist`.
#[derive(Debug, Serialize)]
pub(crate) struct Twist {
    pub(crate) linear: Xyz,
    pub(crate) angular: Xyz,
}

/// `geometry_msgs/msg/TwistStamped`.
#[derive(Debug, Serialize)]
pub(crate) struct TwistStamped<'a> {
    pub(crate) header: Header<'a>,
    pub(crate) twist: Twist,
}

/// `geometry_msgs/msg/Transform`.
#[derive(Debug, Serialize)]
pub(crate) struct Transform {
    pub(crate) translation: Xyz,
    pub(crate) rotation: Quaternion,
}

/// `geometry_msgs/msg/TransformStamped`.
#[derive(Debug, Serialize)]
pub(crate) struct TransformStamped<'a> {
    pub(crate) header: Header<'a>,
    pub(crate) child_frame_id: &'a str,
    pub(crate) transform: Transform,
}

/// `tf2_msgs/msg/TFMessage` (a `TransformStamped[]`).
#[derive(Debug, Serialize)]
pub(crate) struct TfMessage<'a> {
    pub(crate) transforms: &'a [TransformStamped<'a>],
}

/// An optional value as a `T[<=1]`: a count of 0 or 1, then the value.
#[derive(Debug)]
pub(crate) struct AtMostOne<T>(pub(crate) Option<T>);

impl<T: Serialize> Serialize for AtMostOne<T> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut seq = s.serialize_seq(Some(usize::from(self.0.is_some())))?;
        if let Some(v) = &self.0 {
            seq.serialize_element(v)?;
        }
        seq.end()
    }
}

/// `formlog_msgs/msg/Pose2D`.
#[derive(Debug, Clone, Copy, Serialize)]
pub(crate) struct Pose2D {
    pub(crate) x: f64,
    pub(crate) y: f64,
    pub(crate) theta: f64,
}

/// `formlog_msgs/msg/CameraMeasurement`.
#[derive(Debug, Serialize)]
pub(crate) struct CameraMeasurement {
    pub(crate) camera_id: u32,
    pub(crate) robot_id: u32,
    pub(crate) request_id: u64,
    pub(crate) acquired_at_ns: u64,
    pub(crate) pose: Pose2D,
}

/// `formlog_msgs/msg/MeasurementRequest`.
#[derive(Debug, Serialize)]
pub(crate) struct MeasurementRequest<'a> {
    pub(crate) header: Header<'a>,
    pub(crate) request_id: u64,
    pub(crate) robot_ids: Vec<u32>,
    pub(crate) acquire_at_ns: u64,
    pub(crate) for_update_at_ns: u64,
}

/// `formlog_msgs/msg/TriggerDecision`.
#[derive(Debug, Serialize)]
pub(crate) struct TriggerDecision<'a> {
    pub(crate) header: Header<'a>,
    pub(crate) strategy: &'a str,
    pub(crate) robot_ids: Vec<u32>,
    pub(crate) t_ns: u64,
    pub(crate) next_t_ns: u64,
    pub(crate) reason: u8,
    pub(crate) next_reason: u8,
    pub(crate) threshold: f64,
    pub(crate) lyapunov: f64,
    pub(crate) predicted_next_lyapunov: f64,
    pub(crate) measured: bool,
}

/// `formlog_msgs/msg/NetworkEvent`.
#[derive(Debug, Serialize)]
pub(crate) struct NetworkEvent<'a> {
    pub(crate) header: Header<'a>,
    pub(crate) kind: u8,
    pub(crate) message_id: u64,
    pub(crate) robot_id: u32,
    pub(crate) sent_at_ns: u64,
    pub(crate) delivered_at_ns: AtMostOne<u64>,
}

/// `formlog_msgs/msg/CentreInput`.
#[derive(Debug, Serialize)]
pub(crate) struct CentreInput<'a> {
    pub(crate) header: Header<'a>,
    pub(crate) seq: u64,
    pub(crate) at_ns: u64,
    pub(crate) kind: u8,
    pub(crate) late_ns: AtMostOne<u64>,
    pub(crate) measurement: AtMostOne<CameraMeasurement>,
}

/// `formlog_msgs/msg/RejectedInput`.
#[derive(Debug, Serialize)]
pub(crate) struct RejectedInput<'a> {
    pub(crate) header: Header<'a>,
    pub(crate) at_ns: u64,
    pub(crate) kind: u8,
    pub(crate) reason: &'a str,
    pub(crate) implausible: bool,
}

/// `formlog_msgs/msg/RejectedDatagram`.
#[derive(Debug, Serialize)]
pub(crate) struct RejectedDatagram<'a> {
    pub(crate) header: Header<'a>,
    pub(crate) at_ns: u64,
    pub(crate) sender: &'a str,
    pub(crate) reason: &'a str,
    pub(crate) detail: &'a str,
    pub(crate) first_bytes: &'a str,
    pub(crate) length: u64,
}

/// `formlog_msgs/msg/CommandAck`.
#[derive(Debug, Serialize)]
pub(crate) struct CommandAck<'a> {
    pub(crate) header: Header<'a>,
    pub(crate) robot_id: u32,
    pub(crate) command_seq: u64,
    pub(crate) stop: bool,
    pub(crate) sent_at_ns: u64,
    pub(crate) apply_at_ns: u64,
    pub(crate) received_at_ns: AtMostOne<u64>,
    pub(crate) applied_at_ns: AtMostOne<u64>,
    pub(crate) acked_at_ns: AtMostOne<u64>,
}

/// `formlog_msgs/msg/ClockSample`.
#[derive(Debug, Serialize)]
pub(crate) struct ClockSample<'a> {
    pub(crate) header: Header<'a>,
    pub(crate) device: &'a str,
    pub(crate) ping_seq: u64,
    pub(crate) sent_ns: u64,
    pub(crate) device_received_ns: u64,
    pub(crate) device_sent_ns: u64,
    pub(crate) received_ns: u64,
    pub(crate) round_trip_ns: i64,
    pub(crate) offset_ns: i64,
}

/// `formlog_msgs/msg/DeviceCounts`.
#[derive(Debug, Serialize)]
pub(crate) struct DeviceCounts<'a> {
    pub(crate) device: &'a str,
    pub(crate) sent: u64,
    pub(crate) accepted: u64,
    pub(crate) pings: u64,
    pub(crate) pongs: u64,
    pub(crate) orders: u64,
    pub(crate) answers: u64,
    pub(crate) missing: u64,
    pub(crate) restarts: u64,
    pub(crate) silent: bool,
}

/// `formlog_msgs/msg/LinkCounts`.
#[derive(Debug, Serialize)]
pub(crate) struct LinkCounts<'a> {
    pub(crate) header: Header<'a>,
    pub(crate) at_ns: u64,
    pub(crate) received: u64,
    pub(crate) accepted: u64,
    pub(crate) refused: u64,
    pub(crate) kernel_dropped: AtMostOne<u64>,
    pub(crate) devices: Vec<DeviceCounts<'a>>,
}
