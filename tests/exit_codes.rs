//! The exit codes as documented: the table of README.md ("Exit codes"), read from the
//! README itself, and the exit-code paragraph of `formlog --help` must say the same thing,
//! and every case a row names is run through the binary with its exit code checked.
//!
//! Each row's verbs are the backquoted names in its text (`replay`, `golden check` …); a
//! row without one is checked on verbs that are not singled out anywhere. A documented
//! (code, verb) for which this file has no case fails the test, so a new row is never
//! skipped silently.

use crate::common;
use common::*;
use std::path::Path;
use std::process::{Command, Output, Stdio};
use std::time::Duration;

/// One row of the README's table.
#[derive(Debug)]
struct Row {
    code: i32,
    text: String,
    verbs: Vec<String>,
}

/// Every verb a row may single out, longest first (so `golden check` is not read as a
/// shorter name).
const VERBS: [&str; 7] = ["golden check", "recover", "replay", "record", "diff", "capture", "compare"];

/// The rows of the table under the README's "Exit codes" line.
fn readme_table() -> Vec<Row> {
    let readme = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../README.md")).unwrap();
    let start = readme.find("\nExit codes").expect("README.md has an `Exit codes` paragraph");
    let rows: Vec<Row> = readme[start..]
        .lines()
        .skip_while(|l| !l.starts_with('|'))
        .take_while(|l| l.starts_with('|'))
        .filter_map(|l| {
            let cells: Vec<&str> = l.trim_matches('|').split('|').map(str::trim).collect();
            let code = cells[0].parse().ok()?; // the header and the |---| line are not rows
            let text = cells[1..].join(" ");
            let verbs =
                VERBS.iter().filter(|v| text.contains(&format!("`{v}`"))).map(|v| v.to_string()).collect();
            Some(Row { code, text, verbs })
        })
        .collect();
    assert!(!rows.is_empty(), "no table rows after README.md's `Exit codes`");
    rows
}

/// The paragraph of `formlog --help` on exit codes, split at its top-level `;` into
/// (code, text) parts.
fn help_parts() -> Vec<(i32, String)> {
    let o = run(&["--help"]);
    assert_eq!(o.status.code(), Some(0));
    let help = stdout(&o);
    let at = help.find("Exit codes").expect("--help states the exit codes");
    let line = help[at..].lines().next().unwrap();
    let body = &line[line.find(':').unwrap() + 1..];
    let (mut parts, mut depth, mut from) = (Vec::new(), 0, 0);
    for (i, c) in body.char_indices() {
        match c {
            '(' => depth += 1,
            ')' => depth -= 1,
            ';' if depth == 0 => {
                parts.push(&body[from..i]);
                from = i + 1;
            }
            _ => {}
        }
    }
    parts.push(&body[from..]);
    parts
        .into_iter()
        .map(|p| {
            let p = p.trim();
            let (code, text) = p.split_once(' ').unwrap_or_else(|| panic!("--help part `{p}` has no code"));
            (
                code.parse().unwrap_or_else(|_| panic!("--help part `{p}` starts with no code")),
                text.to_string(),
            )
        })
        .collect()
}

