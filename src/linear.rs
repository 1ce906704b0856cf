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

use crate::body::RigidBody;
use crate::element::Anchor;
use crate::scalar::COMPLEX_STEP;
use crate::system::{Formulation, System, Workspace};
use nalgebra::{DMatrix, DVector, Matrix3, Vector3};
use num_complex::Complex64 as C64;
use thiserror::Error;

/// Why a system cannot be linearized in the inertial frame.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum LinearError {
    /// A body has `Jx ≠ Jy`: its inertia rotates with it and the inertial-frame model is
    /// time-periodic.
    #[error("body `{body}` is not axisymmetric (Jx != Jy): the linearization about steady spin is time-periodic in the inertial frame")]
    NotAxisymmetricBody {
        /// Body name.
        body: String,
    },
    /// The element layout is not invariant under rotation about the spin axis.
    #[error("the element layout is not symmetric about the spin axis (the linear matrices change with the spin angle by {rel:.2e} relative)")]
    NotAxisymmetricLayout {
        /// Largest relative change between two reference spin angles.
        rel: f64,
    },
    /// The eigenvalue iteration did not converge.
    #[error("the eigenvalue iteration did not converge")]
    NoConvergence,
    /// An element is stretched or moving in the reference state.
    #[error("element `{element}` is {what} in the reference state of steady spin; the reference is not a steady motion")]
    NotSteady {
        /// Element name.
        element: String,
        /// "stretched" or "sliding".
        what: String,
    },
}

/// The linearized second-order model at one spin speed.
#[derive(Clone, Debug)]
pub struct LinearModel {
    /// Spin speed, rad/s.
    pub omega_rad_s: f64,
    /// Mass matrix.
    pub m: DMatrix<f64>,
    /// Gyroscopic matrix (proportional to the speed).
    pub g: DMatrix<f64>,
    /// Damping matrix.
    pub c: DMatrix<f64>,
    /// Stiffness matrix of the springs.
    pub k: DMatrix<f64>,
    /// Circulatory matrix from rotating damping (proportional to the speed).
    pub kc: DMatrix<f64>,
    /// Dissipated power as a quadratic form of `x = [q, q̇]`: `P = xᵀ D x`.
    pub diss: DMatrix<f64>,
}

fn point_jacobians(
    sys: &System,
    a: &Anchor,
    theta0: f64,
    omega: f64,
) -> (DMatrix<f64>, DMatrix<f64>, Vector3<f64>, Vector3<f64>) {
    let nd = sys.n_dof();
    let mut j = DMatrix::zeros(3, nd);
    let mut v = DMatrix::zeros(3, nd);
    match a {
        Anchor::Ground(p) => (j, v, *p, Vector3::zeros()),
        Anchor::Body(b, p) => {
            let (s, c) = theta0.sin_cos();
            let rho = Vector3::new(c * p.x - s * p.y, s * p.x + c * p.y, p.z);
            let base = sys.rest_position(*b);
            let ez = Vector3::z();
            let sk = -crate::scalar::skew(&rho);
            let vq: Matrix3<f64> = (ez * rho.transpose() - rho * ez.transpose()) * omega;
            for r in 0..3 {
                j[(r, 6 * b + r)] = 1.0;
                for cidx in 0..3 {
                    j[(r, 6 * b + 3 + cidx)] = sk[(r, cidx)];
                    v[(r, 6 * b + 3 + cidx)] = vq[(r, cidx)];
                }
            }
            (j, v, base + rho, omega * ez.cross(&(base + rho)))
        }
    }
}

