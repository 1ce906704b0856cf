//! Spin-up: a spin torque about the spin axis, applied to the carrier (or split over bodies),
//! that takes a free rotor from rest (or any speed) to its operating speed inside the sampled
//! closed loop, and what the run went through on the way.
//!
//! The torque is an input of the loop like a controller's command ([`SpinTorque`] implements
//! [`Controller`]): it samples at its own rate, holds its torque between samples (zero-order
//! hold) and acts on each driven body about that body's own spin axis `b = Rᵀ e_z`, as a
//! body-fixed motor or a pair of thrusters does, so it turns with the body. The torque of a
//! sample is the mean of the profile over the hold interval, so the angular impulse applied is
//! the profile's. At the first sample whose measured spin speed (the first driven body's
//! `ω · b`) has reached [`SpinUpSpec::stop_at_rad_s`] from the starting side, the torque stops
//! for good: the speed overshoots the stop by at most one hold interval's gain `τ T / ΣJ_z`.
//!
//! Torque profiles ([`TorqueProfile`]): a constant torque; the ramp `τ = ΣJ_z (ω_to − ω_0) / T`
//! (the whole rotor's polar moment: the bodies spin up together) that takes the rotor from its
//! speed at the first sample to `ω_to` in `T`, stopping there; or a table of `(t, τ)` points,
//! linear between them and zero outside.
//!
//! [`SpinUpHistory`] measures a run sample by sample (spin speed, whirl amplitude, tilt,
//! pointing error, actuator forces) and [`SpinUpHistory::summary`] gives the largest of each
//! with the time and the spin speed at which it happened ([`SpinUpSummary`]).
//!
//! ```
//! use freerotor::control::scenario::Scenario;
//! use freerotor::control::spin_up::{SpinUpHistory, SpinUpSpec, TorqueProfile, Watch};
//! use freerotor::reference::twin::TABLE2;
//!
//! let sys = TABLE2[1].system();
//! let carrier = sys.body_id("body1").unwrap();
//! let spec = SpinUpSpec::new(
//!     carrier,
//!     TorqueProfile::Ramp { to_rad_s: 50.0, duration_s: 0.05 },
//! );
//! let mut s = Scenario::new(sys.clone());
//! s.options.duration_s = 0.1;
//! s.spin_up(&spec)?;
//! let run = s.run()?;
//! let h = SpinUpHistory::of(&sys, &run, &spec, &Watch::of(&sys, None));
//! let sum = h.summary(&sys, &spec);
//! // reached, then the carrier's rate swings about it with the joint's torsion
//! assert!(sum.reached_at_s.is_some());
//! assert!((sum.final_speed_rad_s - 50.0).abs() < 1.0);
//! # Ok::<(), freerotor::control::ControlError>(())
//! ```

use super::closed_loop::LoopOptions;
use super::closed_loop::{channels, fill_kinematics, run_channels, Channel, ClosedLoopResult};
use super::sensor::{Measurement, NoiseSpec, Sensor, SensorPoint};
use super::{ControlError, ControlSpec, Controller, StepInfo};
use crate::model::body::{BodyId, Kinematics};
use crate::model::system::{ExternalWrench, System};
use nalgebra::Vector3;

/// The name of the spin-up input in outputs (its command column is `spin_up.torque_n_m`).
pub const NAME: &str = "spin_up";

/// How the spin torque varies in time.
#[derive(Clone, Debug, PartialEq)]
pub enum TorqueProfile {
    /// A constant torque, N m (negative: spin down), until the stop speed if one is given.
    Constant {
        /// Torque about the spin axis, N m.
        torque_n_m: f64,
    },
    /// The constant torque `ΣJ_z (to_rad_s − ω_0) / duration_s` that takes the whole rotor
    /// from its speed at the first sample `ω_0` to `to_rad_s` in `duration_s`; it stops at
    /// `to_rad_s`.
    Ramp {
        /// The operating speed, rad/s.
        to_rad_s: f64,
        /// Time the ramp takes, s.
        duration_s: f64,
    },
    /// Points `(t s, torque N m)` with strictly increasing times, the torque linear between
    /// them and zero before the first and after the last.
    Table(Vec<(f64, f64)>),
}

