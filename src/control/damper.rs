//! The active non-rotating damper: actuators between the carrier and another body, commanded by
//! a QP solved with Clarabel at every control step.
//!
//! Actuator `j` pushes with force `u_j` (N) along the unit direction `d_j`, fixed in the carrier
//! frame, at body point `p_j` (the same coordinates on both bodies): `+u_j Rᵀd_j` on the other
//! body at `P_b`, `−u_j Rᵀd_j` on the carrier at `P_a`. Stacking the distinct points, the forces
//! on the other body in carrier axes are `F = B u` (`B` is `3P × m`, constant).
//!
//! The target is the force of a passive *non-rotating* damper of coefficient `c_nr` at each
//! point (eq. A34: dissipation of the relative velocity seen in the inertial frame), optionally
//! cancelling the passive rotating damping of coefficient `c_x`:
//!
//! ```text
//! f_nr,p = −c_nr (ṙ_p + Ω × r_p) + c_x ṙ_p          (carrier axes, force on the other body)
//! ```
//!
//! and each step solves
//!
//! ```text
//! minimize   ‖B u − f_nr‖²_W + ρ ‖u‖² + σ ‖u − u_prev‖²
//! subject to max(u_min, u_prev − ṡ T) ≤ u ≤ min(u_max, u_prev + ṡ T),   ‖u‖₂ ≤ F_total
//! ```
//!
//! With `compensate_hold`, `f_nr` is turned about the carrier's `z` axis by `R3(Ω_z T (d + ½))`
//! before the solve, to cancel the mean turn of the carrier during the delay and the hold.
//!
//! (`W = diag(w_x, w_y, w_z)` at every point, `ṡ` the slew-rate limits, `T` the control period),
//! in Clarabel's form `½ uᵀ P u + qᵀ u` with `P = 2 (BᵀWB + (ρ + σ) I)` (constant, never
//! updated, stored with its structural non-zeros only: actuators at different points or along
//! orthogonal directions do not couple) and `q = −2 (BᵀW f_nr + σ u_prev)`; box rows `A = [I; −I]` only for the finite bounds,
//! and the second-order cone `(F_total, u)` when the budget is finite. The solver is built once
//! with presolve off; each step updates `q` and `b` in place (`update_q`, `update_b`) and solves.
//!
//! Every [`SolverStatus`] is handled: `Solved` is used as is; `AlmostSolved` is used after
//! projection onto the bounds and the budget; every other status (and a non-finite target)
//! holds the previous command, which satisfies every constraint of the step, and counts.

use super::sensor::{Measurement, SensorPoint};
use super::{ControlError, Controller, StepInfo};
use crate::model::body::{BodyId, Kinematics};
use crate::model::element::{anchor_state, Anchor};
use crate::model::system::ExternalWrench;
use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};
use nalgebra::{DMatrix, DVector, Vector3};

/// One actuator.
#[derive(Clone, Debug, PartialEq)]
pub struct ActuatorSpec {
    /// Name used in outputs.
    pub name: String,
    /// Point of action on the carrier, its body coordinates, m.
    pub point_m: Vector3<f64>,
    /// The same point of action on the other body, its body coordinates, m (the point the
    /// actuator pushes against: at a chain joint, the other segment's end of the joint; equal
    /// to [`ActuatorSpec::point_m`] where both bodies share the point's coordinates).
    pub other_point_m: Vector3<f64>,
    /// Unit direction, carrier axes.
    pub direction: Vector3<f64>,
    /// Lower force limit, N (may be `−∞`).
    pub min_n: f64,
    /// Upper force limit, N (may be `+∞`).
    pub max_n: f64,
    /// Slew-rate limit `|u_k − u_{k−1}| ≤ ṡ T`, N/s (may be `+∞`).
    pub slew_n_s: f64,
}

/// A point of action on both bodies of a damper: its carrier's body coordinates and the other
/// body's, m.
pub type PointPair = (Vector3<f64>, Vector3<f64>);

/// Settings of an active damper.
#[derive(Clone, Debug, PartialEq)]
pub struct DamperSpec {
    /// Name used in outputs.
    pub name: String,
    /// The body carrying the actuators (their directions are fixed in its frame).
    pub carrier: BodyId,
    /// The other body.
    pub other: BodyId,
    /// The actuators.
    pub actuators: Vec<ActuatorSpec>,
    /// Synthesized non-rotating damping `c_nr`, N s/m.
    pub c_nr_n_s_m: f64,
    /// Passive rotating damping to cancel, `c_x`, N s/m (0: none).
    pub cancel_rotating_n_s_m: f64,
    /// Effort weight `ρ`, dimensionless (relative to the force-error weight).
    pub rho: f64,
    /// Smoothing weight `σ`, dimensionless.
    pub sigma: f64,
    /// Force-error weights `W` along the carrier x, y, z axes.
    pub weights: [f64; 3],
    /// Budget `‖u‖₂ ≤ F_total`, N (infinite: none).
    pub f_total_n: f64,
    /// Sample rate, Hz.
    pub rate_hz: f64,
    /// Measurement delay, samples.
    pub delay_samples: usize,
    /// Clarabel iteration limit.
    pub qp_max_iter: u32,
    /// Pre-rotate the target about the carrier's spin axis by `Ω_z T (d + ½)` (measured `Ω_z`,
    /// period `T`, delay `d` samples), so that the force held fixed in the turning carrier
    /// points, at mid-hold, where the target pointed in inertial space when it was measured.
    pub compensate_hold: bool,
    /// Start with the exact unconstrained shortcut on
    /// ([`ActiveDamper::set_unconstrained_shortcut`]); needs `H` positive definite.
    pub qp_shortcut: bool,
    /// Actuator bandwidth `f_b`, Hz (`+∞`: ideal actuators): each actuator's force follows its
    /// command through a first-order lag sampled at the control rate, `a_k = α a_{k−1} +
    /// (1 − α) u_k` with `α = exp(−2π f_b T)`, held over the sample.
    pub bandwidth_hz: f64,
    /// Command resolution `q`, N (0: none): each actuator applies its command rounded to the
    /// nearest multiple of `q` (a DAC or a force step), before the lag.
    pub quantum_n: f64,
}

