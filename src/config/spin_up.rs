//! The `[spin_up]` section of a configuration file: a raw serde mirror with spans
//! (`deny_unknown_fields`), validated into a [`SpinUpSpec`] with body names resolved. Every
//! error names the key, the line and the allowed range (as [`crate::config`] does). Keys, units
//! and ranges are documented in `docs/config.md`.

use crate::config::ranges::Quantity;
use crate::config::sweep::leaves;
use crate::config::{ConfigError, Ctx};
use crate::control::spin_up::{SpinUpSpec, TorqueProfile};
use crate::model::body::BodyId;
use crate::model::system::System;
use serde::Deserialize;
use toml::Spanned;

/// `[spin_up]`.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawSpinUp {
    /// The body the torque acts on (default: `control.carrier`, else the first body).
    pub body: Option<Spanned<String>>,
    /// Several driven bodies (instead of `body`); the first one's speed is measured.
    pub bodies: Option<Spanned<Vec<Spanned<String>>>>,
    /// Their shares of the torque (default equal; normalized on reading).
    pub shares: Option<Spanned<Vec<Spanned<f64>>>>,
    /// Constant torque, N m.
    pub torque_n_m: Option<Spanned<f64>>,
    /// Ramp: the operating speed, rad/s.
    pub to_rad_s: Option<Spanned<f64>>,
    /// Ramp: its duration, s.
    pub duration_s: Option<Spanned<f64>>,
    /// `[[t_s, torque_n_m], ...]`.
    pub profile: Option<Spanned<Vec<RawPoint>>>,
    /// Spin speed at which the torque stops, rad/s.
    pub stop_at_rad_s: Option<Spanned<f64>>,
    /// Sample rate of the torque's zero-order hold, Hz.
    pub rate_hz: Option<Spanned<f64>>,
}

/// One point `[t_s, torque_n_m]` of a torque table, as written (its length checked on
/// validation, with its line).
pub type RawPoint = Spanned<Vec<Spanned<f64>>>;

leaves!(RawSpinUp: shares, torque_n_m, to_rad_s, duration_s, profile, stop_at_rad_s, rate_hz);

const FORMS: &str = "one of: torque_n_m (constant); to_rad_s with duration_s (a ramp of the \
                     spin rate); profile = [[t_s, torque_n_m], ...]";

/// The body of `name`, or an error listing the bodies.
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

