//! `formlog info`: a recording's duration, topics, run metadata and metrics.

use crate::cli::InfoArgs;
use crate::exit::Code;
use crate::{out, outln};
use formlog_core::analysis::RunMetrics;
use formlog_core::recording::{inspect, truth_metrics, Inspection, RunInfo, WorldKind};
use formlog_schemas::end::FieldReport;
use serde_json::{json, Value};

/// Runs the verb.
pub(crate) fn run(a: InfoArgs) -> anyhow::Result<Code> {
    let i = inspect(&a.file)?;
    let truth = a.truth.as_deref().map(truth_metrics).transpose()?;
    if a.json {
        let mut v = to_json(&a.file.display().to_string(), &i);
        if let Some(t) = &truth {
            v["against_truth"] = serde_json::to_value(t).expect("metrics serialize");
        }
        outln!("{}", serde_json::to_string_pretty(&v)?)?;
    } else {
        out!("{}", to_text(&a.file.display().to_string(), &i))?;
        if let Some(t) = &truth {
            out!("{}", truth_text(t))?;
        }
    }
    Ok(Code::Ok)
}

fn secs(ns: Option<u64>) -> Option<f64> {
    ns.map(|t| t as f64 / 1e9)
}

fn duration_s(i: &Inspection) -> f64 {
    match (i.start_ns, i.end_ns) {
        (Some(s), Some(e)) => (e - s) as f64 / 1e9,
        _ => 0.0,
    }
}

/// The JSON form: metrics keys as in `compare --json`.
fn to_json(file: &str, i: &Inspection) -> serde_json::Value {
    let mut v = json!({
        "file": file,
        "size_bytes": i.size_bytes,
        "from_summary": i.from_summary,
        "formlog_recording": i.run.is_some(),
        "start_s": secs(i.start_ns),
        "end_s": secs(i.end_ns),
        "duration_s": duration_s(i),
        "message_count": i.message_count,
        "chunk_count": i.chunk_count,
        "topics": i.topics,
    });
    if let Some(run) = &i.run {
        v["run"] = serde_json::to_value(run).expect("run metadata serializes");
        v["complete"] = i.end.is_some().into();
        v["interrupted"] = i.end.as_ref().is_some_and(|e| e.interrupted).into();
        if let Some(field) = i.end.as_ref().and_then(|e| e.field.as_ref()) {
            // A capture's report: rejected.total and .by_reason, tick lateness, clocks, …
            v["field"] = serde_json::to_value(field).expect("reports serialize");
        }
        if let Some(live) = i.end.as_ref().and_then(|e| e.live_view) {
            v["live_view"] = serde_json::to_value(live).expect("counts serialize");
        }
    }
    if let Some(m) = &i.metrics {
        // Every metric at the top level, as `compare --json` has them per strategy.
        if let (Value::Object(metrics), Some(top)) =
            (serde_json::to_value(m).expect("metrics serialize"), v.as_object_mut())
        {
            top.extend(metrics);
        }
    }
    v
}

/// The seed as what it is: the world's own for a simulation or an emulation; for a capture
/// or an import only what its resimulations would draw with (a real world has no seed, and
/// the emulator's, if one played it, is in its truth file).
fn seed_text(r: &RunInfo) -> String {
    match r.world {
        WorldKind::Simulation | WorldKind::Emulation => format!("seed {}", r.seed),
        WorldKind::Field | WorldKind::Imported => {
            format!("no seed (resimulations draw with seed {})", r.seed)
        }
    }
}