impl TorqueProfile {
    /// The torque at time `t_s`, N m, for the constant and table forms (`None` for a ramp,
    /// whose torque depends on the starting speed).
    pub fn at(&self, t_s: f64) -> Option<f64> {
        match self {
            TorqueProfile::Constant { torque_n_m } => Some(*torque_n_m),
            TorqueProfile::Ramp { .. } => None,
            TorqueProfile::Table(p) => Some(table_at(p, t_s)),
        }
    }
}

/// The table's torque at `t` (linear between points, zero outside).
fn table_at(p: &[(f64, f64)], t: f64) -> f64 {
    match p.windows(2).find(|w| w[0].0 <= t && t <= w[1].0) {
        Some(w) => {
            let s = (t - w[0].0) / (w[1].0 - w[0].0);
            w[0].1 + s * (w[1].1 - w[0].1)
        }
        None => 0.0,
    }
}

/// The integral of the table's torque over `[a, b]`, N m s (exact: piecewise linear).
fn table_impulse(p: &[(f64, f64)], a: f64, b: f64) -> f64 {
    let mut sum = 0.0;
    for w in p.windows(2) {
        let (lo, hi) = (w[0].0.max(a), w[1].0.min(b));
        if hi > lo {
            sum += 0.5 * (table_at(w, lo) + table_at(w, hi)) * (hi - lo);
        }
    }
    sum
}

/// A spin-up: the torque profile, the bodies it drives and their shares, the stop speed and
/// the sample rate (the `[spin_up]` section of a configuration file, `docs/config.md`).
#[derive(Clone, Debug, PartialEq)]
pub struct SpinUpSpec {
    /// The torque in time.
    pub profile: TorqueProfile,
    /// The driven bodies with their shares of the torque (positive, summing to 1). The first
    /// body's spin speed is the one the stop speed and the outputs refer to.
    pub bodies: Vec<(BodyId, f64)>,
    /// Spin speed of the first driven body, rad/s, at which the torque stops (a ramp stops at
    /// its `to_rad_s` and ignores this); `None`: the profile runs as scheduled.
    pub stop_at_rad_s: Option<f64>,
    /// Sample rate of the torque's zero-order hold, Hz.
    pub rate_hz: f64,
}

impl SpinUpSpec {
    /// The whole torque on `body`, sampled at 1 kHz, no stop speed besides a ramp's.
    pub fn new(body: BodyId, profile: TorqueProfile) -> Self {
        Self {
            profile,
            bodies: vec![(body, 1.0)],
            stop_at_rad_s: None,
            rate_hz: 1000.0,
        }
    }

    /// The body whose spin speed is measured (the first driven body).
    pub fn speed_body(&self) -> BodyId {
        self.bodies[0].0
    }

    /// The speed at which the torque stops: a ramp's `to_rad_s`, else
    /// [`SpinUpSpec::stop_at_rad_s`].
    pub fn stop_speed_rad_s(&self) -> Option<f64> {
        match self.profile {
            TorqueProfile::Ramp { to_rad_s, .. } => Some(to_rad_s),
            _ => self.stop_at_rad_s,
        }
    }

