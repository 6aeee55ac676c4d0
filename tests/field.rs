//! Live capture end to end on loopback: `formlog emulate` and `formlog capture` as two
//! processes, as a field engineer runs them (short runs, loose timing, free ports so tests
//! run side by side). Each capture re-executes exactly; every way out stops the robots.

use crate::common;
use common::*;
use serde_json::Value;
use std::path::Path;
use std::process::{Child, Command, Stdio};

fn spawn(a: &[&str]) -> Child {
    formlog().args(a).stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().unwrap()
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// Last `/robot_n/cmd_vel` message of each robot.
fn last_commands(f: &Path) -> Vec<Value> {
    (1..=3)
        .map(|n| {
            let o = run(&["cat", s(f), "--topic", &format!("/robot_{n}/cmd_vel")]);
            let last = stdout(&o).lines().last().map(|l| serde_json::from_str::<Value>(l).unwrap());
            last.unwrap_or_else(|| panic!("robot {n} got no command"))["message"].clone()
        })
        .collect()
}

#[test]
fn a_two_process_experiment_for_each_strategy_re_executes_exactly_and_ends_with_stops() {
    let dir = tempfile::tempdir().unwrap();
    for strategy in ["periodic", "centralized", "decentralized"] {
        let sets = free_ports();
        let mut sets = sets;
        sets.push("run.duration=2".into());
        let truth = dir.path().join(format!("{strategy}-truth.mcap"));
        let emulator = spawn(&field_args("emulate", &sets, &["--truth", s(&truth)]));
        let out = dir.path().join(format!("{strategy}.mcap"));
        let o = run(&field_args("capture", &sets, &["--strategy", strategy, "--out", s(&out)]));
        assert_eq!(o.status.code(), Some(0), "{strategy}: {}", stderr(&o));
        let e = emulator.wait_with_output().unwrap();
        assert_eq!(e.status.code(), Some(0), "{strategy} emulator: {}", String::from_utf8_lossy(&e.stderr));
        // Re-execution of a field recording: exact.
        let r = run(&["replay", s(&out), "--json"]);
        assert_eq!(r.status.code(), Some(0), "{strategy}: {}", stdout(&r));
        assert!(json(&r)["inputs"]["measurement"].as_u64().unwrap() > 0, "{strategy}: measurements arrived");
        // The recording says what it is, and the robots' last command is the stop.
        let info = json(&run(&["info", s(&out), "--json"]));
        assert_eq!(info["run"]["world"], "field", "{strategy}");
        let origin = info["run"]["origin_unix_ns"].as_u64().unwrap();
        assert!(origin > 1_600_000_000_000_000_000);
        // The text form gives the origin as a UTC date and time too, as GNU date reads it.
        let utc = std::process::Command::new("date")
            .args(["-u", "-d", &format!("@{}", origin / 1_000_000_000), "+%F %T"])
            .output()
            .unwrap();
        let utc =
            format!("{}.{:09} UTC", String::from_utf8(utc.stdout).unwrap().trim(), origin % 1_000_000_000);
        let text = stdout(&run(&["info", s(&out)]));
        assert!(
            text.contains(&format!("origin:    {origin} ns Unix time, {utc} (t = 0 of the run)")),
            "{text}"
        );
        assert_eq!(info["field"]["rejected"]["total"], 0, "{strategy}");
        assert_eq!(info["field"]["unstopped_robots"], serde_json::json!([]), "{strategy}");
        // The loop ran under SCHED_FIFO 10, or the capture said why not.
        let refused = stderr(&o).contains("SCHED_FIFO 10 refused");
        assert_eq!(info["field"]["scheduling"], if refused { "normal" } else { "fifo 10" }, "{strategy}");
        let unlocked = stderr(&o).contains("memory not locked");
        assert_eq!(info["field"]["memory_locked"], !unlocked, "{strategy}");
        for c in last_commands(&out) {
            assert_eq!(
                (c["stop"].as_bool(), c["v"].as_f64(), c["omega"].as_f64()),
                (Some(true), Some(0.0), Some(0.0))
            );
        }
        // Against the emulator's truth the formation tracks as the simulation of the same
        // scenario does (the issue's bound: within 25 %).
        let t = json(&run(&["info", s(&out), "--truth", s(&truth), "--json"]));
        let field_d = t["against_truth"]["formation"]["d_rms_m"].as_f64().unwrap();
        let sim = json(&run(&["compare", "--strategies", strategy, "--set", "run.duration=2", "--json"]));
        let sim_d = sim["strategies"][strategy]["formation"]["d_rms_m"].as_f64().unwrap();
        assert!(
            (field_d / sim_d - 1.0).abs() <= 0.25,
            "{strategy}: d_RMS {field_d} against the truth, {sim_d} simulated"
        );
        // The emulator applied them: every robot's last applied command is (0, 0).
        for c in last_commands(&truth) {
            assert_eq!((c["v"].as_f64(), c["omega"].as_f64()), (Some(0.0), Some(0.0)), "{strategy}: {c}");
        }
    }
}

fn wait_for_start(child: &mut Child, path: &Path) {
    for _ in 0..30_000 {
        if std::fs::metadata(path).is_ok_and(|m| m.len() > 0) {
            return;
        }
        if let Some(status) = child.try_wait().unwrap() {
            panic!("capture ended ({status}) before recording");
        }
        std::thread::sleep(std::time::Duration::from_millis(1));
    }
    panic!("{} never appeared", path.display());
}

fn signal(child: &Child, sig: &str) {
    let ok = Command::new("sh").arg("-c").arg(format!("kill {sig} {}", child.id())).status().unwrap();
    assert!(ok.success());
}

#[test]
fn a_dead_emulator_is_said_at_once_and_ends_the_capture_with_exit_4() {
    let dir = tempfile::tempdir().unwrap();
    let mut sets = free_ports();
    sets.push("run.duration=60".into());
    let mut emulator = spawn(&field_args("emulate", &sets, &[]));
    let out = dir.path().join("dead.mcap");
    let mut capture = spawn(&field_args("capture", &sets, &["--strategy", "centralized", "--out", s(&out)]));
    wait_for_start(&mut capture, &dir.path().join("dead.mcap.partial"));
    std::thread::sleep(std::time::Duration::from_millis(1000));
    emulator.kill().unwrap();
    let _ = emulator.wait();
    let killed = common::now();
    let o = capture.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(4), "{err}");
    // Every device is said silent after 1 s of silence, the capture stops after 3 s.
    let waited = killed.elapsed().as_secs_f64();
    assert!((3.0..8.0).contains(&waited), "ended {waited:.1} s after the kill: {err}");
    for d in ["camera_1", "camera_4", "robot_1", "robot_3"] {
        assert!(err.contains(&format!("warning: {d} silent: nothing heard for 1.")), "{d}: {err}");
    }
    // The emulator played every device, so cameras and robots fell silent together: which
    // side is found unheard for 3 s first depends on whose last ping answer came later.
    assert!(
        ["camera", "robot"]
            .iter()
            .any(|w| err.contains(&format!("capture stopped: every {w} silent for over 3 s"))),
        "{err}"
    );
    let info = json(&run(&["info", s(&out), "--json"]));
    assert_eq!(info["complete"].as_bool(), Some(true), "{info}");
    assert_eq!(run(&["replay", s(&out)]).status.code(), Some(0));
    // The silences are in the file: a count at the moment each device fell silent.
    let counts = logged_messages(&out, "/network/counts");
    let silent_at_end = &counts.last().unwrap().1["devices"];
    assert!(silent_at_end.as_array().unwrap().iter().all(|d| d["silent"] == true), "{silent_at_end}");
}

