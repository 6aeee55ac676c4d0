//! `pareto.svg`: one panel per strategy, formation updates against d_RMS at every point
//! with ±1 std error bars on both axes; the Pareto-optimal points filled, joined and
//! labelled with their values.

use crate::files::write_via_partial;
use plotters::prelude::*;
use std::path::Path;

/// One point of a strategy.
pub struct Mark {
    /// Formation updates, average.
    pub x: f64,
    /// Its standard deviation.
    pub x_std: f64,
    /// Formation d_RMS, average, m.
    pub y: f64,
    /// Its standard deviation, m.
    pub y_std: f64,
    /// The point's values, for its label.
    pub label: String,
    /// On the strategy's Pareto front.
    pub optimal: bool,
}

/// A strategy's points.
pub struct Series {
    /// Strategy name.
    pub strategy: String,
    /// Its points, in grid order.
    pub marks: Vec<Mark>,
}

/// The paper's colours (Fig. 5): periodic blue, centralized black, decentralized red.
fn color(strategy: &str) -> RGBColor {
    match strategy {
        "periodic" => BLUE,
        "decentralized" => RED,
        _ => BLACK,
    }
}

fn err<E: std::fmt::Display>(e: E) -> anyhow::Error {
    anyhow::anyhow!("cannot draw figure: {e}")
}

/// Writes the figure to `path` (through a partial file).
pub fn write(path: &Path, title: &str, series: &[Series]) -> anyhow::Result<()> {
    write_via_partial(path, |partial| draw(partial, title, series))
}

/// One axis range from the averages (not the error bars: across random initial poses
/// the spread is often far wider than the differences between points, which the paired
/// seeds still resolve), padded; a single value gets a span of its own.
fn span(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = values
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    let pad = ((hi - lo) * 0.12).max(hi.abs().max(1e-2) * 2e-3);
    (lo - pad, hi + pad)
}

fn draw(path: &Path, title: &str, series: &[Series]) -> anyhow::Result<()> {
    let panel = (560, 600);
    let root = SVGBackend::new(path, (panel.0 * series.len().max(1) as u32, panel.1)).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let root = root.titled(title, ("sans-serif", 18)).map_err(err)?;
    for (area, s) in root.split_evenly((1, series.len().max(1))).iter().zip(series) {
        draw_panel(area, s)?;
    }
    root.present().map_err(err)?;
    Ok(())
}

type Panel<'a, DB> = ChartContext<
    'a,
    DB,
    Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
>;

/// One strategy: its points with error bars (clamped at the panel's edges), the front
/// joined and its points filled and labelled.
fn draw_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    s: &Series,
) -> anyhow::Result<()>
where
    DB::ErrorType: 'static,
{
    let c = color(&s.strategy);
    let (x0, x1) = span(s.marks.iter().map(|m| m.x));
    let (y0, y1) = span(s.marks.iter().map(|m| m.y));
    let mut chart = ChartBuilder::on(area)
        .caption(format!("{} — filled: Pareto-optimal", s.strategy), ("sans-serif", 15))
        .margin(14)
        .x_label_area_size(45)
        .y_label_area_size(62)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("formation updates (avg, bars ±1 std)")
        .y_desc("formation d_RMS [m] (avg, bars ±1 std)")
        .x_label_formatter(&|v| if x1 - x0 >= 10.0 { format!("{v:.0}") } else { format!("{v:.2}") })
        .x_label_formatter(&|v| if x1 - x0 >= 10.0 { format!("{v:.0}") } else { format!("{v:.2}") })
        .y_label_formatter(&|v| if y1 - y0 >= 0.02 { format!("{v:.3}") } else { format!("{v:.4}") })
        .draw()
        .map_err(err)?;
    let cx = |x: f64| x.clamp(x0, x1);
    let cy = |y: f64| y.clamp(y0, y1);
    let bar = c.mix(0.35).stroke_width(1);
    for m in &s.marks {
        let (x, y) = (cx(m.x), cy(m.y));
        let lines = [
            vec![(x, cy(m.y - m.y_std)), (x, cy(m.y + m.y_std))],
            vec![(cx(m.x - m.x_std), y), (cx(m.x + m.x_std), y)],
        ];
        chart.draw_series(lines.into_iter().map(|l| PathElement::new(l, bar))).map_err(err)?;
    }
    let mut front: Vec<(f64, f64)> =
        s.marks.iter().filter(|m| m.optimal).map(|m| (cx(m.x), cy(m.y))).collect();
    front.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
    front.dedup();
    chart.draw_series(LineSeries::new(front, c.stroke_width(2))).map_err(err)?;
    chart
        .draw_series(
            s.marks
                .iter()
                .filter(|m| !m.optimal)
                .map(|m| Circle::new((cx(m.x), cy(m.y)), 4, c.stroke_width(1))),
        )
        .map_err(err)?;
    // A label right of a point in the right quarter would leave the panel: put it left.
    let left = |x: f64| x > x0 + 0.75 * (x1 - x0);
    draw_labels(&mut chart, s, c, &|x, y| (cx(x), cy(y)), &left)
}

