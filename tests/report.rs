//! `formlog report`: the HTML page itself, without a browser (bench/report_browser.sh renders
//! it in headless Chromium). Self-contained (nothing fetched), every figure inline, each
//! run's metadata and metrics, and a timeline whose data parses and matches the decisions.

mod common;

use common::{run, stderr};
use serde_json::Value;
use std::path::{Path, PathBuf};

fn golden(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../fixtures/golden").join(name)
}

fn report(files: &[&Path], out: &Path) -> String {
    let mut args = vec!["report".to_string()];
    args.extend(files.iter().map(|f| f.to_str().unwrap().to_string()));
    args.extend(["--out".into(), out.to_str().unwrap().into()]);
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let o = run(&args);
    assert!(o.status.success(), "{}", stderr(&o));
    std::fs::read_to_string(out).unwrap()
}

/// The text between `start` and the next `end` after it, for every occurrence.
fn between<'a>(html: &'a str, start: &str, end: &str) -> Vec<&'a str> {
    html.match_indices(start)
        .map(|(i, _)| {
            let rest = &html[i + start.len()..];
            &rest[..rest.find(end).expect("closed")]
        })
        .collect()
}

/// Number of `/centre/trigger` decisions per robot of a recording, via `formlog cat`.
fn decisions(file: &Path) -> Vec<Value> {
    let o = run(&["cat", file.to_str().unwrap(), "--topic", "/centre/trigger"]);
    String::from_utf8(o.stdout)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str::<Value>(l).unwrap()["message"].clone())
        .collect()
}

#[test]
fn report_is_self_contained_with_figures_metrics_and_timeline() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (golden("lab-centralized.mcap"), golden("lab-decentralized.mcap"));
    let html = report(&[&a, &b], &dir.path().join("report.html"));
    assert!(html.starts_with("<!DOCTYPE html>"));
    // Nothing to fetch: no remote address, no src, no stylesheet link, no CSS url().
    for banned in ["http://", "https://", "src=", "<link", "@import", "url(", "<iframe", "<img"] {
        assert!(!html.contains(banned), "the page contains {banned}");
    }
    // The three figures, inline, each with its drawing.
    for name in ["trajectories.svg", "velocities.svg", "lyapunov.svg"] {
        let fig = between(&html, &format!("<figure id=\"fig-{name}\">"), "</figure>");
        assert_eq!(fig.len(), 1, "{name}");
        assert!(fig[0].starts_with("<svg") && fig[0].contains("</svg>"), "{name} is inline SVG");
        assert!(fig[0].contains("<polyline") || fig[0].contains("<path"), "{name} draws lines");
    }
    // Both runs with their strategy and Table 1 metrics (updates as `info` counts them).
    for (file, strategy) in [(&a, "centralized"), (&b, "decentralized")] {
        assert!(html.contains(&format!("<td class=\"l\">{strategy}</td>")));
        let info = common::json(&run(&["info", file.to_str().unwrap(), "--json"]));
        let formation = info["formation"]["updates"].as_u64().unwrap();
        assert!(html.contains(&format!("<th class=\"l\">formation</th><td>{formation}</td>")), "{strategy}");
    }
    // The timeline data parses and has one entry per decision and robot, in log order.
    let data = between(&html, "<script type=\"application/json\" id=\"timeline-data-", "</script>");
    assert_eq!(data.len(), 2);
    for (json, file) in data.iter().zip([&a, &b]) {
        let json = &json[json.find('>').unwrap() + 1..];
        let entries: Vec<Value> = serde_json::from_str(json).expect("timeline data is JSON");
        let logged = decisions(file);
        let expected: usize = logged.iter().map(|d| d["robot_ids"].as_array().unwrap().len()).sum();
        assert_eq!(entries.len(), expected);
        let first = &logged[0];
        assert_eq!(entries[0]["t_s"].as_f64(), Some(first["t_ns"].as_u64().unwrap() as f64 / 1e9));
        assert_eq!(entries[0]["reason"], "initial");
        for e in &entries {
            let text = e["explain"][0].as_str().unwrap();
            assert!(text.starts_with("decision") && text.contains("why next"), "{text}");
        }
    }
    // One mark per entry, each with its hover summary.
    let marks = html.matches("<rect data-i=").count();
    let titles = between(&html, "<rect data-i=", "</rect>").iter().filter(|m| m.contains("<title>R")).count();
    assert_eq!(marks, titles);
    assert!(marks > 0);
}

#[test]
fn report_refuses_an_existing_output_and_bad_inputs() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("r.html");
    std::fs::write(&out, "keep").unwrap();
    let g = golden("lab-centralized.mcap");
    let o = run(&["report", g.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert_eq!(std::fs::read_to_string(&out).unwrap(), "keep");
    let missing = dir.path().join("none.mcap");
    let o = run(&["report", missing.to_str().unwrap(), "--out", dir.path().join("x.html").to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("none.mcap"), "{}", stderr(&o));
    assert!(!dir.path().join("x.html").exists() && !dir.path().join("x.html.partial").exists());
}
