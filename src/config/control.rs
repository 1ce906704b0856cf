//! The `[control]` section of a configuration file: a raw serde mirror with spans
//! (`deny_unknown_fields`), validated into a [`ControlSpec`] with body names resolved. Every
//! error names the key, the line and the allowed range (as [`crate::config`] does). Keys, units
//! and ranges are documented in `docs/control.md`.

use crate::config::ranges::Quantity;
use crate::config::sweep::leaves;
use crate::config::{ConfigError, Ctx, Triple};
use crate::control::attitude::AttitudeSpec;
use crate::control::damper::{ActuatorSpec, DamperSpec};
use crate::control::sensor::NoiseSpec;
pub use crate::control::ControlSpec;
use crate::model::body::BodyId;
use crate::model::system::System;
use nalgebra::Vector3;
use serde::Deserialize;
use toml::Spanned;

/// `[control]`.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawControl {
    /// Body carrying the sensors and actuators.
    pub carrier: Spanned<String>,
    /// `false` runs the file open loop.
    pub enabled: Option<Spanned<bool>>,
    /// `[control.sensor]`.
    pub sensor: Option<RawSensor>,
    /// `[control.attitude]`.
    pub attitude: Option<Spanned<RawAttitude>>,
    /// `[[control.damper]]`.
    #[serde(default)]
    pub damper: Vec<Spanned<RawDamper>>,
}

/// `[control.sensor]`.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawSensor {
    /// Noise seed.
    pub seed: Option<Spanned<u64>>,
    /// rad.
    pub noise_attitude_rad: Option<Spanned<f64>>,
    /// rad/s.
    pub noise_rate_rad_s: Option<Spanned<f64>>,
    /// m.
    pub noise_displacement_m: Option<Spanned<f64>>,
    /// m/s.
    pub noise_velocity_m_s: Option<Spanned<f64>>,
    /// `bias_attitude_rad`.
    pub bias_attitude_rad: Option<Spanned<Triple>>,
    /// `bias_rate_rad_s`.
    pub bias_rate_rad_s: Option<Spanned<Triple>>,
    /// `bias_displacement_m`.
    pub bias_displacement_m: Option<Spanned<Triple>>,
    /// `bias_velocity_m_s`.
    pub bias_velocity_m_s: Option<Spanned<Triple>>,
}

/// `[control.attitude]`.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawAttitude {
    /// Hz.
    pub rate_hz: Spanned<f64>,
    /// Samples.
    pub delay_samples: Option<Spanned<i64>>,
    /// Commanded spin-axis direction (inertial).
    pub direction: Option<Spanned<Triple>>,
    /// N m.
    pub kp_n_m: Spanned<f64>,
    /// N m s/rad.
    pub kd_n_m_s: Spanned<f64>,
    /// N m (restoring pointing gain).
    pub kr_n_m: Option<Spanned<f64>>,
    /// rad/s (the precession gain's ramp).
    pub blend_rad_s: Option<Spanned<f64>>,
    /// N m.
    pub max_torque_n_m: Option<Spanned<f64>>,
}

/// `[[control.damper]]`.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawDamper {
    /// Name.
    pub name: Option<Spanned<String>>,
    /// The body the actuators push against the carrier.
    pub body: Spanned<String>,
    /// Hz.
    pub rate_hz: Spanned<f64>,
    /// Samples.
    pub delay_samples: Option<Spanned<i64>>,
    /// N s/m.
    pub c_nr_n_s_m: Spanned<f64>,
    /// N s/m.
    pub cancel_rotating_n_s_m: Option<Spanned<f64>>,
    /// Dimensionless.
    pub rho: Option<Spanned<f64>>,
    /// Dimensionless.
    pub sigma: Option<Spanned<f64>>,
    /// Per carrier axis.
    pub weights: Option<Spanned<Triple>>,
    /// N.
    pub f_total_n: Option<Spanned<f64>>,
    /// Iterations.
    pub qp_max_iter: Option<Spanned<i64>>,
    /// Turn the target to cancel the carrier's turn during delay and hold.
    pub compensate_hold: Option<Spanned<bool>>,
    /// Use the exact unconstrained minimizer where it satisfies every constraint.
    pub qp_shortcut: Option<Spanned<bool>>,
    /// Hz: first-order lag of every actuator.
    pub bandwidth_hz: Option<Spanned<f64>>,
    /// `quantum_n`.
    pub quantum_n: Option<Spanned<f64>>,
    /// `[[control.damper.actuator]]`.
    #[serde(default)]
    pub actuator: Vec<Spanned<RawActuator>>,
}