    /// A bound on the spin speed a run of `duration_s` from the speed `w0_rad_s` can reach,
    /// rad/s: the stop speed (or a ramp's), else `|w0| + ∫|τ| dt / ΣJ_z` over the run, plus one
    /// hold interval's gain. For what a run will cost before it starts.
    pub fn speed_bound_rad_s(&self, sys: &System, w0_rad_s: f64, duration_s: f64) -> f64 {
        let polar: f64 = sys.bodies.iter().map(|b| b.inertia_kg_m2[2]).sum();
        let dt = 1.0 / self.rate_hz;
        let (impulse, peak) = match &self.profile {
            TorqueProfile::Constant { torque_n_m } => {
                (torque_n_m.abs() * (duration_s + dt), torque_n_m.abs())
            }
            TorqueProfile::Ramp { to_rad_s, .. } => {
                return to_rad_s.abs().max(w0_rad_s.abs()) + (to_rad_s - w0_rad_s).abs() * dt
            }
            TorqueProfile::Table(p) => {
                let abs: Vec<(f64, f64)> = p.iter().map(|(t, v)| (*t, v.abs())).collect();
                let peak = abs.iter().map(|x| x.1).fold(0.0, f64::max);
                (table_impulse(&abs, 0.0, duration_s + dt), peak)
            }
        };
        let free = w0_rad_s.abs() + impulse / polar;
        match self.stop_at_rad_s {
            Some(s) => free.min(s.abs().max(w0_rad_s.abs()) + peak * dt / polar),
            None => free,
        }
    }

    /// Checks the specification against `sys`: bodies that exist, each once, shares positive
    /// and summing to 1, a positive rate, finite numbers, a table with increasing times.
    pub fn check(&self, sys: &System) -> Result<(), ControlError> {
        let bad = |m: String| Err(ControlError::BadSpinUp(m));
        if self.bodies.is_empty() {
            return bad("no driven body".into());
        }
        for (k, (b, s)) in self.bodies.iter().enumerate() {
            if b.index() >= sys.n_bodies() {
                return bad(format!(
                    "body index {} is not a body of the system",
                    b.index()
                ));
            }
            if self.bodies[..k].iter().any(|(c, _)| c == b) {
                return bad(format!(
                    "body `{}` is driven twice",
                    sys.bodies[b.index()].name
                ));
            }
            if !(s.is_finite() && *s > 0.0) {
                return bad(format!("share {s} is not a positive finite number"));
            }
        }
        let total: f64 = self.bodies.iter().map(|b| b.1).sum();
        if (total - 1.0).abs() > 1e-9 {
            return bad(format!("the shares sum to {total}, not 1"));
        }
        if !(self.rate_hz.is_finite() && self.rate_hz > 0.0) {
            return bad(format!(
                "rate {} Hz is not a positive finite number",
                self.rate_hz
            ));
        }
        if self.stop_at_rad_s.is_some_and(|w| !w.is_finite()) {
            return bad("the stop speed is not finite".into());
        }
        match &self.profile {
            TorqueProfile::Constant { torque_n_m } if !torque_n_m.is_finite() => {
                bad(format!("torque {torque_n_m} N m is not finite"))
            }
            TorqueProfile::Ramp {
                to_rad_s,
                duration_s,
            } if !(to_rad_s.is_finite() && duration_s.is_finite() && *duration_s > 0.0) => bad(
                format!("ramp to {to_rad_s} rad/s in {duration_s} s: need a finite speed and a positive duration"),
            ),
            TorqueProfile::Table(p) if p.len() < 2 => {
                bad("a torque table needs at least two points".into())
            }
            TorqueProfile::Table(p) => {
                if p.iter().any(|(t, v)| !(t.is_finite() && v.is_finite())) {
                    return bad("a torque table's entries must be finite".into());
                }
                if p.windows(2).any(|w| w[1].0 <= w[0].0) {
                    return bad("a torque table's times must increase strictly".into());
                }
                Ok(())
            }
            _ => Ok(()),
        }
    }
}

