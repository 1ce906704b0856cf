//! The analysis layer: linearized models about steady spin, modes, Campbell diagrams.

pub mod campbell;
pub mod linear;
pub mod plant;
