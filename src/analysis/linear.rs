//! Linearized models about steady spin: matrices, state matrix, whirl speeds.
//!
//! About the reference state in which every body spins at the same speed `Ω` about the inertial
//! `Z` axis, with `X = Y = Z = φx = φy = 0`, the small motion `q = [X, Y, Z, φx, φy, ψ]` per body
//! (`ψ = θ − Ωt`) obeys
//!
//! ```text
//! M q̈ + (C + G) q̇ + (K + K_c) q = 0
//! ```
//!
//! with the mass matrix `M = diag(m, m, m, J_t, J_t, J_p)` per body, the gyroscopic matrix `G`
//! (`J_p Ω` between `φx` and `φy`, skew), the stiffness `K` of the springs, the damping `C` of the
//! dampers, and the circulatory matrix `K_c` that rotating damping produces (`c Ω` times the
//! skew coupling of the relative displacements: it grows with speed and destabilizes supercritical
//! whirl). The matrices are built analytically, element by element, from the linearized point
//! kinematics `δr = δX − [ρ]× δφ`, `δv = δẊ − [ρ]× δφ̇ + Ω (e_z ρᵀ − ρ e_zᵀ) δφ`
//! (`ρ = R3ᵀ(θ₀) p` the lever arm at the reference, `δφ = (δφx, δφy, δψ)`): a spring adds
//! `k Dᵀ D` to `K` with `D = J_b − J_a`; a damper adds `c Dᵀ D` to `C` and
//! `c Dᵀ (V_b − V_a − s Ω [e_z]× D)` to `K_c` (`s = 1` for a damper rotating with a body).
//!
//! [`numerical_state_matrix`] instead differentiates the nonlinear right-hand side with the
//! complex step (exact to rounding); tests require the two routes to agree.
//!
//! For axisymmetric systems the lateral motion is also written in complex coordinates,
//! `z = X + iY`, `φ = φy − iφx` per body, which halves the problem and gives the whirl direction
//! directly: with `z ∝ e^{iλt}`, `λ = frequency + i·decay rate`, and `Re λ > 0` is forward whirl.
//! [`ModeSolver`] solves that complex problem where the lateral matrices are isotropic (checked)
//! and the real lateral problem otherwise, continues the modes along a sweep of speeds
//! ([`ModeSolver::sweep_at`]) and refines single eigenpairs ([`ModeSolver::refine`]).

pub use super::assembly::{
    eigenvalues, numerical_state_matrix, reference_state, LinearError, LinearModel,
};
pub(crate) use super::critical::critical_speeds_order;
pub use super::critical::{critical_speeds, natural_frequencies};
pub(crate) use super::modes::whirl_speed;
pub use super::modes::{mac, Direction, Family, Mode, ModeKind, ModeSet, RigidCounts};
pub use super::selection::ModeSelection;
pub use super::sim::LinearSim;
pub use super::solver::{
    modes, modes_general, modes_of, modes_real_lateral, LateralPath, ModeSolver, Sweep,
};
pub use super::sparse::SparseModel;
