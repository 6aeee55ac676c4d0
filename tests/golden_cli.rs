//! `formlog golden check | bless | add` as a user runs them (issue 15), on a golden
//! directory of short paper-sim runs made by `golden add` in a scratch directory.

use crate::common;
use common::*;
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Output;

/// Each entry: 1 s of paper-sim, so a check takes well under a second per entry.
const SHORT: &str = "run.duration=1";

fn golden(args: &[&str]) -> Output {
    // Tests may run under CI=true; only `bless_refuses_under_ci` wants it set.
    let mut all = vec!["golden"];
    all.extend_from_slice(args);
    formlog().args(&all).env_remove("CI").output().expect("formlog runs")
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// A golden directory with entries `a` (centralized) and `b` (decentralized).
fn two_entries(root: &Path) -> PathBuf {
    let dir = root.join("goldens");
    for (name, strategy) in [("a", "centralized"), ("b", "decentralized")] {
        let o = golden(&[
            "add",
            s(&dir),
            "--name",
            name,
            "--scenario",
            "paper-sim",
            "--strategy",
            strategy,
            "--set",
            SHORT,
            "--pins",
            "a short paper-sim run",
        ]);
        assert!(o.status.success(), "add {name}: {}", stderr(&o));
    }
    dir
}

fn code(o: &Output) -> Option<i32> {
    o.status.code()
}

/// The test cases of a JUnit file: (name, failure message, error message).
fn junit_cases(path: &Path) -> Vec<(String, Option<String>, Option<String>)> {
    let xml = std::fs::read_to_string(path).unwrap();
    let doc = roxmltree::Document::parse(&xml).unwrap_or_else(|e| panic!("not XML ({e}):\n{xml}"));
    let child = |n: roxmltree::Node, tag: &str| {
        n.children().find(|c| c.has_tag_name(tag)).map(|c| c.attribute("message").unwrap().to_string())
    };
    doc.descendants()
        .filter(|n| n.has_tag_name("testcase"))
        .map(|n| (n.attribute("name").unwrap().to_string(), child(n, "failure"), child(n, "error")))
        .collect()
}

#[test]
fn add_then_check_passes_and_add_records_what_record_records() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = two_entries(tmp.path());
    let manifest: toml::Table = std::fs::read_to_string(dir.join("golden.toml")).unwrap().parse().unwrap();
    let b = &manifest["golden"][1];
    assert_eq!(
        (b["name"].as_str(), b["scenario"].as_str(), b["strategy"].as_str(), b["set"][0].as_str()),
        (Some("b"), Some("paper-sim"), Some("decentralized"), Some(SHORT))
    );
    let o = golden(&["check", s(&dir)]);
    assert_eq!(code(&o), Some(0), "{}{}", stdout(&o), stderr(&o));
    let out = stdout(&o);
    assert!(
        out.contains("  ok     a\n")
            && out.contains("  ok     b\n")
            && out.contains("2 of 2 entries match, 0 differ"),
        "{out}"
    );
    let plain = record(
        tmp.path(),
        "plain.mcap",
        &["--scenario", "paper-sim", "--strategy", "decentralized", "--set", SHORT],
    );
    assert_eq!(std::fs::read(dir.join("b.mcap")).unwrap(), std::fs::read(plain).unwrap());
}

