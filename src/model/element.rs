//! Connection elements: isotropic zero-rest-length springs and viscous dampers (Appendix A.2–A.3).
//!
//! An element joins two [`Anchor`]s: a point of a body (body axes) or a point of the ground
//! (inertial axes). The elements are described once here and evaluated by every formulation:
//!
//! * **exact** (nonlinear model): the spring potential is eq. (A12), `U = ½ k |P_a − P_b|²`
//!   (A24 for a ground point); the damper's Rayleigh function is eq. (A31)/(A34),
//!   `F = ½ c |w|²`, with `w` the relative velocity of the two points *as seen in the frame where
//!   the dissipation happens*: `w = v_b − v_a` (inertial, A34) or
//!   `w = v_b − v_a − ω_f × (P_b − P_a)` (rotating with body `f`, A31–A33).
//!   Generalized forces come from the point kinematics by virtual work, `Q = Jᵀ f`, never from
//!   the expanded (A13)–(A30).
//! * **semi-linearized**: for an element between two bodies, the relative pose of body `b` seen
//!   from the reference body `a` is described by `δ = R_a (X_b − X_a)` and the relative rotation
//!   vector `s = vee(skew(R_a R_bᵀ))` (exact, frame-invariant functions of the coordinates), and
//!   the element is linear in these relative coordinates: the spring stretch is
//!   `d = δ + p_b − p_a + s × p_b`, the rotating damper's velocity `ḋ`. Because `U` and `F` are
//!   functions of relative quantities only, angular momentum is conserved exactly and the model is
//!   conservative (damping off) or exactly dissipative (damping on). To first order in the
//!   relative coordinates it coincides with the exact element; eqs. (16)–(24) are its expansion
//!   for the Figure 3 layout (checked term by term in `tests/it/paper_eqs16_24.rs`).
//! * **the paper's semi-linearization** (eqs. 16–24, derived for any element between two
//!   bodies): the exact generalized forces of the element are replaced by their first-order
//!   expansion in the differences of the generalized coordinates of body `b` from a reference
//!   pose carried by body `a`, `Q ≈ Q(q_a, q̇_a; q_b⁰) + ∂Q/∂q_b · Δq + ∂Q/∂q̇_b · Δq̇`, with the
//!   derivatives taken at `q_b = q_b⁰`, `q̇_b = q̇_b⁰` (a function of body `a`'s state only). The
//!   reference pose is body `b` rigidly attached to `a` as in the undeflected system:
//!   `q_b⁰ = [X_a + R_aᵀ (r_b − r_a), φx_a, φy_a, θ_a]` with `r` the rest positions, so for the
//!   twin rotor (coincident centres) `Δq = q_b − q_a`, `Δq̇ = q̇_b − q̇_a` as in the paper. The
//!   derivatives are exact directional derivatives of the element's point kinematics
//!   ([`crate::model::body::Kinematics::tangent`]); body `a` is the reference of
//!   the semi-linearized model (the body the damper rotates with, else anchor `a`: body 1 of the
//!   paper). The torque on body `b` is the one whose generalized forces, through `E(q_b)ᵀ`, are
//!   the expanded ones, as in eqs. (22)–(24). Ground elements stay exact.

use crate::model::body::{BodyId, Kinematics, KinematicsTangent};
use crate::model::scalar::{cross, dot, vre, Scalar};
use nalgebra::{Matrix3, Vector3};

/// One end of an element.
#[derive(Clone, Debug, PartialEq)]
pub enum Anchor {
    /// A point fixed in the inertial frame, inertial coordinates, m.
    Ground(Vector3<f64>),
    /// A point of a body, body coordinates, m.
    Body(BodyId, Vector3<f64>),
}

impl Anchor {
    /// The body this anchor belongs to, if any.
    pub fn body(&self) -> Option<BodyId> {
        match self {
            Anchor::Ground(_) => None,
            Anchor::Body(b, _) => Some(*b),
        }
    }
    /// The anchor's point (body or inertial coordinates).
    pub fn point(&self) -> &Vector3<f64> {
        match self {
            Anchor::Ground(p) | Anchor::Body(_, p) => p,
        }
    }
}

