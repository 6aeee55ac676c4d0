//! `formlog compare`: the paper's Table 1 (one run per strategy on one seed) and, with
//! `--runs`, Table 2 (a Monte Carlo study).

use super::load_scenario;
use crate::cli::CompareArgs;
use crate::exit::{Code, InputError};
use crate::output::progress_bar;
use formlog_core::analysis::stats;
use formlog_core::analysis::RunMetrics;
use formlog_core::calibrate::Verdict;
use formlog_core::config::limits::MAX_STUDY_ROBOT_TICKS;
use formlog_core::sim::{self, Stats, Study};
use formlog_core::Config;
use formlog_core::Strategy;
use serde_json::{json, Map, Value};

/// What `compare` was asked for, every flag checked once before any run.
struct Plan {
    /// The world every strategy runs on.
    cfg: Config,
    /// The scenario as the table heads it (the file it was read from).
    shown: String,
    /// An A/B from a recording: the file and the strategy it was recorded with.
    recorded: Option<(String, Strategy)>,
    /// A field recording's own metrics, which the resimulations predict.
    captured: Option<RunMetrics>,
    /// A field recording's calibration verdict, shown beside every prediction from it.
    verdict: Option<Verdict>,
    /// Strategies, runs and radius (0 for a captured run's seed study).
    study: Study,
}

/// Runs the verb: plan, then one comparison (Table 1) or a study (Table 2).
pub(crate) fn run(a: CompareArgs) -> anyhow::Result<Code> {
    let plan = plan(&a)?;
    match plan.study.runs {
        None => single(&a, &plan)?,
        Some(runs) => study(&a, &plan, runs)?,
    }
    Ok(super::verdict::code(plan.verdict.as_ref(), a.require_fit))
}

/// The world `compare` runs on: a recording's (its config and seed, so the noise is paired;
/// a field recording's world calibrated from it), or the scenario.
/// The world of a comparison and where it came from (the fields of [`Plan`] of those names).
struct World {
    cfg: Config,
    recorded: Option<(String, Strategy)>,
    captured: Option<RunMetrics>,
    verdict: Option<Verdict>,
}

fn world(a: &CompareArgs) -> anyhow::Result<World> {
    let Some(file) = &a.recording else {
        if a.noise == crate::cli::Noise::Empirical {
            return Err(InputError(
                "--noise empirical resamples what a field recording showed: give one (formlog compare FIELD.mcap --noise empirical)".into(),
            )
            .into());
        }
        return Ok(World { cfg: load_scenario(&a.scenario)?, recorded: None, captured: None, verdict: None });
    };
    super::refuse_own_world(file, &a.scenario)?;
    let src = formlog_core::recording::source(file)?;
    let (cfg, calibration) =
        formlog_core::resimulate::counterfactual_config(file, &src, &a.scenario.overrides, a.noise.into())?;
    let captured = match calibration {
        Some(_) => formlog_core::recording::inspect(file)?.metrics,
        None => None,
    };
    let verdict = calibration.map(|c| c.verdict);
    Ok(World { cfg, recorded: Some((file.display().to_string(), src.strategy)), captured, verdict })
}

/// Every flag checked against the world, before any run.
fn plan(a: &CompareArgs) -> anyhow::Result<Plan> {
    let World { cfg, recorded, captured, verdict } = world(a)?;
    let shown = shown_scenario(&cfg, a.scenario.scenario.as_deref());
    let mut study = super::study::plan(&a.study)?;
    if a.plot.is_some() && study.runs.is_some() {
        return Err(InputError("--plot draws single runs; it cannot be combined with --runs".into()).into());
    }
    if let Some(dir) = &a.plot {
        crate::plot::refuse_overwrite(dir, a.force)?;
    }
    if let Some(runs) = study.runs {
        check_study_size(&cfg, runs, study.strategies.len())?;
    }
    if captured.is_some() && study.runs.is_some() {
        if a.study.radius.is_some() {
            return Err(InputError(
                "--radius: a captured run's study keeps its calibrated initial poses and varies the seed"
                    .into(),
            )
            .into());
        }
        study.radius = 0.0;
    }
    Ok(Plan { cfg, shown, recorded, captured, verdict, study })
}

