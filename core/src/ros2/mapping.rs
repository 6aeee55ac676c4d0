//! The mapping of formlog's messages to ROS 2 ones (docs/ROS2.md), one function per kind
//! of message: poses to `geometry_msgs` types and `/tf`, commands to `Twist` (or
//! `TwistStamped`), the rest to `formlog_msgs`. A function that maps to a standard type
//! names every source field, so a field added to such a message does not compile until it
//! says what becomes of it; a formlog_msgs message is written whole by the catalogue's walk
//! (cdr.rs). The same functions fill a bag ([`Bag`]) or give one message's payloads
//! ([`Mapper::to_ros2`]), and [`from_ros2`] reads a formlog_msgs payload back.

use super::bag::{BagTimes, BagWriter, Route};
use super::cdr::{self, DecodeError, CDR_LE};
use super::interfaces::{self as ty, MsgDef};
use super::msgs::*;
use super::Ros2Error;
use formlog_schemas as fs;
use formlog_schemas::catalogue::Catalogued;
use formlog_schemas::{topics, Message, MessageKind, RobotId};
use serde::Serialize;
use std::io::{Seek, Write};
use std::path::{Path, PathBuf};

/// The frame every pose is expressed in (the one of the recording's `/viz/*`).
pub(crate) const ARENA: &str = "arena";

/// The last second `builtin_interfaces/msg/Time` holds (its `sec` is an `int32`):
/// 2038-01-19 03:14:07 UTC.
pub(crate) const LAST_STAMP_S: u64 = i32::MAX as u64;

/// The source message being mapped, for errors.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Source<'a> {
    pub(crate) input: &'a Path,
    pub(crate) topic: &'a str,
    pub(crate) log_time_ns: u64,
}

/// Maps formlog messages into a bag.
pub(crate) struct Mapper {
    /// Added to every time of the recording: its run's origin (0 for a simulation).
    origin_unix_ns: u64,
    /// Commands as `TwistStamped` rather than `Twist`.
    stamped: bool,
}

impl Mapper {
    pub(crate) fn new(origin_unix_ns: u64, stamped: bool) -> Self {
        Mapper { origin_unix_ns, stamped }
    }

    /// A recording instant (ns from the run's origin) as ns since the Unix epoch, at most
    /// [`LAST_STAMP_S`] seconds (for header stamps and bag times alike).
    fn unix_ns(&self, src: Source, what: &'static str, ns: u64) -> Result<u64, Ros2Error> {
        match self.origin_unix_ns.checked_add(ns) {
            Some(unix) if unix / 1_000_000_000 <= LAST_STAMP_S => Ok(unix),
            other => Err(stamp_error(src, what, other.unwrap_or(u64::MAX))),
        }
    }

    /// A recording instant (ns from the run's origin) as a header stamp.
    fn stamp(&self, src: Source, what: &'static str, ns: u64) -> Result<Time, Ros2Error> {
        let unix = self.unix_ns(src, what, ns)?;
        let sec = i32::try_from(unix / 1_000_000_000).expect("checked against LAST_STAMP_S");
        Ok(Time { sec, nanosec: (unix % 1_000_000_000) as u32 })
    }

    /// The bag times of a message logged at `log_ns` and published at `publish_ns`.
    pub(crate) fn times(&self, src: Source, publish_ns: u64) -> Result<BagTimes, Ros2Error> {
        Ok(BagTimes {
            receive_ns: self.unix_ns(src, "the log time", src.log_time_ns)?,
            send_ns: self.unix_ns(src, "the publish time", publish_ns)?,
        })
    }

