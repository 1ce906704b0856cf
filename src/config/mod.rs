//! Configuration files (TOML), in two stages: a raw serde mirror of what the user wrote
//! (`deny_unknown_fields`, every number [`Spanned`] so it can be traced to its line), then a
//! validated, unit-resolved model. Every error names the key, the line and the allowed range.
//!
//! The keys and their units are documented in `docs/config.md`.

pub mod control;
pub mod design;
pub mod error;
pub mod ranges;
pub mod spin_up;
pub mod study;
pub mod sweep;

pub use crate::control::ControlSpec;
pub use error::{ConfigError, Invalid};

use crate::model::body::{BodyId, RigidBody, COORD_NAMES};
use crate::model::element::{Anchor, Damper, DampingFrame, Spring};
use crate::model::joint::{Figure3Joint, JointFrame};
use crate::model::system::System;
use crate::numerics::integrate::SimOptions;
use crate::reference::fixed_rotor::FixedRotor;
use nalgebra::Vector3;
use ranges::Quantity;
use serde::de::{Deserializer, MapAccess, Visitor};
use serde::Deserialize;
use std::path::Path;
use sweep::{leaves, Leaves};
use toml::Spanned;

/// Three numbers `[x, y, z]` as written, each with its place in the file; an array of any
/// other length is refused when the file is read, with its line.
#[derive(Clone, Debug)]
pub struct Triple(pub [Spanned<f64>; 3]);

impl Triple {
    /// The three numbers.
    pub fn values(&self) -> [f64; 3] {
        [
            *self.0[0].get_ref(),
            *self.0[1].get_ref(),
            *self.0[2].get_ref(),
        ]
    }
}

impl std::ops::Deref for Triple {
    type Target = [Spanned<f64>; 3];
    fn deref(&self) -> &Self::Target {
        &self.0
    }
}

impl<'de> Deserialize<'de> for Triple {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let v: Vec<Spanned<f64>> = Vec::deserialize(d)?;
        let n = v.len();
        <[Spanned<f64>; 3]>::try_from(v)
            .map(Triple)
            .map_err(|_| serde::de::Error::invalid_length(n, &"exactly three numbers [x, y, z]"))
    }
}

impl sweep::Leaves for Triple {
    fn leaves<'a>(&'a mut self, out: &mut Vec<sweep::Leaf<'a>>) {
        self.0.leaves(out);
    }
}

/// Raw mirror of a configuration file.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawConfig {
    /// Free-text title.
    pub title: Option<String>,
    /// The section 2 rotor.
    pub fixed_rotor: Option<RawFixedRotor>,
    /// `[[body]]`: the rigid bodies of a general system.
    #[serde(default)]
    pub body: Vec<RawBody>,
    /// `[[spring]]`: springs of a general system.
    #[serde(default)]
    pub spring: Vec<RawSpring>,
    /// `[[damper]]`: dampers of a general system.
    #[serde(default)]
    pub damper: Vec<RawDamper>,
    /// `[chain]`: a chain of rigid segments (and an optional carrier) generated from a compact
    /// description; may be combined with `[[body]]`, `[[spring]]` and `[[damper]]` tables.
    pub chain: Option<RawChain>,
    /// Initial conditions.
    pub initial: Option<RawInitial>,
    /// Integration settings.
    pub simulation: Option<RawSimulation>,
    /// `[control]`: controllers and actuators (raw mirror in [`control`]).
    pub control: Option<Spanned<control::RawControl>>,
    /// `[spin_up]`: a spin torque that spins the rotor up (raw mirror in [`spin_up`]).
    pub spin_up: Option<Spanned<spin_up::RawSpinUp>>,
}

/// `[fixed_rotor]`.
#[derive(Clone, Debug, Deserialize)]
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

/// `[[body]]`: one rigid body, given either by `jt_kg_m2` + `jp_kg_m2` (axisymmetric) or by
/// `inertia_kg_m2 = [jx, jy, jz]` (principal moments about the body axes).
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawBody {
    /// Unique name (used by anchors, frames, `[initial.<name>]` and output columns).
    pub name: Spanned<String>,
    /// kg
    pub mass_kg: Spanned<f64>,
    /// Transversal moment, kg m².
    pub jt_kg_m2: Option<Spanned<f64>>,
    /// Polar moment, kg m².
    pub jp_kg_m2: Option<Spanned<f64>>,
    /// Principal moments `[Jx, Jy, Jz]`, kg m².
    pub inertia_kg_m2: Option<Spanned<Triple>>,
    /// Rest position of the centre of mass `[x, y, z]`, m, inertial (default the origin).
    pub position_m: Option<Triple>,
}

/// `[chain]`: `n_segments` equal rigid segments along the spin axis `z`, joined by Figure 3
/// joints, with an optional carrier below segment 1.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawChain {
    /// Number of segments, 1 ..= 10000.
    pub n_segments: Spanned<i64>,
    /// Segment names are `<prefix>1` … `<prefix>N` (default `"seg"`).
    pub name_prefix: Option<Spanned<String>>,
    /// Length of the whole chain along `z`, m.
    pub length_m: Spanned<f64>,
    /// Mass of the whole chain, kg.
    pub total_mass_kg: Spanned<f64>,
    /// Polar moment of the whole chain, kg m².
    pub total_jp_kg_m2: Spanned<f64>,
    /// Transversal moment of the whole chain about its own centre of mass, kg m² (default: mass
    /// spread uniformly along the length).
    pub total_jt_kg_m2: Option<Spanned<f64>>,
    /// `[chain.joint]`: the joint between consecutive segments.
    pub joint: RawJoint,
    /// `[chain.carrier]`: optional rigid carrier below segment 1.
    pub carrier: Option<RawCarrier>,
}

/// `[chain.joint]` (and `[chain.carrier.joint]`): the Figure 3 layout at an interface.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawJoint {
    /// Stiffness of each of the two axial-position springs (interface ± a along z), N/m.
    pub k_n_m: Spanned<f64>,
    /// Stiffness of each of the four radial springs (interface + (±b,0,0), (0,±b,0)), N/m.
    pub kt_n_m: Spanned<f64>,
    /// m
    pub a_m: Spanned<f64>,
    /// m
    pub b_m: Spanned<f64>,
    /// Damper beside each `k` spring, N s/m.
    pub c_n_s_m: Spanned<f64>,
    /// Damper beside each `k_t` spring, N s/m.
    pub ct_n_s_m: Spanned<f64>,
    /// `"lower"` (default), `"upper"` or `"inertial"`: where the dampers dissipate.
    pub frame: Option<Spanned<String>>,
}

