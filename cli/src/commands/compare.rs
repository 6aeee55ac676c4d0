//! `formlog compare`: the paper's Table 1 (one run per strategy on one seed) and, with
//! `--runs`, Table 2 (a Monte Carlo study).

use super::{load_scenario, parse_strategies};
use crate::cli::CompareArgs;
use crate::exit::{Code, InputError};
use crate::output::progress_bar;
use formlog_core::analysis::metrics::RunMetrics;
use formlog_core::controller::trigger::Strategy;
use formlog_core::sim::study::{self, Stats};
use formlog_core::Config;
use serde_json::{json, Map, Value};

/// Runs the verb.
pub fn run(a: CompareArgs) -> anyhow::Result<Code> {
    let (cfg, recorded) = match &a.recording {
        Some(file) => {
            // A/B from a recording: its world (config and seed), so the noise is paired.
            let reseeded = a.scenario.overrides.iter().any(|o| o.trim_start().starts_with("run.seed"));
            if a.scenario.scenario.is_some() || a.scenario.seed.is_some() || reseeded {
                return Err(InputError(format!(
                    "{}: a recording brings its own scenario and seed; drop --scenario, --seed and --set run.seed (other --set keys still apply)",
                    file.display()
                ))
                .into());
            }
            let src = formlog_core::recording::replay::source(file)?;
            let cfg =
                formlog_core::recording::replay::counterfactual_config(file, &src, &a.scenario.overrides)?;
            (cfg, Some((file.display().to_string(), src.strategy)))
        }
        None => (load_scenario(&a.scenario)?, None),
    };
    let strategies = parse_strategies(&a.strategies)?;
    if a.plot.is_some() && a.runs.is_some() {
        return Err(InputError("--plot draws single runs; it cannot be combined with --runs".into()).into());
    }
    match a.runs {
        None => {
            let results = match &a.plot {
                None => study::compare(&cfg, &strategies),
                Some(dir) => {
                    let (results, data) = study::compare_with_plot_data(&cfg, &strategies);
                    crate::plot::write_comparison(dir, &data)?;
                    results
                }
            };
            if a.json {
                let mut v = single_json(&cfg, &results);
                mark_recording(&mut v, &recorded);
                crate::outln!("{}", serde_json::to_string_pretty(&v)?)?;
            } else {
                if let Some((file, s)) = &recorded {
                    let with = if a.scenario.overrides.is_empty() {
                        String::new()
                    } else {
                        format!(" with {}", a.scenario.overrides.join(" "))
                    };
                    crate::outln!("A/B from {file} (recorded with {s}, marked *): each strategy resimulated on its world{with}")?;
                }
                crate::out!("{}", single_table(&cfg, &results, recorded.as_ref().map(|r| r.1)))?;
            }
            if let Some(dir) = &a.plot {
                eprintln!("figures written to {}", dir.display());
            }
        }
        Some(runs) => {
            if runs == 0 {
                return Err(InputError("--runs: must be at least 1".into()).into());
            }
            if !(a.radius.is_finite() && a.radius >= 0.0) {
                return Err(InputError(format!(
                    "--radius: must be a distance in metres ≥ 0, got {}",
                    a.radius
                ))
                .into());
            }
            let bar = progress_bar(runs * strategies.len() as u64, "runs", a.json);
            let results = study::monte_carlo(&cfg, &strategies, runs, a.radius, &|| bar.inc(1));
            bar.finish_and_clear();
            let summary: Vec<(Strategy, Summary)> =
                results.iter().map(|(s, m)| (*s, Summary::of(m))).collect();
            if a.json {
                let mut v = study_json(&cfg, runs, a.radius, &summary);
                mark_recording(&mut v, &recorded);
                crate::outln!("{}", serde_json::to_string_pretty(&v)?)?;
            } else {
                if let Some((file, s)) = &recorded {
                    crate::outln!(
                        "study on the world of {file} (recorded with {s}), initial poses drawn anew per run"
                    )?;
                }
                crate::out!("{}", study_table(&cfg, runs, a.radius, &summary))?;
            }
        }
    }
    Ok(Code::Ok)
}

