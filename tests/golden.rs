//! Golden-log regression tests (fixtures/golden/): each golden log is re-recorded from its
//! scenario and compared with `formlog diff` (must be equivalent, channel schemas included),
//! and replayed (must be identical). A failure prints the schema differences and the first
//! divergence.
//!
//! Bless (after a deliberate change, never in CI):
//! `FORMLOG_BLESS=1 cargo test -p formlog --test golden` rewrites the logs and prints what
//! changed; review that output and the `git diff --stat fixtures/golden` before committing.

mod common;
use common::*;
use serde_json::Value;
use std::path::{Path, PathBuf};

fn golden_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../fixtures/golden")
}

struct Case {
    name: String,
    strategy: String,
}

fn cases() -> Vec<Case> {
    let text = std::fs::read_to_string(golden_dir().join("golden.toml")).unwrap();
    let table: toml::Table = text.parse().unwrap();
    table["golden"]
        .as_array()
        .unwrap()
        .iter()
        .map(|g| Case {
            name: g["name"].as_str().unwrap().into(),
            strategy: g["strategy"].as_str().unwrap().into(),
        })
        .collect()
}

fn fresh(dir: &std::path::Path, case: &Case) -> PathBuf {
    let scenario = golden_dir().join(format!("{}.toml", case.name));
    record(
        dir,
        &format!("{}.mcap", case.name),
        &["--scenario", scenario.to_str().unwrap(), "--strategy", &case.strategy],
    )
}

fn format_version(path: &std::path::Path) -> u64 {
    json(&run(&["info", path.to_str().unwrap(), "--json"]))["run"]["format_version"].as_u64().unwrap()
}

#[test]
fn golden_logs_are_reproduced_exactly() {
    let bless = std::env::var_os("FORMLOG_BLESS").is_some();
    assert!(!(bless && std::env::var_os("CI").is_some()), "CI never blesses golden logs");
    let dir = tempfile::tempdir().unwrap();
    let cases = cases();
    assert_eq!(cases.len(), 5);
    let mut failures = Vec::new();
    for case in &cases {
        let golden = golden_dir().join(format!("{}.mcap", case.name));
        let new = fresh(dir.path(), case);
        if bless {
            let summary = if golden.exists() {
                let o = run(&["diff", golden.to_str().unwrap(), new.to_str().unwrap()]);
                stdout(&o)
            } else {
                "new golden log\n".into()
            };
            std::fs::copy(&new, &golden).unwrap();
            println!("blessed {}:\n{summary}", case.name);
            continue;
        }
        assert!(
            golden.exists(),
            "{} is missing: bless the golden logs (see the header of tests/golden.rs)",
            golden.display()
        );
        assert!(std::fs::metadata(&golden).unwrap().len() < 1_000_000, "{} must stay under 1 MB", case.name);
        failures.extend(divergences(&case.name, &golden, &new));
    }
    assert!(failures.is_empty(), "golden logs:\n{}", failures.join("\n"));
}

/// Why `new` does not reproduce the golden log (format_version, schemas, messages), and
/// whether the golden log replays exactly; empty when all is well.
fn divergences(name: &str, golden: &Path, new: &Path) -> Vec<String> {
    let (theirs, ours) = (format_version(golden), format_version(new));
    if theirs != ours {
        return vec![format!(
            "{name}: the golden log has format_version {theirs} but this build writes {ours}: the log contract changed; \
             review the change and bless (FORMLOG_BLESS=1 cargo test -p formlog --test golden)"
        )];
    }
    let mut failures = Vec::new();
    // diff compares the channel schemas too: schema drift fails here.
    let o = run(&["diff", golden.to_str().unwrap(), new.to_str().unwrap(), "--json"]);
    let v = json(&o);
    if o.status.code() != Some(0) {
        failures.push(format!(
            "{name}: re-recording differs; schema differences: {}; first divergence: {}",
            v["schema_differences"], v["first_divergence"]
        ));
    }
    let o = run(&["replay", golden.to_str().unwrap(), "--json"]);
    let v: Value = json(&o);
    if o.status.code() != Some(0) {
        failures.push(format!("{name}: replay differs; first divergence: {}", v["first_divergence"]));
    }
    failures
}

#[test]
fn schema_drift_fails_the_golden_check() {
    // A lab-loss "golden" log with the NetworkEvent schema of old (`delivered_at_ns` an
    // integer): every message is the same, only the embedded schema drifted. Made from a
    // fresh recording, so blessing (which rewrites the golden logs) cannot race with it.
    let dir = tempfile::tempdir().unwrap();
    let case = cases().into_iter().find(|c| c.name == "lab-loss").unwrap();
    let new = fresh(dir.path(), &case);
    let drifted = dir.path().join("drifted.mcap");
    let old = |s: &mut Value| s["properties"]["delivered_at_ns"]["type"] = "integer".into();
    rewrite_schemas(&new, &drifted, "formlog.NetworkEvent", old, None);
    let failures = divergences("lab-loss", &drifted, &new);
    assert_eq!(failures.len(), 1, "{failures:?}");
    assert!(
        failures[0].contains(r#""field":"properties.delivered_at_ns.type""#)
            && failures[0].contains("first divergence: null"),
        "{}",
        failures[0]
    );
}

#[test]
fn the_loss_golden_log_loses_every_kind_of_message() {
    let golden = golden_dir().join("lab-loss.mcap");
    let o = run(&["cat", golden.to_str().unwrap(), "--topic", "/network/events"]);
    let mut lost = std::collections::BTreeSet::new();
    for line in stdout(&o).lines() {
        let v: Value = serde_json::from_str(line).unwrap();
        if v["message"]["delivered_at_ns"].is_null() {
            lost.insert(v["message"]["kind"].as_str().unwrap().to_string());
        }
    }
    assert_eq!(lost.into_iter().collect::<Vec<_>>(), vec!["command", "measurement", "request"]);
}