/// `[chain.carrier]`.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawCarrier {
    /// Body name (default `"carrier"`).
    pub name: Option<Spanned<String>>,
    /// kg
    pub mass_kg: Spanned<f64>,
    /// kg m²
    pub jt_kg_m2: Spanned<f64>,
    /// kg m²
    pub jp_kg_m2: Spanned<f64>,
    /// Distance from the carrier's centre of mass to its interface with segment 1, m.
    pub half_length_m: Spanned<f64>,
    /// The carrier–segment 1 joint (default: the same as `[chain.joint]`).
    pub joint: Option<RawJoint>,
}

/// One end of an element: `{ body = "name", point_m = [x, y, z] }` (body coordinates) or
/// `{ ground = true, point_m = [x, y, z] }` (inertial coordinates).
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawAnchor {
    /// The body the point belongs to.
    pub body: Option<Spanned<String>>,
    /// `true` for a point fixed in the inertial frame.
    pub ground: Option<Spanned<bool>>,
    /// m
    pub point_m: Triple,
}

/// `[[spring]]`.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawSpring {
    /// Element name (default `spring<i>`).
    pub name: Option<Spanned<String>>,
    /// First end.
    pub a: Spanned<RawAnchor>,
    /// Second end.
    pub b: Spanned<RawAnchor>,
    /// N/m
    pub stiffness_n_m: Spanned<f64>,
}

/// `[[damper]]`.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawDamper {
    /// Element name (default `damper<i>`).
    pub name: Option<Spanned<String>>,
    /// First end.
    pub a: Spanned<RawAnchor>,
    /// Second end.
    pub b: Spanned<RawAnchor>,
    /// N s/m
    pub damping_n_s_m: Spanned<f64>,
    /// `"inertial"` (non-rotating damping) or the name of one of the two bodies (rotating
    /// damping, dissipation in that body's frame).
    pub frame: Spanned<String>,
}

/// `[initial.<body>]`: initial coordinates and rates of one body (SI: m, rad, m/s, rad/s).
#[derive(Clone, Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(non_snake_case)]
pub struct RawBodyInitial {
    /// m
    pub X: Option<Spanned<f64>>,
    /// m
    pub Y: Option<Spanned<f64>>,
    /// m
    pub Z: Option<Spanned<f64>>,
    /// rad
    pub phi_x: Option<Spanned<f64>>,
    /// rad
    pub phi_y: Option<Spanned<f64>>,
    /// rad
    pub theta: Option<Spanned<f64>>,
    /// m/s
    pub X_dot: Option<Spanned<f64>>,
    /// m/s
    pub Y_dot: Option<Spanned<f64>>,
    /// m/s
    pub Z_dot: Option<Spanned<f64>>,
    /// rad/s
    pub phi_x_dot: Option<Spanned<f64>>,
    /// rad/s
    pub phi_y_dot: Option<Spanned<f64>>,
    /// rad/s
    pub theta_dot: Option<Spanned<f64>>,
    /// Spin rate in rpm (instead of `theta_dot`).
    pub theta_dot_rpm: Option<Spanned<f64>>,
}

impl RawBodyInitial {
    /// The coordinates then the rates, in state order ([`COORD_NAMES`], then `_dot`).
    fn entries(&self) -> [&Option<Spanned<f64>>; 12] {
        [
            &self.X,
            &self.Y,
            &self.Z,
            &self.phi_x,
            &self.phi_y,
            &self.theta,
            &self.X_dot,
            &self.Y_dot,
            &self.Z_dot,
            &self.phi_x_dot,
            &self.phi_y_dot,
            &self.theta_dot,
        ]
    }
}

/// `[initial]`: the fixed rotor's `speed_rad_s` / `speed_rpm` / `start`, or one
/// `[initial.<body>]` table per body of a general system.
#[derive(Clone, Debug, Default)]
pub struct RawInitial {
    /// Initial spin speed, rad/s.
    pub speed_rad_s: Option<Spanned<f64>>,
    /// Initial spin speed, rpm.
    pub speed_rpm: Option<Spanned<f64>>,
    /// `"steady"` (on the linear steady whirl orbit) or `"rest"` (centred, only spinning).
    pub start: Option<Spanned<String>>,
    /// Spin rate of every body of a `[[body]]` / `[chain]` system, rad/s.
    pub theta_dot: Option<Spanned<f64>>,
    /// Spin rate of every body, rpm (instead of `theta_dot`).
    pub theta_dot_rpm: Option<Spanned<f64>>,
    /// `[initial.<body>]` tables, in file order, keyed by the (spanned) body name.
    pub bodies: Vec<(Spanned<String>, RawBodyInitial)>,
}

impl<'de> Deserialize<'de> for RawInitial {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = RawInitial;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str(
                    "a table with speed_rad_s, speed_rpm, start, theta_dot, theta_dot_rpm, or one \
                     table per body name",
                )
            }
            fn visit_map<A: MapAccess<'de>>(self, mut m: A) -> Result<RawInitial, A::Error> {
                let mut r = RawInitial::default();
                while let Some(k) = m.next_key::<Spanned<String>>()? {
                    match k.get_ref().as_str() {
                        "speed_rad_s" => r.speed_rad_s = Some(m.next_value()?),
                        "speed_rpm" => r.speed_rpm = Some(m.next_value()?),
                        "start" => r.start = Some(m.next_value()?),
                        "theta_dot" => r.theta_dot = Some(m.next_value()?),
                        "theta_dot_rpm" => r.theta_dot_rpm = Some(m.next_value()?),
                        _ => {
                            let v = m.next_value()?;
                            r.bodies.push((k, v));
                        }
                    }
                }
                Ok(r)
            }
        }
        d.deserialize_map(V)
    }
}

