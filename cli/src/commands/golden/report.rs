//! What became of each entry, as text: one line for a list or a JUnit failure message, and
//! the details (what it pins, the first divergence, schema and metadata differences, the
//! metrics of the golden and the new run side by side).

use formlog_core::analysis::RunMetrics;
use formlog_core::analysis::{first_difference as first_json_difference, Tolerance};
use formlog_core::analysis::{DiffReport, MetadataDifference};
use formlog_core::golden::{Entry, Verdict};
use formlog_schemas::FORMAT_VERSION;
use serde_json::Value;
use std::path::Path;

/// One entry's result.
pub(crate) enum Outcome {
    /// Matches its golden recording.
    Pass,
    /// Differs: a one-line summary and the details.
    Fail {
        /// One line.
        summary: String,
        /// Several lines, each indented by two spaces.
        details: String,
    },
    /// Could not be checked (one line).
    Error(String),
}

impl Outcome {
    /// The outcome of checking `entry` of the golden directory `dir` (as the user gave it).
    pub(crate) fn of(dir: &Path, entry: &Entry, verdict: anyhow::Result<Verdict>) -> Outcome {
        let bless = format!("formlog golden bless {} --name {}", dir.display(), entry.name);
        match verdict {
            Ok(Verdict::Match) => Outcome::Pass,
            Ok(Verdict::Missing) => Outcome::Error(format!(
                "{}/{}.mcap: no golden recording; `{bless}` records it",
                dir.display(),
                entry.name
            )),
            Err(e) => Outcome::Error(crate::exit::one_line(&e)),
            Ok(v) => Outcome::Fail { summary: summary(&v), details: details(entry, &v, &bless) },
        }
    }
}

/// The verdict on one line.
pub(crate) fn summary(v: &Verdict) -> String {
    match v {
        Verdict::Match => "matches".into(),
        Verdict::Missing => "no golden recording".into(),
        Verdict::OtherFormat { found } => {
            format!(
                "recorded by format {found}; bless to upgrade (this build writes format {FORMAT_VERSION})"
            )
        }
        Verdict::Differs { report, .. } => first_difference(report),
    }
}

/// The first thing that differs: a message, else a schema, else a metadata key.
fn first_difference(r: &DiffReport) -> String {
    if let Some(d) = &r.first_divergence {
        let field = if d.field.is_empty() { "<message in one recording only>" } else { d.field.as_str() };
        return format!(
            "first divergence: {} #{} at {:.3} s ({} ns), {field}: golden {} vs new {}",
            d.topic,
            d.index,
            d.log_time_ns as f64 / 1e9,
            d.log_time_ns,
            shorten(&d.a),
            shorten(&d.b)
        );
    }
    if let Some(d) = r.schema_differences.first() {
        let more = match r.schema_differences.len() {
            1 => String::new(),
            n => format!(" (and {} more)", n - 1),
        };
        return format!("schema difference: {}{more}", schema_line(d));
    }
    match r.metadata_differences.first() {
        Some(d) => format!("metadata difference: {}", metadata_line(d)),
        None => "differs".into(),
    }
}

/// A `formlog.run` key that differs; inside the scenario (JSON), the first field that does.
fn metadata_line(d: &MetadataDifference) -> String {
    match first_json_difference(&d.a, &d.b, Tolerance::EXACT, &[]) {
        Some(inner) if !inner.path.is_empty() => {
            format!("{}.{}: golden {} vs new {}", d.key, inner.path, shorten(&inner.a), shorten(&inner.b))
        }
        _ => format!("{}: golden {} vs new {}", d.key, shorten(&d.a), shorten(&d.b)),
    }
}

fn schema_line(d: &formlog_core::analysis::SchemaDifference) -> String {
    let field = if d.field.is_empty() { String::new() } else { format!(" {}", d.field) };
    format!("{} {}{field}: golden {} vs new {}", d.topic, d.what, shorten(&d.a), shorten(&d.b))
}

/// The verdict's details, two-space indented lines ending with how to accept the change.
fn details(entry: &Entry, v: &Verdict, bless: &str) -> String {
    let mut out = String::new();
    if !entry.pins.is_empty() {
        out.push_str(&format!("  pins: {}\n", entry.pins));
    }
    out.push_str(&format!("  {}\n", summary(v)));
    if let Verdict::Differs { report, metrics } = v {
        let skip = usize::from(report.first_divergence.is_none());
        for d in report.schema_differences.iter().skip(skip) {
            out.push_str(&format!("  schema difference: {}\n", schema_line(d)));
        }
        let skip = usize::from(report.first_divergence.is_none() && report.schema_differences.is_empty());
        for d in report.metadata_differences.iter().skip(skip) {
            out.push_str(&format!("  metadata difference: {}\n", metadata_line(d)));
        }
        let topics: Vec<String> = report
            .topics
            .iter()
            .filter(|(_, t)| t.differing > 0)
            .map(|(name, t)| format!("{name} ({} of {})", t.differing, t.count_a.max(t.count_b)))
            .collect();
        if !topics.is_empty() {
            out.push_str(&format!("  messages that differ: {}\n", topics.join(", ")));
        }
        if let Some(m) = metrics {
            out.push_str(&metrics_table(&m.0, &m.1));
        }
    }
    out.push_str(&format!("  after review, accept it: {bless}\n"));
    out
}

