//! `formlog explain` on the golden logs: the (v, ω) it prints is the control law evaluated
//! on the command's state and reference and equals the logged command; why_next agrees with
//! the decision's next_reason and the prediction run again; Remark 5 updates, lost commands
//! and held robots are explained as such; bad --robot/--at/--decision exit 2 with one line.

use crate::common;

use common::{json, logged_messages, run, stderr, stdout};
use formlog_core::controller::{control_law, Gains};
use formlog_schemas::{Pose2D, ReferenceState};
use serde_json::Value;
use std::path::{Path, PathBuf};

fn golden(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../fixtures/golden").join(name)
}

fn explain(file: &Path, robot: u32, k: usize) -> Value {
    let o = run(&[
        "explain",
        file.to_str().unwrap(),
        "--robot",
        &robot.to_string(),
        "--decision",
        &k.to_string(),
        "--json",
    ]);
    assert!(o.status.success(), "explain R{robot} k={k}: {}", stderr(&o));
    json(&o)
}

fn explain_text(file: &Path, robot: u32, at: &str) -> String {
    let o = run(&["explain", file.to_str().unwrap(), "--robot", &robot.to_string(), "--at", at]);
    assert!(o.status.success(), "explain R{robot} --at {at}: {}", stderr(&o));
    stdout(&o)
}

/// The run's scenario as `info --json` reports it.
fn scenario(file: &Path) -> Value {
    let o = run(&["info", file.to_str().unwrap(), "--json"]);
    json(&o)["run"]["scenario"].clone()
}

fn pose(v: &Value) -> Pose2D {
    serde_json::from_value(v.clone()).unwrap()
}

fn reference(v: &Value) -> ReferenceState {
    serde_json::from_value(v.clone()).unwrap()
}

/// The decisions of `robot` in log order, from `/centre/trigger`.
fn decisions_of(file: &Path, robot: u64) -> Vec<Value> {
    logged_messages(file, "/centre/trigger")
        .into_iter()
        .map(|(_, d)| d)
        .filter(|d| d["robot_ids"].as_array().unwrap().iter().any(|r| r.as_u64() == Some(robot)))
        .collect()
}

/// Every k of a robot's `n` decisions, or about a dozen spread over them for long logs.
fn sample(n: usize) -> Vec<usize> {
    let step = n.div_ceil(12).max(1);
    let mut ks: Vec<usize> = (0..n).step_by(step).collect();
    ks.push(n - 1);
    ks.dedup();
    ks
}

/// Checks one explanation against the log: the decision, the command as logged, the law
/// recomputed from the logged state and reference, and why_next against next_reason.
fn check(file: &Path, e: &Value, logged_decision: &Value, cmds: &[(u64, Value)], gains: Gains) {
    let d = &e["decision"];
    for key in ["t_ns", "next_t_ns", "reason", "next_reason", "measured", "threshold", "lyapunov"] {
        assert_eq!(d[key], logged_decision[key], "{}: decision field {key}", file.display());
    }
    let (sent, cmd) = cmds.iter().find(|(_, c)| c["effective_at_ns"] == d["t_ns"]).expect("logged command");
    for key in ["v", "omega", "effective_at_ns", "apply_at_ns", "state", "reference", "hold"] {
        assert_eq!(e["command"][key], cmd[key], "command field {key}");
    }
    assert_eq!(e["command"]["sent_at_ns"].as_u64(), Some(*sent));
    // The control law on the printed state and reference gives the logged command, bit for bit.
    let c = &e["control"];
    if cmd["hold"] == true {
        assert!(c["law"].is_null());
        assert_eq!((cmd["v"].as_f64(), cmd["omega"].as_f64()), (Some(0.0), Some(0.0)));
    } else {
        let u = control_law(pose(&c["state"]), &reference(&c["reference"]), gains);
        assert_eq!(u.v.to_bits(), cmd["v"].as_f64().unwrap().to_bits(), "v at t = {}", d["t_ns"]);
        assert_eq!(u.omega.to_bits(), cmd["omega"].as_f64().unwrap().to_bits(), "ω at t = {}", d["t_ns"]);
        assert_eq!(c["law"]["v"].as_f64(), Some(u.v));
        assert_eq!(c["law"]["omega"].as_f64(), Some(u.omega));
        assert_eq!(c["law"]["equals_command"], true);
    }
    check_why_next(&e["why_next"], d);
}

