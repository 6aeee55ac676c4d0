//! A new user's first hour (issue 38): the lines that confused one, made plain, each as the
//! binary prints it; `--help` pointing at what an installed binary can reach; the report's
//! summary line. Expected figures come from `formlog info` of the runs, not from the code
//! that prints them.

use crate::common;
use common::*;
use std::path::Path;

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

#[test]
fn importing_a_file_where_a_bag_directory_belongs_says_what_a_bag_is() {
    let dir = tempfile::tempdir().unwrap();
    let rec = record(dir.path(), "run.mcap", &["--set", "run.duration=2"]);
    let map = concat!(env!("CARGO_MANIFEST_DIR"), "/../fixtures/import-map.toml");
    let out = dir.path().join("imported.mcap");
    let err = refused(&["import", s(&rec), "--map", map, "--out", s(&out)]);
    assert_eq!(
        err,
        format!(
            "formlog: {}: a file, not a bag: a ROS 2 bag is a directory holding metadata.yaml and its \
                .mcap files \
             (as `formlog export --format ros2` writes one); give the directory\n",
            rec.display()
        )
    );
    assert!(!out.exists());
}

#[test]
fn a_misspelt_flag_shows_the_verbs_whole_usage_not_the_suggestion_as_required() {
    let o = run(&["compare", "--seeds", "7"]);
    assert_eq!(o.status.code(), Some(2));
    let err = stderr(&o);
    assert!(err.starts_with("error: unexpected argument '--seeds' found"), "{err}");
    assert!(err.contains("tip: a similar argument exists: '--seed'"), "{err}");
    // The same usage line as `compare --help` prints.
    let help = stdout(&run(&["compare", "--help"]));
    let usage = help.lines().find(|l| l.starts_with("Usage: ")).unwrap();
    assert_eq!(err.lines().filter(|l| l.starts_with("Usage: ")).collect::<Vec<_>>(), [usage], "{err}");
    assert_eq!(usage, "Usage: formlog compare [OPTIONS] [RECORDING]");
}

/// Every `formlog …` command `--help` names runs, with `VERB` as `compare`, and it names
/// no file an installed binary does not have.
#[test]
fn help_points_at_commands_an_installed_binary_has() {
    let help = stdout(&run(&["--help"]));
    let last = help.lines().last().unwrap();
    assert!(!help.contains(".md explains"), "{last}");
    let named: Vec<&str> = last.split('`').skip(1).step_by(2).filter(|c| c.starts_with("formlog ")).collect();
    assert!(named.len() >= 3, "{last}");
    for command in named {
        let args: Vec<&str> =
            command.split_whitespace().skip(1).map(|a| if a == "VERB" { "compare" } else { a }).collect();
        let o = run(&args);
        assert_eq!(o.status.code(), Some(0), "`{command}`: {}", stderr(&o));
        assert!(!stdout(&o).is_empty(), "`{command}` printed nothing");
    }
}

#[test]
fn a_sweep_names_alike_points_and_a_strategy_v0_does_not_change_plainly() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("v0");
    let o = run(&[
        "sweep",
        "--vary",
        "controller.v0=1e-5,1e-4",
        "--runs",
        "2",
        "--set",
        "run.duration=5",
        "--out",
        s(&out),
        "--max-d-rms",
        "10",
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let text = stdout(&o);
    // Periodic control ignores V0: its two points are one, said so, with its figures.
    let line = text.lines().filter(|l| l.starts_with("periodic ")).nth(1).unwrap_or_else(|| panic!("{text}"));
    assert!(line.contains("d_RMS ≤ 10 m at every point, all alike: "), "{line}");
    assert!(!line.contains("controller.v0="), "no point is singled out: {line}");
    assert!(
        text.ends_with("(a ± b: the average over the 2 runs of the point, and their standard deviation)\n"),
        "{text}"
    );
    assert!(!text.contains("alike)"), "{text}");
}

#[test]
fn the_report_says_which_run_did_better_on_which_figure_and_by_how_much() {
    let dir = tempfile::tempdir().unwrap();
    let set = ["--set", "run.duration=10"];
    let a = record(dir.path(), "a.mcap", &[&["--strategy", "periodic"][..], &set].concat());
    let b = record(dir.path(), "b.mcap", &[&["--strategy", "centralized"][..], &set].concat());
    let formation = |f: &Path| json(&run(&["info", s(f), "--json"]))["formation"].clone();
    let (fa, fb) = (formation(&a), formation(&b));
    let (ua, ub) = (fa["updates"].as_f64().unwrap(), fb["updates"].as_f64().unwrap());
    let (da, db) = (fa["d_rms_m"].as_f64().unwrap(), fb["d_rms_m"].as_f64().unwrap());
    assert!(ub < ua, "self-triggering updates less than every 10 ms: {ub} against {ua}");
    let html_of = |files: &[&Path]| {
        let out = dir.path().join("report.html");
        let mut args = vec!["report"];
        args.extend(files.iter().map(|f| s(f)));
        args.extend(["--out", s(&out), "--force"]);
        let o = run(&args);
        assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
        std::fs::read_to_string(&out).unwrap()
    };
    let html = html_of(&[&a, &b]);
    let start = html.find("<p class=\"summary\">").expect("a summary line");
    let line = &html[start..start + html[start..].find("</p>").unwrap()];
    let fewer = format!("{:.1} % fewer formation updates ({ub} against {ua})", (ua - ub) / ua * 100.0);
    assert!(line.contains(&fewer), "{fewer} in {line}");
    let (word, by) = if db < da { ("lower", (da - db) / da) } else { ("higher", (db - da) / da) };
    let d_rms = format!("a d_RMS {:.1} % {word} ({db:.3} m against {da:.3} m)", by * 100.0);
    assert!(line.contains(&d_rms), "{d_rms} in {line}");
    let verdict =
        if db <= da { "b.mcap (centralized) did better than a.mcap (periodic):" } else { ", a trade-off:" };
    assert!(line.contains(verdict), "{verdict} in {line}");
    assert!(line.contains("one run each: no interval"), "{line}");
    // One run: nothing to compare, no summary.
    assert!(!html_of(&[&a]).contains("class=\"summary\""));
}