/// One run per strategy on one seed (Table 1), with figures when asked.
fn single(a: &CompareArgs, p: &Plan) -> anyhow::Result<()> {
    let strategies = &p.study.strategies;
    let results = match &a.plot {
        None => sim::compare(&p.cfg, strategies)?,
        Some(dir) => {
            let (results, data) = sim::compare_with_plot_data(&p.cfg, strategies)?;
            crate::plot::write_comparison(dir, &data, a.force)?;
            results
        }
    };
    if a.json {
        crate::outln!("{}", serde_json::to_string_pretty(&single_value(p, &results)?)?)?;
    } else {
        crate::out!("{}", single_text(a, p, &results))?;
    }
    if let Some(dir) = &a.plot {
        eprintln!("figures written to {}", dir.display());
    }
    Ok(())
}

/// The resimulation of the captured run's own strategy beside the captured metrics.
fn gap<'r>(p: &'r Plan, results: &'r [(Strategy, RunMetrics)]) -> Option<(&'r RunMetrics, &'r RunMetrics)> {
    let ((_, s), c) = p.recorded.as_ref().zip(p.captured.as_ref())?;
    results.iter().find(|(r, _)| r == s).map(|(_, resimulated)| (c, resimulated))
}

fn single_value(p: &Plan, results: &[(Strategy, RunMetrics)]) -> anyhow::Result<Value> {
    let mut v = single_json(&p.cfg, results);
    mark_recording(&mut v, p);
    if let Some((c, resimulated)) = gap(p, results) {
        v["captured"] = serde_json::to_value(c)?;
        v["sim_to_real"] = sim_to_real(c, formation_of(resimulated));
    }
    Ok(v)
}

fn single_text(a: &CompareArgs, p: &Plan, results: &[(Strategy, RunMetrics)]) -> String {
    let mut out = String::new();
    if let Some((file, s)) = &p.recorded {
        let with = if a.scenario.overrides.is_empty() {
            String::new()
        } else {
            format!(" with {}", a.scenario.overrides.join(" "))
        };
        let on = if p.captured.is_some() { a.noise.calibrated_world() } else { "its world" };
        out += &format!(
            "A/B from {file} (recorded with {s}, marked *): each strategy resimulated on {on}{with}\n"
        );
    }
    out += &verdict_text(p);
    out += &single_table(&p.cfg, &p.shown, results, p.recorded.as_ref().map(|r| r.1));
    if let (Some((c, resimulated)), Some((_, s))) = (gap(p, results), &p.recorded) {
        out += &format!("{}\n", captured_lines(*s, c, resimulated, p.verdict.as_ref()));
    }
    out
}

/// `runs` runs per strategy (Table 2): random initial poses, or for a captured run its
/// calibrated poses and a new seed per run (one experiment: the noise varies, not the poses).
fn study(a: &CompareArgs, p: &Plan, runs: u64) -> anyhow::Result<()> {
    let strategies = &p.study.strategies;
    let bar = progress_bar(runs * strategies.len() as u64, "runs", a.json);
    let results = match p.captured {
        Some(_) => sim::seed_study(&p.cfg, strategies, runs, &|| bar.inc(1)),
        None => sim::monte_carlo(&p.cfg, strategies, runs, p.study.radius, &|| bar.inc(1)),
    };
    bar.finish_and_clear();
    let summary: Vec<(Strategy, Summary)> = results?.iter().map(|(s, m)| (*s, Summary::of(m))).collect();
    if a.json {
        crate::outln!("{}", serde_json::to_string_pretty(&study_value(p, runs, &summary)?)?)?;
    } else {
        crate::out!("{}", study_text(a, p, runs, &summary))?;
    }
    Ok(())
}

/// The captured run's strategy, its metrics and the study's averages of that strategy.
fn predicted<'r>(
    p: &'r Plan,
    summary: &'r [(Strategy, Summary)],
) -> Option<(Strategy, &'r RunMetrics, (Stats, Stats))> {
    let ((_, s), c) = p.recorded.as_ref().zip(p.captured.as_ref())?;
    summary.iter().find(|(r, _)| r == s).map(|(_, sum)| (*s, c, sum.formation))
}

