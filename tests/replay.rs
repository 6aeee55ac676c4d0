//! End-to-end tests of replay (issue: "Deterministic replay engine").

use crate::common;
use common::*;

#[test]
fn record_then_replay_is_identical_for_every_strategy_and_with_packet_loss() {
    let dir = tempfile::tempdir().unwrap();
    for (name, extra) in [
        ("periodic", vec![]),
        ("centralized", vec![]),
        ("decentralized", vec![]),
        ("centralized", vec!["--set", "world.loss=0.05"]),
        ("periodic", vec!["--scenario", "paper-sim"]),
    ] {
        let mut args = vec!["--strategy", name, "--set", "run.duration=6"];
        args.extend(extra.iter().copied());
        let f = record(dir.path(), &format!("{name}.mcap"), &args);
        let o = run(&["replay", f.to_str().unwrap(), "--json"]);
        assert_eq!(o.status.code(), Some(0), "{name} {extra:?}: {}", stdout(&o));
        let v = json(&o);
        assert_eq!(v["kind"], "re-execution");
        assert_eq!(v["identical"], true);
        let compared: u64 = v["compared"].as_object().unwrap().values().map(|n| n.as_u64().unwrap()).sum();
        // Every logged Centre output was compared: commands, decisions, requests, UKF, references.
        let all = messages(&f);
        let logged = all
            .iter()
            .filter(|(t, _, _)| {
                t.starts_with("/robot_")
                    && (t.ends_with("/cmd_vel") || t.ends_with("/ukf") || t.ends_with("/reference"))
                    || (t.starts_with("/centre/") && t != "/centre/input")
            })
            .count() as u64;
        assert_eq!(compared, logged, "{name} {extra:?}");
        // Every recorded input was fed: one start, the ticks, every measurement that arrived.
        let inputs: u64 = v["inputs"].as_object().unwrap().values().map(|n| n.as_u64().unwrap()).sum();
        let recorded = all.iter().filter(|(t, _, _)| t == "/centre/input").count() as u64;
        let measurements = all.iter().filter(|(t, _, _)| t.ends_with("/measurement")).count() as u64;
        assert_eq!((inputs, v["inputs"]["start"].as_u64()), (recorded, Some(1)), "{name} {extra:?}");
        assert_eq!(v["inputs"]["measurement"].as_u64(), Some(measurements), "{name} {extra:?}");
        if extra.contains(&"world.loss=0.05") {
            let info = json(&run(&["info", f.to_str().unwrap(), "--json"]));
            assert!(info["lost_messages"].as_u64().unwrap() > 0, "the loss scenario loses messages");
        }
    }
}