#[test]
fn ctrl_c_stops_every_robot_and_leaves_a_valid_file() {
    let dir = tempfile::tempdir().unwrap();
    let mut sets = free_ports();
    sets.push("run.duration=60".into());
    let truth = dir.path().join("truth.mcap");
    let emulator = spawn(&field_args("emulate", &sets, &["--truth", s(&truth)]));
    let out = dir.path().join("int.mcap");
    let mut capture = spawn(&field_args("capture", &sets, &["--strategy", "periodic", "--out", s(&out)]));
    wait_for_start(&mut capture, &dir.path().join("int.mcap.partial"));
    std::thread::sleep(std::time::Duration::from_millis(1500));
    signal(&capture, "-INT");
    let o = capture.wait_with_output().unwrap();
    assert_eq!(o.status.code(), Some(130), "{}", String::from_utf8_lossy(&o.stderr));
    let e = emulator.wait_with_output().unwrap();
    assert_eq!(e.status.code(), Some(0), "{}", String::from_utf8_lossy(&e.stderr));
    let info = json(&run(&["info", s(&out), "--json"]));
    assert_eq!((info["complete"].as_bool(), info["interrupted"].as_bool()), (Some(true), Some(true)));
    assert_eq!(run(&["replay", s(&out)]).status.code(), Some(0));
    for c in last_commands(&truth) {
        assert_eq!((c["v"].as_f64(), c["omega"].as_f64()), (Some(0.0), Some(0.0)), "{c}");
    }
}

