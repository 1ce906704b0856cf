//! The self-contained HTML study report with inline SVG plots (no scripts, no external files).

use super::style::{color_hex, tick_label};
use crate::analysis::linear::Direction;
use crate::study::{PointResult, Report};
use std::fmt::Write;

const W: f64 = 640.0;
const H: f64 = 380.0;
const ML: f64 = 70.0;
const MR: f64 = 20.0;
const MT: f64 = 30.0;
const MB: f64 = 50.0;

fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

struct Axes {
    x0: f64,
    x1: f64,
    y0: f64,
    y1: f64,
}

impl Axes {
    fn px(&self, x: f64) -> f64 {
        ML + (x - self.x0) / (self.x1 - self.x0) * (W - ML - MR)
    }
    fn py(&self, y: f64) -> f64 {
        H - MB - (y - self.y0) / (self.y1 - self.y0) * (H - MT - MB)
    }
    fn frame(&self, s: &mut String, title: &str, xl: &str, yl: &str) {
        let _ = write!(
            s,
            r##"<rect x="{ML}" y="{MT}" width="{}" height="{}" fill="none" stroke="#444"/>"##,
            W - ML - MR,
            H - MT - MB
        );
        for i in 0..=5 {
            let xv = self.x0 + (self.x1 - self.x0) * i as f64 / 5.0;
            let yv = self.y0 + (self.y1 - self.y0) * i as f64 / 5.0;
            let (x, y) = (self.px(xv), self.py(yv));
            let _ = write!(
                s,
                r##"<line x1="{x:.1}" y1="{MT}" x2="{x:.1}" y2="{:.1}" stroke="#e4e4e4"/><text x="{x:.1}" y="{:.1}" font-size="11" text-anchor="middle">{}</text>"##,
                H - MB,
                H - MB + 16.0,
                tick_label(xv, self.x0, self.x1)
            );
            let _ = write!(
                s,
                r##"<line x1="{ML}" y1="{y:.1}" x2="{:.1}" y2="{y:.1}" stroke="#e4e4e4"/><text x="{:.1}" y="{:.1}" font-size="11" text-anchor="end">{}</text>"##,
                W - MR,
                ML - 6.0,
                y + 4.0,
                tick_label(yv, self.y0, self.y1)
            );
        }
        let _ = write!(
            s,
            r##"<text x="{:.1}" y="18" font-size="14" text-anchor="middle">{}</text><text x="{:.1}" y="{:.1}" font-size="12" text-anchor="middle">{}</text><text x="16" y="{:.1}" font-size="12" text-anchor="middle" transform="rotate(-90 16 {:.1})">{}</text>"##,
            W / 2.0,
            esc(title),
            (ML + W - MR) / 2.0,
            H - 12.0,
            esc(xl),
            (MT + H - MB) / 2.0,
            (MT + H - MB) / 2.0,
            esc(yl)
        );
    }
}

fn fmt(v: f64) -> String {
    if v == 0.0 {
        "0".into()
    } else if v.abs() >= 1e4 || v.abs() < 1e-2 {
        format!("{v:.2e}")
    } else {
        format!("{v:.4}")
            .trim_end_matches('0')
            .trim_end_matches('.')
            .to_string()
    }
}

fn open_svg(class: &str) -> String {
    format!(
        r#"<svg class="{class}" xmlns="http://www.w3.org/2000/svg" width="{W}" height="{H}" viewBox="0 0 {W} {H}">"#
    )
}