/// The Pareto-optimal points, filled, with their labels; copies of one point (the same
/// averages at several grid points, as periodic control at every V0) get one label
/// saying how many there are. Labels alternate above and below the front.
fn draw_labels<DB: DrawingBackend>(
    chart: &mut Panel<'_, DB>,
    s: &Series,
    c: RGBColor,
    at: &dyn Fn(f64, f64) -> (f64, f64),
    left: &dyn Fn(f64) -> bool,
) -> anyhow::Result<()>
where
    DB::ErrorType: 'static,
{
    let mut groups: Vec<(f64, f64, &str, usize)> = Vec::new();
    for m in s.marks.iter().filter(|m| m.optimal) {
        match groups.iter_mut().find(|g| g.0 == m.x && g.1 == m.y) {
            Some(g) => g.3 += 1,
            None => groups.push((m.x, m.y, &m.label, 1)),
        }
    }
    groups.sort_by(|a, b| a.0.total_cmp(&b.0));
    let font = ("sans-serif", 11).into_font().color(&c);
    for (k, (x, y, label, n)) in groups.into_iter().enumerate() {
        let text = if n > 1 { format!("{label} (+{} alike)", n - 1) } else { label.to_string() };
        let dy = if k % 2 == 0 { -16 } else { 6 };
        // About 6 px per character at 11 px.
        let dx = if left(x) { -7 - 6 * text.chars().count() as i32 } else { 7 };
        chart
            .draw_series([EmptyElement::at(at(x, y))
                + Circle::new((0, 0), 5, c.filled())
                + Text::new(text, (dx, dy), font.clone())])
            .map_err(err)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn mark(x: f64, y: f64, label: &str, optimal: bool) -> Mark {
        Mark { x, x_std: 1.0, y, y_std: 0.01, label: label.into(), optimal }
    }

    #[test]
    fn only_pareto_points_are_labelled_and_copies_share_a_label() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("p.svg");
        let series = [Series {
            strategy: "centralized".into(),
            marks: vec![
                mark(10.0, 0.9, "v0=1e-3", true),
                mark(15.0, 0.95, "v0=5e-3", false),
                mark(20.0, 0.5, "v0=1e-4", true),
                mark(20.0, 0.5, "v0=1e-5", true),
            ],
        }];
        write(&path, "test", &series).unwrap();
        let svg = std::fs::read_to_string(&path).unwrap();
        // plotters writes each text on a line of its own.
        assert!(svg.contains("\nv0=1e-3\n"), "{svg}");
        assert!(svg.contains("\nv0=1e-4 (+1 alike)\n"));
        assert!(!svg.contains("v0=5e-3") && !svg.contains("v0=1e-5"));
        assert!(!dir.path().join("p.svg.partial").exists());
    }
}
