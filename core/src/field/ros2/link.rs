//! [`Ros2Link`]: the Centre's node on a ROS 2 graph — its publishers (one velocity topic
//! per robot) and subscriptions (each distinct pose topic), their liveliness tokens, and
//! the admission of every sample that arrives. A sample is untrusted: its key must carry
//! the expected type hash, its attachment must be rmw_zenoh's, its publisher must be the
//! topic's one, its sequence number must move forward by a bounded step, its payload must
//! decode to a finite pose inside the arena's limits, stamped no later than now. Anything
//! else is refused, counted by reason and (the first of each reason each second) recorded.

use super::bus::{Bus, BusError, BusEvent};
use super::graph::{Change, Graph};
use super::names::{self, data_key, dds_type, gid_hex, Attachment, Entity, EntityKind, Qos, TopicInfo};
use crate::config::field::{CommandType, PoseSource, Ros2Field};
use crate::field::link::{zero_counts, MAX_ACQUIRED_AHEAD_NS};
use crate::field::wire::MAX_COORDINATE;
use crate::ros2::live::{decode_pose, encode_twist, type_hash, PoseProblem};
use crate::ros2::{to_ros2, ExportOptions, FORMLOG_MSGS};
use crate::runtime::Clock;
use formlog_schemas::{topics, MeasurementRequest, Message, Pose2D, RejectedDatagram};
use formlog_schemas::{DeviceCounts, LinkCounts};
use std::collections::BTreeMap;
use std::path::Path;
use std::sync::Arc;
use std::time::Duration;

/// The largest forward step of a publisher's sequence number taken as loss; a larger one
/// is refused (`out_of_range`), never adopted: at 1 kHz, well over a minute of samples.
pub const MAX_SEQUENCE_STEP: i64 = 100_000;

/// Why a sample was refused (recorded as a `formlog.RejectedDatagram`'s reason).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Refusal {
    /// Published under another type or type hash than the topic's.
    TypeHash,
    /// No attachment, or not the 33-byte layout of Jazzy's rmw_zenoh ≥ 0.2.4.
    Attachment,
    /// From a publisher other than the one the topic was taken from.
    SecondPublisher,
    /// A sequence number not after the publisher's last one.
    Replayed,
    /// A value, sequence step or stamp beyond its bound.
    OutOfRange,
    /// A payload that does not decode as the topic's type.
    Malformed,
    /// Larger than the bus takes, or the bus queue was full.
    Oversized,
}

impl Refusal {
    /// The reason's name in records and counts.
    pub fn name(self) -> &'static str {
        match self {
            Refusal::TypeHash => "type_hash",
            Refusal::Attachment => "attachment",
            Refusal::SecondPublisher => "second_publisher",
            Refusal::Replayed => "replayed",
            Refusal::OutOfRange => "out_of_range",
            Refusal::Malformed => "malformed",
            Refusal::Oversized => "oversized",
        }
    }
}

/// One robot's two ends: the topic its commands go to, the one its pose comes from.
#[derive(Debug)]
pub struct RobotEnds {
    /// The robot's id (1-based).
    pub id: u32,
    /// The camera id its measurements are recorded under.
    pub camera: u32,
    cmd_topic: String,
    cmd_type: CommandType,
    cmd_hash: String,
    publisher: usize,
    entity: Entity,
    gid: [u8; 16],
    sequence: i64,
    /// Index into the link's pose topics.
    pose: usize,
    child_frame: String,
    /// The publisher (GID) its poses are taken from, with its last sequence number.
    source: Option<([u8; 16], i64)>,
    /// When its last pose was taken, ns.
    pub last_heard_ns: Option<u64>,
    counts: DeviceCounts,
    /// Commands published.
    pub published: u64,
}

impl RobotEnds {
    /// The type hash its velocity topic is published with.
    pub fn cmd_hash(&self) -> &str {
        &self.cmd_hash
    }
}

/// A subscription to one pose topic (several robots may share `/tf`).
#[derive(Debug)]
struct PoseTopic {
    topic: String,
    source: PoseSource,
    type_name: String,
    hash: String,
}

/// A pose taken from a sample, for robot index `robot`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TakenPose {
    /// Index of the robot in the link's order.
    pub robot: usize,
    /// Acquired (the header stamp), ns on the Centre's clock.
    pub acquired_ns: u64,
    /// The planar pose.
    pub pose: Pose2D,
    /// When the sample arrived, ns.
    pub at_ns: u64,
    /// When its publisher put it (the attachment's source time), ns on the Centre's clock;
    /// `None` when that time is before the run.
    pub sent_ns: Option<u64>,
}

