//! The discrete-event engine: moves events between the simulated world and the Centre in
//! a fixed order (time, then kind, then sequence) on integer nanoseconds, and hands every
//! message to a [`Sink`] (a recorder, a progress display) and to the metrics.

use crate::analysis::metrics::{MetricsAccumulator, RunMetrics};
use crate::config::Config;
use crate::controller::centre::{Centre, Emitted};
use crate::controller::control::errors;
use crate::controller::trigger::Strategy;
use crate::sim::world::SimWorld;
use formlog_schemas::{
    CameraMeasurement, MeasurementRequest, Message, NetworkEvent, NetworkMessageKind, TruePose,
};
use std::cmp::Reverse;
use std::collections::BinaryHeap;

/// Where the engine's messages go. `log_time` is when the Centre received or emitted the
/// message (simulated time); `publish_time` the sender's stamp.
pub trait Sink {
    /// Takes one message.
    fn record(&mut self, log_time_ns: u64, publish_time_ns: u64, message: &Message) -> Result<(), SinkError>;
    /// Simulated time reached `now_ns` (called once per Δ); for progress displays.
    fn progress(&mut self, _now_ns: u64) {}
    /// False when the sink only wants the Centre's messages (replay without output skips
    /// decoding the world's).
    fn wants_world(&self) -> bool {
        true
    }
    /// True to stop the run early (Ctrl-C); checked at every grid instant, the run then
    /// ends before that instant as if its duration were reached.
    fn should_stop(&self) -> bool {
        false
    }
}

/// A sink that keeps nothing.
pub struct NullSink;

impl Sink for NullSink {
    fn record(&mut self, _: u64, _: u64, _: &Message) -> Result<(), SinkError> {
        Ok(())
    }
    fn wants_world(&self) -> bool {
        false
    }
}

/// A sink failed (for example, the disk is full).
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct SinkError(pub String);

/// What a run produced.
#[derive(Debug, Clone, PartialEq)]
pub struct RunOutcome {
    /// The metrics of the run.
    pub metrics: RunMetrics,
    /// The run covered [0, end_ns): the duration unless stopped, ns.
    pub end_ns: u64,
    /// True when the sink asked to stop early.
    pub interrupted: bool,
}

/// Engine events, in their tie-break order at equal times.
#[derive(Debug, Clone, PartialEq)]
enum Event {
    /// The run starts: the Centre sends its first requests.
    Start,
    /// A robot applies a command it received.
    Apply { robot: usize, v: f64, omega: f64 },
    /// A camera acquires a robot for a request.
    Acquire { robot: usize, request_id: u64 },
    /// A camera's measurement is ready to send.
    CameraReady { measurement: Box<CameraMeasurement> },
    /// A measurement reaches the Centre.
    MeasurementArrives { measurement: Box<CameraMeasurement>, sent_ns: u64 },
    /// A request reaches the cameras.
    RequestArrives { request: Box<MeasurementRequest> },
    /// Centre outputs leave the Centre (one decision's, in order).
    Emit { messages: Vec<Message> },
    /// The Centre's clock reaches a grid instant.
    Tick,
    /// The world's truth is sampled.
    Truth,
}

impl Event {
    fn priority(&self) -> u8 {
        match self {
            Event::Start => 0,
            Event::Apply { .. } => 1,
            Event::Acquire { .. } => 2,
            Event::CameraReady { .. } => 3,
            Event::MeasurementArrives { .. } => 4,
            Event::RequestArrives { .. } => 5,
            Event::Emit { .. } => 6,
            Event::Tick => 7,
            Event::Truth => 8,
        }
    }
}

/// A queued event; ordered by (time, kind, sequence) only.
struct Queued {
    key: (u64, u8, u64),
    event: Event,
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

/// The event queue: earliest first, then by kind, then in insertion order.
struct Queue {
    heap: BinaryHeap<Reverse<Queued>>,
    seq: u64,
}

impl Queue {
    fn new() -> Self {
        Queue { heap: BinaryHeap::new(), seq: 0 }
    }
    fn push(&mut self, t: u64, event: Event) {
        self.seq += 1;
        self.heap.push(Reverse(Queued { key: (t, event.priority(), self.seq), event }));
    }
    /// Queues Centre outputs, one event per emission instant (they keep their order).
    fn push_outputs(&mut self, outputs: Vec<Emitted>) {
        let mut batch: Vec<Message> = Vec::new();
        let mut at = None;
        for Emitted { at_ns, message } in outputs {
            if at.is_some_and(|t| t != at_ns) {
                self.push(at.expect("set"), Event::Emit { messages: std::mem::take(&mut batch) });
            }
            at = Some(at_ns);
            batch.push(message);
        }
        if let Some(t) = at {
            self.push(t, Event::Emit { messages: batch });
        }
    }

