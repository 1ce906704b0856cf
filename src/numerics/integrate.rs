//! Time integration of the open-loop runs: Dormand–Prince 8(5,3) with step-size control,
//! sampled on a fixed grid through its dense output.
//!
//! The integrator is freerotor's own allocation-free DOP853 (`numerics/dop853.rs`, Hairer's
//! DOP853: an embedded explicit Runge–Kutta pair of order 8 with a 5th/3rd-order error
//! estimate and the 7th-order continuous extension `contd8`), the one that also integrates the
//! closed loop's hold segments. Models implement [`Dynamics`]; the integrator does not own the
//! model's state, and a model can stop a run (for example near the coordinate singularity at
//! |φy| = 90°) through [`Dynamics::check`]. Failures are [`IntegrateError`]s: a non-finite
//! state, the step budget of [`SimOptions::max_steps`], a step-size underflow.

use crate::numerics::dop853::{solve, Dense, Observer, Workspace};

pub use crate::numerics::dop853::IntegrateError;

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
    /// Called with the time after every accepted step; returning `false` stops the run there
    /// (as a stop condition does: the samples up to then are kept). For progress bars and
    /// Ctrl-C.
    #[serde(skip)]
    pub progress: Progress,
}

/// An optional progress callback of a run ([`SimOptions::progress`]).
#[derive(Clone, Default)]
pub struct Progress(pub Option<std::sync::Arc<dyn Fn(f64) -> bool + Send + Sync>>);

impl std::fmt::Debug for Progress {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(if self.0.is_some() {
            "Progress(callback)"
        } else {
            "Progress(none)"
        })
    }
}

/// Progress callbacks do not change what a run computes: any two compare equal.
impl PartialEq for Progress {
    fn eq(&self, _: &Self) -> bool {
        true
    }
}

impl Default for SimOptions {
    fn default() -> Self {
        Self {
            duration_s: 1.0,
            sample_dt_s: 1e-4,
            rtol: 1e-9,
            atol: 1e-12,
            max_steps: 50_000_000,
            progress: Progress::default(),
        }
    }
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

    /// Every `stride`-th sample (the first and the last always kept): the trajectory written at a
    /// coarser interval. The counters and the stop are kept.
    pub fn every(&self, stride: usize) -> Trajectory {
        let stride = stride.max(1);
        let n = self.t.len();
        let keep = |i: usize| i % stride == 0 || i + 1 == n;
        Trajectory {
            t: (0..n).filter(|&i| keep(i)).map(|i| self.t[i]).collect(),
            y: (0..n)
                .filter(|&i| keep(i))
                .map(|i| self.y[i].clone())
                .collect(),
            n_eval: self.n_eval,
            n_accepted: self.n_accepted,
            n_rejected: self.n_rejected,
            stopped: self.stopped.clone(),
        }
    }
}

/// The sample grid `t0 + k·dt`, `k = 0..=k_last`, filled from the accepted steps: a sample
/// inside a step from the dense output, a sample at a step's end from the step's state.
struct Grid {
    t0: f64,
    dt: f64,
    k_next: usize,
    k_last: usize,
    t: Vec<f64>,
    /// The sampled states, one after the other (`dim` numbers each).
    y: Vec<f64>,
}

impl Grid {
    fn instant(&self, k: usize) -> f64 {
        self.t0 + k as f64 * self.dt
    }
}

impl Observer for Grid {
    const ACTIVE: bool = true;
    fn wants_dense(&self, _t_old: f64, t_new: f64) -> bool {
        self.k_next <= self.k_last && self.instant(self.k_next) < t_new
    }
    fn accepted(&mut self, t_new: f64, y_new: &[f64], dense: Option<&Dense<'_>>) {
        while self.k_next <= self.k_last {
            let ts = self.instant(self.k_next);
            if ts > t_new {
                break;
            }
            let at = self.y.len();
            if ts == t_new {
                self.y.extend_from_slice(y_new);
            } else if let Some(d) = dense {
                self.y.resize(at + y_new.len(), 0.0);
                d.eval(ts, &mut self.y[at..]);
            } else {
                // not reached: `wants_dense` asked for the dense output of this step
                break;
            }
            self.t.push(ts);
            self.k_next += 1;
        }
    }
}

