//! The ROS 2 messages `formlog import` reads, as Rust values whose serde shape is their
//! CDR layout, decoded by `cdr-encoding`: poses (`PoseStamped`, `PoseWithCovarianceStamped`,
//! `Odometry`, `/tf`'s `TFMessage`) and velocity commands (`Twist`, `TwistStamped`). The
//! plain geometry types are the exporter's own (msgs.rs); these own their strings.

use serde::de::{Deserializer, SeqAccess, Visitor};
use serde::Deserialize;

pub(crate) use super::msgs::{Pose, Quaternion, Time, Xyz};

impl Time {
    /// Nanoseconds since the Unix epoch; `None` before it.
    pub(crate) fn unix_ns(self) -> Option<u64> {
        u64::try_from(self.sec).ok().map(|s| s * 1_000_000_000 + u64::from(self.nanosec))
    }
}

/// `std_msgs/msg/Header`.
#[derive(Debug, Deserialize)]
pub(crate) struct Header {
    pub(crate) stamp: Time,
    /// The frame the message's pose is in (import composes it to the arena frame).
    pub(crate) frame_id: String,
}

impl Pose {
    /// The planar pose: x, y and the heading (yaw) of the orientation.
    pub(crate) fn planar(&self) -> [f64; 3] {
        let q = &self.orientation;
        let yaw = libm::atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z));
        [self.position.x, self.position.y, yaw]
    }
}

/// A `float64[36]` (no length in CDR), read and dropped.
#[derive(Debug)]
pub(crate) struct Covariance6;

impl<'de> Deserialize<'de> for Covariance6 {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct Skip;
        impl<'de> Visitor<'de> for Skip {
            type Value = Covariance6;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("36 float64")
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Covariance6, A::Error> {
                for i in 0..36 {
                    seq.next_element::<f64>()?.ok_or_else(|| serde::de::Error::invalid_length(i, &self))?;
                }
                Ok(Covariance6)
            }
        }
        d.deserialize_tuple(36, Skip)
    }
}

/// `geometry_msgs/msg/PoseStamped`.
#[derive(Debug, Deserialize)]
pub(crate) struct PoseStamped {
    pub(crate) header: Header,
    pub(crate) pose: Pose,
}

/// `geometry_msgs/msg/PoseWithCovariance`.
#[derive(Debug, Deserialize)]
pub(crate) struct PoseWithCovariance {
    pub(crate) pose: Pose,
    #[allow(dead_code)] // in the layout
    pub(crate) covariance: Covariance6,
}

/// `geometry_msgs/msg/PoseWithCovarianceStamped`.
#[derive(Debug, Deserialize)]
pub(crate) struct PoseWithCovarianceStamped {
    pub(crate) header: Header,
    pub(crate) pose: PoseWithCovariance,
}

/// `geometry_msgs/msg/Twist`.
#[derive(Debug, Clone, Copy, Deserialize)]
pub(crate) struct Twist {
    pub(crate) linear: Xyz,
    pub(crate) angular: Xyz,
}

/// `geometry_msgs/msg/TwistStamped`.
#[derive(Debug, Deserialize)]
pub(crate) struct TwistStamped {
    pub(crate) header: Header,
    pub(crate) twist: Twist,
}

/// `geometry_msgs/msg/TwistWithCovariance`.
#[derive(Debug, Deserialize)]
pub(crate) struct TwistWithCovariance {
    #[allow(dead_code)] // in the layout
    pub(crate) twist: Twist,
    #[allow(dead_code)]
    pub(crate) covariance: Covariance6,
}

/// `nav_msgs/msg/Odometry`.
#[derive(Debug, Deserialize)]
pub(crate) struct Odometry {
    pub(crate) header: Header,
    #[allow(dead_code)] // in the layout
    pub(crate) child_frame_id: String,
    pub(crate) pose: PoseWithCovariance,
    #[allow(dead_code)]
    pub(crate) twist: TwistWithCovariance,
}

/// `geometry_msgs/msg/Transform`.
#[derive(Debug, Deserialize)]
pub(crate) struct Transform {
    pub(crate) translation: Xyz,
    pub(crate) rotation: Quaternion,
}

/// `geometry_msgs/msg/TransformStamped`.
#[derive(Debug, Deserialize)]
pub(crate) struct TransformStamped {
    pub(crate) header: Header,
    pub(crate) child_frame_id: String,
    pub(crate) transform: Transform,
}

/// `tf2_msgs/msg/TFMessage`.
#[derive(Debug, Deserialize)]
pub(crate) struct TfMessage {
    pub(crate) transforms: Vec<TransformStamped>,
}

/// Decodes a CDR message (its 4-byte encapsulation header first: plain CDR, little- or
/// big-endian); `None` when it does not hold a `T`.
pub(crate) fn cdr<T: serde::de::DeserializeOwned>(bytes: &[u8]) -> Option<T> {
    let (head, body) = (bytes.get(..4)?, bytes.get(4..)?);
    let decoded = match head[1] {
        0x01 => cdr_encoding::from_bytes::<T, byteorder::LittleEndian>(body),
        0x00 => cdr_encoding::from_bytes::<T, byteorder::BigEndian>(body),
        _ => return None,
    };
    decoded.ok().map(|(value, _)| value)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_quarter_turn_about_z_is_a_heading_of_pi_over_two() {
        let h = std::f64::consts::FRAC_1_SQRT_2;
        let p = Pose {
            position: Xyz { x: 1.5, y: -2.0, z: 0.3 },
            orientation: Quaternion { x: 0.0, y: 0.0, z: h, w: h },
        };
        let [x, y, yaw] = p.planar();
        assert_eq!((x, y), (1.5, -2.0));
        assert!((yaw - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
    }

    #[test]
    fn a_pose_written_by_the_exporter_s_layout_decodes_to_its_values() {
        // The exporter's own CDR (msgs.rs) of a PoseStamped, read back.
        use crate::ros2::msgs;
        let m = msgs::PoseStamped {
            header: msgs::Header { stamp: msgs::Time { sec: 12, nanosec: 34 }, frame_id: "map" },
            pose: msgs::Pose {
                position: msgs::Xyz { x: 1.0, y: 2.0, z: 0.0 },
                orientation: msgs::Quaternion { x: 0.0, y: 0.0, z: 0.0, w: 1.0 },
            },
        };
        let mut bytes = vec![0x00, 0x01, 0x00, 0x00];
        cdr_encoding::to_writer::<_, byteorder::LittleEndian, _>(&mut bytes, &m).unwrap();
        let back: PoseStamped = cdr(&bytes).unwrap();
        assert_eq!(back.header.stamp, Time { sec: 12, nanosec: 34 });
        assert_eq!(back.header.frame_id, "map");
        assert_eq!(back.pose.planar(), [1.0, 2.0, 0.0]);
        assert!(cdr::<PoseStamped>(&bytes[..10]).is_none(), "a cut message is not a pose");
    }
}