#[test]
fn a_scenario_file_is_kept_relative_to_the_golden_directory() {
    let tmp = tempfile::tempdir().unwrap();
    let scenarios = tmp.path().join("scenarios");
    std::fs::create_dir_all(&scenarios).unwrap();
    let file = scenarios.join("mine.toml");
    std::fs::write(&file, stdout(&run(&["scenario", "show", "paper-sim"]))).unwrap();
    let dir = tmp.path().join("goldens");
    let add_mine = || {
        let args = ["add", s(&dir), "--name", "mine", "--scenario", s(&file), "--strategy", "periodic"];
        golden(&[&args[..], &["--set", SHORT]].concat())
    };
    let o = add_mine();
    assert!(o.status.success(), "{}", stderr(&o));
    let text = std::fs::read_to_string(dir.join("golden.toml")).unwrap();
    assert!(text.contains("scenario = \"../scenarios/mine.toml\""), "{text}");
    // Checked from another working directory, the file is still found.
    let o = formlog().args(["golden", "check", "goldens"]).current_dir(tmp.path()).output().unwrap();
    assert_eq!(code(&o), Some(0), "{}{}", stdout(&o), stderr(&o));
    // Adding the same name again is refused, and the manifest is left as it was.
    let o = golden(&["add", s(&dir), "--name", "mine", "--scenario", "paper-sim", "--strategy", "periodic"]);
    assert_eq!(code(&o), Some(2));
    assert!(stderr(&o).contains("entry `mine`, key `name`: already an entry"), "{}", stderr(&o));
    assert_eq!(std::fs::read_to_string(dir.join("golden.toml")).unwrap(), text);
    // The very same entry again (a script run twice) succeeds and changes nothing.
    let recording = std::fs::read(dir.join("mine.mcap")).unwrap();
    let o = add_mine();
    assert_eq!(code(&o), Some(0), "{}", stderr(&o));
    assert!(stdout(&o).starts_with("mine is already in"), "{}", stdout(&o));
    assert_eq!(std::fs::read_to_string(dir.join("golden.toml")).unwrap(), text);
    assert_eq!(std::fs::read(dir.join("mine.mcap")).unwrap(), recording);
}

#[test]
fn a_tampered_golden_fails_with_its_name_and_first_divergence_and_junit_says_so() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = two_entries(tmp.path());
    let (b, tampered) = (dir.join("b.mcap"), tmp.path().join("b.mcap"));
    // The first command to R2 gets 0.5 m/s more in the golden recording.
    let (t, v) = messages(&b)
        .into_iter()
        .find(|(topic, ..)| topic == "/robot_2/cmd_vel")
        .map(|(_, t, raw)| (t, serde_json::from_slice::<Value>(&raw).unwrap()["v"].as_f64().unwrap()))
        .unwrap();
    let mut done = false;
    rewrite(
        &b,
        &tampered,
        |topic, _, m| {
            if topic == "/robot_2/cmd_vel" && !done {
                m["v"] = (v + 0.5).into();
                done = true;
            }
        },
        |_, _| true,
    );
    std::fs::rename(&tampered, &b).unwrap();
    let junit = tmp.path().join("report.xml");
    let o = golden(&["check", s(&dir), "--junit", s(&junit)]);
    assert_eq!(code(&o), Some(1), "{}{}", stdout(&o), stderr(&o));
    let expected = format!(
        "first divergence: /robot_2/cmd_vel #0 at {:.3} s ({t} ns), v: golden {} vs new {}",
        t as f64 / 1e9,
        serde_json::to_string(&(v + 0.5)).unwrap(),
        serde_json::to_string(&v).unwrap()
    );
    let out = stdout(&o);
    assert!(out.contains("  ok     a\n") && out.contains(&format!("  FAIL   b  {expected}\n")), "{out}");
    assert!(
        out.contains("messages that differ: /robot_2/cmd_vel (1 of ") && out.contains("golden bless"),
        "{out}"
    );
    assert_eq!(
        junit_cases(&junit),
        vec![("a".to_string(), None, None), ("b".to_string(), Some(expected), None)]
    );
}

