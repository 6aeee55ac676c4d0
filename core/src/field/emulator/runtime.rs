//! The emulator on UDP: one socket per device on its scenario address, one for the
//! stranger, a receiving thread per socket, and a loop that runs the [`Emulator`] on an
//! injected [`Clock`]. Every datagram is stamped when it is received, and the loop wakes at
//! each event's instant, so the world is evaluated at the instants the protocol names.

use super::machine::{Datagram, Emulator, Socket};
use super::{EmulatorError, Stats};
use crate::config::field::FieldConfig;
use crate::runtime::Clock;
use crate::sink::Sink;
use formlog_schemas::wire::MAX_DATAGRAM_BYTES;
use std::io::ErrorKind;
use std::net::{SocketAddr, UdpSocket};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::time::Duration;

/// How often the loop reports progress and checks for a stop when nothing happens.
const WATCH_PERIOD: Duration = Duration::from_millis(50);
/// How often a receiving thread checks whether the run is over.
const RECEIVE_POLL: Duration = Duration::from_millis(20);

/// How a run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Ending {
    /// The Centre said goodbye to every device.
    Goodbye,
    /// The latest end (run.duration + the margin, or the grace after a first goodbye).
    TimeUp,
    /// The caller asked to stop.
    Stopped,
}

/// The bound sockets of every device and the stranger.
pub struct Sockets {
    devices: Vec<(String, UdpSocket)>,
    stranger: UdpSocket,
    centre: SocketAddr,
}

impl Sockets {
    /// Binds every device's address (loopback, checked by [`super::check_loopback`]) and an
    /// unlisted port of the Centre's loopback address for the stranger.
    pub fn bind(field: &FieldConfig) -> Result<Sockets, EmulatorError> {
        super::check_loopback(field)?;
        let bind = |device: &str, addr: SocketAddr| {
            UdpSocket::bind(addr).map_err(|source| EmulatorError::Bind {
                device: device.into(),
                addr,
                source,
            })
        };
        let devices = field
            .devices()
            .into_iter()
            .map(|(name, addr)| Ok((name.clone(), bind(&name, addr)?)))
            .collect::<Result<Vec<_>, EmulatorError>>()?;
        let centre = field.centre_addr();
        let stranger = bind("stranger", SocketAddr::new(centre.ip(), 0))?;
        Ok(Sockets { devices, stranger, centre })
    }

    /// The stranger's address (for tests: it is on no list).
    pub fn stranger_addr(&self) -> Option<SocketAddr> {
        self.stranger.local_addr().ok()
    }

    fn send(&self, d: &Datagram) -> Result<(), EmulatorError> {
        let (name, socket) = match d.socket {
            Socket::Device(i) => (self.devices[i].0.as_str(), &self.devices[i].1),
            Socket::Stranger => ("stranger", &self.stranger),
        };
        match socket.send_to(&d.bytes, self.centre) {
            // No Centre listening yet: the datagram is lost, as on any network.
            Err(e) if e.kind() == ErrorKind::ConnectionRefused => Ok(()),
            Err(source) => Err(EmulatorError::Socket { device: name.into(), source }),
            Ok(_) => Ok(()),
        }
    }
}

enum Received {
    Datagram { device: usize, from: SocketAddr, bytes: Vec<u8>, at_ns: u64 },
    Failed { device: String, source: std::io::Error },
}

/// Receives on one device's socket until `done`.
fn receive(
    device: usize,
    name: &str,
    socket: &UdpSocket,
    clock: &dyn Clock,
    tx: mpsc::Sender<Received>,
    done: &AtomicBool,
) {
    // One byte more than any valid datagram, so an oversized one is seen as such.
    let mut buf = vec![0u8; MAX_DATAGRAM_BYTES + 1];
    if let Err(source) = socket.set_read_timeout(Some(RECEIVE_POLL)) {
        let _ = tx.send(Received::Failed { device: name.into(), source });
        return;
    }
    while !done.load(Ordering::Relaxed) {
        let message = match socket.recv_from(&mut buf) {
            Ok((n, from)) => {
                Received::Datagram { device, from, bytes: buf[..n].to_vec(), at_ns: clock.now_ns() }
            }
            // Timeouts, and the ICMP "port unreachable" of an earlier send (no Centre yet).
            Err(e)
                if matches!(
                    e.kind(),
                    ErrorKind::WouldBlock | ErrorKind::TimedOut | ErrorKind::ConnectionRefused
                ) =>
            {
                continue
            }
            Err(source) => Received::Failed { device: name.into(), source },
        };
        let failed = matches!(message, Received::Failed { .. });
        if tx.send(message).is_err() || failed {
            return;
        }
    }
}

/// Runs the emulator on its sockets until the Centre's goodbye, the time is up, or
/// `watch` (called with the stats at least every 50 ms) returns false. Truth goes to `truth`.
pub fn run(
    emulator: &mut Emulator,
    sockets: &Sockets,
    clock: &dyn Clock,
    truth: &mut dyn Sink,
    watch: &mut dyn FnMut(&Stats) -> bool,
) -> Result<Ending, EmulatorError> {
    let done = AtomicBool::new(false);
    let (tx, rx) = mpsc::channel();
    std::thread::scope(|s| {
        for (i, (name, socket)) in sockets.devices.iter().enumerate() {
            let (tx, done) = (tx.clone(), &done);
            s.spawn(move || receive(i, name, socket, clock, tx, done));
        }
        drop(tx);
        let ending = drive(emulator, sockets, clock, truth, watch, &rx);
        done.store(true, Ordering::Relaxed);
        ending
    })
}

fn drive(
    emulator: &mut Emulator,
    sockets: &Sockets,
    clock: &dyn Clock,
    truth: &mut dyn Sink,
    watch: &mut dyn FnMut(&Stats) -> bool,
    rx: &mpsc::Receiver<Received>,
) -> Result<Ending, EmulatorError> {
    loop {
        let now = clock.now_ns();
        for d in emulator.poll(now, truth)? {
            sockets.send(&d)?;
        }
        if emulator.finished(now) {
            return Ok(if emulator.said_goodbye() { Ending::Goodbye } else { Ending::TimeUp });
        }
        if !watch(&emulator.stats()) {
            return Ok(Ending::Stopped);
        }
        let wait = Duration::from_nanos(emulator.next_deadline_ns().saturating_sub(now)).min(WATCH_PERIOD);
        match rx.recv_timeout(wait) {
            Ok(Received::Datagram { device, from, bytes, at_ns }) => {
                for d in emulator.poll(at_ns, truth)? {
                    sockets.send(&d)?;
                }
                emulator.on_datagram(at_ns, device, from, &bytes);
            }
            Ok(Received::Failed { device, source }) => return Err(EmulatorError::Socket { device, source }),
            Err(_) => {} // time for the next event (receivers live as long as this loop)
        }
    }
}
