//! Eqs. (16)–(24) of the paper transcribed term by term: the semi-linearized generalized forces
//! of the Figure 3 twin rotor, as printed and with the four corrections found by the tests.
//!
//! The printed forces are first order in the coordinate differences `Δq = q2 − q1`,
//! `Δq̇ = q̇2 − q̇1`, with coefficients that depend on the state of body 1 (the body the dampers
//! rotate with). [`Eqs16To24::generalized_forces`] writes every printed term separately, with
//! the printed text quoted above it; each misprint is kept unless its named correction flag
//! (`CORRECTION_*`) is set. With [`ALL_CORRECTIONS`] the equations are the general derivation
//! [`crate::model::system::Formulation::SemiLinearPaper`] specialized to the Figure 3 layout
//! (checked term by term in `tests/it/paper_eqs16_24.rs`); with [`AS_PRINTED`] they are the
//! paper's text. [`PaperEquations`] integrates them (either way) for a system that is a Figure-3
//! twin ([`Eqs16To24::from_system`] refuses any other).
//! The evidence for each correction is in docs/validation.md.

use crate::model::element::{Anchor, DampingFrame};
use crate::model::system::{Formulation, Model, System, Workspace};
use crate::numerics::integrate::Dynamics;
use nalgebra::Vector3;
use std::cell::RefCell;
use thiserror::Error;

/// A set of corrections to the printed equations (bit flags).
pub type Corrections = u32;

/// Eqs. (16)–(24) exactly as printed.
pub const AS_PRINTED: Corrections = 0;

/// Eq. (18), the θ̇1 term: printed `− [(X2 − X1) sin(φx1) cos(φy1) + (Z2 − Z1) sin(φy1)] θ̇1`;
/// the second difference must be `(Y2 − Y1)`. The rotating-damping velocity in Z is
/// `−(ω1 × Δ)_z = ω1y ΔX − ω1x ΔY`, and `ω1x = φ̇x1 + sin(φy1) θ̇1`, so the `sin(φy1) θ̇1` goes with
/// `ΔY`, like the `φ̇x1` of the same `ω1x` (printed correctly as `− (Y2 − Y1) φ̇x1`). A `ΔZ` term
/// cannot appear in the Z component of a cross product with `ΔX`.
pub const CORRECTION_EQ18_DY: Corrections = 1 << 0;

/// Eq. (19), the damping coefficient of `(φ̇x2 − φ̇x1)`: printed
/// `2{ca² cos²(φy1) + k_t b² [1 + sin²(φy1)]}`; it must be `c_t`, not `k_t` (the stiffness
/// coefficient of the first term, copied). A damper force proportional to a stiffness.
pub const CORRECTION_EQ19_CT: Corrections = 1 << 1;

/// Eq. (19), the `φ̇y1` term: printed `2(ca² − 2c_t b²) sin(φy1) cos(φy1) (φx1 − φx2) φ̇y1`; it
/// must be `2(ca² − c_t b²)`. With `Γ = 2(ca² + c_t b²)` (tilt) and `Γ_t = 4 c_t b²` (torsion),
/// the coefficient is `(Γ − Γ_t) sin cos`: the printed one has dropped the `c_t b²` of `Γ`.
pub const CORRECTION_EQ19_GAMMA: Corrections = 1 << 2;

/// Eq. (21), the last term: printed `− 4c_t b² cos(φy1) (φx2 − φx1) φ̇y1`; the sign must be `+`.
/// The torsional relative rate in body-1 axes is `σ̇z = Δθ̇ + sin(φy1) Δφ̇x + cos(φy1) φ̇y1 Δφx`
/// (the time derivative of `σz = Δθ + sin(φy1) Δφx`), so every term of eq. (21) has the sign of
/// `Γ_t σ̇z`. Eq. (19) as printed already uses `+ 4c_t b² sin cos φ̇y1 (φx2 − φx1)` for the same
/// `Γ_t sin(φy1) σ̇z` (its `− 2·(−2c_t b²)` part).
pub const CORRECTION_EQ21_SIGN: Corrections = 1 << 3;

/// Every correction.
pub const ALL_CORRECTIONS: Corrections =
    CORRECTION_EQ18_DY | CORRECTION_EQ19_CT | CORRECTION_EQ19_GAMMA | CORRECTION_EQ21_SIGN;

