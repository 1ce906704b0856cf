//! Batch stability studies: study files, sweeps, per-point analysis, resume and shards.
//!
//! A study (`config/*.study.toml`, keys in `docs/config.md`) names a base configuration, the
//! parameters to sweep (any numeric field of the base, addressed by its path), the speed range,
//! the operating speed and the required margins. Every point of the sweep grid is analysed
//! ([`crate::analysis::campbell`]) and written at once, atomically, to `points/p#####.json` in the output
//! folder; a study started again skips the points already there, so an interrupted study loses
//! no finished work. `--shard K/N` computes every N-th point; [`collect`] and [`write_report`] join the point files
//! of one or several folders into `report.json`, `modes.csv` and `index.html`.

use crate::analysis::campbell::{campbell_threads, Campbell};
use crate::analysis::linear::{modes, Direction, LinearError, ModeKind};
use crate::config::{self, ConfigError};
use crate::model::system::System;
use crate::output::files::write_atomic;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use thiserror::Error;
use toml::Spanned;

/// Study errors.
#[derive(Debug, Error)]
pub enum StudyError {
    /// File access.
    #[error("{path}: {source}")]
    Io {
        /// Path.
        path: String,
        /// Cause.
        source: std::io::Error,
    },
    /// TOML syntax or shape.
    #[error("{path}: {message}")]
    Parse {
        /// Path.
        path: String,
        /// Message with line.
        message: String,
    },
    /// A value out of range.
    #[error("{path}:{line}: key `{key}`: {reason} (allowed: {allowed})")]
    Invalid {
        /// Study file.
        path: String,
        /// Line.
        line: usize,
        /// Key.
        key: String,
        /// Reason.
        reason: String,
        /// Allowed values.
        allowed: String,
    },
    /// A sweep point gives an invalid system.
    #[error("sweep point {index} ({params}): {source}")]
    Point {
        /// Point index.
        index: usize,
        /// Parameter values.
        params: String,
        /// The configuration error.
        source: Box<ConfigError>,
    },
    /// The linear analysis failed.
    #[error("point {index}: {source}")]
    Linear {
        /// Point index.
        index: usize,
        /// Cause.
        source: LinearError,
    },
    /// Output folder belongs to another study, or parts do not fit together.
    #[error("{0}")]
    Mismatch(String),
}

fn io(path: &Path, e: std::io::Error) -> StudyError {
    StudyError::Io {
        path: path.display().to_string(),
        source: e,
    }
}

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

/// Required margins at the operating speed.
#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq)]
pub struct Requirements {
    /// Least decay rate of any mode, 1/s.
    pub min_decay_rate_1_s: Option<f64>,
    /// Least damping ratio of any mode.
    pub min_damping_ratio: Option<f64>,
    /// Least ratio of the lowest instability threshold to the operating speed.
    pub min_threshold_ratio: Option<f64>,
}

/// One swept parameter.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Sweep {
    /// Path of the field in the base configuration.
    pub path: String,
    /// Values.
    pub values: Vec<f64>,
}

/// The systems a study analyses.
#[derive(Clone, Debug)]
pub enum Source {
    /// A base file and sweeps.
    File {
        /// Path of the base configuration.
        path: PathBuf,
        /// Its text.
        text: String,
    },
    /// Built-in systems (label, system).
    Builtin(Vec<(String, System)>),
}

/// A validated study.
#[derive(Clone, Debug)]
pub struct Study {
    /// Title.
    pub title: String,
    /// Where the systems come from.
    pub source: Source,
    /// Speed grid, rad/s.
    pub speeds_rad_s: Vec<f64>,
    /// Operating speed, rad/s.
    pub operating_rad_s: f64,
    /// Excitation orders for critical speeds.
    pub orders: Vec<f64>,
    /// Swept parameters (grid = Cartesian product).
    pub sweeps: Vec<Sweep>,
    /// Required margins.
    pub requirements: Requirements,
    /// A hash of everything the results depend on.
    pub signature: String,
}

fn fnv(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf29ce484222325;
    for b in bytes {
        h ^= *b as u64;
        h = h.wrapping_mul(0x100000001b3);
    }
    h
}

