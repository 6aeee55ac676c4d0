//! `formlog emulate` end to end, against a fake Centre in the test: a UDP socket on
//! 127.0.0.1 that speaks wire protocol v1 (docs/PROTOCOL.md) through `encode` and a `Gate`.
//! Timing bounds are loose (a 2-core CI machine); exact values come from the emulator's
//! own clock (acquisition and application instants, the truth recording).

use crate::common;

use common::{messages, stderr};
use formlog_core::field::{encode, Gate, Reason};
use formlog_schemas::wire::{Body, Envelope, CENTRE, WIRE_VERSION};
use formlog_schemas::RobotId;
use serde_json::Value;
use std::io::Read;
use std::net::{SocketAddr, UdpSocket};
use std::process::{Child, Stdio};
use std::time::Duration;

const CAMERAS: usize = 4;
const ROBOTS: usize = 3;

fn free_addr() -> SocketAddr {
    SocketAddr::from(([127, 0, 0, 1], common::free_port()))
}

/// The fake Centre and the emulator it talks to.
struct Centre {
    socket: UdpSocket,
    gate: Gate,
    devices: Vec<(String, SocketAddr)>,
    seq: u64,
    child: Child,
}

impl Centre {
    /// Starts `formlog emulate` on field-loopback with free ports and `extra` arguments.
    fn start(extra: &[&str]) -> Centre {
        let socket = UdpSocket::bind("127.0.0.1:0").unwrap();
        socket.set_read_timeout(Some(Duration::from_millis(20))).unwrap();
        let mut devices = Vec::new();
        let mut args =
            vec!["emulate".to_string(), "--scenario".into(), "field-loopback".into(), "--json".into()];
        args.push("--set".into());
        args.push(format!("field.centre={}", socket.local_addr().unwrap()));
        for (kind, n) in [("camera", CAMERAS), ("robot", ROBOTS)] {
            for i in 0..n {
                let addr = free_addr();
                args.push("--set".into());
                args.push(format!("field.{kind}s.{i}.addr={addr}"));
                devices.push((format!("{kind}_{}", i + 1), addr));
            }
        }
        args.extend(extra.iter().map(|s| s.to_string()));
        let child =
            common::formlog().args(&args).stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().unwrap();
        let gate = Gate::new(&devices, ROBOTS as u32, None, 99);
        Centre { socket, gate, devices, seq: 0, child }
    }

    fn addr(&self, name: &str) -> SocketAddr {
        self.devices.iter().find(|(n, _)| n == name).unwrap().1
    }

    /// Sends `body` to device `name`; returns the envelope's seq.
    fn send(&mut self, name: &str, body: Body) -> u64 {
        self.seq += 1;
        let e = Envelope {
            v: WIRE_VERSION,
            sender: CENTRE.into(),
            session: 99,
            seq: self.seq,
            sent_at_ns: common::unix_now_ns(),
            body,
        };
        self.socket.send_to(&encode(&e, None), self.addr(name)).unwrap();
        self.seq
    }

    /// Every datagram the gate admits within `d`, with its arrival (Unix ns); the
    /// rejections' reasons apart.
    fn collect(&mut self, d: Duration) -> (Vec<(u64, Envelope)>, Vec<Reason>) {
        let (mut ok, mut bad) = (Vec::new(), Vec::new());
        let end = common::now() + d;
        let mut buf = [0u8; 2048];
        while common::now() < end {
            let Ok((n, from)) = self.socket.recv_from(&mut buf) else { continue };
            match self.gate.admit(from, &buf[..n], common::unix_now_ns()) {
                Ok(a) => ok.push((common::unix_now_ns(), a.envelope)),
                Err(r) => bad.push(r.reason),
            }
        }
        (ok, bad)
    }

    /// Waits for a first hello: the emulator's sockets are bound.
    fn wait_until_up(&mut self) {
        let end = common::now() + Duration::from_secs(10);
        while common::now() < end {
            if !self.collect(Duration::from_millis(50)).0.is_empty() {
                return;
            }
            self.assert_running();
        }
        panic!("no hello from the emulator within 10 s");
    }

    /// Fails with the emulator's stderr when it has ended.
    fn assert_running(&mut self) {
        if let Some(status) = self.child.try_wait().unwrap() {
            let mut err = String::new();
            self.child.stderr.take().unwrap().read_to_string(&mut err).unwrap();
            panic!("the emulator ended ({status}) before saying hello: {err}");
        }
    }

