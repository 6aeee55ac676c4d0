//! `formlog emulate`: one process playing every camera and robot a scenario's `[field]`
//! lists, on their addresses, with the simulated world's physics, camera model, noise and
//! channel (`sim::devices`), so a capture can run on one machine (docs/PROTOCOL.md).
//!
//! [`machine`] is the protocol and the world, sans IO, on an injected clock; [`runtime`]
//! puts it on UDP sockets; [`clock`] is the devices' wire clock (offset and drift);
//! [`faults`] what they do wrong on purpose; [`truth`] what `--truth` records.

pub(crate) mod clock;
pub(crate) mod faults;
pub(crate) mod in_memory;
pub(crate) mod machine;
pub(crate) mod ros2;
pub(crate) mod ros2_memory;
pub(crate) mod runtime;
pub(crate) mod truth;

pub use clock::WireClock;
pub use in_memory::InMemory;
pub use machine::{Emulator, END_MARGIN_NS};
pub use ros2::{LabError, LabStats, Ros2Lab};
pub use ros2_memory::{Ros2InMemory, Scripted};
pub use runtime::{run as emulate, Ending, Sockets};

use crate::config::field::FieldConfig;
use crate::sink::SinkError;
use faults::FaultCounts;
use serde::Serialize;
use std::collections::BTreeMap;
use std::net::{IpAddr, Ipv4Addr, Ipv6Addr, SocketAddr};

/// The emulator cannot start or go on. Displays as one line naming what is wrong.
#[derive(Debug, thiserror::Error)]
pub enum EmulatorError {
    /// The scenario has no devices to play.
    #[error("scenario {0} has no [field] section: nothing to emulate (try --scenario field-loopback)")]
    NoField(String),
    /// An address that is not loopback: the emulator binds and sends on loopback only.
    #[error(
        "{key}: {addr} is not a loopback address; the emulator binds and sends only on 127.0.0.1 or ::1"
    )]
    NotLoopback {
        /// The scenario key.
        key: String,
        /// The address.
        addr: SocketAddr,
    },
    /// A device's address cannot be bound.
    #[error("{device}: cannot bind {addr}")]
    Bind {
        /// The device's wire name.
        device: String,
        /// Its address.
        addr: SocketAddr,
        /// Why.
        source: std::io::Error,
    },
    /// Sending or receiving failed.
    #[error("{device}")]
    Socket {
        /// The device's wire name.
        device: String,
        /// Why.
        source: std::io::Error,
    },
    /// The truth recording cannot be written.
    #[error(transparent)]
    Truth(#[from] SinkError),
}

/// What the emulator did, for its progress line and summary.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize)]
pub struct Stats {
    /// Devices played.
    pub devices: usize,
    /// Devices the Centre welcomed.
    pub welcomed: usize,
    /// Requests received (by any camera).
    pub requests: u64,
    /// Measurements sent.
    pub measurements: u64,
    /// Commands applied (watchdog stops included).
    pub commands: u64,
    /// Acks sent.
    pub acks: u64,
    /// Pongs sent.
    pub pongs: u64,
    /// Stops by a robot's watchdog.
    pub watchdog_stops: u64,
    /// Datagrams the devices sent (before the channel).
    pub sent: u64,
    /// Of those, lost on the channel (`world.uplink_loss`).
    pub lost: u64,
    /// The Centre's requests and commands lost on the channel (`world.downlink_loss`).
    pub lost_downlink: u64,
    /// Datagrams that reached a silent robot or a stalled camera, unheard.
    pub unheard: u64,
    /// Datagrams from the Centre's side refused, by reason.
    pub rejected: BTreeMap<&'static str, u64>,
    /// Faults injected.
    pub faults: FaultCounts,
}

impl Stats {
    fn new() -> Self {
        Stats::default()
    }

    /// Every refused datagram.
    pub fn rejected_total(&self) -> u64 {
        self.rejected.values().sum()
    }
}

fn loopback(addr: &SocketAddr) -> bool {
    matches!(addr.ip(), IpAddr::V4(a) if a == Ipv4Addr::LOCALHOST)
        || matches!(addr.ip(), IpAddr::V6(a) if a == Ipv6Addr::LOCALHOST)
}

/// Refuses a `[field]` whose Centre or any device is not on 127.0.0.1 or ::1.
pub fn check_loopback(field: &FieldConfig) -> Result<(), EmulatorError> {
    let centre = ("field.centre".to_string(), field.centre_addr());
    let cameras = field.cameras.iter().enumerate().map(|(i, d)| (format!("field.cameras.{i}.addr"), d.addr));
    let robots = field.robots.iter().enumerate().map(|(i, d)| (format!("field.robots.{i}.addr"), d.addr));
    let devices = cameras.chain(robots);
    match std::iter::once(centre).chain(devices).find(|(_, a)| !loopback(a)) {
        Some((key, addr)) => Err(EmulatorError::NotLoopback { key, addr }),
        None => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_the_two_loopback_addresses_are_accepted() {
        let cfg = crate::config::load("field-loopback", &[]).unwrap();
        let mut field = cfg.field.unwrap();
        assert!(check_loopback(&field).is_ok());
        field.robots[2].addr = "[::1]:47823".parse().unwrap();
        assert!(check_loopback(&field).is_ok());
        for (addr, why) in [
            (
                "192.0.2.5:47823",
                "a LAN address (RFC 5737 documentation range: refused before any socket exists)",
            ),
            ("127.0.0.2:47823", "another 127/8"),
            ("0.0.0.0:47823", "any"),
        ] {
            field.robots[2].addr = addr.parse().unwrap();
            let e = check_loopback(&field).unwrap_err().to_string();
            assert_eq!(
                e,
                format!(
                    "field.robots.2.addr: {addr} is not a loopback address; the emulator binds \
                    and sends only on 127.0.0.1 or ::1"
                ),
                "{why}"
            );
        }
    }
}
