//! The single-rigid-body fixed rotor of section 2 (Figure 1, Table 1).
//!
//! An axisymmetric rigid rotor on two isotropic bearings, each a spring `k` and a non-rotating
//! damper `c` (A34–A36) joining the rotor points `(−ε, 0, a)`, `(−ε, 0, −b)` (rotor frame) to the
//! stator points `(0, 0, a)`, `(0, 0, −b)`. The rotor is not driven.
//!
//! Three models:
//! * **nonlinear**: eq. (1) with the exact element forces ([`crate::model::system::System`]);
//! * **linear**: eq. (2), small `X, Y, Z, φx, φy, ε`, arbitrary `θ`, constant spin;
//! * **linear-drag**: eq. (2) with the last equation replaced by eq. (3), `J_p θ̈ = −T_d(θ̇)`,
//!   where `T_d = P/θ̇` is the drag torque of the steady unbalance whirl at the current speed,
//!   `P = c θ̇² (|Z₀ − ε + a Φ₀|² + |Z₀ − ε − b Φ₀|²)` the power the bearing dampers dissipate.
//!   (The printed eq. (3) is garbled by the text conversion; this is the same quantity derived
//!   from the complex steady-state response, quadratic in `ε`.)
//!
//! Complex coordinates: `z = X + iY`, `φ = φy − iφx`. Eq. (2) becomes
//! `m z̈ + C11 ż + C12 φ̇ + K11 z + K12 φ = ε (K11 + iωC11) e^{iθ}` and
//! `J_t φ̈ − i J_p ω φ̇ + C21 ż + C22 φ̇ + K21 z + K22 φ = ε (K21 + iωC21) e^{iθ}`, with
//! `K = k [[2, a − b], [a − b, a² + b²]]`, `C = c [[2, a − b], [a − b, a² + b²]]`.

use crate::model::body::{BodyId, RigidBody};
use crate::model::element::{Anchor, Damper, DampingFrame, Spring};
use crate::model::system::System;
use crate::numerics::integrate::Dynamics;
use nalgebra::{Matrix2, Vector3};
use num_complex::Complex64 as C64;

/// Parameters of the section 2 rotor, SI units.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FixedRotor {
    /// Mass, kg.
    pub mass_kg: f64,
    /// Transversal moment of inertia, kg m².
    pub jt_kg_m2: f64,
    /// Polar moment of inertia, kg m².
    pub jp_kg_m2: f64,
    /// Distance of bearing A from the centre of mass along +z, m.
    pub a_m: f64,
    /// Distance of bearing B from the centre of mass along −z, m.
    pub b_m: f64,
    /// Stiffness of each bearing (isotropic, axial equal to radial), N/m.
    pub stiffness_n_m: f64,
    /// Damping of each bearing (non-rotating), N s/m.
    pub damping_n_s_m: f64,
    /// Static unbalance: eccentricity of the centre of mass, m.
    pub eccentricity_m: f64,
}

impl FixedRotor {
    /// An upper bound of the fastest motion of the rotor at spin `speed_rad_s`, rad/s: the
    /// bearings' natural frequencies and damping rates on the rotor alone, and twice the spin.
    pub fn fastest_rate_rad_s(&self, speed_rad_s: f64) -> f64 {
        let (k, c, m) = (
            2.0 * self.stiffness_n_m,
            2.0 * self.damping_n_s_m,
            self.mass_kg,
        );
        let r2 = self.a_m * self.a_m + self.b_m * self.b_m;
        let j = self.jt_kg_m2.min(self.jp_kg_m2);
        [
            (k / m).sqrt(),
            (k * r2 / j).sqrt(),
            c / m,
            c * r2 / j,
            2.0 * speed_rad_s.abs(),
        ]
        .into_iter()
        .fold(0.0, f64::max)
    }

    /// The rotor of section 2: m = 10 kg, J_t = 0.1, J_p = 0.15 kg m², a = 100 mm, b = 200 mm,
    /// k = 5×10⁶ N/m, c = 100 N s/m, with eccentricity `eps_m`.
    pub fn paper(eps_m: f64) -> Self {
        Self {
            mass_kg: 10.0,
            jt_kg_m2: 0.1,
            jp_kg_m2: 0.15,
            a_m: 0.1,
            b_m: 0.2,
            stiffness_n_m: 5e6,
            damping_n_s_m: 100.0,
            eccentricity_m: eps_m,
        }
    }

