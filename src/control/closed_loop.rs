//! The sampled closed loop around the nonlinear plant.
//!
//! Each controller runs at its own rate: controller `c` samples at `t = k T_c`. Between two
//! consecutive sample instants of any controller the plant (a [`System`] in one
//! [`Formulation`]) is integrated by DOP853 (the method of [`crate::numerics::integrate`]) while every
//! controller holds its command (zero-order hold in its actuators' frame: the damper's forces
//! stay fixed in the carrier frame and turn with it, the attitude torque stays fixed in inertial
//! axes). At a sample instant the due controllers read their sensor (noise and delay applied)
//! and update their commands; the state, the held commands, the QP status and the solve time
//! are logged at every instant.
//!
//! The segments use the allocation-free DOP853 of `numerics/dop853.rs` (the stepper of
//! [`crate::numerics::integrate::integrate`], here without dense output), which lands exactly on
//! the segment's end, carries the controller's proposed step size from one segment to the next,
//! skips the first-same-as-last evaluation at a segment's end (the commands change there), and
//! takes a tolerance per state component ([`LoopOptions::atol_scale`]).
//! [`crate::numerics::integrate::integrate`] would restart the step-size selection at every
//! sample; `tests/it/closed_loop.rs` checks that both give the same states.

use super::sensor::Sensor;
use super::ControlSpec;
use super::{ControlError, Controller};
use crate::model::body::Kinematics;
use crate::model::system::{ExternalWrench, Formulation, System, Workspace};
use crate::numerics::integrate::{integrate, Dynamics, IntegrateError, SimOptions, Trajectory};
use std::cell::RefCell;

/// A controller with its own sensor channel.
pub struct Channel {
    /// The controller.
    pub controller: Box<dyn Controller>,
    /// Its sensor.
    pub sensor: Sensor,
}

impl std::fmt::Debug for Channel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Channel")
            .field("controller", &self.controller.name())
            .finish()
    }
}

/// Settings of a closed-loop run.
#[derive(Clone, Debug, PartialEq)]
pub struct LoopOptions {
    /// Simulated time, s.
    pub duration_s: f64,
    /// Output interval when no controller is active (open loop), s.
    pub open_loop_dt_s: f64,
    /// Relative tolerance of the integrator.
    pub rtol: f64,
    /// Absolute tolerance of the integrator.
    pub atol: f64,
    /// Per-component factors on `atol` in the hold segments (state layout of
    /// [`System::state_names`]; missing entries are 1): component `i` is integrated with the
    /// absolute tolerance `atol · atol_scale[i]`. Empty (the default): `atol` for every
    /// component. Not used by the open-loop path ([`crate::numerics::integrate::integrate`]).
    pub atol_scale: Vec<f64>,
    /// Formulation of the plant.
    pub form: Formulation,
    /// Singularity guard, rad.
    pub phi_y_limit_rad: f64,
    /// Right-hand-side evaluations after which the run stops (with
    /// [`ClosedLoopResult::stopped`] saying so, the samples up to then kept): a motion that grew
    /// faster than its start promised cannot take unbounded time.
    pub max_rhs_evaluations: u64,
}

impl Default for LoopOptions {
    fn default() -> Self {
        Self {
            duration_s: 2.0,
            open_loop_dt_s: 1e-3,
            rtol: 1e-9,
            atol: 1e-12,
            atol_scale: Vec::new(),
            form: Formulation::Nonlinear,
            phi_y_limit_rad: 85f64.to_radians(),
            max_rhs_evaluations: u64::MAX,
        }
    }
}