/// Campbell diagram: forward branches solid, backward dashed, synchronous (and order) lines,
/// critical speeds as circles.
pub fn campbell_svg(p: &PointResult) -> String {
    let c = &p.campbell;
    let ws = &c.speeds_rad_s;
    let fmax = c
        .branches
        .iter()
        .flat_map(|b| b.frequency_rad_s.iter().map(|f| f.abs()))
        .fold(0.0, f64::max)
        .max(1e-9);
    let ax = Axes {
        x0: ws[0],
        x1: *ws.last().unwrap(),
        y0: 0.0,
        y1: fmax * 1.05,
    };
    let mut s = open_svg("campbell");
    ax.frame(
        &mut s,
        &format!("Campbell diagram: {}", p.label),
        "spin speed [rad/s]",
        "|whirl frequency| [rad/s]",
    );
    let _ = write!(
        s,
        r##"<clipPath id="clip{0}"><rect x="{ML}" y="{MT}" width="{1}" height="{2}"/></clipPath><g clip-path="url(#clip{0})">"##,
        p.index,
        W - ML - MR,
        H - MT - MB
    );
    // synchronous line
    let _ = write!(
        s,
        r##"<line class="sync" x1="{:.1}" y1="{:.1}" x2="{:.1}" y2="{:.1}" stroke="#999" stroke-dasharray="2,3"/>"##,
        ax.px(ax.x0),
        ax.py(ax.x0),
        ax.px(ax.x1),
        ax.py(ax.x1)
    );
    for (bi, b) in c.branches.iter().enumerate() {
        let pts: Vec<String> = b
            .speed_index
            .iter()
            .zip(&b.frequency_rad_s)
            .map(|(&i, f)| format!("{:.1},{:.1}", ax.px(ws[i]), ax.py(f.abs())))
            .collect();
        let dash = if b.direction == Direction::Backward {
            r#" stroke-dasharray="6,4""#
        } else {
            ""
        };
        let cls = match b.direction {
            Direction::Forward => "forward",
            Direction::Backward => "backward",
            Direction::None => "nowhirl",
        };
        let _ = write!(
            s,
            r#"<polyline class="branch {cls}" fill="none" stroke="{}" stroke-width="1.6"{dash} points="{}"/>"#,
            color_hex(bi),
            pts.join(" ")
        );
    }
    for cr in &c.critical {
        let _ = write!(
            s,
            r##"<circle class="critical" cx="{:.1}" cy="{:.1}" r="5" fill="none" stroke="#000" stroke-width="1.5"><title>critical speed {:.4} rad/s (order {})</title></circle>"##,
            ax.px(cr.speed_rad_s),
            ax.py(cr.frequency_rad_s.abs()),
            cr.speed_rad_s,
            cr.order().unwrap_or(f64::NAN)
        );
    }
    s.push_str("</g>");
    let _ = write!(
        s,
        r##"<text x="{:.0}" y="{:.0}" font-size="11">solid: forward, dashed: backward, dotted: synchronous (λ = ω), circles: critical speeds</text>"##,
        ML + 6.0,
        MT + 14.0
    );
    s.push_str("</svg>");
    s
}

/// Decay rate against speed, unstable region shaded, thresholds marked.
pub fn decay_svg(p: &PointResult) -> String {
    let c = &p.campbell;
    let curves: Vec<Curve> = c
        .branches
        .iter()
        .enumerate()
        .map(|(bi, b)| {
            Curve::of(
                bi,
                b.direction == Direction::Backward,
                &b.speed_index,
                b.decay_rate_1_s.iter().map(|d| Some(*d)),
            )
        })
        .collect();
    let thr: Vec<f64> = c.thresholds.iter().map(|t| t.speed_rad_s).collect();
    decay_plot(
        "decay",
        &format!("d{}", p.index),
        &format!("Decay rates: {}", p.label),
        &c.speeds_rad_s,
        &curves,
        &thr,
    )
}

/// The closed loop's decay rates over the speed range (sampled loop solid, continuous dashed,
/// one colour per branch), its thresholds marked; `None` without controllers.
pub fn closed_decay_svg(p: &PointResult) -> Option<String> {
    let cl = p.closed_loop.as_ref()?;
    let mut curves = Vec::new();
    for (bi, b) in cl.branches.iter().enumerate() {
        let cont = b.decay_rate_1_s.iter().map(|d| Some(*d));
        curves.push(Curve::of(bi, true, &b.speed_index, cont));
        let sampled = b.sampled_decay_rate_1_s.iter().copied();
        curves.push(Curve::of(bi, false, &b.speed_index, sampled));
    }
    let thr: Vec<f64> = cl.thresholds.iter().map(|t| t.speed_rad_s).collect();
    Some(decay_plot(
        "closed-decay",
        &format!("c{}", p.index),
        &format!(
            "Closed-loop decay rates: {} (sampled solid, continuous dashed)",
            p.label
        ),
        &p.campbell.speeds_rad_s,
        &curves,
        &thr,
    ))
}

/// One curve of a decay-rate plot: (speed index, decay rate) points.
struct Curve {
    color: usize,
    dashed: bool,
    points: Vec<(usize, f64)>,
}

impl Curve {
    /// The points of a branch at its speed indices, where it has a value.
    fn of(
        color: usize,
        dashed: bool,
        speed_index: &[usize],
        decay: impl Iterator<Item = Option<f64>>,
    ) -> Self {
        Self {
            color,
            dashed,
            points: speed_index
                .iter()
                .zip(decay)
                .filter_map(|(&i, d)| d.map(|d| (i, d)))
                .collect(),
        }
    }
}