#[test]
fn a_changed_schema_fails_though_every_message_matches() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = two_entries(tmp.path());
    let (a, drifted) = (dir.join("a.mcap"), tmp.path().join("a.mcap"));
    let edit = |v: &mut Value| v["properties"]["threshold"]["type"] = "string".into();
    rewrite_schemas(&a, &drifted, formlog_schemas::MessageKind::TriggerDecision.schema_name(), edit, None);
    std::fs::rename(&drifted, &a).unwrap();
    let o = golden(&["check", s(&dir), "--name", "a"]);
    assert_eq!(code(&o), Some(1), "{}{}", stdout(&o), stderr(&o));
    let out = stdout(&o);
    assert!(out.starts_with(&format!("golden check {}: 1 entry\n", dir.display())), "{out}");
    assert!(
        out.contains(
            "FAIL   a  schema difference: /centre/trigger content properties.threshold.type: \
            golden \"string\" vs new \"number\"\n"
        ),
        "{out}"
    );
}

#[test]
fn an_older_format_is_reported_plainly_and_bless_upgrades_it() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = two_entries(tmp.path());
    let (a, old) = (dir.join("a.mcap"), tmp.path().join("a.mcap"));
    rewrite(
        &a,
        &old,
        |_, _, _| {},
        |name, m| {
            if name == "formlog.run" {
                m.insert("format_version".into(), "2".into());
            }
            true
        },
    );
    std::fs::rename(&old, &a).unwrap();
    let o = golden(&["check", s(&dir)]);
    assert_eq!(code(&o), Some(1));
    let version = formlog_schemas_version();
    assert!(
        stdout(&o).contains(&format!(
            "FAIL   a  recorded by format 2; bless to upgrade (this build writes format {version})\n"
        )),
        "{}",
        stdout(&o)
    );
    let o = golden(&["bless", s(&dir)]);
    assert_eq!(code(&o), Some(0), "{}", stderr(&o));
    let out = stdout(&o);
    assert!(out.contains(&format!("  upgraded   a: from format 2 to format {version}\n")), "{out}");
    assert!(out.contains("  unchanged  b: byte for byte the same"), "{out}");
    assert_eq!(code(&golden(&["check", s(&dir)])), Some(0));
}

/// The format_version this build writes, as `info` reports it of a fresh recording.
fn formlog_schemas_version() -> u64 {
    let tmp = tempfile::tempdir().unwrap();
    let f = record(tmp.path(), "v.mcap", &["--scenario", "paper-sim", "--set", SHORT]);
    json(&run(&["info", s(&f), "--json"]))["run"]["format_version"].as_u64().unwrap()
}

#[test]
fn bless_refuses_under_ci_and_otherwise_prints_what_changed() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = two_entries(tmp.path());
    let (b, tampered) = (dir.join("b.mcap"), tmp.path().join("b.mcap"));
    rewrite(
        &b,
        &tampered,
        |topic, _, m| {
            if topic == "/robot_3/truth" {
                m["v"] = 9.0.into();
            }
        },
        |_, _| true,
    );
    std::fs::rename(&tampered, &b).unwrap();
    let before = std::fs::read(&b).unwrap();
    let o = formlog().args(["golden", "bless", s(&dir)]).env("CI", "true").output().unwrap();
    assert_eq!(code(&o), Some(2));
    assert_eq!(stderr(&o).lines().count(), 1, "{}", stderr(&o));
    assert!(stderr(&o).starts_with("formlog: golden bless: refused because CI is set"), "{}", stderr(&o));
    assert_eq!(std::fs::read(&b).unwrap(), before, "CI never writes");
    let o = golden(&["bless", s(&dir), "--name", "b"]);
    assert_eq!(code(&o), Some(0), "{}", stderr(&o));
    let out = stdout(&o);
    assert!(out.contains("  rewritten  b: old against new:\n") && out.contains("/robot_3/truth #0"), "{out}");
    assert!(out.contains("golden 9.0 vs new") && !out.contains("accept it"), "{out}");
    assert!(!out.contains(" a:"), "only the entry named: {out}");
    assert!(!dir.join("b.mcap.partial").exists());
    assert_eq!(code(&golden(&["check", s(&dir)])), Some(0));
}

