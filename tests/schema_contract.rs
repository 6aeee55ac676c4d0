//! The schema is part of the contract (hardening issue §6): every message of every golden log
//! validates against the schema embedded in its own file, not merely against the schemas
//! this build checks in. A golden log whose embedded schema its own messages violate pins a
//! contract nobody can read.

mod common;
use common::rewrite_schemas;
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
    let mut validators: BTreeMap<u16, jsonschema::Validator> = BTreeMap::new();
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
            jsonschema::validator_for(&s)
                .unwrap_or_else(|e| panic!("{topic}: {} is no schema: {e}", schema.name))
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
