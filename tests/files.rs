//! End-to-end tests of output files and stdout (hardening issue §4, "Files: never
//! overwritten, never corrupt, always named"): the real binary, signals sent with `kill`.

use crate::common;
use common::*;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};

/// The longest run allowed (an hour simulated, many seconds of work): the test ends it
/// with a signal long before.
const ENDLESS: [&str; 2] = ["--set", "run.duration=3600"];

fn spawn(args: &[&str]) -> Child {
    formlog().args(args).stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().expect("formlog starts")
}

/// Waits until `child` has created `path` (it then has its signal handler installed: that
/// is done before any output is opened). Panics if the child ends first.
fn wait_for(child: &mut Child, path: &Path) {
    // A safety net against a hung test, not a timing assertion.
    for _ in 0..60_000 {
        if path.exists() {
            return;
        }
        if let Some(status) = child.try_wait().unwrap() {
            panic!("formlog ended ({status}) before creating {}", path.display());
        }
        std::thread::sleep(std::time::Duration::from_millis(1));
    }
    panic!("{} never appeared", path.display());
}

fn kill(child: &Child, signal: &str) {
    let ok = Command::new("kill").args([signal, &child.id().to_string()]).status().unwrap();
    assert!(ok.success(), "kill {signal}");
}

/// Freezes `child`, queues `signal`, and lets it go on: the signal is handled before the
/// child can get any further with its work.
fn signal_now(child: &Child, signal: &str) {
    kill(child, "-STOP");
    kill(child, signal);
    kill(child, "-CONT");
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// Every `*.partial` file in `dir`.
fn partials(dir: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.to_string_lossy().ends_with(".partial"))
        .collect();
    v.sort();
    v
}

fn one_line(o: &Output) -> String {
    let err = stderr(o);
    assert_eq!(err.lines().count(), 1, "one line expected: {err:?}");
    err
}

#[test]
fn a_target_that_appears_while_record_runs_is_not_replaced() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run.mcap");
    let partial = dir.path().join("run.mcap.partial");
    let mut child = spawn(&[&["record", "--out", s(&out)][..], &ENDLESS].concat());
    wait_for(&mut child, &partial);
    std::fs::write(&out, "precious").unwrap();
    signal_now(&child, "-INT");
    let o = child.wait_with_output().unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let err = stderr(&o);
    assert!(err.contains(&format!("{}: appeared while formlog was writing it", out.display())), "{err}");
    assert_eq!(std::fs::read(&out).unwrap(), b"precious");
    // The finished recording is kept under its partial name, valid and ended early.
    let info = json(&run(&["info", s(&partial), "--json"]));
    assert_eq!(info["interrupted"], true);
}

#[test]
fn two_force_writers_of_one_output_one_wins_the_other_names_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("same.mcap");
    let partial = dir.path().join("same.mcap.partial");
    let mut first = spawn(&[&["record", "--force", "--out", s(&out)][..], &ENDLESS].concat());
    wait_for(&mut first, &partial);
    let second = run(&["record", "--force", "--out", s(&out), "--set", "run.duration=2"]);
    assert_eq!(second.status.code(), Some(2), "{}", stderr(&second));
    let err = one_line(&second);
    assert!(err.contains(&format!("{}: another formlog process is writing", partial.display())), "{err}");
    assert!(!out.exists(), "the loser wrote nothing");
    signal_now(&first, "-INT");
    let o = first.wait_with_output().unwrap();
    assert_eq!(o.status.code(), Some(130), "{}", stderr(&o));
    let info = json(&run(&["info", s(&out), "--json"]));
    assert_eq!((&info["complete"], &info["interrupted"]), (&true.into(), &true.into()));
    assert!(partials(dir.path()).is_empty());
}

