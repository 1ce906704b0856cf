//! The study report: `index.html`, interactive diagrams drawn by plotly.js (written once into
//! the report folder, so the folder works offline), and static SVG figures for print
//! (`figures/`). What a diagram shows (the frequency range of interest, the focus of the decay
//! axis, which branches are heavily damped, one diagram per distinct plant) is decided once for
//! both ([`View`], [`plant_groups`]).

use super::style::{grid_decimals, percent, plain, ratio_text, sig, threshold_text};
use super::view::esc;
use crate::study::{branch_label, grid_bracket, PointResult, Report};
use serde_json::{json, Value};
use std::fmt::Write;
use std::path::Path;

pub(crate) use super::view::frequency_max;
pub use super::view::{plant_groups, BranchView, View, HEAVY_ZETA, MAX_PLANTS};

/// The plotly.js bundle the report folder carries (plotly.js-cartesian-dist-min, MIT licence in
/// `assets/plotly/LICENSE`).
pub const PLOTLY_FILE: &str = "plotly-cartesian.min.js";
pub(crate) const PLOTLY_JS: &str = include_str!("../../assets/plotly/plotly-cartesian.min.js");

/// Whether the folder `dir` lacks this build's plotly.js bundle ([`PLOTLY_FILE`]): absent, or
/// another version. A page's writer writes it then, and only then (once per folder).
pub(crate) fn plotly_bundle_missing(dir: &Path) -> bool {
    let bundle = dir.join(PLOTLY_FILE);
    let js = PLOTLY_JS.as_bytes();
    let there = std::fs::metadata(&bundle).is_ok_and(|m| m.len() == js.len() as u64)
        && std::fs::read(&bundle).is_ok_and(|b| b == js);
    !there
}

const REPORT_JS: &str = include_str!("../../assets/report.js");

/// `v` to 7 significant digits (the diagrams' data; report.json keeps every digit).
fn r7(v: f64) -> Value {
    if !v.is_finite() {
        return Value::Null;
    }
    json!(super::number::round_digits(v, 6))
}

fn r7s(v: impl IntoIterator<Item = f64>) -> Value {
    Value::Array(v.into_iter().map(r7).collect())
}

/// The title of a plant group: the point's label, or the swept values its points share.
fn group_title(r: &Report, g: &[usize]) -> String {
    if r.uncertainty.is_some() {
        return "The base design".into();
    }
    if g.len() == 1 {
        return r.points[g[0]].label.clone();
    }
    let p0 = &r.points[g[0]];
    let shared: Vec<String> = p0
        .params
        .iter()
        .filter(|(k, v)| {
            g.iter()
                .all(|&i| r.points[i].params.iter().any(|(k2, v2)| k2 == k && v2 == v))
        })
        .map(|(k, v)| format!("{k}={}", plain(*v)))
        .collect();
    if shared.is_empty() {
        format!(
            "plant of {} points (the swept parameters leave it unchanged)",
            g.len()
        )
    } else {
        format!("{} ({} points)", shared.join(", "), g.len())
    }
}

/// The short label of a threshold on a plot: its speed (`16.1616`), or the bracket
/// (`15.8–16.2`) of one the grid only brackets.
fn threshold_label(w: f64, br: Option<[f64; 2]>) -> String {
    match br {
        None => sig(w, 6),
        Some([a, b]) if a == b => format!("≤ {}", plain(a)),
        Some([a, b]) => {
            let d = grid_decimals(b - a);
            format!("{a:.d$}–{b:.d$}")
        }
    }
}

/// A threshold on a plot: its speed or grid bracket, the short label and the whole text.
fn threshold_json(ws: &[f64], w: f64, resolved: bool, how: &str) -> Value {
    let br = grid_bracket(ws, w, resolved);
    json!({
        "w": r7(w),
        "bracket": br.map(|[a, b]| json!([r7(a), r7(b)])),
        "label": threshold_label(w, br),
        "text": format!("{} ({how})", threshold_text(w, br)),
    })
}

fn turn(up: bool) -> &'static str {
    if up {
        "becomes unstable"
    } else {
        "becomes stable"
    }
}

