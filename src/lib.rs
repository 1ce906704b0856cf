//! # freerotor
//!
//! Attitude–vibration coupling of spinning spacecraft and rotors, after G. Genta, C. Delprete and
//! E. Busa, *Some considerations on the basic assumptions in rotordynamics* (J. Sound Vib.).
//!
//! The crate is built in layers; a module imports only from the layers below it (a test checks
//! this on every build of CI, see `ARCHITECTURE.md`):
//!
//! | layer | folder | owns |
//! |---|---|---|
//! | model | [`model`] | bodies, elements, systems and their formulations |
//! | numerics | [`numerics`] | the DOP853 integrator, dense and band linear algebra |
//! | analysis | [`analysis`] | linear models, modes, Campbell diagrams |
//! | reference systems | [`reference`](mod@reference) | the paper's fixed rotor, Table 2 twins, chains, equations as printed |
//! | control | [`control`] | controllers, the QP damper, the sampled closed loop |
//! | studies | [`study`] | sweeps, per-point analysis, margins |
//! | config | [`config`] | TOML files → validated systems, controllers and studies |
//! | output | [`output`] | CSV, JSON, SVG and HTML, atomic files |
//! | reproduction | [`reproduce`] | the paper's tables and figures beside the printed numbers |
//! | ROS 2 | [`ros`] | the plant as a ROS 2 node |
//! | library use | [`prelude`], [`error`] | the items a program uses, one `use`; the crate's [`Error`] |
//!
//! ## As a library
//!
//! [`prelude`] brings in, in one `use`, what a program needs to build a system, analyse it
//! (modes, [`ModeSolver`](prelude::ModeSolver) and its [`ModeSelection`](prelude::ModeSelection),
//! Campbell diagrams), set up controllers ([`ControlSpec`](prelude::ControlSpec),
//! [`DamperSpec`](prelude::DamperSpec), [`AttitudeSpec`](prelude::AttitudeSpec),
//! [`Scenario`](prelude::Scenario)) and run studies ([`Study`](prelude::Study)). Every fallible
//! function returns its layer's error, and each converts with `?` into the crate's one
//! [`Error`] ([`Result`] is `Result<T, Error>`), so a program's `main` can return
//! [`freerotor::Result<()>`](Result).
//!
//! A system is built in code with [`SystemBuilder`](prelude::SystemBuilder): bodies return
//! [`BodyId`](prelude::BodyId)s, elements join points of bodies or of the ground, and the paper's
//! Figure-3 joint ([`Figure3Joint`](prelude::Figure3Joint)) is one call. Initial states are set by
//! name ([`Coord`](prelude::Coord)) rather than by index. The twin rotor of Table 2, case 1, and
//! its whirl speeds at 1000 rad/s:
//!
//! ```
//! use freerotor::prelude::*;
//!
//! fn main() -> freerotor::Result<()> {
//!     let mut b = SystemBuilder::new();
//!     let rotor = b.axisymmetric_body("body1", 20.0, 0.010, 0.015);
//!     let stator = b.axisymmetric_body("body2", 20.0, 0.010, 0.014);
//!     b.joint(rotor, stator, &Figure3Joint::isotropic(4e6, 0.25, 45.1, 68.0));
//!     let sys = b.build()?;
//!
//!     let set = modes(&sys, 1000.0)?;
//!     for m in &set.modes {
//!         println!(
//!             "{:?} {:?}: {:9.3} rad/s, decay {:8.3} 1/s",
//!             m.kind, m.direction, m.frequency_rad_s, m.decay_rate_1_s
//!         );
//!     }
//!     assert!(set.modes.iter().all(|m| m.decay_rate_1_s > 0.0), "case 1 is stable at 1000 rad/s");
//!     Ok(())
//! }
//! ```
//!
//! `examples/chain_in_code.rs` builds a chain of bodies the same way.

#![warn(missing_docs)]

pub mod analysis;
pub mod config;
pub mod control;
pub mod error;
pub mod model;
pub mod numerics;
pub mod output;
pub mod prelude;
pub mod reference;
pub mod reproduce;
pub mod ros;
pub mod study;

pub use error::{Error, Result};
