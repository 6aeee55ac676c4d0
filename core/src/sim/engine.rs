//! The one device engine: the robots, cameras and channel ([`Devices`]) moved by a queue of
//! timed events with one ordering rule — time, then a fixed kind priority ([`Kind`]), then
//! insertion. The simulated world ([`super::world::SimWorld`]) adds the simulated channel
//! and the Centre's outputs to it; the emulator (`field::emulator::machine`) adds sockets,
//! faults and the watchdog. Both move the physics only through [`Engine::apply`],
//! [`Engine::acquire`] and [`Engine::sample`], so the emulator and a resimulation run the
//! same physics at the same instants.

use super::devices::{DeviceMessage, Devices, SimRobot, Transmission};
use formlog_schemas::{NetworkMessageKind, Pose2D, RobotId};
use std::cmp::Reverse;
use std::collections::BinaryHeap;

/// Every kind of event either world queues, in its tie-break order at equal times.
/// The Centre's tick ([`Kind::Tick`]) is not queued: a simulated world hands over at a
/// tick's instant after everything of a lower priority, so measurements arriving at a
/// tick's instant come first and the truth is sampled after the decision.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
#[repr(u8)]
pub enum Kind {
    /// A robot starts tracking a command it received.
    Apply = 1,
    /// A camera acquires a robot for a request.
    Acquire = 2,
    /// A camera's measurement is ready to send.
    CameraReady = 3,
    /// A measurement reaches the Centre (simulated channel).
    MeasurementArrives = 4,
    /// A request reaches the cameras (simulated channel).
    RequestArrives = 5,
    /// Centre outputs leave the Centre (simulation).
    Emit = 6,
    /// Where the Centre's decision falls (never queued).
    Tick = 7,
    /// The true poses are sampled.
    Truth = 8,
    /// A robot checks its watchdog (emulator).
    Watchdog = 9,
    /// A device says hello (emulator).
    Hello = 10,
    /// A datagram leaves a device (emulator).
    Depart = 11,
    /// The stranger sends (emulator fault).
    Stranger = 12,
    /// A request or a command comes out of the channel to its device (emulator).
    Arrive = 13,
}

/// An event a world queues: it names its [`Kind`], which orders it among events of the
/// same instant.
pub trait Event {
    /// The kind, for the tie-break.
    fn kind(&self) -> Kind;
}

/// A queued event, ordered by (time, kind, sequence) packed into one integer (time in the
/// high 64 bits, then the kind's 8, then a 56-bit sequence): one comparison per sift step.
struct Queued<E> {
    key: u128,
    event: E,
}

impl<E> Queued<E> {
    fn time(&self) -> u64 {
        (self.key >> 64) as u64
    }
}

impl<E> PartialEq for Queued<E> {
    fn eq(&self, other: &Self) -> bool {
        self.key == other.key
    }
}
impl<E> Eq for Queued<E> {}
impl<E> PartialOrd for Queued<E> {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}
impl<E> Ord for Queued<E> {
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        self.key.cmp(&other.key)
    }
}

/// The key of an event: the one ordering rule.
fn key(t: u64, kind: Kind, seq: u64) -> u128 {
    debug_assert!(seq < 1 << 56, "a run queues fewer than 2^56 events");
    (u128::from(t) << 64) | (u128::from(kind as u8) << 56) | u128::from(seq)
}

/// The devices and their event queue.
pub struct Engine<E: Event> {
    devices: Devices,
    heap: BinaryHeap<Reverse<Queued<E>>>,
    seq: u64,
}

impl<E: Event> Engine<E> {
    /// The engine over `devices`, with nothing queued.
    pub fn new(devices: Devices) -> Self {
        Engine { devices, heap: BinaryHeap::new(), seq: 0 }
    }

    /// Queues `event` at `t_ns`.
    pub fn push(&mut self, t_ns: u64, event: E) {
        self.seq += 1;
        let key = key(t_ns, event.kind(), self.seq);
        self.heap.push(Reverse(Queued { key, event }));
    }