impl LinearModel {
    /// Builds the matrices analytically at spin speed `omega` and reference spin angle `theta0`.
    pub fn at_angle(sys: &System, omega: f64, theta0: f64) -> Result<Self, LinearError> {
        let nd = sys.n_dof();
        let mut m = DMatrix::zeros(nd, nd);
        let mut g = DMatrix::zeros(nd, nd);
        for (i, b) in sys.bodies.iter().enumerate() {
            check_axisymmetric(b)?;
            let [jt, _, jp] = b.inertia_kg_m2;
            for r in 0..3 {
                m[(6 * i + r, 6 * i + r)] = b.mass_kg;
            }
            m[(6 * i + 3, 6 * i + 3)] = jt;
            m[(6 * i + 4, 6 * i + 4)] = jt;
            m[(6 * i + 5, 6 * i + 5)] = jp;
            g[(6 * i + 3, 6 * i + 4)] = jp * omega;
            g[(6 * i + 4, 6 * i + 3)] = -jp * omega;
        }
        let mut k = DMatrix::zeros(nd, nd);
        let mut c = DMatrix::zeros(nd, nd);
        let mut kc = DMatrix::zeros(nd, nd);
        let mut diss = DMatrix::zeros(2 * nd, 2 * nd);
        let tol = 1e-12;
        for s in &sys.springs {
            let (ja, _, ra, _) = point_jacobians(sys, &s.a, theta0, omega);
            let (jb, _, rb, _) = point_jacobians(sys, &s.b, theta0, omega);
            if (rb - ra).norm() > tol {
                return Err(LinearError::NotSteady {
                    element: s.name.clone(),
                    what: "stretched".into(),
                });
            }
            let d = &jb - &ja;
            k += d.transpose() * &d * s.stiffness_n_m;
        }
        for dmp in &sys.dampers {
            let (ja, va, ra, vra) = point_jacobians(sys, &dmp.a, theta0, omega);
            let (jb, vb, rb, vrb) = point_jacobians(sys, &dmp.b, theta0, omega);
            let rotating = matches!(dmp.frame, crate::element::DampingFrame::Body(_));
            let slide = if rotating {
                vrb - vra - omega * Vector3::z().cross(&(rb - ra))
            } else {
                vrb - vra
            };
            if (rb - ra).norm() > tol || slide.norm() > tol * omega.abs().max(1.0) {
                return Err(LinearError::NotSteady {
                    element: dmp.name.clone(),
                    what: if (rb - ra).norm() > tol {
                        "stretched".into()
                    } else {
                        "sliding".into()
                    },
                });
            }
            let d = &jb - &ja;
            c += d.transpose() * &d * dmp.damping_n_s_m;
            let mut dq = &vb - &va;
            if rotating {
                let ez = crate::scalar::skew(&Vector3::z()) * omega;
                let ezm = DMatrix::from_iterator(3, 3, ez.iter().copied());
                dq -= ezm * &d;
            }
            kc += d.transpose() * &dq * dmp.damping_n_s_m;
            let mut w = DMatrix::zeros(3, 2 * nd);
            w.view_mut((0, 0), (3, nd)).copy_from(&dq);
            w.view_mut((0, nd), (3, nd)).copy_from(&d);
            diss += w.transpose() * w * dmp.damping_n_s_m;
        }
        Ok(Self {
            omega_rad_s: omega,
            m,
            g,
            c,
            k,
            kc,
            diss,
        })
    }

    /// Builds the matrices at spin speed `omega`, checking that they do not depend on the spin
    /// angle (axisymmetric system).
    pub fn new(sys: &System, omega: f64) -> Result<Self, LinearError> {
        let a = Self::at_angle(sys, omega, 0.0)?;
        let b = Self::at_angle(sys, omega, 0.731)?;
        let mut rel: f64 = 0.0;
        for (x, y) in [(&a.k, &b.k), (&a.c, &b.c), (&a.kc, &b.kc)] {
            let scale = x.amax().max(1e-300);
            rel = rel.max((x - y).amax() / scale);
        }
        if rel > 1e-9 {
            return Err(LinearError::NotAxisymmetricLayout { rel });
        }
        Ok(a)
    }

    /// The same system at another spin speed: `K` and `C` do not depend on the speed, `G` and
    /// `K_c` are proportional to it (so one build serves a whole Campbell diagram).
    pub fn at_speed(&self, omega: f64) -> Self {
        let r = if self.omega_rad_s != 0.0 {
            omega / self.omega_rad_s
        } else {
            0.0
        };
        let nd = self.m.nrows();
        let mut diss = self.diss.clone();
        for i in 0..2 * nd {
            for j in 0..2 * nd {
                let p = (i < nd) as i32 + (j < nd) as i32;
                diss[(i, j)] *= r.powi(p);
            }
        }
        Self {
            omega_rad_s: omega,
            m: self.m.clone(),
            g: &self.g * r,
            c: self.c.clone(),
            k: self.k.clone(),
            kc: &self.kc * r,
            diss,
        }
    }

    /// First-order state matrix `A` of `ẋ = A x`, `x = [q, q̇]`.
    pub fn state_matrix(&self) -> DMatrix<f64> {
        let n = self.m.nrows();
        let minv = DMatrix::from_diagonal(&self.m.diagonal().map(|v| 1.0 / v));
        let mut a = DMatrix::zeros(2 * n, 2 * n);
        a.view_mut((0, n), (n, n)).fill_with_identity();
        a.view_mut((n, 0), (n, n))
            .copy_from(&(-&minv * (&self.k + &self.kc)));
        a.view_mut((n, n), (n, n))
            .copy_from(&(-&minv * (&self.c + &self.g)));
        a
    }
}

