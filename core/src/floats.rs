//! Every float a message carries, visited: the run guard's fast path ([`crate::finite`]).
//! The guard sees every message of every run; the walk is generated from the message
//! catalogue ([`formlog_schemas::catalogue`]), so it visits every field a message declares
//! and compiles to the few instructions a walk by hand takes, where one through serde costs
//! a couple of hundred. A test counts the floats against serde's.

use formlog_schemas::catalogue::Visitor;
use formlog_schemas::Message;

/// Calls its function with every float it is handed.
struct Floats<F>(F);

impl<F: FnMut(f64)> Visitor for Floats<F> {
    fn f64(&mut self, v: f64) {
        (self.0)(v)
    }
}

/// True when every float of the message is finite.
pub(crate) fn all_finite(m: &Message) -> bool {
    let mut finite = true;
    m.accept(&mut Floats(|v: f64| finite &= v.is_finite()));
    finite
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sink::{Sink, SinkError};
    use crate::{config, Strategy};
    use formlog_schemas::{
        ClockSample, CommandAck, InputKind, LinkCounts, MessageKind, Pose2D, ReferenceState,
        RejectedDatagram, RejectedInput, RobotId, TruePose,
    };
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
        m.accept(&mut Floats(|v: f64| bits.push(v.to_bits())));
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
                missing: 0,
                restarts: 0,
                silent: false,
            }],
        };
        vec![Message::CommandAck(ack), Message::ClockSample(clock), Message::LinkCounts(counts)]
    }

    /// A true pose whose floats are `f`, in the order the type declares them.
    fn true_pose(f: [f64; 11]) -> TruePose {
        TruePose {
            robot_id: RobotId::from_index(0),
            stamp_ns: 7,
            pose: Pose2D { x: f[0], y: f[1], theta: f[2] },
            v: f[3],
            omega: f[4],
            reference: ReferenceState { x: f[5], y: f[6], theta: f[7], v: f[8], omega: f[9] },
            distance_error: f[10],
        }
    }

    #[test]
    fn the_floats_are_visited_in_declaration_order() {
        let floats = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0, 10.0, 11.0];
        let mut seen = Vec::new();
        Message::TruePose(true_pose(floats)).accept(&mut Floats(|v: f64| seen.push(v)));
        assert_eq!(seen, floats);
    }

    #[test]
    fn one_non_finite_float_anywhere_is_seen() {
        let mut t = true_pose([1.0, 2.0, 0.5, 0.1, 0.2, 1.0, 2.0, 0.0, 0.3, 0.0, 0.0]);
        assert!(all_finite(&Message::TruePose(t.clone())));
        t.reference.omega = f64::NEG_INFINITY;
        assert!(!all_finite(&Message::TruePose(t.clone())));
        t.reference.omega = 0.0;
        t.distance_error = f64::NAN;
        assert!(!all_finite(&Message::TruePose(t)));
    }
}