/// The frame in which a damper dissipates.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DampingFrame {
    /// Non-rotating damping: relative velocity in the inertial frame (A34–A36).
    Inertial,
    /// Rotating damping: relative velocity in the frame of this body (A31–A33).
    Body(BodyId),
}

/// Isotropic zero-rest-length spring, potential `½ k |P_a − P_b|²`.
#[derive(Clone, Debug, PartialEq)]
pub struct Spring {
    /// Element name (for outputs).
    pub name: String,
    /// First end.
    pub a: Anchor,
    /// Second end.
    pub b: Anchor,
    /// Stiffness, N/m.
    pub stiffness_n_m: f64,
}

/// Isotropic linear viscous damper, Rayleigh function `½ c |w|²`.
#[derive(Clone, Debug, PartialEq)]
pub struct Damper {
    /// Element name (for outputs).
    pub name: String,
    /// First end.
    pub a: Anchor,
    /// Second end.
    pub b: Anchor,
    /// Damping coefficient, N s/m.
    pub damping_n_s_m: f64,
    /// Where the dissipation happens.
    pub frame: DampingFrame,
}

/// Position, velocity and lever arm (about its body's centre of mass) of an anchor point.
#[derive(Clone, Copy, Debug)]
pub struct AnchorState<T: Scalar> {
    /// Inertial position, m.
    pub pos: Vector3<T>,
    /// Inertial velocity, m/s.
    pub vel: Vector3<T>,
    /// `Rᵀ p` (zero for ground).
    pub lever: Vector3<T>,
}

/// Evaluates an anchor with the bodies' kinematics.
#[inline]
pub(crate) fn anchor_state<T: Scalar>(a: &Anchor, kin: &[Kinematics<T>]) -> AnchorState<T> {
    match a {
        Anchor::Ground(p) => AnchorState {
            pos: vre(p),
            vel: Vector3::zeros(),
            lever: Vector3::zeros(),
        },
        Anchor::Body(b, p) => {
            let (pos, vel, lever) = kin[b.index()].point(&vre(p));
            AnchorState { pos, vel, lever }
        }
    }
}

/// Accumulated wrenches (inertial force, torque about the centre of mass) on every body.
#[derive(Clone, Debug)]
pub struct Wrenches<T: Scalar> {
    /// Force on each body, N.
    pub force: Vec<Vector3<T>>,
    /// Torque on each body about its centre of mass, N m.
    pub torque: Vec<Vector3<T>>,
}

impl<T: Scalar> Wrenches<T> {
    /// Zero wrenches for `n` bodies.
    pub fn zeros(n: usize) -> Self {
        Self {
            force: vec![Vector3::zeros(); n],
            torque: vec![Vector3::zeros(); n],
        }
    }
    /// Sets all to zero.
    pub fn clear(&mut self) {
        self.force.iter_mut().for_each(|f| *f = Vector3::zeros());
        self.torque.iter_mut().for_each(|f| *f = Vector3::zeros());
    }
    /// Adds force `f` applied at the anchor with lever arm `lever`.
    #[inline(always)]
    pub(crate) fn add_at(&mut self, body: Option<BodyId>, f: &Vector3<T>, lever: &Vector3<T>) {
        if let Some(b) = body {
            self.force[b.index()] += f;
            self.torque[b.index()] += cross(lever, f);
        }
    }
    /// Adds a pure torque.
    #[inline(always)]
    pub(crate) fn add_torque(&mut self, body: Option<BodyId>, t: &Vector3<T>) {
        if let Some(b) = body {
            self.torque[b.index()] += t;
        }
    }
}

impl Spring {
    /// Exact potential energy (A12 / A24), J.
    pub fn energy<T: Scalar>(&self, kin: &[Kinematics<T>]) -> T {
        let a = anchor_state(&self.a, kin);
        let b = anchor_state(&self.b, kin);
        let d = a.pos - b.pos;
        T::re(0.5 * self.stiffness_n_m) * dot(&d, &d)
    }

    /// Adds the exact spring forces to `w`.
    #[inline]
    pub(crate) fn add_exact<T: Scalar>(&self, kin: &[Kinematics<T>], w: &mut Wrenches<T>) {
        let a = anchor_state(&self.a, kin);
        let b = anchor_state(&self.b, kin);
        let f = (b.pos - a.pos) * T::re(self.stiffness_n_m); // force on a
        w.add_at(self.a.body(), &f, &a.lever);
        w.add_at(self.b.body(), &(-f), &b.lever);
    }
}

