//! SVG figures like the paper's: trajectories against references with markers every 13 s
//! (Fig. 4), velocity commands against references (Fig. 5), Lyapunov functions with their
//! thresholds and a zoom of the first 2 s, and inter-event times (Fig. 6). One run, or
//! several strategies: side by side in Fig. 4 and 6, overlaid in Fig. 5. As in the paper, colour means robot in Fig. 4 and 6
//! (R1 blue, R2 red, R3 black, formation green) and strategy in Fig. 5 (periodic blue,
//! decentralized red, centralized black, reference green), in `plot` and `compare --plot`.

use formlog_core::analysis::{PlotData, RobotSeries};
use formlog_core::schemas::RobotId;
use plotters::coord::types::RangedCoordf64;
use plotters::coord::CoordTranslate;
use plotters::element::DashedPathElement;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::path::{Path, PathBuf};

const ROBOT_COLORS: [RGBColor; 3] = [BLUE, RED, BLACK];
const REFERENCE: RGBColor = RGBColor(0, 150, 0);
/// Grid lines: light enough that the dashed references stay visible.
const GRID: RGBColor = RGBColor(225, 225, 225);
/// The zoom of Fig. 6, s from the start.
const ZOOM_S: f64 = 2.0;
/// Dash and gap of the references, px.
const DASH: (u32, u32) = (6, 4);
/// Marker period of Fig. 4, s.
const MARK_EVERY_S: f64 = 13.0;
/// At most this many points per drawn series (the SVG stays small; shape is kept).
const MAX_POINTS: usize = 4000;
/// Font size of tick labels and legend entries in plotters' units: plotters writes
/// `size / 1.24` into the SVG, so 14 is 11.3 px at the figure's native size.
pub(crate) const LABEL: u32 = 14;
/// Font size of axis titles, plotters' units (12.1 px).
pub(crate) const AXIS_TITLE: u32 = 15;

fn robot_color(i: usize) -> RGBColor {
    ROBOT_COLORS[i % ROBOT_COLORS.len()]
}

/// Strategy colours as in the paper's Fig. 5: periodic blue, decentralized red, centralized black.
fn strategy_color(name: &str) -> RGBColor {
    match name {
        "periodic" => BLUE,
        "decentralized" => RED,
        _ => BLACK,
    }
}

fn err<E: std::fmt::Display>(e: E) -> anyhow::Error {
    anyhow::anyhow!("cannot draw figure: {e}")
}

/// The largest magnitude an axis extends to. A doctored or overflowed recording may hold
/// 1e155 or infinity; an axis spanning it would make plotters lay out ticks without end,
/// so such values are left off the axes (and drawn clamped, see [`Clip`]).
const MAX_AXIS: f64 = 1e15;

/// True for a value the axes may extend to.
fn sane(v: f64) -> bool {
    v.is_finite() && v.abs() <= MAX_AXIS
}

/// A chart's axis ranges, widened by their span on every side: points are clamped into
/// it, so a far-off value (left off the axes, see [`sane`]) is drawn at the edge instead
/// of overflowing plotters' pixel arithmetic.
#[derive(Clone, Copy)]
struct Clip {
    x: (f64, f64),
    y: (f64, f64),
}

impl Clip {
    fn new(x: std::ops::Range<f64>, y: std::ops::Range<f64>) -> Self {
        let widen = |r: std::ops::Range<f64>| (r.start - (r.end - r.start), r.end + (r.end - r.start));
        Clip { x: widen(x), y: widen(y) }
    }
    fn point(&self, (x, y): (f64, f64)) -> (f64, f64) {
        let c = |v: f64, (lo, hi): (f64, f64)| if v.is_nan() { lo } else { v.clamp(lo, hi) };
        (c(x, self.x), c(y, self.y))
    }
    /// At most [`MAX_POINTS`] of a series, each clamped.
    fn series(&self, v: &[(f64, f64)]) -> Vec<(f64, f64)> {
        let step = v.len().div_ceil(MAX_POINTS).max(1);
        v.iter().step_by(step).map(|p| self.point(*p)).collect()
    }
}