/// `[[control.damper.actuator]]`.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawActuator {
    /// Name.
    pub name: Option<Spanned<String>>,
    /// m, the carrier's body coordinates (and the other body's, without `other_point_m`).
    pub point_m: Spanned<Triple>,
    /// m, the other body's coordinates of the same point (default: `point_m`).
    pub other_point_m: Option<Spanned<Triple>>,
    /// Carrier axes.
    pub direction: Spanned<Triple>,
    /// N.
    pub min_n: Option<Spanned<f64>>,
    /// N.
    pub max_n: Option<Spanned<f64>>,
    /// N/s.
    pub slew_n_s: Option<Spanned<f64>>,
}

leaves!(RawControl: sensor, attitude, damper);
leaves!(RawSensor: seed, noise_attitude_rad, noise_rate_rad_s, noise_displacement_m, noise_velocity_m_s, bias_attitude_rad, bias_rate_rad_s, bias_displacement_m, bias_velocity_m_s);
leaves!(RawAttitude: rate_hz, delay_samples, direction, kp_n_m, kd_n_m_s, kr_n_m, blend_rad_s, max_torque_n_m);
leaves!(RawDamper: rate_hz, delay_samples, c_nr_n_s_m, cancel_rotating_n_s_m, rho, sigma, weights, f_total_n, qp_max_iter, bandwidth_hz, quantum_n, actuator);
leaves!(RawActuator: point_m, other_point_m, direction, min_n, max_n, slew_n_s);

fn arr_str(a: &[f64; 3]) -> String {
    format!("[{}, {}, {}]", a[0], a[1], a[2])
}

fn not_nan(ctx: &Ctx, key: &str, v: &Spanned<f64>) -> Result<f64, ConfigError> {
    if v.get_ref().is_nan() {
        Err(ctx.invalid(key, v, "not a number", "real numbers or +-inf"))
    } else {
        Ok(*v.get_ref())
    }
}

fn rate(ctx: &Ctx, key: &str, v: &Spanned<f64>) -> Result<f64, ConfigError> {
    ctx.quantity(key, v, Quantity::ControlRate)
}

/// A force limit: in the range of forces, or an infinity (no limit).
fn force_limit(ctx: &Ctx, key: &str, v: &Spanned<f64>) -> Result<f64, ConfigError> {
    let x = not_nan(ctx, key, v)?;
    if x.is_infinite() || Quantity::Force.range().contains(x) {
        Ok(x)
    } else {
        let allowed = format!("{}, or +-inf for none", Quantity::Force.range().describe());
        Err(ctx.invalid(key, v, "out of range", &allowed))
    }
}

/// The most actuators one damper may have (the QP's size grows with their number).
pub const MAX_ACTUATORS: usize = 64;

fn delay(ctx: &Ctx, key: &str, v: &Option<Spanned<i64>>) -> Result<usize, ConfigError> {
    match v {
        None => Ok(0),
        Some(d) if (0..=10_000).contains(d.get_ref()) => Ok(*d.get_ref() as usize),
        Some(d) => Err(ctx.invalid(key, d, "not a whole number of samples", "0 to 10000")),
    }
}

fn unit(ctx: &Ctx, key: &str, v: &Spanned<Triple>) -> Result<Vector3<f64>, ConfigError> {
    let a = &v.get_ref().values();
    let d = Vector3::new(a[0], a[1], a[2]);
    let n = d.norm();
    if !n.is_finite() || n == 0.0 {
        return Err(ctx.invalid_at(
            key,
            v.span(),
            &arr_str(a),
            "must be a finite non-zero vector",
            "finite vectors of non-zero length (normalized on reading)",
        ));
    }
    Ok(d / n)
}

fn body(ctx: &Ctx, key: &str, v: &Spanned<String>, sys: &System) -> Result<BodyId, ConfigError> {
    sys.body_id(v.get_ref()).ok_or_else(|| {
        let names: Vec<String> = sys.bodies.iter().map(|b| format!("`{}`", b.name)).collect();
        ctx.invalid(
            key,
            v,
            "no body of that name",
            &format!("names of [[body]] tables: {}", names.join(", ")),
        )
    })
}