fn check_axisymmetric(b: &RigidBody) -> Result<(), LinearError> {
    if b.is_axisymmetric() {
        Ok(())
    } else {
        Err(LinearError::NotAxisymmetricBody {
            body: b.name.clone(),
        })
    }
}

/// The reference state of steady spin at `omega` (system layout, `θ = θ₀`).
pub fn reference_state(sys: &System, omega: f64, theta0: f64) -> Vec<f64> {
    let nd = sys.n_dof();
    let mut y = vec![0.0; sys.state_len()];
    for i in 0..sys.n_bodies() {
        let r = sys.rest_position(i);
        y[6 * i] = r.x;
        y[6 * i + 1] = r.y;
        y[6 * i + 2] = r.z;
        y[6 * i + 5] = theta0;
        y[nd + 6 * i + 5] = omega;
    }
    y
}

/// State matrix of the nonlinear (or semi-linearized) model differentiated numerically at the
/// steady-spin reference by the complex step: `A_ij = Im f_i(y + i h e_j) / h`, `h = 1e-30`.
/// The dissipated-work component is dropped.
pub fn numerical_state_matrix(sys: &System, form: Formulation, omega: f64) -> DMatrix<f64> {
    let y0 = reference_state(sys, omega, 0.0);
    let n = 2 * sys.n_dof();
    let mut a = DMatrix::zeros(n, n);
    let mut ws = Workspace::<C64>::new(sys.n_bodies());
    let mut dy = vec![C64::new(0.0, 0.0); y0.len()];
    for j in 0..n {
        let mut y: Vec<C64> = y0.iter().map(|&v| C64::new(v, 0.0)).collect();
        y[j].im = COMPLEX_STEP;
        sys.rhs(form, &y, &mut dy, None, &mut ws);
        for i in 0..n {
            a[(i, j)] = dy[i].im / COMPLEX_STEP;
        }
    }
    a
}

/// Converts an eigenvalue `s` of `ẋ = A x` to the paper's whirl speed `λ = Im s − i Re s`.
pub fn whirl_speed(s: C64) -> C64 {
    C64::new(s.im, -s.re)
}

/// Eigenvalues of a real matrix.
pub fn eigenvalues(a: &DMatrix<f64>) -> Vec<C64> {
    crate::linalg::real_eigenvalues_faer(a).expect("eigenvalue iteration converged")
}

/// The kind of a mode.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ModeKind {
    /// Lateral translation of the centres of mass (in complex coordinates).
    Translational,
    /// Tilt of the spin axes (in complex coordinates).
    Rotational,
    /// Motion along the spin axis.
    Axial,
    /// Twist about the spin axis.
    Torsional,
}

impl ModeKind {
    /// Lower-case name, as written in reports.
    pub fn name(self) -> &'static str {
        match self {
            ModeKind::Translational => "translational",
            ModeKind::Rotational => "rotational",
            ModeKind::Axial => "axial",
            ModeKind::Torsional => "torsional",
        }
    }
}

/// Whirl direction.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Direction {
    /// Same sense as the spin.
    Forward,
    /// Against the spin.
    Backward,
    /// Axial and torsional modes (no whirl).
    None,
}

impl Direction {
    /// Lower-case name, as written in reports (`none` for axial and torsional modes).
    pub fn name(self) -> &'static str {
        match self {
            Direction::Forward => "forward",
            Direction::Backward => "backward",
            Direction::None => "none",
        }
    }
}

/// One mode of the linearized system.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct Mode {
    /// Whirl speed `λ`: frequency (rad/s; sign = direction for lateral modes).
    pub frequency_rad_s: f64,
    /// Decay rate (1/s); negative grows (unstable).
    pub decay_rate_1_s: f64,
    /// Damping ratio `Im λ / |λ|`.
    pub damping_ratio: f64,
    /// Kind.
    pub kind: ModeKind,
    /// Direction.
    pub direction: Direction,
    /// Share of the mode's kinetic energy in relative motion between bodies (0: the bodies move
    /// as one rigid body).
    pub relative_share: f64,
    /// Complex mode shape (displacement part) in the mode's own coordinates
    /// (`z_i` and `φ_i` per body for lateral modes; `Z_i` or `ψ_i` otherwise).
    #[serde(skip)]
    pub shape: Vec<C64>,
}