/// `[simulation]`.
#[derive(Clone, Debug, Deserialize)]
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
    /// closed loop: the rates' absolute tolerance is `atol` times this, 1/s
    pub rate_atol_scale_1_s: Option<Spanned<f64>>,
}

leaves!(RawConfig: fixed_rotor, body, spring, damper, chain, initial, simulation, control, spin_up);
leaves!(RawFixedRotor: mass_kg, jt_kg_m2, jp_kg_m2, a_m, b_m, stiffness_n_m, damping_n_s_m, eccentricity_m);
leaves!(RawBody: mass_kg, jt_kg_m2, jp_kg_m2, inertia_kg_m2, position_m);
leaves!(RawChain: n_segments, length_m, total_mass_kg, total_jp_kg_m2, total_jt_kg_m2, joint, carrier);
leaves!(RawJoint: k_n_m, kt_n_m, a_m, b_m, c_n_s_m, ct_n_s_m);
leaves!(RawCarrier: mass_kg, jt_kg_m2, jp_kg_m2, half_length_m, joint);
leaves!(RawAnchor: point_m);
leaves!(RawSpring: a, b, stiffness_n_m);
leaves!(RawDamper: a, b, damping_n_s_m);
leaves!(RawBodyInitial: X, Y, Z, phi_x, phi_y, theta, X_dot, Y_dot, Z_dot, phi_x_dot, phi_y_dot, theta_dot, theta_dot_rpm);
leaves!(RawSimulation: duration_s, sample_dt_s, rtol, atol, phi_y_limit_deg, rate_atol_scale_1_s);

impl Leaves for RawInitial {
    fn leaves<'a>(&'a mut self, out: &mut Vec<sweep::Leaf<'a>>) {
        self.speed_rad_s.leaves(out);
        self.speed_rpm.leaves(out);
        self.theta_dot.leaves(out);
        self.theta_dot_rpm.leaves(out);
        for (_, b) in &mut self.bodies {
            b.leaves(out);
        }
    }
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
    /// Closed-loop runs: the absolute tolerance of the rates is `atol` times this (1/s;
    /// `None`: `atol` for every component). See `control::closed_loop::rate_atol_scale`.
    pub rate_atol_scale_1_s: Option<f64>,
    /// The general system of `[[body]]`, `[[spring]]` and `[[damper]]` tables, when the file
    /// describes one (body names resolved to indices).
    pub system: Option<System>,
    /// Initial state of [`Config::system`], in the layout of [`System::state_names`]: `X, Y, Z`
    /// are the rest positions ([`System::rest_positions_m`]) plus the offsets given in
    /// `[initial.<body>]`; spin rates from `[initial] theta_dot` unless a body gives its own;
    /// entries not given are 0, and so is the final dissipated work.
    pub initial_state: Option<Vec<f64>>,
    /// The controllers of `[control]` (validated against [`Config::system`]), when the file has
    /// that section; `enabled = false` keeps them here with [`ControlSpec::enabled`] false.
    pub control: Option<ControlSpec>,
    /// The spin-up of `[spin_up]` (validated against [`Config::system`]), when the file has
    /// that section: a run of the file is then a spin-up in the closed loop.
    pub spin_up: Option<crate::control::spin_up::SpinUpSpec>,
}

/// Validation context: the file name and text, to turn spans into lines.
pub struct Ctx<'a> {
    /// File path.
    pub path: &'a str,
    /// File contents.
    pub src: &'a str,
}

