//! Helpers shared by the end-to-end tests: run the binary, record, rewrite a recording.

pub mod python;
pub mod schema;
pub mod svg;

use serde_json::Value;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Instant, SystemTime, UNIX_EPOCH};

/// The monotonic clock now. The tests read clocks only here and in [`unix_now_ns`], to
/// bound their waits and to time the binary under test; nothing they read reaches a
/// recording (docs/RULES.md §3, "Where clocks are read").
#[allow(clippy::disallowed_methods)] // the tests' clock: RULES §3
pub fn now() -> Instant {
    Instant::now()
}

/// Unix-epoch time now, ns: a fake device's wire clock under the "synchronized" policy.
#[allow(clippy::disallowed_methods)] // the tests' clock: RULES §3
pub fn unix_now_ns() -> u64 {
    SystemTime::now().duration_since(UNIX_EPOCH).unwrap().as_nanos() as u64
}

/// The formlog binary under test.
pub fn formlog() -> Command {
    Command::new(env!("CARGO_BIN_EXE_formlog"))
}

/// Runs formlog with arguments.
pub fn run(args: &[&str]) -> Output {
    formlog().args(args).output().expect("formlog runs")
}

/// stdout as text.
pub fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// stderr as text.
pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// stdout parsed as JSON (the command must have succeeded or returned 1).
pub fn json(o: &Output) -> Value {
    serde_json::from_slice(&o.stdout)
        .unwrap_or_else(|e| panic!("not JSON ({e}): {} {}", stdout(o), stderr(o)))
}

/// Records `args` into `dir/name` and returns the path.
pub fn record(dir: &Path, name: &str, args: &[&str]) -> PathBuf {
    let out = dir.join(name);
    let mut all = vec!["record", "--out", out.to_str().unwrap(), "--force"];
    all.extend_from_slice(args);
    let o = run(&all);
    assert!(o.status.success(), "record {args:?}: {}", stderr(&o));
    out
}

/// Messages of a recording as (topic, log_time, raw JSON), read with the mcap crate.
pub fn messages(path: &Path) -> Vec<(String, u64, Vec<u8>)> {
    let bytes = std::fs::read(path).unwrap();
    mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| {
            let m = m.unwrap();
            (m.channel.topic.clone(), m.log_time, m.data.into_owned())
        })
        .collect()
}

/// The stored field capture (fixtures/calibrate/emulated-periodic.mcap) with robot 2 pushed
/// by hand: every measurement of it acquired after 1.8 s moved 0.3 m along x. No unicycle
/// driven by its commands makes that jump, so its calibrated world fails the residual
/// check, whatever else it fails: a world whose predictions must be marked untrusted.
pub fn pushed_capture(dir: &Path) -> PathBuf {
    let stored = Path::new(env!("CARGO_MANIFEST_DIR")).join("../fixtures/calibrate/emulated-periodic.mcap");
    let out = dir.join("pushed.mcap");
    let mut pushed = 0;
    rewrite(
        &stored,
        &out,
        |topic, _, v| {
            if topic.ends_with("/measurement")
                && v["robot_id"] == 2
                && v["acquired_at_ns"].as_u64().unwrap() > 1_800_000_000
            {
                v["pose"]["x"] = (v["pose"]["x"].as_f64().unwrap() + 0.3).into();
                pushed += 1;
            }
        },
        |_, _| true,
    );
    assert!(pushed > 100, "robot 2 has measurements after 1.8 s: {pushed}");
    out
}

/// Copies a recording record by record with the mcap crate, letting `edit` change any
/// message (topic, log time, JSON) and `edit_meta` any metadata record (returning false
/// drops the record).
pub fn rewrite(
    src: &Path,
    dst: &Path,
    mut edit: impl FnMut(&str, u64, &mut Value),
    edit_meta: impl FnMut(&str, &mut BTreeMap<String, String>) -> bool,
) {
    rewrite_keeping(
        src,
        dst,
        |topic, log, v| {
            edit(topic, log, v);
            true
        },
        edit_meta,
    );
}

/// As [`rewrite`], but `edit` also decides whether the message is kept (false drops it).
pub fn rewrite_keeping(
    src: &Path,
    dst: &Path,
    edit: impl FnMut(&str, u64, &mut Value) -> bool,
    edit_meta: impl FnMut(&str, &mut BTreeMap<String, String>) -> bool,
) {
    rewrite_encoded(src, dst, edit, edit_meta, |_, v| serde_json::to_vec(v).unwrap());
}