    /// Waits for every device's hello and welcomes each; returns the hellos seen.
    fn welcome_all(&mut self) -> Vec<Envelope> {
        let mut hellos = Vec::new();
        let end = common::now() + Duration::from_secs(10);
        while common::now() < end
            && self.devices.iter().any(|(n, _)| !hellos.iter().any(|h: &Envelope| &h.sender == n))
        {
            hellos.extend(self.collect(Duration::from_millis(50)).0.into_iter().map(|(_, e)| e));
            self.assert_running();
        }
        let names: Vec<String> = self.devices.iter().map(|(n, _)| n.clone()).collect();
        for n in &names {
            assert!(hellos.iter().any(|h| &h.sender == n), "no hello from {n}");
            self.send(n, Body::Hello {});
        }
        hellos
    }

    fn ping_all_for(&mut self, d: Duration) -> Vec<(u64, Envelope)> {
        let mut got = Vec::new();
        let end = common::now() + d;
        while common::now() < end {
            for n in self.devices.iter().map(|(n, _)| n.clone()).collect::<Vec<_>>() {
                self.send(&n, Body::Ping {});
            }
            got.extend(self.collect(Duration::from_millis(100)).0);
        }
        got
    }

    /// Says goodbye to every device; the emulator's exit code and --json summary.
    fn goodbye(mut self) -> (i32, Value, String) {
        for n in self.devices.iter().map(|(n, _)| n.clone()).collect::<Vec<_>>() {
            self.send(&n, Body::Goodbye {});
        }
        let end = common::now() + Duration::from_secs(5);
        while common::now() < end && self.child.try_wait().unwrap().is_none() {
            std::thread::sleep(Duration::from_millis(20));
        }
        if self.child.try_wait().unwrap().is_none() {
            self.child.kill().unwrap();
            panic!("the emulator did not end within 5 s of the goodbye");
        }
        let o = self.child.wait_with_output().unwrap();
        let summary = serde_json::from_slice(&o.stdout).unwrap_or(Value::Null);
        (o.status.code().unwrap_or(-1), summary, stderr(&o))
    }
}

fn robots(ids: &[u32]) -> Vec<RobotId> {
    ids.iter().map(|i| RobotId::try_from(*i).unwrap()).collect()
}

#[test]
fn hellos_until_welcome_pongs_and_goodbye_ends_with_exit_0() {
    let mut c = Centre::start(&[]);
    let hellos = c.welcome_all();
    for (name, _) in c.devices.clone() {
        let mine: Vec<&Envelope> = hellos.iter().filter(|h| h.sender == name).collect();
        assert_eq!(mine[0].seq, 1, "{name}: sequence numbers start at 1");
        assert!(mine.windows(2).all(|w| w[1].seq == w[0].seq + 1 && w[1].session == w[0].session), "{name}");
    }
    // Welcomed devices stop saying hello (allow 200 ms for those already on their way).
    c.collect(Duration::from_millis(200));
    let (late, _) = c.collect(Duration::from_millis(300));
    assert!(late.iter().all(|(_, e)| e.body != Body::Hello {}), "{late:?}");
    let ping = c.send("robot_2", Body::Ping {});
    let (answers, _) = c.collect(Duration::from_millis(500));
    assert!(
        answers.iter().any(|(_, e)| e.sender == "robot_2"
            && matches!(e.body, Body::Pong { ping_seq, .. } if ping_seq == ping)),
        "{answers:?}"
    );
    let (code, summary, err) = c.goodbye();
    assert_eq!(code, 0, "{err}");
    assert_eq!(summary["ending"], "goodbye");
    assert_eq!(summary["stats"]["welcomed"], 7);
}