fn study_value(p: &Plan, runs: u64, summary: &[(Strategy, Summary)]) -> anyhow::Result<Value> {
    let mut v = study_json(&p.cfg, runs, p.study.radius, summary);
    mark_recording(&mut v, p);
    if let Some((_, c, (u, d))) = predicted(p, summary) {
        v["radius_m"] = Value::Null;
        v["varies"] = "seed".into();
        v["captured"] = serde_json::to_value(c)?;
        v["sim_to_real"] = sim_to_real(c, (u.avg, d.avg));
        v["sim_to_real"]["runs"] = runs.into();
    }
    Ok(v)
}

fn study_text(a: &CompareArgs, p: &Plan, runs: u64, summary: &[(Strategy, Summary)]) -> String {
    let mut out = match (&p.recorded, p.captured.is_some()) {
        (Some((file, s)), true) => format!(
            "study of {file} (recorded with {s}) on {}: {runs} seeds from its initial poses\n",
            a.noise.calibrated_world()
        ),
        (Some((file, s)), false) => {
            format!("study on the world of {file} (recorded with {s}), initial poses drawn anew per run\n")
        }
        (None, _) => String::new(),
    };
    out += &verdict_text(p);
    let spread = p.captured.is_none().then_some(p.study.radius);
    out += &study_table(&p.cfg, &p.shown, runs, spread, summary);
    if let Some((s, c, (u, d))) = predicted(p, summary) {
        out += &format!("{}\n", predicted_lines(s, c, (u, d), runs, p.verdict.as_ref()));
    }
    out
}

/// How far the resimulation of a captured run's own strategy is from the run: the ratios
/// resimulated / captured of updates and formation d_RMS (1 is a perfect twin).
fn sim_to_real(captured: &RunMetrics, (updates, d_rms_m): (f64, f64)) -> Value {
    let ratio = |r: f64, c: f64| if c > 0.0 { json!(r / c) } else { Value::Null };
    json!({
        "updates": ratio(updates, captured.formation.updates as f64),
        "d_rms_m": ratio(d_rms_m, captured.formation.d_rms_m),
    })
}

/// The resimulated formation's updates and d_RMS, for [`sim_to_real`].
fn formation_of(m: &RunMetrics) -> (f64, f64) {
    (m.formation.updates as f64, m.formation.d_rms_m)
}

/// The captured run's own row.
fn captured_line(s: Strategy, c: &RunMetrics) -> String {
    format!(
        "captured   {}: updates {} · d_RMS {:.3} m (of the measured poses or the Centre's estimates: a field run has no true poses)",
        s.name(),
        c.formation.updates,
        c.formation.d_rms_m
    )
}

/// The captured run beside the study's mean of its strategy, with the mean's 95 % interval.
fn predicted_lines(
    s: Strategy,
    c: &RunMetrics,
    (u, d): (Stats, Stats),
    runs: u64,
    verdict: Option<&Verdict>,
) -> String {
    let half = |st: Stats| stats::mean_half_width(st.std, runs as usize).unwrap_or(f64::INFINITY);
    format!(
        "{}\npredicted  {} (mean of {runs} seeds, 95 %): updates {:.1} ± {:.1} · d_RMS {:.3} ± {:.3} m{}",
        captured_line(s, c),
        s.name(),
        u.avg,
        half(u),
        d.avg,
        half(d),
        super::verdict::mark(verdict)
    )
}

/// The captured run's own row, and the sim-to-real gap of its strategy.
fn captured_lines(
    s: Strategy,
    c: &RunMetrics,
    resimulated: &RunMetrics,
    verdict: Option<&Verdict>,
) -> String {
    let v = sim_to_real(c, formation_of(resimulated));
    let shown = |x: &Value| x.as_f64().map_or("–".to_string(), |r| format!("×{r:.2}"));
    let (updates, d_rms_m) = formation_of(resimulated);
    format!(
        "{}\nsim-to-real: {} resimulated on the calibrated world made {updates} updates to the capture's {} ({}) \
         and d_RMS {d_rms_m:.3} m to its {:.3} m ({}); ×1.00 would be a twin that predicts the capture exactly{}",
        captured_line(s, c),
        s.name(),
        c.formation.updates,
        shown(&v["updates"]),
        c.formation.d_rms_m,
        shown(&v["d_rms_m"]),
        super::verdict::mark(verdict)
    )
}

