//! Line-plot figures: the panels and series of a figure (always), and their SVG through
//! plotters' SVG backend ([`write_svg`], cargo feature `svg`). A non-finite value of a series
//! is a gap in its curve.

#[cfg(feature = "svg")]
use super::style::{self, tick_label};
#[cfg(feature = "svg")]
use plotters::prelude::*;
#[cfg(feature = "svg")]
use std::path::Path;

/// One curve.
#[derive(Clone, Debug)]
pub struct Series {
    /// Legend label.
    pub label: String,
    /// Abscissae.
    pub x: Vec<f64>,
    /// Ordinates (a non-finite one is a gap).
    pub y: Vec<f64>,
    /// Dashed (true) or solid.
    pub dashed: bool,
}

/// One panel of a figure.
#[derive(Clone, Debug)]
pub struct Panel {
    /// Panel title.
    pub title: String,
    /// Abscissa label with unit.
    pub x_label: String,
    /// Ordinate label with unit.
    pub y_label: String,
    /// Curves.
    pub series: Vec<Series>,
}

/// Points drawn per curve at most; longer curves keep each bucket's minimum and maximum, so
/// fast oscillations keep their envelope.
#[cfg(feature = "svg")]
const MAX_POINTS: usize = 6000;

#[cfg(feature = "svg")]
fn decimate(pts: Vec<(f64, f64)>, max: usize) -> Vec<(f64, f64)> {
    if pts.len() <= max {
        return pts;
    }
    let buckets = max / 2;
    let per = pts.len().div_ceil(buckets);
    let mut out = Vec::with_capacity(2 * buckets + 2);
    for chunk in pts.chunks(per) {
        let (mut lo, mut hi) = (0, 0);
        for (i, p) in chunk.iter().enumerate() {
            if p.1 < chunk[lo].1 {
                lo = i;
            }
            if p.1 > chunk[hi].1 {
                hi = i;
            }
        }
        let (a, b) = if lo < hi { (lo, hi) } else { (hi, lo) };
        out.push(chunk[a]);
        if b != a {
            out.push(chunk[b]);
        }
    }
    out
}

#[cfg(feature = "svg")]
fn range(vals: impl Iterator<Item = f64>) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in vals.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    if hi - lo <= 1e-300 + 1e-12 * hi.abs() {
        let d = if hi.abs() > 0.0 { 0.05 * hi.abs() } else { 1.0 };
        return (lo - d, hi + d);
    }
    let pad = 0.05 * (hi - lo);
    (lo - pad, hi + pad)
}

/// Writes a figure of `panels` laid out in `cols` columns to `path` (SVG, [`svg_text`]).
#[cfg(feature = "svg")]
pub fn write_svg(path: &Path, title: &str, panels: &[Panel], cols: usize) -> std::io::Result<()> {
    crate::output::files::write_atomic(path, svg_text(title, panels, cols)?.as_bytes())
}

/// The SVG text of a figure of `panels` laid out in `cols` columns.
#[cfg(feature = "svg")]
pub fn svg_text(title: &str, panels: &[Panel], cols: usize) -> std::io::Result<String> {
    let cols = cols.max(1);
    let rows = panels.len().div_ceil(cols);
    let (w, h) = (560 * cols as u32, 380 * rows as u32 + 40);
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (w, h)).into_drawing_area();
        let err = |e: String| std::io::Error::other(e);
        root.fill(&WHITE).map_err(|e| err(e.to_string()))?;
        let root = root
            .titled(title, ("sans-serif", 22))
            .map_err(|e| err(e.to_string()))?;
        let areas = root.split_evenly((rows, cols));
        for (panel, area) in panels.iter().zip(areas.iter()) {
            let (x0, x1) = range(panel.series.iter().flat_map(|s| s.x.iter().copied()));
            let (y0, y1) = range(panel.series.iter().flat_map(|s| s.y.iter().copied()));
            let mut chart = ChartBuilder::on(area)
                .caption(&panel.title, ("sans-serif", 16))
                .margin(12)
                .x_label_area_size(40)
                .y_label_area_size(70)
                .build_cartesian_2d(x0..x1, y0..y1)
                .map_err(|e| err(e.to_string()))?;
            chart
                .configure_mesh()
                .x_desc(panel.x_label.as_str())
                .y_desc(panel.y_label.as_str())
                .y_label_formatter(&|v| tick_label(*v, y0, y1))
                .light_line_style(RGBColor(235, 235, 235))
                .draw()
                .map_err(|e| err(e.to_string()))?;
            for (i, s) in panel.series.iter().enumerate() {
                let (r, g, b) = style::color(i);
                let color = RGBColor(r, g, b);
                // a non-finite value is a gap: the curve is drawn in pieces between them (a
                // lone point as a dot), never joined across it
                let mut pieces: Vec<Vec<(f64, f64)>> = vec![Vec::new()];
                for (a, b) in s.x.iter().zip(&s.y) {
                    if a.is_finite() && b.is_finite() {
                        if let Some(p) = pieces.last_mut() {
                            p.push((*a, *b));
                        }
                    } else if pieces.last().is_some_and(|p| !p.is_empty()) {
                        pieces.push(Vec::new());
                    }
                }
                pieces.retain(|p| !p.is_empty());
                let style = ShapeStyle::from(&color).stroke_width(if s.dashed { 1 } else { 2 });
                for p in pieces.iter().filter(|p| p.len() == 1) {
                    chart
                        .draw_series(std::iter::once(Circle::new(p[0], 2, style.filled())))
                        .map_err(|e| err(e.to_string()))?;
                }
                let mut lines: Vec<Vec<(f64, f64)>> = pieces
                    .into_iter()
                    .filter(|p| p.len() > 1)
                    .map(|p| decimate(p, MAX_POINTS))
                    .collect();
                // the legend's entry goes with the first line (an empty one: a series with no
                // value in this panel still has its entry)
                if lines.is_empty() {
                    lines.push(Vec::new());
                }
                for (k, pts) in lines.into_iter().enumerate() {
                    let series = if s.dashed {
                        chart.draw_series(DashedLineSeries::new(pts, 6, 4, style))
                    } else {
                        chart.draw_series(LineSeries::new(pts, style))
                    }
                    .map_err(|e| err(e.to_string()))?;
                    if k > 0 {
                        continue;
                    }
                    series.label(s.label.clone()).legend({
                        // the legend's sample drawn as the series is: two dashes or one line
                        let (gap_from, gap_to) = if s.dashed { (7, 11) } else { (9, 9) };
                        let width = if s.dashed { 1 } else { 2 };
                        move |(x, y)| {
                            EmptyElement::at((x, y))
                                + PathElement::new(
                                    vec![(0, 0), (gap_from, 0)],
                                    color.stroke_width(width),
                                )
                                + PathElement::new(
                                    vec![(gap_to, 0), (18, 0)],
                                    color.stroke_width(width),
                                )
                        }
                    });
                }
            }
            if panel.series.len() > 1 {
                chart
                    .configure_series_labels()
                    .position(SeriesLabelPosition::UpperRight)
                    .background_style(WHITE.mix(0.85))
                    .border_style(BLACK)
                    .draw()
                    .map_err(|e| err(e.to_string()))?;
            }
        }
        root.present().map_err(|e| err(e.to_string()))?;
    }
    Ok(svg)
}
