//! A capture under attack, through both binaries on loopback: `formlog emulate` plays
//! every device but camera_4, which the test plays itself (docs/PROTOCOL.md's protocol
//! through `encode_to` and a `Gate`), so that it can also do what a spoofer at its address
//! would: replay what it sent in an earlier run or earlier in this one, say hello in a new
//! session, and send ten thousand hostile datagrams. The capture must refuse each for what
//! it is, count every one, keep hearing the genuine camera, and run on to its end.

use crate::common;
use common::*;
use formlog_core::field::{encode_to, read_key, Gate, Key};
use formlog_schemas::wire::{Body, Envelope, CENTRE, WIRE_VERSION};
use formlog_schemas::{Pose2D, RobotId};
use rand_chacha::ChaCha8Rng;
use rand_core::{RngCore, SeedableRng};
use serde_json::Value;
use std::collections::BTreeMap;
use std::net::{SocketAddr, UdpSocket};
use std::path::Path;
use std::process::{Child, Stdio};
use std::time::{Duration, Instant};

const NAME: &str = "camera_4";

fn port_of(set: &str) -> u16 {
    set.rsplit(':').next().unwrap().trim_end_matches('"').parse().unwrap()
}

fn spawn(a: &[&str]) -> Child {
    formlog().args(a).stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().unwrap()
}

/// One datagram the camera sent, and whether it was signed for the Centre's session.
#[derive(Clone)]
struct SentDatagram {
    bytes: Vec<u8>,
    bound: bool,
}

/// camera_4, as the protocol says a camera behaves (it answers pings, measures nothing).
struct Camera {
    socket: UdpSocket,
    centre: SocketAddr,
    gate: Gate,
    key: Option<Key>,
    session: u64,
    seq: u64,
    joined: bool,
    goodbye: bool,
    sent: Vec<SentDatagram>,
    pings_heard: Vec<Instant>,
    /// Frozen: it hears, and answers nothing (a hung device).
    frozen: bool,
}

impl Camera {
    /// The camera on camera_4's address of `sets`, in a session of the current Unix time.
    fn new(sets: &[String], key: Option<Key>) -> Camera {
        let centre = SocketAddr::from(([127, 0, 0, 1], port_of(&sets[0])));
        let socket = UdpSocket::bind(("127.0.0.1", port_of(&sets[4]))).unwrap();
        socket.set_read_timeout(Some(Duration::from_millis(2))).unwrap();
        let session = common::unix_now_ns();
        let gate = Gate::new(&[(CENTRE.to_string(), centre)], 3, key.clone(), session);
        let (joined, goodbye) = (false, false);
        Camera {
            socket,
            centre,
            gate,
            key,
            session,
            seq: 0,
            joined,
            goodbye,
            sent: vec![],
            pings_heard: vec![],
            frozen: false,
        }
    }

    fn envelope(&self, session: u64, seq: u64, body: Body) -> Envelope {
        Envelope {
            v: WIRE_VERSION,
            sender: NAME.into(),
            session,
            seq,
            sent_at_ns: common::unix_now_ns(),
            body,
        }
    }

    /// Sends `body` in its session, signed for the Centre's session once it knows it.
    fn send(&mut self, body: Body) {
        self.seq += 1;
        let e = self.envelope(self.session, self.seq, body);
        let to = self.gate.session_of(&self.centre);
        let bytes = encode_to(&e, self.key.as_ref(), to.unwrap_or(0));
        self.socket.send_to(&bytes, self.centre).unwrap();
        self.sent.push(SentDatagram { bytes, bound: to.is_some() });
    }

    fn send_raw(&self, bytes: &[u8]) {
        self.socket.send_to(bytes, self.centre).unwrap();
    }

    /// Serves the Centre until its goodbye or `limit`: hello every 100 ms until joined,
    /// a pong for every ping. `between` runs at every turn (the attack).
    fn serve(&mut self, limit: Duration, mut between: impl FnMut(&mut Camera)) {
        let (start, mut next_hello) = (common::now(), common::now());
        let mut buf = [0u8; 2048];
        while !self.goodbye && start.elapsed() < limit {
            if !self.joined && common::now() >= next_hello {
                self.send(Body::Hello {});
                next_hello += Duration::from_millis(100);
            }
            if let Ok((n, from)) = self.socket.recv_from(&mut buf) {
                self.on_datagram(from, &buf[..n]);
            }
            between(self);
        }
    }

