//! A design's report: `index.html` in `freerotor design`'s folder (plotly.js diagrams drawn from
//! the data embedded in the page: the design against its alternatives per speed, the
//! evaluations, the objective along each parameter near the optimum, the loop-sensitivity peaks
//! and their ISO 14839-3 zones) and the panels of the print figure `least_decay.svg`.
//!
//! Which alternatives are far off the design's axis ([`far_off`]) is decided once for the page
//! and the figure: such a series is drawn in a panel of every alternative, and in the design's
//! panel only as a legend entry naming its real range (on the page, a hidden trace: a click
//! shows it). No axis is clipped and no value is drawn
//! that is not in the data; a speed with no value (no moved mode) is a gap.

use super::html::{plotly_bundle_missing, PLOTLY_FILE, PLOTLY_JS};
use super::plot::{Panel, Series};
use super::style::{color, plain, sig};
use super::view::esc;
use crate::study::design::{Allowed, Design, DesignProblem, Evaluation, LoopDecay};
use serde_json::{json, Value};
use std::fmt::Write;
use std::path::Path;

const DESIGN_JS: &str = include_str!("../../assets/design.js");

/// A series is far off the design's axis when the design's range (with zero in it) would fill
/// less than this share of an axis that held both.
pub const FAR_OFF_SHARE: f64 = 0.2;

/// The least and greatest finite value of `v` (`None`: none is finite).
fn finite_range(v: &[f64]) -> Option<[f64; 2]> {
    v.iter()
        .copied()
        .filter(|x| x.is_finite())
        .fold(None, |r, x| match r {
            None => Some([x, x]),
            Some([a, b]) => Some([a.min(x), b.max(x)]),
        })
}

/// A series drawn apart from the focus of an axis.
#[derive(Clone, Debug, PartialEq)]
pub struct FarOff {
    /// Its index among the series given.
    pub index: usize,
    /// Its least and greatest finite value (values of the data).
    pub range: [f64; 2],
}

/// Which of `series` lie far off the axis of `focus`: those beside which the focus's range,
/// with zero in it, would fill less than [`FAR_OFF_SHARE`] of the axis. Non-finite values are
/// ignored (gaps); a focus with no finite value, or a single one at zero, keeps every series.
pub fn far_off(focus: &[f64], series: &[&[f64]]) -> Vec<FarOff> {
    let Some([a, b]) = finite_range(focus) else {
        return Vec::new();
    };
    let (lo, hi) = (a.min(0.0), b.max(0.0));
    let span = hi - lo;
    if span <= 0.0 {
        return Vec::new();
    }
    series
        .iter()
        .enumerate()
        .filter_map(|(i, s)| {
            let [c, d] = finite_range(s)?;
            let union = hi.max(d) - lo.min(c);
            (span < FAR_OFF_SHARE * union).then_some(FarOff {
                index: i,
                range: [c, d],
            })
        })
        .collect()
}

/// A loop's name as a legend shows it.
fn loop_label(name: &str) -> String {
    name.replace('_', " ")
}

/// The two kinds of least decay rate drawn per speed: (key, panel title, the loop's values).
type Pick = fn(&LoopDecay) -> &[f64];
const KINDS: [(&str, &str, Pick); 2] = [
    ("moved", "modes the design parameters move", |l| {
        &l.reached_1_s
    }),
    ("all", "every mode (below zero: unstable)", |l| &l.all_1_s),
];

/// The least-decay panels of a design, decided once for the page and the figure: per kind,
/// the design's panel and (where some alternative is far off) the panel of every alternative.
struct DecayPanels {
    /// Per panel: its kind (index into [`KINDS`]), whether it is the panel of every
    /// alternative, its letter, and the far-off series of its kind.
    panels: Vec<(usize, bool, char, Vec<FarOff>)>,
}

impl DecayPanels {
    fn of(d: &Design) -> Self {
        let loops = &d.comparison.loops;
        let far: Vec<Vec<FarOff>> = KINDS
            .iter()
            .map(|(_, _, pick)| {
                let Some((_, design)) = loops.first() else {
                    return Vec::new();
                };
                let all: Vec<&[f64]> = loops.iter().map(|(_, l)| pick(l)).collect();
                far_off(pick(design), &all)
            })
            .collect();
        let mut panels = Vec::new();
        let mut letter = b'a';
        for (k, f) in far.iter().enumerate() {
            panels.push((k, false, letter as char, f.clone()));
            letter += 1;
        }
        for (k, f) in far.iter().enumerate() {
            if !f.is_empty() {
                panels.push((k, true, letter as char, f.clone()));
                letter += 1;
            }
        }
        Self { panels }
    }

