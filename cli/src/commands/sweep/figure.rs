//! `pareto.svg`: one panel per strategy, formation updates against d_RMS (the means over
//! each point's runs). The Pareto-optimal points are filled and joined; every point carries
//! its grid number, placed where it overlaps no other number, marker, bar or the front, and
//! a key beside the panels gives each number's values. The bars are 95 % intervals of each
//! point's difference from a reference point, paired over the shared seeds: they show which
//! differences the runs resolve, where ±1 std of the runs would cover the whole panel. A
//! strategy whose points all coincide (periodic control does not use V0) gets a note instead
//! of a panel.

use crate::files::write_via_partial;
use crate::plot::{mesh, LABEL};
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::path::Path;

/// One point of a strategy.
pub(crate) struct Mark {
    /// Formation updates, mean over the point's runs.
    pub(crate) x: f64,
    /// Formation d_RMS, mean over the point's runs, m.
    pub(crate) y: f64,
    /// Half-width of the 95 % paired interval of the updates' difference from the
    /// reference point; `None` for the reference itself or with a single run.
    pub(crate) x_half: Option<f64>,
    /// The same for d_RMS, m.
    pub(crate) y_half: Option<f64>,
    /// On the strategy's Pareto front.
    pub(crate) optimal: bool,
}

/// A strategy's points, in grid order (mark k is grid point k + 1 of the key).
pub(crate) struct Series {
    /// Strategy name.
    pub(crate) strategy: String,
    /// Its points.
    pub(crate) marks: Vec<Mark>,
    /// Index of the point the intervals are taken against.
    pub(crate) reference: usize,
}

/// What the figure shows besides the series.
pub(crate) struct Figure<'a> {
    /// Title line.
    pub(crate) title: &'a str,
    /// The key's text of each grid point (`v0=10⁻⁴`), in grid order.
    pub(crate) keys: Vec<String>,
    /// Runs per point (the seeds the intervals pair over).
    pub(crate) runs: u64,
    /// The largest standard deviation of d_RMS over any point's runs, m: said in the caption,
    /// to show how much pairing narrows the intervals.
    pub(crate) max_std_m: f64,
    /// The strategies.
    pub(crate) series: &'a [Series],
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

/// Panel size, px.
const PANEL: (u32, u32) = (560, 560);
/// Width of the note that stands for a degenerate panel, px.
const NOTE_W: u32 = 280;
/// The narrowest column of the key, px.
const KEY_COLUMN_W: u32 = 190;

/// Width of a key column: its number, then the longest key (0.62 em a character, the widest
/// regular digits of common sans-serif fonts being 0.64 em), never below [`KEY_COLUMN_W`].
fn key_column_w(keys: &[String]) -> u32 {
    let chars = keys.iter().map(|k| k.chars().count()).max().unwrap_or(0);
    KEY_COLUMN_W.max(44 + (chars as f64 * 0.62 * label_px()).ceil() as u32)
}
/// Height of a key or caption line, px.
const LINE_H: i32 = 19;
/// Title and caption heights, px.
const TITLE_H: u32 = 34;
const CAPTION_H: u32 = 2 * LINE_H as u32 + 16;
/// Grids of more points than this get no numbers (they would fill the panel): the key
/// says so and results.csv has the values.
pub(crate) const MAX_NUMBERED: usize = 40;
/// Marker radius, px.
const MARKER: i32 = 5;

/// Writes the figure to `path` (through a partial file).
pub(crate) fn write(path: &Path, fig: &Figure<'_>) -> anyhow::Result<()> {
    write_via_partial(path, |partial| draw(partial, fig))
}

/// True when a strategy's points are fewer than two distinct ones: nothing to trade off.
pub(crate) fn degenerate(s: &Series) -> bool {
    s.marks.iter().all(|m| m.x == s.marks[0].x && m.y == s.marks[0].y)
}

/// Lines of the key per column.
fn key_rows() -> usize {
    ((PANEL.1 as i32 - 2 * LINE_H) / LINE_H) as usize
}

