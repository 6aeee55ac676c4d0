//! End-to-end tests of replay (issue: "Deterministic replay engine").

mod common;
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
    rewrite(
        &f,
        &newer,
        |_, _, _| {},
        |name, m| {
            if name == "formlog.run" {
                m.insert("format_version".into(), "7".into());
            }
            true
        },
    );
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
        (&newer, "format_version 7 is newer than this build supports (2)"),
        (&emptied, "bad formlog.run metadata: missing key `format_version`"),
        (&foreign, "not a formlog recording (no formlog.run metadata)"),
    ] {
        let o = run(&["replay", file.to_str().unwrap()]);
        assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
        assert!(stderr(&o).contains(want), "{}", stderr(&o));
        assert_eq!(stderr(&o).lines().count(), 1);
    }
    let field = dir.path().join("field.mcap");
    rewrite(
        &f,
        &field,
        |_, _, _| {},
        |name, m| {
            if name == "formlog.run" {
                m.insert("world".into(), "field".into());
            }
            true
        },
    );
    let out = dir.path().join("x.mcap");
    let o =
        run(&["replay", field.to_str().unwrap(), "--strategy", "periodic", "--out", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("a field recording has no world configuration to resimulate"),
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
}