fn bounds(points: impl Iterator<Item = (f64, f64)>) -> (f64, f64, f64, f64) {
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for (x, y) in points.filter(|(x, y)| sane(*x) && sane(*y)) {
        x0 = x0.min(x);
        x1 = x1.max(x);
        y0 = y0.min(y);
        y1 = y1.max(y);
    }
    if x0 > x1 {
        return (0.0, 1.0, 0.0, 1.0);
    }
    let pad = |a: f64, b: f64| ((b - a) * 0.05).max(1e-3);
    (x0 - pad(x0, x1), x1 + pad(x0, x1), y0 - pad(y0, y1), y1 + pad(y0, y1))
}

/// The figures' file names, in the order [`render`] returns them.
pub(crate) const FIGURES: [&str; 3] = ["trajectories.svg", "velocities.svg", "lyapunov.svg"];

/// The figures of one or several runs as (file name, SVG text).
pub(crate) fn render(data: &[PlotData]) -> anyhow::Result<Vec<(&'static str, String)>> {
    let draws = [trajectories as fn(&mut String, &[PlotData]) -> anyhow::Result<()>, velocities, lyapunov];
    let mut out = Vec::new();
    for (name, draw) in FIGURES.into_iter().zip(draws) {
        let mut svg = String::new();
        draw(&mut svg, data)?;
        out.push((name, svg));
    }
    Ok(out)
}

/// Writes the three figures of one run into `dir`; returns their paths. Figures `dir`
/// holds already are refused unless `force`.
pub(crate) fn write_run(dir: &Path, data: &PlotData, force: bool) -> anyhow::Result<Vec<PathBuf>> {
    write_all(dir, std::slice::from_ref(data), force)
}

/// Writes the figures of several strategies into `dir`, as [`write_run`] does: the
/// trajectories and the Lyapunov functions side by side (a panel, or a row, per strategy),
/// the velocity commands overlaid in one panel per robot.
pub(crate) fn write_comparison(dir: &Path, data: &[PlotData], force: bool) -> anyhow::Result<Vec<PathBuf>> {
    write_all(dir, data, force)
}

/// Refuses a `dir` that is a file, or that holds any of the [`FIGURES`] when not `force`
/// (one line naming them).
pub(crate) fn refuse_overwrite(dir: &Path, force: bool) -> Result<(), crate::exit::InputError> {
    if dir.exists() && !dir.is_dir() {
        return Err(crate::exit::InputError(format!(
            "{}: exists and is not a directory; give a directory for the figures",
            dir.display()
        )));
    }
    let held: Vec<&str> = FIGURES.into_iter().filter(|f| dir.join(f).exists()).collect();
    if held.is_empty() || force {
        return Ok(());
    }
    Err(crate::exit::InputError(format!(
        "{}: already holds {}; pass --force to overwrite them",
        dir.display(),
        held.join(", ")
    )))
}

fn write_all(dir: &Path, data: &[PlotData], force: bool) -> anyhow::Result<Vec<PathBuf>> {
    refuse_overwrite(dir, force)?;
    std::fs::create_dir_all(dir)
        .map_err(|e| crate::exit::InputError(format!("{}: cannot create directory: {e}", dir.display())))?;
    let mut out = Vec::new();
    for (name, svg) in render(data)? {
        let path = dir.join(name);
        crate::files::write_via_partial(&path, |partial| Ok(std::fs::write(partial, svg)?))?;
        out.push(path);
    }
    Ok(out)
}

/// Labels on the x axis of a linear chart (plotters' upper bound).
const X_LABELS: usize = 8;
/// Labels on the y axis of a linear chart.
const Y_LABELS: usize = 6;

