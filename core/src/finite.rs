//! The run guard against non-finite numbers: JSON has no NaN or infinity (serde_json
//! writes them as `null`), so a run whose arithmetic overflowed would leave a recording
//! that reads as corrupt. [`check`] looks at every message on its way through the run's sink
//! stack ([`crate::runtime::RunSink`]) and stops the run at the first non-finite field,
//! naming the topic, the field and the time.

use formlog_schemas::catalogue::{Value, Visitor};
use formlog_schemas::Message;

/// A message carried a NaN or an infinity.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error(
    "run stopped at {:.3} s: {topic} field `{field}` is {value} (not a finite number); the \
        scenario's numbers overflow",
    *at_ns as f64 / 1e9
)]
pub struct NonFinite {
    /// The message's topic.
    pub topic: String,
    /// The dotted path of the field, e.g. `pose.x` or `covariance.4`.
    pub field: String,
    /// The value (NaN, inf or -inf).
    pub value: f64,
    /// The message's log time, ns.
    pub at_ns: u64,
}

/// The dotted path of the first non-finite number in `value`, with that number.
/// (The guard's fast path is [`crate::floats`]; this walk names the field of a bad one.)
pub fn first_non_finite<T: Value>(value: &T) -> Option<(String, f64)> {
    let mut probe = Probe::default();
    value.accept(&mut probe);
    probe.found
}

/// The message's first non-finite field as an error.
pub fn check(log_time_ns: u64, m: &Message) -> Result<(), NonFinite> {
    if crate::floats::all_finite(m) {
        return Ok(());
    }
    // The rare bad message: the catalogue's walk with names finds the field's path.
    let mut probe = Probe::default();
    m.accept(&mut probe);
    let found = probe.found;
    match found {
        None => Ok(()),
        Some((field, value)) => Err(NonFinite { topic: m.topic(), field, value, at_ns: log_time_ns }),
    }
}

/// One step of a field path.
#[derive(Debug, Clone, Copy)]
enum Step {
    Field(&'static str),
    Index(usize),
}

/// A visitor that looks only at floats and remembers the path to the first bad one.
#[derive(Default)]
struct Probe {
    path: Vec<Step>,
    found: Option<(String, f64)>,
}

impl Probe {
    fn at<T: Value>(&mut self, step: Step, value: &T) {
        if self.found.is_none() {
            self.path.push(step);
            value.accept(self);
            self.path.pop();
        }
    }
}

impl Visitor for Probe {
    fn field<T: Value>(&mut self, name: &'static str, value: &T) {
        self.at(Step::Field(name), value)
    }
    fn seq<T: Value>(&mut self, items: &[T]) {
        items.iter().enumerate().for_each(|(i, v)| self.at(Step::Index(i), v))
    }
    fn f64(&mut self, v: f64) {
        if v.is_finite() || self.found.is_some() {
            return;
        }
        let parts: Vec<String> = self
            .path
            .iter()
            .map(|s| match s {
                Step::Field(f) => f.to_string(),
                Step::Index(i) => i.to_string(),
            })
            .collect();
        self.found = Some((parts.join("."), v));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config;
    use crate::controller::centre::{Centre, Emitted};
    use crate::runtime::{drive, Ctx, Horizon, Metered, Runtime, Step, World};
    use crate::sink::{Sink, SinkError};
    use crate::Strategy;
    use formlog_schemas::{CameraMeasurement, CentreInput, InputKind, Pose2D, RobotId, TruePose};

    #[test]
    fn the_path_of_the_first_non_finite_number() {
        let measured = CameraMeasurement {
            camera_id: 1,
            robot_id: RobotId::from_index(0),
            request_id: 1,
            acquired_at_ns: 0,
            pose: Pose2D { x: 1e308, y: -1.0, theta: 0.0 },
        };
        let mut input = CentreInput {
            seq: 1,
            at_ns: 0,
            kind: InputKind::Measurement,
            late_ns: None,
            measurement: Some(measured),
        };
        assert_eq!(first_non_finite(&input), None);
        let pose = &mut input.measurement.as_mut().unwrap().pose;
        pose.y = f64::NAN;
        pose.theta = f64::INFINITY;
        let (field, value) = first_non_finite(&input).unwrap();
        assert_eq!(field, "measurement.pose.y", "the first of the two");
        assert!(value.is_nan());
        let mut covariance = [0.0; 9];
        covariance[4] = f64::NEG_INFINITY;
        assert_eq!(first_non_finite(&covariance), Some(("4".to_string(), f64::NEG_INFINITY)));
    }

    fn truth(robot: usize, omega: f64, at_ns: u64) -> Message {
        Message::TruePose(TruePose {
            robot_id: RobotId::from_index(robot),
            stamp_ns: at_ns,
            pose: Default::default(),
            v: 0.1,
            omega,
            reference: Default::default(),
            distance_error: 0.0,
        })
    }

    /// A world that records a finite true pose at 1 s and an infinite one at 1.5 s.
    struct Overflowing {
        advanced: u32,
    }

    impl World for Overflowing {
        fn advance(&mut self, horizon: Horizon, ctx: &mut Ctx<'_, '_>) -> Result<Step, SinkError> {
            self.advanced += 1;
            ctx.record(1_000_000_000, 1_000_000_000, &truth(1, 0.5, 1_000_000_000))?;
            ctx.record(1_500_000_000, 1_500_000_000, &truth(1, f64::INFINITY, 1_500_000_000))?;
            Ok(Step::Reached { at_ns: horizon.at_ns() })
        }
        fn send(&mut self, _: Vec<Emitted>, _: &mut Ctx<'_, '_>) -> Result<(), SinkError> {
            Ok(())
        }
    }

    /// Keeps every message it is given.
    struct Keep(Vec<Message>);

    impl Sink for Keep {
        fn record(&mut self, _: u64, _: u64, m: &Message) -> Result<(), SinkError> {
            self.0.push(m.clone());
            Ok(())
        }
    }

    #[test]
    fn a_non_finite_message_stops_the_run_naming_topic_field_and_time() {
        let cfg = config::load("paper-lab", &[]).unwrap();
        let mut centre = Centre::new(&cfg, Strategy::Centralized);
        let mut world = Overflowing { advanced: 0 };
        let mut keep = Keep(Vec::new());
        let mut out = Metered::new(&mut keep);
        let err = drive(&mut centre, &mut world, 0, &mut Runtime::simulated(), &mut out).unwrap_err();
        assert_eq!(
            err.to_string(),
            "run stopped at 1.500 s: /robot_2/truth field `omega` is inf (not a finite \
                number); the scenario's numbers overflow"
        );
        assert_eq!(world.advanced, 1, "the run stops at the first bad message");
        // The start input and the finite pose got through; the infinite one did not.
        drop(out);
        assert_eq!(keep.0.len(), 2);
        assert_eq!(keep.0[1], truth(1, 0.5, 1_000_000_000));
    }
}