/// The golden and the new run's metrics side by side, `golden → new (change)`.
pub(crate) fn metrics_table(g: &RunMetrics, n: &RunMetrics) -> String {
    let count = |a: u64, b: u64| format!("{a} → {b} ({:+})", b as i64 - a as i64);
    let metres = |a: f64, b: f64| format!("{a:.4} → {b:.4} ({:+.4})", b - a);
    let mut rows = vec![[
        "metrics, golden → new".to_string(),
        "updates".into(),
        "holds".into(),
        "d_RMS (m)".into(),
        "d_L2 (m·√s)".into(),
    ]];
    for (rg, rn) in g.robots.iter().zip(&n.robots) {
        rows.push([
            format!("R{}", rg.id),
            count(rg.updates, rn.updates),
            count(rg.hold_updates, rn.hold_updates),
            metres(rg.d_rms_m, rn.d_rms_m),
            metres(rg.d_l2_m, rn.d_l2_m),
        ]);
    }
    let (fg, fnew) = (&g.formation, &n.formation);
    rows.push([
        "Formation".into(),
        count(fg.updates, fnew.updates),
        String::new(),
        metres(fg.d_rms_m, fnew.d_rms_m),
        metres(fg.d_l2_m, fnew.d_l2_m),
    ]);
    let widths: Vec<usize> =
        (0..5).map(|c| rows.iter().map(|r| r[c].chars().count()).max().unwrap_or(0)).collect();
    let mut out = String::new();
    for r in &rows {
        let cells: Vec<String> =
            r.iter().zip(&widths).map(|(cell, w)| format!("{cell:<w$}", w = *w)).collect();
        out.push_str(&format!("    {}\n", cells.join("   ").trim_end()));
    }
    out.push_str(&format!(
        "    wireless messages {}, lost {}, unmeasured updates {}\n",
        count(g.wireless_messages, n.wireless_messages),
        count(g.lost_messages, n.lost_messages),
        count(g.unmeasured_updates, n.unmeasured_updates)
    ));
    out
}

/// A value as JSON, cut after 60 characters (a schema or a scenario is long).
fn shorten(v: &Value) -> String {
    let s = v.to_string();
    match s.char_indices().nth(60) {
        Some((cut, _)) => format!("{}…", &s[..cut]),
        None => s,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use formlog_core::analysis::{FormationMetrics, RobotMetrics};

    fn metrics(updates: u64, d: f64) -> RunMetrics {
        RunMetrics {
            robots: vec![RobotMetrics { id: 1, updates, hold_updates: 0, d_rms_m: d, d_l2_m: 2.0 * d }],
            formation: FormationMetrics { updates, d_rms_m: d, d_l2_m: 2.0 * d },
            wireless_messages: 10,
            lost_messages: 1,
            unmeasured_updates: 0,
            rejected_inputs: 0,
        }
    }

    #[test]
    fn the_metrics_table_shows_both_runs_and_the_change() {
        let t = metrics_table(&metrics(100, 0.25), &metrics(98, 0.5));
        let lines: Vec<&str> = t.lines().collect();
        assert_eq!(lines[1].split_whitespace().take(5).collect::<Vec<_>>(), ["R1", "100", "→", "98", "(-2)"]);
        assert!(
            lines[1].contains("0.2500 → 0.5000 (+0.2500)") && lines[1].contains("0.5000 → 1.0000 (+0.5000)")
        );
        assert!(lines[2].starts_with("    Formation"));
        assert_eq!(
            lines[3].trim(),
            "wireless messages 10 → 10 (+0), lost 1 → 1 (+0), unmeasured updates 0 → 0 (+0)"
        );
        // Columns line up: each header starts where its values do.
        let col = |l: &str, s: &str| l[..l.find(s).unwrap()].chars().count();
        assert_eq!(col(lines[0], "d_RMS"), col(lines[1], "0.2500"));
    }

    #[test]
    fn a_format_change_is_said_plainly() {
        assert_eq!(
            summary(&Verdict::OtherFormat { found: 2 }),
            format!("recorded by format 2; bless to upgrade (this build writes format {FORMAT_VERSION})")
        );
    }
}