/// A value as written, or in exponent form if it is a huge or tiny number ([`ranges::show`]).
fn shown(s: &str) -> String {
    match s.parse::<f64>() {
        Ok(x) if s.len() > 16 => ranges::show(x),
        _ => s.to_string(),
    }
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
            value: Some(shown(&v.get_ref().to_string())),
            reason: reason.into(),
            allowed: allowed.into(),
        }))
    }

    /// A range error at a byte span, with the offending value already formatted.
    pub(crate) fn invalid_at(
        &self,
        key: &str,
        span: std::ops::Range<usize>,
        value: &str,
        reason: &str,
        allowed: &str,
    ) -> ConfigError {
        ConfigError::Invalid(Box::new(Invalid {
            path: self.path.into(),
            line: self.line(span.start),
            key: key.into(),
            value: Some(value.into()),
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

    /// A number in the allowed range of its kind of quantity ([`ranges`]).
    pub fn quantity(&self, key: &str, v: &Spanned<f64>, q: Quantity) -> Result<f64, ConfigError> {
        let x = self.finite(key, v)?;
        let r = q.range();
        if r.contains(x) {
            Ok(x)
        } else {
            Err(self.invalid(key, v, "out of range", &r.describe()))
        }
    }

    /// A spin rate given in rpm, in rad/s, within the range of angular rates.
    pub fn rpm(&self, key: &str, v: &Spanned<f64>) -> Result<f64, ConfigError> {
        let w = crate::model::units::rpm_to_rad_s(self.finite(key, v)?);
        let r = Quantity::AngularRate.range();
        if r.contains(w) {
            Ok(w)
        } else {
            let rpm = crate::model::units::rad_s_to_rpm(r.max);
            Err(self.invalid(
                key,
                v,
                "out of range",
                &format!("{} ..= {} rpm", ranges::show(-rpm), ranges::show(rpm)),
            ))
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
    pub(crate) fn non_negative(&self, key: &str, v: &Spanned<f64>) -> Result<f64, ConfigError> {
        let x = self.finite(key, v)?;
        if x >= 0.0 {
            Ok(x)
        } else {
            Err(self.invalid(key, v, "must not be negative", ">= 0"))
        }
    }
}

/// Checks principal moments for physical realizability (each ≤ the sum of the other two).
pub(crate) fn check_triangle(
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
    validate_raw(path, src, parse_raw(path, src)?)
}

/// Reads the raw mirror of a configuration (TOML syntax and shape only).
pub(crate) fn parse_raw(path: &str, src: &str) -> Result<RawConfig, ConfigError> {
    toml::from_str(src).map_err(|e| ConfigError::Parse {
        path: path.into(),
        message: e.to_string().trim_end().to_string(),
    })
}

/// Validates a raw mirror read from `src` (whose spans locate its errors in `path`).
pub(crate) fn validate_raw(path: &str, src: &str, raw: RawConfig) -> Result<Config, ConfigError> {
    validate(&Ctx { path, src }, raw)
}

fn validate(ctx: &Ctx, raw: RawConfig) -> Result<Config, ConfigError> {
    let fixed_rotor = match &raw.fixed_rotor {
        None => None,
        Some(f) => {
            let m = ctx.quantity("fixed_rotor.mass_kg", &f.mass_kg, Quantity::Mass)?;
            let jt = ctx.quantity("fixed_rotor.jt_kg_m2", &f.jt_kg_m2, Quantity::Inertia)?;
            let jp = ctx.quantity("fixed_rotor.jp_kg_m2", &f.jp_kg_m2, Quantity::Inertia)?;
            check_triangle(ctx, "fixed_rotor.jp_kg_m2", &f.jp_kg_m2, [jt, jt, jp])?;
            let a = ctx.quantity("fixed_rotor.a_m", &f.a_m, Quantity::Length)?;
            let b = ctx.quantity("fixed_rotor.b_m", &f.b_m, Quantity::Length)?;
            let k = ctx.quantity(
                "fixed_rotor.stiffness_n_m",
                &f.stiffness_n_m,
                Quantity::BearingStiffness,
            )?;
            let c = ctx.quantity(
                "fixed_rotor.damping_n_s_m",
                &f.damping_n_s_m,
                Quantity::Damping,
            )?;
            let e = ctx.quantity(
                "fixed_rotor.eccentricity_m",
                &f.eccentricity_m,
                Quantity::Eccentricity,
            )?;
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
    if fixed_rotor.is_some() {
        let stray = raw
            .body
            .first()
            .map(|b| ("body[0]", b.name.span()))
            .or(raw.spring.first().map(|s| ("spring[0]", s.a.span())))
            .or(raw.damper.first().map(|d| ("damper[0]", d.a.span())))
            .or(raw
                .chain
                .as_ref()
                .map(|c| ("chain.n_segments", c.n_segments.span())));
        if let Some((key, span)) = stray {
            return Err(ctx.invalid_at(
                key,
                span.clone(),
                ctx.src.get(span).unwrap_or(""),
                "a file describes either the [fixed_rotor] or a system of [[body]], \
                 [[spring]] and [[damper]] tables and/or a [chain], not both",
                "either [fixed_rotor] or [[body]] / [chain]",
            ));
        }
    } else if raw.body.is_empty() && raw.chain.is_none() {
        return Err(ConfigError::Missing {
            path: ctx.path.into(),
            key: "fixed_rotor".into(),
            hint: "a file needs either [fixed_rotor] or [[body]] (with [[spring]] and \
                   [[damper]] tables) and/or a [chain]; see docs/config.md"
                .into(),
        });
    }
    let (speed, start) = match &raw.initial {
        None => (0.0, Start::Steady),
        Some(i) if fixed_rotor.is_none() => {
            let stray = [
                (
                    "initial.speed_rad_s",
                    i.speed_rad_s.as_ref().map(|v| v.span()),
                ),
                ("initial.speed_rpm", i.speed_rpm.as_ref().map(|v| v.span())),
                ("initial.start", i.start.as_ref().map(|v| v.span())),
            ];
            if let Some((key, Some(span))) = stray.into_iter().find(|(_, s)| s.is_some()) {
                return Err(ctx.invalid_at(
                    key,
                    span.clone(),
                    ctx.src.get(span).unwrap_or(""),
                    "applies to a [fixed_rotor] only",
                    "for [[body]] / [chain] systems, initial.theta_dot or initial.theta_dot_rpm \
                     (spin of every body) and per-body tables [initial.<body name>] with \
                     X, Y, Z, phi_x, phi_y, theta, X_dot, ..., theta_dot, theta_dot_rpm",
                ));
            }
            (0.0, Start::Steady)
        }
        Some(i) => {
            let spin = i
                .theta_dot
                .as_ref()
                .map(|v| ("initial.theta_dot", v.span()));
            let spin = spin.or(i
                .theta_dot_rpm
                .as_ref()
                .map(|v| ("initial.theta_dot_rpm", v.span())));
            if let Some((key, span)) = spin {
                return Err(ctx.invalid_at(
                    key,
                    span.clone(),
                    ctx.src.get(span).unwrap_or(""),
                    "the spin of every body applies to [[body]] / [chain] systems",
                    "for a [fixed_rotor]: initial.speed_rad_s, initial.speed_rpm, initial.start",
                ));
            }
            if let Some((k, _)) = i.bodies.first() {
                return Err(ctx.invalid(
                    &format!("initial.{}", k.get_ref()),
                    k,
                    "per-body initial conditions need [[body]] tables",
                    "for a [fixed_rotor]: initial.speed_rad_s, initial.speed_rpm, initial.start",
                ));
            }
            let speed = match (&i.speed_rad_s, &i.speed_rpm) {
                (Some(_), Some(r)) => {
                    return Err(ctx.invalid(
                        "initial.speed_rpm",
                        r,
                        "give the speed once, in rad/s or in rpm",
                        "either speed_rad_s or speed_rpm",
                    ))
                }
                (Some(w), None) => {
                    ctx.non_negative("initial.speed_rad_s", w)?;
                    ctx.quantity("initial.speed_rad_s", w, Quantity::AngularRate)?
                }
                (None, Some(r)) => {
                    ctx.non_negative("initial.speed_rpm", r)?;
                    ctx.rpm("initial.speed_rpm", r)?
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
    let mut rate_atol_scale = None;
    if let Some(s) = &raw.simulation {
        if let Some(v) = &s.rate_atol_scale_1_s {
            rate_atol_scale = Some(ctx.positive("simulation.rate_atol_scale_1_s", v)?);
        }
        if let Some(v) = &s.duration_s {
            sim.duration_s = ctx.quantity("simulation.duration_s", v, Quantity::Duration)?;
        }
        if let Some(v) = &s.sample_dt_s {
            sim.sample_dt_s =
                ctx.quantity("simulation.sample_dt_s", v, Quantity::SampleInterval)?;
        }
        if let Some(v) = &s.rtol {
            sim.rtol = ctx.quantity("simulation.rtol", v, Quantity::RelTol)?;
            if sim.rtol >= 1.0 {
                return Err(ctx.invalid("simulation.rtol", v, "too loose", "0 < rtol < 1"));
            }
        }
        if let Some(v) = &s.atol {
            sim.atol = ctx.quantity("simulation.atol", v, Quantity::AbsTol)?;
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
            value: Some(sim.sample_dt_s.to_string()),
            reason: "longer than the simulated time".into(),
            allowed: "0 < sample_dt_s <= duration_s".into(),
        })));
    }
    let (system, initial_state, speed) = if raw.body.is_empty() && raw.chain.is_none() {
        (None, None, speed)
    } else {
        let system = validate_system(ctx, &raw)?;
        let y0 = validate_initial(ctx, &system, raw.initial.as_ref(), phi_lim)?;
        let nd = system.n_dof();
        let spin = (0..system.n_bodies())
            .map(|i| y0[nd + 6 * i + 5].abs())
            .fold(0.0, f64::max);
        (Some(system), Some(y0), spin)
    };
    let control = match (&system, raw.control) {
        (Some(sys), Some(c)) => Some(control::validate(ctx, c.into_inner(), sys)?),
        (None, Some(c)) => {
            return Err(ctx.invalid_at(
                "control",
                c.span(),
                "[control]",
                "[control] needs a general system of [[body]] tables",
                "a [control] section in a file with [[body]] tables or a [chain]",
            ))
        }
        (_, None) => None,
    };
    let spin_up =
        match (&system, raw.spin_up) {
            (Some(sys), Some(su)) => Some(spin_up::validate(
                ctx,
                su.get_ref(),
                su.span(),
                sys,
                control.as_ref().map(|c| c.carrier),
            )?),
            (None, Some(su)) => return Err(ctx.invalid_at(
                "spin_up",
                su.span(),
                "[spin_up]",
                "[spin_up] needs a general system of [[body]] tables (the fixed rotor's speed is \
                 held by its bearings)",
                "a [spin_up] section in a file with [[body]] tables or a [chain]",
            )),
            (_, None) => None,
        };
    Ok(Config {
        title: raw.title.unwrap_or_default(),
        fixed_rotor,
        speed_rad_s: speed,
        start,
        sim,
        phi_y_limit_rad: phi_lim,
        rate_atol_scale_1_s: rate_atol_scale,
        system,
        initial_state,
        control,
        spin_up,
    })
}

/// The bodies and elements of a `[[body]]` file.
fn validate_system(ctx: &Ctx, raw: &RawConfig) -> Result<System, ConfigError> {
    let mut sys = match &raw.chain {
        Some(c) => validate_chain(ctx, c)?,
        None => System::default(),
    };
    let n_chain = sys.n_bodies();
    for (i, b) in raw.body.iter().enumerate() {
        let key = format!("body[{i}]");
        let name = b.name.get_ref();
        if name.trim().is_empty() {
            return Err(ctx.invalid(
                &format!("{key}.name"),
                &b.name,
                "empty name",
                "a non-empty, unique name",
            ));
        }
        if let Some(j) = sys.body_index(name) {
            let also = if j < n_chain {
                "a body of the [chain]".to_string()
            } else {
                format!("body[{}]", j - n_chain)
            };
            return Err(ctx.invalid(
                &format!("{key}.name"),
                &b.name,
                &format!("duplicate body name (also {also})"),
                "a unique name for every [[body]] and [chain] body",
            ));
        }
        let m = ctx.quantity(&format!("{key}.mass_kg"), &b.mass_kg, Quantity::Mass)?;
        let both = "either jt_kg_m2 and jp_kg_m2 (axisymmetric), or inertia_kg_m2 = [jx, jy, jz]";
        let j = match (&b.jt_kg_m2, &b.jp_kg_m2, &b.inertia_kg_m2) {
            (Some(jt), Some(jp), None) => {
                let jt = ctx.quantity(&format!("{key}.jt_kg_m2"), jt, Quantity::Inertia)?;
                let jpv = ctx.quantity(&format!("{key}.jp_kg_m2"), jp, Quantity::Inertia)?;
                check_triangle(ctx, &format!("{key}.jp_kg_m2"), jp, [jt, jt, jpv])?;
                [jt, jt, jpv]
            }
            (None, None, Some(arr)) => {
                let mut j = [0.0; 3];
                for (k, v) in arr.get_ref().iter().enumerate() {
                    j[k] =
                        ctx.quantity(&format!("{key}.inertia_kg_m2[{k}]"), v, Quantity::Inertia)?;
                }
                check_triangle(ctx, &format!("{key}.inertia_kg_m2"), &arr.get_ref()[0], j)?;
                j
            }
            (_, _, Some(arr)) => {
                return Err(ctx.invalid_at(
                    &format!("{key}.inertia_kg_m2"),
                    arr.span(),
                    ctx.src.get(arr.span()).unwrap_or(""),
                    "the moments of inertia are given twice",
                    both,
                ))
            }
            (Some(v), None, None) | (None, Some(v), None) => {
                let k = if b.jt_kg_m2.is_some() {
                    "jt_kg_m2"
                } else {
                    "jp_kg_m2"
                };
                return Err(ctx.invalid(
                    &format!("{key}.{k}"),
                    v,
                    "jt_kg_m2 and jp_kg_m2 go together",
                    both,
                ));
            }
            (None, None, None) => {
                return Err(ctx.invalid(
                    &format!("{key}.name"),
                    &b.name,
                    "the body has no moments of inertia",
                    both,
                ))
            }
        };
        let mut r = Vector3::zeros();
        if let Some(p) = &b.position_m {
            for (k, v) in p.iter().enumerate() {
                r[k] = ctx.quantity(&format!("{key}.position_m[{k}]"), v, Quantity::Coordinate)?;
            }
        }
        sys.bodies.push(RigidBody {
            name: name.clone(),
            mass_kg: m,
            inertia_kg_m2: j,
        });
        sys.rest_positions_m.push(r);
    }
    let names = name_list(&sys, true);
    for (i, s) in raw.spring.iter().enumerate() {
        let key = format!("spring[{i}]");
        let (a, b) = element_ends(ctx, &key, &s.a, &s.b, &sys, &names)?;
        let k = ctx.quantity(
            &format!("{key}.stiffness_n_m"),
            &s.stiffness_n_m,
            Quantity::Stiffness,
        )?;
        let name = s
            .name
            .as_ref()
            .map_or_else(|| format!("spring{i}"), |n| n.get_ref().clone());
        let at = s.name.as_ref().map_or(s.stiffness_n_m.span(), |n| n.span());
        unique_element(ctx, &key, at, &name, sys.springs.iter().map(|x| &x.name))?;
        sys.springs.push(Spring {
            name,
            a,
            b,
            stiffness_n_m: k,
        });
    }
    for (i, d) in raw.damper.iter().enumerate() {
        let key = format!("damper[{i}]");
        let (a, b) = element_ends(ctx, &key, &d.a, &d.b, &sys, &names)?;
        let c = ctx.quantity(
            &format!("{key}.damping_n_s_m"),
            &d.damping_n_s_m,
            Quantity::Damping,
        )?;
        let fkey = format!("{key}.frame");
        let frame = match d.frame.get_ref().as_str() {
            "inertial" => DampingFrame::Inertial,
            f => {
                let Some(j) = sys.body_id(f) else {
                    return Err(ctx.invalid(
                        &fkey,
                        &d.frame,
                        "no [[body]] of that name",
                        &format!("\"inertial\" or one of the damper's bodies ({names})"),
                    ));
                };
                if a.body() != Some(j) && b.body() != Some(j) {
                    return Err(ctx.invalid(
                        &fkey,
                        &d.frame,
                        "a rotating damper dissipates in the frame of one of the two bodies it \
                         joins",
                        "\"inertial\" or the body of anchor `a` or `b`",
                    ));
                }
                DampingFrame::Body(j)
            }
        };
        let name = d
            .name
            .as_ref()
            .map_or_else(|| format!("damper{i}"), |n| n.get_ref().clone());
        let at = d.name.as_ref().map_or(d.damping_n_s_m.span(), |n| n.span());
        unique_element(ctx, &key, at, &name, sys.dampers.iter().map(|x| &x.name))?;
        sys.dampers.push(Damper {
            name,
            a,
            b,
            damping_n_s_m: c,
            frame,
        });
    }
    Ok(sys)
}

/// Refuses an element name already taken by an element of the same kind (a chain's included):
/// outputs and studies address elements by name.
fn unique_element<'n>(
    ctx: &Ctx,
    key: &str,
    at: std::ops::Range<usize>,
    name: &str,
    taken: impl Iterator<Item = &'n String>,
) -> Result<(), ConfigError> {
    let mut taken = taken;
    if taken.any(|n| n == name) {
        return Err(ctx.invalid_at(
            &format!("{key}.name"),
            at,
            name,
            "duplicate element name (a [chain] names its joints' elements too)",
            "a name unique among the elements of its kind",
        ));
    }
    Ok(())
}

/// The body names of `sys` for messages (`"a", "b"`, or without quotes), shortened to the first
/// and last few when there are many (a long chain).
fn name_list(sys: &System, quoted: bool) -> String {
    let q = |n: &str| {
        if quoted {
            format!("\"{n}\"")
        } else {
            n.to_string()
        }
    };
    let n = sys.n_bodies();
    let names: Vec<String> = if n <= 12 {
        sys.bodies.iter().map(|b| q(&b.name)).collect()
    } else {
        let mut v: Vec<String> = sys.bodies[..5].iter().map(|b| q(&b.name)).collect();
        v.push(format!("… ({} more) …", n - 8));
        v.extend(sys.bodies[n - 3..].iter().map(|b| q(&b.name)));
        v
    };
    names.join(", ")
}

fn validate_joint(ctx: &Ctx, key: &str, j: &RawJoint) -> Result<Figure3Joint, ConfigError> {
    let k = |n: &str| format!("{key}.{n}");
    let frame = match &j.frame {
        None => JointFrame::Lower,
        Some(f) => match f.get_ref().as_str() {
            "lower" => JointFrame::Lower,
            "upper" => JointFrame::Upper,
            "inertial" => JointFrame::Inertial,
            _ => {
                return Err(ctx.invalid(
                    &k("frame"),
                    f,
                    "unknown damping frame",
                    "\"lower\" (rotating with the lower body), \"upper\" or \"inertial\"",
                ))
            }
        },
    };
    Ok(Figure3Joint {
        k_n_m: ctx.quantity(&k("k_n_m"), &j.k_n_m, Quantity::Stiffness)?,
        kt_n_m: ctx.quantity(&k("kt_n_m"), &j.kt_n_m, Quantity::Stiffness)?,
        a_m: ctx.quantity(&k("a_m"), &j.a_m, Quantity::Length)?,
        b_m: ctx.quantity(&k("b_m"), &j.b_m, Quantity::Length)?,
        c_n_s_m: ctx.quantity(&k("c_n_s_m"), &j.c_n_s_m, Quantity::Damping)?,
        ct_n_s_m: ctx.quantity(&k("ct_n_s_m"), &j.ct_n_s_m, Quantity::Damping)?,
        frame,
    })
}

/// The bodies, joints and rest positions of a `[chain]`: segment `i` (1-based) of length
/// `L/N` centred at `z_i = (i − ½) L/N` (the chain's lower end at `z = 0`), mass `M/N`, polar
/// moment `J_p/N`, transversal moment `J_t,i = J_p/(2N) + (M/N)(L/N)²/12` (a body of revolution
/// with its mass spread uniformly along its length, whatever the cross-section) unless
/// `total_jt_kg_m2` is given; the carrier's centre of mass at `z = −half_length_m`.
fn validate_chain(ctx: &Ctx, c: &RawChain) -> Result<System, ConfigError> {
    let n = *c.n_segments.get_ref();
    if !(1..=10_000).contains(&n) {
        return Err(ctx.invalid(
            "chain.n_segments",
            &c.n_segments,
            "the number of segments is out of range",
            "1 ..= 10000",
        ));
    }
    let nf = n as f64;
    let n = n as usize;
    let prefix = match &c.name_prefix {
        None => "seg".to_string(),
        Some(p) if p.get_ref().trim().is_empty() => {
            return Err(ctx.invalid(
                "chain.name_prefix",
                p,
                "empty prefix",
                "a non-empty prefix (segments are named <prefix>1 ... <prefix>N)",
            ))
        }
        Some(p) => p.get_ref().clone(),
    };
    let len = ctx.quantity("chain.length_m", &c.length_m, Quantity::Length)?;
    let mass = ctx.quantity("chain.total_mass_kg", &c.total_mass_kg, Quantity::Mass)?;
    let jp = ctx.quantity("chain.total_jp_kg_m2", &c.total_jp_kg_m2, Quantity::Inertia)?;
    let (ls, ms, jps) = (len / nf, mass / nf, jp / nf);
    // parallel-axis part of the chain's transversal moment about its own centre of mass
    let spread = mass * len * len * (nf * nf - 1.0) / (12.0 * nf * nf);
    let jts = match &c.total_jt_kg_m2 {
        None => jps / 2.0 + ms * ls * ls / 12.0,
        Some(v) => {
            let jt = ctx.quantity("chain.total_jt_kg_m2", v, Quantity::Inertia)?;
            let jts = (jt - spread) / nf;
            let least = spread + jp / 2.0;
            if jts * 2.0 < jps * (1.0 - 1e-12) {
                return Err(ctx.invalid(
                    "chain.total_jt_kg_m2",
                    v,
                    &format!(
                        "the segment moments derived from it, J_t = {jts:.6e} and J_p = \
                         {jps:.6e} kg m^2, violate the triangle inequality (J_p > 2 J_t): \
                         increase total_jt_kg_m2 to at least {least:.6e}, decrease \
                         total_jp_kg_m2, or leave total_jt_kg_m2 out (uniform chain)"
                    ),
                    &format!(">= total_jp_kg_m2/2 + M L^2 (N^2 - 1)/(12 N^2) = {least:.6e} kg m^2"),
                ));
            }
            jts
        }
    };
    check_triangle(
        ctx,
        "chain.total_jp_kg_m2",
        &c.total_jp_kg_m2,
        [jts, jts, jps],
    )?;
    let joint = validate_joint(ctx, "chain.joint", &c.joint)?;
    let mut sys = System::default();
    let mut first = 0;
    let mut carrier_joint = None;
    if let Some(cr) = &c.carrier {
        let name = match &cr.name {
            None => "carrier".to_string(),
            Some(nm) if nm.get_ref().trim().is_empty() => {
                return Err(ctx.invalid("chain.carrier.name", nm, "empty name", "a non-empty name"))
            }
            Some(nm) => {
                let clash = nm
                    .get_ref()
                    .strip_prefix(prefix.as_str())
                    .and_then(|d| d.parse::<usize>().ok())
                    .filter(|i| (1..=n).contains(i) && *nm.get_ref() == format!("{prefix}{i}"));
                if clash.is_some() {
                    return Err(ctx.invalid(
                        "chain.carrier.name",
                        nm,
                        "the carrier has the name of a segment",
                        &format!("a name other than {prefix}1 ... {prefix}{n}"),
                    ));
                }
                nm.get_ref().clone()
            }
        };
        let m = ctx.quantity("chain.carrier.mass_kg", &cr.mass_kg, Quantity::Mass)?;
        let jt = ctx.quantity("chain.carrier.jt_kg_m2", &cr.jt_kg_m2, Quantity::Inertia)?;
        let jpc = ctx.quantity("chain.carrier.jp_kg_m2", &cr.jp_kg_m2, Quantity::Inertia)?;
        check_triangle(ctx, "chain.carrier.jp_kg_m2", &cr.jp_kg_m2, [jt, jt, jpc])?;
        let h = ctx.quantity(
            "chain.carrier.half_length_m",
            &cr.half_length_m,
            Quantity::Length,
        )?;
        carrier_joint = match &cr.joint {
            None => None,
            Some(j) => Some(validate_joint(ctx, "chain.carrier.joint", j)?),
        };
        sys.bodies.push(RigidBody::axisymmetric(&name, m, jt, jpc));
        sys.rest_positions_m.push(Vector3::new(0.0, 0.0, -h));
        first = 1;
    }
    for i in 0..n {
        sys.bodies.push(RigidBody::axisymmetric(
            &format!("{prefix}{}", i + 1),
            ms,
            jts,
            jps,
        ));
        sys.rest_positions_m
            .push(Vector3::new(0.0, 0.0, (i as f64 + 0.5) * ls));
    }
    if first == 1 {
        carrier_joint.as_ref().unwrap_or(&joint).add_at_height(
            &mut sys,
            BodyId::from_index(0),
            BodyId::from_index(1),
            0.0,
        );
    }
    for i in 0..n - 1 {
        joint.add_at_height(
            &mut sys,
            BodyId::from_index(first + i),
            BodyId::from_index(first + i + 1),
            (i + 1) as f64 * ls,
        );
    }
    Ok(sys)
}

/// Both ends of an element; they may not be on the same body, nor both on the ground.
fn element_ends(
    ctx: &Ctx,
    key: &str,
    a: &Spanned<RawAnchor>,
    b: &Spanned<RawAnchor>,
    sys: &System,
    names: &str,
) -> Result<(Anchor, Anchor), ConfigError> {
    let aa = anchor(ctx, &format!("{key}.a"), a, sys, names)?;
    let bb = anchor(ctx, &format!("{key}.b"), b, sys, names)?;
    let same = match (aa.body(), bb.body()) {
        (Some(i), Some(j)) if i == j => Some(format!(
            "joins body `{}` to itself",
            sys.bodies[i.index()].name
        )),
        (None, None) => Some("joins the ground to the ground".to_string()),
        _ => None,
    };
    if let Some(why) = same {
        return Err(ctx.invalid_at(
            &format!("{key}.b"),
            b.span(),
            ctx.src.get(b.span()).unwrap_or(""),
            &format!("the element {why}"),
            "two different bodies, or a body and the ground",
        ));
    }
    Ok((aa, bb))
}

/// One end of an element.
fn anchor(
    ctx: &Ctx,
    key: &str,
    a: &Spanned<RawAnchor>,
    sys: &System,
    names: &str,
) -> Result<Anchor, ConfigError> {
    let r = a.get_ref();
    let mut p = Vector3::zeros();
    for (i, v) in r.point_m.iter().enumerate() {
        p[i] = ctx.quantity(&format!("{key}.point_m[{i}]"), v, Quantity::Coordinate)?;
    }
    let one = "exactly one of body = \"<name>\" or ground = true";
    match (&r.body, &r.ground) {
        (Some(b), None) => match sys.body_id(b.get_ref()) {
            Some(i) => Ok(Anchor::Body(i, p)),
            None => Err(ctx.invalid(
                &format!("{key}.body"),
                b,
                "no [[body]] of that name",
                &format!("one of the [[body]] names: {names}"),
            )),
        },
        (None, Some(g)) if *g.get_ref() => Ok(Anchor::Ground(p)),
        (None, Some(g)) => Err(ctx.invalid(
            &format!("{key}.ground"),
            g,
            "`ground = false` names no anchor",
            one,
        )),
        (Some(_), Some(_)) => Err(ctx.invalid_at(
            key,
            a.span(),
            ctx.src.get(a.span()).unwrap_or(""),
            "an anchor is on a body or on the ground, not both",
            one,
        )),
        (None, None) => Err(ctx.invalid_at(
            key,
            a.span(),
            ctx.src.get(a.span()).unwrap_or(""),
            "the anchor names neither a body nor the ground",
            one,
        )),
    }
}

/// The initial state of a `[[body]]` / `[chain]` system: the rest positions, the common spin of
/// `[initial] theta_dot`, then the `[initial.<body>]` tables (positions as offsets from rest).
fn validate_initial(
    ctx: &Ctx,
    sys: &System,
    init: Option<&RawInitial>,
    phi_lim: f64,
) -> Result<Vec<f64>, ConfigError> {
    let mut y = vec![0.0; sys.state_len()];
    let nd = sys.n_dof();
    for i in 0..sys.n_bodies() {
        let r = sys.rest_position(i);
        y[6 * i..6 * i + 3].copy_from_slice(r.as_slice());
    }
    let Some(init) = init else { return Ok(y) };
    let spin = match (&init.theta_dot, &init.theta_dot_rpm) {
        (Some(_), Some(r)) => {
            return Err(ctx.invalid(
                "initial.theta_dot_rpm",
                r,
                "the spin of every body is already given as initial.theta_dot",
                "either theta_dot (rad/s) or theta_dot_rpm",
            ))
        }
        (Some(w), None) => Some(ctx.quantity("initial.theta_dot", w, Quantity::AngularRate)?),
        (None, Some(r)) => Some(ctx.rpm("initial.theta_dot_rpm", r)?),
        (None, None) => None,
    };
    if let Some(w) = spin {
        for i in 0..sys.n_bodies() {
            y[nd + 6 * i + 5] = w;
        }
    }
    let mut seen = vec![false; sys.n_bodies()];
    for (name, b) in &init.bodies {
        let key = format!("initial.{}", name.get_ref());
        let Some(i) = sys.body_index(name.get_ref()) else {
            return Err(ctx.invalid(
                &key,
                name,
                "no [[body]] or [chain] body of that name",
                &format!("[initial.<name>] for the bodies {}", name_list(sys, false)),
            ));
        };
        // TOML itself rejects a table given twice; this guards `initial.body1` vs `"body1"`.
        if std::mem::replace(&mut seen[i], true) {
            return Err(ctx.invalid(&key, name, "given twice", "one table per body"));
        }
        for (k, v) in b.entries().into_iter().enumerate() {
            let Some(v) = v else { continue };
            let c = if k < 6 {
                COORD_NAMES[k].to_string()
            } else {
                format!("{}_dot", COORD_NAMES[k - 6])
            };
            let q = [
                Quantity::Coordinate,
                Quantity::Angle,
                Quantity::Velocity,
                Quantity::AngularRate,
            ][k / 3];
            let x = ctx.quantity(&format!("{key}.{c}"), v, q)?;
            if k == 4 && x.abs() >= phi_lim {
                return Err(ctx.invalid(
                    &format!("{key}.{c}"),
                    v,
                    "the angles of Appendix A are singular at 90 degrees",
                    &format!(
                        "|phi_y| < simulation.phi_y_limit_deg = {} deg ({phi_lim} rad)",
                        phi_lim.to_degrees()
                    ),
                ));
            }
            // positions are offsets from the rest position
            if k < 3 {
                y[6 * i + k] += x;
            } else {
                y[if k < 6 { 6 * i + k } else { nd + 6 * i + k - 6 }] = x;
            }
        }
        if let Some(r) = &b.theta_dot_rpm {
            if let Some(w) = &b.theta_dot {
                return Err(ctx.invalid(
                    &format!("{key}.theta_dot_rpm"),
                    r,
                    &format!(
                        "the spin rate is already given as theta_dot = {}",
                        w.get_ref()
                    ),
                    "either theta_dot (rad/s) or theta_dot_rpm",
                ));
            }
            y[nd + 6 * i + 5] = ctx.rpm(&format!("{key}.theta_dot_rpm"), r)?;
        }
    }
    Ok(y)
}

impl Config {
    /// The options a configuration's `[simulation]` gives for the plant formulation `form`
    /// (uniform tolerances, or the rates' scaled by `rate_atol_scale_1_s` when it is given).
    pub fn loop_options(
        &self,
        form: crate::model::system::Formulation,
    ) -> crate::control::closed_loop::LoopOptions {
        crate::control::closed_loop::LoopOptions {
            duration_s: self.sim.duration_s,
            open_loop_dt_s: self.sim.sample_dt_s,
            rtol: self.sim.rtol,
            atol: self.sim.atol,
            atol_scale: match (self.rate_atol_scale_1_s, &self.system) {
                (Some(w), Some(sys)) => crate::control::closed_loop::rate_atol_scale(sys, w),
                _ => Vec::new(),
            },
            form,
            phi_y_limit_rad: self.phi_y_limit_rad,
            // DOP853 takes 12 evaluations a step
            max_rhs_evaluations: u64::from(self.sim.max_steps).saturating_mul(12),
        }
    }
}
