//! The payloads a live ROS 2 transport sends and takes, one sample at a time: velocity
//! commands out (`Twist`, `TwistStamped`), poses in (`PoseStamped`,
//! `PoseWithCovarianceStamped`, `Odometry`, `/tf`), each with its RIHS01 type hash from the
//! one interface table. `import` reads a bag's poses through the same [`decode_pose`].

use super::cdr::CDR_LE;
use super::decode::{self, Pose};
use super::definition::rihs01;
use super::interfaces::{self, MsgDef};
use super::msgs;
use crate::config::field::PoseSource;
use formlog_schemas::Pose2D;

/// Every standard type a live transport may publish or subscribe to.
static LIVE_TYPES: [&MsgDef; 7] = [
    &interfaces::MEASUREMENT_REQUEST,
    &interfaces::TWIST,
    &interfaces::TWIST_STAMPED,
    &interfaces::POSE_STAMPED,
    &interfaces::POSE_WITH_COVARIANCE_STAMPED,
    &interfaces::ODOMETRY,
    &interfaces::TF_MESSAGE,
];

/// The RIHS01 hash of a type a live transport uses, by its ROS 2 name
/// (`geometry_msgs/msg/Twist`); `None` for any other type.
pub fn type_hash(ros_type: &str) -> Option<String> {
    LIVE_TYPES.iter().find(|t| t.full_name() == ros_type).map(|t| rihs01(t))
}

/// Every type a live transport uses, with its RIHS01 hash: for tests and documentation.
pub fn live_types() -> Vec<(String, String)> {
    LIVE_TYPES.iter().map(|t| (t.full_name(), rihs01(t))).collect()
}

/// A Unix time in ns as a ROS 2 stamp (saturating at 2038: a live run is now).
fn stamp(unix_ns: u64) -> msgs::Time {
    let sec = i32::try_from(unix_ns / 1_000_000_000).unwrap_or(i32::MAX);
    msgs::Time { sec, nanosec: (unix_ns % 1_000_000_000) as u32 }
}

fn cdr<T: serde::Serialize>(value: &T) -> Vec<u8> {
    let mut out = CDR_LE.to_vec();
    // Writing plain structs of numbers and strings into a Vec cannot fail.
    cdr_encoding::to_writer::<T, byteorder::LittleEndian, _>(&mut out, value).expect("CDR of a plain struct");
    out
}

/// A velocity command's payload: a `Twist` (v along x, ω about z), or with `stamped` a
/// `TwistStamped` stamped `stamp_unix_ns` in `frame`.
pub fn encode_twist(v: f64, omega: f64, stamped: Option<(u64, &str)>) -> Vec<u8> {
    let twist = msgs::Twist {
        linear: msgs::Xyz { x: v, y: 0.0, z: 0.0 },
        angular: msgs::Xyz { x: 0.0, y: 0.0, z: omega },
    };
    match stamped {
        None => cdr(&twist),
        Some((unix_ns, frame)) => cdr(&msgs::TwistStamped {
            header: msgs::Header { stamp: stamp(unix_ns), frame_id: frame },
            twist,
        }),
    }
}

/// A planar pose's payload: a `PoseStamped` stamped with its acquisition time, in `frame`.
pub fn encode_pose_stamped(unix_ns: u64, pose: Pose2D, frame: &str) -> Vec<u8> {
    let half = pose.theta / 2.0;
    let orientation = msgs::Quaternion { x: 0.0, y: 0.0, z: libm::sin(half), w: libm::cos(half) };
    let pose = msgs::Pose { position: msgs::Xyz { x: pose.x, y: pose.y, z: 0.0 }, orientation };
    cdr(&msgs::PoseStamped { header: msgs::Header { stamp: stamp(unix_ns), frame_id: frame }, pose })
}

/// A planar pose's payload as `/tf` carries it: one transform `parent` → `child`.
pub fn encode_tf(unix_ns: u64, pose: Pose2D, parent: &str, child: &str) -> Vec<u8> {
    let half = pose.theta / 2.0;
    let transforms = [msgs::TransformStamped {
        header: msgs::Header { stamp: stamp(unix_ns), frame_id: parent },
        child_frame_id: child,
        transform: msgs::Transform {
            translation: msgs::Xyz { x: pose.x, y: pose.y, z: 0.0 },
            rotation: msgs::Quaternion { x: 0.0, y: 0.0, z: libm::sin(half), w: libm::cos(half) },
        },
    }];
    cdr(&msgs::TfMessage { transforms: &transforms })
}

/// A `formlog_msgs/MeasurementRequest` read back with its header stamp (ns since the
/// Unix epoch): the stamp is the request's `acquire_at_ns` on the publisher's Unix clock,
/// which places its run's origin.
pub fn decode_request(payload: &[u8]) -> Option<(u64, formlog_schemas::MeasurementRequest)> {
    let (stamp, r) = super::cdr::read_formlog::<formlog_schemas::MeasurementRequest>(payload).ok()?;
    Some((stamp.unix_ns()?, r))
}

