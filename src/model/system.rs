//! A system of rigid bodies joined by springs and dampers, and its right-hand sides.
//!
//! The state vector of a system of `n` bodies is `y = [q (6n), q̇ (6n), W]`: the generalized
//! coordinates of every body (see [`crate::model::body`]), their rates, and the work `W` dissipated by
//! the dampers since the start (so that `T + U + W` is an invariant of every run).

use crate::model::body::{Kinematics, RigidBody, COORD_NAMES};
use crate::model::element::{Anchor, Damper, Spring, Wrenches};
use crate::model::scalar::Scalar;
use nalgebra::Vector3;

/// Which equations of motion to evaluate.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Formulation {
    /// Appendix A in full: large displacements and rotations, spin free to vary.
    Nonlinear,
    /// Nonlinear body motion, elements linear in the frame-invariant relative coordinates
    /// `δ = R_a (X_b − X_a)`, `s = vee(skew(R_a R_bᵀ))` (freerotor's semi-linearization;
    /// conserves angular momentum exactly).
    SemiLinear,
    /// Nonlinear body motion, each element's generalized forces expanded to first order in the
    /// differences of the generalized coordinates `Δq = q_b − q_a`, `Δq̇ = q̇_b − q̇_a` about body
    /// `a`'s state: the paper's semi-linearization, eqs. (16)–(24) for the twin rotor (see
    /// [`crate::model::element`]). Angular momentum is conserved to first order only.
    SemiLinearPaper,
}

impl Formulation {
    /// All formulations.
    pub const ALL: [Formulation; 3] = [
        Formulation::Nonlinear,
        Formulation::SemiLinear,
        Formulation::SemiLinearPaper,
    ];

    /// The name on the command line and in outputs (`nonlinear`, `semi-linear`,
    /// `semi-linear-paper`).
    pub fn name(self) -> &'static str {
        match self {
            Formulation::Nonlinear => "nonlinear",
            Formulation::SemiLinear => "semi-linear",
            Formulation::SemiLinearPaper => "semi-linear-paper",
        }
    }
}

/// Which equations a run integrates (`--model` on the command line): the nonlinear body motion
/// in one [`Formulation`], or a model that is not a formulation of it: eqs. (16)–(24) exactly as
/// printed, the linearized model, the fixed rotor's eq. (2) with the drag of eq. (3).
///
/// ```
/// use freerotor::model::system::{Equations, Formulation};
///
/// let e = Equations::from_name("semi-linear").unwrap();
/// assert_eq!(e, Equations::Formulation(Formulation::SemiLinear));
/// assert_eq!(e.formulation(), Some(Formulation::SemiLinear));
/// assert_eq!(Equations::Linear.formulation(), None);
/// assert!(Equations::ALL.iter().all(|e| Equations::from_name(e.name()) == Some(*e)));
/// ```
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Equations {
    /// The nonlinear body motion with the elements in a formulation ([`Model`]).
    Formulation(Formulation),
    /// Eqs. (16)–(24) exactly as printed, misprints kept (the twin rotor of Figure 3 only;
    /// `crate::reference::eqs16_24::PaperEquations`).
    SemiLinearPaperAsPrinted,
    /// Small motion about steady spin at constant spin (`crate::analysis::linear::LinearSim`;
    /// eq. (2) for the fixed rotor).
    Linear,
    /// Eq. (2) with the rotordynamic drag of eq. (3): the spin decays (the fixed rotor only).
    LinearDrag,
}

impl Equations {
    /// All models, in the order of the command line's list.
    pub const ALL: [Equations; 6] = [
        Equations::Formulation(Formulation::Nonlinear),
        Equations::Formulation(Formulation::SemiLinear),
        Equations::Formulation(Formulation::SemiLinearPaper),
        Equations::SemiLinearPaperAsPrinted,
        Equations::Linear,
        Equations::LinearDrag,
    ];

