//! [`Ros2World`]: the [`World`] of a capture on a ROS 2 graph. Cameras stream; the Centre's
//! measurement requests are recorded as always, and each is answered by the first pose of
//! its robot acquired (header stamp) at or after the instant it asked for. Commands are
//! published the moment the Centre makes them. ROS 2 has no acks: on every way out every
//! robot is sent a stop, repeated for [`STOP_REPEAT_NS`].

use super::graph::Change;
use super::link::{Arrived, Ros2Link, TakenPose};
use super::names::EntityKind;
use crate::controller::centre::{Emitted, Output};
use crate::field::live::{stop_command, Lateness, ALL_SILENT_STOP_NS, COUNTS_INTERVAL_NS, SILENT_AFTER_NS};
use crate::field::realtime::Scheduling;
use crate::runtime::{Ctx, Horizon, Step, World};
use crate::sink::{Sink, SinkError};
use formlog_schemas::end::{DatagramCounts, FieldReport, RejectedCounts};
use formlog_schemas::{CameraMeasurement, MeasurementRequest, Message, RobotId};
use std::collections::VecDeque;
use std::time::Duration;

/// How long the stop is repeated on the way out, ns: ROS 2 has no acks, so a robot that
/// missed the first stop gets nine more.
pub const STOP_REPEAT_NS: u64 = 500_000_000;
/// The interval of the repeated stop, ns.
pub const STOP_EVERY_NS: u64 = 50_000_000;
/// The most requests a robot keeps waiting for a pose; an older one is dropped (its
/// camera has been silent long enough for the silence checks to speak).
pub const MAX_PENDING: usize = 64;
/// The longest a receive waits, so a stop request is seen promptly.
const POLL: Duration = Duration::from_millis(20);

/// A request waiting for its robot's pose.
#[derive(Debug, Clone, Copy)]
struct Pending {
    request_id: u64,
    acquire_at_ns: u64,
}

/// The world of a ROS 2 capture.
pub struct Ros2World {
    link: Ros2Link,
    /// How late each tick came.
    pub lateness: Lateness,
    /// Per robot (link order): requests waiting for a pose, oldest first.
    pending: Vec<VecDeque<Pending>>,
    /// Measurements ready for the Centre, in arrival order.
    ready: VecDeque<(u64, CameraMeasurement, Option<u64>)>,
    /// Per robot: silent now.
    quiet: Vec<bool>,
    /// Robots that were silent at some time (ids, once each).
    pub silent: Vec<u32>,
    /// Why the capture ended before its time.
    pub lost_devices: Option<String>,
    /// Requests dropped unanswered ([`MAX_PENDING`]).
    pub dropped_requests: u64,
    /// Poses that arrived after the run.
    pub after_end: u64,
    was_connected: bool,
    next_counts_ns: u64,
    ended: bool,
}

impl Ros2World {
    /// A world on a link whose graph is complete.
    pub fn new(link: Ros2Link) -> Self {
        let n = link.robots.len();
        Ros2World {
            link,
            lateness: Lateness::default(),
            pending: vec![VecDeque::new(); n],
            ready: VecDeque::new(),
            quiet: vec![false; n],
            silent: Vec::new(),
            lost_devices: None,
            dropped_requests: 0,
            after_end: 0,
            was_connected: true,
            next_counts_ns: 0,
            ended: false,
        }
    }

    /// The link (graph, counts).
    pub fn link(&self) -> &Ros2Link {
        &self.link
    }

    /// Run time now, ns.
    pub fn now_ns(&self) -> u64 {
        self.link.clock().now_ns()
    }

    /// What the capture reports in `formlog.end` (the same report as UDP's: samples for
    /// datagrams, no acks, no device clocks).
    pub fn report(
        &self,
        queue_high_water: usize,
        scheduling: &Scheduling,
        memory_locked: bool,
    ) -> FieldReport {
        let (published, _, accepted, dropped) = self.link.totals();
        let rejected = self.link.rejected();
        FieldReport {
            scheduling: scheduling.name(),
            memory_locked,
            datagrams: DatagramCounts { sent: published, accepted, kernel_dropped: Some(dropped) },
            tick_lateness_ns: self.lateness.summary(),
            queue_high_water: queue_high_water as u64,
            rejected: RejectedCounts {
                total: rejected.values().sum(),
                by_reason: rejected.iter().map(|(r, n)| (r.name().to_string(), *n)).collect(),
            },
            silent_robots: self.silent.clone(),
            unstopped_robots: Vec::new(),
            acks: 0,
            measurements_after_end: self.after_end,
            clocks: Vec::new(),
        }
    }