impl ActuatorSpec {
    /// An actuator at `point_m` (body coordinates on both bodies, m; see
    /// [`ActuatorSpec::with_other_point_m`] for a point with other coordinates on the other body)
    /// pushing along `direction` (carrier axes, normalized here), without force or slew limits.
    ///
    /// ```
    /// use freerotor::prelude::*;
    ///
    /// let a = ActuatorSpec::new("px", [0.0, 0.0, 0.0], [2.0, 0.0, 0.0])
    ///     .with_limits_n(-50.0, 50.0)
    ///     .with_slew_n_s(1e5);
    /// assert_eq!(a.direction.x, 1.0);
    /// assert_eq!((a.min_n, a.max_n, a.slew_n_s), (-50.0, 50.0, 1e5));
    /// ```
    pub fn new(name: &str, point_m: [f64; 3], direction: [f64; 3]) -> Self {
        Self {
            name: name.into(),
            point_m: Vector3::from(point_m),
            other_point_m: Vector3::from(point_m),
            direction: Vector3::from(direction).normalize(),
            min_n: f64::NEG_INFINITY,
            max_n: f64::INFINITY,
            slew_n_s: f64::INFINITY,
        }
    }

    /// The same actuator with force limits `min_n ..= max_n`, N.
    pub fn with_limits_n(self, min_n: f64, max_n: f64) -> Self {
        Self {
            min_n,
            max_n,
            ..self
        }
    }

    /// The same actuator with a slew-rate limit, N/s.
    pub fn with_slew_n_s(self, slew_n_s: f64) -> Self {
        Self { slew_n_s, ..self }
    }

    /// The same actuator with its point of action on the other body at `other_point_m` (that
    /// body's coordinates, m): a chain joint's interface is the point `(0, 0, +h/2)` of the
    /// lower segment and `(0, 0, −h/2)` of the upper one.
    pub fn with_other_point_m(mut self, other_point_m: [f64; 3]) -> Self {
        self.other_point_m = Vector3::from(other_point_m);
        self
    }
}

impl DamperSpec {
    /// A damper between `carrier` and `other` synthesizing the non-rotating damping
    /// `c_nr_n_s_m` (N s/m), sampled at `rate_hz` (Hz), with no actuators yet
    /// ([`DamperSpec::actuator`]) and the defaults of a config file's `[[control.damper]]`: no
    /// rotating damping to cancel, `ρ = σ = 0`, unit weights, no budget, no delay, 100 QP
    /// iterations, the hold compensated, no shortcut, ideal actuators.
    ///
    /// The damper of `config/closed_loop_case2.toml` (four actuators at the centres of mass of
    /// the Table 2 case 2 twin, along ±x and ±y of the carrier), with a lag and a command
    /// resolution added, in closed loop for 10 ms:
    ///
    /// ```
    /// use freerotor::prelude::*;
    /// use freerotor::reference::twin::TABLE2;
    ///
    /// let sys = TABLE2[1].system();
    /// let (carrier, other) = (sys.body_id("body1").unwrap(), sys.body_id("body2").unwrap());
    /// let mut damper = DamperSpec::new("centre", carrier, other, 500.0, 1000.0)
    ///     .with_weights(1e-3, 0.0)
    ///     .with_budget_n(80.0)
    ///     .with_delay_samples(1)
    ///     .with_bandwidth_hz(200.0)
    ///     .with_quantum_n(0.01);
    /// for (name, d) in [("px", [1.0, 0.0, 0.0]), ("mx", [-1.0, 0.0, 0.0]),
    ///                   ("py", [0.0, 1.0, 0.0]), ("my", [0.0, -1.0, 0.0])] {
    ///     let a = ActuatorSpec::new(name, [0.0; 3], d).with_limits_n(-50.0, 50.0);
    ///     damper = damper.actuator(a);
    /// }
    /// assert!(damper.lag_alpha() > 0.0 && damper.lag_alpha() < 1.0);
    ///
    /// let mut s = Scenario::new(sys);
    /// s.initial_mut()
    ///     .set(carrier, Coord::ThetaDot, 1000.0)
    ///     .set(other, Coord::ThetaDot, 1000.0)
    ///     .set(other, Coord::PhiX, 0.01);
    /// s.options.duration_s = 0.01;
    /// s.damper(damper)?;
    /// let run = s.run()?;
    /// assert!(run.traj.t.len() > 5);
    /// # Ok::<(), freerotor::Error>(())
    /// ```
    pub fn new(name: &str, carrier: BodyId, other: BodyId, c_nr_n_s_m: f64, rate_hz: f64) -> Self {
        Self {
            name: name.into(),
            carrier,
            other,
            actuators: Vec::new(),
            c_nr_n_s_m,
            cancel_rotating_n_s_m: 0.0,
            rho: 0.0,
            sigma: 0.0,
            weights: [1.0; 3],
            f_total_n: f64::INFINITY,
            rate_hz,
            delay_samples: 0,
            qp_max_iter: 100,
            compensate_hold: true,
            qp_shortcut: false,
            bandwidth_hz: f64::INFINITY,
            quantum_n: 0.0,
        }
    }

