//! Closed loop: sensors, controllers, actuators and the active non-rotating damper.
//!
//! The paper's point for free rotors (section 3, Table 3 case 2: `λ_F = 36.38 − 10.7i` at
//! 1000 rad/s) is that damping which rotates with the bodies destabilizes supercritical whirl,
//! while non-rotating damping stabilizes it. On a spacecraft every part spins, so this module
//! builds an *active* damper that synthesizes non-rotating damping while it physically rotates,
//! an attitude controller beside it, and the sampled closed loop around the nonlinear plant.
//!
//! * [`sensor`]: what a real sensor gives (carrier attitude and body rates, relative displacement
//!   and velocity of the damper points in carrier axes, the spin angle), with seeded noise and a
//!   delay of whole samples.
//! * [`attitude`]: spin-axis pointing and nutation damping on the carrier, torque-limited.
//! * [`damper`]: the active damper; each step solves a QP with Clarabel (set up once, data
//!   updated in place).
//! * [`closed_loop`]: the sampled loop (each controller at its own rate, zero-order hold) around
//!   [`crate::model::system::System`], and its outputs; its hold segments are integrated by the
//!   allocation-free DOP853 of `dop853.rs`.
//! * [`analysis`]: the closed loop linearized about steady spin, continuous and discrete time
//!   (zero-order hold), with whirl speeds and margins.
//! * [`plant`]: the closed loop as a linear plant ([`ClosedLoop`]): continuous and sampled,
//!   analysed by the one Campbell engine of the open loop, controllers named by
//!   [`ControllerId`].
//! * [`sensitivity`]: the sensitivity functions of the continuous and the sampled loop, broken
//!   at the plant input, with their peaks and ISO 14839-3 zones
//!   ([`ClosedLoop::sensitivity`]).
//! * [`ControlSpec`]: the controllers of a loop (read from the `[control]` section of a
//!   configuration file by `crate::config::control`).
//! * [`scenario`]: a system, its initial state, controllers and settings set up in Rust and run
//!   to a trajectory ([`Scenario`]).
//! * [`spin_up`]: a spin torque about the spin axis (a sampled input of the loop beside the
//!   controllers) that spins the rotor up from rest through its critical speeds, and the largest
//!   whirl, tilt, pointing error and actuator forces on the way.
//!
//! Every controller implements [`Controller`]. The equations are in `docs/control.md`.

pub mod analysis;
pub mod attitude;
pub mod closed_loop;
pub mod damper;
pub(crate) mod external;
pub mod plant;
pub mod report;
pub(crate) mod rng;
pub mod scenario;
pub mod sensitivity;
pub mod sensor;
pub mod spin_up;

use crate::model::body::BodyId;
use crate::model::body::Kinematics;
use crate::model::system::ExternalWrench;
pub use closed_loop::{run_closed_loop, ClosedLoopResult};
pub use plant::{ClosedLoop, ClosedLoopCampbell, Loop};
pub use scenario::Scenario;
use sensor::{Measurement, SensorPoint};
use thiserror::Error;