/// What one bus event was.
#[derive(Debug, Clone, PartialEq)]
pub enum Arrived {
    /// Nothing came in time.
    Idle,
    /// Poses taken (one per robot whose frame the sample held).
    Poses(Vec<TakenPose>),
    /// Refused: the record to keep, when it is the first of its reason this second.
    Refused(Option<RejectedDatagram>),
    /// The graph changed.
    Graph(Change),
    /// Counted only (a `/tf` sample without a robot's frame, a pose before the run).
    Counted,
}

/// The Centre's node on the graph.
pub struct Ros2Link {
    bus: Box<dyn Bus>,
    clock: Arc<dyn Clock>,
    origin_unix_ns: u64,
    domain: u32,
    /// Per robot, in `[[robots]]` order.
    pub robots: Vec<RobotEnds>,
    poses: Vec<PoseTopic>,
    /// The graph as its tokens tell it.
    pub graph: Graph,
    rejected: BTreeMap<Refusal, u64>,
    kept_in_second: BTreeMap<Refusal, u64>,
    received: u64,
    accepted: u64,
    /// Poses stamped before the run's origin (taken by no request).
    pub before_run: u64,
    /// The publisher of the Centre's requests (`/centre/measurement_request`), its GID and
    /// sequence.
    requests: (usize, [u8; 16], i64),
}

impl Ros2Link {
    /// Declares the Centre's node on `bus`: a node token, a publisher (with its token) per
    /// robot's velocity topic, a subscription (with its token) per distinct pose topic, and
    /// a watch on the domain's graph. Times are ns on `clock`, whose t = 0 is
    /// `origin_unix_ns` in Unix time (header stamps are converted with it).
    pub fn open(
        ros2: &Ros2Field,
        mut bus: Box<dyn Bus>,
        clock: Arc<dyn Clock>,
        origin_unix_ns: u64,
    ) -> Result<Ros2Link, BusError> {
        let zid = bus.zid();
        let domain = ros2.domain_id;
        let qos = names::qos(Qos { reliable: true, depth: ros2.depth });
        let entity = |entity_id: u64, kind: EntityKind, topic: Option<TopicInfo>| Entity {
            domain,
            zid: zid.clone(),
            node_id: 0,
            entity_id,
            kind,
            enclave: "/".into(),
            namespace: ros2.namespace.clone(),
            node: ros2.node.clone(),
            topic,
        };
        bus.declare_token(&entity(0, EntityKind::Node, None).token())?;
        let mut next_id = 1;
        let mut poses: Vec<PoseTopic> = Vec::new();
        let mut robots = Vec::new();
        let mut sorted = ros2.robots.clone();
        sorted.sort_by_key(|r| r.id);
        for r in &sorted {
            let cmd_ros = r.cmd_type.ros_type();
            let cmd_hash = type_hash(cmd_ros).expect("command types have hashes");
            let info = TopicInfo {
                name: r.cmd_topic.clone(),
                type_name: dds_type(cmd_ros),
                type_hash: cmd_hash.clone(),
                qos: qos.clone(),
            };
            let publisher =
                bus.declare_publisher(&data_key(domain, &r.cmd_topic, &info.type_name, &cmd_hash))?;
            let e = entity(next_id, EntityKind::Publisher, Some(info));
            next_id += 1;
            bus.declare_token(&e.token())?;
            let pose = match poses.iter().position(|p| p.topic == r.pose_topic) {
                Some(i) => i,
                None => {
                    let ros = r.pose_type.ros_type();
                    let p = PoseTopic {
                        topic: r.pose_topic.clone(),
                        source: r.pose_type,
                        type_name: dds_type(ros),
                        hash: type_hash(ros).expect("pose types have hashes"),
                    };
                    // Every type on the topic, so a publisher of the wrong one is seen and
                    // refused by name rather than never heard.
                    bus.declare_subscription(&names::any_type_key(domain, &p.topic))?;
                    let info = TopicInfo {
                        name: p.topic.clone(),
                        type_name: p.type_name.clone(),
                        type_hash: p.hash.clone(),
                        qos: qos.clone(),
                    };
                    bus.declare_token(&entity(next_id, EntityKind::Subscription, Some(info)).token())?;
                    next_id += 1;
                    poses.push(p);
                    poses.len() - 1
                }
            };
            robots.push(RobotEnds {
                id: r.id,
                camera: r.camera,
                cmd_topic: r.cmd_topic.clone(),
                cmd_type: r.cmd_type,
                cmd_hash,
                publisher,
                gid: e.gid(),
                entity: e,
                sequence: 0,
                pose,
                child_frame: r.child_frame.clone(),
                source: None,
                last_heard_ns: None,
                counts: zero_counts(&r.pose_topic),
                published: 0,
            });
        }
        let request_type = format!("{FORMLOG_MSGS}/msg/MeasurementRequest");
        let info = TopicInfo {
            name: topics::MEASUREMENT_REQUEST.into(),
            type_name: dds_type(&request_type),
            type_hash: type_hash(&request_type).expect("the request type has a hash"),
            qos: qos.clone(),
        };
        let key = data_key(domain, &info.name, &info.type_name, &info.type_hash);
        let request_publisher = bus.declare_publisher(&key)?;
        let e = entity(next_id, EntityKind::Publisher, Some(info));
        bus.declare_token(&e.token())?;
        bus.watch_graph(&names::graph_key(domain))?;
        Ok(Ros2Link {
            requests: (request_publisher, e.gid(), 0),
            graph: Graph::new(&zid),
            bus,
            clock,
            origin_unix_ns,
            domain,
            robots,
            poses,
            rejected: BTreeMap::new(),
            kept_in_second: BTreeMap::new(),
            received: 0,
            accepted: 0,
            before_run: 0,
        })
    }

