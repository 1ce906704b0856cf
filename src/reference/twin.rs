//! The twin-rigid-bodies free rotor of section 3 (Table 2, Figure 3), as a reference model.
//!
//! Two axisymmetric bodies with coincident centres of mass joined by six zero-rest-length
//! isotropic springs at coincident points (Figure 3): stiffness `k` at `(0, 0, ±a)` and `k_t` at
//! `(±b, 0, 0)`, `(0, ±b, 0)`, each with a damper beside it (`c` beside `k`, `c_t` beside `k_t`)
//! rotating with body 1. Shared by tests, benchmarks and the built-in studies; the files
//! `config/twin_case*.toml` describe the same systems.

use crate::model::body::BodyId;
use crate::model::builder::SystemBuilder;
use crate::model::joint::Figure3Joint;
use crate::model::state::Coord;
use crate::model::system::System;

/// Table 2 data of one case.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TwinData {
    /// Mass of each body, kg.
    pub mass_kg: f64,
    /// Polar moments of body 1 and body 2, kg m².
    pub jp_kg_m2: [f64; 2],
    /// Transversal moments of body 1 and body 2, kg m².
    pub jt_kg_m2: [f64; 2],
    /// Distance a = b of the springs from the centre, m.
    pub a_m: f64,
    /// Stiffness k = k_t, N/m.
    pub k_n_m: f64,
    /// Damping c of the axial-position dampers, N s/m.
    pub c_n_s_m: f64,
    /// Damping c_t of the radial-position dampers, N s/m.
    pub ct_n_s_m: f64,
}

/// Table 2, cases 1 to 4, as printed.
pub const TABLE2: [TwinData; 4] = [
    TwinData {
        mass_kg: 20.0,
        jp_kg_m2: [0.015, 0.014],
        jt_kg_m2: [0.010, 0.010],
        a_m: 0.25,
        k_n_m: 4e6,
        c_n_s_m: 45.1,
        ct_n_s_m: 68.0,
    },
    TwinData {
        mass_kg: 20.0,
        jp_kg_m2: [0.015, 0.014],
        jt_kg_m2: [0.010, 0.010],
        a_m: 0.25,
        k_n_m: 2000.0,
        c_n_s_m: 1.01,
        ct_n_s_m: 1.52,
    },
    TwinData {
        mass_kg: 20.0,
        jp_kg_m2: [0.010, 0.010],
        jt_kg_m2: [0.015, 0.014],
        a_m: 0.25,
        k_n_m: 4e6,
        c_n_s_m: 79.5,
        ct_n_s_m: 56.6,
    },
    TwinData {
        mass_kg: 20.0,
        jp_kg_m2: [0.010, 0.010],
        jt_kg_m2: [0.015, 0.014],
        a_m: 0.25,
        k_n_m: 4000.0,
        c_n_s_m: 2.51,
        ct_n_s_m: 1.79,
    },
];

/// Initial conditions of section 3.2 for case `n` (1-based): `φy1 = 0.12`, `φy2 = 0.08` rad,
/// `φ̇x1 = φ̇x2` = −145 (case 1), −142.5 (case 2), −69 rad/s (cases 3, 4), `θ̇ = 1000` rad/s.
pub fn paper_initial_state(n: usize) -> Vec<f64> {
    let phix_dot = match n {
        1 => -145.0,
        2 => -142.5,
        _ => -69.0,
    };
    initial_state(0.12, 0.08, phix_dot, 1000.0)
}

/// A twin-body state with the given tilts, common tilt rate about X and spin.
pub fn initial_state(phi_y1: f64, phi_y2: f64, phix_dot: f64, spin: f64) -> Vec<f64> {
    let sys = TABLE2[0].system();
    let [b1, b2] = [BodyId::from_index(0), BodyId::from_index(1)];
    let mut y = sys.initial_state();
    y.set(b1, Coord::PhiY, phi_y1).set(b2, Coord::PhiY, phi_y2);
    for b in [b1, b2] {
        y.set(b, Coord::PhiXDot, phix_dot)
            .set(b, Coord::ThetaDot, spin);
    }
    y.into_vec()
}

impl TwinData {
    /// The Figure-3 joint of these data: `k = k_t`, `a = b`, dampers rotating with body 1.
    pub fn joint(&self) -> Figure3Joint {
        Figure3Joint::isotropic(self.k_n_m, self.a_m, self.c_n_s_m, self.ct_n_s_m)
    }

    /// The system of Figure 3 with these data.
    pub fn system(&self) -> System {
        let mut b = SystemBuilder::new();
        let ids = [0, 1].map(|i| {
            b.axisymmetric_body(
                &format!("body{}", i + 1),
                self.mass_kg,
                self.jt_kg_m2[i],
                self.jp_kg_m2[i],
            )
        });
        b.joint(ids[0], ids[1], &self.joint());
        b.build_unchecked()
    }
}

impl TwinData {
    /// The same rotor with the damping coefficients re-derived from the paper's design rule
    /// (section 3.2: damping ratio ζ = 0.1 of the rotational flexural and torsional vibrations
    /// at standstill): `c_t = 2ζ J_p,red ω_nt / (4 b²)` with `ω_nt = sqrt(4 k_t b² / J_p,red)`,
    /// then `c` from `Γ = 2(c a² + c_t b²) = 2ζ J_t,red λ_n`, `λ_n = sqrt(χ / J_t,red)`.
    /// Table 2 prints these values rounded to three digits.
    pub fn with_design_damping(&self, zeta: f64) -> Self {
        let red = |a: [f64; 2]| a[0] * a[1] / (a[0] + a[1]);
        let (jp, jt) = (red(self.jp_kg_m2), red(self.jt_kg_m2));
        let (a, b, k) = (self.a_m, self.a_m, self.k_n_m);
        let wnt = (4.0 * k * b * b / jp).sqrt();
        let ct = 2.0 * zeta * jp * wnt / (4.0 * b * b);
        let chi = 2.0 * (k * a * a + k * b * b);
        let gamma = 2.0 * zeta * jt * (chi / jt).sqrt();
        let c = (gamma / 2.0 - ct * b * b) / (a * a);
        Self {
            c_n_s_m: c,
            ct_n_s_m: ct,
            ..*self
        }
    }
}

/// The system of Table 2 case `n` (1-based).
pub fn paper_case(n: usize) -> System {
    TABLE2[n - 1].system()
}