/// Everything a closed-loop run produced.
#[derive(Clone, Debug, Default)]
pub struct ClosedLoopResult {
    /// State at every sample instant (and the initial state).
    pub traj: Trajectory,
    /// Names of the command columns.
    pub command_names: Vec<String>,
    /// Held commands after each instant's updates, one row per sample of `traj`.
    pub commands: Vec<Vec<f64>>,
    /// Names of the QP columns (one status and one solve time per damper).
    pub qp_names: Vec<String>,
    /// QP status per damper and row (`None` where the damper did not sample at that instant;
    /// the CSV writes [`super::damper::QpStatus::code`], an empty field for `None`).
    pub qp_status: Vec<Vec<Option<super::damper::QpStatus>>>,
    /// QP solve time per damper and row, s (NaN where the damper did not sample).
    pub qp_solve_s: Vec<Vec<f64>>,
    /// Number of QP steps that used the fallback command, per damper.
    pub fallback_counts: Vec<u64>,
    /// Number of controller steps, per controller.
    pub steps: Vec<u64>,
    /// Right-hand-side evaluations of the integrator.
    pub n_eval: u64,
    /// Why the run stopped early, if it did.
    pub stopped: Option<(f64, String)>,
}

/// The plant with the held commands of every controller applied.
struct Plant<'a> {
    system: &'a System,
    form: Formulation,
    phi_y_limit_rad: f64,
    channels: &'a [Channel],
    scratch: &'a RefCell<Scratch>,
}

struct Scratch {
    kin: Vec<Kinematics<f64>>,
    ext: Vec<ExternalWrench>,
    ws: Workspace<f64>,
}

impl Scratch {
    fn new(n: usize) -> Self {
        let z = [0.0; 6];
        Self {
            kin: vec![Kinematics::new(&z, &z); n],
            ext: vec![ExternalWrench::default(); n],
            ws: Workspace::new(n),
        }
    }
}

/// Fills the kinematics of every body of `sys` from the state `y`.
pub fn fill_kinematics(sys: &System, y: &[f64], kin: &mut [Kinematics<f64>]) {
    let nd = sys.n_dof();
    for (i, k) in kin.iter_mut().enumerate() {
        *k = Kinematics::new(&y[6 * i..6 * i + 6], &y[nd + 6 * i..nd + 6 * i + 6]);
    }
}

impl Dynamics for Plant<'_> {
    fn dim(&self) -> usize {
        self.system.state_len()
    }
    fn rhs(&self, _t: f64, y: &[f64], dy: &mut [f64]) {
        let mut s = self.scratch.borrow_mut();
        let Scratch { ext, ws, .. } = &mut *s;
        let channels = self.channels;
        self.system
            .rhs_with_external(self.form, y, dy, ext, ws, |kin, ext| {
                for c in channels {
                    c.controller.apply(kin, ext);
                }
            });
    }
    fn check(&self, t: f64, y: &[f64]) -> Option<String> {
        for (i, b) in self.system.bodies.iter().enumerate() {
            let phi_y = y[6 * i + 4];
            if phi_y.abs() >= self.phi_y_limit_rad {
                return Some(format!(
                    "coordinate singularity: body `{}` reached |phi_y| = {:.3} deg at t = {:.6} s",
                    b.name,
                    phi_y.abs().to_degrees(),
                    t
                ));
            }
        }
        None
    }
}

struct Segment {
    y: Vec<f64>,
    n_eval: u64,
    h_next: f64,
    stopped: Option<(f64, String)>,
}

/// The absolute tolerance of each state component: `opts.atol` times the component's factor
/// of [`LoopOptions::atol_scale`].
fn atol_vector(opts: &LoopOptions, n: usize) -> Vec<f64> {
    (0..n)
        .map(|i| opts.atol * opts.atol_scale.get(i).copied().unwrap_or(1.0))
        .collect()
}

/// Factors for [`LoopOptions::atol_scale`] that measure every rate against its coordinate's
/// tolerance times `omega_rad_s`: 1 for the coordinates and the dissipated work, `omega_rad_s`
/// for the rates. With `ω` the fastest frequency of the motion (the spin), an error `δ` in a
/// rate moves its coordinate by about `δ / ω` over the time scale `1 / ω`, so both parts of the
/// state are then held to the same accuracy in the coordinates' units.
pub fn rate_atol_scale(sys: &System, omega_rad_s: f64) -> Vec<f64> {
    let nd = sys.n_dof();
    (0..sys.state_len())
        .map(|i| {
            if i >= nd && i < 2 * nd {
                omega_rad_s
            } else {
                1.0
            }
        })
        .collect()
}