/// Names the recording an A/B comparison was resimulated from, and its own strategy.
fn mark_recording(v: &mut Value, recorded: &Option<(String, Strategy)>) {
    if let Some((file, s)) = recorded {
        v["recording"] = file.clone().into();
        v["recorded_strategy"] = s.name().into();
    }
}

/// The JSON of one run per strategy (the contract of `compare --json`).
pub fn single_json(cfg: &Config, results: &[(Strategy, RunMetrics)]) -> Value {
    let mut strategies = Map::new();
    for (s, m) in results {
        strategies.insert(s.name().to_string(), serde_json::to_value(m).expect("metrics serialize"));
    }
    json!({"scenario": cfg.name, "seed": cfg.run.seed, "duration_s": cfg.run.duration, "strategies": strategies})
}

fn title(s: Strategy, marked: bool) -> String {
    let t = match s {
        Strategy::Periodic => "Periodic [Δ]",
        Strategy::Centralized => "STC Centralized (26)",
        Strategy::Decentralized => "STC Decentralized (27)",
    };
    if marked {
        format!("{t} *")
    } else {
        t.to_string()
    }
}

/// A table in the paper's Table 1 layout: per strategy R1..Rn and Formation columns.
struct Table {
    robots: usize,
    head: String,
    sub: String,
    rows: Vec<(String, String)>,
}

impl Table {
    const COL: usize = 8;
    fn new(first_col: &str, robots: usize, strategies: &[Strategy], marked: Option<Strategy>) -> Self {
        let block = (robots + 1) * Table::COL + 10;
        let mut head = format!("{:<20}", "");
        let mut sub = format!("{first_col:<20}");
        for s in strategies {
            head.push_str(&format!("│ {:<w$}", title(*s, marked == Some(*s)), w = block - 2));
            sub.push('│');
            for r in 1..=robots {
                sub.push_str(&format!("{:>w$}", format!("R{r}"), w = Table::COL));
            }
            sub.push_str(&format!("{:>10} ", "Formation"));
        }
        Table { robots, head, sub, rows: Vec::new() }
    }
    fn row(&mut self, label: &str, blocks: Vec<(Vec<String>, String)>) {
        let mut line = String::new();
        for (cells, formation) in blocks {
            line.push('│');
            for c in cells.iter().take(self.robots) {
                line.push_str(&format!("{c:>w$}", w = Table::COL));
            }
            line.push_str(&format!("{formation:>10} "));
        }
        self.rows.push((label.to_string(), line));
    }
    fn render(&self) -> String {
        let mut out = format!("{}\n{}\n", self.head.trim_end(), self.sub);
        for (label, line) in &self.rows {
            out.push_str(&format!("{label:<20}{line}\n"));
        }
        out
    }
}

fn header(cfg: &Config) -> String {
    format!(
        "scenario {} · seed {} · {} s · Δ = {} ms\n",
        cfg.name,
        cfg.run.seed,
        cfg.run.duration,
        cfg.run.delta * 1e3
    )
}

/// The human-readable Table 1.
pub fn single_table(cfg: &Config, results: &[(Strategy, RunMetrics)], marked: Option<Strategy>) -> String {
    let strategies: Vec<Strategy> = results.iter().map(|(s, _)| *s).collect();
    let n = cfg.robots.len();
    let mut t = Table::new("", n, &strategies, marked);
    t.row(
        "Updates",
        results
            .iter()
            .map(|(_, m)| {
                (m.robots.iter().map(|r| r.updates.to_string()).collect(), m.formation.updates.to_string())
            })
            .collect(),
    );
    t.row(
        "d_RMS [m]",
        results
            .iter()
            .map(|(_, m)| {
                (
                    m.robots.iter().map(|r| format!("{:.3}", r.d_rms_m)).collect(),
                    format!("{:.3}", m.formation.d_rms_m),
                )
            })
            .collect(),
    );
    let mut out = header(cfg);
    out.push_str(&t.render());
    out.push('\n');
    for (s, m) in results {
        out.push_str(&format!(
            "{:<14} wireless messages {:>6} (lost {}), updates without a fresh measurement {}\n",
            s.name(),
            m.wireless_messages,
            m.lost_messages,
            m.unmeasured_updates
        ));
    }
    out
}

