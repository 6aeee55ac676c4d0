//! Every float a message carries, visited by hand: the run guard's fast path
//! ([`crate::finite`]). The guard sees every message of every run, and a visit by field is
//! a few instructions where a walk through serde costs a couple of hundred. Each visit
//! destructures its type with every field named, so a field added to a message does not
//! compile until it is visited or named as holding no float; a test counts the floats
//! against serde's walk.

use formlog_schemas::{
    CameraMeasurement, CentreInput, ClockSample, CommandAck, LinkCounts, MeasurementRequest, Message,
    NetworkEvent, Pose2D, Reference, ReferenceState, RejectedDatagram, RejectedInput, TriggerDecision,
    TruePose, UkfState, VelocityCommand,
};

/// A type whose floats can be visited.
pub(crate) trait Floats {
    /// Calls `f` with every float of the value.
    fn floats(&self, f: &mut impl FnMut(f64));
}

/// True when every float of the message is finite.
pub(crate) fn all_finite(m: &Message) -> bool {
    let mut finite = true;
    m.floats(&mut |v| finite &= v.is_finite());
    finite
}

impl Floats for Pose2D {
    fn floats(&self, f: &mut impl FnMut(f64)) {
        let Pose2D { x, y, theta } = self;
        [*x, *y, *theta].into_iter().for_each(f);
    }
}

impl Floats for ReferenceState {
    fn floats(&self, f: &mut impl FnMut(f64)) {
        let ReferenceState { x, y, theta, v, omega } = self;
        [*x, *y, *theta, *v, *omega].into_iter().for_each(f);
    }
}

impl Floats for CameraMeasurement {
    fn floats(&self, f: &mut impl FnMut(f64)) {
        let CameraMeasurement { camera_id: _, robot_id: _, request_id: _, acquired_at_ns: _, pose } = self;
        pose.floats(f);
    }
}

impl Floats for UkfState {
    fn floats(&self, f: &mut impl FnMut(f64)) {
        let UkfState { robot_id: _, stamp_ns: _, phase: _, mean, covariance, fallback: _ } = self;
        mean.floats(f);
        covariance.iter().copied().for_each(f);
    }
}

impl Floats for TriggerDecision {
    fn floats(&self, f: &mut impl FnMut(f64)) {
        let TriggerDecision {
            strategy: _,
            robot_ids: _,
            t_ns: _,
            next_t_ns: _,
            reason: _,
            next_reason: _,
            threshold,
            lyapunov,
            predicted_next_lyapunov,
            measured: _,
        } = self;
        [*threshold, *lyapunov, *predicted_next_lyapunov].into_iter().for_each(f);
    }
}

impl Floats for VelocityCommand {
    fn floats(&self, f: &mut impl FnMut(f64)) {
        let VelocityCommand {
            robot_id: _,
            v,
            omega,
            effective_at_ns: _,
            apply_at_ns: _,
            state,
            reference,
            hold: _,
            stop: _,
        } = self;
        [*v, *omega].into_iter().for_each(&mut *f);
        state.floats(f);
        reference.floats(f);
    }
}

impl Floats for Reference {
    fn floats(&self, f: &mut impl FnMut(f64)) {
        let Reference { robot_id: _, stamp_ns: _, reference } = self;
        reference.floats(f);
    }
}

impl Floats for TruePose {
    fn floats(&self, f: &mut impl FnMut(f64)) {
        let TruePose { robot_id: _, stamp_ns: _, pose, v, omega, reference, distance_error } = self;
        pose.floats(f);
        [*v, *omega].into_iter().for_each(&mut *f);
        reference.floats(f);
        f(*distance_error);
    }
}

impl Floats for CentreInput {
    fn floats(&self, f: &mut impl FnMut(f64)) {
        let CentreInput { seq: _, at_ns: _, kind: _, late_ns: _, measurement } = self;
        if let Some(m) = measurement {
            m.floats(f);
        }
    }
}

/// Messages without a float: named field by field all the same, so that one added later
/// has to be looked at here.
impl Floats for MeasurementRequest {
    fn floats(&self, _: &mut impl FnMut(f64)) {
        let MeasurementRequest { request_id: _, robot_ids: _, acquire_at_ns: _, for_update_at_ns: _ } = self;
    }
}

impl Floats for NetworkEvent {
    fn floats(&self, _: &mut impl FnMut(f64)) {
        let NetworkEvent { kind: _, message_id: _, robot_id: _, sent_at_ns: _, delivered_at_ns: _ } = self;
    }
}

impl Floats for RejectedInput {
    fn floats(&self, _: &mut impl FnMut(f64)) {
        let RejectedInput { at_ns: _, kind: _, reason: _, implausible: _ } = self;
    }
}

impl Floats for RejectedDatagram {
    fn floats(&self, _: &mut impl FnMut(f64)) {
        let RejectedDatagram { at_ns: _, sender: _, reason: _, detail: _, first_bytes: _, length: _ } = self;
    }
}

impl Floats for CommandAck {
    fn floats(&self, _: &mut impl FnMut(f64)) {
        let CommandAck {
            robot_id: _,
            command_seq: _,
            stop: _,
            sent_at_ns: _,
            apply_at_ns: _,
            received_at_ns: _,
            applied_at_ns: _,
            acked_at_ns: _,
        } = self;
    }
}

impl Floats for ClockSample {
    fn floats(&self, _: &mut impl FnMut(f64)) {
        let ClockSample {
            device: _,
            ping_seq: _,
            sent_ns: _,
            device_received_ns: _,
            device_sent_ns: _,
            received_ns: _,
            round_trip_ns: _,
            offset_ns: _,
        } = self;
    }
}

