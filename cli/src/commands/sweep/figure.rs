//! `pareto.svg`: formation updates (log scale) against d_RMS, per strategy, each point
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

/// Updates below this are drawn at it: the x axis is logarithmic.
const MIN_UPDATES: f64 = 0.5;

/// The axes: x from the error bars' ends (log scale, padded by a factor), y likewise
/// (linear, from 0 when the data come near it).
fn ranges(series: &[Series]) -> ((f64, f64), (f64, f64)) {
    let marks = || series.iter().flat_map(|s| &s.marks).filter(|m| m.x.is_finite() && m.y.is_finite());
    let x_lo = marks().map(|m| (m.x - m.x_std).max(MIN_UPDATES)).fold(f64::INFINITY, f64::min);
    let x_hi = marks().map(|m| (m.x + m.x_std).max(MIN_UPDATES)).fold(f64::NEG_INFINITY, f64::max);
    let y_lo = marks().map(|m| m.y - m.y_std).fold(f64::INFINITY, f64::min);
    let y_hi = marks().map(|m| m.y + m.y_std).fold(f64::NEG_INFINITY, f64::max);
    if !(x_lo.is_finite() && y_lo.is_finite()) {
        return ((1.0, 10.0), (0.0, 1.0));
    }
    let pad = ((y_hi - y_lo) * 0.08).max(1e-3);
    ((x_lo / 1.6, x_hi * 1.6), ((y_lo - pad).max(0.0), y_hi + pad))
}

fn draw(path: &Path, title: &str, series: &[Series]) -> anyhow::Result<()> {
    let root = SVGBackend::new(path, (1000, 680)).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let ((x0, x1), (y0, y1)) = ranges(series);
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 18))
        .margin(16)
        .x_label_area_size(45)
        .y_label_area_size(60)
        .build_cartesian_2d((x0..x1).log_scale(), y0..y1)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("formation updates (avg ± std, log scale)")
        .y_desc("formation d_RMS [m] (avg ± std)")
        .x_label_formatter(&|v| format!("{v:.0}"))
        .y_label_formatter(&|v| format!("{v:.2}"))
        .draw()
        .map_err(err)?;
    let at = |x: f64| x.clamp(x0, x1);
    for s in series {
        let c = color(&s.strategy);
        for m in &s.marks {
            let (x, y) = (at(m.x.max(MIN_UPDATES)), m.y);
            let bar = c.mix(0.45).stroke_width(1);
            chart
                .draw_series([PathElement::new(vec![(x, y - m.y_std), (x, y + m.y_std)], bar)])
                .map_err(err)?;
            let (xl, xr) = (at((m.x - m.x_std).max(MIN_UPDATES)), at(m.x + m.x_std));
            chart.draw_series([PathElement::new(vec![(xl, y), (xr, y)], bar)]).map_err(err)?;
        }
        let mut front: Vec<(f64, f64)> =
            s.marks.iter().filter(|m| m.optimal).map(|m| (at(m.x.max(MIN_UPDATES)), m.y)).collect();
        front.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
        front.dedup();
        chart
            .draw_series(LineSeries::new(front, c.stroke_width(2)))
            .map_err(err)?
            .label(format!("{} (filled: Pareto-optimal)", s.strategy))
            .legend(move |(x, y)| {
                EmptyElement::at((x + 9, y))
                    + Circle::new((0, 0), 4, c.filled())
                    + PathElement::new(vec![(-9, 0), (9, 0)], c.stroke_width(2))
            });
        chart
            .draw_series(
                s.marks
                    .iter()
                    .filter(|m| !m.optimal)
                    .map(|m| Circle::new((at(m.x.max(MIN_UPDATES)), m.y), 3, c.stroke_width(1))),
            )
            .map_err(err)?;
        draw_labels(&mut chart, s, c, &at)?;
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 12))
        .draw()
        .map_err(err)?;
    root.present().map_err(err)?;
    Ok(())
}

/// The Pareto-optimal points, filled, with their labels; copies of one point (the same
/// averages at several grid points, as periodic control at every V0) get one label
/// saying how many there are. Labels alternate above and below the front.
fn draw_labels<DB: DrawingBackend>(
    chart: &mut ChartContext<
        '_,
        DB,
        Cartesian2d<plotters::coord::combinators::LogCoord<f64>, plotters::coord::types::RangedCoordf64>,
    >,
    s: &Series,
    c: RGBColor,
    at: &dyn Fn(f64) -> f64,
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
        chart
            .draw_series([EmptyElement::at((at(x.max(MIN_UPDATES)), y))
                + Circle::new((0, 0), 5, c.filled())
                + Text::new(text, (7, dy), font.clone())])
            .map_err(err)?;
    }
    Ok(())
}