#[test]
fn replay_refuses_to_overwrite_its_own_source() {
    let dir = tempfile::tempdir().unwrap();
    let src = record(dir.path(), "src.mcap", &["--set", "run.duration=2"]);
    let before = std::fs::read(&src).unwrap();
    for extra in [&["--strategy", "periodic"][..], &[]] {
        let o = run(&[&["replay", s(&src), "--out", s(&src), "--force"][..], extra].concat());
        assert_eq!(o.status.code(), Some(2), "{extra:?}: {}", stderr(&o));
        let err = one_line(&o);
        assert!(err.contains(&format!("--out {}: would overwrite the input", src.display())), "{err}");
        assert_eq!(std::fs::read(&src).unwrap(), before, "{extra:?}");
    }
    assert!(partials(dir.path()).is_empty());
}

/// Runs formlog under a file-size limit of a few kB.
fn limited(args: &[&str]) -> Output {
    Command::new("sh")
        .arg("-c")
        .arg("ulimit -f 16 && exec \"$0\" \"$@\"")
        .arg(env!("CARGO_BIN_EXE_formlog"))
        .args(args)
        .output()
        .unwrap()
}

#[test]
fn a_file_size_limit_names_the_output_and_the_os_reason_and_keeps_only_a_recording_s_partial() {
    let dir = tempfile::tempdir().unwrap();
    let src = record(dir.path(), "src.mcap", &["--set", "run.duration=5"]);
    let out = dir.path().join("out.mcap");
    let partial = dir.path().join("out.mcap.partial");
    let figs = dir.path().join("figs");
    // A run recorded (record, replay --out) keeps what it wrote for `formlog recover`; a
    // recovery and the figures are made again from their input, and leave nothing.
    let cases: [(Vec<&str>, PathBuf, bool); 4] = [
        (vec!["record", "--out", s(&out), "--set", "run.duration=5"], partial.clone(), true),
        (vec!["replay", s(&src), "--out", s(&out)], partial.clone(), true),
        (vec!["recover", s(&src), "--out", s(&out)], out.clone(), false),
        (vec!["plot", s(&src), "--out", s(&figs)], figs.join("trajectories.svg"), false),
    ];
    for (args, named, kept) in cases {
        let o = limited(&args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        let err = one_line(&o);
        assert!(err.starts_with(&format!("formlog: {}: cannot write", named.display())), "{args:?}: {err}");
        assert!(err.contains("File too large"), "{args:?}: {err}");
        assert!(!err.contains("I/O error from writing"), "{args:?}: {err}");
        assert!(!out.exists(), "{args:?}");
        if kept {
            assert_eq!(partials(dir.path()), std::slice::from_ref(&partial), "{args:?}");
            assert!(
                err.trim_end().ends_with(&format!(
                    "`formlog recover {} --out {}` salvages it to its last whole chunk",
                    partial.display(),
                    out.display()
                )),
                "{args:?}: {err}"
            );
            std::fs::remove_file(&partial).unwrap();
        }
        assert!(partials(dir.path()).is_empty(), "{args:?}");
        if figs.exists() {
            assert!(partials(&figs).is_empty(), "{args:?}: {:?}", partials(&figs));
        }
    }
}

#[test]
fn an_io_error_is_one_line_naming_the_file_with_each_cause_once() {
    let dir = tempfile::tempdir().unwrap();
    // Written on the recorder's thread: the file, what failed, the OS reason.
    let out = dir.path().join("out.mcap");
    let o = limited(&["record", "--out", s(&out), "--set", "run.duration=5"]);
    assert_eq!(o.status.code(), Some(2));
    let partial = dir.path().join("out.mcap.partial");
    assert_eq!(
        stderr(&o),
        format!(
            "formlog: {p}: cannot write: File too large (os error 27); the recording so far is kept in \
                {p}: `formlog recover {p} --out {o}` salvages it to its last whole chunk\n",
            p = partial.display(),
            o = out.display()
        )
    );
    // Read: the file and the OS reason.
    let missing = dir.path().join("missing.mcap");
    let o = run(&["info", s(&missing)]);
    assert_eq!(o.status.code(), Some(2));
    assert_eq!(
        stderr(&o),
        format!("formlog: {}: No such file or directory (os error 2)\n", missing.display())
    );
}

#[test]
fn sigterm_and_sighup_during_record_finish_the_file_as_ctrl_c_does() {
    let dir = tempfile::tempdir().unwrap();
    for signal in ["-TERM", "-HUP", "-INT"] {
        let out = dir.path().join(format!("run{signal}.mcap"));
        let mut child = spawn(&[&["record", "--out", s(&out)][..], &ENDLESS].concat());
        wait_for(&mut child, &dir.path().join(format!("run{signal}.mcap.partial")));
        kill(&child, signal);
        let o = child.wait_with_output().unwrap();
        assert_eq!(o.status.code(), Some(130), "{signal}: {}", stderr(&o));
        let info = json(&run(&["info", s(&out), "--json"]));
        assert_eq!((&info["complete"], &info["interrupted"]), (&true.into(), &true.into()), "{signal}");
        assert!(partials(dir.path()).is_empty(), "{signal}");
    }
}

#[test]
fn ctrl_c_during_replay_or_recover_out_leaves_no_partial() {
    let dir = tempfile::tempdir().unwrap();
    let src = record(dir.path(), "src.mcap", &["--set", "run.duration=120"]);
    let out = dir.path().join("out.mcap");
    let partial = dir.path().join("out.mcap.partial");
    for verb in ["replay", "recover"] {
        let mut child = spawn(&[verb, s(&src), "--out", s(&out)]);
        wait_for(&mut child, &partial);
        signal_now(&child, "-INT");
        let o = child.wait_with_output().unwrap();
        assert_eq!(o.status.code(), Some(130), "{verb}: {}", stderr(&o));
        assert!(stderr(&o).contains(&format!("removed the unfinished {}", partial.display())), "{verb}");
        assert!(!out.exists() && partials(dir.path()).is_empty(), "{verb}");
        // Nothing blocks the next run.
        let again = run(&[verb, s(&src), "--out", s(&out)]);
        assert_eq!(again.status.code(), Some(0), "{verb}: {}", stderr(&again));
        std::fs::remove_file(&out).unwrap();
    }
}

/// The verbs that print to stdout, on a short recording.
fn printing_verbs(src: &Path, out: &Path) -> Vec<Vec<String>> {
    let (src, out) = (s(src).to_string(), s(out).to_string());
    let v = |a: &[&str]| a.iter().map(|x| x.to_string()).collect::<Vec<_>>();
    vec![
        v(&["info", &src]),
        v(&["info", &src, "--json"]),
        v(&["cat", &src]),
        v(&["replay", &src]),
        v(&["replay", &src, "--json"]),
        v(&["diff", &src, &src]),
        v(&["compare", "--set", "run.duration=2"]),
        v(&["scenario", "show", "paper-lab"]),
        v(&["recover", &src, "--out", &out, "--force"]),
    ]
}

#[test]
fn a_full_stdout_is_one_error_line_and_exit_2() {
    let dir = tempfile::tempdir().unwrap();
    let src = record(dir.path(), "src.mcap", &["--set", "run.duration=2"]);
    for args in printing_verbs(&src, &dir.path().join("fixed.mcap")) {
        let full = std::fs::OpenOptions::new().write(true).open("/dev/full").unwrap();
        let o = formlog().args(&args).stdout(full).output().unwrap();
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        assert_eq!(stderr(&o), "formlog: stdout: No space left on device (os error 28)\n", "{args:?}");
    }
}

#[test]
fn a_closed_pipe_ends_quietly() {
    let dir = tempfile::tempdir().unwrap();
    let src = record(dir.path(), "src.mcap", &["--set", "run.duration=2"]);
    for args in printing_verbs(&src, &dir.path().join("fixed.mcap")) {
        // The reading end is closed before formlog starts: its first write fails.
        let (reader, writer) = std::io::pipe().unwrap();
        drop(reader);
        let o = formlog().args(&args).stdout(writer).output().unwrap();
        assert_eq!(o.status.code(), Some(0), "{args:?}: {}", stderr(&o));
        assert_eq!(stderr(&o), "", "{args:?}");
    }
}