    fn header<'f>(
        &self,
        src: Source,
        what: &'static str,
        ns: u64,
        frame_id: &'f str,
    ) -> Result<Header<'f>, Ros2Error> {
        Ok(Header { stamp: self.stamp(src, what, ns)?, frame_id })
    }

    /// Puts what `m` becomes into `out`: a function per kind published as a standard type,
    /// one for those published as formlog_msgs (each kind's topic, type and stamp in
    /// [`formlog_msgs`]).
    pub(crate) fn map<O: Out>(&self, out: &mut O, src: Source, m: &Message) -> Result<(), Ros2Error> {
        match m {
            Message::CameraMeasurement(c) => self.camera_measurement(out, src, c),
            Message::TruePose(t) => self.true_pose(out, src, t),
            Message::Reference(r) => self.reference(out, src, r),
            Message::UkfState(u) => self.ukf_state(out, src, u),
            Message::VelocityCommand(c) => self.command(out, src, c),
            Message::MeasurementRequest(_)
            | Message::TriggerDecision(_)
            | Message::NetworkEvent(_)
            | Message::CentreInput(_)
            | Message::RejectedInput(_)
            | Message::RejectedDatagram(_)
            | Message::CommandAck(_)
            | Message::ClockSample(_)
            | Message::LinkCounts(_) => self.formlog(out, src, m),
        }
    }

    /// The ROS 2 messages `m` becomes, each as a whole CDR payload: the mapping of
    /// [`Mapper::map`] for one message at a time (what a live transport publishes).
    pub(crate) fn to_ros2(&self, src: Source, m: &Message) -> Result<Vec<Ros2Payload>, Ros2Error> {
        let mut out = Payloads(Vec::with_capacity(2));
        self.map(&mut out, src, m)?;
        Ok(out.0)
    }

    /// A measurement: a `PoseStamped` on its camera's topic for the robot, stamped at
    /// acquisition.
    fn camera_measurement<O: Out>(&self, out: &mut O, src: Source, c: &fs::CameraMeasurement) -> Mapped {
        let fs::CameraMeasurement { camera_id, robot_id, request_id: _, acquired_at_ns, pose } = c;
        let header = self.header(src, "acquired_at_ns", *acquired_at_ns, ARENA)?;
        let route = Route::CameraPose { camera: *camera_id, robot: *robot_id };
        out.put(route, &ty::POSE_STAMPED, &Std(PoseStamped { header, pose: planar(pose) }))
    }

    /// A true pose: a `PoseStamped`, and the robot's true frame on `/tf`.
    fn true_pose<O: Out>(&self, out: &mut O, src: Source, t: &fs::TruePose) -> Mapped {
        let fs::TruePose { robot_id, stamp_ns, pose, v: _, omega: _, reference: _, distance_error: _ } = t;
        let header = || self.header(src, "stamp_ns", *stamp_ns, ARENA);
        let msg = PoseStamped { header: header()?, pose: planar(pose) };
        out.put(Route::Truth(*robot_id), &ty::POSE_STAMPED, &Std(msg))?;
        tf(out, header()?, &true_frame(*robot_id), pose)
    }

    /// A reference: its pose as a `PoseStamped`.
    fn reference<O: Out>(&self, out: &mut O, src: Source, r: &fs::Reference) -> Mapped {
        let fs::Reference { robot_id, stamp_ns, reference } = r;
        let fs::ReferenceState { x, y, theta, v: _, omega: _ } = reference;
        let header = self.header(src, "stamp_ns", *stamp_ns, ARENA)?;
        let msg = PoseStamped { header, pose: planar(&fs::Pose2D { x: *x, y: *y, theta: *theta }) };
        out.put(Route::Reference(*robot_id), &ty::POSE_STAMPED, &Std(msg))
    }

    /// A UKF state: a `PoseWithCovarianceStamped`, and the estimated frame on `/tf`.
    fn ukf_state<O: Out>(&self, out: &mut O, src: Source, u: &fs::UkfState) -> Mapped {
        let fs::UkfState { robot_id, stamp_ns, phase: _, mean, covariance, fallback: _ } = u;
        let header = || self.header(src, "stamp_ns", *stamp_ns, ARENA);
        let pose = PoseWithCovariance { pose: planar(mean), covariance: planar_covariance(covariance) };
        let msg = PoseWithCovarianceStamped { header: header()?, pose };
        out.put(Route::Ukf(*robot_id), &ty::POSE_WITH_COVARIANCE_STAMPED, &Std(msg))?;
        tf(out, header()?, &estimate_frame(*robot_id), mean)
    }

    /// A command: `linear.x` = v, `angular.z` = ω; stamped at `apply_at_ns` in the robot's
    /// own frame.
    fn command<O: Out>(&self, out: &mut O, src: Source, c: &fs::VelocityCommand) -> Mapped {
        let fs::VelocityCommand {
            robot_id,
            v,
            omega,
            effective_at_ns: _,
            apply_at_ns,
            state: _,
            reference: _,
            hold: _,
            stop: _,
        } = c;
        let twist =
            Twist { linear: Xyz { x: *v, y: 0.0, z: 0.0 }, angular: Xyz { x: 0.0, y: 0.0, z: *omega } };
        let route = Route::CmdVel(*robot_id);
        if !self.stamped {
            return out.put(route, &ty::TWIST, &Std(twist));
        }
        let frame = true_frame(*robot_id);
        let header = self.header(src, "apply_at_ns", *apply_at_ns, &frame)?;
        out.put(route, &ty::TWIST_STAMPED, &Std(TwistStamped { header, twist }))
    }

    /// A formlog_msgs message: a header stamped as [`formlog_msgs`] says, then every field
    /// of the message (cdr.rs).
    fn formlog<O: Out>(&self, out: &mut O, src: Source, m: &Message) -> Mapped {
        let (route, ty, what, ns) = formlog_msgs(m);
        let header = self.header(src, what, ns, "")?;
        out.put(route, ty, &Formlog { header, msg: m })
    }
}

