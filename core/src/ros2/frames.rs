//! Frames for `formlog import`: the TF tree that `/tf` and `/tf_static` build over a bag,
//! and a robot's pose expressed in the arena frame through it.
//!
//! Each frame has one parent and one transform to it, replaced as a newer transform for
//! that frame arrives (in receive order); `/tf_static`'s hold for the whole bag. A pose in
//! frame F is composed up F's chain of parents: to the arena frame when the map names one,
//! else to the chain's root. Between two transforms of a moving parent the latest one
//! holds (no interpolation): a lag of at most one of its periods, none for a parent that
//! `/tf_static` places (a camera, a map).

use super::decode::{Pose, TransformStamped};
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};
use std::collections::BTreeMap;

/// The longest chain of parents composed: a cycle, or a tree deeper than any lab's, stops
/// there.
pub const MAX_CHAIN: usize = 64;

/// Beyond this height above the arena frame's plane a pose is not planar, m (a tag on a
/// robot is within it; a camera's height is not).
pub const MAX_PLANAR_Z_M: f64 = 1.0;

/// Beyond this roll or pitch a pose is not planar, rad (20°: a robot on the floor tilts by
/// a few degrees; a camera looking down, by about π).
pub const MAX_PLANAR_TILT_RAD: f64 = 0.35;

/// The TF tree as it stands at one instant of the bag.
#[derive(Debug, Default)]
pub(crate) struct TfTree {
    /// Per frame: its parent and the frame's pose in it.
    parents: BTreeMap<String, (String, Isometry3<f64>)>,
}

/// A frame that cannot be expressed in the arena frame (yet).
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) enum Unresolved {
    /// The chain from the frame ends at `root`, which is not the arena frame.
    EndsAt {
        /// The frames walked, from the pose's own frame up.
        chain: Vec<String>,
    },
    /// The chain is longer than [`MAX_CHAIN`] (a cycle).
    TooLong,
}

impl TfTree {
    /// Takes one transform: its child's parent and pose in it, from now on.
    pub(crate) fn set(&mut self, t: &TransformStamped) {
        let tr = &t.transform;
        let pose = Pose { position: tr.translation, orientation: tr.rotation };
        self.parents.insert(t.child_frame_id.clone(), (t.header.frame_id.clone(), isometry(&pose)));
    }

    /// The pose `local` of frame `frame` expressed in `arena` (`None`: in the root of
    /// `frame`'s chain).
    pub(crate) fn express(
        &self,
        frame: &str,
        local: Isometry3<f64>,
        arena: Option<&str>,
    ) -> Result<Isometry3<f64>, Unresolved> {
        let mut pose = local;
        let mut at = frame;
        let mut chain = vec![frame.to_string()];
        for _ in 0..MAX_CHAIN {
            if arena == Some(at) {
                return Ok(pose);
            }
            match self.parents.get(at) {
                Some((parent, to_parent)) => {
                    pose = to_parent * pose;
                    at = parent;
                    chain.push(parent.clone());
                }
                None if arena.is_none() => return Ok(pose),
                None => return Err(Unresolved::EndsAt { chain }),
            }
        }
        Err(Unresolved::TooLong)
    }

    /// Every frame with its parent, for an error: `base_link (in odom), odom (in map)`.
    pub(crate) fn describe(&self) -> String {
        if self.parents.is_empty() {
            return "none".into();
        }
        let frames: Vec<String> = self.parents.iter().map(|(c, (p, _))| format!("{c} (in {p})")).collect();
        frames.join(", ")
    }
}

/// A mapped pose as the bag holds it: in its message's frame, not yet in the arena's.
pub(crate) struct PoseSample {
    pub(crate) receive_ns: u64,
    pub(crate) robot: usize,
    pub(crate) topic: String,
    /// Its header's stamp, ns since the Unix epoch, when after the epoch.
    pub(crate) stamp_ns: Option<u64>,
    /// Its header's frame.
    pub(crate) frame: String,
    pub(crate) local: Isometry3<f64>,
    /// An `Odometry` (whose frame drifts unless something places it).
    pub(crate) odometry: bool,
}

/// One `TFMessage` of the bag.
pub(crate) struct TfEvent {
    pub(crate) receive_ns: u64,
    pub(crate) topic: String,
    /// From `/tf_static`: holds for the whole bag.
    pub(crate) is_static: bool,
    pub(crate) transforms: Vec<TransformStamped>,
}

