//! The analysis layer: linearized models about steady spin, modes, Campbell diagrams.
//!
//! [`linear`] is the public face of the linear analysis; its parts live in the private modules
//! below it, each using only those before it in this list: `assembly` (the dense model and the
//! assembly behind every form of it), `sparse` (the model by entries), `modes` (the mode
//! types), `selection` (which modes), `shift_invert` (the operators of the iterative solves),
//! `corotating` (the lateral motion's co-rotating complex coordinates), `solver` (the mode solver), `continuation` (its blocks' eigenpairs continued along a sweep
//! and refined one at a time), `critical` (natural frequencies, critical speeds) and `sim` (the
//! model as a time-domain system). [`plant`] is what a Campbell diagram asks of a linear plant,
//! open or closed loop; [`campbell`] is the one Campbell engine over it.

mod assembly;
pub mod campbell;
mod continuation;
mod corotating;
mod critical;
pub mod linear;
mod modes;
pub mod plant;
mod selection;
mod shift_invert;
mod sim;
mod solver;
mod sparse;