/// The spin torque as a sampled input of the loop (a [`Controller`] without feedback but for
/// its stop speed). Its carrier is the first driven body, whose rates its (exact) sensor reads.
#[derive(Clone, Debug)]
pub struct SpinTorque {
    spec: SpinUpSpec,
    /// `ΣJ_z` of the system, kg m².
    polar_kg_m2: f64,
    /// `+1` when the speed rises toward the stop speed, `−1` when it falls, decided at the first
    /// sample; `None` before it.
    sense: Option<f64>,
    /// The ramp's torque, fixed at the first sample.
    ramp_torque_n_m: f64,
    /// When the stop speed was reached, s.
    stopped_at_s: Option<f64>,
    command: [f64; 1],
}

impl SpinTorque {
    /// The input of `spec` on `sys` (checked with [`SpinUpSpec::check`]).
    pub fn new(spec: &SpinUpSpec, sys: &System) -> Result<Self, ControlError> {
        spec.check(sys)?;
        Ok(Self {
            spec: spec.clone(),
            polar_kg_m2: sys.bodies.iter().map(|b| b.inertia_kg_m2[2]).sum(),
            sense: None,
            ramp_torque_n_m: 0.0,
            stopped_at_s: None,
            command: [0.0],
        })
    }

    /// When the torque stopped at the stop speed, s (`None`: it has not).
    pub fn stopped_at_s(&self) -> Option<f64> {
        self.stopped_at_s
    }

    /// The mean torque of the profile over `[t, t + T]`, N m.
    fn scheduled(&self, t: f64) -> f64 {
        let dt = 1.0 / self.spec.rate_hz;
        match &self.spec.profile {
            TorqueProfile::Constant { torque_n_m } => *torque_n_m,
            TorqueProfile::Ramp { .. } => self.ramp_torque_n_m,
            TorqueProfile::Table(p) => table_impulse(p, t, t + dt) / dt,
        }
    }
}

impl Controller for SpinTorque {
    fn name(&self) -> &str {
        NAME
    }
    fn rate_hz(&self) -> f64 {
        self.spec.rate_hz
    }
    fn delay_samples(&self) -> usize {
        0
    }
    fn carrier(&self) -> BodyId {
        self.spec.speed_body()
    }
    fn sensor_points(&self) -> Vec<SensorPoint> {
        Vec::new()
    }
    fn step(&mut self, t_s: f64, m: &Measurement) -> StepInfo {
        let w = m.rate_body_rad_s.z;
        let stop = self.spec.stop_speed_rad_s();
        if self.sense.is_none() {
            self.sense = Some(stop.map_or(1.0, |s| if s >= w { 1.0 } else { -1.0 }));
            if let TorqueProfile::Ramp {
                to_rad_s,
                duration_s,
            } = self.spec.profile
            {
                self.ramp_torque_n_m = self.polar_kg_m2 * (to_rad_s - w) / duration_s;
            }
        }
        if self.stopped_at_s.is_none() {
            if let (Some(s), Some(sense)) = (stop, self.sense) {
                if (w - s) * sense >= 0.0 {
                    self.stopped_at_s = Some(t_s);
                }
            }
        }
        self.command[0] = if self.stopped_at_s.is_some() {
            0.0
        } else {
            self.scheduled(t_s)
        };
        StepInfo {
            qp: None,
            solve_time_s: 0.0,
        }
    }
    fn command(&self) -> &[f64] {
        &self.command
    }
    fn command_names(&self) -> Vec<String> {
        vec![format!("{NAME}.torque_n_m")]
    }
    fn apply(&self, kin: &[Kinematics<f64>], ext: &mut [ExternalWrench]) {
        let tau = self.command[0];
        if tau == 0.0 {
            return;
        }
        for &(b, share) in &self.spec.bodies {
            let k = &kin[b.index()];
            // the body's spin axis in inertial axes: the third row of R (inertial → body)
            let axis = Vector3::new(k.r[(2, 0)], k.r[(2, 1)], k.r[(2, 2)]);
            ext[b.index()].torque_n_m += axis * (share * tau);
        }
    }
}