/// Errors of the control layer.
#[derive(Debug, Error)]
pub enum ControlError {
    /// The QP could not be set up (the data are inconsistent).
    #[error("damper `{damper}`: the QP could not be set up: {message}")]
    QpSetup {
        /// Damper name.
        damper: String,
        /// Solver message.
        message: String,
    },
    /// The controllers cannot be linearized about steady spin.
    #[error("closed-loop linearization: {0}")]
    NotLinearizable(String),
    /// The linear model of the plant failed.
    #[error(transparent)]
    Linear(#[from] crate::analysis::linear::LinearError),
    /// A sampled loop was asked for without any controller (run the open loop instead).
    #[error("a sampled loop needs at least one controller channel (an open loop has no sample instants)")]
    NoChannels,
    /// A controller rate is not a positive finite number.
    #[error("controller `{name}`: rate {rate_hz} Hz is not a positive finite number")]
    BadRate {
        /// Controller name.
        name: String,
        /// Its rate, Hz.
        rate_hz: f64,
    },
    /// A spin-up specification is inconsistent with the system or with itself.
    #[error("spin-up: {0}")]
    BadSpinUp(String),
    /// A sensitivity function was asked for badly, or is unbounded.
    #[error(transparent)]
    Sensitivity(#[from] sensitivity::SensitivityError),
    /// The integrator failed.
    #[error(transparent)]
    Integrate(#[from] crate::numerics::integrate::IntegrateError),
}

/// What one controller step did, for the logs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepInfo {
    /// Outcome of the QP, for controllers that solve one.
    pub qp: Option<damper::QpOutcome>,
    /// Wall-clock time of the step's solve, s (0 when nothing was solved).
    pub solve_time_s: f64,
}

/// A sampled controller: reads a [`Measurement`] at its own rate, holds its command (zero-order
/// hold in its actuators' frame) and applies it to the plant between samples.
pub trait Controller {
    /// Name used in outputs.
    fn name(&self) -> &str;
    /// Sample rate, Hz.
    fn rate_hz(&self) -> f64;
    /// Delay of the measurement used at each step, in whole samples of this controller.
    fn delay_samples(&self) -> usize;
    /// The body whose attitude and rates the sensor reports (the carrier).
    fn carrier(&self) -> BodyId;
    /// Relative-motion points the sensor must measure.
    fn sensor_points(&self) -> Vec<SensorPoint>;
    /// Computes and holds a new command from a (delayed, noisy) measurement.
    fn step(&mut self, t_s: f64, m: &Measurement) -> StepInfo;
    /// The held command (units in [`Controller::command_names`]).
    fn command(&self) -> &[f64];
    /// Names of the command components, with units (CSV columns).
    fn command_names(&self) -> Vec<String>;
    /// Adds the wrenches of the held command at the current kinematics to `ext`.
    fn apply(&self, kin: &[Kinematics<f64>], ext: &mut [ExternalWrench]);
    /// Holds a command computed elsewhere (an external controller over ROS 2) in place of
    /// the next [`Controller::step`]; same layout as [`Controller::command`]. The default
    /// refuses: a controller that cannot be driven from outside says so.
    fn hold(&mut self, command: &[f64]) -> Result<(), String> {
        let _ = command;
        Err(format!(
            "controller `{}` cannot be driven from outside",
            self.name()
        ))
    }
    /// Turns a QP controller's exact unconstrained shortcut on or off
    /// ([`damper::ActiveDamper::set_unconstrained_shortcut`]); returns whether this controller
    /// has one (the default: no QP, nothing to do).
    fn set_unconstrained_shortcut(&mut self, _on: bool) -> bool {
        false
    }
}

/// A controller of a closed loop: the attitude controller, or a damper by its index in
/// [`ControlSpec::dampers`] (never by a name, which a user chooses freely).
#[derive(
    Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "snake_case")]
pub enum ControllerId {
    /// The attitude controller on the carrier.
    Attitude,
    /// Damper `i` of the loop.
    Damper(usize),
}

/// The controllers of a closed loop (a validated `[control]` section of a configuration).
#[derive(Clone, Debug, PartialEq)]
pub struct ControlSpec {
    /// Carrier body.
    pub carrier: BodyId,
    /// Whether the loop is closed (`enabled`).
    pub enabled: bool,
    /// Sensor noise (each controller's channel gets its own stream from this seed).
    pub noise: sensor::NoiseSpec,
    /// Attitude controller.
    pub attitude: Option<attitude::AttitudeSpec>,
    /// Active dampers.
    pub dampers: Vec<damper::DamperSpec>,
}

impl ControlSpec {
    /// A closed loop on `carrier` without controllers yet (add them with
    /// [`ControlSpec::with_attitude`] and [`ControlSpec::with_damper`]), noiseless.
    pub fn new(carrier: BodyId) -> Self {
        Self {
            carrier,
            enabled: true,
            noise: sensor::NoiseSpec::default(),
            attitude: None,
            dampers: Vec::new(),
        }
    }

    /// The same loop with the attitude controller `a` (on its own carrier).
    pub fn with_attitude(mut self, a: attitude::AttitudeSpec) -> Self {
        self.attitude = Some(a);
        self
    }

    /// The same loop with the damper `d` added.
    pub fn with_damper(mut self, d: damper::DamperSpec) -> Self {
        self.dampers.push(d);
        self
    }

    /// The controllers of the loop, attitude first, then the dampers in order: the order of
    /// the linearized controllers and of per-controller settings (extra delays).
    pub fn controller_ids(&self) -> Vec<ControllerId> {
        self.attitude
            .iter()
            .map(|_| ControllerId::Attitude)
            .chain((0..self.dampers.len()).map(ControllerId::Damper))
            .collect()
    }

    /// The name of controller `id` in outputs (`attitude`, or the damper's name).
    pub fn controller_name(&self, id: ControllerId) -> &str {
        match id {
            ControllerId::Attitude => "attitude",
            ControllerId::Damper(i) => self.dampers.get(i).map_or("", |d| d.name.as_str()),
        }
    }
}