/// The diagram data of one plant (the first point of its group stands for it).
fn plant_data(r: &Report, g: &[usize], f_max: f64) -> Value {
    let p = &r.points[g[0]];
    let c = &p.campbell;
    let ws = &c.speeds_rad_s;
    let view = View::of_campbell(c, f_max);
    let traces: Vec<Value> = c
        .branches
        .iter()
        .zip(&view.branches)
        .map(|(b, v)| {
            json!({
                "id": b.id, "kind": b.kind.name(), "dir": b.direction.name(),
                "w": r7s(b.speed_index.iter().map(|&i| ws[i])),
                "f": r7s(b.frequency_rad_s.iter().copied()),
                "d": r7s(b.decay_rate_1_s.iter().copied()),
                "heavy": !v.focus, "inband": v.in_band,
            })
        })
        .collect();
    let critical: Vec<Value> = c
        .critical
        .iter()
        .map(|cr| {
            let mode = c
                .branches
                .iter()
                .find(|b| b.id == cr.branch)
                .map(|b| branch_label(b.kind, b.direction))
                .unwrap_or_default();
            let sep = p
                .margins
                .separation
                .iter()
                .find(|s| s.speed_rad_s == cr.speed_rad_s);
            let mut text = format!(
                "critical speed {} rad/s (order {}): {mode}",
                sig(cr.speed_rad_s, 6),
                plain(cr.order().unwrap_or(f64::NAN))
            );
            if let Some(s) = sep {
                let _ = write!(
                    text,
                    "<br>damping ratio {}, amplification factor {}<br>separation margin {} %{}",
                    sig(s.damping_ratio, 3),
                    s.amplification_factor
                        .map(|a| sig(a, 3))
                        .unwrap_or_else(|| "unbounded".into()),
                    sig(s.margin_percent, 3),
                    s.required_percent
                        .map(|q| format!(" (required {} %)", sig(q, 3)))
                        .unwrap_or_default()
                );
            }
            json!({"w": r7(cr.speed_rad_s), "f": r7(cr.frequency_rad_s), "text": text})
        })
        .collect();
    let thresholds: Vec<Value> = c
        .thresholds
        .iter()
        .map(|t| threshold_json(ws, t.speed_rad_s, t.resolved, turn(t.becomes_unstable())))
        .collect();
    let closed: Vec<Value> = g
        .iter()
        .filter_map(|&i| {
            let q = &r.points[i];
            q.closed_loop
                .as_ref()
                .map(|cl| closed_data(&q.label, cl, ws, f_max))
        })
        .collect();
    json!({
        "title": group_title(r, g),
        "points": g.iter().map(|&i| r.points[i].label.clone()).collect::<Vec<_>>(),
        "campbell": {
            "traces": traces, "critical": critical, "thresholds": thresholds,
            "decay_range": r7s(view.decay_range),
        },
        "closed": closed,
        "shapes": (!p.shapes.is_empty()).then(|| json!({
            "bodies": p.shapes[0].bodies,
            "modes": p.shapes.iter().map(|m| json!({
                "name": format!("{} at {} rad/s", m.mode, sig(m.frequency_rad_s.abs(), 4)),
                "z": r7s(m.lateral.iter().copied()),
            })).collect::<Vec<_>>(),
        })),
    })
}

fn closed_data(label: &str, cl: &crate::study::ClosedLoopRange, ws: &[f64], f_max: f64) -> Value {
    let cont = &cl.campbell.continuous;
    let sampled = cl.campbell.sampled.as_ref();
    let none: &[crate::analysis::campbell::Branch] = &[];
    let sb = sampled.map_or(none, |c| c.branches.as_slice());
    // the focus of both loops together
    let view = View::of(
        sb.iter()
            .chain(&cont.branches)
            .map(|b| (b.frequency_rad_s.as_slice(), b.decay_rate_1_s.as_slice())),
        f_max,
    );
    let ns = sb.len();
    let trace = |k: usize, b: &crate::analysis::campbell::Branch| {
        json!({
            "id": b.id, "kind": b.kind.name(), "dir": b.direction.name(),
            "w": r7s(b.speed_index.iter().map(|&i| ws[i])),
            "f": r7s(b.frequency_rad_s.iter().copied()),
            "d": r7s(b.decay_rate_1_s.iter().copied()),
            "heavy": !view.branches[k].focus, "inband": view.branches[k].in_band,
        })
    };
    let sampled_traces: Vec<Value> = sb.iter().enumerate().map(|(k, b)| trace(k, b)).collect();
    let traces: Vec<Value> = cont
        .branches
        .iter()
        .enumerate()
        .map(|(k, b)| trace(ns + k, b))
        .collect();
    let thresholds: Vec<Value> = [
        (crate::control::Loop::Continuous, Some(cont)),
        (crate::control::Loop::Sampled, sampled),
    ]
    .into_iter()
    .flat_map(|(of, c)| {
        c.into_iter()
            .flat_map(move |c| c.thresholds.iter().map(move |t| (of, t)))
    })
    .map(|(of, t)| {
        let how = format!("{}, {}", of.name(), turn(t.becomes_unstable()));
        threshold_json(ws, t.speed_rad_s, t.resolved, &how)
    })
    .collect();
    json!({
        "title": label, "traces": traces, "sampled_traces": sampled_traces,
        "thresholds": thresholds, "decay_range": r7s(view.decay_range),
    })
}