#[test]
fn the_readme_table_and_help_state_the_same_codes_for_the_same_verbs() {
    let rows = readme_table();
    let codes: Vec<i32> = rows.iter().map(|r| r.code).collect();
    // The codes of cli/src/exit.rs's `Code`, in its order.
    assert_eq!(codes, [0, 1, 2, 3, 4, 5, 130], "README.md's table");
    let help = help_parts();
    assert_eq!(help.iter().map(|h| h.0).collect::<Vec<_>>(), codes, "--help against README.md: {help:?}");
    for (row, (_, text)) in rows.iter().zip(&help) {
        let in_help: Vec<String> =
            VERBS.iter().filter(|v| text.contains(*v)).map(|v| v.to_string()).collect();
        assert_eq!(in_help, row.verbs, "exit {}: --help `{text}`, README `{}`", row.code, row.text);
    }
    // 1 is reserved: no other verb, and the README says so.
    let one = &rows[1];
    assert!(one.text.contains("nothing else"), "{one:?}");
    assert_eq!(one.verbs, ["golden check", "replay", "diff"], "{one:?}");
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// Asserts `o` exited with `code`.
fn expect(o: &Output, code: i32, case: &str) {
    assert_eq!(o.status.code(), Some(code), "{case}: stdout {} stderr {}", stdout(o), stderr(o));
}

/// Asserts `o` is an input error: exit 2 and one line on stderr, prefixed `formlog: `,
/// naming `input`.
fn expect_input_error(o: &Output, input: &Path, case: &str) {
    expect(o, 2, case);
    let err = stderr(o);
    assert!(err.starts_with("formlog: ") && err.lines().count() == 1, "{case}: {err:?}");
    assert!(err.contains(s(input)), "{case}: names {}: {err}", input.display());
}

/// Waits (at most 30 s) until `child` has begun writing `partial`; fails if it ends first.
fn wait_for_partial(child: &mut std::process::Child, partial: &Path, case: &str) {
    let start = common::now();
    while !partial.exists() {
        assert!(start.elapsed() < Duration::from_secs(30), "{case}: no {} after 30 s", partial.display());
        if let Some(status) = child.try_wait().unwrap() {
            panic!("{case}: ended ({status}) before it began writing {}", partial.display());
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// A golden directory `dir` of one short entry.
fn golden_dir(dir: &Path) {
    let o = formlog()
        .args(["golden", "add", s(dir), "--name", "short", "--scenario", "paper-sim"])
        .args(["--strategy", "centralized", "--set", "run.duration=2", "--pins", "an exit-code case"])
        .env_remove("CI")
        .output()
        .unwrap();
    expect(&o, 0, "golden add");
}

/// Runs every case of one row (code, verb), in `dir`; `same` and `other` are two short
/// recordings of different strategies on the same world.
fn check(code: i32, verb: Option<&str>, dir: &Path, same: &Path, other: &Path) {
    let case = format!("exit {code} for {}", verb.unwrap_or("any verb"));
    match (code, verb) {
        (0, Some("replay")) => expect(&run(&["replay", s(same)]), 0, &case),
        (0, Some("diff")) => expect(&run(&["diff", s(same), s(same)]), 0, &case),
        (0, Some("golden check")) => {
            let g = dir.join("g0");
            golden_dir(&g);
            expect(&run(&["golden", "check", s(&g)]), 0, &case);
        }
        (0, Some("recover")) => {
            let o = run(&["recover", s(same), "--out", s(&dir.join("whole.mcap"))]);
            expect(&o, 0, &case);
            assert!(stdout(&o).contains("nothing lost"), "{case}: {}", stdout(&o));
        }
        (0, None) => expect(&run(&["info", s(same)]), 0, &case),
        (1, Some("replay")) => {
            // One measurement moved by 1 cm: the recording no longer re-executes to itself.
            let changed = dir.join("changed.mcap");
            let mut done = false;
            rewrite(
                same,
                &changed,
                |topic, _, v| {
                    if !done && topic.ends_with("/measurement") {
                        v["pose"]["x"] = (v["pose"]["x"].as_f64().unwrap() + 0.01).into();
                        done = true;
                    }
                },
                |_, _| true,
            );
            assert!(done, "{case}: the recording has a measurement");
            expect(&run(&["replay", s(&changed)]), 1, &case);
        }
        (1, Some("diff")) => expect(&run(&["diff", s(same), s(other)]), 1, &case),
        (1, Some("golden check")) => {
            let g = dir.join("g1");
            golden_dir(&g);
            // The golden recording replaced by another strategy's run: the check differs.
            std::fs::copy(other, g.join("short.mcap")).unwrap();
            expect(&run(&["golden", "check", s(&g)]), 1, &case);
        }
        (2, Some("recover")) => {
            // The first 100 bytes: the MCAP header, not one complete message.
            let stub = dir.join("stub.mcap");
            std::fs::write(&stub, &std::fs::read(same).unwrap()[..100]).unwrap();
            let out = dir.join("stub-fixed.mcap");
            expect_input_error(&run(&["recover", s(&stub), "--out", s(&out)]), &stub, &case);
            assert!(!out.exists(), "{case}: nothing salvaged, nothing written");
        }
        (2, None) => {
            // A usage error is clap's (with its usage lines), exit 2 all the same.
            let o = run(&["compare", "--no-such-flag"]);
            expect(&o, 2, "usage error");
            assert!(stderr(&o).starts_with("error: unexpected argument '--no-such-flag'"), "{}", stderr(&o));
            let missing = dir.join("missing.mcap");
            expect_input_error(&run(&["info", s(&missing)]), &missing, "input error");
        }
        (3, Some("recover")) => {
            let bytes = std::fs::read(same).unwrap();
            let cut = dir.join("cut.mcap");
            std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
            let o = run(&["recover", s(&cut), "--out", s(&dir.join("part.mcap"))]);
            expect(&o, 3, &case);
            // One plain line: how many of the file's bytes are lost, from where, and why.
            let out = stdout(&o);
            let half = bytes.len() / 2;
            let line =
                out.lines().find(|l| l.starts_with("lost: the last ")).unwrap_or_else(|| panic!("{out}"));
            let words: Vec<&str> = line.split(' ').collect();
            let (lost, at): (usize, usize) = (words[3].parse().unwrap(), words[10].parse().unwrap());
            assert_eq!(words[6], format!("{half}"), "{line}");
            assert!(lost > 0 && lost + at == half, "the lost bytes run from `at` to the end: {line}");
            assert!(line.contains("are an incomplete record: the file was cut short"), "{line}");
        }
        (4, Some("capture")) => {
            // A capture whose devices all die: the emulator killed a second into the run.
            let mut sets = free_ports();
            sets.push("run.duration=60".into());
            let mut emulator = formlog()
                .args(field_args("emulate", &sets, &[]))
                .stdout(Stdio::null())
                .stderr(Stdio::null())
                .spawn()
                .unwrap();
            let out = dir.join("lost.mcap");
            let mut child = formlog()
                .args(field_args("capture", &sets, &["--strategy", "centralized", "--out", s(&out)]))
                .stdout(Stdio::null())
                .stderr(Stdio::piped())
                .spawn()
                .unwrap();
            wait_for_partial(&mut child, &dir.join("lost.mcap.partial"), &case);
            std::thread::sleep(Duration::from_secs(1));
            emulator.kill().unwrap();
            let _ = emulator.wait();
            let o = child.wait_with_output().unwrap();
            expect(&o, 4, &case);
            let info = json(&run(&["info", s(&out), "--json"]));
            assert_eq!(info["complete"], true, "{case}: the recording is valid");
        }
        (5, Some(verb @ ("compare" | "replay"))) => {
            // A field recording whose world fails its checks: with --require-fit, 5, and the
            // prediction printed, marked; without it, 0.
            let pushed = pushed_capture(dir);
            let out = dir.join(format!("{verb}-cf.mcap"));
            let args: Vec<&str> = match verb {
                "compare" => vec!["compare", s(&pushed)],
                _ => vec!["replay", s(&pushed), "--strategy", "centralized", "--out", s(&out), "--force"],
            };
            expect(&run(&args), 0, &format!("{case} without --require-fit"));
            let o = run(&[&args[..], &["--require-fit"]].concat());
            expect(&o, 5, &case);
            assert!(
                stdout(&o).starts_with("UNTRUSTED PREDICTION")
                    || stdout(&o).contains("\nUNTRUSTED PREDICTION")
            );
        }
        (130, Some("record")) => {
            // A real-time record of 60 s, stopped by SIGINT as Ctrl-C stops it.
            let out = dir.join("stopped.mcap");
            let mut child = formlog()
                .args(["record", "--realtime", "--set", "run.duration=60", "--out", s(&out)])
                .stdout(Stdio::null())
                .stderr(Stdio::piped())
                .spawn()
                .unwrap();
            wait_for_partial(&mut child, &dir.join("stopped.mcap.partial"), &case);
            std::thread::sleep(Duration::from_millis(500));
            let killed = Command::new("kill").args(["-INT", &child.id().to_string()]).status().unwrap();
            assert!(killed.success());
            let o = child.wait_with_output().unwrap();
            expect(&o, 130, &case);
            // The file is valid and says it ends early.
            let info = json(&run(&["info", s(&out), "--json"]));
            assert_eq!((&info["complete"], &info["interrupted"]), (&true.into(), &true.into()), "{case}");
        }
        (130, None) => {
            // Another verb, stopped by SIGTERM mid-way: 130, and its unfinished results removed.
            let out = dir.join("stopped-sweep");
            let child = formlog()
                .args(["sweep", "--vary", "controller.v0=1e-5,1e-4,1e-3", "--runs", "200", "--out", s(&out)])
                .stdout(Stdio::null())
                .stderr(Stdio::piped())
                .spawn()
                .unwrap();
            // Well past the handlers' installation, far from the sweep's end (1800 runs of 65 s).
            std::thread::sleep(Duration::from_secs(1));
            let killed = Command::new("kill").args(["-TERM", &child.id().to_string()]).status().unwrap();
            assert!(killed.success());
            let o = child.wait_with_output().unwrap();
            expect(&o, 130, &case);
            assert!(!out.join("results.csv").exists(), "{case}: no results from an unfinished sweep");
        }
        _ => {
            panic!("README.md documents exit {code} for {verb:?}, which tests/exit_codes.rs has no case for")
        }
    }
}

#[test]
fn every_documented_case_exits_as_the_readme_says() {
    let dir = tempfile::tempdir().unwrap();
    let short = ["--scenario", "paper-sim", "--set", "run.duration=2"];
    let same = record(dir.path(), "centralized.mcap", &[&short[..], &["--strategy", "centralized"]].concat());
    let other = record(dir.path(), "periodic.mcap", &[&short[..], &["--strategy", "periodic"]].concat());
    for row in readme_table() {
        // The rows of 0, 2 and 130 speak of every verb, the verbs they name in particular.
        if row.verbs.is_empty() || [0, 2, 130].contains(&row.code) {
            check(row.code, None, dir.path(), &same, &other);
        }
        for verb in &row.verbs {
            check(row.code, Some(verb), dir.path(), &same, &other);
        }
    }
}