fn decay_plot(
    class: &str,
    id: &str,
    title: &str,
    ws: &[f64],
    curves: &[Curve],
    thresholds: &[f64],
) -> String {
    let all: Vec<f64> = curves
        .iter()
        .flat_map(|c| c.points.iter().map(|p| p.1))
        .filter(|d| d.is_finite())
        .collect();
    // robust vertical range: the lightly damped modes matter; cap at the 90th percentile
    let mut sorted = all.clone();
    sorted.sort_by(|a, b| a.total_cmp(b));
    let lo = sorted.first().copied().unwrap_or(-1.0).min(0.0);
    let p90 = crate::numerics::stats::percentile(&sorted, 0.9);
    let hi = if p90.is_nan() { 1.0 } else { p90 }.max(lo.abs()).max(1e-6);
    let ax = Axes {
        x0: ws[0],
        x1: *ws.last().unwrap(),
        y0: lo - 0.05 * (hi - lo),
        y1: hi * 1.05,
    };
    let mut s = open_svg(class);
    ax.frame(
        &mut s,
        title,
        "spin speed [rad/s]",
        "decay rate [1/s] (negative: unstable)",
    );
    let _ = write!(
        s,
        r##"<rect class="unstable-region" x="{ML}" y="{:.1}" width="{:.1}" height="{:.1}" fill="#f4c7c3" opacity="0.6"/>"##,
        ax.py(0.0),
        W - ML - MR,
        (H - MB - ax.py(0.0)).max(0.0)
    );
    let _ = write!(
        s,
        r##"<clipPath id="clip{id}"><rect x="{ML}" y="{MT}" width="{0}" height="{1}"/></clipPath><g clip-path="url(#clip{id})">"##,
        W - ML - MR,
        H - MT - MB
    );
    for c in curves {
        let pts: Vec<String> = c
            .points
            .iter()
            .map(|&(i, d)| format!("{:.1},{:.1}", ax.px(ws[i]), ax.py(d)))
            .collect();
        let dash = if c.dashed {
            r#" stroke-dasharray="6,4""#
        } else {
            ""
        };
        let _ = write!(
            s,
            r#"<polyline class="branch" fill="none" stroke="{}" stroke-width="1.6"{dash} points="{}"/>"#,
            color_hex(c.color),
            pts.join(" ")
        );
    }
    for &t in thresholds {
        let x = ax.px(t);
        let _ = write!(
            s,
            r##"<line class="threshold" x1="{x:.1}" y1="{MT}" x2="{x:.1}" y2="{:.1}" stroke="#b00" stroke-width="1.5"><title>threshold {:.6} rad/s</title></line><text x="{:.1}" y="{:.1}" font-size="11" fill="#b00">{:.2}</text>"##,
            H - MB,
            t,
            x + 3.0,
            MT + 26.0,
            t
        );
    }
    s.push_str("</g></svg>");
    s
}

/// `d 1/s at w rad/s`, or `none`.
fn fmt_at(v: Option<(f64, f64)>) -> String {
    match v {
        Some((d, w)) if d.is_finite() => format!("{d:.6} 1/s at {w} rad/s"),
        _ => "none".into(),
    }
}