/// Where each kind published as a formlog_msgs type goes, its type, and the field its
/// header is stamped with (its name and value).
fn formlog_msgs(m: &Message) -> (Route, &'static MsgDef, &'static str, u64) {
    use topics as t;
    let on = |topic| Route::Formlog(m.kind(), topic);
    match m {
        Message::MeasurementRequest(r) => {
            (on(t::MEASUREMENT_REQUEST), &ty::MEASUREMENT_REQUEST, "acquire_at_ns", r.acquire_at_ns)
        }
        Message::TriggerDecision(d) => (on(t::TRIGGER), &ty::TRIGGER_DECISION, "t_ns", d.t_ns),
        Message::NetworkEvent(e) => (on(t::NETWORK), &ty::NETWORK_EVENT, "sent_at_ns", e.sent_at_ns),
        Message::CentreInput(i) => (on(t::CENTRE_INPUT), &ty::CENTRE_INPUT, "at_ns", i.at_ns),
        Message::RejectedInput(r) => (on(t::CENTRE_REJECTED), &ty::REJECTED_INPUT, "at_ns", r.at_ns),
        Message::RejectedDatagram(r) => (on(t::NETWORK_REJECTED), &ty::REJECTED_DATAGRAM, "at_ns", r.at_ns),
        Message::CommandAck(a) => (Route::Ack(a.robot_id), &ty::COMMAND_ACK, "sent_at_ns", a.sent_at_ns),
        Message::ClockSample(c) => (on(t::NETWORK_CLOCK), &ty::CLOCK_SAMPLE, "sent_ns", c.sent_ns),
        Message::LinkCounts(l) => (on(t::NETWORK_COUNTS), &ty::LINK_COUNTS, "at_ns", l.at_ns),
        Message::CameraMeasurement(_)
        | Message::UkfState(_)
        | Message::VelocityCommand(_)
        | Message::Reference(_)
        | Message::TruePose(_) => unreachable!("{} maps to a standard type", m.kind()),
    }
}

/// The result of mapping one message.
type Mapped = Result<(), Ros2Error>;

/// Where mapped messages go: a bag ([`Bag`]) or the payloads of one message.
pub(crate) trait Out {
    /// Puts one message of type `ty` on `route`.
    fn put<E: Encode>(&mut self, route: Route, ty: &'static MsgDef, msg: &E) -> Result<(), Ros2Error>;
}

/// A ROS 2 message's CDR body (what follows the encapsulation header).
pub(crate) trait Encode {
    /// Appends the body to `out`.
    fn encode(&self, out: &mut Vec<u8>) -> Result<(), cdr_encoding::Error>;
}

/// A standard type, by its serde layout (msgs.rs).
struct Std<T>(T);

impl<T: Serialize> Encode for Std<T> {
    fn encode(&self, out: &mut Vec<u8>) -> Result<(), cdr_encoding::Error> {
        cdr_encoding::to_writer::<T, byteorder::LittleEndian, _>(out, &self.0)
    }
}

/// A formlog_msgs type: its header, then the catalogue's fields of `msg`.
struct Formlog<'a> {
    header: Header<'a>,
    msg: &'a Message,
}