    /// The Centre's clock.
    pub fn clock(&self) -> &Arc<dyn Clock> {
        &self.clock
    }

    /// The Centre clock's t = 0 in Unix time, ns.
    pub fn origin_unix_ns(&self) -> u64 {
        self.origin_unix_ns
    }

    /// True while the bus has a router.
    pub fn connected(&self) -> bool {
        self.bus.connected()
    }

    /// The run starts now, at t = 0 of its recording as a simulated run does, however long
    /// the graph took: what the bus holds is taken first, then `rebase(now)` moves the
    /// clock's origin (the clock the bus stamps with), and the Unix origin moves with it.
    pub fn start_run(&mut self, rebase: impl FnOnce(u64)) {
        for _ in 0..super::bus::BUS_QUEUE {
            if self.receive(Duration::ZERO) == Arrived::Idle {
                break;
            }
        }
        let s = self.clock.now_ns();
        rebase(s);
        self.origin_unix_ns += s;
        for r in &mut self.robots {
            r.last_heard_ns = r.last_heard_ns.map(|t| t.saturating_sub(s));
        }
    }

    /// Refused samples by reason.
    pub fn rejected(&self) -> &BTreeMap<Refusal, u64> {
        &self.rejected
    }

    /// (published, received, accepted, dropped by the bus).
    pub fn totals(&self) -> (u64, u64, u64, u64) {
        let published = self.robots.iter().map(|r| r.published).sum();
        (published, self.received, self.accepted, self.bus.dropped())
    }

    /// Publishes robot `i`'s command (v, ω) now; a `TwistStamped` is stamped `apply_at_ns`
    /// (Centre clock). Returns the instant it was handed to the bus; false in the second
    /// when the bus refused it (the sample is then lost, as on any network).
    pub fn command(&mut self, i: usize, v: f64, omega: f64, apply_at_ns: u64) -> (u64, bool) {
        let r = &mut self.robots[i];
        let stamped =
            (r.cmd_type == CommandType::TwistStamped).then_some((self.origin_unix_ns + apply_at_ns, ""));
        let payload = encode_twist(v, omega, stamped);
        r.sequence += 1;
        let now = self.clock.now_ns();
        let source = i64::try_from(self.origin_unix_ns + now).unwrap_or(i64::MAX);
        let attachment = Attachment { sequence: r.sequence, source_unix_ns: source, gid: r.gid }.encode();
        let sent = self.bus.put(r.publisher, &payload, &attachment).is_ok();
        r.published += 1;
        r.counts.sent += 1;
        (now, sent)
    }

    /// Publishes a measurement request (formlog_msgs, stamped with its `acquire_at_ns` in
    /// Unix time), for streaming cameras that take a trigger and for the emulator's truth.
    pub fn request(&mut self, r: &MeasurementRequest) {
        let m = Message::MeasurementRequest(r.clone());
        let now = self.clock.now_ns();
        let Ok(payloads) =
            to_ros2(&m, ExportOptions::default(), self.origin_unix_ns, Path::new("capture"), now)
        else {
            return;
        };
        let (publisher, gid, sequence) = &mut self.requests;
        *sequence += 1;
        let source = i64::try_from(self.origin_unix_ns + now).unwrap_or(i64::MAX);
        let attachment = Attachment { sequence: *sequence, source_unix_ns: source, gid: *gid }.encode();
        for p in payloads {
            let _ = self.bus.put(*publisher, &p.payload, &attachment);
        }
    }