/// Where a robot's pose comes from, as the map says.
pub(crate) struct RobotFrames<'a> {
    /// Its TF child frame, for a `/tf` pose source.
    pub(crate) frame: Option<&'a str>,
    /// Its pose topics.
    pub(crate) pose_topics: &'a [String],
}

/// A pose in the arena frame, planar: what the import records.
pub(crate) struct ArenaPose {
    pub(crate) receive_ns: u64,
    pub(crate) robot: usize,
    pub(crate) topic: String,
    pub(crate) stamp_ns: Option<u64>,
    /// x, y, heading.
    pub(crate) pose: [f64; 3],
}

/// A robot's poses cannot be placed in the arena frame. Each displays as one line.
#[derive(Debug, thiserror::Error)]
pub enum FramesError {
    /// The map's child frame is in no transform of the bag.
    #[error(
        "robot {robot}: frame {frame:?} is the child of no transform in /tf or /tf_static; the bag's frames are {frames}: set frame to one of them"
    )]
    NoFrame {
        /// The robot (1-based).
        robot: usize,
        /// The frame the map names.
        frame: String,
        /// The frames seen, each with its parent.
        frames: String,
    },
    /// No pose of the robot reaches the arena frame.
    #[error(
        "robot {robot}: no pose reaches the arena frame {arena:?}: its chain {} ends there; publish the missing transform or set arena_frame to {:?}",
        chain.join(" → "),
        chain.last().map_or("", String::as_str)
    )]
    Unconnected {
        /// The robot (1-based).
        robot: usize,
        /// The chain walked, from the pose's frame up.
        chain: Vec<String>,
        /// The arena frame.
        arena: String,
    },
    /// The chain of parents is longer than [`MAX_CHAIN`].
    #[error("robot {robot}: its chain of frames is longer than {MAX_CHAIN} (a cycle in /tf?)")]
    TooLong {
        /// The robot (1-based).
        robot: usize,
    },
}

/// What each robot's composition found, for the errors and warnings.
#[derive(Default)]
struct RobotTally {
    placed: u64,
    unplaced: u64,
    last_unresolved: Option<Unresolved>,
    seen_frame: bool,
    not_planar: u64,
    max_z: f64,
    max_tilt: f64,
    unplaced_odometry_frame: Option<String>,
}

/// Every pose of `samples` and of the robots' `/tf` frames in `events`, placed in `arena`
/// (`None`: each chain's root) through the tree the events build in receive order; and
/// the warnings (poses not planar, poses left out, odometry nothing places).
pub(crate) fn arena_poses(
    robots: &[RobotFrames],
    arena: Option<&str>,
    samples: Vec<PoseSample>,
    events: &[TfEvent],
) -> Result<(Vec<ArenaPose>, Vec<String>), FramesError> {
    let mut tree = TfTree::default();
    for e in events.iter().filter(|e| e.is_static) {
        e.transforms.iter().for_each(|t| tree.set(t));
    }
    // Transforms before poses at one instant: a pose is placed with what arrived with it.
    let mut order: Vec<(u64, u8, usize)> = events
        .iter()
        .enumerate()
        .filter(|(_, e)| !e.is_static)
        .map(|(i, e)| (e.receive_ns, 0, i))
        .chain(samples.iter().enumerate().map(|(i, s)| (s.receive_ns, 1, i)))
        .collect();
    order.sort_unstable();
    let mut tally: Vec<RobotTally> = robots.iter().map(|_| RobotTally::default()).collect();
    let mut placed = Vec::new();
    let mut place = |tree: &TfTree, s: PoseSample, tally: &mut [RobotTally]| {
        let t = &mut tally[s.robot];
        match tree.express(&s.frame, s.local, arena) {
            Ok(p) => {
                let (pose, z, tilt) = planar(&p);
                if z.abs() > MAX_PLANAR_Z_M || tilt > MAX_PLANAR_TILT_RAD {
                    t.not_planar += 1;
                }
                (t.max_z, t.max_tilt) = (t.max_z.max(z.abs()), t.max_tilt.max(tilt));
                if s.odometry && arena.is_none() && !tree.parents.contains_key(&s.frame) {
                    t.unplaced_odometry_frame = Some(s.frame.clone());
                }
                t.placed += 1;
                placed.push(ArenaPose {
                    receive_ns: s.receive_ns,
                    robot: s.robot,
                    topic: s.topic,
                    stamp_ns: s.stamp_ns,
                    pose,
                });
            }
            Err(u) => {
                t.unplaced += 1;
                t.last_unresolved = Some(u);
            }
        }
    };
    let mut samples: Vec<Option<PoseSample>> = samples.into_iter().map(Some).collect();
    for (_, kind, i) in order {
        if kind == 1 {
            let s = samples[i].take().expect("each sample once");
            place(&tree, s, &mut tally);
            continue;
        }
        let e = &events[i];
        for t in &e.transforms {
            tree.set(t);
            for (r, robot) in robots.iter().enumerate() {
                if robot.frame == Some(t.child_frame_id.as_str()) && robot.pose_topics.contains(&e.topic) {
                    tally[r].seen_frame = true;
                    // The robot's frame itself, just set: its chain names it first.
                    let s = PoseSample {
                        receive_ns: e.receive_ns,
                        robot: r,
                        topic: e.topic.clone(),
                        stamp_ns: t.header.stamp.unix_ns(),
                        frame: t.child_frame_id.clone(),
                        local: Isometry3::identity(),
                        odometry: false,
                    };
                    place(&tree, s, &mut tally);
                }
            }
        }
    }
    let warnings = verdicts(robots, arena, &tree, &tally)?;
    Ok((placed, warnings))
}