impl Encode for Formlog<'_> {
    fn encode(&self, out: &mut Vec<u8>) -> Result<(), cdr_encoding::Error> {
        cdr::write_formlog(out, &self.header, self.msg)
    }
}

/// A bag, with the times of the message being mapped.
pub(crate) struct Bag<'b, W: Write + Seek> {
    pub(crate) bag: &'b mut BagWriter<W>,
    pub(crate) times: BagTimes,
}

impl<W: Write + Seek> Out for Bag<'_, W> {
    fn put<E: Encode>(&mut self, route: Route, ty: &'static MsgDef, msg: &E) -> Result<(), Ros2Error> {
        self.bag.write(route, ty, self.times, |buf| msg.encode(buf))
    }
}

/// One ROS 2 message a formlog message becomes.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Ros2Payload {
    /// Its topic (`/centre/trigger`, `/tf`).
    pub topic: String,
    /// Its type (`formlog_msgs/msg/TriggerDecision`).
    pub type_name: String,
    /// Its CDR bytes, the encapsulation header first: what a bag's message record holds.
    pub payload: Vec<u8>,
}

/// The payloads of one message.
struct Payloads(Vec<Ros2Payload>);

impl Out for Payloads {
    fn put<E: Encode>(&mut self, route: Route, ty: &'static MsgDef, msg: &E) -> Result<(), Ros2Error> {
        let topic = route.topic();
        let mut payload = CDR_LE.to_vec();
        msg.encode(&mut payload).map_err(|source| Ros2Error::Encode { topic: topic.clone(), source })?;
        self.0.push(Ros2Payload { topic, type_name: ty.full_name(), payload });
        Ok(())
    }
}

/// The formlog message of `kind` in a ROS 2 payload of its formlog_msgs type (the reverse of
/// [`Mapper::to_ros2`]); a kind published as a standard type holds only part of its message
/// and is refused.
pub(crate) fn from_ros2(kind: MessageKind, payload: &[u8]) -> Result<Message, DecodeError> {
    fn read<M: Catalogued>(payload: &[u8], wrap: fn(M) -> Message) -> Result<Message, DecodeError> {
        cdr::read_formlog(payload).map(|(_, m)| wrap(m))
    }
    match kind {
        MessageKind::MeasurementRequest => read(payload, Message::MeasurementRequest),
        MessageKind::TriggerDecision => read(payload, Message::TriggerDecision),
        MessageKind::NetworkEvent => read(payload, Message::NetworkEvent),
        MessageKind::CentreInput => read(payload, Message::CentreInput),
        MessageKind::RejectedInput => read(payload, Message::RejectedInput),
        MessageKind::RejectedDatagram => read(payload, Message::RejectedDatagram),
        MessageKind::CommandAck => read(payload, Message::CommandAck),
        MessageKind::ClockSample => read(payload, Message::ClockSample),
        MessageKind::LinkCounts => read(payload, Message::LinkCounts),
        MessageKind::CameraMeasurement
        | MessageKind::UkfState
        | MessageKind::VelocityCommand
        | MessageKind::Reference
        | MessageKind::TruePose => Err(DecodeError::Partial(kind)),
    }
}

fn stamp_error(src: Source, what: &'static str, unix_ns: u64) -> Ros2Error {
    Ros2Error::Stamp {
        input: PathBuf::from(src.input),
        topic: src.topic.to_string(),
        log_time_ns: src.log_time_ns,
        what,
        unix_ns,
    }
}

/// `robot_{n}`: a robot's true body frame (and the frame of its stamped commands).
pub(crate) fn true_frame(id: RobotId) -> String {
    format!("robot_{id}")
}

/// `robot_{n}/estimate`: the robot's pose as its UKF estimates it.
pub(crate) fn estimate_frame(id: RobotId) -> String {
    format!("robot_{id}/estimate")
}

