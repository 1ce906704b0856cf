//! Rigid bodies in the paper's generalized coordinates (Appendix A.1).
//!
//! Each body has six coordinates `q = [X, Y, Z, φx, φy, θ]`: the centre of mass in the inertial
//! frame and the rotation sequence of eqs. (A1)–(A3), `R = R3(θ) R2(φy) R1(φx)`, which takes
//! inertial components to body components. The angular velocity in body axes is eq. (A7),
//! `Ω = R3 B q̇_rot` with `B = [[cos φy, 0, 0], [0, 1, 0], [sin φy, 0, 1]]`; in inertial axes it is
//! `ω = E q̇_rot` with
//!
//! ```text
//! E = [ 1   0        sin φy          ]
//!     [ 0   cos φx  −sin φx cos φy   ]
//!     [ 0   sin φx   cos φx cos φy   ]      det E = cos φy.
//! ```
//!
//! The kinetic energy is eq. (A8), `T = ½ m |Ẋ|² + ½ Ωᵀ J Ω` with `J = diag(Jx, Jy, Jz)`. Rather
//! than the expanded Lagrange equations (A10), the dynamics is evaluated through the equivalent
//! Newton–Euler form: `m Ẍ = F`, `J Ω̇ + Ω × J Ω = R τ`, and `ω̇ = E q̈_rot + Ė q̇_rot`, where
//! `(F, τ)` is the wrench about the centre of mass in inertial axes. Generalized forces follow by
//! virtual work: `Q_trans = F`, `Q_rot = Eᵀ τ`. Tests check this against (A10) and eq. (1)
//! transcribed from the paper ([`crate::reference::equations`]).

use crate::model::scalar::{cross, Scalar};
use nalgebra::{Matrix3, Vector3};

/// A body of a [`crate::model::system::System`]: what
/// [`crate::model::builder::SystemBuilder::body`] returns and what anchors, damping frames and
/// state accessors take. It wraps the body's position in [`crate::model::system::System::bodies`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct BodyId(usize);

impl BodyId {
    /// The body at position `index` of [`crate::model::system::System::bodies`] (no check that
    /// the system has it: [`crate::model::system::System::body`] checks).
    pub const fn from_index(index: usize) -> Self {
        Self(index)
    }
    /// The body's position in [`crate::model::system::System::bodies`]; its coordinates are
    /// `6 index .. 6 index + 6` of the state, its rates `n_dof + 6 index ..`.
    pub const fn index(self) -> usize {
        self.0
    }
}

impl std::fmt::Display for BodyId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "body #{}", self.0)
    }
}

/// The inertial data of one rigid body, in SI units.
#[derive(Clone, Debug, PartialEq)]
pub struct RigidBody {
    /// Name used in outputs (CSV columns `<name>.<coordinate>`).
    pub name: String,
    /// Mass, kg.
    pub mass_kg: f64,
    /// Principal moments of inertia about the body x, y, z axes through the centre of mass,
    /// kg m² (`z` is the spin axis; `Jx = Jy = J_t`, `Jz = J_p` for an axisymmetric body).
    pub inertia_kg_m2: [f64; 3],
}

impl RigidBody {
    /// An axisymmetric body with transversal moment `jt` and polar moment `jp`.
    pub fn axisymmetric(name: &str, mass_kg: f64, jt_kg_m2: f64, jp_kg_m2: f64) -> Self {
        Self {
            name: name.to_string(),
            mass_kg,
            inertia_kg_m2: [jt_kg_m2, jt_kg_m2, jp_kg_m2],
        }
    }

    /// Whether `Jx == Jy` (to a relative 1e-12).
    pub fn is_axisymmetric(&self) -> bool {
        let [jx, jy, _] = self.inertia_kg_m2;
        (jx - jy).abs() <= 1e-12 * jx.abs().max(jy.abs())
    }
}

/// Coordinate names, in state order.
pub const COORD_NAMES: [&str; 6] = ["X", "Y", "Z", "phi_x", "phi_y", "theta"];

/// Kinematic quantities of one body at one state, shared by all elements attached to it.
#[derive(Clone, Copy, Debug)]
pub struct Kinematics<T: Scalar> {
    /// Inertial → body rotation `R = R3 R2 R1`.
    pub r: Matrix3<T>,
    /// `ω_inertial = E q̇_rot`.
    pub e: Matrix3<T>,
    /// Position of the centre of mass, inertial.
    pub pos: Vector3<T>,
    /// Velocity of the centre of mass, inertial.
    pub vel: Vector3<T>,
    /// Angular velocity, inertial components.
    pub omega: Vector3<T>,
    /// The angles `[φx, φy, θ]`, rad.
    pub angles: Vector3<T>,
    /// Their rates `[φ̇x, φ̇y, θ̇]`, rad/s.
    pub angle_rates: Vector3<T>,
    /// `(sin φx, cos φx, sin φy, cos φy)`, kept for [`RigidBody::accelerations`] so that the
    /// right-hand side evaluates them once.
    sc_xy: [T; 4],
}