impl Floats for LinkCounts {
    fn floats(&self, _: &mut impl FnMut(f64)) {
        let LinkCounts { at_ns: _, received: _, accepted: _, refused: _, kernel_dropped: _, devices: _ } =
            self;
    }
}

impl Floats for Message {
    fn floats(&self, f: &mut impl FnMut(f64)) {
        match self {
            Message::CameraMeasurement(x) => x.floats(f),
            Message::MeasurementRequest(x) => x.floats(f),
            Message::UkfState(x) => x.floats(f),
            Message::TriggerDecision(x) => x.floats(f),
            Message::VelocityCommand(x) => x.floats(f),
            Message::Reference(x) => x.floats(f),
            Message::TruePose(x) => x.floats(f),
            Message::NetworkEvent(x) => x.floats(f),
            Message::CentreInput(x) => x.floats(f),
            Message::RejectedInput(x) => x.floats(f),
            Message::RejectedDatagram(x) => x.floats(f),
            Message::CommandAck(x) => x.floats(f),
            Message::ClockSample(x) => x.floats(f),
            Message::LinkCounts(x) => x.floats(f),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sink::{Sink, SinkError};
    use crate::{config, Strategy};
    use formlog_schemas::{InputKind, MessageKind, RobotId};
    use serde_json::Value;
    use std::collections::BTreeSet;

    /// Every message of a short lossy periodic run.
    struct Keep(Vec<Message>);

    impl Sink for Keep {
        fn record(&mut self, _: u64, _: u64, m: &Message) -> Result<(), SinkError> {
            self.0.push(m.clone());
            Ok(())
        }
    }

    /// The floats serde writes (JSON keeps a float a float, even an integral one), as bit
    /// patterns in order: a float visited twice and another missed do not cancel out.
    fn serde_floats(v: &Value, out: &mut Vec<u64>) {
        match v {
            Value::Number(n) if n.is_f64() => out.push(n.as_f64().unwrap().to_bits()),
            Value::Array(a) => a.iter().for_each(|v| serde_floats(v, out)),
            Value::Object(o) => o.values().for_each(|v| serde_floats(v, out)),
            _ => {}
        }
    }

    fn sorted(mut bits: Vec<u64>) -> Vec<u64> {
        bits.sort_unstable();
        bits
    }

    fn visited(m: &Message) -> Vec<u64> {
        let mut bits = Vec::new();
        m.floats(&mut |v| bits.push(v.to_bits()));
        sorted(bits)
    }

    #[test]
    fn every_float_serde_writes_is_visited() {
        let cfg = config::load("paper-lab", &["run.duration=1".into(), "world.loss=0.2".into()]).unwrap();
        let mut keep = Keep(Vec::new());
        crate::run(&cfg, Strategy::Periodic, &mut keep).unwrap();
        let mut messages = keep.0;
        messages.push(Message::RejectedInput(RejectedInput {
            at_ns: 1,
            kind: InputKind::Tick,
            reason: "tick before start".into(),
            implausible: false,
        }));
        messages.push(Message::RejectedDatagram(RejectedDatagram {
            at_ns: 1,
            sender: "127.0.0.1:9".into(),
            reason: "malformed".into(),
            detail: "not JSON".into(),
            first_bytes: "00".into(),
            length: 1,
        }));
        messages.extend(link_messages());
        let mut kinds = BTreeSet::new();
        for m in &messages {
            let json: Value = serde_json::from_slice(&m.to_json()).unwrap();
            let mut written = Vec::new();
            serde_floats(&json, &mut written);
            // (Object keys come back sorted, so the orders differ: compared as sets.)
            assert_eq!(visited(m), sorted(written), "{json}");
            kinds.insert(m.topic_key().0);
        }
        assert_eq!(kinds.len(), MessageKind::ALL.len(), "every kind of message is in the sample: {kinds:?}");
    }

    /// One of each message a capture's link records.
    fn link_messages() -> Vec<Message> {
        let robot_id = RobotId::from_index(0);
        let ack = CommandAck {
            robot_id,
            command_seq: 9,
            stop: false,
            sent_at_ns: 1,
            apply_at_ns: 2,
            received_at_ns: Some(3),
            applied_at_ns: None,
            acked_at_ns: Some(4),
        };
        let clock = ClockSample {
            device: "robot_1".into(),
            ping_seq: 3,
            sent_ns: 1,
            device_received_ns: 5,
            device_sent_ns: 6,
            received_ns: 2,
            round_trip_ns: 0,
            offset_ns: 4,
        };
        let counts = LinkCounts {
            at_ns: 1,
            received: 2,
            accepted: 1,
            refused: 1,
            kernel_dropped: None,
            devices: vec![formlog_schemas::DeviceCounts {
                device: "robot_1".into(),
                sent: 1,
                accepted: 1,
                pings: 1,
                pongs: 0,
                orders: 0,
                answers: 1,
                restarts: 0,
                silent: false,
            }],
        };
        vec![Message::CommandAck(ack), Message::ClockSample(clock), Message::LinkCounts(counts)]
    }

    #[test]
    fn one_non_finite_float_anywhere_is_seen() {
        let mut t = TruePose {
            robot_id: RobotId::from_index(0),
            stamp_ns: 0,
            pose: Pose2D { x: 1.0, y: 2.0, theta: 0.5 },
            v: 0.1,
            omega: 0.2,
            reference: ReferenceState { x: 1.0, y: 2.0, theta: 0.0, v: 0.3, omega: 0.0 },
            distance_error: 0.0,
        };
        assert!(all_finite(&Message::TruePose(t.clone())));
        t.reference.omega = f64::NEG_INFINITY;
        assert!(!all_finite(&Message::TruePose(t.clone())));
        t.reference.omega = 0.0;
        t.distance_error = f64::NAN;
        assert!(!all_finite(&Message::TruePose(t)));
    }
}