/// Refuses a study beyond the documented limits before anything is allocated or run.
fn check_study_size(cfg: &Config, runs: u64, strategies: usize) -> anyhow::Result<()> {
    // Within the study runs limit (study::plan), so at most MAX_RUNS × 3 × MAX_ROBOT_TICKS: no overflow.
    let work = runs * strategies as u64 * cfg.robot_ticks();
    if work > MAX_STUDY_ROBOT_TICKS {
        return Err(InputError(format!(
            "--runs {runs}: {runs} runs × {strategies} strategies × {} robot-instants = {work}; at most {MAX_STUDY_ROBOT_TICKS} (the study size limit); use fewer runs or a shorter run.duration",
            cfg.robot_ticks()
        ))
        .into());
    }
    Ok(())
}

/// Names the recording an A/B comparison was resimulated from and its own strategy; for
/// a field recording, the calibration's verdict (`trusted` at the top, and `calibration`
/// with the reasons).
fn mark_recording(v: &mut Value, p: &Plan) {
    if let Some((file, s)) = &p.recorded {
        v["recording"] = file.clone().into();
        v["recorded_strategy"] = s.name().into();
    }
    if let Some(verdict) = &p.verdict {
        v["trusted"] = verdict.trusted.into();
        v["calibration"] = super::verdict::value(verdict);
    }
}

/// The verdict's lines for a field recording's table; nothing for a simulated world.
fn verdict_text(p: &Plan) -> String {
    p.verdict.as_ref().map(super::verdict::text).unwrap_or_default()
}

