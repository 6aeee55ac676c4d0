//! End-to-end tests of `formlog diff` (issue: "Diff runs and golden-log regression tests").

mod common;
use common::*;

#[test]
fn identical_recordings_are_equivalent() {
    let dir = tempfile::tempdir().unwrap();
    let a = record(dir.path(), "a.mcap", &["--set", "run.duration=4"]);
    let b = record(dir.path(), "b.mcap", &["--set", "run.duration=4"]);
    let o = run(&["diff", a.to_str().unwrap(), b.to_str().unwrap(), "--json"]);
    assert_eq!(o.status.code(), Some(0), "{}", stdout(&o));
    let v = json(&o);
    assert_eq!(v["equivalent"], true);
    assert!(v["first_divergence"].is_null());
    assert_eq!(v["metrics"]["formation"]["delta"]["updates"], 0);
    assert!(v["metadata_differences"].as_array().unwrap().is_empty());
    for (_, t) in v["topics"].as_object().unwrap() {
        assert_eq!(t["count_a"], t["count_b"]);
        assert_eq!(t["differing"], 0);
    }
}

#[test]
fn another_strategy_differs_with_a_first_divergence_and_metric_deltas() {
    let dir = tempfile::tempdir().unwrap();
    let a = record(dir.path(), "a.mcap", &["--strategy", "centralized", "--set", "run.duration=6"]);
    let b = record(dir.path(), "b.mcap", &["--strategy", "decentralized", "--set", "run.duration=6"]);
    let o = run(&["diff", a.to_str().unwrap(), b.to_str().unwrap(), "--json"]);
    assert_eq!(o.status.code(), Some(1));
    let v = json(&o);
    let d = &v["first_divergence"];
    // The first request: centralized asks for all three robots, decentralized for R1 alone.
    assert_eq!(d["topic"], "/centre/measurement_request");
    assert_eq!(d["index"], 0);
    assert_eq!(d["log_time_ns"], 0);
    assert_eq!(d["field"], "robot_ids.1");
    assert_eq!((d["a"].clone(), d["b"].clone()), (2.into(), serde_json::Value::Null));
    // Metrics side by side: the deltas are B − A of the two runs' own metrics.
    let ia = json(&run(&["info", a.to_str().unwrap(), "--json"]));
    let ib = json(&run(&["info", b.to_str().unwrap(), "--json"]));
    let m = &v["metrics"]["formation"];
    assert_eq!(m["a"]["updates"], ia["formation"]["updates"]);
    assert_eq!(m["b"]["updates"], ib["formation"]["updates"]);
    assert_eq!(
        m["delta"]["updates"].as_i64().unwrap(),
        ib["formation"]["updates"].as_i64().unwrap() - ia["formation"]["updates"].as_i64().unwrap()
    );
    // Metadata differences are listed apart.
    let keys: Vec<&str> =
        v["metadata_differences"].as_array().unwrap().iter().map(|d| d["key"].as_str().unwrap()).collect();
    assert_eq!(keys, vec!["strategy"]);
}

/// A copy of `src` with the 3rd measurement of R1 moved by `dx` metres.
fn with_moved_measurement(src: &std::path::Path, dst: &std::path::Path, dx: f64) -> u64 {
    let mut seen = 0;
    let mut at = 0;
    rewrite(
        src,
        dst,
        |topic, log, v| {
            if topic.ends_with("/measurement") && v["robot_id"] == 1 {
                seen += 1;
                if seen == 3 {
                    v["pose"]["x"] = (v["pose"]["x"].as_f64().unwrap() + dx).into();
                    at = log;
                }
            }
        },
        |_, _| true,
    );
    at
}

#[test]
fn a_5_cm_change_differs_and_is_within_a_10_cm_tolerance() {
    let dir = tempfile::tempdir().unwrap();
    let a = record(dir.path(), "a.mcap", &["--strategy", "centralized", "--set", "run.duration=4"]);
    let b = dir.path().join("b.mcap");
    let at = with_moved_measurement(&a, &b, 0.05);
    let o = run(&["diff", a.to_str().unwrap(), b.to_str().unwrap(), "--json"]);
    assert_eq!(o.status.code(), Some(1));
    let v = json(&o);
    let d = &v["first_divergence"];
    assert_eq!(d["field"], "pose.x");
    assert_eq!(d["log_time_ns"], at);
    assert!(d["topic"].as_str().unwrap().ends_with("/measurement"));
    let moved = (d["b"].as_f64().unwrap() - d["a"].as_f64().unwrap()).abs();
    assert!((moved - 0.05).abs() < 1e-12, "{moved}");
    let topic = d["topic"].as_str().unwrap();
    assert_eq!(v["topics"][topic]["differing"], 1);
    let stats = &v["topics"][topic]["fields"]["pose.x"];
    assert!((stats["max_abs"].as_f64().unwrap() - 0.05).abs() < 1e-12);
    let o = run(&["diff", a.to_str().unwrap(), b.to_str().unwrap(), "--abs-tol", "0.1"]);
    assert_eq!(o.status.code(), Some(0), "{}", stdout(&o));
    let o = run(&["diff", a.to_str().unwrap(), b.to_str().unwrap(), "--rel-tol", "0.5"]);
    assert_eq!(o.status.code(), Some(0), "|x| > 0.1 m everywhere, so 50 % covers 5 cm: {}", stdout(&o));
}

#[test]
fn topic_filter_and_ignored_fields() {
    let dir = tempfile::tempdir().unwrap();
    let a = record(dir.path(), "a.mcap", &["--strategy", "centralized", "--set", "run.duration=4"]);
    let b = dir.path().join("b.mcap");
    with_moved_measurement(&a, &b, 0.05);
    let (a, b) = (a.to_str().unwrap(), b.to_str().unwrap());
    // Only the truth: unaffected by the measurement file edit.
    let o = run(&["diff", a, b, "--topic", "/robot_1/truth", "--json"]);
    assert_eq!(o.status.code(), Some(0));
    let v = json(&o);
    assert_eq!(v["topics"].as_object().unwrap().keys().collect::<Vec<_>>(), vec!["/robot_1/truth"]);
    // Ignoring the moved field makes the files equivalent.
    assert_eq!(run(&["diff", a, b, "--ignore", "pose.x"]).status.code(), Some(0));
    assert_eq!(run(&["diff", a, b, "--ignore", "pose"]).status.code(), Some(0));
    assert_eq!(run(&["diff", a, b, "--ignore", "pose.y"]).status.code(), Some(1));
}

#[test]
fn a_missing_file_is_an_input_error() {
    let dir = tempfile::tempdir().unwrap();
    let a = record(dir.path(), "a.mcap", &["--set", "run.duration=1"]);
    let o = run(&["diff", a.to_str().unwrap(), dir.path().join("nope.mcap").to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("nope.mcap") && stderr(&o).lines().count() == 1, "{}", stderr(&o));
    let o = run(&["diff", a.to_str().unwrap(), a.to_str().unwrap(), "--abs-tol", "-1"]);
    assert_eq!(o.status.code(), Some(2));
    assert_eq!(stderr(&o).trim(), "formlog: --abs-tol: must be a number ≥ 0, got -1");
    let o = run(&["diff", dir.path().to_str().unwrap(), a.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("is a directory; expected an MCAP recording"), "{}", stderr(&o));
}
