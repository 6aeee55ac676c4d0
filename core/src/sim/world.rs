//! The simulated world as a [`World`]: the devices ([`Devices`]) moved by a discrete-event
//! queue on integer nanoseconds, in a fixed order (time, then kind, then insertion). It
//! records what the world produces — true poses every Δ, the wireless channel's events,
//! camera measurements as they reach the Centre, and Centre outputs as they leave.

use super::devices::Devices;
use crate::config::Config;
use crate::controller::centre::{Emitted, Output};
use crate::controller::trajectory::Formation;
use crate::driver::{Horizon, Step, World};
use crate::sink::{Sink, SinkError};
use formlog_schemas::{CameraMeasurement, Message, NetworkEvent, NetworkMessageKind, RobotId};
use std::cmp::Reverse;
use std::collections::BinaryHeap;

/// World events, in their tie-break order at equal times (the Centre's tick comes between
/// [`Event::Emit`] and [`Event::Truth`]: measurements arriving at a tick's instant are
/// handed over first, the truth is sampled after the decision).
#[derive(Debug, Clone, PartialEq)]
enum Event {
    /// A robot applies a command it received.
    Apply { robot: RobotId, v: f64, omega: f64 },
    /// A camera acquires a robot for a request.
    Acquire { robot: RobotId, request_id: u64 },
    /// A camera's measurement is ready to send.
    CameraReady { measurement: Box<CameraMeasurement> },
    /// A measurement reaches the Centre.
    MeasurementArrives { measurement: Box<CameraMeasurement>, sent_ns: u64 },
    /// A request reaches the cameras.
    RequestArrives { request_id: u64, robots: Vec<RobotId>, acquire_at_ns: u64 },
    /// Centre outputs leave the Centre (one decision's, in order).
    Emit { outputs: Vec<Output> },
    /// The world's truth is sampled.
    Truth,
}

/// Where the Centre's tick falls in the order of events at one instant.
const TICK_PRIORITY: u8 = 7;

impl Event {
    fn priority(&self) -> u8 {
        match self {
            Event::Apply { .. } => 1,
            Event::Acquire { .. } => 2,
            Event::CameraReady { .. } => 3,
            Event::MeasurementArrives { .. } => 4,
            Event::RequestArrives { .. } => 5,
            Event::Emit { .. } => 6,
            Event::Truth => 8,
        }
    }
}

/// A queued event; ordered by (time, kind, sequence) only, packed into one integer (time
/// in the high 64 bits, then the kind's 8, then a 56-bit sequence) so that the queue's
/// many comparisons are one each.
struct Queued {
    key: u128,
    event: Event,
}

impl Queued {
    fn key(t: u64, priority: u8, seq: u64) -> u128 {
        debug_assert!(seq < 1 << 56, "a run queues fewer than 2^56 events");
        (u128::from(t) << 64) | (u128::from(priority) << 56) | u128::from(seq)
    }
    fn time(&self) -> u64 {
        (self.key >> 64) as u64
    }
    fn priority(&self) -> u8 {
        (self.key >> 56) as u8
    }
}

impl PartialEq for Queued {
    fn eq(&self, other: &Self) -> bool {
        self.key == other.key
    }
}
impl Eq for Queued {}
impl PartialOrd for Queued {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for Queued {
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        self.key.cmp(&other.key)
    }
}

/// The simulated world of one run.
pub struct SimWorld {
    devices: Devices,
    formation: Formation,
    heap: BinaryHeap<Reverse<Queued>>,
    seq: u64,
    now: u64,
    delta: u64,
    /// The last grid instant a stop request was checked at.
    checked_stop_at: Option<u64>,
}

impl SimWorld {
    /// The world of a validated config at t = 0: robots at rest at their initial poses.
    pub fn new(cfg: &Config) -> Self {
        let mut world = SimWorld {
            devices: Devices::new(cfg),
            formation: Formation::new(&cfg.path, &cfg.robots),
            heap: BinaryHeap::new(),
            seq: 0,
            now: 0,
            delta: cfg.delta_ns(),
            checked_stop_at: None,
        };
        world.push(0, Event::Truth);
        world
    }

    fn push(&mut self, t: u64, event: Event) {
        self.seq += 1;
        let key = Queued::key(t, event.priority(), self.seq);
        self.heap.push(Reverse(Queued { key, event }));
    }

    /// True when the next event comes before the horizon.
    fn before(&self, horizon: Horizon) -> bool {
        let Some(Reverse(next)) = self.heap.peek() else { return false };
        match horizon {
            Horizon::Tick(t) => next.time() < t || (next.time() == t && next.priority() < TICK_PRIORITY),
            Horizon::End(t) => next.time() < t,
        }
    }

    /// A stop request ends the run at a grid instant, before anything of that instant.
    fn stop_requested(&mut self, t: u64, sink: &dyn Sink) -> bool {
        if !t.is_multiple_of(self.delta) || self.checked_stop_at == Some(t) {
            return false;
        }
        self.checked_stop_at = Some(t);
        sink.should_stop()
    }