/// A copy of `src` whose messages of a topic for which `pretty` holds are re-encoded as
/// pretty-printed JSON (`"key": value`, on lines of their own): the same values in other
/// bytes, as another JSON writer would write them.
pub fn reencoded(src: &Path, dst: &Path, pretty: impl Fn(&str) -> bool) {
    let encode = |topic: &str, v: &Value| match pretty(topic) {
        true => serde_json::to_vec_pretty(v).unwrap(),
        false => serde_json::to_vec(v).unwrap(),
    };
    rewrite_encoded(src, dst, |_, _, _| true, |_, _| true, encode);
}

/// As [`rewrite_keeping`], each message written as `encode` makes its value (given its topic).
fn rewrite_encoded(
    src: &Path,
    dst: &Path,
    mut edit: impl FnMut(&str, u64, &mut Value) -> bool,
    mut edit_meta: impl FnMut(&str, &mut BTreeMap<String, String>) -> bool,
    encode: impl Fn(&str, &Value) -> Vec<u8>,
) {
    let bytes = std::fs::read(src).unwrap();
    let mut w = mcap::Writer::new(std::io::BufWriter::new(std::fs::File::create(dst).unwrap())).unwrap();
    let mut schemas = BTreeMap::new();
    let mut channels: BTreeMap<u16, (u16, String)> = BTreeMap::new();
    let mut schema_data: BTreeMap<u16, (String, String, Vec<u8>)> = BTreeMap::new();
    for rec in mcap::read::ChunkFlattener::new(&bytes).unwrap() {
        match rec.unwrap() {
            mcap::records::Record::Schema { header, data } => {
                schema_data.insert(header.id, (header.name, header.encoding, data.into_owned()));
            }
            mcap::records::Record::Channel(c) => {
                if channels.contains_key(&c.id) {
                    continue;
                }
                let sid = match schemas.get(&c.schema_id) {
                    Some(s) => *s,
                    None => {
                        let (n, e, d) = &schema_data[&c.schema_id];
                        let s = w.add_schema(n, e, d).unwrap();
                        schemas.insert(c.schema_id, s);
                        s
                    }
                };
                let id = w.add_channel(sid, &c.topic, &c.message_encoding, &c.metadata).unwrap();
                channels.insert(c.id, (id, c.topic));
            }
            mcap::records::Record::Message { header, data } => {
                let (id, topic) = &channels[&header.channel_id];
                let mut v: Value = serde_json::from_slice(&data).unwrap();
                if !edit(topic, header.log_time, &mut v) {
                    continue;
                }
                let h = mcap::records::MessageHeader { channel_id: *id, ..header };
                w.write_to_known_channel(&h, &encode(topic, &v)).unwrap();
            }
            mcap::records::Record::Metadata(m) => {
                let mut m = m;
                let name = m.name.clone();
                let keep = edit_meta(&name, &mut m.metadata);
                if keep {
                    w.write_metadata(&m).unwrap();
                }
            }
            mcap::records::Record::DataEnd(_) => break,
            _ => {}
        }
    }
    w.finish().unwrap();
}

/// A copy of `src` with the mcap crate (metadata kept), the content of the schema named
/// `schema` edited by `edit`, and, when `extra_topic` is given, one more channel there that
/// carries no message.
pub fn rewrite_schemas(
    src: &Path,
    dst: &Path,
    schema: &str,
    edit: impl Fn(&mut Value),
    extra_topic: Option<&str>,
) {
    use mcap::records::Record;
    let bytes = std::fs::read(src).unwrap();
    let mut w = mcap::Writer::new(std::io::BufWriter::new(std::fs::File::create(dst).unwrap())).unwrap();
    let (mut schemas, mut channels) = (BTreeMap::new(), BTreeMap::new());
    for rec in mcap::read::ChunkFlattener::new(&bytes).unwrap() {
        match rec.unwrap() {
            Record::Schema { header, data } => {
                let mut data = data.into_owned();
                if header.name == schema {
                    let mut v: Value = serde_json::from_slice(&data).unwrap();
                    edit(&mut v);
                    data = serde_json::to_vec(&v).unwrap();
                }
                schemas.insert(header.id, w.add_schema(&header.name, &header.encoding, &data).unwrap());
            }
            Record::Channel(c) => {
                let id =
                    w.add_channel(schemas[&c.schema_id], &c.topic, &c.message_encoding, &c.metadata).unwrap();
                channels.insert(c.id, id);
            }
            Record::Message { header, data } => {
                let h = mcap::records::MessageHeader { channel_id: channels[&header.channel_id], ..header };
                w.write_to_known_channel(&h, &data).unwrap();
            }
            Record::Metadata(m) => w.write_metadata(&m).unwrap(),
            Record::DataEnd(_) => break,
            _ => {}
        }
    }
    if let Some(topic) = extra_topic {
        let any = *schemas.values().next().unwrap();
        w.add_channel(any, topic, "json", &BTreeMap::new()).unwrap();
    }
    w.finish().unwrap();
}

