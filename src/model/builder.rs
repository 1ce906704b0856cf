//! [`SystemBuilder`]: a [`System`] built in code, body by body and element by element, with
//! typed [`BodyId`]s and a check of the whole at [`SystemBuilder::build`].
//!
//! ```
//! use freerotor::model::builder::{Point, SystemBuilder};
//! use freerotor::model::joint::Figure3Joint;
//!
//! let mut b = SystemBuilder::new();
//! let rotor = b.axisymmetric_body("rotor", 20.0, 0.010, 0.015);
//! let stator = b.axisymmetric_body("stator", 20.0, 0.010, 0.014);
//! b.joint(rotor, stator, &Figure3Joint::isotropic(4e6, 0.25, 45.1, 68.0));
//! b.spring("tether", Point::body(rotor, [0.0, 0.0, 0.3]), Point::ground([0.0, 0.0, 0.3]), 10.0);
//! let sys = b.build().unwrap();
//! assert_eq!((sys.n_bodies(), sys.springs.len(), sys.dampers.len()), (2, 7, 6));
//! ```

use crate::model::body::{BodyId, RigidBody};
use crate::model::element::{Anchor, Damper, DampingFrame, Spring};
use crate::model::joint::{Figure3Joint, JointPosition};
use crate::model::system::System;
use nalgebra::Vector3;
use thiserror::Error;

/// Why a built system is not a valid model.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum ModelError {
    /// An element or damping frame names a body the system does not have.
    #[error("element `{element}` refers to {body}, but the system has {n_bodies} bodies")]
    UnknownBody {
        /// Element name.
        element: String,
        /// The body referred to.
        body: BodyId,
        /// Number of bodies in the system.
        n_bodies: usize,
    },
    /// A body's mass or a principal moment of inertia is not finite and positive.
    #[error("body `{body}` has a mass or moment of inertia that is not finite and positive")]
    BadInertia {
        /// Body name.
        body: String,
    },
    /// Two bodies have the same name (state names `<body>.<coordinate>` would clash).
    #[error("two bodies are named `{body}`")]
    DuplicateBody {
        /// Body name.
        body: String,
    },
    /// An element coefficient or point is not finite, or a coefficient is negative.
    #[error("element `{element}` has a coefficient or point that is not finite, or a negative coefficient")]
    BadElement {
        /// Element name.
        element: String,
    },
    /// Both ends of an element are on the ground or on the same body.
    #[error("element `{element}` joins {what}")]
    DegenerateElement {
        /// Element name.
        element: String,
        /// "the ground to the ground" or "a body to itself".
        what: String,
    },
}

/// One end of an element, as given to the builder: a point of a body (body axes, m) or of the
/// ground (inertial axes, m).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Point(Option<BodyId>, Vector3<f64>);

impl Point {
    /// The point `p_m` (body axes, m) of `body`.
    pub fn body(body: BodyId, p_m: [f64; 3]) -> Self {
        Self(Some(body), Vector3::from(p_m))
    }
    /// The point `p_m` (inertial axes, m) of the ground.
    pub fn ground(p_m: [f64; 3]) -> Self {
        Self(None, Vector3::from(p_m))
    }
    fn anchor(self) -> Anchor {
        match self.0 {
            Some(b) => Anchor::Body(b, self.1),
            None => Anchor::Ground(self.1),
        }
    }
}

/// Builds a [`System`]: bodies (each returns its [`BodyId`]), springs, dampers and Figure-3
/// joints, then [`SystemBuilder::build`] checks the whole.
#[derive(Clone, Debug, Default)]
pub struct SystemBuilder {
    sys: System,
    any_rest: bool,
}

impl SystemBuilder {
    /// An empty system.
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds a body with its centre of mass at the origin in the reference state.
    pub fn body(&mut self, body: RigidBody) -> BodyId {
        self.push_body(body, [0.0; 3])
    }

    /// Adds a body with its centre of mass at `rest_position_m` (inertial, m) in the reference
    /// state of the linear model (see [`System::rest_positions_m`]).
    pub fn body_at(&mut self, body: RigidBody, rest_position_m: [f64; 3]) -> BodyId {
        self.any_rest = true;
        self.push_body(body, rest_position_m)
    }

    fn push_body(&mut self, body: RigidBody, rest_position_m: [f64; 3]) -> BodyId {
        let id = BodyId::from_index(self.sys.bodies.len());
        self.sys.bodies.push(body);
        self.sys
            .rest_positions_m
            .push(Vector3::from(rest_position_m));
        id
    }

    /// Adds an axisymmetric body (mass kg, transversal and polar moments kg m²) at the origin.
    pub fn axisymmetric_body(
        &mut self,
        name: &str,
        mass_kg: f64,
        jt_kg_m2: f64,
        jp_kg_m2: f64,
    ) -> BodyId {
        self.body(RigidBody::axisymmetric(name, mass_kg, jt_kg_m2, jp_kg_m2))
    }

    /// Adds a zero-rest-length isotropic spring of stiffness `stiffness_n_m` (N/m) between `a`
    /// and `b`.
    pub fn spring(&mut self, name: &str, a: Point, b: Point, stiffness_n_m: f64) -> &mut Self {
        self.sys.springs.push(Spring {
            name: name.into(),
            a: a.anchor(),
            b: b.anchor(),
            stiffness_n_m,
        });
        self
    }

