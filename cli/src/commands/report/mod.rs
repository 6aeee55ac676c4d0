//! `formlog report`: one self-contained HTML page for a recording or an A/B set — each run's
//! metadata and scenario, the Table 1 metrics, the figures inline, and the trigger decisions
//! as a timeline whose marks show their `explain` summary on hover and in full on click.
//! The page loads nothing: styles, figures (inline SVG), data (JSON) and script are in it.

mod calibration;
mod summary;

use crate::cli::ReportArgs;
use crate::exit::{Code, InputError};
use formlog_core::analysis::reason_name;
use formlog_core::analysis::RunMetrics;
use formlog_core::analysis::{self, Explanation};
use formlog_core::config::limits::MAX_REPORT_MARKS;
use formlog_core::recording::{inspect, Inspection};
use formlog_core::recording::{source, Source, WorldKind};
use serde_json::json;
use std::fmt::Write as _;
use std::io::Write as _;
use std::path::{Path, PathBuf};

/// One recording, read.
struct Run {
    file: PathBuf,
    src: Source,
    inspection: Inspection,
    decisions: Vec<Vec<Explanation>>,
    /// A field recording's calibration section; `None` for a simulation.
    calibration: Option<String>,
}

/// Runs the verb.
pub(crate) fn run(a: ReportArgs) -> anyhow::Result<Code> {
    let mut runs = Vec::new();
    for file in &a.files {
        runs.push(read(file)?);
    }
    let mut plots = Vec::new();
    for r in &runs {
        plots.push(super::plot::read(&r.file)?);
    }
    let figures = crate::plot::render(&plots)?;
    let html = page(&runs, &figures);
    let (partial, mut out) = crate::files::PartialOutput::create(&a.out, a.force)?;
    out.write_all(html.as_bytes()).map_err(|e| anyhow::anyhow!("{}: cannot write: {e}", a.out.display()))?;
    partial.commit(out)?;
    crate::outln!("{}", a.out.display())?;
    Ok(Code::Ok)
}

/// Reads a recording, refusing one with more timeline marks than the report holds before
/// any work (the summary has the decision count; each updates a whole group).
fn read(file: &Path) -> anyhow::Result<Run> {
    let src = source(file)?;
    let inspection = inspect(file)?;
    let count = inspection.topics.iter().find(|t| t.topic == "/centre/trigger").map_or(0, |t| t.count);
    let robots = src.config.robots.len();
    let group = robots / src.strategy.groups(robots).len().max(1);
    let marks = count * group as u64;
    if marks > MAX_REPORT_MARKS {
        return Err(InputError(format!(
            "{}: {count} trigger decisions of {group} robot(s) make {marks} timeline marks; report draws at \
             most {MAX_REPORT_MARKS} (the report mark limit): cut the recording, or explain single \
             decisions with `formlog explain`",
            file.display()
        ))
        .into());
    }
    let decisions = analysis::explain_all(file, &src.config)?;
    // Only a captured or imported run has a world to fit; a simulation's is its scenario,
    // an emulator's truth file is the truth itself.
    let calibration = match src.run.world {
        WorldKind::Field | WorldKind::Imported => {
            Some(calibration::section(&src, inspection.metrics.as_ref())?)
        }
        WorldKind::Simulation | WorldKind::Emulation => None,
    };
    Ok(Run { file: file.to_path_buf(), src, inspection, decisions, calibration })
}

/// Escapes text for HTML.
pub(super) fn esc(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;")
}

/// An SVG figure of plotters made fit to inline: the namespace attribute (a name, never
/// fetched) is left out, as inline SVG in HTML needs none.
fn inline_svg(svg: &str) -> String {
    svg.replace(" xmlns=\"http://www.w3.org/2000/svg\"", "")
}

