//! What a program using freerotor as a library needs, in one `use`:
//!
//! ```
//! use freerotor::prelude::*;
//! ```
//!
//! * building a system: [`SystemBuilder`], [`RigidBody`], [`Point`], [`Figure3Joint`],
//!   [`BodyId`], [`System`], initial states by name ([`State`], [`Coord`]), the models of a
//!   system ([`Formulation`], [`Equations`], [`Model`]) and unit conversions
//!   ([`rpm_to_rad_s`], [`rad_s_to_rpm`]);
//! * time runs: [`SimOptions`], [`integrate`], [`Trajectory`];
//! * analysing it: [`modes`], [`ModeSet`], [`Mode`], [`ModeKind`], [`Direction`],
//!   [`LinearModel`], [`ModeSolver`] with its [`ModeSelection`] and [`LateralPath`], Campbell
//!   diagrams ([`campbell`], [`campbell_with`], [`Campbell`], [`CampbellOptions`]), critical
//!   speeds ([`critical_speeds`], [`natural_frequencies`]);
//! * controllers: [`ControlSpec`], [`DamperSpec`] with its [`ActuatorSpec`]s, [`AttitudeSpec`],
//!   [`NoiseSpec`], the [`Controller`] trait, and [`Scenario`] to run them in closed loop;
//! * studies: [`Study`], [`StudyPoint`], [`Requirements`], [`Report`];
//! * the crate's [`Error`] and [`Result`].
//!
//! Modules with more (the configuration files, the outputs, the paper's reference systems) are
//! used by their paths: `freerotor::config::load`, `freerotor::reference::twin::TABLE2`, ….

pub use crate::analysis::campbell::{
    campbell, campbell_of, campbell_with, Campbell, CampbellOptions,
};
pub use crate::analysis::linear::{
    critical_speeds, modes, natural_frequencies, Direction, LateralPath, LinearModel, Mode,
    ModeKind, ModeSelection, ModeSet, ModeSolver,
};
pub use crate::analysis::plant::{LinearPlant, PlantModes};
pub use crate::control::attitude::AttitudeSpec;
pub use crate::control::damper::{ActuatorSpec, DamperSpec};
pub use crate::control::sensor::NoiseSpec;
pub use crate::control::{
    ClosedLoop, ClosedLoopCampbell, ControlSpec, Controller, ControllerId, Loop, Scenario,
};
pub use crate::error::{Error, Result};
pub use crate::model::body::{BodyId, RigidBody};
pub use crate::model::builder::{Point, SystemBuilder};
pub use crate::model::joint::Figure3Joint;
pub use crate::model::state::{Coord, State};
pub use crate::model::system::{Equations, Formulation, Model, System};
pub use crate::model::units::{rad_s_to_rpm, rpm_to_rad_s};
pub use crate::numerics::integrate::{integrate, SimOptions, Trajectory};
pub use crate::study::{Report, Requirements, Study, StudyPoint};