    /// The rotor as a [`System`] of one body and four elements.
    pub fn system(&self) -> System {
        let e = self.eccentricity_m;
        let mut s = System::default();
        s.bodies.push(RigidBody::axisymmetric(
            "rotor",
            self.mass_kg,
            self.jt_kg_m2,
            self.jp_kg_m2,
        ));
        for (name, z) in [("bearing_a", self.a_m), ("bearing_b", -self.b_m)] {
            let rotor = Anchor::Body(BodyId::from_index(0), Vector3::new(-e, 0.0, z));
            let stator = Anchor::Ground(Vector3::new(0.0, 0.0, z));
            s.springs.push(Spring {
                name: name.into(),
                a: rotor.clone(),
                b: stator.clone(),
                stiffness_n_m: self.stiffness_n_m,
            });
            s.dampers.push(Damper {
                name: name.into(),
                a: rotor,
                b: stator,
                damping_n_s_m: self.damping_n_s_m,
                frame: DampingFrame::Inertial,
            });
        }
        s
    }

    /// The 2×2 lateral stiffness matrix `K` of eq. (2), SI.
    pub(crate) fn k_matrix(&self) -> Matrix2<f64> {
        self.shape() * self.stiffness_n_m
    }

    /// The 2×2 lateral damping matrix `C` of eq. (2), SI.
    pub(crate) fn c_matrix(&self) -> Matrix2<f64> {
        self.shape() * self.damping_n_s_m
    }

    fn shape(&self) -> Matrix2<f64> {
        let (a, b) = (self.a_m, self.b_m);
        Matrix2::new(2.0, a - b, a - b, a * a + b * b)
    }

    /// Steady-state unbalance response at spin speed `omega`: complex amplitudes `(Z₀, Φ₀)` of
    /// `z = X + iY = Z₀ e^{iθ}` and `φ = φy − iφx = Φ₀ e^{iθ}`.
    pub fn steady_response(&self, omega: f64) -> (C64, C64) {
        let k = self.k_matrix();
        let c = self.c_matrix();
        let iw = C64::new(0.0, omega);
        let w2 = omega * omega;
        let a11 = -self.mass_kg * w2 + iw * c[(0, 0)] + k[(0, 0)];
        let a12 = iw * c[(0, 1)] + k[(0, 1)];
        let a21 = iw * c[(1, 0)] + k[(1, 0)];
        let a22 = (self.jp_kg_m2 - self.jt_kg_m2) * w2 + iw * c[(1, 1)] + k[(1, 1)];
        let e = self.eccentricity_m;
        let f1 = (k[(0, 0)] + iw * c[(0, 0)]) * e;
        let f2 = (k[(1, 0)] + iw * c[(1, 0)]) * e;
        let det = a11 * a22 - a12 * a21;
        ((f1 * a22 - a12 * f2) / det, (a11 * f2 - a21 * f1) / det)
    }

    /// Drag torque of the steady whirl at speed `omega` (eq. 3), N m.
    pub fn drag_torque(&self, omega: f64) -> f64 {
        if omega == 0.0 {
            return 0.0;
        }
        let (z0, p0) = self.steady_response(omega);
        let e = self.eccentricity_m;
        let ua = z0 - e + p0 * self.a_m;
        let ub = z0 - e - p0 * self.b_m;
        self.damping_n_s_m * omega * (ua.norm_sqr() + ub.norm_sqr())
    }

    /// State (system layout) on the steady whirl orbit at spin angle `theta`, speed `omega`.
    pub fn steady_state(&self, omega: f64, theta: f64) -> Vec<f64> {
        let (z0, p0) = self.steady_response(omega);
        let rot = C64::from_polar(1.0, theta);
        let z = z0 * rot;
        let zd = z * C64::new(0.0, omega);
        let p = p0 * rot;
        let pd = p * C64::new(0.0, omega);
        // φ = φy − iφx  ⇒  φy = Re φ, φx = −Im φ
        let mut y = vec![0.0; 13];
        y[0] = z.re;
        y[1] = z.im;
        y[3] = -p.im;
        y[4] = p.re;
        y[5] = theta;
        y[6] = zd.re;
        y[7] = zd.im;
        y[9] = -pd.im;
        y[10] = pd.re;
        y[11] = omega;
        y
    }