impl Damper {
    /// The relative velocity `w` of the Rayleigh function and the separation `P_b − P_a`.
    #[inline]
    fn exact_w<T: Scalar>(
        &self,
        kin: &[Kinematics<T>],
    ) -> (AnchorState<T>, AnchorState<T>, Vector3<T>, Vector3<T>) {
        let a = anchor_state(&self.a, kin);
        let b = anchor_state(&self.b, kin);
        let d = b.pos - a.pos;
        let mut w = b.vel - a.vel;
        if let DampingFrame::Body(f) = self.frame {
            w -= cross(&kin[f.index()].omega, &d);
        }
        (a, b, d, w)
    }

    /// Exact dissipated power `c |w|²`, W.
    pub fn power<T: Scalar>(&self, kin: &[Kinematics<T>]) -> T {
        let (_, _, _, w) = self.exact_w(kin);
        T::re(self.damping_n_s_m) * dot(&w, &w)
    }

    /// Exact Rayleigh function `½ c |w|²`.
    pub fn rayleigh<T: Scalar>(&self, kin: &[Kinematics<T>]) -> T {
        self.power(kin) * T::re(0.5)
    }

    /// Adds the exact damper forces `Q = −∂F/∂q̇` to `wr`; returns the dissipated power.
    #[inline]
    pub(crate) fn add_exact<T: Scalar>(&self, kin: &[Kinematics<T>], wr: &mut Wrenches<T>) -> T {
        let (a, b, d, w) = self.exact_w(kin);
        let f = w * T::re(self.damping_n_s_m); // force on a
        wr.add_at(self.a.body(), &f, &a.lever);
        wr.add_at(self.b.body(), &(-f), &b.lever);
        if let DampingFrame::Body(fb) = self.frame {
            wr.add_torque(Some(fb), &cross(&d, &f));
        }
        T::re(self.damping_n_s_m) * dot(&w, &w)
    }
}

/// Relative kinematics of body `b` seen from reference body `a` (semi-linearized model).
#[derive(Clone, Copy, Debug)]
pub struct Relative<T: Scalar> {
    /// `δ = R_a (X_b − X_a)`, body-`a` axes.
    pub delta: Vector3<T>,
    /// `s = vee(skew(R_a R_bᵀ))`, small relative rotation vector.
    pub s: Vector3<T>,
    /// `δ̇`.
    pub delta_dot: Vector3<T>,
    /// `ṡ`.
    pub s_dot: Vector3<T>,
    /// `M = ½ (tr(R_rel) I − R_rel)` with `ds = M R_a (dθ_b − dθ_a)`.
    pub m: Matrix3<T>,
    /// `X_b − X_a`, inertial.
    pub sep: Vector3<T>,
}

impl<T: Scalar> Relative<T> {
    /// Relative kinematics of `kb` with respect to `ka`.
    #[inline]
    pub fn new(ka: &Kinematics<T>, kb: &Kinematics<T>) -> Self {
        let rr = ka.r * kb.r.transpose();
        let half = T::re(0.5);
        let s = Vector3::new(
            (rr[(2, 1)] - rr[(1, 2)]) * half,
            (rr[(0, 2)] - rr[(2, 0)]) * half,
            (rr[(1, 0)] - rr[(0, 1)]) * half,
        );
        let tr = rr[(0, 0)] + rr[(1, 1)] + rr[(2, 2)];
        let m = (Matrix3::identity() * tr - rr) * half;
        let sep = kb.pos - ka.pos;
        let sep_dot = kb.vel - ka.vel;
        let delta = ka.r * sep;
        let delta_dot = ka.r * (sep_dot + cross(&sep, &ka.omega));
        let s_dot = m * (ka.r * (kb.omega - ka.omega));
        Self {
            delta,
            s,
            delta_dot,
            s_dot,
            m,
            sep,
        }
    }

    /// Linearized separation `d = δ + p_b − p_a + s × p_b` (body-`a` axes) and its rate.
    #[inline(always)]
    pub fn stretch(&self, pa: &Vector3<T>, pb: &Vector3<T>) -> (Vector3<T>, Vector3<T>) {
        (
            self.delta + pb - pa + cross(&self.s, pb),
            self.delta_dot + cross(&self.s_dot, pb),
        )
    }