/// The stability map over two swept parameters: least decay rate at the operating speed, on a
/// colour scale symmetric about zero (asinh of the rate over its median magnitude, so rates of
/// different orders of magnitude stay apart), each cell with its value.
fn map_data(r: &Report) -> Option<Value> {
    if r.study.sweeps.len() != 2 {
        return None;
    }
    let (sa, sb) = (&r.study.sweeps[0], &r.study.sweeps[1]);
    let nb = sb.values.len();
    let mut mags: Vec<f64> = r
        .points
        .iter()
        .map(|p| p.margins.min_decay_rate_1_s.abs())
        .filter(|x| *x > 0.0 && x.is_finite())
        .collect();
    mags.sort_by(|a, b| a.total_cmp(b));
    let dref = crate::numerics::stats::percentile(&mags, 0.5);
    let dref = if dref.is_finite() && dref > 0.0 {
        dref
    } else {
        1.0
    };
    let z = |d: f64| (d / dref).asinh();
    let mut zg = vec![vec![Value::Null; nb]; sa.values.len()];
    let mut text = vec![vec![Value::Null; nb]; sa.values.len()];
    let mut labels = vec![vec![Value::Null; nb]; sa.values.len()];
    let mut zabs = 1e-9_f64;
    for p in &r.points {
        let (ia, ib) = (p.index / nb, p.index % nb);
        let d = p.margins.min_decay_rate_1_s;
        if ia < zg.len() {
            zg[ia][ib] = r7(z(d));
            zabs = zabs.max(z(d).abs());
            text[ia][ib] = json!(sig(d, 3));
            labels[ia][ib] = json!(p.label);
        }
    }
    // ticks at the real rates 0, ±dref·10^k
    let (mut tv, mut tt) = (vec![json!(0.0)], vec![json!("0")]);
    let mut v = dref;
    while z(v) <= zabs * 1.0001 {
        for s in [1.0, -1.0] {
            tv.push(r7(z(s * v)));
            tt.push(json!(sig(s * v, 2)));
        }
        v *= 10.0;
    }
    Some(json!({
        "x": sb.values.iter().map(|v| sig(*v, 4)).collect::<Vec<_>>(),
        "y": sa.values.iter().map(|v| sig(*v, 4)).collect::<Vec<_>>(),
        "x_title": sb.path, "y_title": sa.path,
        "z": zg, "text": text, "labels": labels,
        "zabs": r7(zabs), "dref": sig(dref, 2), "tickvals": tv, "ticktext": tt,
    }))
}

/// All the data the page's script draws.
fn report_data(r: &Report, groups: &[Vec<usize>]) -> Value {
    let f_max = frequency_max(r);
    let ws = &r.study.speeds_rad_s;
    // colour scale of the log decrement: the API 684 criterion where required, else 1
    let ld = r.study.requirements.min_log_decrement.unwrap_or(0.1);
    json!({
        "title": r.study.title,
        "operating": r7(r.study.operating_rad_s),
        "operating_range": r7s(r.study.operating_range_rad_s),
        "speed_range": r7s([ws[0], *ws.last().unwrap_or(&ws[0])]),
        "frequency_max": r7(f_max),
        "orders": r.study.orders,
        "logdec_colour_max": r7((10.0 * ld).max(0.5)),
        "plants": groups.iter().map(|g| plant_data(r, g, f_max)).collect::<Vec<_>>(),
        "map": map_data(r),
        "histograms": uncertainty_data(r),
    })
}

/// A margin value as printed: to 4 significant digits.
fn num(v: f64) -> String {
    sig(v, 4).replacen('-', "\u{2212}", 1)
}