/// The spin-up of `spec` as a channel of a loop (its sensor exact: the stop speed is read
/// without noise or delay), to append after the controllers' channels so that their noise
/// streams stay those of a run without it.
pub fn channel(spec: &SpinUpSpec, sys: &System) -> Result<Channel, ControlError> {
    let c = SpinTorque::new(spec, sys)?;
    let sensor = Sensor::new(c.carrier(), Vec::new(), NoiseSpec::default(), 0);
    Ok(Channel {
        controller: Box::new(c),
        sensor,
    })
}

/// A spin-up run: the closed loop's result, its history sample by sample and its summary.
#[derive(Clone, Debug)]
pub struct SpinUpRun {
    /// The loop's run (the spin torque's command column last).
    pub result: ClosedLoopResult,
    /// The run measured sample by sample.
    pub history: SpinUpHistory,
    /// Its peaks ([`SpinUpHistory::summary`]).
    pub summary: SpinUpSummary,
}

/// Runs the spin-up `spec` of `sys` from `y0` inside the loop of `control` (its enabled
/// controllers; `None`: the spin torque alone) with `opts`, and measures it: the one spin-up
/// runner that `freerotor simulate` and the studies both call. The controllers' channels come
/// first and the spin torque's after them ([`channel`]), watched as [`Watch::of`] says.
pub fn run(
    sys: &System,
    y0: &[f64],
    control: Option<&ControlSpec>,
    spec: &SpinUpSpec,
    opts: &LoopOptions,
) -> Result<SpinUpRun, ControlError> {
    let mut ch = match control {
        Some(c) => channels(c)?,
        None => Vec::new(),
    };
    ch.push(channel(spec, sys)?);
    let result = run_channels(sys, y0, &mut ch, opts)?;
    let history = SpinUpHistory::of(sys, &result, spec, &Watch::of(sys, control));
    let summary = history.summary(sys, spec);
    Ok(SpinUpRun {
        result,
        history,
        summary,
    })
}

/// What a spin-up's history measures besides the speed: the carrier, the pair of bodies whose
/// relative motion is the whirl, the commanded pointing direction, and the dampers' command
/// columns.
#[derive(Clone, Debug, PartialEq)]
pub struct Watch {
    /// The body whose tilt and pointing are measured.
    pub carrier: BodyId,
    /// The bodies whose relative lateral displacement and tilt are the whirl amplitude.
    pub pair: Option<(BodyId, BodyId)>,
    /// The commanded spin-axis direction, inertial, unit; `None`: the carrier's axis at the
    /// start of the run.
    pub target: Option<Vector3<f64>>,
    /// Per damper: its name and its actuators' command columns (`<damper>.<actuator>_n`).
    pub dampers: Vec<(String, Vec<String>)>,
}

impl Watch {
    /// What to watch in a loop of `control` on `sys`: its carrier (else the first body), the
    /// carrier and the first damper's other body (else the second body), the attitude
    /// controller's direction (else the start's axis), and every damper.
    pub fn of(sys: &System, control: Option<&ControlSpec>) -> Self {
        let first = BodyId::from_index(0);
        let carrier = control.map_or(first, |c| c.carrier);
        let other = control
            .and_then(|c| c.dampers.first().map(|d| d.other))
            .or_else(|| {
                (0..sys.n_bodies())
                    .map(BodyId::from_index)
                    .find(|b| *b != carrier)
            });
        Self {
            carrier,
            pair: other.map(|o| (carrier, o)),
            target: control.and_then(|c| c.attitude.as_ref().map(|a| a.direction.normalize())),
            dampers: control
                .map(|c| {
                    c.dampers
                        .iter()
                        .map(|d| {
                            let cols = d
                                .actuators
                                .iter()
                                .map(|a| format!("{}.{}_n", d.name, a.name))
                                .collect();
                            (d.name.clone(), cols)
                        })
                        .collect()
                })
                .unwrap_or_default(),
        }
    }
}