/// The page's styles. Figures and timelines keep their viewBox and scale down to the
/// column (never wider than drawn), so the page has no horizontal scroll at 1280 px.
const STYLE: &str = "body{font:14px/1.4 sans-serif;margin:24px auto;padding:0 \
    16px;max-width:1540px;color:#222}\
h1{font-size:22px}h2{font-size:18px;border-bottom:1px solid #ccc;margin-top:32px}\
table{border-collapse:collapse;margin:8px 0}td,th{border:1px solid #ccc;padding:3px 8px;text-align:right}\
th{background:#f2f2f2}td.l,th.l{text-align:left}figure{margin:12px 0}figure \
svg,svg.timeline{display:block;max-width:100%;height:auto}\
figcaption{color:#555;font-size:13px}pre{background:#f7f7f7;padding:8px;overflow-x:auto;font-size:12px}\
.timeline rect{cursor:pointer}.timeline rect:hover{stroke:#000;stroke-width:1}\
.detail{min-height:120px;white-space:pre-wrap}.legend span{display:inline-block;margin-right:14px}\
.runs{display:flex;gap:32px;flex-wrap:wrap}.run{flex:1;min-width:420px}\
.legend i{display:inline-block;width:10px;height:10px;margin-right:4px;vertical-align:middle}\
p.untrusted{color:#a00;border-left:4px solid #a00;padding-left:8px}";

const SCRIPT: &str = "document.querySelectorAll('svg.timeline').forEach(function(svg){\
var data=JSON.parse(document.getElementById(svg.dataset.source).textContent);\
var out=document.getElementById(svg.dataset.detail);\
svg.addEventListener('click',function(ev){var i=ev.target.getAttribute('data-i');\
if(i===null)return;var d=data[Number(i)];out.textContent=d.explain.join('\\n\\n');});});";

/// Reason colours of the timeline.
fn reason_color(reason: &str) -> &'static str {
    match reason {
        "initial" => "#777777",
        "lyapunov" => "#1f77b4",
        "t_max" => "#2ca02c",
        "periodic" => "#9467bd",
        _ => "#d62728",
    }
}

fn page(runs: &[Run], figures: &[(&str, String)]) -> String {
    let names: Vec<String> = runs.iter().map(|r| file_name(&r.file)).collect();
    let mut h = String::new();
    let _ = write!(
        h,
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>formlog report — {}</title>\
         <style>{STYLE}</style></head><body>\n<h1>formlog report — {}</h1>\n",
        esc(&names.join(", ")),
        esc(&names.join(", "))
    );
    h += "<p>Self-triggered formation control (<i>Self-Triggered Formation Control of Nonholonomic \
        Robots</i>). \
          Equation numbers are the paper's.</p>\n";
    h += &summary_paragraph(runs, &names);
    h += "<div class=\"runs\">";
    for (i, r) in runs.iter().enumerate() {
        h += &run_section(i, r);
    }
    h += "</div>\n<h2>Trigger decisions</h2>\n<p>One mark per decision and robot, at t<sub>k</sub>, \
        coloured by \
          the reason of the update. Hover for a summary; click for the full <code>formlog explain</code> \
          (the first decision is shown).</p>\n";
    h += &legend();
    for (i, r) in runs.iter().enumerate() {
        h += &timeline(i, r);
    }
    h += "<h2>Figures</h2>\n";
    for (name, svg) in figures {
        let _ = writeln!(
            h,
            "<figure id=\"fig-{}\">{}<figcaption>{}</figcaption></figure>",
            esc(name),
            inline_svg(svg),
            caption(name)
        );
    }
    let _ = write!(h, "<script>{SCRIPT}</script>\n</body></html>\n");
    h
}

/// The summary line of an A/B set (which run did better, on which figure, by how much);
/// empty for one run or runs without metrics.
fn summary_paragraph(runs: &[Run], names: &[String]) -> String {
    let named: Vec<summary::Named> = runs
        .iter()
        .zip(names)
        .filter_map(|(r, name)| {
            let metrics = r.inspection.metrics.as_ref()?;
            Some(summary::Named { name, strategy: &r.src.run.strategy, metrics })
        })
        .collect();
    summary::summary(&named)
        .map_or(String::new(), |s| format!("<p class=\"summary\"><b>Summary.</b> {}</p>\n", esc(&s)))
}