    /// The name on the command line, in file names and in summaries ([`Formulation::name`],
    /// `semi-linear-paper-as-printed`, `linear`, `linear-drag`).
    pub fn name(self) -> &'static str {
        match self {
            Equations::Formulation(f) => f.name(),
            Equations::SemiLinearPaperAsPrinted => "semi-linear-paper-as-printed",
            Equations::Linear => "linear",
            Equations::LinearDrag => "linear-drag",
        }
    }

    /// The model of a name ([`Equations::name`]).
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|e| e.name() == name)
    }

    /// What the model is, in one line (the command line's help of its name).
    pub fn description(self) -> &'static str {
        match self {
            Equations::Formulation(Formulation::Nonlinear) => {
                "Appendix A in full (eq. 1 with the exact element forces)"
            }
            Equations::Formulation(Formulation::SemiLinear) => {
                "freerotor's semi-linearization: nonlinear body motion, elements linear in \
                 frame-invariant relative coordinates (conserves angular momentum exactly; bodies \
                 only)"
            }
            Equations::Formulation(Formulation::SemiLinearPaper) => {
                "The paper's semi-linearization (eqs. 16-24 as corrected, derived for any element \
                 between two bodies): element forces first order in the coordinate differences \
                 q_b - q_a about body a's state (angular momentum conserved to first order only; \
                 two or more bodies)"
            }
            Equations::SemiLinearPaperAsPrinted => {
                "Eqs. (16)-(24) exactly as printed, misprints kept (the twin rotor of Figure 3 only)"
            }
            Equations::Linear => {
                "Small motion about steady spin, constant spin (eq. 2 for the fixed rotor)"
            }
            Equations::LinearDrag => {
                "Eq. (2) with the rotordynamic drag of eq. (3): the spin decays (fixed rotor only)"
            }
        }
    }

    /// The formulation of the nonlinear body motion; `None` for the other models.
    pub fn formulation(self) -> Option<Formulation> {
        match self {
            Equations::Formulation(f) => Some(f),
            _ => None,
        }
    }

    /// The formulation whose energies and angular momentum describe a run of this model
    /// ([`System::diagnostics`]; eqs. (16)–(24) as printed: the paper's potential); `None` for
    /// the linear models.
    pub fn diagnostics_formulation(self) -> Option<Formulation> {
        match self {
            Equations::Formulation(f) => Some(f),
            Equations::SemiLinearPaperAsPrinted => Some(Formulation::SemiLinearPaper),
            Equations::Linear | Equations::LinearDrag => None,
        }
    }
}

/// The models as the values of the command line's `--model`.
#[cfg(feature = "cli")]
impl clap::ValueEnum for Equations {
    fn value_variants<'a>() -> &'a [Self] {
        &Self::ALL
    }

    fn to_possible_value(&self) -> Option<clap::builder::PossibleValue> {
        Some(clap::builder::PossibleValue::new(self.name()).help(self.description()))
    }
}

/// Bodies and connection elements: the one description every model is a view of.
#[derive(Clone, Debug, Default)]
pub struct System {
    /// The rigid bodies.
    pub bodies: Vec<RigidBody>,
    /// The springs.
    pub springs: Vec<Spring>,
    /// The dampers.
    pub dampers: Vec<Damper>,
    /// Positions of the centres of mass in the undeflected reference state, m, inertial (one per
    /// body; empty means all at the origin). The linearized model is built about this state
    /// spinning about the Z axis; bodies of a chain sit at different heights along it.
    pub rest_positions_m: Vec<Vector3<f64>>,
}

/// Scratch space of one right-hand-side evaluation (allocated once per run).
#[derive(Clone, Debug)]
pub struct Workspace<T: Scalar> {
    kin: Vec<Kinematics<T>>,
    wrench: Wrenches<T>,
}

impl<T: Scalar> Workspace<T> {
    /// Workspace for `n` bodies.
    pub fn new(n: usize) -> Self {
        let z = [T::re(0.0); 6];
        Self {
            kin: vec![Kinematics::new(&z, &z); n],
            wrench: Wrenches::zeros(n),
        }
    }
}

/// External wrench on one body: force (inertial) and torque about the centre of mass (inertial).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ExternalWrench {
    /// Force, N, inertial axes.
    pub force_n: Vector3<f64>,
    /// Torque about the centre of mass, N m, inertial axes.
    pub torque_n_m: Vector3<f64>,
}

