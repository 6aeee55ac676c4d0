//! Regression tests for the hardening issue, §2 "Inputs accepted without bound" and §3
//! "Numbers that overflow": every size that drives memory or time is refused before work
//! starts (command line, scenario file, a recording's scenario) with one line naming the
//! key, the value and the limit, exit 2, and no output left behind.

use crate::common;

use common::{record, rewrite, rewrite_keeping, run, stderr, stdout};
use serde_json::Value;
use std::path::Path;
use std::process::Output;

/// Asserts exit 2, empty stdout and exactly `line` on stderr.
fn assert_refused(o: &Output, line: &str) {
    assert_eq!(o.status.code(), Some(2), "stderr: {}", stderr(o));
    assert_eq!(stderr(o), format!("formlog: {line}\n"));
    assert_eq!(stdout(o), "", "nothing half-valid on stdout");
}

/// Asserts that neither `out` nor `out.partial` exists.
fn assert_no_output(out: &Path) {
    assert!(!out.exists(), "{} was left behind", out.display());
    let partial = format!("{}.partial", out.display());
    assert!(!Path::new(&partial).exists(), "{partial} was left behind");
}

#[test]
fn sizes_on_the_command_line_are_refused_before_work_starts() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("r.mcap");
    let out_s = out.to_str().unwrap();
    let cases: &[(&[&str], &str)] = &[
        (
            &["record", "--out", out_s, "--set", "run.duration=1e9"],
            "--set run.duration=1e9: must be at most 3600 s (the run length limit), got 1e9",
        ),
        (
            &["record", "--out", out_s, "--set", "run.delta=1e-6"],
            "--set run.delta=1e-6: must be at least 0.001 s (the finest grid), got 1e-6",
        ),
        (
            &["compare", "--set", "run.delta=1e-9"],
            "--set run.delta=1e-9: must be at least 0.001 s (the finest grid), got 1e-9",
        ),
        (
            &["compare", "--runs", "1000000000"],
            "--runs 1000000000: must be in 1..=100000 (the study runs \
            limit)",
        ),
        (
            &["compare", "--runs", "100000000000"],
            "--runs 100000000000: must be in 1..=100000 (the study runs limit)",
        ),
        (&["compare", "--runs", "0"], "--runs 0: must be in 1..=100000 (the study runs limit)"),
        // paper-lab: 65 s / 10 ms = 6500 instants × 3 robots = 19 500 per run;
        // 5000 runs × 3 strategies × 19 500 = 292 500 000 > 200 000 000.
        (
            &["compare", "--runs", "5000"],
            "--runs 5000: 5000 runs × 3 strategies × 19500 robot-instants = 292500000; at \
                most 200000000 (the study size limit); use fewer runs or a shorter run.duration",
        ),
    ];
    for (args, line) in cases {
        assert_refused(&run(args), line);
        assert_no_output(&out);
    }
}

#[test]
fn a_scenario_file_is_capped_before_parsing() {
    let dir = tempfile::tempdir().unwrap();
    let limit = "scenario file is larger than 1048576 bytes (the scenario size limit)";
    assert_refused(&run(&["compare", "--scenario", "/dev/zero"]), &format!("/dev/zero: {limit}"));

    // 2 MB of valid TOML (comments) is refused as well: the size, not the content.
    let big = dir.path().join("big.toml");
    std::fs::write(&big, "# padding\n".repeat(200_000)).unwrap();
    let big_s = big.to_str().unwrap();
    assert_refused(&run(&["compare", "--scenario", big_s]), &format!("{big_s}: {limit}"));

    // A FIFO fed without end: refused once the limit is passed, not read to the end.
    let fifo = dir.path().join("endless.toml");
    let made = std::process::Command::new("mkfifo").arg(&fifo).status().expect("mkfifo runs");
    assert!(made.success());
    let writer_path = fifo.clone();
    let writer = std::thread::spawn(move || {
        use std::io::Write;
        let mut f = std::fs::OpenOptions::new().write(true).open(writer_path).unwrap();
        // Ends when the reader closes the pipe (EPIPE).
        while f.write_all(&[b'#'; 4096]).is_ok() {}
    });
    let fifo_s = fifo.to_str().unwrap();
    assert_refused(&run(&["compare", "--scenario", fifo_s]), &format!("{fifo_s}: {limit}"));
    writer.join().unwrap();
}

/// A short recording whose `formlog.run` scenario was changed by `edit`.
fn doctored(dir: &Path, name: &str, edit: impl Fn(&mut Value)) -> std::path::PathBuf {
    let src = record(dir, "src.mcap", &["--set", "run.duration=2"]);
    let dst = dir.join(name);
    rewrite(
        &src,
        &dst,
        |_, _, _| {},
        |name, meta| {
            if name == "formlog.run" {
                let mut scenario: Value = serde_json::from_str(&meta["scenario"]).unwrap();
                edit(&mut scenario);
                meta.insert("scenario".into(), scenario.to_string());
            }
            true
        },
    );
    dst
}