    /// Maps `g = ∂Φ/∂d` (body-`a` axes) for a function `Φ(d)` of the linearized separation
    /// into the wrenches `−∂Φ/∂q` on bodies `a` and `b`.
    #[inline(always)]
    pub fn apply(
        &self,
        ka: &Kinematics<T>,
        g: &Vector3<T>,
        pb: &Vector3<T>,
        ia: BodyId,
        ib: BodyId,
        w: &mut Wrenches<T>,
    ) {
        let g_s = cross(pb, g);
        let f = ka.r.transpose() * g;
        let h = ka.r.transpose() * (self.m.transpose() * g_s);
        w.force[ia.index()] += f;
        w.force[ib.index()] -= f;
        w.torque[ia.index()] += cross(&self.sep, &f) + h;
        w.torque[ib.index()] -= h;
    }
}

/// The reference and other body of a body–body element in the semi-linearized model, with
/// their points: the reference is the body the damper rotates with, else anchor `a`.
fn semi_roles(
    a: &Anchor,
    b: &Anchor,
    frame: Option<DampingFrame>,
) -> Option<(BodyId, Vector3<f64>, BodyId, Vector3<f64>)> {
    match (a, b) {
        (Anchor::Body(ia, pa), Anchor::Body(ib, pb)) => {
            if let Some(DampingFrame::Body(f)) = frame {
                if f == *ib && f != *ia {
                    return Some((*ib, *pb, *ia, *pa));
                }
            }
            Some((*ia, *pa, *ib, *pb))
        }
        _ => None,
    }
}

impl Spring {
    /// Semi-linearized potential; ground springs stay exact.
    pub fn energy_semi<T: Scalar>(&self, kin: &[Kinematics<T>]) -> T {
        match semi_roles(&self.a, &self.b, None) {
            None => self.energy(kin),
            Some((ia, pa, ib, pb)) => {
                let rel = Relative::new(&kin[ia.index()], &kin[ib.index()]);
                let (d, _) = rel.stretch(&vre(&pa), &vre(&pb));
                T::re(0.5 * self.stiffness_n_m) * dot(&d, &d)
            }
        }
    }

    /// Adds the semi-linearized spring forces.
    #[inline]
    pub(crate) fn add_semi<T: Scalar>(&self, kin: &[Kinematics<T>], w: &mut Wrenches<T>) {
        match semi_roles(&self.a, &self.b, None) {
            None => self.add_exact(kin, w),
            Some((ia, pa, ib, pb)) => {
                let rel = Relative::new(&kin[ia.index()], &kin[ib.index()]);
                let pb = vre(&pb);
                let (d, _) = rel.stretch(&vre(&pa), &pb);
                let g = d * T::re(self.stiffness_n_m);
                rel.apply(&kin[ia.index()], &g, &pb, ia, ib, w);
            }
        }
    }
}

impl Damper {
    /// Adds the semi-linearized damper forces; returns the dissipated power. Ground dampers
    /// and dampers rotating with a third body stay exact.
    #[inline]
    pub(crate) fn add_semi<T: Scalar>(&self, kin: &[Kinematics<T>], w: &mut Wrenches<T>) -> T {
        let Some((ia, pa, ib, pb)) = semi_roles(&self.a, &self.b, Some(self.frame)) else {
            return self.add_exact(kin, w);
        };
        let c = T::re(self.damping_n_s_m);
        let ka = &kin[ia.index()];
        let rel = Relative::new(ka, &kin[ib.index()]);
        let pb = vre(&pb);
        let (d, d_dot) = rel.stretch(&vre(&pa), &pb);
        match self.frame {
            DampingFrame::Body(f) if f == ia => {
                let g = d_dot * c;
                rel.apply(ka, &g, &pb, ia, ib, w);
                c * dot(&d_dot, &d_dot)
            }
            DampingFrame::Inertial => {
                // inertial relative velocity: Rᵀ ḋ + ω_a × (Rᵀ d)
                let rho = ka.r.transpose() * d;
                let v_in = ka.r.transpose() * d_dot + cross(&ka.omega, &rho);
                let cv = v_in * c;
                rel.apply(ka, &(ka.r * cv), &pb, ia, ib, w);
                w.torque[ia.index()] -= cross(&rho, &cv);
                c * dot(&v_in, &v_in)
            }
            DampingFrame::Body(_) => self.add_exact(kin, w),
        }
    }