fn draw(path: &Path, fig: &Figure<'_>) -> anyhow::Result<()> {
    let widths: Vec<u32> = fig.series.iter().map(|s| if degenerate(s) { NOTE_W } else { PANEL.0 }).collect();
    let numbered = fig.keys.len() <= MAX_NUMBERED;
    let key_columns = if numbered { fig.keys.len().div_ceil(key_rows()).max(1) } else { 1 } as u32;
    let key_w = key_columns * key_column_w(&fig.keys);
    let width = widths.iter().sum::<u32>().max(PANEL.0) + key_w;
    let root = SVGBackend::new(path, (width, TITLE_H + PANEL.1 + CAPTION_H)).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let (top, caption) = root.split_vertically(TITLE_H + PANEL.1);
    let top = top.titled(fig.title, ("sans-serif", 18)).map_err(err)?;
    let (mut rest, key) = top.split_horizontally(width - key_w);
    for (s, w) in fig.series.iter().zip(&widths) {
        let (area, right) = rest.split_horizontally(*w);
        if degenerate(s) {
            note(&area, s, fig.keys.len())?;
        } else {
            panel(&area, s, numbered)?;
        }
        rest = right;
    }
    draw_key(&key, fig, numbered)?;
    draw_caption(&caption, fig)?;
    root.present().map_err(err)?;
    Ok(())
}

/// Text in plotters' units at `size`, top-left anchored.
fn text_style(size: u32, c: RGBColor) -> TextStyle<'static> {
    ("sans-serif", size).into_font().color(&c).pos(Pos::new(HPos::Left, VPos::Top))
}

/// The same in bold: the grid numbers, on the panels and in the key.
fn bold(size: u32, c: RGBColor) -> TextStyle<'static> {
    ("sans-serif", size).into_font().style(FontStyle::Bold).color(&c).pos(Pos::new(HPos::Left, VPos::Top))
}

/// A degenerate strategy: what its one point is, in words.
fn note(
    area: &DrawingArea<SVGBackend<'_>, plotters::coord::Shift>,
    s: &Series,
    points: usize,
) -> anyhow::Result<()> {
    let m = &s.marks[0];
    let c = color(&s.strategy);
    let lines = [
        s.strategy.clone(),
        if points == 1 { "one point:".to_string() } else { format!("the same at all {points} points:") },
        format!("{} updates,", super::results::short_number(m.x)),
        format!("d_RMS {:.4} m", m.y),
        "(no trade-off to draw)".to_string(),
    ];
    for (k, line) in lines.iter().enumerate() {
        let size = if k == 0 { 16 } else { LABEL };
        area.draw(&Text::new(line.clone(), (16, 40 + k as i32 * LINE_H), text_style(size, c)))
            .map_err(err)?;
    }
    Ok(())
}

/// The least span of an axis, as a fraction of its largest mean's magnitude: differences
/// smaller than that look as small as they are (a sweep whose d_RMS moved by 2 mm of 0.62 m
/// spanned its whole panel with them).
pub(crate) const MIN_SPAN: f64 = 0.05;

/// An axis range over the means, widened to [`MIN_SPAN`] around their middle, padded; the
/// bars join it unless they would make it more than three times as wide (they are then cut
/// at the edge).
fn span(means: &[f64], bars: &[(f64, f64)]) -> (f64, f64) {
    let fold = |v: &mut dyn Iterator<Item = f64>| {
        v.filter(|v| v.is_finite()).fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)))
    };
    let (lo, hi) = fold(&mut means.iter().copied());
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    let least = MIN_SPAN * lo.abs().max(hi.abs());
    let (lo, hi) = if hi - lo < least {
        let mid = (lo + hi) / 2.0;
        (mid - least / 2.0, mid + least / 2.0)
    } else {
        (lo, hi)
    };
    let (blo, bhi) = fold(&mut bars.iter().flat_map(|b| [b.0, b.1]));
    let (lo, hi) = if blo.is_finite() && (bhi.max(hi) - blo.min(lo)) <= 3.0 * (hi - lo) {
        (blo.min(lo), bhi.max(hi))
    } else {
        (lo, hi)
    };
    let pad = ((hi - lo) * 0.08).max(hi.abs().max(1e-2) * 2e-3);
    (lo - pad, hi + pad)
}

type Chart<'a, 'b> = ChartContext<'a, SVGBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// A box in backend pixels: left, top, right, bottom.
type Rect = (i32, i32, i32, i32);

/// A line from one backend pixel to another.
type Segment = ((i32, i32), (i32, i32));