/// The mesh every linear chart uses: axis titles, tick labels of [`LABEL`] size formatted
/// by [`tick`], a light major grid and no minor grid.
pub(crate) fn mesh<'a, DB: DrawingBackend + 'a>(
    chart: &mut ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>,
    x: &str,
    y: &str,
) -> anyhow::Result<()>
where
    DB::ErrorType: 'static,
{
    let (xr, yr) = (chart.x_range(), chart.y_range());
    let x_fmt = move |v: &f64| tick(*v, xr.end - xr.start, X_LABELS);
    let y_fmt = move |v: &f64| tick(*v, yr.end - yr.start, Y_LABELS);
    chart
        .configure_mesh()
        .x_desc(x)
        .y_desc(y)
        .label_style(("sans-serif", LABEL))
        .axis_desc_style(("sans-serif", AXIS_TITLE))
        .x_label_formatter(&x_fmt)
        .y_label_formatter(&y_fmt)
        .bold_line_style(GRID)
        .light_line_style(TRANSPARENT)
        .x_labels(X_LABELS)
        .y_labels(Y_LABELS)
        .draw()
        .map_err(err)
}

/// The step plotters puts between at most `labels` ticks over `span`, or one 1-2-5 step
/// finer (so [`tick`] may show a decimal more than needed, never one fewer).
fn tick_step(span: f64, labels: usize) -> f64 {
    if !(span.is_finite() && span > 0.0) {
        return 1.0;
    }
    let mut step = libm::pow(10.0, libm::floor(libm::log10(span)) + 1.0);
    // Finer 1-2-5 steps while the next still fits in `labels + 3` ticks: plotters, aligning
    // its ends inward, fits a step whenever span / step + 1 ≤ labels + 2.5.
    for k in 0.. {
        let next = step / [2.0, 2.5, 2.0][k % 3];
        if span / next + 1.0 > (labels + 3) as f64 {
            break;
        }
        step = next;
    }
    step
}

/// A linear axis's tick label: as many decimals as the tick step over `span` with at most
/// `labels` ticks needs, and 0 for a tick that rounds to zero from below (never "-0.0").
pub(crate) fn tick(v: f64, span: f64, labels: usize) -> String {
    let decimals = (-libm::floor(libm::log10(tick_step(span, labels)))).max(0.0) as usize;
    let text = format!("{v:.decimals$}");
    match text.strip_prefix('-') {
        Some(rest) if rest.bytes().all(|b| b == b'0' || b == b'.') => rest.to_string(),
        _ => text,
    }
}

/// `v` in powers of ten with superscript exponents, `digits` significant digits:
/// 10⁻⁴, 3.3×10⁻⁵, −2×10³; 0 as "0". Axis ticks and legends write these, not `1e-4`.
pub(crate) fn power_of_ten(v: f64, digits: usize) -> String {
    if v == 0.0 || !v.is_finite() {
        return if v == 0.0 { "0".into() } else { format!("{v}") };
    }
    let s = format!("{:.*e}", digits.saturating_sub(1), v.abs());
    let (mantissa, exp) = s.split_once('e').unwrap_or((&s, "0"));
    let mantissa =
        if mantissa.contains('.') { mantissa.trim_end_matches('0').trim_end_matches('.') } else { mantissa };
    let sign = if v < 0.0 { "−" } else { "" };
    let power = format!("10{}", superscript(exp));
    if mantissa == "1" {
        format!("{sign}{power}")
    } else {
        format!("{sign}{mantissa}×{power}")
    }
}

/// Unicode superscripts of an integer's text (`-4` → `⁻⁴`).
fn superscript(n: &str) -> String {
    n.chars()
        .map(|c| match c {
            '-' => '⁻',
            '0' => '⁰',
            '1' => '¹',
            '2' => '²',
            '3' => '³',
            d => char::from_u32(0x2070 + d.to_digit(10).unwrap_or(0)).unwrap_or(d),
        })
        .collect()
}

