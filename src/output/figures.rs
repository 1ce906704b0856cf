//! The study report's static SVG figures for print (`figures/` of the report folder): the same
//! diagrams as the interactive page, with the same view (frequency range of interest, decay
//! focus, one diagram per distinct plant), round axis ticks and the operating speed marked.

use super::style::sig;
use super::view::{esc, frequency_max, plant_groups, View};
use crate::analysis::linear::{Direction, ModeKind};
use crate::study::Report;
use std::fmt::Write;

const W: f64 = 720.0;
const H: f64 = 420.0;
const ML: f64 = 86.0;
const MR: f64 = 20.0;
const MT: f64 = 34.0;
const MB: f64 = 52.0;

/// The colour of a mode kind and direction, as on the interactive page.
fn kind_colour(kind: ModeKind, d: Direction) -> &'static str {
    match (kind, d) {
        (ModeKind::Translational, Direction::Backward) => "#6baed6",
        (ModeKind::Translational, _) => "#1f77b4",
        (ModeKind::Rotational, Direction::Backward) => "#f28e8e",
        (ModeKind::Rotational, _) => "#d62728",
        (ModeKind::Axial, _) => "#2ca02c",
        (ModeKind::Torsional, _) => "#9467bd",
    }
}

/// Round ticks covering `[lo, hi]`: steps of 1, 2 or 5 × 10^k, about five of them.
pub(crate) fn nice_ticks(lo: f64, hi: f64) -> Vec<f64> {
    let span = hi - lo;
    if !(span > 0.0 && span.is_finite()) {
        return vec![lo];
    }
    let raw = span / 5.0;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 5.0, 10.0]
        .iter()
        .map(|m| m * mag)
        .find(|s| *s >= raw)
        .unwrap_or(10.0 * mag);
    let first = (lo / step).ceil() as i64;
    let last = (hi / step).floor() as i64;
    (first..=last).map(|k| k as f64 * step).collect()
}

/// A tick label: as many decimals as the step needs, scientific for large or tiny axes.
fn tick(v: f64, step: f64, top: f64) -> String {
    if v.abs() < 1e-12 * top.max(1e-300) {
        return "0".into();
    }
    if !(1e-2..1e5).contains(&top) {
        return sig(v, 3);
    }
    let d = (-step.log10()).ceil().max(0.0) as usize;
    format!("{v:.d$}").replacen('-', "\u{2212}", 1)
}

struct Axes {
    x: [f64; 2],
    y: [f64; 2],
    log_y: bool,
}

