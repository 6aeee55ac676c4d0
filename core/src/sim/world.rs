//! The simulated world as a [`World`]: the device [`Engine`] (the devices moved by a
//! discrete-event queue on integer nanoseconds, in its one order: time, kind, insertion)
//! with the simulated wireless channel and the Centre's outputs added to it. It
//! records what the world produces — true poses every Δ, the wireless channel's events,
//! camera measurements as they reach the Centre, and Centre outputs as they leave.

use super::devices::Devices;
use super::engine::{self, Engine, Kind};
use crate::config::Config;
use crate::controller::centre::{Emitted, Output};
use crate::controller::trajectory::Formation;
use crate::runtime::{Ctx, Horizon, Step, World};
use crate::sink::SinkError;
use formlog_schemas::{CameraMeasurement, Message, NetworkEvent, NetworkMessageKind, RobotId};

/// The simulated world's events (their order at equal times: [`Kind`]).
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

impl engine::Event for Event {
    fn kind(&self) -> Kind {
        match self {
            Event::Apply { .. } => Kind::Apply,
            Event::Acquire { .. } => Kind::Acquire,
            Event::CameraReady { .. } => Kind::CameraReady,
            Event::MeasurementArrives { .. } => Kind::MeasurementArrives,
            Event::RequestArrives { .. } => Kind::RequestArrives,
            Event::Emit { .. } => Kind::Emit,
            Event::Truth => Kind::Truth,
        }
    }
}

/// The simulated world of one run.
pub struct SimWorld {
    engine: Engine<Event>,
    formation: Formation,
    now: u64,
    delta: u64,
    /// The last grid instant the runtime was consulted at (stop, clock, progress).
    consulted_at: Option<u64>,
}

impl SimWorld {
    /// The world of a validated config at t = 0: robots at rest at their initial poses.
    pub fn new(cfg: &Config) -> Self {
        let mut world = SimWorld {
            engine: Engine::new(Devices::new(cfg)),
            formation: Formation::new(&cfg.path, &cfg.robots),
            now: 0,
            delta: cfg.delta_ns(),
            consulted_at: None,
        };
        world.push(0, Event::Truth);
        world
    }

    fn push(&mut self, t: u64, event: Event) {
        self.engine.push(t, event);
    }

    /// The time of the next event when it comes before the horizon.
    fn next_before(&self, horizon: Horizon) -> Option<u64> {
        let (time, kind) = self.engine.next()?;
        let before = match horizon {
            Horizon::Tick(t) => time < t || (time == t && kind < Kind::Tick),
            Horizon::End(t) => time < t,
        };
        before.then_some(time)
    }

    /// At each grid instant, before anything of that instant: a stop request ends the run
    /// there; otherwise the clock is waited on (a paced run keeps to the wall clock) and
    /// the observer told. True when the run stops at `t`.
    fn stop_at_grid_instant(&mut self, t: u64, ctx: &mut Ctx<'_, '_>) -> bool {
        if !t.is_multiple_of(self.delta) || self.consulted_at == Some(t) {
            return false;
        }
        self.consulted_at = Some(t);
        if ctx.rt.stop_requested() || !ctx.rt.wait_until(t) {
            return true;
        }
        ctx.rt.progress(t);
        false
    }