    fn on_datagram(&mut self, from: SocketAddr, bytes: &[u8]) {
        let Ok(a) = self.gate.admit(from, bytes, common::unix_now_ns()) else { return };
        let keyless = self.key.is_none();
        self.joined |= !matches!(a.envelope.body, Body::Hello {}) || keyless;
        match a.envelope.body {
            Body::Ping {} if !self.frozen => {
                self.pings_heard.push(common::now());
                self.send(Body::Pong { ping_seq: a.envelope.seq, received_at_ns: common::unix_now_ns() });
            }
            Body::Goodbye {} => self.goodbye = true,
            _ => {}
        }
    }
}

/// A capture of `seconds` with camera_4 played by `camera`; the capture's output, the
/// recording's `info --json` and the emulator's exit code.
fn capture(
    dir: &Path,
    name: &str,
    sets: &[String],
    seconds: u32,
    camera: &mut Camera,
    attack: impl FnMut(&mut Camera),
) -> (std::process::Output, Value) {
    let mut sets = sets.to_vec();
    sets.push(format!("run.duration={seconds}"));
    let emulator = spawn(&field_args("emulate", &sets, &["--without", NAME]));
    let out = dir.join(name);
    let capture =
        spawn(&field_args("capture", &sets, &["--strategy", "centralized", "--out", out.to_str().unwrap()]));
    camera.serve(Duration::from_secs(u64::from(seconds) + 20), attack);
    let o = capture.wait_with_output().unwrap();
    assert_eq!(emulator.wait_with_output().unwrap().status.code(), Some(0));
    let info =
        if out.exists() { json(&run(&["info", out.to_str().unwrap(), "--json"])) } else { Value::Null };
    (o, info)
}

/// camera_4's entry in the recording's last `/network/counts`.
fn last_counts(file: &Path) -> (Value, Value) {
    let (_, counts) = logged_messages(file, "/network/counts").pop().expect("counts are recorded");
    let mine = counts["devices"].as_array().unwrap().iter().find(|d| d["device"] == NAME).unwrap().clone();
    (counts, mine)
}

fn by_reason(info: &Value) -> BTreeMap<String, u64> {
    let r = info["field"]["rejected"]["by_reason"].as_object().cloned().unwrap_or_default();
    r.into_iter().map(|(k, v)| (k, v.as_u64().unwrap())).collect()
}

#[test]
fn with_a_key_datagrams_of_an_earlier_run_and_replays_of_this_one_are_refused_and_blind_nobody() {
    let dir = tempfile::tempdir().unwrap();
    let key_path = dir.path().join("lab.key");
    std::fs::write(&key_path, "a shared lab secret\n").unwrap();
    let key_set = format!("field.key_file=\"{}\"", key_path.display());
    let key = read_key(key_path.to_str().unwrap()).unwrap();
    // An earlier run, whose every datagram a sniffer kept.
    let mut sets = free_ports();
    sets.push(key_set.clone());
    let mut earlier = Camera::new(&sets, key.clone());
    let (o, _) = capture(dir.path(), "earlier.mcap", &sets, 2, &mut earlier, |_| {});
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let kept = earlier.sent.clone();
    assert!(kept.iter().any(|d| d.bound) && kept.iter().any(|d| !d.bound), "hellos unbound, the rest bound");
    drop(earlier);
    // This run: one second in, the sniffer replays all of it, then this run's datagrams so far.
    let mut camera = Camera::new(&sets, key);
    let (mut replayed_now, mut attacked_at) = (Vec::new(), None);
    let (o, info) = capture(dir.path(), "attacked.mcap", &sets, 4, &mut camera, |c| {
        let first_ping = c.pings_heard.first().copied();
        if attacked_at.is_none() && first_ping.is_some_and(|t| t.elapsed() > Duration::from_secs(1)) {
            kept.iter().for_each(|d| c.send_raw(&d.bytes));
            replayed_now = c.sent.clone();
            replayed_now.iter().for_each(|d| c.send_raw(&d.bytes));
            attacked_at = Some(common::now());
        }
    });
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let attacked_at = attacked_at.expect("the attack ran");
    let err = stderr(&o);
    assert!(!err.contains("restarted") && !err.contains("camera_4 silent"), "{err}");
    // Unbound hellos ask for a welcome and change nothing; everything bound to the earlier
    // run fails its tag; this run's bound datagrams, again, are replays.
    let count = |v: &[SentDatagram], bound: bool| v.iter().filter(|d| d.bound == bound).count() as u64;
    let want = BTreeMap::from([
        ("bad_signature".to_string(), count(&kept, true)),
        ("replayed".to_string(), count(&replayed_now, true)),
    ]);
    let mut got = by_reason(&info);
    // Unbound hellos, replayed or the devices' own before their welcome, are answered and
    // refused as no sign of life.
    let unbound = got.remove("unbound").unwrap_or(0);
    assert!(unbound >= count(&kept, false) + count(&replayed_now, false), "{info}");
    assert_eq!(got, want, "{info}");
    let (_, mine) = last_counts(&dir.path().join("attacked.mcap"));
    assert_eq!(mine["restarts"], 0, "{mine}");
    // The camera was never blinded: pings kept coming and its pongs were admitted (all but
    // perhaps the last, if it arrived after the Centre stopped reading).
    assert!(camera.pings_heard.iter().filter(|t| **t > attacked_at).count() >= 4, "{mine}");
    assert!(mine["pongs"].as_u64().unwrap() + 1 >= pongs_sent(&camera), "{mine}");
}

