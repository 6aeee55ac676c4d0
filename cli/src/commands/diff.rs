//! `formlog diff`: two recordings compared schema by schema and message by message; exit 0
//! equivalent, 1 different (a schema difference included), 2 error.

use crate::cli::DiffArgs;
use crate::exit::{Code, InputError};
use formlog_core::analysis::Tolerance;
use formlog_core::analysis::{diff, DiffOptions, DiffReport, FiguresComparison};

/// Runs the verb.
pub(crate) fn run(a: DiffArgs) -> anyhow::Result<Code> {
    for (flag, v) in [("--abs-tol", a.abs_tol), ("--rel-tol", a.rel_tol)] {
        if !(v.is_finite() && v >= 0.0) {
            return Err(InputError(format!("{flag}: must be a number ≥ 0, got {v}")).into());
        }
    }
    let opts = DiffOptions {
        topics: a.topics.clone(),
        tolerance: Tolerance { abs: a.abs_tol, rel: a.rel_tol },
        ignore: a.ignore.clone(),
        ignore_schemas: a.ignore_schemas,
    };
    let report = diff(&a.a, &a.b, &opts)?;
    if a.json {
        let mut v = serde_json::to_value(&report)?;
        v["equivalent"] = report.equivalent().into();
        v["a"] = a.a.display().to_string().into();
        v["b"] = a.b.display().to_string().into();
        crate::outln!("{}", serde_json::to_string_pretty(&v)?)?;
    } else {
        crate::out!("{}", text(&a, &report))?;
    }
    Ok(if report.equivalent() { Code::Ok } else { Code::Different })
}

fn text(a: &DiffArgs, r: &DiffReport) -> String {
    let mut out = format!("A: {}\nB: {}\n", a.a.display(), a.b.display());
    let differing = r.topics.values().filter(|t| t.differing > 0).count();
    let schemas = match r.schema_differences.len() {
        0 => String::new(),
        1 => ", 1 schema difference".to_string(),
        n => format!(", {n} schema differences"),
    };
    out.push_str(&if r.equivalent() {
        format!("equivalent: {} topics, every message matches\n", r.topics.len())
    } else {
        format!("different: {differing} of {} topics differ{schemas}\n", r.topics.len())
    });
    let w = r.topics.keys().map(|k| k.len()).max().unwrap_or(5);
    out.push_str(&format!(
        "  {:<w$}  {:>8}  {:>8}  {:>9}  largest difference\n",
        "topic", "A", "B", "differing"
    ));
    for (topic, t) in &r.topics {
        let largest = t
            .fields
            .iter()
            .max_by(|x, y| x.1.max_abs.total_cmp(&y.1.max_abs))
            .map_or(String::new(), |(f, s)| format!("{f}: {:.3e} (rel {:.2e})", s.max_abs, s.max_rel));
        out.push_str(&format!(
            "  {topic:<w$}  {:>8}  {:>8}  {:>9}  {largest}\n",
            t.count_a, t.count_b, t.differing
        ));
    }
    for d in &r.schema_differences {
        let field = if d.field.is_empty() { String::new() } else { format!(" {}", d.field) };
        out.push_str(&format!(
            "schema difference: {} {}{field}: A {} vs B {}\n",
            d.topic,
            d.what,
            shorten(&d.a),
            shorten(&d.b)
        ));
    }
    if let Some(d) = &r.first_divergence {
        let field = if d.field.is_empty() {
            "<message present in one file only>".to_string()
        } else {
            d.field.clone()
        };
        out.push_str(&format!(
            "first divergence: {} #{} at {:.3} s ({} ns), {field}: A {} vs B {}\n",
            d.topic,
            d.index,
            d.log_time_ns as f64 / 1e9,
            d.log_time_ns,
            d.a,
            d.b
        ));
    }
    if let Some(m) = &r.metrics {
        out.push_str("metrics (A → B):\n");
        let row = |v: &FiguresComparison| {
            let label = v.id.map_or("Formation".to_string(), |id| format!("R{id}"));
            let (a, b, d) = (v.a, v.b, v.delta);
            format!(
                "  {label:<10} updates {:>6} → {:<6} ({:+})   d_RMS {:.3} → {:.3} m \
                    ({:+.3})   d_L2 {:.3} → {:.3} m√s ({:+.3})\n",
                a.updates,
                b.updates,
                d.updates,
                a.d_rms_m,
                b.d_rms_m,
                d.d_rms_m,
                a.d_l2_m,
                b.d_l2_m,
                d.d_l2_m,
            )
        };
        for r in &m.robots {
            out.push_str(&row(r));
        }
        out.push_str(&row(&m.formation));
        let w = &m.wireless_messages;
        out.push_str(&format!("  wireless messages {} → {} ({:+})\n", w.a, w.b, w.delta));
    }
    if !r.metadata_differences.is_empty() {
        out.push_str("metadata differences (not part of the verdict):\n");
        for d in &r.metadata_differences {
            out.push_str(&format!("  {}: {} → {}\n", d.key, shorten(&d.a), shorten(&d.b)));
        }
    }
    out
}

/// A value as JSON, cut after 60 characters (a schema or a scenario is long).
fn shorten(v: &serde_json::Value) -> String {
    let s = v.to_string();
    match s.char_indices().nth(60) {
        Some((cut, _)) => format!("{}…", &s[..cut]),
        None => s,
    }
}