/// A velocity command read back: (v, ω, the stamp of a `TwistStamped`, ns since the Unix
/// epoch); `None` when the payload is not that type.
pub fn decode_twist(payload: &[u8], stamped: bool) -> Option<(f64, f64, Option<u64>)> {
    if stamped {
        let m = decode::cdr::<decode::TwistStamped>(payload)?;
        Some((m.twist.linear.x, m.twist.angular.z, m.header.stamp.unix_ns()))
    } else {
        let t = decode::cdr::<decode::Twist>(payload)?;
        Some((t.linear.x, t.angular.z, None))
    }
}

/// Why a pose payload gave no pose.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum PoseProblem {
    /// It does not decode as the type its topic was said to carry.
    Undecodable,
    /// A `/tf` message without the robot's frame (not an error: other frames share `/tf`).
    NoFrame,
    /// Its stamp is before the Unix epoch.
    Stamp,
    /// A coordinate or heading that is not finite.
    NotFinite,
}

/// The pose in `payload` of a `source` topic: (its stamp, ns since the Unix epoch; x, y,
/// heading). For `/tf`, the transform whose child is `child_frame`.
pub fn decode_pose(
    source: PoseSource,
    child_frame: &str,
    payload: &[u8],
) -> Result<(u64, [f64; 3]), PoseProblem> {
    let undecodable = PoseProblem::Undecodable;
    let (time, pose): (decode::Time, Pose) = match source {
        PoseSource::PoseStamped => {
            let m = decode::cdr::<decode::PoseStamped>(payload).ok_or(undecodable)?;
            (m.header.stamp, m.pose)
        }
        PoseSource::PoseWithCovarianceStamped => {
            let m = decode::cdr::<decode::PoseWithCovarianceStamped>(payload).ok_or(undecodable)?;
            (m.header.stamp, m.pose.pose)
        }
        PoseSource::Odometry => {
            let m = decode::cdr::<decode::Odometry>(payload).ok_or(undecodable)?;
            (m.header.stamp, m.pose.pose)
        }
        PoseSource::Tf => {
            let m = decode::cdr::<decode::TfMessage>(payload).ok_or(undecodable)?;
            let t = m
                .transforms
                .into_iter()
                .find(|t| t.child_frame_id == child_frame)
                .ok_or(PoseProblem::NoFrame)?;
            (t.header.stamp, Pose { position: t.transform.translation, orientation: t.transform.rotation })
        }
    };
    let planar = pose.planar();
    if planar.iter().any(|v| !v.is_finite()) {
        return Err(PoseProblem::NotFinite);
    }
    Ok((time.unix_ns().ok_or(PoseProblem::Stamp)?, planar))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_pose_written_reads_back_with_its_stamp_and_heading() {
        let p = Pose2D { x: 1.5, y: -0.25, theta: 2.0 };
        let bytes = encode_pose_stamped(1_700_000_000_250_000_000, p, "arena");
        let (t, [x, y, theta]) = decode_pose(PoseSource::PoseStamped, "", &bytes).unwrap();
        assert_eq!(t, 1_700_000_000_250_000_000);
        assert_eq!((x, y), (1.5, -0.25));
        assert!((theta - 2.0).abs() < 1e-12, "{theta}");
        // The same bytes are not an Odometry (too short) nor a TFMessage with the frame.
        assert_eq!(decode_pose(PoseSource::Odometry, "", &bytes), Err(PoseProblem::Undecodable));
    }

    #[test]
    fn a_twist_is_48_bytes_of_body_and_reads_back() {
        let bytes = encode_twist(0.2, -0.1, None);
        assert_eq!(bytes.len(), 4 + 48, "six float64 after the encapsulation header");
        assert_eq!(&bytes[..4], &[0, 1, 0, 0]);
        assert_eq!(decode_twist(&bytes, false), Some((0.2, -0.1, None)));
        let stamped = encode_twist(0.2, -0.1, Some((3_000_000_001, "base_link")));
        assert_eq!(decode_twist(&stamped, true), Some((0.2, -0.1, Some(3_000_000_001))));
    }

    #[test]
    fn every_live_type_has_a_hash_and_others_have_none() {
        for t in ["geometry_msgs/msg/Twist", "nav_msgs/msg/Odometry", "tf2_msgs/msg/TFMessage"] {
            let h = type_hash(t).unwrap();
            assert!(h.starts_with("RIHS01_") && h.len() == 7 + 64, "{h}");
        }
        assert_eq!(type_hash("std_msgs/msg/String"), None);
    }
}