#[test]
fn a_killed_capture_is_recovered_and_its_recovered_span_re_executes() {
    let dir = tempfile::tempdir().unwrap();
    let mut sets = free_ports();
    sets.push("run.duration=60".into());
    let emulator = spawn(&field_args("emulate", &sets, &[]));
    let out = dir.path().join("killed.mcap");
    let partial = dir.path().join("killed.mcap.partial");
    let mut capture = spawn(&field_args("capture", &sets, &["--strategy", "periodic", "--out", s(&out)]));
    wait_for_start(&mut capture, &partial);
    // Long enough for a few closed chunks (the recorder syncs each one).
    std::thread::sleep(std::time::Duration::from_millis(3000));
    signal(&capture, "-KILL");
    capture.wait().unwrap();
    // The emulator's robots stop by their watchdog; it ends at its own deadline — kill it.
    signal(&emulator, "-TERM");
    let _ = emulator.wait_with_output();
    let fixed = dir.path().join("fixed.mcap");
    let r = run(&["recover", s(&partial), "--out", s(&fixed)]);
    assert!(matches!(r.status.code(), Some(0 | 3)), "{}", stderr(&r));
    let replay = run(&["replay", s(&fixed), "--json"]);
    assert_eq!(replay.status.code(), Some(0), "{}", stdout(&replay));
    assert!(json(&replay)["inputs"]["tick"].as_u64().unwrap() > 10);
}

#[test]
fn a_capture_whose_wait_fails_says_goodbye_to_the_devices_already_welcomed() {
    let dir = tempfile::tempdir().unwrap();
    let sets = free_ports();
    // Every device but robot_3 plays; the capture waits 1 s for it in vain.
    let emulator = spawn(&field_args("emulate", &sets, &["--without", "robot_3"]));
    let out = dir.path().join("none.mcap");
    let o = run(&field_args("capture", &sets, &["--strategy", "periodic", "--out", s(&out), "--wait", "1"]));
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("no hello from robot_3"), "{}", stderr(&o));
    let ended = common::now();
    let e = emulator.wait_with_output().unwrap();
    // Told goodbye, the emulator ends within its 1 s grace, not at run.duration + 15 s.
    assert!(ended.elapsed() < std::time::Duration::from_secs(5), "{:?}", ended.elapsed());
    assert_eq!(e.status.code(), Some(0), "{}", String::from_utf8_lossy(&e.stderr));
}

#[test]
fn a_capture_without_its_devices_names_the_missing_ones_and_leaves_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let sets = free_ports();
    let out = dir.path().join("none.mcap");
    let o =
        run(&field_args("capture", &sets, &["--strategy", "centralized", "--out", s(&out), "--wait", "0.5"]));
    assert_eq!(o.status.code(), Some(2));
    let err = stderr(&o);
    assert!(
        err.contains("no hello from camera_1, camera_2, camera_3, camera_4, robot_1, robot_2, robot_3"),
        "{err}"
    );
    assert!(std::fs::read_dir(dir.path()).unwrap().next().is_none(), "nothing left behind");
    // A scenario without a [field] is refused before anything binds (the default,
    // field-loopback, has one: tests/emulate.rs).
    let o = run(&["capture", "--scenario", "paper-lab", "--strategy", "centralized", "--out", s(&out)]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("paper-lab: the scenario has no [field] section"), "{}", stderr(&o));
}