    /// The letter of the panel of every alternative of kind `k`.
    fn every_letter(&self, k: usize) -> char {
        self.panels
            .iter()
            .find(|p| p.0 == k && p.1)
            .map_or('?', |p| p.2)
    }

    /// The title of a panel.
    fn title(&self, p: &(usize, bool, char, Vec<FarOff>)) -> String {
        let (_, what, _) = KINDS[p.0];
        if p.1 {
            format!("({}) {what}: every alternative", p.2)
        } else {
            format!("({}) {what}", p.2)
        }
    }

    /// The legend label of loop `i` in panel `p`: with its real range where it is far off
    /// and drawn in the panel of every alternative instead.
    fn label(&self, d: &Design, p: &(usize, bool, char, Vec<FarOff>), i: usize) -> String {
        let name = loop_label(&d.comparison.loops[i].0);
        match p.3.iter().find(|f| f.index == i) {
            Some(f) if !p.1 => format!(
                "{name}: off this axis, {} to {} 1/s, in ({})",
                sig(f.range[0], 4),
                sig(f.range[1], 4),
                self.every_letter(p.0)
            ),
            _ => name,
        }
    }

    /// Whether loop `i` is drawn in panel `p` (not in the design's panel when far off).
    fn drawn(p: &(usize, bool, char, Vec<FarOff>), i: usize) -> bool {
        p.1 || !p.3.iter().any(|f| f.index == i)
    }
}

/// The panels of the print figure `least_decay.svg`: per speed, the least decay rate of the
/// design and of its alternatives (the moved modes, every mode), an alternative far off the
/// design's axis ([`far_off`]) in a panel of every alternative, its legend entry in the
/// design's panel naming its real range.
pub fn least_decay_panels(d: &Design) -> Vec<Panel> {
    let dp = DecayPanels::of(d);
    dp.panels
        .iter()
        .map(|p| Panel {
            title: dp.title(p),
            x_label: "spin speed [rad/s]".into(),
            y_label: "least decay rate [1/s]".into(),
            series: d
                .comparison
                .loops
                .iter()
                .enumerate()
                .map(|(i, (_, l))| Series {
                    label: dp.label(d, p, i),
                    x: if DecayPanels::drawn(p, i) {
                        d.speeds_rad_s.clone()
                    } else {
                        Vec::new()
                    },
                    y: if DecayPanels::drawn(p, i) {
                        KINDS[p.0].2(l).to_vec()
                    } else {
                        Vec::new()
                    },
                    dashed: i > 1,
                })
                .collect(),
        })
        .collect()
}

/// Numbers for the page's data: every digit (as design.json has them), `null` for a
/// non-finite one (a gap).
fn nums(v: impl IntoIterator<Item = f64>) -> Value {
    Value::Array(v.into_iter().map(Value::from).collect())
}

/// The CSS colour of palette entry `i`.
fn css(i: usize) -> String {
    let (r, g, b) = color(i);
    format!("rgb({r},{g},{b})")
}

/// A number as a table prints it: to 4 significant digits, `none` where there is none.
fn num(v: f64) -> String {
    if v.is_finite() {
        sig(v, 4).replacen('-', "\u{2212}", 1)
    } else {
        "none".into()
    }
}

/// A plot's layout: titles of the figure and the axes.
fn layout(title: &str, x: &str, y: &str, log_x: bool) -> Value {
    json!({
        "title": {"text": title, "font": {"size": 14}},
        "xaxis": {"title": {"text": x}, "type": if log_x { "log" } else { "linear" }},
        "yaxis": {"title": {"text": y}},
        "margin": {"l": 70, "r": 20, "t": 40, "b": 50},
        "legend": {"font": {"size": 11}},
        "hovermode": "closest",
    })
}

