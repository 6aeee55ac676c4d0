//! The mapping of formlog's messages to ROS 2 ones (docs/ROS2.md): poses to
//! `geometry_msgs` types and `/tf`, commands to `Twist` (or `TwistStamped`), the rest to
//! `formlog_msgs`. Every source field is named where it is read, so a field added to the
//! log contract does not compile until the mapping says what becomes of it.

use super::bag::{BagTimes, BagWriter, Route};
use super::interfaces as ty;
use super::msgs::*;
use super::Ros2Error;
use formlog_schemas as fs;
use formlog_schemas::{topics, Message, MessageKind, RobotId};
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

    /// Writes what `m` becomes into `bag`.
    pub(crate) fn export<W: Write + Seek>(
        &self,
        bag: &mut BagWriter<W>,
        src: Source,
        times: BagTimes,
        m: &Message,
    ) -> Result<(), Ros2Error> {
        match m {
            Message::CameraMeasurement(c) => {
                let fs::CameraMeasurement { camera_id, robot_id, request_id: _, acquired_at_ns, pose } = c;
                let header = self.header(src, "acquired_at_ns", *acquired_at_ns, ARENA)?;
                let msg = PoseStamped { header, pose: planar(pose) };
                bag.write(
                    Route::CameraPose { camera: *camera_id, robot: *robot_id },
                    &ty::POSE_STAMPED,
                    times,
                    &msg,
                )
            }
            Message::TruePose(t) => {
                let fs::TruePose {
                    robot_id,
                    stamp_ns,
                    pose,
                    v: _,
                    omega: _,
                    reference: _,
                    distance_error: _,
                } = t;
                let header = || self.header(src, "stamp_ns", *stamp_ns, ARENA);
                let msg = PoseStamped { header: header()?, pose: planar(pose) };
                bag.write(Route::Truth(*robot_id), &ty::POSE_STAMPED, times, &msg)?;
                tf(bag, times, header()?, &true_frame(*robot_id), pose)
            }
            Message::Reference(r) => {
                let fs::Reference { robot_id, stamp_ns, reference } = r;
                let fs::ReferenceState { x, y, theta, v: _, omega: _ } = reference;
                let header = self.header(src, "stamp_ns", *stamp_ns, ARENA)?;
                let msg = PoseStamped { header, pose: planar(&fs::Pose2D { x: *x, y: *y, theta: *theta }) };
                bag.write(Route::Reference(*robot_id), &ty::POSE_STAMPED, times, &msg)
            }
            Message::UkfState(u) => {
                let fs::UkfState { robot_id, stamp_ns, phase: _, mean, covariance, fallback: _ } = u;
                let header = || self.header(src, "stamp_ns", *stamp_ns, ARENA);
                let pose =
                    PoseWithCovariance { pose: planar(mean), covariance: planar_covariance(covariance) };
                let msg = PoseWithCovarianceStamped { header: header()?, pose };
                bag.write(Route::Ukf(*robot_id), &ty::POSE_WITH_COVARIANCE_STAMPED, times, &msg)?;
                tf(bag, times, header()?, &estimate_frame(*robot_id), mean)
            }
            Message::VelocityCommand(c) => self.command(bag, src, times, c),
            Message::MeasurementRequest(r) => {
                let fs::MeasurementRequest { request_id, robot_ids, acquire_at_ns, for_update_at_ns } = r;
                let msg = MeasurementRequest {
                    header: self.header(src, "acquire_at_ns", *acquire_at_ns, "")?,
                    request_id: *request_id,
                    robot_ids: ids(robot_ids),
                    acquire_at_ns: *acquire_at_ns,
                    for_update_at_ns: *for_update_at_ns,
                };
                bag.write(formlog(m), &ty::MEASUREMENT_REQUEST, times, &msg)
            }
            Message::TriggerDecision(d) => self.decision(bag, src, times, d),
            Message::NetworkEvent(e) => {
                let fs::NetworkEvent { kind, message_id, robot_id, sent_at_ns, delivered_at_ns } = e;
                let msg = NetworkEvent {
                    header: self.header(src, "sent_at_ns", *sent_at_ns, "")?,
                    kind: network_kind(*kind),
                    message_id: *message_id,
                    robot_id: robot_id.get(),
                    sent_at_ns: *sent_at_ns,
                    delivered_at_ns: AtMostOne(*delivered_at_ns),
                };
                bag.write(formlog(m), &ty::NETWORK_EVENT, times, &msg)
            }
            Message::CentreInput(i) => {
                let fs::CentreInput { seq, at_ns, kind, late_ns, measurement } = i;
                let msg = CentreInput {
                    header: self.header(src, "at_ns", *at_ns, "")?,
                    seq: *seq,
                    at_ns: *at_ns,
                    kind: input_kind(*kind),
                    late_ns: AtMostOne(*late_ns),
                    measurement: AtMostOne(measurement.as_ref().map(camera_measurement)),
                };
                bag.write(formlog(m), &ty::CENTRE_INPUT, times, &msg)
            }
            Message::RejectedInput(r) => {
                let fs::RejectedInput { at_ns, kind, reason, implausible } = r;
                let msg = RejectedInput {
                    header: self.header(src, "at_ns", *at_ns, "")?,
                    at_ns: *at_ns,
                    kind: input_kind(*kind),
                    reason,
                    implausible: *implausible,
                };
                bag.write(formlog(m), &ty::REJECTED_INPUT, times, &msg)
            }
            Message::RejectedDatagram(r) => {
                let fs::RejectedDatagram { at_ns, sender, reason, detail, first_bytes, length } = r;
                let msg = RejectedDatagram {
                    header: self.header(src, "at_ns", *at_ns, "")?,
                    at_ns: *at_ns,
                    sender,
                    reason,
                    detail,
                    first_bytes,
                    length: *length,
                };
                bag.write(formlog(m), &ty::REJECTED_DATAGRAM, times, &msg)
            }
            Message::CommandAck(a) => {
                let fs::CommandAck {
                    robot_id,
                    command_seq,
                    stop,
                    sent_at_ns,
                    apply_at_ns,
                    received_at_ns,
                    applied_at_ns,
                    acked_at_ns,
                } = a;
                let msg = CommandAck {
                    header: self.header(src, "sent_at_ns", *sent_at_ns, "")?,
                    robot_id: robot_id.get(),
                    command_seq: *command_seq,
                    stop: *stop,
                    sent_at_ns: *sent_at_ns,
                    apply_at_ns: *apply_at_ns,
                    received_at_ns: AtMostOne(*received_at_ns),
                    applied_at_ns: AtMostOne(*applied_at_ns),
                    acked_at_ns: AtMostOne(*acked_at_ns),
                };
                bag.write(Route::Ack(*robot_id), &ty::COMMAND_ACK, times, &msg)
            }
            Message::ClockSample(c) => {
                let fs::ClockSample {
                    device,
                    ping_seq,
                    sent_ns,
                    device_received_ns,
                    device_sent_ns,
                    received_ns,
                    round_trip_ns,
                    offset_ns,
                } = c;
                let msg = ClockSample {
                    header: self.header(src, "sent_ns", *sent_ns, "")?,
                    device,
                    ping_seq: *ping_seq,
                    sent_ns: *sent_ns,
                    device_received_ns: *device_received_ns,
                    device_sent_ns: *device_sent_ns,
                    received_ns: *received_ns,
                    round_trip_ns: *round_trip_ns,
                    offset_ns: *offset_ns,
                };
                bag.write(formlog(m), &ty::CLOCK_SAMPLE, times, &msg)
            }
            Message::LinkCounts(l) => {
                let fs::LinkCounts { at_ns, received, accepted, refused, kernel_dropped, devices } = l;
                let msg = LinkCounts {
                    header: self.header(src, "at_ns", *at_ns, "")?,
                    at_ns: *at_ns,
                    received: *received,
                    accepted: *accepted,
                    refused: *refused,
                    kernel_dropped: AtMostOne(*kernel_dropped),
                    devices: devices.iter().map(device_counts).collect(),
                };
                bag.write(formlog(m), &ty::LINK_COUNTS, times, &msg)
            }
        }
    }

    /// A command: `linear.x` = v, `angular.z` = ω; stamped at `apply_at_ns` in the robot's
    /// own frame.
    fn command<W: Write + Seek>(
        &self,
        bag: &mut BagWriter<W>,
        src: Source,
        times: BagTimes,
        c: &fs::VelocityCommand,
    ) -> Result<(), Ros2Error> {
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
            return bag.write(route, &ty::TWIST, times, &twist);
        }
        let frame = true_frame(*robot_id);
        let header = self.header(src, "apply_at_ns", *apply_at_ns, &frame)?;
        bag.write(route, &ty::TWIST_STAMPED, times, &TwistStamped { header, twist })
    }

    fn decision<W: Write + Seek>(
        &self,
        bag: &mut BagWriter<W>,
        src: Source,
        times: BagTimes,
        d: &fs::TriggerDecision,
    ) -> Result<(), Ros2Error> {
        let fs::TriggerDecision {
            strategy,
            robot_ids,
            t_ns,
            next_t_ns,
            reason,
            next_reason,
            threshold,
            lyapunov,
            predicted_next_lyapunov,
            measured,
        } = d;
        let msg = TriggerDecision {
            header: self.header(src, "t_ns", *t_ns, "")?,
            strategy,
            robot_ids: ids(robot_ids),
            t_ns: *t_ns,
            next_t_ns: *next_t_ns,
            reason: trigger_reason(*reason),
            next_reason: trigger_reason(*next_reason),
            threshold: *threshold,
            lyapunov: *lyapunov,
            predicted_next_lyapunov: *predicted_next_lyapunov,
            measured: *measured,
        };
        bag.write(
            Route::Formlog(MessageKind::TriggerDecision, topics::TRIGGER),
            &ty::TRIGGER_DECISION,
            times,
            &msg,
        )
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

/// The route of a formlog_msgs message: its own topic.
fn formlog(m: &Message) -> Route {
    let topic = match m.kind() {
        MessageKind::MeasurementRequest => topics::MEASUREMENT_REQUEST,
        MessageKind::TriggerDecision => topics::TRIGGER,
        MessageKind::NetworkEvent => topics::NETWORK,
        MessageKind::CentreInput => topics::CENTRE_INPUT,
        MessageKind::RejectedInput => topics::CENTRE_REJECTED,
        MessageKind::RejectedDatagram => topics::NETWORK_REJECTED,
        MessageKind::ClockSample => topics::NETWORK_CLOCK,
        MessageKind::LinkCounts => topics::NETWORK_COUNTS,
        other => unreachable!("{other} maps to a standard type"),
    };
    Route::Formlog(m.kind(), topic)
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
fn tf<W: Write + Seek>(
    bag: &mut BagWriter<W>,
    times: BagTimes,
    header: Header,
    child: &str,
    pose: &fs::Pose2D,
) -> Result<(), Ros2Error> {
    let Pose { position, orientation } = planar(pose);
    let transforms = [TransformStamped {
        header,
        child_frame_id: child,
        transform: Transform { translation: position, rotation: orientation },
    }];
    bag.write(Route::Tf, &ty::TF_MESSAGE, times, &TfMessage { transforms: &transforms })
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

fn ids(ids: &[RobotId]) -> Vec<u32> {
    ids.iter().map(|id| id.get()).collect()
}

fn camera_measurement(m: &fs::CameraMeasurement) -> CameraMeasurement {
    let fs::CameraMeasurement { camera_id, robot_id, request_id, acquired_at_ns, pose } = m;
    CameraMeasurement {
        camera_id: *camera_id,
        robot_id: robot_id.get(),
        request_id: *request_id,
        acquired_at_ns: *acquired_at_ns,
        pose: Pose2D { x: pose.x, y: pose.y, theta: pose.theta },
    }
}

fn device_counts(d: &fs::DeviceCounts) -> DeviceCounts<'_> {
    let fs::DeviceCounts { device, sent, accepted, pings, pongs, orders, answers, restarts, silent } = d;
    DeviceCounts {
        device,
        sent: *sent,
        accepted: *accepted,
        pings: *pings,
        pongs: *pongs,
        orders: *orders,
        answers: *answers,
        restarts: *restarts,
        silent: *silent,
    }
}

/// `TriggerDecision.REASON_*`.
fn trigger_reason(r: fs::TriggerReason) -> u8 {
    match r {
        fs::TriggerReason::Initial => 0,
        fs::TriggerReason::Lyapunov => 1,
        fs::TriggerReason::TMax => 2,
        fs::TriggerReason::Periodic => 3,
        fs::TriggerReason::Remeasure => 4,
    }
}

/// `NetworkEvent.KIND_*`.
fn network_kind(k: fs::NetworkMessageKind) -> u8 {
    match k {
        fs::NetworkMessageKind::Request => 0,
        fs::NetworkMessageKind::Measurement => 1,
        fs::NetworkMessageKind::Command => 2,
    }
}

/// `CentreInput.KIND_*` and `RejectedInput.KIND_*`.
fn input_kind(k: fs::InputKind) -> u8 {
    match k {
        fs::InputKind::Start => 0,
        fs::InputKind::Tick => 1,
        fs::InputKind::Measurement => 2,
    }
}