/// Integrates one hold segment `[t0, t1]` from `y0`; `h0` is the initial step (0: automatic).
fn segment(
    plant: &Plant,
    t0: f64,
    t1: f64,
    y0: &[f64],
    opts: &LoopOptions,
    h0: f64,
    max_steps: u64,
) -> Result<Segment, ControlError> {
    let n = y0.len();
    let atol = atol_vector(opts, n);
    let mut y = y0.to_vec();
    let mut ws = crate::numerics::dop853::Workspace::new(n);
    let out = crate::numerics::dop853::integrate_segment(
        |t, y, dy| plant.rhs(t, y, dy),
        |t, y| plant.check(t, y),
        (t0, t1),
        &mut y,
        (opts.rtol, &atol),
        h0,
        max_steps,
        &mut ws,
    )?;
    if out.stopped.is_none() && (out.t_s - t1).abs() > 1e-9 * (t1 - t0).max(1e-300) {
        return Err(
            IntegrateError::Solver(format!("segment [{t0}, {t1}] ended at {}", out.t_s)).into(),
        );
    }
    Ok(Segment {
        y,
        n_eval: out.n_eval,
        h_next: out.h_next,
        stopped: out.stopped,
    })
}

/// Builds the channels (controllers with their sensors) of a control specification.
pub fn channels(spec: &ControlSpec) -> Result<Vec<Channel>, ControlError> {
    let mut out = Vec::new();
    let mut k = 0u64;
    let mut push = |c: Box<dyn Controller>, out: &mut Vec<Channel>| {
        let mut noise = spec.noise;
        noise.seed = noise.seed.wrapping_add(k.wrapping_mul(0x9E37_79B9));
        k += 1;
        let sensor = Sensor::new(c.carrier(), c.sensor_points(), noise, c.delay_samples());
        out.push(Channel {
            controller: c,
            sensor,
        });
    };
    if let Some(a) = &spec.attitude {
        push(
            Box::new(super::attitude::AttitudeController::new(a.clone())),
            &mut out,
        );
    }
    for d in &spec.dampers {
        push(
            Box::new(super::damper::ActiveDamper::new(d.clone())?),
            &mut out,
        );
    }
    Ok(out)
}

/// Runs the closed loop of `channels` around `sys` from `y0` (state layout of
/// [`System::state_names`]). With no channels, an open-loop run sampled every
/// `opts.open_loop_dt_s`.
pub fn run_channels(
    sys: &System,
    y0: &[f64],
    channels: &mut [Channel],
    opts: &LoopOptions,
) -> Result<ClosedLoopResult, ControlError> {
    if channels.is_empty() {
        let scratch = RefCell::new(Scratch::new(sys.n_bodies()));
        let plant = Plant {
            system: sys,
            form: opts.form,
            phi_y_limit_rad: opts.phi_y_limit_rad,
            channels,
            scratch: &scratch,
        };
        let so = SimOptions {
            duration_s: opts.duration_s,
            sample_dt_s: opts.open_loop_dt_s,
            rtol: opts.rtol,
            atol: opts.atol,
            ..SimOptions::default()
        };
        let traj = integrate(&plant, 0.0, y0, &so)?;
        let res = ClosedLoopResult {
            commands: vec![Vec::new(); traj.t.len()],
            n_eval: traj.n_eval,
            stopped: traj.stopped.clone(),
            traj,
            ..ClosedLoopResult::default()
        };
        return Ok(res);
    }
    let mut st = Stepper::new(sys, y0, channels, opts.clone())?;
    loop {
        st.sample();
        if !st.advance()? {
            break;
        }
    }
    Ok(st.finish())
}