impl Axes {
    fn px(&self, x: f64) -> f64 {
        ML + (x - self.x[0]) / (self.x[1] - self.x[0]) * (W - ML - MR)
    }
    fn py(&self, y: f64) -> f64 {
        let (y, y0, y1) = if self.log_y {
            (y.max(1e-300).log10(), self.y[0].log10(), self.y[1].log10())
        } else {
            (y, self.y[0], self.y[1])
        };
        H - MB - (y - y0) / (y1 - y0) * (H - MT - MB)
    }
    fn open(&self, title: &str, xl: &str, yl: &str) -> String {
        let mut s = format!(
            r##"<svg xmlns="http://www.w3.org/2000/svg" width="{W}" height="{H}" viewBox="0 0 {W} {H}" font-family="sans-serif"><rect width="{W}" height="{H}" fill="white"/><rect x="{ML}" y="{MT}" width="{}" height="{}" fill="none" stroke="#444"/>"##,
            W - ML - MR,
            H - MT - MB
        );
        let xt = nice_ticks(self.x[0], self.x[1]);
        let xs = xt.get(1).map(|b| b - xt[0]).unwrap_or(1.0);
        for v in &xt {
            let x = self.px(*v);
            let _ = write!(
                s,
                r##"<line x1="{x:.1}" y1="{MT}" x2="{x:.1}" y2="{:.1}" stroke="#e4e4e4"/><text x="{x:.1}" y="{:.1}" font-size="12" text-anchor="middle">{}</text>"##,
                H - MB,
                H - MB + 17.0,
                tick(*v, xs, self.x[0].abs().max(self.x[1].abs()))
            );
        }
        let yt: Vec<f64> = if self.log_y {
            let (a, b) = (
                self.y[0].log10().ceil() as i32,
                self.y[1].log10().floor() as i32,
            );
            (a..=b).map(|k| 10f64.powi(k)).collect()
        } else {
            nice_ticks(self.y[0], self.y[1])
        };
        let ys = yt.get(1).map(|b| b - yt[0]).unwrap_or(1.0);
        for v in &yt {
            let y = self.py(*v);
            let label = if self.log_y {
                sig(*v, 1)
            } else {
                tick(*v, ys, self.y[0].abs().max(self.y[1].abs()))
            };
            let _ = write!(
                s,
                r##"<line x1="{ML}" y1="{y:.1}" x2="{:.1}" y2="{y:.1}" stroke="#e4e4e4"/><text x="{:.1}" y="{:.1}" font-size="12" text-anchor="end">{label}</text>"##,
                W - MR,
                ML - 6.0,
                y + 4.0
            );
        }
        let _ = write!(
            s,
            r##"<text x="{:.1}" y="20" font-size="14" text-anchor="middle">{}</text><text x="{:.1}" y="{:.1}" font-size="13" text-anchor="middle">{}</text><text x="14" y="{:.1}" font-size="13" text-anchor="middle" transform="rotate(-90 14 {:.1})">{}</text>"##,
            W / 2.0,
            esc(title),
            (ML + W - MR) / 2.0,
            H - 10.0,
            esc(xl),
            (MT + H - MB) / 2.0,
            (MT + H - MB) / 2.0,
            esc(yl)
        );
        let _ = write!(
            s,
            r##"<clipPath id="plot"><rect x="{ML}" y="{MT}" width="{}" height="{}"/></clipPath><g clip-path="url(#plot)">"##,
            W - ML - MR,
            H - MT - MB
        );
        s
    }
    /// The operating speed (line) and range (shaded).
    fn operating(&self, s: &mut String, op: f64, [lo, hi]: [f64; 2]) {
        if hi > lo {
            let _ = write!(
                s,
                r##"<rect x="{:.1}" y="{MT}" width="{:.1}" height="{:.1}" fill="#2ca02c" opacity="0.12"/>"##,
                self.px(lo),
                self.px(hi) - self.px(lo),
                H - MT - MB
            );
        }
        let x = self.px(op);
        let _ = write!(
            s,
            r##"<line x1="{x:.1}" y1="{MT}" x2="{x:.1}" y2="{:.1}" stroke="#2ca02c" stroke-width="2"/>"##,
            H - MB
        );
    }
    fn polyline(&self, s: &mut String, pts: &[(f64, f64)], colour: &str, dashed: bool, width: f64) {
        let p: Vec<String> = pts
            .iter()
            .filter(|(x, y)| x.is_finite() && y.is_finite() && (!self.log_y || *y > 0.0))
            .map(|&(x, y)| format!("{:.1},{:.1}", self.px(x), self.py(y)))
            .collect();
        let dash = if dashed {
            r#" stroke-dasharray="6,4""#
        } else {
            ""
        };
        let _ = write!(
            s,
            r#"<polyline fill="none" stroke="{colour}" stroke-width="{width}"{dash} points="{}"/>"#,
            p.join(" ")
        );
    }
}

/// A histogram as bars, with the required value (if any) as a red line.
pub(crate) fn histogram_svg(
    title: &str,
    x_title: &str,
    h: &crate::study::uncertainty::Histogram,
    required: Option<f64>,
) -> String {
    let (lo, hi) = (h.edges[0], *h.edges.last().unwrap_or(&h.edges[0]));
    let lo = required.map_or(lo, |q| lo.min(q));
    let hi = required.map_or(hi, |q| hi.max(q));
    let top = h.counts.iter().copied().max().unwrap_or(1).max(1) as f64 * 1.08;
    let ax = Axes {
        x: [lo, if hi > lo { hi } else { lo + 1.0 }],
        y: [0.0, top],
        log_y: false,
    };
    let mut s = ax.open(title, x_title, "samples");
    for (j, &c) in h.counts.iter().enumerate() {
        let (x0, x1) = (ax.px(h.edges[j]), ax.px(h.edges[j + 1]));
        let y = ax.py(c as f64);
        let _ = write!(
            s,
            r##"<rect x="{x0:.1}" y="{y:.1}" width="{:.1}" height="{:.1}" fill="#1f77b4" stroke="white" stroke-width="0.5"/>"##,
            (x1 - x0).max(0.5),
            H - MB - y
        );
    }
    if let Some(q) = required {
        let x = ax.px(q);
        let _ = write!(
            s,
            r##"<line x1="{x:.1}" y1="{MT}" x2="{x:.1}" y2="{:.1}" stroke="#b00" stroke-width="2"/>"##,
            H - MB
        );
    }
    s.push_str("</g></svg>\n");
    s
}