/// why_next names the decision's next_reason, its words say it, its curve runs from t_k to
/// t_{k+1} on the grid and ends on the logged predicted V; the prediction run again agrees.
fn check_why_next(w: &Value, d: &Value) {
    assert_eq!(w["next_reason"], d["next_reason"]);
    let summary = w["summary"].as_str().unwrap();
    let (t_k, next) = (d["t_ns"].as_u64().unwrap(), d["next_t_ns"].as_u64().unwrap());
    let curve = w["curve"].as_array().unwrap();
    assert_eq!(curve.first().unwrap()["t_ns"].as_u64(), Some(t_k));
    assert_eq!(curve.last().unwrap()["t_ns"].as_u64(), Some(next));
    assert_eq!(curve.last().unwrap()["v"], d["predicted_next_lyapunov"]);
    assert_eq!(curve[0]["v"], d["lyapunov"], "V at t_k is the decision's V");
    let stc = w["stc_next_t_ns"].as_u64();
    match d["next_reason"].as_str().unwrap() {
        "periodic" => {
            assert!(summary.starts_with("periodic"), "{summary}");
            assert_eq!(curve.len(), 2);
        }
        "lyapunov" => {
            assert!(summary.contains("V̇ ≥ 0"), "{summary}");
            assert_eq!(stc, Some(next), "the prediction run again gives the logged instant");
            assert_eq!(w["stc_reason"], "lyapunov");
        }
        "t_max" => {
            assert!(summary.starts_with("t_max reached"), "{summary}");
            assert_eq!(stc, Some(next));
            assert_eq!(w["stc_reason"], "t_max");
        }
        "remeasure" => {
            assert!(summary.starts_with("remeasure"), "{summary}");
            assert!(stc.unwrap() > next, "brought forward from the prediction");
        }
        other => panic!("unexpected next_reason {other}"),
    }
}

fn gains(file: &Path) -> Gains {
    let s = scenario(file);
    Gains { kv: s["controller"]["kv"].as_f64().unwrap(), kw: s["controller"]["kw"].as_f64().unwrap() }
}

fn check_log(name: &str) -> usize {
    let file = golden(name);
    let g = gains(&file);
    let mut checked = 0;
    for robot in 1..=3u64 {
        let ds = decisions_of(&file, robot);
        let cmds = logged_messages(&file, &format!("/robot_{robot}/cmd_vel"));
        for k in sample(ds.len()) {
            let e = explain(&file, robot as u32, k);
            assert_eq!(e["robot_id"].as_u64(), Some(robot));
            assert_eq!(e["decision"]["k"].as_u64(), Some(k as u64));
            assert_eq!(e["decision"]["of"].as_u64(), Some(ds.len() as u64));
            check(&file, &e, &ds[k], &cmds, g);
            checked += 1;
        }
    }
    checked
}

#[test]
fn explain_periodic_golden_log() {
    assert!(check_log("lab-periodic.mcap") >= 30);
}

#[test]
fn explain_centralized_golden_log() {
    assert!(check_log("lab-centralized.mcap") >= 9);
}

#[test]
fn explain_decentralized_golden_logs() {
    assert!(check_log("lab-decentralized.mcap") >= 9);
    assert!(check_log("sim-decentralized.mcap") >= 9);
}

#[test]
fn explain_loss_golden_log() {
    assert!(check_log("lab-loss.mcap") >= 9);
}

/// A measured update's fresh measurement is acquired τ_s + 2τ_t + τ_c + τ_r before t_k
/// (§5.1): its age is that lead, from the scenario's delays.
#[test]
fn fresh_measurement_age_is_the_acquisition_lead() {
    let file = golden("lab-centralized.mcap");
    let d = &scenario(&file)["delays"];
    let f = |k: &str| (d[k].as_f64().unwrap() * 1e9).round() as i64;
    let lead_ns = f("tau_s") + 2 * f("tau_t") + f("tau_c") + f("tau_r");
    let e = explain(&file, 2, 1);
    assert_eq!(e["decision"]["measured"], true);
    let fresh: Vec<&Value> =
        e["measurements"].as_array().unwrap().iter().filter(|m| m["for_this_update"] == true).collect();
    assert_eq!(fresh.len(), 1, "{:#}", e["measurements"]);
    let t_k = e["decision"]["t_ns"].as_i64().unwrap();
    assert_eq!(t_k - fresh[0]["acquired_at_ns"].as_i64().unwrap(), lead_ns);
    assert!((fresh[0]["age_at_t_k_s"].as_f64().unwrap() - lead_ns as f64 / 1e9).abs() < 1e-12);
    assert!(fresh[0]["correction"]["phase"] == "correct");
    // The estimate the law used is the UKF's prediction to t_k, the command's state.
    assert_eq!(e["ukf"]["phase"], "predict");
    assert_eq!(e["ukf"]["stamp_ns"].as_i64(), Some(t_k));
    assert_eq!(e["ukf"]["mean"], e["command"]["state"]);
}