/// Rounds to 12 significant digits (grids computed through logarithms then print as 1000, not
/// 999.9999999999998).
fn round_sig(x: f64) -> f64 {
    if x == 0.0 || !x.is_finite() {
        return x;
    }
    let e = x.abs().log10().floor() as i32;
    if !(-280..=280).contains(&e) {
        return x;
    }
    let f = 10f64.powi(11 - e);
    (x * f).round() / f
}

fn grid(from: f64, to: f64, n: usize, log: bool) -> Vec<f64> {
    if n == 1 {
        return vec![from];
    }
    (0..n)
        .map(|i| {
            let t = i as f64 / (n - 1) as f64;
            round_sig(if log {
                (from.ln() + t * (to.ln() - from.ln())).exp()
            } else {
                from + t * (to - from)
            })
        })
        .collect()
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
    let study = Study {
        title: raw.title.unwrap_or_else(|| p.clone()),
        source: Source::File {
            path: base_path,
            text: base_text,
        },
        speeds_rad_s: speeds,
        operating_rad_s: operating,
        orders,
        sweeps,
        requirements: req,
        signature,
    };
    // every point must give a valid system: check them all now, before any output
    for i in 0..study.n_points() {
        study.system(i)?;
    }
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

impl Study {
    /// Number of points (systems) of the study.
    pub fn n_points(&self) -> usize {
        match &self.source {
            Source::Builtin(v) => v.len(),
            Source::File { .. } => self.sweeps.iter().map(|s| s.values.len()).product(),
        }
    }

    /// Parameter values of point `i` (sweep order, first sweep slowest).
    pub fn params(&self, mut i: usize) -> Vec<(String, f64)> {
        let mut out = vec![(String::new(), 0.0); self.sweeps.len()];
        for (k, s) in self.sweeps.iter().enumerate().rev() {
            let n = s.values.len();
            out[k] = (s.path.clone(), s.values[i % n]);
            i /= n;
        }
        out
    }

    /// Label of point `i`.
    pub fn label(&self, i: usize) -> String {
        match &self.source {
            Source::Builtin(v) => v[i].0.clone(),
            Source::File { .. } => {
                let p = self.params(i);
                if p.is_empty() {
                    "base".into()
                } else {
                    p.iter()
                        .map(|(k, v)| format!("{k}={v}"))
                        .collect::<Vec<_>>()
                        .join(", ")
                }
            }
        }
    }

    /// The system of point `i`.
    pub fn system(&self, i: usize) -> Result<System, StudyError> {
        Ok(self.system_and_control(i)?.0)
    }

    /// The system of point `i` and its controllers (`[control]` of the base, if any).
    pub fn system_and_control(
        &self,
        i: usize,
    ) -> Result<(System, Option<crate::config::control::ControlSpec>), StudyError> {
        match &self.source {
            Source::Builtin(v) => Ok((v[i].1.clone(), None)),
            Source::File { path, text } => {
                let mut t: toml::Table = toml::from_str(text).map_err(|e| StudyError::Parse {
                    path: path.display().to_string(),
                    message: e.to_string(),
                })?;
                for (p, v) in self.params(i) {
                    set_path(&mut t, &p, v);
                }
                let s = toml::to_string(&t).map_err(|e| StudyError::Mismatch(e.to_string()))?;
                let label = format!("{} with {}", path.display(), self.label(i));
                let point_err = |e| StudyError::Point {
                    index: i,
                    params: self.label(i),
                    source: Box::new(e),
                };
                let cfg = config::parse(&label, &s).map_err(point_err)?;
                let sys = cfg
                    .system
                    .ok_or_else(|| StudyError::Mismatch("no system".into()))?;
                let spec = crate::config::control::parse_control(&label, &s, &sys)
                    .map_err(point_err)?
                    .filter(|c| c.enabled);
                Ok((sys, spec))
            }
        }
    }
}

/// The built-in default study: the paper's four twin-body free rotors (Table 2) from 0 to
/// 2000 rad/s, operating at 1000 rad/s, margins reported without requirements.
pub fn default_study() -> Study {
    let systems: Vec<(String, System)> = (1..=4)
        .map(|c| (format!("case{c}"), crate::reference::twin::paper_case(c)))
        .collect();
    Study {
        title: "Built-in study: the four twin-body free rotors of Table 2, 0-2000 rad/s".into(),
        source: Source::Builtin(systems),
        speeds_rad_s: grid(0.0, 2000.0, 401, false),
        operating_rad_s: 1000.0,
        orders: vec![1.0],
        sweeps: Vec::new(),
        requirements: Requirements::default(),
        signature: format!("builtin-default-{}", env!("CARGO_PKG_VERSION")),
    }
}

/// Margins of one point at the operating speed.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Margins {
    /// Least decay rate of any mode at the operating speed, 1/s (negative: unstable).
    pub min_decay_rate_1_s: f64,
    /// Least damping ratio at the operating speed.
    pub min_damping_ratio: f64,
    /// The mode with the least decay rate: kind and direction.
    pub weakest_mode: String,
    /// Lowest speed at which a mode becomes unstable, rad/s (None: none in the range).
    pub threshold_rad_s: Option<f64>,
    /// `threshold / operating` (None: no threshold in the range).
    pub threshold_ratio: Option<f64>,
    /// With controllers in the study: the closed loop at the operating speed.
    pub closed_loop: Option<ClosedLoopMargins>,
    /// Pass/fail of each requirement: (name, required, actual, pass). With controllers, the
    /// decay-rate and damping-ratio requirements apply to the closed loop (the sampled loop for
    /// the decay rate), the threshold to the plant.
    pub checks: Vec<(String, f64, f64, bool)>,
    /// All requirements pass.
    pub pass: bool,
}