/// Fig. 4: per strategy, every robot's path (solid) and reference (dashed), with a circle
/// (robot) and a cross (reference) every 13 s.
fn trajectories(svg: &mut String, data: &[PlotData]) -> anyhow::Result<()> {
    let panel = 520;
    let root = SVGBackend::with_string(svg, (panel * data.len() as u32, panel)).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let all = data.iter().flat_map(|d| d.robots.iter().flat_map(|r| r.xy.iter().chain(&r.ref_xy).copied()));
    let (x0, x1, y0, y1) = bounds(all);
    // Equal scales on both axes.
    let span = (x1 - x0).max(y1 - y0);
    let (cx, cy) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0);
    let (xs, ys) = (cx - span / 2.0..cx + span / 2.0, cy - span / 2.0..cy + span / 2.0);
    let clip = Clip::new(xs.clone(), ys.clone());
    for (area, d) in root.split_evenly((1, data.len())).iter().zip(data) {
        let mut chart = ChartBuilder::on(area)
            .caption(format!("Trajectories — {}", d.strategy), ("sans-serif", 18))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(50)
            .build_cartesian_2d(xs.clone(), ys.clone())
            .map_err(err)?;
        mesh(&mut chart, "x [m]", "y [m]")?;
        for (i, r) in d.robots.iter().enumerate() {
            let c = robot_color(i);
            chart
                .draw_series(LineSeries::new(clip.series(&r.xy), c.stroke_width(2)))
                .map_err(err)?
                .label(format!("R{} path", i + 1))
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], c.stroke_width(2)));
            chart
                .draw_series(DashedLineSeries::new(clip.series(&r.ref_xy), DASH.0, DASH.1, c.stroke_width(1)))
                .map_err(err)?
                .label(format!("R{} reference", i + 1))
                .legend(move |(x, y)| dashes(x, y, c.stroke_width(1)));
            let marks = marks(r);
            chart
                .draw_series(marks.iter().map(|&k| Circle::new(clip.point(r.xy[k]), 5, c.stroke_width(2))))
                .map_err(err)?;
            chart
                .draw_series(marks.iter().map(|&k| Cross::new(clip.point(r.ref_xy[k]), 5, c.stroke_width(2))))
                .map_err(err)?;
        }
        // The markers' legend entries, in grey: their colour is the robot's.
        let grey = RGBColor(90, 90, 90);
        let at_none = std::iter::empty::<Circle<(f64, f64), i32>>();
        chart
            .draw_series(at_none)
            .map_err(err)?
            .label(format!("robot every {MARK_EVERY_S} s"))
            .legend(move |(x, y)| Circle::new((x + 9, y), 5, grey.stroke_width(2)));
        chart
            .draw_series(std::iter::empty::<Cross<(f64, f64), i32>>())
            .map_err(err)?
            .label(format!("reference every {MARK_EVERY_S} s"))
            .legend(move |(x, y)| Cross::new((x + 9, y), 5, grey.stroke_width(2)));
        // Lower right: the figure-eight of the built-in scenarios leaves that corner empty,
        // while the robots start upper left.
        draw_legend(&mut chart, SeriesLabelPosition::LowerRight)?;
    }
    root.present().map_err(err)?;
    Ok(())
}

/// A legend sample drawn dashed, as the series is.
fn dashes(x: i32, y: i32, style: ShapeStyle) -> DashedPathElement<std::vec::IntoIter<(i32, i32)>, u32> {
    DashedPathElement::new(vec![(x, y), (x + 20, y)], DASH.0, DASH.1, style)
}

/// The legend box every figure uses.
fn draw_legend<'a, DB: DrawingBackend + 'a, CT: CoordTranslate>(
    chart: &mut ChartContext<'a, DB, CT>,
    position: SeriesLabelPosition,
) -> anyhow::Result<()>
where
    DB::ErrorType: 'static,
{
    chart
        .configure_series_labels()
        .position(position)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", LABEL))
        .draw()
        .map_err(err)
}

/// Sample indices at 0, 13, 26, … s.
fn marks(r: &RobotSeries) -> Vec<usize> {
    let mut out = Vec::new();
    let mut next = 0.0;
    for (k, &t) in r.t.iter().enumerate() {
        if t + 1e-9 >= next {
            out.push(k);
            next += MARK_EVERY_S;
        }
    }
    out
}

/// A command history as a step line (each command held until the next), up to `t_end`.
fn steps(t: &[f64], v: &[f64], t_end: f64) -> Vec<(f64, f64)> {
    let mut out = Vec::with_capacity(2 * t.len());
    for i in 0..t.len() {
        let until = t.get(i + 1).copied().unwrap_or(t_end);
        out.push((t[i], v[i]));
        out.push((until, v[i]));
    }
    out
}

