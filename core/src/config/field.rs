//! `[field]`: the devices of a live capture and how the Centre talks to them (wire
//! protocol v1, docs/PROTOCOL.md). A scenario without it runs only in simulation.

use super::{bad, Invalid};
use serde::{Deserialize, Serialize};
use std::net::SocketAddr;

/// How device clocks relate to the Centre's.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ClockPolicy {
    /// Every clock is Unix-epoch time kept in step (chrony or PTP); offsets are still
    /// measured, logged, and warned about above Δ/2.
    Synchronized,
    /// Each device's offset is estimated from the minimum-round-trip ping; times are
    /// converted both ways, so devices need not be synchronized.
    Estimated,
}

/// One device on the network.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FieldDevice {
    /// The camera's or robot's 1-based id, as in `[[cameras]]` / `[[robots]]` order.
    pub id: u32,
    /// Its UDP address, "ip:port".
    pub addr: String,
}

/// `[field]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FieldConfig {
    /// The Centre's UDP address, "ip:port" (it binds it).
    pub centre: String,
    /// Clock policy.
    pub clock: ClockPolicy,
    /// A file holding the pre-shared HMAC-SHA256 key; "" signs nothing.
    #[serde(default)]
    pub key_file: String,
    /// Every camera, by id.
    pub cameras: Vec<FieldDevice>,
    /// Every robot, by id.
    pub robots: Vec<FieldDevice>,
}

/// The sender name of camera `id` on the wire and in topics.
pub fn camera_name(id: u32) -> String {
    format!("camera_{id}")
}

/// The sender name of robot `id` on the wire and in topics.
pub fn robot_name(id: u32) -> String {
    format!("robot_{id}")
}

impl FieldConfig {
    /// The Centre's address (validated).
    pub fn centre_addr(&self) -> SocketAddr {
        self.centre.parse().expect("validated")
    }

    /// Every device as (wire name, address), cameras first, each list in id order.
    pub fn devices(&self) -> Vec<(String, SocketAddr)> {
        let cameras = self.cameras.iter().map(|d| (camera_name(d.id), d.addr.parse().expect("validated")));
        let robots = self.robots.iter().map(|d| (robot_name(d.id), d.addr.parse().expect("validated")));
        cameras.chain(robots).collect()
    }

    /// Every address parses, every camera 1..=`cameras` and robot 1..=`robots` is listed
    /// once, and no two endpoints share an address.
    pub fn check(&self, cameras: usize, robots: usize) -> Result<(), Invalid> {
        parse_addr("field.centre", &self.centre)?;
        check_list("field.cameras", &self.cameras, cameras)?;
        check_list("field.robots", &self.robots, robots)?;
        let mut seen = vec![("field.centre".to_string(), self.centre.parse::<SocketAddr>().expect("parsed"))];
        for (name, addr) in self.devices() {
            if let Some((other, _)) = seen.iter().find(|(_, a)| *a == addr) {
                return Err(bad(&format!("field ({name})"), format!("address {addr} is also {other}'s")));
            }
            seen.push((name, addr));
        }
        Ok(())
    }
}

fn parse_addr(key: &str, addr: &str) -> Result<SocketAddr, Invalid> {
    addr.parse().map_err(|_| bad(key, format!("must be an address \"ip:port\", got {addr:?}")))
}

fn check_list(key: &str, list: &[FieldDevice], expected: usize) -> Result<(), Invalid> {
    let mut ids: Vec<u32> = list.iter().map(|d| d.id).collect();
    ids.sort_unstable();
    if ids != (1..=expected as u32).collect::<Vec<_>>() {
        return Err(bad(key, format!("must list ids 1–{expected} once each (the scenario's), got {ids:?}")));
    }
    for (i, d) in list.iter().enumerate() {
        parse_addr(&format!("{key}.{i}.addr"), &d.addr)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn field() -> FieldConfig {
        let dev = |id, port| FieldDevice { id, addr: format!("127.0.0.1:{port}") };
        FieldConfig {
            centre: "127.0.0.1:47800".into(),
            clock: ClockPolicy::Synchronized,
            key_file: String::new(),
            cameras: vec![dev(1, 47811), dev(2, 47812)],
            robots: vec![dev(1, 47821)],
        }
    }

    #[test]
    fn devices_are_named_and_checked() {
        let f = field();
        assert_eq!(f.check(2, 1), Ok(()));
        let names: Vec<String> = f.devices().into_iter().map(|(n, _)| n).collect();
        assert_eq!(names, ["camera_1", "camera_2", "robot_1"]);
        assert_eq!(f.check(3, 1).unwrap_err().key, "field.cameras");
        let mut twice = field();
        twice.robots[0].addr = "127.0.0.1:47812".into();
        assert_eq!(twice.check(2, 1).unwrap_err().problem, "address 127.0.0.1:47812 is also camera_2's");
        let mut garbled = field();
        garbled.centre = "localhost".into();
        assert!(garbled.check(2, 1).unwrap_err().problem.contains("\"ip:port\""));
    }
}