    /// Sets the command resolution, N ([`DamperSpec::quantum_n`]).
    pub fn with_quantum_n(mut self, quantum_n: f64) -> Self {
        self.quantum_n = quantum_n;
        self
    }

    /// Sets the actuator bandwidth, Hz ([`DamperSpec::bandwidth_hz`]).
    pub fn with_bandwidth_hz(mut self, bandwidth_hz: f64) -> Self {
        self.bandwidth_hz = bandwidth_hz;
        self
    }

    /// The lag factor `α = exp(−2π f_b T)` of the actuators (0: ideal).
    pub fn lag_alpha(&self) -> f64 {
        if self.bandwidth_hz.is_finite() {
            (-std::f64::consts::TAU * self.bandwidth_hz / self.rate_hz).exp()
        } else {
            0.0
        }
    }

    /// Adds an actuator.
    pub fn actuator(mut self, a: ActuatorSpec) -> Self {
        self.actuators.push(a);
        self
    }

    /// Sets the effort and smoothing weights `ρ`, `σ` (dimensionless).
    pub fn with_weights(mut self, rho: f64, sigma: f64) -> Self {
        self.rho = rho;
        self.sigma = sigma;
        self
    }

    /// Sets the force budget `‖u‖₂ ≤ F_total`, N.
    pub fn with_budget_n(mut self, f_total_n: f64) -> Self {
        self.f_total_n = f_total_n;
        self
    }

    /// Sets the measurement delay, samples.
    pub fn with_delay_samples(mut self, delay_samples: usize) -> Self {
        self.delay_samples = delay_samples;
        self
    }

    /// The distinct actuator points and, per actuator, the index of its point.
    pub fn points(&self) -> (Vec<Vector3<f64>>, Vec<usize>) {
        let (pairs, of) = self.point_pairs();
        (pairs.into_iter().map(|p| p.0).collect(), of)
    }

    /// The distinct points of action as pairs (on the carrier, on the other body, each in its
    /// body's coordinates), in the order of [`DamperSpec::points`], and the pair of each
    /// actuator.
    pub(crate) fn point_pairs(&self) -> (Vec<PointPair>, Vec<usize>) {
        let mut pts: Vec<PointPair> = Vec::new();
        let mut of = Vec::with_capacity(self.actuators.len());
        for a in &self.actuators {
            let same = |p: &PointPair| {
                (p.0 - a.point_m).norm() <= 1e-12 && (p.1 - a.other_point_m).norm() <= 1e-12
            };
            let i = match pts.iter().position(same) {
                Some(i) => i,
                None => {
                    pts.push((a.point_m, a.other_point_m));
                    pts.len() - 1
                }
            };
            of.push(i);
        }
        (pts, of)
    }

    /// The allocation matrix `B` (`3P × m`, carrier axes).
    pub fn b_matrix(&self) -> DMatrix<f64> {
        let (pts, of) = self.points();
        let mut b = DMatrix::zeros(3 * pts.len(), self.actuators.len());
        for (j, a) in self.actuators.iter().enumerate() {
            for r in 0..3 {
                b[(3 * of[j] + r, j)] = a.direction[r];
            }
        }
        b
    }

    /// The stacked weight `W` (`3P` diagonal entries).
    pub(crate) fn w_diag(&self) -> DVector<f64> {
        let p = self.points().0.len();
        DVector::from_fn(3 * p, |i, _| self.weights[i % 3])
    }

    /// The target force `f_nr` (stacked over the points, carrier axes, on the other body) from a
    /// measurement whose sensor points are [`DamperSpec::sensor_points`].
    pub fn target(&self, m: &Measurement, out: &mut DVector<f64>) {
        let p = m.rel_disp_m.len();
        let (s, c) = if self.compensate_hold {
            let turn = m.rate_body_rad_s.z * (self.delay_samples as f64 + 0.5) / self.rate_hz;
            turn.sin_cos()
        } else {
            (0.0, 1.0)
        };
        for i in 0..p {
            let w = m.inertial_rel_vel(i);
            let f0 = -w * self.c_nr_n_s_m + m.rel_vel_m_s[i] * self.cancel_rotating_n_s_m;
            // R3(turn) f0: the carrier-frame components the target will have after the turn
            let f = Vector3::new(c * f0.x + s * f0.y, -s * f0.x + c * f0.y, f0.z);
            for r in 0..3 {
                out[3 * i + r] = f[r];
            }
        }
    }