/// A spin-up run sample by sample (one entry per logged instant of the loop).
#[derive(Clone, Debug, Default)]
pub struct SpinUpHistory {
    /// Time, s.
    pub t_s: Vec<f64>,
    /// Spin speed of the first driven body about its own axis, `ω · b`, rad/s.
    pub speed_rad_s: Vec<f64>,
    /// Held spin torque from this instant to the next, N m.
    pub torque_n_m: Vec<f64>,
    /// Relative lateral displacement of the pair's centres of mass,
    /// `|(X_b − X_a, Y_b − Y_a)|`, m (empty without a pair).
    pub relative_lateral_m: Vec<f64>,
    /// Relative tilt of the pair, `|(φx_b − φx_a, φy_b − φy_a)|`, rad (empty without a pair).
    pub relative_tilt_rad: Vec<f64>,
    /// Angle between the carrier's spin axis and the inertial `Z` axis, rad.
    pub carrier_tilt_rad: Vec<f64>,
    /// Angle between the carrier's spin axis and the commanded direction, rad.
    pub pointing_error_rad: Vec<f64>,
    /// Per actuator: `<damper>.<actuator>_n` and its held command's magnitude, N.
    pub actuator_n: Vec<(String, Vec<f64>)>,
    /// Per damper: its name and the norm of its actuators' commands `‖u‖₂`, N.
    pub force_norm_n: Vec<(String, Vec<f64>)>,
}

/// The largest value of a quantity in a run, with when it happened.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Peak {
    /// The largest value (units of the quantity).
    pub value: f64,
    /// Time, s.
    pub t_s: f64,
    /// Spin speed then, rad/s.
    pub speed_rad_s: f64,
}

/// A named [`Peak`] (of one actuator or one damper).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct NamedPeak {
    /// The actuator's command column, or the damper's name.
    pub name: String,
    /// Its peak.
    pub peak: Peak,
}

/// When the spin speed first reached a critical speed.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CriticalCrossing {
    /// The undamped critical speed ([`crate::analysis::linear::critical_speeds`]), rad/s.
    pub critical_speed_rad_s: f64,
    /// The first instant at or past it, s (`None`: the run never reached it).
    pub t_s: Option<f64>,
}

/// What a spin-up went through: its speeds, its impulse, the critical speeds it crossed and the
/// largest whirl, tilt, pointing error and actuator forces on the way (`spin_up.json`).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SpinUpSummary {
    /// The body whose speed is measured.
    pub speed_body: String,
    /// Spin speed at the start, rad/s.
    pub initial_speed_rad_s: f64,
    /// Spin speed at the end, rad/s.
    pub final_speed_rad_s: f64,
    /// Largest spin speed, rad/s.
    pub max_speed_rad_s: f64,
    /// The speed at which the torque stops, rad/s.
    pub stop_at_rad_s: Option<f64>,
    /// The first instant at which the speed had reached the stop speed, s.
    pub reached_at_s: Option<f64>,
    /// `Σ τ_k Δt_k`: the angular impulse of the held torque about the driven axes, N m s.
    pub angular_impulse_n_m_s: f64,
    /// The system's undamped critical speeds within reach and when the run crossed them.
    pub critical_crossings: Vec<CriticalCrossing>,
    /// Why the critical speeds are not known, when the linear model of the system cannot be
    /// built (an unbalanced rotor: its reference state of steady spin is not a steady motion).
    pub critical_speeds_unavailable: Option<String>,
    /// Largest relative lateral displacement of the pair's centres of mass, m.
    pub relative_lateral_m: Option<Peak>,
    /// Largest relative tilt of the pair, rad.
    pub relative_tilt_rad: Option<Peak>,
    /// Largest tilt of the carrier's spin axis from inertial `Z`, rad.
    pub carrier_tilt_rad: Option<Peak>,
    /// Largest angle between the carrier's spin axis and the commanded direction, rad.
    pub pointing_error_rad: Option<Peak>,
    /// Largest magnitude of each actuator's command, N.
    pub actuator_n: Vec<NamedPeak>,
    /// Largest norm of each damper's commands, N.
    pub force_norm_n: Vec<NamedPeak>,
}

