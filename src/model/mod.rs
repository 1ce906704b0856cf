//! The model layer: rigid bodies, connection elements and the systems they form, described once
//! and evaluated in the nonlinear and semi-linearized formulations.

pub mod body;
pub mod builder;
pub mod element;
pub mod joint;
pub mod scalar;
pub mod state;
pub mod system;
pub mod units;