#[test]
fn faults_from_the_network_are_rejected_counted_and_recorded_while_the_run_goes_on() {
    let dir = tempfile::tempdir().unwrap();
    let mut sets = free_ports();
    sets.extend([
        "run.duration=3".into(),
        "field.faults.duplicate=0.2".into(),
        "field.faults.corrupt=0.05".into(),
    ]);
    let emulator = spawn(&field_args("emulate", &sets, &[]));
    let out = dir.path().join("faults.mcap");
    let o = run(&field_args("capture", &sets, &["--strategy", "centralized", "--out", s(&out)]));
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let _ = emulator.wait_with_output();
    let info = json(&run(&["info", s(&out), "--json"]));
    let by_reason = &info["field"]["rejected"]["by_reason"];
    assert!(by_reason["replayed"].as_u64().unwrap_or(0) > 0, "duplicates are replays: {by_reason}");
    let total = info["field"]["rejected"]["total"].as_u64().unwrap();
    // Every one counted; the first of each reason in each second kept, with its bytes.
    let kept = logged_messages(&out, "/network/rejected");
    let mut seen = std::collections::BTreeSet::new();
    for (at, r) in &kept {
        let reason = r["reason"].as_str().unwrap().to_string();
        assert!(seen.insert((reason, at / 1_000_000_000)), "two of one reason in one second: {r}");
        assert!(!r["first_bytes"].as_str().unwrap().is_empty());
    }
    let reasons: std::collections::BTreeSet<String> = seen.iter().map(|(r, _)| r.clone()).collect();
    let counted: std::collections::BTreeSet<String> =
        by_reason.as_object().unwrap().keys().cloned().collect();
    assert_eq!(reasons, counted, "each reason counted is also kept");
    assert!((kept.len() as u64) < total, "{} kept of {total}", kept.len());
    assert_eq!(run(&["replay", s(&out)]).status.code(), Some(0));
}

#[test]
fn with_a_key_signed_devices_are_captured_and_unsigned_ones_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let key = dir.path().join("lab.key");
    std::fs::write(&key, "a shared lab secret\n").unwrap();
    let key_set = format!("field.key_file=\"{}\"", key.display());
    let mut sets = free_ports();
    sets.extend(["run.duration=2".into(), key_set.clone()]);
    // Both sides hold the key: a normal capture that re-executes.
    let emulator = spawn(&field_args("emulate", &sets, &[]));
    let out = dir.path().join("signed.mcap");
    let o = run(&field_args("capture", &sets, &["--strategy", "centralized", "--out", s(&out)]));
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert_eq!(emulator.wait_with_output().unwrap().status.code(), Some(0));
    // The devices' hellos before their welcome are unbound: answered, and refused as no
    // sign of life (docs/PROTOCOL.md); nothing else is refused.
    let rejected = json(&run(&["info", s(&out), "--json"]))["field"]["rejected"].clone();
    let unbound = rejected["by_reason"]["unbound"].as_u64().unwrap_or(0);
    assert_eq!(rejected["total"].as_u64(), Some(unbound), "{rejected}");
    assert_eq!(run(&["replay", s(&out)]).status.code(), Some(0));
    // Devices without the key: every hello is unsigned, so none is heard.
    let mut unsigned = free_ports();
    unsigned.push("run.duration=2".into());
    let mut keyed = unsigned.clone();
    keyed.push(key_set);
    let mut emulator = spawn(&field_args("emulate", &unsigned, &[]));
    let out = dir.path().join("refused.mcap");
    let o =
        run(&field_args("capture", &keyed, &["--strategy", "centralized", "--out", s(&out), "--wait", "1"]));
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("no hello from camera_1"), "{}", stderr(&o));
    assert!(!out.exists());
    let _ = emulator.kill();
    let _ = emulator.wait();
}