    /// Adds a linear viscous damper of coefficient `damping_n_s_m` (N s/m) between `a` and `b`,
    /// dissipating in `frame`.
    pub fn damper(
        &mut self,
        name: &str,
        a: Point,
        b: Point,
        damping_n_s_m: f64,
        frame: DampingFrame,
    ) -> &mut Self {
        self.sys.dampers.push(Damper {
            name: name.into(),
            a: a.anchor(),
            b: b.anchor(),
            damping_n_s_m,
            frame,
        });
        self
    }

    /// Adds a Figure-3 joint between `lower` and `upper` at their common centre of mass (the
    /// twin rotor): elements named `axial_top`, `axial_bottom`, `radial_px`, `radial_mx`,
    /// `radial_py`, `radial_my` (spring and damper alike).
    pub fn joint(&mut self, lower: BodyId, upper: BodyId, joint: &Figure3Joint) -> &mut Self {
        self.joint_at_points(lower, [0.0; 3], upper, [0.0; 3], joint, |pos| {
            let n = twin_name(pos);
            (n.to_string(), n.to_string())
        })
    }

    /// Adds a Figure-3 joint whose interface is the point `lower_point_m` of `lower` and
    /// `upper_point_m` of `upper` (body axes, m), with element names from `names`.
    pub fn joint_at_points(
        &mut self,
        lower: BodyId,
        lower_point_m: [f64; 3],
        upper: BodyId,
        upper_point_m: [f64; 3],
        joint: &Figure3Joint,
        names: impl FnMut(JointPosition) -> (String, String),
    ) -> &mut Self {
        joint.add_to(
            &mut self.sys,
            (lower, Vector3::from(lower_point_m)),
            (upper, Vector3::from(upper_point_m)),
            names,
        );
        self
    }

    /// The bodies added so far.
    pub fn bodies(&self) -> &[RigidBody] {
        &self.sys.bodies
    }

    /// Checks the system and returns it: every element refers to bodies of this system, joins
    /// two distinct ends, and has finite points and non-negative finite coefficients; every body
    /// has a finite positive mass and moments and a name of its own.
    pub fn build(self) -> Result<System, ModelError> {
        let sys = self.build_unchecked();
        sys.validate()?;
        Ok(sys)
    }

    /// The system without the checks (the reference systems, whose data are checked by tests).
    pub(crate) fn build_unchecked(self) -> System {
        let mut sys = self.sys;
        if !self.any_rest {
            sys.rest_positions_m.clear();
        }
        sys
    }
}

/// Element names of the twin rotor's joint.
fn twin_name(pos: JointPosition) -> &'static str {
    match pos {
        JointPosition::AxialTop => "axial_top",
        JointPosition::AxialBottom => "axial_bottom",
        JointPosition::RadialPlusX => "radial_px",
        JointPosition::RadialMinusX => "radial_mx",
        JointPosition::RadialPlusY => "radial_py",
        JointPosition::RadialMinusY => "radial_my",
    }
}

impl System {
    /// The checks of [`SystemBuilder::build`], for a system assembled by hand.
    pub(crate) fn validate(&self) -> Result<(), ModelError> {
        let n = self.bodies.len();
        for (i, b) in self.bodies.iter().enumerate() {
            let ok = b.mass_kg.is_finite()
                && b.mass_kg > 0.0
                && b.inertia_kg_m2.iter().all(|j| j.is_finite() && *j > 0.0);
            if !ok {
                return Err(ModelError::BadInertia {
                    body: b.name.clone(),
                });
            }
            if self.bodies[..i].iter().any(|o| o.name == b.name) {
                return Err(ModelError::DuplicateBody {
                    body: b.name.clone(),
                });
            }
        }
        let check = |name: &str,
                     a: &Anchor,
                     b: &Anchor,
                     coef: f64,
                     frame: Option<DampingFrame>|
         -> Result<(), ModelError> {
            let frame_body = match frame {
                Some(DampingFrame::Body(f)) => Some(f),
                _ => None,
            };
            for body in [a.body(), b.body(), frame_body].into_iter().flatten() {
                if body.index() >= n {
                    return Err(ModelError::UnknownBody {
                        element: name.into(),
                        body,
                        n_bodies: n,
                    });
                }
            }
            let finite = a
                .point()
                .iter()
                .chain(b.point().iter())
                .all(|v| v.is_finite());
            if !finite || !coef.is_finite() || coef < 0.0 {
                return Err(ModelError::BadElement {
                    element: name.into(),
                });
            }
            let what = match (a.body(), b.body()) {
                (None, None) => Some("the ground to the ground"),
                (Some(x), Some(y)) if x == y => Some("a body to itself"),
                _ => None,
            };
            match what {
                Some(w) => Err(ModelError::DegenerateElement {
                    element: name.into(),
                    what: w.into(),
                }),
                None => Ok(()),
            }
        };
        for s in &self.springs {
            check(&s.name, &s.a, &s.b, s.stiffness_n_m, None)?;
        }
        for d in &self.dampers {
            check(&d.name, &d.a, &d.b, d.damping_n_s_m, Some(d.frame))?;
        }
        Ok(())
    }

    /// The body with id `id`, if this system has it.
    pub fn body(&self, id: BodyId) -> Option<&RigidBody> {
        self.bodies.get(id.index())
    }

    /// The id of the body named `name`.
    pub fn body_id(&self, name: &str) -> Option<BodyId> {
        self.body_index(name).map(BodyId::from_index)
    }

    /// The ids of all bodies, in state order.
    pub fn body_ids(&self) -> impl Iterator<Item = BodyId> + '_ {
        (0..self.bodies.len()).map(BodyId::from_index)
    }
}