    /// Whether robot `i`'s velocity topic has a subscriber of its type now; and the other
    /// type hashes subscribed there.
    pub fn command_matched(&self, i: usize) -> (bool, Vec<(String, String)>) {
        let r = &self.robots[i];
        self.graph.matching(&r.cmd_topic, EntityKind::Subscription, &r.cmd_hash)
    }

    /// Whether robot `i`'s pose topic has a publisher of its type now; and the others.
    pub fn pose_matched(&self, i: usize) -> (bool, Vec<(String, String)>) {
        let p = &self.poses[self.robots[i].pose];
        self.graph.matching(&p.topic, EntityKind::Publisher, &p.hash)
    }

    /// Robot `i`'s topics, for messages: (velocity topic and type, pose topic and type).
    pub fn topics(&self, i: usize) -> (String, String) {
        let r = &self.robots[i];
        let p = &self.poses[r.pose];
        (
            format!("{} ({})", r.cmd_topic, r.cmd_type.ros_type()),
            format!("{} ({})", p.topic, p.source.ros_type()),
        )
    }

    /// The token of the Centre's publisher for robot `i` (tests check the graph with it).
    pub fn publisher_token(&self, i: usize) -> String {
        self.robots[i].entity.token()
    }

    /// Waits up to `timeout` for one event and admits it.
    pub fn receive(&mut self, timeout: Duration) -> Arrived {
        match self.bus.next(timeout) {
            None => Arrived::Idle,
            Some(BusEvent::Token { token, alive, .. }) => match self.graph.observe(&token, alive) {
                Some(change) => {
                    self.forget_vanished(&change);
                    Arrived::Graph(change)
                }
                None => Arrived::Counted,
            },
            Some(BusEvent::Sample { subscription, key, payload, attachment, at_ns }) => {
                self.received += 1;
                match self.admit(subscription, &key, &payload, attachment.as_deref(), at_ns) {
                    Ok(poses) if poses.is_empty() => Arrived::Counted,
                    Ok(poses) => {
                        self.accepted += 1;
                        Arrived::Poses(poses)
                    }
                    Err((reason, detail)) => {
                        Arrived::Refused(self.refused(&key, &payload, reason, detail, at_ns))
                    }
                }
            }
        }
    }

    /// A vanished publisher frees its topic for the next one (a camera node restarted).
    fn forget_vanished(&mut self, change: &Change) {
        if change.alive || change.entity.kind != EntityKind::Publisher {
            return;
        }
        let gid = change.entity.gid();
        for r in &mut self.robots {
            if r.source.is_some_and(|(g, _)| g == gid) {
                r.source = None;
            }
        }
    }