/// The JSON of one run per strategy (the contract of `compare --json`).
pub(crate) fn single_json(cfg: &Config, results: &[(Strategy, RunMetrics)]) -> Value {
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

/// A table in the paper's Table 1 layout: a label column, then per strategy a block of
/// R1..Rn and Formation columns under the strategy's title.
///
/// Column widths are taken from the contents when rendering, so the `│` of the header
/// lines fall exactly where the data rows have theirs, whatever the numbers.
struct Table {
    titles: Vec<String>,
    columns: Vec<String>,
    /// Label, then per block the cells (robots, then the formation).
    rows: Vec<(String, Vec<Vec<String>>)>,
}

/// Characters, not bytes: `│`, `Δ` and `·` are several bytes each.
fn width(s: &str) -> usize {
    s.chars().count()
}

/// `s` right-aligned in `w` characters.
fn right(s: &str, w: usize) -> String {
    format!("{}{s}", " ".repeat(w.saturating_sub(width(s))))
}

impl Table {
    fn new(robots: usize, strategies: &[Strategy], marked: Option<Strategy>) -> Self {
        let mut columns: Vec<String> = (1..=robots).map(|r| format!("R{r}")).collect();
        columns.push("Formation".to_string());
        let titles = strategies.iter().map(|s| title(*s, marked == Some(*s))).collect();
        Table { titles, columns, rows: Vec::new() }
    }

    /// A data row: per block the robots' cells and the formation's.
    fn row(&mut self, label: &str, blocks: Vec<(Vec<String>, String)>) {
        let cells = blocks
            .into_iter()
            .map(|(mut robots, formation)| {
                robots.truncate(self.columns.len() - 1);
                robots.push(formation);
                robots
            })
            .collect();
        self.rows.push((label.to_string(), cells));
    }

    /// Widths of block `b`'s columns: the widest of header and cells; the last column
    /// widens when the title needs more room than the columns give.
    fn widths(&self, b: usize) -> Vec<usize> {
        let mut w: Vec<usize> = self.columns.iter().map(|c| width(c)).collect();
        for (_, blocks) in &self.rows {
            for (wi, cell) in w.iter_mut().zip(&blocks[b]) {
                *wi = (*wi).max(width(cell));
            }
        }
        // Each column takes a space before it; the title takes one too.
        let inner: usize = w.iter().map(|x| x + 1).sum();
        if let Some(last) = w.last_mut() {
            *last += (width(&self.titles[b]) + 1).saturating_sub(inner);
        }
        w
    }

    /// One line: the label, then per block `│` and the cells right-aligned; a space
    /// closes each block but the last.
    fn line(label: &str, label_w: usize, widths: &[Vec<usize>], blocks: &[Vec<String>]) -> String {
        let mut out = format!("{label}{}", " ".repeat(label_w - width(label)));
        for (i, (ws, cells)) in widths.iter().zip(blocks).enumerate() {
            out.push_str(if i == 0 { "│" } else { " │" });
            for (w, c) in ws.iter().zip(cells) {
                out.push(' ');
                out.push_str(&right(c, *w));
            }
        }
        out
    }

    fn render(&self) -> String {
        let label_w = self.rows.iter().map(|(l, _)| width(l) + 1).max().unwrap_or(0);
        let widths: Vec<Vec<usize>> = (0..self.titles.len()).map(|b| self.widths(b)).collect();
        let mut head = " ".repeat(label_w);
        for (i, (t, ws)) in self.titles.iter().zip(&widths).enumerate() {
            let inner: usize = ws.iter().map(|w| w + 1).sum();
            let bar = if i == 0 { "│" } else { " │" };
            head.push_str(&format!("{bar} {t}{}", " ".repeat(inner - 1 - width(t))));
        }
        let sub = vec![self.columns.clone(); self.titles.len()];
        let mut out = format!("{}\n{}\n", head.trim_end(), Table::line("", label_w, &widths, &sub));
        for (label, blocks) in &self.rows {
            out.push_str(&Table::line(label, label_w, &widths, blocks));
            out.push('\n');
        }
        out
    }
}

/// What the tables call the scenario: the file it was read from (whatever `name` the file
/// keeps inside: `scenario show paper-lab > my.toml` keeps `paper-lab`), else its name.
fn shown_scenario(cfg: &Config, given: Option<&str>) -> String {
    match given {
        Some(g) if !formlog_core::config::BUILTIN_SCENARIOS.iter().any(|(n, _)| *n == g) => {
            if g == cfg.name {
                g.to_string()
            } else {
                format!("{g} (name {})", cfg.name)
            }
        }
        _ => cfg.name.clone(),
    }
}

fn header(cfg: &Config, shown: &str) -> String {
    format!(
        "scenario {shown} · seed {} · {} s · Δ = {} ms\n",
        cfg.run.seed,
        cfg.run.duration,
        cfg.run.delta * 1e3
    )
}

/// The human-readable Table 1.
pub(crate) fn single_table(
    cfg: &Config,
    shown: &str,
    results: &[(Strategy, RunMetrics)],
    marked: Option<Strategy>,
) -> String {
    let strategies: Vec<Strategy> = results.iter().map(|(s, _)| *s).collect();
    let n = cfg.robots.len();
    let mut t = Table::new(n, &strategies, marked);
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
    t.row(
        "d_L2 [m√s]",
        results
            .iter()
            .map(|(_, m)| {
                (
                    m.robots.iter().map(|r| format!("{:.3}", r.d_l2_m)).collect(),
                    format!("{:.3}", m.formation.d_l2_m),
                )
            })
            .collect(),
    );
    let mut out = header(cfg, shown);
    out.push_str(&t.render());
    out.push('\n');
    for (s, m) in results {
        let holds: u64 = m.robots.iter().map(|r| r.hold_updates).sum();
        out.push_str(&format!(
            "{:<14} wireless messages {:>6} (lost {}) · updates without a fresh measurement {} · holds {}\n",
            s.name(),
            m.wireless_messages,
            m.lost_messages,
            m.unmeasured_updates,
            holds
        ));
    }
    out
}

/// AVG/STD of a strategy's runs, and the formation's updates and d_RMS of each run.
pub(crate) struct Summary {
    robots: Vec<(Stats, Stats)>,
    formation: (Stats, Stats),
    wireless: Stats,
    formation_by_run: (Vec<f64>, Vec<f64>),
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
        Summary {
            robots,
            formation: (Stats::of(&u), Stats::of(&d)),
            wireless: Stats::of(&w),
            formation_by_run: (u, d),
        }
    }
}