/// Requests for `robot`'s update at `t`, from `/centre/measurement_request`.
fn requested(file: &Path, robot: u64, t: u64) -> bool {
    logged_messages(file, "/centre/measurement_request").iter().any(|(_, r)| {
        r["for_update_at_ns"].as_u64() == Some(t)
            && r["robot_ids"].as_array().unwrap().iter().any(|i| i.as_u64() == Some(robot))
    })
}

/// Remark 5: an update too soon for any request to reach the cameras runs on the prediction
/// alone, and explain says so; one whose requested measurement was lost says that instead.
#[test]
fn unmeasured_updates_are_explained_by_their_cause() {
    let mut remark5 = 0;
    let mut lost = 0;
    for (name, robot) in [("lab-decentralized.mcap", 2u64), ("lab-loss.mcap", 1)] {
        let file = golden(name);
        for (k, d) in decisions_of(&file, robot).iter().enumerate() {
            if d["measured"] == true {
                continue;
            }
            let t = d["t_ns"].as_u64().unwrap();
            let e = explain(&file, robot as u32, k);
            let text = explain_text(&file, robot as u32, &format!("{}", t as f64 / 1e9));
            assert!(text.contains("not measured"), "{text}");
            let own = e["measurements"]
                .as_array()
                .unwrap()
                .iter()
                .any(|m| m["for_this_update"] == true && !m["correction"].is_null());
            if own {
                // This robot was measured; another robot of the update was not.
                assert!(text.contains("but not every robot's"), "{text}");
            } else if requested(&file, robot, t) {
                assert!(!e["request"].is_null());
                assert!(text.contains("brought no measurement in time"), "{text}");
                lost += 1;
            } else {
                assert!(e["request"].is_null());
                assert!(e["measurements"].as_array().unwrap().iter().all(|m| m["for_this_update"] == false));
                assert!(text.contains("Remark 5") && text.contains("UKF prediction alone"), "{text}");
                // The next update comes when a measurement can reach it, or sooner.
                if d["next_reason"] == "remeasure" {
                    assert!(text.contains("why next     remeasure"), "{text}");
                }
                remark5 += 1;
            }
        }
    }
    assert!(remark5 >= 1 && lost >= 1, "the golden logs hold both kinds ({remark5}, {lost})");
}

/// A command the wireless channel lost is reported lost (from /network/events); a delivered
/// one is applied at t_r or on arrival, whichever is later.
#[test]
fn command_delivery_follows_the_network_events() {
    let file = golden("lab-loss.mcap");
    let events = logged_messages(&file, "/network/events");
    let lost: Vec<&Value> = events
        .iter()
        .map(|(_, e)| e)
        .filter(|e| e["kind"] == "command" && e["delivered_at_ns"].is_null())
        .collect();
    assert!(!lost.is_empty(), "lab-loss loses a command");
    for ev in lost {
        let robot = ev["robot_id"].as_u64().unwrap();
        let sent = ev["sent_at_ns"].as_u64().unwrap();
        let cmds = logged_messages(&file, &format!("/robot_{robot}/cmd_vel"));
        let (_, cmd) = cmds.iter().find(|(t, _)| *t == sent).unwrap();
        let ds = decisions_of(&file, robot);
        let k = ds.iter().position(|d| d["t_ns"] == cmd["effective_at_ns"]).unwrap();
        let e = explain(&file, robot as u32, k);
        assert_eq!(e["command"]["lost"], true);
        assert!(e["command"]["applied_at_ns"].is_null());
        let text =
            explain_text(&file, robot as u32, &format!("{}", ds[k]["t_ns"].as_u64().unwrap() as f64 / 1e9));
        assert!(text.contains("lost: the robot kept its previous command"), "{text}");
    }
    let e = explain(&file, 1, 0);
    let applied = e["command"]["applied_at_ns"].as_u64().unwrap();
    let delivered = e["command"]["delivered_at_ns"].as_u64().unwrap();
    assert_eq!(applied, delivered.max(e["command"]["apply_at_ns"].as_u64().unwrap()));
}