    /// `BᵀW` and the QP's Hessian over two, `H = BᵀWB + (ρ + σ) I` (`P = 2H`).
    pub(crate) fn hessian(&self) -> (DMatrix<f64>, DMatrix<f64>) {
        let m = self.actuators.len();
        let b = self.b_matrix();
        let btw = b.transpose() * DMatrix::from_diagonal(&self.w_diag());
        let h = &btw * &b + DMatrix::identity(m, m) * (self.rho + self.sigma);
        (btw, h)
    }

    /// The shortcut's maps `K = H⁻¹BᵀW` and `S = σH⁻¹`, or `None` when `H` is singular (no
    /// Cholesky factor).
    pub(crate) fn shortcut_maps(&self) -> Option<Shortcut> {
        let (btw, h) = self.hessian();
        Shortcut::new(&btw, &h, self.sigma)
    }

    /// The sensor points (the distinct actuator points).
    pub fn sensor_points(&self) -> Vec<SensorPoint> {
        self.point_pairs()
            .0
            .into_iter()
            .map(|(p, q)| SensorPoint {
                other: self.other,
                point_m: p,
                other_point_m: q,
            })
            .collect()
    }
}

/// Status of one QP step, as Clarabel reported it (or `InvalidInput` when the target was not
/// finite and no solve was attempted).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum QpStatus {
    /// Solved to full accuracy.
    Solved,
    /// Solved to reduced accuracy.
    AlmostSolved,
    /// Primal infeasible.
    PrimalInfeasible,
    /// Dual infeasible.
    DualInfeasible,
    /// Primal infeasible (reduced accuracy).
    AlmostPrimalInfeasible,
    /// Dual infeasible (reduced accuracy).
    AlmostDualInfeasible,
    /// Iteration limit.
    MaxIterations,
    /// Time limit.
    MaxTime,
    /// Numerical error.
    NumericalError,
    /// Lack of progress.
    InsufficientProgress,
    /// Stopped by a callback.
    CallbackTerminated,
    /// Not solved.
    Unsolved,
    /// The target was not finite; no solve attempted.
    InvalidInput,
    /// The unconstrained minimizer satisfied every constraint and was used without a Clarabel
    /// solve (only with [`ActiveDamper::set_unconstrained_shortcut`] on).
    Unconstrained,
}

impl QpStatus {
    /// All statuses, in code order.
    pub const ALL: [QpStatus; 14] = [
        QpStatus::Solved,
        QpStatus::AlmostSolved,
        QpStatus::PrimalInfeasible,
        QpStatus::DualInfeasible,
        QpStatus::AlmostPrimalInfeasible,
        QpStatus::AlmostDualInfeasible,
        QpStatus::MaxIterations,
        QpStatus::MaxTime,
        QpStatus::NumericalError,
        QpStatus::InsufficientProgress,
        QpStatus::CallbackTerminated,
        QpStatus::Unsolved,
        QpStatus::InvalidInput,
        QpStatus::Unconstrained,
    ];

    /// Numeric code for CSV output (index in [`QpStatus::ALL`]).
    pub fn code(self) -> usize {
        Self::ALL.iter().position(|s| *s == self).unwrap_or(0)
    }

    fn from_clarabel(s: SolverStatus) -> Self {
        match s {
            SolverStatus::Solved => QpStatus::Solved,
            SolverStatus::AlmostSolved => QpStatus::AlmostSolved,
            SolverStatus::PrimalInfeasible => QpStatus::PrimalInfeasible,
            SolverStatus::DualInfeasible => QpStatus::DualInfeasible,
            SolverStatus::AlmostPrimalInfeasible => QpStatus::AlmostPrimalInfeasible,
            SolverStatus::AlmostDualInfeasible => QpStatus::AlmostDualInfeasible,
            SolverStatus::MaxIterations => QpStatus::MaxIterations,
            SolverStatus::MaxTime => QpStatus::MaxTime,
            SolverStatus::NumericalError => QpStatus::NumericalError,
            SolverStatus::InsufficientProgress => QpStatus::InsufficientProgress,
            SolverStatus::CallbackTerminated => QpStatus::CallbackTerminated,
            SolverStatus::Unsolved => QpStatus::Unsolved,
        }
    }
}

/// Outcome of one QP step.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct QpOutcome {
    /// Solver status.
    pub status: QpStatus,
    /// Whether the fallback command (hold the previous one) was used.
    pub fallback: bool,
    /// Interior-point iterations.
    pub iterations: u32,
}

/// Row layout of the constraint matrix.
#[derive(Clone, Debug)]
struct Rows {
    upper: Vec<Option<usize>>,
    lower: Vec<Option<usize>>,
    soc: Option<usize>,
    n: usize,
}

