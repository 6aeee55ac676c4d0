//! The schemas of two recordings compared channel by channel (same topic): schema name,
//! schema encoding, message encoding and schema content, and a topic that has a channel in
//! one file only. Part of the diff: the schema is part of the log contract, so two files
//! whose messages match but whose schemas do not are not equivalent.
//!
//! Content: two `jsonschema` schemas that both parse as JSON compare as parsed JSON (numbers
//! by value), because key order, whitespace and `0` against `0.0` are serialization details,
//! not the contract; the first differing path inside the schema is reported. Any other
//! encoding (protobuf, ros2msg, …) compares as bytes, the only form this build understands.

use crate::recording::jsondiff::{first_difference, Tolerance};
use crate::recording::reader::{classify, open_mcap, read_summary, reader_options};
use crate::recording::LogError;
use mcap::records::Record;
use mcap::sans_io::linear_reader::{LinearReadEvent, LinearReader};
use serde::Serialize;
use serde_json::Value;
use std::collections::{BTreeMap, BTreeSet};
use std::io::Read;
use std::path::Path;

/// How one channel's messages are to be read.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord)]
pub struct ChannelSchema {
    /// The channel's message encoding (`json`).
    pub message_encoding: String,
    /// Schema name ("" when the channel has no schema).
    pub name: String,
    /// Schema encoding (`jsonschema`).
    pub encoding: String,
    /// Schema content.
    pub data: Vec<u8>,
}

/// A topic whose channels differ between A and B.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SchemaDifference {
    /// The topic.
    pub topic: String,
    /// What differs: "channel" (a file has no channel on the topic, or several with
    /// different schemas), "message_encoding", "name", "encoding" or "content".
    pub what: String,
    /// For "content" of JSON schemas, the dotted path of the first differing field inside the
    /// schema ("" for the whole schema).
    pub field: String,
    /// A's value (null when A has no such channel).
    pub a: Value,
    /// B's value.
    pub b: Value,
}

/// Per topic, the distinct channel schemas of a recording: from the summary when it lists
/// channels, otherwise (a killed recording) from a scan of the file.
pub fn channel_schemas(path: &Path) -> Result<BTreeMap<String, BTreeSet<ChannelSchema>>, LogError> {
    match read_summary(path)? {
        Some(summary) if !summary.channels.is_empty() => {
            let mut out: BTreeMap<String, BTreeSet<ChannelSchema>> = BTreeMap::new();
            for c in summary.channels.values() {
                let s = c.schema.as_deref();
                out.entry(c.topic.clone()).or_default().insert(ChannelSchema {
                    message_encoding: c.message_encoding.clone(),
                    name: s.map(|s| s.name.clone()).unwrap_or_default(),
                    encoding: s.map(|s| s.encoding.clone()).unwrap_or_default(),
                    data: s.map(|s| s.data.to_vec()).unwrap_or_default(),
                });
            }
            Ok(out)
        }
        _ => scan(path),
    }
}

/// Schema and channel records read front to back (chunks decompressed and CRC-checked).
fn scan(path: &Path) -> Result<BTreeMap<String, BTreeSet<ChannelSchema>>, LogError> {
    let mut file = open_mcap(path)?;
    let mut reader = LinearReader::new_with_options(reader_options());
    let mut schemas: BTreeMap<u16, (String, String, Vec<u8>)> = BTreeMap::new();
    let mut out: BTreeMap<String, BTreeSet<ChannelSchema>> = BTreeMap::new();
    while let Some(event) = reader.next_event() {
        match event.map_err(|e| classify(path, e))? {
            LinearReadEvent::ReadRequest(need) => {
                let n = file.read(reader.insert(need)).map_err(|e| LogError::io(path, e))?;
                reader.notify_read(n);
            }
            LinearReadEvent::Record { data, opcode } => match mcap::parse_record(opcode, data) {
                Ok(Record::Schema { header, data }) => {
                    schemas.insert(header.id, (header.name, header.encoding, data.into_owned()));
                }
                Ok(Record::Channel(c)) => {
                    let (name, encoding, data) = schemas.get(&c.schema_id).cloned().unwrap_or_default();
                    let s = ChannelSchema { message_encoding: c.message_encoding, name, encoding, data };
                    out.entry(c.topic).or_default().insert(s);
                }
                Ok(_) => {}
                Err(e) => return Err(classify(path, e)),
            },
        }
    }
    Ok(out)
}

