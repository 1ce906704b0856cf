//! Time integration: Dormand–Prince 8(5,3) with step-size control and dense output.
//!
//! The integrator is `ode_solvers::Dop853` (Hairer's DOP853: an embedded explicit Runge–Kutta
//! pair of order 8 with a 5th/3rd-order error estimate and 7th-order dense output), sampled at a
//! fixed interval through its dense output. Models implement [`Dynamics`]; the integrator does not
//! own the model's state, and a model can stop a run (for example near the coordinate
//! singularity at |φy| = 90°) through [`Dynamics::check`].

use nalgebra::DVector;
use std::cell::RefCell;
use thiserror::Error;

/// A first-order system `ẏ = f(t, y)`.
pub trait Dynamics {
    /// Length of the state.
    fn dim(&self) -> usize;
    /// Writes `f(t, y)` into `dy`.
    fn rhs(&self, t: f64, y: &[f64], dy: &mut [f64]);
    /// Called after every accepted step; returning `Some` stops the run with that reason.
    fn check(&self, _t: f64, _y: &[f64]) -> Option<String> {
        None
    }
}

/// Integration settings.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SimOptions {
    /// Simulated time, s.
    pub duration_s: f64,
    /// Output sampling interval, s.
    pub sample_dt_s: f64,
    /// Relative tolerance of the local error.
    pub rtol: f64,
    /// Absolute tolerance of the local error.
    pub atol: f64,
    /// Step budget.
    pub max_steps: u32,
}

impl Default for SimOptions {
    fn default() -> Self {
        Self {
            duration_s: 1.0,
            sample_dt_s: 1e-4,
            rtol: 1e-9,
            atol: 1e-12,
            max_steps: 50_000_000,
        }
    }
}

/// Integration failures.
#[derive(Debug, Error)]
pub enum IntegrateError {
    /// The integrator could not continue.
    #[error("integration failed: {0}")]
    Solver(String),
    /// Non-finite value in the state.
    #[error("the state became non-finite at t = {t_s} s")]
    NonFinite {
        /// Time, s.
        t_s: f64,
    },
}

/// Sampled trajectory.
#[derive(Clone, Debug, Default)]
pub struct Trajectory {
    /// Sample times, s.
    pub t: Vec<f64>,
    /// States at the sample times.
    pub y: Vec<Vec<f64>>,
    /// Right-hand-side evaluations.
    pub n_eval: u64,
    /// Accepted steps.
    pub n_accepted: u64,
    /// Rejected steps.
    pub n_rejected: u64,
    /// Why the run stopped early, if it did (time, message).
    pub stopped: Option<(f64, String)>,
}

impl Trajectory {
    /// The last state.
    pub fn last(&self) -> &[f64] {
        self.y.last().map(|v| v.as_slice()).unwrap_or(&[])
    }
    /// One state component over time.
    pub fn series(&self, i: usize) -> Vec<f64> {
        self.y.iter().map(|v| v[i]).collect()
    }
}

struct Adapter<'a, D: Dynamics> {
    model: &'a D,
    stop: &'a RefCell<Option<(f64, String)>>,
    bad: &'a RefCell<Option<f64>>,
}

impl<D: Dynamics> ode_solvers::System<f64, DVector<f64>> for Adapter<'_, D> {
    fn system(&self, t: f64, y: &DVector<f64>, dy: &mut DVector<f64>) {
        self.model.rhs(t, y.as_slice(), dy.as_mut_slice());
    }
    fn solout(&mut self, t: f64, y: &DVector<f64>, _dy: &DVector<f64>) -> bool {
        if y.iter().any(|v| !v.is_finite()) {
            *self.bad.borrow_mut() = Some(t);
            return true;
        }
        if let Some(msg) = self.model.check(t, y.as_slice()) {
            *self.stop.borrow_mut() = Some((t, msg));
            return true;
        }
        false
    }
}

