//! The Figure-3 joint: six isotropic springs and six dampers at `(0, 0, ±a)`, `(±b, 0, 0)`,
//! `(0, ±b, 0)` about an interface point, the connection of the paper's twin rotor (section 3)
//! and of every joint of a chain.
//!
//! The axial-position springs have stiffness `k` and their dampers `c`; the radial-position
//! springs `k_t` and dampers `c_t`. Each spring joins the same point (interface frame) of the two
//! bodies, so the joint is unstretched when their interface points coincide.

use crate::model::body::BodyId;
use crate::model::element::{Anchor, Damper, DampingFrame, Spring};
use crate::model::system::System;
use nalgebra::Vector3;

/// The six positions of a Figure-3 joint, in the order the elements are added.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum JointPosition {
    /// `(0, 0, +a)`: spring `k`, damper `c`.
    AxialTop,
    /// `(0, 0, −a)`: spring `k`, damper `c`.
    AxialBottom,
    /// `(+b, 0, 0)`: spring `k_t`, damper `c_t`.
    RadialPlusX,
    /// `(−b, 0, 0)`: spring `k_t`, damper `c_t`.
    RadialMinusX,
    /// `(0, +b, 0)`: spring `k_t`, damper `c_t`.
    RadialPlusY,
    /// `(0, −b, 0)`: spring `k_t`, damper `c_t`.
    RadialMinusY,
}

impl JointPosition {
    /// All six, in the order the elements are added.
    pub const ALL: [JointPosition; 6] = [
        JointPosition::AxialTop,
        JointPosition::AxialBottom,
        JointPosition::RadialPlusX,
        JointPosition::RadialMinusX,
        JointPosition::RadialPlusY,
        JointPosition::RadialMinusY,
    ];

    /// Whether this is an axial position (`k`, `c`) rather than a radial one (`k_t`, `c_t`).
    pub(crate) fn is_axial(self) -> bool {
        matches!(self, JointPosition::AxialTop | JointPosition::AxialBottom)
    }

    /// The names of the elements at this position in a chain joint (config files): spring
    /// `k_top`, `k_bottom`, `kt_x+`, `kt_x-`, `kt_y+`, `kt_y-`; damper with `c` for the first `k`.
    pub fn spring_suffix(self) -> &'static str {
        match self {
            JointPosition::AxialTop => "k_top",
            JointPosition::AxialBottom => "k_bottom",
            JointPosition::RadialPlusX => "kt_x+",
            JointPosition::RadialMinusX => "kt_x-",
            JointPosition::RadialPlusY => "kt_y+",
            JointPosition::RadialMinusY => "kt_y-",
        }
    }
}

/// Where the dampers of a joint dissipate.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum JointFrame {
    /// Rotating with the lower body (the first of the pair).
    #[default]
    Lower,
    /// Rotating with the upper body (the second of the pair).
    Upper,
    /// Non-rotating.
    Inertial,
}

/// A Figure-3 joint: stiffnesses, distances, damping coefficients and damping frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Figure3Joint {
    /// Stiffness `k` of the two axial-position springs, N/m.
    pub k_n_m: f64,
    /// Stiffness `k_t` of the four radial-position springs, N/m.
    pub kt_n_m: f64,
    /// Distance `a` of the axial-position springs from the interface point, m.
    pub a_m: f64,
    /// Distance `b` of the radial-position springs from the interface point, m.
    pub b_m: f64,
    /// Damping `c` beside each `k` spring, N s/m.
    pub c_n_s_m: f64,
    /// Damping `c_t` beside each `k_t` spring, N s/m.
    pub ct_n_s_m: f64,
    /// Where the dampers dissipate.
    pub frame: JointFrame,
}

impl Figure3Joint {
    /// A joint with `k = k_t`, `a = b` and `c`, `c_t` (dampers rotating with the lower body), the
    /// layout of the paper's Table 2.
    pub fn isotropic(k_n_m: f64, distance_m: f64, c_n_s_m: f64, ct_n_s_m: f64) -> Self {
        Self {
            k_n_m,
            kt_n_m: k_n_m,
            a_m: distance_m,
            b_m: distance_m,
            c_n_s_m,
            ct_n_s_m,
            frame: JointFrame::Lower,
        }
    }

    /// The point of `pos` relative to the interface point, interface (= body) axes, m.
    pub fn offset(&self, pos: JointPosition) -> Vector3<f64> {
        let (a, b) = (self.a_m, self.b_m);
        match pos {
            JointPosition::AxialTop => Vector3::new(0.0, 0.0, a),
            JointPosition::AxialBottom => Vector3::new(0.0, 0.0, -a),
            JointPosition::RadialPlusX => Vector3::new(b, 0.0, 0.0),
            JointPosition::RadialMinusX => Vector3::new(-b, 0.0, 0.0),
            JointPosition::RadialPlusY => Vector3::new(0.0, b, 0.0),
            JointPosition::RadialMinusY => Vector3::new(0.0, -b, 0.0),
        }
    }

    /// Stiffness (N/m) and damping (N s/m) of the elements at `pos`.
    pub fn coefficients(&self, pos: JointPosition) -> (f64, f64) {
        if pos.is_axial() {
            (self.k_n_m, self.c_n_s_m)
        } else {
            (self.kt_n_m, self.ct_n_s_m)
        }
    }

    /// Adds the six springs and six dampers of this joint to `sys` between `lower` and `upper`,
    /// whose interface points are `lower_point_m` and `upper_point_m` (body axes, m). `names`
    /// gives the (spring, damper) names at each position.
    pub fn add_to(
        &self,
        sys: &mut System,
        (lower, lower_point_m): (BodyId, Vector3<f64>),
        (upper, upper_point_m): (BodyId, Vector3<f64>),
        mut names: impl FnMut(JointPosition) -> (String, String),
    ) {
        let frame = match self.frame {
            JointFrame::Lower => DampingFrame::Body(lower),
            JointFrame::Upper => DampingFrame::Body(upper),
            JointFrame::Inertial => DampingFrame::Inertial,
        };
        for pos in JointPosition::ALL {
            let p = self.offset(pos);
            let (k, c) = self.coefficients(pos);
            let (spring, damper) = names(pos);
            let (a, b) = (
                Anchor::Body(lower, p + lower_point_m),
                Anchor::Body(upper, p + upper_point_m),
            );
            sys.springs.push(Spring {
                name: spring,
                a: a.clone(),
                b: b.clone(),
                stiffness_n_m: k,
            });
            sys.dampers.push(Damper {
                name: damper,
                a,
                b,
                damping_n_s_m: c,
                frame,
            });
        }
    }

    /// [`Figure3Joint::add_to`] at the interface height `z_m` on the spin axis (inertial, the
    /// bodies at their rest positions), with the chain names `<lower>-<upper>.k_top`, …,
    /// `<lower>-<upper>.c_top`, ….
    pub(crate) fn add_at_height(&self, sys: &mut System, lower: BodyId, upper: BodyId, z_m: f64) {
        let lever = |b: BodyId| Vector3::new(0.0, 0.0, z_m - sys.rest_position(b.index()).z);
        let (la, lb) = (lever(lower), lever(upper));
        let tag = format!(
            "{}-{}",
            sys.bodies[lower.index()].name,
            sys.bodies[upper.index()].name
        );
        self.add_to(sys, (lower, la), (upper, lb), |pos| {
            let name = pos.spring_suffix();
            (
                format!("{tag}.{name}"),
                format!("{tag}.{}", name.replacen('k', "c", 1)),
            )
        });
    }
}