/// The sampled closed loop one instant at a time: [`Stepper::sample`] runs the controllers due
/// at the current instant and logs it, [`Stepper::advance`] integrates the plant to the next
/// instant. [`run_channels`] is `sample`, `advance`, `sample`, … to the end; the ROS 2 plant
/// (`freerotor ros`) uses the same two calls with commands from outside held in between, so
/// both produce the same trajectory.
///
/// A channel marked *external* ([`Stepper::set_external`]) does not step its controller at its
/// instants: it keeps the command given to [`Controller::hold`], which the caller sets before
/// [`Stepper::sample`].
pub struct Stepper<'s, 'c> {
    sys: &'s System,
    channels: &'c mut [Channel],
    opts: LoopOptions,
    scratch: RefCell<Scratch>,
    periods: Vec<f64>,
    k_next: Vec<u64>,
    external: Vec<bool>,
    damper_idx: Vec<usize>,
    tol: f64,
    t: f64,
    y: Vec<f64>,
    h_guess: f64,
    res: ClosedLoopResult,
    logging: bool,
    /// QP status and solve time of each damper at the current instant.
    status_row: Vec<Option<super::damper::QpStatus>>,
    solve_row: Vec<f64>,
}

impl<'s, 'c> Stepper<'s, 'c> {
    /// A loop at `t = 0`, state `y0`, every channel stepping its own controller.
    ///
    /// # Errors
    /// [`ControlError::NoChannels`] if `channels` is empty (an open loop has no sample
    /// instants: use [`run_channels`]), [`ControlError::BadRate`] if a controller's rate is not
    /// positive and finite.
    pub fn new(
        sys: &'s System,
        y0: &[f64],
        channels: &'c mut [Channel],
        opts: LoopOptions,
    ) -> Result<Self, ControlError> {
        if channels.is_empty() {
            return Err(ControlError::NoChannels);
        }
        for c in channels.iter() {
            let r = c.controller.rate_hz();
            if !(r.is_finite() && r > 0.0) {
                return Err(ControlError::BadRate {
                    name: c.controller.name().to_string(),
                    rate_hz: r,
                });
            }
        }
        let mut res = ClosedLoopResult::default();
        for c in channels.iter() {
            res.command_names.extend(c.controller.command_names());
        }
        let damper_idx: Vec<usize> = channels
            .iter()
            .enumerate()
            .filter(|(_, c)| !c.controller.sensor_points().is_empty())
            .map(|(i, _)| i)
            .collect();
        for &i in &damper_idx {
            let n = channels[i].controller.name().to_string();
            res.qp_names.push(format!("{n}.qp_status"));
            res.qp_names.push(format!("{n}.qp_solve_s"));
        }
        res.fallback_counts = vec![0; damper_idx.len()];
        res.steps = vec![0; channels.len()];
        let periods: Vec<f64> = channels
            .iter()
            .map(|c| 1.0 / c.controller.rate_hz())
            .collect();
        let tol = 1e-9 * periods.iter().cloned().fold(f64::INFINITY, f64::min);
        let n = channels.len();
        Ok(Self {
            sys,
            channels,
            opts,
            scratch: RefCell::new(Scratch::new(sys.n_bodies())),
            periods,
            k_next: vec![0; n],
            external: vec![false; n],
            damper_idx,
            tol,
            t: 0.0,
            y: y0.to_vec(),
            h_guess: 0.0,
            res,
            logging: true,
            status_row: Vec::new(),
            solve_row: Vec::new(),
        })
    }

    /// Whether every instant is kept in the result (on by default). Off, only the latest
    /// instant is, besides the counters: for runs without end.
    pub fn set_logging(&mut self, on: bool) {
        self.logging = on;
    }

    /// Reserves room for `rows` more logged instants, so that a run of known length does not
    /// reallocate (and copy) its log while it runs (a real-time plant would lose periods).
    pub fn reserve(&mut self, rows: usize) {
        let r = &mut self.res;
        r.traj.t.reserve(rows);
        r.traj.y.reserve(rows);
        r.commands.reserve(rows);
        r.qp_status.reserve(rows);
        r.qp_solve_s.reserve(rows);
    }