fn overlaps(a: Rect, b: Rect) -> bool {
    a.0 < b.2 && b.0 < a.2 && a.1 < b.3 && b.1 < a.3
}

/// True if the segment from `p` to `q` crosses `r` (sampled every pixel).
fn crosses(p: (i32, i32), q: (i32, i32), r: Rect) -> bool {
    let n = (p.0 - q.0).abs().max((p.1 - q.1).abs()).max(1);
    (0..=n).any(|k| {
        let x = p.0 + (q.0 - p.0) * k / n;
        let y = p.1 + (q.1 - p.1) * k / n;
        x >= r.0 && x <= r.2 && y >= r.1 && y <= r.3
    })
}

/// Width of a number label at [`LABEL`] size: 0.7 em a character (a bold digit of DejaVu
/// Sans, the widest common sans-serif, is 0.696 em) and a pixel each side.
fn label_width(text: &str) -> i32 {
    (text.chars().count() as f64 * 0.7 * label_px()).ceil() as i32 + 2
}

/// [`LABEL`] in SVG pixels.
fn label_px() -> f64 {
    f64::from(LABEL) / 1.24
}

/// Grid numbers of coinciding markers as one label: `3`, `1–4` for a run, `2,5` otherwise.
fn numbers(ks: &[usize]) -> String {
    let consecutive = ks.windows(2).all(|w| w[1] == w[0] + 1);
    match ks {
        [k] => (k + 1).to_string(),
        [a, .., b] if consecutive => format!("{}–{}", a + 1, b + 1),
        _ => ks.iter().map(|k| (k + 1).to_string()).collect::<Vec<_>>().join(","),
    }
}

/// One strategy: bars, the front, the markers, the reference's square, and the numbers.
fn panel(
    area: &DrawingArea<SVGBackend<'_>, plotters::coord::Shift>,
    s: &Series,
    numbered: bool,
) -> anyhow::Result<()> {
    let c = color(&s.strategy);
    let xs: Vec<f64> = s.marks.iter().map(|m| m.x).collect();
    let ys: Vec<f64> = s.marks.iter().map(|m| m.y).collect();
    let xb: Vec<(f64, f64)> = s.marks.iter().filter_map(|m| m.x_half.map(|h| (m.x - h, m.x + h))).collect();
    let yb: Vec<(f64, f64)> = s.marks.iter().filter_map(|m| m.y_half.map(|h| (m.y - h, m.y + h))).collect();
    let (x0, x1) = span(&xs, &xb);
    let (y0, y1) = span(&ys, &yb);
    let mut chart = ChartBuilder::on(area)
        .caption(format!("{} — reference □: point {}", s.strategy, s.reference + 1), ("sans-serif", 16))
        .margin(14)
        .x_label_area_size(48)
        .y_label_area_size(74)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(err)?;
    mesh(&mut chart, "formation updates (mean)", "formation d_RMS [m] (mean)")?;
    let cx = |x: f64| x.clamp(x0, x1);
    let cy = |y: f64| y.clamp(y0, y1);
    let px = |chart: &Chart<'_, '_>, x: f64, y: f64| chart.backend_coord(&(cx(x), cy(y)));
    // Everything a number must not cover, in backend pixels: bars, the front, markers.
    let mut segments: Vec<Segment> = Vec::new();
    let bar = c.mix(0.55).stroke_width(1);
    for (k, m) in s.marks.iter().enumerate() {
        // Copies of one point (the same means and intervals) draw their bars once.
        let same = |o: &Mark| (o.x, o.y, o.x_half, o.y_half) == (m.x, m.y, m.x_half, m.y_half);
        if s.marks[..k].iter().any(same) {
            continue;
        }
        let mut lines = Vec::new();
        if let Some(h) = m.y_half {
            lines.push([(m.x, m.y - h), (m.x, m.y + h)]);
        }
        if let Some(h) = m.x_half {
            lines.push([(m.x - h, m.y), (m.x + h, m.y)]);
        }
        for [a, b] in lines {
            let (pa, pb) = (px(&chart, a.0, a.1), px(&chart, b.0, b.1));
            segments.push((pa, pb));
            let cap = |p: (f64, f64), vertical: bool| {
                let d = if vertical { [(-4, 0), (4, 0)] } else { [(0, -4), (0, 4)] };
                EmptyElement::at((cx(p.0), cy(p.1))) + PathElement::new(d.to_vec(), bar)
            };
            let vertical = a.0 == b.0;
            chart
                .draw_series([PathElement::new(vec![(cx(a.0), cy(a.1)), (cx(b.0), cy(b.1))], bar)])
                .map_err(err)?;
            chart.draw_series([cap(a, vertical), cap(b, vertical)]).map_err(err)?;
        }
    }
    let mut front: Vec<(f64, f64)> =
        s.marks.iter().filter(|m| m.optimal).map(|m| (cx(m.x), cy(m.y))).collect();
    front.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
    front.dedup();
    for w in front.windows(2) {
        segments.push((chart.backend_coord(&w[0]), chart.backend_coord(&w[1])));
    }
    chart.draw_series(LineSeries::new(front, c.mix(0.6).stroke_width(2))).map_err(err)?;
    let r = s.marks.get(s.reference).map(|m| (cx(m.x), cy(m.y)));
    chart
        .draw_series(r.map(|p| EmptyElement::at(p) + Rectangle::new([(-9, -9), (9, 9)], c.stroke_width(1))))
        .map_err(err)?;
    // Dominated markers first: a front point that coincides with one stays filled on top.
    let mut order: Vec<&Mark> = s.marks.iter().collect();
    order.sort_by_key(|m| m.optimal);
    chart
        .draw_series(order.into_iter().map(|m| {
            let style = if m.optimal { c.filled() } else { WHITE.filled() };
            EmptyElement::at((cx(m.x), cy(m.y)))
                + Circle::new((0, 0), MARKER, style)
                + Circle::new((0, 0), MARKER, c.stroke_width(1))
        }))
        .map_err(err)?;
    if numbered {
        place_numbers(&mut chart, s, &segments, &cx, &cy, c)?;
    }
    Ok(())
}