/// The active damper (a [`Controller`]).
pub struct ActiveDamper {
    /// Settings.
    pub spec: DamperSpec,
    b: DMatrix<f64>,
    btw: DMatrix<f64>,
    rows: Rows,
    solver: DefaultSolver<f64>,
    /// Whether Clarabel's static regularization is on (`P` not well conditioned).
    static_regularization: bool,
    dt_s: f64,
    point_of: Vec<usize>,
    points: Vec<PointPair>,
    f: DVector<f64>,
    /// `BᵀW f`, one per actuator (written in place every step).
    btw_f: DVector<f64>,
    q: Vec<f64>,
    bvec: Vec<f64>,
    u: Vec<f64>,
    lb: Vec<f64>,
    ub: Vec<f64>,
    /// Steps per status (index [`QpStatus::code`]).
    pub status_counts: [u64; 14],
    /// Steps that used the fallback command.
    pub fallback_count: u64,
    /// Steps that updated the QP data in place and solved.
    pub solves: u64,
    /// The exact shortcut, when enabled and available (see
    /// [`ActiveDamper::set_unconstrained_shortcut`]).
    shortcut: Option<Shortcut>,
    /// `K` and `S` of the shortcut, computed once (`None` when `H` is singular).
    shortcut_maps: Option<Shortcut>,
    u_star: DVector<f64>,
    /// Forces the actuators apply (the commands `u` through the lag of
    /// [`DamperSpec::bandwidth_hz`]; equal to `u` for ideal actuators).
    applied: Vec<f64>,
}

/// The unconstrained minimizer `u* = K f + S u_prev`, with `H = BᵀWB + (ρ + σ) I`,
/// `K = H⁻¹ BᵀW`, `S = σ H⁻¹`.
#[derive(Clone, Debug)]
pub(crate) struct Shortcut {
    k: DMatrix<f64>,
    s: DMatrix<f64>,
}

impl Shortcut {
    fn new(btw: &DMatrix<f64>, h: &DMatrix<f64>, sigma: f64) -> Option<Self> {
        h.clone().cholesky().map(|c| {
            let hinv = c.inverse();
            Self {
                k: &hinv * btw,
                s: hinv * sigma,
            }
        })
    }
}

impl std::fmt::Debug for ActiveDamper {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ActiveDamper")
            .field("spec", &self.spec)
            .field("u", &self.u)
            .field("status_counts", &self.status_counts)
            .field("fallback_count", &self.fallback_count)
            .finish()
    }
}

/// Clarabel's settings for the damper's QP: the defaults (tolerances `tol_gap_abs =
/// tol_gap_rel = tol_feas = 1e-8`, iterative refinement on) except
///
/// * presolve and `input_sparse_dropzeros` off, so that the data layout fixed at setup stays
///   valid for the in-place updates;
/// * `max_step_fraction = 0.999` (default 0.99): the fraction of the step to the cone boundary
///   taken per iteration. Near the solution μ falls by about `1 − α` per iteration, so with the
///   default one more iteration is needed to reach the same tolerances (6 instead of 5 for the
///   benchmark targets, 7 instead of 5 in the closed loop, where the targets are small against
///   the limits).
///
/// * static regularization off when `P` is well conditioned (`static_regularization =
///   false`, decided once at setup by [`p_well_conditioned`]). Clarabel adds `±ε` (`ε = 1e-8`)
///   to the KKT diagonal so that a merely semidefinite `P` still gives a quasidefinite KKT
///   matrix; with `P` positive definite the KKT matrix is quasidefinite as it is, the
///   regularization only perturbs the factor, and iterative refinement then spends a solve
///   and a matrix product per KKT solve removing that perturbation again. Off, the LDLᵀ factor
///   is of the true matrix and refinement mostly stops at its first check: ~21 % (4
///   actuators) and ~24 % (8) fewer instructions per solve, commands equal to the regularized
///   solve's to 1e-9 relative (BENCHMARKS.md). Dynamic regularization (tiny pivots) stays on.
///
/// Iterative refinement stays on: without it the solves are ~25 % faster, but with the budget
/// active (`tests/it/closed_loop.rs`, `actuator_limits_respected_over_a_long_run`) most steps end
/// `AlmostSolved` or `InsufficientProgress` instead of `Solved`: the conic blocks of the KKT
/// matrix become ill conditioned as μ → 0, with or without the static regularization.
fn clarabel_settings(max_iter: u32, static_regularization: bool) -> DefaultSettings<f64> {
    DefaultSettings {
        verbose: false,
        presolve_enable: false,
        input_sparse_dropzeros: false,
        max_step_fraction: 0.999,
        static_regularization_enable: static_regularization,
        max_iter,
        ..DefaultSettings::default()
    }
}

/// Whether the QP's Hessian `H = BᵀWB + (ρ + σ) I` (`P = 2H`) is positive definite with a
/// condition number of at most 1e8, so that the KKT matrix `[P Aᵀ; A −W⁻²]` is quasidefinite
/// without Clarabel's static regularization, and its LDLᵀ factor (without pivoting) is stable.
/// The bound keeps `H`'s smallest eigenvalue above the regularization (`1e-8`) relative to its
/// largest; a singular or nearly singular `H` keeps the regularization on.
pub fn p_well_conditioned(h: &DMatrix<f64>) -> bool {
    if h.nrows() == 0 || h.iter().any(|v| !v.is_finite()) {
        return false;
    }
    let ev = h.clone().symmetric_eigenvalues();
    let (lo, hi) = ev.iter().fold((f64::INFINITY, 0.0f64), |(lo, hi), &v| {
        (lo.min(v), hi.max(v.abs()))
    });
    lo > 0.0 && lo >= 1e-8 * hi
}

impl ActiveDamper {
    /// Builds the damper and its QP (once). The initial command is zero; zero must lie within
    /// the force limits (checked by the configuration).
    pub fn new(spec: DamperSpec) -> Result<Self, ControlError> {
        Self::build(spec, None)
    }