/// The range of the values `pick` takes from every run's robot `i`, padded.
fn value_range(data: &[PlotData], i: usize, pick: impl Fn(&RobotSeries) -> [&[f64]; 2]) -> (f64, f64) {
    let (mut lo, mut hi) = (0.0f64, 0.0f64);
    for v in data.iter().flat_map(|d| pick(&d.robots[i]).concat()).filter(|v| sane(*v)) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    let pad = ((hi - lo) * 0.05).max(1e-3);
    (lo - pad, hi + pad)
}

/// Fig. 5: per robot, v and ω commands of every strategy (colour = strategy) against the
/// reference (green); the legend in the v panel of each row.
fn velocities(svg: &mut String, data: &[PlotData]) -> anyhow::Result<()> {
    let robots = data.first().map_or(0, |d| d.robots.len());
    let root = SVGBackend::with_string(svg, (1200, 280 * robots as u32)).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let t_end = data
        .iter()
        .flat_map(|d| d.robots.iter().filter_map(|r| r.t.last().copied()))
        .filter(|t| sane(*t))
        .fold(0.0, f64::max);
    let areas = root.split_evenly((robots, 2));
    for i in 0..robots {
        for (col, (name, unit)) in [("v", "m/s"), ("ω", "rad/s")].into_iter().enumerate() {
            let pick = move |r: &RobotSeries| -> [Vec<f64>; 2] {
                if col == 0 {
                    [r.cmd_v.clone(), r.ref_v.clone()]
                } else {
                    [r.cmd_omega.clone(), r.ref_omega.clone()]
                }
            };
            let (lo, hi) = value_range(data, i, |r| {
                if col == 0 {
                    [&r.cmd_v, &r.ref_v]
                } else {
                    [&r.cmd_omega, &r.ref_omega]
                }
            });
            let (xs, ys) = (0.0..t_end.max(1e-3), lo..hi);
            let clip = Clip::new(xs.clone(), ys.clone());
            let mut chart = ChartBuilder::on(&areas[i * 2 + col])
                .caption(format!("R{} — {name}", i + 1), ("sans-serif", 16))
                .margin(8)
                .x_label_area_size(35)
                .y_label_area_size(55)
                .build_cartesian_2d(xs, ys)
                .map_err(err)?;
            mesh(&mut chart, "t [s]", &format!("{name} [{unit}]"))?;
            for d in data {
                let [c, _] = pick(&d.robots[i]);
                let color = strategy_color(&d.strategy);
                chart
                    .draw_series(LineSeries::new(
                        clip.series(&steps(&d.robots[i].cmd_t, &c, t_end)),
                        color.stroke_width(1),
                    ))
                    .map_err(err)?
                    .label(format!("{} command", d.strategy))
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], color));
            }
            let r = &data[0].robots[i];
            let [_, rf] = pick(r);
            let reference: Vec<(f64, f64)> = r.t.iter().copied().zip(rf).collect();
            chart
                .draw_series(LineSeries::new(clip.series(&reference), REFERENCE.stroke_width(2)))
                .map_err(err)?
                .label("reference")
                .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], REFERENCE.stroke_width(2)));
            // The legend in each v panel only, upper right, where v has settled low; the ω
            // panel beside it has the same colours, and its curves fill its corners.
            if col == 0 {
                draw_legend(&mut chart, SeriesLabelPosition::UpperRight)?;
            }
        }
    }
    root.present().map_err(err)?;
    Ok(())
}

/// Smallest V drawn on the log scale.
const FLOOR: f64 = 1e-8;

