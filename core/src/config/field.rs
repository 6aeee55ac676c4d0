//! `[field]`: the devices of a live capture and how the Centre talks to them (wire
//! protocol v1, docs/PROTOCOL.md). A scenario without it runs only in simulation.

use super::{bad, Invalid};
use serde::{Deserialize, Serialize};
use std::net::SocketAddr;

pub use super::ros2_field::{CommandType, PoseSource, Ros2Field, Ros2Robot};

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
    /// Its UDP address, written "ip:port"; parsed when the scenario is read, so a device
    /// with an unusable address cannot exist.
    #[serde(with = "addr")]
    pub addr: SocketAddr,
}

/// How the Centre reaches the devices.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum TransportKind {
    /// formlog's own UDP protocol (docs/PROTOCOL.md): request-driven cameras, acked commands.
    #[default]
    Udp,
    /// A ROS 2 graph on zenoh, as rmw_zenoh speaks it (docs/ROS2.md "Live"): streaming
    /// pose topics in, velocity topics out, `[field.ros2]`.
    Ros2,
}

/// `[field]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FieldConfig {
    /// UDP (the default) or ROS 2.
    #[serde(default)]
    pub transport: TransportKind,
    /// The Centre's UDP address, written "ip:port" (it binds it); parsed when the
    /// scenario is read. Required with the UDP transport, refused with ROS 2.
    #[serde(default, with = "addr_opt", skip_serializing_if = "Option::is_none")]
    pub centre: Option<SocketAddr>,
    /// Clock policy.
    pub clock: ClockPolicy,
    /// A file holding the pre-shared HMAC-SHA256 key; "" signs nothing.
    #[serde(default)]
    pub key_file: String,
    /// Every camera, by id (UDP).
    #[serde(default)]
    pub cameras: Vec<FieldDevice>,
    /// Every robot, by id (UDP).
    #[serde(default)]
    pub robots: Vec<FieldDevice>,
    /// The ROS 2 graph, with `transport = "ros2"`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ros2: Option<Ros2Field>,
    /// Faults `formlog emulate` injects (none by default).
    #[serde(default)]
    pub faults: FaultsConfig,
}

/// `[field.faults]`: what `formlog emulate` does wrong on purpose, so the Centre's defences
/// can be tested (docs/PROTOCOL.md). Draws are seeded by `run.seed`; times are seconds
/// after the emulator starts. Loss is the channel's (`world.uplink_loss`, `world.downlink_loss`); these come on top.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct FaultsConfig {
    /// Extra delay of every datagram a device sends, s.
    pub delay: f64,
    /// Extra delay drawn uniformly in [0, jitter] per datagram, s.
    pub jitter: f64,
    /// Probability that a datagram is held back `reorder_hold` so later ones overtake it.
    pub reorder: f64,
    /// How long a reordered datagram is held back, s.
    pub reorder_hold: f64,
    /// Probability that a datagram waits `burst_delay` in order: a retry burst of the
    /// link (Wi-Fi retransmits), which the device's later datagrams queue behind. The
    /// delay it gives has a heavy tail, which the world model's uniform does not.
    pub burst: f64,
    /// How long a burst holds a datagram, s.
    pub burst_delay: f64,
    /// Probability that a datagram is sent twice.
    pub duplicate: f64,
    /// Probability that one byte of a datagram is flipped.
    pub corrupt: f64,
    /// Copies that follow every datagram a device sends (0 none; at most
    /// [`MAX_REPEAT`]). They are replays the Centre refuses: `repeat = 9` is a network at
    /// 10× the normal message rate, the stress run of bench/field.sh.
    pub repeat: u32,
    /// Probability that a device re-sends its previous datagram (an old sequence number)
    /// after a new one.
    pub replay: f64,
    /// Every this many s a stranger sends a hello as camera_1 from an unlisted loopback
    /// address; 0 never.
    pub stranger_period: f64,
    /// A robot (id) that goes silent at `silent_at`: from then on it neither sends nor
    /// hears anything, so its watchdog stops it; 0 none.
    pub silent_robot: u32,
    /// When the silent robot goes silent, s.
    pub silent_at: f64,
    /// A camera (id) that stalls in [`stall_from`, `stall_until`): it hears nothing and
    /// sends nothing; 0 none.
    ///
    /// [`stall_from`]: FaultsConfig::stall_from
    /// [`stall_until`]: FaultsConfig::stall_until
    pub stall_camera: u32,
    /// Start of the stall, s.
    pub stall_from: f64,
    /// End of the stall, s.
    pub stall_until: f64,
    /// Offset of every emulated device's clock from Unix time, s (may be negative).
    pub clock_offset: f64,
    /// Drift of every emulated device's clock, parts per million (may be negative).
    pub clock_drift_ppm: f64,
}