#[test]
fn a_request_is_answered_by_exactly_the_camera_that_sees_each_robot() {
    let mut c = Centre::start(&[]);
    c.welcome_all();
    let acquire_at = common::unix_now_ns() + 200_000_000;
    for cam in 1..=CAMERAS {
        let body = Body::Request {
            request_id: 7,
            robot_ids: robots(&[1, 2, 3]),
            acquire_at_ns: acquire_at,
            for_update_at_ns: acquire_at + 200_000_000,
        };
        c.send(&format!("camera_{cam}"), body);
    }
    let (got, _) = c.collect(Duration::from_millis(1000));
    let mut answers: Vec<(u32, String, u64, [f64; 3], u64)> = got
        .into_iter()
        .filter_map(|(at, e)| match e.body {
            Body::Measurement { robot_id, request_id: 7, acquired_at_ns, pose } => {
                Some((robot_id.get(), e.sender, acquired_at_ns, [pose.x, pose.y, pose.theta], at))
            }
            _ => None,
        })
        .collect();
    answers.sort_by_key(|a| a.0);
    // The nearest view centre among the cameras that see each initial pose (fixtures/
    // field-loopback.toml): R1 (−2.70, −0.21) and R2 (−1.84, 0.34) are camera 3's,
    // R3 (−1.71, −0.78) camera 1's.
    let who: Vec<(u32, &str)> = answers.iter().map(|a| (a.0, a.1.as_str())).collect();
    assert_eq!(who, [(1, "camera_3"), (2, "camera_3"), (3, "camera_1")]);
    let initial = [[-2.70, -0.21, 0.0], [-1.84, 0.34, 0.0], [-1.71, -0.78, 0.0]];
    for (robot, _, acquired, pose, arrived) in &answers {
        assert_eq!(*acquired, acquire_at, "acquired at the requested instant");
        // At rest: within 5 σ of the noise (0.01 m, 0.02 rad).
        let p0 = initial[*robot as usize - 1];
        assert!(
            (pose[0] - p0[0]).abs() < 0.05 && (pose[1] - p0[1]).abs() < 0.05 && pose[2].abs() < 0.1,
            "{pose:?}"
        );
        // Not before the fastest sensor (40 ms) and channel (2 ms).
        assert!(
            *arrived >= acquire_at + 42_000_000,
            "R{robot} arrived {} ns after acquisition",
            *arrived as i64 - acquire_at as i64
        );
    }
    // A request for an instant already past is served at once: acquired now, not then.
    let sent = common::unix_now_ns();
    let past = Body::Request {
        request_id: 8,
        robot_ids: robots(&[3]),
        acquire_at_ns: sent - 1_000_000_000,
        for_update_at_ns: sent,
    };
    c.send("camera_1", past);
    let (got, _) = c.collect(Duration::from_millis(600));
    let acquired: Vec<u64> = got
        .iter()
        .filter_map(|(_, e)| match e.body {
            Body::Measurement { request_id: 8, acquired_at_ns, .. } => Some(acquired_at_ns),
            _ => None,
        })
        .collect();
    assert_eq!(acquired.len(), 1, "{got:?}");
    assert!(
        acquired[0] >= sent && acquired[0] < sent + 300_000_000,
        "{} ns after sending",
        acquired[0] as i64 - sent as i64
    );
    let (code, summary, err) = c.goodbye();
    assert_eq!((code, summary["stats"]["measurements"].as_u64()), (0, Some(4)), "{err}");
}

/// The last true pose of robot `n` in a truth recording, and its cmd_vel messages.
fn truth_of(path: &std::path::Path, n: u32) -> (Value, Vec<(u64, Value)>) {
    let all = messages(path);
    let parse = |d: &[u8]| serde_json::from_slice::<Value>(d).unwrap();
    let last = all
        .iter()
        .rev()
        .find(|(t, _, _)| *t == format!("/robot_{n}/truth"))
        .map(|m| parse(&m.2))
        .expect("truth");
    let cmds = all
        .iter()
        .filter(|(t, _, _)| *t == format!("/robot_{n}/cmd_vel"))
        .map(|(_, at, d)| (*at, parse(d)))
        .collect();
    (last, cmds)
}