fn margins_table(r: &Report) -> String {
    // an uncertainty study: the base design and the worst samples (all are in samples.csv)
    let shown = r.listed_points();
    let heading = if r.uncertainty.is_some() {
        "Margins of the base design and of the worst samples"
    } else {
        "Margins"
    };
    let mut s = format!(
        r#"<h2>{heading}</h2><table id="margins"><tr><th>point</th><th>least decay rate at the operating speed [1/s]</th><th>weakest mode</th><th>least damping ratio</th><th>least log decrement over the operating range</th><th>lowest instability threshold</th><th>threshold / operating</th><th>synchronous critical speeds: separation margin</th><th>closed loop: least decay [1/s] (sampled)</th><th>requirements</th></tr>"#,
    );
    for p in shown {
        let m = &p.margins;
        let checks = if m.checks.is_empty() {
            r#"<span class="na">-</span>"#.to_string()
        } else {
            m.checks
                .iter()
                .map(|(n, req, act, ok)| {
                    let note = if n == "min_threshold_ratio" {
                        m.threshold_bracket_rad_s
                            .filter(|_| m.threshold_rad_s.is_some())
                            .map(|[a, b]| {
                                let d = grid_decimals(b - a);
                                format!(
                                    " — decided on a threshold the grid only brackets, at its lower end {a:.d$} rad/s"
                                )
                            })
                            .unwrap_or_default()
                    } else {
                        String::new()
                    };
                    format!(
                        r#"<span class="{}">{} {n}: {} (required {}){note}</span>"#,
                        if *ok { "pass" } else { "fail" },
                        if *ok { "PASS" } else { "FAIL" },
                        num(*act),
                        num(*req)
                    )
                })
                .collect::<Vec<_>>()
                .join("<br>")
        };
        let threshold = m
            .threshold_rad_s
            .map(|t| esc(&threshold_text(t, m.threshold_bracket_rad_s)))
            .unwrap_or_else(|| "none in range".into());
        let ratio = ratio_text(
            m.threshold_ratio,
            m.threshold_bracket_rad_s,
            r.study.operating_rad_s,
        );
        let ld = m
            .min_log_decrement
            .as_ref()
            .map(|(d, mode, w)| format!("{} ({}, {} rad/s)", num(*d), esc(mode), sig(*w, 5)))
            .unwrap_or_else(|| "-".into());
        let sep = if m.separation.is_empty() {
            "none in range".to_string()
        } else {
            m.separation
                .iter()
                .map(|s| {
                    format!(
                        "{} rad/s: {} %{}",
                        sig(s.speed_rad_s, 5),
                        num(s.margin_percent),
                        s.required_percent
                            .map(|q| format!(" (required {} %)", sig(q, 3)))
                            .unwrap_or_default()
                    )
                })
                .collect::<Vec<_>>()
                .join("<br>")
        };
        let cl = m
            .closed_loop
            .as_ref()
            .map(|c| {
                format!(
                    "{} ({}), {}",
                    num(c.min_decay_rate_1_s),
                    num(c.sampled_min_decay_rate_1_s),
                    esc(&c.weakest_mode)
                )
            })
            .unwrap_or_else(|| "-".into());
        let _ = write!(
            s,
            r#"<tr><td class="l">{}</td><td>{}</td><td class="l">{}</td><td>{}</td><td class="l">{ld}</td><td class="l">{threshold}</td><td>{ratio}</td><td class="l">{sep}</td><td class="l">{cl}</td><td class="l">{checks}</td></tr>"#,
            esc(&p.label),
            num(m.min_decay_rate_1_s),
            esc(&m.weakest_mode),
            num(m.min_damping_ratio),
        );
    }
    s.push_str("</table>");
    s
}