/// Closed-loop margins at the operating speed (constraints inactive).
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct ClosedLoopMargins {
    /// Least decay rate, continuous-time (ideal) controllers, 1/s.
    pub min_decay_rate_1_s: f64,
    /// Least damping ratio, continuous time.
    pub min_damping_ratio: f64,
    /// The weakest closed-loop mode.
    pub weakest_mode: String,
    /// Least decay rate of the sampled loop (zero-order hold at the control rates), 1/s.
    pub sampled_min_decay_rate_1_s: f64,
}

/// Result of one point.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct PointResult {
    /// Index in the study.
    pub index: usize,
    /// Label.
    pub label: String,
    /// Swept parameter values.
    pub params: Vec<(String, f64)>,
    /// Campbell diagram, thresholds and critical speeds.
    pub campbell: Campbell,
    /// Undamped critical speeds (λ = k ω), rad/s, for each order: (order, kind, speed).
    pub undamped_critical: Vec<(f64, ModeKind, f64)>,
    /// Margins at the operating speed.
    pub margins: Margins,
}

/// "rotational forward", "axial", …
fn mode_label(m: &crate::analysis::linear::Mode) -> String {
    match m.direction {
        Direction::None => m.kind.name().to_string(),
        d => format!("{} {}", m.kind.name(), d.name()),
    }
}