#[test]
fn a_command_is_acked_and_moves_the_robot_as_the_unicycle_says() {
    let dir = tempfile::tempdir().unwrap();
    let truth = dir.path().join("truth.mcap");
    let mut c = Centre::start(&["--truth", truth.to_str().unwrap()]);
    c.welcome_all();
    let now = common::unix_now_ns();
    // A request first: the run's start, from which the truth is sampled.
    c.send(
        "camera_1",
        Body::Request {
            request_id: 1,
            robot_ids: robots(&[1]),
            acquire_at_ns: now,
            for_update_at_ns: now + 240_000_000,
        },
    );
    let t0 = now + 200_000_000;
    let go =
        Body::Command { v: 0.2, omega: 0.0, apply_at_ns: t0, effective_at_ns: t0 + 100_000_000, stop: false };
    let go_seq = c.send("robot_1", go);
    let halt = Body::Command {
        v: 0.0,
        omega: 0.0,
        apply_at_ns: t0 + 1_000_000_000,
        effective_at_ns: t0 + 1_100_000_000,
        stop: false,
    };
    let halt_seq = c.send("robot_1", halt);
    let got = c.ping_all_for(Duration::from_millis(2200));
    // The channel keeps no order (each datagram's delay its own draw): by command.
    let mut acks: Vec<(u64, u64)> = got
        .iter()
        .filter_map(|(_, e)| match e.body {
            Body::Ack { command_seq, applied_at_ns, .. } if e.sender == "robot_1" => {
                Some((command_seq, applied_at_ns))
            }
            _ => None,
        })
        .collect();
    acks.sort_unstable();
    assert_eq!(
        acks,
        [(go_seq, t0), (halt_seq, t0 + 1_000_000_000)],
        "acked with the instant each is applied"
    );
    let (code, _, err) = c.goodbye();
    assert_eq!(code, 0, "{err}");
    // v = 0.2 m/s held for exactly 1 s behind the first-order servo (τ = 0.1 s), then 0:
    // the lag lost while speeding up, 0.2·τ·(1 − e^{−10}), is made up while slowing down
    // (0.2·τ·(1 − e^{−T_rest/τ}), T_rest ≥ 0.5 s), so the robot ends 0.2 m ahead within
    // 0.2·τ·e^{−5} < 2e-4 m, straight along its heading θ = 0.
    let (last, cmds) = truth_of(&truth, 1);
    let dx = last["pose"]["x"].as_f64().unwrap() - (-2.70);
    assert!((dx - 0.2).abs() < 2e-4, "moved {dx} m");
    assert!(
        (last["pose"]["y"].as_f64().unwrap() - (-0.21)).abs() < 1e-12 && last["pose"]["theta"] == 0.0,
        "{last}"
    );
    let applied: Vec<(u64, f64)> = cmds.iter().map(|(at, m)| (*at, m["v"].as_f64().unwrap())).collect();
    assert_eq!(applied.len(), 2);
    assert_eq!(applied[1].0 - applied[0].0, 1_000_000_000, "applied exactly 1 s apart");
    // info counts R1's two applied commands as its updates, and does not claim the
    // formation made none: its update events were the Centre's, and no Centre ran here.
    let info = common::stdout(&common::run(&["info", truth.to_str().unwrap()]));
    let row =
        |name: &str| info.lines().find(|l| l.trim_start().starts_with(name)).unwrap_or_default().to_string();
    assert_eq!(row("R1").split_whitespace().nth(1), Some("2"), "{info}");
    assert_eq!(row("Formation").split_whitespace().nth(1), Some("–"), "{info}");
}

#[test]
fn the_watchdog_stops_a_robot_half_a_second_after_the_centre_falls_silent() {
    let dir = tempfile::tempdir().unwrap();
    let truth = dir.path().join("truth.mcap");
    let mut c = Centre::start(&["--truth", truth.to_str().unwrap()]);
    c.welcome_all();
    let now = common::unix_now_ns();
    c.send(
        "camera_1",
        Body::Request {
            request_id: 1,
            robot_ids: robots(&[2]),
            acquire_at_ns: now,
            for_update_at_ns: now + 240_000_000,
        },
    );
    c.send(
        "robot_2",
        Body::Command { v: 0.1, omega: 0.05, apply_at_ns: now, effective_at_ns: now, stop: false },
    );
    c.collect(Duration::from_millis(1500)); // silence
    let (code, summary, err) = c.goodbye();
    assert_eq!(code, 0, "{err}");
    assert_eq!(summary["stats"]["watchdog_stops"], 1, "{summary}");
    let (last, cmds) = truth_of(&truth, 2);
    assert_eq!(cmds.len(), 2, "the command and the watchdog's stop");
    let (received, stopped) = (cmds[0].1["apply_at_ns"].as_u64().unwrap(), cmds[1].0);
    assert_eq!(cmds[1].1["stop"], true);
    // The command was the last datagram robot_2 heard, and applied on receipt.
    assert_eq!(stopped - received, 500_000_000);
    assert!(last["v"].as_f64().unwrap().abs() < 0.1 * libm::exp(-5.0), "stopped for ≥ 0.5 s: {last}");
}

