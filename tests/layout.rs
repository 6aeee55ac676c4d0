//! The shipped Foxglove layout (docs/foxglove/formlog-layout.json) names only topics and
//! message paths that exist: each is walked through the actual JSON of the messages of a
//! real recording, so a renamed field or topic fails here instead of leaving a blank panel.

use crate::common;
use common::*;
use serde_json::Value;
use std::collections::BTreeMap;

/// FoxQL functions the layout may apply after a field (Foxglove's message path syntax).
const FUNCTIONS: [&str; 1] = ["@log10"];

fn layout() -> Value {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../docs/foxglove/formlog-layout.json");
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// Every message of a fresh decentralized recording (all trigger reasons, V_n per robot),
/// parsed, by topic.
fn recording() -> BTreeMap<String, Vec<Value>> {
    let dir = tempfile::tempdir().unwrap();
    let f = record(dir.path(), "r.mcap", &["--strategy", "decentralized", "--set", "run.duration=3"]);
    let mut by_topic: BTreeMap<String, Vec<Value>> = BTreeMap::new();
    for (topic, _, data) in messages(&f) {
        by_topic.entry(topic).or_default().push(serde_json::from_slice(&data).unwrap());
    }
    by_topic
}

/// What is wrong with one message path: its topic has no messages, a field is missing in
/// some message, or the value it reaches is not of the kind the panel draws.
fn path_problem(
    path: &str,
    want: impl Fn(&Value) -> bool,
    msgs: &BTreeMap<String, Vec<Value>>,
) -> Option<String> {
    let (topic, fields) = path.split_once('.').unwrap_or((path, ""));
    let Some(list) = msgs.get(topic) else { return Some(format!("{path}: no topic {topic}")) };
    let fields: Vec<&str> = fields.split('.').filter(|f| !f.is_empty()).collect();
    for f in fields.iter().filter(|f| f.starts_with('@')) {
        if !FUNCTIONS.contains(f) {
            return Some(format!("{path}: unknown function {f}"));
        }
    }
    for m in list {
        let mut at = m;
        for f in fields.iter().filter(|f| !f.starts_with('@')) {
            match at.get(f) {
                Some(v) => at = v,
                None => return Some(format!("{path}: no field `{f}` in {m}")),
            }
        }
        if !want(at) {
            return Some(format!("{path}: reaches {at}, which the panel cannot draw"));
        }
    }
    None
}

fn is_number(v: &Value) -> bool {
    v.is_number()
}

fn is_state(v: &Value) -> bool {
    v.is_string() || v.is_boolean() || v.is_number()
}

/// Every problem of a layout against a recording (empty: the layout is good).
fn problems(layout: &Value, msgs: &BTreeMap<String, Vec<Value>>) -> Vec<String> {
    let mut out = Vec::new();
    for (id, cfg) in layout["configById"].as_object().unwrap() {
        let kind = id.split('!').next().unwrap();
        let paths = || cfg["paths"].as_array().unwrap().iter().map(|p| p["value"].as_str().unwrap());
        match kind {
            "Plot" => out.extend(paths().filter_map(|p| path_problem(p, is_number, msgs))),
            "StateTransitions" => out.extend(paths().filter_map(|p| path_problem(p, is_state, msgs))),
            "3D" => {
                for topic in cfg["topics"].as_object().unwrap().keys() {
                    // The poses must be in the frame the panel follows.
                    let frame = |v: &Value| v.as_str() == cfg["followTf"].as_str();
                    out.extend(path_problem(&format!("{topic}.frame_id"), frame, msgs));
                }
            }
            other => out.push(format!("{id}: a panel kind this test does not check ({other})")),
        }
    }
    out
}

/// Panel ids the layout tree places.
fn placed(node: &Value, out: &mut Vec<String>) {
    match node {
        Value::String(id) => out.push(id.clone()),
        _ => {
            placed(&node["first"], out);
            placed(&node["second"], out);
        }
    }
}

#[test]
fn every_topic_and_path_of_the_layout_exists_in_a_real_recording() {
    let msgs = recording();
    let l = layout();
    assert_eq!(problems(&l, &msgs), Vec::<String>::new());
    // What the issue asks the layout to show is there.
    let text = l.to_string();
    for t in ["/viz/truth", "/viz/estimate", "/viz/reference", "/centre/trigger.threshold.@log10"] {
        assert!(text.contains(t), "{t}");
    }
    for n in 1..=3 {
        assert!(text.contains(&format!("/robot_{n}/cmd_vel.reference.omega")), "robot {n}");
    }
}

#[test]
fn every_panel_is_placed_once_and_every_placed_panel_is_configured() {
    let l = layout();
    let mut ids = Vec::new();
    placed(&l["layout"], &mut ids);
    ids.sort();
    let mut configured: Vec<String> = l["configById"].as_object().unwrap().keys().cloned().collect();
    configured.sort();
    assert_eq!(ids, configured);
}

#[test]
fn a_misspelt_path_or_topic_is_caught() {
    let msgs = recording();
    let good = layout().to_string();
    for (from, to, want) in [
        ("reference.omega", "reference.omgea", "no field `omgea`"),
        ("/viz/estimate", "/viz/estimates", "no topic /viz/estimates"),
        ("threshold.@log10", "threshold.@lg10", "unknown function @lg10"),
        ("/centre/trigger.measured", "/centre/trigger.robot_ids", "cannot draw"),
    ] {
        let bad: Value = serde_json::from_str(&good.replacen(from, to, 1)).unwrap();
        let p = problems(&bad, &msgs);
        assert!(p.len() == 1 && p[0].contains(want), "{from} → {to}: {p:?}");
    }
}