/// First-order change of a body's [`Kinematics`] when its coordinates change by `δq` and its
/// rates by `δq̇` (a directional derivative, exact in the scalar type).
#[derive(Clone, Copy, Debug)]
pub struct KinematicsTangent<T: Scalar> {
    /// `δX`, m.
    pub dpos: Vector3<T>,
    /// `δẊ`, m/s.
    pub dvel: Vector3<T>,
    /// Small rotation `δϑ = E δφ`, inertial axes: `δ(Rᵀ) = [δϑ]× Rᵀ`.
    pub drot: Vector3<T>,
    /// `δω = E δφ̇ + δE φ̇`, inertial axes.
    pub domega: Vector3<T>,
    /// `δE = ∂E/∂φx δφx + ∂E/∂φy δφy`.
    pub de: Matrix3<T>,
}

impl<T: Scalar> Kinematics<T> {
    /// Kinematics from the coordinates `q` and rates `qd` of one body.
    #[inline]
    pub fn new(q: &[T], qd: &[T]) -> Self {
        let (sx, cx) = (q[3].sin(), q[3].cos());
        let (sy, cy) = (q[4].sin(), q[4].cos());
        let (st, ct) = (q[5].sin(), q[5].cos());
        let z = T::re(0.0);
        let o = T::re(1.0);
        let r1 = Matrix3::new(o, z, z, z, cx, sx, z, -sx, cx);
        let r2 = Matrix3::new(cy, z, -sy, z, o, z, sy, z, cy);
        let r3 = Matrix3::new(ct, st, z, -st, ct, z, z, z, o);
        let r = r3 * r2 * r1;
        let e = Matrix3::new(o, z, sy, z, cx, -sx * cy, z, sx, cx * cy);
        let wr = Vector3::new(qd[3], qd[4], qd[5]);
        Self {
            r,
            e,
            pos: Vector3::new(q[0], q[1], q[2]),
            vel: Vector3::new(qd[0], qd[1], qd[2]),
            omega: e * wr,
            angles: Vector3::new(q[3], q[4], q[5]),
            angle_rates: wr,
            sc_xy: [sx, cx, sy, cy],
        }
    }

    /// The first-order change of these kinematics along `δq = dq`, `δq̇ = dqd`.
    #[inline]
    pub fn tangent(&self, dq: &[T; 6], dqd: &[T; 6]) -> KinematicsTangent<T> {
        let [sx, cx, sy, cy] = self.sc_xy;
        let (a, b) = (dq[3], dq[4]);
        let z = T::re(0.0);
        // ∂E/∂φx δφx + ∂E/∂φy δφy (E as in the module docs; E does not depend on θ)
        let de = Matrix3::new(
            z,
            z,
            cy * b,
            z,
            -sx * a,
            -cx * cy * a + sx * sy * b,
            z,
            cx * a,
            -sx * cy * a - cx * sy * b,
        );
        let dphi = Vector3::new(dq[3], dq[4], dq[5]);
        let dphi_dot = Vector3::new(dqd[3], dqd[4], dqd[5]);
        KinematicsTangent {
            dpos: Vector3::new(dq[0], dq[1], dq[2]),
            dvel: Vector3::new(dqd[0], dqd[1], dqd[2]),
            drot: self.e * dphi,
            domega: self.e * dphi_dot + de * self.angle_rates,
            de,
        }
    }

    /// The inertial torque `τ` whose generalized forces are `q_rot`: solves `Eᵀ τ = q_rot`
    /// (singular at `cos φy = 0`).
    #[inline]
    pub fn torque_from_generalized(&self, q_rot: &Vector3<T>) -> Vector3<T> {
        let [sx, cx, sy, cy] = self.sc_xy;
        let u = (q_rot.z - sy * q_rot.x) / cy;
        Vector3::new(q_rot.x, cx * q_rot.y - sx * u, sx * q_rot.y + cx * u)
    }

    /// Inertial position (relative to the centre of mass) of the body point `p` (body axes).
    #[inline(always)]
    pub fn lever(&self, p: &Vector3<T>) -> Vector3<T> {
        self.r.transpose() * p
    }

