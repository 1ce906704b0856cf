//! [`Scenario`]: a system, its initial state, its controllers and the simulation settings, run
//! to a trajectory in Rust (open loop without controllers, closed loop with them), without a
//! configuration file.
//!
//! ```
//! use freerotor::control::attitude::AttitudeSpec;
//! use freerotor::control::scenario::Scenario;
//! use freerotor::model::state::Coord;
//! use freerotor::reference::twin::TABLE2;
//!
//! let sys = TABLE2[0].system();
//! let rotor = sys.body_id("body1").unwrap();
//! let mut s = Scenario::new(sys);
//! s.initial_mut()
//!     .set(rotor, Coord::PhiY, 0.01)
//!     .set(rotor, Coord::ThetaDot, 1000.0);
//! s.options.duration_s = 0.01;
//! s.attitude(AttitudeSpec::new(rotor, 5.0, 0.5, 1000.0));
//! let run = s.run()?;
//! assert!(run.traj.t.len() > 5);
//! # Ok::<(), freerotor::control::ControlError>(())
//! ```

use super::attitude::{AttitudeController, AttitudeSpec};
use super::closed_loop::{channels, run_channels, Channel, ClosedLoopResult, LoopOptions};
use super::damper::{ActiveDamper, DamperSpec};
use super::sensor::{NoiseSpec, Sensor};
use super::spin_up::SpinUpSpec;
use super::{ClosedLoop, ControlError, ControlSpec, Controller};
use crate::model::state::State;
use crate::model::system::System;

/// A simulation set up in code: system, initial state, controllers and settings.
pub struct Scenario {
    system: System,
    initial: State,
    channels: Vec<Channel>,
    /// The controllers added from specifications (attitude, dampers), which the linear
    /// analysis knows; `None` once a controller of another kind is added.
    spec: Option<ControlSpec>,
    /// How many of the channels are inputs without a place in the linear analysis (spin-ups).
    n_inputs: usize,
    /// Sensor noise of the controllers added after it is set (each gets its own stream).
    pub noise: NoiseSpec,
    /// Duration, tolerances, formulation and singularity guard.
    pub options: LoopOptions,
}

impl std::fmt::Debug for Scenario {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Scenario")
            .field("bodies", &self.system.n_bodies())
            .field("channels", &self.channels)
            .field("options", &self.options)
            .finish()
    }
}

impl Scenario {
    /// The system at rest ([`System::initial_state`]), no controllers, default settings
    /// ([`LoopOptions::default`]).
    pub fn new(system: System) -> Self {
        let initial = system.initial_state();
        Self {
            system,
            initial,
            channels: Vec::new(),
            spec: None,
            n_inputs: 0,
            noise: NoiseSpec::default(),
            options: LoopOptions::default(),
        }
    }

    /// The system.
    pub fn system(&self) -> &System {
        &self.system
    }

    /// The initial state, to set by name ([`State::set`]).
    pub fn initial_mut(&mut self) -> &mut State {
        &mut self.initial
    }

    /// The initial state.
    pub fn initial(&self) -> &State {
        &self.initial
    }

    /// Replaces the initial state; `None` (and nothing changes) unless `y` has the length of
    /// this system's state.
    pub fn set_initial(&mut self, y: Vec<f64>) -> Option<&mut Self> {
        self.initial = State::from_vec(&self.system, y)?;
        Some(self)
    }

    /// Adds a controller (any implementation of [`Controller`]) with its own sensor channel.
    /// A controller of a kind the linear analysis does not know makes the scenario one that
    /// [`Scenario::closed_loop`] refuses.
    pub fn controller(&mut self, c: impl Controller + 'static) -> &mut Self {
        self.boxed_controller(Box::new(c))
    }

    /// [`Scenario::controller`] for a boxed controller.
    pub(crate) fn boxed_controller(&mut self, c: Box<dyn Controller>) -> &mut Self {
        self.spec = None;
        self.push(c)
    }

    /// Adds `c` with its own sensor channel.
    fn push(&mut self, c: Box<dyn Controller>) -> &mut Self {
        let mut noise = self.noise;
        let k = self.channels.len() as u64;
        noise.seed = noise.seed.wrapping_add(k.wrapping_mul(0x9E37_79B9));
        let sensor = Sensor::new(c.carrier(), c.sensor_points(), noise, c.delay_samples());
        self.channels.push(Channel {
            controller: c,
            sensor,
        });
        self
    }