fn pongs_sent(camera: &Camera) -> u64 {
    camera.sent.iter().filter(|d| String::from_utf8_lossy(&d.bytes).contains("\"pong\"")).count() as u64
}

/// Whether the camera has been heard pinged for over `after` (the run is well under way).
fn pinged_for(c: &Camera, after: Duration) -> bool {
    c.pings_heard.first().is_some_and(|t| t.elapsed() > after)
}

#[test]
fn with_a_key_replayed_unbound_hellos_are_no_sign_of_life_and_a_frozen_camera_is_said_silent() {
    let dir = tempfile::tempdir().unwrap();
    let key_path = dir.path().join("lab.key");
    std::fs::write(&key_path, "a shared lab secret\n").unwrap();
    let key = read_key(key_path.to_str().unwrap()).unwrap();
    let mut sets = free_ports();
    sets.push(format!("field.key_file=\"{}\"", key_path.display()));
    let mut camera = Camera::new(&sets, key);
    // A second into the run camera_4 freezes: it answers nothing, and a sniffer replays one
    // of its unbound hellos (signed for no session, valid in any run) every 250 ms instead.
    let (mut replays, mut next) = (0u64, None::<Instant>);
    let (o, info) = capture(dir.path(), "frozen.mcap", &sets, 5, &mut camera, |c| {
        if !pinged_for(c, Duration::from_secs(1)) {
            return;
        }
        c.frozen = true;
        if next.is_none_or(|t| common::now() >= t) {
            let hello = c.sent.iter().find(|d| !d.bound).expect("an unbound hello was sent").bytes.clone();
            c.send_raw(&hello);
            replays += 1;
            next = Some(common::now() + Duration::from_millis(250));
        }
    });
    assert_eq!(o.status.code(), Some(0), "the other cameras go on: {}", stderr(&o));
    assert!(replays >= 10, "{replays} replays");
    let err = stderr(&o);
    assert!(err.contains("camera_4 silent: nothing heard for"), "the frozen camera is said silent: {err}");
    let (_, mine) = last_counts(&dir.path().join("frozen.mcap"));
    assert_eq!(mine["silent"], true, "{mine}");
    // Each replay was refused as unbound (with the camera's own hellos before its welcome),
    // none accepted: camera_4's accepted count is what it sent bound, at most.
    assert!(by_reason(&info)["unbound"] >= replays, "{info}");
    let bound_sent = camera.sent.iter().filter(|d| d.bound).count() as u64;
    assert!(mine["accepted"].as_u64().unwrap() <= bound_sent, "{mine}");
}

