//! The results of a whole sweep: `results.csv` and `results.json` (a row per point and
//! strategy, with its Pareto mark), `pareto.svg`, and the summary lines. They are a
//! function of the sweep and its points only, so a single run and any merge of shards
//! write the same bytes.

use super::figure::{self, Figure, Mark, Series};
use super::plan::Sweep;
use crate::exit::InputError;
use crate::files::write_via_partial;
use formlog_core::analysis::stats::paired_interval;
use formlog_core::analysis::{best_under, pareto_optimal};
use formlog_core::sim::{PointResult, Row};
use serde_json::{json, Map, Value};
use std::path::{Path, PathBuf};

/// Per strategy (in the sweep's order), the Pareto mark of every point.
pub(crate) fn marks(sweep: &Sweep, points: &[PointResult]) -> Vec<Vec<bool>> {
    (0..sweep.study.strategies.len()).map(|s| pareto_optimal(&xy(points, s))).collect()
}

/// Formation updates and d_RMS (averages) of strategy `s` at every point.
fn xy(points: &[PointResult], s: usize) -> Vec<(f64, f64)> {
    points.iter().map(|p| (p.rows[s].updates.avg, p.rows[s].d_rms_m.avg)).collect()
}

/// Refuses a directory whose results belong to another sweep.
pub(crate) fn refuse_other_sweep(dir: &Path, sweep: &Sweep) -> anyhow::Result<()> {
    let path = dir.join("results.json");
    let Ok(bytes) = std::fs::read(&path) else { return Ok(()) };
    let theirs: Option<Value> = serde_json::from_slice::<Value>(&bytes).ok().map(|v| v["plan"].clone());
    if theirs.as_ref() != Some(&sweep.json) {
        return Err(InputError(format!(
            "{}: holds the results of another sweep; use another --out (or delete it)",
            path.display()
        ))
        .into());
    }
    Ok(())
}

/// Writes `results.csv`, `results.json` and `pareto.svg` into `dir`; `points` are the
/// whole grid, by index. Returns the paths.
pub(crate) fn write(dir: &Path, sweep: &Sweep, points: &[PointResult]) -> anyhow::Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir)
        .map_err(|e| InputError(format!("{}: cannot create directory: {e}", dir.display())))?;
    refuse_other_sweep(dir, sweep)?;
    let marks = marks(sweep, points);
    let csv = csv_text(sweep, points, &marks)?;
    let mut json = serde_json::to_vec_pretty(&json_value(sweep, points, &marks))?;
    json.push(b'\n');
    let paths = [dir.join("results.csv"), dir.join("results.json"), dir.join("pareto.svg")];
    write_via_partial(&paths[0], |p| Ok(std::fs::write(p, &csv)?))?;
    write_via_partial(&paths[1], |p| Ok(std::fs::write(p, &json)?))?;
    let series = series(points, &marks);
    let keys: Vec<String> = points.iter().map(|p| key_label(sweep, &p.values)).collect();
    let max_std_m = points.iter().flat_map(|p| p.rows.iter().map(|r| r.d_rms_m.std)).fold(0.0, f64::max);
    let fig = Figure {
        title: &figure_title(sweep),
        keys,
        runs: sweep.study.runs.unwrap_or(1),
        max_std_m,
        series: &series,
    };
    figure::write(&paths[2], &fig)?;
    Ok(paths.to_vec())
}

/// `{}` of an f64: the shortest text that reads back as the same number.
fn num(v: f64) -> String {
    format!("{v}")
}

fn csv_text(sweep: &Sweep, points: &[PointResult], marks: &[Vec<bool>]) -> anyhow::Result<Vec<u8>> {
    let mut w = csv::Writer::from_writer(Vec::new());
    let mut head: Vec<String> = vec!["point".into()];
    head.extend(sweep.keys().iter().map(|k| k.to_string()));
    head.extend(
        [
            "strategy",
            "runs",
            "updates_avg",
            "updates_std",
            "d_rms_avg_m",
            "d_rms_std_m",
            "d_l2_avg_m_sqrt_s",
            "d_l2_std_m_sqrt_s",
            "wireless_messages_avg",
            "wireless_messages_std",
            "lost_messages_avg",
            "unmeasured_updates_avg",
            "unmeasured_updates_std",
            "hold_updates_avg",
            "pareto_optimal",
        ]
        .map(String::from),
    );
    w.write_record(&head)?;
    for (i, p) in points.iter().enumerate() {
        for (s, r) in p.rows.iter().enumerate() {
            let mut rec: Vec<String> = vec![p.index.to_string()];
            rec.extend(p.values.iter().map(|v| num(*v)));
            rec.push(r.strategy.clone());
            rec.push(r.runs.to_string());
            for sp in [r.updates, r.d_rms_m, r.d_l2_m, r.wireless_messages] {
                rec.extend([num(sp.avg), num(sp.std)]);
            }
            rec.push(num(r.lost_messages.avg));
            rec.extend([num(r.unmeasured_updates.avg), num(r.unmeasured_updates.std)]);
            rec.push(num(r.hold_updates.avg));
            rec.push(marks[s][i].to_string());
            w.write_record(&rec)?;
        }
    }
    w.into_inner().map_err(|e| anyhow::anyhow!("csv: {e}"))
}