    /// Puts outputs leaving now on the wire and in the record.
    fn emit(&mut self, outputs: Vec<Output>, ctx: &mut Ctx<'_, '_>) -> Result<(), SinkError> {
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
                    ctx.output_left(now, output)?;
                    continue;
                }
            };
            let tx = self.engine.transmit(kind, robot_id, now, about_ns);
            if let Some(at) = tx.delivered_at_ns {
                self.push(at.max(not_before), delivered);
            }
            ctx.output_left(now, output)?;
            let event = NetworkEvent {
                kind,
                message_id: tx.message_id,
                robot_id,
                sent_at_ns: now,
                delivered_at_ns: tx.delivered_at_ns,
            };
            ctx.record(now, now, &Message::NetworkEvent(event))?;
        }
        Ok(())
    }

    fn record_truth(&mut self, ctx: &mut Ctx<'_, '_>) -> Result<(), SinkError> {
        let now = self.now;
        for (i, r) in self.engine.sample(now).iter().enumerate() {
            let m = Message::TruePose(r.true_pose(i, now, self.formation.reference(i, now)));
            ctx.record(now, now, &m)?;
        }
        self.push(now + self.delta, Event::Truth);
        Ok(())
    }

    /// Runs one event; a measurement reaching the Centre is returned to be handed over.
    fn process(
        &mut self,
        event: Event,
        ctx: &mut Ctx<'_, '_>,
    ) -> Result<Option<CameraMeasurement>, SinkError> {
        let now = self.now;
        match event {
            Event::Truth => self.record_truth(ctx)?,
            Event::Emit { outputs } => self.emit(outputs, ctx)?,
            Event::RequestArrives { request_id, robots, acquire_at_ns } => {
                for robot in robots {
                    self.push(acquire_at_ns.max(now), Event::Acquire { robot, request_id });
                }
            }
            Event::Acquire { robot, request_id } => {
                if let Some((camera_id, pose, ready)) = self.engine.acquire(now, robot.index()) {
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
                let tx = self.engine.transmit(kind, measurement.robot_id, now, measurement.acquired_at_ns);
                let event = NetworkEvent {
                    kind,
                    message_id: tx.message_id,
                    robot_id: measurement.robot_id,
                    sent_at_ns: now,
                    delivered_at_ns: tx.delivered_at_ns,
                };
                ctx.record(now, now, &Message::NetworkEvent(event))?;
                if let Some(at) = tx.delivered_at_ns {
                    self.push(at, Event::MeasurementArrives { measurement, sent_ns: now });
                }
            }
            Event::MeasurementArrives { measurement, sent_ns } => {
                ctx.record(now, sent_ns, &Message::CameraMeasurement((*measurement).clone()))?;
                return Ok(Some(*measurement));
            }
            Event::Apply { robot, v, omega } => self.engine.apply(now, robot.index(), v, omega),
        }
        Ok(None)
    }

    fn leave(&mut self, at_ns: u64, outputs: Vec<Output>, ctx: &mut Ctx<'_, '_>) -> Result<(), SinkError> {
        if at_ns <= self.now {
            self.emit(outputs, ctx)
        } else {
            self.push(at_ns, Event::Emit { outputs });
            Ok(())
        }
    }
}

impl World for SimWorld {
    fn advance(&mut self, horizon: Horizon, ctx: &mut Ctx<'_, '_>) -> Result<Step, SinkError> {
        while let Some(t) = self.next_before(horizon) {
            if self.stop_at_grid_instant(t, ctx) {
                return Ok(Step::Stopped { at_ns: t });
            }
            let (t, event) = self.engine.pop().expect("peeked");
            self.now = t;
            if let Some(measurement) = self.process(event, ctx)? {
                return Ok(Step::Arrival { at_ns: self.now, measurement });
            }
        }
        let at_ns = horizon.at_ns();
        if self.stop_at_grid_instant(at_ns, ctx) {
            return Ok(Step::Stopped { at_ns });
        }
        self.now = self.now.max(at_ns);
        Ok(Step::Reached { at_ns })
    }

    fn send(&mut self, outputs: Vec<Emitted>, ctx: &mut Ctx<'_, '_>) -> Result<(), SinkError> {
        // One batch per emission instant, in order: a batch leaves whole before anything it
        // causes. Outputs leaving now (a correction on a measurement's arrival, a decision
        // when τ_c = 0) go out at once.
        let mut batch: Vec<Output> = Vec::with_capacity(outputs.len());
        let mut batch_at = None;
        for Emitted { at_ns, output } in outputs {
            if let Some(t) = batch_at.filter(|t| *t != at_ns) {
                self.leave(t, std::mem::take(&mut batch), ctx)?;
            }
            batch_at = Some(at_ns);
            batch.push(output);
        }
        match batch_at {
            Some(t) => self.leave(t, batch, ctx),
            None => Ok(()),
        }
    }
}
