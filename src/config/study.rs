//! Study files (`config/*.study.toml`, keys in `docs/config.md`): the raw mirror, its validation
//! (errors name the key, the line and the allowed range) and the [`Study`] it gives, whose grid
//! points are the base configuration with the swept fields set.

use crate::config::{self, ConfigError};
use crate::model::system::System;
use crate::study::{
    fnv, grid, io_error as io, PointBuilder, Points, Requirements, Study, StudyError, Sweep,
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
    min_damping_ratio: Option<Spanned<f64>>,
    min_threshold_ratio: Option<Spanned<f64>>,
}
struct Ctx<'a> {
    path: &'a str,
    src: &'a str,
}

impl Ctx<'_> {
    fn line(&self, off: usize) -> usize {
        self.src[..off.min(self.src.len())]
            .bytes()
            .filter(|&b| b == b'\n')
            .count()
            + 1
    }
    fn bad<T>(&self, key: &str, v: &Spanned<T>, reason: &str, allowed: &str) -> StudyError {
        StudyError::Invalid {
            path: self.path.into(),
            line: self.line(v.span().start),
            key: key.into(),
            reason: reason.into(),
            allowed: allowed.into(),
        }
    }
    fn finite(&self, key: &str, v: &Spanned<f64>) -> Result<f64, StudyError> {
        let x = *v.get_ref();
        if x.is_finite() {
            Ok(x)
        } else {
            Err(self.bad(key, v, "not a finite number", "finite numbers"))
        }
    }
    fn spacing(&self, key: &str, v: &Option<Spanned<String>>) -> Result<bool, StudyError> {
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
    let raw: RawStudy = toml::from_str(src).map_err(|e| StudyError::Parse {
        path: p.clone(),
        message: e.to_string().trim_end().to_string(),
    })?;
    let ctx = Ctx { path: &p, src };
    let base_path = path
        .parent()
        .unwrap_or(Path::new("."))
        .join(raw.base.get_ref());
    let base_text = std::fs::read_to_string(&base_path).map_err(|e| {
        ctx.bad(
            "base",
            &raw.base,
            &format!("cannot read `{}`: {e}", base_path.display()),
            "a configuration file, relative to the study file",
        )
    })?;
    // the base itself must be a valid system of bodies
    let cfg = config::parse(&base_path.display().to_string(), &base_text).map_err(|e| {
        StudyError::Point {
            index: 0,
            params: "base".into(),
            source: Box::new(e),
        }
    })?;
    if cfg.system.is_none() {
        return Err(ctx.bad(
            "base",
            &raw.base,
            "the base has no [[body]] system",
            "a configuration with [[body]] tables",
        ));
    }
    let s = &raw.speed;
    let from = ctx.finite("speed.from_rad_s", &s.from_rad_s)?;
    let to = ctx.finite("speed.to_rad_s", &s.to_rad_s)?;
    if from < 0.0 {
        return Err(ctx.bad("speed.from_rad_s", &s.from_rad_s, "negative speed", ">= 0"));
    }
    if to <= from {
        return Err(ctx.bad(
            "speed.to_rad_s",
            &s.to_rad_s,
            "empty speed range",
            "to_rad_s > from_rad_s",
        ));
    }
    let n = *s.points.get_ref();
    if !(2..=1_000_000).contains(&n) {
        return Err(ctx.bad(
            "speed.points",
            &s.points,
            "too few or too many speeds",
            "2 ..= 1000000",
        ));
    }
    let log = ctx.spacing("speed.spacing", &s.spacing)?;
    if log && from <= 0.0 {
        return Err(ctx.bad(
            "speed.from_rad_s",
            &s.from_rad_s,
            "log spacing needs a positive start",
            "> 0 with spacing = \"log\"",
        ));
    }
    let speeds = grid(from, to, n as usize, log);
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
    let base_value: toml::Table = toml::from_str(&base_text).map_err(|e| StudyError::Parse {
        path: base_path.display().to_string(),
        message: e.to_string(),
    })?;
    let mut sweeps = Vec::new();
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
        // the path must name at least one numeric field of the base
        let mut probe = base_value.clone();
        let hits = set_path(&mut probe, sw.path.get_ref(), values[0]);
        if hits == 0 {
            return Err(ctx.bad(
                &format!("{key}.path"),
                &sw.path,
                &format!("`{}` names no numeric field of the base `{}`", sw.path.get_ref(), raw.base.get_ref()),
                "a dotted path such as spring[*].stiffness_n_m, body[=body1].mass_kg, damper[2].damping_n_s_m",
            ));
        }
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
    }
    let signature = format!(
        "{:016x}",
        fnv(format!(
            "{}\u{0}{}\u{0}{}",
            env!("CARGO_PKG_VERSION"),
            src,
            base_text
        )
        .as_bytes())
    );
    let build = grid_builder(base_path.display().to_string(), base_value);
    let study = Study {
        title: raw.title.unwrap_or_else(|| p.clone()),
        points: Points::Grid(build),
        speeds_rad_s: speeds,
        operating_rad_s: operating,
        orders,
        sweeps,
        requirements: req,
        signature,
    };
    // every point must give a valid system: check them all now, before any output
    study.check_points()?;
    Ok(study)
}

