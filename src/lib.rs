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

#![warn(missing_docs)]

pub mod analysis;
pub mod config;
pub mod control;
pub mod model;
pub mod numerics;
pub mod output;
pub mod reference;
pub mod reproduce;
pub mod ros;
pub mod study;
