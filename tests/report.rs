//! `formlog report`: the HTML page itself, without a browser (bench/report_browser.sh renders
//! it in headless Chromium). Self-contained (nothing fetched), every figure inline, each
//! run's metadata and metrics, and a timeline whose data parses and matches the decisions.

use crate::common;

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

/// A recording with more timeline marks than the report holds is refused before any work,
/// with the counts: decisions × robots each updates.
#[test]
fn report_refuses_more_marks_than_its_limit() {
    use formlog_core::config::limits::MAX_REPORT_MARKS;
    let dir = tempfile::tempdir().unwrap();
    let src = golden("lab-centralized.mcap");
    let bytes = std::fs::read(&src).unwrap();
    let big = dir.path().join("big.mcap");
    let mut w = mcap::Writer::new(std::io::BufWriter::new(std::fs::File::create(&big).unwrap())).unwrap();
    for rec in mcap::read::ChunkFlattener::new(&bytes).unwrap() {
        if let mcap::records::Record::Metadata(m) = rec.unwrap() {
            w.write_metadata(&m).unwrap();
        }
    }
    // Centralized: every decision updates the three robots, so this many decisions is one
    // mark over the limit.
    let decisions = MAX_REPORT_MARKS / 3 + 1;
    let schema = w
        .add_schema(formlog_schemas::MessageKind::TriggerDecision.schema_name(), "jsonschema", b"{}")
        .unwrap();
    let ch = w.add_channel(schema, "/centre/trigger", "json", &Default::default()).unwrap();
    for k in 0..decisions {
        let h =
            mcap::records::MessageHeader { channel_id: ch, sequence: k as u32, log_time: k, publish_time: k };
        w.write_to_known_channel(&h, b"{}").unwrap();
    }
    w.finish().unwrap();
    drop(w);
    let out = dir.path().join("r.html");
    let o = run(&["report", big.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    let err = stderr(&o);
    let marks = decisions * 3;
    assert!(
        err.contains(&format!("{decisions} trigger decisions of 3 robot(s) make {marks} timeline marks")),
        "{err}"
    );
    assert!(err.contains(&format!("at most {MAX_REPORT_MARKS}")), "{err}");
    assert_eq!(err.lines().count(), 1);
    assert!(!out.exists());
}

/// The figures of `formlog plot` (issue 13): no raw TeX, V in m² from the true pose, the
/// thresholds V0 and V0/N, the first-2-s zoom, legend entries for the 13 s markers, the
/// periodic intervals in words, and colour = strategy in Fig. 5 for a single run too.
#[test]
fn figures_read_like_the_papers() {
    let dir = tempfile::tempdir().unwrap();
    let svg = |log: &str, name: &str| {
        let figs = dir.path().join(log);
        let o = run(&["plot", golden(log).to_str().unwrap(), "--out", figs.to_str().unwrap(), "--force"]);
        assert!(o.status.success(), "{}", stderr(&o));
        std::fs::read_to_string(figs.join(name)).unwrap()
    };
    let info = common::json(&run(&["info", golden("lab-periodic.mcap").to_str().unwrap(), "--json"]));
    let scenario = &info["run"]["scenario"];
    let v0 = scenario["controller"]["v0"].as_f64().unwrap();
    let delta_ms = scenario["run"]["delta"].as_f64().unwrap() * 1e3;
    let updates = decisions(&golden("lab-periodic.mcap")).len();
    let lyap = svg("lab-periodic.mcap", "lyapunov.svg");
    // The golden logs' V0 is the paper's 10⁻⁴: powers of ten as superscripts, V0/3 to 2 digits.
    assert_eq!(v0, 1e-4);
    assert!(lyap.contains("\nV₀ = 10⁻⁴ (26)\n"), "V0 line");
    assert!(lyap.contains("\nV₀/N = 3.3×10⁻⁵ (27)\n"), "V0/N line");
    // One legend for the two Lyapunov panels (the whole run and the zoom), between them, so
    // it covers neither's curves nor thresholds; log ticks as 10⁻ⁿ.
    assert_eq!(lyap.matches("\nV formation (10)\n").count(), 1);
    let ticks: Vec<String> = common::svg::texts(&lyap).into_iter().map(|t| t.text).collect();
    assert!(ticks.iter().any(|t| t.starts_with("10⁻")), "{ticks:?}");
    assert!(lyap.contains("zoom: first 2 s"));
    assert!(lyap.contains("of the true pose"));
    assert!(lyap.contains("[m²]"));
    assert!(
        lyap.contains(&format!("periodic: tₖ₊₁ − tₖ = Δ = {delta_ms} ms at each of the {updates} updates"))
    );
    let traj = svg("lab-periodic.mcap", "trajectories.svg");
    assert!(traj.contains("robot every 13 s") && traj.contains("reference every 13 s"));
    for log in ["lab-periodic.mcap", "lab-decentralized.mcap"] {
        for name in ["trajectories.svg", "velocities.svg", "lyapunov.svg"] {
            let s = svg(log, name);
            assert!(!s.contains("_{") && !s.contains("dimensionless"), "{log} {name}");
            common::svg::assert_legible(&s, &format!("{log} {name}"));
        }
    }
    // Decentralized is red, the reference green; no robot colour (R1 blue) in Fig. 5.
    let vel = svg("lab-decentralized.mcap", "velocities.svg");
    assert!(vel.contains("stroke=\"#FF0000\"") && vel.contains("stroke=\"#009600\""));
    assert!(!vel.contains("stroke=\"#0000FF\""));
}

/// The figures of `compare --plot` (three strategies side by side) pass the same checks:
/// text of 11 px or more, no negative zero, no `1e-4`, a legend beside every Lyapunov panel.
#[test]
fn compared_figures_are_legible_with_a_legend_beside_every_lyapunov_panel() {
    let dir = tempfile::tempdir().unwrap();
    let figs = dir.path().join("cmp");
    let o = run(&[
        "compare",
        "--scenario",
        "paper-sim",
        "--set",
        "run.duration=4",
        "--plot",
        figs.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    for name in ["trajectories.svg", "velocities.svg", "lyapunov.svg"] {
        let s = std::fs::read_to_string(figs.join(name)).unwrap();
        common::svg::assert_legible(&s, name);
        if name == "lyapunov.svg" {
            // Three strategies, one legend for the two Lyapunov panels of each.
            assert_eq!(s.matches("\nV formation (10)\n").count(), 3);
        }
    }
}

/// The report's figures and timelines scale to the page: each SVG keeps a viewBox, and the
/// style lets none be wider than its column, so a 1280 px window needs no horizontal
/// scroll (bench/report_browser.sh measures it in Chromium).
#[test]
fn report_figures_scale_to_the_page() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (golden("lab-centralized.mcap"), golden("lab-decentralized.mcap"));
    let html = report(&[&a, &b], &dir.path().join("report.html"));
    let svgs = between(&html, "<svg", ">");
    assert_eq!(svgs.len(), 3 + 2, "three figures and two timelines");
    for tag in &svgs {
        assert!(tag.contains(" viewBox=\"0 0 "), "<svg{tag}> has no viewBox");
    }
    let style = between(&html, "<style>", "</style>")[0];
    assert!(style.contains("figure svg,svg.timeline{display:block;max-width:100%;height:auto}"), "{style}");
    for (name, fig) in ["trajectories.svg", "velocities.svg", "lyapunov.svg"]
        .iter()
        .map(|n| (n, between(&html, &format!("<figure id=\"fig-{n}\">"), "</figure>")[0]))
    {
        common::svg::assert_legible(fig, name);
    }
}