impl System {
    /// An upper bound of the fastest motion of the system at state `y`, rad/s: per body, the
    /// translational and angular natural frequencies of its elements on it alone
    /// (`√(Σk/m)`, `√(Σk|r|²/J_min)`), the rates its dampers impose (`Σc/m`, `Σc|r|²/J_min`),
    /// twice its angular rates (nutation of an oblate body is at most twice the spin) and its
    /// translational rates over the element lever arms. What a time run costs follows from it
    /// ([`crate::numerics::budget`]).
    pub fn fastest_rate_rad_s(&self, y: &[f64]) -> f64 {
        let nb = self.n_bodies();
        let (mut k, mut kr, mut c, mut cr) =
            (vec![0.0; nb], vec![0.0; nb], vec![0.0; nb], vec![0.0; nb]);
        let mut add = |a: &Anchor, stiff: f64, damp: f64| {
            if let Anchor::Body(b, p) = a {
                let i = b.index();
                k[i] += stiff;
                kr[i] += stiff * p.norm_squared();
                c[i] += damp;
                cr[i] += damp * p.norm_squared();
            }
        };
        for s in &self.springs {
            add(&s.a, s.stiffness_n_m, 0.0);
            add(&s.b, s.stiffness_n_m, 0.0);
        }
        for d in &self.dampers {
            add(&d.a, 0.0, d.damping_n_s_m);
            add(&d.b, 0.0, d.damping_n_s_m);
        }
        let nd = self.n_dof();
        let mut w: f64 = 0.0;
        for (i, b) in self.bodies.iter().enumerate() {
            let j = b
                .inertia_kg_m2
                .iter()
                .cloned()
                .fold(f64::INFINITY, f64::min);
            let m = b.mass_kg;
            w = w
                .max((k[i] / m).sqrt())
                .max((kr[i] / j).sqrt())
                .max(c[i] / m)
                .max(cr[i] / j);
            if y.len() >= nd + 6 * i + 6 {
                for r in &y[nd + 6 * i + 3..nd + 6 * i + 6] {
                    w = w.max(2.0 * r.abs());
                }
            }
        }
        w
    }

    /// Reference position of body `i` (see [`System::rest_positions_m`]).
    pub fn rest_position(&self, i: usize) -> Vector3<f64> {
        self.rest_positions_m
            .get(i)
            .copied()
            .unwrap_or_else(Vector3::zeros)
    }

    /// Number of bodies.
    pub fn n_bodies(&self) -> usize {
        self.bodies.len()
    }
    /// Number of generalized coordinates (6 per body).
    pub fn n_dof(&self) -> usize {
        6 * self.bodies.len()
    }
    /// Length of the state vector (`2 n_dof + 1`).
    pub fn state_len(&self) -> usize {
        2 * self.n_dof() + 1
    }
    /// Index of a body by name.
    pub(crate) fn body_index(&self, name: &str) -> Option<usize> {
        self.bodies.iter().position(|b| b.name == name)
    }
    /// Whether any element is attached to the ground.
    pub fn is_grounded(&self) -> bool {
        self.springs
            .iter()
            .any(|s| s.a.body().is_none() || s.b.body().is_none())
            || self
                .dampers
                .iter()
                .any(|s| s.a.body().is_none() || s.b.body().is_none())
    }

    /// CSV column names of the state (`t` excluded): `<body>.<coord>`, then rates, then `W`.
    pub fn state_names(&self) -> Vec<String> {
        let mut v = Vec::with_capacity(self.state_len());
        for b in &self.bodies {
            for c in COORD_NAMES {
                v.push(format!("{}.{}", b.name, c));
            }
        }
        for b in &self.bodies {
            for c in COORD_NAMES {
                v.push(format!("{}.{}_dot", b.name, c));
            }
        }
        v.push("dissipated_work".into());
        v
    }

    /// Fills the kinematics of every body from `y`.
    #[inline]
    fn kinematics<T: Scalar>(&self, y: &[T], ws: &mut Workspace<T>) {
        let nd = self.n_dof();
        for i in 0..self.bodies.len() {
            ws.kin[i] = Kinematics::new(&y[6 * i..6 * i + 6], &y[nd + 6 * i..nd + 6 * i + 6]);
        }
    }

    /// Element wrenches at the current kinematics; returns the dissipated power.
    #[inline]
    fn element_wrenches<T: Scalar>(&self, form: Formulation, ws: &mut Workspace<T>) -> T {
        ws.wrench.clear();
        self.add_elements(form, &ws.kin, &mut ws.wrench, true, true)
    }

    /// Adds the wrenches of the springs (if `springs`) and dampers (if `dampers`) in
    /// formulation `form` to `w`; returns the dampers' dissipated power.
    #[inline]
    fn add_elements<T: Scalar>(
        &self,
        form: Formulation,
        kin: &[Kinematics<T>],
        w: &mut Wrenches<T>,
        springs: bool,
        dampers: bool,
    ) -> T {
        let mut power = T::re(0.0);
        let rest = self.rest_positions_m.as_slice();
        for s in self.springs.iter().filter(|_| springs) {
            match form {
                Formulation::Nonlinear => s.add_exact(kin, w),
                Formulation::SemiLinear => s.add_semi(kin, w),
                Formulation::SemiLinearPaper => s.add_paper(kin, rest, w),
            }
        }
        for d in self.dampers.iter().filter(|_| dampers) {
            power += match form {
                Formulation::Nonlinear => d.add_exact(kin, w),
                Formulation::SemiLinear => d.add_semi(kin, w),
                Formulation::SemiLinearPaper => d.add_paper(kin, rest, w),
            };
        }
        power
    }

