//! SVG figures like the paper's: trajectories against references with markers every 13 s
//! (Fig. 4), velocity commands against references (Fig. 5), Lyapunov functions and
//! inter-event times (Fig. 6). One run, or several strategies overlaid.

use formlog_core::analysis::plotdata::{PlotData, RobotSeries};
use plotters::coord::CoordTranslate;
use plotters::prelude::*;
use std::path::{Path, PathBuf};

const ROBOT_COLORS: [RGBColor; 3] = [BLUE, RED, BLACK];
const REFERENCE: RGBColor = RGBColor(0, 150, 0);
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
    let figures = [
        ("trajectories.svg", trajectories as fn(&Path, &[PlotData]) -> anyhow::Result<()>),
        ("velocities.svg", velocities),
        ("lyapunov.svg", lyapunov),
    ];
    let mut out = Vec::new();
    for (name, draw) in figures {
        let path = dir.join(name);
        crate::files::write_via_partial(&path, |partial| draw(partial, data))?;
        out.push(path);
    }
    Ok(out)
}

/// Fig. 4: per strategy, every robot's path (solid) and reference (dashed), with a circle
/// (robot) and a cross (reference) every 13 s.
fn trajectories(path: &Path, data: &[PlotData]) -> anyhow::Result<()> {
    let panel = 520;
    let root = SVGBackend::new(path, (panel * data.len() as u32, panel)).into_drawing_area();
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
        chart.configure_mesh().x_desc("x [m]").y_desc("y [m]").draw().map_err(err)?;
        for (i, r) in d.robots.iter().enumerate() {
            let c = robot_color(i);
            chart
                .draw_series(LineSeries::new(clip.series(&r.xy), c.stroke_width(2)))
                .map_err(err)?
                .label(format!("R{} (robot)", i + 1))
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], c.stroke_width(2)));
            chart
                .draw_series(DashedLineSeries::new(clip.series(&r.ref_xy), 6, 4, c.stroke_width(1)))
                .map_err(err)?
                .label(format!("R{} reference", i + 1))
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 6, y), (x + 10, y), (x + 18, y)], c)
                });
            let marks = marks(r);
            chart
                .draw_series(marks.iter().map(|&k| Circle::new(clip.point(r.xy[k]), 5, c.stroke_width(2))))
                .map_err(err)?;
            chart
                .draw_series(marks.iter().map(|&k| Cross::new(clip.point(r.ref_xy[k]), 5, c.stroke_width(2))))
                .map_err(err)?;
        }
        draw_legend(&mut chart, SeriesLabelPosition::UpperLeft)?;
    }
    root.present().map_err(err)?;
    Ok(())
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

/// Fig. 5: per robot, v and ω commands of every strategy against the reference.
fn velocities(path: &Path, data: &[PlotData]) -> anyhow::Result<()> {
    let robots = data.first().map_or(0, |d| d.robots.len());
    let root = SVGBackend::new(path, (1200, 280 * robots as u32)).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let t_end = data
        .iter()
        .flat_map(|d| d.robots.iter().filter_map(|r| r.t.last().copied()))
        .filter(|t| sane(*t))
        .fold(0.0, f64::max);
    let areas = root.split_evenly((robots, 2));
    for i in 0..robots {
        for (col, (name, unit)) in [("v", "m/s"), ("ω", "rad/s")].into_iter().enumerate() {
            let pick = |r: &RobotSeries| {
                if col == 0 {
                    (r.cmd_v.clone(), r.ref_v.clone())
                } else {
                    (r.cmd_omega.clone(), r.ref_omega.clone())
                }
            };
            let mut lo: f64 = 0.0;
            let mut hi: f64 = 0.0;
            for d in data {
                let (c, rf) = pick(&d.robots[i]);
                for v in c.iter().chain(&rf).filter(|v| sane(**v)) {
                    lo = lo.min(*v);
                    hi = hi.max(*v);
                }
            }
            let pad = ((hi - lo) * 0.05).max(1e-3);
            let (xs, ys) = (0.0..t_end.max(1e-3), lo - pad..hi + pad);
            let clip = Clip::new(xs.clone(), ys.clone());
            let mut chart = ChartBuilder::on(&areas[i * 2 + col])
                .caption(format!("R{} — {name}", i + 1), ("sans-serif", 16))
                .margin(8)
                .x_label_area_size(35)
                .y_label_area_size(55)
                .build_cartesian_2d(xs, ys)
                .map_err(err)?;
            chart.configure_mesh().x_desc("t [s]").y_desc(format!("{name} [{unit}]")).draw().map_err(err)?;
            for d in data {
                let r = &d.robots[i];
                let (c, _) = pick(r);
                let color = if data.len() == 1 { robot_color(i) } else { strategy_color(&d.strategy) };
                chart
                    .draw_series(LineSeries::new(
                        clip.series(&steps(&r.cmd_t, &c, t_end)),
                        color.stroke_width(1),
                    ))
                    .map_err(err)?
                    .label(format!("{} command", d.strategy))
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], color));
            }
            let r = &data[0].robots[i];
            let (_, rf) = pick(r);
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

