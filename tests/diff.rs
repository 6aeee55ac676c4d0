//! End-to-end tests of `formlog diff` (issue: "Diff runs and golden-log regression tests").

use crate::common;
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
    for key in ["d_rms_m", "d_l2_m"] {
        assert_eq!(m["a"][key], ia["formation"][key], "{key}");
        assert_eq!(m["b"][key], ib["formation"][key], "{key}");
    }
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

/// The NetworkEvent schema of formlog before `delivered_at_ns` became nullable.
fn old_network_event(s: &mut serde_json::Value) {
    s["properties"]["delivered_at_ns"]["type"] = "integer".into();
}

#[test]
fn a_schema_difference_is_a_difference_unless_schemas_are_ignored() {
    let dir = tempfile::tempdir().unwrap();
    let a = record(dir.path(), "a.mcap", &["--set", "run.duration=2"]);
    let b = dir.path().join("b.mcap");
    rewrite_schemas(
        &a,
        &b,
        formlog_schemas::MessageKind::NetworkEvent.schema_name(),
        old_network_event,
        None,
    );
    let (a, b) = (a.to_str().unwrap(), b.to_str().unwrap());
    let o = run(&["diff", a, b, "--json"]);
    assert_eq!(o.status.code(), Some(1), "{}", stdout(&o));
    let v = json(&o);
    assert_eq!(v["equivalent"], false);
    assert!(v["first_divergence"].is_null(), "every message matches: {}", v["first_divergence"]);
    assert_eq!(
        v["schema_differences"],
        serde_json::json!([{
            "topic": "/network/events",
            "what": "content",
            "field": "properties.delivered_at_ns.type",
            "a": ["integer", "null"],
            "b": "integer",
        }])
    );
    let o = run(&["diff", a, b]);
    assert_eq!(o.status.code(), Some(1));
    let text = stdout(&o);
    let topics = v["topics"].as_object().unwrap().len();
    assert!(text.contains(&format!("different: 0 of {topics} topics differ, 1 schema difference")), "{text}");
    assert!(
        text.contains(
            r#"schema difference: /network/events content properties.delivered_at_ns.type: A ["integer","null"] vs B "integer""#
        ),
        "{text}"
    );
    // Skipped on request, and outside the topics asked for.
    let o = run(&["diff", a, b, "--ignore-schemas", "--json"]);
    assert_eq!(o.status.code(), Some(0), "{}", stdout(&o));
    assert_eq!(json(&o)["schema_differences"], serde_json::json!([]));
    assert_eq!(run(&["diff", a, b, "--topic", "/robot_1/truth"]).status.code(), Some(0));
    assert_eq!(run(&["diff", a, b, "--topic", "/network/events"]).status.code(), Some(1));
}

#[test]
fn a_channel_in_one_file_only_is_a_schema_difference() {
    let dir = tempfile::tempdir().unwrap();
    let a = record(dir.path(), "a.mcap", &["--set", "run.duration=2"]);
    let b = dir.path().join("b.mcap");
    rewrite_schemas(&a, &b, "none", |_| {}, Some("/extra"));
    let o = run(&["diff", a.to_str().unwrap(), b.to_str().unwrap(), "--json"]);
    assert_eq!(o.status.code(), Some(1), "{}", stdout(&o));
    let v = json(&o);
    let d = v["schema_differences"].as_array().unwrap();
    assert_eq!(d.len(), 1, "{d:?}");
    assert_eq!(
        (&d[0]["topic"], &d[0]["what"], &d[0]["a"]),
        (&"/extra".into(), &"channel".into(), &serde_json::Value::Null)
    );
    assert!(d[0]["b"].as_str().unwrap().starts_with("f"), "a schema name: {}", d[0]["b"]);
    // Swapped, the lone channel is A's.
    let v = json(&run(&["diff", b.to_str().unwrap(), a.to_str().unwrap(), "--json"]));
    assert!(v["schema_differences"][0]["b"].is_null() && v["schema_differences"][0]["a"].is_string());
}

const EPS: f64 = 1e-3;

/// A planar heading as a quaternion, as `foxglove::Pose::planar` writes it.
fn planar(theta: f64) -> serde_json::Value {
    serde_json::json!({"x": 0.0, "y": 0.0, "z": libm::sin(theta / 2.0), "w": libm::cos(theta / 2.0)})
}

/// A copy of `src` whose 10th R1 truth heading is `theta` and whose 10th /viz/truth
/// orientation of R1 is that of `theta`.
fn with_heading(src: &std::path::Path, dst: &std::path::Path, theta: f64) {
    let (mut truths, mut viz) = (0, 0);
    rewrite(
        src,
        dst,
        |topic, _, v| {
            if topic == "/robot_1/truth" {
                truths += 1;
                if truths == 10 {
                    v["pose"]["theta"] = theta.into();
                }
            } else if topic == "/viz/truth" {
                viz += 1;
                if viz == 10 {
                    v["poses"][0]["orientation"] = planar(theta);
                }
            }
        },
        |_, _| true,
    );
}