    /// The right-hand side `dy = f(y)`, with optional external wrenches per body.
    #[inline]
    pub fn rhs<T: Scalar>(
        &self,
        form: Formulation,
        y: &[T],
        dy: &mut [T],
        ext: Option<&[ExternalWrench]>,
        ws: &mut Workspace<T>,
    ) {
        self.kinematics(y, ws);
        self.rhs_at_kinematics(form, y, dy, ext, ws);
    }

    /// [`System::rhs`] with the external wrenches computed by `external` from the kinematics of
    /// `y` (it receives `ext` zeroed), so that the kinematics are evaluated once per call.
    pub(crate) fn rhs_with_external<F>(
        &self,
        form: Formulation,
        y: &[f64],
        dy: &mut [f64],
        ext: &mut [ExternalWrench],
        ws: &mut Workspace<f64>,
        external: F,
    ) where
        F: FnOnce(&[Kinematics<f64>], &mut [ExternalWrench]),
    {
        self.kinematics(y, ws);
        ext.iter_mut().for_each(|e| *e = ExternalWrench::default());
        external(&ws.kin, ext);
        self.rhs_at_kinematics(form, y, dy, Some(ext), ws);
    }

    /// The right-hand side once `ws` holds the kinematics of `y`.
    #[inline]
    fn rhs_at_kinematics<T: Scalar>(
        &self,
        form: Formulation,
        y: &[T],
        dy: &mut [T],
        ext: Option<&[ExternalWrench]>,
        ws: &mut Workspace<T>,
    ) {
        let nd = self.n_dof();
        let power = self.element_wrenches(form, ws);
        if let Some(ext) = ext {
            for (i, e) in ext.iter().enumerate() {
                ws.wrench.force[i] += crate::model::scalar::vre(&e.force_n);
                ws.wrench.torque[i] += crate::model::scalar::vre(&e.torque_n_m);
            }
        }
        dy[..nd].copy_from_slice(&y[nd..2 * nd]);
        for (i, b) in self.bodies.iter().enumerate() {
            let q = &y[6 * i..6 * i + 6];
            let qd = &y[nd + 6 * i..nd + 6 * i + 6];
            b.accelerations(
                q,
                qd,
                &ws.kin[i],
                &ws.wrench.force[i],
                &ws.wrench.torque[i],
                &mut dy[nd + 6 * i..nd + 6 * i + 6],
            );
        }
        dy[2 * nd] = power;
    }

    /// The right-hand side of the bodies under given generalized forces `q_gen` (length
    /// `n_dof`, the system's own elements ignored), with `power` as the rate of the dissipated
    /// work: for equations whose forces are written in generalized coordinates, such as
    /// eqs. (16)–(24) as printed.
    pub(crate) fn rhs_from_generalized_forces(
        &self,
        y: &[f64],
        q_gen: &[f64],
        power: f64,
        dy: &mut [f64],
        ws: &mut Workspace<f64>,
    ) {
        self.kinematics(y, ws);
        let nd = self.n_dof();
        dy[..nd].copy_from_slice(&y[nd..2 * nd]);
        for (i, b) in self.bodies.iter().enumerate() {
            let g = &q_gen[6 * i..6 * i + 6];
            let force = Vector3::new(g[0], g[1], g[2]);
            let torque = ws.kin[i].torque_from_generalized(&Vector3::new(g[3], g[4], g[5]));
            b.accelerations(
                &y[6 * i..6 * i + 6],
                &y[nd + 6 * i..nd + 6 * i + 6],
                &ws.kin[i],
                &force,
                &torque,
                &mut dy[nd + 6 * i..nd + 6 * i + 6],
            );
        }
        dy[2 * nd] = power;
    }

    /// Generalized forces of the elements, `Q` (length `n_dof`), at coordinates `q`, rates `qd`.
    pub fn generalized_forces<T: Scalar>(
        &self,
        form: Formulation,
        q: &[T],
        qd: &[T],
        springs: bool,
        dampers: bool,
    ) -> Vec<T> {
        let n = self.bodies.len();
        let kin: Vec<Kinematics<T>> = (0..n)
            .map(|i| Kinematics::new(&q[6 * i..6 * i + 6], &qd[6 * i..6 * i + 6]))
            .collect();
        let mut w = Wrenches::zeros(n);
        self.add_elements(form, &kin, &mut w, springs, dampers);
        let mut out = Vec::with_capacity(6 * n);
        for (i, k) in kin.iter().enumerate() {
            out.extend_from_slice(&crate::model::body::generalized_from_wrench(
                k,
                &w.force[i],
                &w.torque[i],
            ));
        }
        out
    }