    /// As [`ActiveDamper::new`], with Clarabel's static KKT regularization forced on or off
    /// instead of chosen by [`p_well_conditioned`] (for comparisons; off with a singular `H`
    /// may leave Clarabel a KKT matrix that is not quasidefinite).
    pub fn with_static_regularization(spec: DamperSpec, on: bool) -> Result<Self, ControlError> {
        Self::build(spec, Some(on))
    }

    fn build(spec: DamperSpec, static_regularization: Option<bool>) -> Result<Self, ControlError> {
        let m = spec.actuators.len();
        let b = spec.b_matrix();
        let (btw, h) = spec.hessian();
        // P: upper triangle of its structural non-zeros only (P is never updated, so its
        // pattern may be as sparse as B makes it: actuators at different points, or along
        // orthogonal directions, do not couple, and the KKT factor stays small)
        let mut colptr = vec![0usize];
        let mut rowval = Vec::new();
        let mut nzval = Vec::new();
        for j in 0..m {
            for i in 0..=j {
                if i == j || h[(i, j)] != 0.0 {
                    rowval.push(i);
                    nzval.push(2.0 * h[(i, j)]);
                }
            }
            colptr.push(rowval.len());
        }
        let p = CscMatrix::new(m, m, colptr, rowval, nzval);
        let static_regularization = static_regularization.unwrap_or(!p_well_conditioned(&h));
        let mut rows = Rows {
            upper: vec![None; m],
            lower: vec![None; m],
            soc: None,
            n: 0,
        };
        for (j, a) in spec.actuators.iter().enumerate() {
            if a.max_n.is_finite() || a.slew_n_s.is_finite() {
                rows.upper[j] = Some(rows.n);
                rows.n += 1;
            }
        }
        for (j, a) in spec.actuators.iter().enumerate() {
            if a.min_n.is_finite() || a.slew_n_s.is_finite() {
                rows.lower[j] = Some(rows.n);
                rows.n += 1;
            }
        }
        let n_box = rows.n;
        if spec.f_total_n.is_finite() {
            rows.soc = Some(rows.n);
            rows.n += m + 1;
        }
        let mut colptr = vec![0usize];
        let mut rowval = Vec::new();
        let mut nzval = Vec::new();
        for j in 0..m {
            if let Some(r) = rows.upper[j] {
                rowval.push(r);
                nzval.push(1.0);
            }
            if let Some(r) = rows.lower[j] {
                rowval.push(r);
                nzval.push(-1.0);
            }
            if let Some(r) = rows.soc {
                rowval.push(r + 1 + j);
                nzval.push(-1.0);
            }
            colptr.push(rowval.len());
        }
        let a_mat = CscMatrix::new(rows.n, m, colptr, rowval, nzval);
        let mut cones = Vec::new();
        if n_box > 0 {
            cones.push(SupportedConeT::NonnegativeConeT(n_box));
        }
        if rows.soc.is_some() {
            cones.push(SupportedConeT::SecondOrderConeT(m + 1));
        }
        let mut bvec = vec![0.0; rows.n];
        if let Some(r) = rows.soc {
            bvec[r] = spec.f_total_n;
        }
        let dt_s = 1.0 / spec.rate_hz;
        let mut lb = vec![0.0; m];
        let mut ub = vec![0.0; m];
        let u = vec![0.0; m];
        fill_bounds(&spec, &u, dt_s, &mut lb, &mut ub);
        for j in 0..m {
            if let Some(r) = rows.upper[j] {
                bvec[r] = ub[j];
            }
            if let Some(r) = rows.lower[j] {
                bvec[r] = -lb[j];
            }
        }
        let q = vec![0.0; m];
        let solver = DefaultSolver::new(
            &p,
            &q,
            &a_mat,
            &bvec,
            &cones,
            clarabel_settings(spec.qp_max_iter, static_regularization),
        )
        .map_err(|e| ControlError::QpSetup {
            damper: spec.name.clone(),
            message: e.to_string(),
        })?;
        if !solver.is_data_update_allowed() {
            return Err(ControlError::QpSetup {
                damper: spec.name.clone(),
                message: "Clarabel does not allow in-place data updates for this problem".into(),
            });
        }
        let (points, point_of) = spec.point_pairs();
        let f = DVector::zeros(3 * points.len());
        let shortcut_maps = Shortcut::new(&btw, &h, spec.sigma);
        let shortcut = if spec.qp_shortcut {
            shortcut_maps.clone()
        } else {
            None
        };
        Ok(Self {
            spec,
            b,
            btw,
            rows,
            solver,
            static_regularization,
            dt_s,
            point_of,
            points,
            f,
            btw_f: DVector::zeros(m),
            q,
            bvec,
            u,
            lb,
            ub,
            status_counts: [0; 14],
            fallback_count: 0,
            solves: 0,
            shortcut,
            shortcut_maps,
            u_star: DVector::zeros(m),
            applied: vec![0.0; m],
        })
    }

    /// The allocation matrix `B`.
    pub fn b_matrix(&self) -> &DMatrix<f64> {
        &self.b
    }

    /// The bounds of the last step: (lower, upper) per actuator, N.
    pub fn last_bounds(&self) -> (&[f64], &[f64]) {
        (&self.lb, &self.ub)
    }

    /// The force `B u` of the held command (stacked, carrier axes), N.
    pub fn force(&self) -> DVector<f64> {
        &self.b * DVector::from_column_slice(&self.u)
    }