    /// Marks channel `i` as driven from outside (or not).
    pub fn set_external(&mut self, i: usize, external: bool) {
        self.external[i] = external;
    }

    /// The current instant, s.
    pub fn t(&self) -> f64 {
        self.t
    }

    /// The state at the current instant.
    pub fn y(&self) -> &[f64] {
        &self.y
    }

    /// The channels, to hold commands of external ones.
    pub fn channels_mut(&mut self) -> &mut [Channel] {
        self.channels
    }

    /// The log so far.
    pub fn result(&self) -> &ClosedLoopResult {
        &self.res
    }

    /// Whether channel `i` samples at the current instant.
    pub(crate) fn is_due(&self, i: usize) -> bool {
        (self.k_next[i] as f64 * self.periods[i] - self.t).abs() <= self.tol
    }

    /// Whether the run has reached its end (no further [`Stepper::advance`]).
    pub(crate) fn at_end(&self) -> bool {
        self.t >= self.opts.duration_s - self.tol || self.res.stopped.is_some()
    }

    /// Runs the controllers due now (external ones keep their held command) and logs the
    /// instant: state, held commands, QP status and solve time.
    pub fn sample(&mut self) {
        let mut s = self.scratch.borrow_mut();
        fill_kinematics(self.sys, &self.y, &mut s.kin);
        let nd = self.damper_idx.len();
        let mut st = std::mem::take(&mut self.status_row);
        let mut sv = std::mem::take(&mut self.solve_row);
        st.clear();
        st.resize(nd, None);
        sv.clear();
        sv.resize(nd, f64::NAN);
        for ci in 0..self.channels.len() {
            if !self.is_due(ci) {
                continue;
            }
            self.k_next[ci] += 1;
            self.res.steps[ci] += 1;
            if self.external[ci] {
                continue;
            }
            let c = &mut self.channels[ci];
            let carrier = c.controller.carrier().index();
            let m = c
                .sensor
                .sample(self.t, &self.y[6 * carrier..6 * carrier + 6], &s.kin);
            let info = c.controller.step(self.t, m);
            if let Some(q) = info.qp {
                if let Some(di) = self.damper_idx.iter().position(|&d| d == ci) {
                    st[di] = Some(q.status);
                    sv[di] = info.solve_time_s;
                    if q.fallback {
                        self.res.fallback_counts[di] += 1;
                    }
                }
            }
        }
        let r = &mut self.res;
        if !self.logging && r.traj.t.len() != 1 {
            r.traj.t.clear();
            r.traj.y.clear();
            r.commands.clear();
            r.qp_status.clear();
            r.qp_solve_s.clear();
        }
        if !self.logging && r.traj.t.len() == 1 {
            // a run without a log keeps only the latest instant, overwritten in place
            r.traj.t[0] = self.t;
            r.traj.y[0].copy_from_slice(&self.y);
            let row = &mut r.commands[0];
            let mut o = 0;
            for c in self.channels.iter() {
                let cmd = c.controller.command();
                row[o..o + cmd.len()].copy_from_slice(cmd);
                o += cmd.len();
            }
            r.qp_status[0].copy_from_slice(&st);
            r.qp_solve_s[0].copy_from_slice(&sv);
        } else {
            r.traj.t.push(self.t);
            r.traj.y.push(self.y.clone());
            let mut cmd = Vec::with_capacity(r.command_names.len());
            for c in self.channels.iter() {
                cmd.extend_from_slice(c.controller.command());
            }
            r.commands.push(cmd);
            r.qp_status.push(st.clone());
            r.qp_solve_s.push(sv.clone());
        }
        self.status_row = st;
        self.solve_row = sv;
    }

