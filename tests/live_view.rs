//! `--live-view` end to end (issue 14): a real WebSocket client with the Foxglove
//! subprotocol against `record --realtime`, `capture` (with `emulate`) and `play`. Every
//! message a viewer receives must be byte for byte a message of the recording, on the same
//! topic at the same log time. Every test binds 127.0.0.1 only; every loop is bounded.

use crate::common;
use common::*;
use serde_json::{json, Value};
use std::collections::{BTreeMap, BTreeSet};
use std::io::{BufRead, BufReader};
use std::net::TcpStream;
use std::path::Path;
use std::process::{Child, ChildStderr, Stdio};
use std::sync::mpsc::{channel, Receiver};
use std::time::Duration;
use tungstenite::client::IntoClientRequest;
use tungstenite::{Message, WebSocket};

/// The topics a view of a simulated run must advertise (the list).
const MUST_ADVERTISE: [&str; 3] = ["/viz/truth", "/centre/trigger", "/robot_1/cmd_vel"];

/// A field run has no true poses: its 3D view is of the estimates and references.
const MUST_ADVERTISE_FIELD: [&str; 4] =
    ["/viz/estimate", "/viz/reference", "/centre/trigger", "/robot_1/cmd_vel"];

/// Lines of a child's stderr, read on a thread so waiting for one is bounded.
fn lines(stderr: ChildStderr) -> Receiver<String> {
    let (tx, rx) = channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stderr).lines().map_while(Result::ok) {
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    rx
}

/// Waits (at most `limit`) for `live view: ws://…` and returns the address; keeps every
/// line read in `seen`.
fn live_view_addr(rx: &Receiver<String>, seen: &mut Vec<String>, limit: Duration) -> String {
    let end = common::now() + limit;
    while let Ok(line) = rx.recv_timeout(end.saturating_duration_since(common::now())) {
        seen.push(line.clone());
        if let Some(a) = line.strip_prefix("live view: ws://") {
            return a.to_string();
        }
    }
    panic!("no `live view:` line within {limit:?}; stderr: {seen:?}");
}

/// A Foxglove WebSocket viewer: what was advertised, and what it received.
struct Viewer {
    ws: WebSocket<TcpStream>,
    /// Channel id → (topic, schema name, schema).
    channels: BTreeMap<u64, (String, String, String)>,
    /// Subscription id → channel id.
    subscribed: BTreeMap<u32, u64>,
    /// (topic, log time, payload) of every messageData frame.
    received: Vec<(String, u64, Vec<u8>)>,
    /// Subscriptions sent again (see `on_text`).
    retries: u64,
}

impl Viewer {
    fn connect(addr: &str) -> Viewer {
        let stream = TcpStream::connect(addr).unwrap();
        stream.set_read_timeout(Some(Duration::from_millis(100))).unwrap();
        let mut req = format!("ws://{addr}").into_client_request().unwrap();
        req.headers_mut().insert("Sec-WebSocket-Protocol", "foxglove.sdk.v1".parse().unwrap());
        let (ws, resp) = tungstenite::client(req, stream).unwrap();
        let proto = resp.headers().get("Sec-WebSocket-Protocol").map(|v| v.to_str().unwrap().to_string());
        assert_eq!(proto.as_deref(), Some("foxglove.sdk.v1"), "the server accepts the SDK subprotocol");
        Viewer {
            ws,
            channels: BTreeMap::new(),
            subscribed: BTreeMap::new(),
            received: Vec::new(),
            retries: 0,
        }
    }

    /// Reads one frame; false when the connection is closed (a read timeout is not).
    fn read_one(&mut self) -> bool {
        match self.ws.read() {
            Ok(Message::Text(t)) => self.on_text(&t),
            Ok(Message::Binary(b)) => self.on_binary(&b),
            Ok(Message::Close(_)) => return false,
            Ok(_) => {}
            Err(tungstenite::Error::Io(e))
                if matches!(e.kind(), std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut) => {}
            Err(_) => return false,
        }
        true
    }

    fn on_text(&mut self, t: &str) {
        let v: Value = serde_json::from_str(t).unwrap();
        // SDK 0.30.3 queues an advertisement before it records the channel as advertised
        // to this client, so a subscription sent at once can come back unknown: try again.
        if let Some(id) = v["message"].as_str().and_then(|m| m.strip_prefix("Unknown channel ID: ")) {
            let id: u64 = id.parse().unwrap();
            self.retries += 1;
            assert!(self.retries <= 100, "channel {id} stays unknown");
            self.subscribe(&[id], 1000 * (self.retries + 1));
        }
        if v["op"] == "advertise" {
            for c in v["channels"].as_array().unwrap() {
                let fields = ["topic", "schemaName", "schema"].map(|k| c[k].as_str().unwrap().to_string());
                assert_eq!(
                    (c["encoding"].as_str(), c["schemaEncoding"].as_str()),
                    (Some("json"), Some("jsonschema"))
                );
                let [topic, name, schema] = fields;
                self.channels.insert(c["id"].as_u64().unwrap(), (topic, name, schema));
            }
        }
    }