/// A copy of `src` whose `formlog.run` metadata has `keys` set (added or replaced).
pub fn with_run_keys(src: &Path, dst: &Path, keys: &[(&str, &str)]) {
    rewrite(
        src,
        dst,
        |_, _, _| {},
        |name, m| {
            if name == "formlog.run" {
                m.extend(keys.iter().map(|(k, v)| (k.to_string(), v.to_string())));
            }
            true
        },
    );
}

/// The messages of `topic` as logged, each as (log time, message), read with `formlog cat`
/// (not with the reader of the verb under test).
pub fn logged_messages(file: &Path, topic: &str) -> Vec<(u64, Value)> {
    let o = run(&["cat", file.to_str().unwrap(), "--topic", topic]);
    assert!(o.status.success(), "{}", stderr(&o));
    stdout(&o)
        .lines()
        .map(|l| {
            let v: Value = serde_json::from_str(l).unwrap();
            (v["log_time_ns"].as_u64().unwrap(), v["message"].clone())
        })
        .collect()
}

/// The arguments of `verb` on the field-loopback scenario with these `--set`s, then `extra`.
pub fn field_args<'a>(verb: &'a str, sets: &'a [String], extra: &[&'a str]) -> Vec<&'a str> {
    let mut a = vec![verb, "--scenario", "field-loopback"];
    for s in sets {
        a.extend(["--set", s.as_str()]);
    }
    a.extend_from_slice(extra);
    a
}

/// The next port [`free_port`] tries, counting up through [`handed_out_range`] (0: none
/// handed out yet).
static NEXT_PORT: std::sync::Mutex<u16> = std::sync::Mutex::new(0);

/// [`handed_out_range`], read once.
static RANGE: std::sync::OnceLock<std::ops::Range<u16>> = std::sync::OnceLock::new();

/// Where test ports come from: the 12 000 ports below the kernel's ephemeral range. A port
/// handed out is free then, but its test's child binds it only later; a port the kernel
/// picks for a socket bound to port 0 (this binary's, a child's, another program's) is
/// always in the ephemeral range, so none can take it meanwhile. With ports from the
/// ephemeral range, that happened (once, two tests bound one camera port; once an emulator
/// could not bind at four test threads).
fn handed_out_range() -> std::ops::Range<u16> {
    let range = std::fs::read_to_string("/proc/sys/net/ipv4/ip_local_port_range").unwrap_or_default();
    let low: u16 = range.split_whitespace().next().and_then(|s| s.parse().ok()).unwrap_or(32768);
    assert!(low >= 13_024, "the ephemeral port range starts at {low}: no room below it for test ports");
    low - 12_000..low
}

/// A loopback port no socket holds now (UDP or TCP), not handed out before in this process
/// (not until 12 000 others were; the process id spreads concurrent test processes apart),
/// and never one of field-loopback's own (17800–17823, which the README's capture uses, in
/// tests/readme.rs, maybe at the same time: the tests share one binary).
pub fn free_port() -> u16 {
    let range = RANGE.get_or_init(handed_out_range);
    let mut next = NEXT_PORT.lock().unwrap_or_else(|e| e.into_inner());
    if *next == 0 {
        *next = range.start + (std::process::id() % 100) as u16 * 100;
    }
    loop {
        let port = *next;
        *next = if port + 1 >= range.end { range.start } else { port + 1 };
        let free = std::net::UdpSocket::bind(("127.0.0.1", port)).is_ok()
            && std::net::TcpListener::bind(("127.0.0.1", port)).is_ok();
        if free && !(17800..=17823).contains(&port) {
            return port;
        }
    }
}

/// `--set`s that move field-loopback's seven devices and the Centre to [`free_port`]s.
pub fn free_ports() -> Vec<String> {
    let ports: Vec<u16> = (0..8).map(|_| free_port()).collect();
    let mut sets = vec![format!("field.centre=\"127.0.0.1:{}\"", ports[0])];
    sets.extend((0..4).map(|c| format!("field.cameras.{c}.addr=\"127.0.0.1:{}\"", ports[1 + c])));
    sets.extend((0..3).map(|r| format!("field.robots.{r}.addr=\"127.0.0.1:{}\"", ports[5 + r])));
    sets
}

/// Runs formlog with `args`, which must be refused: exit 2 and one line on stderr, returned.
pub fn refused(args: &[&str]) -> String {
    let o = run(args);
    assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
    let err = stderr(&o);
    assert_eq!(err.lines().count(), 1, "one line: {err}");
    err
}