    /// Undamped whirl speeds at spin speed `omega` (complex coordinates; positive = forward),
    /// rad/s, lateral modes only: the roots λ of
    /// `det([K11 − mλ², K12], [K21, K22 − J_t λ² + J_p ω λ]) = 0`, sorted.
    pub fn undamped_whirl_speeds(&self, omega: f64) -> Vec<f64> {
        let k = self.k_matrix();
        let (m, jt, jp) = (self.mass_kg, self.jt_kg_m2, self.jp_kg_m2);
        // polynomial in λ: (K11 − mλ²)(K22 + Jpωλ − Jtλ²) − K12 K21
        let p = [
            m * jt,
            -m * jp * omega,
            -(k[(0, 0)] * jt + k[(1, 1)] * m),
            k[(0, 0)] * jp * omega,
            k[(0, 0)] * k[(1, 1)] - k[(0, 1)] * k[(1, 0)],
        ];
        let mut r: Vec<f64> = crate::numerics::linalg::poly_roots(&p)
            .into_iter()
            .filter(|z| z.im.abs() < 1e-6 * z.norm().max(1.0))
            .map(|z| z.re)
            .collect();
        r.sort_by(|a, b| a.total_cmp(b));
        r
    }

    /// Standstill natural frequencies: lateral (two) and axial, rad/s.
    pub fn standstill_frequencies(&self) -> (Vec<f64>, f64) {
        let mut lat: Vec<f64> = self
            .undamped_whirl_speeds(0.0)
            .into_iter()
            .filter(|l| *l > 0.0)
            .collect();
        lat.sort_by(|a, b| a.total_cmp(b));
        lat.dedup_by(|a, b| (*a - *b).abs() < 1e-9 * b.abs());
        let axial = (2.0 * self.stiffness_n_m / self.mass_kg).sqrt();
        (lat, axial)
    }

    /// Undamped critical speeds: spin speeds at which a forward whirl speed equals the spin speed
    /// (λ = ω): the positive roots of `det(K − ω² diag(m, J_t − J_p)) = 0`, rad/s.
    pub fn critical_speeds(&self) -> Vec<f64> {
        let k = self.k_matrix();
        let m1 = self.mass_kg;
        let m2 = self.jt_kg_m2 - self.jp_kg_m2;
        // (K11 − m1 x)(K22 − m2 x) − K12² = 0, x = ω²
        let qa = m1 * m2;
        let qb = -(k[(0, 0)] * m2 + k[(1, 1)] * m1);
        let qc = k[(0, 0)] * k[(1, 1)] - k[(0, 1)] * k[(1, 0)];
        let mut xs = Vec::new();
        if qa.abs() < 1e-300 {
            xs.push(-qc / qb);
        } else {
            let disc = qb * qb - 4.0 * qa * qc;
            if disc >= 0.0 {
                let sq = disc.sqrt();
                let q = -0.5 * (qb + qb.signum() * sq);
                xs.push(q / qa);
                xs.push(qc / q);
            }
        }
        let mut w: Vec<f64> = xs.into_iter().filter(|x| *x > 0.0).map(f64::sqrt).collect();
        w.sort_by(|a, b| a.total_cmp(b));
        w
    }