#[test]
fn bad_datagrams_are_ignored_and_counted_by_reason() {
    let mut c = Centre::start(&[]);
    c.wait_until_up();
    let cam = c.addr("camera_1");
    c.socket.send_to(b"not json", cam).unwrap();
    c.socket.send_to(&[b' '; 2000], cam).unwrap();
    c.send("camera_1", Body::Ping {}); // before the Centre's hello: no session yet
    c.welcome_all();
    let stale = Envelope {
        v: WIRE_VERSION,
        sender: CENTRE.into(),
        session: 99,
        seq: 1,
        sent_at_ns: 0,
        body: Body::Ping {},
    };
    c.socket.send_to(&encode(&stale, None), cam).unwrap(); // seq 1 again
    let stranger = UdpSocket::bind("127.0.0.1:0").unwrap();
    let seq = c.seq + 1;
    let forged = Envelope { seq, ..stale.clone() };
    stranger.send_to(&encode(&forged, None), cam).unwrap();
    let pose = formlog_schemas::Pose2D { x: 0.0, y: 0.0, theta: 0.0 };
    let body = Body::Measurement { robot_id: robots(&[1])[0], request_id: 1, acquired_at_ns: 0, pose };
    c.send("camera_1", body); // the Centre may not send measurements
    c.send(
        "robot_1",
        Body::Request { request_id: 2, robot_ids: robots(&[1]), acquire_at_ns: 0, for_update_at_ns: 0 },
    );
    // Still alive and answering.
    let ping = c.send("camera_1", Body::Ping {});
    let (got, _) = c.collect(Duration::from_millis(500));
    assert!(
        got.iter().any(|(_, e)| matches!(e.body, Body::Pong { ping_seq, .. } if ping_seq == ping)),
        "{got:?}"
    );
    let (code, summary, err) = c.goodbye();
    assert_eq!(code, 0, "{err}");
    let want = serde_json::json!({
        "malformed": 1, "oversized": 1, "session": 1, "replayed": 1,
        "unknown_sender": 1, "forbidden_kind": 1, "wrong_device": 1
    });
    assert_eq!(summary["stats"]["rejected"], want, "{summary}");
}

#[test]
fn injected_duplicates_and_a_stranger_reach_the_centre() {
    let mut c =
        Centre::start(&["--set", "field.faults.duplicate=1", "--set", "field.faults.stranger_period=0.1"]);
    c.wait_until_up();
    let (_, bad) = c.collect(Duration::from_millis(600));
    // Every hello comes twice (the copy has the same seq) and the stranger says hello as
    // camera_1 from an unlisted port.
    assert!(bad.contains(&Reason::Replayed), "{bad:?}");
    assert!(bad.contains(&Reason::UnknownSender), "{bad:?}");
    c.welcome_all(); // a goodbye needs the Centre's session
    let (code, summary, _) = c.goodbye();
    assert_eq!(code, 0);
    assert!(summary["stats"]["faults"]["duplicated"].as_u64().unwrap() >= 7, "{summary}");
}

/// 192.0.2.0/24 is reserved for documentation (RFC 5737): the emulator refuses it before
/// binding or sending anything.
#[test]
fn a_device_off_loopback_is_refused_with_one_line() {
    let o = common::run(&[
        "emulate",
        "--scenario",
        "field-loopback",
        "--set",
        "field.cameras.1.addr=192.0.2.7:47812",
    ]);
    assert_eq!(o.status.code(), Some(2));
    let err = stderr(&o);
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.contains("field.cameras.1.addr: 192.0.2.7:47812 is not a loopback address"), "{err}");
    let o = common::run(&["emulate", "--scenario", "paper-lab"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("no [field] section"), "{}", stderr(&o));
}