/// Analyses point `i`.
pub fn analyse(study: &Study, i: usize) -> Result<PointResult, StudyError> {
    let (sys, control) = study.system_and_control(i)?;
    let lin = |e| StudyError::Linear {
        index: i,
        source: e,
    };
    // the points already run in parallel on all cores: each diagram gets the cores left over
    let cores = std::thread::available_parallelism()
        .map(|x| x.get())
        .unwrap_or(1);
    let threads = (cores / study.n_points().max(1)).max(1);
    let c = campbell_threads(&sys, &study.speeds_rad_s, &study.orders, threads).map_err(lin)?;
    let mut undamped = Vec::new();
    for &k in &study.orders {
        for (kind, w) in crate::analysis::linear::critical_speeds_order(&sys, k).map_err(lin)? {
            if w >= study.speeds_rad_s[0] && w <= *study.speeds_rad_s.last().unwrap() {
                undamped.push((k, kind, w));
            }
        }
    }
    let op = modes(&sys, study.operating_rad_s).map_err(lin)?;
    let weakest = op
        .modes
        .iter()
        .min_by(|a, b| a.decay_rate_1_s.total_cmp(&b.decay_rate_1_s));
    let min_decay = weakest.map(|m| m.decay_rate_1_s).unwrap_or(f64::INFINITY);
    let min_zeta = op
        .modes
        .iter()
        .map(|m| m.damping_ratio)
        .fold(f64::INFINITY, f64::min);
    let threshold = c
        .thresholds
        .iter()
        .filter(|t| t.becomes_unstable)
        .map(|t| t.speed_rad_s)
        .fold(None, |a: Option<f64>, b| Some(a.map_or(b, |a| a.min(b))));
    // unstable already at the lowest speed of the range: the threshold is at or below it
    let unstable_at_start = c
        .branches
        .iter()
        .any(|b| b.speed_index.first() == Some(&0) && b.decay_rate_1_s[0] < 0.0);
    let threshold = if unstable_at_start {
        Some(study.speeds_rad_s[0])
    } else {
        threshold
    };
    let ratio = threshold.map(|t| t / study.operating_rad_s);
    let closed_loop = match &control {
        None => None,
        Some(spec) => {
            use crate::control::analysis::{closed_loop_modes, least_decay};
            let ctl = |e: crate::control::ControlError| {
                StudyError::Mismatch(format!("point {i}: closed loop: {e}"))
            };
            let cl = closed_loop_modes(&sys, spec, study.operating_rad_s).map_err(ctl)?;
            let w = cl
                .modes
                .iter()
                .min_by(|a, b| a.decay_rate_1_s.total_cmp(&b.decay_rate_1_s));
            Some(ClosedLoopMargins {
                min_decay_rate_1_s: w.map(|m| m.decay_rate_1_s).unwrap_or(f64::INFINITY),
                min_damping_ratio: cl
                    .modes
                    .iter()
                    .map(|m| m.damping_ratio)
                    .fold(f64::INFINITY, f64::min),
                weakest_mode: w.map(mode_label).unwrap_or_default(),
                sampled_min_decay_rate_1_s: least_decay(
                    &sys,
                    spec,
                    study.operating_rad_s,
                    1.0,
                    true,
                    &[],
                )
                .map_err(ctl)?,
            })
        }
    };
    let r = &study.requirements;
    let mut checks = Vec::new();
    let (decay_req, zeta_req) = match &closed_loop {
        Some(c) => (
            c.sampled_min_decay_rate_1_s.min(c.min_decay_rate_1_s),
            c.min_damping_ratio,
        ),
        None => (min_decay, min_zeta),
    };
    if let Some(req) = r.min_decay_rate_1_s {
        checks.push((
            "min_decay_rate_1_s".into(),
            req,
            decay_req,
            decay_req >= req,
        ));
    }
    if let Some(req) = r.min_damping_ratio {
        checks.push(("min_damping_ratio".into(), req, zeta_req, zeta_req >= req));
    }
    if let Some(req) = r.min_threshold_ratio {
        // no threshold in the range proves the margin only if the range reaches far enough
        let top = *study.speeds_rad_s.last().unwrap() / study.operating_rad_s;
        let actual = ratio.unwrap_or(top);
        let pass = match ratio {
            Some(x) => x >= req,
            None => top >= req,
        };
        checks.push(("min_threshold_ratio".into(), req, actual, pass));
    }
    let pass = checks.iter().all(|c| c.3);
    Ok(PointResult {
        index: i,
        label: study.label(i),
        params: study.params(i),
        campbell: c,
        undamped_critical: undamped,
        margins: Margins {
            min_decay_rate_1_s: min_decay,
            min_damping_ratio: min_zeta,
            weakest_mode: weakest.map(mode_label).unwrap_or_default(),
            closed_loop,
            threshold_rad_s: threshold,
            threshold_ratio: ratio,
            checks,
            pass,
        },
    })
}

/// Path of the file of point `i`.
pub fn point_file(out: &Path, i: usize) -> PathBuf {
    out.join("points").join(format!("p{i:05}.json"))
}