/// The schema differences of two recordings, in topic order; only `topics` when not empty.
pub fn schema_differences(
    a: &BTreeMap<String, BTreeSet<ChannelSchema>>,
    b: &BTreeMap<String, BTreeSet<ChannelSchema>>,
    topics: &[String],
) -> Vec<SchemaDifference> {
    let none = BTreeSet::new();
    let all: BTreeSet<&String> = a.keys().chain(b.keys()).collect();
    let mut out = Vec::new();
    for topic in all.into_iter().filter(|t| topics.is_empty() || topics.contains(t)) {
        let (sa, sb) = (a.get(topic).unwrap_or(&none), b.get(topic).unwrap_or(&none));
        if sa == sb {
            continue;
        }
        match (single(sa), single(sb)) {
            (Some(x), Some(y)) => out.extend(compare(topic, x, y)),
            _ => out.push(SchemaDifference {
                topic: topic.clone(),
                what: "channel".into(),
                field: String::new(),
                a: names(sa),
                b: names(sb),
            }),
        }
    }
    out
}

fn single(s: &BTreeSet<ChannelSchema>) -> Option<&ChannelSchema> {
    if s.len() == 1 {
        s.first()
    } else {
        None
    }
}

/// The schema names of a topic's channels: one name, a list for several, null for none.
fn names(s: &BTreeSet<ChannelSchema>) -> Value {
    match s.len() {
        0 => Value::Null,
        1 => s.first().map(|c| c.name.clone()).into(),
        _ => s.iter().map(|c| c.name.clone()).collect::<Vec<_>>().into(),
    }
}

/// Each way two channels of one topic differ (an identical pair gives nothing).
fn compare(topic: &str, a: &ChannelSchema, b: &ChannelSchema) -> Vec<SchemaDifference> {
    let diff = |what: &str, field: String, va: Value, vb: Value| SchemaDifference {
        topic: topic.to_string(),
        what: what.into(),
        field,
        a: va,
        b: vb,
    };
    let mut out = Vec::new();
    for (what, x, y) in [
        ("message_encoding", &a.message_encoding, &b.message_encoding),
        ("name", &a.name, &b.name),
        ("encoding", &a.encoding, &b.encoding),
    ] {
        if x != y {
            out.push(diff(what, String::new(), x.as_str().into(), y.as_str().into()));
        }
    }
    let json = |c: &ChannelSchema| {
        (c.encoding == "jsonschema").then(|| serde_json::from_slice::<Value>(&c.data).ok()).flatten()
    };
    match (json(a), json(b)) {
        (Some(x), Some(y)) => {
            if let Some(d) = first_difference(&x, &y, Tolerance::EXACT, &[]) {
                out.push(diff("content", d.path, d.a, d.b));
            }
        }
        _ if a.data != b.data => out.push(diff("content", String::new(), as_text(&a.data), as_text(&b.data))),
        _ => {}
    }
    out
}

