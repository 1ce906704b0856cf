//! The numerics layer: time integration (DOP853) and linear algebra (eigenvalues, band LU).

pub(crate) mod dop853;
pub mod integrate;
pub mod linalg;
pub mod stats;