/// Header of an output folder.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Header {
    /// Study title.
    pub title: String,
    /// Study signature.
    pub signature: String,
    /// Number of points.
    pub n_points: usize,
    /// Speed grid.
    pub speeds_rad_s: Vec<f64>,
    /// Operating speed.
    pub operating_rad_s: f64,
    /// Requirements.
    pub requirements: Requirements,
    /// Sweeps.
    pub sweeps: Vec<Sweep>,
}

impl Study {
    /// The header written to `study.json`.
    pub fn header(&self) -> Header {
        Header {
            title: self.title.clone(),
            signature: self.signature.clone(),
            n_points: self.n_points(),
            speeds_rad_s: self.speeds_rad_s.clone(),
            operating_rad_s: self.operating_rad_s,
            requirements: self.requirements.clone(),
            sweeps: self.sweeps.clone(),
        }
    }
}

/// What a run did.
#[derive(Clone, Debug, Serialize)]
pub struct RunSummary {
    /// Points of the study (or of the shard).
    pub points_in_scope: usize,
    /// Points already in the folder (resumed).
    pub already_done: usize,
    /// Points computed by this run.
    pub computed: usize,
}

/// Computes the points of shard `shard = (k, n)` (1-based `k`; `(1, 1)` = all) not yet in
/// `out`, on all cores, writing each atomically as it finishes. `progress` is called after
/// every point with (done, total).
pub fn run(
    study: &Study,
    out: &Path,
    shard: (usize, usize),
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<RunSummary, StudyError> {
    std::fs::create_dir_all(out.join("points")).map_err(|e| io(out, e))?;
    let hpath = out.join("study.json");
    let header = study.header();
    if hpath.exists() {
        let old: Header =
            serde_json::from_slice(&std::fs::read(&hpath).map_err(|e| io(&hpath, e))?)
                .map_err(|e| StudyError::Mismatch(format!("{}: {e}", hpath.display())))?;
        if old.signature != header.signature {
            return Err(StudyError::Mismatch(format!(
                "{} holds the results of another study (signature {} != {}); choose another --out or remove it",
                out.display(),
                old.signature,
                header.signature
            )));
        }
    } else {
        write_atomic(
            &hpath,
            serde_json::to_string_pretty(&header).unwrap().as_bytes(),
        )
        .map_err(|e| io(&hpath, e))?;
    }
    let (k, n) = shard;
    let scope: Vec<usize> = (0..study.n_points()).filter(|i| i % n == k - 1).collect();
    let todo: Vec<usize> = scope
        .iter()
        .copied()
        .filter(|&i| !point_file(out, i).exists())
        .collect();
    let already = scope.len() - todo.len();
    let next = std::sync::atomic::AtomicUsize::new(0);
    let done = std::sync::atomic::AtomicUsize::new(already);
    let threads = std::thread::available_parallelism()
        .map(|x| x.get())
        .unwrap_or(1)
        .min(todo.len().max(1));
    let err: std::sync::Mutex<Option<StudyError>> = std::sync::Mutex::new(None);
    std::thread::scope(|s| {
        for _ in 0..threads {
            s.spawn(|| loop {
                if err.lock().unwrap().is_some() {
                    return;
                }
                let j = next.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
                let Some(&i) = todo.get(j) else { return };
                match analyse(study, i) {
                    Ok(r) => {
                        let p = point_file(out, i);
                        if let Err(e) =
                            write_atomic(&p, serde_json::to_string(&r).unwrap().as_bytes())
                        {
                            *err.lock().unwrap() = Some(io(&p, e));
                            return;
                        }
                        let d = done.fetch_add(1, std::sync::atomic::Ordering::SeqCst) + 1;
                        progress(d, scope.len());
                    }
                    Err(e) => {
                        *err.lock().unwrap() = Some(e);
                        return;
                    }
                }
            });
        }
    });
    if let Some(e) = err.into_inner().unwrap() {
        return Err(e);
    }
    Ok(RunSummary {
        points_in_scope: scope.len(),
        already_done: already,
        computed: todo.len(),
    })
}

/// The assembled report.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Report {
    /// Study header.
    pub study: Header,
    /// Every point, by index.
    pub points: Vec<PointResult>,
    /// Every requirement of every point passes.
    pub pass: bool,
}

