//! What a field run's link did, recorded so delays, losses and the robots' application of
//! commands can be measured from the file: every command's fate (its robot's ack, or none),
//! every answered clock probe, and the datagram counts once a second. Simulations have no
//! link and none of these topics. Every instant is on the Centre's clock (ns from the
//! capture's origin) unless its name says otherwise.

use crate::RobotId;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

catalogue! {
/// `formlog.CommandAck` on `/robot_{n}/ack`: what became of one velocity command sent to a
/// robot. Logged when its ack arrived, or, when none came within
/// [`CommandAck::GIVE_UP_NS`] of the send (or by the end of the capture), when it was given
/// up: the acked fields are then null.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct CommandAck {
    /// The robot (1-based).
    pub robot_id: RobotId,
    /// The `seq` of the command's envelope: the key the robot's ack names.
    pub command_seq: u64,
    /// True for a stop the Centre sent on its way out.
    pub stop: bool,
    /// When the command left the Centre's socket.
    pub sent_at_ns: u64,
    /// When the Centre asked the robot to apply it.
    pub apply_at_ns: u64,
    /// When the robot received it (its stamp converted); null when unacknowledged.
    #[schemars(required, schema_with = "crate::nullable_ns")]
    pub received_at_ns: Option<u64>,
    /// When the robot applied it, or will (its stamp converted); null when unacknowledged,
    /// or when its ack says the robot, halted by a stop, did not apply it (then
    /// `acked_at_ns` is set).
    #[schemars(required, schema_with = "crate::nullable_ns")]
    pub applied_at_ns: Option<u64>,
    /// When the ack reached the Centre; null when unacknowledged.
    #[schemars(required, schema_with = "crate::nullable_ns")]
    pub acked_at_ns: Option<u64>,
}
}

impl CommandAck {
    /// How long a command waits for its ack before it is recorded as unacknowledged, ns:
    /// well past any round trip a capture runs on (the robots' watchdog is 0.5 s).
    pub const GIVE_UP_NS: u64 = 1_000_000_000;
}

catalogue! {
/// `formlog.ClockSample` on `/network/clock`: one answered ping, the four instants of an
/// NTP-style exchange. The Centre's two are on its clock; the device's two are raw stamps of
/// the device's clock, as it sent them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct ClockSample {
    /// The device's wire name ("camera_2", "robot_1").
    pub device: String,
    /// The `seq` of the ping's envelope.
    pub ping_seq: u64,
    /// T1: the ping left the Centre.
    pub sent_ns: u64,
    /// T2: the device received it, device clock.
    pub device_received_ns: u64,
    /// T3: the device sent the pong, device clock.
    pub device_sent_ns: u64,
    /// T4: the pong reached the Centre.
    pub received_ns: u64,
    /// (T4 − T1) − (T3 − T2): the time on the wire both ways.
    pub round_trip_ns: i64,
    /// ((T2 − T1) + (T3 − T4)) / 2: the device's clock minus the Centre's, assuming
    /// symmetric paths.
    pub offset_ns: i64,
}
}

catalogue! {
/// One device's datagrams since the capture began (cumulative).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
pub struct DeviceCounts {
    /// The device's wire name.
    pub device: String,
    /// Datagrams the Centre sent it (every kind).
    pub sent: u64,
    /// Datagrams from it the gate admitted.
    pub accepted: u64,
    /// Pings sent to it.
    pub pings: u64,
    /// Pongs from it that answered a ping.
    pub pongs: u64,
    /// Requests (cameras) or commands (robots) sent to it.
    pub orders: u64,
    /// Measurements (cameras) or acks (robots) from it.
    pub answers: u64,
    /// Datagrams of it that never arrived: the gaps in the sequence numbers of its admitted
    /// datagrams, within a session (what it sent and the network lost, or the gate refused).
    pub missing: u64,
    /// Times a datagram began a new session of it: a restart of the device, or (without a
    /// key) someone saying hello in its name; a count is also recorded at each.
    pub restarts: u64,
    /// True while nothing has been heard from it for longer than the capture's silence
    /// bound (1 s): a count is also recorded at the moment it falls silent or is heard again.
    pub silent: bool,
}
}

catalogue! {
/// `formlog.LinkCounts` on `/network/counts`, once a second, whenever a device falls silent
/// or is heard again, and at the end: the link's
/// cumulative counts. `received = accepted + refused`; the datagrams the kernel dropped
/// before the Centre could read them are counted apart.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
pub struct LinkCounts {
    /// When the counts were taken.
    pub at_ns: u64,
    /// Datagrams read from the socket.
    pub received: u64,
    /// Of those, admitted by the gate.
    pub accepted: u64,
    /// Of those, refused by the gate (every reason; `/network/rejected` keeps samples).
    pub refused: u64,
    /// Datagrams the kernel dropped because the socket's buffer was full
    /// (`SO_RXQ_OVFL`); null where the platform cannot tell.
    #[schemars(required, schema_with = "crate::nullable_u64")]
    pub kernel_dropped: Option<u64>,
    /// Per device of the scenario, cameras first.
    pub devices: Vec<DeviceCounts>,
}
}
