//! Study files (`config/*.study.toml`, keys in `docs/config.md`): the raw mirror, its validation
//! (errors name the key, the line and the allowed range) and the [`Study`] it gives, whose grid
//! points are the base configuration with the swept fields set.

use crate::config::{self, sweep, ConfigError, RawConfig};
use crate::model::system::System;
use crate::study::{
    fnv, grid, io_error as io, PointBuilder, PointSetup, Points, Requirements, SpinUpSetup, Study,
    StudyError, Sweep,
};
use serde::Deserialize;
use std::path::Path;
use std::sync::Arc;
use toml::Spanned;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawStudy {
    title: Option<String>,
    base: Spanned<String>,
    speed: RawSpeed,
    #[serde(default)]
    sweep: Vec<RawSweep>,
    margins: Option<RawMargins>,
    uncertainty: Option<RawUncertainty>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawUncertainty {
    pub(crate) samples: Spanned<i64>,
    seed: Option<Spanned<i64>>,
    confidence: Option<Spanned<f64>>,
    required_probability: Option<Spanned<f64>>,
    worst: Option<Spanned<i64>>,
    #[serde(default)]
    parameter: Vec<RawParameter>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawParameter {
    path: Spanned<String>,
    distribution: Spanned<String>,
    mean: Option<Spanned<f64>>,
    sd: Option<Spanned<f64>>,
    relative_sd: Option<Spanned<f64>>,
    min: Option<Spanned<f64>>,
    max: Option<Spanned<f64>>,
    scale: Option<Spanned<bool>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSpeed {
    from_rad_s: Spanned<f64>,
    to_rad_s: Spanned<f64>,
    points: Spanned<i64>,
    spacing: Option<Spanned<String>>,
    operating_rad_s: Option<Spanned<f64>>,
    operating_rpm: Option<Spanned<f64>>,
    orders: Option<Vec<Spanned<f64>>>,
    modes: Option<Spanned<String>>,
    operating_range_rad_s: Option<Spanned<Vec<f64>>>,
    frequency_max_rad_s: Option<Spanned<f64>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSweep {
    path: Spanned<String>,
    values: Option<Spanned<Vec<f64>>>,
    from: Option<Spanned<f64>>,
    to: Option<Spanned<f64>>,
    points: Option<Spanned<i64>>,
    spacing: Option<Spanned<String>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawMargins {
    min_decay_rate_1_s: Option<Spanned<f64>>,
    min_decay_rate_over_range_1_s: Option<Spanned<f64>>,
    min_damping_ratio: Option<Spanned<f64>>,
    min_threshold_ratio: Option<Spanned<f64>>,
    min_log_decrement: Option<Spanned<f64>>,
    separation: Option<Spanned<toml::Value>>,
    max_spin_up_whirl_m: Option<Spanned<f64>>,
    max_spin_up_force_n: Option<Spanned<f64>>,
}
pub(crate) struct Ctx<'a> {
    pub(crate) path: &'a str,
    pub(crate) src: &'a str,
}

impl Ctx<'_> {
    pub(crate) fn line(&self, off: usize) -> usize {
        config::Ctx {
            path: self.path,
            src: self.src,
        }
        .line(off)
    }
    pub(crate) fn bad<T>(
        &self,
        key: &str,
        v: &Spanned<T>,
        reason: &str,
        allowed: &str,
    ) -> StudyError {
        ConfigError::Invalid(Box::new(config::Invalid {
            path: self.path.into(),
            line: self.line(v.span().start),
            key: key.into(),
            value: None,
            reason: reason.into(),
            allowed: allowed.into(),
        }))
        .into()
    }
    pub(crate) fn finite(&self, key: &str, v: &Spanned<f64>) -> Result<f64, StudyError> {
        let x = *v.get_ref();
        if x.is_finite() {
            Ok(x)
        } else {
            Err(self.bad(key, v, "not a finite number", "finite numbers"))
        }
    }
    /// A number that is not NaN (bounds may be infinite).
    pub(crate) fn finite_or_infinite(
        &self,
        key: &str,
        v: &Spanned<f64>,
    ) -> Result<f64, StudyError> {
        let x = *v.get_ref();
        if x.is_nan() {
            Err(self.bad(key, v, "not a number", "numbers (bounds may be inf)"))
        } else {
            Ok(x)
        }
    }
    pub(crate) fn spacing(
        &self,
        key: &str,
        v: &Option<Spanned<String>>,
    ) -> Result<bool, StudyError> {
        match v {
            None => Ok(false),
            Some(s) => match s.get_ref().as_str() {
                "linear" => Ok(false),
                "log" => Ok(true),
                _ => Err(self.bad(key, s, "unknown spacing", "\"linear\" or \"log\"")),
            },
        }
    }
}

/// Reads and validates a study file.
pub fn load(path: &Path) -> Result<Study, StudyError> {
    let src = std::fs::read_to_string(path).map_err(|e| io(path, e))?;
    parse(path, &src)
}

/// Parses a study (`path` locates the base file and names the study in messages).
pub fn parse(path: &Path, src: &str) -> Result<Study, StudyError> {
    let p = path.display().to_string();
    let raw: RawStudy = toml::from_str(src).map_err(|e| ConfigError::Parse {
        path: p.clone(),
        message: e.to_string().trim_end().to_string(),
    })?;
    let ctx = Ctx { path: &p, src };
    let base = read_base(&ctx, path, &raw.base)?;
    let (base_name, base_text, base_raw) = (base.name.clone(), base.text.clone(), base.raw.clone());
    let s = &raw.speed;
    let speeds = speed_grid(&ctx, &s.from_rad_s, &s.to_rad_s, &s.points, &s.spacing)?;
    let (from, to) = (speeds[0], speeds[speeds.len() - 1]);
    let operating = match (&s.operating_rad_s, &s.operating_rpm) {
        (Some(_), Some(r)) => {
            return Err(ctx.bad(
                "speed.operating_rpm",
                r,
                "give the operating speed once",
                "operating_rad_s or operating_rpm",
            ))
        }
        (Some(w), None) => ctx.finite("speed.operating_rad_s", w)?,
        (None, Some(r)) => ctx.finite("speed.operating_rpm", r)? * std::f64::consts::PI / 30.0,
        (None, None) => to,
    };
    if operating <= 0.0 {
        let v = s
            .operating_rad_s
            .as_ref()
            .or(s.operating_rpm.as_ref())
            .unwrap_or(&s.to_rad_s);
        return Err(ctx.bad(
            "speed.operating_rad_s",
            v,
            "the operating speed must be positive (margins are ratios to it)",
            "0 < operating <= to_rad_s",
        ));
    }
    if !(from..=to).contains(&operating) {
        let v = s
            .operating_rad_s
            .as_ref()
            .or(s.operating_rpm.as_ref())
            .unwrap();
        return Err(ctx.bad(
            "speed.operating_rad_s",
            v,
            "outside the speed range",
            "from_rad_s <= operating <= to_rad_s",
        ));
    }
    let operating_range = match &s.operating_range_rad_s {
        None => [operating, operating],
        Some(v) => match v.get_ref().as_slice() {
            &[a, b]
                if a.is_finite()
                    && b.is_finite()
                    && a > 0.0
                    && a <= operating
                    && operating <= b
                    && b <= to =>
            {
                [a, b]
            }
            _ => {
                return Err(ctx.bad(
                    "speed.operating_range_rad_s",
                    v,
                    "not a range around the operating speed inside the speed range",
                    "[min, max] with 0 < min <= operating_rad_s <= max <= to_rad_s",
                ))
            }
        },
    };
    let frequency_max = match &s.frequency_max_rad_s {
        None => None,
        Some(v) => {
            let f = ctx.finite("speed.frequency_max_rad_s", v)?;
            if f <= 0.0 {
                return Err(ctx.bad(
                    "speed.frequency_max_rad_s",
                    v,
                    "the frequency range of the diagrams must have a positive top",
                    "> 0 rad/s",
                ));
            }
            Some(f)
        }
    };
    let orders = match &s.orders {
        None => vec![1.0],
        Some(v) => {
            let mut o = Vec::new();
            for x in v {
                let k = ctx.finite("speed.orders", x)?;
                if k == 0.0 {
                    return Err(ctx.bad(
                        "speed.orders",
                        x,
                        "order zero",
                        "non-zero excitation orders",
                    ));
                }
                o.push(k);
            }
            o
        }
    };
    let mut sweeps = Vec::new();
    let mut places = Vec::new();
    for (i, sw) in raw.sweep.iter().enumerate() {
        let key = format!("sweep[{i}]");
        let values = match (&sw.values, &sw.from, &sw.to, &sw.points) {
            (Some(v), None, None, None) => {
                if v.get_ref().is_empty() {
                    return Err(ctx.bad(
                        &format!("{key}.values"),
                        v,
                        "empty list",
                        "one value or more",
                    ));
                }
                if v.get_ref().iter().any(|x| !x.is_finite()) {
                    return Err(ctx.bad(
                        &format!("{key}.values"),
                        v,
                        "non-finite value",
                        "finite numbers",
                    ));
                }
                v.get_ref().clone()
            }
            (None, Some(f), Some(t), Some(np)) => {
                let (f, t0) = (
                    ctx.finite(&format!("{key}.from"), f)?,
                    ctx.finite(&format!("{key}.to"), t)?,
                );
                let npv = *np.get_ref();
                if !(1..=10_000).contains(&npv) {
                    return Err(ctx.bad(
                        &format!("{key}.points"),
                        np,
                        "empty or huge range",
                        "1 ..= 10000",
                    ));
                }
                let lg = ctx.spacing(&format!("{key}.spacing"), &sw.spacing)?;
                if lg && (f <= 0.0 || t0 <= 0.0) {
                    return Err(ctx.bad(
                        &format!("{key}.from"),
                        sw.from.as_ref().unwrap(),
                        "log spacing needs positive ends",
                        "> 0",
                    ));
                }
                if npv > 1 && t0 == f {
                    return Err(ctx.bad(&format!("{key}.to"), t, "empty range", "to != from"));
                }
                grid(f, t0, npv as usize, lg)
            }
            _ => {
                return Err(ctx.bad(
                    &format!("{key}.path"),
                    &sw.path,
                    "a sweep needs either `values` or `from`, `to` and `points`",
                    "values = [...] | from, to, points[, spacing]",
                ))
            }
        };
        places.push(base.place(
            &ctx,
            &key,
            &sw.path,
            &values,
            sw.values.as_ref().map(|x| x.span()),
        )?);
        sweeps.push(Sweep {
            path: sw.path.get_ref().clone(),
            values,
        });
    }
    let mut req = Requirements::default();
    if let Some(m) = &raw.margins {
        if let Some(v) = &m.min_decay_rate_1_s {
            req.min_decay_rate_1_s = Some(ctx.finite("margins.min_decay_rate_1_s", v)?);
        }
        if let Some(v) = &m.min_decay_rate_over_range_1_s {
            req.min_decay_rate_over_range_1_s =
                Some(ctx.finite("margins.min_decay_rate_over_range_1_s", v)?);
        }
        if let Some(v) = &m.min_damping_ratio {
            let z = ctx.finite("margins.min_damping_ratio", v)?;
            if !(0.0..1.0).contains(&z) {
                return Err(ctx.bad(
                    "margins.min_damping_ratio",
                    v,
                    "a damping ratio margin must be in [0, 1)",
                    "0 <= min_damping_ratio < 1",
                ));
            }
            req.min_damping_ratio = Some(z);
        }
        if let Some(v) = &m.min_threshold_ratio {
            let r = ctx.finite("margins.min_threshold_ratio", v)?;
            if r <= 0.0 {
                return Err(ctx.bad(
                    "margins.min_threshold_ratio",
                    v,
                    "a speed ratio margin must be positive",
                    "> 0 (typically >= 1)",
                ));
            }
            req.min_threshold_ratio = Some(r);
        }
        if let Some(v) = &m.min_log_decrement {
            let d = ctx.finite("margins.min_log_decrement", v)?;
            if d < 0.0 {
                return Err(ctx.bad(
                    "margins.min_log_decrement",
                    v,
                    "a log decrement margin below zero allows unstable modes",
                    ">= 0 (API 684 screening: 0.1)",
                ));
            }
            req.min_log_decrement = Some(d);
        }
        if let Some(v) = &m.separation {
            let allowed = "\"api617\" or a margin in percent, 0 <= margin < 100";
            req.separation = Some(match v.get_ref() {
                toml::Value::String(s) if s == "api617" => crate::study::SeparationRule::Api617,
                toml::Value::Float(p) if p.is_finite() && (0.0..100.0).contains(p) => {
                    crate::study::SeparationRule::Percent(*p)
                }
                toml::Value::Integer(p) if (0..100).contains(p) => {
                    crate::study::SeparationRule::Percent(*p as f64)
                }
                _ => {
                    return Err(ctx.bad(
                        "margins.separation",
                        v,
                        "unknown separation rule",
                        allowed,
                    ))
                }
            });
        }
    }
    if let Some(m) = &raw.margins {
        let spin_up = |key: &str, v: &Spanned<f64>| -> Result<f64, StudyError> {
            let x = ctx.finite(key, v)?;
            if base.config.spin_up.is_none() {
                return Err(ctx.bad(
                    key,
                    v,
                    &format!("the base `{}` has no [spin_up] section to run", base.rel),
                    "a spin-up margin with a base that spins the rotor up ([spin_up], docs/config.md)",
                ));
            }
            if x <= 0.0 {
                return Err(ctx.bad(key, v, "a largest peak must be positive", "> 0"));
            }
            Ok(x)
        };
        if let Some(v) = &m.max_spin_up_whirl_m {
            let key = "margins.max_spin_up_whirl_m";
            req.max_spin_up_whirl_m = Some(spin_up(key, v)?);
            if base
                .config
                .system
                .as_ref()
                .is_some_and(|s| s.n_bodies() < 2)
            {
                return Err(ctx.bad(
                    key,
                    v,
                    "the base has one body: no relative whirl of two centres of mass",
                    "a base of two bodies or more",
                ));
            }
        }
        if let Some(v) = &m.max_spin_up_force_n {
            req.max_spin_up_force_n = Some(spin_up("margins.max_spin_up_force_n", v)?);
        }
    }
    // a base that spins up gives points with a spin-up run: its signature says so, so that the
    // point files of a build that did not run it are not resumed as if they had
    let runs = if base.config.spin_up.is_some() {
        "\u{0}spin-up runs"
    } else {
        ""
    };
    let signature = format!(
        "{:016x}",
        fnv(format!(
            "{}\u{0}{}\u{0}{}{runs}",
            env!("CARGO_PKG_VERSION"),
            src,
            base_text
        )
        .as_bytes())
    );
    let uncertainty = match &raw.uncertainty {
        None => None,
        Some(u) => {
            if let Some(sw) = raw.sweep.first() {
                return Err(ctx.bad(
                    "sweep[0].path",
                    &sw.path,
                    "a study either sweeps a grid or samples an uncertainty, not both",
                    "[[sweep]] tables or an [uncertainty] table",
                ));
            }
            let (sampling, p) = sampling(&ctx, &base, u, src)?;
            places = p;
            Some(sampling)
        }
    };
    let mut build = grid_builder(p.clone(), base_name, base_text, base_raw, places);
    if let Some(pl) = uncertainty
        .as_ref()
        .and_then(|u| u.rerun.as_ref())
        .map(|r| r.places.clone())
    {
        // a sample's values (one per parameter) become the numbers of its places
        let inner = build;
        build = Arc::new(move |params: &[(String, f64)]| {
            let values: Vec<f64> = params.iter().map(|x| x.1).collect();
            let numbers: Vec<(String, f64)> = if params.is_empty() {
                Vec::new()
            } else {
                pl.iter()
                    .map(|q| (params[q.parameter].0.clone(), q.value(&values)))
                    .collect()
            };
            inner(&numbers)
        });
    }
    let modes = match &raw.speed.modes {
        None => crate::analysis::linear::ModeSelection::All,
        Some(m) => m.get_ref().parse().map_err(|e: String| {
            ctx.bad(
                "speed.modes",
                m,
                &e,
                "\"all\", \"lowest:K\" or \"nearest:F:K\" (K >= 1 modes, F rad/s)",
            )
        })?,
    };
    let study = Study {
        title: raw.title.unwrap_or_else(|| p.clone()),
        points: Points::Grid(build),
        speeds_rad_s: speeds,
        operating_rad_s: operating,
        operating_range_rad_s: operating_range,
        frequency_max_rad_s: frequency_max,
        orders,
        modes,
        sweeps,
        requirements: req,
        signature,
        uncertainty,
    };
    // every point must give a valid system: check them all now, before any output
    study.check_points()?;
    Ok(study)
}

/// The speed grid of keys `speed.from_rad_s`, `to_rad_s`, `points` and `spacing`.
pub(crate) fn speed_grid(
    ctx: &Ctx<'_>,
    from_rad_s: &Spanned<f64>,
    to_rad_s: &Spanned<f64>,
    points: &Spanned<i64>,
    spacing: &Option<Spanned<String>>,
) -> Result<Vec<f64>, StudyError> {
    let from = ctx.finite("speed.from_rad_s", from_rad_s)?;
    let to = ctx.finite("speed.to_rad_s", to_rad_s)?;
    if from < 0.0 {
        return Err(ctx.bad("speed.from_rad_s", from_rad_s, "negative speed", ">= 0"));
    }
    let max_speed = crate::config::ranges::Quantity::AngularRate.range().max;
    if to > max_speed {
        return Err(ctx.bad(
            "speed.to_rad_s",
            to_rad_s,
            "out of range",
            &format!("<= {max_speed:e} rad/s"),
        ));
    }
    if to <= from {
        return Err(ctx.bad(
            "speed.to_rad_s",
            to_rad_s,
            "empty speed range",
            "to_rad_s > from_rad_s",
        ));
    }
    let n = *points.get_ref();
    if !(2..=1_000_000).contains(&n) {
        return Err(ctx.bad(
            "speed.points",
            points,
            "too few or too many speeds",
            "2 ..= 1000000",
        ));
    }
    let log = ctx.spacing("speed.spacing", spacing)?;
    if log && from <= 0.0 {
        return Err(ctx.bad(
            "speed.from_rad_s",
            from_rad_s,
            "log spacing needs a positive start",
            "> 0 with spacing = \"log\"",
        ));
    }
    Ok(grid(from, to, n as usize, log))
}

/// The base configuration of a study or design file, read and parsed once.
pub(crate) struct Base {
    /// Its path as given to messages.
    pub(crate) name: String,
    /// Its text.
    pub(crate) text: String,
    /// Its raw mirror.
    pub(crate) raw: RawConfig,
    /// Its validated form.
    pub(crate) config: config::Config,
    /// The `base` key as written.
    pub(crate) rel: String,
}

/// Reads the file that key `base` of `path` names (relative to it); it must be a valid
/// configuration of a system of bodies.
pub(crate) fn read_base(
    ctx: &Ctx<'_>,
    path: &Path,
    base: &Spanned<String>,
) -> Result<Base, StudyError> {
    let base_path = path.parent().unwrap_or(Path::new(".")).join(base.get_ref());
    let text = std::fs::read_to_string(&base_path).map_err(|e| {
        ctx.bad(
            "base",
            base,
            &format!("cannot read `{}`: {e}", base_path.display()),
            "a configuration file, relative to this file",
        )
    })?;
    let name = base_path.display().to_string();
    let as_base = |e| StudyError::Point {
        index: 0,
        params: "base".into(),
        source: Box::new(e),
    };
    let raw = config::parse_raw(&name, &text).map_err(as_base)?;
    let cfg = config::validate_raw(&name, &text, raw.clone()).map_err(as_base)?;
    if cfg.system.is_none() {
        return Err(ctx.bad(
            "base",
            base,
            "the base has no [[body]] system",
            "a configuration with [[body]] tables",
        ));
    }
    Ok(Base {
        name,
        text,
        raw,
        config: cfg,
        rel: base.get_ref().clone(),
    })
}

impl Base {
    /// The places in the base of the numbers `path` names (entry `key` of the file of `ctx`),
    /// each of `values` checked to fit them (whole numbers for counts, delays and seeds).
    pub(crate) fn place(
        &self,
        ctx: &Ctx<'_>,
        key: &str,
        path: &Spanned<String>,
        values: &[f64],
        values_at: Option<std::ops::Range<usize>>,
    ) -> Result<SweepPlaces, StudyError> {
        let doc =
            toml_edit::ImDocument::parse(self.text.as_str()).map_err(|e| ConfigError::Parse {
                path: self.name.clone(),
                message: e.to_string().trim_end().to_string(),
            })?;
        let spans = sweep::resolve(&doc, path.get_ref());
        if spans.is_empty() {
            return Err(ctx.bad(
                &format!("{key}.path"),
                path,
                &format!("`{}` names no numeric field of the base `{}`", path.get_ref(), self.rel),
                "a dotted path such as spring[*].stiffness_n_m, body[=body1].mass_kg, damper[2].damping_n_s_m",
            ));
        }
        for &v in values {
            sweep::set_at(&mut self.raw.clone(), &spans, v).map_err(|reason| {
                let at = values_at.clone().unwrap_or(path.span());
                ConfigError::Invalid(Box::new(config::Invalid {
                    path: ctx.path.into(),
                    line: ctx.line(at.start),
                    key: format!("{key}.values"),
                    value: None,
                    reason,
                    allowed: format!("values that `{}` can take", path.get_ref()),
                }))
            })?;
        }
        let base_ctx = config::Ctx {
            path: &self.name,
            src: &self.text,
        };
        Ok(SweepPlaces {
            key: key.into(),
            study_line: ctx.line(path.span().start),
            base_lines: spans.iter().map(|r| base_ctx.line(r.start)).collect(),
            spans,
        })
    }
}

/// Where one sweep entry's numbers are written in the base file.
pub(crate) struct SweepPlaces {
    /// `sweep[i]`.
    pub(crate) key: String,
    /// The entry's line in the study file.
    pub(crate) study_line: usize,
    /// Byte ranges of the swept numbers in the base file.
    pub(crate) spans: Vec<std::ops::Range<usize>>,
    /// Their lines.
    pub(crate) base_lines: Vec<usize>,
}

/// A study point whose swept values make the base configuration invalid: the study file and
/// its sweep entries, then the base file's error at the line of the field.
#[derive(Debug, thiserror::Error)]
#[error("{entries}: {source}")]
pub struct SweptPointError {
    /// The sweep entries responsible, as `study.toml:12: sweep[0] `path` = value`.
    pub entries: String,
    /// The base configuration's error.
    pub source: ConfigError,
}

/// A builder of whole configurations from (path, value) pairs in the order of its places.
pub(crate) type ConfigBuilder =
    Arc<dyn Fn(&[(String, f64)]) -> Result<config::Config, Box<SweptPointError>> + Send + Sync>;

/// The builder of grid points: [`config_builder`] and the system it gives.
fn grid_builder(
    study: String,
    base_name: String,
    base_text: String,
    base: RawConfig,
    places: Vec<SweepPlaces>,
) -> PointBuilder {
    let n = places.len();
    let lines: Vec<(String, usize)> = places
        .iter()
        .map(|p| (p.key.clone(), p.study_line))
        .collect();
    let build = config_builder(study.clone(), base_name.clone(), base_text, base, places);
    Arc::new(move |params: &[(String, f64)]| {
        let mut cfg = build(params)?;
        // the run `freerotor simulate` makes of the point's file, under its default step budget
        cfg.sim.max_steps = crate::numerics::budget::Budget::default()
            .max_steps
            .min(u64::from(u32::MAX)) as u32;
        let spin_up = match (&cfg.spin_up, &cfg.system) {
            (Some(spec), Some(sys)) => Some(SpinUpSetup {
                spec: spec.clone(),
                initial_state: cfg
                    .initial_state
                    .clone()
                    .unwrap_or_else(|| vec![0.0; sys.state_len()]),
                options: cfg.loop_options(crate::model::system::Formulation::Nonlinear),
            }),
            _ => None,
        };
        let sys: System = cfg.system.take().ok_or_else(|| {
            let entries = (0..n)
                .map(|k| {
                    format!(
                        "{study}:{}: {} `{}` = {}",
                        lines[k].1, lines[k].0, params[k].0, params[k].1
                    )
                })
                .collect::<Vec<_>>()
                .join("; ");
            Box::new(SweptPointError {
                entries,
                source: ConfigError::Missing {
                    path: base_name.clone(),
                    key: "body".into(),
                    hint: "a study point needs a system of [[body]] tables".into(),
                },
            })
        })?;
        Ok(PointSetup {
            system: sys,
            control: cfg.control,
            spin_up,
        })
    })
}

/// The builder of configurations: the base's raw mirror, read once, with the numbers at
/// `places` set and validated as the file is (with its `[control]` section); an error names the
/// entries (of the study or design file `study`) whose fields it is on.
pub(crate) fn config_builder(
    study: String,
    base_name: String,
    base_text: String,
    base: RawConfig,
    places: Vec<SweepPlaces>,
) -> ConfigBuilder {
    Arc::new(move |params: &[(String, f64)]| {
        let mut raw = base.clone();
        for ((path, v), pl) in params.iter().zip(&places) {
            sweep::set_at(&mut raw, &pl.spans, *v).map_err(|reason| {
                Box::new(SweptPointError {
                    entries: format!("{study}:{}: {} `{path}` = {v}", pl.study_line, pl.key),
                    source: ConfigError::Missing {
                        path: base_name.clone(),
                        key: path.clone(),
                        hint: reason,
                    },
                })
            })?;
        }
        let wrap = |e: ConfigError| {
            // name the sweep entry whose field the error is on, or all of them
            let line = match &e {
                ConfigError::Invalid(inv) => Some(inv.line),
                _ => None,
            };
            let on: Vec<usize> = (0..places.len())
                .filter(|&k| line.is_some_and(|l| places[k].base_lines.contains(&l)))
                .collect();
            let pick: Vec<usize> = if on.is_empty() {
                (0..places.len()).collect()
            } else {
                on
            };
            let entries = pick
                .iter()
                .map(|&k| {
                    let (path, v) = &params[k];
                    format!(
                        "{study}:{}: {} `{path}` = {v}",
                        places[k].study_line, places[k].key
                    )
                })
                .collect::<Vec<_>>()
                .join("; ");
            Box::new(SweptPointError { entries, source: e })
        };
        config::validate_raw(&base_name, &base_text, raw).map_err(wrap)
    })
}

impl Base {
    /// The number written at the first place of `pl` in the base (NaN where it does not read
    /// as one).
    pub(crate) fn number_at(&self, pl: &SweepPlaces) -> f64 {
        self.number_at_span(pl, 0)
    }

    /// The number written at place `j` of `pl`.
    pub(crate) fn number_at_span(&self, pl: &SweepPlaces, j: usize) -> f64 {
        self.text[pl.spans[j].clone()]
            .trim()
            .replace('_', "")
            .parse()
            .unwrap_or(f64::NAN)
    }
}

/// The `[uncertainty]` table: the sampling it describes and the places of its parameters in the
/// base.
pub(crate) fn sampling(
    ctx: &Ctx<'_>,
    base: &Base,
    u: &RawUncertainty,
    src: &str,
) -> Result<(crate::study::uncertainty::Sampling, Vec<SweepPlaces>), StudyError> {
    use crate::study::uncertainty::{Distribution, Parameter, Place, Rerun, Sampling};
    let n = *u.samples.get_ref();
    if !(1..=1_000_000).contains(&n) {
        return Err(ctx.bad(
            "uncertainty.samples",
            &u.samples,
            "no samples or too many",
            "1 ..= 1000000",
        ));
    }
    let seed = match &u.seed {
        None => 1,
        Some(v) if *v.get_ref() >= 0 => *v.get_ref() as u64,
        Some(v) => {
            return Err(ctx.bad(
                "uncertainty.seed",
                v,
                "a negative seed",
                "a whole number >= 0",
            ))
        }
    };
    let confidence = match &u.confidence {
        None => 0.95,
        Some(v) => {
            let c = ctx.finite("uncertainty.confidence", v)?;
            if !(c > 0.0 && c < 1.0) {
                return Err(ctx.bad(
                    "uncertainty.confidence",
                    v,
                    "a confidence level is a probability",
                    "0 < confidence < 1 (e.g. 0.95)",
                ));
            }
            c
        }
    };
    let required_probability = match &u.required_probability {
        None => None,
        Some(v) => {
            let q = ctx.finite("uncertainty.required_probability", v)?;
            if !(0.0..=1.0).contains(&q) {
                return Err(ctx.bad(
                    "uncertainty.required_probability",
                    v,
                    "not a probability",
                    "0 <= required_probability <= 1",
                ));
            }
            Some(q)
        }
    };
    let worst = match &u.worst {
        None => 5,
        Some(v) if (0..=1000).contains(v.get_ref()) => *v.get_ref() as usize,
        Some(v) => {
            return Err(ctx.bad(
                "uncertainty.worst",
                v,
                "how many worst samples the report lists",
                "0 ..= 1000",
            ))
        }
    };
    if u.parameter.is_empty() {
        return Err(ctx.bad(
            "uncertainty.samples",
            &u.samples,
            "no uncertain parameter",
            "one [[uncertainty.parameter]] table or more",
        ));
    }
    let mut parameters = Vec::new();
    let mut places = Vec::new();
    let mut rerun_places = Vec::new();
    for (k, rp) in u.parameter.iter().enumerate() {
        let key = format!("uncertainty.parameter[{k}]");
        // where the field is, and its value in the base (the default mean)
        let pl = base.place(ctx, &key, &rp.path, &[], None)?;
        let base_value = base.number_at(&pl);
        let same = (0..pl.spans.len()).all(|j| base.number_at_span(&pl, j) == base_value);
        let opt = |name: &str, v: &Option<Spanned<f64>>| -> Result<Option<f64>, StudyError> {
            v.as_ref()
                .map(|x| ctx.finite_or_infinite(&format!("{key}.{name}"), x))
                .transpose()
        };
        let (mean_v, sd_v, rel_v, min_v, max_v) = (
            opt("mean", &rp.mean)?,
            opt("sd", &rp.sd)?,
            opt("relative_sd", &rp.relative_sd)?,
            opt("min", &rp.min)?,
            opt("max", &rp.max)?,
        );
        let kind = rp.distribution.get_ref().as_str();
        let allowed_kinds = "\"normal\", \"truncated_normal\", \"uniform\" or \"lognormal\"";
        let scale = rp.scale.as_ref().is_some_and(|b| *b.get_ref());
        let mean = || -> Result<f64, StudyError> {
            match mean_v {
                None if scale => Ok(1.0),
                Some(m) if m.is_finite() => Ok(m),
                Some(_) => Err(ctx.bad(
                    &format!("{key}.mean"),
                    rp.mean.as_ref().unwrap(),
                    "not a finite number",
                    "a finite mean",
                )),
                None if same && base_value.is_finite() => Ok(base_value),
                None => Err(ctx.bad(
                    &format!("{key}.path"),
                    &rp.path,
                    "the fields it names differ in the base, so it has no default mean",
                    "give `mean`, or `scale = true` to scatter each field about its own value",
                )),
            }
        };
        let sd = |m: f64| -> Result<f64, StudyError> {
            match (sd_v, rel_v) {
                (Some(_), Some(_)) => Err(ctx.bad(
                    &format!("{key}.relative_sd"),
                    rp.relative_sd.as_ref().unwrap(),
                    "give the spread once",
                    "sd or relative_sd",
                )),
                (Some(s), None) => Ok(s),
                (None, Some(r)) => Ok(r * m.abs()),
                (None, None) => Err(ctx.bad(
                    &format!("{key}.distribution"),
                    &rp.distribution,
                    "a normal or log-normal parameter needs its spread",
                    "sd = … or relative_sd = … (0.1 = 10 % of the mean)",
                )),
            }
        };
        let unused = |names: &[(&str, bool)]| -> Result<(), StudyError> {
            for (name, given) in names {
                if *given {
                    return Err(ctx.bad(
                        &format!("{key}.{name}"),
                        &rp.distribution,
                        &format!("`{name}` has no meaning for a {kind} distribution"),
                        match kind {
                            "uniform" => "min and max",
                            "truncated_normal" => "mean, sd or relative_sd, min and/or max",
                            _ => "mean, sd or relative_sd",
                        },
                    ));
                }
            }
            Ok(())
        };
        let d = match kind {
            "normal" | "lognormal" => {
                unused(&[("min", min_v.is_some()), ("max", max_v.is_some())])?;
                let m = mean()?;
                let s = sd(m)?;
                if kind == "normal" {
                    Distribution::Normal { mean: m, sd: s }
                } else {
                    Distribution::LogNormal { mean: m, sd: s }
                }
            }
            "truncated_normal" => {
                let m = mean()?;
                let s = sd(m)?;
                if min_v.is_none() && max_v.is_none() {
                    return Err(ctx.bad(
                        &format!("{key}.distribution"),
                        &rp.distribution,
                        "a truncated normal needs a bound",
                        "min = … and/or max = …",
                    ));
                }
                Distribution::TruncatedNormal {
                    mean: m,
                    sd: s,
                    min: min_v.filter(|x| x.is_finite()),
                    max: max_v.filter(|x| x.is_finite()),
                }
            }
            "uniform" => {
                unused(&[
                    ("mean", mean_v.is_some()),
                    ("sd", sd_v.is_some()),
                    ("relative_sd", rel_v.is_some()),
                ])?;
                match (min_v, max_v) {
                    (Some(a), Some(b)) => Distribution::Uniform { min: a, max: b },
                    _ => {
                        return Err(ctx.bad(
                            &format!("{key}.distribution"),
                            &rp.distribution,
                            "a uniform parameter needs both ends",
                            "min = … and max = …",
                        ))
                    }
                }
            }
            _ => {
                return Err(ctx.bad(
                    &format!("{key}.distribution"),
                    &rp.distribution,
                    "unknown distribution",
                    allowed_kinds,
                ))
            }
        };
        d.check().map_err(|reason| {
            ctx.bad(
                &format!("{key}.distribution"),
                &rp.distribution,
                &reason,
                "a proper distribution",
            )
        })?;
        // the values the field can take (whole numbers for counts, say)
        let probe: Vec<f64> = [d.quantile(0.001), d.quantile(0.5), d.quantile(0.999)]
            .iter()
            .map(|q| if scale { q * base_value } else { *q })
            .collect();
        base.place(ctx, &key, &rp.path, &probe, Some(rp.distribution.span()))?;
        parameters.push(Parameter {
            path: rp.path.get_ref().clone(),
            distribution: d,
            scale,
        });
        // one place per number: a scaled parameter writes factor × each number's own value
        for (j, (r, &line)) in pl.spans.iter().zip(&pl.base_lines).enumerate() {
            let b = base.number_at_span(&pl, j);
            if scale && !b.is_finite() {
                return Err(ctx.bad(
                    &format!("{key}.path"),
                    &rp.path,
                    "a factor needs the fields' base values written as plain decimal numbers",
                    "fields such as 2000.0 or 1.5e3 in the base",
                ));
            }
            rerun_places.push(Place {
                parameter: k,
                span: [r.start, r.end],
                base: scale.then_some(b),
            });
            places.push(SweepPlaces {
                key: pl.key.clone(),
                study_line: pl.study_line,
                spans: vec![r.clone()],
                base_lines: vec![line],
            });
        }
    }
    let rerun = Rerun {
        base_text: base.text.clone(),
        places: rerun_places,
        study_text: one_design_study(src),
    };
    Ok((
        Sampling {
            samples: n as usize,
            seed,
            confidence,
            required_probability,
            worst,
            parameters,
            rerun: Some(rerun),
        },
        places,
    ))
}

/// The study file `src` without its uncertainty tables, its `base` key `@BASE@` and its title
/// followed by `@SAMPLE@`: the template of a study of one sample.
fn one_design_study(src: &str) -> String {
    let Ok(mut doc) = src.parse::<toml_edit::DocumentMut>() else {
        return String::new();
    };
    doc.remove("uncertainty");
    let title = doc
        .get("title")
        .and_then(|t| t.as_str())
        .unwrap_or("study")
        .to_string();
    doc["title"] = toml_edit::value(format!("{title}: @SAMPLE@"));
    doc["base"] = toml_edit::value("@BASE@");
    // the study's own opening comments describe the uncertainty study, not one design
    let text = doc.to_string();
    text.lines()
        .skip_while(|l| l.trim().is_empty() || l.trim_start().starts_with('#'))
        .map(|l| format!("{l}\n"))
        .collect()
}