/// All modes at one speed, rigid-body (zero) eigenvalues apart.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct ModeSet {
    /// Spin speed, rad/s.
    pub speed_rad_s: f64,
    /// Modes with non-zero eigenvalue, sorted by kind then frequency.
    pub modes: Vec<Mode>,
    /// Count of zero (rigid-body) eigenvalues per kind: lateral (complex), axial, torsional.
    pub rigid_body: RigidCounts,
}

/// Numbers of zero eigenvalues.
#[derive(Clone, Copy, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct RigidCounts {
    /// Lateral (complex formulation: each counts one complex zero).
    pub lateral: usize,
    /// Axial.
    pub axial: usize,
    /// Torsional.
    pub torsional: usize,
}

/// Eigenvector of the real matrix `a` for eigenvalue `s` by complex inverse iteration.
fn eigvec(a: &DMatrix<f64>, s: C64) -> Vec<C64> {
    let n = a.nrows();
    let scale = a.amax().max(1.0);
    let shift = s + C64::new(1e-11 * scale, 1e-11 * scale);
    let mut b = a.map(|v| C64::new(v, 0.0));
    for i in 0..n {
        b[(i, i)] -= shift;
    }
    let lu = b.lu();
    let mut x = DVector::from_fn(n, |i, _| {
        C64::new(1.0 + 0.1 * i as f64, 0.3 - 0.01 * i as f64)
    });
    for _ in 0..3 {
        match lu.solve(&x) {
            Some(y) => {
                let nrm = y.iter().map(|v| v.norm_sqr()).sum::<f64>().sqrt();
                if nrm == 0.0 || !nrm.is_finite() {
                    break;
                }
                x = y / C64::new(nrm, 0.0);
            }
            None => break,
        }
    }
    x.iter().copied().collect()
}

/// Coordinate `k` (0..6) of body `b` in the full model.
fn coord(b: usize, k: usize) -> usize {
    6 * b + k
}

/// State matrix `[[0, I], [−M⁻¹K, −M⁻¹C]]` of the sub-problem on coordinates `idx`.
fn block_state(lm: &LinearModel, idx: &[usize]) -> DMatrix<f64> {
    let n = idx.len();
    let m = sub(&lm.m, idx);
    let k = sub(&(&lm.k + &lm.kc), idx);
    let c = sub(&(&lm.c + &lm.g), idx);
    let minv = DMatrix::from_diagonal(&m.diagonal().map(|v| 1.0 / v));
    let mut a = DMatrix::zeros(2 * n, 2 * n);
    a.view_mut((0, n), (n, n)).fill_with_identity();
    a.view_mut((n, 0), (n, n)).copy_from(&(-&minv * k));
    a.view_mut((n, n), (n, n)).copy_from(&(-&minv * c));
    a
}

/// Largest coupling (relative) between the lateral, axial and torsional coordinates.
fn coupling(lm: &LinearModel, groups: &[Vec<usize>]) -> f64 {
    let mut worst: f64 = 0.0;
    for mat in [&lm.k + &lm.kc, &lm.c + &lm.g] {
        let scale = mat.amax().max(1e-300);
        for (gi, a) in groups.iter().enumerate() {
            for (gj, b) in groups.iter().enumerate() {
                if gi == gj {
                    continue;
                }
                for &r in a {
                    for &c in b {
                        worst = worst.max(mat[(r, c)].abs() / scale);
                    }
                }
            }
        }
    }
    worst
}