/// The errors (a frame never seen, no pose placed) and warnings of each robot's tally.
fn verdicts(
    robots: &[RobotFrames],
    arena: Option<&str>,
    tree: &TfTree,
    tally: &[RobotTally],
) -> Result<Vec<String>, FramesError> {
    let mut warnings = Vec::new();
    for (i, (robot, t)) in robots.iter().zip(tally).enumerate() {
        let n = i + 1;
        if let (Some(frame), false) = (robot.frame, t.seen_frame) {
            return Err(FramesError::NoFrame { robot: n, frame: frame.into(), frames: tree.describe() });
        }
        if t.placed == 0 {
            match &t.last_unresolved {
                Some(Unresolved::EndsAt { chain }) => {
                    let arena = arena.unwrap_or_default().to_string();
                    return Err(FramesError::Unconnected { robot: n, chain: chain.clone(), arena });
                }
                Some(Unresolved::TooLong) => return Err(FramesError::TooLong { robot: n }),
                None => {}
            }
        }
        if t.unplaced > 0 {
            warnings.push(format!(
                "robot {n}: {} of {} poses left out: their frame did not reach the arena frame yet (the transform placing it came later)",
                t.unplaced,
                t.unplaced + t.placed
            ));
        }
        if t.not_planar > 0 {
            warnings.push(format!(
                "robot {n}: {} of {} poses are not planar in the arena frame (height up to {:.2} m, roll or pitch up to {:.2} rad; planar is within {MAX_PLANAR_Z_M} m and {MAX_PLANAR_TILT_RAD} rad): is a camera's frame taken for the arena's? Set arena_frame, with the camera placed by /tf_static",
                t.not_planar, t.placed, t.max_z, t.max_tilt
            ));
        }
        if let Some(frame) = &t.unplaced_odometry_frame {
            warnings.push(format!(
                "robot {n}: its Odometry is in frame {frame:?}, which no transform places: odometry drifts; with a localization's map → {frame} in /tf, set arena_frame = \"map\""
            ));
        }
    }
    Ok(warnings)
}

/// A ROS pose as an isometry (its quaternion normalized: a recorder may round it).
pub(crate) fn isometry(p: &Pose) -> Isometry3<f64> {
    let q = &p.orientation;
    let rotation = UnitQuaternion::from_quaternion(Quaternion::new(q.w, q.x, q.y, q.z));
    Isometry3::from_parts(Translation3::new(p.position.x, p.position.y, p.position.z), rotation)
}