/// Schema bytes shown as text when they are UTF-8, else as their length.
fn as_text(data: &[u8]) -> Value {
    match std::str::from_utf8(data) {
        Ok(s) => s.into(),
        Err(_) => format!("{} bytes (not UTF-8)", data.len()).into(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    fn schema(name: &str, data: &str) -> ChannelSchema {
        ChannelSchema {
            message_encoding: "json".into(),
            name: name.into(),
            encoding: "jsonschema".into(),
            data: data.as_bytes().to_vec(),
        }
    }

    fn one(topic: &str, s: ChannelSchema) -> BTreeMap<String, BTreeSet<ChannelSchema>> {
        BTreeMap::from([(topic.to_string(), BTreeSet::from([s]))])
    }

    #[test]
    fn json_schemas_compare_as_json() {
        let old = r#"{"properties": {"t_ns": {"type": "integer", "minimum": 0}}}"#;
        let same = r#"{ "properties":{"t_ns":{"minimum":0.0,"type":"integer"}} }"#;
        let new = r#"{"properties": {"t_ns": {"type": ["integer", "null"], "minimum": 0}}}"#;
        let a = one("/e", schema("test.E", old));
        assert!(schema_differences(&a, &one("/e", schema("test.E", same)), &[]).is_empty());
        let d = schema_differences(&a, &one("/e", schema("test.E", new)), &[]);
        assert_eq!(
            d,
            vec![SchemaDifference {
                topic: "/e".into(),
                what: "content".into(),
                field: "properties.t_ns.type".into(),
                a: json!("integer"),
                b: json!(["integer", "null"]),
            }]
        );
        // Only the topics asked for.
        assert!(schema_differences(&a, &one("/e", schema("test.E", new)), &["/f".into()]).is_empty());
    }

    #[test]
    fn names_encodings_and_lone_channels_differ() {
        let a = one("/e", schema("test.E", "{}"));
        let mut renamed = schema("test.F", "{}");
        renamed.message_encoding = "cbor".into();
        let d = schema_differences(&a, &one("/e", renamed), &[]);
        let what: Vec<&str> = d.iter().map(|d| d.what.as_str()).collect();
        assert_eq!(what, vec!["message_encoding", "name"]);
        // Not JSON: bytes. "{}" and "{ }" are one JSON schema but two protobuf descriptors.
        let proto = |d: &str| ChannelSchema { encoding: "protobuf".into(), ..schema("test.E", d) };
        let d = schema_differences(&one("/e", proto("{}")), &one("/e", proto("{ }")), &[]);
        assert_eq!((d.len(), d[0].what.as_str(), &d[0].b), (1, "content", &json!("{ }")));
        let d = schema_differences(&a, &one("/other", schema("test.E", "{}")), &[]);
        let lone: Vec<(&str, &Value, &Value)> = d.iter().map(|d| (d.topic.as_str(), &d.a, &d.b)).collect();
        assert_eq!(
            lone,
            vec![("/e", &json!("test.E"), &Value::Null), ("/other", &Value::Null, &json!("test.E"))]
        );
    }

    /// A small MCAP with one schema on two topics; `summary`: with summary records.
    fn write(path: &Path, summary: bool) {
        let file = std::io::BufWriter::new(std::fs::File::create(path).unwrap());
        let mut w = mcap::WriteOptions::new().emit_summary_records(summary).create(file).unwrap();
        let s = w.add_schema("test.E", "jsonschema", br#"{"type":"object"}"#).unwrap();
        for topic in ["/a", "/b"] {
            let c = w.add_channel(s, topic, "json", &BTreeMap::new()).unwrap();
            let h = mcap::records::MessageHeader { channel_id: c, sequence: 1, log_time: 1, publish_time: 1 };
            w.write_to_known_channel(&h, b"{}").unwrap();
        }
        w.finish().unwrap();
    }

    #[test]
    fn a_file_without_summary_records_is_scanned_to_the_same_schemas() {
        let dir = tempfile::tempdir().unwrap();
        let (with, without) = (dir.path().join("with.mcap"), dir.path().join("without.mcap"));
        write(&with, true);
        write(&without, false);
        assert!(read_summary(&without).unwrap().is_none_or(|s| s.channels.is_empty()));
        let expected = BTreeSet::from([schema("test.E", r#"{"type":"object"}"#)]);
        let scanned = channel_schemas(&without).unwrap();
        assert_eq!(
            scanned,
            BTreeMap::from([("/a".to_string(), expected.clone()), ("/b".to_string(), expected)])
        );
        assert_eq!(channel_schemas(&with).unwrap(), scanned);
    }
}