/// In the real lateral formulation a circular whirl whose forward and backward images coincide
/// (non-gyroscopic isotropic modes) gives a double eigenvalue whose eigenvectors mix the
/// co-rotating (`z`) and counter-rotating (`w`) components arbitrarily. For every cluster of
/// equal eigenvalues this keeps the independent co-rotating projections
/// (`X' = (X + iY)/2, Y' = −iX'`, `φy' = (φy − iφx)/2, φx' = iφy'`), one per whirl.
fn split_degenerate(
    idx: &[usize],
    masses: &[f64],
    eig: Vec<C64>,
    vecs: Vec<Vec<C64>>,
    nb: usize,
) -> (Vec<C64>, Vec<Vec<C64>>) {
    let scale = eig.iter().map(|v| v.norm()).fold(0.0, f64::max).max(1.0);
    let pos = |c: usize| idx.iter().position(|&x| x == c);
    let i = C64::new(0.0, 1.0);
    let project = |v: &[C64]| -> Vec<C64> {
        let mut u = v.to_vec();
        for b in 0..idx.iter().map(|c| c / 6).max().map_or(0, |m| m + 1) {
            if let (Some(ix), Some(iy), Some(ipx), Some(ipy)) =
                (pos(6 * b), pos(6 * b + 1), pos(6 * b + 3), pos(6 * b + 4))
            {
                let x = (v[ix] + i * v[iy]) * 0.5;
                let py = (v[ipy] - i * v[ipx]) * 0.5;
                u[ix] = x;
                u[iy] = -i * x;
                u[ipy] = py;
                u[ipx] = i * py;
            }
        }
        u
    };
    let dot =
        |a: &[C64], b: &[C64]| -> C64 { (0..nb).map(|j| a[j].conj() * b[j] * masses[j]).sum() };
    let (mut e_out, mut v_out) = (Vec::new(), Vec::new());
    let mut taken = vec![false; eig.len()];
    for k in 0..eig.len() {
        if taken[k] {
            continue;
        }
        // zero (rigid-body) eigenvalues are counted, not classified: leave them as they are
        let g: Vec<usize> = if eig[k].norm() < 1e-7 * scale {
            vec![k]
        } else {
            (k..eig.len())
                .filter(|&j| !taken[j] && (eig[j] - eig[k]).norm() <= 1e-7 * scale)
                .collect()
        };
        for &j in &g {
            taken[j] = true;
        }
        if g.len() == 1 {
            e_out.push(eig[g[0]]);
            v_out.push(vecs[g[0]].clone());
            continue;
        }
        let mut basis: Vec<Vec<C64>> = Vec::new();
        for &j in &g {
            let v = &vecs[j];
            let n0 = dot(v, v).re.sqrt();
            let mut u = project(v);
            for q in &basis {
                let c = dot(q, &u) / dot(q, q);
                for (x, y) in u.iter_mut().zip(q) {
                    *x -= c * y;
                }
            }
            if dot(&u, &u).re.sqrt() > 0.1 * n0 {
                basis.push(u);
            }
        }
        for u in basis {
            e_out.push(eig[g[0]]);
            let mut full = u;
            full.resize(vecs[g[0]].len(), C64::new(0.0, 0.0));
            v_out.push(full);
        }
    }
    (e_out, v_out)
}

/// Share of a block eigenvector's kinetic energy in motion relative to the bodies' weighted
/// mean, for coordinates `idx` with masses `m`, grouped by coordinate kind `kinds`.
fn relative_share(v: &[C64], m: &[f64], kinds: &[usize]) -> f64 {
    let (mut tot, mut rel) = (0.0, 0.0);
    for k in 0..6 {
        let sel: Vec<usize> = (0..kinds.len()).filter(|&i| kinds[i] == k).collect();
        if sel.is_empty() {
            continue;
        }
        let msum: f64 = sel.iter().map(|&i| m[i]).sum();
        let mean: C64 = sel.iter().map(|&i| v[i] * m[i]).sum::<C64>() / msum;
        for &i in &sel {
            tot += m[i] * v[i].norm_sqr();
            rel += m[i] * (v[i] - mean).norm_sqr();
        }
    }
    if tot > 0.0 {
        rel / tot
    } else {
        0.0
    }
}

/// Whirl speeds and modes of an axisymmetric system at spin speed `omega`.
///
/// The linearized system splits into lateral (`X, Y, φx, φy`), axial (`Z`) and torsional (`ψ`)
/// sub-problems (checked). The lateral eigenvalues of the real formulation come in conjugate
/// pairs, the two members being one circular whirl seen in `z = X + iY` and in its conjugate;
/// keeping the member whose eigenvector lives in the co-rotating components (`z`, and
/// `φ = φy − iφx`) gives the spectrum of the complex-coordinate formulation, with
/// `λ = Im s − i Re s` and `Re λ > 0` for forward whirl. At standstill the lateral problem is
/// that of one plane (`X, φy`), whose spectrum is the complex one. Axial and torsional modes keep
/// `Re λ ≥ 0`.
pub fn modes(sys: &System, omega: f64) -> Result<ModeSet, LinearError> {
    let lm = LinearModel::new(sys, omega)?;
    modes_of(sys, &lm, omega)
}

/// As [`modes`], for given matrices.
pub fn modes_of(sys: &System, lm: &LinearModel, omega: f64) -> Result<ModeSet, LinearError> {
    modes_impl(sys, lm, omega, false)
}

/// As [`modes_of`], always in the general real formulation on all coordinates (the one used
/// when lateral, axial and torsional motions are coupled); for decoupled systems at non-zero
/// speed it must give the same modes as the block formulation (tested).
pub fn modes_general(sys: &System, lm: &LinearModel, omega: f64) -> Result<ModeSet, LinearError> {
    modes_impl(sys, lm, omega, true)
}

