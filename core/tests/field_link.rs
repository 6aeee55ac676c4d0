//! The Centre's end of the network on loopback: the hello handshake, clock probes, and
//! untrusted datagrams (a seeded fuzz: every one refused, counted by reason, none a crash).

use formlog_core::config::{ClockPolicy, FieldConfig, FieldDevice};
use formlog_core::field::{await_devices, probe_clocks, CaptureError};
use formlog_core::field::{encode, Reason};
use formlog_core::field::{Incoming, Link};
use formlog_core::runtime::StopToken;
use formlog_schemas::wire::{Body, Envelope, WIRE_VERSION};
use std::net::UdpSocket;
use std::time::Duration;

/// A field section with one camera and one robot on loopback ports the OS picked.
fn field(camera: &UdpSocket, robot: &UdpSocket) -> FieldConfig {
    let dev = |id, s: &UdpSocket| FieldDevice { id, addr: s.local_addr().unwrap() };
    FieldConfig {
        transport: Default::default(),
        centre: Some("127.0.0.1:0".parse().unwrap()),
        ros2: None,
        clock: ClockPolicy::Estimated,
        key_file: String::new(),
        cameras: vec![dev(1, camera)],
        robots: vec![dev(1, robot)],
        faults: Default::default(),
    }
}

fn loopback() -> UdpSocket {
    let s = UdpSocket::bind("127.0.0.1:0").unwrap();
    s.set_read_timeout(Some(Duration::from_secs(2))).unwrap();
    s
}

fn hello(name: &str, seq: u64) -> Vec<u8> {
    let e = Envelope {
        v: WIRE_VERSION,
        sender: name.into(),
        session: 42,
        seq,
        sent_at_ns: 0,
        body: Body::Hello {},
    };
    encode(&e, None)
}

#[test]
fn devices_are_awaited_welcomed_and_missing_ones_named() {
    let (camera, robot) = (loopback(), loopback());
    let mut link = Link::open(&field(&camera, &robot), 1, None).unwrap();
    let centre = link.local_addr();
    camera.send_to(&hello("camera_1", 1), centre).unwrap();
    let err = await_devices(&mut link, Duration::from_millis(300), &StopToken::new()).unwrap_err();
    assert!(
        matches!(&err, CaptureError::Missing { missing, .. } if missing == &["robot_1".to_string()]),
        "{err}"
    );
    // The camera got the Centre's hello (the welcome).
    let mut buf = [0u8; 1500];
    let (n, _) = camera.recv_from(&mut buf).unwrap();
    let welcome: Envelope = serde_json::from_slice(&buf[..n]).unwrap();
    assert_eq!((welcome.sender.as_str(), welcome.body), ("centre", Body::Hello {}));
    robot.send_to(&hello("robot_1", 1), centre).unwrap();
    await_devices(&mut link, Duration::from_secs(2), &StopToken::new()).unwrap();
}

#[test]
fn a_device_that_answers_pings_gets_its_clock_estimated() {
    let (camera, robot) = (loopback(), loopback());
    let mut link = Link::open(&field(&camera, &robot), 1, None).unwrap();
    let centre = link.local_addr();
    // The camera's clock runs 5 s ahead of a clock started just after the Centre's: it
    // answers every ping with its own time at once.
    camera.send_to(&hello("camera_1", 1), centre).unwrap();
    robot.send_to(&hello("robot_1", 1), centre).unwrap();
    await_devices(&mut link, Duration::from_secs(2), &StopToken::new()).unwrap();
    #[allow(clippy::disallowed_methods)] // a fake camera's own clock, off the Centre's: RULES §3
    let origin = std::time::Instant::now();
    let answer = std::thread::spawn(move || {
        let mut buf = [0u8; 1500];
        let mut seq = 1;
        while let Ok((n, from)) = camera.recv_from(&mut buf) {
            let e: Envelope = serde_json::from_slice(&buf[..n]).unwrap();
            if e.body != (Body::Ping {}) {
                continue;
            }
            seq += 1;
            let device_now = 5_000_000_000 + origin.elapsed().as_nanos() as u64;
            let body = Body::Pong { ping_seq: e.seq, received_at_ns: device_now };
            let pong = Envelope {
                v: WIRE_VERSION,
                sender: "camera_1".into(),
                session: 42,
                seq,
                sent_at_ns: device_now,
                body,
            };
            camera.send_to(&encode(&pong, None), from).unwrap();
        }
    });
    probe_clocks(&mut link, 5);
    let (offset, rtt) = link.devices[0].clock.measured().expect("pongs arrived");
    // Device − Centre = 5 s plus the gap between the Centre's clock start and `origin`
    // (both taken within this test, well under 1 s apart).
    assert!((4_000_000_000..=5_000_000_000).contains(&offset), "offset {offset}");
    assert!((0..50_000_000).contains(&rtt), "round trip {rtt}");
    drop(link);
    let _ = answer.join();
}