/// One Lyapunov panel of Fig. 6 over [0, t_end]: every V_n, the formation's V and the
/// thresholds V0 (26) and V0/N (27), with the legend inside at `legend` (or none: it is
/// drawn beside the panel by [`side_legend`]).
fn lyapunov_panel(
    area: &DrawingArea<SVGBackend<'_>, plotters::coord::Shift>,
    d: &PlotData,
    t_end: f64,
    title: &str,
    legend: Option<SeriesLabelPosition>,
) -> anyhow::Result<()> {
    let entries = lyapunov_entries(d);
    let t = d.robots.first().map(|r| r.t.as_slice()).unwrap_or_default();
    let formation = d.formation_lyapunov();
    let within = |k: usize| t.get(k).is_some_and(|t| *t <= t_end);
    let v_max = (0..formation.len())
        .filter(|&k| within(k))
        .map(|k| formation[k])
        .filter(|v| sane(*v))
        .chain(d.v0())
        .fold(FLOOR * 10.0, f64::max);
    // The lowest value shown: the smallest visible V or threshold, never below FLOOR.
    let visible = d.robots.iter().flat_map(|r| r.t.iter().zip(&r.lyapunov).filter(|(t, _)| **t <= t_end));
    let lowest = visible
        .map(|(_, v)| *v)
        .chain(d.v0().map(|v0| v0 / d.robots.len().max(1) as f64))
        .filter(|v| sane(*v) && *v > 0.0)
        .fold(v_max, f64::min);
    let floor = (lowest * 0.5).max(FLOOR);
    // Log scale: clamped from the floor up, never below it.
    let clip = Clip { x: (0.0, 2.0 * t_end), y: (floor, v_max * 4.0) };
    let mut chart = ChartBuilder::on(area)
        .caption(title, ("sans-serif", 15))
        .margin(8)
        .x_label_area_size(35)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..t_end, (floor..v_max * 2.0).log_scale())
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("t [s]")
        .y_desc("V = ½d² + 1 − cos φ  [m²]")
        .label_style(("sans-serif", LABEL))
        .axis_desc_style(("sans-serif", AXIS_TITLE))
        .x_label_formatter(&|v| tick(*v, t_end, X_LABELS))
        .y_label_formatter(&|v| power_of_ten(*v, 2))
        .bold_line_style(GRID)
        .light_line_style(TRANSPARENT)
        .x_labels(X_LABELS)
        .draw()
        .map_err(err)?;
    let until =
        |pts: Vec<(f64, f64)>| -> Vec<(f64, f64)> { pts.into_iter().filter(|p| p.0 <= t_end).collect() };
    for (i, r) in d.robots.iter().enumerate() {
        let c = robot_color(i);
        let pts = until(r.t.iter().zip(&r.lyapunov).map(|(t, v)| (*t, v.max(floor))).collect());
        chart
            .draw_series(LineSeries::new(clip.series(&pts), c.stroke_width(1)))
            .map_err(err)?
            .label(&entries[i].label)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], c));
    }
    let pts = until(t.iter().zip(&formation).map(|(t, v)| (*t, v.max(floor))).collect());
    chart
        .draw_series(LineSeries::new(clip.series(&pts), REFERENCE.stroke_width(2)))
        .map_err(err)?
        .label(&entries[d.robots.len()].label)
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], REFERENCE.stroke_width(2)));
    for e in entries.iter().filter(|e| e.level.is_some()) {
        let (level, style) = (e.level.unwrap_or_default(), e.color.stroke_width(e.width));
        chart
            .draw_series(DashedLineSeries::new(vec![(0.0, level), (t_end, level)], 3, 3, style))
            .map_err(err)?
            .label(&e.label)
            .legend(move |(x, y)| DashedPathElement::new(vec![(x, y), (x + 20, y)], 3u32, 3u32, style));
    }
    match legend {
        Some(position) => draw_legend(&mut chart, position),
        None => Ok(()),
    }
}

/// One line of a Lyapunov panel's legend.
struct Entry {
    label: String,
    color: RGBColor,
    width: u32,
    /// A threshold's level (drawn dashed), or `None` for a curve.
    level: Option<f64>,
}