/// Stability map over two swept parameters: the least decay rate at the operating speed.
pub fn stability_map_svg(r: &Report) -> Option<String> {
    if r.study.sweeps.len() != 2 {
        return None;
    }
    let (sa, sb) = (&r.study.sweeps[0], &r.study.sweeps[1]);
    let (na, nb) = (sa.values.len(), sb.values.len());
    let vals: Vec<f64> = r
        .points
        .iter()
        .map(|p| p.margins.min_decay_rate_1_s)
        .collect();
    // stable and unstable cells are scaled apart (their decay rates may differ by orders of
    // magnitude), each on a log scale over its own range
    let range = |pos: bool| {
        let v: Vec<f64> = vals
            .iter()
            .filter(|x| (**x > 0.0) == pos && **x != 0.0)
            .map(|x| x.abs().log10())
            .collect();
        (
            v.iter().cloned().fold(f64::INFINITY, f64::min),
            v.iter().cloned().fold(f64::NEG_INFINITY, f64::max),
        )
    };
    let (stable_range, unstable_range) = (range(true), range(false));
    let (gw, gh) = ((W - ML - MR) / nb as f64, (H - MT - MB) / na as f64);
    let mut s = open_svg("stability-map");
    let _ = write!(
        s,
        r##"<text x="{:.0}" y="18" font-size="14" text-anchor="middle">Stability map: least decay rate at {} rad/s (blue stable, red unstable; log shades)</text>"##,
        W / 2.0,
        fmt(r.study.operating_rad_s)
    );
    for p in &r.points {
        let (ia, ib) = (p.index / nb, p.index % nb);
        let d = p.margins.min_decay_rate_1_s;
        let (lo, hi) = if d < 0.0 {
            unstable_range
        } else {
            stable_range
        };
        // intensity 0.35 (weakest of its kind) .. 1 (strongest)
        let t = if d == 0.0 || hi <= lo {
            1.0
        } else {
            0.35 + 0.65 * (d.abs().log10() - lo) / (hi - lo)
        };
        let (red, blue) = if d < 0.0 {
            (255.0, 255.0 * (1.0 - t))
        } else {
            (255.0 * (1.0 - t), 255.0)
        };
        let g = red.min(blue);
        let _ = write!(
            s,
            r#"<rect class="cell" x="{:.1}" y="{:.1}" width="{:.1}" height="{:.1}" fill="rgb({:.0},{:.0},{:.0})" stroke="white"><title>{}: least decay {:.4e} 1/s</title></rect>"#,
            ML + ib as f64 * gw,
            MT + (na - 1 - ia) as f64 * gh,
            gw,
            gh,
            red,
            g,
            blue,
            esc(&p.label),
            p.margins.min_decay_rate_1_s
        );
    }
    for (j, v) in sb.values.iter().enumerate() {
        let _ = write!(
            s,
            r#"<text x="{:.1}" y="{:.1}" font-size="10" text-anchor="middle">{}</text>"#,
            ML + (j as f64 + 0.5) * gw,
            H - MB + 14.0,
            fmt(*v)
        );
    }
    for (i, v) in sa.values.iter().enumerate() {
        let _ = write!(
            s,
            r#"<text x="{:.1}" y="{:.1}" font-size="10" text-anchor="end">{}</text>"#,
            ML - 4.0,
            MT + (na as f64 - i as f64 - 0.5) * gh + 3.0,
            fmt(*v)
        );
    }
    let _ = write!(
        s,
        r#"<text x="{:.0}" y="{:.0}" font-size="12" text-anchor="middle">{}</text><text x="14" y="{:.0}" font-size="12" text-anchor="middle" transform="rotate(-90 14 {:.0})">{}</text></svg>"#,
        (ML + W - MR) / 2.0,
        H - 12.0,
        esc(&sb.path),
        (MT + H - MB) / 2.0,
        (MT + H - MB) / 2.0,
        esc(&sa.path)
    );
    Some(s)
}