#[test]
fn devices_whose_clocks_are_off_are_captured_with_estimated_clocks_and_warned_about_otherwise() {
    let dir = tempfile::tempdir().unwrap();
    // Every emulated device's clock runs 3 s ahead of Unix time and gains 50 ppm.
    let mut sets = free_ports();
    sets.extend([
        "run.duration=2".into(),
        "field.faults.clock_offset=3.0".into(),
        "field.faults.clock_drift_ppm=50".into(),
    ]);
    let mut estimated = sets.clone();
    estimated.push("field.clock=\"estimated\"".into());
    let truth = dir.path().join("truth.mcap");
    let emulator = spawn(&field_args("emulate", &estimated, &["--truth", s(&truth)]));
    let out = dir.path().join("estimated.mcap");
    let o = run(&field_args("capture", &estimated, &["--strategy", "centralized", "--out", s(&out)]));
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(!stderr(&o).contains("warning"), "{}", stderr(&o));
    let _ = emulator.wait_with_output();
    let info = json(&run(&["info", s(&out), "--truth", s(&truth), "--json"]));
    for c in info["field"]["clocks"].as_array().unwrap() {
        let off = c["offset_from_unix_ns"].as_i64().unwrap();
        assert!((off - 3_000_000_000).abs() < 30_000_000, "{c}: the 3 s offset, measured");
    }
    assert_eq!(run(&["replay", s(&out)]).status.code(), Some(0));
    // Converted both ways, the measurements still land where they belong: the run tracks
    // as the simulation does.
    let field_d = info["against_truth"]["formation"]["d_rms_m"].as_f64().unwrap();
    let sim = json(&run(&["compare", "--strategies", "centralized", "--set", "run.duration=2", "--json"]));
    let sim_d = sim["strategies"]["centralized"]["formation"]["d_rms_m"].as_f64().unwrap();
    assert!((field_d / sim_d - 1.0).abs() <= 0.25, "d_RMS {field_d} against the truth, {sim_d} simulated");
    // The same devices under "synchronized": the capture says their clocks are off.
    let mut sets = free_ports();
    sets.extend(["run.duration=1".into(), "field.faults.clock_offset=3.0".into()]);
    let emulator = spawn(&field_args("emulate", &sets, &[]));
    let out = dir.path().join("synchronized.mcap");
    let o = run(&field_args("capture", &sets, &["--strategy", "centralized", "--out", s(&out)]));
    let _ = emulator.wait_with_output();
    let warned: Vec<f64> = stderr(&o)
        .lines()
        .filter_map(|l| l.split("clock is ").nth(1)?.split(" ms").next()?.parse().ok())
        .collect();
    assert_eq!(warned.len(), 7, "every device warned about: {}", stderr(&o));
    assert!(warned.iter().all(|ms| (ms - 3000.0).abs() < 30.0), "{warned:?}");
    assert!(stderr(&o).contains("use field.clock = \"estimated\""), "{}", stderr(&o));
}

/// The camera docs/PROTOCOL.md shows, on free ports: its Python source as the document has it.
fn python_camera(centre_port: u16, own_port: u16) -> String {
    let doc =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/PROTOCOL.md")).unwrap();
    let source = doc.split("```python\n").nth(1).and_then(|s| s.split("```").next()).expect("a python block");
    let addresses = "(\"127.0.0.1\", 17800), (\"127.0.0.1\", 17811)";
    assert!(source.contains(addresses), "the camera's address line changed: update this test");
    source.replace(addresses, &format!("(\"127.0.0.1\", {centre_port}), (\"127.0.0.1\", {own_port})"))
}

/// A child process killed (and reaped) when the test ends, however it ends.
struct KillOnDrop(Child);