/// Candidate offsets of a label's nearest point from its marker: eight directions (right
/// first, then the diagonals and left, then above and below), ever farther out.
fn candidates() -> Vec<(i32, i32)> {
    let dirs = [(1, 0), (1, -1), (1, 1), (-1, 0), (-1, -1), (-1, 1), (0, -1), (0, 1)];
    let mut out = Vec::new();
    for r in [9, 15, 24, 36, 52, 72, 96] {
        for (dx, dy) in dirs {
            // Diagonals at the same distance as the axes.
            let k = if dx != 0 && dy != 0 { r * 7 / 10 } else { r };
            out.push((dx * k, dy * k));
        }
    }
    out
}

/// Places each group of coinciding markers' number at the first candidate whose box
/// stays in the plotting area and meets no marker, bar, front segment or placed number;
/// a number set off by more than 15 px gets a leader line. A number with no free place
/// anywhere is listed under the panel's caption instead.
fn place_numbers(
    chart: &mut Chart<'_, '_>,
    s: &Series,
    segments: &[Segment],
    cx: &dyn Fn(f64) -> f64,
    cy: &dyn Fn(f64) -> f64,
    c: RGBColor,
) -> anyhow::Result<()> {
    let at: Vec<(i32, i32)> = s.marks.iter().map(|m| chart.backend_coord(&(cx(m.x), cy(m.y)))).collect();
    // Markers closer than 4 px share a number.
    let mut groups: Vec<Vec<usize>> = Vec::new();
    for k in 0..at.len() {
        let near = |g: &Vec<usize>| (at[g[0]].0 - at[k].0).abs() < 4 && (at[g[0]].1 - at[k].1).abs() < 4;
        match groups.iter_mut().find(|g| near(g)) {
            Some(g) => g.push(k),
            None => groups.push(vec![k]),
        }
    }
    let (xr, yr) = chart.plotting_area().get_pixel_range();
    let inside = |r: Rect| r.0 >= xr.start && r.2 < xr.end && r.1 >= yr.start && r.3 < yr.end;
    let mut taken: Vec<Rect> =
        at.iter().map(|p| (p.0 - MARKER - 1, p.1 - MARKER - 1, p.0 + MARKER + 1, p.1 + MARKER + 1)).collect();
    if let Some(p) = at.get(s.reference) {
        taken.push((p.0 - 10, p.1 - 10, p.0 + 10, p.1 + 10));
    }
    let h = label_px().ceil() as i32 + 2;
    let font = bold(LABEL, c);
    let mut unplaced = Vec::new();
    for g in &groups {
        let text = numbers(g);
        let w = label_width(&text);
        let p = at[g[0]];
        // The box for an offset: beside the marker on the offset's side, centred otherwise.
        let boxed = |(dx, dy): (i32, i32)| {
            let left = match dx.signum() {
                1 => p.0 + dx,
                -1 => p.0 + dx - w,
                _ => p.0 - w / 2,
            };
            let top = match dy.signum() {
                1 => p.1 + dy,
                -1 => p.1 + dy - h,
                _ => p.1 - h / 2,
            };
            (left, top, left + w, top + h)
        };
        let free = |r: Rect| {
            inside(r)
                && !taken.iter().any(|t| overlaps(*t, r))
                && !segments.iter().any(|(a, b)| crosses(*a, *b, r))
        };
        match candidates().into_iter().map(boxed).find(|r| free(*r)) {
            Some(r) => {
                let offset = (r.0 - p.0, r.1 - p.1);
                let at = (cx(s.marks[g[0]].x), cy(s.marks[g[0]].y));
                let label =
                    EmptyElement::at(at) + Text::new(text, (offset.0 + 1, offset.1 + 1), font.clone());
                chart.draw_series([label]).map_err(err)?;
                // The box's point nearest the marker, relative to it.
                let near = (0.clamp(r.0 - p.0, r.2 - p.0), 0.clamp(r.1 - p.1, r.3 - p.1));
                let d = libm::hypot(f64::from(near.0), f64::from(near.1));
                if d > 15.0 {
                    // A leader line from the marker's edge to the box.
                    let f = |v: i32| (f64::from(v) * f64::from(MARKER + 1) / d).round() as i32;
                    let line =
                        PathElement::new(vec![(f(near.0), f(near.1)), near], c.mix(0.5).stroke_width(1));
                    chart.draw_series([EmptyElement::at(at) + line]).map_err(err)?;
                }
                taken.push(r);
            }
            None => unplaced.push(text),
        }
    }
    if !unplaced.is_empty() {
        let (x, y) = (xr.start, yr.start);
        let area = chart.plotting_area().strip_coord_spec();
        let (bx, by) = area.get_base_pixel();
        let line = format!("crowded, not drawn beside their points: {}", unplaced.join(", "));
        area.draw(&Text::new(line, (x - bx + 4, y - by + 4), text_style(LABEL, c))).map_err(err)?;
    }
    Ok(())
}