    /// messageData: opcode 1, u32 subscription id, u64 log time (little endian), payload.
    fn on_binary(&mut self, b: &[u8]) {
        if b.first() != Some(&1) {
            return;
        }
        let sub = u32::from_le_bytes(b[1..5].try_into().unwrap());
        let log_time = u64::from_le_bytes(b[5..13].try_into().unwrap());
        let channel = self.subscribed[&sub];
        let topic = self.channels[&channel].0.clone();
        self.received.push((topic, log_time, b[13..].to_vec()));
    }

    /// Reads until every topic of `topics` is advertised (bounded by `limit`).
    fn await_channels(&mut self, topics: &[&str], limit: Duration) {
        let end = common::now() + limit;
        let have = |v: &Viewer| topics.iter().all(|t| v.channels.values().any(|c| c.0 == *t));
        while !have(self) {
            assert!(common::now() < end && self.read_one(), "advertised only {:?}", self.topics());
        }
    }

    fn topics(&self) -> BTreeSet<String> {
        self.channels.values().map(|c| c.0.clone()).collect()
    }

    /// Subscribes to every advertised channel.
    fn subscribe_all(&mut self) {
        let ids: Vec<u64> = self.channels.keys().copied().collect();
        self.subscribe(&ids, 1000);
    }

    /// Subscribes to `channels`, each with subscription id channel id + `base`.
    fn subscribe(&mut self, channels: &[u64], base: u64) {
        let subs: Vec<Value> = channels.iter().map(|&c| json!({"id": c + base, "channelId": c})).collect();
        for &c in channels {
            self.subscribed.insert(u32::try_from(c + base).unwrap(), c);
        }
        let msg = json!({"op": "subscribe", "subscriptions": subs}).to_string();
        self.ws.send(Message::Text(msg.into())).unwrap();
    }

    /// Reads until the server closes the connection (bounded by `limit`).
    fn read_to_close(&mut self, limit: Duration) {
        let end = common::now() + limit;
        while common::now() < end && self.read_one() {}
    }
}

/// Every received message is one of the recording's, on the same topic at the same log
/// time, byte for byte; at least `at_least` arrived, on each of `topics`.
fn assert_all_in_recording(v: &Viewer, recording: &Path, at_least: usize, topics: &[&str]) {
    let recorded: BTreeSet<(String, u64, Vec<u8>)> = messages(recording).into_iter().collect();
    assert!(v.received.len() >= at_least, "only {} messages received", v.received.len());
    for m in &v.received {
        assert!(
            recorded.contains(m),
            "not in the recording: {} at {} ns: {}",
            m.0,
            m.1,
            String::from_utf8_lossy(&m.2)
        );
    }
    let mut counts: BTreeMap<&str, usize> = BTreeMap::new();
    for m in &v.received {
        *counts.entry(m.0.as_str()).or_default() += 1;
    }
    for t in topics {
        assert!(counts.contains_key(t), "nothing received on {t}; received {counts:?}");
    }
}

/// The advertised schemas are the recording's, byte for byte.
fn assert_schemas_are_the_recordings(v: &Viewer, recording: &Path) {
    let bytes = std::fs::read(recording).unwrap();
    let mut want = BTreeMap::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let c = m.unwrap().channel;
        let s = c.schema.as_ref().unwrap();
        want.insert(c.topic.clone(), (s.name.clone(), String::from_utf8(s.data.to_vec()).unwrap()));
    }
    let have: BTreeMap<String, (String, String)> =
        v.channels.values().map(|(t, n, s)| (t.clone(), (n.clone(), s.clone()))).collect();
    assert_eq!(have, want);
}

fn end_live_view(recording: &Path) -> Value {
    json(&run(&["info", recording.to_str().unwrap(), "--json"]))["live_view"].clone()
}

