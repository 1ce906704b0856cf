//! The dense linear model about steady spin: `M`, `G`, `C`, `K`, `K_c` and the dissipation form
//! built element by element from the point Jacobians at the reference ([`LinearModel`]), the
//! [`Assembly`] trait through which the same assembly fills dense matrices, sparse rows or
//! products with vectors, the reference state, the complex-step state matrix, and
//! [`LinearError`].

use crate::model::body::RigidBody;
use crate::model::element::Anchor;
use crate::model::scalar::COMPLEX_STEP;
use crate::model::system::{Formulation, System, Workspace};
use nalgebra::{DMatrix, Matrix3, Vector3};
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
        /// Largest relative change between two reference spin angles: of an entry (dense
        /// model), of the matrices' products with fixed vectors (sparse model).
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

/// A `3 × n` point Jacobian by its non-zero columns, ascending: `(column, entries)`. An element
/// touches at most two bodies, six columns each, so the columns are held in place (the assembly
/// builds several of them per element).
#[derive(Default)]
struct Columns {
    len: usize,
    cols: [(usize, [f64; 3]); 12],
}

impl Columns {
    /// Appends column `c` (after the columns held).
    fn push(&mut self, c: (usize, [f64; 3])) {
        self.cols[self.len] = c;
        self.len += 1;
    }
}

impl std::ops::Deref for Columns {
    type Target = [(usize, [f64; 3])];
    /// The columns held.
    fn deref(&self) -> &Self::Target {
        &self.cols[..self.len]
    }
}

impl FromIterator<(usize, [f64; 3])> for Columns {
    /// The columns in the order given.
    fn from_iter<I: IntoIterator<Item = (usize, [f64; 3])>>(iter: I) -> Self {
        let mut out = Self::default();
        for c in iter {
            out.push(c);
        }
        out
    }
}

/// `x − y` of two point Jacobians by columns.
fn sub_columns(x: &Columns, y: &Columns) -> Columns {
    let mut out = Columns::default();
    let (mut i, mut j) = (0, 0);
    while i < x.len() || j < y.len() {
        let cx = x.get(i).map_or(usize::MAX, |c| c.0);
        let cy = y.get(j).map_or(usize::MAX, |c| c.0);
        let (c, v) = if cx == cy {
            let v = [0, 1, 2].map(|r| x[i].1[r] - y[j].1[r]);
            i += 1;
            j += 1;
            (cx, v)
        } else if cx < cy {
            i += 1;
            (cx, x[i - 1].1)
        } else {
            j += 1;
            (cy, [0, 1, 2].map(|r| 0.0 - y[j - 1].1[r]))
        };
        if v.iter().any(|x| *x != 0.0) {
            out.push((c, v));
        }
    }
    out
}

/// The Jacobians of a point's inertial position and velocity with respect to `q` and `q̇` at
/// the steady-spin reference (by their non-zero columns), its position and velocity there.
fn point_jacobians(
    sys: &System,
    a: &Anchor,
    theta0: f64,
    omega: f64,
) -> (Columns, Columns, Vector3<f64>, Vector3<f64>) {
    match a {
        Anchor::Ground(p) => (Columns::default(), Columns::default(), *p, Vector3::zeros()),
        Anchor::Body(b, p) => {
            let (s, c) = theta0.sin_cos();
            let rho = Vector3::new(c * p.x - s * p.y, s * p.x + c * p.y, p.z);
            let b = b.index();
            let base = sys.rest_position(b);
            let ez = Vector3::z();
            let sk = -crate::model::scalar::skew(&rho);
            let vq: Matrix3<f64> = (ez * rho.transpose() - rho * ez.transpose()) * omega;
            let nonzero = |v: [f64; 3]| v.iter().any(|x| *x != 0.0);
            let j: Columns = (0..3)
                .map(|r| {
                    let mut e = [0.0; 3];
                    e[r] = 1.0;
                    (6 * b + r, e)
                })
                .chain((0..3).map(|c| (6 * b + 3 + c, [0, 1, 2].map(|r| sk[(r, c)]))))
                .filter(|c| nonzero(c.1))
                .collect();
            let v: Columns = (0..3)
                .map(|c| (6 * b + 3 + c, [0, 1, 2].map(|r| vq[(r, c)])))
                .filter(|c| nonzero(c.1))
                .collect();
            (j, v, base + rho, omega * ez.cross(&(base + rho)))
        }
    }
}

/// Which matrix of the linear model an entry belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Part {
    G,
    C,
    K,
    Kc,
}

/// Where [`assemble`] puts the entries of the linear model.
pub(super) trait Assembly {
    /// Mass matrix entry (diagonal).
    fn mass(&mut self, i: usize, v: f64);
    /// `part[(i, j)] += v`.
    fn add(&mut self, part: Part, i: usize, j: usize, v: f64);
    /// `part[(i, j)] += v` for each `(j, v)` of `row` (columns ascending).
    fn add_row(&mut self, part: Part, i: usize, row: &[(usize, f64)]) {
        for &(j, v) in row {
            self.add(part, i, j, v);
        }
    }
    /// Dissipation form entry `D[(i, j)] += v` (of `x = [q, q̇]`).
    fn diss(&mut self, i: usize, j: usize, v: f64);
    /// Whether [`Assembly::diss`] keeps its entries (the dissipation form is `O(n²)` work
    /// per damper otherwise wasted).
    const DISSIPATION: bool = true;
}