/// Fig. 6: per strategy, V (10) of the formation and V_n (9) of each robot (log scale),
/// and the inter-event times t_{k+1} − t_k.
fn lyapunov(path: &Path, data: &[PlotData]) -> anyhow::Result<()> {
    let root = SVGBackend::new(path, (1200, 300 * data.len() as u32)).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let floor = 1e-8;
    let areas = root.split_evenly((data.len(), 2));
    for (row, d) in data.iter().enumerate() {
        let t = d.robots.first().map(|r| r.t.clone()).unwrap_or_default();
        let t_end = t.last().copied().unwrap_or(1.0).max(1e-3);
        let formation = d.formation_lyapunov();
        let v_max = formation.iter().copied().filter(|v| sane(*v)).fold(floor * 10.0, f64::max);
        // Log scale: clamped from the floor up, never below it.
        let clip = Clip { x: (0.0, 2.0 * t_end), y: (floor, v_max * 4.0) };
        let mut chart = ChartBuilder::on(&areas[row * 2])
            .caption(format!("Lyapunov functions — {}", d.strategy), ("sans-serif", 16))
            .margin(8)
            .x_label_area_size(35)
            .y_label_area_size(60)
            .build_cartesian_2d(0.0..t_end, (floor..v_max * 2.0).log_scale())
            .map_err(err)?;
        chart
            .configure_mesh()
            .x_desc("t [s]")
            .y_desc("V (dimensionless)")
            .y_label_formatter(&|v| format!("{v:.0e}"))
            .draw()
            .map_err(err)?;
        for (i, r) in d.robots.iter().enumerate() {
            let c = robot_color(i);
            let pts: Vec<(f64, f64)> = r.t.iter().zip(&r.lyapunov).map(|(t, v)| (*t, v.max(floor))).collect();
            chart
                .draw_series(LineSeries::new(clip.series(&pts), c.stroke_width(1)))
                .map_err(err)?
                .label(format!("V_{} (9)", i + 1))
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], c));
        }
        let pts: Vec<(f64, f64)> = t.iter().zip(&formation).map(|(t, v)| (*t, v.max(floor))).collect();
        chart
            .draw_series(LineSeries::new(clip.series(&pts), REFERENCE.stroke_width(2)))
            .map_err(err)?
            .label("V formation (10)")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], REFERENCE.stroke_width(2)));
        draw_legend(&mut chart, SeriesLabelPosition::UpperRight)?;

        let gap_max = d.events.iter().map(|e| e.1).filter(|v| sane(*v)).fold(0.01, f64::max);
        let clip = Clip::new(0.0..t_end, 0.0..gap_max * 1.1);
        let mut chart = ChartBuilder::on(&areas[row * 2 + 1])
            .caption(format!("Inter-event times — {}", d.strategy), ("sans-serif", 16))
            .margin(8)
            .x_label_area_size(35)
            .y_label_area_size(55)
            .build_cartesian_2d(0.0..t_end, 0.0..gap_max * 1.1)
            .map_err(err)?;
        chart.configure_mesh().x_desc("t [s]").y_desc("t_{k+1} − t_k [s]").draw().map_err(err)?;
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
        draw_legend(&mut chart, SeriesLabelPosition::UpperRight)?;
    }
    root.present().map_err(err)?;
    Ok(())
}