/// The longest fault delay, hold, period or instant, s (an hour, the longest run).
const MAX_FAULT_S: f64 = 3600.0;
/// The largest clock drift, ppm: 1 %, far beyond any quartz.
const MAX_DRIFT_PPM: f64 = 10_000.0;
/// The most copies of each datagram: a network at 100× its normal message rate.
pub const MAX_REPEAT: u32 = 99;
/// The shortest stranger period, s: at most 100 stranger datagrams a second.
const MIN_STRANGER_PERIOD_S: f64 = 0.01;

impl FaultsConfig {
    /// Probabilities in [0, 1], times in [0, 1 h], drift within ±1 %, device ids of the
    /// scenario, a stall that does not end before it starts.
    pub fn check(&self, cameras: usize, robots: usize) -> Result<(), Invalid> {
        for (key, p) in [
            ("reorder", self.reorder),
            ("burst", self.burst),
            ("duplicate", self.duplicate),
            ("corrupt", self.corrupt),
            ("replay", self.replay),
        ] {
            if !(0.0..=1.0).contains(&p) {
                return Err(bad(
                    &format!("field.faults.{key}"),
                    format!("must be a probability in [0, 1], got {p}"),
                ));
            }
        }
        for (key, s) in [
            ("delay", self.delay),
            ("jitter", self.jitter),
            ("reorder_hold", self.reorder_hold),
            ("burst_delay", self.burst_delay),
            ("stranger_period", self.stranger_period),
            ("silent_at", self.silent_at),
            ("stall_from", self.stall_from),
            ("stall_until", self.stall_until),
        ] {
            if !(0.0..=MAX_FAULT_S).contains(&s) {
                return Err(bad(
                    &format!("field.faults.{key}"),
                    format!("must be in [0, {MAX_FAULT_S}] s, got {s}"),
                ));
            }
        }
        if self.stranger_period > 0.0 && self.stranger_period < MIN_STRANGER_PERIOD_S {
            let problem = format!(
                "must be 0 (never) or at least {MIN_STRANGER_PERIOD_S} s, got {}",
                self.stranger_period
            );
            return Err(bad("field.faults.stranger_period", problem));
        }
        if self.repeat > MAX_REPEAT {
            let problem = format!("must be at most {MAX_REPEAT} copies, got {}", self.repeat);
            return Err(bad("field.faults.repeat", problem));
        }
        if self.stall_until < self.stall_from {
            return Err(bad(
                "field.faults.stall_until",
                format!("must not be before stall_from ({} s)", self.stall_from),
            ));
        }
        for (key, id, n) in
            [("silent_robot", self.silent_robot, robots), ("stall_camera", self.stall_camera, cameras)]
        {
            if id as usize > n {
                return Err(bad(
                    &format!("field.faults.{key}"),
                    format!("must be 0 (none) or an id 1–{n}, got {id}"),
                ));
            }
        }
        if self.clock_offset.abs() > MAX_FAULT_S {
            let problem = format!("must be within ±{MAX_FAULT_S} s, got {}", self.clock_offset);
            return Err(bad("field.faults.clock_offset", problem));
        }
        if self.clock_drift_ppm.abs() > MAX_DRIFT_PPM {
            let problem = format!("must be within ±{MAX_DRIFT_PPM} ppm, got {}", self.clock_drift_ppm);
            return Err(bad("field.faults.clock_drift_ppm", problem));
        }
        Ok(())
    }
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
    /// The Centre's UDP address (a checked UDP `[field]` has one; a ROS 2 one gives
    /// loopback port 0, which nothing binds).
    pub fn centre_addr(&self) -> SocketAddr {
        self.centre.unwrap_or(SocketAddr::from(([127, 0, 0, 1], 0)))
    }