/// The histograms of an uncertainty study's report: (path in the folder, SVG).
fn uncertainty_figures(r: &Report) -> Vec<(String, Vec<u8>)> {
    let Some(u) = &r.uncertainty else {
        return Vec::new();
    };
    let req = &r.study.requirements;
    let mut out = Vec::new();
    if let Some(d) = &u.least_decay_rate_1_s {
        out.push((
            "figures/histogram_least_decay.svg".to_string(),
            histogram_svg(
                &format!(
                    "Least decay rate at {} rad/s over {} samples",
                    super::style::plain(r.study.operating_rad_s),
                    u.samples
                ),
                "least decay rate [1/s] (below 0: unstable)",
                &d.histogram,
                req.min_decay_rate_1_s,
            )
            .into_bytes(),
        ));
    }
    if let Some(t) = &u.threshold_rad_s {
        out.push((
            "figures/histogram_threshold.svg".to_string(),
            histogram_svg(
                &format!(
                    "Instability threshold over {} of {} samples",
                    t.count, u.samples
                ),
                "lowest instability threshold [rad/s]",
                &t.histogram,
                req.min_threshold_ratio.map(|q| q * r.study.operating_rad_s),
            )
            .into_bytes(),
        ));
    }
    out
}

/// The figures of a report: (path in the folder, SVG).
pub fn figures(r: &Report) -> Vec<(String, Vec<u8>)> {
    let f_max = frequency_max(r);
    let ws = &r.study.speeds_rad_s;
    let xr = [ws[0], *ws.last().unwrap()];
    let xr = if xr[1] > xr[0] {
        xr
    } else {
        [xr[0], xr[0] + 1.0]
    };
    let op = r.study.operating_rad_s;
    let range = r.study.operating_range_rad_s;
    let mut out = Vec::new();
    for (g, members) in plant_groups(r).iter().enumerate() {
        let p = &r.points[members[0]];
        let c = &p.campbell;
        let view = View::of_campbell(c, f_max);
        // Campbell diagram
        let ax = Axes {
            x: xr,
            y: [0.0, f_max],
            log_y: false,
        };
        let mut s = ax.open(
            &format!("Campbell diagram: {}", p.label),
            "spin speed [rad/s]",
            "whirl speed [rad/s]",
        );
        ax.operating(&mut s, op, range);
        for k in &r.study.orders {
            ax.polyline(
                &mut s,
                &[(xr[0], k.abs() * xr[0]), (xr[1], k.abs() * xr[1])],
                "#555",
                true,
                1.0,
            );
        }
        for (b, v) in c
            .branches
            .iter()
            .zip(&view.branches)
            .filter(|(_, v)| v.in_band)
        {
            let pts: Vec<(f64, f64)> = b
                .speed_index
                .iter()
                .zip(&b.frequency_rad_s)
                .map(|(&i, f)| (ws[i], f.abs()))
                .collect();
            let (colour, w) = if v.focus {
                (kind_colour(b.kind, b.direction), 1.8)
            } else {
                ("#bbbbbb", 1.0)
            };
            ax.polyline(&mut s, &pts, colour, b.direction == Direction::Backward, w);
        }
        for cr in &c.critical {
            let _ = write!(
                s,
                r##"<circle cx="{:.1}" cy="{:.1}" r="6" fill="none" stroke="#000" stroke-width="2"/>"##,
                ax.px(cr.speed_rad_s),
                ax.py(cr.frequency_rad_s.abs())
            );
        }
        s.push_str("</g></svg>\n");
        out.push((format!("figures/campbell_{g}.svg"), s.into_bytes()));
        // decay rates of the focus branches
        let ax = Axes {
            x: xr,
            y: view.decay_range,
            log_y: false,
        };
        let mut s = ax.open(
            &format!("Decay rates: {}", p.label),
            "spin speed [rad/s]",
            "decay rate [1/s] (below 0: unstable)",
        );
        let y0 = ax.py(0.0).clamp(MT, H - MB);
        let _ = write!(
            s,
            r##"<rect x="{ML}" y="{y0:.1}" width="{:.1}" height="{:.1}" fill="#f4c7c3" opacity="0.6"/>"##,
            W - ML - MR,
            H - MB - y0
        );
        ax.operating(&mut s, op, range);
        for (b, _) in c
            .branches
            .iter()
            .zip(&view.branches)
            .filter(|(_, v)| v.focus)
        {
            let pts: Vec<(f64, f64)> = b
                .speed_index
                .iter()
                .zip(&b.decay_rate_1_s)
                .map(|(&i, d)| (ws[i], *d))
                .collect();
            ax.polyline(
                &mut s,
                &pts,
                kind_colour(b.kind, b.direction),
                b.direction == Direction::Backward,
                1.8,
            );
        }
        for t in &c.thresholds {
            let x = ax.px(t.speed_rad_s);
            let _ = write!(
                s,
                r##"<line x1="{x:.1}" y1="{MT}" x2="{x:.1}" y2="{:.1}" stroke="#b00" stroke-width="1.5"/>"##,
                H - MB
            );
        }
        s.push_str("</g></svg>\n");
        out.push((format!("figures/decay_{g}.svg"), s.into_bytes()));
    }
    out.extend(uncertainty_figures(r));
    out
}