/// The table of the listed points' spin-ups (empty for a study without them): each peak with
/// its spin speed and time, the speeds reached and where a run stopped early.
fn spin_up_table(r: &Report) -> String {
    let shown: Vec<_> = r
        .listed_points()
        .into_iter()
        .filter(|p| p.spin_up.is_some())
        .collect();
    if shown.is_empty() {
        return String::new();
    }
    let mut s = String::from(
        r#"<h2>Spin-up</h2><p class="note">Each point spun up in the nonlinear closed loop (the run of <code>freerotor simulate</code>): the largest value of each quantity on the way, with the spin speed and the time at which it happened.</p><table id="spin-up"><tr><th>point</th><th>spin speed [rad/s]</th><th>relative whirl [m]</th><th>relative tilt [rad]</th><th>carrier tilt [rad]</th><th>pointing error [rad]</th><th>actuator force norm [N]</th><th>run</th></tr>"#,
    );
    let peak = |p: &Option<crate::control::spin_up::Peak>| match p {
        Some(p) => format!(
            "{}<br>at {} rad/s, t = {} s",
            num(p.value),
            sig(p.speed_rad_s, 4),
            sig(p.t_s, 4)
        ),
        None => "-".into(),
    };
    for p in shown {
        let Some(su) = &p.spin_up else { continue };
        let m = &su.summary;
        let forces = if m.force_norm_n.is_empty() {
            "-".to_string()
        } else {
            m.force_norm_n
                .iter()
                .map(|f| format!("{}: {}", esc(&f.name), peak(&Some(f.peak))))
                .collect::<Vec<_>>()
                .join("<br>")
        };
        let run = match &su.stopped {
            Some((t, why)) => format!(
                r#"<span class="fail">stopped at t = {} s: {}</span>"#,
                sig(*t, 4),
                esc(why)
            ),
            None => "ran its duration".into(),
        };
        let _ = write!(
            s,
            r#"<tr><td class="l">{}</td><td>{} → {}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td class="l">{forces}</td><td class="l">{run}</td></tr>"#,
            esc(&p.label),
            sig(m.initial_speed_rad_s, 4),
            sig(m.final_speed_rad_s, 4),
            peak(&m.relative_lateral_m),
            peak(&m.relative_tilt_rad),
            peak(&m.carrier_tilt_rad),
            peak(&m.pointing_error_rad),
        );
    }
    s.push_str("</table>");
    s
}