/// The report page.
pub fn report_html(r: &Report) -> String {
    let mut s = String::new();
    let _ = write!(
        s,
        r#"<!DOCTYPE html><html lang="en"><head><meta charset="utf-8"><title>{}</title><style>
body{{font-family:sans-serif;margin:24px;color:#222}} table{{border-collapse:collapse}} td,th{{border:1px solid #ccc;padding:4px 8px;text-align:right}}
th{{background:#f2f2f2}} td.l{{text-align:left}} .pass{{color:#176617;font-weight:bold}} .fail{{color:#b00;font-weight:bold}} .na{{color:#777}}
section{{margin-top:28px}} svg{{border:1px solid #eee;margin:4px}}</style></head><body>"#,
        esc(&r.study.title)
    );
    let verdict = if r.study.requirements == Default::default() {
        r#"<span class="na">no requirements given: margins reported only</span>"#.to_string()
    } else if r.pass {
        r#"<span class="pass">all required margins pass</span>"#.to_string()
    } else {
        r#"<span class="fail">required margins fail</span>"#.to_string()
    };
    let _ = write!(
        s,
        "<h1>{}</h1><p>{} points, {} speeds from {} to {} rad/s, operating speed {} rad/s: {}</p>",
        esc(&r.study.title),
        r.points.len(),
        r.study.speeds_rad_s.len(),
        fmt(r.study.speeds_rad_s[0]),
        fmt(*r.study.speeds_rad_s.last().unwrap()),
        fmt(r.study.operating_rad_s),
        verdict
    );
    s.push_str(r#"<h2>Margins at the operating speed</h2><table id="margins"><tr><th>point</th><th>least decay rate [1/s]</th><th>weakest mode</th><th>least damping ratio</th><th>instability threshold [rad/s]</th><th>threshold / operating</th><th>closed loop: least decay [1/s] (sampled)</th><th>requirements</th></tr>"#);
    for p in &r.points {
        let m = &p.margins;
        let checks = if m.checks.is_empty() {
            r#"<span class="na">-</span>"#.to_string()
        } else {
            m.checks
                .iter()
                .map(|(n, req, act, ok)| {
                    format!(
                        r#"<span class="{}">{} {n}: {} (required {})</span>"#,
                        if *ok { "pass" } else { "fail" },
                        if *ok { "PASS" } else { "FAIL" },
                        fmt(*act),
                        fmt(*req)
                    )
                })
                .collect::<Vec<_>>()
                .join("<br>")
        };
        let _ = write!(
            s,
            r#"<tr><td class="l">{}</td><td>{:.4e}</td><td class="l">{}</td><td>{:.4e}</td><td>{}</td><td>{}</td><td class="l">{}</td><td class="l">{}</td></tr>"#,
            esc(&p.label),
            m.min_decay_rate_1_s,
            esc(&m.weakest_mode),
            m.min_damping_ratio,
            m.threshold_rad_s
                .map(|t| format!("{t:.6}"))
                .unwrap_or_else(|| "none in range".into()),
            m.threshold_ratio
                .map(|t| format!("{t:.4}"))
                .unwrap_or_else(|| "-".into()),
            m.closed_loop
                .as_ref()
                .map(|c| format!(
                    "{:.4e} ({:.4e}), {}",
                    c.min_decay_rate_1_s,
                    c.sampled_min_decay_rate_1_s,
                    esc(&c.weakest_mode)
                ))
                .unwrap_or_else(|| "-".into()),
            checks
        );
    }
    s.push_str("</table>");
    if let Some(map) = stability_map_svg(r) {
        let _ = write!(s, "<section><h2>Stability map</h2>{map}</section>");
    }
    const MAX_PLOTTED: usize = 24;
    for p in r.points.iter().take(MAX_PLOTTED) {
        let _ = write!(s, "<section><h2>{}</h2>", esc(&p.label));
        let crit: Vec<String> = p
            .undamped_critical
            .iter()
            .map(|(k, kind, w)| format!("{w:.4} rad/s ({kind:?}, order {k})"))
            .collect();
        let thr: Vec<String> = p
            .campbell
            .thresholds
            .iter()
            .map(|t| {
                format!(
                    "{:.6} rad/s ({})",
                    t.speed_rad_s,
                    if t.becomes_unstable() {
                        "becomes unstable"
                    } else {
                        "becomes stable"
                    }
                )
            })
            .collect();
        let _ = write!(
            s,
            "<p>Undamped critical speeds: {}. Instability thresholds: {}.</p>",
            if crit.is_empty() {
                "none in range".into()
            } else {
                crit.join(", ")
            },
            if thr.is_empty() {
                "none in range".into()
            } else {
                thr.join(", ")
            }
        );
        s.push_str(&campbell_svg(p));
        s.push_str(&decay_svg(p));
        if let Some(cl) = &p.closed_loop {
            let thr: Vec<String> = cl
                .thresholds
                .iter()
                .map(|t| {
                    format!(
                        "{:.6} rad/s ({}, {})",
                        t.speed_rad_s,
                        if t.sampled { "sampled" } else { "continuous" },
                        if t.becomes_unstable {
                            "becomes unstable"
                        } else {
                            "becomes stable"
                        }
                    )
                })
                .collect();
            let eff: Vec<String> = cl
                .effective_damping
                .iter()
                .map(|(n, lat, _)| format!("{} synthesizes {:.6} N s/m non-rotating", esc(n), lat))
                .collect();
            let _ = write!(
                s,
                "<p>Closed loop over the range: least decay rate {} (continuous), {} (sampled); thresholds: {}. {}.</p>",
                fmt_at(Some(cl.least_continuous)),
                fmt_at(cl.least_sampled),
                if thr.is_empty() {
                    "none in range".into()
                } else {
                    thr.join(", ")
                },
                eff.join("; ")
            );
            if let Some(svg) = closed_decay_svg(p) {
                s.push_str(&svg);
            }
        }
        s.push_str("</section>");
    }
    if r.points.len() > MAX_PLOTTED {
        let _ = write!(s, "<p>Plots are shown for the first {MAX_PLOTTED} points; every point is in report.json and modes.csv.</p>");
    }
    s.push_str("</body></html>\n");
    s
}