    fn admit(
        &mut self,
        subscription: usize,
        key: &str,
        payload: &[u8],
        attachment: Option<&[u8]>,
        at_ns: u64,
    ) -> Result<Vec<TakenPose>, (Refusal, String)> {
        let Some(topic) = self.poses.get(subscription) else {
            return Err((Refusal::Malformed, format!("a sample on no subscription ({subscription})")));
        };
        let want = data_key(self.domain, &topic.topic, &topic.type_name, &topic.hash);
        if key != want {
            return Err((Refusal::TypeHash, format!("{key}: {} expects {}", topic.topic, want)));
        }
        let a = attachment.and_then(Attachment::decode).ok_or_else(|| {
            (
                Refusal::Attachment,
                format!(
                    "{key}: no 33-byte rmw_zenoh attachment ({} bytes); publishers must run Jazzy's rmw_zenoh ≥ 0.2.4",
                    attachment.map_or(0, <[u8]>::len)
                ),
            )
        })?;
        let (source, frame) = (topic.source, subscription);
        let mut taken = Vec::new();
        for i in 0..self.robots.len() {
            if self.robots[i].pose != frame {
                continue;
            }
            let (stamp_unix, [x, y, theta]) = match decode_pose(source, &self.robots[i].child_frame, payload)
            {
                Ok(p) => p,
                Err(PoseProblem::NoFrame) => continue,
                Err(PoseProblem::Undecodable) => {
                    return Err((
                        Refusal::Malformed,
                        format!("{key}: does not decode as {}", source.ros_type()),
                    ))
                }
                Err(PoseProblem::NotFinite | PoseProblem::Stamp) => {
                    return Err((
                        Refusal::OutOfRange,
                        format!("{key}: a non-finite pose or a stamp before 1970"),
                    ))
                }
            };
            if x.abs() > MAX_COORDINATE || y.abs() > MAX_COORDINATE {
                return Err((Refusal::OutOfRange, format!("{key}: ({x}, {y}) beyond ±{MAX_COORDINATE} m")));
            }
            self.follow_publisher(i, &a)?;
            let Some(acquired_ns) = stamp_unix.checked_sub(self.origin_unix_ns) else {
                self.before_run += 1;
                continue;
            };
            if acquired_ns > at_ns + MAX_ACQUIRED_AHEAD_NS {
                let ahead = (acquired_ns - at_ns) as f64 / 1e9;
                return Err((
                    Refusal::OutOfRange,
                    format!("{key}: stamped {ahead:.3} s after it arrived: the publisher's clock is ahead of the Centre's (synchronize them: chrony or PTP)"),
                ));
            }
            let sent_ns =
                u64::try_from(a.source_unix_ns).ok().and_then(|s| s.checked_sub(self.origin_unix_ns));
            let r = &mut self.robots[i];
            r.last_heard_ns = Some(at_ns);
            r.counts.accepted += 1;
            taken.push(TakenPose { robot: i, acquired_ns, pose: Pose2D { x, y, theta }, at_ns, sent_ns });
        }
        Ok(taken)
    }

    /// Checks the sample's publisher and sequence against robot `i`'s source, adopting the
    /// first publisher heard (or the next, once the adopted one vanished from the graph).
    fn follow_publisher(&mut self, i: usize, a: &Attachment) -> Result<(), (Refusal, String)> {
        let r = &mut self.robots[i];
        match r.source {
            None => {
                if r.counts.accepted > 0 {
                    r.counts.restarts += 1;
                }
                r.source = Some((a.gid, a.sequence));
                Ok(())
            }
            Some((gid, _)) if gid != a.gid => Err((
                Refusal::SecondPublisher,
                format!(
                    "robot {}'s pose comes from publisher {}; {} publishes on its topic too",
                    r.id,
                    gid_hex(&gid),
                    gid_hex(&a.gid)
                ),
            )),
            Some((_, last)) if a.sequence <= last => {
                Err((Refusal::Replayed, format!("sequence {} after {last}", a.sequence)))
            }
            Some((_, last)) if a.sequence - last > MAX_SEQUENCE_STEP => Err((
                Refusal::OutOfRange,
                format!("sequence {} jumps more than {MAX_SEQUENCE_STEP} after {last}", a.sequence),
            )),
            Some((gid, last)) => {
                r.counts.missing += (a.sequence - last - 1) as u64;
                r.source = Some((gid, a.sequence));
                Ok(())
            }
        }
    }

    fn refused(
        &mut self,
        key: &str,
        payload: &[u8],
        reason: Refusal,
        detail: String,
        at_ns: u64,
    ) -> Option<RejectedDatagram> {
        *self.rejected.entry(reason).or_insert(0) += 1;
        let second = at_ns / 1_000_000_000;
        if self.kept_in_second.insert(reason, second) == Some(second) {
            return None;
        }
        Some(RejectedDatagram {
            at_ns,
            sender: key.chars().take(256).collect(),
            reason: reason.name().into(),
            detail,
            first_bytes: payload.iter().take(64).map(|b| format!("{b:02x}")).collect(),
            length: payload.len() as u64,
        })
    }

    /// The link's counts now: one entry per robot's pose source (samples taken, sequence
    /// gaps, publishers replaced) and per velocity topic (commands published).
    pub fn link_counts(&self, silent: &[bool]) -> LinkCounts {
        let refused = self.rejected.values().sum();
        let mut devices = Vec::new();
        for (i, r) in self.robots.iter().enumerate() {
            devices
                .push(DeviceCounts { silent: silent.get(i).copied().unwrap_or(false), ..r.counts.clone() });
            devices.push(DeviceCounts { sent: r.published, ..zero_counts(&r.cmd_topic) });
        }
        LinkCounts {
            at_ns: self.clock.now_ns(),
            received: self.received,
            accepted: self.accepted,
            refused,
            kernel_dropped: Some(self.bus.dropped()),
            devices,
        }
    }
}
