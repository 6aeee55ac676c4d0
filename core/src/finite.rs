//! The run guard against non-finite numbers: JSON has no NaN or infinity (serde_json
//! writes them as `null`), so a run whose arithmetic overflowed would leave a recording
//! that reads as corrupt. [`check`] looks at every message on its way through the run's sink
//! stack ([`crate::runtime::RunSink`]) and stops the run at the first non-finite field,
//! naming the topic, the field and the time.

use formlog_schemas::Message;
use serde::ser::{self, Serialize};
use std::fmt;

/// A message carried a NaN or an infinity.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error(
    "run stopped at {:.3} s: {topic} field `{field}` is {value} (not a finite number); the scenario's numbers overflow",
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
pub fn first_non_finite<T: Serialize + ?Sized>(value: &T) -> Option<(String, f64)> {
    let mut probe = Probe::default();
    // The walk stops (with an error) at the first non-finite number.
    let _ = value.serialize(&mut probe);
    probe.found
}

/// The message's first non-finite field as an error.
pub fn check(log_time_ns: u64, m: &Message) -> Result<(), NonFinite> {
    if crate::floats::all_finite(m) {
        return Ok(());
    }
    // The rare bad message: serde's walk finds the field's path.
    let found = match m {
        Message::CameraMeasurement(x) => first_non_finite(x),
        Message::MeasurementRequest(x) => first_non_finite(x),
        Message::UkfState(x) => first_non_finite(x),
        Message::TriggerDecision(x) => first_non_finite(x),
        Message::VelocityCommand(x) => first_non_finite(x),
        Message::Reference(x) => first_non_finite(x),
        Message::TruePose(x) => first_non_finite(x),
        Message::NetworkEvent(x) => first_non_finite(x),
        Message::CentreInput(x) => first_non_finite(x),
        Message::RejectedInput(x) => first_non_finite(x),
        Message::RejectedDatagram(x) => first_non_finite(x),
        Message::CommandAck(x) => first_non_finite(x),
        Message::ClockSample(x) => first_non_finite(x),
        Message::LinkCounts(x) => first_non_finite(x),
    };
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

/// A serializer that only looks at floats, stops at the first bad one and remembers the
/// path to it.
#[derive(Default)]
struct Probe {
    path: Vec<Step>,
    found: Option<(String, f64)>,
}

impl Probe {
    fn float(&mut self, v: f64) -> Result<(), Never> {
        if v.is_finite() {
            return Ok(());
        }
        if self.found.is_none() {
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
        Err(Never)
    }
    fn at<T: Serialize + ?Sized>(&mut self, step: Step, value: &T) -> Result<(), Never> {
        self.path.push(step);
        let r = value.serialize(&mut *self);
        self.path.pop();
        r
    }
}

/// The probe's error type: never produced by the probe itself.
#[derive(Debug)]
struct Never;

impl fmt::Display for Never {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "unserializable")
    }
}
impl std::error::Error for Never {}
impl ser::Error for Never {
    fn custom<T: fmt::Display>(_: T) -> Self {
        Never
    }
}

/// Sequences, tuples and maps: elements by index (map keys are not floats in messages).
struct Elements<'a> {
    probe: &'a mut Probe,
    next: usize,
}

impl Elements<'_> {
    fn element<T: Serialize + ?Sized>(&mut self, value: &T) -> Result<(), Never> {
        self.next += 1;
        self.probe.at(Step::Index(self.next - 1), value)
    }
}

macro_rules! elements {
    ($($trait:ident :: $method:ident),*) => {$(
        impl ser::$trait for Elements<'_> {
            type Ok = ();
            type Error = Never;
            fn $method<T: Serialize + ?Sized>(&mut self, value: &T) -> Result<(), Never> {
                self.element(value)
            }
            fn end(self) -> Result<(), Never> {
                Ok(())
            }
        }
    )*};
}
elements!(
    SerializeSeq::serialize_element,
    SerializeTuple::serialize_element,
    SerializeTupleStruct::serialize_field,
    SerializeTupleVariant::serialize_field
);

impl ser::SerializeMap for Elements<'_> {
    type Ok = ();
    type Error = Never;
    fn serialize_key<T: Serialize + ?Sized>(&mut self, _: &T) -> Result<(), Never> {
        Ok(())
    }
    fn serialize_value<T: Serialize + ?Sized>(&mut self, value: &T) -> Result<(), Never> {
        self.element(value)
    }
    fn end(self) -> Result<(), Never> {
        Ok(())
    }
}

macro_rules! fields {
    ($($trait:ident),*) => {$(
        impl ser::$trait for &mut Probe {
            type Ok = ();
            type Error = Never;
            fn serialize_field<T: Serialize + ?Sized>(&mut self, key: &'static str, value: &T) -> Result<(), Never> {
                self.at(Step::Field(key), value)
            }
            fn end(self) -> Result<(), Never> {
                Ok(())
            }
        }
    )*};
}
fields!(SerializeStruct, SerializeStructVariant);