/// The parameters of eqs. (16)–(24): the Figure 3 springs (`k` at `z = ±a`, `k_t` at
/// `x, y = ±b`) and dampers (`c`, `c_t`, rotating with body 1).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Eqs16To24 {
    /// Stiffness `k` of the axial-position springs, N/m.
    pub k_n_m: f64,
    /// Stiffness `k_t` of the radial-position springs, N/m.
    pub kt_n_m: f64,
    /// Damping `c` beside each `k` spring, N s/m.
    pub c_n_s_m: f64,
    /// Damping `c_t` beside each `k_t` spring, N s/m.
    pub ct_n_s_m: f64,
    /// Distance `a` of the axial-position springs, m.
    pub a_m: f64,
    /// Distance `b` of the radial-position springs, m.
    pub b_m: f64,
}

/// Why a system is not a Figure-3 twin rotor (the only system eqs. (16)–(24) describe).
#[derive(Debug, Error, PartialEq)]
pub enum Eqs16To24Error {
    /// The system is not two bodies with coincident centres joined by a Figure-3 joint.
    #[error(
        "eqs. (16)-(24) as printed describe only the twin rotor of Figure 3 (two bodies with \
         coincident centres of mass, six springs and six dampers rotating with body 1 at \
         (0, 0, ±a), (±b, 0, 0), (0, ±b, 0)); this system is not one: {reason}"
    )]
    NotFigure3Twin {
        /// What does not match.
        reason: String,
    },
}

fn not_twin(reason: impl Into<String>) -> Eqs16To24Error {
    Eqs16To24Error::NotFigure3Twin {
        reason: reason.into(),
    }
}

/// The point both anchors of an element share (body 1 first, body 2 second), if they do.
fn shared_point(a: &Anchor, b: &Anchor) -> Option<Vector3<f64>> {
    match (a, b) {
        (Anchor::Body(ia, pa), Anchor::Body(ib, pb))
            if ia.index() == 0 && ib.index() == 1 && pa == pb =>
        {
            Some(*pa)
        }
        _ => None,
    }
}

/// The distance and position (0, 1: `(0, 0, ±a)`; 2–5: `(±b, 0, 0)`, `(0, ±b, 0)`) of a
/// Figure-3 point; `None` for any other point.
fn position_of(p: &Vector3<f64>) -> Option<(f64, usize)> {
    let nz: Vec<usize> = (0..3).filter(|&i| p[i] != 0.0).collect();
    match nz.as_slice() {
        [2] => Some((p.z.abs(), usize::from(p.z < 0.0))),
        [i] => Some((p[*i].abs(), 2 + 2 * i + usize::from(p[*i] < 0.0))),
        _ => None,
    }
}

impl Eqs16To24 {
    /// The parameters of a system that is the twin rotor of Figure 3 (two bodies, coincident
    /// centres, the six springs and six dampers of a Figure-3 joint at coincident points,
    /// dampers rotating with body 1), or why it is not.
    pub fn from_system(sys: &System) -> Result<Self, Eqs16To24Error> {
        if sys.n_bodies() != 2 {
            return Err(not_twin(format!("it has {} bodies", sys.n_bodies())));
        }
        if sys.rest_position(0) != sys.rest_position(1) {
            return Err(not_twin("the centres of mass do not coincide at rest"));
        }
        if sys.springs.len() != 6 || sys.dampers.len() != 6 {
            return Err(not_twin(format!(
                "it has {} springs and {} dampers",
                sys.springs.len(),
                sys.dampers.len()
            )));
        }
        // per position (top, bottom, +x, -x, +y, -y): (distance, stiffness) and (distance, c)
        let mut springs = [None; 6];
        let mut dampers = [None; 6];
        // the position slot and distance of an element joining anchors `a`, `b`
        let slot = |what: &str, name: &str, a: &Anchor, b: &Anchor| {
            let p = shared_point(a, b).ok_or_else(|| {
                not_twin(format!(
                    "{what} `{name}` does not join one point of body 1 to the same point of body 2"
                ))
            })?;
            position_of(&p).ok_or_else(|| not_twin(format!("{what} `{name}` is off the axes")))
        };
        for s in &sys.springs {
            let (dist, i) = slot("spring", &s.name, &s.a, &s.b)?;
            springs[i] = Some((dist, s.stiffness_n_m));
        }
        for d in &sys.dampers {
            if d.frame != DampingFrame::Body(crate::model::body::BodyId::from_index(0)) {
                return Err(not_twin(format!(
                    "damper `{}` does not rotate with body 1",
                    d.name
                )));
            }
            let (dist, i) = slot("damper", &d.name, &d.a, &d.b)?;
            dampers[i] = Some((dist, d.damping_n_s_m));
        }
        let same = |v: &[Option<(f64, f64)>], what: &str| -> Result<(f64, f64), Eqs16To24Error> {
            let first = v[0].ok_or_else(|| not_twin(format!("no {what} at a position")))?;
            for x in v {
                if *x != Some(first) {
                    return Err(not_twin(format!(
                        "the {what}s do not form a Figure-3 joint (positions or coefficients \
                         differ)"
                    )));
                }
            }
            Ok(first)
        };
        let (a, k) = same(&springs[..2], "axial spring")?;
        let (b, kt) = same(&springs[2..], "radial spring")?;
        let (ad, c) = same(&dampers[..2], "axial damper")?;
        let (bd, ct) = same(&dampers[2..], "radial damper")?;
        if ad != a || bd != b {
            return Err(not_twin("the dampers are not beside the springs"));
        }
        Ok(Self {
            k_n_m: k,
            kt_n_m: kt,
            c_n_s_m: c,
            ct_n_s_m: ct,
            a_m: a,
            b_m: b,
        })
    }