fn json_value(sweep: &Sweep, points: &[PointResult], marks: &[Vec<bool>]) -> Value {
    let mut rows = Vec::new();
    for (i, p) in points.iter().enumerate() {
        let values: Map<String, Value> =
            sweep.keys().iter().zip(&p.values).map(|(k, v)| (k.to_string(), json!(v))).collect();
        for (s, r) in p.rows.iter().enumerate() {
            let mut row = serde_json::to_value(r).expect("a row serializes");
            row["point"] = json!(p.index);
            row["values"] = Value::Object(values.clone());
            row["pareto_optimal"] = json!(marks[s][i]);
            rows.push(row);
        }
    }
    json!({"plan": sweep.json, "rows": rows})
}

/// `v0=1e-4, t_max=2`: the last part of each key (the whole key if two share it) and the
/// value to 3 significant digits.
pub(crate) fn label(sweep: &Sweep, values: &[f64]) -> String {
    labelled(sweep, values, short_number)
}

/// [`label`] as the figure's key writes it: powers of ten with superscripts (`v0=10⁻⁴`).
fn key_label(sweep: &Sweep, values: &[f64]) -> String {
    labelled(sweep, values, |v| {
        let s = short_number(v);
        if s.contains('e') {
            crate::plot::power_of_ten(v, 3)
        } else {
            s
        }
    })
}

/// `key=value, …` with the keys shortened as [`label`] says and each value by `value`.
fn labelled(sweep: &Sweep, values: &[f64], value: impl Fn(f64) -> String) -> String {
    let keys = sweep.keys();
    let short: Vec<&str> = keys.iter().map(|k| k.rsplit('.').next().unwrap_or(k)).collect();
    let unique = (0..short.len()).all(|i| !short[..i].contains(&short[i]));
    let names = if unique { short } else { keys };
    names.iter().zip(values).map(|(k, v)| format!("{k}={}", value(*v))).collect::<Vec<_>>().join(", ")
}

/// 3 significant digits (whole numbers below 10⁴ in full): `1e-4`, `2.15e-6`, `0.25`, `6476`.
pub(crate) fn short_number(v: f64) -> String {
    if v == 0.0 {
        return "0".into();
    }
    let a = v.abs();
    if (1e-2..1e4).contains(&a) {
        // The decimal exponent, read from the text (no platform log10 in the output).
        let e: i32 = format!("{a:e}").rsplit('e').next().and_then(|e| e.parse().ok()).unwrap_or(0);
        let digits = (2 - e).max(0) as usize;
        let s = format!("{v:.digits$}");
        return if s.contains('.') { s.trim_end_matches('0').trim_end_matches('.').to_string() } else { s };
    }
    let s = format!("{v:.2e}");
    let (m, e) = s.split_once('e').unwrap_or((&s, "0"));
    format!("{}e{e}", m.trim_end_matches('0').trim_end_matches('.'))
}

fn figure_title(sweep: &Sweep) -> String {
    let runs = match sweep.study.runs {
        Some(n) => format!("{n} runs per point"),
        None => "one run per point".to_string(),
    };
    format!("Pareto front — {} · {} · {runs}", sweep.scenario_name(), sweep.keys().join(" × "))
}

/// The point strategy `s`'s intervals are taken against: its Pareto-optimal point of
/// lowest d_RMS (the earliest of equals), the accurate end of the front.
fn reference(points: &[PointResult], s: usize, optimal: &[bool]) -> usize {
    (0..points.len())
        .filter(|&i| optimal[i])
        .min_by(|&a, &b| {
            points[a].rows[s].d_rms_m.avg.total_cmp(&points[b].rows[s].d_rms_m.avg).then(a.cmp(&b))
        })
        .unwrap_or(0)
}