/// The key: each grid number and its values, in columns.
fn draw_key(
    area: &DrawingArea<SVGBackend<'_>, plotters::coord::Shift>,
    fig: &Figure<'_>,
    numbered: bool,
) -> anyhow::Result<()> {
    let grey = RGBColor(60, 60, 60);
    area.draw(&Text::new("points", (8, 40), text_style(16, grey))).map_err(err)?;
    if !numbered {
        let lines =
            [format!("{} points: not numbered", fig.keys.len()), "(values in results.csv)".to_string()];
        for (k, l) in lines.into_iter().enumerate() {
            area.draw(&Text::new(l, (8, 40 + (k as i32 + 1) * LINE_H), text_style(LABEL, grey)))
                .map_err(err)?;
        }
        return Ok(());
    }
    let rows = key_rows();
    for (k, key) in fig.keys.iter().enumerate() {
        let (col, row) = ((k / rows) as i32, (k % rows) as i32);
        let (x, y) = (8 + col * key_column_w(&fig.keys) as i32, 40 + (row + 1) * LINE_H);
        area.draw(&Text::new(format!("{}", k + 1), (x, y), bold(LABEL, grey))).map_err(err)?;
        area.draw(&Text::new(key.clone(), (x + 28, y), text_style(LABEL, grey))).map_err(err)?;
    }
    Ok(())
}