#[test]
fn a_bad_manifest_exits_2_with_one_line_naming_the_entry_and_key() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = two_entries(tmp.path());
    let manifest = dir.join("golden.toml");
    let good = std::fs::read_to_string(&manifest).unwrap();
    let cases = [
        (good.replace("\"decentralized\"", "\"sometimes\""), "entry `b`, key `strategy`: unknown strategy"),
        (good.replace("run.duration=1", "run.duration=-1"), "entry `a`, key `set`: `run.duration=-1`"),
        (
            good.replace("name = \"b\"", "name = \"a\""),
            "entry `a`, key `name`: listed twice (entries #1 and #2)",
        ),
        (format!("{good}extra = 1\n"), "key `extra`: unknown key"),
    ];
    for (text, expected) in cases {
        std::fs::write(&manifest, &text).unwrap();
        let o = golden(&["check", s(&dir)]);
        let err = stderr(&o);
        assert_eq!((code(&o), err.lines().count(), stdout(&o).as_str()), (Some(2), 1, ""), "{err}");
        assert!(
            err.starts_with(&format!("formlog: {}: ", manifest.display())) && err.contains(expected),
            "{err}\n  expected: {expected}"
        );
    }
    std::fs::write(&manifest, &good).unwrap();
    let o = golden(&["check", s(&dir), "--name", "c"]);
    assert_eq!(code(&o), Some(2));
    assert!(stderr(&o).contains("--name c: no such entry; entries are a, b"), "{}", stderr(&o));
    let o = golden(&["check", s(&tmp.path().join("nowhere"))]);
    assert_eq!(code(&o), Some(2));
    assert!(stderr(&o).contains("golden.toml: no such file"), "{}", stderr(&o));
}

#[test]
fn a_missing_golden_recording_is_an_error_for_its_entry_only() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = two_entries(tmp.path());
    std::fs::remove_file(dir.join("a.mcap")).unwrap();
    let junit = tmp.path().join("report.xml");
    let o = golden(&["check", s(&dir), "--junit", s(&junit)]);
    assert_eq!(code(&o), Some(2));
    assert!(stdout(&o).contains("  ok     b\n"), "{}", stdout(&o));
    let err = stderr(&o);
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(
        err.contains("1 of 2 entries match, 0 differ, 1 could not be checked")
            && err.contains("a.mcap: no golden recording"),
        "{err}"
    );
    let cases = junit_cases(&junit);
    assert_eq!((cases[0].0.as_str(), cases[0].1.is_none()), ("a", true));
    assert!(cases[0].2.as_deref().unwrap().contains("no golden recording"), "{cases:?}");
    assert_eq!(cases[1], ("b".to_string(), None, None));
    // bless records it, and then all is well.
    let o = golden(&["bless", s(&dir), "--name", "a"]);
    assert!(stdout(&o).contains("  new        a: recorded"), "{}", stdout(&o));
    assert_eq!(code(&golden(&["check", s(&dir)])), Some(0));
}

#[test]
fn a_metadata_difference_alone_fails() {
    // paper-sim has no noise: another seed changes no message, only the run metadata.
    let tmp = tempfile::tempdir().unwrap();
    let dir = two_entries(tmp.path());
    let manifest = dir.join("golden.toml");
    let text = std::fs::read_to_string(&manifest).unwrap().replacen(
        "strategy = \"centralized\"\n",
        "strategy = \"centralized\"\nseed = 5\n",
        1,
    );
    std::fs::write(&manifest, text).unwrap();
    let o = golden(&["check", s(&dir)]);
    assert_eq!(code(&o), Some(1), "{}{}", stdout(&o), stderr(&o));
    let out = stdout(&o);
    assert!(out.contains("  FAIL   a  metadata difference: scenario.run.seed: golden 1 vs new 5\n"), "{out}");
    assert!(
        out.contains("  metadata difference: seed: golden 1 vs new 5\n") && out.contains("  ok     b\n"),
        "{out}"
    );
}
