//! Configuration files (TOML), in two stages: a raw serde mirror of what the user wrote
//! (`deny_unknown_fields`, every number [`Spanned`] so it can be traced to its line), then a
//! validated, unit-resolved model. Every error names the key, the line and the allowed range.
//!
//! The keys and their units are documented in `docs/config.md`.

use crate::fixed_rotor::FixedRotor;
use crate::integrate::SimOptions;
use serde::Deserialize;
use std::path::Path;
use thiserror::Error;
use toml::Spanned;

/// Configuration errors.
#[derive(Debug, Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("cannot read `{path}`: {source}")]
    Io {
        /// File path.
        path: String,
        /// Cause.
        source: std::io::Error,
    },
    /// TOML syntax, unknown or missing key, wrong type.
    #[error("{path}: {message}")]
    Parse {
        /// File path.
        path: String,
        /// The parser's message (names the key and the line).
        message: String,
    },
    /// A value out of its allowed range.
    #[error("{}:{}: key `{}` = {}: {} (allowed: {})", .0.path, .0.line, .0.key, .0.value, .0.reason, .0.allowed)]
    Invalid(Box<Invalid>),
    /// A required key is absent (reported by validation, for keys optional in the raw form).
    #[error("{path}: missing key `{key}` ({hint})")]
    Missing {
        /// File path.
        path: String,
        /// Dotted key path.
        key: String,
        /// What to write.
        hint: String,
    },
}

/// Details of a value out of range.
#[derive(Debug)]
pub struct Invalid {
    /// File path.
    pub path: String,
    /// Line number, 1-based.
    pub line: usize,
    /// Dotted key path.
    pub key: String,
    /// The value as written.
    pub value: String,
    /// What is wrong.
    pub reason: String,
    /// The allowed range.
    pub allowed: String,
}

/// Raw mirror of a configuration file.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawConfig {
    /// Free-text title.
    pub title: Option<String>,
    /// The section 2 rotor.
    pub fixed_rotor: Option<RawFixedRotor>,
    /// Initial conditions.
    pub initial: Option<RawInitial>,
    /// Integration settings.
    pub simulation: Option<RawSimulation>,
}

/// `[fixed_rotor]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawFixedRotor {
    /// kg
    pub mass_kg: Spanned<f64>,
    /// kg m²
    pub jt_kg_m2: Spanned<f64>,
    /// kg m²
    pub jp_kg_m2: Spanned<f64>,
    /// m
    pub a_m: Spanned<f64>,
    /// m
    pub b_m: Spanned<f64>,
    /// N/m
    pub stiffness_n_m: Spanned<f64>,
    /// N s/m
    pub damping_n_s_m: Spanned<f64>,
    /// m
    pub eccentricity_m: Spanned<f64>,
}

/// `[initial]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawInitial {
    /// Initial spin speed, rad/s.
    pub speed_rad_s: Option<Spanned<f64>>,
    /// Initial spin speed, rpm.
    pub speed_rpm: Option<Spanned<f64>>,
    /// `"steady"` (on the linear steady whirl orbit) or `"rest"` (centred, only spinning).
    pub start: Option<Spanned<String>>,
}

/// `[simulation]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawSimulation {
    /// s
    pub duration_s: Option<Spanned<f64>>,
    /// s
    pub sample_dt_s: Option<Spanned<f64>>,
    /// relative tolerance
    pub rtol: Option<Spanned<f64>>,
    /// absolute tolerance
    pub atol: Option<Spanned<f64>>,
    /// stop when |φy| reaches this, degrees
    pub phi_y_limit_deg: Option<Spanned<f64>>,
}

/// How a fixed-rotor run starts.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Start {
    /// On the steady whirl orbit of the linear model at the initial speed.
    Steady,
    /// Centred and at rest but for the spin.
    Rest,
}

/// A validated configuration.
#[derive(Clone, Debug)]
pub struct Config {
    /// Title.
    pub title: String,
    /// The fixed rotor, when the file describes one.
    pub fixed_rotor: Option<FixedRotor>,
    /// Initial spin speed, rad/s.
    pub speed_rad_s: f64,
    /// Initial state kind.
    pub start: Start,
    /// Integration settings.
    pub sim: SimOptions,
    /// Singularity guard, rad.
    pub phi_y_limit_rad: f64,
}