fn stats_json(id: Option<usize>, (u, d): &(Stats, Stats)) -> Value {
    let mut v = json!({"updates_avg": u.avg, "updates_std": u.std, "d_rms_avg": d.avg, "d_rms_std": d.std});
    if let Some(i) = id {
        v["id"] = json!(i + 1);
    }
    v
}

/// The formation's AVG/STD, each run's values and the 95 % Student t interval of each
/// average (`null` for a single run).
fn formation_json(sum: &Summary) -> Value {
    let (u, d) = &sum.formation_by_run;
    let interval = |v: &[f64]| stats::mean_interval(v).map(|(m, h)| [m - h, m + h]);
    let mut v = stats_json(None, &sum.formation);
    v["updates_by_run"] = json!(u);
    v["d_rms_m_by_run"] = json!(d);
    v["updates_avg_interval"] = json!(interval(u));
    v["d_rms_avg_interval"] = json!(interval(d));
    v
}

/// The JSON of a Monte Carlo study (the contract of `compare --runs N --json`).
pub(crate) fn study_json(cfg: &Config, runs: u64, radius: f64, results: &[(Strategy, Summary)]) -> Value {
    let mut strategies = Map::new();
    for (s, sum) in results {
        let robots: Vec<Value> =
            sum.robots.iter().enumerate().map(|(i, st)| stats_json(Some(i), st)).collect();
        strategies.insert(
            s.name().to_string(),
            json!({"robots": robots, "formation": formation_json(sum),
                   "wireless_messages": sum.wireless.avg,
                   "wireless_messages_avg": sum.wireless.avg, "wireless_messages_std": sum.wireless.std}),
        );
    }
    json!({"scenario": cfg.name, "seed": cfg.run.seed, "duration_s": cfg.run.duration, "runs": runs, "radius_m": radius,
           "strategies": strategies})
}

/// The human-readable Table 2.
/// `radius`: the disc the initial positions were drawn in; `None` for a study over seeds
/// from the same initial poses (a captured run's).
pub(crate) fn study_table(
    cfg: &Config,
    shown: &str,
    runs: u64,
    radius: Option<f64>,
    results: &[(Strategy, Summary)],
) -> String {
    let strategies: Vec<Strategy> = results.iter().map(|(s, _)| *s).collect();
    let mut t = Table::new(cfg.robots.len(), &strategies, None);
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
    let mut out = header(cfg, shown);
    out.push_str(&match radius {
        Some(radius) => format!(
            "{runs} runs, initial positions within {radius} m of F1..F{}, headings uniform in (−π, π]\n",
            cfg.robots.len()
        ),
        None => format!(
            "{runs} runs from the same initial poses, seeds {}–{}\n",
            cfg.run.seed,
            cfg.run.seed.wrapping_add(runs - 1)
        ),
    });
    out.push_str(&t.render());
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cells(robots: &[&str], formation: &str) -> (Vec<String>, String) {
        (robots.iter().map(|s| s.to_string()).collect(), formation.to_string())
    }

    #[test]
    fn columns_take_the_width_of_their_widest_cell_and_a_long_title_widens_its_block() {
        let mut t = Table::new(1, &[Strategy::Periodic, Strategy::Centralized], Some(Strategy::Centralized));
        t.row("Updates", vec![cells(&["6500"], "6500"), cells(&["29"], "29")]);
        t.row("d [m]", vec![cells(&["1.31"], "3.74"), cells(&["1.12"], "3.62")]);
        // Labels: 7 characters + 1. Block 1: R1 4 wide, Formation 9, " 6500 Formation" = 15
        // characters, room for "Periodic [Δ]" (12 + 1). Block 2: its title (22 + 1 with the
        // space) is wider than the 15 its columns need, so Formation grows by 8 to 17.
        let want = [
            "        │ Periodic [Δ]   │ STC Centralized (26) *",
            "        │   R1 Formation │   R1         Formation",
            "Updates │ 6500      6500 │   29                29",
            "d [m]   │ 1.31      3.74 │ 1.12              3.62",
        ];
        assert_eq!(t.render(), want.map(|l| format!("{l}\n")).concat());
    }

    #[test]
    fn width_counts_characters_not_bytes() {
        assert_eq!(width("│Δ·"), 3);
        assert_eq!(right("Δ", 3), "  Δ");
    }
}
