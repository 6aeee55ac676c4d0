//! The runtime every driver shares: one loop ([`drive`]) moves inputs from a [`World`] to
//! the Centre and the Centre's outputs back, recording every input before the Centre sees
//! it. The loop owns time and stopping: it is given a [`Runtime`] — a [`Clock`] (virtual
//! for simulation, paced for real-time playback, monotonic for a capture), a [`StopToken`]
//! and an optional progress observer — and every message goes through one [`RunSink`].
//! Simulation ([`crate::sim::world::SimWorld`]) and a live capture
//! ([`crate::field::live::LiveWorld`]) implement [`World`]; re-execution needs no world,
//! since it feeds the recorded inputs back (docs/RULES.md, "Replay").

pub(crate) mod clock;
pub(crate) mod stack;
pub(crate) mod stop;

use crate::controller::centre::{Centre, Emitted, Output};
use crate::controller::input::InputSequence;
use crate::metrics::RunMetrics;
use crate::sink::{Sink, SinkError};
pub use clock::{unix_now_ns, CentreClock, Clock, PacedClock, Rebased, VirtualClock};
use formlog_schemas::{CameraMeasurement, CentreInput, Message};
pub use stack::{Metered, Progress, RunSink};
pub use stop::StopToken;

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
    /// The stop token was set; the run covers up to `at_ns`.
    Stopped {
        /// Where the run ends, ns.
        at_ns: u64,
    },
}

/// The clock, the stop token and the progress observer of one run: what the loop owns
/// and lends to its world at every call.
pub struct Runtime<'r> {
    clock: Box<dyn Clock + 'r>,
    stop: StopToken,
    progress: Option<&'r mut dyn FnMut(u64)>,
    notices: Option<&'r mut dyn FnMut(&str)>,
}

impl<'r> Runtime<'r> {
    /// A simulated run's runtime: a [`VirtualClock`], a stop token nobody sets, no observer.
    pub fn simulated() -> Self {
        Runtime::new(VirtualClock::new())
    }

    /// A runtime on `clock`, with a stop token nobody sets and no observer yet.
    pub fn new(clock: impl Clock + 'r) -> Self {
        Runtime { clock: Box::new(clock), stop: StopToken::new(), progress: None, notices: None }
    }

    /// The run ends early when `stop` is requested.
    pub fn stopped_by(mut self, stop: StopToken) -> Self {
        self.stop = stop;
        self
    }

    /// `observer` is told the run time as the run goes (each Δ of a simulation, each tick
    /// of a capture); for progress displays only.
    pub fn observed_by(mut self, observer: &'r mut dyn FnMut(u64)) -> Self {
        self.progress = Some(observer);
        self
    }

    /// `listener` is told, in one line, what the user must know at once while the run goes
    /// on (a capture's device falling silent); the recording has it too.
    pub fn noticed_by(mut self, listener: &'r mut dyn FnMut(&str)) -> Self {
        self.notices = Some(listener);
        self
    }

    /// Tells the listener `text` (nothing happens without one).
    pub fn notice(&mut self, text: &str) {
        if let Some(tell) = self.notices.as_mut() {
            tell(text);
        }
    }

    /// Waits until run time `t_ns` is due on the run's clock; false when a stop came first.
    pub fn wait_until(&self, t_ns: u64) -> bool {
        self.clock.wait_until(t_ns, &self.stop)
    }

    /// True once the run was asked to stop.
    pub fn stop_requested(&self) -> bool {
        self.stop.is_requested()
    }

    /// Tells the observer the run reached `now_ns`.
    pub fn progress(&mut self, now_ns: u64) {
        if let Some(observe) = self.progress.as_mut() {
            observe(now_ns);
        }
    }
}

/// What a world is lent at each call: the runtime and the run's one sink stack.
pub struct Ctx<'a, 'r> {
    /// Clock, stop token, observer.
    pub rt: &'a mut Runtime<'r>,
    /// Where every message goes ([`RunSink`]: guard, metrics, recorder).
    pub out: &'a mut dyn Sink,
}