fn file_name(p: &Path) -> String {
    p.file_name().map_or_else(|| p.display().to_string(), |n| n.to_string_lossy().into_owned())
}

fn caption(name: &str) -> &'static str {
    match name {
        "trajectories.svg" => "Fig. 4 — paths (solid) and references (dashed), markers every 13 s.",
        "velocities.svg" => "Fig. 5 — velocity commands per strategy against the reference (green).",
        _ => {
            "Fig. 6 — Lyapunov functions of the true pose with the thresholds, the first 2 s, \
            and inter-event times."
        }
    }
}

fn run_section(i: usize, r: &Run) -> String {
    let run = &r.src.run;
    let mut h =
        format!("<section class=\"run\"><h2 id=\"run-{i}\">{}</h2>\n<table>", esc(&file_name(&r.file)));
    let duration = match (r.inspection.start_ns, r.inspection.end_ns) {
        (Some(s), Some(e)) => format!("{:.2} s", (e - s) as f64 / 1e9),
        _ => "—".into(),
    };
    let rows = [
        ("strategy", run.strategy.clone()),
        ("world", run.world.name().to_string()),
        ("scenario", run.scenario_name.clone()),
        ("seed", run.seed.to_string()),
        ("duration", duration),
        ("messages", r.inspection.message_count.to_string()),
        ("format version", run.format_version.to_string()),
        ("formlog", run.formlog_version.clone()),
        (
            "complete",
            if r.inspection.end.is_some() { "yes" } else { "no (recorder did not finish)" }.to_string(),
        ),
    ];
    for (k, v) in rows {
        let _ = write!(h, "<tr><th class=\"l\">{k}</th><td class=\"l\">{}</td></tr>", esc(&v));
    }
    if let Some(p) = &run.provenance {
        let v = format!(
            "from a {} run (sha256 {}), overrides {:?}",
            p.source_strategy, p.source_sha256, p.overrides
        );
        let _ = write!(h, "<tr><th class=\"l\">provenance</th><td class=\"l\">{}</td></tr>", esc(&v));
    }
    h += "</table>\n";
    if let Some(m) = &r.inspection.metrics {
        h += &metrics_table(m);
    }
    if let Some(c) = &r.calibration {
        h += c;
    }
    let scenario = serde_json::to_string_pretty(&run.scenario).unwrap_or_default();
    let _ = writeln!(
        h,
        "<details><summary>Scenario (effective configuration)</summary><pre>{}</pre></details></section>",
        esc(&scenario)
    );
    h
}

/// Table 1's layout: updates and d_RMS per robot and for the formation, and the messages.
fn metrics_table(m: &RunMetrics) -> String {
    let mut h = String::from(
        "<table><tr><th class=\"l\"></th><th>updates</th><th>of which hold</th><th>d<sub>RMS</sub> [m]</th>\
         <th>d<sub>L2</sub> [m·√s]</th></tr>",
    );
    for r in &m.robots {
        let _ = write!(
            h,
            "<tr><th class=\"l\">R{}</th><td>{}</td><td>{}</td><td>{:.4}</td><td>{:.4}</td></tr>",
            r.id, r.updates, r.hold_updates, r.d_rms_m, r.d_l2_m
        );
    }
    let f = &m.formation;
    let _ = write!(
        h,
        "<tr><th class=\"l\">formation</th><td>{}</td><td></td><td>{:.4}</td><td>{:.4}</td></tr></table>\n\
         <p>Wireless messages {} (lost {}); updates without a fresh measurement {}; rejected inputs \
         {}.</p>\n",
        f.updates,
        f.d_rms_m,
        f.d_l2_m,
        m.wireless_messages,
        m.lost_messages,
        m.unmeasured_updates,
        m.rejected_inputs
    );
    h
}

fn legend() -> String {
    let mut h = String::from("<p class=\"legend\">");
    for r in ["initial", "lyapunov", "t_max", "periodic", "remeasure"] {
        let _ = write!(h, "<span><i style=\"background:{}\"></i>{r}</span>", reason_color(r));
    }
    h + "</p>\n"
}