    /// Energies at state `y`: (kinetic, potential) in J, for the given formulation.
    pub fn energies(&self, form: Formulation, y: &[f64]) -> (f64, f64) {
        let mut ws = Workspace::<f64>::new(self.bodies.len());
        self.kinematics(y, &mut ws);
        let t: f64 = self
            .bodies
            .iter()
            .zip(&ws.kin)
            .map(|(b, k)| b.kinetic_energy(k))
            .sum();
        let u: f64 = self
            .springs
            .iter()
            .map(|s| match form {
                Formulation::Nonlinear => s.energy(&ws.kin),
                Formulation::SemiLinear => s.energy_semi(&ws.kin),
                Formulation::SemiLinearPaper => s.energy_paper(&ws.kin, &self.rest_positions_m),
            })
            .sum();
        (t, u)
    }

    /// Total angular momentum about the inertial origin, kg m²/s.
    pub(crate) fn angular_momentum(&self, y: &[f64]) -> Vector3<f64> {
        let mut ws = Workspace::<f64>::new(self.bodies.len());
        self.kinematics(y, &mut ws);
        self.bodies
            .iter()
            .zip(&ws.kin)
            .map(|(b, k)| b.angular_momentum(k))
            .sum()
    }

    /// Angular momentum about the system's centre of mass, kg m²/s.
    pub fn angular_momentum_cm(&self, y: &[f64]) -> Vector3<f64> {
        let nd = self.n_dof();
        let mut mtot = 0.0;
        let mut rc = Vector3::zeros();
        let mut vc = Vector3::zeros();
        for (i, b) in self.bodies.iter().enumerate() {
            mtot += b.mass_kg;
            rc += b.mass_kg * Vector3::new(y[6 * i], y[6 * i + 1], y[6 * i + 2]);
            vc += b.mass_kg * Vector3::new(y[nd + 6 * i], y[nd + 6 * i + 1], y[nd + 6 * i + 2]);
        }
        rc /= mtot;
        vc /= mtot;
        self.angular_momentum(y) - mtot * rc.cross(&vc)
    }
}

/// A [`System`] in one formulation, as a [`crate::numerics::integrate::Dynamics`] to integrate.
#[derive(Debug)]
pub struct Model<'a> {
    /// The system.
    pub system: &'a System,
    /// Nonlinear or semi-linearized.
    pub form: Formulation,
    /// Runs stop when any |φy| exceeds this, rad (the coordinates are singular at 90°).
    pub phi_y_limit_rad: f64,
    /// Constant external wrenches per body (empty: none).
    pub external: Vec<ExternalWrench>,
    pub(crate) ws: std::cell::RefCell<Workspace<f64>>,
}

impl<'a> Model<'a> {
    /// The system in formulation `form`, with the default singularity guard of 85°.
    pub fn new(system: &'a System, form: Formulation) -> Self {
        Self {
            system,
            form,
            phi_y_limit_rad: 85f64.to_radians(),
            external: Vec::new(),
            ws: std::cell::RefCell::new(Workspace::new(system.n_bodies())),
        }
    }
}

/// Invariants and energies of one state.
#[derive(Clone, Copy, Debug, serde::Serialize)]
pub struct Diagnostics {
    /// Kinetic energy, J.
    pub kinetic_j: f64,
    /// Potential energy, J.
    pub potential_j: f64,
    /// Work dissipated since the start, J.
    pub dissipated_j: f64,
    /// Angular momentum about the centre of mass, kg m²/s, inertial axes.
    pub momentum_cm: [f64; 3],
}

impl Diagnostics {
    /// Total energy `T + U`, J.
    pub fn total_j(&self) -> f64 {
        self.kinetic_j + self.potential_j
    }
}

impl System {
    /// Energies, dissipated work and angular momentum at state `y` (formulation `form` decides
    /// the potential: exact or semi-linearized).
    pub fn diagnostics(&self, form: Formulation, y: &[f64]) -> Diagnostics {
        let (t, u) = self.energies(form, y);
        let h = self.angular_momentum_cm(y);
        Diagnostics {
            kinetic_j: t,
            potential_j: u,
            dissipated_j: y[2 * self.n_dof()],
            momentum_cm: [h.x, h.y, h.z],
        }
    }
}