impl Drop for KillOnDrop {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn port_of(set: &str) -> u16 {
    set.rsplit(':').next().unwrap().trim_end_matches('"').parse().unwrap()
}

#[test]
fn the_python_camera_of_the_protocol_document_is_captured_beside_emulated_devices() {
    let dir = tempfile::tempdir().unwrap();
    let mut sets = free_ports();
    let (centre, camera_1) = (port_of(&sets[0]), port_of(&sets[1]));
    sets.push("run.duration=2".into());
    let script = dir.path().join("camera.py");
    std::fs::write(&script, python_camera(centre, camera_1)).unwrap();
    let python = Command::new("python3")
        .arg(&script)
        .stderr(Stdio::piped())
        .spawn()
        .expect("python3 runs (the tests need it: this camera, and rosbags' environment)");
    // A failed assert must not leave the camera running (it gives up only after an hour).
    let mut python = KillOnDrop(python);
    let emulator = spawn(&field_args("emulate", &sets, &["--without", "camera_1", "--json"]));
    let out = dir.path().join("python.mcap");
    let o = run(&field_args("capture", &sets, &["--strategy", "periodic", "--out", s(&out)]));
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let e = emulator.wait_with_output().unwrap();
    assert_eq!(json(&e)["stats"]["devices"], 6, "the emulator left camera_1 to Python");
    // The Python camera heard the goodbye and ended by itself.
    let mut ended = None;
    for _ in 0..5_000 {
        ended = python.0.try_wait().unwrap();
        if ended.is_some() {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(1));
    }
    let Some(status) = ended else { panic!("the Python camera did not end on the goodbye") };
    assert!(status.success(), "python: {status}");
    let info = json(&run(&["info", s(&out), "--json"]));
    assert_eq!(info["field"]["rejected"]["total"], 0, "every datagram of the Python camera was valid");
    let clock =
        info["field"]["clocks"].as_array().unwrap().iter().find(|c| c["device"] == "camera_1").cloned();
    assert!(clock.unwrap()["round_trip_ns"].as_u64().is_some(), "it answered the pings");
    // Its measurements (robot 3 standing at its start) reached the Centre and were recorded.
    let measured = stdout(&run(&["cat", s(&out), "--topic", "/camera_1/measurement"]));
    let poses: Vec<Value> =
        measured.lines().map(|l| serde_json::from_str::<Value>(l).unwrap()["message"].clone()).collect();
    assert!(!poses.is_empty(), "camera_1 measured");
    for p in &poses {
        assert_eq!(
            (p["robot_id"].as_u64(), p["pose"]["x"].as_f64(), p["pose"]["y"].as_f64()),
            (Some(3), Some(-1.71), Some(-0.78)),
            "{p}"
        );
    }
    assert_eq!(run(&["replay", s(&out)]).status.code(), Some(0));
}

#[test]
fn reordered_replayed_and_stranger_datagrams_are_each_refused_for_what_they_are() {
    let dir = tempfile::tempdir().unwrap();
    let mut sets = free_ports();
    let listed: Vec<String> = sets.iter().map(|s| format!("127.0.0.1:{}", port_of(s))).collect();
    sets.extend([
        "run.duration=3".into(),
        "field.faults.reorder=0.1".into(),
        "field.faults.reorder_hold=0.03".into(),
        "field.faults.replay=0.1".into(),
        "field.faults.stranger_period=0.25".into(),
    ]);
    let emulator = spawn(&field_args("emulate", &sets, &["--json"]));
    let out = dir.path().join("faults.mcap");
    let o = run(&field_args("capture", &sets, &["--strategy", "periodic", "--out", s(&out)]));
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let injected = json(&emulator.wait_with_output().unwrap())["stats"]["faults"].clone();
    let n = |k: &str| injected[k].as_u64().unwrap();
    assert!(n("reordered") > 0 && n("replayed") > 0 && n("stranger") > 0, "{injected}");
    let info = json(&run(&["info", s(&out), "--json"]));
    let by_reason = &info["field"]["rejected"]["by_reason"];
    let refused = |k: &str| by_reason[k].as_u64().unwrap_or(0);
    // An old datagram sent again is always behind its sender's newest seq; a held-back one
    // only when a later one overtook it. Those sent while no Centre listened are lost.
    let replays = refused("replayed");
    assert!(
        replays >= n("replayed") / 2 && replays <= n("replayed") + n("reordered"),
        "{by_reason} {injected}"
    );
    let strangers = refused("unknown_sender");
    assert!(strangers >= 1 && strangers <= n("stranger"), "{by_reason} {injected}");
    let total: u64 = by_reason.as_object().unwrap().values().map(|v| v.as_u64().unwrap()).sum();
    assert_eq!(total, replays + strangers, "nothing else was refused: {by_reason}");
    for (_, r) in logged_messages(&out, "/network/rejected") {
        let sender = r["sender"].as_str().unwrap().to_string();
        match r["reason"].as_str().unwrap() {
            "unknown_sender" => assert!(!listed.contains(&sender), "{r}"),
            "replayed" => assert!(listed.contains(&sender), "{r}"),
            other => panic!("refused as {other}: {r}"),
        }
    }
    // The Centre was fed only what it accepted, and the run went on to its end: a periodic
    // decision every 10 ms of the 3 s. (Not 300 ticks: a loop woken late by a loaded machine
    // takes the decision due with the measurement that woke it.)
    let r = json(&run(&["replay", s(&out), "--json"]));
    assert_eq!(r["compared"]["/centre/trigger"].as_u64(), Some(300), "a decision every 10 ms of 3 s: {r}");
}

#[test]
fn a_silent_robot_is_reported_and_a_stalled_camera_resumes_while_the_others_go_on() {
    let dir = tempfile::tempdir().unwrap();
    let mut sets = free_ports();
    sets.extend([
        "run.duration=4".into(),
        "field.faults.silent_robot=2".into(),
        "field.faults.silent_at=1.0".into(),
        "field.faults.stall_camera=3".into(),
        "field.faults.stall_from=1.5".into(),
        "field.faults.stall_until=2.5".into(),
    ]);
    let truth = dir.path().join("truth.mcap");
    let emulator = spawn(&field_args("emulate", &sets, &["--truth", s(&truth)]));
    let out = dir.path().join("silent.mcap");
    let o = run(&field_args("capture", &sets, &["--strategy", "periodic", "--out", s(&out)]));
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let _ = emulator.wait_with_output();
    assert!(stderr(&o).contains("warning: robot 2 went silent"), "{}", stderr(&o));
    let field = json(&run(&["info", s(&out), "--json"]))["field"].clone();
    assert_eq!(field["silent_robots"], serde_json::json!([2]));
    assert_eq!(field["unstopped_robots"], serde_json::json!([2]), "a silent robot acks no stop");
    // The others were commanded every 10 ms to the end and acked their stops.
    for n in [1, 3] {
        let commands = logged_messages(&out, &format!("/robot_{n}/cmd_vel"));
        assert!(commands.len() > 400, "robot {n}: {} commands", commands.len());
    }
    // The silent robot's watchdog stopped it 0.5 s after the last datagram it heard
    // (emulator time): by 1.5 s, as it went deaf at 1 s. That datagram came after the last
    // command applied, less the command's lead (under 0.1 s); on a loaded machine the
    // Centre's last ticks before 1 s can be late, so it is not always at 1 s.
    let mut commands = logged_messages(&truth, "/robot_2/cmd_vel");
    let (at, last) = commands.pop().unwrap();
    let (last_applied, _) = commands.pop().unwrap();
    assert_eq!((last["v"].as_f64(), last["omega"].as_f64()), (Some(0.0), Some(0.0)));
    assert!(
        at < 1_600_000_000 && at >= last_applied + 400_000_000,
        "watchdog stop at {at} ns, the last command applied at {last_applied} ns"
    );
    // Camera 3 (it sees two robots) went quiet for its 1 s stall, then measured again. The
    // gap is the stall, plus the acquisitions whose measurement would have been ready in
    // it and the requests already on their way when it ended (each well under 0.2 s).
    let acquired: Vec<u64> = logged_messages(&out, "/camera_3/measurement")
        .iter()
        .map(|(_, m)| m["acquired_at_ns"].as_u64().unwrap())
        .collect();
    let gap = acquired.windows(2).map(|w| w[1].saturating_sub(w[0])).max().unwrap();
    assert!((950_000_000..1_400_000_000).contains(&gap), "longest gap {gap} ns");
    assert!(acquired.last().unwrap() - acquired[0] > gap + 500_000_000, "it resumed");
    assert_eq!(run(&["replay", s(&out)]).status.code(), Some(0));
}

#[test]
fn rt_priority_0_leaves_the_loop_to_the_ordinary_scheduler_and_past_99_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let mut sets = free_ports();
    sets.push("run.duration=1".into());
    let emulator = spawn(&field_args("emulate", &sets, &[]));
    let out = dir.path().join("normal.mcap");
    let o = run(&field_args(
        "capture",
        &sets,
        &["--strategy", "periodic", "--out", s(&out), "--rt-priority", "0"],
    ));
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let _ = emulator.wait_with_output();
    assert!(!stderr(&o).contains("SCHED_FIFO"), "nothing asked, nothing to say: {}", stderr(&o));
    let field = json(&run(&["info", s(&out), "--json"]))["field"].clone();
    assert_eq!(
        (field["scheduling"].as_str(), field["memory_locked"].as_bool()),
        (Some("normal"), Some(false))
    );
    let out = dir.path().join("never.mcap");
    let o = run(&field_args(
        "capture",
        &sets,
        &["--strategy", "periodic", "--out", s(&out), "--rt-priority", "100"],
    ));
    assert_eq!(o.status.code(), Some(2));
    assert_eq!(stderr(&o).trim(), "formlog: --rt-priority 100: must be 0 (ordinary scheduling) to 99");
    assert!(!out.exists() && !dir.path().join("never.mcap.partial").exists());
}