fn to_text(file: &str, i: &Inspection) -> String {
    let mut out = String::new();
    out.push_str(&format!("file:      {file} ({:.2} MB)\n", i.size_bytes as f64 / 1e6));
    match &i.run {
        Some(r) => {
            out.push_str(&format!(
                "recording: formlog {} (format {}), {} · strategy {} · scenario {} · {}\n",
                r.formlog_version,
                r.format_version,
                r.world.name(),
                r.strategy,
                r.scenario_name,
                seed_text(r)
            ));
            if let Some(p) = &r.provenance {
                out.push_str(&derived_text(r.world, p));
            }
            if let Some(field) = i.end.as_ref().and_then(|e| e.field.as_ref()) {
                out.push_str(&field_text(r, field));
            }
            if let Some(live) = i.end.as_ref().and_then(|e| e.live_view) {
                // "live view: " is as wide as the other labels.
                out.push_str(&format!("{}\n", crate::live_view::summary(&live)));
            }
            match &i.end {
                Some(e) if e.interrupted => out.push_str("state:     interrupted (valid, ends early)\n"),
                Some(_) => out.push_str("state:     complete\n"),
                None => {
                    out.push_str("state:     unfinished (no formlog.end: recovered or killed recording)\n")
                }
            }
        }
        None => out.push_str(
            "recording: not a formlog recording (no formlog.run metadata); generic MCAP summary only\n",
        ),
    }
    out.push_str(&format!(
        "time:      {:.3} s … {:.3} s ({:.3} s)\n",
        secs(i.start_ns).unwrap_or(0.0),
        secs(i.end_ns).unwrap_or(0.0),
        duration_s(i)
    ));
    let chunks = i.chunk_count.map_or(String::new(), |c| format!(" in {c} chunks"));
    let source = if i.from_summary { "summary" } else { "scan (no summary section)" };
    out.push_str(&format!("messages:  {}{chunks} (read from the {source})\n", i.message_count));
    out.push_str("topics:\n");
    let w = i.topics.iter().map(|t| t.topic.len()).max().unwrap_or(0);
    for t in &i.topics {
        out.push_str(&format!("  {:<w$}  {:>9}  {}\n", t.topic, t.count, t.schema));
    }
    if let Some(m) = &i.metrics {
        out.push_str("metrics:\n");
        out.push_str(&format!(
            "  {:<10}{:>10}{:>12}{:>13}{:>8}\n",
            "", "updates", "d_RMS [m]", "d_L2 [m√s]", "holds"
        ));
        for r in &m.robots {
            let id = format!("R{}", r.id);
            out.push_str(&format!(
                "  {id:<10}{:>10}{:>12.3}{:>13.3}{:>8}\n",
                r.updates, r.d_rms_m, r.d_l2_m, r.hold_updates
            ));
        }
        let f = &m.formation;
        out.push_str(&format!(
            "  {:<10}{:>10}{:>12.3}{:>13.3}\n",
            "Formation",
            formation_updates(i, m),
            f.d_rms_m,
            f.d_l2_m
        ));
        out.push_str(&format!(
            "  {}, updates without a fresh measurement {}\n",
            network_text(i, m),
            m.unmeasured_updates
        ));
    }
    out
}

/// The formation's updates, or "–" for an emulator's truth file: its robots' updates are
/// the commands they applied, but the update events are the Centre's, in the capture.
fn formation_updates(i: &Inspection, m: &RunMetrics) -> String {
    match i.run.as_ref().map(|r| r.world) {
        Some(WorldKind::Emulation) => "–".to_string(),
        _ => m.formation.updates.to_string(),
    }
}

/// What the run says of its network: the simulated channel's messages, or for a capture
/// (whose Centre cannot see what was lost on the way) its socket's datagrams.
fn network_text(i: &Inspection, m: &RunMetrics) -> String {
    match i.end.as_ref().and_then(|e| e.field.as_ref()) {
        Some(f) => format!(
            "datagrams sent {}, accepted {}, rejected {}, dropped by the kernel {}",
            f.datagrams.sent,
            f.datagrams.accepted,
            f.rejected.total,
            f.datagrams.kernel_dropped.map_or("unknown".to_string(), |n| n.to_string())
        ),
        None => format!("wireless messages {} (lost {})", m.wireless_messages, m.lost_messages),
    }
}

/// A capture's devices, clocks and network health, from `formlog.end`.
fn field_text(r: &formlog_core::recording::RunInfo, f: &FieldReport) -> String {
    let mut out = format!(
        "origin:    {} ns Unix time, {} (t = 0 of the run)\n",
        r.origin_unix_ns,
        utc_of_unix_ns(r.origin_unix_ns)
    );
    let ms = |ns: u64| format!("{:.3} ms", ns as f64 / 1e6);
    let ms_of = |v: Option<i64>| v.map_or("–".to_string(), |x| format!("{:.3} ms", x as f64 / 1e6));
    let l = &f.tick_lateness_ns;
    let scheduling = match (f.scheduling.as_str(), f.memory_locked) {
        ("", _) => "not recorded".to_string(),
        (s, true) => format!("{s}, memory locked"),
        (s, false) => s.to_string(),
    };
    out.push_str(&format!(
        "ticks:     {} late by p50 {}, p99 {}, max {} (scheduling {scheduling}); recorder \
            queue high-water {}\n",
        l.ticks,
        ms(l.p50),
        ms(l.p99),
        ms(l.max),
        f.queue_high_water
    ));
    let by_reason: Vec<String> = f.rejected.by_reason.iter().map(|(k, v)| format!("{k} {v}")).collect();
    let by_reason = if by_reason.is_empty() { String::new() } else { format!(" ({})", by_reason.join(", ")) };
    out.push_str(&format!("rejected:  {} datagrams{by_reason}\n", f.rejected.total));
    for c in &f.clocks {
        out.push_str(&format!(
            "clock:     {:<10} {} from Unix time (round trip {})\n",
            c.device,
            ms_of(c.offset_from_unix_ns),
            ms_of(c.round_trip_ns)
        ));
    }
    for (robots, what) in
        [(&f.silent_robots, "went silent"), (&f.unstopped_robots, "did not acknowledge the stop")]
    {
        if !robots.is_empty() {
            let ids: Vec<String> = robots.iter().map(|n| format!("robot {n}")).collect();
            out.push_str(&format!("warning:   {} {what}\n", ids.join(", ")));
        }
    }
    out
}