/// Joins the point files of `dirs` (one study) into a report; errors if points are missing.
pub fn collect(dirs: &[PathBuf]) -> Result<Report, StudyError> {
    let mut header: Option<Header> = None;
    let mut points: std::collections::BTreeMap<usize, PointResult> = Default::default();
    for d in dirs {
        let hp = d.join("study.json");
        let h: Header = serde_json::from_slice(&std::fs::read(&hp).map_err(|e| io(&hp, e))?)
            .map_err(|e| StudyError::Mismatch(format!("{}: {e}", hp.display())))?;
        if let Some(h0) = &header {
            if h0.signature != h.signature {
                return Err(StudyError::Mismatch(format!(
                    "{} is from another study (signature {} != {})",
                    d.display(),
                    h.signature,
                    h0.signature
                )));
            }
        }
        let pd = d.join("points");
        let rd = std::fs::read_dir(&pd).map_err(|e| io(&pd, e))?;
        for ent in rd {
            let ent = ent.map_err(|e| io(&pd, e))?;
            let name = ent.file_name().to_string_lossy().to_string();
            if !(name.starts_with('p') && name.ends_with(".json")) {
                continue; // temporary files of an interrupted write
            }
            let r: PointResult =
                serde_json::from_slice(&std::fs::read(ent.path()).map_err(|e| io(&ent.path(), e))?)
                    .map_err(|e| StudyError::Mismatch(format!("{}: {e}", ent.path().display())))?;
            points.insert(r.index, r);
        }
        header = Some(h);
    }
    let header = header.ok_or_else(|| StudyError::Mismatch("no folders given".into()))?;
    let missing: Vec<usize> = (0..header.n_points)
        .filter(|i| !points.contains_key(i))
        .collect();
    if !missing.is_empty() {
        return Err(StudyError::Mismatch(format!(
            "{} of {} points are missing (first: {}); run the remaining shards or resume the study",
            missing.len(),
            header.n_points,
            missing[0]
        )));
    }
    let points: Vec<PointResult> = points.into_values().collect();
    let pass = points.iter().all(|p| p.margins.pass);
    Ok(Report {
        study: header,
        points,
        pass,
    })
}

/// Tidy CSV: one row per point, speed and branch.
pub fn modes_csv(r: &Report) -> String {
    let mut s = String::from("point,label,speed_rad_s,branch,kind,direction,frequency_rad_s,decay_rate_1_s,damping_ratio\n");
    for p in &r.points {
        let label = p.label.replace('"', "'");
        for b in &p.campbell.branches {
            let dir = match b.direction {
                Direction::Forward => "forward",
                Direction::Backward => "backward",
                Direction::None => "none",
            };
            for (j, &si) in b.speed_index.iter().enumerate() {
                let (f, d) = (b.frequency_rad_s[j], b.decay_rate_1_s[j]);
                let z = d / f.hypot(d);
                s.push_str(&format!(
                    "{},\"{}\",{},{},{},{},{:.9e},{:.9e},{:.6e}\n",
                    p.index,
                    label,
                    p.campbell.speeds_rad_s[si],
                    b.id,
                    b.kind.name(),
                    dir,
                    f,
                    d,
                    z
                ));
            }
        }
    }
    s
}

/// Writes `report.json`, `modes.csv` and `index.html` into `out`.
pub fn write_report(r: &Report, out: &Path) -> Result<(), StudyError> {
    let w = |name: &str, bytes: &[u8]| {
        let p = out.join(name);
        write_atomic(&p, bytes).map_err(|e| io(&p, e))
    };
    w(
        "report.json",
        serde_json::to_string_pretty(r).unwrap().as_bytes(),
    )?;
    w("modes.csv", modes_csv(r).as_bytes())?;
    w("index.html", crate::output::html::report_html(r).as_bytes())?;
    Ok(())
}
