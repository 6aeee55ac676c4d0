//! `[field.ros2]`: the ROS 2 graph a live capture joins over zenoh (docs/ROS2.md "Live"):
//! the router, the domain, the Centre's node, and per robot the topic its commands go to
//! and the topic (or `/tf` frame) its pose comes from.

use super::{bad, Invalid};
use serde::{Deserialize, Serialize};

/// The most zenoh endpoints a scenario lists.
const MAX_ENDPOINTS: usize = 16;
/// ROS 2's largest domain id (rmw's limit for DDS; rmw_zenoh keeps it).
pub const MAX_DOMAIN_ID: u32 = 232;
/// The longest topic, frame or node name, bytes.
const MAX_NAME: usize = 256;
/// The largest history depth.
const MAX_DEPTH: u32 = 1000;

/// The message type a robot's velocity topic carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum CommandType {
    /// `geometry_msgs/msg/Twist`.
    #[default]
    Twist,
    /// `geometry_msgs/msg/TwistStamped`, stamped with the instant the command applies.
    TwistStamped,
}

/// The message type a robot's pose topic carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PoseSource {
    /// `geometry_msgs/msg/PoseStamped`.
    PoseStamped,
    /// `geometry_msgs/msg/PoseWithCovarianceStamped`.
    PoseWithCovarianceStamped,
    /// `nav_msgs/msg/Odometry` (its pose; its twist is not used).
    Odometry,
    /// `tf2_msgs/msg/TFMessage` on `/tf`: the transform whose child is `child_frame`.
    Tf,
}

impl PoseSource {
    /// The ROS 2 type name.
    pub fn ros_type(self) -> &'static str {
        match self {
            PoseSource::PoseStamped => "geometry_msgs/msg/PoseStamped",
            PoseSource::PoseWithCovarianceStamped => "geometry_msgs/msg/PoseWithCovarianceStamped",
            PoseSource::Odometry => "nav_msgs/msg/Odometry",
            PoseSource::Tf => "tf2_msgs/msg/TFMessage",
        }
    }
}

impl CommandType {
    /// The ROS 2 type name.
    pub fn ros_type(self) -> &'static str {
        match self {
            CommandType::Twist => "geometry_msgs/msg/Twist",
            CommandType::TwistStamped => "geometry_msgs/msg/TwistStamped",
        }
    }
}

/// One `[[field.ros2.robots]]`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Ros2Robot {
    /// The robot's 1-based id, as in `[[robots]]` order.
    pub id: u32,
    /// Where its velocity commands are published (`/robot1/cmd_vel`).
    pub cmd_topic: String,
    /// Twist (default) or TwistStamped.
    #[serde(default)]
    pub cmd_type: CommandType,
    /// Where its pose comes from (`/robot1/pose`, or `/tf`).
    pub pose_topic: String,
    /// What that topic carries.
    pub pose_type: PoseSource,
    /// With `pose_type = "tf"`: the robot's frame (the transform's child).
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub child_frame: String,
    /// The camera id its measurements are recorded under (the `[[cameras]]` that sees
    /// it; default 1).
    #[serde(default = "first_camera")]
    pub camera: u32,
}

fn first_camera() -> u32 {
    1
}

/// `[field.ros2]`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Ros2Field {
    /// The zenoh router(s) to connect to, as zenoh endpoints (`tcp/127.0.0.1:7447`, the
    /// rmw_zenohd default on this machine). Multicast scouting is off: only these.
    #[serde(default = "default_router")]
    pub router: Vec<String>,
    /// ROS_DOMAIN_ID.
    #[serde(default)]
    pub domain_id: u32,
    /// The Centre's node name.
    #[serde(default = "default_node")]
    pub node: String,
    /// The Centre's node namespace.
    #[serde(default = "default_namespace")]
    pub namespace: String,
    /// A zenoh configuration file (JSON5) for TLS or access control, read instead of the
    /// built-in client configuration; `router` is still applied. "" for none.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub zenoh_config: String,
    /// History depth of every publisher and subscription (QoS, keep last).
    #[serde(default = "default_depth")]
    pub depth: u32,
    /// Every robot, by id.
    pub robots: Vec<Ros2Robot>,
}

fn default_router() -> Vec<String> {
    vec!["tcp/127.0.0.1:7447".to_string()]
}

fn default_node() -> String {
    "formlog_centre".to_string()
}

fn default_namespace() -> String {
    "/".to_string()
}

fn default_depth() -> u32 {
    10
}

/// A ROS 2 name: `/`-separated tokens of letters, digits and underscores, not starting
/// with a digit (rcl's rule for fully qualified names), so that it makes a valid zenoh key.
fn valid_topic(name: &str) -> bool {
    let Some(rest) = name.strip_prefix('/') else { return false };
    !rest.is_empty()
        && name.len() <= MAX_NAME
        && rest.split('/').all(|token| {
            !token.is_empty()
                && !token.starts_with(|c: char| c.is_ascii_digit())
                && token.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
        })
}

fn valid_node_name(name: &str) -> bool {
    !name.is_empty()
        && name.len() <= MAX_NAME
        && !name.starts_with(|c: char| c.is_ascii_digit())
        && name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
}