#[test]
fn without_a_key_spoofed_hellos_and_numbers_far_ahead_blind_nobody_and_are_never_adopted() {
    let dir = tempfile::tempdir().unwrap();
    let sets = free_ports();
    let mut camera = Camera::new(&sets, None);
    let mut attacked_at = None;
    let (o, info) = capture(dir.path(), "spoofed.mcap", &sets, 4, &mut camera, |c| {
        if attacked_at.is_none() && pinged_for(c, Duration::from_secs(1)) {
            // An earlier run's hello (an older session), a stranger's in the next two
            // sessions (which pushed the genuine one out), one in session 2⁶⁴ − 1, and a
            // pong in the genuine session at seq 2⁶⁴ − 1.
            for session in [c.session - 1_000_000_000, c.session + 1, c.session + 2, u64::MAX] {
                c.send_raw(&encode_to(&c.envelope(session, 1, Body::Hello {}), None, 0));
            }
            let pong = Body::Pong { ping_seq: 1, received_at_ns: common::unix_now_ns() };
            c.send_raw(&encode_to(&c.envelope(c.session, u64::MAX, pong), None, 0));
            attacked_at = Some(common::now());
        }
    });
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let attacked_at = attacked_at.expect("the attack ran");
    let err = stderr(&o);
    assert!(!err.contains("camera_4 restarted") && !err.contains("camera_4 silent"), "{err}");
    let want = BTreeMap::from([("session".to_string(), 3), ("out_of_range".to_string(), 2)]);
    assert_eq!(by_reason(&info), want, "{info}");
    let (_, mine) = last_counts(&dir.path().join("spoofed.mcap"));
    assert_eq!(mine["restarts"], 0, "{mine}");
    // Nothing went missing: the jump was not taken for 2⁶⁴ − 2 lost datagrams.
    assert!(mine["missing"].as_u64().unwrap() <= 2, "{mine}");
    assert!(camera.pings_heard.iter().filter(|t| **t > attacked_at).count() >= 4);
    // The genuine camera's pongs after the attack were admitted too.
    assert!(mine["pongs"].as_u64().unwrap() + 1 >= pongs_sent(&camera), "{mine}");
}

#[test]
fn a_flood_of_hellos_in_rising_sessions_restarts_nothing_and_writes_no_flood() {
    const FLOOD: u64 = 5_000;
    let dir = tempfile::tempdir().unwrap();
    let sets = free_ports();
    let mut camera = Camera::new(&sets, None);
    let mut sent = 0u64;
    let (o, info) = capture(dir.path(), "hellos.mcap", &sets, 4, &mut camera, |c| {
        let Some(first_ping) = c.pings_heard.first().copied() else { return };
        // Two per millisecond from half a second in: 2.5 s of hellos, inside the run.
        let due = (first_ping.elapsed().saturating_sub(Duration::from_millis(500)).as_micros() as u64 / 500)
            .min(FLOOD);
        while sent < due {
            sent += 1;
            c.send_raw(&encode_to(&c.envelope(c.session + sent, 1, Body::Hello {}), None, 0));
        }
    });
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert_eq!(sent, FLOOD);
    let err = stderr(&o);
    assert!(!err.contains("restarted"), "no restart said: {err}");
    assert!(!err.contains("camera_4 silent"), "{err}");
    let file = dir.path().join("hellos.mcap");
    let (counts, mine) = last_counts(&file);
    assert_eq!(mine["restarts"], 0, "{mine}");
    let dropped = counts["kernel_dropped"].as_u64().unwrap_or(0);
    assert_eq!(by_reason(&info)["session"] + dropped, FLOOD, "each refused, counted: {info}");
    // The counts are recorded once a second and at the end, not once a hello.
    let records = logged_messages(&file, "/network/counts").len();
    assert!(records <= 10, "{records} /network/counts records");
    assert!(mine["pongs"].as_u64().unwrap() + 1 >= pongs_sent(&camera), "{mine}");
}

/// The fuzz's draws: ChaCha8 from a fixed seed, the same on every run.
struct Draws(ChaCha8Rng);

impl Draws {
    fn next(&mut self) -> u64 {
        self.0.next_u64()
    }

    fn below(&mut self, n: u64) -> u64 {
        self.next() % n
    }
}

fn measurement(robot: u32, acquired_at_ns: u64, x: f64) -> Body {
    let robot_id = RobotId::try_from(robot).unwrap();
    Body::Measurement { robot_id, request_id: 1, acquired_at_ns, pose: Pose2D { x, y: 0.0, theta: 0.0 } }
}