/// The uncertainty section of the page: the parameters, the probabilities of meeting the
/// margins, the histograms, the worst samples and the sensitivities.
fn uncertainty_section(r: &Report) -> String {
    let (Some(u), Some(sum)) = (&r.study.uncertainty, &r.uncertainty) else {
        return String::new();
    };
    let mut s = String::new();
    let _ = write!(
        s,
        r#"<section><h2>Uncertainty: {} samples (seed {})</h2><table id="parameters"><tr><th>parameter</th><th>distribution</th></tr>"#,
        sum.samples, u.seed
    );
    for p in &u.parameters {
        let _ = write!(
            s,
            r#"<tr><td class="l"><code>{}</code></td><td class="l">{}{}</td></tr>"#,
            esc(&p.path),
            esc(&p.distribution.describe()),
            if p.scale {
                ", a factor on each field's base value"
            } else {
                ""
            }
        );
    }
    let _ = write!(
        s,
        r#"</table><p>Probability of meeting each requirement over the samples, with its {} confidence interval (Wilson's score interval){}:</p><table id="probabilities"><tr><th>requirement</th><th>samples meeting it</th><th>probability</th><th>confidence interval</th></tr>"#,
        percent(sum.confidence),
        u.required_probability
            .map(|q| format!("; required: every requirement met with a probability of at least {} (the interval's lower end)", percent(q)))
            .unwrap_or_default()
    );
    for p in &sum.probabilities {
        let _ = write!(
            s,
            r#"<tr><td class="l">{}</td><td>{} of {}</td><td>{}</td><td>{} – {}</td></tr>"#,
            if p.requirement == "all" {
                "every requirement".to_string()
            } else {
                esc(&p.requirement)
            },
            p.met,
            p.samples,
            percent(p.probability),
            percent(p.interval[0]),
            percent(p.interval[1])
        );
    }
    s.push_str("</table>");
    let spread = |name: &str, unit: &str, x: &Option<crate::study::uncertainty::Spread>| {
        x.as_ref()
            .map(|d| {
                let [p5, p50, p95] = d.percentiles_5_50_95;
                format!(
                    "{name}: mean {} {unit}, standard deviation {}, 5 % / 50 % / 95 % percentiles {} / {} / {}, range {} to {} ({} samples).",
                    num(d.mean),
                    sig(d.sd, 3),
                    num(p5),
                    num(p50),
                    num(p95),
                    num(d.min),
                    num(d.max),
                    d.count
                )
            })
            .unwrap_or_default()
    };
    let _ = write!(
        s,
        r#"<p class="note">{} {}{}</p><div class="row"><div class="plot histogram" id="hist-decay"></div><div class="plot histogram" id="hist-threshold"></div></div><p class="print"><img src="figures/histogram_least_decay.svg" alt="histogram of the least decay rate"><img src="figures/histogram_threshold.svg" alt="histogram of the threshold"></p>"#,
        spread(
            "Least decay rate at the operating speed",
            "1/s",
            &sum.least_decay_rate_1_s
        ),
        spread(
            "Lowest instability threshold",
            "rad/s",
            &sum.threshold_rad_s
        ),
        if sum.without_threshold > 0 {
            format!(
                " {} samples have no instability threshold in the speed range.",
                sum.without_threshold
            )
        } else {
            String::new()
        }
    );
    if !sum.worst.is_empty() {
        s.push_str(r#"<h3>Worst samples</h3><p class="note">Each re-runs on its own: <code>freerotor report worst/sample_NNNNN.study.toml</code> (the study of that one design), or <code>freerotor modes worst/sample_NNNNN.toml</code>.</p><table id="worst"><tr><th>sample</th><th>parameters</th><th>least decay rate [1/s]</th><th>threshold [rad/s]</th><th>fails</th><th>configuration</th></tr>"#);
        for w in &sum.worst {
            let params = w
                .params
                .iter()
                .map(|(k, v)| format!("{}&nbsp;=&nbsp;{}", esc(k), sig(*v, 6)))
                .collect::<Vec<_>>()
                .join("<br>");
            let _ = write!(
                s,
                r#"<tr><td>{}</td><td class="l">{params}</td><td>{}</td><td>{}</td><td class="l">{}</td><td class="l">{}</td></tr>"#,
                w.index,
                num(w.min_decay_rate_1_s),
                w.threshold_rad_s
                    .map(|t| sig(t, 6))
                    .unwrap_or_else(|| "none in range".into()),
                if w.fails.is_empty() {
                    "-".to_string()
                } else {
                    esc(&w.fails.join(", "))
                },
                w.config
                    .as_ref()
                    .map(|c| format!(r#"<a href="{0}">{0}</a>"#, esc(c)))
                    .unwrap_or_default()
            );
        }
        s.push_str("</table>");
    }
    s.push_str(r#"<h3>Sensitivities</h3><p class="note">Spearman's rank correlation of each parameter with the margins over the samples (±1: the margin follows the parameter monotonically; near 0, within about ±2/√n, no influence seen).</p><table id="sensitivities"><tr><th>parameter</th><th>least decay rate</th><th>instability threshold</th></tr>"#);
    let rho = |x: Option<f64>| x.map(num).unwrap_or_else(|| "-".into());
    for t in &sum.sensitivities {
        let _ = write!(
            s,
            r#"<tr><td class="l"><code>{}</code></td><td>{}</td><td>{}</td></tr>"#,
            esc(&t.path),
            rho(t.least_decay_rate),
            rho(t.threshold)
        );
    }
    s.push_str("</table></section>");
    s
}

/// The histograms the page draws.
fn uncertainty_data(r: &Report) -> Value {
    let Some(u) = &r.uncertainty else {
        return Value::Null;
    };
    let req = &r.study.requirements;
    let hist = |id: &str,
                title: String,
                x_title: &str,
                h: &crate::study::uncertainty::Histogram,
                required: Option<f64>| {
        json!({
            "id": id, "title": title, "x_title": x_title,
            "edges": r7s(h.edges.iter().copied()), "counts": h.counts,
            "required": required.map(r7),
        })
    };
    let mut v = Vec::new();
    if let Some(d) = &u.least_decay_rate_1_s {
        v.push(hist(
            "hist-decay",
            format!(
                "Least decay rate at {} rad/s",
                sig(r.study.operating_rad_s, 6)
            ),
            "least decay rate [1/s] (below 0: unstable)",
            &d.histogram,
            req.min_decay_rate_1_s,
        ));
    }
    if let Some(t) = &u.threshold_rad_s {
        v.push(hist(
            "hist-threshold",
            format!(
                "Instability threshold ({} of {} samples)",
                t.count, u.samples
            ),
            "lowest instability threshold [rad/s]",
            &t.histogram,
            req.min_threshold_ratio.map(|q| q * r.study.operating_rad_s),
        ));
    }
    json!(v)
}

/// The page (`index.html`); it loads [`PLOTLY_FILE`] from its folder.
pub(crate) fn report_html(r: &Report) -> String {
    let groups = plant_groups(r);
    let f_max = frequency_max(r);
    let mut s = String::new();
    let _ = write!(
        s,
        r#"<!DOCTYPE html><html lang="en"><head><meta charset="utf-8"><title>{}</title><style>
body{{font-family:sans-serif;margin:24px;color:#222;max-width:1500px}} table{{border-collapse:collapse;font-size:13px}} td,th{{border:1px solid #ccc;padding:4px 8px;text-align:right;vertical-align:top}}
th{{background:#f2f2f2}} td.l{{text-align:left}} .pass{{color:#176617;font-weight:bold}} .fail{{color:#b00;font-weight:bold}} .na{{color:#777}}
section{{margin-top:28px}} .row{{display:flex;flex-wrap:wrap;gap:8px}} .plot{{width:700px;min-height:300px}} .note{{color:#555;font-size:13px}}
@media print{{.plot,.controls{{display:none}} .print{{display:block}}}} .print{{display:none}}</style>
<script src="{PLOTLY_FILE}"></script></head><body>"#,
        esc(&r.study.title)
    );
    let verdict = if r.study.requirements == Default::default() {
        r#"<span class="na">no requirements given: margins reported only</span>"#.to_string()
    } else if let (Some(u), Some(all)) = (
        &r.study.uncertainty,
        r.uncertainty.as_ref().and_then(|x| x.probabilities.first()),
    ) {
        let what = match u.required_probability {
            Some(q) => format!(
                "every requirement met with probability {} (interval {} – {}; required at least {})",
                percent(all.probability),
                percent(all.interval[0]),
                percent(all.interval[1]),
                percent(q)
            ),
            None => format!(
                "{} of {} samples meet every requirement",
                all.met, all.samples
            ),
        };
        format!(
            r#"<span class="{}">{what}</span>"#,
            if r.pass { "pass" } else { "fail" }
        )
    } else if r.pass {
        r#"<span class="pass">all required margins pass</span>"#.to_string()
    } else {
        r#"<span class="fail">required margins fail</span>"#.to_string()
    };
    let ws = &r.study.speeds_rad_s;
    let [lo, hi] = r.study.operating_range_rad_s;
    let range = if hi > lo {
        format!(
            ", operating range {}–{} rad/s (shaded)",
            plain(lo),
            plain(hi)
        )
    } else {
        String::new()
    };
    let _ =
        write!(
        s,
        "<h1>{}</h1><p>{}, {} speeds from {} to {} rad/s, operating speed {} rad/s{range}: {}</p>",
        esc(&r.study.title),
        if r.uncertainty.is_some() {
            format!(
                "The base design and {} random samples of it",
                r.points.len() - 1
            )
        } else {
            format!("{} points ({} distinct plants)", r.points.len(), groups.len())
        },
        ws.len(),
        plain(ws[0]),
        plain(*ws.last().unwrap()),
        plain(r.study.operating_rad_s),
        verdict
    );
    s.push_str(&uncertainty_section(r));
    s.push_str(&margins_table(r));
    s.push_str(&spin_up_table(r));
    let _ = write!(
        s,
        r#"<p class="controls">Colour the branches by <select id="colour-by"><option value="kind">mode kind</option><option value="logdec">log decrement</option></select>. Hover a branch for its values; drag to zoom, double-click to reset; click a legend entry to hide or show that kind of mode. Campbell diagrams show whirl speeds up to {} rad/s (the frequency range of interest); the decay-rate axis is focused on the modes near neutral, heavily damped modes (damping ratio above {HEAVY_ZETA} at every speed) and modes above the frequency range are drawn apart on a log scale. Static SVG figures for print are in <code>figures/</code>.</p>"#,
        sig(f_max, 4)
    );
    if r.study.sweeps.len() == 2 {
        s.push_str(r#"<section><h2>Stability map</h2><div class="plot" id="stability-map"></div></section>"#);
    }
    for (g, members) in groups.iter().enumerate() {
        let p = &r.points[members[0]];
        let c = &p.campbell;
        let crit: Vec<String> = p
            .undamped_critical
            .iter()
            .map(|(k, kind, w)| {
                format!(
                    "{} rad/s ({}, order {})",
                    sig(*w, 6),
                    kind.name(),
                    plain(*k)
                )
            })
            .collect();
        let thr: Vec<String> = c
            .thresholds
            .iter()
            .map(|t| {
                format!(
                    "{} ({})",
                    threshold_text(t.speed_rad_s, grid_bracket(ws, t.speed_rad_s, t.resolved)),
                    turn(t.becomes_unstable())
                )
            })
            .collect();
        let shapes = if p.shapes.is_empty() {
            String::new()
        } else {
            format!(r#"<div class="plot shapes" id="shapes-{g}"></div>"#)
        };
        let view = View::of_campbell(c, f_max);
        let hidden = view.branches.iter().filter(|b| !b.in_band).count();
        let heavy = view
            .branches
            .iter()
            .filter(|b| b.in_band && !b.focus)
            .count();
        let _ = write!(
            s,
            r#"<section><h2>{}</h2><p>Undamped critical speeds: {}. Instability thresholds: {}.</p><p class="note">{} branches: {} in the frequency range ({} of them heavily damped, drawn grey), {} above {} rad/s (in the lower decay panel only).</p><div class="row"><div class="plot campbell" id="campbell-{g}"></div><div class="plot decay" id="decay-{g}"></div></div><div class="row"><div class="plot heavy" id="heavy-{g}"></div>{shapes}</div><p class="print"><img src="figures/campbell_{g}.svg" alt="Campbell diagram"><img src="figures/decay_{g}.svg" alt="decay rates"></p>"#,
            esc(&group_title(r, members)),
            if crit.is_empty() {
                "none in range".into()
            } else {
                crit.join(", ")
            },
            if thr.is_empty() {
                "none in range".into()
            } else {
                esc(&thr.join(", "))
            },
            c.branches.len(),
            c.branches.len() - hidden,
            heavy,
            hidden,
            sig(f_max, 4)
        );
        let closed: Vec<&PointResult> = members
            .iter()
            .map(|&i| &r.points[i])
            .filter(|q| q.closed_loop.is_some())
            .collect();
        if !closed.is_empty() {
            s.push_str(r#"<div class="row">"#);
            for (j, q) in closed.iter().enumerate() {
                let cl = q.closed_loop.as_ref().unwrap();
                let eff: Vec<String> = cl
                    .effective_damping
                    .iter()
                    .map(|(n, lat, _)| {
                        format!("{} synthesizes {} N s/m non-rotating", esc(n), sig(*lat, 6))
                    })
                    .collect();
                let at = |v: Option<(f64, f64)>| match v {
                    Some((d, w)) if d.is_finite() => {
                        format!("{} 1/s at {} rad/s", num(d), sig(w, 6))
                    }
                    _ => "none".into(),
                };
                let _ = write!(
                    s,
                    r#"<div style="width:700px"><p class="note">Closed loop of {}: least decay {} (continuous), {} (sampled); {}.</p><div class="plot closed" id="closed-{g}-{j}"></div></div>"#,
                    esc(&q.label),
                    at(Some(cl.least_continuous)),
                    at(cl.least_sampled),
                    eff.join("; ")
                );
            }
            s.push_str("</div>");
        }
        s.push_str("</section>");
    }
    let drawn: usize = groups.iter().map(|g| g.len()).sum();
    if r.uncertainty.is_some() {
        s.push_str("<p>The diagrams are of the base design; each sample keeps its margins, thresholds and critical speeds (report.json, samples.csv), and the worst re-run on their own with their diagrams.</p>");
    } else if drawn < r.points.len() {
        let _ = write!(
            s,
            "<p>Diagrams are drawn for the first {MAX_PLANTS} distinct plants ({drawn} of {} points); every point is in report.json and modes.csv.</p>",
            r.points.len()
        );
    }
    let data = report_data(r, &groups).to_string().replace("</", "<\\/");
    let _ = write!(
        s,
        "<script id=\"report-data\" type=\"application/json\">{data}</script>\n<script>\n{REPORT_JS}</script>\n</body></html>\n"
    );
    s
}

/// The files of the report page but the plotly.js bundle ([`PLOTLY_JS`], written once per
/// folder): `index.html` and the SVG figures, as (path in the folder, contents).
pub(crate) fn report_files(r: &Report) -> Vec<(String, Vec<u8>)> {
    let mut files = vec![("index.html".to_string(), report_html(r).into_bytes())];
    files.extend(super::figures::figures(r));
    files
}
