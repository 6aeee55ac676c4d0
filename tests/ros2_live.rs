//! Live capture on a ROS 2 graph through the binaries (feature `ros2-live`): `formlog
//! emulate` + `formlog capture` on `ros2-loopback` for every strategy, and `formlog
//! capture` driving a third-party lab — an eclipse-zenoh router, zenoh-ros2-sdk cameras and
//! robots, rosbags' CDR and type hashes (tests/peers/ros2_lab.py) — on free loopback ports.

use crate::common::{self, formlog, free_port, logged_messages, python::ros2_live_python, stderr};
use serde_json::Value;
use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc::Receiver;
use std::time::Duration;

/// `--set`s that put ros2-loopback's router on `port`.
fn router_on(port: u16) -> String {
    format!("field.ros2.router=[\"tcp/127.0.0.1:{port}\"]")
}

/// Every line `child` prints, as it prints them.
fn lines_of(child: &mut Child) -> Receiver<String> {
    let out = child.stdout.take().unwrap();
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(out).lines().map_while(Result::ok) {
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    rx
}

#[test]
fn emulate_and_capture_on_ros2_loopback_re_execute_for_every_strategy() {
    for strategy in ["periodic", "centralized", "decentralized"] {
        let dir = tempfile::tempdir().unwrap();
        let port = free_port();
        let (cap, truth) = (dir.path().join("cap.mcap"), dir.path().join("truth.mcap"));
        let sets = ["--set".to_string(), router_on(port), "--set".into(), "run.duration=3".into()];
        let emulator = formlog()
            .args(["emulate", "--scenario", "ros2-loopback", "--truth", truth.to_str().unwrap(), "--json"])
            .args(&sets)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        std::thread::sleep(Duration::from_millis(300));
        let o = formlog()
            .args([
                "capture",
                "--scenario",
                "ros2-loopback",
                "--strategy",
                strategy,
                "--out",
                cap.to_str().unwrap(),
            ])
            .args(&sets)
            .output()
            .unwrap();
        assert!(o.status.success(), "{strategy}: {}", stderr(&o));
        let e = emulator.wait_with_output().unwrap();
        assert!(e.status.success(), "{strategy}: {}", String::from_utf8_lossy(&e.stderr));
        let stats: serde_json::Value = serde_json::from_slice(&e.stdout).unwrap();
        // Every command the Centre published (stops included) the emulated robots applied.
        let published: usize =
            (1..=3).map(|n| logged_messages(&cap, &format!("/robot_{n}/cmd_vel")).len()).sum();
        assert_eq!(stats["stats"]["commands"].as_u64().unwrap() as usize, published, "{strategy}");
        let applied: usize =
            (1..=3).map(|n| logged_messages(&truth, &format!("/robot_{n}/cmd_vel")).len()).sum();
        assert_eq!(applied, published, "{strategy}: the truth records each as applied");
        let r = common::run(&["replay", cap.to_str().unwrap()]);
        assert!(r.status.success(), "{strategy}: {}", stderr(&r));
        // As punctual as the UDP capture: tick lateness p99 within 1 ms.
        let info = common::json(&common::run(&["info", cap.to_str().unwrap(), "--json"]));
        let p99 = info["field"]["tick_lateness_ns"]["p99"].as_u64().unwrap();
        assert!(p99 <= 1_000_000, "{strategy}: tick lateness p99 {p99} ns");
    }
}

#[test]
fn a_capture_with_no_router_says_so_in_one_line_exits_2_and_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("cap.mcap");
    let started = common::now();
    let o = formlog()
        .args(["capture", "--scenario", "ros2-loopback", "--set", &router_on(free_port())])
        .args(["--strategy", "centralized", "--out", out.to_str().unwrap(), "--wait", "1"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let err = stderr(&o);
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(err.contains("no zenoh router within --wait 1 s") && err.contains("tcp/127.0.0.1:"), "{err}");
    // It kept trying for the whole wait (a router coming up late is joined), not longer.
    let took = started.elapsed();
    assert!(took >= Duration::from_secs(1) && took < Duration::from_secs(10), "{took:?}");
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0, "nothing left behind");
}

/// The lab of tests/peers/ros2_lab.py on `port`, up (it said "ready"), with its output.
fn third_party_lab(port: u16, seconds: u32) -> (Child, Receiver<String>) {
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/../tests/peers/ros2_lab.py");
    let mut child = Command::new(ros2_live_python())
        .args([script, &port.to_string(), &seconds.to_string()])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let lines = lines_of(&mut child);
    let first = lines.recv_timeout(Duration::from_secs(60));
    assert_eq!(first.as_deref(), Ok("ready"), "the lab did not come up");
    (child, lines)
}

#[test]
fn formlog_drives_a_third_party_ros2_lab_and_the_lab_sees_a_proper_ros2_node() {
    let dir = tempfile::tempdir().unwrap();
    let port = free_port();
    let (lab, lines) = third_party_lab(port, 30);
    let cap = dir.path().join("cap.mcap");
    let o = formlog()
        .args([
            "capture",
            "--scenario",
            "ros2-loopback",
            "--set",
            &router_on(port),
            "--set",
            "run.duration=3",
        ])
        .args(["--strategy", "centralized", "--out", cap.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let out = lab.wait_with_output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let report: Value = serde_json::from_str(&lines.recv_timeout(Duration::from_secs(5)).unwrap()).unwrap();
    assert_eq!(report["centre_left"], true, "the lab saw formlog's node leave the graph");
    let twist_hash = report["hashes"]["geometry_msgs/msg/Twist"].as_str().unwrap();
    let pose_hash = report["hashes"]["geometry_msgs/msg/PoseStamped"].as_str().unwrap();
    let info = common::json(&common::run(&["info", cap.to_str().unwrap(), "--json"]));
    let origin = info["run"]["origin_unix_ns"].as_u64().unwrap();
    for robot in 1..=3usize {
        // Every pose recorded is one the lab's camera published, at its stamp.
        let sent = report["sent"][robot - 1].as_array().unwrap();
        // ros2-loopback records every robot's pose under camera 1.
        let measured: Vec<Value> = logged_messages(&cap, "/camera_1/measurement")
            .into_iter()
            .map(|(_, m)| m)
            .filter(|m| m["robot_id"] == robot)
            .collect();
        assert!(measured.len() >= 3, "robot {robot}: {} measurements", measured.len());
        for m in &measured {
            let stamp = origin + m["acquired_at_ns"].as_u64().unwrap();
            let p = sent
                .iter()
                .find(|p| p["stamp"] == stamp)
                .unwrap_or_else(|| panic!("robot {robot}: {m} was never sent"));
            assert_eq!((&p["x"], &p["y"]), (&m["pose"]["x"], &m["pose"]["y"]), "robot {robot}");
        }
        // Every command (stops included) reached the lab and decoded with rosbags' CDR, on
        // rosbags' type hash, with rmw_zenoh's 33-byte attachment.
        let commands = logged_messages(&cap, &format!("/robot_{robot}/cmd_vel"));
        assert_eq!(report["received"][robot - 1].as_array().unwrap().len(), commands.len(), "robot {robot}");
        let raw = report["raw_twists"][robot - 1].as_array().unwrap();
        assert_eq!(raw.len(), commands.len(), "robot {robot}");
        for t in raw {
            assert!(t["key"].as_str().unwrap().ends_with(&format!("/{twist_hash}")), "{t}");
            assert_eq!(t["attachment_len"], 33, "{t}");
        }
        let stops = commands.iter().filter(|(_, c)| c["stop"] == true).count();
        assert_eq!(stops, 10, "robot {robot}: the stop, repeated");
        // The lab's graph lists formlog's node publishing and subscribing with those hashes.
        let cmd = &report["graph"][format!("/robot{robot}/cmd_vel")];
        let pose = &report["graph"][format!("/robot{robot}/pose")];
        let formlog_end = |ends: &Value, ty: &str, hash: &str| {
            ends.as_array().unwrap().iter().any(|e| e[0] == "formlog_centre" && e[1] == ty && e[2] == hash)
        };
        assert!(formlog_end(&cmd["publishers"], "geometry_msgs/msg/Twist", twist_hash), "{cmd}");
        assert!(formlog_end(&pose["subscribers"], "geometry_msgs/msg/PoseStamped", pose_hash), "{pose}");
    }
    // Every token of formlog's node parses under the port of rmw_zenoh's parser.
    let tokens = report["tokens"].as_object().unwrap();
    assert!(tokens.len() >= 8, "node, 3 publishers, 3 subscriptions, the request publisher: {tokens:?}");
    for (token, parsed) in tokens {
        assert!(parsed.is_object(), "{token} does not parse as rmw_zenoh's");
    }
    let nodes: Vec<_> = tokens.values().filter(|p| p["kind"] == "node").collect();
    assert_eq!(nodes.len(), 1, "{nodes:?}");
    assert_eq!(
        (&nodes[0]["namespace"], &nodes[0]["node"]),
        (&Value::from("/"), &Value::from("formlog_centre"))
    );
    let r = common::run(&["replay", cap.to_str().unwrap()]);
    assert!(r.status.success(), "{}", stderr(&r));
}