#[test]
fn a_recordings_scenario_is_held_to_the_same_limits() {
    let dir = tempfile::tempdir().unwrap();
    let fine = doctored(dir.path(), "delta.mcap", |s| s["run"]["delta"] = 1e-9.into());
    let crowd = doctored(dir.path(), "crowd.mcap", |s| {
        let one = s["robots"][0].clone();
        s["robots"] = Value::Array(vec![one; 20_000]);
    });
    let out = dir.path().join("cf.mcap");
    for (file, problem) in [
        (&fine, "run.delta: must be at least 0.001 s (the finest grid), got 1e-9"),
        (&crowd, "robots: 20000 robots; at most 10 (the robots limit)"),
    ] {
        let f = file.to_str().unwrap();
        let o = run(&["replay", f, "--strategy", "periodic", "--out", out.to_str().unwrap()]);
        assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
        let err = stderr(&o);
        assert_eq!(err.lines().count(), 1, "{err}");
        assert!(err.starts_with(&format!("formlog: {f}")) && err.trim_end().ends_with(problem), "{err}");
        assert_no_output(&out);
        let o = run(&["compare", f]);
        assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
        assert!(stderr(&o).trim_end().ends_with(problem), "{}", stderr(&o));
        assert_eq!(stdout(&o), "");
    }
}

#[test]
fn overflowing_numbers_are_config_errors_and_leave_no_file() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("o.mcap");
    let out_s = out.to_str().unwrap();
    for (set, line) in [
        (
            "controller.kv=1e308",
            "--set controller.kv=1e308: must be at most 1000 1/s (the gain limit), got 1e308",
        ),
        (
            "world.noise_xy=1e160",
            "--set world.noise_xy=1e160: must be at most 100 m (the noise limit), got 1e160",
        ),
        ("path.speed=1e160", "--set path.speed=1e160: must be at most 100 m/s (the speed limit), got 1e160"),
    ] {
        assert_refused(&run(&["record", "--out", out_s, "--set", set]), line);
        assert_no_output(&out);
        // compare prints no NaN table and does not exit 0.
        assert_refused(&run(&["compare", "--set", set]), line);
    }
}

#[test]
fn set_errors_name_the_set_and_the_real_cause() {
    assert_refused(
        &run(&["compare", "--set", "controller.kv=abc"]),
        "--set controller.kv=abc: invalid type: string \"abc\", expected a number",
    );
    // 65 s is not a multiple of 3 ms: the --set of run.delta is the cause.
    assert_refused(
        &run(&["compare", "--set", "run.delta=0.003"]),
        "--set run.delta=0.003: run.duration: 65 s is off the Δ grid; allowed are multiples \
            of run.delta = 0.003 s",
    );
}

#[test]
fn radius_without_runs_is_an_error() {
    assert_refused(
        &run(&["compare", "--radius", "3"]),
        "--radius: only applies with --runs N (without it each run starts from the scenario's poses)",
    );
}

#[test]
fn every_u64_seed_is_accepted() {
    let dir = tempfile::tempdir().unwrap();
    let max = u64::MAX.to_string();
    let o = run(&["compare", "--seed", &max, "--set", "run.duration=1", "--json"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert_eq!(common::json(&o)["seed"].as_u64(), Some(u64::MAX));
    // Recorded, re-executed and resimulated with the same seed.
    let f = record(dir.path(), "max.mcap", &["--seed", &max, "--set", "run.duration=1"]);
    let f = f.to_str().unwrap();
    assert_eq!(run(&["replay", f]).status.code(), Some(0));
    let cf = dir.path().join("cf.mcap");
    let o = run(&["replay", f, "--strategy", "periodic", "--out", cf.to_str().unwrap(), "--json"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert_eq!(common::json(&o)["seed"].as_u64(), Some(u64::MAX));
}

#[test]
fn a_plot_of_an_absurd_pose_finishes() {
    let dir = tempfile::tempdir().unwrap();
    let src = record(dir.path(), "src.mcap", &["--set", "run.duration=2"]);
    let dst = dir.path().join("far.mcap");
    let mut edited = 0;
    rewrite_keeping(
        &src,
        &dst,
        |topic, log, v| {
            if topic == "/robot_1/truth" && log == 1_000_000_000 {
                v["pose"]["x"] = 1e155.into();
                edited += 1;
            }
            true
        },
        |_, _| true,
    );
    assert_eq!(edited, 1);
    let figs = dir.path().join("figs");
    let o = run(&["plot", dst.to_str().unwrap(), "--out", figs.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    for name in ["trajectories.svg", "velocities.svg", "lyapunov.svg"] {
        let svg = std::fs::read_to_string(figs.join(name)).unwrap();
        assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"), "{name}");
    }
}