    /// Semi-linearized dissipated power.
    pub fn power_semi<T: Scalar>(&self, kin: &[Kinematics<T>]) -> T {
        let mut scratch = Wrenches::zeros(kin.len());
        self.add_semi(kin, &mut scratch)
    }
}

/// The force law of an element in the paper's semi-linearization.
#[derive(Clone, Copy, Debug)]
enum Law {
    /// Spring of stiffness `k`, N/m: force `k d` on body `a`, `d = P_b − P_a`.
    Spring(f64),
    /// Damper of coefficient `c`, N s/m, dissipating in `frame`: force `c w` on body `a`.
    Damper(f64, DampingFrame),
}

/// Rest offset `r_b − r_a` of two bodies (`rest` empty: all at the origin).
fn rest_offset(rest: &[Vector3<f64>], a: BodyId, b: BodyId) -> Vector3<f64> {
    let r = |i: BodyId| rest.get(i.index()).copied().unwrap_or_else(Vector3::zeros);
    r(b) - r(a)
}

/// The reference kinematics of body `b` carried rigidly by body `a` (`q_b⁰`, `q̇_b⁰`) and the
/// tangent along `Δq = q_b − q_b⁰`, `Δq̇ = q̇_b − q̇_b⁰`.
#[inline]
fn paper_reference<T: Scalar>(
    ka: &Kinematics<T>,
    kb: &Kinematics<T>,
    offset: &Vector3<f64>,
) -> (Kinematics<T>, KinematicsTangent<T>) {
    let r = ka.lever(&vre(offset));
    let mut kb0 = *ka;
    kb0.pos = ka.pos + r;
    kb0.vel = ka.vel + cross(&ka.omega, &r);
    let dp = kb.pos - kb0.pos;
    let dv = kb.vel - kb0.vel;
    let da = kb.angles - ka.angles;
    let dr = kb.angle_rates - ka.angle_rates;
    let dq = [dp.x, dp.y, dp.z, da.x, da.y, da.z];
    let dqd = [dv.x, dv.y, dv.z, dr.x, dr.y, dr.z];
    let t = kb0.tangent(&dq, &dqd);
    (kb0, t)
}