    /// Whether Clarabel's static KKT regularization is on: only when `P` is not well
    /// conditioned (see [`p_well_conditioned`]), e.g. `ρ = σ = 0` with opposed actuators.
    pub fn static_regularization(&self) -> bool {
        self.static_regularization
    }

    /// Replaces the solver's iteration limit (for tests that force failures and for tuning).
    pub fn set_max_iter(&mut self, max_iter: u32) -> Result<(), ControlError> {
        self.solver
            .update_settings(clarabel_settings(max_iter, self.static_regularization))
            .map_err(|e| ControlError::QpSetup {
                damper: self.spec.name.clone(),
                message: e.to_string(),
            })
    }

    /// Turns the exact shortcut on or off (the damper starts with [`DamperSpec::qp_shortcut`],
    /// config key `qp_shortcut`, default off). When on, each step first computes
    /// the unconstrained minimizer of the QP, `u* = H⁻¹ (BᵀW f + σ u_prev)` with
    /// `H = BᵀWB + (ρ + σ) I` (a fixed linear map, factored once); if `u*` satisfies every
    /// constraint of the step (the box and the budget, checked exactly, without tolerance) it
    /// is the QP's optimum and is used with status [`QpStatus::Unconstrained`]; otherwise
    /// Clarabel solves the step as usual. Returns whether the shortcut is available: not when
    /// `H` is singular (`ρ = σ = 0` with redundant actuators), in which case every step keeps
    /// using Clarabel.
    pub fn set_unconstrained_shortcut(&mut self, on: bool) -> bool {
        self.shortcut = if on { self.shortcut_maps.clone() } else { None };
        self.shortcut_maps.is_some()
    }

    /// The shortcut's candidate, if it satisfies every constraint of the step.
    fn unconstrained_step(&mut self) -> bool {
        let Some(sc) = &self.shortcut else {
            return false;
        };
        sc.k.mul_to(&self.f, &mut self.u_star);
        if self.spec.sigma != 0.0 {
            for (i, v) in self.u_star.iter_mut().enumerate() {
                *v += (0..self.u.len())
                    .map(|j| sc.s[(i, j)] * self.u[j])
                    .sum::<f64>();
            }
        }
        let inside = self
            .u_star
            .iter()
            .zip(self.lb.iter().zip(&self.ub))
            .all(|(v, (l, h))| *v >= *l && *v <= *h);
        // a NaN norm fails the comparison and leaves the step to Clarabel
        let in_budget = self.u_star.norm() <= self.spec.f_total_n;
        if !inside || !in_budget {
            return false;
        }
        self.u.copy_from_slice(self.u_star.as_slice());
        true
    }

    /// One QP step for the target already in `self.f`.
    fn solve_step(&mut self) -> QpOutcome {
        let m = self.u.len();
        fill_bounds(&self.spec, &self.u, self.dt_s, &mut self.lb, &mut self.ub);
        if self.f.iter().any(|v| !v.is_finite()) {
            return QpOutcome {
                status: QpStatus::InvalidInput,
                fallback: true,
                iterations: 0,
            };
        }
        if self.unconstrained_step() {
            return QpOutcome {
                status: QpStatus::Unconstrained,
                fallback: false,
                iterations: 0,
            };
        }
        // q = −2 (BᵀW f + σ u_prev)
        self.btw_f.gemm(1.0, &self.btw, &self.f, 0.0);
        for j in 0..m {
            self.q[j] = -2.0 * (self.btw_f[j] + self.spec.sigma * self.u[j]);
        }
        for j in 0..m {
            if let Some(r) = self.rows.upper[j] {
                self.bvec[r] = self.ub[j];
            }
            if let Some(r) = self.rows.lower[j] {
                self.bvec[r] = -self.lb[j];
            }
        }
        let upd = self
            .solver
            .update_q(&self.q)
            .and_then(|_| self.solver.update_b(&self.bvec));
        if upd.is_err() {
            return QpOutcome {
                status: QpStatus::Unsolved,
                fallback: true,
                iterations: 0,
            };
        }
        self.solver.solve();
        self.solves += 1;
        let sol = &self.solver.solution;
        let status = QpStatus::from_clarabel(sol.status);
        let iterations = sol.iterations;
        match status {
            QpStatus::Solved => {
                self.u.copy_from_slice(&sol.x[..m]);
                QpOutcome {
                    status,
                    fallback: false,
                    iterations,
                }
            }
            QpStatus::AlmostSolved => {
                let mut cand = sol.x[..m].to_vec();
                let ok = project(&mut cand, &self.lb, &self.ub, self.spec.f_total_n);
                if ok {
                    self.u.copy_from_slice(&cand);
                }
                QpOutcome {
                    status,
                    fallback: !ok,
                    iterations,
                }
            }
            QpStatus::PrimalInfeasible
            | QpStatus::DualInfeasible
            | QpStatus::AlmostPrimalInfeasible
            | QpStatus::AlmostDualInfeasible
            | QpStatus::MaxIterations
            | QpStatus::MaxTime
            | QpStatus::NumericalError
            | QpStatus::InsufficientProgress
            | QpStatus::CallbackTerminated
            | QpStatus::Unsolved
            | QpStatus::InvalidInput
            | QpStatus::Unconstrained => QpOutcome {
                status,
                fallback: true,
                iterations,
            },
        }
    }