macro_rules! ignore {
    ($($method:ident: $t:ty),*) => {$(
        fn $method(self, _: $t) -> Result<(), Never> {
            Ok(())
        }
    )*};
}

impl<'a> ser::Serializer for &'a mut Probe {
    type Ok = ();
    type Error = Never;
    type SerializeSeq = Elements<'a>;
    type SerializeTuple = Elements<'a>;
    type SerializeTupleStruct = Elements<'a>;
    type SerializeTupleVariant = Elements<'a>;
    type SerializeMap = Elements<'a>;
    type SerializeStruct = Self;
    type SerializeStructVariant = Self;

    ignore!(serialize_bool: bool, serialize_i8: i8, serialize_i16: i16, serialize_i32: i32,
        serialize_i64: i64, serialize_u8: u8, serialize_u16: u16, serialize_u32: u32,
        serialize_u64: u64, serialize_char: char, serialize_str: &str, serialize_bytes: &[u8],
        serialize_unit_struct: &'static str);

    fn serialize_f32(self, v: f32) -> Result<(), Never> {
        self.float(v.into())
    }
    fn serialize_f64(self, v: f64) -> Result<(), Never> {
        self.float(v)
    }
    fn serialize_none(self) -> Result<(), Never> {
        Ok(())
    }
    fn serialize_some<T: Serialize + ?Sized>(self, value: &T) -> Result<(), Never> {
        value.serialize(self)
    }
    fn serialize_unit(self) -> Result<(), Never> {
        Ok(())
    }
    fn serialize_unit_variant(self, _: &'static str, _: u32, _: &'static str) -> Result<(), Never> {
        Ok(())
    }
    fn serialize_newtype_struct<T: Serialize + ?Sized>(self, _: &'static str, v: &T) -> Result<(), Never> {
        v.serialize(self)
    }
    fn serialize_newtype_variant<T: Serialize + ?Sized>(
        self,
        _: &'static str,
        _: u32,
        variant: &'static str,
        v: &T,
    ) -> Result<(), Never> {
        self.at(Step::Field(variant), v)
    }
    fn serialize_seq(self, _: Option<usize>) -> Result<Elements<'a>, Never> {
        Ok(Elements { probe: self, next: 0 })
    }
    fn serialize_tuple(self, _: usize) -> Result<Elements<'a>, Never> {
        Ok(Elements { probe: self, next: 0 })
    }
    fn serialize_tuple_struct(self, _: &'static str, _: usize) -> Result<Elements<'a>, Never> {
        Ok(Elements { probe: self, next: 0 })
    }
    fn serialize_tuple_variant(
        self,
        _: &'static str,
        _: u32,
        _: &'static str,
        _: usize,
    ) -> Result<Elements<'a>, Never> {
        Ok(Elements { probe: self, next: 0 })
    }
    fn serialize_map(self, _: Option<usize>) -> Result<Elements<'a>, Never> {
        Ok(Elements { probe: self, next: 0 })
    }
    fn serialize_struct(self, _: &'static str, _: usize) -> Result<Self, Never> {
        Ok(self)
    }
    fn serialize_struct_variant(
        self,
        _: &'static str,
        _: u32,
        _: &'static str,
        _: usize,
    ) -> Result<Self, Never> {
        Ok(self)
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
    use formlog_schemas::{RobotId, TruePose};
    use serde::Serialize;

    #[derive(Serialize)]
    struct Inner {
        a: f64,
        list: Vec<f64>,
    }

    #[derive(Serialize)]
    struct Outer {
        n: u64,
        none: Option<f64>,
        inner: Option<Inner>,
    }

    #[test]
    fn the_path_of_the_first_non_finite_number() {
        let ok = Outer { n: 1, none: None, inner: Some(Inner { a: 1e308, list: vec![0.0, -1.0] }) };
        assert_eq!(first_non_finite(&ok), None);
        let bad = Outer {
            n: 1,
            none: None,
            inner: Some(Inner { a: 2.0, list: vec![0.0, f64::NAN, f64::INFINITY] }),
        };
        let (field, value) = first_non_finite(&bad).unwrap();
        assert_eq!(field, "inner.list.1");
        assert!(value.is_nan());
        assert_eq!(first_non_finite(&[1.0, f64::NEG_INFINITY]), Some(("1".to_string(), f64::NEG_INFINITY)));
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
            "run stopped at 1.500 s: /robot_2/truth field `omega` is inf (not a finite number); the scenario's numbers overflow"
        );
        assert_eq!(world.advanced, 1, "the run stops at the first bad message");
        // The start input and the finite pose got through; the infinite one did not.
        drop(out);
        assert_eq!(keep.0.len(), 2);
        assert_eq!(keep.0[1], truth(1, 0.5, 1_000_000_000));
    }
}
