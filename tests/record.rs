//! End-to-end tests of recording and inspecting (issue: "Record every stream to MCAP"):
//! the real binary, at the process boundary.

use crate::common;
use common::*;
use serde_json::Value;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

fn schema_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../schemas/json")
}

#[test]
fn every_strategy_records_valid_messages_consistent_with_its_metrics() {
    let dir = tempfile::tempdir().unwrap();
    let schemas: BTreeMap<String, schema::Validator> = std::fs::read_dir(schema_dir())
        .unwrap()
        .map(|e| {
            let p = e.unwrap().path();
            let name = p.file_stem().unwrap().to_str().unwrap().to_string();
            let schema: Value = serde_json::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap();
            (name, schema::Validator::new(&schema).unwrap())
        })
        .collect();
    for strategy in ["periodic", "centralized", "decentralized"] {
        let f = record(
            dir.path(),
            &format!("{strategy}.mcap"),
            &["--strategy", strategy, "--set", "run.duration=4"],
        );
        assert!(!dir.path().join(format!("{strategy}.mcap.partial")).exists());
        let info = json(&run(&["info", f.to_str().unwrap(), "--json"]));
        assert_eq!(info["run"]["strategy"], strategy);
        assert_eq!(info["run"]["format_version"], formlog_schemas::FORMAT_VERSION);
        // A simulated run's clock is its own (origin 0), and our Centre refuses nothing.
        assert_eq!(
            (&info["run"]["world"], &info["run"]["origin_unix_ns"]),
            (&"simulation".into(), &0.into())
        );
        assert_eq!(info["rejected_inputs"], 0);
        assert_eq!(info["from_summary"], true);
        let schema_of: BTreeMap<String, String> = info["topics"]
            .as_array()
            .unwrap()
            .iter()
            .map(|t| (t["topic"].as_str().unwrap().to_string(), t["schema"].as_str().unwrap().to_string()))
            .collect();
        let count = |topic: &str| {
            info["topics"]
                .as_array()
                .unwrap()
                .iter()
                .find(|t| t["topic"] == topic)
                .map_or(0, |t| t["count"].as_u64().unwrap())
        };
        // Stream counts are the metrics: commands per robot, decisions, wireless messages.
        for r in info["robots"].as_array().unwrap() {
            assert_eq!(count(&format!("/robot_{}/cmd_vel", r["id"])), r["updates"].as_u64().unwrap());
        }
        assert_eq!(count("/centre/trigger"), info["formation"]["updates"].as_u64().unwrap());
        assert_eq!(count("/network/events"), info["wireless_messages"].as_u64().unwrap());
        // 4 s from the first update at 240 ms (paper-lab's acquisition lead plus one trip
        // to the cameras), at Δ = 10 ms from t = 0: 424 truth samples per robot.
        assert_eq!(count("/robot_1/truth"), 424);
        // Metrics equal those of compare on the same scenario and seed.
        let cmp = json(&run(&["compare", "--strategies", strategy, "--set", "run.duration=4", "--json"]));
        assert_eq!(cmp["strategies"][strategy]["formation"], info["formation"], "{strategy}");
        assert_eq!(cmp["strategies"][strategy]["robots"], info["robots"], "{strategy}");
        // Every message validates against its schema.
        let lines = validate_every_message(&f, &schemas, &schema_of);
        assert_eq!(lines, info["message_count"].as_u64().unwrap());
    }
    // Lost messages too (delivered_at_ns: null): the loss golden log has every kind.
    let golden = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../fixtures/golden/lab-loss.mcap");
    let info = json(&run(&["info", golden.to_str().unwrap(), "--json"]));
    assert!(info["lost_messages"].as_u64().unwrap() > 0);
    let schema_of: BTreeMap<String, String> = info["topics"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| (t["topic"].as_str().unwrap().to_string(), t["schema"].as_str().unwrap().to_string()))
        .collect();
    validate_every_message(&golden, &schemas, &schema_of);
}