/// Integrates `model` from `y0` at `t0` over `opts.duration_s`, sampled at `t0 + k·dt`
/// (`dt = opts.sample_dt_s`, `k = 0, 1, …, ⌊duration / dt⌋`, each instant computed from `k`,
/// never accumulated). The run integrates to the last sample instant and ends exactly there,
/// so the last sample is the integrator's state, not an interpolant; the samples in between
/// come from the 7th-order dense output. A stop requested by [`Dynamics::check`] keeps the
/// samples up to the stopping step's end.
pub fn integrate<D: Dynamics>(
    model: &D,
    t0: f64,
    y0: &[f64],
    opts: &SimOptions,
) -> Result<Trajectory, IntegrateError> {
    let dt = opts.sample_dt_s;
    if !(dt > 0.0 && dt.is_finite() && opts.duration_s.is_finite()) {
        return Err(IntegrateError::Solver(format!(
            "the sample interval ({dt} s) must be positive and the duration ({} s) finite",
            opts.duration_s
        )));
    }
    let n = y0.len();
    let k_last = (opts.duration_s / dt + 1e-9).floor().max(0.0) as usize;
    let mut grid = Grid {
        t0,
        dt,
        k_next: 1,
        k_last,
        t: Vec::with_capacity(k_last + 1),
        y: Vec::with_capacity((k_last + 1) * n),
    };
    grid.t.push(t0);
    grid.y.extend_from_slice(y0);
    let mut traj = Trajectory::default();
    if k_last > 0 {
        let t1 = grid.instant(k_last);
        let atol = vec![opts.atol; n];
        let mut y = y0.to_vec();
        let mut ws = Workspace::new(n);
        let out = solve(
            |t, y, dy| model.rhs(t, y, dy),
            |t, y| {
                if let Some(p) = &opts.progress.0 {
                    if !p(t) {
                        return Some("stopped by the caller (Ctrl-C)".to_string());
                    }
                }
                model.check(t, y)
            },
            &mut grid,
            (t0, t1),
            &mut y,
            (opts.rtol, &atol),
            0.0,
            u64::from(opts.max_steps),
            &mut ws,
        )?;
        traj.n_eval = out.n_eval;
        traj.n_accepted = out.accepted;
        traj.n_rejected = out.rejected;
        traj.stopped = out.stopped;
    }
    traj.t = grid.t;
    traj.y = grid.y.chunks_exact(n.max(1)).map(|c| c.to_vec()).collect();
    if n == 0 {
        traj.y = vec![Vec::new(); traj.t.len()];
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

#[cfg(test)]
mod tests {
    use super::*;

    /// `ẍ = −ω² x` as `[x, ẋ]`; stops when `x` falls below `stop_below`.
    struct Oscillator {
        omega: f64,
        stop_below: f64,
    }

    impl Dynamics for Oscillator {
        fn dim(&self) -> usize {
            2
        }
        fn rhs(&self, _t: f64, y: &[f64], dy: &mut [f64]) {
            dy[0] = y[1];
            dy[1] = -self.omega * self.omega * y[0];
        }
        fn check(&self, _t: f64, y: &[f64]) -> Option<String> {
            (y[0] < self.stop_below).then(|| "below".to_string())
        }
    }

    fn opts(duration_s: f64, sample_dt_s: f64) -> SimOptions {
        SimOptions {
            duration_s,
            sample_dt_s,
            rtol: 1e-10,
            atol: 1e-13,
            ..SimOptions::default()
        }
    }

    #[test]
    fn samples_at_k_dt_up_to_the_end_time() {
        let m = Oscillator {
            omega: 2000.0,
            stop_below: f64::NEG_INFINITY,
        };
        let tr = integrate(&m, 0.0, &[1.0, 0.0], &opts(0.1, 5e-6)).unwrap();
        assert_eq!(tr.t.len(), 20_001);
        assert_eq!(tr.y.len(), 20_001);
        for (k, t) in tr.t.iter().enumerate() {
            assert_eq!(*t, k as f64 * 5e-6);
        }
        assert!((tr.t[20_000] - 0.1).abs() < 1e-16);
    }

    #[test]
    fn dense_samples_match_the_exact_solution() {
        // steps far longer than the samples: nearly every sample comes from the interpolant
        let omega = 50.0;
        let m = Oscillator {
            omega,
            stop_below: f64::NEG_INFINITY,
        };
        let tr = integrate(&m, 0.5, &[1.0, 0.0], &opts(1.0, 1e-4)).unwrap();
        assert!(tr.n_accepted < 2_000, "{} steps", tr.n_accepted);
        let mut worst = 0.0f64;
        for (t, y) in tr.t.iter().zip(&tr.y) {
            let exact = (omega * (t - 0.5)).cos();
            worst = worst.max((y[0] - exact).abs());
        }
        assert!(worst < 1e-8, "worst error {worst:e}");
        assert!((tr.t.last().unwrap() - 1.5).abs() < 1e-15);
    }

    #[test]
    fn check_stops_the_run_after_the_step_that_crossed() {
        let m = Oscillator {
            omega: 1.0,
            stop_below: 0.0,
        };
        let tr = integrate(&m, 0.0, &[1.0, 0.0], &opts(3.0, 1e-3)).unwrap();
        let (ts, msg) = tr.stopped.clone().unwrap();
        assert_eq!(msg, "below");
        assert!(ts > std::f64::consts::FRAC_PI_2, "stopped at {ts}");
        assert!(*tr.t.last().unwrap() <= ts);
        assert!(ts - tr.t.last().unwrap() < 1e-3);
    }

    #[test]
    fn step_budget_and_non_finite_are_errors() {
        let m = Oscillator {
            omega: 1000.0,
            stop_below: f64::NEG_INFINITY,
        };
        let o = SimOptions {
            max_steps: 10,
            ..opts(1.0, 1e-3)
        };
        assert!(matches!(
            integrate(&m, 0.0, &[1.0, 0.0], &o),
            Err(IntegrateError::StepBudget { max_steps: 10, .. })
        ));
        struct Blowup;
        impl Dynamics for Blowup {
            fn dim(&self) -> usize {
                1
            }
            fn rhs(&self, _t: f64, y: &[f64], dy: &mut [f64]) {
                dy[0] = y[0] * y[0];
            }
        }
        // y' = y², y(0) = 1: infinite at t = 1
        let r = integrate(&Blowup, 0.0, &[1.0], &opts(2.0, 1e-2));
        assert!(
            matches!(
                r,
                Err(IntegrateError::NonFinite { .. } | IntegrateError::StepSizeUnderflow { .. })
            ),
            "{r:?}"
        );
    }
}
