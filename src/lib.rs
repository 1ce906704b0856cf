//! # freerotor
//!
//! Attitude–vibration coupling of spinning spacecraft and rotors, after G. Genta, C. Delprete and
//! E. Busa, *Some considerations on the basic assumptions in rotordynamics* (J. Sound Vib.).
//!
//! The physics is described once ([`system::System`]: bodies from [`body`], connection elements
//! from [`element`]) and evaluated in several formulations: nonlinear (Appendix A in full),
//! semi-linearized (elements linear in relative coordinates) and linearized (constant spin, in
//! [`fixed_rotor`]). Integration is in [`integrate`]; configuration files in
//! [`config`]; reports and plots in [`report`] and [`plot`].

#![warn(missing_docs)]

pub mod body;
pub mod campbell;
pub mod config;
pub mod control;
pub mod element;
pub mod figures;
pub mod fixed_rotor;
pub mod html;
pub mod integrate;
pub mod linalg;
pub mod linear;
pub mod paper;
pub mod plot;
pub mod reference;
pub mod report;
pub mod reproduce;
pub mod ros;
pub mod scalar;
pub mod study;
pub mod system;
pub mod twin;