/// Validates every message of a recording against its checked-in schema; returns the count.
fn validate_every_message(
    f: &Path,
    schemas: &BTreeMap<String, schema::Validator>,
    schema_of: &BTreeMap<String, String>,
) -> u64 {
    let cat = run(&["cat", f.to_str().unwrap()]);
    assert!(cat.status.success());
    let mut lines = 0;
    for line in stdout(&cat).lines() {
        let v: Value = serde_json::from_str(line).unwrap();
        let topic = v["topic"].as_str().unwrap();
        let schema = &schema_of[topic];
        let errors: Vec<String> = schemas[schema].iter_errors(&v["message"]).map(|e| e.to_string()).collect();
        assert!(errors.is_empty(), "{topic} ({schema}): {errors:?}\n{line}");
        lines += 1;
    }
    lines
}

#[test]
fn re_recording_is_byte_identical_and_overwrite_needs_force() {
    let dir = tempfile::tempdir().unwrap();
    let a = record(dir.path(), "a.mcap", &["--set", "run.duration=3"]);
    let b = record(dir.path(), "b.mcap", &["--set", "run.duration=3"]);
    assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
    let o = run(&["record", "--out", a.to_str().unwrap(), "--set", "run.duration=1"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("already exists; pass --force"), "{}", stderr(&o));
    assert_eq!(
        std::fs::read(&a).unwrap(),
        std::fs::read(&b).unwrap(),
        "the refused overwrite left the file alone"
    );
    let o = run(&["record", "--out", a.to_str().unwrap(), "--strategy", "fast"]);
    assert_eq!(o.status.code(), Some(2));
    let e = stderr(&o);
    assert_eq!(
        e,
        "formlog: --strategy: invalid value `fast`; allowed: periodic, centralized, decentralized\n"
    );
}

#[test]
fn cat_filters_by_topic_and_time_and_writes_csv() {
    let dir = tempfile::tempdir().unwrap();
    let f = record(dir.path(), "c.mcap", &["--strategy", "periodic", "--set", "run.duration=3"]);
    let o = run(&["cat", f.to_str().unwrap(), "--topic", "/robot_2/truth", "--start", "1", "--end", "2"]);
    let lines: Vec<Value> = stdout(&o).lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    // Truth every 10 ms in [1 s, 2 s): 100 samples, the first at exactly 1 s.
    assert_eq!(lines.len(), 100);
    assert_eq!(lines[0]["log_time_ns"], 1_000_000_000u64);
    assert!(lines.iter().all(|l| l["topic"] == "/robot_2/truth" && l["message"]["robot_id"] == 2));
    let o = run(&["cat", f.to_str().unwrap(), "--topic", "/robot_1/cmd_vel", "--format", "csv"]);
    let text = stdout(&o);
    let mut rows = text.lines();
    let header: Vec<&str> = rows.next().unwrap().split(',').collect();
    for field in ["log_time_ns", "v", "omega", "state.x", "state.theta", "reference.v", "effective_at_ns"] {
        assert!(header.contains(&field), "{field} missing from {header:?}");
    }
    // Periodic: the first update at 240 ms, then every 10 ms for the 3 s run → 300 commands.
    assert_eq!(rows.count(), 300);
}

/// Messages of a recording as (topic, log_time, raw JSON) through the mcap crate itself.
fn messages_via_mcap_crate(bytes: &[u8]) -> Vec<(String, u64, Vec<u8>)> {
    mcap::MessageStream::new(bytes)
        .unwrap()
        .map(|m| {
            let m = m.unwrap();
            (m.channel.topic.clone(), m.log_time, m.data.into_owned())
        })
        .collect()
}

#[test]
fn truncated_files_are_recovered_to_their_complete_chunks() {
    let dir = tempfile::tempdir().unwrap();
    let f = record(dir.path(), "t.mcap", &["--strategy", "periodic", "--set", "run.duration=6"]);
    let bytes = std::fs::read(&f).unwrap();
    let all = messages_via_mcap_crate(&bytes);
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    assert!(summary.chunk_indexes.len() >= 6, "a chunk per second of log time");
    for cut in [bytes.len() / 5, bytes.len() / 2, bytes.len() * 9 / 10, bytes.len() - 10] {
        // The complete messages: those of every chunk that ends before the cut.
        let mut expected = 0;
        for ci in &summary.chunk_indexes {
            if ci.chunk_start_offset + ci.chunk_length <= cut as u64 {
                expected += summary.stream_chunk(&bytes, ci).unwrap().count();
            }
        }
        let broken = dir.path().join("broken.mcap");
        std::fs::write(&broken, &bytes[..cut]).unwrap();
        let fixed = dir.path().join("fixed.mcap");
        let o = run(&[
            "recover",
            broken.to_str().unwrap(),
            "--out",
            fixed.to_str().unwrap(),
            "--force",
            "--json",
        ]);
        assert_eq!(o.status.code(), Some(3), "lossy: {}", stderr(&o));
        let report: Value = serde_json::from_slice(&o.stdout).unwrap();
        assert_eq!(report["recovered_messages"], expected as u64, "cut at {cut}");
        let got = messages_via_mcap_crate(&std::fs::read(&fixed).unwrap());
        assert_eq!(got.len(), expected);
        assert_eq!(&got[..], &all[..expected], "recovered messages are the original prefix");
        // The recovered file is a valid, indexed formlog recording.
        let info = json(&run(&["info", fixed.to_str().unwrap(), "--json"]));
        assert_eq!(info["from_summary"], true);
        assert_eq!(info["run"]["strategy"], "periodic");
        if cut < bytes.len() / 2 + 1 {
            assert_eq!(info["complete"], false, "the end metadata was cut off");
        }
    }
    // An intact file recovers losslessly.
    let fixed = dir.path().join("whole.mcap");
    let o = run(&["recover", f.to_str().unwrap(), "--out", fixed.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(0), "{}", stdout(&o));
    assert_eq!(messages_via_mcap_crate(&std::fs::read(&fixed).unwrap()), all);
}

#[test]
fn a_corrupt_chunk_is_skipped_and_the_rest_recovered() {
    let dir = tempfile::tempdir().unwrap();
    let f = record(dir.path(), "k.mcap", &["--strategy", "periodic", "--set", "run.duration=5"]);
    let mut bytes = std::fs::read(&f).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let victim = &summary.chunk_indexes[2];
    let in_victim = summary.stream_chunk(&bytes, victim).unwrap().count();
    let total: usize =
        summary.chunk_indexes.iter().map(|ci| summary.stream_chunk(&bytes, ci).unwrap().count()).sum();
    // Flip a byte in the middle of the chunk's compressed records.
    let at = (victim.chunk_start_offset + victim.chunk_length / 2) as usize;
    bytes[at] ^= 0xff;
    let broken = dir.path().join("broken.mcap");
    std::fs::write(&broken, &bytes).unwrap();
    // info answers from the summary section alone (fast on any size) and so does not see
    // a corrupt chunk; reading the messages does:
    let o = run(&["info", broken.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let o = run(&["cat", broken.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("corrupt MCAP"), "{}", stderr(&o));
    assert_eq!(stderr(&o).lines().count(), 1);
    let fixed = dir.path().join("fixed.mcap");
    let o = run(&["recover", broken.to_str().unwrap(), "--out", fixed.to_str().unwrap(), "--json"]);
    assert_eq!(o.status.code(), Some(3));
    let report: Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(report["chunks_corrupt"], 1);
    assert_eq!(report["lost_messages"], in_victim as u64);
    assert_eq!(report["recovered_messages"], (total - in_victim) as u64);
}

fn write_mcap(path: &Path, metadata: Option<BTreeMap<String, String>>) {
    let mut w = mcap::Writer::new(std::io::BufWriter::new(std::fs::File::create(path).unwrap())).unwrap();
    if let Some(m) = metadata {
        w.write_metadata(&mcap::records::Metadata { name: "formlog.run".into(), metadata: m }).unwrap();
    }
    let ch = w.add_channel(0, "/chatter", "json", &BTreeMap::new()).unwrap();
    for i in 0..10u64 {
        let h = mcap::records::MessageHeader {
            channel_id: ch,
            sequence: i as u32,
            log_time: i * 1_000_000,
            publish_time: 0,
        };
        w.write_to_known_channel(&h, br#"{"data":"hello"}"#).unwrap();
    }
    w.finish().unwrap();
}

#[test]
fn bad_inputs_get_one_line_and_exit_2() {
    let dir = tempfile::tempdir().unwrap();
    let p = |n: &str| dir.path().join(n);
    std::fs::write(p("text.mcap"), "this is not an mcap file at all").unwrap();
    std::fs::write(p("empty.mcap"), "").unwrap();
    let good = record(dir.path(), "good.mcap", &["--set", "run.duration=2"]);
    let bytes = std::fs::read(&good).unwrap();
    std::fs::write(p("cut.mcap"), &bytes[..bytes.len() / 2]).unwrap();
    let mut newer: BTreeMap<String, String> = BTreeMap::new();
    newer.insert("format_version".into(), "99".into());
    write_mcap(&p("newer.mcap"), Some(newer));
    let newer_than_this =
        format!("format_version 99 is newer than this build supports ({})", formlog_schemas::FORMAT_VERSION);
    let cases: &[(&str, &str)] = &[
        ("text.mcap", "not an MCAP file"),
        ("empty.mcap", "empty file"),
        ("cut.mcap", "truncated MCAP"),
        ("newer.mcap", &newer_than_this as &str),
        ("missing.mcap", "No such file"),
    ];
    for (name, want) in cases {
        let path = p(name);
        for args in [vec!["info", path.to_str().unwrap()], vec!["cat", path.to_str().unwrap()]] {
            let o = run(&args);
            assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
            let err = stderr(&o);
            assert!(err.contains(want) && err.contains(name), "{args:?}: {err}");
            assert_eq!(err.lines().count(), 1, "{args:?}: {err}");
            if args[0] == "info" {
                assert!(o.stdout.is_empty(), "{args:?}");
            }
        }
    }
    for name in ["text.mcap", "empty.mcap"] {
        let out = p(&format!("{name}.fixed"));
        let o = run(&["recover", p(name).to_str().unwrap(), "--out", out.to_str().unwrap()]);
        assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
        assert!(!out.exists() && !p(&format!("{name}.fixed.partial")).exists(), "no output left behind");
    }
    // A file with the magic and nothing recoverable: a failure (exit 2; 1 means only
    // "differences found"), no output left behind.
    std::fs::write(p("magic.mcap"), &bytes[..12]).unwrap();
    let out = p("magic.fixed");
    let o = run(&["recover", p("magic.mcap").to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(!out.exists() && !p("magic.fixed.partial").exists());
}

#[test]
fn a_foreign_mcap_gets_the_generic_summary() {
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("foreign.mcap");
    write_mcap(&f, None);
    let o = run(&["info", f.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(0));
    assert!(stdout(&o).contains("not a formlog recording"), "{}", stdout(&o));
    assert!(stdout(&o).contains("/chatter"));
    let v = json(&run(&["info", f.to_str().unwrap(), "--json"]));
    assert_eq!(v["formlog_recording"], false);
    assert_eq!(v["message_count"], 10);
    assert_eq!(v["topics"][0]["count"], 10);
}

#[cfg(unix)]
fn signal(child: &std::process::Child, sig: &str) {
    // The shell's own `kill`, so no procps is needed on a fresh machine.
    let ok =
        Command::new("sh").arg("-c").arg(format!("kill {sig} {}", child.id())).status().unwrap().success();
    assert!(ok);
}

/// A one-hour periodic recording in the background (to be stopped by a signal).
#[cfg(unix)]
fn start_long_recording(out: &Path, stderr: std::process::Stdio) -> std::process::Child {
    formlog()
        .args([
            "record",
            "--strategy",
            "periodic",
            "--set",
            "run.duration=3600",
            "--out",
            out.to_str().unwrap(),
        ])
        .stderr(stderr)
        .spawn()
        .unwrap()
}

/// Waits until the recording has written `min_len` bytes: up to a minute, for a debug build
/// on a loaded machine; the child is killed if it never gets there.
#[cfg(unix)]
fn wait_for_file(child: &mut std::process::Child, path: &Path, min_len: u64) {
    for _ in 0..6000 {
        if std::fs::metadata(path).is_ok_and(|m| m.len() >= min_len) {
            return;
        }
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    let _ = child.kill();
    panic!("{} never grew to {min_len} bytes", path.display());
}

#[cfg(unix)]
#[test]
fn a_killed_recorder_loses_at_most_the_last_second() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("long.mcap");
    let partial = dir.path().join("long.mcap.partial");
    let mut child = start_long_recording(&out, std::process::Stdio::null());
    wait_for_file(&mut child, &partial, 2_000_000);
    signal(&child, "-KILL");
    child.wait().unwrap();
    assert!(!out.exists(), "an unfinished recording never takes the final name");
    let fixed = dir.path().join("fixed.mcap");
    let o = run(&["recover", partial.to_str().unwrap(), "--out", fixed.to_str().unwrap(), "--json"]);
    assert_eq!(o.status.code(), Some(3), "{}", stderr(&o));
    let report: Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(report["chunks_corrupt"], 0);
    let bytes = std::fs::read(&fixed).unwrap();
    let got = messages_via_mcap_crate(&bytes);
    let last = got.iter().map(|m| m.1).max().unwrap();
    // Every second of log time up to the kill was closed in its own chunk: the chunks
    // cover consecutive seconds with nothing missing, so only the second being written
    // when the process died is lost.
    let seconds: std::collections::BTreeSet<u64> = got.iter().map(|m| m.1 / 1_000_000_000).collect();
    assert_eq!(seconds.len() as u64, last / 1_000_000_000 + 1, "no second is missing");
    let original = dir.path().join("reference.mcap");
    // A run of a few seconds more than the recovered part (near its end a run skips the
    // updates it will not reach, so the reference must extend past the cut).
    let secs = last / 1_000_000_000 + 3;
    let o = run(&[
        "record",
        "--strategy",
        "periodic",
        "--set",
        &format!("run.duration={secs}"),
        "--out",
        original.to_str().unwrap(),
    ]);
    assert!(o.status.success());
    let reference = messages_via_mcap_crate(&std::fs::read(&original).unwrap());
    // The recovered messages are exactly the start of the same run, cut at a second boundary.
    assert_eq!(&got[..], &reference[..got.len()]);
    let cut = reference[got.len()..].iter().map(|m| m.1).min();
    if let Some(next) = cut {
        assert_eq!(next % 1_000_000_000, 0, "the loss starts at a second boundary (a chunk start)");
        assert!(next > last && next - last <= 1_000_000_000);
    }
}

#[cfg(unix)]
#[test]
fn ctrl_c_finishes_a_valid_file() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("int.mcap");
    let partial = dir.path().join("int.mcap.partial");
    let mut child = start_long_recording(&out, std::process::Stdio::piped());
    wait_for_file(&mut child, &partial, 1_000_000);
    signal(&child, "-INT");
    let o = child.wait_with_output().unwrap();
    assert_eq!(o.status.code(), Some(130));
    assert!(stderr(&o).contains("interrupted at"), "{}", stderr(&o));
    assert!(out.exists() && !partial.exists());
    let info = json(&run(&["info", out.to_str().unwrap(), "--json"]));
    assert_eq!(info["from_summary"], true);
    assert_eq!(info["interrupted"], true);
    assert!(info["end_s"].as_f64().unwrap() > 0.5);
}