    /// The same joint with the dampers removed (`c = c_t = 0`).
    pub fn springs_only(&self) -> Self {
        Self {
            c_n_s_m: 0.0,
            ct_n_s_m: 0.0,
            ..*self
        }
    }

    /// Eqs. (16)–(24) with the corrections in `fix` applied: the generalized forces
    /// `[Q_X1, …, Q_θ1, Q_X2, …, Q_θ2]` for body-1 coordinates `q1`, rates `qd1`, and relative
    /// coordinates `dq = q2 − q1`, `dqd = q̇2 − q̇1`. Every printed term is written separately,
    /// with the printed text quoted above it.
    pub fn generalized_forces(
        &self,
        fix: Corrections,
        q1: &[f64; 6],
        qd1: &[f64; 6],
        dq: &[f64; 6],
        dqd: &[f64; 6],
    ) -> [f64; 12] {
        let on = |flag: Corrections| fix & flag != 0;
        let (k, kt, c, ct, a, b) = (
            self.k_n_m,
            self.kt_n_m,
            self.c_n_s_m,
            self.ct_n_s_m,
            self.a_m,
            self.b_m,
        );
        let (sx, cx) = q1[3].sin_cos(); // sin(φx1), cos(φx1)
        let (sy, cy) = q1[4].sin_cos(); // sin(φy1), cos(φy1)
        let (phix_d, phiy_d, theta_d) = (qd1[3], qd1[4], qd1[5]); // φ̇x1, φ̇y1, θ̇1
        let [dx, dy, dz, dphix, dphiy, dtheta] = *dq;
        let [dx_d, dy_d, dz_d, dphix_d, dphiy_d, dtheta_d] = *dqd;
        let (a2, b2) = (a * a, b * b);
        let kk = 4.0 * kt + 2.0 * k; // "(4k_t + 2k)"
        let cc = 4.0 * ct + 2.0 * c; // "(4c_t + 2c)"

        // ---- eq. (16), Q_X1
        // "(4k_t + 2k)(X_2 − X_1)"
        let e16_k = kk * dx;
        // "+ (4c_t + 2c){Ẋ_2 − Ẋ_1"
        let e16_rate = cc * dx_d;
        // "+ [(Y_2 − Y_1) sin(φ_x1) − (Z_2 − Z_1) cos(φ_x1)] φ̇_y1"
        let e16_phiy = cc * (dy * sx - dz * cx) * phiy_d;
        // "+ cos(φ_y1)[(Y_2 − Y_1) cos(φ_x1) + (Z_2 − Z_1) sin(φ_x1)] θ̇_1}"
        let e16_theta = cc * cy * (dy * cx + dz * sx) * theta_d;
        let q_x1 = e16_k + e16_rate + e16_phiy + e16_theta;

        // ---- eq. (17), Q_Y1
        // "(4k_t + 2k)(Y_2 − Y_1)"
        let e17_k = kk * dy;
        // "+ (4c_t + 2c){Ẏ_2 − Ẏ_1"
        let e17_rate = cc * dy_d;
        // "+ (Z_2 − Z_1) φ̇_x1"
        let e17_phix = cc * dz * phix_d;
        // "− (X_2 − X_1) sin(φ_x1) φ̇_y1"
        let e17_phiy = -cc * dx * sx * phiy_d;
        // "+ [−(X_2 − X_1) cos(φ_x1) cos(φ_y1)"
        let e17_theta_x = -cc * dx * cx * cy * theta_d;
        // "+ (Z_2 − Z_1) sin(φ_y1)] θ̇_1}"
        let e17_theta_z = cc * dz * sy * theta_d;
        let q_y1 = e17_k + e17_rate + e17_phix + e17_phiy + e17_theta_x + e17_theta_z;

        // ---- eq. (18), Q_Z1
        // "(4k_t + 2k)(Z_2 − Z_1)"
        let e18_k = kk * dz;
        // "+ (4c_t + 2c){Ż_2 − Ż_1"
        let e18_rate = cc * dz_d;
        // "− (Y_2 − Y_1) φ̇_x1"
        let e18_phix = -cc * dy * phix_d;
        // "+ (X_2 − X_1) cos(φ_x1) φ̇_y1"
        let e18_phiy = cc * dx * cx * phiy_d;
        // "− [(X_2 − X_1) sin(φ_x1) cos(φ_y1)"
        let e18_theta_x = -cc * dx * sx * cy * theta_d;
        // "+ (Z_2 − Z_1) sin(φ_y1)] θ̇_1}"  — CORRECTION_EQ18_DY: (Y_2 − Y_1)
        let e18_theta_2 = -cc * (if on(CORRECTION_EQ18_DY) { dy } else { dz }) * sy * theta_d;
        let q_z1 = e18_k + e18_rate + e18_phix + e18_phiy + e18_theta_x + e18_theta_2;

        // ---- eq. (19), Q_φx1
        // "2{ka² cos²(φ_y1) + k_t b²[1 + sin²(φ_y1)]}(φ_x2 − φ_x1)"
        let e19_k = 2.0 * (k * a2 * cy * cy + kt * b2 * (1.0 + sy * sy)) * dphix;
        // "+ 4k_t b² sin(φ_y1)(θ_2 − θ_1)"
        let e19_k_theta = 4.0 * kt * b2 * sy * dtheta;
        // "+ 2{ca² cos²(φ_y1) + k_t b²[1 + sin²(φ_y1)]}(φ̇_x2 − φ̇_x1)"  — CORRECTION_EQ19_CT: c_t
        let e19_coef = if on(CORRECTION_EQ19_CT) { ct } else { kt };
        let e19_rate = 2.0 * (c * a2 * cy * cy + e19_coef * b2 * (1.0 + sy * sy)) * dphix_d;
        // "+ 2(ca² − 2c_t b²) sin(φ_y1) cos(φ_y1)(φ_x1 − φ_x2) φ̇_y1"
        //   — CORRECTION_EQ19_GAMMA: 2(ca² − c_t b²)
        let e19_n = if on(CORRECTION_EQ19_GAMMA) { 1.0 } else { 2.0 };
        let e19_phiy = 2.0 * (c * a2 - e19_n * ct * b2) * sy * cy * (-dphix) * phiy_d;
        // "+ 4c_t b² sin(φ_y1)(θ̇_2 − θ̇_1)"
        let e19_theta_rate = 4.0 * ct * b2 * sy * dtheta_d;
        // "+ 2(ca² + c_t b²) cos(φ_y1)(φ_y2 − φ_y1) θ̇_1"
        let e19_theta = 2.0 * (c * a2 + ct * b2) * cy * dphiy * theta_d;
        let q_phix1 = e19_k + e19_k_theta + e19_rate + e19_phiy + e19_theta_rate + e19_theta;

        // ---- eq. (20), Q_φy1
        // "2(ka² + k_t b²)(φ_y2 − φ_y1)"
        let e20_k = 2.0 * (k * a2 + kt * b2) * dphiy;
        // "+ 2(ca² + c_t b²)(φ̇_y2 − φ̇_y1)"
        let e20_rate = 2.0 * (c * a2 + ct * b2) * dphiy_d;
        // "+ 2(ca² + c_t b²) cos(φ_y1)(φ_x1 − φ_x2) θ̇_1"
        let e20_theta = 2.0 * (c * a2 + ct * b2) * cy * (-dphix) * theta_d;
        let q_phiy1 = e20_k + e20_rate + e20_theta;

        // ---- eq. (21), Q_θ1
        // "4k_t b²(θ_2 − θ_1)"
        let e21_k = 4.0 * kt * b2 * dtheta;
        // "+ 4k_t b² sin(φ_y1)(φ_x2 − φ_x1)"
        let e21_k_phix = 4.0 * kt * b2 * sy * dphix;
        // "+ 4c_t b²(θ̇_2 − θ̇_1)"
        let e21_rate = 4.0 * ct * b2 * dtheta_d;
        // "+ 4c_t b² sin(φ_y1)(φ̇_x2 − φ̇_x1)"
        let e21_phix_rate = 4.0 * ct * b2 * sy * dphix_d;
        // "− 4c_t b² cos(φ_y1)(φ_x2 − φ_x1) φ̇_y1"  — CORRECTION_EQ21_SIGN: +
        let e21_sign = if on(CORRECTION_EQ21_SIGN) { 1.0 } else { -1.0 };
        let e21_phiy = e21_sign * 4.0 * ct * b2 * cy * dphix * phiy_d;
        let q_theta1 = e21_k + e21_k_phix + e21_rate + e21_phix_rate + e21_phiy;

        // ---- eqs. (22)–(24)
        // "Q_X2 = −Q_X1, Q_φX2 = −Q_φX1", "Q_Y2 = −Q_Y1, Q_φY2 = −Q_φY1", "Q_Z2 = −Q_Z1, Q_θ2 = −Q_θ1"
        [
            q_x1, q_y1, q_z1, q_phix1, q_phiy1, q_theta1, -q_x1, -q_y1, -q_z1, -q_phix1, -q_phiy1,
            -q_theta1,
        ]
    }
}