impl Ctx<'_, '_> {
    /// Records a Centre output at the instant it left the Centre: the one place any world
    /// records an output, so every driver logs them alike (log and publish time both
    /// `at_ns`).
    pub fn output_left(&mut self, at_ns: u64, output: Output) -> Result<(), SinkError> {
        self.out.record(at_ns, at_ns, &output.into_message())
    }

    /// Records a message the world produced (a measurement, a true pose, a network event).
    pub fn record(&mut self, log_time_ns: u64, publish_time_ns: u64, m: &Message) -> Result<(), SinkError> {
        self.out.record(log_time_ns, publish_time_ns, m)
    }
}

/// Everything outside the Centre: robots, cameras, the network.
pub trait World {
    /// Runs the world until the next input for the Centre or the horizon, recording what
    /// it produces (true poses, network events, arriving measurements) through `ctx`, and
    /// returning [`Step::Stopped`] where it saw the stop token set.
    fn advance(&mut self, horizon: Horizon, ctx: &mut Ctx<'_, '_>) -> Result<Step, SinkError>;
    /// Takes the outputs of one input, in order: requests go to the cameras, commands to
    /// the robots; each is recorded with [`Ctx::output_left`] when it leaves the Centre.
    fn send(&mut self, outputs: Vec<Emitted>, ctx: &mut Ctx<'_, '_>) -> Result<(), SinkError>;
}

/// What a run produced.
#[derive(Debug, Clone, PartialEq)]
pub struct RunOutcome {
    /// The metrics of the run.
    pub metrics: RunMetrics,
    /// The run covered [start, end_ns): its end unless stopped, ns.
    pub end_ns: u64,
    /// True when the stop token ended the run early.
    pub interrupted: bool,
    /// Inputs handed to the Centre.
    pub inputs: u64,
}

/// Starts a fresh `centre` at `start_ns` and runs it against `world` until the end the
/// Centre sets (its first update plus the run's duration) or the runtime's stop, every
/// message through `out`. A message with a NaN or an infinity stops the run with a
/// [`crate::finite::NonFinite`]; `out` still holds the metrics of what got through.
pub fn drive(
    centre: &mut Centre,
    world: &mut dyn World,
    start_ns: u64,
    rt: &mut Runtime<'_>,
    out: &mut RunSink<'_>,
) -> Result<RunOutcome, SinkError> {
    let mut inputs = InputSequence::new();
    // A `&mut RunSink` is itself a sized sink: the context holds it as any other.
    let mut guarded = &mut *out;
    let mut ctx = Ctx { rt, out: &mut guarded };
    hand_over(centre, world, &mut ctx, inputs.start(start_ns))?;
    let end_ns = centre.end_ns().expect("a started Centre knows its end");
    let (end_ns, interrupted) = loop {
        let due = centre.next_tick_ns().filter(|t| *t < end_ns);
        let horizon = due.map_or(Horizon::End(end_ns), Horizon::Tick);
        let input = match world.advance(horizon, &mut ctx)? {
            Step::Arrival { at_ns, measurement } => inputs.measurement(at_ns, measurement),
            Step::Stopped { at_ns } => break (at_ns, true),
            Step::Reached { .. } if due.is_none() => break (end_ns, false),
            Step::Reached { at_ns } => inputs.tick(at_ns, centre.lateness_ns(at_ns)),
        };
        hand_over(centre, world, &mut ctx, input)?;
    };
    Ok(RunOutcome { metrics: out.metrics(), end_ns, interrupted, inputs: inputs.handed_over() })
}

/// Records an input, then lets the Centre process it and the world carry its outputs
/// (recorded first, so the input that led to any failure is in the log).
fn hand_over(
    centre: &mut Centre,
    world: &mut dyn World,
    ctx: &mut Ctx<'_, '_>,
    input: CentreInput,
) -> Result<(), SinkError> {
    ctx.record(input.at_ns, input.at_ns, &Message::CentreInput(input.clone()))?;
    world.send(centre.handle(&input), ctx)
}