    /// Position and velocity (inertial) of body point `p`, plus its lever arm `ρ = Rᵀ p`.
    #[inline(always)]
    pub fn point(&self, p: &Vector3<T>) -> (Vector3<T>, Vector3<T>, Vector3<T>) {
        let rho = self.lever(p);
        (self.pos + rho, self.vel + cross(&self.omega, &rho), rho)
    }
}

/// [`solve_e`] from `(sin φx, cos φx, sin φy, cos φy)`.
#[inline(always)]
fn solve_e_sc<T: Scalar>([sx, cx, sy, cy]: [T; 4], b: &Vector3<T>) -> Vector3<T> {
    let a3 = (cx * b.z - sx * b.y) / cy;
    let a2 = cx * b.y + sx * b.z;
    let a1 = b.x - sy * a3;
    Vector3::new(a1, a2, a3)
}

impl RigidBody {
    /// Accelerations `q̈` (written into `qdd`) of this body under the wrench `force`, `torque`
    /// (inertial components; torque about the centre of mass). Newton–Euler form of (A9)–(A10).
    /// `kin` must be `Kinematics::new(q, qd)`: the coordinates enter through it only.
    #[inline]
    pub fn accelerations<T: Scalar>(
        &self,
        _q: &[T],
        qd: &[T],
        kin: &Kinematics<T>,
        force: &Vector3<T>,
        torque: &Vector3<T>,
        qdd: &mut [T],
    ) {
        let m = T::re(self.mass_kg);
        qdd[0] = force.x / m;
        qdd[1] = force.y / m;
        qdd[2] = force.z / m;
        let j = Vector3::new(
            T::re(self.inertia_kg_m2[0]),
            T::re(self.inertia_kg_m2[1]),
            T::re(self.inertia_kg_m2[2]),
        );
        let omega_b = kin.r * kin.omega;
        let tau_b = kin.r * torque;
        let h = Vector3::new(j.x * omega_b.x, j.y * omega_b.y, j.z * omega_b.z);
        let rhs = tau_b - cross(&omega_b, &h);
        let omega_b_dot = Vector3::new(rhs.x / j.x, rhs.y / j.y, rhs.z / j.z);
        let omega_dot = kin.r.transpose() * omega_b_dot;
        // Ė q̇_rot = φ̇y ∂e2/∂φx φ̇x + θ̇ (∂e3/∂φx φ̇x + ∂e3/∂φy φ̇y)
        // the sines and cosines of Kinematics::new(q, ·) (the same values as q[3].sin() etc.)
        let [sx, cx, sy, cy] = kin.sc_xy;
        let (dx, dy, dt) = (qd[3], qd[4], qd[5]);
        let e_dot_qd = Vector3::new(
            dt * cy * dy,
            -sx * dx * dy + dt * (-cx * cy * dx + sx * sy * dy),
            cx * dx * dy + dt * (-sx * cy * dx - cx * sy * dy),
        );
        let a = solve_e_sc(kin.sc_xy, &(omega_dot - e_dot_qd));
        qdd[3] = a.x;
        qdd[4] = a.y;
        qdd[5] = a.z;
    }

    /// Kinetic energy (eq. A8 plus A5).
    pub fn kinetic_energy<T: Scalar>(&self, kin: &Kinematics<T>) -> T {
        let omega_b = kin.r * kin.omega;
        let half = T::re(0.5);
        let [jx, jy, jz] = self.inertia_kg_m2;
        half * T::re(self.mass_kg) * crate::model::scalar::dot(&kin.vel, &kin.vel)
            + half
                * (T::re(jx) * omega_b.x * omega_b.x
                    + T::re(jy) * omega_b.y * omega_b.y
                    + T::re(jz) * omega_b.z * omega_b.z)
    }

    /// Angular momentum about the origin of the inertial frame, inertial components:
    /// `m X × Ẋ + Rᵀ J Ω`.
    pub(crate) fn angular_momentum(&self, kin: &Kinematics<f64>) -> Vector3<f64> {
        let omega_b = kin.r * kin.omega;
        let [jx, jy, jz] = self.inertia_kg_m2;
        let h_b = Vector3::new(jx * omega_b.x, jy * omega_b.y, jz * omega_b.z);
        self.mass_kg * kin.pos.cross(&kin.vel) + kin.r.transpose() * h_b
    }
}

/// Generalized forces `Q = [F, Eᵀ τ]` of a wrench on one body (virtual work).
pub(crate) fn generalized_from_wrench<T: Scalar>(
    kin: &Kinematics<T>,
    force: &Vector3<T>,
    torque: &Vector3<T>,
) -> [T; 6] {
    let qr = kin.e.transpose() * torque;
    [force.x, force.y, force.z, qr.x, qr.y, qr.z]
}