/// A one-line summary of one robot's decision (the mark's hover text).
fn short(e: &Explanation) -> String {
    let d = &e.decision.logged;
    format!(
        "R{} t = {:.3} s: {}{}, v = {:.4} m/s, ω = {:.4} rad/s{}; next +{:.3} s ({})",
        e.robot_id,
        d.t_ns as f64 / 1e9,
        reason_name(d.reason),
        if d.measured { "" } else { ", not measured" },
        e.command.logged.v,
        e.command.logged.omega,
        if e.command.lost { ", command lost" } else { "" },
        e.why_next.interval_s,
        reason_name(d.next_reason)
    )
}

const TIMELINE_W: f64 = 1400.0;
const ROW_H: f64 = 22.0;
const LEFT: f64 = 40.0;

fn timeline(i: usize, r: &Run) -> String {
    let robots = r.src.config.robots.len();
    let end = r.inspection.end_ns.unwrap_or(1).max(1) as f64;
    let x = |t: u64| LEFT + (TIMELINE_W - LEFT - 10.0) * t as f64 / end;
    let height = ROW_H * robots as f64 + 24.0;
    let mut data = Vec::new();
    let mut marks = String::new();
    for group in &r.decisions {
        for e in group {
            let d = &e.decision.logged;
            let n = data.len();
            let y = ROW_H * e.robot_id.index() as f64 + 4.0;
            let w = (x(d.next_t_ns) - x(d.t_ns)).clamp(1.0, 6.0);
            let _ = write!(
                marks,
                "<rect data-i=\"{n}\" x=\"{:.2}\" y=\"{y}\" width=\"{w:.2}\" height=\"{}\" \
                    fill=\"{}\"><title>{}</title></rect>",
                x(d.t_ns),
                ROW_H - 8.0,
                reason_color(reason_name(d.reason)),
                esc(&short(e))
            );
            data.push(json!({
                "robot": e.robot_id.get(),
                "t_s": d.t_ns as f64 / 1e9,
                "next_t_s": d.next_t_ns as f64 / 1e9,
                "reason": reason_name(d.reason),
                "next_reason": reason_name(d.next_reason),
                "measured": d.measured,
                "explain": [super::explain::text(e)],
            }));
        }
    }
    let mut axis = String::new();
    for k in 0..robots {
        let _ = write!(
            axis,
            "<text x=\"4\" y=\"{}\" font-size=\"12\">R{}</text>",
            ROW_H * k as f64 + 17.0,
            k + 1
        );
    }
    let step = tick_step(end / 1e9);
    let mut t = 0.0;
    while t <= end / 1e9 {
        let _ = write!(
            axis,
            "<text x=\"{:.1}\" y=\"{}\" font-size=\"11\" text-anchor=\"middle\">{t} s</text>",
            x((t * 1e9) as u64),
            height - 4.0
        );
        t += step;
    }
    let json = serde_json::to_string(&data).expect("timeline serializes").replace("</", "<\\/");
    format!(
        "<h3>{name}</h3>\n<svg class=\"timeline\" id=\"timeline-{i}\" data-source=\"timeline-data-{i}\" \
         data-detail=\"detail-{i}\" width=\"{TIMELINE_W}\" height=\"{height}\" \
         viewBox=\"0 0 {TIMELINE_W} {height}\" role=\"img\">{axis}{marks}</svg>\n\
         <pre class=\"detail\" id=\"detail-{i}\">{first}</pre>\n\
         <script type=\"application/json\" id=\"timeline-data-{i}\">{json}</script>\n",
        name = esc(&file_name(&r.file)),
        first = r
            .decisions
            .first()
            .and_then(|g| g.first())
            .map_or(String::new(), |e| esc(&super::explain::text(e)))
    )
}

/// A round step for about ten time labels.
fn tick_step(span_s: f64) -> f64 {
    [0.5, 1.0, 2.0, 5.0, 10.0, 20.0, 50.0, 100.0, 200.0, 500.0]
        .into_iter()
        .find(|s| span_s / s <= 12.0)
        .unwrap_or(1000.0)
}