/// The least-decay plots of the page: the design's panel and the panel of every alternative.
fn decay_plots(d: &Design) -> Vec<Value> {
    let dp = DecayPanels::of(d);
    dp.panels
        .iter()
        .map(|p| {
            let (key, _, pick) = KINDS[p.0];
            let id = if p.1 {
                format!("decay-{key}-every")
            } else {
                format!("decay-{key}")
            };
            let traces: Vec<Value> = d
                .comparison
                .loops
                .iter()
                .enumerate()
                .map(|(i, (name, l))| {
                    // a far-off series is only in the legend of the design's panel (click to
                    // show it, and the axis takes it in)
                    let drawn = DecayPanels::drawn(p, i);
                    json!({
                        "type": "scatter", "mode": "lines+markers",
                        "name": dp.label(d, p, i),
                        "meta": name,
                        "visible": if drawn { json!(true) } else { json!("legendonly") },
                        "x": nums(d.speeds_rad_s.iter().copied()),
                        "y": nums(pick(l).iter().copied()),
                        "line": {"color": css(i), "width": if i == 0 { 2.5 } else { 1.5 },
                                 "dash": if i > 1 { "dash" } else { "solid" }},
                        "marker": {"size": 4},
                        "hovertemplate": format!("{}<br>speed %{{x:.5g}} rad/s<br>least decay rate %{{y:.5g}} 1/s<extra></extra>", loop_label(name)),
                    })
                })
                .collect();
            let mut lay = layout(
                &dp.title(p),
                "spin speed [rad/s]",
                "least decay rate [1/s]",
                false,
            );
            lay["shapes"] = json!([{"type": "line", "xref": "paper", "x0": 0, "x1": 1, "y0": 0, "y1": 0,
                                    "line": {"color": "#888", "width": 1}}]);
            let far: Vec<Value> = p
                .3
                .iter()
                .map(|f| json!({"series": d.comparison.loops[f.index].0, "range": nums(f.range)}))
                .collect();
            json!({"id": id, "traces": traces, "layout": lay,
                   "far_off": far, "every_alternative": p.1})
        })
        .collect()
}

/// Whether a parameter is searched on a log scale (its axis is logarithmic).
fn log_scale(a: &Allowed) -> bool {
    matches!(a, Allowed::Interval { log: true, .. })
}

/// The stages of the search in the order they come, each with its colour.
fn stages(d: &Design) -> Vec<String> {
    let mut v: Vec<String> = Vec::new();
    for e in &d.evaluations {
        if !v.contains(&e.stage) {
            v.push(e.stage.clone());
        }
    }
    v
}

/// The evaluations plots: the objective against each parameter, feasible and infeasible
/// apart, coloured by stage.
fn evaluation_plots(pb: &DesignProblem, d: &Design) -> Vec<Value> {
    let st = stages(d);
    pb.parameters
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let mut traces = Vec::new();
            for (k, s) in st.iter().enumerate() {
                for feasible in [true, false] {
                    let es: Vec<&Evaluation> = d
                        .evaluations
                        .iter()
                        .filter(|e| &e.stage == s && e.feasible() == feasible)
                        .collect();
                    if es.is_empty() {
                        continue;
                    }
                    traces.push(json!({
                        "type": "scatter", "mode": "markers",
                        "name": format!("{s} ({})", if feasible { "feasible" } else { "infeasible" }),
                        "legendgroup": s,
                        "meta": {"stage": s, "feasible": feasible},
                        "x": nums(es.iter().map(|e| e.values[i])),
                        "y": nums(es.iter().map(|e| e.least_decay_1_s)),
                        "marker": {"color": css(k), "size": 7,
                                   "symbol": if feasible { "circle" } else { "x-thin-open" },
                                   "line": {"color": css(k), "width": 1.5}},
                        "hovertemplate": format!("{s}, {}<br>{} = %{{x:.6g}}<br>objective %{{y:.5g}} 1/s<extra></extra>",
                            if feasible { "feasible" } else { "infeasible" }, esc(&p.path)),
                    }));
                }
            }
            traces.push(json!({
                "type": "scatter", "mode": "markers", "name": "the design",
                "x": nums([d.best.values[i]]), "y": nums([d.best.least_decay_1_s]),
                "marker": {"color": "black", "size": 13, "symbol": "star"},
            }));
            json!({
                "id": format!("evaluations-{i}"),
                "traces": traces,
                "layout": layout(
                    &format!("objective against {}", p.path),
                    &p.path,
                    "least decay rate of the moved modes [1/s]",
                    log_scale(&p.allowed),
                ),
            })
        })
        .collect()
}

