//! Helpers shared by the end-to-end tests: run the binary, record, rewrite a recording.
#![allow(dead_code)] // each test file uses a part

pub mod schema;
pub mod svg;

use serde_json::Value;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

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
    mut edit: impl FnMut(&str, u64, &mut Value) -> bool,
    mut edit_meta: impl FnMut(&str, &mut BTreeMap<String, String>) -> bool,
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
                w.write_to_known_channel(&h, &serde_json::to_vec(&v).unwrap()).unwrap();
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

/// Ports [`free_ports`] has handed out in this process: the port is free when handed out,
/// but a test binds it only later, and the kernel may offer it again meanwhile to another
/// test of the same binary (seen once: two tests bound one camera port).
static HANDED_OUT: std::sync::Mutex<std::collections::BTreeSet<u16>> =
    std::sync::Mutex::new(std::collections::BTreeSet::new());

/// `--set`s that move field-loopback's seven devices and the Centre to free loopback ports,
/// none of them one of field-loopback's own (47800–47823, which the README's capture uses,
/// in tests/readme.rs, maybe at the same time: the tests share one binary), nor one handed
/// out before in this process.
pub fn free_ports() -> Vec<String> {
    let mut sockets: Vec<std::net::UdpSocket> = Vec::new();
    let mut passed_over = Vec::new();
    let mut handed_out = HANDED_OUT.lock().unwrap_or_else(|e| e.into_inner());
    while sockets.len() < 8 {
        let s = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
        let port = s.local_addr().unwrap().port();
        if (47800..=47823).contains(&port) || !handed_out.insert(port) {
            passed_over.push(s);
        } else {
            sockets.push(s);
        }
    }
    drop(handed_out);
    let port = |i: usize| sockets[i].local_addr().unwrap().port();
    let mut sets = vec![format!("field.centre=\"127.0.0.1:{}\"", port(0))];
    sets.extend((0..4).map(|c| format!("field.cameras.{c}.addr=\"127.0.0.1:{}\"", port(1 + c))));
    sets.extend((0..3).map(|r| format!("field.robots.{r}.addr=\"127.0.0.1:{}\"", port(5 + r))));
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