fn modes_impl(
    sys: &System,
    lm: &LinearModel,
    omega: f64,
    force_general: bool,
) -> Result<ModeSet, LinearError> {
    let n = sys.n_bodies();
    let lat: Vec<usize> = (0..n)
        .flat_map(|b| [0, 1, 3, 4].map(|k| coord(b, k)))
        .collect();
    let ax: Vec<usize> = (0..n).map(|b| coord(b, 2)).collect();
    let tor: Vec<usize> = (0..n).map(|b| coord(b, 5)).collect();
    let cpl = coupling(lm, &[lat.clone(), ax.clone(), tor.clone()]);
    let mut out = ModeSet {
        speed_rad_s: omega,
        modes: Vec::new(),
        rigid_body: RigidCounts::default(),
    };
    let plane: Vec<usize> = (0..n).flat_map(|b| [0, 4].map(|k| coord(b, k))).collect();
    let all: Vec<usize> = (0..6 * n).collect();
    // Decoupled (the usual axisymmetric case): three sub-problems. Coupled (an element layout
    // that couples lateral, axial and torsional motion): the general real formulation on all
    // coordinates, each mode classified by where its kinetic energy is.
    let general = force_general || cpl > 1e-10;
    let blocks: Vec<(usize, &Vec<usize>)> = if general {
        vec![(3, &all)]
    } else if omega == 0.0 {
        vec![(0, &plane), (1, &ax), (2, &tor)]
    } else {
        vec![(0, &lat), (1, &ax), (2, &tor)]
    };
    for (family0, idx) in blocks {
        let a = block_state(lm, idx);
        let nb = idx.len();
        let kinds: Vec<usize> = idx.iter().map(|&i| i % 6).collect();
        let (eig, vecs) = crate::linalg::real_eigen(&a).ok_or(LinearError::NoConvergence)?;
        let masses: Vec<f64> = idx.iter().map(|&i| lm.m[(i, i)]).collect();
        let (eig, vecs) = if family0 == 0 && omega != 0.0 || family0 == 3 {
            split_degenerate(idx, &masses, eig, vecs, nb)
        } else {
            (eig, vecs)
        };
        let scale = eig.iter().map(|v| v.norm()).fold(0.0, f64::max).max(1.0);
        for (s, v) in eig.into_iter().zip(vecs) {
            let v = &v[..nb];
            // family of this mode: the block's, or (general formulation) the dominant one
            let family = if family0 < 3 {
                family0
            } else {
                let e = |k: &[usize]| -> f64 {
                    idx.iter()
                        .enumerate()
                        .filter(|(_, &c)| k.contains(&(c % 6)))
                        .map(|(j, _)| masses[j] * v[j].norm_sqr())
                        .sum()
                };
                let f = [e(&[0, 1, 3, 4]), e(&[2]), e(&[5])];
                (0..3).max_by(|a, b| f[*a].total_cmp(&f[*b])).unwrap()
            };
            if s.norm() < 1e-7 * scale {
                match family {
                    0 => out.rigid_body.lateral += 1,
                    1 => out.rigid_body.axial += 1,
                    _ => out.rigid_body.torsional += 1,
                }
                continue;
            }
            let l = whirl_speed(s);
            let (kind, direction) = if family == 0 {
                let (mut tr, mut rot, mut zp, mut wp) = (0.0, 0.0, 0.0, 0.0);
                let i = C64::new(0.0, 1.0);
                for (j, &c) in idx.iter().enumerate() {
                    let e = masses[j] * v[j].norm_sqr();
                    match c % 6 {
                        0 | 1 => tr += e,
                        3 | 4 => rot += e,
                        _ => {}
                    }
                }
                if omega != 0.0 || general {
                    // per body: X, Y, φx, φy positions within idx
                    let pos = |c: usize| idx.iter().position(|&x| x == c).unwrap();
                    for b in 0..n {
                        let (ix, iy, ipx, ipy) =
                            (pos(6 * b), pos(6 * b + 1), pos(6 * b + 3), pos(6 * b + 4));
                        let z = v[ix] + i * v[iy];
                        let w = v[ix] - i * v[iy];
                        let pz = v[ipy] - i * v[ipx];
                        let pw = v[ipy] + i * v[ipx];
                        zp += masses[ix] * z.norm_sqr() + masses[ipx] * pz.norm_sqr();
                        wp += masses[ix] * w.norm_sqr() + masses[ipx] * pw.norm_sqr();
                    }
                    if wp > zp {
                        continue; // the conjugate image of a circular whirl
                    }
                }
                (
                    if tr >= rot {
                        ModeKind::Translational
                    } else {
                        ModeKind::Rotational
                    },
                    if l.re >= 0.0 {
                        Direction::Forward
                    } else {
                        Direction::Backward
                    },
                )
            } else {
                if l.re < 0.0 {
                    continue;
                }
                (
                    if family == 1 {
                        ModeKind::Axial
                    } else {
                        ModeKind::Torsional
                    },
                    Direction::None,
                )
            };
            out.modes.push(Mode {
                frequency_rad_s: l.re,
                decay_rate_1_s: l.im,
                damping_ratio: l.im / l.norm(),
                kind,
                direction,
                relative_share: relative_share(v, &masses, &kinds),
                shape: v.to_vec(),
            });
        }
    }
    if omega != 0.0 || general {
        // zero eigenvalues of the real lateral problem count both conjugate images
        out.rigid_body.lateral /= 2;
    }
    out.modes.sort_by(|a, b| {
        (a.kind as u8, a.frequency_rad_s)
            .partial_cmp(&(b.kind as u8, b.frequency_rad_s))
            .unwrap_or(std::cmp::Ordering::Equal)
    });
    Ok(out)
}