/// What a Lyapunov panel draws, in order: V_n (9) per robot, the formation's V (10), and
/// the thresholds V0 (26) and V0/N (27) when the run has them.
fn lyapunov_entries(d: &PlotData) -> Vec<Entry> {
    let mut out: Vec<Entry> = (0..d.robots.len())
        .map(|i| Entry {
            label: format!("V{} (9)", subscript(i + 1)),
            color: robot_color(i),
            width: 1,
            level: None,
        })
        .collect();
    out.push(Entry { label: "V formation (10)".into(), color: REFERENCE, width: 2, level: None });
    if let Some(v0) = d.v0() {
        let n = d.robots.len().max(1) as f64;
        out.push(Entry {
            label: format!("V₀ = {} (26)", power_of_ten(v0, 3)),
            color: REFERENCE,
            width: 1,
            level: Some(v0),
        });
        out.push(Entry {
            label: format!("V₀/N = {} (27)", power_of_ten(v0 / n, 2)),
            color: RGBColor(120, 120, 120),
            width: 1,
            level: Some(v0 / n),
        });
    }
    out
}

/// Width of the legend beside the whole-run Lyapunov panel, px.
const SIDE_LEGEND_W: u32 = 175;

/// The legend of the whole-run Lyapunov panel, in a column of its own beside it, so it
/// hides none of the curves (they fill the whole run).
fn side_legend(
    area: &DrawingArea<SVGBackend<'_>, plotters::coord::Shift>,
    d: &PlotData,
) -> anyhow::Result<()> {
    let entries = lyapunov_entries(d);
    let (line, top) = (18, 40);
    let bottom = top + 8 + line * entries.len() as i32;
    area.draw(&Rectangle::new([(2, top), (SIDE_LEGEND_W as i32 - 6, bottom)], BLACK.stroke_width(1)))
        .map_err(err)?;
    let font = ("sans-serif", LABEL).into_font().color(&BLACK).pos(Pos::new(HPos::Left, VPos::Center));
    for (k, e) in entries.iter().enumerate() {
        let y = top + 4 + line / 2 + line * k as i32;
        let style = e.color.stroke_width(e.width);
        if e.level.is_some() {
            area.draw(&DashedPathElement::new(vec![(10, y), (32, y)], 3u32, 3u32, style)).map_err(err)?;
        } else {
            area.draw(&PathElement::new(vec![(10, y), (32, y)], style)).map_err(err)?;
        }
        area.draw(&Text::new(e.label.clone(), (38, y), font.clone())).map_err(err)?;
    }
    Ok(())
}

/// A number in Unicode subscript digits (V₁, V₂, …): the figures show no raw TeX.
fn subscript(n: usize) -> String {
    n.to_string().chars().map(|c| char::from_u32(0x2080 + c.to_digit(10).unwrap_or(0)).unwrap_or(c)).collect()
}

/// The inter-event panel of Fig. 6: t_{k+1} − t_k at each update, per robot for (27). A
/// periodic run has one constant interval, said in words instead of drawn as a flat line.
fn inter_event_panel(
    area: &DrawingArea<SVGBackend<'_>, plotters::coord::Shift>,
    d: &PlotData,
    t_end: f64,
) -> anyhow::Result<()> {
    let title = format!("Inter-event times — {}", d.strategy);
    if d.strategy == "periodic" {
        let gap = d.events.first().map_or(0.0, |e| e.1);
        let area = area.titled(&title, ("sans-serif", 15)).map_err(err)?;
        let text =
            format!("periodic: tₖ₊₁ − tₖ = Δ = {} ms at each of the {} updates", gap * 1e3, d.events.len());
        let (w, h) = area.dim_in_pixel();
        area.draw(&Text::new(text, (20, h as i32 / 2), ("sans-serif", 15).into_font().color(&BLACK)))
            .map_err(err)?;
        let _ = w;
        return Ok(());
    }
    let gap_max = d.events.iter().map(|e| e.1).filter(|v| sane(*v)).fold(0.01, f64::max);
    let clip = Clip::new(0.0..t_end, 0.0..gap_max * 1.1);
    let mut chart = ChartBuilder::on(area)
        .caption(title, ("sans-serif", 15))
        .margin(8)
        .x_label_area_size(35)
        .y_label_area_size(55)
        .build_cartesian_2d(0.0..t_end, 0.0..gap_max * 1.1)
        .map_err(err)?;
    mesh(&mut chart, "t [s]", "tₖ₊₁ − tₖ [s]")?;
    let groups: Vec<u32> =
        if d.events.iter().any(|e| e.2 != 0) { (1..=d.robots.len() as u32).collect() } else { vec![0] };
    for g in groups {
        let c = RobotId::try_from(g).map_or(REFERENCE, |id| robot_color(id.index()));
        let pts: Vec<(f64, f64)> = d.events.iter().filter(|e| e.2 == g).map(|e| (e.0, e.1)).collect();
        let label = if g == 0 { "formation".to_string() } else { format!("R{g}") };
        chart
            .draw_series(clip.series(&pts).into_iter().map(|p| Circle::new(p, 3, c.filled())))
            .map_err(err)?
            .label(label)
            .legend(move |(x, y)| Circle::new((x + 8, y), 3, c.filled()));
    }
    draw_legend(&mut chart, SeriesLabelPosition::UpperRight)
}