/// The angle between two vectors, rad (accurate for small angles).
fn angle(a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    a.cross(b).norm().atan2(a.dot(b))
}

/// The spin axis `b = Rᵀ e_z` of a body, inertial axes.
fn axis_of(k: &Kinematics<f64>) -> Vector3<f64> {
    Vector3::new(k.r[(2, 0)], k.r[(2, 1)], k.r[(2, 2)])
}

impl SpinUpHistory {
    /// Measures the run `r` of a loop on `sys` with the spin-up `spec`, watching `watch`.
    /// Command columns that the run does not have (no damper, no spin-up channel) are left
    /// out or read as zero torque.
    pub fn of(sys: &System, r: &ClosedLoopResult, spec: &SpinUpSpec, watch: &Watch) -> Self {
        let n = sys.n_bodies();
        let z = [0.0; 6];
        let mut kin = vec![Kinematics::new(&z, &z); n];
        let col = |name: &str| r.command_names.iter().position(|c| c == name);
        let tcol = col(&format!("{NAME}.torque_n_m"));
        let (sb, cb) = (spec.speed_body().index(), watch.carrier.index());
        let mut h = SpinUpHistory {
            t_s: r.traj.t.clone(),
            ..Self::default()
        };
        let mut target = watch.target;
        for (row, y) in r.traj.y.iter().enumerate() {
            fill_kinematics(sys, y, &mut kin);
            let ks = &kin[sb];
            h.speed_rad_s.push(ks.omega.dot(&axis_of(ks)));
            h.torque_n_m.push(
                tcol.and_then(|j| r.commands.get(row).map(|c| c[j]))
                    .unwrap_or(0.0),
            );
            let b = axis_of(&kin[cb]);
            h.carrier_tilt_rad.push(angle(&b, &Vector3::z()));
            let n = *target.get_or_insert(b);
            h.pointing_error_rad.push(angle(&b, &n));
            if let Some((a, o)) = watch.pair {
                let (a, o) = (a.index(), o.index());
                h.relative_lateral_m
                    .push((y[6 * o] - y[6 * a]).hypot(y[6 * o + 1] - y[6 * a + 1]));
                h.relative_tilt_rad
                    .push((y[6 * o + 3] - y[6 * a + 3]).hypot(y[6 * o + 4] - y[6 * a + 4]));
            }
        }
        for (d, cols) in &watch.dampers {
            let idx: Vec<usize> = cols.iter().filter_map(|c| col(c)).collect();
            if idx.is_empty() {
                continue;
            }
            for (&j, name) in idx.iter().zip(cols) {
                h.actuator_n.push((
                    name.clone(),
                    r.commands.iter().map(|c| c[j].abs()).collect(),
                ));
            }
            h.force_norm_n.push((
                d.clone(),
                r.commands
                    .iter()
                    .map(|c| idx.iter().map(|&j| c[j] * c[j]).sum::<f64>().sqrt())
                    .collect(),
            ));
        }
        h
    }

    /// The largest entry of `v` with its time and speed (`None` for an empty series; a NaN
    /// entry is the peak, so that it cannot pass unseen).
    pub fn peak(&self, v: &[f64]) -> Option<Peak> {
        let mut best: Option<usize> = None;
        for (i, x) in v.iter().enumerate() {
            if x.is_nan() {
                best = Some(i);
                break;
            }
            if best.is_none_or(|b| *x > v[b]) {
                best = Some(i);
            }
        }
        best.map(|i| Peak {
            value: v[i],
            t_s: self.t_s[i],
            speed_rad_s: self.speed_rad_s[i],
        })
    }