/// `part += s xᵀ y` for point Jacobians `x`, `y` by their non-zero columns.
fn add_outer(out: &mut impl Assembly, part: Part, x: &Columns, y: &Columns, s: f64) {
    let mut row = [(0, 0.0); 12];
    for (p, xp) in x.iter() {
        for ((q, yq), e) in y.iter().zip(&mut row) {
            let dot: f64 = (0..3).map(|r| xp[r] * yq[r]).sum();
            *e = (*q, dot * s);
        }
        out.add_row(part, *p, &row[..y.len()]);
    }
}

/// The linear model of `sys` at spin speed `omega` and reference spin angle `theta0`, entry by
/// entry into `out`: `O(1)` work per element.
pub(super) fn assemble<A: Assembly>(
    sys: &System,
    omega: f64,
    theta0: f64,
    out: &mut A,
) -> Result<(), LinearError> {
    let nd = sys.n_dof();
    for (i, b) in sys.bodies.iter().enumerate() {
        check_axisymmetric(b)?;
        let [jt, _, jp] = b.inertia_kg_m2;
        for r in 0..3 {
            out.mass(6 * i + r, b.mass_kg);
        }
        out.mass(6 * i + 3, jt);
        out.mass(6 * i + 4, jt);
        out.mass(6 * i + 5, jp);
        out.add(Part::G, 6 * i + 3, 6 * i + 4, jp * omega);
        out.add(Part::G, 6 * i + 4, 6 * i + 3, -jp * omega);
    }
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
        let d = sub_columns(&jb, &ja);
        add_outer(out, Part::K, &d, &d, s.stiffness_n_m);
    }
    for dmp in &sys.dampers {
        let (ja, va, ra, vra) = point_jacobians(sys, &dmp.a, theta0, omega);
        let (jb, vb, rb, vrb) = point_jacobians(sys, &dmp.b, theta0, omega);
        let rotating = matches!(dmp.frame, crate::model::element::DampingFrame::Body(_));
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
        let d = sub_columns(&jb, &ja);
        add_outer(out, Part::C, &d, &d, dmp.damping_n_s_m);
        let mut dq = sub_columns(&vb, &va);
        if rotating {
            // the rate of the relative displacement seen in the rotating frame: − ω ẑ × d
            let ez = crate::model::scalar::skew(&Vector3::z()) * omega;
            let rot: Columns = d
                .iter()
                .map(|(c, v)| {
                    let x = ez * Vector3::new(v[0], v[1], v[2]);
                    (*c, [x.x, x.y, x.z])
                })
                .filter(|c| c.1.iter().any(|x| *x != 0.0))
                .collect();
            dq = sub_columns(&dq, &rot);
        }
        add_outer(out, Part::Kc, &d, &dq, dmp.damping_n_s_m);
        if !A::DISSIPATION {
            continue;
        }
        let w: Vec<(usize, [f64; 3])> = dq
            .iter()
            .copied()
            .chain(d.iter().map(|(c, v)| (c + nd, *v)))
            .collect();
        for (p, xp) in &w {
            for (q, yq) in &w {
                let dot: f64 = (0..3).map(|r| xp[r] * yq[r]).sum();
                out.diss(*p, *q, dot * dmp.damping_n_s_m);
            }
        }
    }
    Ok(())
}

impl Assembly for LinearModel {
    fn mass(&mut self, i: usize, v: f64) {
        self.m[(i, i)] = v;
    }
    fn add(&mut self, part: Part, i: usize, j: usize, v: f64) {
        let a = match part {
            Part::G => &mut self.g,
            Part::C => &mut self.c,
            Part::K => &mut self.k,
            Part::Kc => &mut self.kc,
        };
        a[(i, j)] += v;
    }
    fn diss(&mut self, i: usize, j: usize, v: f64) {
        self.diss[(i, j)] += v;
    }
}

impl LinearModel {
    /// Builds the matrices analytically at spin speed `omega` and reference spin angle `theta0`.
    pub fn at_angle(sys: &System, omega: f64, theta0: f64) -> Result<Self, LinearError> {
        let nd = sys.n_dof();
        let mut lm = Self {
            omega_rad_s: omega,
            m: DMatrix::zeros(nd, nd),
            g: DMatrix::zeros(nd, nd),
            c: DMatrix::zeros(nd, nd),
            k: DMatrix::zeros(nd, nd),
            kc: DMatrix::zeros(nd, nd),
            diss: DMatrix::zeros(2 * nd, 2 * nd),
        };
        assemble(sys, omega, theta0, &mut lm)?;
        Ok(lm)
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

/// Eigenvalues of a real matrix.
pub fn eigenvalues(a: &DMatrix<f64>) -> Result<Vec<C64>, LinearError> {
    crate::numerics::linalg::real_eigenvalues_faer(a).ok_or(LinearError::NoConvergence)
}

/// Coordinate `k` (0..6) of body `b` in the full model.
pub(super) fn coord(b: usize, k: usize) -> usize {
    6 * b + k
}