    /// Solves one step for an explicit target (stacked, carrier axes) and returns the outcome;
    /// the new command is [`Controller::command`]. Used by the benchmarks and the tests.
    pub fn solve_for(&mut self, target: &DVector<f64>) -> QpOutcome {
        self.f.copy_from(target);
        let out = self.solve_step();
        self.record(out);
        out
    }

    /// The applied forces after a new command: rounded to the resolution, then through the
    /// actuator lag.
    fn lag(&mut self) {
        let a = self.spec.lag_alpha();
        let q = self.spec.quantum_n;
        for (f, u) in self.applied.iter_mut().zip(&self.u) {
            let uq = if q > 0.0 { q * (u / q).round() } else { *u };
            *f = a * *f + (1.0 - a) * uq;
        }
    }

    fn record(&mut self, out: QpOutcome) {
        self.status_counts[out.status.code()] += 1;
        if out.fallback {
            self.fallback_count += 1;
        }
    }
}

/// Effective bounds of a step: the force limits intersected with the slew limits.
fn fill_bounds(spec: &DamperSpec, u_prev: &[f64], dt_s: f64, lb: &mut [f64], ub: &mut [f64]) {
    for (j, a) in spec.actuators.iter().enumerate() {
        let s = a.slew_n_s * dt_s;
        let (mut l, mut h) = (a.min_n.max(u_prev[j] - s), a.max_n.min(u_prev[j] + s));
        if l > h {
            // the previous command lies outside the limits (cannot happen from a feasible start)
            let c = u_prev[j].clamp(a.min_n, a.max_n);
            l = c;
            h = c;
        }
        lb[j] = l;
        ub[j] = h;
    }
}

/// Projects `u` onto the box and then the ball; false if the result leaves the box.
fn project(u: &mut [f64], lb: &[f64], ub: &[f64], f_total: f64) -> bool {
    for j in 0..u.len() {
        u[j] = u[j].clamp(lb[j], ub[j]);
    }
    let n = u.iter().map(|v| v * v).sum::<f64>().sqrt();
    if n > f_total {
        let s = f_total / n;
        u.iter_mut().for_each(|v| *v *= s);
    }
    u.iter()
        .zip(lb.iter().zip(ub))
        .all(|(v, (l, h))| *v >= *l - 1e-12 && *v <= *h + 1e-12)
        && u.iter().all(|v| v.is_finite())
}

impl Controller for ActiveDamper {
    fn name(&self) -> &str {
        &self.spec.name
    }
    fn rate_hz(&self) -> f64 {
        self.spec.rate_hz
    }
    fn delay_samples(&self) -> usize {
        self.spec.delay_samples
    }
    fn carrier(&self) -> BodyId {
        self.spec.carrier
    }
    fn sensor_points(&self) -> Vec<SensorPoint> {
        self.spec.sensor_points()
    }
    fn step(&mut self, _t_s: f64, m: &Measurement) -> StepInfo {
        let t0 = std::time::Instant::now();
        let mut f = std::mem::replace(&mut self.f, DVector::zeros(0));
        self.spec.target(m, &mut f);
        self.f = f;
        let out = self.solve_step();
        self.record(out);
        self.lag();
        StepInfo {
            qp: Some(out),
            solve_time_s: t0.elapsed().as_secs_f64(),
        }
    }
    fn command(&self) -> &[f64] {
        // the QP's command; the plant gets it through the actuator lag (`apply`)
        &self.u
    }
    fn set_unconstrained_shortcut(&mut self, on: bool) -> bool {
        ActiveDamper::set_unconstrained_shortcut(self, on)
    }
    fn command_names(&self) -> Vec<String> {
        self.spec
            .actuators
            .iter()
            .map(|a| format!("{}.{}_n", self.spec.name, a.name))
            .collect()
    }
    fn apply(&self, kin: &[Kinematics<f64>], ext: &mut [ExternalWrench]) {
        let (ia, ib) = (self.spec.carrier.index(), self.spec.other.index());
        let rt = kin[ia].r.transpose();
        for (k, p) in self.points.iter().enumerate() {
            let mut fb = Vector3::zeros();
            for (j, a) in self.spec.actuators.iter().enumerate() {
                if self.point_of[j] == k {
                    fb += a.direction * self.applied[j];
                }
            }
            if fb == Vector3::zeros() {
                continue;
            }
            let f = rt * fb; // inertial, on the other body
            let sa = anchor_state(&Anchor::Body(BodyId::from_index(ia), p.0), kin);
            let sb = anchor_state(&Anchor::Body(BodyId::from_index(ib), p.1), kin);
            ext[ib].force_n += f;
            ext[ib].torque_n_m += sb.lever.cross(&f);
            ext[ia].force_n -= f;
            ext[ia].torque_n_m -= sa.lever.cross(&f);
        }
    }
    fn hold(&mut self, command: &[f64]) -> Result<(), String> {
        if command.len() != self.u.len() {
            return Err(format!(
                "damper `{}`: {} forces, expected {} (one per actuator)",
                self.spec.name,
                command.len(),
                self.u.len()
            ));
        }
        self.u.copy_from_slice(command);
        self.lag();
        Ok(())
    }
}