/// Eqs. (16)–(24) (with the corrections `fix`) integrated for a Figure-3 twin: the nonlinear
/// body motion of eq. (1) under the printed generalized forces. The dissipated work is that of
/// the forces that vanish with `c` and `c_t`.
#[derive(Debug)]
pub struct PaperEquations<'a> {
    /// The twin (its bodies; its elements enter through `eqs`).
    pub model: Model<'a>,
    /// The joint's parameters.
    pub eqs: Eqs16To24,
    /// The corrections applied.
    pub fix: Corrections,
    ws: RefCell<Workspace<f64>>,
}

impl<'a> PaperEquations<'a> {
    /// The equations for `sys` with corrections `fix` (the singularity guard of
    /// [`Model::new`]), or why `sys` is not a Figure-3 twin.
    pub fn new(sys: &'a System, fix: Corrections) -> Result<Self, Eqs16To24Error> {
        Ok(Self {
            model: Model::new(sys, Formulation::SemiLinearPaper),
            eqs: Eqs16To24::from_system(sys)?,
            fix,
            ws: RefCell::new(Workspace::new(2)),
        })
    }

    /// The generalized forces of the twin at state `y` (all elements, then springs only).
    pub fn forces(&self, y: &[f64]) -> ([f64; 12], [f64; 12]) {
        let six = |o: usize| -> [f64; 6] { std::array::from_fn(|i| y[o + i]) };
        let (q1, q2, qd1, qd2) = (six(0), six(6), six(12), six(18));
        let dq: [f64; 6] = std::array::from_fn(|i| q2[i] - q1[i]);
        let dqd: [f64; 6] = std::array::from_fn(|i| qd2[i] - qd1[i]);
        (
            self.eqs.generalized_forces(self.fix, &q1, &qd1, &dq, &dqd),
            self.eqs
                .springs_only()
                .generalized_forces(self.fix, &q1, &qd1, &dq, &dqd),
        )
    }
}

impl Dynamics for PaperEquations<'_> {
    fn dim(&self) -> usize {
        self.model.system.state_len()
    }
    fn rhs(&self, _t: f64, y: &[f64], dy: &mut [f64]) {
        let (all, springs) = self.forces(y);
        let power: f64 = (0..12).map(|i| -(all[i] - springs[i]) * y[12 + i]).sum();
        self.model.system.rhs_from_generalized_forces(
            y,
            &all,
            power,
            dy,
            &mut self.ws.borrow_mut(),
        );
    }
    fn check(&self, t: f64, y: &[f64]) -> Option<String> {
        self.model.check(t, y)
    }
}
