//! Design files (`config/*.design.toml`, keys in `docs/config.md`): which parameters of a base
//! configuration's active dampers `freerotor design` chooses, over which speed range, under which
//! constraints ([`crate::study::design`]). Errors name the key, the line and the allowed range.

use super::study::{config_builder, read_base, speed_grid, Ctx};
use crate::config::{self, ConfigError};
use crate::model::system::Formulation;
use crate::study::design::{
    Allowed, BudgetCheck, Constraints, DesignPoint, DesignProblem, Evaluation, Parameter,
    RobustCheck,
};
use crate::study::StudyError;
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::Path;
use std::sync::Arc;
use toml::Spanned;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawDesign {
    title: Option<String>,
    base: Spanned<String>,
    #[serde(rename = "loop")]
    loop_kind: Option<Spanned<String>>,
    speed: RawSpeed,
    #[serde(default)]
    parameter: Vec<RawParameter>,
    constraints: Option<RawConstraints>,
    budget: Option<RawBudget>,
    search: Option<RawSearch>,
    uncertainty: Option<super::study::RawUncertainty>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSpeed {
    from_rad_s: Spanned<f64>,
    to_rad_s: Spanned<f64>,
    points: Spanned<i64>,
    spacing: Option<Spanned<String>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawParameter {
    path: Spanned<String>,
    values: Option<Spanned<Vec<f64>>>,
    from: Option<Spanned<f64>>,
    to: Option<Spanned<f64>>,
    spacing: Option<Spanned<String>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawConstraints {
    min_decay_rate_1_s: Option<Spanned<f64>>,
    min_delay_margin_samples: Option<Spanned<i64>>,
    min_delay_margin_s: Option<Spanned<f64>>,
    actuator_bandwidth_hz: Option<Spanned<f64>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawBudget {
    damper: Spanned<String>,
    duration_s: Spanned<f64>,
    size_within_n: Option<Spanned<Vec<f64>>>,
    #[serde(default)]
    disturbance: BTreeMap<String, Spanned<f64>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSearch {
    scan_points: Option<Spanned<i64>>,
    insensitive_1_s: Option<Spanned<f64>>,
}

/// A validated design file.
#[derive(Debug)]
pub struct DesignFile {
    /// The problem it states.
    pub problem: DesignProblem,
    /// The base configuration's path.
    pub base_path: String,
    /// Its text.
    pub base_text: String,
    /// Where each parameter's numbers are written in the base.
    param_spans: Vec<Vec<std::ops::Range<usize>>>,
    /// Where the budget damper's `f_total_n` is written (a sized budget).
    budget_spans: Option<Vec<std::ops::Range<usize>>>,
}

/// Most parameters searched on intervals (the scan grid grows as its power).
const MAX_INTERVALS: usize = 3;

/// Reads and validates a design file.
pub fn load(path: &Path) -> Result<DesignFile, StudyError> {
    let src = std::fs::read_to_string(path).map_err(|e| crate::study::io_error(path, e))?;
    parse(path, &src)
}

/// Parses a design file (`path` locates the base and names the file in messages).
pub fn parse(path: &Path, src: &str) -> Result<DesignFile, StudyError> {
    let p = path.display().to_string();
    let raw: RawDesign = toml::from_str(src).map_err(|e| ConfigError::Parse {
        path: p.clone(),
        message: e.to_string().trim_end().to_string(),
    })?;
    let ctx = Ctx { path: &p, src };
    let base = read_base(&ctx, path, &raw.base)?;
    let dampers: Vec<String> = match &base.config.control {
        Some(c) if c.enabled && !c.dampers.is_empty() => {
            c.dampers.iter().map(|d| d.name.clone()).collect()
        }
        _ => {
            return Err(ctx.bad(
                "base",
                &raw.base,
                "the base has no enabled active damper to design",
                "a configuration with [control] enabled and a [[control.damper]]",
            ))
        }
    };
    let sampled = match &raw.loop_kind {
        None => true,
        Some(l) => match l.get_ref().as_str() {
            "sampled" => true,
            "continuous" => false,
            _ => {
                return Err(ctx.bad(
                    "loop",
                    l,
                    "unknown loop",
                    "\"sampled\" (zero-order hold at the control rates) or \"continuous\"",
                ))
            }
        },
    };
    let s = &raw.speed;
    let speeds = speed_grid(&ctx, &s.from_rad_s, &s.to_rad_s, &s.points, &s.spacing)?;
    if speeds.len() > 100_000 {
        return Err(ctx.bad(
            "speed.points",
            &s.points,
            "too many speeds for a design (each design solves every speed)",
            "2 ..= 100000",
        ));
    }
    if raw.parameter.is_empty() {
        return Err(ConfigError::Invalid(Box::new(config::Invalid {
            path: p.clone(),
            line: 1,
            key: "parameter".into(),
            value: None,
            reason: "no design parameter".into(),
            allowed: "one [[parameter]] table or more (path and values, or from and to)".into(),
        }))
        .into());
    }
    let mut parameters = Vec::new();
    let mut places = Vec::new();
    let mut param_spans = Vec::new();
    for (i, rp) in raw.parameter.iter().enumerate() {
        let key = format!("parameter[{i}]");
        let (allowed, checked, at) = parameter_values(&ctx, &key, rp)?;
        let pl = base.place(&ctx, &key, &rp.path, &checked, at)?;
        let base_value = base.number_at(&pl);
        if parameters
            .iter()
            .any(|q: &Parameter| q.path == *rp.path.get_ref())
        {
            return Err(ctx.bad(
                &format!("{key}.path"),
                &rp.path,
                "the same field twice",
                "each path once",
            ));
        }
        param_spans.push(pl.spans.clone());
        places.push(pl);
        parameters.push(Parameter {
            path: rp.path.get_ref().clone(),
            allowed,
            base_value,
        });
    }
    let intervals = parameters
        .iter()
        .filter(|q| matches!(q.allowed, Allowed::Interval { .. }))
        .count();
    if intervals > MAX_INTERVALS {
        return Err(ctx.bad(
            &format!("parameter[{}].from", raw.parameter.len() - 1),
            &raw.parameter[raw.parameter.len() - 1].path,
            "too many parameters on intervals",
            &format!("at most {MAX_INTERVALS} with from/to; give the others as values = [...]"),
        ));
    }
    let mut constraints = Constraints::default();
    if let Some(c) = &raw.constraints {
        if let Some(d) = &c.min_delay_margin_samples {
            let v = *d.get_ref();
            if !(0..=20).contains(&v) {
                return Err(ctx.bad(
                    "constraints.min_delay_margin_samples",
                    d,
                    "out of range",
                    "0 ..= 20 samples",
                ));
            }
            constraints.min_delay_margin_samples = v as usize;
        }
        if let Some(v) = &c.min_decay_rate_1_s {
            let x = ctx.finite("constraints.min_decay_rate_1_s", v)?;
            if !(-1.0e6..=1.0e6).contains(&x) {
                return Err(ctx.bad(
                    "constraints.min_decay_rate_1_s",
                    v,
                    "out of range",
                    "-1e6 ..= 1e6 1/s (0, the default: stable)",
                ));
            }
            constraints.min_decay_rate_1_s = x;
        }
        if let Some(v) = &c.min_delay_margin_s {
            let x = ctx.finite("constraints.min_delay_margin_s", v)?;
            if !(0.0..=1.0).contains(&x) {
                return Err(ctx.bad(
                    "constraints.min_delay_margin_s",
                    v,
                    "out of range",
                    "0 ..= 1 s (0: none)",
                ));
            }
            constraints.min_delay_margin_s = x;
        }
        if let Some(v) = &c.actuator_bandwidth_hz {
            let x = ctx.finite("constraints.actuator_bandwidth_hz", v)?;
            if !(x > 0.0 && x <= 1.0e9) {
                return Err(ctx.bad(
                    "constraints.actuator_bandwidth_hz",
                    v,
                    "out of range",
                    "> 0 up to 1e9 Hz",
                ));
            }
            if let Some(d) = base
                .config
                .control
                .as_ref()
                .and_then(|c| c.dampers.iter().find(|d| d.sigma > 0.0))
            {
                return Err(ctx.bad(
                    "constraints.actuator_bandwidth_hz",
                    v,
                    &format!(
                        "damper `{}` has sigma > 0: the linear analysis does not hold a lag with smoothing",
                        d.name
                    ),
                    "a base whose dampers have sigma = 0",
                ));
            }
            constraints.actuator_bandwidth_hz = Some(x);
        }
    }
    let mut budget = None;
    let mut budget_spans = None;
    if let Some(b) = &raw.budget {
        let damper = dampers
            .iter()
            .position(|d| d == b.damper.get_ref())
            .ok_or_else(|| {
                ctx.bad(
                    "budget.damper",
                    &b.damper,
                    "no such damper in the base",
                    &format!("one of {}", dampers.join(", ")),
                )
            })?;
        let duration = ctx.finite("budget.duration_s", &b.duration_s)?;
        if !(duration > 0.0 && duration <= 1.0e4) {
            return Err(ctx.bad(
                "budget.duration_s",
                &b.duration_s,
                "out of range",
                "0 < duration_s <= 1e4 s",
            ));
        }
        let size = match &b.size_within_n {
            None => None,
            Some(v) => {
                let x = v.get_ref();
                if x.len() != 2 || !x.iter().all(|f| f.is_finite()) || !(0.0 < x[0] && x[0] < x[1])
                {
                    return Err(ctx.bad(
                        "budget.size_within_n",
                        v,
                        "not a budget range",
                        "[lower, upper] N with 0 < lower < upper, finite",
                    ));
                }
                let key = format!("control.damper[{damper}].f_total_n");
                let spans = super::sweep::resolve(
                    &toml_edit::ImDocument::parse(base.text.as_str()).map_err(|e| {
                        ConfigError::Parse {
                            path: base.name.clone(),
                            message: e.to_string(),
                        }
                    })?,
                    &key,
                );
                if spans.is_empty() {
                    return Err(ctx.bad(
                        "budget.size_within_n",
                        v,
                        &format!(
                            "the base does not write `{key}`, so the sized budget has no place"
                        ),
                        "a base whose damper gives f_total_n",
                    ));
                }
                budget_spans = Some(spans);
                Some((x[0], x[1]))
            }
        };
        let mut disturbance = Vec::new();
        for (k, v) in &b.disturbance {
            let key = format!("budget.disturbance.\"{k}\"");
            let x = ctx.finite(&key, v)?;
            let path = Spanned::new(v.span(), k.clone());
            places.push(base.place(&ctx, &key, &path, &[x], Some(v.span()))?);
            disturbance.push((k.clone(), x));
        }
        budget = Some(BudgetCheck {
            damper,
            disturbance,
            duration_s: duration,
            size_within_n: size,
            max_steps: crate::numerics::budget::Budget::default().max_steps,
        });
    }
    if let Some(u) = &raw.uncertainty {
        let (sampling, upl) = super::study::sampling(&ctx, &base, u, src)?;
        let Some(q) = sampling.required_probability else {
            return Err(ctx.bad(
                "uncertainty.samples",
                &u.samples,
                "a robust design needs the probability it must reach",
                "uncertainty.required_probability = p, 0 < p <= 1",
            ));
        };
        let rerun = sampling
            .rerun
            .as_ref()
            .expect("the sampling of a file keeps its places");
        let samples = (1..=sampling.samples)
            .map(|i| {
                let v = sampling.values(i);
                rerun
                    .places
                    .iter()
                    .map(|pl| (sampling.parameters[pl.parameter].path.clone(), pl.value(&v)))
                    .collect()
            })
            .collect();
        places.extend(upl);
        constraints.robust = Some(RobustCheck {
            min_probability: q,
            sampling,
            samples,
        });
    }
    let scan_points = match raw.search.as_ref().and_then(|s| s.scan_points.as_ref()) {
        None => 24,
        Some(n) => {
            let v = *n.get_ref();
            if !(3..=1000).contains(&v) {
                return Err(ctx.bad("search.scan_points", n, "out of range", "3 ..= 1000"));
            }
            v as usize
        }
    };
    let insensitive = match raw.search.as_ref().and_then(|s| s.insensitive_1_s.as_ref()) {
        None => 1.0e-2,
        Some(v) => {
            let x = ctx.finite("search.insensitive_1_s", v)?;
            if !(0.0..=1.0e3).contains(&x) {
                return Err(ctx.bad(
                    "search.insensitive_1_s",
                    v,
                    "out of range",
                    "0 ..= 1000 1/s (0: never freeze a speed)",
                ));
            }
            x
        }
    };
    let cfgs = config_builder(
        p.clone(),
        base.name.clone(),
        base.text.clone(),
        base.raw.clone(),
        places,
    );
    let build: crate::study::design::DesignBuilder = Arc::new(move |params: &[(String, f64)]| {
        let cfg = cfgs(params)?;
        if let (Some(sys), Some(y)) = (&cfg.system, &cfg.initial_state) {
            for (i, b) in sys.bodies.iter().enumerate() {
                if y[6 * i + 4].abs() >= cfg.phi_y_limit_rad {
                    return Err(format!(
                        "initial phi_y of body `{}` ({} rad) is at or beyond the singularity guard ({:.1} deg): the nonlinear run of the force budget cannot start",
                        b.name,
                        y[6 * i + 4],
                        cfg.phi_y_limit_rad.to_degrees()
                    )
                    .into());
                }
            }
        }
        let point = || -> Option<DesignPoint> {
            Some(DesignPoint {
                loop_options: cfg.loop_options(Formulation::Nonlinear),
                system: cfg.system.clone()?,
                control: cfg.control.clone()?,
                initial_state: cfg.initial_state.clone()?,
            })
        };
        point().ok_or_else(|| {
            "the design's configuration has no system, controllers or initial state".into()
        })
    });
    // every allowed end and listed value must give a valid configuration, the others at base
    let base_params: Vec<(String, f64)> = parameters
        .iter()
        .map(|q| (q.path.clone(), q.base_value))
        .chain(budget.iter().flat_map(|b| b.disturbance.iter().cloned()))
        .collect();
    for (i, q) in parameters.iter().enumerate() {
        let ends = match &q.allowed {
            Allowed::Interval { lower, upper, .. } => vec![*lower, *upper],
            Allowed::Values(v) => v.clone(),
        };
        for v in ends {
            let mut at = base_params.clone();
            at[i].1 = v;
            build(&at).map_err(|source| StudyError::Point {
                index: i,
                params: format!("parameter[{i}] `{}` = {v}", q.path),
                source,
            })?;
        }
    }
    let problem = DesignProblem {
        title: raw.title.clone().unwrap_or_else(|| p.clone()),
        speeds_rad_s: speeds,
        sampled,
        parameters,
        constraints,
        budget,
        scan_points,
        insensitive_1_s: insensitive,
        build,
    };
    Ok(DesignFile {
        problem,
        base_path: base.name.clone(),
        base_text: base.text.clone(),
        param_spans,
        budget_spans,
    })
}

/// A parameter entry read: its allowed values, the values to check against the field, and
/// where they are written.
type Entry = (Allowed, Vec<f64>, Option<std::ops::Range<usize>>);

/// The allowed values of a parameter entry, the values to check against the field, and where
/// they are written.
fn parameter_values(ctx: &Ctx<'_>, key: &str, rp: &RawParameter) -> Result<Entry, StudyError> {
    match (&rp.values, &rp.from, &rp.to) {
        (Some(v), None, None) => {
            let x = v.get_ref();
            if x.is_empty() || x.iter().any(|f| !f.is_finite()) {
                return Err(ctx.bad(
                    &format!("{key}.values"),
                    v,
                    "empty or not finite",
                    "one finite value or more",
                ));
            }
            if let Some(sp) = &rp.spacing {
                return Err(ctx.bad(
                    &format!("{key}.spacing"),
                    sp,
                    "spacing applies to from/to only",
                    "no spacing with values",
                ));
            }
            Ok((Allowed::Values(x.clone()), x.clone(), Some(v.span())))
        }
        (None, Some(f), Some(t)) => {
            let lo = ctx.finite(&format!("{key}.from"), f)?;
            let hi = ctx.finite(&format!("{key}.to"), t)?;
            if hi <= lo {
                return Err(ctx.bad(&format!("{key}.to"), t, "empty interval", "to > from"));
            }
            let log = ctx.spacing(&format!("{key}.spacing"), &rp.spacing)?;
            if log && lo <= 0.0 {
                return Err(ctx.bad(
                    &format!("{key}.from"),
                    f,
                    "log spacing needs a positive start",
                    "> 0 with spacing = \"log\"",
                ));
            }
            Ok((
                Allowed::Interval {
                    lower: lo,
                    upper: hi,
                    log,
                },
                vec![lo, hi],
                Some(f.span()),
            ))
        }
        _ => Err(ctx.bad(
            &format!("{key}.path"),
            &rp.path,
            "a parameter needs either `values` or `from` and `to`",
            "values = [...] | from, to[, spacing]",
        )),
    }
}

impl DesignFile {
    /// The base configuration's text with the design's values (and sized budget) written in
    /// place, under a header saying where it comes from; it parses as the base does.
    pub fn designed_text(&self, e: &Evaluation, header: &str) -> String {
        let mut edits: Vec<(std::ops::Range<usize>, f64)> = Vec::new();
        for (spans, v) in self.param_spans.iter().zip(&e.values) {
            edits.extend(spans.iter().map(|r| (r.clone(), *v)));
        }
        if let (Some(spans), Some(b)) = (&self.budget_spans, e.budget_n) {
            edits.extend(spans.iter().map(|r| (r.clone(), b)));
        }
        crate::study::uncertainty::with_numbers(&self.base_text, edits, header)
    }
}
