//! One system run in time in any of the models ([`Equations`]) side by side, with what each
//! run is measured by: the whirl frequency and the peak-to-peak tilt of body 1, and the drifts
//! of energy (with the dissipated work) and of angular momentum. `freerotor simulate` and the
//! paper's Figures 4–9 (`crate::reproduce::figures`) run through it.

use crate::analysis::linear::{LinearError, LinearSim};
use crate::model::system::{Equations, Formulation, Model, System};
use crate::numerics::integrate::{integrate, IntegrateError, SimOptions, Trajectory};
use crate::reference::eqs16_24::{Eqs16To24Error, PaperEquations, AS_PRINTED};
use thiserror::Error;

/// Errors of a model's run.
#[derive(Debug, Error)]
pub enum RunError {
    /// Integration failed.
    #[error(transparent)]
    Integrate(#[from] IntegrateError),
    /// The linearized model could not be built.
    #[error(transparent)]
    Linear(#[from] LinearError),
    /// Eqs. (16)–(24) as printed asked for a system they do not describe.
    #[error(transparent)]
    Eqs16To24(#[from] Eqs16To24Error),
    /// A model of the fixed rotor only asked of a system of bodies.
    #[error("the {0} model applies to the fixed rotor only")]
    FixedRotorOnly(&'static str),
}

/// One model's run with its measurements.
#[derive(Clone, Debug)]
pub struct ModelRun {
    /// Which model.
    pub kind: Equations,
    /// Its name ([`Equations::name`]).
    pub model: &'static str,
    /// The trajectory.
    pub traj: Trajectory,
    /// Measured whirl frequency of body 1, rad/s (positive: forward).
    pub whirl_rad_s: f64,
    /// Peak-to-peak amplitude of `φx` of body 1, rad.
    pub ptp_phi_x1_rad: f64,
    /// Relative drift of `T + U + W` over the run (not for the linear model).
    pub energy_drift: Option<f64>,
    /// Relative drift of the angular momentum vector about the centre of mass.
    pub momentum_drift: Option<f64>,
}

/// Whirl frequency of body `b` from the second half of a trajectory: least-squares slope of the
/// unwrapped phase of `φ − mean φ`, `φ = φy − iφx`.
pub fn whirl_frequency(traj: &Trajectory, b: usize) -> f64 {
    let n = traj.t.len();
    let from = n / 2;
    let (mut mr, mut mi) = (0.0, 0.0);
    for y in &traj.y[from..] {
        mr += y[6 * b + 4];
        mi -= y[6 * b + 3];
    }
    let cnt = (n - from) as f64;
    mr /= cnt;
    mi /= cnt;
    let mut phase = Vec::with_capacity(n - from);
    let mut prev: Option<f64> = None;
    let mut acc = 0.0;
    for y in &traj.y[from..] {
        let p = (-y[6 * b + 3] - mi).atan2(y[6 * b + 4] - mr);
        if let Some(q) = prev {
            let mut d = p - q;
            while d > std::f64::consts::PI {
                d -= 2.0 * std::f64::consts::PI;
            }
            while d < -std::f64::consts::PI {
                d += 2.0 * std::f64::consts::PI;
            }
            acc += d;
        }
        prev = Some(p);
        phase.push(acc);
    }
    let ts = &traj.t[from..];
    let tm = ts.iter().sum::<f64>() / cnt;
    let pm = phase.iter().sum::<f64>() / cnt;
    let (mut num, mut den) = (0.0, 0.0);
    for (t, p) in ts.iter().zip(&phase) {
        num += (t - tm) * (p - pm);
        den += (t - tm) * (t - tm);
    }
    num / den
}

fn drifts(sys: &System, form: Formulation, traj: &Trajectory) -> (f64, f64) {
    let d0 = sys.diagnostics(form, &traj.y[0]);
    let e0 = d0.total_j() + d0.dissipated_j;
    let h0 = nalgebra::Vector3::from(d0.momentum_cm);
    let (mut de, mut dh): (f64, f64) = (0.0, 0.0);
    for y in &traj.y {
        let d = sys.diagnostics(form, y);
        de = de.max(((d.total_j() + d.dissipated_j) - e0).abs() / e0.abs());
        dh = dh.max((nalgebra::Vector3::from(d.momentum_cm) - h0).norm() / h0.norm());
    }
    (de, dh)
}

/// Runs `sys` from `y0` in each of `models`. The linear model is linearized at the mean initial
/// spin speed.
pub fn run_models(
    sys: &System,
    y0: &[f64],
    opts: &SimOptions,
    phi_y_limit_rad: f64,
    models: &[Equations],
) -> Result<Vec<ModelRun>, RunError> {
    let nd = sys.n_dof();
    let omega =
        (0..sys.n_bodies()).map(|i| y0[nd + 6 * i + 5]).sum::<f64>() / sys.n_bodies() as f64;
    let mut out = Vec::new();
    for &kind in models {
        let traj = match kind {
            Equations::Formulation(f) => {
                let mut m = Model::new(sys, f);
                m.phi_y_limit_rad = phi_y_limit_rad;
                integrate(&m, 0.0, y0, opts)?
            }
            Equations::SemiLinearPaperAsPrinted => {
                let mut m = PaperEquations::new(sys, AS_PRINTED)?;
                m.model.phi_y_limit_rad = phi_y_limit_rad;
                integrate(&m, 0.0, y0, opts)?
            }
            Equations::Linear => integrate(&LinearSim::new(sys, omega)?, 0.0, y0, opts)?,
            Equations::LinearDrag => return Err(RunError::FixedRotorOnly(kind.name())),
        };
        let (e, h) = match kind.diagnostics_formulation() {
            Some(f) => {
                let (e, h) = drifts(sys, f, &traj);
                (Some(e), Some(h))
            }
            None => (None, None),
        };
        let phix: Vec<f64> = traj.y.iter().map(|y| y[3]).collect();
        let ptp = phix.iter().cloned().fold(f64::NEG_INFINITY, f64::max)
            - phix.iter().cloned().fold(f64::INFINITY, f64::min);
        out.push(ModelRun {
            kind,
            model: kind.name(),
            whirl_rad_s: whirl_frequency(&traj, 0),
            ptp_phi_x1_rad: ptp,
            energy_drift: e,
            momentum_drift: h,
            traj,
        });
    }
    Ok(out)
}