/// Validation context: the file name and text, to turn spans into lines.
pub struct Ctx<'a> {
    /// File path.
    pub path: &'a str,
    /// File contents.
    pub src: &'a str,
}

impl Ctx<'_> {
    /// 1-based line of a byte offset.
    pub fn line(&self, offset: usize) -> usize {
        self.src[..offset.min(self.src.len())]
            .bytes()
            .filter(|&b| b == b'\n')
            .count()
            + 1
    }

    /// A range error at a spanned value.
    pub fn invalid<T: std::fmt::Display>(
        &self,
        key: &str,
        v: &Spanned<T>,
        reason: &str,
        allowed: &str,
    ) -> ConfigError {
        ConfigError::Invalid(Box::new(Invalid {
            path: self.path.into(),
            line: self.line(v.span().start),
            key: key.into(),
            value: v.get_ref().to_string(),
            reason: reason.into(),
            allowed: allowed.into(),
        }))
    }

    /// A finite number, or an error naming the key.
    pub fn finite(&self, key: &str, v: &Spanned<f64>) -> Result<f64, ConfigError> {
        let x = *v.get_ref();
        if x.is_finite() {
            Ok(x)
        } else {
            Err(self.invalid(key, v, "not a finite number", "finite real numbers"))
        }
    }

    /// A finite number `> 0`.
    pub fn positive(&self, key: &str, v: &Spanned<f64>) -> Result<f64, ConfigError> {
        let x = self.finite(key, v)?;
        if x > 0.0 {
            Ok(x)
        } else {
            Err(self.invalid(key, v, "must be positive", "> 0"))
        }
    }

    /// A finite number `≥ 0`.
    pub fn non_negative(&self, key: &str, v: &Spanned<f64>) -> Result<f64, ConfigError> {
        let x = self.finite(key, v)?;
        if x >= 0.0 {
            Ok(x)
        } else {
            Err(self.invalid(key, v, "must not be negative", ">= 0"))
        }
    }
}

/// Checks principal moments for physical realizability (each ≤ the sum of the other two).
pub fn check_triangle(
    ctx: &Ctx,
    key: &str,
    at: &Spanned<f64>,
    j: [f64; 3],
) -> Result<(), ConfigError> {
    for i in 0..3 {
        let (a, b, c) = (j[i], j[(i + 1) % 3], j[(i + 2) % 3]);
        if a > (b + c) * (1.0 + 1e-12) {
            return Err(ctx.invalid(
                key,
                at,
                &format!(
                    "principal moments {j:?} violate the triangle inequality \
                     (J{} = {a} > {b} + {c})",
                    ["x", "y", "z"][i]
                ),
                "each principal moment <= the sum of the other two",
            ));
        }
    }
    Ok(())
}

/// Reads and validates a configuration file.
pub fn load(path: &Path) -> Result<Config, ConfigError> {
    let p = path.display().to_string();
    let src = std::fs::read_to_string(path).map_err(|e| ConfigError::Io {
        path: p.clone(),
        source: e,
    })?;
    parse(&p, &src)
}

/// Parses and validates configuration text (`path` is used in messages).
pub fn parse(path: &str, src: &str) -> Result<Config, ConfigError> {
    let raw: RawConfig = toml::from_str(src).map_err(|e| ConfigError::Parse {
        path: path.into(),
        message: e.to_string().trim_end().to_string(),
    })?;
    let ctx = Ctx { path, src };
    validate(&ctx, raw)
}