    /// Damped whirl speeds λ (λ = frequency + i decay rate) of the lateral modes at `omega`.
    pub fn whirl_speeds(&self, omega: f64) -> Vec<C64> {
        let k = self.k_matrix();
        let c = self.c_matrix();
        let (m, jt, jp) = (self.mass_kg, self.jt_kg_m2, self.jp_kg_m2);
        // z ∝ e^{st}: det([m s² + C11 s + K11, C12 s + K12], [C21 s + K21,
        //                 Jt s² + (C22 − i Jp ω) s + K22]) = 0
        let a = [
            C64::new(m, 0.0),
            C64::new(c[(0, 0)], 0.0),
            C64::new(k[(0, 0)], 0.0),
        ];
        let b = [
            C64::new(jt, 0.0),
            C64::new(c[(1, 1)], -jp * omega),
            C64::new(k[(1, 1)], 0.0),
        ];
        let cc = [C64::new(c[(0, 1)], 0.0), C64::new(k[(0, 1)], 0.0)];
        let poly = [
            a[0] * b[0],
            a[0] * b[1] + a[1] * b[0],
            a[0] * b[2] + a[1] * b[1] + a[2] * b[0] - cc[0] * cc[0],
            a[1] * b[2] + a[2] * b[1] - C64::new(2.0, 0.0) * cc[0] * cc[1],
            a[2] * b[2] - cc[1] * cc[1],
        ];
        let mut l: Vec<C64> = crate::numerics::linalg::poly_roots_c(&poly)
            .into_iter()
            .map(|s| C64::new(s.im, -s.re))
            .collect();
        l.sort_by(|x, y| x.re.total_cmp(&y.re));
        l
    }
}

/// The linearized fixed rotor (eq. 2), optionally with the drag of eq. (3), in the system's
/// state layout `[q(6), q̇(6), W]`.
#[derive(Clone, Debug)]
pub struct LinearFixedRotor {
    /// The rotor.
    pub rotor: FixedRotor,
    /// Whether the spin decays by the rotordynamic drag (eq. 3) or stays constant.
    pub drag: bool,
    k: Matrix2<f64>,
    c: Matrix2<f64>,
}

impl LinearFixedRotor {
    /// Eq. (2) (with `drag = false`) or eq. (2) + eq. (3) (with `drag = true`).
    pub fn new(rotor: FixedRotor, drag: bool) -> Self {
        let k = rotor.k_matrix();
        let c = rotor.c_matrix();
        Self { rotor, drag, k, c }
    }
}

impl Dynamics for LinearFixedRotor {
    fn dim(&self) -> usize {
        13
    }
    fn rhs(&self, _t: f64, y: &[f64], dy: &mut [f64]) {
        let r = &self.rotor;
        let (k, c) = (&self.k, &self.c);
        let e = r.eccentricity_m;
        let (x, yy, z, px, py, th) = (y[0], y[1], y[2], y[3], y[4], y[5]);
        let (xd, yd, zd, pxd, pyd, w) = (y[6], y[7], y[8], y[9], y[10], y[11]);
        let (s, co) = th.sin_cos();
        let ux = x - e * co;
        let uy = yy - e * s;
        let uxd = xd + e * w * s;
        let uyd = yd - e * w * co;
        dy[..6].copy_from_slice(&y[6..12]);
        dy[6] = -(c[(0, 0)] * uxd + c[(0, 1)] * pyd + k[(0, 0)] * ux + k[(0, 1)] * py) / r.mass_kg;
        dy[7] = -(c[(0, 0)] * uyd - c[(0, 1)] * pxd + k[(0, 0)] * uy - k[(0, 1)] * px) / r.mass_kg;
        dy[8] = -(c[(0, 0)] * zd + k[(0, 0)] * z) / r.mass_kg;
        dy[9] = -(r.jp_kg_m2 * w * pyd - c[(1, 0)] * uyd + c[(1, 1)] * pxd - k[(1, 0)] * uy
            + k[(1, 1)] * px)
            / r.jt_kg_m2;
        dy[10] = -(-r.jp_kg_m2 * w * pxd
            + c[(1, 0)] * uxd
            + c[(1, 1)] * pyd
            + k[(1, 0)] * ux
            + k[(1, 1)] * py)
            / r.jt_kg_m2;
        dy[11] = if self.drag {
            -r.drag_torque(w) / r.jp_kg_m2
        } else {
            0.0
        };
        // dissipated power: c |v|² at both bearings (linearized bearing-point velocities)
        let mut p = 0.0;
        for zb in [r.a_m, -r.b_m] {
            let vx = uxd + zb * pyd;
            let vy = uyd - zb * pxd;
            p += r.damping_n_s_m * (vx * vx + vy * vy + zd * zd);
        }
        dy[12] = p;
    }
}