/// Undamped natural frequencies at standstill of each kind, rad/s (non-zero, ascending): the
/// square roots of the positive eigenvalues of `M⁻¹K` on the lateral plane (`X, φy`, split into
/// translational and rotational by the mode shape), axial (`Z`) and torsional (`ψ`) coordinates.
pub fn natural_frequencies(sys: &System) -> Result<Vec<(ModeKind, f64)>, LinearError> {
    let lm = LinearModel::new(sys, 0.0)?;
    let n = sys.n_bodies();
    let plane: Vec<usize> = (0..n).flat_map(|b| [0, 4].map(|k| coord(b, k))).collect();
    let ax: Vec<usize> = (0..n).map(|b| coord(b, 2)).collect();
    let tor: Vec<usize> = (0..n).map(|b| coord(b, 5)).collect();
    let mut out = Vec::new();
    for (family, idx) in [(0, plane), (1, ax), (2, tor)] {
        let m = sub(&lm.m, &idx);
        let k = sub(&lm.k, &idx);
        let minv = DMatrix::from_diagonal(&m.diagonal().map(|v| 1.0 / v));
        let a = &minv * &k;
        let (vals, vecs) = crate::linalg::real_eigen(&a).ok_or(LinearError::NoConvergence)?;
        let scale = vals
            .iter()
            .map(|v| v.norm())
            .fold(0.0, f64::max)
            .max(1e-300);
        for (mu, v) in vals.into_iter().zip(vecs) {
            if mu.re <= 1e-9 * scale {
                continue;
            }
            let kind = match family {
                0 => {
                    let (mut tr, mut rot) = (0.0, 0.0);
                    for (j, &c) in idx.iter().enumerate() {
                        let e = m[(j, j)] * v[j].norm_sqr();
                        if c % 6 < 3 {
                            tr += e;
                        } else {
                            rot += e;
                        }
                    }
                    if tr >= rot {
                        ModeKind::Translational
                    } else {
                        ModeKind::Rotational
                    }
                }
                1 => ModeKind::Axial,
                _ => ModeKind::Torsional,
            };
            out.push((kind, mu.re.sqrt()));
        }
    }
    out.sort_by(|a, b| (a.0 as u8, a.1).partial_cmp(&(b.0 as u8, b.1)).unwrap());
    Ok(out)
}

/// Undamped critical speeds: spin speeds ω at which a forward lateral whirl speed equals ω.
///
/// In complex coordinates the undamped lateral equation is `M z̈ + ω G₁ ż + K z = 0` with
/// `G₁ = −i J_p` on each tilt coordinate. Setting `λ = ω` gives `(K − ω² M_eff) x = 0` with
/// `M_eff = diag(m, J_t − J_p)` per body: the positive eigenvalues `ω²` of `M_eff⁻¹ K` (zero ones
/// are rigid-body motions). Returns (kind of the critical mode, speed), ascending.
pub fn critical_speeds(sys: &System) -> Result<Vec<(ModeKind, f64)>, LinearError> {
    critical_speeds_order(sys, 1.0)
}