/// Validates a raw `[spin_up]` section spanning `span`; `carrier` is `control.carrier` when the
/// file has a `[control]` section.
pub(crate) fn validate(
    ctx: &Ctx,
    raw: &RawSpinUp,
    span: std::ops::Range<usize>,
    sys: &System,
    carrier: Option<BodyId>,
) -> Result<SpinUpSpec, ConfigError> {
    let k = |s: &str| format!("spin_up.{s}");
    let given: Vec<(&str, std::ops::Range<usize>)> = [
        ("torque_n_m", raw.torque_n_m.as_ref().map(|v| v.span())),
        ("to_rad_s", raw.to_rad_s.as_ref().map(|v| v.span())),
        ("profile", raw.profile.as_ref().map(|v| v.span())),
    ]
    .into_iter()
    .filter_map(|(n, s)| s.map(|s| (n, s)))
    .collect();
    if given.len() > 1 {
        let (n, s) = given[1].clone();
        return Err(ctx.invalid_at(
            &k(n),
            s.clone(),
            ctx.src.get(s).unwrap_or(""),
            &format!("the torque is already given by spin_up.{}", given[0].0),
            FORMS,
        ));
    }
    let profile = match (&raw.torque_n_m, &raw.to_rad_s, &raw.profile) {
        (Some(t), None, None) => TorqueProfile::Constant {
            torque_n_m: ctx.quantity(&k("torque_n_m"), t, Quantity::Torque)?,
        },
        (None, Some(w), None) => {
            let Some(d) = &raw.duration_s else {
                return Err(ctx.invalid(
                    &k("to_rad_s"),
                    w,
                    "a ramp needs its duration",
                    "to_rad_s with duration_s (s)",
                ));
            };
            if let Some(s) = &raw.stop_at_rad_s {
                return Err(ctx.invalid(
                    &k("stop_at_rad_s"),
                    s,
                    "a ramp stops at its to_rad_s",
                    "stop_at_rad_s with torque_n_m or profile only",
                ));
            }
            TorqueProfile::Ramp {
                to_rad_s: ctx.quantity(&k("to_rad_s"), w, Quantity::AngularRate)?,
                duration_s: ctx.quantity(&k("duration_s"), d, Quantity::Duration)?,
            }
        }
        (None, None, Some(p)) => {
            let rows = p.get_ref();
            if rows.len() < 2 {
                return Err(ctx.invalid_at(
                    &k("profile"),
                    p.span(),
                    ctx.src.get(p.span()).unwrap_or(""),
                    "a torque table needs at least two points",
                    "[[t_s, torque_n_m], ...] with two or more points",
                ));
            }
            let mut table: Vec<(f64, f64)> = Vec::with_capacity(rows.len());
            for (i, r) in rows.iter().enumerate() {
                let key = format!("spin_up.profile[{i}]");
                let [t, tau] = r.get_ref().as_slice() else {
                    return Err(ctx.invalid_at(
                        &key,
                        r.span(),
                        ctx.src.get(r.span()).unwrap_or(""),
                        &format!("{} numbers", r.get_ref().len()),
                        "two numbers [t_s, torque_n_m]",
                    ));
                };
                let tv = *t.get_ref();
                if tv != 0.0 {
                    ctx.quantity(&format!("{key}[0]"), t, Quantity::Duration)?;
                }
                if let Some(prev) = table.last().filter(|p| p.0 >= tv) {
                    return Err(ctx.invalid(
                        &format!("{key}[0]"),
                        t,
                        &format!("not after the previous point's time {} s", prev.0),
                        "times >= 0 s, strictly increasing",
                    ));
                }
                let tau = ctx.quantity(&format!("{key}[1]"), tau, Quantity::Torque)?;
                table.push((tv, tau));
            }
            TorqueProfile::Table(table)
        }
        (None, None, None) => {
            if let Some(d) = &raw.duration_s {
                return Err(ctx.invalid(
                    &k("duration_s"),
                    d,
                    "a ramp's duration without its speed",
                    "to_rad_s with duration_s",
                ));
            }
            return Err(ConfigError::Missing {
                path: format!("{}:{}", ctx.path, ctx.line(span.start)),
                key: "spin_up.torque_n_m".into(),
                hint: format!("[spin_up] needs a torque, {FORMS}"),
            });
        }
        _ => unreachable!("two torque forms are refused above"),
    };
    if let (Some(d), false) = (
        &raw.duration_s,
        matches!(profile, TorqueProfile::Ramp { .. }),
    ) {
        return Err(ctx.invalid(
            &k("duration_s"),
            d,
            "the duration belongs to a ramp (to_rad_s)",
            "duration_s with to_rad_s only",
        ));
    }
    let bodies: Vec<BodyId> = match (&raw.body, &raw.bodies) {
        (Some(_), Some(b)) => {
            return Err(ctx.invalid_at(
                &k("bodies"),
                b.span(),
                ctx.src.get(b.span()).unwrap_or(""),
                "the driven body is already given as spin_up.body",
                "either body = \"<name>\" or bodies = [\"<name>\", ...]",
            ))
        }
        (Some(b), None) => vec![body(ctx, &k("body"), b, sys)?],
        (None, Some(list)) => {
            if list.get_ref().is_empty() {
                return Err(ctx.invalid_at(
                    &k("bodies"),
                    list.span(),
                    "[]",
                    "no driven body",
                    "one or more names of [[body]] tables",
                ));
            }
            let mut out: Vec<BodyId> = Vec::new();
            for (i, n) in list.get_ref().iter().enumerate() {
                let key = format!("spin_up.bodies[{i}]");
                let id = body(ctx, &key, n, sys)?;
                if out.contains(&id) {
                    return Err(ctx.invalid(&key, n, "driven twice", "each body once"));
                }
                out.push(id);
            }
            out
        }
        (None, None) => vec![carrier.unwrap_or(BodyId::from_index(0))],
    };
    let shares: Vec<f64> = match &raw.shares {
        None => vec![1.0 / bodies.len() as f64; bodies.len()],
        Some(s) => {
            if s.get_ref().len() != bodies.len() {
                return Err(ctx.invalid_at(
                    &k("shares"),
                    s.span(),
                    &format!("{} shares", s.get_ref().len()),
                    &format!("{} driven bodies", bodies.len()),
                    "one share per driven body (spin_up.bodies)",
                ));
            }
            let mut v = Vec::new();
            for (i, x) in s.get_ref().iter().enumerate() {
                v.push(ctx.positive(&format!("spin_up.shares[{i}]"), x)?);
            }
            let total: f64 = v.iter().sum();
            v.iter().map(|x| x / total).collect()
        }
    };
    let stop_at_rad_s = match &raw.stop_at_rad_s {
        None => None,
        Some(v) => Some(ctx.quantity(&k("stop_at_rad_s"), v, Quantity::AngularRate)?),
    };
    let rate_hz = match &raw.rate_hz {
        None => 1000.0,
        Some(v) => ctx.quantity(&k("rate_hz"), v, Quantity::ControlRate)?,
    };
    let spec = SpinUpSpec {
        profile,
        bodies: bodies.into_iter().zip(shares).collect(),
        stop_at_rad_s,
        rate_hz,
    };
    spec.check(sys).map_err(|e| {
        ctx.invalid_at(
            "spin_up",
            span.clone(),
            "[spin_up]",
            &e.to_string(),
            "a consistent [spin_up] section (docs/config.md)",
        )
    })?;
    Ok(spec)
}