    fn record_counts(&mut self, sink: &mut dyn Sink) -> Result<(), SinkError> {
        let counts = self.link.link_counts(&self.quiet);
        sink.record(counts.at_ns, counts.at_ns, &Message::LinkCounts(counts))
    }

    /// Says a robot's pose falling silent or heard again, a router lost or back, and
    /// whether every pose source has been silent for [`ALL_SILENT_STOP_NS`].
    fn note_silent(&mut self, now: u64, ctx: &mut Ctx<'_, '_>) -> Result<(), SinkError> {
        let connected = self.link.connected();
        if connected != self.was_connected {
            self.was_connected = connected;
            ctx.rt.notice(if connected {
                "the zenoh router is back"
            } else {
                "the zenoh router is lost: no pose can arrive and no command leave"
            });
        }
        for i in 0..self.link.robots.len() {
            let r = &self.link.robots[i];
            let unheard = r.last_heard_ns.map_or(now, |t| now.saturating_sub(t));
            let quiet = unheard > SILENT_AFTER_NS;
            if quiet == self.quiet[i] {
                continue;
            }
            self.quiet[i] = quiet;
            let (_, pose_topic) = self.link.topics(i);
            let text = if quiet {
                format!(
                    "robot {}'s pose ({pose_topic}) silent: nothing for {:.1} s",
                    r.id,
                    unheard as f64 / 1e9
                )
            } else {
                format!("robot {}'s pose heard again", r.id)
            };
            if quiet && !self.silent.contains(&r.id) {
                self.silent.push(r.id);
            }
            ctx.rt.notice(&text);
            self.record_counts(ctx.out)?;
        }
        let all_lost = self
            .link
            .robots
            .iter()
            .all(|r| r.last_heard_ns.map_or(now, |t| now.saturating_sub(t)) > ALL_SILENT_STOP_NS);
        if all_lost && !self.link.robots.is_empty() {
            let why =
                if connected { "every pose source" } else { "the zenoh router lost and every pose source" };
            self.lost_devices = Some(format!(
                "{why} silent for over {} s: the cameras, the router or the network are down",
                ALL_SILENT_STOP_NS / 1_000_000_000
            ));
        }
        Ok(())
    }

    /// Says a graph change that matters: a robot's velocity topic losing its last
    /// subscriber, a pose topic gaining a second publisher, either gaining a wrong type.
    fn note_graph(&mut self, change: &Change, ctx: &mut Ctx<'_, '_>) {
        let Some(topic) = &change.entity.topic else { return };
        for i in 0..self.link.robots.len() {
            let (cmd, pose) = self.link.topics(i);
            let id = self.link.robots[i].id;
            let on = |t: &str| t.starts_with(&format!("{} (", topic.name));
            match change.entity.kind {
                EntityKind::Subscription if on(&cmd) => {
                    let (matched, _) = self.link.command_matched(i);
                    if !change.alive && !matched {
                        ctx.rt
                            .notice(&format!("robot {id}: {cmd} has no subscriber left: the robot vanished"));
                    } else if change.alive && topic.type_hash != self.link.robots[i].cmd_hash() {
                        ctx.rt.notice(&format!(
                            "robot {id}: a subscriber of {cmd} takes {} ({}), which formlog does not publish",
                            topic.type_name, topic.type_hash
                        ));
                    }
                }
                EntityKind::Publisher if on(&pose) && change.alive => {
                    let publishers = self.link.graph.on_topic(&topic.name, EntityKind::Publisher).count();
                    if publishers > 1 && !topic.name.ends_with("/tf") {
                        ctx.rt.notice(&format!(
                            "robot {id}: {pose} has {publishers} publishers; poses are taken from the first only"
                        ));
                    }
                }
                _ => {}
            }
        }
    }

    /// Requests waiting for `p`'s robot that its pose answers, as measurements.
    fn answer(&mut self, p: TakenPose) {
        let robot = &self.link.robots[p.robot];
        let (id, camera) = (robot.id, robot.camera);
        let queue = &mut self.pending[p.robot];
        while let Some(req) = queue.front().copied() {
            if p.acquired_ns < req.acquire_at_ns {
                break;
            }
            queue.pop_front();
            let m = CameraMeasurement {
                camera_id: camera,
                robot_id: RobotId::try_from(id).expect("ids from 1"),
                request_id: req.request_id,
                acquired_at_ns: p.acquired_ns,
                pose: p.pose,
            };
            self.ready.push_back((p.at_ns, m, p.sent_ns));
        }
    }