    fn pop(&mut self) -> Option<(u64, Event)> {
        self.heap.pop().map(|Reverse(q)| (q.key.0, q.event))
    }
}

/// Runs one simulated experiment of `cfg` with `strategy`, feeding every message to `sink`.
pub fn run(cfg: &Config, strategy: Strategy, sink: &mut dyn Sink) -> Result<RunOutcome, SinkError> {
    let mut centre = Centre::new(cfg, strategy);
    let mut world = SimWorld::new(cfg);
    let mut metrics = MetricsAccumulator::new();
    let mut queue = Queue::new();
    let delta = cfg.delta_ns();
    let end = cfg.duration_ns();
    let tau_r = cfg.ns(cfg.delays.tau_r);
    let out = |log: u64, publish: u64, m: Message, metrics: &mut MetricsAccumulator, sink: &mut dyn Sink| {
        metrics.add(&m);
        sink.record(log, publish, &m)
    };
    queue.push(0, Event::Start);
    queue.push(0, Event::Tick);
    queue.push(0, Event::Truth);
    let mut interrupted = false;
    let mut end_ns = end;
    let mut checked_stop_at = None;
    while let Some((now, event)) = queue.pop() {
        if now >= end {
            break;
        }
        // A stop request ends the run at a grid instant, before any event of that instant:
        // a run always covers [0, end_ns).
        if now % delta == 0 && checked_stop_at != Some(now) {
            checked_stop_at = Some(now);
            if sink.should_stop() {
                interrupted = true;
                end_ns = now;
                break;
            }
        }
        match event {
            Event::Start => queue.push_outputs(centre.start(now)),
            Event::Tick => {
                queue.push_outputs(centre.on_tick(now));
                queue.push(now + delta, Event::Tick);
            }
            Event::Truth => {
                world.advance_to(now);
                for (i, r) in world.robots().iter().enumerate() {
                    let reference = centre.formation().reference(i, now);
                    let m = Message::TruePose(TruePose {
                        robot_id: i as u32 + 1,
                        stamp_ns: now,
                        pose: r.pose,
                        v: r.v,
                        omega: r.omega,
                        reference,
                        distance_error: errors(r.pose, &reference).d,
                    });
                    out(now, now, m, &mut metrics, sink)?;
                }
                sink.progress(now);
                queue.push(now + delta, Event::Truth);
            }
            Event::Emit { messages } => {
                for message in messages {
                    let sent = match &message {
                        Message::MeasurementRequest(r) => {
                            Some((NetworkMessageKind::Request, r.robot_ids[0], r.for_update_at_ns))
                        }
                        Message::VelocityCommand(c) => {
                            Some((NetworkMessageKind::Command, c.robot_id, c.effective_at_ns))
                        }
                        _ => None,
                    };
                    if let Some((kind, robot_id, about_ns)) = sent {
                        let tx = world.transmit(kind, robot_id, now, about_ns);
                        if let Some(at) = tx.delivered_at_ns {
                            match &message {
                                Message::MeasurementRequest(r) => {
                                    queue.push(at, Event::RequestArrives { request: Box::new(r.clone()) })
                                }
                                Message::VelocityCommand(c) => {
                                    let apply = c.apply_at_ns.max(at);
                                    debug_assert!(c.apply_at_ns + tau_r == c.effective_at_ns);
                                    queue.push(
                                        apply,
                                        Event::Apply {
                                            robot: c.robot_id as usize - 1,
                                            v: c.v,
                                            omega: c.omega,
                                        },
                                    )
                                }
                                _ => unreachable!("only requests and commands cross the network"),
                            }
                        }
                        out(now, now, message, &mut metrics, sink)?;
                        let ev = NetworkEvent {
                            kind,
                            message_id: tx.message_id,
                            robot_id,
                            sent_at_ns: now,
                            delivered_at_ns: tx.delivered_at_ns,
                        };
                        out(now, now, Message::NetworkEvent(ev), &mut metrics, sink)?;
                    } else {
                        out(now, now, message, &mut metrics, sink)?;
                    }
                }
            }
            Event::RequestArrives { request } => {
                let at = request.acquire_at_ns.max(now);
                for &id in &request.robot_ids {
                    queue.push(at, Event::Acquire { robot: id as usize - 1, request_id: request.request_id });
                }
            }
            Event::Acquire { robot, request_id } => {
                world.advance_to(now);
                if let Some((camera_id, pose, ready)) = world.measure(robot) {
                    let measurement = CameraMeasurement {
                        camera_id,
                        robot_id: robot as u32 + 1,
                        request_id,
                        acquired_at_ns: now,
                        pose,
                    };
                    queue.push(ready, Event::CameraReady { measurement: Box::new(measurement) });
                }
            }
            Event::CameraReady { measurement } => {
                let tx = world.transmit(
                    NetworkMessageKind::Measurement,
                    measurement.robot_id,
                    now,
                    measurement.acquired_at_ns,
                );
                let ev = NetworkEvent {
                    kind: NetworkMessageKind::Measurement,
                    message_id: tx.message_id,
                    robot_id: measurement.robot_id,
                    sent_at_ns: now,
                    delivered_at_ns: tx.delivered_at_ns,
                };
                out(now, now, Message::NetworkEvent(ev), &mut metrics, sink)?;
                if let Some(at) = tx.delivered_at_ns {
                    queue.push(at, Event::MeasurementArrives { measurement, sent_ns: now });
                }
            }
            Event::MeasurementArrives { measurement, sent_ns } => {
                out(now, sent_ns, Message::CameraMeasurement((*measurement).clone()), &mut metrics, sink)?;
                for Emitted { at_ns, message } in centre.on_measurement(now, &measurement) {
                    debug_assert_eq!(at_ns, now);
                    out(at_ns, at_ns, message, &mut metrics, sink)?;
                }
            }
            Event::Apply { robot, v, omega } => {
                world.advance_to(now);
                world.apply_command(robot, v, omega);
            }
        }
    }
    Ok(RunOutcome { metrics: metrics.finish(), end_ns, interrupted })
}