/// Runs `command` (a simulated run or a play of `recording` with a live view), watches it
/// to the end, and checks that what the viewer got is the recording's: at least 100
/// messages of every topic that must be advertised, and the recording's schemas.
fn watch_recording(command: &mut std::process::Command, recording: &Path) -> Viewer {
    let mut child = command.stderr(Stdio::piped()).spawn().unwrap();
    let v = watch_to_the_end(&mut child, &MUST_ADVERTISE, Duration::from_secs(10));
    assert_all_in_recording(&v, recording, 100, &MUST_ADVERTISE);
    assert_schemas_are_the_recordings(&v, recording);
    v
}

/// Connects a viewer to the live view `child` announces, waits for `channels` (within
/// `advertised`), subscribes to everything and reads until the server closes; `child`
/// must then exit 0. The viewer, with all it received.
fn watch_to_the_end(child: &mut Child, channels: &[&str], advertised: Duration) -> Viewer {
    let rx = lines(child.stderr.take().unwrap());
    let mut seen = Vec::new();
    let addr = live_view_addr(&rx, &mut seen, Duration::from_secs(30));
    let mut v = Viewer::connect(&addr);
    v.await_channels(channels, advertised);
    v.subscribe_all();
    v.read_to_close(Duration::from_secs(60));
    assert!(wait(child, Duration::from_secs(60)).success(), "{seen:?}");
    v
}

fn wait(child: &mut Child, limit: Duration) -> std::process::ExitStatus {
    let end = common::now() + limit;
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            return status;
        }
        if common::now() > end {
            child.kill().unwrap();
            panic!("still running after {limit:?}");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn a_viewer_of_record_realtime_receives_the_recordings_bytes() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("live.mcap");
    // 20 s simulated at 10× real time: 2 s to connect, subscribe and watch.
    let mut record = formlog();
    record.args(["record", "--realtime", "--rate", "10", "--live-view", "127.0.0.1:0"]);
    record.args(["--strategy", "centralized", "--set", "run.duration=20", "--out", out.to_str().unwrap()]);
    watch_recording(&mut record, &out);
    // Every recorded message went through the live view's queue: published or dropped.
    let live = end_live_view(&out);
    let total = messages(&out).len() as u64;
    assert_eq!(live["viewers_max"], 1, "{live}");
    assert_eq!(live["published"].as_u64().unwrap() + live["dropped"].as_u64().unwrap(), total, "{live}");
}

#[test]
fn pacing_and_a_live_view_never_change_the_recorded_messages() {
    let dir = tempfile::tempdir().unwrap();
    let args = ["--strategy", "decentralized", "--set", "run.duration=2"];
    let plain = record(dir.path(), "plain.mcap", &args);
    let mut paced_args = vec!["--realtime", "--rate", "100"];
    paced_args.extend(args);
    let paced = record(dir.path(), "paced.mcap", &paced_args);
    // Pacing alone: the very same file.
    assert!(std::fs::read(&plain).unwrap() == std::fs::read(&paced).unwrap(), "--realtime changed the bytes");
    paced_args.extend(["--live-view", "127.0.0.1:0"]);
    let viewed = record(dir.path(), "viewed.mcap", &paced_args);
    // With a live view: every message the same; formlog.end gains only `live_view`.
    assert!(messages(&plain) == messages(&viewed), "--live-view changed the messages");
    let (a, b) = (json(&run(&["info", plain.to_str().unwrap(), "--json"])), end_live_view(&viewed));
    assert!(a.get("live_view").is_none());
    assert_eq!(b["viewers_max"], 0);
    assert_eq!(
        b["published"].as_u64().unwrap() + b["dropped"].as_u64().unwrap(),
        messages(&plain).len() as u64
    );
}

#[test]
fn a_viewer_of_a_capture_receives_the_recordings_bytes() {
    let dir = tempfile::tempdir().unwrap();
    let mut sets = free_ports();
    sets.push("run.duration=4".into());
    let out = dir.path().join("capture.mcap");
    let mut emulator = formlog()
        .args(field_args("emulate", &sets, &[]))
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut capture = formlog()
        .args(field_args("capture", &sets, &[]))
        .args(["--strategy", "periodic", "--live-view", "127.0.0.1:0", "--out", out.to_str().unwrap()])
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let v = watch_to_the_end(&mut capture, &MUST_ADVERTISE_FIELD, Duration::from_secs(30));
    assert!(wait(&mut emulator, Duration::from_secs(30)).success());
    assert_all_in_recording(&v, &out, 100, &MUST_ADVERTISE_FIELD);
    assert_schemas_are_the_recordings(&v, &out);
    let live = end_live_view(&out);
    assert_eq!(live["viewers_max"], 1, "{live}");
    assert_eq!(
        live["published"].as_u64().unwrap() + live["dropped"].as_u64().unwrap(),
        messages(&out).len() as u64
    );
    // The capture still re-executes exactly.
    assert_eq!(run(&["replay", out.to_str().unwrap()]).status.code(), Some(0));
}