    /// The summary of the history: peaks, impulse, stop and critical-speed crossings (the
    /// critical speeds of `sys`, left out if its linear model cannot be built).
    pub fn summary(&self, sys: &System, spec: &SpinUpSpec) -> SpinUpSummary {
        let w = &self.speed_rad_s;
        let w0 = w.first().copied().unwrap_or(0.0);
        let stop = spec.stop_speed_rad_s();
        let sense = stop.map_or(1.0, |s| if s >= w0 { 1.0 } else { -1.0 });
        let first_at = |f: &dyn Fn(f64) -> bool| w.iter().position(|&x| f(x)).map(|i| self.t_s[i]);
        let reached_at_s = stop.and_then(|s| first_at(&|x| (x - s) * sense >= 0.0));
        let impulse = self
            .t_s
            .windows(2)
            .zip(&self.torque_n_m)
            .map(|(t, tau)| tau * (t[1] - t[0]))
            .sum();
        let (lo, hi) = w
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| {
                (a.min(x.abs()), b.max(x.abs()))
            });
        let (critical, unavailable) = match crate::analysis::linear::critical_speeds(sys) {
            Ok(c) => (c, None),
            Err(e) => (Vec::new(), Some(e.to_string())),
        };
        let critical_crossings = critical
            .into_iter()
            .map(|(_, c)| c)
            .filter(|&c| c > lo && c <= 2.0 * hi)
            .map(|c| CriticalCrossing {
                critical_speed_rad_s: c,
                t_s: if w0.abs() < c {
                    first_at(&|x| x.abs() >= c)
                } else {
                    first_at(&|x| x.abs() <= c)
                },
            })
            .collect();
        let named = |v: &[(String, Vec<f64>)]| -> Vec<NamedPeak> {
            v.iter()
                .filter_map(|(n, s)| {
                    self.peak(s).map(|peak| NamedPeak {
                        name: n.clone(),
                        peak,
                    })
                })
                .collect()
        };
        SpinUpSummary {
            speed_body: sys.bodies[spec.speed_body().index()].name.clone(),
            initial_speed_rad_s: w0,
            final_speed_rad_s: w.last().copied().unwrap_or(w0),
            max_speed_rad_s: self.peak(w).map_or(w0, |p| p.value),
            stop_at_rad_s: stop,
            reached_at_s,
            angular_impulse_n_m_s: impulse,
            critical_crossings,
            critical_speeds_unavailable: unavailable,
            relative_lateral_m: self.peak(&self.relative_lateral_m),
            relative_tilt_rad: self.peak(&self.relative_tilt_rad),
            carrier_tilt_rad: self.peak(&self.carrier_tilt_rad),
            pointing_error_rad: self.peak(&self.pointing_error_rad),
            actuator_n: named(&self.actuator_n),
            force_norm_n: named(&self.force_norm_n),
        }
    }
}

impl SpinUpSummary {
    /// Every number of the summary with its name, for a check that none is NaN or infinite.
    pub fn numbers(&self) -> Vec<(String, f64)> {
        let mut v = vec![
            ("initial_speed_rad_s".to_string(), self.initial_speed_rad_s),
            ("final_speed_rad_s".into(), self.final_speed_rad_s),
            ("max_speed_rad_s".into(), self.max_speed_rad_s),
            ("angular_impulse_n_m_s".into(), self.angular_impulse_n_m_s),
        ];
        let mut peak = |n: &str, p: &Option<Peak>| {
            if let Some(p) = p {
                v.push((n.to_string(), p.value));
            }
        };
        peak("relative_lateral_m", &self.relative_lateral_m);
        peak("relative_tilt_rad", &self.relative_tilt_rad);
        peak("carrier_tilt_rad", &self.carrier_tilt_rad);
        peak("pointing_error_rad", &self.pointing_error_rad);
        for p in self.actuator_n.iter().chain(&self.force_norm_n) {
            v.push((p.name.clone(), p.peak.value));
        }
        v
    }
}