/// The parameter-sensitivity plots: the objective along each continuous parameter about the
/// optimum (the evaluations of stage `sensitivity` with the others held), the 1 % and 5 %
/// intervals shaded.
fn sensitivity_plots(pb: &DesignProblem, d: &Design) -> Vec<Value> {
    let best = &d.best;
    d.sensitivity
        .iter()
        .filter_map(|s| {
            let i = pb.parameters.iter().position(|p| p.path == s.path)?;
            let mut pts: Vec<(f64, f64)> = d
                .evaluations
                .iter()
                .filter(|e| {
                    e.stage == "sensitivity"
                        && e.values
                            .iter()
                            .zip(&best.values)
                            .enumerate()
                            .all(|(j, (a, b))| j == i || a == b)
                })
                .map(|e| (e.values[i], e.least_decay_1_s))
                .chain([(best.values[i], best.least_decay_1_s)])
                .collect();
            pts.sort_by(|a, b| a.0.total_cmp(&b.0));
            let band = |r: [f64; 2], alpha: f64| {
                json!({"type": "rect", "xref": "x", "yref": "paper", "x0": r[0], "x1": r[1],
                       "y0": 0, "y1": 1, "fillcolor": format!("rgba(31,119,180,{alpha})"),
                       "line": {"width": 0}, "layer": "below"})
            };
            let mut lay = layout(
                &format!(
                    "{} = {}<br>the objective within 1 % over {} to {}, within 5 % over {} to {}",
                    s.path,
                    plain(s.shown),
                    sig(s.within_1_percent[0], 4),
                    sig(s.within_1_percent[1], 4),
                    sig(s.within_5_percent[0], 4),
                    sig(s.within_5_percent[1], 4)
                ),
                &s.path,
                "least decay rate of the moved modes [1/s]",
                log_scale(&pb.parameters[i].allowed),
            );
            lay["title"]["font"]["size"] = json!(12);
            lay["margin"]["t"] = json!(64);
            lay["shapes"] = json!([band(s.within_5_percent, 0.12), band(s.within_1_percent, 0.25)]);
            Some(json!({
                "id": format!("sensitivity-{i}"),
                "traces": [
                    {"type": "scatter", "mode": "lines+markers", "name": "objective, the others held",
                     "x": nums(pts.iter().map(|p| p.0)), "y": nums(pts.iter().map(|p| p.1)),
                     "line": {"color": css(0)}, "marker": {"size": 5}},
                    {"type": "scatter", "mode": "markers", "name": "the design",
                     "x": nums([best.values[i]]), "y": nums([best.least_decay_1_s]),
                     "marker": {"color": "black", "size": 13, "symbol": "star"}},
                ],
                "layout": lay,
                "bands": {"within_1_percent": nums(s.within_1_percent), "within_5_percent": nums(s.within_5_percent)},
            }))
        })
        .collect()
}

/// The loop-sensitivity plot: per speed the peak of each channel's `|S_ii|` and of `σ̄(S)`,
/// over the ISO 14839-3 zones (A below 3, B below 4, C below 5, D above).
fn loop_sensitivity_plot(d: &Design) -> Option<Value> {
    let mut ls: Vec<_> = d.loop_sensitivity.iter().collect();
    if ls.is_empty() {
        return None;
    }
    ls.sort_by(|a, b| a.speed_rad_s.total_cmp(&b.speed_rad_s));
    let names: Vec<&String> = ls[0].channels.iter().map(|c| &c.0).collect();
    let mut traces: Vec<Value> = names
        .iter()
        .enumerate()
        .map(|(k, n)| {
            let y: Vec<f64> = ls
                .iter()
                .map(|l| {
                    l.channels
                        .iter()
                        .find(|c| &&c.0 == n)
                        .map_or(f64::NAN, |c| c.1.magnitude)
                })
                .collect();
            json!({"type": "scatter", "mode": "lines+markers", "name": n,
                   "x": nums(ls.iter().map(|l| l.speed_rad_s)), "y": nums(y),
                   "line": {"color": css(k + 1), "width": 1.5}, "marker": {"size": 6}})
        })
        .collect();
    traces.push(
        json!({"type": "scatter", "mode": "lines+markers", "name": "σ̄(S), every channel",
        "x": nums(ls.iter().map(|l| l.speed_rad_s)),
        "y": nums(ls.iter().map(|l| l.mimo_peak.magnitude)),
        "line": {"color": "black", "width": 2, "dash": "dot"}, "marker": {"size": 6}}),
    );
    let top = ls
        .iter()
        .flat_map(|l| {
            l.channels
                .iter()
                .map(|c| c.1.magnitude)
                .chain([l.mimo_peak.magnitude])
        })
        .filter(|m| m.is_finite())
        .fold(5.5_f64, |a, m| a.max(1.1 * m));
    let zone = |y0: f64, y1: f64, c: &str| {
        json!({"type": "rect", "xref": "paper", "yref": "y", "x0": 0, "x1": 1, "y0": y0, "y1": y1,
               "fillcolor": c, "opacity": 0.15, "line": {"width": 0}, "layer": "below"})
    };
    let line = |y: f64| {
        json!({"type": "line", "xref": "paper", "yref": "y", "x0": 0, "x1": 1, "y0": y, "y1": y,
               "line": {"color": "#555", "width": 1, "dash": "dash"}})
    };
    let label = |y: f64, t: &str| {
        json!({"xref": "paper", "yref": "y", "x": 1, "y": y, "xanchor": "right", "yanchor": "top",
               "text": t, "showarrow": false, "font": {"size": 11, "color": "#333"}})
    };
    let mut lay = layout(
        "loop sensitivity at the plant input: peaks and ISO 14839-3 zones",
        "spin speed [rad/s]",
        "sensitivity peak |S| [-]",
        false,
    );
    lay["yaxis"]["range"] = json!([0, top]);
    lay["shapes"] = json!([
        zone(0.0, 3.0, "#2ca02c"),
        zone(3.0, 4.0, "#bcbd22"),
        zone(4.0, 5.0, "#ff7f0e"),
        zone(5.0, top, "#d62728"),
        line(3.0),
        line(4.0),
        line(5.0)
    ]);
    lay["annotations"] = json!([
        label(3.0, "zone A (below 3)"),
        label(4.0, "zone B (below 4)"),
        label(5.0, "zone C (below 5)"),
        label(top, "zone D")
    ]);
    Some(json!({"id": "loop-sensitivity", "traces": traces, "layout": lay}))
}