#[test]
fn a_viewer_of_play_receives_the_recording_from_start_to_its_end() {
    let dir = tempfile::tempdir().unwrap();
    let file = record(dir.path(), "r.mcap", &["--strategy", "periodic", "--set", "run.duration=20"]);
    // From 5 s on, at 10× real time: 1.5 s of playing.
    let mut play = formlog();
    play.args(["play", file.to_str().unwrap(), "--live-view", "127.0.0.1:0", "--rate", "10", "--start", "5"]);
    let v = watch_recording(&mut play, &file);
    // Nothing from before --start; played up to the recording's last second.
    let first = messages(&file).iter().map(|m| m.1).min().unwrap();
    let last = messages(&file).iter().map(|m| m.1).max().unwrap();
    assert!(v.received.iter().all(|m| m.1 >= first + 5_000_000_000));
    assert!(v.received.iter().any(|m| m.1 + 1_000_000_000 >= last), "the recording's end was not played");
}

#[test]
fn play_refuses_rates_and_starts_outside_their_limits_before_serving() {
    let dir = tempfile::tempdir().unwrap();
    let file = record(dir.path(), "r.mcap", &["--set", "run.duration=2"]);
    let f = file.to_str().unwrap();
    for (flag, value, want) in [
        ("--rate", "0", "--rate 0: must be in [0.1, 1000]"),
        ("--rate", "5000", "--rate 5000: must be in [0.1, 1000]"),
        ("--start", "-1", "--start -1: must be in [0, "),
        ("--start", "3", "--start 3: must be in [0, "),
    ] {
        let o = run(&["play", f, "--live-view", "127.0.0.1:0", &format!("{flag}={value}")]);
        assert_eq!(o.status.code(), Some(2), "{flag} {value}");
        let e = stderr(&o);
        assert!(e.contains(want) && !e.contains("live view: ws://"), "{flag} {value}: {e}");
        assert_eq!(e.lines().count(), 1, "{e}");
    }
    let o = run(&["play", f, "--live-view", "nowhere"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("--live-view nowhere: not an address"), "{}", stderr(&o));
}

/// SIGINT, as Ctrl-C sends it.
fn interrupt(child: &Child) {
    let ok = std::process::Command::new("kill").args(["-INT", &child.id().to_string()]).status().unwrap();
    assert!(ok.success());
}

#[test]
fn ctrl_c_ends_play_and_record_realtime_with_130() {
    let dir = tempfile::tempdir().unwrap();
    let file = record(dir.path(), "r.mcap", &["--set", "run.duration=2"]);
    let out = dir.path().join("cut.mcap");
    // Both would take 20 s of wall time at 0.1× real time; the signal ends them first.
    let play = ["play", file.to_str().unwrap(), "--live-view", "127.0.0.1:0", "--rate", "0.1"];
    let rec = [
        "record",
        "--realtime",
        "--rate",
        "0.1",
        "--live-view",
        "127.0.0.1:0",
        "--set",
        "run.duration=2",
        "--out",
        out.to_str().unwrap(),
    ];
    for args in [&play[..], &rec[..]] {
        let mut child = formlog().args(args).stderr(Stdio::piped()).spawn().unwrap();
        let rx = lines(child.stderr.take().unwrap());
        live_view_addr(&rx, &mut Vec::new(), Duration::from_secs(30));
        interrupt(&child);
        assert_eq!(wait(&mut child, Duration::from_secs(10)).code(), Some(130), "{}", args[0]);
    }
    // The interrupted recording is complete and valid, and says so.
    let info = json(&run(&["info", out.to_str().unwrap(), "--json"]));
    assert_eq!((info["complete"].as_bool(), info["interrupted"].as_bool()), (Some(true), Some(true)));
    assert_eq!(info["live_view"]["viewers_max"], 0);
}

#[test]
fn an_address_that_cannot_be_served_is_one_line_and_leaves_nothing() {
    // A loopback port already taken. (The warning for an address off loopback is a unit
    // test of live_view::addr: no test binds or sends off loopback.)
    let taken = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = taken.local_addr().unwrap().to_string();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("x.mcap");
    let o = run(&["record", "--realtime", "--live-view", &addr, "--out", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    let e = stderr(&o);
    assert_eq!(e.lines().count(), 1, "{e}");
    assert!(e.starts_with(&format!("formlog: --live-view {addr}: cannot serve")), "{e}");
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0, "no output, not even a partial one");
}