/// A DOP853 solver with freerotor's step-size control (Hairer's defaults: safety 0.9, step
/// ratio between 0.333 and 6, no PI term, the whole span as largest step), used by
/// [`integrate`] (the closed loop's hold segments use the same coefficients and step control in
/// `control/dop853.rs`). `h0 = 0` lets the solver choose the first step.
#[allow(clippy::too_many_arguments)]
pub(crate) fn dop853<F: ode_solvers::System<f64, DVector<f64>>>(
    f: F,
    (t0, t1): (f64, f64),
    dx: f64,
    y0: &[f64],
    (rtol, atol): (f64, f64),
    h0: f64,
    max_steps: u32,
    out: ode_solvers::dop_shared::OutputType,
) -> ode_solvers::Dop853<f64, DVector<f64>, F> {
    ode_solvers::Dop853::from_param(
        f,
        t0,
        t1,
        dx,
        DVector::from_column_slice(y0),
        rtol,
        atol,
        0.9,
        0.0,
        0.333,
        6.0,
        (t1 - t0).abs(),
        h0,
        max_steps,
        u32::MAX,
        out,
    )
}

/// Integrates `model` from `y0` at `t0` over `opts.duration_s`, sampled every `opts.sample_dt_s`.
pub fn integrate<D: Dynamics>(
    model: &D,
    t0: f64,
    y0: &[f64],
    opts: &SimOptions,
) -> Result<Trajectory, IntegrateError> {
    let stop_cell = RefCell::new(None);
    let bad_cell = RefCell::new(None);
    let ad = Adapter {
        model,
        stop: &stop_cell,
        bad: &bad_cell,
    };
    // Integrate half a sample past the end so that every requested sample, the last included,
    // comes from the interior dense output (ode_solvers' end-point sample reuses the previous
    // step's interpolant and is wrong); samples past `t_end` are dropped below.
    let n_samples = (opts.duration_s / opts.sample_dt_s + 1e-9).floor() as usize;
    let t_stop = t0 + (n_samples as f64 + 0.5) * opts.sample_dt_s;
    let mut solver = dop853(
        ad,
        (t0, t_stop),
        opts.sample_dt_s,
        y0,
        (opts.rtol, opts.atol),
        0.0,
        opts.max_steps,
        ode_solvers::dop_shared::OutputType::Dense,
    );
    let stats = solver
        .integrate()
        .map_err(|e| IntegrateError::Solver(e.to_string()))?;
    let (t, y) = solver.results().get();
    let mut traj = Trajectory {
        t: t.clone(),
        y: y.iter().map(|v| v.as_slice().to_vec()).collect(),
        n_eval: stats.num_eval as u64,
        n_accepted: stats.accepted_steps as u64,
        n_rejected: stats.rejected_steps as u64,
        stopped: None,
    };
    // solout sees the state after dense output of the step was pushed; drop samples past a stop.
    drop(solver);
    let (bad, stop) = (bad_cell.into_inner(), stop_cell.into_inner());
    let last_t = t0 + n_samples as f64 * opts.sample_dt_s;
    while traj.t.len() > 1 && *traj.t.last().unwrap() > last_t + 1e-9 * opts.sample_dt_s {
        traj.t.pop();
        traj.y.pop();
    }
    if let Some(tb) = bad {
        return Err(IntegrateError::NonFinite { t_s: tb });
    }
    if let Some((ts, msg)) = stop {
        while traj.t.len() > 1 && *traj.t.last().unwrap() > ts + 1e-12 {
            traj.t.pop();
            traj.y.pop();
        }
        traj.stopped = Some((ts, msg));
    }
    Ok(traj)
}

/// A system in one formulation is integrated as it is: its right-hand side with the constant
/// external wrenches, and the guard against the coordinate singularity at |φy| = 90°.
impl Dynamics for crate::model::system::Model<'_> {
    fn dim(&self) -> usize {
        self.system.state_len()
    }
    fn rhs(&self, _t: f64, y: &[f64], dy: &mut [f64]) {
        let ext = if self.external.is_empty() {
            None
        } else {
            Some(self.external.as_slice())
        };
        self.system
            .rhs(self.form, y, dy, ext, &mut self.ws.borrow_mut());
    }
    fn check(&self, t: f64, y: &[f64]) -> Option<String> {
        for (i, b) in self.system.bodies.iter().enumerate() {
            let phi_y = y[6 * i + 4];
            if phi_y.abs() >= self.phi_y_limit_rad {
                return Some(format!(
                    "coordinate singularity: body `{}` reached |phi_y| = {:.3} deg at t = {:.6} s \
                     (limit {:.3} deg; the angles of Appendix A are singular at 90 deg)",
                    b.name,
                    phi_y.abs().to_degrees(),
                    t,
                    self.phi_y_limit_rad.to_degrees()
                ));
            }
        }
        None
    }
}
