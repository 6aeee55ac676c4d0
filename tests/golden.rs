//! formlog's own golden logs (fixtures/golden/, a golden directory): checked by
//! `formlog golden check`, the verb users run on theirs, so our suite and theirs share one
//! code path (re-record each entry, diff messages, schemas and metadata). Each golden log
//! must also replay exactly, and stay small.
//!
//! Bless (after a deliberate change, never in CI): `formlog golden bless fixtures/golden`
//! rewrites the logs and prints what changed; review that output and the
//! `git diff --stat fixtures/golden` before committing.

use crate::common;
use common::*;
use serde_json::Value;
use std::path::PathBuf;

fn golden_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../fixtures/golden")
}

fn names() -> Vec<String> {
    let text = std::fs::read_to_string(golden_dir().join("golden.toml")).unwrap();
    let table: toml::Table = text.parse().unwrap();
    table["golden"].as_array().unwrap().iter().map(|g| g["name"].as_str().unwrap().to_string()).collect()
}

#[test]
fn golden_logs_are_reproduced_exactly() {
    let tmp = tempfile::tempdir().unwrap();
    let junit = tmp.path().join("golden.xml");
    let dir = golden_dir();
    let o = run(&["golden", "check", dir.to_str().unwrap(), "--junit", junit.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(0), "golden logs:\n{}{}", stdout(&o), stderr(&o));
    let names = names();
    assert_eq!(names.len(), 5);
    let out = stdout(&o);
    for name in &names {
        assert!(out.contains(&format!("  ok     {name}\n")), "{name} not checked:\n{out}");
    }
    let xml = std::fs::read_to_string(&junit).unwrap();
    let doc = roxmltree::Document::parse(&xml).unwrap();
    let cases: Vec<&str> = doc
        .descendants()
        .filter(|n| n.has_tag_name("testcase"))
        .map(|n| n.attribute("name").unwrap())
        .collect();
    assert_eq!(cases, names.iter().map(String::as_str).collect::<Vec<_>>());
    assert!(!doc.descendants().any(|n| n.has_tag_name("failure") || n.has_tag_name("error")), "{xml}");
}

#[test]
fn golden_logs_replay_exactly_and_stay_small() {
    for name in names() {
        let golden = golden_dir().join(format!("{name}.mcap"));
        assert!(std::fs::metadata(&golden).unwrap().len() < 1_000_000, "{name} must stay under 1 MB");
        let o = run(&["replay", golden.to_str().unwrap(), "--json"]);
        let v: Value = json(&o);
        assert_eq!(
            o.status.code(),
            Some(0),
            "{name}: replay differs; first divergence: {}",
            v["first_divergence"]
        );
    }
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