/// Fig. 6: per strategy, V (10) of the formation and V_n (9) of each robot (log scale, from
/// the true pose) with the thresholds, a zoom of the first 2 s, and the inter-event times.
fn lyapunov(svg: &mut String, data: &[PlotData]) -> anyhow::Result<()> {
    let root = SVGBackend::with_string(svg, (1500, 300 * data.len() as u32)).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    for (row, d) in data.iter().enumerate() {
        let row_area = root.split_evenly((data.len(), 1)).swap_remove(row);
        let (left, right) = row_area.split_horizontally(1010);
        let (full, zoom) = left.split_horizontally(640);
        let (full, beside) = full.split_horizontally(640 - SIDE_LEGEND_W);
        let t_end =
            d.robots.first().and_then(|r| r.t.last().copied()).filter(|t| sane(*t)).unwrap_or(1.0).max(1e-3);
        let title = format!("Lyapunov functions of the true pose — {}", d.strategy);
        // One legend, in a column of its own between the whole run and the zoom, for both
        // (the same series and colours): inside either panel it hid curves or thresholds
        // (in the zoom, V falls from the top and the thresholds lie along the bottom).
        lyapunov_panel(&full, d, t_end, &title, None)?;
        side_legend(&beside, d)?;
        let zoom_title = format!("zoom: first {ZOOM_S} s");
        lyapunov_panel(&zoom, d, t_end.min(ZOOM_S), &zoom_title, None)?;
        inter_event_panel(&right, d, t_end)?;
    }
    root.present().map_err(err)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_have_the_decimals_of_their_step_and_no_negative_zero() {
        // Span 1 with at most 6 labels: plotters steps by 0.2, one decimal.
        assert_eq!(tick(0.4, 1.0, 6), "0.4");
        assert_eq!(tick(-1e-12, 1.0, 6), "0.0");
        assert_eq!(tick(-0.6, 1.0, 6), "-0.6");
        // 65 s with at most 8: steps of 10 s.
        assert_eq!(tick(20.0, 65.0, 8), "20");
        // 2 mm with at most 6: steps of 0.5 mm, four decimals.
        assert_eq!(tick(0.6345, 0.002, 6), "0.6345");
        assert_eq!(tick(-1e-9, 0.002, 6), "0.0000");
        assert_eq!(tick(0.0, 0.0, 6), "0");
    }

    #[test]
    fn powers_of_ten_are_written_with_superscripts() {
        assert_eq!(power_of_ten(1e-4, 3), "10⁻⁴");
        assert_eq!(power_of_ten(1e-4 / 3.0, 2), "3.3×10⁻⁵");
        assert_eq!(power_of_ten(2.154_434_690_031_884e-6, 3), "2.15×10⁻⁶");
        assert_eq!(power_of_ten(-2000.0, 1), "−2×10³");
        assert_eq!(power_of_ten(1.0, 2), "10⁰");
        assert_eq!(power_of_ten(1e10, 2), "10¹⁰");
        assert_eq!(power_of_ten(0.0, 2), "0");
    }
}
