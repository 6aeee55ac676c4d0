//! The schema is part of the contract (hardening issue §6): every message of every golden log
//! validates against the schema embedded in its own file, not merely against the schemas
//! this build checks in. A golden log whose embedded schema its own messages violate pins a
//! contract nobody can read.

use crate::common;
use common::rewrite_schemas;
use common::schema::Validator;
use serde_json::Value;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

fn golden_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../fixtures/golden")
}

/// The golden logs named in golden.toml.
fn golden_logs() -> Vec<PathBuf> {
    let text = std::fs::read_to_string(golden_dir().join("golden.toml")).unwrap();
    let table: toml::Table = text.parse().unwrap();
    table["golden"]
        .as_array()
        .unwrap()
        .iter()
        .map(|g| golden_dir().join(format!("{}.mcap", g["name"].as_str().unwrap())))
        .collect()
}

/// Every way the messages of `path` break the schemas embedded in it, one line each (the
/// first few per channel), and the number of messages checked.
fn violations(path: &Path) -> (Vec<String>, u64) {
    let bytes = std::fs::read(path).unwrap();
    let mut validators: BTreeMap<u16, Validator> = BTreeMap::new();
    let mut per_channel: BTreeMap<String, usize> = BTreeMap::new();
    let mut found = Vec::new();
    let mut checked = 0;
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        let topic = &m.channel.topic;
        let schema = m.channel.schema.as_ref().unwrap_or_else(|| panic!("{topic}: a channel without schema"));
        assert_eq!(
            (m.channel.message_encoding.as_str(), schema.encoding.as_str()),
            ("json", "jsonschema"),
            "{topic}"
        );
        let validator = validators.entry(schema.id).or_insert_with(|| {
            let s: Value = serde_json::from_slice(&schema.data).unwrap();
            Validator::new(&s).unwrap_or_else(|e| panic!("{topic}: {} is no schema: {e}", schema.name))
        });
        let message: Value = serde_json::from_slice(&m.data).unwrap();
        checked += 1;
        for e in validator.iter_errors(&message) {
            let n = per_channel.entry(topic.clone()).or_default();
            *n += 1;
            if *n <= 3 {
                found.push(format!("{topic} at {} ns ({}): {e}", m.log_time, schema.name));
            }
        }
    }
    (found, checked)
}

#[test]
fn every_golden_message_validates_against_the_schema_embedded_in_its_file() {
    let logs = golden_logs();
    assert_eq!(logs.len(), 5);
    let mut report = Vec::new();
    for log in &logs {
        let (found, checked) = violations(log);
        // The shortest golden log (3 s, paper-lab) has thousands of messages.
        assert!(checked > 1_000, "{}: only {checked} messages", log.display());
        report.extend(
            found.into_iter().map(|f| format!("{}: {f}", log.file_name().unwrap().to_string_lossy())),
        );
    }
    assert!(report.is_empty(), "messages that break their own file's schema:\n{}", report.join("\n"));
}

#[test]
fn a_message_that_breaks_its_embedded_schema_is_found() {
    // The check itself can fail: a copy of a golden log whose NetworkEvent schema says
    // `delivered_at_ns` is an integer, while lost messages carry null.
    let dir = tempfile::tempdir().unwrap();
    let src = golden_dir().join("lab-loss.mcap");
    let dst = dir.path().join("old-schema.mcap");
    let old = |s: &mut Value| s["properties"]["delivered_at_ns"]["type"] = "integer".into();
    rewrite_schemas(&src, &dst, formlog_schemas::MessageKind::NetworkEvent.schema_name(), old, None);
    let (found, _) = violations(&dst);
    assert!(!found.is_empty());
    assert!(found.iter().all(|f| f.starts_with("/network/events") && f.contains("null")), "{found:?}");
}

