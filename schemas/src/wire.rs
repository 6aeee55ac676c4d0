//! Wire protocol v1 between the Centre and the field devices (docs/PROTOCOL.md): UDP
//! datagrams of at most [`MAX_DATAGRAM_BYTES`], each one JSON [`Envelope`] (optionally
//! followed by a newline and an HMAC-SHA256 tag in hex).
//!
//! Times on the wire are on the clock of the device a message comes from or goes to (the
//! Centre converts both ways); with `clock = "synchronized"` every clock is Unix-epoch ns.

use crate::{Pose2D, RobotId};
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// The protocol version every envelope carries; other versions are rejected.
pub const WIRE_VERSION: u32 = 1;

/// The largest datagram accepted or sent: an Ethernet MTU of 1500 less IP and UDP headers,
/// so no datagram is ever fragmented.
pub const MAX_DATAGRAM_BYTES: usize = 1472;

/// The name the Centre sends under.
pub const CENTRE: &str = "centre";

/// One datagram.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Envelope {
    /// Protocol version: 1.
    pub v: u32,
    /// Who sends: "centre", "camera_{c}" or "robot_{n}" (as the scenario's `[field]` lists).
    pub sender: String,
    /// The sender's session: chosen when it starts, the same in every datagram it sends;
    /// a device's session is fixed by its first accepted hello.
    pub session: u64,
    /// Per sender and session, strictly increasing: an old or repeated number is a replay.
    pub seq: u64,
    /// When the sender sent it, ns on the sender's clock.
    pub sent_at_ns: u64,
    /// What it carries.
    pub body: Body,
}

/// What a datagram carries; `kind` names it. Which sender may send which kind: hello and
/// goodbye anyone; measurement and pong cameras; ack and pong robots; request, command
/// and ping the Centre.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Body {
    /// A device announces itself (repeated until the Centre's hello answers); the Centre's
    /// answer carries its own session.
    Hello {},
    /// The sender stops: the Centre at the end of a capture, a device shutting down.
    Goodbye {},
    /// Camera → Centre: the pose of one robot, acquired for a request.
    Measurement {
        /// The robot measured (1-based).
        robot_id: RobotId,
        /// The request it answers.
        request_id: u64,
        /// When the image was acquired, ns (camera clock).
        acquired_at_ns: u64,
        /// The measured pose (metres, radians).
        pose: Pose2D,
    },
    /// Centre → camera: acquire these robots at `acquire_at_ns`.
    Request {
        /// Unique per capture.
        request_id: u64,
        /// Robots to measure (1-based).
        robot_ids: Vec<RobotId>,
        /// When to acquire, ns (camera clock).
        acquire_at_ns: u64,
        /// The update the measurement is for, ns (camera clock).
        for_update_at_ns: u64,
    },
    /// Centre → robot: a velocity command.
    Command {
        /// Linear velocity, m/s.
        v: f64,
        /// Angular velocity, rad/s.
        omega: f64,
        /// When to apply it, ns (robot clock).
        apply_at_ns: u64,
        /// When the robot should have reached it (t_k), ns (robot clock).
        effective_at_ns: u64,
        /// True for the stop the Centre sends on every way out: apply at once, and ack.
        stop: bool,
    },
    /// Robot → Centre: a command was received, and applied unless the robot is halted.
    Ack {
        /// The `seq` of the command's envelope.
        command_seq: u64,
        /// When it was received, ns (robot clock).
        received_at_ns: u64,
        /// When it was applied (or will be), ns (robot clock); of a halted robot's ack,
        /// when it was received.
        applied_at_ns: u64,
        /// True when the robot, halted by a stop (the Centre's, or its watchdog's), does
        /// not apply this ordinary command: it stays still. Absent: false.
        #[serde(default)]
        halted: bool,
    },
    /// Centre → device: a clock probe.
    Ping {},
    /// Device → Centre: the answer to a ping.
    Pong {
        /// The `seq` of the ping's envelope.
        ping_seq: u64,
        /// When the ping was received, ns (device clock).
        received_at_ns: u64,
    },
}

impl Body {
    /// The kind's name as on the wire.
    pub fn kind(&self) -> &'static str {
        match self {
            Body::Hello {} => "hello",
            Body::Goodbye {} => "goodbye",
            Body::Measurement { .. } => "measurement",
            Body::Request { .. } => "request",
            Body::Command { .. } => "command",
            Body::Ack { .. } => "ack",
            Body::Ping {} => "ping",
            Body::Pong { .. } => "pong",
        }
    }
}

/// The JSON Schemas of the wire protocol, by name.
pub fn wire_schemas() -> Vec<(&'static str, schemars::schema::RootSchema)> {
    vec![("formlog.wire.Envelope", schemars::schema_for!(Envelope))]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_envelope_reads_as_the_protocol_document_shows_it() {
        let text = r#"{"v":1,"sender":"camera_2","session":7,"seq":3,"sent_at_ns":1000,
            "body":{"kind":"measurement","robot_id":1,"request_id":9,"acquired_at_ns":900,
                    "pose":{"x":0.5,"y":-1.0,"theta":0.25}}}"#;
        let e: Envelope = serde_json::from_str(text).unwrap();
        assert_eq!(e.sender, "camera_2");
        assert_eq!(e.body.kind(), "measurement");
        let back: Envelope = serde_json::from_slice(&serde_json::to_vec(&e).unwrap()).unwrap();
        assert_eq!(back, e);
        // Unknown fields and kinds are refused, not ignored.
        assert!(serde_json::from_str::<Envelope>(&text.replace("\"seq\"", "\"extra\":1,\"seq\"")).is_err());
        assert!(serde_json::from_str::<Envelope>(&text.replace("measurement", "teleport")).is_err());
    }
}
