//! The driver contract: one loop moves inputs from a [`World`] to the Centre and the
//! Centre's outputs back, recording every input before the Centre sees it. Simulation
//! ([`crate::sim::world::SimWorld`]) and a live capture implement [`World`]; re-execution
//! needs no world at all, since it feeds the recorded inputs back (DESIGN.md §1, §5).

use crate::analysis::metrics::RunMetrics;
use crate::controller::centre::{Centre, Emitted};
use crate::controller::input::InputSequence;
use crate::finite::Guarded;
use crate::sink::{Metered, Sink, SinkError};
use formlog_schemas::{CameraMeasurement, CentreInput, Message};

/// How far a world may run before it hands control back.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Horizon {
    /// The Centre's next decision is due at this instant: everything before it, and the
    /// measurements arriving at that very instant, come first.
    Tick(u64),
    /// The run ends at this instant: everything strictly before it.
    End(u64),
}

impl Horizon {
    /// The instant of the horizon, ns.
    pub fn at_ns(self) -> u64 {
        match self {
            Horizon::Tick(t) | Horizon::End(t) => t,
        }
    }
}

/// What a world's [`World::advance`] came back with.
#[derive(Debug, Clone, PartialEq)]
pub enum Step {
    /// A measurement reached the Centre at `at_ns` (the world already recorded it).
    Arrival {
        /// Arrival time on the Centre's clock, ns.
        at_ns: u64,
        /// The measurement.
        measurement: CameraMeasurement,
    },
    /// The world reached the horizon at `at_ns` (a live world: when it woke up, perhaps
    /// late).
    Reached {
        /// Centre-clock time, ns.
        at_ns: u64,
    },
    /// The run was asked to stop (Ctrl-C); it covers up to `at_ns`.
    Stopped {
        /// Where the run ends, ns.
        at_ns: u64,
    },
}

/// Everything outside the Centre: robots, cameras, the network and the clock.
pub trait World {
    /// Runs the world until the next input for the Centre or the horizon, recording what
    /// it produces (true poses, network events, arriving measurements) to `sink`.
    fn advance(&mut self, horizon: Horizon, sink: &mut dyn Sink) -> Result<Step, SinkError>;
    /// Takes the outputs of one input, in order: requests go to the cameras, commands to
    /// the robots; each is recorded when it leaves the Centre.
    fn send(&mut self, outputs: Vec<Emitted>, sink: &mut dyn Sink) -> Result<(), SinkError>;
}

/// What a run produced.
#[derive(Debug, Clone, PartialEq)]
pub struct RunOutcome {
    /// The metrics of the run.
    pub metrics: RunMetrics,
    /// The run covered [start, end_ns): its end unless stopped, ns.
    pub end_ns: u64,
    /// True when the sink asked to stop early.
    pub interrupted: bool,
    /// Inputs handed to the Centre.
    pub inputs: u64,
}

/// Starts a fresh `centre` at `start_ns` and runs it against `world` until the end the
/// Centre sets (its first update plus the run's duration), every message to `sink`.
/// A message with a NaN or an infinity stops the run with a [`crate::finite::NonFinite`].
pub fn drive(
    centre: &mut Centre,
    world: &mut dyn World,
    start_ns: u64,
    sink: &mut dyn Sink,
) -> Result<RunOutcome, SinkError> {
    // Nothing non-finite reaches a sink: JSON would turn it into null (crate::finite).
    let mut guarded = Guarded::new(sink);
    let mut sink = Metered::new(&mut guarded);
    let mut inputs = InputSequence::new();
    hand_over(centre, world, &mut sink, inputs.start(start_ns))?;
    let end_ns = centre.end_ns().expect("a started Centre knows its end");
    let (end_ns, interrupted) = loop {
        let due = centre.next_tick_ns().filter(|t| *t < end_ns);
        let horizon = due.map_or(Horizon::End(end_ns), Horizon::Tick);
        let input = match world.advance(horizon, &mut sink)? {
            Step::Arrival { at_ns, measurement } => inputs.measurement(at_ns, measurement),
            Step::Stopped { at_ns } => break (at_ns, true),
            Step::Reached { .. } if due.is_none() => break (end_ns, false),
            Step::Reached { at_ns } => inputs.tick(at_ns, centre.lateness_ns(at_ns)),
        };
        hand_over(centre, world, &mut sink, input)?;
    };
    Ok(RunOutcome { metrics: sink.metrics(), end_ns, interrupted, inputs: inputs.handed_over() })
}

/// Records an input, then lets the Centre process it and the world carry its outputs
/// (recorded first, so the input that led to any failure is in the log).
fn hand_over(
    centre: &mut Centre,
    world: &mut dyn World,
    sink: &mut dyn Sink,
    input: CentreInput,
) -> Result<(), SinkError> {
    sink.record(input.at_ns, input.at_ns, &Message::CentreInput(input.clone()))?;
    world.send(centre.handle(&input), sink)
}