    /// Integrates the plant, with the held commands, to the next sample instant. Returns
    /// `Ok(false)` (and does nothing) at the end of the run or once it stopped; a stop reason
    /// (the singularity guard) is kept in the result.
    pub fn advance(&mut self) -> Result<bool, ControlError> {
        if self.at_end() {
            return Ok(false);
        }
        let t_next = self
            .k_next
            .iter()
            .zip(&self.periods)
            .map(|(k, p)| *k as f64 * p)
            .fold(f64::INFINITY, f64::min)
            .min(self.opts.duration_s);
        // the segment may spend what the run has left (DOP853: 12 evaluations a step)
        let left = self
            .opts
            .max_rhs_evaluations
            .saturating_sub(self.res.n_eval)
            / 12;
        let seg = match segment(
            &self.plant(),
            self.t,
            t_next,
            &self.y,
            &self.opts,
            self.h_guess,
            left.clamp(1, 50_000_000),
        ) {
            Err(ControlError::Integrate(IntegrateError::StepBudget { t_s, .. }))
                if left < 50_000_000 =>
            {
                self.res.stopped = Some((
                    t_s,
                    format!(
                        "the step budget ran out at t = {t_s} s after {} right-hand-side \
                         evaluations (the motion became faster than its start promised)",
                        self.opts.max_rhs_evaluations
                    ),
                ));
                return Ok(false);
            }
            other => other?,
        };
        self.res.n_eval += seg.n_eval;
        if let Some(stop) = seg.stopped {
            self.res.stopped = Some(stop);
            return Ok(false);
        }
        if self.res.n_eval > self.opts.max_rhs_evaluations {
            self.res.stopped = Some((
                self.t,
                format!(
                    "the step budget ran out: {} right-hand-side evaluations before t = {} s (the \
                     motion became faster than its start promised)",
                    self.res.n_eval, t_next
                ),
            ));
            return Ok(false);
        }
        self.y.copy_from_slice(&seg.y);
        self.h_guess = seg.h_next;
        self.t = t_next;
        Ok(true)
    }

    /// The plant's right-hand side at the current state with the held commands applied.
    pub fn derivative(&self, dy: &mut [f64]) {
        self.plant().rhs(self.t, &self.y, dy);
    }

    fn plant(&self) -> Plant<'_> {
        Plant {
            system: self.sys,
            form: self.opts.form,
            phi_y_limit_rad: self.opts.phi_y_limit_rad,
            channels: self.channels,
            scratch: &self.scratch,
        }
    }

    /// The log of the run.
    pub fn finish(self) -> ClosedLoopResult {
        self.res
    }
}

/// Runs the closed loop of a control specification (see [`run_channels`]).
pub fn run_closed_loop(
    sys: &System,
    y0: &[f64],
    spec: &ControlSpec,
    opts: &LoopOptions,
) -> Result<ClosedLoopResult, ControlError> {
    let mut ch = channels(spec)?;
    run_channels(sys, y0, &mut ch, opts)
}

/// Amplitude of the relative lateral motion of the centres of mass of bodies `a` and `b`,
/// `|(X_b − X_a, Y_b − Y_a)|`, m, per row of a trajectory.
pub fn relative_lateral_amplitude(sys: &System, traj: &Trajectory, a: usize, b: usize) -> Vec<f64> {
    let _ = sys;
    traj.y
        .iter()
        .map(|y| {
            let dx = y[6 * b] - y[6 * a];
            let dy = y[6 * b + 1] - y[6 * a + 1];
            (dx * dx + dy * dy).sqrt()
        })
        .collect()
}

/// Amplitude of the relative tilt of bodies `a` and `b`, `|(φx_b − φx_a, φy_b − φy_a)|`, rad.
pub fn relative_tilt_amplitude(traj: &Trajectory, a: usize, b: usize) -> Vec<f64> {
    traj.y
        .iter()
        .map(|y| {
            let dx = y[6 * b + 3] - y[6 * a + 3];
            let dy = y[6 * b + 4] - y[6 * a + 4];
            (dx * dx + dy * dy).sqrt()
        })
        .collect()
}