#[test]
fn the_replayed_recording_equals_its_source() {
    let dir = tempfile::tempdir().unwrap();
    let f = record(dir.path(), "s.mcap", &["--strategy", "decentralized", "--set", "run.duration=5"]);
    let out = dir.path().join("replayed.mcap");
    let o = run(&["replay", f.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert_eq!(messages(&out), messages(&f));
    let (a, b) = (
        json(&run(&["info", f.to_str().unwrap(), "--json"])),
        json(&run(&["info", out.to_str().unwrap(), "--json"])),
    );
    assert_eq!(a["formation"], b["formation"]);
    assert_eq!(b["complete"], true);
    assert_eq!(b["run"]["provenance"]["source_strategy"], "decentralized");
}

#[test]
fn a_changed_measurement_is_named_with_its_time() {
    let dir = tempfile::tempdir().unwrap();
    let f = record(dir.path(), "c.mcap", &["--strategy", "centralized", "--set", "run.duration=6"]);
    // Move the 5th measurement of robot 2 by 5 cm.
    let mut seen = 0;
    let mut changed_at = None;
    let g = dir.path().join("changed.mcap");
    rewrite(
        &f,
        &g,
        |topic, log, v| {
            if topic.ends_with("/measurement") && v["robot_id"] == 2 {
                seen += 1;
                if seen == 5 {
                    v["pose"]["x"] = (v["pose"]["x"].as_f64().unwrap() + 0.05).into();
                    changed_at = Some(log);
                }
            }
        },
        |_, _| true,
    );
    let at = changed_at.expect("the recording has 5 measurements of R2");
    let o = run(&["replay", g.to_str().unwrap(), "--json"]);
    assert_eq!(o.status.code(), Some(1), "{}", stdout(&o));
    let v = json(&o);
    // The altered message itself is the first divergence: it no longer agrees with the copy
    // its input record carries (what the Centre was handed), 5 cm apart.
    let d = &v["first_divergence"];
    assert_eq!(d["log_time_ns"], at, "{d}");
    assert!(d["topic"].as_str().unwrap().ends_with("/measurement"), "{d}");
    assert_eq!(d["field"], "pose.x", "{d}");
    let moved = d["logged"].as_f64().unwrap() - d["replayed"].as_f64().unwrap();
    assert!((moved - 0.05).abs() < 1e-12, "{d}");
    // The Centre re-executes on what it was handed, so its outputs still agree.
    assert_eq!(v["diverged"].as_object().unwrap().len(), 1, "{}", v["diverged"]);
    // The text form names the topic and the time too.
    let o = run(&["replay", g.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1));
    assert!(stdout(&o).contains(&format!("({at} ns)")), "{}", stdout(&o));
}

#[test]
fn the_counterfactual_equals_the_direct_run() {
    let dir = tempfile::tempdir().unwrap();
    let central =
        record(dir.path(), "central.mcap", &["--strategy", "centralized", "--set", "run.duration=8"]);
    let direct =
        record(dir.path(), "direct.mcap", &["--strategy", "decentralized", "--set", "run.duration=8"]);
    let cf = dir.path().join("cf.mcap");
    let o = run(&[
        "replay",
        central.to_str().unwrap(),
        "--strategy",
        "decentralized",
        "--out",
        cf.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stdout(&o).contains("resimulation (counterfactual)"), "{}", stdout(&o));
    assert_eq!(messages(&cf), messages(&direct));
    // It names its source and overrides.
    let info = json(&run(&["info", cf.to_str().unwrap(), "--json"]));
    let p = &info["run"]["provenance"];
    assert_eq!(p["source_strategy"], "centralized");
    assert_eq!(p["source_sha256"].as_str().unwrap().len(), 64);
    assert_eq!(info["run"]["strategy"], "decentralized");
    // With an override, the override is recorded and changes the run.
    let cf2 = dir.path().join("cf2.mcap");
    let o = run(&[
        "replay",
        central.to_str().unwrap(),
        "--set",
        "controller.v0=1e-3",
        "--out",
        cf2.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let info = json(&run(&["info", cf2.to_str().unwrap(), "--json"]));
    assert_eq!(info["run"]["provenance"]["overrides"][0], "controller.v0=1e-3");
    assert_eq!(info["run"]["scenario"]["controller"]["v0"], 1e-3);
    assert_ne!(messages(&cf2), messages(&central));
}

#[test]
fn compare_from_a_recording_resimulates_each_strategy_on_its_world() {
    let dir = tempfile::tempdir().unwrap();
    let f = record(
        dir.path(),
        "ab.mcap",
        &["--strategy", "centralized", "--seed", "4", "--set", "run.duration=10"],
    );
    let from_file = json(&run(&["compare", f.to_str().unwrap(), "--json"]));
    let direct = json(&run(&["compare", "--seed", "4", "--set", "run.duration=10", "--json"]));
    assert_eq!(from_file["recorded_strategy"], "centralized");
    assert_eq!(from_file["strategies"], direct["strategies"]);
    // The recorded strategy's row is what the recording itself says.
    let info = json(&run(&["info", f.to_str().unwrap(), "--json"]));
    assert_eq!(from_file["strategies"]["centralized"]["formation"], info["formation"]);
}

#[test]
fn replay_refuses_foreign_newer_and_field_recordings() {
    let dir = tempfile::tempdir().unwrap();
    let f = record(dir.path(), "r.mcap", &["--set", "run.duration=2"]);
    let newer = dir.path().join("newer.mcap");
    with_run_keys(&f, &newer, &[("format_version", "7")]);
    let emptied = dir.path().join("emptied.mcap");
    rewrite(
        &f,
        &emptied,
        |_, _, _| {},
        |name, m| {
            if name == "formlog.run" {
                m.clear();
            }
            true
        },
    );
    // An MCAP with no formlog metadata at all: a foreign recording.
    let foreign = dir.path().join("foreign.mcap");
    rewrite(&f, &foreign, |_, _, _| {}, |_, _| false);
    for (file, want) in [
        (
            &newer,
            &format!(
                "format_version 7 is newer than this build supports ({})",
                formlog_schemas::FORMAT_VERSION
            ) as &str,
        ),
        (&emptied, "bad formlog.run metadata: missing key `format_version`"),
        (&foreign, "not a formlog recording (no formlog.run metadata)"),
    ] {
        let o = run(&["replay", file.to_str().unwrap()]);
        assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
        assert!(stderr(&o).contains(want), "{}", stderr(&o));
        assert_eq!(stderr(&o).lines().count(), 1);
    }
    let field = dir.path().join("field.mcap");
    with_run_keys(&f, &field, &[("world", "field")]);
    let out = dir.path().join("x.mcap");
    let o =
        run(&["replay", field.to_str().unwrap(), "--strategy", "periodic", "--out", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        // A field recording is resimulated on the world calibrated from it: this one,
        // a simulation relabelled, has no link records to calibrate from.
        stderr(&o).contains("no /network/counts (a recording older than format 4); calibration needs"),
        "{}",
        stderr(&o)
    );
    assert!(!out.exists());
}

#[test]
fn plots_are_drawn_for_every_strategy() {
    let dir = tempfile::tempdir().unwrap();
    for s in ["periodic", "centralized", "decentralized"] {
        let f = record(dir.path(), &format!("{s}.mcap"), &["--strategy", s, "--set", "run.duration=14"]);
        let figs = dir.path().join(format!("{s}-figs"));
        let o = run(&["plot", f.to_str().unwrap(), "--out", figs.to_str().unwrap()]);
        assert!(o.status.success(), "{}", stderr(&o));
        for (name, labels) in [
            ("trajectories.svg", vec!["x [m]", "y [m]", "R1 reference"]),
            ("velocities.svg", vec!["v [m/s]", "ω [rad/s]", "reference"]),
            ("lyapunov.svg", vec!["V formation (10)", "Inter-event times"]),
        ] {
            let svg = std::fs::read_to_string(figs.join(name)).unwrap();
            assert!(svg.starts_with("<svg"), "{name}");
            for l in labels {
                assert!(svg.contains(l), "{s} {name} lacks `{l}`");
            }
        }
        // Markers every 13 s: at 0 and 13 s, a circle per robot on the trajectory figure.
        let svg = std::fs::read_to_string(figs.join("trajectories.svg")).unwrap();
        assert!(svg.matches("<circle").count() >= 6, "{s}");
    }
    let figs = dir.path().join("cmp");
    let o = run(&["compare", "--set", "run.duration=5", "--plot", figs.to_str().unwrap()]);
    assert!(o.status.success());
    let svg = std::fs::read_to_string(figs.join("velocities.svg")).unwrap();
    for s in ["periodic command", "centralized command", "decentralized command"] {
        assert!(svg.contains(s), "{s}");
    }
    // The figures compare wrote are not replaced by plot's, nor by compare's own, without
    // --force (one line naming every figure held); with it they are.
    let periodic = dir.path().join("periodic.mcap");
    let held = format!(
        "formlog: {}: already holds trajectories.svg, velocities.svg, lyapunov.svg; pass \
            --force to overwrite them\n",
        figs.display()
    );
    for again in [
        vec!["plot", periodic.to_str().unwrap(), "--out", figs.to_str().unwrap()],
        vec!["compare", "--set", "run.duration=5", "--plot", figs.to_str().unwrap()],
    ] {
        let o = run(&again);
        assert_eq!((o.status.code(), stderr(&o)), (Some(2), held.clone()), "{again:?}");
        assert_eq!(std::fs::read_to_string(figs.join("velocities.svg")).unwrap(), svg, "{again:?}");
    }
    let o = run(&["plot", periodic.to_str().unwrap(), "--out", figs.to_str().unwrap(), "--force"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let replaced = std::fs::read_to_string(figs.join("velocities.svg")).unwrap();
    assert!(!replaced.contains("decentralized command"), "plot --force drew the one run");
    let o = run(&["compare", "--set", "run.duration=5", "--force"]);
    assert_eq!(o.status.code(), Some(2), "--force without --plot is a usage error");
}

/// The messages of a recording on `topic`, decoded, with their log times.
fn on_topic(all: &[(String, u64, Vec<u8>)], topic: &str) -> Vec<(u64, serde_json::Value)> {
    all.iter()
        .filter(|(t, _, _)| t == topic)
        .map(|(_, log, data)| (*log, serde_json::from_slice(data).unwrap()))
        .collect()
}

/// The /centre/input records of kind "measurement", decoded, with their log times.
fn measurement_inputs(all: &[(String, u64, Vec<u8>)]) -> Vec<(u64, serde_json::Value)> {
    on_topic(all, "/centre/input").into_iter().filter(|(_, v)| v["kind"] == "measurement").collect()
}

/// The identity of a camera measurement: request, robot, acquisition instant.
fn measurement_key(m: &serde_json::Value) -> (u64, u64, u64) {
    (
        m["request_id"].as_u64().unwrap(),
        m["robot_id"].as_u64().unwrap(),
        m["acquired_at_ns"].as_u64().unwrap(),
    )
}

#[test]
fn replay_is_identical_with_20_percent_loss_and_delays_near_their_maxima() {
    let scenario = run(&["scenario", "show", "paper-lab"]);
    assert!(scenario.status.success(), "{}", stderr(&scenario));
    let table: toml::Table = stdout(&scenario).parse().unwrap();
    let tau_s = table["delays"]["tau_s"].as_float().unwrap();
    let tau_t = table["delays"]["tau_t"].as_float().unwrap();
    let (tau_c, tau_r) =
        (table["delays"]["tau_c"].as_float().unwrap(), table["delays"]["tau_r"].as_float().unwrap());
    // The run lasts 10 s from its first update, which the first request can reach:
    // one trip to the cameras, the acquisition lead τ_s + 2τ_t + τ_c + τ_r.
    let end_ns = ((10.0 + tau_s + 3.0 * tau_t + tau_c + tau_r) * 1e9).round() as u64;
    // 1 ms under each maximum (the minima must not exceed the maxima).
    let (sensor_min, network_min) = (tau_s - 1e-3, tau_t - 1e-3);
    assert!(0.0 < sensor_min && sensor_min <= tau_s && 0.0 < network_min && network_min <= tau_t);
    let sets = [
        "world.loss=0.2".to_string(),
        format!("world.sensor_delay_min={sensor_min}"),
        format!("world.network_delay_min={network_min}"),
        "run.duration=10".to_string(),
    ];
    let dir = tempfile::tempdir().unwrap();
    for strategy in ["periodic", "centralized", "decentralized"] {
        let mut args = vec!["--scenario", "paper-lab", "--strategy", strategy];
        for s in &sets {
            args.extend(["--set", s.as_str()]);
        }
        let f = record(dir.path(), &format!("{strategy}.mcap"), &args);
        let info = json(&run(&["info", f.to_str().unwrap(), "--json"]));
        assert_eq!(info["run"]["scenario"]["world"]["loss"], 0.2, "{strategy}");
        assert_eq!(info["run"]["scenario"]["world"]["sensor_delay_min"], sensor_min, "{strategy}");
        assert_eq!(info["run"]["scenario"]["world"]["network_delay_min"], network_min, "{strategy}");
        let lost = info["lost_messages"].as_u64().unwrap();
        assert!(lost > 0, "{strategy}: 20 % loss loses messages");
        let all = messages(&f);
        // The loss is what the network log shows: undelivered events; every delivered one took
        // between the minimum and the maximum network delay.
        let events = on_topic(&all, "/network/events");
        let undelivered = events.iter().filter(|(_, e)| e["delivered_at_ns"].is_null()).count() as u64;
        assert_eq!(undelivered, lost, "{strategy}");
        assert_eq!(info["wireless_messages"].as_u64(), Some(events.len() as u64), "{strategy}");
        let (net_lo, net_hi) = ((network_min * 1e9).round() as u64, (tau_t * 1e9).round() as u64);
        for (_, e) in events.iter().filter(|(_, e)| !e["delivered_at_ns"].is_null()) {
            let d = e["delivered_at_ns"].as_u64().unwrap() - e["sent_at_ns"].as_u64().unwrap();
            assert!((net_lo..=net_hi).contains(&d), "{strategy}: network delay {d} ns: {e}");
        }
        // Every measurement that reached the Centre was acquired, detected and sent within
        // the sensor and network delay bounds.
        let inputs = measurement_inputs(&all);
        assert!(!inputs.is_empty(), "{strategy}: some measurements arrive");
        let (lo, hi) =
            (((sensor_min + network_min) * 1e9).round() as u64, ((tau_s + tau_t) * 1e9).round() as u64);
        for (log, v) in &inputs {
            let age = log - v["measurement"]["acquired_at_ns"].as_u64().unwrap();
            assert!((lo..=hi).contains(&age), "{strategy}: measurement {age} ns old: {v}");
        }
        let o = run(&["replay", f.to_str().unwrap(), "--json"]);
        assert_eq!(o.status.code(), Some(0), "{strategy}: {}", stdout(&o));
        let v = json(&o);
        assert_eq!(v["identical"], true, "{strategy}");
        assert!(v["first_divergence"].is_null(), "{strategy}");
        assert!(v["diverged"].as_object().unwrap().is_empty(), "{strategy}");
        assert_eq!(v["inputs"]["measurement"].as_u64(), Some(inputs.len() as u64), "{strategy}");
        assert_eq!(v["covered_until_ns"].as_u64(), Some(end_ns), "{strategy}");
    }
}

#[test]
fn a_measurement_altered_with_its_input_copy_diverges_in_the_ukf() {
    let dir = tempfile::tempdir().unwrap();
    let f = record(dir.path(), "c.mcap", &["--strategy", "centralized", "--set", "run.duration=6"]);
    let all = messages(&f);
    // The 5th measurement of robot 2, and the input record carrying its copy.
    let (at, m) = all
        .iter()
        .filter(|(t, _, _)| t.starts_with("/camera_") && t.ends_with("/measurement"))
        .map(|(_, log, d)| (*log, serde_json::from_slice::<serde_json::Value>(d).unwrap()))
        .filter(|(_, v)| v["robot_id"] == 2)
        .nth(4)
        .expect("the recording has 5 measurements of R2");
    let key = measurement_key(&m);
    let carried: Vec<_> = measurement_inputs(&all)
        .into_iter()
        .filter(|(_, v)| measurement_key(&v["measurement"]) == key)
        .collect();
    assert_eq!(carried.len(), 1, "one input carries {m}");
    assert_eq!(carried[0].0, at, "the input is logged with its measurement");
    // The logged correction of R2 for that measurement.
    let correction = on_topic(&all, "/robot_2/ukf")
        .into_iter()
        .find(|(log, v)| *log == at && v["phase"] == "correct" && v["stamp_ns"] == m["acquired_at_ns"])
        .expect("the measurement is corrected in R2's UKF at its arrival");
    let g = dir.path().join("altered.mcap");
    let (mut in_camera, mut in_input) = (0, 0);
    rewrite(
        &f,
        &g,
        |topic, log, v| {
            let target = if topic == "/centre/input" {
                &mut v["measurement"]
            } else if topic.starts_with("/camera_") && topic.ends_with("/measurement") {
                &mut *v
            } else {
                return;
            };
            if log == at && target.is_object() && measurement_key(target) == key {
                target["pose"]["x"] = (target["pose"]["x"].as_f64().unwrap() + 0.05).into();
                if topic == "/centre/input" {
                    in_input += 1;
                } else {
                    in_camera += 1;
                }
            }
        },
        |_, _| true,
    );
    assert_eq!((in_camera, in_input), (1, 1));
    let replayed = dir.path().join("replayed.mcap");
    let o = run(&["replay", g.to_str().unwrap(), "--json", "--out", replayed.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1), "{}", stdout(&o));
    let v = json(&o);
    let d = &v["first_divergence"];
    // The message and its copy agree, so the first difference is what the Centre made of
    // the altered pose: R2's correction at that instant (its first differing field, as logged).
    assert_eq!(d["topic"], "/robot_2/ukf", "{d}");
    assert_eq!(d["log_time_ns"], at, "{d}");
    let field = d["field"].as_str().unwrap();
    let path = field.strip_prefix("mean.").unwrap_or_else(|| panic!("a mean component differs: {d}"));
    assert_eq!(d["logged"], correction.1["mean"][path], "{d}");
    assert_ne!(d["logged"], d["replayed"], "{d}");
    // The replayed correction (written by --out) moved x toward the new pose by the UKF
    // gain: more than nothing, less than the whole 5 cm; its covariance does not depend
    // on the measured value.
    let replayed_correction = on_topic(&messages(&replayed), "/robot_2/ukf")
        .into_iter()
        .find(|(log, v)| *log == at && v["phase"] == "correct" && v["stamp_ns"] == m["acquired_at_ns"])
        .expect("the replayed copy has the correction");
    assert_eq!(replayed_correction.1["mean"][path], d["replayed"]);
    let moved =
        replayed_correction.1["mean"]["x"].as_f64().unwrap() - correction.1["mean"]["x"].as_f64().unwrap();
    assert!(moved > 0.0 && moved < 0.05, "x moved {moved}");
    assert_eq!(replayed_correction.1["covariance"], correction.1["covariance"]);
    // No measurement or input record is reported: only Centre outputs diverged.
    let diverged = v["diverged"].as_object().unwrap();
    assert!(diverged.contains_key("/robot_2/ukf"), "{diverged:?}");
    assert!(diverged.keys().all(|t| !t.ends_with("/measurement") && t != "/centre/input"), "{diverged:?}");
    assert_eq!(v["inputs"]["measurement"].as_u64(), Some(measurement_inputs(&all).len() as u64));
}

#[test]
fn a_dropped_input_record_is_a_divergence() {
    let dir = tempfile::tempdir().unwrap();
    let f = record(dir.path(), "c.mcap", &["--strategy", "centralized", "--set", "run.duration=6"]);
    let all = messages(&f);
    let inputs = measurement_inputs(&all);
    assert!(inputs.len() > 6, "{}", inputs.len());
    // Drop the 4th measurement input record; its camera message stays.
    let (at, dropped) = inputs[3].clone();
    let m = &dropped["measurement"];
    let robot = m["robot_id"].as_u64().unwrap();
    let camera_topic = format!("/camera_{}/measurement", m["camera_id"]);
    assert!(
        on_topic(&all, &camera_topic).iter().any(|(log, c)| *log == at && c == m),
        "{camera_topic} logs the measurement at {at}"
    );
    let ukf_topic = format!("/robot_{robot}/ukf");
    let correction = on_topic(&all, &ukf_topic)
        .into_iter()
        .find(|(log, v)| *log == at && v["phase"] == "correct")
        .expect("the dropped measurement was corrected when it arrived");
    let g = dir.path().join("dropped.mcap");
    let mut removed = 0;
    rewrite_keeping(
        &f,
        &g,
        |topic, log, v| {
            let gone = topic == "/centre/input" && log == at && v["measurement"] == *m;
            removed += gone as u32;
            !gone
        },
        |_, _| true,
    );
    assert_eq!(removed, 1);
    let o = run(&["replay", g.to_str().unwrap(), "--json"]);
    assert_eq!(o.status.code(), Some(1), "{}", stdout(&o));
    let v = json(&o);
    assert_eq!(v["inputs"]["measurement"].as_u64(), Some(inputs.len() as u64 - 1));
    // Re-execution reads in log order: the logged camera message waits for the copy of the
    // next input, but the Centre, never handed the measurement, made no correction, and the
    // logged one (same instant, right after the message) is the first to miss its replay.
    let d = &v["first_divergence"];
    assert_eq!(d["topic"], ukf_topic, "{d}");
    assert_eq!(d["log_time_ns"], at, "{d}");
    assert_eq!(d["field"], "", "{d}");
    assert_eq!(d["logged"], correction.1, "{d}");
    assert!(d["replayed"].is_null(), "{d}");
    // The measurement no input carried is reported too, on its camera topic; the other
    // measurements, each carried by its own input, are not.
    let camera_diverged: u64 = v["diverged"]
        .as_object()
        .unwrap()
        .iter()
        .filter(|(t, _)| t.ends_with("/measurement"))
        .map(|(_, n)| n.as_u64().unwrap())
        .sum();
    assert_eq!(v["diverged"][&camera_topic].as_u64().map(|n| n >= 1), Some(true), "{}", v["diverged"]);
    assert_eq!(
        camera_diverged,
        1,
        "one input record of {} was dropped, so one measurement went uncarried; every later one \
         is carried by its own input (the copy of the measurement logged just before it): {}",
        inputs.len(),
        v["diverged"]
    );
}

#[test]
fn a_capture_re_encoded_with_spaces_still_passes_its_safety_stops_through() {
    let dir = tempfile::tempdir().unwrap();
    let src =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../fixtures/calibrate/emulated-periodic.mcap");
    let spaced = dir.path().join("spaced.mcap");
    reencoded(&src, &spaced, |topic| topic.ends_with("/cmd_vel"));
    let stops: Vec<_> = (1..=3)
        .flat_map(|r| logged_messages(&spaced, &format!("/robot_{r}/cmd_vel")))
        .filter(|(_, m)| m["stop"] == true)
        .collect();
    assert_eq!(stops.len(), 3, "the capture ends with one safety stop per robot");
    let o = run(&["replay", spaced.to_str().unwrap(), "--json"]);
    assert_eq!(o.status.code(), Some(0), "{}{}", stdout(&o), stderr(&o));
}

#[test]
fn formats_2_and_3_are_refused_naming_the_release_that_reads_them_not_a_commit() {
    let dir = tempfile::tempdir().unwrap();
    let f = record(dir.path(), "r.mcap", &["--set", "run.duration=1"]);
    for version in ["2", "3"] {
        let old = dir.path().join(format!("format-{version}.mcap"));
        with_run_keys(&f, &old, &[("format_version", version)]);
        let o = run(&["replay", old.to_str().unwrap()]);
        assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
        let err = stderr(&o);
        let release = format!("formlog 0.2.0 (its builds of format {version}) reads it");
        assert!(err.contains(&format!("format_version {version}")) && err.contains(&release), "{err}");
        let hash_like = |w: &str| {
            w.len() >= 7
                && w.chars().all(|c| c.is_ascii_hexdigit())
                && w.chars().any(|c| c.is_ascii_digit())
                && w.chars().any(|c| c.is_ascii_alphabetic())
        };
        assert!(!err.split(|c: char| !c.is_ascii_alphanumeric()).any(hash_like), "a commit in {err}");
    }
}

#[test]
fn a_format_1_recording_is_refused_in_one_line() {
    let dir = tempfile::tempdir().unwrap();
    let f = record(dir.path(), "r.mcap", &["--set", "run.duration=2"]);
    let old = dir.path().join("old.mcap");
    with_run_keys(&f, &old, &[("format_version", "1")]);
    assert_eq!(run_info(&old)["format_version"], 1);
    let o = run(&["replay", old.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stdout(&o).is_empty(), "{}", stdout(&o));
    let err = stderr(&o);
    assert_eq!(err.lines().count(), 1, "{err}");
    for want in [old.to_str().unwrap(), "older formlog", "format_version 1", "formlog 0.1"] {
        assert!(err.contains(want), "`{want}` not in {err}");
    }
    // --json and --out are refused the same way, and write nothing.
    let out = dir.path().join("x.mcap");
    let o = run(&["replay", old.to_str().unwrap(), "--json", "--out", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert_eq!(stderr(&o).lines().count(), 1, "{}", stderr(&o));
    assert!(stderr(&o).contains("older formlog"), "{}", stderr(&o));
    assert!(!out.exists() && !dir.path().join("x.mcap.partial").exists());
    // info reads it as far as its metadata goes.
    let o = run(&["info", old.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(stdout(&o).contains("(format 1)"), "{}", stdout(&o));
    let o = run(&["info", old.to_str().unwrap(), "--json"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let info = json(&o);
    assert_eq!(info["run"]["format_version"], 1);
    assert_eq!(info["complete"], true);
}

#[test]
fn replay_out_failure_names_the_output_and_exits_2() {
    let dir = tempfile::tempdir().unwrap();
    let f = record(dir.path(), "r.mcap", &["--set", "run.duration=2"]);
    let missing_dir = dir.path().join("no-such-dir").join("x.mcap");
    // /dev/full is a file, so nothing can be created under it (the .partial included).
    let under_a_file = std::path::PathBuf::from("/dev/full/x.mcap");
    let a_directory = dir.path().to_path_buf();
    for (out, why) in [
        (&missing_dir, "No such file or directory"),
        (&under_a_file, "Not a directory"),
        (&a_directory, "is a directory"),
    ] {
        for extra in [&[][..], &["--json"][..], &["--force"][..]] {
            let mut args = vec!["replay", f.to_str().unwrap(), "--out", out.to_str().unwrap()];
            args.extend_from_slice(extra);
            let o = run(&args);
            assert_eq!(o.status.code(), Some(2), "{out:?} {extra:?}: {}", stderr(&o));
            assert!(stdout(&o).is_empty(), "{out:?} {extra:?}: {}", stdout(&o));
            let err = stderr(&o);
            assert_eq!(err.lines().count(), 1, "{err}");
            assert!(err.contains(out.to_str().unwrap()), "{out:?} not named: {err}");
            assert!(err.contains(why), "{out:?} {extra:?}: {err}");
        }
    }
    assert!(!missing_dir.parent().unwrap().exists());
    // The source is untouched and still replays.
    assert_eq!(run(&["replay", f.to_str().unwrap()]).status.code(), Some(0));
}

#[test]
fn a_field_recording_reexecutes() {
    let dir = tempfile::tempdir().unwrap();
    let f = record(dir.path(), "s.mcap", &["--strategy", "decentralized", "--set", "run.duration=5"]);
    let field = dir.path().join("field.mcap");
    let origin = "1765000000000000000";
    with_run_keys(&f, &field, &[("world", "field"), ("origin_unix_ns", origin)]);
    let info = json(&run(&["info", field.to_str().unwrap(), "--json"]));
    assert_eq!(info["run"]["world"], "field");
    let o = run(&["replay", field.to_str().unwrap(), "--json"]);
    assert_eq!(o.status.code(), Some(0), "{} {}", stdout(&o), stderr(&o));
    let v = json(&o);
    assert_eq!(v["kind"], "re-execution");
    assert_eq!(v["identical"], true);
    // Exactly what the simulated original re-executes to.
    let sim = json(&run(&["replay", f.to_str().unwrap(), "--json"]));
    for k in ["compared", "inputs", "diverged", "covered_until_ns"] {
        assert_eq!(v[k], sim[k], "{k}");
    }
    let recorded = messages(&f).iter().filter(|(t, _, _)| t == "/centre/input").count() as u64;
    let fed: u64 = v["inputs"].as_object().unwrap().values().map(|n| n.as_u64().unwrap()).sum();
    assert_eq!(fed, recorded);
    // The replayed copy is the same field recording: same messages, world and origin.
    let out = dir.path().join("replayed.mcap");
    let o = run(&["replay", field.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    // (rewrite re-encoded the JSON of field.mcap; the replay writes it as formlog does.)
    let (replayed, original) = (messages(&out), messages(&f));
    assert_eq!(replayed.len(), original.len());
    assert!(replayed == original, "the replayed field recording differs from the source's messages");
    let meta = run_info(&out);
    assert_eq!(meta["world"], "field");
    assert_eq!(meta["origin_unix_ns"].to_string(), origin);
    let o = run(&["replay", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(0), "{}", stdout(&o));
}

/// The `formlog.run` metadata of a recording, as `info --json` reports it.
fn run_info(f: &std::path::Path) -> serde_json::Value {
    json(&run(&["info", f.to_str().unwrap(), "--json"]))["run"].clone()
}

#[test]
fn a_counterfactual_blames_the_set_that_broke_it_and_holds_to_the_limits() {
    let dir = tempfile::tempdir().unwrap();
    let f = record(dir.path(), "r.mcap", &["--set", "run.duration=2"]);
    let out = dir.path().join("cf.mcap");
    for (set, want) in [
        ("controller.kv=abc", "--set controller.kv=abc: invalid type: string \"abc\", expected a number"),
        (
            "run.duration=1e9",
            "--set run.duration=1e9: must be at most 3600 s (the run length limit), got 1e9",
        ),
    ] {
        let o = run(&[
            "replay",
            f.to_str().unwrap(),
            "--strategy",
            "periodic",
            "--set",
            set,
            "--out",
            out.to_str().unwrap(),
        ]);
        assert_eq!(o.status.code(), Some(2), "{set}");
        assert_eq!(stderr(&o).trim_end(), format!("formlog: {want}"), "{set}");
        assert!(!out.exists() && !dir.path().join("cf.mcap.partial").exists(), "{set}");
    }
}

/// A recording cut within one instant's outputs, as a killed recorder leaves it once
/// recovered to its last whole chunk (no `formlog.end`): the outputs after the cut are not
/// there, which is no divergence; an output missing before that instant still is.
#[test]
fn a_recording_cut_within_an_instants_outputs_replays_identical_up_to_the_cut() {
    let dir = tempfile::tempdir().unwrap();
    let src = record(dir.path(), "whole.mcap", &["--strategy", "periodic", "--set", "run.duration=2"]);
    let is_output = |topic: &str| {
        topic.starts_with("/centre/trigger") || topic.ends_with("/cmd_vel") || topic.ends_with("/ukf")
    };
    let cut_at = logged_messages(&src, "/centre/trigger")[50].0;
    let cut = |dst: &std::path::Path, lose_one_before: bool| {
        let (mut kept_at_cut, mut lost_before) = (false, !lose_one_before);
        rewrite_keeping(
            &src,
            dst,
            |topic, log, _| match log.cmp(&cut_at) {
                std::cmp::Ordering::Less
                    if !lost_before && topic == "/robot_3/cmd_vel" && log > cut_at / 2 =>
                {
                    lost_before = true;
                    false
                }
                std::cmp::Ordering::Less => true,
                std::cmp::Ordering::Equal if is_output(topic) => !std::mem::replace(&mut kept_at_cut, true),
                std::cmp::Ordering::Equal => true,
                std::cmp::Ordering::Greater => false,
            },
            |name, _| name != "formlog.end",
        );
    };
    let at_the_cut = dir.path().join("cut.mcap");
    cut(&at_the_cut, false);
    let o = run(&["replay", at_the_cut.to_str().unwrap(), "--json"]);
    assert_eq!(o.status.code(), Some(0), "{}", stdout(&o));
    assert_eq!(json(&o)["covered_until_ns"].as_u64(), Some(cut_at + 1));
    let before_it = dir.path().join("lost.mcap");
    cut(&before_it, true);
    let o = run(&["replay", before_it.to_str().unwrap(), "--json"]);
    assert_eq!(o.status.code(), Some(1), "{}", stdout(&o));
    assert_eq!(json(&o)["diverged"]["/robot_3/cmd_vel"].as_u64(), Some(1), "{}", stdout(&o));
}