#[test]
fn lost_delayed_and_jittered_datagrams_slow_the_measurements_by_what_was_added() {
    let dir = tempfile::tempdir().unwrap();
    let mut sets = free_ports();
    sets.extend([
        "run.duration=3".into(),
        "world.loss=0.05".into(),
        "field.faults.delay=0.05".into(),
        "field.faults.jitter=0.01".into(),
    ]);
    let emulator = spawn(&field_args("emulate", &sets, &["--json"]));
    let out = dir.path().join("slow.mcap");
    let o = run(&field_args("capture", &sets, &["--strategy", "centralized", "--out", s(&out)]));
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let stats = json(&emulator.wait_with_output().unwrap())["stats"].clone();
    let (sent, lost) = (stats["sent"].as_u64().unwrap(), stats["lost"].as_u64().unwrap());
    assert!(lost > 0 && (lost as f64) < 0.1 * sent as f64, "5 % of {sent} lost: {lost}");
    // From acquisition to arrival: the sensor delay (40–70 ms) and the channel's (2–20 ms)
    // of paper-lab, plus the 50–60 ms added: 92–150 ms. Never less; more only by the two
    // processes' wake-ups, which a loaded machine (other tests) makes late now and then, so
    // nine in ten within 20 ms of it.
    let mut latencies: Vec<u64> = (1..=4)
        .flat_map(|c| logged_messages(&out, &format!("/camera_{c}/measurement")))
        .map(|(at, m)| at - m["acquired_at_ns"].as_u64().unwrap())
        .collect();
    assert!(latencies.len() > 20, "{} measurements", latencies.len());
    latencies.sort_unstable();
    let (fastest, ninth_decile) = (latencies[0], latencies[latencies.len() * 9 / 10]);
    assert!(fastest >= 92_000_000, "fastest {fastest} ns");
    assert!(ninth_decile <= 150_000_000 + 20_000_000, "nine in ten within {ninth_decile} ns: {latencies:?}");
    assert_eq!(run(&["replay", s(&out)]).status.code(), Some(0));
}