fn series(points: &[PointResult], marks: &[Vec<bool>]) -> Vec<Series> {
    let strategies = points.first().map_or(0, |p| p.rows.len());
    (0..strategies)
        .map(|s| {
            let reference = reference(points, s, &marks[s]);
            let base = &points[reference].rows[s];
            let base_updates: Vec<f64> = base.updates_by_run.iter().map(|&u| u as f64).collect();
            Series {
                strategy: base.strategy.clone(),
                reference,
                marks: points
                    .iter()
                    .zip(&marks[s])
                    .enumerate()
                    .map(|(i, (p, &optimal))| {
                        let r = &p.rows[s];
                        let updates: Vec<f64> = r.updates_by_run.iter().map(|&u| u as f64).collect();
                        let half = |a: &[f64], b: &[f64]| {
                            if i == reference {
                                None
                            } else {
                                paired_interval(a, b).map(|(_, h)| h)
                            }
                        };
                        Mark {
                            x: r.updates.avg,
                            y: r.d_rms_m.avg,
                            x_half: half(&updates, &base_updates),
                            y_half: half(&r.d_rms_m_by_run, &base.d_rms_m_by_run),
                            optimal,
                        }
                    })
                    .collect(),
            }
        })
        .collect()
}

fn describe(sweep: &Sweep, values: &[f64], r: &Row) -> String {
    let assignments: Vec<String> =
        sweep.keys().iter().zip(values).map(|(k, v)| format!("{k}={}", short_number(*v))).collect();
    format!("{}: {}", assignments.join(" "), stats(r))
}

/// `6500 ± 0 updates, d_RMS 0.620 ± 0.130 m`: averages ± standard deviations over the runs.
fn stats(r: &Row) -> String {
    format!(
        "{} ± {} updates, d_RMS {:.3} ± {:.3} m",
        short_number(r.updates.avg),
        short_number(r.updates.std),
        r.d_rms_m.avg,
        r.d_rms_m.std
    )
}