/// Every plot of the page, as the page's script draws them (`id`, plotly `traces` and
/// `layout`; the least-decay plots with their `far_off` series).
fn page_data(pb: &DesignProblem, d: &Design) -> Value {
    let mut plots = decay_plots(d);
    plots.extend(evaluation_plots(pb, d));
    plots.extend(sensitivity_plots(pb, d));
    plots.extend(loop_sensitivity_plot(d));
    json!({"title": pb.title, "plots": plots})
}

/// A stated constraint of the design: its key, what it asks, what the design reaches, and
/// whether it holds.
fn constraint_rows(pb: &DesignProblem, d: &Design) -> Vec<(String, String, String, bool)> {
    let b = &d.best;
    let c = &pb.constraints;
    let holds = |key: &str| !b.violations.iter().any(|v| v.constraint == key);
    let mut rows = vec![(
        "min_decay_rate_1_s".to_string(),
        format!(
            "every mode's decay rate at least {} 1/s at every speed",
            plain(c.min_decay_rate_1_s)
        ),
        format!("least decay rate {} 1/s", num(b.least_decay_all_1_s)),
        holds("min_decay_rate_1_s"),
    )];
    if c.min_delay_margin_samples > 0 || c.min_delay_margin_s > 0.0 {
        rows.push((
            "min_delay_margin".into(),
            format!(
                "stable with {} extra samples of delay on every damper, {} s on every controller",
                c.min_delay_margin_samples,
                plain(c.min_delay_margin_s)
            ),
            b.delayed_least_decay_1_s.map_or_else(
                || "not defined: no stable speed".into(),
                |x| format!("least decay rate with the delay {} 1/s", num(x)),
            ),
            holds("min_delay_margin"),
        ));
    }
    if let Some(f) = c.actuator_bandwidth_hz {
        rows.push((
            "actuator_bandwidth_hz".into(),
            format!("stable with actuators of {} Hz bandwidth", plain(f)),
            b.lagged_least_decay_1_s.map_or_else(
                || "not evaluated".into(),
                |x| format!("least decay rate with them {} 1/s", num(x)),
            ),
            holds("actuator_bandwidth_hz"),
        ));
    }
    if pb.budget.is_some() {
        rows.push((
            "budget".into(),
            format!(
                "the command within {} N in the nonlinear run from the disturbance, no actuator at its box limit",
                b.budget_n.map_or_else(|| "the".into(), plain)
            ),
            b.peak_force_n.map_or_else(
                || "not run".into(),
                |p| {
                    format!(
                        "peak {} N{}",
                        num(p),
                        if b.box_limited {
                            ", an actuator at its box limit"
                        } else {
                            ""
                        }
                    )
                },
            ),
            holds("budget"),
        ));
    }
    if let Some(r) = &c.robust {
        rows.push((
            "required_probability".into(),
            format!(
                "probability of keeping the decay rate at least {} (lower end of its {} interval)",
                plain(r.min_probability),
                plain(r.sampling.confidence)
            ),
            b.robust_met.map_or_else(
                || "not evaluated".into(),
                |(met, n)| {
                    format!(
                        "{met} of {n} samples; probability at least {}",
                        num(r.lower_bound(met, n))
                    )
                },
            ),
            holds("required_probability"),
        ));
    }
    // a violation of a constraint not stated above (the speeds left to the floor)
    for v in &b.violations {
        if !rows.iter().any(|r| r.0 == v.constraint) {
            rows.push((
                v.constraint.clone(),
                v.required.clone(),
                v.achieved.clone(),
                false,
            ));
        }
    }
    rows
}