/// The planar pose of `iso` (x, y, the heading), and how far it is from planar: its height
/// and the larger of its roll and pitch.
pub(crate) fn planar(iso: &Isometry3<f64>) -> ([f64; 3], f64, f64) {
    let t = iso.translation.vector;
    let q = iso.rotation.quaternion();
    let (w, x, y, z) = (q.w, q.i, q.j, q.k);
    let yaw = libm::atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z));
    let roll = libm::atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y));
    let pitch = libm::asin((2.0 * (w * y - z * x)).clamp(-1.0, 1.0));
    ([t.x, t.y, yaw], t.z, roll.abs().max(pitch.abs()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ros2::decode::{Header, Quaternion as Q, Time, Transform, Xyz};

    fn tf(parent: &str, child: &str, xyz: [f64; 3], q: [f64; 4]) -> TransformStamped {
        TransformStamped {
            header: Header { stamp: Time { sec: 0, nanosec: 0 }, frame_id: parent.into() },
            child_frame_id: child.into(),
            transform: Transform {
                translation: Xyz { x: xyz[0], y: xyz[1], z: xyz[2] },
                rotation: Q { x: q[0], y: q[1], z: q[2], w: q[3] },
            },
        }
    }

    const ID: [f64; 4] = [0.0, 0.0, 0.0, 1.0];

    #[test]
    fn a_camera_looking_down_places_a_tag_it_sees_in_the_arena() {
        // The camera 2.5 m above (1, 2), looking straight down: rolled by π about x, so its
        // y axis points along the arena's −y and its z axis down. A tag 2.5 m in front of
        // it at camera (0.3, 0.4) is on the floor at (1.3, 2 − 0.4); the tag's frame,
        // rolled by π too in the camera frame, is upright in the arena.
        let mut tree = TfTree::default();
        tree.set(&tf("arena", "camera", [1.0, 2.0, 2.5], [1.0, 0.0, 0.0, 0.0]));
        let tag = tf("camera", "tag", [0.3, 0.4, 2.5], [1.0, 0.0, 0.0, 0.0]);
        let local =
            isometry(&Pose { position: tag.transform.translation, orientation: tag.transform.rotation });
        let p = tree.express("camera", local, Some("arena")).unwrap();
        let (xy_yaw, z, tilt) = planar(&p);
        assert!((xy_yaw[0] - 1.3).abs() < 1e-12 && (xy_yaw[1] - 1.6).abs() < 1e-12, "{xy_yaw:?}");
        assert!(z.abs() < 1e-12 && tilt < 1e-12 && xy_yaw[2].abs() < 1e-12, "{z} {tilt} {xy_yaw:?}");
        // Taken as an arena pose, as the camera frame is, it is 2.5 m up and upside down.
        let (_, z, tilt) = planar(&local);
        assert!(z > MAX_PLANAR_Z_M && tilt > MAX_PLANAR_TILT_RAD);
    }

    #[test]
    fn map_odom_base_link_composes_in_order() {
        // odom is 1 m along the map's x and turned a quarter; base_link 2 m along odom's x
        // is then 2 m along the map's y from there: (1, 2), heading π/2.
        let s = std::f64::consts::FRAC_1_SQRT_2;
        let mut tree = TfTree::default();
        tree.set(&tf("map", "odom", [1.0, 0.0, 0.0], [0.0, 0.0, s, s]));
        tree.set(&tf("odom", "base_link", [2.0, 0.0, 0.0], ID));
        let local = Isometry3::identity();
        let p = tree.express("base_link", local, Some("map")).unwrap();
        let (xy_yaw, _, _) = planar(&p);
        assert!((xy_yaw[0] - 1.0).abs() < 1e-12 && (xy_yaw[1] - 2.0).abs() < 1e-12, "{xy_yaw:?}");
        assert!((xy_yaw[2] - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        // Without an arena frame: the root, map, the same.
        assert_eq!(tree.express("base_link", local, None).unwrap(), p);
    }

    #[test]
    fn a_chain_that_misses_the_arena_or_loops_is_unresolved() {
        let mut tree = TfTree::default();
        tree.set(&tf("world", "camera", [0.0; 3], ID));
        let e = tree.express("camera", Isometry3::identity(), Some("map")).unwrap_err();
        assert_eq!(e, Unresolved::EndsAt { chain: vec!["camera".into(), "world".into()] });
        tree.set(&tf("camera", "world", [0.0; 3], ID));
        assert_eq!(tree.express("camera", Isometry3::identity(), Some("map")), Err(Unresolved::TooLong));
        assert_eq!(tree.describe(), "camera (in world), world (in camera)");
    }
}