/// Undamped critical speeds for excitation order `k`: spin speeds ω at which a lateral whirl
/// speed equals `k ω` (`k = 1`: synchronous forward whirl; negative `k`: backward). With
/// `λ = kω` the undamped complex equation becomes `(K − ω² (k² M − k J_p-terms)) x = 0`, i.e.
/// `M_eff = diag(k² m, k² J_t − k J_p)` per body.
pub fn critical_speeds_order(
    sys: &System,
    k_order: f64,
) -> Result<Vec<(ModeKind, f64)>, LinearError> {
    let mut undamped = sys.clone();
    undamped.dampers.clear();
    let l1 = LinearModel::new(&undamped, 0.0)?;
    let n = sys.n_bodies();
    // lateral complex coordinates: (X, Y) → z; (φy, −φx) → φ; the real X-plane block suffices
    // for an isotropic layout: K_lat = K restricted to (X, φy) of every body.
    let idx: Vec<usize> = (0..n)
        .map(|b| 6 * b)
        .chain((0..n).map(|b| 6 * b + 4))
        .collect();
    let k = sub(&l1.k, &idx);
    let mut meff = DMatrix::<f64>::zeros(2 * n, 2 * n);
    for (j, b) in sys.bodies.iter().enumerate() {
        let [jt, _, jp] = b.inertia_kg_m2;
        meff[(j, j)] = k_order * k_order * b.mass_kg;
        meff[(n + j, n + j)] = k_order * k_order * jt - k_order * jp;
    }
    let mut out = Vec::new();
    if (0..2 * n).any(|i| meff[(i, i)].abs() < 1e-12 * meff[(i, i)].abs().max(1.0)) {
        // J_t = J_p: that tilt never becomes critical; drop it from the pencil
        let keep: Vec<usize> = (0..2 * n)
            .filter(|&i| meff[(i, i)].abs() >= 1e-12)
            .collect();
        let k2 = sub(&k, &keep);
        let m2 = sub(&meff, &keep);
        return Ok(crit_from(&k2, &m2, &keep, n));
    }
    out.extend(crit_from(&k, &meff, &(0..2 * n).collect::<Vec<_>>(), n));
    Ok(out)
}

fn sub(a: &DMatrix<f64>, idx: &[usize]) -> DMatrix<f64> {
    DMatrix::from_fn(idx.len(), idx.len(), |r, c| a[(idx[r], idx[c])])
}

fn crit_from(
    k: &DMatrix<f64>,
    meff: &DMatrix<f64>,
    keep: &[usize],
    n: usize,
) -> Vec<(ModeKind, f64)> {
    let minv = DMatrix::from_diagonal(&meff.diagonal().map(|v| 1.0 / v));
    let a = &minv * k;
    let scale = a.amax().max(1e-300);
    let mut out = Vec::new();
    for mu in eigenvalues(&a) {
        if mu.re <= 1e-9 * scale || mu.im.abs() > 1e-9 * mu.norm() {
            continue;
        }
        let v = eigvec(&a, mu);
        let (mut tr, mut rot) = (0.0, 0.0);
        for (j, &g) in keep.iter().enumerate() {
            let e = meff[(j, j)].abs() * v[j].norm_sqr();
            if g < n {
                tr += e;
            } else {
                rot += e;
            }
        }
        let kind = if tr >= rot {
            ModeKind::Translational
        } else {
            ModeKind::Rotational
        };
        out.push((kind, mu.re.sqrt()));
    }
    out.sort_by(|a, b| a.1.total_cmp(&b.1));
    out
}

/// The linearized model as a time-domain [`crate::integrate::Dynamics`] in the system's state
/// layout `[q, q̇, W]`: the spin angles are `θ = Ωt + ψ`, the spin rates `Ω + ψ̇`.
#[derive(Clone, Debug)]
pub struct LinearSim {
    /// The matrices.
    pub model: LinearModel,
    a: DMatrix<f64>,
}

impl LinearSim {
    /// The linearized `sys` at spin speed `omega`.
    pub fn new(sys: &System, omega: f64) -> Result<Self, LinearError> {
        let model = LinearModel::new(sys, omega)?;
        let a = model.state_matrix();
        Ok(Self { model, a })
    }
}

impl crate::integrate::Dynamics for LinearSim {
    fn dim(&self) -> usize {
        self.a.nrows() + 1
    }
    fn rhs(&self, t: f64, y: &[f64], dy: &mut [f64]) {
        let n2 = self.a.nrows();
        let nd = n2 / 2;
        let w = self.model.omega_rad_s;
        let mut x = DVector::from_column_slice(&y[..n2]);
        for i in (5..nd).step_by(6) {
            x[i] -= w * t;
            x[nd + i] -= w;
        }
        let xd = &self.a * &x;
        for i in 0..n2 {
            dy[i] = xd[i];
        }
        for i in (5..nd).step_by(6) {
            dy[i] += w;
        }
        dy[n2] = (x.transpose() * &self.model.diss * &x)[(0, 0)];
    }
}