#[test]
fn the_schema_check_finds_each_kind_of_violation() {
    // tests/common/schema.rs stands in for a full JSON Schema validator: each keyword it
    // checks refuses what it must, and a keyword it does not know refuses the schema.
    let schema = serde_json::json!({
        "$schema": "http://json-schema.org/draft-07/schema#",
        "type": "object",
        "required": ["n", "kind"],
        "additionalProperties": false,
        "properties": {
            "n": { "type": "integer", "format": "uint64", "minimum": 0.0, "maximum": 10 },
            "kind": { "type": "string", "enum": ["a", "b"] },
            "x": { "type": ["number", "null"] },
            "xs": { "type": "array", "items": { "type": "number" }, "minItems": 2, "maxItems": 2 },
            "pair": { "type": "array", "items": [{ "type": "string" }, { "type": "integer" }] },
            "pose": { "allOf": [{ "$ref": "#/definitions/P" }] },
            "either": { "oneOf": [{ "type": "integer" }, { "type": "number", "minimum": 5 }] },
            "some": { "anyOf": [{ "type": "string" }, { "type": "boolean" }] }
        },
        "definitions": { "P": { "type": "object", "required": ["x"], "properties": { "x": { "type": "number" } } } }
    });
    let v = Validator::new(&schema).unwrap();
    let errors = |m: Value| v.iter_errors(&m).collect::<Vec<_>>();
    let ok = serde_json::json!({
        "n": 3, "kind": "a", "x": null, "xs": [1.5, 2], "pair": ["p", 1],
        "pose": { "x": 1.0 }, "either": 2, "some": true
    });
    assert_eq!(errors(ok.clone()), Vec::<String>::new());
    assert_eq!(
        errors(serde_json::json!({ "n": 1.0, "kind": "b" })),
        Vec::<String>::new(),
        "1.0 is an integer"
    );
    let broken = |key: &str, value: Value| {
        let mut m = ok.clone();
        m[key] = value;
        errors(m)
    };
    for (key, value, expected) in [
        ("n", serde_json::json!(1.5), "1.5 is not of type \"integer\""),
        ("n", serde_json::json!(-1), "-1 is less than the minimum"),
        ("n", serde_json::json!(11), "11 is greater than the maximum"),
        ("kind", serde_json::json!("c"), "\"c\" is not one of"),
        ("x", serde_json::json!("s"), "is not of type [\"number\", \"null\"]"),
        ("xs", serde_json::json!([1]), "fewer than 2 items"),
        ("xs", serde_json::json!([1, 2, 3]), "more than 2 items"),
        ("xs", serde_json::json!([1, "s"]), "\"s\" is not of type \"number\" at \"/xs/1\""),
        ("pair", serde_json::json!([1, 1]), "1 is not of type \"string\" at \"/pair/0\""),
        ("pose", serde_json::json!({}), "\"x\" is a required property at \"/pose\""),
        ("pose", serde_json::json!({ "x": null }), "null is not of type \"number\" at \"/pose/x\""),
        ("either", serde_json::json!(6), "valid under more than one"),
        ("either", serde_json::json!(2.5), "not valid under any of the schemas listed in 'oneOf'"),
        ("some", serde_json::json!(1), "not valid under any of the schemas listed in 'anyOf'"),
        ("extra", serde_json::json!(1), "additional property \"extra\" is not allowed"),
    ] {
        let found = broken(key, value.clone());
        assert!(found.len() == 1 && found[0].contains(expected), "{key} = {value}: {found:?}");
    }
    let mut missing = ok.clone();
    missing.as_object_mut().unwrap().remove("kind");
    assert_eq!(errors(missing), ["\"kind\" is a required property"]);
    for unknown in [
        serde_json::json!({ "type": "object", "patternProperties": {} }),
        serde_json::json!({ "properties": { "a": { "const": 1 } } }),
        serde_json::json!({ "$ref": "#/definitions/Missing" }),
        serde_json::json!({ "type": "float" }),
    ] {
        assert!(Validator::new(&unknown).is_err(), "{unknown}");
    }
}