    /// Every device as (wire name, address), cameras first, each list in the order given.
    pub fn devices(&self) -> Vec<(String, SocketAddr)> {
        let cameras = self.cameras.iter().map(|d| (camera_name(d.id), d.addr));
        let robots = self.robots.iter().map(|d| (robot_name(d.id), d.addr));
        cameras.chain(robots).collect()
    }

    /// Every camera 1..=`cameras` and robot 1..=`robots` is listed once, and no two
    /// endpoints share an address (each address already parsed when it was read).
    pub fn check(&self, cameras: usize, robots: usize) -> Result<(), Invalid> {
        match (self.transport, &self.ros2) {
            (TransportKind::Ros2, Some(ros2)) => return self.check_ros2(ros2, cameras, robots),
            (TransportKind::Ros2, None) => {
                return Err(bad("field.ros2", "transport = \"ros2\" needs a [field.ros2] section"))
            }
            (TransportKind::Udp, Some(_)) => {
                return Err(bad("field.ros2", "is for transport = \"ros2\"; this [field] is UDP"))
            }
            (TransportKind::Udp, None) => {}
        }
        let Some(centre) = self.centre else {
            return Err(bad("field.centre", "the UDP transport needs the Centre's address \"ip:port\""));
        };
        check_list("field.cameras", &self.cameras, cameras)?;
        check_list("field.robots", &self.robots, robots)?;
        let mut seen = vec![("field.centre".to_string(), centre)];
        for (name, addr) in self.devices() {
            if let Some((other, _)) = seen.iter().find(|(_, a)| *a == addr) {
                return Err(bad(&format!("field ({name})"), format!("address {addr} is also {other}'s")));
            }
            seen.push((name, addr));
        }
        self.faults.check(cameras, robots)
    }
}

impl FieldConfig {
    /// A ROS 2 `[field]`: no UDP addresses, synchronized clocks (header stamps are Unix
    /// time), and the graph's own checks.
    fn check_ros2(&self, ros2: &Ros2Field, cameras: usize, robots: usize) -> Result<(), Invalid> {
        for (key, given) in [
            ("field.centre", self.centre.is_some()),
            ("field.cameras", !self.cameras.is_empty()),
            ("field.robots", !self.robots.is_empty()),
            ("field.key_file", !self.key_file.is_empty()),
        ] {
            if given {
                return Err(bad(
                    key,
                    "is for the UDP transport; a ROS 2 [field] names topics in [field.ros2]",
                ));
            }
        }
        if self.clock != ClockPolicy::Synchronized {
            return Err(bad(
                "field.clock",
                "must be \"synchronized\" with ROS 2: header stamps are Unix time, and ROS 2 has no clock probe",
            ));
        }
        ros2.check(cameras, robots)?;
        self.faults.check(cameras, robots)
    }
}

/// An optional socket address, as [`addr`] reads one.
mod addr_opt {
    use serde::{Deserializer, Serializer};
    use std::net::SocketAddr;

    pub fn serialize<S: Serializer>(addr: &Option<SocketAddr>, s: S) -> Result<S::Ok, S::Error> {
        match addr {
            Some(a) => super::addr::serialize(a, s),
            None => s.serialize_none(),
        }
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Option<SocketAddr>, D::Error> {
        super::addr::deserialize(d).map(Some)
    }
}

/// A socket address in a scenario: the "ip:port" text, parsed as it is read, so the
/// error names the key (`field.centre: must be an address "ip:port", got "localhost"`).
mod addr {
    use serde::{de, Deserialize, Deserializer, Serializer};
    use std::net::SocketAddr;