    /// The specification of the controllers added so far, started on `carrier` with the first
    /// (`None` once a controller of another kind was added).
    fn spec_mut(&mut self, carrier: crate::model::body::BodyId) -> Option<&mut ControlSpec> {
        if self.channels.len() == self.n_inputs {
            self.spec = Some(ControlSpec::new(carrier));
        }
        let spec = self.spec.as_mut()?;
        spec.noise = self.noise;
        Some(spec)
    }

    /// Adds the attitude controller of `spec`.
    pub fn attitude(&mut self, spec: AttitudeSpec) -> &mut Self {
        if let Some(s) = self.spec_mut(spec.carrier) {
            s.attitude = Some(spec.clone());
        }
        self.push(Box::new(AttitudeController::new(spec)))
    }

    /// Adds the active damper of `spec`; fails when its QP cannot be set up.
    pub fn damper(&mut self, spec: DamperSpec) -> Result<&mut Self, ControlError> {
        let d = ActiveDamper::new(spec.clone())?;
        if let Some(s) = self.spec_mut(spec.carrier) {
            s.dampers.push(spec);
        }
        Ok(self.push(Box::new(d)))
    }

    /// Adds the controllers of a control specification (a `[control]` section), with its noise,
    /// as a configuration file's `simulate` does; nothing when it is disabled.
    pub fn control_spec(&mut self, spec: &ControlSpec) -> Result<&mut Self, ControlError> {
        if spec.enabled {
            if let Some(s) = self.spec_mut(spec.carrier) {
                s.noise = spec.noise;
                s.attitude = spec.attitude.clone().or(s.attitude.take());
                s.dampers.extend(spec.dampers.iter().cloned());
            }
            self.channels.extend(channels(spec)?);
        }
        Ok(self)
    }

    /// Adds the spin torque of `spec` ([`super::spin_up`]) as an input of the loop, after the
    /// controllers' channels; fails when `spec` does not fit the system. The linear analysis
    /// ([`Scenario::closed_loop`]) is about steady spin and leaves the spin-up out.
    pub fn spin_up(&mut self, spec: &SpinUpSpec) -> Result<&mut Self, ControlError> {
        let ch = super::spin_up::channel(spec, &self.system)?;
        self.channels.push(ch);
        self.n_inputs += 1;
        Ok(self)
    }

    /// The scenario's closed loop linearized about steady spin, for its analysis (modes of
    /// both loops, Campbell diagrams, margins: [`ClosedLoop`]); refused when a controller of a
    /// kind the analysis does not know was added ([`Scenario::controller`]). Without
    /// controllers: the open loop.
    pub fn closed_loop(&self) -> Result<ClosedLoop, ControlError> {
        let carrier = crate::model::body::BodyId::from_index(0);
        let none = ControlSpec::new(carrier);
        let spec =
            match (&self.spec, self.channels.len() == self.n_inputs) {
                (_, true) => &none,
                (Some(s), false) => s,
                (None, false) => return Err(ControlError::NotLinearizable(
                    "the scenario has a controller of a kind the linear analysis does not know \
                     (added with Scenario::controller)"
                        .into(),
                )),
            };
        ClosedLoop::new(&self.system, spec)
    }

    /// Number of controllers.
    pub fn n_controllers(&self) -> usize {
        self.channels.len()
    }

    /// Runs for `options.duration_s` from the initial state, then continues: closed loop with
    /// the controllers (each at its own rate, zero-order hold), open loop sampled every
    /// `options.open_loop_dt_s` without. Plant and controllers both keep their state, so a
    /// second call continues the first (its trajectory's times start again at 0): the state
    /// at the end of a run becomes the initial state of the next ([`Scenario::initial`]).
    pub fn run(&mut self) -> Result<ClosedLoopResult, ControlError> {
        let r = run_channels(
            &self.system,
            self.initial.as_slice(),
            &mut self.channels,
            &self.options,
        )?;
        if let Some(last) = r.traj.y.last() {
            self.set_initial(last.clone());
        }
        Ok(r)
    }
}
