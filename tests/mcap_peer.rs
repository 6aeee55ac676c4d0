//! formlog's recordings read by a reader nobody here wrote: the MCAP project's Python
//! package (`mcap`, pinned in tests/common/python.rs, installed by the tests themselves)
//! reads a simulated run and a stored field capture through their summaries, inflating
//! every zstd chunk and checking its CRC (tests/mcap_read.py). It must find every message
//! `formlog info` counts, on every topic, each payload JSON of the JSON Schema its channel
//! names, and the first message of a topic as `formlog cat` prints it.

use crate::common;
use common::*;
use serde_json::Value;
use std::collections::BTreeMap;
use std::path::Path;
use std::process::Command;

/// What tests/mcap_read.py finds in `file`.
fn mcap_read(file: &Path) -> Value {
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/../tests/mcap_read.py");
    let o = Command::new(common::python::mcap_python()).arg(script).arg(file).output().unwrap();
    assert!(
        o.status.success(),
        "mcap could not read {}: {}",
        file.display(),
        String::from_utf8_lossy(&o.stderr)
    );
    serde_json::from_slice(&o.stdout).unwrap()
}

fn check(file: &Path) {
    let read = mcap_read(file);
    let info = json(&run(&["info", file.to_str().unwrap(), "--json"]));
    let want: BTreeMap<String, u64> = info["topics"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| (t["topic"].as_str().unwrap().to_string(), t["count"].as_u64().unwrap()))
        .collect();
    let got: BTreeMap<String, u64> =
        read["counts"].as_object().unwrap().iter().map(|(k, v)| (k.clone(), v.as_u64().unwrap())).collect();
    assert_eq!(got, want, "{}: messages per topic", file.display());
    assert_eq!(read["summary_message_count"], info["message_count"]);
    assert_eq!(read["encodings"], serde_json::json!([["json", "jsonschema"]]), "{read}");
    assert_eq!(read["chunk_compression"], serde_json::json!(["zstd"]), "{read}");
    assert!(read["schema_types"].as_object().unwrap().values().all(|t| t == "object"), "{read}");
    assert_eq!(read["profile"], "formlog", "the header names the log contract");
    // The first message of each topic is the one `formlog cat` prints first.
    let cat = run(&["cat", file.to_str().unwrap()]);
    let mut seen = BTreeMap::new();
    for line in String::from_utf8(cat.stdout).unwrap().lines() {
        let v: Value = serde_json::from_str(line).unwrap();
        seen.entry(v["topic"].as_str().unwrap().to_string()).or_insert(v);
    }
    for (topic, first) in read["first"].as_object().unwrap() {
        assert_eq!(first["log_time"], seen[topic]["log_time_ns"], "{topic}");
        assert_eq!(first["message"], seen[topic]["message"], "{topic}");
    }
}

#[test]
fn the_mcap_projects_reader_reads_every_message_of_a_run_and_of_a_capture() {
    let dir = tempfile::tempdir().unwrap();
    let rec = record(dir.path(), "run.mcap", &["--strategy", "centralized", "--set", "run.duration=5"]);
    check(&rec);
    check(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../fixtures/calibrate/emulated-periodic.mcap"));
}