/// Every decision's t_k in a recording, in order.
fn decision_instants(f: &Path) -> Vec<u64> {
    logged_messages(f, "/centre/trigger").iter().map(|(_, m)| m["t_ns"].as_u64().unwrap()).collect()
}

#[test]
fn a_capture_s_run_starts_at_t_0_of_its_recording_however_long_the_devices_took_to_come() {
    let dir = tempfile::tempdir().unwrap();
    let mut sets = free_ports();
    sets.push("run.duration=3".into());
    let out = dir.path().join("late.mcap");
    let capture = spawn(&field_args("capture", &sets, &["--strategy", "centralized", "--out", s(&out)]));
    // The devices come 1.5 s after the Centre opened its socket: the hellos take that long.
    std::thread::sleep(std::time::Duration::from_millis(1500));
    let emulator = spawn(&field_args("emulate", &sets, &[]));
    let o = capture.wait_with_output().unwrap();
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    emulator.wait_with_output().unwrap();
    // The same scenario simulated: its run starts at 0, its decisions fall in [t_0, t_0 + 3 s).
    let sim = dir.path().join("sim.mcap");
    let r = run(&field_args("record", &sets, &["--strategy", "centralized", "--out", s(&sim)]));
    assert_eq!(r.status.code(), Some(0), "{}", stderr(&r));
    let simulated = decision_instants(&sim);
    let t0 = simulated[0];
    let captured = decision_instants(&out);
    let start = logged_messages(&out, "/centre/input")[0].1.clone();
    assert_eq!((start["kind"].as_str(), start["at_ns"].as_u64()), (Some("start"), Some(0)), "{start}");
    // Its first decision where the simulation's is, and none after the simulated run's end
    // (the Centre decides on its own clock: the same instants up to the link's timing).
    assert_eq!(captured[0], t0, "first update t_0 of the run");
    let end = t0 + 3_000_000_000;
    assert!(captured.iter().all(|t| *t < end), "every decision before {end} ns: {captured:?}");
    // The handshake, before the run, is recorded at its start: no log time before the
    // first input, and the origin moved with it (nothing recorded is older than the run).
    let probes = logged_messages(&out, "/network/clock");
    assert!(probes.len() >= 7 * 5, "the five handshake rounds are recorded: {}", probes.len());
    assert_eq!(probes[0].0, 0, "the handshake's probes are logged at the run's start");
}