impl Ros2Field {
    /// Every robot 1..=`robots` listed once with valid topics, cameras of the scenario,
    /// a frame for every `/tf` source, a valid node, domain, depth and router list.
    pub fn check(&self, cameras: usize, robots: usize) -> Result<(), Invalid> {
        if self.router.is_empty() || self.router.len() > MAX_ENDPOINTS {
            return Err(bad("field.ros2.router", format!("must list 1–{MAX_ENDPOINTS} zenoh endpoints")));
        }
        if let Some(e) = self.router.iter().find(|e| !e.starts_with("tcp/") && !e.starts_with("tls/")) {
            return Err(bad(
                "field.ros2.router",
                format!("{e:?}: an endpoint must be tcp/HOST:PORT or tls/HOST:PORT (the transports formlog builds)"),
            ));
        }
        if self.domain_id > MAX_DOMAIN_ID {
            return Err(bad(
                "field.ros2.domain_id",
                format!("must be 0–{MAX_DOMAIN_ID}, got {}", self.domain_id),
            ));
        }
        if !valid_node_name(&self.node) {
            return Err(bad("field.ros2.node", format!("{:?} is not a ROS 2 node name", self.node)));
        }
        if self.namespace != "/" && !valid_topic(&self.namespace) {
            return Err(bad(
                "field.ros2.namespace",
                format!("{:?} is not a ROS 2 namespace", self.namespace),
            ));
        }
        if self.depth == 0 || self.depth > MAX_DEPTH {
            return Err(bad("field.ros2.depth", format!("must be 1–{MAX_DEPTH}, got {}", self.depth)));
        }
        let mut ids: Vec<u32> = self.robots.iter().map(|r| r.id).collect();
        ids.sort_unstable();
        if ids != (1..=robots as u32).collect::<Vec<_>>() {
            return Err(bad(
                "field.ros2.robots",
                format!("must list every robot 1–{robots} once, got ids {ids:?}"),
            ));
        }
        for r in &self.robots {
            r.check(cameras)?;
        }
        let mut topics: Vec<&str> = self.robots.iter().map(|r| r.cmd_topic.as_str()).collect();
        topics.sort_unstable();
        if let Some(w) = topics.windows(2).find(|w| w[0] == w[1]) {
            return Err(bad("field.ros2.robots", format!("two robots take commands on {}", w[0])));
        }
        Ok(())
    }
}

impl Ros2Robot {
    fn check(&self, cameras: usize) -> Result<(), Invalid> {
        let key = |k: &str| format!("field.ros2.robots ({}).{k}", self.id);
        for (k, topic) in [("cmd_topic", &self.cmd_topic), ("pose_topic", &self.pose_topic)] {
            if !valid_topic(topic) {
                return Err(bad(
                    &key(k),
                    format!("{topic:?} is not a fully qualified ROS 2 topic (/name/…)"),
                ));
            }
        }
        match (self.pose_type, self.child_frame.is_empty()) {
            (PoseSource::Tf, true) => {
                return Err(bad(&key("child_frame"), "a /tf pose source needs the robot's frame"))
            }
            (PoseSource::Tf, false) if self.child_frame.len() > MAX_NAME => {
                return Err(bad(&key("child_frame"), format!("must be at most {MAX_NAME} bytes")))
            }
            (PoseSource::Tf, false) => {}
            (_, false) => return Err(bad(&key("child_frame"), "is only for pose_type = \"tf\"")),
            (_, true) => {}
        }
        if self.camera == 0 || self.camera as usize > cameras {
            return Err(bad(&key("camera"), format!("must be a camera id 1–{cameras}, got {}", self.camera)));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn robot(id: u32) -> Ros2Robot {
        Ros2Robot {
            id,
            cmd_topic: format!("/robot{id}/cmd_vel"),
            cmd_type: CommandType::Twist,
            pose_topic: format!("/robot{id}/pose"),
            pose_type: PoseSource::PoseStamped,
            child_frame: String::new(),
            camera: 1,
        }
    }

    fn field() -> Ros2Field {
        Ros2Field {
            router: default_router(),
            domain_id: 0,
            node: default_node(),
            namespace: "/".into(),
            zenoh_config: String::new(),
            depth: 10,
            robots: vec![robot(1), robot(2)],
        }
    }

    #[test]
    fn a_complete_graph_passes_and_each_fault_names_its_key() {
        assert_eq!(field().check(1, 2), Ok(()));
        let cases: Vec<(Ros2Field, &str)> = vec![
            (Ros2Field { robots: vec![robot(1)], ..field() }, "field.ros2.robots"),
            (Ros2Field { domain_id: 233, ..field() }, "field.ros2.domain_id"),
            (Ros2Field { node: "1centre".into(), ..field() }, "field.ros2.node"),
            (Ros2Field { router: vec!["udp/224.0.0.224:7446".into()], ..field() }, "field.ros2.router"),
            (Ros2Field { depth: 0, ..field() }, "field.ros2.depth"),
        ];
        for (f, key) in cases {
            let e = f.check(1, 2).unwrap_err();
            assert!(e.to_string().starts_with(key), "{e}");
        }
        let mut f = field();
        f.robots[1].cmd_topic = "/robot1/cmd_vel".into();
        assert!(f.check(1, 2).unwrap_err().to_string().contains("two robots"));
        f = field();
        f.robots[0].pose_type = PoseSource::Tf;
        assert!(f.check(1, 2).unwrap_err().to_string().contains("child_frame"));
        f.robots[0].child_frame = "robot1".into();
        assert_eq!(f.check(1, 2), Ok(()));
        f.robots[0].camera = 2;
        assert!(f.check(1, 2).unwrap_err().to_string().contains("camera"));
    }

    #[test]
    fn topics_follow_the_ros_2_name_rules() {
        for good in ["/tf", "/robot1/cmd_vel", "/a_b/c9"] {
            assert!(valid_topic(good), "{good}");
        }
        for bad in ["", "/", "robot1/cmd_vel", "/robot1//pose", "/1robot", "/a b", "/a/*", "/a/**"] {
            assert!(!valid_topic(bad), "{bad}");
        }
    }
}