/// A reproducible stream of bytes (xorshift): no randomness from the environment.
struct Bytes(u64);
impl Bytes {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }
    fn datagram(&mut self, valid: &[u8]) -> Vec<u8> {
        match self.next() % 4 {
            // Noise of any length up to past the limit.
            0 => (0..self.next() % 1600).map(|_| self.next() as u8).collect(),
            // A valid datagram with bytes flipped.
            1 => {
                let mut d = valid.to_vec();
                for _ in 0..1 + self.next() % 4 {
                    let i = (self.next() as usize) % d.len();
                    d[i] ^= 1 << (self.next() % 8);
                }
                d
            }
            // Cut short.
            2 => valid[..(self.next() as usize) % valid.len()].to_vec(),
            // Well-formed JSON that is not an envelope of ours.
            _ => format!("{{\"v\":1,\"sender\":\"robot_{}\",\"kind\":\"x\"}}", self.next() % 9).into_bytes(),
        }
    }
}

#[test]
fn ten_thousand_bad_datagrams_are_each_refused_and_counted() {
    let (camera, robot) = (loopback(), loopback());
    let stranger = loopback();
    let mut link = Link::open(&field(&camera, &robot), 1, None).unwrap();
    let centre = link.local_addr();
    let valid = hello("camera_1", 1);
    let mut bytes = Bytes(0x5eed);
    let (mut refused, mut accepted) = (0u64, 0u64);
    for i in 0..10_000 {
        // From the camera's own address (the gate's checks) and from a stranger's.
        let from = if i % 5 == 0 { &stranger } else { &camera };
        from.send_to(&bytes.datagram(&valid), centre).unwrap();
        match link.receive(Duration::from_millis(500)) {
            Incoming::Rejected(r) => {
                assert!(r.first_bytes.len() <= 128 && r.length <= 1600);
                refused += 1;
            }
            Incoming::Counted => refused += 1,
            Incoming::Accepted { .. } => accepted += 1,
            Incoming::Clock(c) => panic!("no ping was sent, yet a clock sample: {c:?}"),
            Incoming::Idle => panic!("datagram {i} vanished"),
        }
    }
    // A bit flip can leave a valid hello (a different session or seq): those few pass the
    // gate, and nothing else does.
    assert_eq!(refused + accepted, 10_000);
    assert!(accepted < 100, "{accepted} accepted");
    let counted: u64 = link.rejected().values().sum();
    assert_eq!(counted, refused);
    let counts = link.link_counts();
    assert_eq!((counts.received, counts.accepted, counts.refused), (10_000, accepted, refused));
    assert!(link.rejected()[&Reason::UnknownSender] >= 2_000, "the stranger's fifth, at least");
    assert!(link.rejected().contains_key(&Reason::Malformed));
    assert!(link.rejected().contains_key(&Reason::Oversized));
}

#[test]
fn the_largest_udp_datagram_is_refused_as_oversized_with_its_true_length() {
    let (camera, robot) = (loopback(), loopback());
    let mut link = Link::open(&field(&camera, &robot), 1, None).unwrap();
    // 65 507 bytes: the most an IPv4 UDP datagram carries; the Centre reads at most 1473.
    camera.send_to(&vec![b' '; 65_507], link.local_addr()).unwrap();
    match link.receive(Duration::from_secs(2)) {
        Incoming::Rejected(r) => {
            assert_eq!((r.reason.as_str(), r.length), ("oversized", 65_507));
            assert!(r.detail.starts_with("65507 bytes"), "{}", r.detail);
        }
        other => panic!("{other:?}"),
    }
}

#[cfg(target_os = "linux")]
#[test]
fn datagrams_the_kernel_dropped_are_counted() {
    let (camera, robot) = (loopback(), loopback());
    let mut link = Link::open(&field(&camera, &robot), 1, None).unwrap();
    assert_eq!(link.link_counts().kernel_dropped, Some(0));
    // Far more than the socket's receive buffer holds (≈ 200 KiB by default, each
    // datagram costing ≥ 1 KiB of it), sent while nobody reads.
    let centre = link.local_addr();
    let sent = 20_000u64;
    for _ in 0..sent {
        camera.send_to(&[b'x'; 1000], centre).unwrap();
    }
    let mut read = 0u64;
    let mut drain = |link: &mut Link| {
        while let Incoming::Rejected(_) | Incoming::Counted = link.receive(Duration::from_millis(200)) {
            read += 1;
        }
    };
    drain(&mut link);
    // The kernel stamps its count on a datagram queued after the drops: the next one.
    camera.send_to(b"after the flood", centre).unwrap();
    drain(&mut link);
    let counts = link.link_counts();
    let dropped = counts.kernel_dropped.unwrap();
    assert!(dropped > 0, "the buffer overflowed: read {read} of {sent}");
    assert_eq!(read, counts.received);
    // Loopback loses nothing on the way: every datagram sent was read or dropped.
    assert_eq!(read + dropped, sent + 1, "read {read}, dropped {dropped}");
}