/// Per strategy, the points of its Pareto front only, fewest updates first, copies of one
/// point named once (`v0=1e-6 (same updates and d_RMS at v0=1e-5)`), or that all points
/// are the same; with
/// `max_d_rms`, also the point with the fewest updates within the bound (or that none is).
pub(crate) fn summary(sweep: &Sweep, points: &[PointResult], max_d_rms: Option<f64>) -> String {
    let marks = marks(sweep, points);
    let mut out = String::new();
    for (s, st) in sweep.study.strategies.iter().enumerate() {
        let xy = xy(points, s);
        let line = if xy.iter().all(|p| *p == xy[0]) {
            let what = if points.len() == 1 {
                "one point".to_string()
            } else {
                format!("the same at all {} points", points.len())
            };
            format!("{what} ({} updates, d_RMS {:.3} m): no trade-off", short_number(xy[0].0), xy[0].1)
        } else {
            // The front's distinct points, fewest updates first, each with its copies.
            let mut front: Vec<(usize, Vec<usize>)> = Vec::new();
            for i in (0..points.len()).filter(|&i| marks[s][i]) {
                match front.iter_mut().find(|(j, _)| xy[*j] == xy[i]) {
                    Some(f) => f.1.push(i),
                    None => front.push((i, Vec::new())),
                }
            }
            front.sort_by(|a, b| xy[a.0].0.total_cmp(&xy[b.0].0).then(a.0.cmp(&b.0)));
            let named: Vec<String> = front
                .iter()
                .map(|(i, copies)| {
                    let l = label(sweep, &points[*i].values);
                    if copies.is_empty() {
                        return l;
                    }
                    let at: Vec<String> = copies.iter().map(|c| label(sweep, &points[*c].values)).collect();
                    format!("{l} (same updates and d_RMS at {})", at.join(" and "))
                })
                .collect();
            let n: usize = front.iter().map(|f| f.1.len() + 1).sum();
            format!(
                "Pareto front at {n} of {} points, fewest updates first: {}",
                points.len(),
                named.join("; ")
            )
        };
        out.push_str(&format!("{:<14} {line}\n", st.name()));
    }
    if let Some(bound) = max_d_rms {
        for (s, st) in sweep.study.strategies.iter().enumerate() {
            let all_alike = xy(points, s).iter().all(|p| *p == xy(points, s)[0]);
            let line = match best_under(&xy(points, s), bound) {
                Some(i) if all_alike && points.len() > 1 => {
                    format!("d_RMS ≤ {bound} m at every point, all alike: {}", stats(&points[i].rows[s]))
                }
                Some(i) => format!(
                    "fewest updates with d_RMS ≤ {bound} m at {}",
                    describe(sweep, &points[i].values, &points[i].rows[s])
                ),
                None => {
                    let lowest =
                        points.iter().min_by(|a, b| a.rows[s].d_rms_m.avg.total_cmp(&b.rows[s].d_rms_m.avg));
                    let low = lowest.map_or(String::new(), |p| {
                        format!(" (the lowest is at {})", describe(sweep, &p.values, &p.rows[s]))
                    });
                    format!("no point has d_RMS ≤ {bound} m{low}")
                }
            };
            out.push_str(&format!("{:<14} {line}\n", st.name()));
        }
        if let Some(runs) = sweep.study.runs.filter(|r| *r > 1) {
            out.push_str(&format!(
                "(a ± b: the average over the {runs} runs of the point, and their standard deviation)\n"
            ));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A row of the given runs (their means; the other metrics 0), as a point file holds it.
    fn row(strategy: &str, updates: &[u64], d_rms: &[f64]) -> Row {
        let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
        let u: Vec<f64> = updates.iter().map(|&u| u as f64).collect();
        let zero = json!({"avg": 0.0, "std": 0.0});
        serde_json::from_value(json!({
            "strategy": strategy,
            "runs": updates.len(),
            "updates": {"avg": mean(&u), "std": 0.0},
            "d_rms_m": {"avg": mean(d_rms), "std": 0.0},
            "d_l2_m": zero,
            "wireless_messages": zero,
            "lost_messages": zero,
            "unmeasured_updates": zero,
            "hold_updates": zero,
            "updates_by_run": updates,
            "d_rms_m_by_run": d_rms,
        }))
        .expect("a row")
    }

    #[test]
    fn bars_are_paired_intervals_against_the_front_point_of_lowest_error() {
        // Point 0: few updates, high error; point 1: the front's most accurate; point 2:
        // dominated by point 1 (more updates, more error).
        let points: Vec<PointResult> = [
            (vec![10, 12, 14], vec![0.70, 0.80, 0.90]),
            (vec![20, 20, 23], vec![0.60, 0.70, 0.80]),
            (vec![30, 31, 32], vec![0.61, 0.72, 0.83]),
        ]
        .into_iter()
        .enumerate()
        .map(|(i, (u, d))| PointResult {
            index: i as u64,
            values: vec![i as f64],
            rows: vec![row("centralized", &u, &d)],
        })
        .collect();
        let optimal = pareto_optimal(&xy(&points, 0));
        assert_eq!(optimal, [true, true, false]);
        let s = series(&points, &[optimal]).remove(0);
        assert_eq!(s.reference, 1);
        assert!(s.marks[1].x_half.is_none() && s.marks[1].y_half.is_none());
        // Point 0 − point 1: updates −10, −8, −9 (mean −9, std 1, error 1/√3), d_RMS +0.1
        // each run (no spread). t(2) = 0.95/√0.04875 = 4.302653.
        let h = 4.302653 / libm::sqrt(3.0);
        assert!((s.marks[0].x_half.unwrap() - h).abs() < 1e-6);
        assert!(s.marks[0].y_half.unwrap().abs() < 1e-12);
        // Point 2 − point 1: updates 10, 11, 9 (std 1); d_RMS 0.01, 0.02, 0.03 (std 0.01).
        assert!((s.marks[2].x_half.unwrap() - h).abs() < 1e-6);
        assert!((s.marks[2].y_half.unwrap() - 0.01 * h).abs() < 1e-8);
        assert!(s.marks[2].x == 31.0 && (s.marks[2].y - 0.72).abs() < 1e-12);
    }

    #[test]
    fn short_numbers_keep_three_significant_digits() {
        let cases = [
            (1e-4, "1e-4"),
            (2.154434690031884e-6, "2.15e-6"),
            (0.25, "0.25"),
            (65.0, "65"),
            (6476.0, "6476"),
            (48.37, "48.4"),
            (0.01, "0.01"),
            (12345.0, "1.23e4"),
            (-0.5, "-0.5"),
            (0.0, "0"),
        ];
        for (v, want) in cases {
            assert_eq!(short_number(v), want, "{v}");
        }
    }
}