fn validate(ctx: &Ctx, raw: RawConfig) -> Result<Config, ConfigError> {
    let fixed_rotor = match &raw.fixed_rotor {
        None => None,
        Some(f) => {
            let m = ctx.positive("fixed_rotor.mass_kg", &f.mass_kg)?;
            let jt = ctx.positive("fixed_rotor.jt_kg_m2", &f.jt_kg_m2)?;
            let jp = ctx.positive("fixed_rotor.jp_kg_m2", &f.jp_kg_m2)?;
            check_triangle(ctx, "fixed_rotor.jp_kg_m2", &f.jp_kg_m2, [jt, jt, jp])?;
            let a = ctx.positive("fixed_rotor.a_m", &f.a_m)?;
            let b = ctx.positive("fixed_rotor.b_m", &f.b_m)?;
            let k = ctx.positive("fixed_rotor.stiffness_n_m", &f.stiffness_n_m)?;
            let c = ctx.non_negative("fixed_rotor.damping_n_s_m", &f.damping_n_s_m)?;
            let e = ctx.non_negative("fixed_rotor.eccentricity_m", &f.eccentricity_m)?;
            if e >= a.min(b) {
                return Err(ctx.invalid(
                    "fixed_rotor.eccentricity_m",
                    &f.eccentricity_m,
                    "the eccentricity must be small compared with the bearing distances",
                    "0 <= eccentricity_m < min(a_m, b_m)",
                ));
            }
            Some(FixedRotor {
                mass_kg: m,
                jt_kg_m2: jt,
                jp_kg_m2: jp,
                a_m: a,
                b_m: b,
                stiffness_n_m: k,
                damping_n_s_m: c,
                eccentricity_m: e,
            })
        }
    };
    if fixed_rotor.is_none() {
        return Err(ConfigError::Missing {
            path: ctx.path.into(),
            key: "fixed_rotor".into(),
            hint: "this version reads `[fixed_rotor]` systems; see docs/config.md".into(),
        });
    }
    let (speed, start) = match &raw.initial {
        None => (0.0, Start::Steady),
        Some(i) => {
            let speed = match (&i.speed_rad_s, &i.speed_rpm) {
                (Some(_), Some(r)) => {
                    return Err(ctx.invalid(
                        "initial.speed_rpm",
                        r,
                        "give the speed once, in rad/s or in rpm",
                        "either speed_rad_s or speed_rpm",
                    ))
                }
                (Some(w), None) => ctx.non_negative("initial.speed_rad_s", w)?,
                (None, Some(r)) => {
                    ctx.non_negative("initial.speed_rpm", r)? * std::f64::consts::PI / 30.0
                }
                (None, None) => 0.0,
            };
            let start = match &i.start {
                None => Start::Steady,
                Some(s) => match s.get_ref().as_str() {
                    "steady" => Start::Steady,
                    "rest" => Start::Rest,
                    _ => {
                        return Err(ctx.invalid(
                            "initial.start",
                            s,
                            "unknown start",
                            "\"steady\" or \"rest\"",
                        ))
                    }
                },
            };
            (speed, start)
        }
    };
    let mut sim = SimOptions::default();
    let mut phi_lim = 85f64.to_radians();
    if let Some(s) = &raw.simulation {
        if let Some(v) = &s.duration_s {
            sim.duration_s = ctx.positive("simulation.duration_s", v)?;
        }
        if let Some(v) = &s.sample_dt_s {
            sim.sample_dt_s = ctx.positive("simulation.sample_dt_s", v)?;
        }
        if let Some(v) = &s.rtol {
            sim.rtol = ctx.positive("simulation.rtol", v)?;
            if sim.rtol >= 1.0 {
                return Err(ctx.invalid("simulation.rtol", v, "too loose", "0 < rtol < 1"));
            }
        }
        if let Some(v) = &s.atol {
            sim.atol = ctx.positive("simulation.atol", v)?;
        }
        if let Some(v) = &s.phi_y_limit_deg {
            let d = ctx.positive("simulation.phi_y_limit_deg", v)?;
            if d >= 90.0 {
                return Err(ctx.invalid(
                    "simulation.phi_y_limit_deg",
                    v,
                    "the coordinates are singular at 90 degrees",
                    "0 < phi_y_limit_deg < 90",
                ));
            }
            phi_lim = d.to_radians();
        }
    }
    if sim.sample_dt_s > sim.duration_s {
        return Err(ConfigError::Invalid(Box::new(Invalid {
            path: ctx.path.into(),
            line: raw
                .simulation
                .as_ref()
                .and_then(|s| s.sample_dt_s.as_ref())
                .map(|v| ctx.line(v.span().start))
                .unwrap_or(1),
            key: "simulation.sample_dt_s".into(),
            value: sim.sample_dt_s.to_string(),
            reason: "longer than the simulated time".into(),
            allowed: "0 < sample_dt_s <= duration_s".into(),
        })));
    }
    Ok(Config {
        title: raw.title.unwrap_or_default(),
        fixed_rotor,
        speed_rad_s: speed,
        start,
        sim,
        phi_y_limit_rad: phi_lim,
    })
}