/// The distance error against the emulator's true poses.
fn truth_text(t: &RunMetrics) -> String {
    let mut out = String::from("against the emulator's truth (--truth):\n");
    for r in &t.robots {
        out.push_str(&format!("  R{:<9}{:>22.3}{:>13.3}\n", r.id, r.d_rms_m, r.d_l2_m));
    }
    out.push_str(&format!(
        "  {:<10}{:>22.3}{:>13.3}\n",
        "Formation", t.formation.d_rms_m, t.formation.d_l2_m
    ));
    out
}

/// A Unix time in ns as a UTC date and time to the nanosecond, `2026-12-17 08:44:30.438965530 UTC`
/// (the proleptic Gregorian calendar; Unix time has no leap seconds).
fn utc_of_unix_ns(ns: u64) -> String {
    let (secs, frac) = (ns / 1_000_000_000, ns % 1_000_000_000);
    let (days, of_day) = (secs / 86_400, secs % 86_400);
    let (y, m, d) = civil_from_days(days);
    let (h, min, s) = (of_day / 3600, of_day / 60 % 60, of_day % 60);
    format!("{y:04}-{m:02}-{d:02} {h:02}:{min:02}:{s:02}.{frac:09} UTC")
}

/// The (year, month 1–12, day 1–31) of `days` after 1970-01-01: H. Hinnant's
/// `civil_from_days`, counting in 400-year eras of 146 097 days that start on 1 March, so
/// the leap day is the last day of an era's year.
fn civil_from_days(days: u64) -> (u64, u64, u64) {
    // 719 468 days from 0000-03-01 to 1970-01-01.
    let z = days + 719_468;
    let era = z / 146_097;
    let doe = z % 146_097; // day of the era, 0..=146 096
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365; // 0..=399
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100); // day of the March-based year
    let mp = (5 * doy + 2) / 153; // month from March, 0..=11
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + u64::from(m <= 2);
    (y, m, d)
}

/// Where a derived recording came from: an imported one from a ROS 2 bag (the strategy is
/// the one its map names), any other from a recording run with that strategy.
fn derived_text(
    world: formlog_core::recording::WorldKind,
    p: &formlog_core::recording::Provenance,
) -> String {
    if world == formlog_core::recording::WorldKind::Imported {
        return format!(
            "derived:   from a ROS 2 bag (sha256 {} of its storage files, in name order); the map's strategy {}\n",
            p.source_sha256, p.source_strategy
        );
    }
    format!(
        "derived:   from {} (sha256 {}), overrides {:?}\n",
        p.source_strategy, p.source_sha256, p.overrides
    )
}

#[cfg(test)]
mod tests {
    use super::{seed_text, utc_of_unix_ns, RunInfo};
    use formlog_core::Strategy;

    /// Expected values from Python's `datetime.fromtimestamp(s, timezone.utc)`.
    #[test]
    fn unix_ns_as_utc() {
        for (ns, utc) in [
            (0, "1970-01-01 00:00:00.000000000 UTC"),
            (1_797_497_070_438_965_530, "2026-12-17 08:44:30.438965530 UTC"),
            (951_782_400_999_999_999, "2000-02-29 00:00:00.999999999 UTC"),
            (1_709_164_800_000_000_000, "2024-02-29 00:00:00.000000000 UTC"),
            (4_107_542_399_000_000_000, "2100-02-28 23:59:59.000000000 UTC"),
            (u64::MAX, "2554-07-21 23:34:33.709551615 UTC"),
        ] {
            assert_eq!(utc_of_unix_ns(ns), utc, "{ns}");
        }
    }

    #[test]
    fn a_capture_claims_no_seed_of_its_world() {
        let cfg = formlog_core::config::load("field-loopback", &["run.seed=7".into()]).unwrap();
        let capture = RunInfo::field(&cfg, Strategy::Centralized, 1);
        assert_eq!(seed_text(&capture), "no seed (resimulations draw with seed 7)");
        assert_eq!(seed_text(&RunInfo::emulation(&cfg, 1)), "seed 7");
        assert_eq!(seed_text(&RunInfo::simulation(&cfg, Strategy::Periodic)), "seed 7");
    }
}