/// Sets every numeric field the path addresses to `v`; returns how many were set.
/// Path segments are separated by `.`; `name[i]` picks element `i` of an array of tables,
/// `name[*]` all of them, `name[=label]` the one whose `name` key is `label`.
pub fn set_path(t: &mut toml::Table, path: &str, v: f64) -> usize {
    let segs: Vec<&str> = path.split('.').collect();
    set_rec(t, &segs, v)
}

fn set_rec(t: &mut toml::Table, segs: &[&str], v: f64) -> usize {
    let Some((first, rest)) = segs.split_first() else {
        return 0;
    };
    let (name, sel) = match first.find('[') {
        Some(i) if first.ends_with(']') => (&first[..i], Some(&first[i + 1..first.len() - 1])),
        _ => (*first, None),
    };
    let Some(val) = t.get_mut(name) else {
        return 0;
    };
    match (val, sel) {
        (toml::Value::Array(items), Some(sel)) => {
            let mut n = 0;
            for (i, it) in items.iter_mut().enumerate() {
                let pick = match sel {
                    "*" => true,
                    s if s.starts_with('=') => {
                        it.get("name").and_then(|x| x.as_str()) == Some(&s[1..])
                    }
                    s => s.parse::<usize>().ok() == Some(i),
                };
                if !pick {
                    continue;
                }
                match it {
                    toml::Value::Table(tt) if !rest.is_empty() => n += set_rec(tt, rest, v),
                    x @ (toml::Value::Float(_) | toml::Value::Integer(_)) if rest.is_empty() => {
                        *x = toml::Value::Float(v);
                        n += 1;
                    }
                    _ => {}
                }
            }
            n
        }
        (toml::Value::Table(tt), None) if !rest.is_empty() => set_rec(tt, rest, v),
        (x @ (toml::Value::Float(_) | toml::Value::Integer(_)), None) if rest.is_empty() => {
            *x = toml::Value::Float(v);
            1
        }
        _ => 0,
    }
}

/// The builder of grid points: the base table with the swept fields set, validated as a
/// configuration with its `[control]` section.
fn grid_builder(base_path: String, base: toml::Table) -> PointBuilder {
    Arc::new(move |params: &[(String, f64)]| {
        let mut t = base.clone();
        for (p, v) in params {
            set_path(&mut t, p, *v);
        }
        let s = toml::to_string(&t)
            .map_err(|e| Box::new(e) as Box<dyn std::error::Error + Send + Sync>)?;
        let label = format!(
            "{base_path} with {}",
            params
                .iter()
                .map(|(k, v)| format!("{k}={v}"))
                .collect::<Vec<_>>()
                .join(", ")
        );
        let cfg = config::parse(&label, &s).map_err(Box::new)?;
        let sys: System = cfg.system.ok_or_else(|| {
            Box::new(ConfigError::Missing {
                path: label.clone(),
                key: "body".into(),
                hint: "a study point needs a system of [[body]] tables".into(),
            })
        })?;
        Ok((sys, cfg.control))
    })
}