    /// Puts outputs leaving now on the wire and in the record.
    fn emit(&mut self, outputs: Vec<Output>, sink: &mut dyn Sink) -> Result<(), SinkError> {
        let now = self.now;
        for output in outputs {
            // What crosses the network: its kind, robot, the instant its draw is for, and
            // what happens on delivery (not before `not_before`: a command waits for t_r).
            let (kind, robot_id, about_ns, not_before, delivered) = match &output {
                Output::Request(r) => {
                    let arrives = Event::RequestArrives {
                        request_id: r.request_id,
                        robots: r.robot_ids.clone(),
                        acquire_at_ns: r.acquire_at_ns,
                    };
                    (NetworkMessageKind::Request, r.robot_ids[0], r.for_update_at_ns, 0, arrives)
                }
                Output::Command(c) => {
                    let apply = Event::Apply { robot: c.robot_id, v: c.v, omega: c.omega };
                    (NetworkMessageKind::Command, c.robot_id, c.effective_at_ns, c.apply_at_ns, apply)
                }
                Output::Telemetry(_) => {
                    sink.record(now, now, &output.into_message())?;
                    continue;
                }
            };
            let tx = self.devices.transmit(kind, robot_id, now, about_ns);
            if let Some(at) = tx.delivered_at_ns {
                self.push(at.max(not_before), delivered);
            }
            sink.record(now, now, &output.into_message())?;
            let event = NetworkEvent {
                kind,
                message_id: tx.message_id,
                robot_id,
                sent_at_ns: now,
                delivered_at_ns: tx.delivered_at_ns,
            };
            sink.record(now, now, &Message::NetworkEvent(event))?;
        }
        Ok(())
    }

    fn record_truth(&mut self, sink: &mut dyn Sink) -> Result<(), SinkError> {
        let now = self.now;
        self.devices.advance_to(now);
        for (i, r) in self.devices.robots().iter().enumerate() {
            let m = Message::TruePose(r.true_pose(i, now, self.formation.reference(i, now)));
            sink.record(now, now, &m)?;
        }
        sink.progress(now);
        self.push(now + self.delta, Event::Truth);
        Ok(())
    }

    /// Runs one event; a measurement reaching the Centre is returned to be handed over.
    fn process(&mut self, event: Event, sink: &mut dyn Sink) -> Result<Option<CameraMeasurement>, SinkError> {
        let now = self.now;
        match event {
            Event::Truth => self.record_truth(sink)?,
            Event::Emit { outputs } => self.emit(outputs, sink)?,
            Event::RequestArrives { request_id, robots, acquire_at_ns } => {
                for robot in robots {
                    self.push(acquire_at_ns.max(now), Event::Acquire { robot, request_id });
                }
            }
            Event::Acquire { robot, request_id } => {
                self.devices.advance_to(now);
                if let Some((camera_id, pose, ready)) = self.devices.measure(robot.index()) {
                    let m = CameraMeasurement {
                        camera_id,
                        robot_id: robot,
                        request_id,
                        acquired_at_ns: now,
                        pose,
                    };
                    self.push(ready, Event::CameraReady { measurement: Box::new(m) });
                }
            }
            Event::CameraReady { measurement } => {
                let kind = NetworkMessageKind::Measurement;
                let tx = self.devices.transmit(kind, measurement.robot_id, now, measurement.acquired_at_ns);
                let event = NetworkEvent {
                    kind,
                    message_id: tx.message_id,
                    robot_id: measurement.robot_id,
                    sent_at_ns: now,
                    delivered_at_ns: tx.delivered_at_ns,
                };
                sink.record(now, now, &Message::NetworkEvent(event))?;
                if let Some(at) = tx.delivered_at_ns {
                    self.push(at, Event::MeasurementArrives { measurement, sent_ns: now });
                }
            }
            Event::MeasurementArrives { measurement, sent_ns } => {
                sink.record(now, sent_ns, &Message::CameraMeasurement((*measurement).clone()))?;
                return Ok(Some(*measurement));
            }
            Event::Apply { robot, v, omega } => {
                self.devices.advance_to(now);
                self.devices.apply_command(robot.index(), v, omega);
            }
        }
        Ok(None)
    }

    fn leave(&mut self, at_ns: u64, outputs: Vec<Output>, sink: &mut dyn Sink) -> Result<(), SinkError> {
        if at_ns <= self.now {
            self.emit(outputs, sink)
        } else {
            self.push(at_ns, Event::Emit { outputs });
            Ok(())
        }
    }
}

impl World for SimWorld {
    fn advance(&mut self, horizon: Horizon, sink: &mut dyn Sink) -> Result<Step, SinkError> {
        while self.before(horizon) {
            let t = self.heap.peek().expect("checked").0.time();
            if self.stop_requested(t, sink) {
                return Ok(Step::Stopped { at_ns: t });
            }
            let Reverse(queued) = self.heap.pop().expect("checked");
            self.now = queued.time();
            let event = queued.event;
            if let Some(measurement) = self.process(event, sink)? {
                return Ok(Step::Arrival { at_ns: self.now, measurement });
            }
        }
        let at_ns = horizon.at_ns();
        if self.stop_requested(at_ns, sink) {
            return Ok(Step::Stopped { at_ns });
        }
        self.now = self.now.max(at_ns);
        Ok(Step::Reached { at_ns })
    }

    fn send(&mut self, outputs: Vec<Emitted>, sink: &mut dyn Sink) -> Result<(), SinkError> {
        // One batch per emission instant, in order: a batch leaves whole before anything it
        // causes. Outputs leaving now (a correction on a measurement's arrival, a decision
        // when τ_c = 0) go out at once.
        let mut batch: Vec<Output> = Vec::with_capacity(outputs.len());
        let mut batch_at = None;
        for Emitted { at_ns, output } in outputs {
            if let Some(t) = batch_at.filter(|t| *t != at_ns) {
                self.leave(t, std::mem::take(&mut batch), sink)?;
            }
            batch_at = Some(at_ns);
            batch.push(output);
        }
        match batch_at {
            Some(t) => self.leave(t, batch, sink),
            None => Ok(()),
        }
    }
}