/// Adds the paper's first-order expansion of one body–body element (reference body `ia`,
/// point `pa`; other body `ib`, point `pb`) to `w`; returns the power the expanded forces take
/// out of the bodies, `−Σ Q·q̇` (the dissipated power, for a damper).
#[inline]
fn add_paper_element<T: Scalar>(
    kin: &[Kinematics<T>],
    (ia, pa, ib, pb): (BodyId, Vector3<f64>, BodyId, Vector3<f64>),
    law: Law,
    rest: &[Vector3<f64>],
    w: &mut Wrenches<T>,
) -> T {
    let ka = &kin[ia.index()];
    let kb = &kin[ib.index()];
    let (kb0, t) = paper_reference(ka, kb, &rest_offset(rest, ia, ib));
    let (pos_a, vel_a, rho_a) = ka.point(&vre(&pa));
    let rho_b = kb0.lever(&vre(&pb));
    let d0 = kb0.pos + rho_b - pos_a;
    let drho_b = cross(&t.drot, &rho_b);
    let dd = t.dpos + drho_b;
    let zero = Vector3::zeros();
    // (f0, δf), the frame body and (the frame torque d × f to first order)
    let (f0, df, frame) = match law {
        Law::Spring(k) => (d0 * T::re(k), dd * T::re(k), None),
        Law::Damper(c, frame) => {
            let v_b0 = kb0.vel + cross(&ka.omega, &rho_b);
            let dv_b = t.dvel + cross(&t.domega, &rho_b) + cross(&ka.omega, &drho_b);
            let (omega_f0, domega_f, fb) = match frame {
                DampingFrame::Inertial => (zero, zero, None),
                DampingFrame::Body(f) if f == ib => (ka.omega, t.domega, Some(f)),
                DampingFrame::Body(f) => (kin[f.index()].omega, zero, Some(f)),
            };
            let w0 = v_b0 - vel_a - cross(&omega_f0, &d0);
            let dw = dv_b - cross(&domega_f, &d0) - cross(&omega_f0, &dd);
            (w0 * T::re(c), dw * T::re(c), fb)
        }
    };
    let f = f0 + df;
    let frame_torque = frame.map(|_| cross(&d0, &f0) + cross(&dd, &f0) + cross(&d0, &df));
    // body a: force f at its point, exact lever (body a is the expansion point)
    let mut torque_a = cross(&rho_a, &f);
    // body b: the expanded generalized forces E⁰ᵀ (τ⁰ + δτ) + δEᵀ τ⁰, then the torque of the
    // actual body b with those generalized forces
    let mut tau_b0 = -cross(&rho_b, &f0);
    let mut dtau_b = -cross(&drho_b, &f0) - cross(&rho_b, &df);
    let mut third = None;
    if let (Some(fb), Some(tf)) = (frame, frame_torque) {
        if fb == ia {
            torque_a += tf;
        } else if fb == ib {
            tau_b0 += cross(&d0, &f0);
            dtau_b += cross(&dd, &f0) + cross(&d0, &df);
        } else {
            third = Some((fb, tf));
        }
    }
    let q_b = kb0.e.transpose() * (tau_b0 + dtau_b) + t.de.transpose() * tau_b0;
    let torque_b = kb.torque_from_generalized(&q_b);
    w.force[ia.index()] += f;
    w.torque[ia.index()] += torque_a;
    w.force[ib.index()] -= f;
    w.torque[ib.index()] += torque_b;
    let mut power = -(dot(&f, &ka.vel) + dot(&torque_a, &ka.omega))
        + (dot(&f, &kb.vel) - dot(&torque_b, &kb.omega));
    if let Some((fb, tf)) = third {
        w.torque[fb.index()] += tf;
        power -= dot(&tf, &kin[fb.index()].omega);
    }
    power
}

impl Spring {
    /// Adds the spring forces of the paper's semi-linearization (module docs); ground springs
    /// stay exact. `rest` are the bodies' rest positions (empty: all at the origin).
    #[inline]
    pub(crate) fn add_paper<T: Scalar>(
        &self,
        kin: &[Kinematics<T>],
        rest: &[Vector3<f64>],
        w: &mut Wrenches<T>,
    ) {
        match semi_roles(&self.a, &self.b, None) {
            None => self.add_exact(kin, w),
            Some(roles) => {
                add_paper_element(kin, roles, Law::Spring(self.stiffness_n_m), rest, w);
            }
        }
    }

    /// Potential of the paper's semi-linearization: `½ k |d⁰ + δd|²` with the separation
    /// expanded to first order (the exact potential to second order when `d⁰ = 0`).
    pub(crate) fn energy_paper<T: Scalar>(
        &self,
        kin: &[Kinematics<T>],
        rest: &[Vector3<f64>],
    ) -> T {
        match semi_roles(&self.a, &self.b, None) {
            None => self.energy(kin),
            Some((ia, pa, ib, pb)) => {
                let ka = &kin[ia.index()];
                let (kb0, t) = paper_reference(ka, &kin[ib.index()], &rest_offset(rest, ia, ib));
                let (pos_a, _, _) = ka.point(&vre(&pa));
                let rho_b = kb0.lever(&vre(&pb));
                let d = kb0.pos + rho_b - pos_a + t.dpos + cross(&t.drot, &rho_b);
                T::re(0.5 * self.stiffness_n_m) * dot(&d, &d)
            }
        }
    }
}

impl Damper {
    /// Adds the damper forces of the paper's semi-linearization (module docs); returns the power
    /// they take out of the bodies. Ground dampers stay exact.
    #[inline]
    pub(crate) fn add_paper<T: Scalar>(
        &self,
        kin: &[Kinematics<T>],
        rest: &[Vector3<f64>],
        w: &mut Wrenches<T>,
    ) -> T {
        let law = Law::Damper(self.damping_n_s_m, self.frame);
        match semi_roles(&self.a, &self.b, Some(self.frame)) {
            None => self.add_exact(kin, w),
            Some(roles) => add_paper_element(kin, roles, law, rest, w),
        }
    }
}