    fn request(&mut self, r: &MeasurementRequest) {
        for robot in &r.robot_ids {
            let Some(i) = self.link.robots.iter().position(|e| e.id == robot.get()) else { continue };
            let queue = &mut self.pending[i];
            if queue.len() >= MAX_PENDING {
                queue.pop_front();
                self.dropped_requests += 1;
            }
            queue.push_back(Pending { request_id: r.request_id, acquire_at_ns: r.acquire_at_ns });
        }
    }

    fn poll(&mut self, wait: Duration, ctx: &mut Ctx<'_, '_>) -> Result<(), SinkError> {
        match self.link.receive(wait) {
            Arrived::Idle | Arrived::Counted | Arrived::Refused(None) => {}
            Arrived::Refused(Some(r)) => ctx.record(r.at_ns, r.at_ns, &Message::RejectedDatagram(r))?,
            Arrived::Graph(change) => self.note_graph(&change, ctx),
            Arrived::Poses(poses) if self.ended => self.after_end += poses.len() as u64,
            Arrived::Poses(poses) => poses.into_iter().for_each(|p| self.answer(p)),
        }
        Ok(())
    }

    /// Publishes a stop to every robot every [`STOP_EVERY_NS`] for [`STOP_REPEAT_NS`], each
    /// recorded like any command; then records the final counts. Recording may fail (that
    /// may be why we stop): the robots are stopped regardless.
    pub fn stop_robots(&mut self, sink: &mut dyn Sink) {
        self.ended = true;
        let until = self.now_ns() + STOP_REPEAT_NS;
        loop {
            for i in 0..self.link.robots.len() {
                let (left, _) = self.link.command(i, 0.0, 0.0, self.now_ns());
                let stop = stop_command(self.link.robots[i].id, left);
                let _ = sink.record(left, left, &Message::VelocityCommand(stop));
            }
            let next = self.now_ns() + STOP_EVERY_NS;
            if next >= until {
                break;
            }
            while self.now_ns() < next {
                if let Arrived::Poses(p) = self.link.receive(Duration::from_nanos(next - self.now_ns())) {
                    self.after_end += p.len() as u64;
                }
            }
        }
        let _ = self.record_counts(sink);
    }
}

impl World for Ros2World {
    fn advance(&mut self, horizon: Horizon, ctx: &mut Ctx<'_, '_>) -> Result<Step, SinkError> {
        loop {
            if let Some((at_ns, m, sent)) = self.ready.pop_front() {
                ctx.record(at_ns, sent.unwrap_or(at_ns), &Message::CameraMeasurement(m.clone()))?;
                return Ok(Step::Arrival { at_ns, measurement: m });
            }
            let now = self.now_ns();
            if ctx.rt.stop_requested() {
                return Ok(Step::Stopped { at_ns: now });
            }
            self.note_silent(now, ctx)?;
            if self.lost_devices.is_some() {
                return Ok(Step::Stopped { at_ns: now });
            }
            if now >= self.next_counts_ns {
                self.record_counts(ctx.out)?;
                self.next_counts_ns = now + COUNTS_INTERVAL_NS;
            }
            if now >= horizon.at_ns() {
                if let Horizon::Tick(due) = horizon {
                    self.lateness.push(now - due);
                }
                ctx.rt.progress(now);
                return Ok(Step::Reached { at_ns: now });
            }
            let wait = Duration::from_nanos(horizon.at_ns() - now).min(POLL);
            self.poll(wait, ctx)?;
        }
    }

    /// Requests are recorded (the cameras stream; a request waits for its pose);
    /// commands are published at once and logged when handed to the bus.
    fn send(&mut self, outputs: Vec<Emitted>, ctx: &mut Ctx<'_, '_>) -> Result<(), SinkError> {
        for e in outputs {
            let left = match &e.output {
                Output::Request(r) => {
                    self.request(r);
                    self.link.request(r);
                    self.now_ns()
                }
                Output::Command(c) => match self.link.robots.iter().position(|r| r.id == c.robot_id.get()) {
                    Some(i) => self.link.command(i, c.v, c.omega, c.apply_at_ns).0,
                    None => self.now_ns(),
                },
                Output::Telemetry(_) => self.now_ns(),
            };
            ctx.output_left(left, e.output)?;
        }
        Ok(())
    }
}

impl std::fmt::Debug for Ros2World {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Ros2World").field("totals", &self.link.totals()).finish()
    }
}