/// One hostile datagram of a drawn class and the reason it must be refused for; sent from
/// the camera's address unless `stranger` is given.
fn hostile(c: &Camera, d: &mut Draws, stranger: &UdpSocket) -> &'static str {
    let ahead = c.seq + 1 + d.below(1_000_000);
    let valid = |body| serde_json::to_vec(&c.envelope(c.session, ahead, body)).unwrap();
    let (bytes, reason) = match d.below(10) {
        0 => {
            ((0..1 + d.below(200)).map(|i| if i == 0 { b'{' } else { d.next() as u8 }).collect(), "malformed")
        }
        1 => (vec![b' '; 1473 + d.below(3000) as usize], "oversized"),
        2 => {
            let text = String::from_utf8(valid(Body::Pong { ping_seq: 1, received_at_ns: 0 })).unwrap();
            (text.replacen("\"v\":1", "\"v\":2", 1).into_bytes(), "version")
        }
        3 => {
            let e = Envelope { sender: "camera_1".into(), ..c.envelope(c.session, ahead, Body::Hello {}) };
            (serde_json::to_vec(&e).unwrap(), "unknown_sender")
        }
        4 => {
            let other = c.session.wrapping_add(1 + d.below(1 << 40));
            (
                serde_json::to_vec(&c.envelope(other, ahead, measurement(1, common::unix_now_ns(), 0.5)))
                    .unwrap(),
                "session",
            )
        }
        5 => (c.sent[d.below(c.sent.len() as u64) as usize].bytes.clone(), "replayed"),
        6 => (valid(Body::Ping {}), "forbidden_kind"),
        7 => {
            let body = match d.below(3) {
                0 => measurement(99, common::unix_now_ns(), 0.5),
                1 => measurement(1, 0, 0.5),
                _ => measurement(1, u64::MAX, 0.5),
            };
            (valid(body), "out_of_range")
        }
        8 => {
            let text = String::from_utf8(valid(measurement(1, common::unix_now_ns(), 0.5))).unwrap();
            (text.replacen("\"robot_id\":1", "\"robot_id\":0", 1).into_bytes(), "out_of_range")
        }
        _ => {
            stranger.send_to(&valid(measurement(1, common::unix_now_ns(), 0.5)), c.centre).unwrap();
            return "unknown_sender";
        }
    };
    c.send_raw(&bytes);
    reason
}

#[test]
fn ten_thousand_hostile_datagrams_are_each_refused_for_what_they_are_and_counted_whole() {
    const FUZZ: u64 = 10_000;
    let dir = tempfile::tempdir().unwrap();
    let sets = free_ports();
    let mut camera = Camera::new(&sets, None);
    let stranger = UdpSocket::bind("127.0.0.1:0").unwrap();
    let (mut draws, mut sent, mut want) =
        (Draws(ChaCha8Rng::seed_from_u64(22)), 0u64, BTreeMap::<String, u64>::new());
    let (o, info) = capture(dir.path(), "fuzzed.mcap", &sets, 5, &mut camera, |c| {
        let Some(first_ping) = c.pings_heard.first().copied() else { return };
        let since = first_ping.elapsed().saturating_sub(Duration::from_millis(500));
        // Four per millisecond from half a second in: 2.5 s of fuzz, well inside the run.
        let due = (since.as_micros() as u64 / 250).min(FUZZ);
        while sent < due {
            *want.entry(hostile(c, &mut draws, &stranger).to_string()).or_default() += 1;
            sent += 1;
        }
    });
    assert_eq!(o.status.code(), Some(0), "the fuzz stops nothing: {}", stderr(&o));
    assert_eq!(sent, FUZZ, "the whole fuzz was sent within the run");
    assert_eq!(want.len(), 8, "every reason was drawn: {want:?}");
    let file = dir.path().join("fuzzed.mcap");
    let (counts, mine) = last_counts(&file);
    let n = |k: &str| counts[k].as_u64().unwrap();
    assert_eq!(n("received"), n("accepted") + n("refused"), "{counts}");
    let devices_accepted: u64 =
        counts["devices"].as_array().unwrap().iter().map(|d| d["accepted"].as_u64().unwrap()).sum();
    assert_eq!(devices_accepted, n("accepted"), "{counts}");
    let dropped = counts["kernel_dropped"].as_u64().unwrap_or(0);
    let got = by_reason(&info);
    assert_eq!(got.values().sum::<u64>(), n("refused"), "{info}");
    if dropped == 0 {
        assert_eq!(got, want, "each refused for what it is");
    } else {
        assert!(n("refused") + dropped >= FUZZ && n("refused") <= FUZZ, "{counts} {want:?}");
        for (reason, k) in &got {
            assert!(k <= &want[reason], "{reason}: {k} > {}", want[reason]);
        }
    }
    // Nothing hostile reached the Centre: of camera_4 it admitted at most what the genuine
    // camera sent (its first hellos may have gone before the Centre listened).
    assert!(mine["accepted"].as_u64().unwrap() <= camera.sent.len() as u64, "{mine}");
    assert!(mine["pongs"].as_u64().unwrap() + 1 + dropped >= pongs_sent(&camera), "{mine}");
    assert_eq!(run(&["replay", file.to_str().unwrap()]).status.code(), Some(0));
}
