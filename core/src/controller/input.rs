//! The Centre's inputs as data: a driver turns each start, tick and arriving measurement
//! into a numbered [`CentreInput`] record, records it, then hands that record to
//! [`Centre::handle`](super::centre::Centre::handle). Re-execution hands the same records
//! back, so both go through one code path.

use formlog_schemas::{CameraMeasurement, CentreInput, InputKind};

/// Numbers a driver's inputs in the order the Centre processes them (from 1, no gaps).
#[derive(Debug, Clone, Default)]
pub struct InputSequence {
    handed_over: u64,
}

impl InputSequence {
    /// A sequence with no input yet.
    pub fn new() -> Self {
        Self::default()
    }

    fn next(&mut self, at_ns: u64, kind: InputKind) -> CentreInput {
        self.handed_over += 1;
        CentreInput { seq: self.handed_over, at_ns, kind, late_ns: None, measurement: None }
    }

    /// The run starts at `at_ns`.
    pub fn start(&mut self, at_ns: u64) -> CentreInput {
        self.next(at_ns, InputKind::Start)
    }

    /// The clock reached `at_ns`, `late_ns` after the earliest due decision.
    pub fn tick(&mut self, at_ns: u64, late_ns: u64) -> CentreInput {
        CentreInput { late_ns: Some(late_ns), ..self.next(at_ns, InputKind::Tick) }
    }

    /// Measurement `m` reached the Centre at `at_ns`.
    pub fn measurement(&mut self, at_ns: u64, m: CameraMeasurement) -> CentreInput {
        CentreInput { measurement: Some(m), ..self.next(at_ns, InputKind::Measurement) }
    }

    /// Inputs numbered so far.
    pub fn handed_over(&self) -> u64 {
        self.handed_over
    }
}