#[test]
fn without_leaves_the_named_devices_to_real_ones_and_refuses_unknown_names() {
    let mut c = Centre::start(&["--without", "camera_2", "--without", "robot_1"]);
    c.wait_until_up();
    let (heard, _) = c.collect(Duration::from_millis(400));
    let senders: std::collections::BTreeSet<String> = heard.iter().map(|(_, e)| e.sender.clone()).collect();
    let expected: std::collections::BTreeSet<String> =
        ["camera_1", "camera_3", "camera_4", "robot_2", "robot_3"].map(String::from).into();
    assert_eq!(
        senders, expected,
        "four hello periods from the five played devices, none from the two left out"
    );
    c.devices.retain(|(n, _)| n != "camera_2" && n != "robot_1");
    c.welcome_all();
    let (code, summary, err) = c.goodbye();
    assert_eq!((code, summary["stats"]["devices"].as_u64()), (0, Some(5)), "{err}");
    let o = common::run(&["emulate", "--scenario", "field-loopback", "--without", "robot_9"]);
    assert_eq!(o.status.code(), Some(2));
    assert_eq!(
        stderr(&o).trim(),
        "formlog: --without robot_9: the scenario has no such device; it lists camera_1, \
            camera_2, camera_3, camera_4, robot_1, robot_2, robot_3"
    );
}

/// Nobody answers the hellos: after its `--wait` the emulator ends by itself, with one line
/// naming the wait and the scenario, exit 2, and leaves no truth recording.
#[test]
fn with_no_centre_answering_emulate_ends_after_its_wait_with_one_line() {
    let dir = tempfile::tempdir().unwrap();
    let truth = dir.path().join("truth.mcap");
    let started = common::now();
    let mut c = Centre::start(&["--wait", "1", "--truth", truth.to_str().unwrap()]);
    c.wait_until_up(); // hellos arrive, and are never answered
    let end = started + Duration::from_secs(20); // a hung emulator fails here, not in CI's timeout
    while common::now() < end && c.child.try_wait().unwrap().is_none() {
        std::thread::sleep(Duration::from_millis(20));
    }
    if c.child.try_wait().unwrap().is_none() {
        c.child.kill().unwrap();
        panic!("the emulator was still running 20 s after its 1 s wait");
    }
    let took = started.elapsed();
    let o = c.child.wait_with_output().unwrap();
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(took >= Duration::from_secs(1), "ended after {took:?}, before its wait");
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(
        err.starts_with(
            "formlog: no Centre said hello within --wait 1 s to any of the 7 devices of \
                scenario field-loopback"
        ),
        "{err}"
    );
    assert!(!truth.exists() && !dir.path().join("truth.mcap.partial").exists(), "no truth is left");
    // The wait is checked like capture's.
    let o = common::run(&["emulate", "--scenario", "field-loopback", "--wait", "0"]);
    assert_eq!(o.status.code(), Some(2));
    assert_eq!(stderr(&o).trim(), "formlog: --wait 0: must be in (0, 600] seconds");
}

/// Without --scenario, capture and emulate run field-loopback (the built-in scenario with a
/// `[field]`), and their help says so; `record` keeps paper-lab.
#[test]
fn capture_and_emulate_default_to_the_scenario_with_a_field_section() {
    let sets = common::free_ports();
    let with_sets = |verb: &str, extra: &[&str]| {
        let mut a = vec![verb];
        for s in &sets {
            a.extend(["--set", s.as_str()]);
        }
        a.extend_from_slice(extra);
        common::run(&a)
    };
    let o = with_sets("emulate", &["--wait", "0.3"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("of the 7 devices of scenario field-loopback"), "{}", stderr(&o));
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("c.mcap");
    let o =
        with_sets("capture", &["--strategy", "centralized", "--out", out.to_str().unwrap(), "--wait", "0.3"]);
    assert_eq!(o.status.code(), Some(2));
    let err = stderr(&o);
    assert!(
        err.contains("no hello from camera_1, camera_2, camera_3, camera_4, robot_1, robot_2, robot_3"),
        "{err}"
    );
    assert!(!err.contains("no [field] section"), "{err}");
    for verb in ["capture", "emulate"] {
        let help = common::stdout(&common::run(&[verb, "--help"]));
        // The flag's entry: its line and, in clap's long layout, the lines below it up to the
        // next flag.
        let entry: Vec<&str> = help
            .lines()
            .skip_while(|l| !l.trim_start().starts_with("--scenario"))
            .enumerate()
            .take_while(|(i, l)| *i == 0 || !l.trim_start().starts_with('-'))
            .map(|(_, l)| l)
            .collect();
        assert!(entry.concat().contains("[default: field-loopback]"), "{verb}: {entry:?}");
    }
    let help = common::stdout(&common::run(&["record", "--help"]));
    assert!(help.contains("[default: paper-lab]"), "{help}");
}