    /// The time and kind of the next event.
    pub fn next(&self) -> Option<(u64, Kind)> {
        self.heap.peek().map(|Reverse(q)| (q.time(), q.event.kind()))
    }

    /// Takes the next event with its time.
    pub fn pop(&mut self) -> Option<(u64, E)> {
        self.heap.pop().map(|Reverse(q)| (q.time(), q.event))
    }

    /// Takes the next event if it is due at or before `now_ns`.
    pub fn pop_due(&mut self, now_ns: u64) -> Option<(u64, E)> {
        self.next().filter(|(t, _)| *t <= now_ns)?;
        self.pop()
    }

    /// True when some queued event satisfies `f` (in no particular order).
    pub fn any_queued(&self, f: impl Fn(&E) -> bool) -> bool {
        self.heap.iter().any(|Reverse(q)| f(&q.event))
    }

    /// The devices (read only: the physics moves through the methods below).
    pub fn devices(&self) -> &Devices {
        &self.devices
    }

    /// Puts a message on the simulated channel (its draw is counter-based and moves no
    /// robot): see [`Devices::transmit`].
    pub fn transmit(
        &mut self,
        kind: NetworkMessageKind,
        robot: RobotId,
        sent_ns: u64,
        about_ns: u64,
    ) -> Transmission {
        self.devices.transmit(kind, robot, sent_ns, about_ns)
    }

    /// Puts an emulated device's own datagram on the channel to the Centre: see
    /// [`Devices::transmit_device`].
    pub fn transmit_device(
        &mut self,
        what: DeviceMessage,
        robot: RobotId,
        sent_ns: u64,
        about_ns: u64,
    ) -> Transmission {
        self.devices.transmit_device(what, robot, sent_ns, about_ns)
    }

    /// Robot `index` starts tracking (v, ω) at `now_ns`.
    pub fn apply(&mut self, now_ns: u64, index: usize, v: f64, omega: f64) {
        self.devices.advance_to(now_ns);
        self.devices.apply_command(index, v, omega);
    }

    /// A camera acquires robot `index` at `now_ns`: the camera that sees it, the noisy
    /// pose and when the measurement is ready; `None` when no camera sees it.
    pub fn acquire(&mut self, now_ns: u64, index: usize) -> Option<(u32, Pose2D, u64)> {
        self.devices.advance_to(now_ns);
        self.devices.measure(index)
    }

    /// The robots at `now_ns`, for a truth sample.
    pub fn sample(&mut self, now_ns: u64) -> &[SimRobot] {
        self.devices.advance_to(now_ns);
        self.devices.robots()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config;

    /// A test event of a given kind, named so the order can be read.
    struct Named(Kind, &'static str);

    impl Event for Named {
        fn kind(&self) -> Kind {
            self.0
        }
    }

    #[test]
    fn events_leave_by_time_then_kind_then_insertion() {
        let devices = Devices::new(&config::load("paper-lab", &[]).unwrap());
        let mut e = Engine::new(devices);
        e.push(20, Named(Kind::Apply, "late apply"));
        e.push(10, Named(Kind::Truth, "truth"));
        e.push(10, Named(Kind::Depart, "depart"));
        e.push(10, Named(Kind::Apply, "apply"));
        e.push(10, Named(Kind::MeasurementArrives, "arrival"));
        e.push(10, Named(Kind::Apply, "second apply"));
        assert_eq!(e.next(), Some((10, Kind::Apply)));
        assert!(e.pop_due(9).is_none(), "nothing is due before 10");
        let order: Vec<&str> = std::iter::from_fn(|| e.pop().map(|(_, n)| n.1)).collect();
        assert_eq!(order, ["apply", "second apply", "arrival", "truth", "depart", "late apply"]);
        assert!(Kind::MeasurementArrives < Kind::Tick && Kind::Tick < Kind::Truth, "arrivals, tick, truth");
    }
}
