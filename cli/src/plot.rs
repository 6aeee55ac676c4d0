//! SVG figures like the paper's: trajectories against references with markers every 13 s
//! (Fig. 4), velocity commands against references (Fig. 5), Lyapunov functions with their
//! thresholds and a zoom of the first 2 s, and inter-event times (Fig. 6). One run, or
//! several strategies side by side. As in the paper, colour means robot in Fig. 4 and 6
//! (R1 blue, R2 red, R3 black, formation green) and strategy in Fig. 5 (periodic blue,
//! decentralized red, centralized black, reference green), in `plot` and `compare --plot`.

use formlog_core::analysis::{PlotData, RobotSeries};
use plotters::coord::types::RangedCoordf64;
use plotters::coord::CoordTranslate;
use plotters::element::DashedPathElement;
use plotters::prelude::*;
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

/// The figures of one or several runs as (file name, SVG text).
pub fn render(data: &[PlotData]) -> anyhow::Result<Vec<(&'static str, String)>> {
    let figures = [
        ("trajectories.svg", trajectories as fn(&mut String, &[PlotData]) -> anyhow::Result<()>),
        ("velocities.svg", velocities),
        ("lyapunov.svg", lyapunov),
    ];
    let mut out = Vec::new();
    for (name, draw) in figures {
        let mut svg = String::new();
        draw(&mut svg, data)?;
        out.push((name, svg));
    }
    Ok(out)
}

/// Writes the three figures of one run into `dir`; returns their paths.
pub fn write_run(dir: &Path, data: &PlotData) -> anyhow::Result<Vec<PathBuf>> {
    write_all(dir, std::slice::from_ref(data))
}

/// Writes the figures of several strategies (one panel or overlay each) into `dir`.
pub fn write_comparison(dir: &Path, data: &[PlotData]) -> anyhow::Result<Vec<PathBuf>> {
    write_all(dir, data)
}

fn write_all(dir: &Path, data: &[PlotData]) -> anyhow::Result<Vec<PathBuf>> {
    if dir.exists() && !dir.is_dir() {
        let msg = format!(
            "{}: exists and is not a directory; --out takes a directory for the figures",
            dir.display()
        );
        return Err(crate::exit::InputError(msg).into());
    }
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

/// The mesh every chart uses: axis labels, a light major grid and no minor grid.
fn mesh<'a, DB: DrawingBackend + 'a>(
    chart: &mut ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>,
    x: &str,
    y: &str,
) -> anyhow::Result<()>
where
    DB::ErrorType: 'static,
{
    chart
        .configure_mesh()
        .x_desc(x)
        .y_desc(y)
        .bold_line_style(GRID)
        .light_line_style(TRANSPARENT)
        .x_labels(8)
        .y_labels(6)
        .draw()
        .map_err(err)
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
        draw_legend(&mut chart, SeriesLabelPosition::UpperLeft)?;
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
        .label_font(("sans-serif", 11))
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
/// reference (green).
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
            draw_legend(&mut chart, SeriesLabelPosition::UpperRight)?;
        }
    }
    root.present().map_err(err)?;
    Ok(())
}

/// Smallest V drawn on the log scale.
const FLOOR: f64 = 1e-8;

/// One Lyapunov panel of Fig. 6 over [0, t_end]: every V_n, the formation's V and the
/// thresholds V0 (26) and V0/N (27), with or without the legend.
fn lyapunov_panel(
    area: &DrawingArea<SVGBackend<'_>, plotters::coord::Shift>,
    d: &PlotData,
    t_end: f64,
    title: &str,
    legend: bool,
) -> anyhow::Result<()> {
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
        .y_label_formatter(&|v| format!("{v:.0e}"))
        .bold_line_style(GRID)
        .light_line_style(TRANSPARENT)
        .x_labels(8)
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
            .label(format!("V{} (9)", subscript(i + 1)))
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], c));
    }
    let pts = until(t.iter().zip(&formation).map(|(t, v)| (*t, v.max(floor))).collect());
    chart
        .draw_series(LineSeries::new(clip.series(&pts), REFERENCE.stroke_width(2)))
        .map_err(err)?
        .label("V formation (10)")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], REFERENCE.stroke_width(2)));
    if let Some(v0) = d.v0() {
        let n = d.robots.len().max(1) as f64;
        for (level, label, color) in [
            (v0, format!("V₀ = {v0:.0e} (26)"), REFERENCE),
            (v0 / n, format!("V₀/N = {:.1e} (27)", v0 / n), RGBColor(120, 120, 120)),
        ] {
            let style = color.stroke_width(1);
            chart
                .draw_series(DashedLineSeries::new(vec![(0.0, level), (t_end, level)], 3, 3, style))
                .map_err(err)?
                .label(label)
                .legend(move |(x, y)| DashedPathElement::new(vec![(x, y), (x + 20, y)], 3u32, 3u32, style));
        }
    }
    if !legend {
        return Ok(());
    }
    // Lower left: in the first seconds V is still far above the thresholds.
    draw_legend(&mut chart, SeriesLabelPosition::LowerLeft)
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
        let c = if g == 0 { REFERENCE } else { robot_color(g as usize - 1) };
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
        let (left, right) = row_area.split_horizontally(1000);
        let (full, zoom) = left.split_horizontally(600);
        let t_end =
            d.robots.first().and_then(|r| r.t.last().copied()).filter(|t| sane(*t)).unwrap_or(1.0).max(1e-3);
        let title = format!("Lyapunov functions of the true pose — {}", d.strategy);
        lyapunov_panel(&full, d, t_end, &title, false)?;
        // The legend goes in the zoom, where it hides nothing; the colours are the same.
        lyapunov_panel(&zoom, d, t_end.min(ZOOM_S), &format!("zoom: first {ZOOM_S} s"), true)?;
        inter_event_panel(&right, d, t_end)?;
    }
    root.present().map_err(err)?;
    Ok(())
}