/// Validates a raw `[control]` section.
pub(crate) fn validate(
    ctx: &Ctx,
    raw: RawControl,
    sys: &System,
) -> Result<ControlSpec, ConfigError> {
    let carrier = body(ctx, "control.carrier", &raw.carrier, sys)?;
    let mut noise = NoiseSpec::default();
    if let Some(s) = &raw.sensor {
        noise.seed = s.seed.as_ref().map(|v| *v.get_ref()).unwrap_or(0);
        let nn = |k: &str, v: &Option<Spanned<f64>>| -> Result<f64, ConfigError> {
            v.as_ref()
                .map(|v| ctx.quantity(&format!("control.sensor.{k}"), v, Quantity::Noise))
                .unwrap_or(Ok(0.0))
        };
        noise.attitude_rad = nn("noise_attitude_rad", &s.noise_attitude_rad)?;
        noise.rate_rad_s = nn("noise_rate_rad_s", &s.noise_rate_rad_s)?;
        noise.displacement_m = nn("noise_displacement_m", &s.noise_displacement_m)?;
        noise.velocity_m_s = nn("noise_velocity_m_s", &s.noise_velocity_m_s)?;
        let bias =
            |k: &str, v: &Option<Spanned<Triple>>, max: f64| -> Result<Vector3<f64>, ConfigError> {
                let Some(t) = v else {
                    return Ok(Vector3::zeros());
                };
                let key = format!("control.sensor.{k}");
                for c in &t.get_ref().0 {
                    let x = not_nan(ctx, &key, c)?;
                    if x.abs() > max {
                        return Err(ctx.invalid(
                            &key,
                            c,
                            "out of range",
                            &format!("three finite numbers, each within ±{max:e}"),
                        ));
                    }
                }
                Ok(Vector3::from(t.get_ref().values()))
            };
        noise.bias.attitude_rad = bias("bias_attitude_rad", &s.bias_attitude_rad, 0.1)?;
        noise.bias.rate_rad_s = bias("bias_rate_rad_s", &s.bias_rate_rad_s, 1.0e2)?;
        noise.bias.displacement_m = bias("bias_displacement_m", &s.bias_displacement_m, 1.0)?;
        noise.bias.velocity_m_s = bias("bias_velocity_m_s", &s.bias_velocity_m_s, 1.0e2)?;
    }
    let attitude = match &raw.attitude {
        None => None,
        Some(a) => {
            let a = a.get_ref();
            let k = |s: &str| format!("control.attitude.{s}");
            let direction = match &a.direction {
                Some(d) => unit(ctx, &k("direction"), d)?,
                None => Vector3::z(),
            };
            let max_torque_n_m = match &a.max_torque_n_m {
                Some(v) => {
                    let x = not_nan(ctx, &k("max_torque_n_m"), v)?;
                    if x <= 0.0 {
                        return Err(ctx.invalid(
                            &k("max_torque_n_m"),
                            v,
                            "the torque limit must be positive",
                            "> 0 N m, or inf for none",
                        ));
                    }
                    x
                }
                None => f64::INFINITY,
            };
            Some(AttitudeSpec {
                carrier,
                direction,
                kp_n_m: ctx.quantity(&k("kp_n_m"), &a.kp_n_m, Quantity::Gain)?,
                kd_n_m_s: ctx.quantity(&k("kd_n_m_s"), &a.kd_n_m_s, Quantity::Gain)?,
                kr_n_m: match &a.kr_n_m {
                    Some(v) => ctx.quantity(&k("kr_n_m"), v, Quantity::Gain)?,
                    None => 0.0,
                },
                blend_rad_s: match &a.blend_rad_s {
                    Some(v) => ctx.quantity(&k("blend_rad_s"), v, Quantity::SpinRamp)?,
                    None => 0.0,
                },
                max_torque_n_m,
                rate_hz: rate(ctx, &k("rate_hz"), &a.rate_hz)?,
                delay_samples: delay(ctx, &k("delay_samples"), &a.delay_samples)?,
            })
        }
    };
    let mut dampers = Vec::new();
    for (i, d) in raw.damper.iter().enumerate() {
        let span = d.span();
        let d = d.get_ref();
        let k = |s: &str| format!("control.damper[{i}].{s}");
        let other = body(ctx, &k("body"), &d.body, sys)?;
        if other == carrier {
            return Err(ctx.invalid(
                &k("body"),
                &d.body,
                "the damper must join the carrier to another body",
                "a body other than control.carrier",
            ));
        }
        let opt_q = |s: &str, v: &Option<Spanned<f64>>, q: Quantity| -> Result<f64, ConfigError> {
            v.as_ref()
                .map(|v| ctx.quantity(&k(s), v, q))
                .unwrap_or(Ok(0.0))
        };
        let weights = match &d.weights {
            None => [1.0; 3],
            Some(w) => {
                let a = w.get_ref().values();
                if a.iter().any(|x| !x.is_finite() || *x <= 0.0) {
                    return Err(ctx.invalid_at(
                        &k("weights"),
                        w.span(),
                        &arr_str(&a),
                        "every weight must be positive",
                        "three finite numbers > 0",
                    ));
                }
                a
            }
        };
        let bandwidth_hz = match &d.bandwidth_hz {
            None => f64::INFINITY,
            Some(v) => {
                let x = not_nan(ctx, &k("bandwidth_hz"), v)?;
                if x <= 0.0 || (x.is_finite() && x > 1e9) {
                    return Err(ctx.invalid(
                        &k("bandwidth_hz"),
                        v,
                        "the actuator bandwidth must be positive",
                        "> 0 up to 1e9 Hz, or inf for ideal actuators",
                    ));
                }
                x
            }
        };
        let quantum_n = match &d.quantum_n {
            None => 0.0,
            Some(v) => {
                let x = not_nan(ctx, &k("quantum_n"), v)?;
                if !(0.0..=1.0e6).contains(&x) {
                    return Err(ctx.invalid(
                        &k("quantum_n"),
                        v,
                        "the command resolution must be zero or positive",
                        "0 (none) ..= 1e6 N",
                    ));
                }
                x
            }
        };
        let f_total_n = match &d.f_total_n {
            None => f64::INFINITY,
            Some(v) => {
                let x = not_nan(ctx, &k("f_total_n"), v)?;
                if x <= 0.0 {
                    return Err(ctx.invalid(
                        &k("f_total_n"),
                        v,
                        "the force budget must be positive",
                        "> 0 N, or inf for none",
                    ));
                }
                x
            }
        };
        let qp_max_iter = match &d.qp_max_iter {
            None => 100,
            Some(v) if (1..=10_000).contains(v.get_ref()) => *v.get_ref() as u32,
            Some(v) => return Err(ctx.invalid(&k("qp_max_iter"), v, "out of range", "1 to 10000")),
        };
        let mut actuators: Vec<ActuatorSpec> = Vec::new();
        for (j, a_sp) in d.actuator.iter().enumerate() {
            let a = a_sp.get_ref();
            let ka = |s: &str| format!("control.damper[{i}].actuator[{j}].{s}");
            if j == MAX_ACTUATORS {
                return Err(ctx.invalid_at(
                    &k("actuator"),
                    a_sp.span(),
                    &format!("{} actuators", d.actuator.len()),
                    "too many actuators for one damper",
                    &format!("1 ..= {MAX_ACTUATORS} [[control.damper.actuator]] tables"),
                ));
            }
            let name = a
                .name
                .as_ref()
                .map(|n| n.get_ref().clone())
                .unwrap_or_else(|| format!("u{j}"));
            if let Some(prev) = actuators.iter().position(|x| x.name == name) {
                return Err(ctx.invalid_at(
                    &ka("name"),
                    a.name.as_ref().map(|n| n.span()).unwrap_or(a_sp.span()),
                    &name,
                    &format!("duplicate actuator name (also actuator[{prev}]): the output columns are named after it"),
                    "a name unique within the damper",
                ));
            }
            let p = a.point_m.get_ref().values();
            for (c, x) in a.point_m.get_ref().iter().enumerate() {
                ctx.quantity(&format!("{}[{c}]", ka("point_m")), x, Quantity::Coordinate)?;
            }
            let q = match &a.other_point_m {
                Some(q) => {
                    for (c, x) in q.get_ref().iter().enumerate() {
                        let key = format!("{}[{c}]", ka("other_point_m"));
                        ctx.quantity(&key, x, Quantity::Coordinate)?;
                    }
                    q.get_ref().values()
                }
                None => p,
            };
            let min_n = match &a.min_n {
                Some(v) => force_limit(ctx, &ka("min_n"), v)?,
                None => f64::NEG_INFINITY,
            };
            let max_n = match &a.max_n {
                Some(v) => force_limit(ctx, &ka("max_n"), v)?,
                None => f64::INFINITY,
            };
            if min_n > max_n {
                let v = a
                    .min_n
                    .as_ref()
                    .or(a.max_n.as_ref())
                    .expect("a finite limit");
                return Err(ctx.invalid(
                    &ka("min_n"),
                    v,
                    &format!("min_n = {min_n} exceeds max_n = {max_n}"),
                    "min_n <= max_n",
                ));
            }
            if min_n > 0.0 || max_n < 0.0 {
                let v = if min_n > 0.0 {
                    a.min_n.as_ref()
                } else {
                    a.max_n.as_ref()
                };
                let v = v.expect("a finite limit");
                return Err(ctx.invalid(
                    &if min_n > 0.0 {
                        ka("min_n")
                    } else {
                        ka("max_n")
                    },
                    v,
                    "the limits must contain zero (the loop starts from a zero command)",
                    "min_n <= 0 <= max_n",
                ));
            }
            let slew_n_s = match &a.slew_n_s {
                Some(v) => {
                    let x = not_nan(ctx, &ka("slew_n_s"), v)?;
                    if x <= 0.0 {
                        return Err(ctx.invalid(
                            &ka("slew_n_s"),
                            v,
                            "the slew-rate limit must be positive",
                            "> 0 N/s, or inf for none",
                        ));
                    }
                    x
                }
                None => f64::INFINITY,
            };
            actuators.push(ActuatorSpec {
                name,
                point_m: Vector3::new(p[0], p[1], p[2]),
                other_point_m: Vector3::new(q[0], q[1], q[2]),
                direction: unit(ctx, &ka("direction"), &a.direction)?,
                min_n,
                max_n,
                slew_n_s,
            });
        }
        if actuators.is_empty() {
            return Err(ConfigError::Missing {
                path: format!("{}:{}", ctx.path, ctx.line(span.start)),
                key: k("actuator"),
                hint: "add [[control.damper.actuator]] tables with point_m and direction".into(),
            });
        }
        let qp_shortcut = d.qp_shortcut.as_ref().filter(|b| *b.get_ref());
        let name = d
            .name
            .as_ref()
            .map(|n| n.get_ref().clone())
            .unwrap_or_else(|| format!("damper{i}"));
        if let Some(prev) = dampers.iter().position(|x: &DamperSpec| x.name == name) {
            return Err(ctx.invalid_at(
                &k("name"),
                d.name.as_ref().map(|n| n.span()).unwrap_or(span.clone()),
                &name,
                &format!("duplicate damper name (also control.damper[{prev}]): the output columns are named after it"),
                "a name unique among the [[control.damper]] tables",
            ));
        }
        let spec = DamperSpec {
            name,
            carrier,
            other,
            actuators,
            c_nr_n_s_m: ctx.quantity(&k("c_nr_n_s_m"), &d.c_nr_n_s_m, Quantity::Damping)?,
            cancel_rotating_n_s_m: opt_q(
                "cancel_rotating_n_s_m",
                &d.cancel_rotating_n_s_m,
                Quantity::Damping,
            )?,
            rho: opt_q("rho", &d.rho, Quantity::QpWeight)?,
            sigma: opt_q("sigma", &d.sigma, Quantity::QpWeight)?,
            weights,
            f_total_n,
            rate_hz: rate(ctx, &k("rate_hz"), &d.rate_hz)?,
            delay_samples: delay(ctx, &k("delay_samples"), &d.delay_samples)?,
            qp_max_iter,
            compensate_hold: d
                .compensate_hold
                .as_ref()
                .map(|b| *b.get_ref())
                .unwrap_or(true),
            qp_shortcut: qp_shortcut.is_some(),
            bandwidth_hz,
            quantum_n,
        };
        if let Some(v) = qp_shortcut.filter(|_| spec.shortcut_maps().is_none()) {
            return Err(ctx.invalid(
                &k("qp_shortcut"),
                v,
                "the shortcut needs BᵀWB + (ρ + σ) I positive definite, and with \
                 rho = sigma = 0 these actuators leave it singular",
                "false, or rho > 0 or sigma > 0",
            ));
        }
        dampers.push(spec);
    }
    Ok(ControlSpec {
        carrier,
        enabled: raw.enabled.map(|e| e.into_inner()).unwrap_or(true),
        noise,
        attitude,
        dampers,
    })
}

/// Loads a configuration file with its `[control]` section: the validated
/// [`crate::config::Config`] and its controllers (`None` without `[control]`), read in one pass.
pub fn load_with_control(
    path: &std::path::Path,
) -> Result<(crate::config::Config, Option<ControlSpec>), ConfigError> {
    let cfg = crate::config::load(path)?;
    let spec = cfg.control.clone();
    Ok((cfg, spec))
}