/// A robot whose first measurement was lost is held still (hold: true); explain says the law
/// was not evaluated and why the next update comes early.
#[test]
fn held_robot_is_explained_as_held() {
    let dir = tempfile::tempdir().unwrap();
    // Seed 8 with 30 % loss loses R1's first measurement (asserted below, not assumed).
    let file = common::record(
        dir.path(),
        "hold.mcap",
        &["--seed", "8", "--set", "run.duration=2", "--set", "world.loss=0.3"],
    );
    let cmds = logged_messages(&file, "/robot_1/cmd_vel");
    let k = cmds.iter().position(|(_, c)| c["hold"] == true).expect("R1 held in this run");
    let e = explain(&file, 1, k);
    assert_eq!(e["control"]["hold"], true);
    assert!(e["control"]["law"].is_null());
    assert!(e["ukf"].is_null());
    assert_eq!(e["decision"]["next_reason"], "remeasure");
    assert!(e["why_next"]["summary"].as_str().unwrap().contains("R1 never measured and held still"));
    let t = e["decision"]["t_ns"].as_u64().unwrap() as f64 / 1e9;
    let text = explain_text(&file, 1, &t.to_string());
    assert!(text.contains("held still at the nominal initial pose"), "{text}");
    assert!(text.contains("(hold)"), "{text}");
}

/// --at picks the latest decision at or before it: between two decisions, the earlier.
#[test]
fn at_selects_the_decision_in_force() {
    let file = golden("lab-centralized.mcap");
    let ds = decisions_of(&file, 1);
    let (t1, t2) = (ds[1]["t_ns"].as_u64().unwrap(), ds[2]["t_ns"].as_u64().unwrap());
    for (at, k) in [(t1, 1), ((t1 + t2) / 2, 1), (t2 - 1_000_000, 1), (t2, 2)] {
        let o = run(&[
            "explain",
            file.to_str().unwrap(),
            "--robot",
            "1",
            "--at",
            &format!("{}", at as f64 / 1e9),
            "--json",
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        assert_eq!(json(&o)["decision"]["k"].as_u64(), Some(k), "--at {at} ns");
    }
}

/// Bad --robot, --at or --decision: exit 2, one line naming the file and what is allowed.
#[test]
fn bad_robot_time_or_decision_exit_2() {
    let file = golden("lab-centralized.mcap");
    let f = file.to_str().unwrap();
    let cases: [(&[&str], &str); 8] = [
        (&["--robot", "0", "--at", "1"], "the recording has robots 1–3"),
        (&["--robot", "4", "--at", "1"], "the recording has robots 1–3"),
        (&["--robot", "1", "--at", "-1"], "give seconds from 0"),
        (&["--robot", "1", "--at", "NaN"], "give seconds from 0"),
        (&["--robot", "1", "--at", "1000"], "past the end of the recording"),
        (&["--robot", "1", "--at", "0.1"], "before robot 1's first update"),
        (&["--robot", "1", "--decision", "99"], "robot 1 has 8 decisions (0–7)"),
        (&["--robot", "2"], "--at"),
    ];
    for (args, says) in cases {
        let mut all = vec!["explain", f];
        all.extend_from_slice(args);
        let o = run(&all);
        assert_eq!(o.status.code(), Some(2), "{args:?}");
        let err = stderr(&o);
        assert!(err.contains(says), "{args:?}: {err}");
        if !says.starts_with("--") {
            assert_eq!(err.lines().count(), 1, "{args:?}: {err}");
            assert!(err.contains(f), "{args:?} names the file: {err}");
        }
    }
    let o = run(&["explain", f, "--robot", "1", "--at", "1", "--decision", "1"]);
    assert_eq!(o.status.code(), Some(2), "--at and --decision together");
}