/// One transform from the arena to `child` on `/tf`.
fn tf<O: Out>(out: &mut O, header: Header, child: &str, pose: &fs::Pose2D) -> Mapped {
    let Pose { position, orientation } = planar(pose);
    let transforms = [TransformStamped {
        header,
        child_frame_id: child,
        transform: Transform { translation: position, rotation: orientation },
    }];
    out.put(Route::Tf, &ty::TF_MESSAGE, &Std(TfMessage { transforms: &transforms }))
}

/// A planar pose on the ground plane: z = 0, the heading as a rotation about z (the
/// quaternion of the recording's `/viz/*` poses).
fn planar(p: &fs::Pose2D) -> Pose {
    let fs::foxglove::Pose { position, orientation } = fs::foxglove::Pose::planar(p.x, p.y, p.theta);
    Pose {
        position: Xyz { x: position.x, y: position.y, z: position.z },
        orientation: Quaternion { x: orientation.x, y: orientation.y, z: orientation.z, w: orientation.w },
    }
}

/// Where (x, y, θ) sit among the 6 × 6 covariance's (x, y, z, roll, pitch, yaw).
const PLANAR_AXES: [usize; 3] = [0, 1, 5];

/// The UKF's 3 × 3 covariance of (x, y, θ) in the 6 × 6 of (x, y, z, roll, pitch, yaw);
/// z, roll and pitch are exactly 0 on the ground plane, so their rows and columns are 0.
fn planar_covariance(c: &[f64; 9]) -> Covariance6 {
    let mut out = [0.0; 36];
    for (i, &row) in PLANAR_AXES.iter().enumerate() {
        for (j, &col) in PLANAR_AXES.iter().enumerate() {
            out[row * 6 + col] = c[i * 3 + j];
        }
    }
    Covariance6(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use formlog_schemas::{
        CameraMeasurement, CentreInput, ClockSample, CommandAck, DeviceCounts, InputKind, LinkCounts,
        MeasurementRequest, NetworkEvent, NetworkMessageKind, Pose2D, RejectedDatagram, RejectedInput,
        TriggerDecision, TriggerReason, TruePose,
    };

    fn id(n: usize) -> RobotId {
        RobotId::from_index(n)
    }

    /// One message of each kind published as a formlog_msgs type, optional values both
    /// present and absent.
    fn formlog_messages() -> Vec<Message> {
        let measured = CameraMeasurement {
            camera_id: 2,
            robot_id: id(1),
            request_id: 7,
            acquired_at_ns: 900,
            pose: Pose2D { x: 0.5, y: -1.25, theta: 3.0 },
        };
        vec![
            Message::MeasurementRequest(MeasurementRequest {
                request_id: 7,
                robot_ids: vec![id(0), id(2)],
                acquire_at_ns: 900,
                for_update_at_ns: 1_000,
            }),
            Message::TriggerDecision(TriggerDecision {
                strategy: "centralized".into(),
                robot_ids: vec![id(0), id(1), id(2)],
                t_ns: 1_000,
                next_t_ns: 1_500,
                reason: TriggerReason::Lyapunov,
                next_reason: TriggerReason::TMax,
                threshold: 0.25,
                lyapunov: 0.125,
                predicted_next_lyapunov: 0.5,
                measured: true,
            }),
            Message::NetworkEvent(NetworkEvent {
                kind: NetworkMessageKind::Command,
                message_id: 3,
                robot_id: id(2),
                sent_at_ns: 10,
                delivered_at_ns: None,
            }),
            Message::CentreInput(CentreInput {
                seq: 4,
                at_ns: 950,
                kind: InputKind::Measurement,
                late_ns: None,
                measurement: Some(measured),
            }),
            Message::CentreInput(CentreInput {
                seq: 5,
                at_ns: 1_000,
                kind: InputKind::Tick,
                late_ns: Some(3),
                measurement: None,
            }),
            Message::RejectedInput(RejectedInput {
                at_ns: 11,
                kind: InputKind::Start,
                reason: "twice".into(),
                implausible: false,
            }),
            Message::RejectedDatagram(RejectedDatagram {
                at_ns: 12,
                sender: "127.0.0.1:9".into(),
                reason: "malformed".into(),
                detail: "not JSON".into(),
                first_bytes: "7b".into(),
                length: 1,
            }),
            Message::CommandAck(CommandAck {
                robot_id: id(0),
                command_seq: 8,
                stop: true,
                sent_at_ns: 20,
                apply_at_ns: 30,
                received_at_ns: Some(25),
                applied_at_ns: None,
                acked_at_ns: Some(40),
            }),
            Message::ClockSample(ClockSample {
                device: "camera_1".into(),
                ping_seq: 2,
                sent_ns: 100,
                device_received_ns: 5_000,
                device_sent_ns: 5_010,
                received_ns: 130,
                round_trip_ns: 20,
                offset_ns: -4_890,
            }),
            Message::LinkCounts(LinkCounts {
                at_ns: 1_000,
                received: 9,
                accepted: 8,
                refused: 1,
                kernel_dropped: Some(0),
                devices: vec![DeviceCounts {
                    device: "robot_1".into(),
                    sent: 4,
                    accepted: 3,
                    pings: 2,
                    pongs: 1,
                    orders: 2,
                    answers: 2,
                    missing: 1,
                    restarts: 0,
                    silent: true,
                }],
            }),
        ]
    }

    fn payloads(m: &Message, origin_unix_ns: u64) -> Result<Vec<Ros2Payload>, Ros2Error> {
        let topic = m.topic();
        let src = Source { input: Path::new("run.mcap"), topic: &topic, log_time_ns: 1 };
        Mapper::new(origin_unix_ns, false).to_ros2(src, m)
    }

    #[test]
    fn a_formlog_msgs_message_comes_back_from_its_one_payload() {
        let mut kinds = Vec::new();
        for m in formlog_messages() {
            let [p] = &payloads(&m, 0).unwrap()[..] else { panic!("{m:?}: one payload") };
            assert_eq!(p.topic, m.topic());
            let name = m.schema_name().trim_start_matches("formlog.");
            assert_eq!(p.type_name, format!("formlog_msgs/msg/{name}"));
            assert_eq!(from_ros2(m.kind(), &p.payload).unwrap(), m);
            kinds.push(m.kind());
        }
        let standard: Vec<MessageKind> =
            MessageKind::ALL.into_iter().filter(|k| !kinds.contains(k)).collect();
        use MessageKind as K;
        assert_eq!(
            standard,
            [K::CameraMeasurement, K::UkfState, K::VelocityCommand, K::Reference, K::TruePose]
        );
    }

    #[test]
    fn a_true_pose_is_its_topic_and_tf_and_does_not_come_back() {
        let t = Message::TruePose(TruePose {
            robot_id: id(1),
            stamp_ns: 2_500_000_000,
            pose: Pose2D { x: 1.0, y: 2.0, theta: 0.0 },
            v: 0.0,
            omega: 0.0,
            reference: Default::default(),
            distance_error: 0.0,
        });
        let out = payloads(&t, 0).unwrap();
        let topics: Vec<(&str, &str)> = out.iter().map(|p| (&p.topic[..], &p.type_name[..])).collect();
        assert_eq!(
            topics,
            [("/robot_2/truth", "geometry_msgs/msg/PoseStamped"), ("/tf", "tf2_msgs/msg/TFMessage")]
        );
        // The stamp follows the encapsulation header: 2 s and 500 000 000 ns.
        assert_eq!(out[0].payload[4..12], [2, 0, 0, 0, 0x00, 0x65, 0xcd, 0x1d]);
        assert_eq!(
            from_ros2(MessageKind::TruePose, &out[0].payload),
            Err(DecodeError::Partial(MessageKind::TruePose))
        );
    }

    #[test]
    fn a_stamp_past_2038_names_the_source_topic_and_field() {
        let m = &formlog_messages()[1];
        let err = payloads(m, (LAST_STAMP_S + 1) * 1_000_000_000).unwrap_err();
        assert!(err.to_string().starts_with("run.mcap: /centre/trigger at 0.000000001 s: t_ns is "), "{err}");
    }
}