/// AVG/STD of a strategy's runs.
pub struct Summary {
    robots: Vec<(Stats, Stats)>,
    formation: (Stats, Stats),
    wireless: Stats,
}

impl Summary {
    fn of(runs: &[RunMetrics]) -> Summary {
        let n = runs.first().map_or(0, |m| m.robots.len());
        let robots = (0..n)
            .map(|i| {
                let u: Vec<f64> = runs.iter().map(|m| m.robots[i].updates as f64).collect();
                let d: Vec<f64> = runs.iter().map(|m| m.robots[i].d_rms_m).collect();
                (Stats::of(&u), Stats::of(&d))
            })
            .collect();
        let u: Vec<f64> = runs.iter().map(|m| m.formation.updates as f64).collect();
        let d: Vec<f64> = runs.iter().map(|m| m.formation.d_rms_m).collect();
        let w: Vec<f64> = runs.iter().map(|m| m.wireless_messages as f64).collect();
        Summary { robots, formation: (Stats::of(&u), Stats::of(&d)), wireless: Stats::of(&w) }
    }
}

fn stats_json(id: Option<usize>, (u, d): &(Stats, Stats)) -> Value {
    let mut v = json!({"updates_avg": u.avg, "updates_std": u.std, "d_rms_avg": d.avg, "d_rms_std": d.std});
    if let Some(i) = id {
        v["id"] = json!(i + 1);
    }
    v
}

/// The JSON of a Monte Carlo study (the contract of `compare --runs N --json`).
pub fn study_json(cfg: &Config, runs: u64, radius: f64, results: &[(Strategy, Summary)]) -> Value {
    let mut strategies = Map::new();
    for (s, sum) in results {
        let robots: Vec<Value> =
            sum.robots.iter().enumerate().map(|(i, st)| stats_json(Some(i), st)).collect();
        strategies.insert(
            s.name().to_string(),
            json!({"robots": robots, "formation": stats_json(None, &sum.formation),
                   "wireless_messages": sum.wireless.avg,
                   "wireless_messages_avg": sum.wireless.avg, "wireless_messages_std": sum.wireless.std}),
        );
    }
    json!({"scenario": cfg.name, "seed": cfg.run.seed, "duration_s": cfg.run.duration, "runs": runs, "radius_m": radius,
           "strategies": strategies})
}

/// The human-readable Table 2.
pub fn study_table(cfg: &Config, runs: u64, radius: f64, results: &[(Strategy, Summary)]) -> String {
    let strategies: Vec<Strategy> = results.iter().map(|(s, _)| *s).collect();
    let mut t = Table::new("", cfg.robots.len(), &strategies, None);
    type Pick = fn(&(Stats, Stats)) -> f64;
    let rows: [(&str, Pick, usize); 4] = [
        ("AVG Updates", |s| s.0.avg, 2),
        ("STD Updates", |s| s.0.std, 2),
        ("AVG d_RMS [m]", |s| s.1.avg, 3),
        ("STD d_RMS [m]", |s| s.1.std, 3),
    ];
    for (label, pick, prec) in rows {
        t.row(
            label,
            results
                .iter()
                .map(|(_, s)| {
                    (
                        s.robots.iter().map(|r| format!("{:.p$}", pick(r), p = prec)).collect(),
                        format!("{:.p$}", pick(&s.formation), p = prec),
                    )
                })
                .collect(),
        );
    }
    let mut out = header(cfg);
    out.push_str(&format!(
        "{runs} runs, initial positions within {radius} m of F1..F{}, headings uniform in (−π, π]\n",
        cfg.robots.len()
    ));
    out.push_str(&t.render());
    out
}
