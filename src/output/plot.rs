//! SVG line plots (plotters' SVG backend): several panels per figure, several series per panel.

use plotters::prelude::*;
use std::path::Path;

/// One curve.
#[derive(Clone, Debug)]
pub struct Series {
    /// Legend label.
    pub label: String,
    /// Abscissae.
    pub x: Vec<f64>,
    /// Ordinates.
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

const PALETTE: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
    RGBColor(23, 190, 207),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
];

/// Points drawn per curve at most; longer curves keep each bucket's minimum and maximum, so
/// fast oscillations keep their envelope.
const MAX_POINTS: usize = 6000;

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

/// Writes a figure of `panels` laid out in `cols` columns to `path` (SVG).
pub fn write_svg(path: &Path, title: &str, panels: &[Panel], cols: usize) -> std::io::Result<()> {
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
                let color = PALETTE[i % PALETTE.len()];
                let pts = decimate(
                    s.x.iter()
                        .zip(&s.y)
                        .filter(|(a, b)| a.is_finite() && b.is_finite())
                        .map(|(a, b)| (*a, *b))
                        .collect(),
                    MAX_POINTS,
                );
                let style = ShapeStyle::from(&color).stroke_width(if s.dashed { 1 } else { 2 });
                let series = if s.dashed {
                    chart.draw_series(DashedLineSeries::new(pts, 6, 4, style))
                } else {
                    chart.draw_series(LineSeries::new(pts, style))
                };
                series
                    .map_err(|e| err(e.to_string()))?
                    .label(s.label.clone())
                    .legend({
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
    crate::output::files::write_atomic(path, svg.as_bytes())
}

/// A y-axis tick label for the value `v` on the axis `[lo, hi]`: `0` at zero; plain decimals,
/// as many as a tick spacing of a twentieth of the span needs, when the axis lies within
/// 1e-3..1e5 in magnitude; otherwise scientific, with the mantissa's trailing zeros dropped
/// (`5e-5`, `1.5e-5`).
fn tick_label(v: f64, lo: f64, hi: f64) -> String {
    let span = (hi - lo).abs();
    if v.abs() <= 1e-9 * span || v == 0.0 {
        return "0".to_string();
    }
    let m = lo.abs().max(hi.abs());
    if (1e-3..1e5).contains(&m) && span > 0.0 {
        let decimals = (-(span / 20.0).log10()).ceil().clamp(0.0, 6.0) as usize;
        let s = format!("{v:.decimals$}");
        if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            s
        }
    } else {
        let s = format!("{v:.3e}");
        match s.split_once('e') {
            Some((mant, exp)) if mant.contains('.') => {
                let mant = mant.trim_end_matches('0').trim_end_matches('.');
                format!("{mant}e{exp}")
            }
            _ => s,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::tick_label;

    #[test]
    fn tick_labels_are_short() {
        // a log10 axis from -18 to 0
        assert_eq!(tick_label(-2.0, -18.0, 0.0), "-2");
        assert_eq!(tick_label(-10.0, -18.0, 0.0), "-10");
        assert_eq!(tick_label(0.0, -18.0, 0.0), "0");
        // decimals as the spacing needs
        assert_eq!(tick_label(0.25, 0.0, 1.0), "0.25");
        assert_eq!(tick_label(0.2, 0.0, 1.0), "0.2");
        assert_eq!(tick_label(1500.0, 0.0, 3000.0), "1500");
        // small and large magnitudes in scientific form, without trailing zeros
        assert_eq!(tick_label(5e-5, -5e-5, 5e-5), "5e-5");
        assert_eq!(tick_label(-1.5e-5, -5e-5, 5e-5), "-1.5e-5");
        assert_eq!(tick_label(2.5e6, 0.0, 1e7), "2.5e6");
        // a value at rounding noise of zero on the axis is zero
        assert_eq!(tick_label(1e-20, -1.0, 1.0), "0");
    }
}