    pub fn serialize<S: Serializer>(addr: &SocketAddr, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(addr)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<SocketAddr, D::Error> {
        let text = String::deserialize(d)?;
        text.parse().map_err(|_| de::Error::custom(format!("must be an address \"ip:port\", got {text:?}")))
    }
}

fn check_list(key: &str, list: &[FieldDevice], expected: usize) -> Result<(), Invalid> {
    let mut ids: Vec<u32> = list.iter().map(|d| d.id).collect();
    ids.sort_unstable();
    if ids != (1..=expected as u32).collect::<Vec<_>>() {
        return Err(bad(key, format!("must list ids 1–{expected} once each (the scenario's), got {ids:?}")));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn field() -> FieldConfig {
        let dev = |id, port| FieldDevice { id, addr: format!("127.0.0.1:{port}").parse().unwrap() };
        FieldConfig {
            transport: TransportKind::Udp,
            centre: Some("127.0.0.1:47800".parse().unwrap()),
            ros2: None,
            clock: ClockPolicy::Synchronized,
            key_file: String::new(),
            cameras: vec![dev(1, 47811), dev(2, 47812)],
            robots: vec![dev(1, 47821)],
            faults: FaultsConfig::default(),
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
        twice.robots[0].addr = "127.0.0.1:47812".parse().unwrap();
        assert_eq!(twice.check(2, 1).unwrap_err().problem, "address 127.0.0.1:47812 is also camera_2's");
    }

    #[test]
    fn addresses_are_parsed_when_read_and_written_back_as_given() {
        let json = serde_json::to_value(field()).unwrap();
        assert_eq!(json["centre"], "127.0.0.1:47800");
        assert_eq!(json["cameras"][1]["addr"], "127.0.0.1:47812");
        assert_eq!(serde_json::from_value::<FieldConfig>(json.clone()).unwrap(), field());
        let mut v6 = json.clone();
        v6["robots"][0]["addr"] = "[::1]:47821".into();
        let parsed: FieldConfig = serde_json::from_value(v6).unwrap();
        assert_eq!(parsed.robots[0].addr, SocketAddr::from((std::net::Ipv6Addr::LOCALHOST, 47821)));
        assert_eq!(serde_json::to_value(&parsed).unwrap()["robots"][0]["addr"], "[::1]:47821");
        for bad in ["localhost", "127.0.0.1", "127.0.0.1:99999", ""] {
            let mut garbled = json.clone();
            garbled["centre"] = bad.into();
            let e = serde_json::from_value::<FieldConfig>(garbled).unwrap_err().to_string();
            assert_eq!(e, format!("must be an address \"ip:port\", got {bad:?}"), "{bad}");
        }
    }

    #[test]
    fn faults_are_checked_by_key() {
        let key = |faults: FaultsConfig| {
            let f = FieldConfig { faults, ..field() };
            f.check(2, 1).err().map(|e| e.key)
        };
        assert_eq!(key(FaultsConfig::default()), None, "no faults is valid");
        let all = FaultsConfig {
            corrupt: 1.0,
            stall_camera: 2,
            stall_from: 1.0,
            stall_until: 1.0,
            ..Default::default()
        };
        assert_eq!(key(all), None, "edges are allowed: certain corruption, an empty stall");
        let k = |s: &str| Some(s.to_string());
        assert_eq!(key(FaultsConfig { duplicate: 1.5, ..Default::default() }), k("field.faults.duplicate"));
        assert_eq!(key(FaultsConfig { jitter: -0.1, ..Default::default() }), k("field.faults.jitter"));
        assert_eq!(key(FaultsConfig { delay: f64::NAN, ..Default::default() }), k("field.faults.delay"));
        assert_eq!(
            key(FaultsConfig { stranger_period: 0.001, ..Default::default() }),
            k("field.faults.stranger_period")
        );
        assert_eq!(key(FaultsConfig { repeat: 99, ..Default::default() }), None, "100x the rate");
        assert_eq!(key(FaultsConfig { repeat: 100, ..Default::default() }), k("field.faults.repeat"));
        let backwards = FaultsConfig { stall_from: 2.0, stall_until: 1.0, ..Default::default() };
        assert_eq!(key(backwards), k("field.faults.stall_until"));
        assert_eq!(
            key(FaultsConfig { silent_robot: 2, ..Default::default() }),
            k("field.faults.silent_robot"),
            "one robot"
        );
        assert_eq!(
            key(FaultsConfig { stall_camera: 3, ..Default::default() }),
            k("field.faults.stall_camera")
        );
        assert_eq!(
            key(FaultsConfig { clock_drift_ppm: -2e4, ..Default::default() }),
            k("field.faults.clock_drift_ppm")
        );
        assert_eq!(
            key(FaultsConfig { clock_offset: -5.0, ..Default::default() }),
            None,
            "a clock may be behind"
        );
    }
}
