//! The standard ROS 2 messages of a bag as Rust values whose serde shape is their CDR
//! layout (the plain geometry ones, `Time` to `Pose`, read back too by `import`: decode.rs):
//! fields in the order of `interfaces.rs`, a `T[N]` as a tuple (no length), a `T[]` as a
//! sequence (a `uint32` count first). `cdr-encoding` turns them into bytes; formlog_msgs
//! are written from the message catalogue instead (cdr.rs). The tests decode every one with
//! the `rosbags` package's own CDR and type store.

use serde::ser::SerializeTuple;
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