/// Two lines under the panels: what a marker and a bar are.
fn draw_caption(
    area: &DrawingArea<SVGBackend<'_>, plotters::coord::Shift>,
    fig: &Figure<'_>,
) -> anyhow::Result<()> {
    let grey = RGBColor(60, 60, 60);
    let marks = format!(
        "Markers: mean over the {} run{} of each point (the same seeds at every point); ● Pareto-optimal, \
            joined; ○ dominated; □ the reference point. \
         Each axis spans at least {} % of its largest value.",
        fig.runs,
        if fig.runs == 1 { "" } else { "s" },
        MIN_SPAN * 100.0
    );
    let bars = if fig.runs >= 2 {
        format!(
            "Bars: 95 % interval (Student t) of the mean difference from the reference, run \
                paired with run; the runs' own spread is far wider (d_RMS std up to {:.3} m).",
            fig.max_std_m
        )
    } else {
        "One run per point: no intervals (give --runs N for paired intervals).".to_string()
    };
    for (k, line) in [marks, bars].into_iter().enumerate() {
        area.draw(&Text::new(line, (12, 6 + k as i32 * LINE_H), text_style(LABEL, grey))).map_err(err)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_axis_spans_at_least_its_least_span_around_close_means() {
        // Means 2 mm apart at 0.62 m: widened to 5 % of 0.619 = 0.03095 m around 0.618,
        // then padded by 8 % of that on each side.
        let (lo, hi) = span(&[0.617, 0.619], &[]);
        let want = 0.05 * 0.619 * 1.16;
        assert!(((hi - lo) - want).abs() < 1e-12, "{lo}..{hi}");
        assert!(((lo + hi) / 2.0 - 0.618).abs() < 1e-12, "{lo}..{hi}");
        // Means far apart keep their own span (padded by 8 %).
        let (lo, hi) = span(&[40.0, 60.0], &[]);
        assert!((lo - 38.4).abs() < 1e-9 && (hi - 61.6).abs() < 1e-9, "{lo}..{hi}");
    }

    fn mark(x: f64, y: f64, optimal: bool) -> Mark {
        Mark { x, y, x_half: Some(0.4), y_half: Some(0.0004), optimal }
    }

    /// (text, left, top, right, bottom) of every bold text (the grid numbers), its box
    /// worked out from the SVG attributes: hung from its top, 0.7 em a character.
    fn numbers_of(svg: &str) -> Vec<(String, [f64; 4])> {
        let mut out = Vec::new();
        for part in svg.split("<text ").skip(1) {
            let (tag, rest) = part.split_once('>').unwrap();
            if !tag.contains("font-weight=\"bold\"") {
                continue;
            }
            let get = |k: &str| -> f64 {
                let v = tag
                    .split(&format!(" {k}=\""))
                    .nth(1)
                    .or_else(|| tag.strip_prefix(&format!("{k}=\"")))
                    .unwrap();
                v[..v.find('"').unwrap()].parse().unwrap()
            };
            let text = rest[..rest.find("</text>").unwrap()].trim().to_string();
            let (x, y, size) = (get("x"), get("y"), get("font-size"));
            assert!(tag.contains("dy=\"0.76em\"") && tag.contains("text-anchor=\"start\""), "{tag}");
            let w = text.chars().count() as f64 * 0.7 * size;
            out.push((text, [x, y, x + w, y + size]));
        }
        out
    }

    fn draw_to_string(fig: &Figure<'_>) -> String {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("p.svg");
        write(&path, fig).unwrap();
        assert!(!dir.path().join("p.svg.partial").exists());
        std::fs::read_to_string(&path).unwrap()
    }

    #[test]
    fn crowded_numbers_never_overlap_each_other_or_a_marker() {
        // 13 points in a row 9 px apart (0.4 updates of a 20-update span over about 450 px;
        // d_RMS steps of 0.4 px), narrower than a two-digit number, and one far off: the
        // numbers must find free places above and below the crowd; the two exact copies
        // (points 1 and 2) share one.
        let mut marks: Vec<Mark> = (0..12)
            .map(|k| mark(40.0 + 0.4 * f64::from(k), 0.634 + 0.00002 * f64::from(k % 4), k % 3 == 0))
            .collect();
        marks.insert(1, mark(40.0, 0.634, true));
        marks.push(mark(60.0, 0.610, true));
        let series = [Series { strategy: "centralized".into(), marks, reference: 13 }];
        let keys: Vec<String> = (0..14).map(|k| format!("v0={k}")).collect();
        let fig = Figure { title: "test", keys, runs: 20, max_std_m: 0.11, series: &series };
        let svg = draw_to_string(&fig);
        let numbers = numbers_of(&svg);
        // The key's 14 numbers and the panel's: 1–2 shared, 3..14 alone (or listed as crowded).
        let (key, panel): (Vec<_>, Vec<_>) = numbers.iter().partition(|(_, b)| b[0] > PANEL.0 as f64);
        assert_eq!(key.len(), 14);
        let crowded = svg.lines().find(|l| l.starts_with("crowded, not drawn beside their points: "));
        let mut named: Vec<String> = panel.iter().map(|(t, _)| t.clone()).collect();
        if let Some(l) = crowded {
            named.extend(l.rsplit(": ").next().unwrap().split(", ").map(String::from));
        }
        named.sort_by_key(|t| t.split('–').next().unwrap().parse::<u32>().unwrap());
        let want: Vec<String> =
            std::iter::once("1–2".to_string()).chain((3..=14).map(|k| k.to_string())).collect();
        assert_eq!(named, want);
        for (i, (a, ba)) in panel.iter().enumerate() {
            for (b, bb) in &panel[i + 1..] {
                let apart = ba[2] <= bb[0] || bb[2] <= ba[0] || ba[3] <= bb[1] || bb[3] <= ba[1];
                assert!(apart, "{a} {ba:?} overlaps {b} {bb:?}");
            }
        }
        // Circles: the markers' outlines (cx, cy, r); no number box reaches into one.
        for part in svg.split("<circle ").skip(1) {
            let get = |k: &str| -> f64 {
                let v = part.split(&format!("{k}=\"")).nth(1).unwrap();
                v[..v.find('"').unwrap()].parse().unwrap()
            };
            let (cx, cy, r) = (get("cx"), get("cy"), get("r"));
            for (t, b) in &panel {
                let (nx, ny) = (cx.clamp(b[0], b[2]), cy.clamp(b[1], b[3]));
                assert!(libm::hypot(nx - cx, ny - cy) >= r, "{t} {b:?} covers the marker at ({cx}, {cy})");
            }
        }
        for size in
            svg.split("font-size=\"").skip(1).map(|v| v[..v.find('"').unwrap()].parse::<f64>().unwrap())
        {
            assert!(size >= 11.0, "a text of {size} px");
        }
        assert!(svg.contains("reference □: point 14"));
    }

    #[test]
    fn a_strategy_whose_points_coincide_gets_a_note_not_a_panel() {
        let same = |k: usize| Mark {
            x: 100.0,
            y: 0.63,
            x_half: (k > 0).then_some(0.0),
            y_half: None,
            optimal: true,
        };
        let series = [
            Series { strategy: "periodic".into(), marks: (0..3).map(same).collect(), reference: 0 },
            Series {
                strategy: "centralized".into(),
                marks: vec![mark(10.0, 0.7, true), mark(20.0, 0.6, true), mark(30.0, 0.65, false)],
                reference: 1,
            },
        ];
        let keys = vec!["v0=10⁻⁵".into(), "v0=10⁻³".into(), "v0=0.1".into()];
        let svg = draw_to_string(&Figure { title: "t", keys, runs: 1, max_std_m: 0.0, series: &series });
        for line in [
            "periodic",
            "the same at all 3 points:",
            "100 updates,",
            "d_RMS 0.6300 m",
            "(no trade-off to draw)",
        ] {
            assert!(svg.contains(&format!("\n{line}\n")), "no {line:?}");
        }
        assert!(!svg.contains("periodic — reference"), "the periodic panel is drawn");
        assert!(svg.contains("centralized — reference □: point 2"));
        assert!(svg.contains("One run per point: no intervals"));
        // Three markers, all in the centralized panel (right of the note).
        let cx: Vec<f64> =
            svg.split("<circle cx=\"").skip(1).map(|v| v[..v.find('"').unwrap()].parse().unwrap()).collect();
        assert!(cx.len() == 6 && cx.iter().all(|x| *x > f64::from(NOTE_W)), "{cx:?}");
    }

    #[test]
    fn coinciding_markers_share_one_number() {
        assert_eq!(numbers(&[4]), "5");
        assert_eq!(numbers(&[0, 1, 2, 3]), "1–4");
        assert_eq!(numbers(&[1, 4]), "2,5");
    }
}
