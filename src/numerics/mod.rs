//! The numerics layer: time integration (one allocation-free DOP853 with dense output, used by
//! the open-loop runs through [`integrate`] and by the closed loop's hold segments) and linear
//! algebra (eigenvalues, band LU, the Krylov–Schur eigensolver for a few eigenvalues of a large
//! operator), and the budgets that refuse runaway work before it starts.

pub mod arnoldi;
pub mod budget;
pub mod chain;
pub(crate) mod dop853;
pub mod integrate;
pub mod linalg;
pub mod stats;