#[test]
fn headings_either_side_of_pi_differ_by_twice_epsilon_not_by_a_turn() {
    use std::f64::consts::PI;
    let dir = tempfile::tempdir().unwrap();
    let src = record(dir.path(), "src.mcap", &["--set", "run.duration=2"]);
    let (a, b) = (dir.path().join("a.mcap"), dir.path().join("b.mcap"));
    with_heading(&src, &a, PI - EPS);
    with_heading(&src, &b, -PI + EPS);
    let (a, b) = (a.to_str().unwrap(), b.to_str().unwrap());
    // 2ε apart (1 mrad either side of π), both as a heading and as an orientation.
    assert_eq!(run(&["diff", a, b, "--abs-tol", "2.5e-3"]).status.code(), Some(0));
    let o = run(&["diff", a, b, "--abs-tol", "1.5e-3", "--json"]);
    assert_eq!(o.status.code(), Some(1));
    let v = json(&o);
    for (topic, field) in [("/robot_1/truth", "pose.theta"), ("/viz/truth", "poses.0.orientation")] {
        let t = &v["topics"][topic];
        assert_eq!(t["differing"], 1, "{topic}");
        let max = t["fields"][field]["max_abs"].as_f64().unwrap();
        assert!((max - 2.0 * EPS).abs() < 1e-12, "{topic} {field}: {max}");
        assert_eq!(t["fields"].as_object().unwrap().len(), 1, "{topic}: {}", t["fields"]);
    }
    let text = stdout(&run(&["diff", a, b]));
    assert!(text.contains("pose.theta: 2.000e-3"), "{text}");
    assert!(text.contains("poses.0.orientation: 2.000e-3"), "{text}");
}

#[test]
fn a_heading_a_turn_later_and_a_negated_quaternion_are_the_same() {
    use std::f64::consts::TAU;
    let dir = tempfile::tempdir().unwrap();
    let a = record(dir.path(), "a.mcap", &["--set", "run.duration=2"]);
    let b = dir.path().join("b.mcap");
    rewrite(
        &a,
        &b,
        |topic, _, v| {
            if topic == "/robot_1/truth" {
                v["pose"]["theta"] = (v["pose"]["theta"].as_f64().unwrap() + TAU).into();
            } else if topic.starts_with("/viz/") {
                for pose in v["poses"].as_array_mut().unwrap() {
                    for c in ["x", "y", "z", "w"] {
                        pose["orientation"][c] = (-pose["orientation"][c].as_f64().unwrap()).into();
                    }
                }
            }
        },
        |_, _| true,
    );
    let (a, b) = (a.to_str().unwrap(), b.to_str().unwrap());
    // −q is q negated bit for bit: equal without any tolerance.
    let o = run(&["diff", a, b, "--topic", "/viz/truth", "--topic", "/viz/estimate", "--json"]);
    assert_eq!(o.status.code(), Some(0), "{}", stdout(&o));
    // θ + 2π rounds, so the same heading is equal within a nanoradian, not 6.28 apart.
    let o = run(&["diff", a, b, "--abs-tol", "1e-9", "--json"]);
    assert_eq!(o.status.code(), Some(0), "{}", stdout(&o));
    let o = run(&["diff", a, b, "--topic", "/robot_1/truth", "--json"]);
    let v = json(&o);
    // Exactly, only the rounding of θ + 2π is left (or nothing, where it rounds back).
    let fields = v["topics"]["/robot_1/truth"]["fields"].as_object().unwrap();
    assert!(fields.keys().all(|k| k == "pose.theta"), "{fields:?}");
    let largest = fields.get("pose.theta").map_or(0.0, |s| s["max_abs"].as_f64().unwrap());
    assert!(largest < 1e-14, "{largest}");
}

/// An MCAP without statistics (so diff has no per-topic counts to plan with): `n` JSON
/// messages of about 100 kB on `/x`, the k-th at `start_ms + k` ms.
fn big_messages_without_counts(path: &std::path::Path, start_ms: u64, n: u64) {
    let file = std::io::BufWriter::new(std::fs::File::create(path).unwrap());
    let mut w = mcap::WriteOptions::new().emit_statistics(false).create(file).unwrap();
    let ch = w.add_channel(0, "/x", "json", &Default::default()).unwrap();
    for k in 0..n {
        let t = (start_ms + k) * 1_000_000;
        let h =
            mcap::records::MessageHeader { channel_id: ch, sequence: k as u32, log_time: t, publish_time: t };
        let payload = serde_json::json!({"k": k, "pad": "p".repeat(100_000)}).to_string();
        w.write_to_known_channel(&h, payload.as_bytes()).unwrap();
    }
    w.finish().unwrap();
}

#[test]
fn messages_that_wait_past_the_memory_budget_wait_on_disk() {
    // A's 120 messages (12 MB, over diff's 8 MiB budget) all come before B's first: they
    // wait for their partners, partly in a temporary file (unnamed: the system frees it,
    // so there is nothing to clean up). That the file is used shows below, where TMPDIR
    // does not exist.
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("a.mcap"), dir.path().join("b.mcap"));
    big_messages_without_counts(&a, 0, 120);
    big_messages_without_counts(&b, 1_000, 120);
    let tmp = dir.path().join("tmp");
    std::fs::create_dir(&tmp).unwrap();
    let args = ["diff", a.to_str().unwrap(), b.to_str().unwrap(), "--ignore", "log_time_ns"];
    let o = formlog().args(args).env("TMPDIR", &tmp).output().unwrap();
    assert_eq!(o.status.code(), Some(0), "{}{}", stdout(&o), stderr(&o));
    assert!(stdout(&o).contains("equivalent: 1 topics, every message matches"), "{}", stdout(&o));
    // Without the log times ignored, every pair differs by 1 s, the first at message #0.
    let o = formlog().args(&args[..3]).env("TMPDIR", &tmp).output().unwrap();
    assert_eq!(o.status.code(), Some(1));
    assert!(
        stdout(&o).contains("first divergence: /x #0 at 0.000 s (0 ns), log_time_ns: A 0 vs B 1000000000")
    );
    // Nowhere to spill: one line naming the directory and what it is for, exit 2.
    let missing = dir.path().join("missing");
    let o = formlog().args(args).env("TMPDIR", &missing).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    let err = stderr(&o);
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.contains(&format!("{} (TMPDIR", missing.display())), "{err}");
}