/// The page of a design (`index.html` of its folder, [`write_design_page`]); it loads
/// [`PLOTLY_FILE`] from its folder. `base` is the base configuration's path as the design file
/// names it.
pub fn design_html(pb: &DesignProblem, d: &Design, base: &str) -> String {
    let b = &d.best;
    let mut s = String::new();
    let _ = write!(
        s,
        r#"<!DOCTYPE html><html lang="en"><head><meta charset="utf-8"><title>{}</title><style>
body{{font-family:sans-serif;margin:24px;color:#222;max-width:1500px}} table{{border-collapse:collapse;font-size:13px}} td,th{{border:1px solid #ccc;padding:4px 8px;text-align:right;vertical-align:top}}
th{{background:#f2f2f2}} td.l{{text-align:left}} .pass{{color:#176617;font-weight:bold}} .fail{{color:#b00;font-weight:bold}} .na{{color:#777}}
section{{margin-top:28px}} .row{{display:flex;flex-wrap:wrap;gap:8px}} .plot{{width:700px;min-height:380px}} .note{{color:#555;font-size:13px}}
.banner{{background:#b00;color:#fff;padding:12px 16px;font-size:20px;font-weight:bold;margin:12px 0}}
@media print{{.plot{{display:none}} .print{{display:block}}}} .print{{display:none}}</style>
<script src="{PLOTLY_FILE}"></script></head><body>"#,
        esc(&pb.title)
    );
    let n = d.speeds_rad_s.len();
    let _ = write!(
        s,
        "<h1>{}</h1><p>Base <code>{}</code>, {} loop, {} speeds from {} to {} rad/s; {} designs evaluated ({} on the scan grid).</p>",
        esc(&pb.title),
        esc(base),
        if pb.sampled { "sampled" } else { "continuous" },
        n,
        d.speeds_rad_s.first().map_or_else(|| "-".into(), |w| plain(*w)),
        d.speeds_rad_s.last().map_or_else(|| "-".into(), |w| plain(*w)),
        d.evaluations.len(),
        d.scan_evaluations
    );
    if !b.feasible() {
        s.push_str(r#"<div class="banner" id="not-a-design">NOT A DESIGN: no design of the allowed parameters meets the constraints; the least violation found is shown (least_violation.toml)</div><table id="violations"><tr><th>constraint</th><th>required</th><th>achieved</th><th>short by</th></tr>"#);
        for v in &b.violations {
            let _ = write!(
                s,
                r#"<tr><td class="l">{}</td><td class="l">{}</td><td class="l">{}</td><td>{}</td></tr>"#,
                esc(&v.constraint),
                esc(&v.required),
                esc(&v.achieved),
                num(v.short_by)
            );
        }
        s.push_str("</table>");
    }
    let _ = write!(
        s,
        r#"<p id="verdict" class="{}">{}</p>"#,
        if b.feasible() && d.stable_over_range {
            "pass"
        } else {
            "fail"
        },
        esc(&d.verdict)
    );
    // the designed values
    let _ = write!(
        s,
        r#"<section><h2>{}</h2><table id="values"><tr><th>parameter</th><th>value</th><th>to the digits that matter</th><th>objective within 1 % over</th><th>within 5 % over</th><th>allowed</th></tr>"#,
        if b.feasible() {
            "Designed values"
        } else {
            "Values of the least violation"
        }
    );
    for (i, p) in pb.parameters.iter().enumerate() {
        let sens = d.sensitivity.iter().find(|x| x.path == p.path);
        let allowed = match &p.allowed {
            Allowed::Interval { lower, upper, log } => format!(
                "{} to {}{}",
                plain(*lower),
                plain(*upper),
                if *log { " (log)" } else { "" }
            ),
            Allowed::Values(v) => v.iter().map(|x| plain(*x)).collect::<Vec<_>>().join(", "),
        };
        let (shown, w1, w5) = match sens {
            Some(x) => (
                format!(
                    "<b>{}</b> ({} digit{})",
                    plain(x.shown),
                    x.digits,
                    if x.digits == 1 { "" } else { "s" }
                ),
                format!(
                    "{} to {}",
                    sig(x.within_1_percent[0], 4),
                    sig(x.within_1_percent[1], 4)
                ),
                format!(
                    "{} to {}",
                    sig(x.within_5_percent[0], 4),
                    sig(x.within_5_percent[1], 4)
                ),
            ),
            None => (
                format!("<b>{}</b> (listed)", plain(b.values[i])),
                "-".into(),
                "-".into(),
            ),
        };
        let _ = write!(
            s,
            r#"<tr><td class="l"><code>{}</code></td><td>{}</td><td>{shown}</td><td>{w1}</td><td>{w5}</td><td class="l">{allowed}</td></tr>"#,
            esc(&p.path),
            b.values[i],
        );
    }
    if let Some(bud) = b.budget_n {
        let _ = write!(
            s,
            r#"<tr><td class="l">force budget</td><td>{bud}</td><td>{} N</td><td>-</td><td>-</td><td class="l">-</td></tr>"#,
            plain(bud)
        );
    }
    let _ = write!(
        s,
        "</table><p>Least decay rate of the modes the parameters move (the objective): {} 1/s at {} rad/s; of every mode: {} 1/s.</p></section>",
        num(b.least_decay_1_s),
        num(b.worst_speed_rad_s),
        num(b.least_decay_all_1_s)
    );
    // the constraints
    s.push_str(r#"<section><h2>Constraints</h2><table id="constraints"><tr><th>constraint</th><th>required</th><th>achieved</th><th>holds</th></tr>"#);
    for (key, req, ach, ok) in constraint_rows(pb, d) {
        let _ = write!(
            s,
            r#"<tr><td class="l"><code>{}</code></td><td class="l">{}</td><td class="l">{}</td><td class="{}">{}</td></tr>"#,
            esc(&key),
            esc(&req),
            esc(&ach),
            if ok { "pass" } else { "fail" },
            if ok { "holds" } else { "FAILS" }
        );
    }
    s.push_str("</table></section>");
    // the design against its alternatives
    let dp = DecayPanels::of(d);
    s.push_str(r#"<section><h2>Against the alternatives</h2><p class="note">Per speed, the least decay rate of the design, of the base as given, of passive non-rotating and passive rotating dampers of the design's effective coefficient, and of no damper (the attitude controller kept in each). A speed with no moved mode is a gap. "#);
    let far: Vec<String> = dp
        .panels
        .iter()
        .filter(|p| p.1)
        .map(|p| {
            format!(
                "in ({}) {}",
                p.2,
                p.3.iter()
                    .map(|f| format!(
                        "{} ({} to {} 1/s)",
                        loop_label(&d.comparison.loops[f.index].0),
                        sig(f.range[0], 4),
                        sig(f.range[1], 4)
                    ))
                    .collect::<Vec<_>>()
                    .join(", ")
            )
        })
        .collect();
    if far.is_empty() {
        s.push_str("Every alternative shares the design's axis.</p>");
    } else {
        let _ = write!(
            s,
            r#"</p><p class="note" id="far-off">Far off the design's axis, so drawn in the panels of every alternative rather than squashing the design to a flat line (no axis is clipped): {}.</p>"#,
            esc(&far.join("; "))
        );
    }
    s.push_str(r#"<div class="row">"#);
    for p in &dp.panels {
        let (key, _, _) = KINDS[p.0];
        let id = if p.1 {
            format!("decay-{key}-every")
        } else {
            format!("decay-{key}")
        };
        let _ = write!(s, r#"<div class="plot decay" id="{id}"></div>"#);
    }
    s.push_str(r#"</div><table id="alternatives"><tr><th>loop</th><th>least decay rate, moved modes [1/s]</th><th>every mode [1/s]</th><th>unstable speeds</th></tr>"#);
    for (name, l) in &d.comparison.loops {
        let _ = write!(
            s,
            r#"<tr><td class="l">{}</td><td>{}</td><td>{}</td><td>{} of {}</td></tr>"#,
            esc(&loop_label(name)),
            num(l.least_reached()),
            num(l.least_all()),
            l.unstable_count(),
            l.all_1_s.len()
        );
    }
    s.push_str(r#"</table><p class="print"><img src="least_decay.svg" alt="least decay rate per speed"></p></section>"#);
    // the evaluations
    let _ = write!(
        s,
        r#"<section><h2>Evaluations</h2><p class="note">The objective (least decay rate of the moved modes) of each of the {} designs evaluated, against each parameter: filled circles feasible, crosses infeasible, coloured by the stage of the search that asked for them; the star is the design. Every evaluation is in evaluations.csv.</p><div class="row">"#,
        d.evaluations.len()
    );
    for i in 0..pb.parameters.len() {
        let _ = write!(
            s,
            r#"<div class="plot evaluations" id="evaluations-{i}"></div>"#
        );
    }
    s.push_str("</div></section>");
    // the parameter sensitivity
    s.push_str(r#"<section><h2>Parameter sensitivity</h2>"#);
    if d.sensitivity.is_empty() {
        s.push_str("<p>No continuous parameter: every value is listed.</p>");
    } else {
        s.push_str(r#"<p class="note">The objective along each continuous parameter about the optimum, the others held (the evaluations of stage <code>sensitivity</code>): shaded darker where it stays within 1 % of the optimum, lighter within 5 %. The designed value is given to the digits the 1 % interval justifies.</p><div class="row">"#);
        for sn in &d.sensitivity {
            if let Some(i) = pb.parameters.iter().position(|p| p.path == sn.path) {
                let _ = write!(
                    s,
                    r#"<div class="plot sensitivity" id="sensitivity-{i}"></div>"#
                );
            }
        }
        s.push_str("</div>");
    }
    s.push_str("</section>");
    // the loop sensitivity
    s.push_str(r#"<section><h2>Loop sensitivity and ISO 14839-3 zones</h2>"#);
    if d.loop_sensitivity.is_empty() {
        s.push_str("<p>Not evaluated.</p>");
    } else {
        s.push_str(r#"<p class="note">The peaks of the designed loop's sensitivity functions at the plant input, per channel and of σ̄(S), at five speeds of the range and the worst one; zone A below 3, B below 4, C below 5, D above (the loop's zone is its worst channel's).</p><div class="row"><div class="plot" id="loop-sensitivity"></div></div><table id="zones"><tr><th>speed [rad/s]</th><th>loop</th><th>zone</th><th>worst channel</th><th>its peak</th><th>at [rad/s]</th><th>σ̄(S) peak</th></tr>"#);
        // by speed, as the design gives them
        for l in &d.loop_sensitivity {
            let worst = l.worst_channel();
            let (wn, wp, wf) = worst.map_or(("-".to_string(), "-".into(), "-".into()), |c| {
                (
                    c.0.clone(),
                    num(c.1.magnitude),
                    format!(
                        "{}{}",
                        num(c.1.frequency_rad_s),
                        if c.1.at_grid_end { " (grid end)" } else { "" }
                    ),
                )
            });
            let _ = write!(
                s,
                r#"<tr><td>{}</td><td class="l">{}</td><td class="{}">{}</td><td class="l">{}</td><td>{wp}</td><td>{wf}</td><td>{}</td></tr>"#,
                plain(l.speed_rad_s),
                esc(&l.of),
                if l.zone <= crate::control::sensitivity::Zone::B {
                    "pass"
                } else {
                    "fail"
                },
                l.zone.name(),
                esc(&wn),
                num(l.mimo_peak.magnitude)
            );
        }
        s.push_str("</table>");
    }
    s.push_str("</section>");
    let data = page_data(pb, d).to_string().replace("</", "<\\/");
    let _ = write!(
        s,
        "<script id=\"design-data\" type=\"application/json\">{data}</script>\n<script>\n{DESIGN_JS}</script>\n</body></html>\n"
    );
    s
}

/// Writes `index.html` of a design ([`design_html`]) into `out`, and the plotly.js bundle it
/// loads once (not again when the folder has it), each file atomically.
pub fn write_design_page(
    out: &Path,
    pb: &DesignProblem,
    d: &Design,
    base: &str,
) -> std::io::Result<()> {
    super::files::write_atomic(&out.join("index.html"), design_html(pb, d, base).as_bytes())?;
    if plotly_bundle_missing(out) {
        super::files::write_atomic(&out.join(PLOTLY_FILE), PLOTLY_JS.as_bytes())?;
    }
    Ok(())
}
