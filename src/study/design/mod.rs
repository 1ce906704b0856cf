//! Design of active dampers: the parameters of a damper (its coefficient `c_nr`, and optionally
//! its control rate and its force budget) chosen to maximize the least closed-loop decay rate
//! over a speed range, subject to a delay margin and to a force budget that a given initial
//! disturbance does not exceed in a nonlinear run.
//!
//! **Objective.** At every speed of the grid the closed loop is linearized
//! ([`crate::control::analysis`]: sampled with zero-order hold at the control rates, or ideal
//! continuous controllers); the objective is the least decay rate over the speeds and over the
//! modes *the design parameters reach*. A mode they do not reach (an eigenvalue that is the same,
//! to `1e-6` relative, at the lowest, the highest and the given values of every parameter: on
//! case 2 the pointing modes of the attitude controller, which a damper between the centres of
//! mass leaves where they are) sets a floor no design can raise; it is reported apart, and with it
//! whether any design of the allowed parameters can be stable over the whole range, instead of
//! flattening the objective to that floor.
//!
//! **Constraints.** *Delay margin* of `d` samples: the reached modes are stable at every speed,
//! with no extra delay and with `d` extra samples of delay on every damper (the attitude
//! controller unchanged); its violation is how far the lesser of the two least decay rates is
//! below zero, so where no design meets it the search maximizes that lesser rate.
//! *Force budget:* a nonlinear closed-loop run from the disturbance, with the damper's budget
//! lifted, must not command more than `F_total` (nor touch an actuator's box limit); with a
//! budget range the budget is sized instead: the least allowed value the run does not exceed.
//!
//! **Search.** Parameters given as a list of values (the control rate: rates must keep a common
//! hyperperiod with the other controllers) are enumerated; the continuous ones are scanned on a
//! grid (logarithmic where asked) and refined from the best grid point with the `argmin` crate:
//! Brent's method for one parameter, Nelder–Mead for several. Infeasible designs are ranked by
//! a penalty on their constraint violation, so the search moves toward the feasible set.

mod constraints;
mod sensitivity;

use crate::analysis::plant::aliased_distance;
use crate::analysis::plant::LinearPlant;
use crate::control::analysis::Exponentials;
use crate::control::analysis::{
    effective_damping, linear_controllers, passive_equivalent, passive_rotating,
};
use crate::control::closed_loop::{run_closed_loop, LoopOptions};
use crate::control::{ClosedLoop, ControlError, ControlSpec};
use crate::model::system::System;
use constraints::{delay_margin_samples, delay_margin_words, ROBUST_WEIGHT};
pub use constraints::{Constraints, RobustCheck, Violation};
use num_complex::Complex64 as C64;
pub use sensitivity::ParameterSensitivity;
use sensitivity::{sensitivity_margins, sensitivity_of};
use serde::Serialize;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};

/// Everything a design evaluation needs of one configuration: the plant, its controllers, the
/// initial state and the options of the nonlinear run.
#[derive(Clone, Debug)]
pub struct DesignPoint {
    /// The plant.
    pub system: System,
    /// Its controllers.
    pub control: ControlSpec,
    /// Initial state of the nonlinear run (the disturbance applied).
    pub initial_state: Vec<f64>,
    /// Options of the nonlinear run.
    pub loop_options: LoopOptions,
}

/// Builds the configuration of a design from (path, value) pairs: the design parameters in
/// order, then the disturbance's fields.
pub type DesignBuilder = Arc<
    dyn Fn(&[(String, f64)]) -> Result<DesignPoint, Box<dyn std::error::Error + Send + Sync>>
        + Send
        + Sync,
>;

/// The values a design parameter may take.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Allowed {
    /// Any value in `[lower, upper]`, searched on a logarithmic scale when `log`.
    Interval {
        /// Lowest value.
        lower: f64,
        /// Highest value.
        upper: f64,
        /// Logarithmic scale.
        log: bool,
    },
    /// One of these values (enumerated).
    Values(Vec<f64>),
}

/// One design parameter: a numeric field of the base configuration.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Parameter {
    /// Its path, e.g. `control.damper[0].c_nr_n_s_m`.
    pub path: String,
    /// Its allowed values.
    pub allowed: Allowed,
    /// Its value in the base configuration.
    pub base_value: f64,
}

impl Parameter {
    fn extremes(&self) -> (f64, f64) {
        match &self.allowed {
            Allowed::Interval { lower, upper, .. } => (*lower, *upper),
            Allowed::Values(v) => (
                v.iter().copied().fold(f64::INFINITY, f64::min),
                v.iter().copied().fold(f64::NEG_INFINITY, f64::max),
            ),
        }
    }
}

/// The force-budget constraint: a nonlinear run from a disturbance.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct BudgetCheck {
    /// Index of the damper in the configuration's `[[control.damper]]` list.
    pub damper: usize,
    /// Fields of the base set for the run (e.g. `initial.body2.X` = 1e-3).
    pub disturbance: Vec<(String, f64)>,
    /// Simulated time, s.
    pub duration_s: f64,
    /// Size the budget within `[lower, upper]` N instead of checking the configured one.
    pub size_within_n: Option<(f64, f64)>,
    /// Integration steps a run may take before it stops (and counts as a violation).
    pub max_steps: u64,
}

/// A design problem.
#[derive(Clone)]
pub struct DesignProblem {
    /// Title.
    pub title: String,
    /// Speed grid, rad/s.
    pub speeds_rad_s: Vec<f64>,
    /// Analyse the sampled loop (zero-order hold at the control rates); else ideal continuous.
    pub sampled: bool,
    /// Design parameters.
    pub parameters: Vec<Parameter>,
    /// The constraints besides the force budget.
    pub constraints: Constraints,
    /// Force-budget constraint.
    pub budget: Option<BudgetCheck>,
    /// Grid points per continuous parameter for one parameter (for `k` parameters,
    /// `max(3, round(n^(1/k)))` each).
    pub scan_points: usize,
    /// A speed whose least decay rate no parameter moves by this much (1/s) about the first
    /// optimum, and where that optimum is least, is left to the floor and the search runs again
    /// on the other speeds (see [`design`]).
    pub insensitive_1_s: f64,
    /// Builds a design's configuration.
    pub build: DesignBuilder,
}

impl std::fmt::Debug for DesignProblem {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("DesignProblem")
            .field("title", &self.title)
            .field("parameters", &self.parameters)
            .finish_non_exhaustive()
    }
}

/// Design errors.
#[derive(Debug, thiserror::Error)]
pub enum DesignError {
    /// A design's configuration could not be built.
    #[error("design {values}: {source}")]
    Build {
        /// The parameter values.
        values: String,
        /// Cause.
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    /// The closed loop could not be analysed.
    #[error("design {values} at {speed_rad_s} rad/s: {source}")]
    Analysis {
        /// The parameter values.
        values: String,
        /// Speed.
        speed_rad_s: f64,
        /// Cause.
        source: ControlError,
    },
    /// The optimizer failed.
    #[error("optimizer: {0}")]
    Optimizer(String),
    /// The base design's nonlinear budget run stopped early.
    #[error("the force-budget run of the base design stopped {0}: give a smaller [budget.disturbance] or a shorter budget.duration_s")]
    BudgetRun(String),
    /// Stopped by the caller.
    #[error("interrupted after {0} evaluations")]
    Interrupted(usize),
}

/// One evaluated design.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Evaluation {
    /// Parameter values, in the order of [`DesignProblem::parameters`].
    pub values: Vec<f64>,
    /// The budget the design gets, N (sized, or as configured; `None` without a budget check).
    pub budget_n: Option<f64>,
    /// Objective: least decay rate of the reached modes over the speeds, 1/s.
    pub least_decay_1_s: f64,
    /// Where it is least, rad/s.
    pub worst_speed_rad_s: f64,
    /// Its whirl frequency there, rad/s (aliased for the sampled loop).
    pub worst_frequency_rad_s: f64,
    /// Least decay rate over every mode (the floor of the unreached ones included), 1/s.
    pub least_decay_all_1_s: f64,
    /// Least decay rate of the reached modes over the speeds with the extra delay on every
    /// damper (`None` without a delay constraint), 1/s.
    pub delayed_least_decay_1_s: Option<f64>,
    /// Least decay rate of every mode over the speeds with every damper's actuators at the
    /// constraint's bandwidth (`None` without that constraint), 1/s.
    pub lagged_least_decay_1_s: Option<f64>,
    /// Robust design: samples whose loop keeps the decay constraint at every speed, and
    /// samples evaluated (`None` without a robust constraint, or before the design met the
    /// others).
    pub robust_met: Option<(usize, usize)>,
    /// The constraints it misses (empty: feasible).
    pub violations: Vec<Violation>,
    /// Peak force norm of the damper in the nonlinear run, N (`None` without a budget check).
    pub peak_force_n: Option<f64>,
    /// Whether an actuator reached its box limit in that run.
    pub box_limited: bool,
    /// Why the nonlinear run stopped early, if it did.
    pub run_stopped: Option<String>,
    /// Which part of the search asked for it: `scan` (the grid), `refine` (the optimizer),
    /// `probe` (the moves about the first optimum that find the insensitive speeds), `rescan`
    /// and `rerefine` (the second stage), `sensitivity` (the intervals about the optimum).
    pub stage: String,
    /// Constraint violation (0: feasible), 1/s for the delay margin plus relative excess of
    /// the budget.
    pub violation: f64,
    /// Per speed: least decay rate of every mode, of the reached modes, and the whirl
    /// frequency of the least reached, as solved.
    #[serde(skip)]
    pub per_speed: Vec<(f64, f64, f64)>,
    /// Per speed: least decay rate of the reached modes with the extra delay.
    #[serde(skip)]
    pub delayed_per_speed: Vec<f64>,
    /// Per speed: least decay rate of every mode with the lagged actuators.
    #[serde(skip)]
    pub lagged_per_speed: Vec<f64>,
    /// The budget's share of the violation.
    #[serde(skip)]
    budget_violation: f64,
    /// The budget's violations.
    #[serde(skip)]
    budget_violations: Vec<Violation>,
}

impl Evaluation {
    /// Whether every constraint holds.
    pub fn feasible(&self) -> bool {
        self.violation == 0.0
    }

    fn cost(&self) -> f64 {
        -self.least_decay_1_s + PENALTY * self.violation
    }
}

/// Weight of a unit of constraint violation against the objective (1/s).
const PENALTY: f64 = 1.0e3;

/// Relative distance below which a mode counts as unmoved by the parameters.
const UNMOVED: f64 = 1.0e-6;

/// The modes the parameters do not reach, at one speed.
#[derive(Clone, Debug, Default)]
struct Unreached {
    lambdas: Vec<C64>,
    alias: f64,
}

impl Unreached {
    fn holds(&self, l: C64, alias: f64) -> bool {
        let a = if alias.is_finite() && self.alias.is_finite() {
            alias.min(self.alias)
        } else {
            f64::INFINITY
        };
        // squared distances: no square root per pair
        self.lambdas.iter().any(|u| {
            let mut df = l.re - u.re;
            if a.is_finite() {
                df -= a * (df / a).round();
            }
            let dd = l.im - u.im;
            let r = UNMOVED * u.norm_sqr().max(1.0).sqrt();
            df * df + dd * dd <= r * r
        })
    }
}

/// Least decay rates per speed of one loop.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct LoopDecay {
    /// Least decay rate of every non-rigid mode, 1/s, per speed.
    pub all_1_s: Vec<f64>,
    /// Least decay rate of the modes the design parameters reach, 1/s, per speed.
    pub reached_1_s: Vec<f64>,
    /// Whether the objective counts the speed (false: frozen, part of the floor).
    pub counted: Vec<bool>,
}

impl LoopDecay {
    /// Least over the speeds (all modes).
    pub fn least_all(&self) -> f64 {
        self.all_1_s.iter().copied().fold(f64::INFINITY, f64::min)
    }
    /// Least over the speeds the objective counts (reached modes).
    pub fn least_reached(&self) -> f64 {
        self.reached_1_s
            .iter()
            .zip(&self.counted)
            .filter(|(_, c)| **c)
            .map(|(x, _)| *x)
            .fold(f64::INFINITY, f64::min)
    }
    /// Speeds (indices) where some mode is unstable.
    pub fn unstable_count(&self) -> usize {
        self.all_1_s.iter().filter(|d| **d <= 0.0).count()
    }
}

/// The designed damper against its alternatives, per speed.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Comparison {
    /// Name of each alternative and its decay rates: `design`, `base` (the configuration as
    /// given), `passive_non_rotating` and `passive_rotating` (each damper replaced by a passive
    /// damper of the design's effective coefficient, the attitude controller kept), and
    /// `no_damper` (the attitude controller alone).
    pub loops: Vec<(String, LoopDecay)>,
    /// The effective non-rotating coefficient of each designed damper, N s/m.
    pub effective_n_s_m: Vec<(String, f64)>,
}

/// The floor of the modes no allowed design reaches.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Floor {
    /// Least decay rate of the unreached modes over the speeds, 1/s (`+∞`: none).
    pub least_decay_1_s: f64,
    /// Where, rad/s.
    pub speed_rad_s: f64,
    /// Whirl frequency there, rad/s.
    pub frequency_rad_s: f64,
}

/// The outcome of a design.
#[derive(Clone, Debug, Serialize)]
pub struct Design {
    /// The best design found.
    pub best: Evaluation,
    /// How much each continuous parameter of it matters.
    pub sensitivity: Vec<ParameterSensitivity>,
    /// The designed loop's sensitivity functions at the plant input at five speeds of the
    /// range and the worst one, by ascending speed: their peaks and ISO 14839-3 zones (a
    /// margin, reported).
    pub loop_sensitivity: Vec<crate::control::sensitivity::LoopSensitivity>,
    /// Every evaluation, in order.
    pub evaluations: Vec<Evaluation>,
    /// Evaluations on the scan grids (the rest are the optimizer's).
    pub scan_evaluations: usize,
    /// The modes no allowed design reaches.
    pub floor: Floor,
    /// Speeds, rad/s.
    pub speeds_rad_s: Vec<f64>,
    /// The design against its alternatives.
    pub comparison: Comparison,
    /// Whether the designed loop is stable at every speed (every mode).
    pub stable_over_range: bool,
    /// What can be said of any allowed design being stable over the range.
    pub verdict: String,
}

/// A design's values as `path = value, …`.
pub fn describe(params: &[Parameter], values: &[f64]) -> String {
    params
        .iter()
        .zip(values)
        .map(|(p, v)| format!("{} = {}", p.path, v))
        .collect::<Vec<_>>()
        .join(", ")
}

/// Modes of one loop at one speed: whirl speeds (every eigenvalue of the sampled loop), and
/// the alias of their frequencies.
fn loop_modes(
    cl: &ClosedLoop,
    omega: f64,
    sampled: bool,
    extra: &[usize],
) -> Result<(Vec<C64>, f64), ControlError> {
    match cl.sampled_with_delays(extra) {
        Some(s) if sampled => Ok((s.eigenvalues(omega)?, std::f64::consts::TAU / s.period_s())),
        _ => Ok((
            cl.continuous()
                .modes_at(omega)?
                .modes
                .modes
                .iter()
                .map(|m| C64::new(m.frequency_rad_s, m.decay_rate_1_s))
                .collect(),
            f64::INFINITY,
        )),
    }
}

/// Runs `f` over the speed indices on all cores, results in speed order.
fn per_speed<T: Send>(
    n: usize,
    f: impl Fn(usize) -> Result<T, DesignError> + Sync,
) -> Result<Vec<T>, DesignError> {
    let threads = std::thread::available_parallelism()
        .map(|t| t.get())
        .unwrap_or(1)
        .clamp(1, n.max(1));
    let next = std::sync::atomic::AtomicUsize::new(0);
    let out: Mutex<Vec<Option<Result<T, DesignError>>>> =
        Mutex::new((0..n).map(|_| None).collect());
    std::thread::scope(|s| {
        for _ in 0..threads {
            s.spawn(|| loop {
                let i = next.fetch_add(1, Ordering::Relaxed);
                if i >= n {
                    break;
                }
                let r = f(i);
                out.lock().unwrap_or_else(|e| e.into_inner())[i] = Some(r);
            });
        }
    });
    out.into_inner()
        .unwrap_or_else(|e| e.into_inner())
        .into_iter()
        .map(|r| r.expect("every speed is evaluated"))
        .collect()
}

/// Which speeds the objective counts, and the frozen ones' values.
struct Scoring {
    active: Vec<bool>,
    frozen: Vec<(usize, f64)>,
}

struct Evaluator<'a> {
    problem: &'a DesignProblem,
    unreached: Vec<Unreached>,
    record: Mutex<Vec<Evaluation>>,
    cache: Mutex<std::collections::HashMap<Vec<u64>, Evaluation>>,
    scoring: Mutex<Scoring>,
    stop: Option<&'a AtomicBool>,
    progress: &'a (dyn Fn(usize) + Sync),
    /// The sampled loops' matrix exponentials, shared by every candidate's loop (they depend
    /// on the plant, the speed and the control rates, not on the damper gains).
    exponentials: std::sync::Arc<Exponentials>,
    /// The same for each robust sample's plant.
    robust_tables: Mutex<Vec<Arc<Exponentials>>>,
    /// The search's current stage (recorded with each evaluation).
    stage: Mutex<&'static str>,
}

impl Evaluator<'_> {
    /// The closed loop of a candidate, sharing the exponentials of the others.
    fn closed_loop(&self, pt: &DesignPoint, values: &[f64]) -> Result<ClosedLoop, DesignError> {
        Ok(ClosedLoop::new(&pt.system, &pt.control)
            .map_err(self.analysis_err(values, self.problem.speeds_rad_s[0]))?
            .with_shared_exponentials(self.exponentials.clone()))
    }

    /// The builder's fields of a design: its parameters, then the disturbance.
    fn params_of(&self, values: &[f64]) -> Vec<(String, f64)> {
        let mut params: Vec<(String, f64)> = self
            .problem
            .parameters
            .iter()
            .zip(values)
            .map(|(p, v)| (p.path.clone(), *v))
            .collect();
        if let Some(b) = &self.problem.budget {
            params.extend(b.disturbance.iter().cloned());
        }
        params
    }

    fn build(&self, values: &[f64]) -> Result<DesignPoint, DesignError> {
        let params = self.params_of(values);
        (self.problem.build)(&params).map_err(|source| DesignError::Build {
            values: describe(&self.problem.parameters, values),
            source,
        })
    }

    fn analysis_err<'v>(
        &'v self,
        values: &'v [f64],
        w: f64,
    ) -> impl Fn(ControlError) -> DesignError + 'v {
        // the values are described only when an error is
        move |source| DesignError::Analysis {
            values: describe(&self.problem.parameters, values),
            speed_rad_s: w,
            source,
        }
    }

    /// Least decay per speed: (all modes, reached modes, frequency of the least reached).
    fn decays(
        &self,
        cl: &ClosedLoop,
        values: &[f64],
        extra: &[usize],
    ) -> Result<Vec<(f64, f64, f64)>, DesignError> {
        let speeds = &self.problem.speeds_rad_s;
        per_speed(speeds.len(), |i| {
            let w = speeds[i];
            let (l, alias) = loop_modes(cl, w, self.problem.sampled, extra)
                .map_err(self.analysis_err(values, w))?;
            let all = l.iter().map(|x| x.im).fold(f64::INFINITY, f64::min);
            // the sampled loop's deadbeat eigenvalues (held outputs and delay lines that a
            // sample resets: |μ| below e⁻²⁵ over the hyperperiod) are not modes
            let deadbeat = DEADBEAT * alias / std::f64::consts::TAU;
            let mut reached = (f64::INFINITY, f64::NAN);
            for x in &l {
                if x.im < deadbeat && !self.unreached[i].holds(*x, alias) && x.im < reached.0 {
                    reached = (x.im, x.re);
                }
            }
            Ok((all, reached.0, reached.1))
        })
    }

    fn set_stage(&self, stage: &'static str) {
        *self.stage.lock().unwrap_or_else(|e| e.into_inner()) = stage;
    }

    /// A design's objective and every constraint.
    fn evaluate(&self, values: &[f64]) -> Result<Evaluation, DesignError> {
        self.evaluate_with(values, true)
    }

    /// A design's objective and the constraints of its linear analysis; the costly ones (the
    /// nonlinear budget run, the robust samples) only if `costly`.
    fn evaluate_with(&self, values: &[f64], costly: bool) -> Result<Evaluation, DesignError> {
        if self.stop.is_some_and(|s| s.load(Ordering::Relaxed)) {
            return Err(DesignError::Interrupted(self.record.lock().unwrap().len()));
        }
        let key: Vec<u64> = values.iter().map(|v| v.to_bits()).collect();
        let cached = self
            .cache
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .get(&key)
            .cloned();
        if let Some(mut e) = cached {
            self.summarize(&mut e);
            if costly && e.violation == 0.0 && self.incomplete(&e) {
                // the speeds the search counts have changed: now it meets the linear
                // constraints, and the costly ones are checked
                let pt = self.build(values)?;
                self.complete(&pt, &mut e)?;
                self.cache
                    .lock()
                    .unwrap_or_else(|e| e.into_inner())
                    .insert(key, e.clone());
            }
            return Ok(e);
        }
        let pb = &self.problem;
        let pt = self.build(values)?;
        let ids = pt.control.controller_ids();
        let none = vec![0usize; ids.len()];
        let cl = self.closed_loop(&pt, values)?;
        let d = self.decays(&cl, values, &none)?;
        let extra = delay_margin_samples(&pt.control, &pb.constraints);
        let mut delayed = Vec::new();
        if extra.iter().any(|x| *x > 0) {
            delayed = self
                .decays(&cl, values, &extra)?
                .into_iter()
                .map(|x| x.1)
                .collect();
        }
        let mut lagged = Vec::new();
        if let Some(f) = pb.constraints.actuator_bandwidth_hz {
            let mut spec = pt.control.clone();
            for dm in &mut spec.dampers {
                dm.bandwidth_hz = f;
            }
            let lcl = ClosedLoop::new(&pt.system, &spec)
                .map_err(self.analysis_err(values, pb.speeds_rad_s[0]))?;
            lagged = self
                .decays(&lcl, values, &none)?
                .into_iter()
                .map(|x| x.0)
                .collect();
        }
        let mut e = Evaluation {
            values: values.to_vec(),
            budget_n: None,
            least_decay_1_s: f64::NAN,
            worst_speed_rad_s: f64::NAN,
            worst_frequency_rad_s: f64::NAN,
            least_decay_all_1_s: d.iter().map(|x| x.0).fold(f64::INFINITY, f64::min),
            delayed_least_decay_1_s: None,
            lagged_least_decay_1_s: None,
            robust_met: None,
            violations: Vec::new(),
            stage: self
                .stage
                .lock()
                .unwrap_or_else(|e| e.into_inner())
                .to_string(),
            peak_force_n: None,
            box_limited: false,
            run_stopped: None,
            violation: f64::NAN,
            per_speed: d,
            delayed_per_speed: delayed,
            lagged_per_speed: lagged,
            budget_violation: 0.0,
            budget_violations: Vec::new(),
        };
        self.summarize(&mut e);
        if costly {
            self.complete(&pt, &mut e)?;
        }
        self.cache
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .insert(key, e.clone());
        let mut rec = self.record.lock().unwrap_or_else(|e| e.into_inner());
        rec.push(e.clone());
        (self.progress)(rec.len());
        Ok(e)
    }

    /// Whether a costly check (the force-budget run, the robust samples) is still to be made.
    fn incomplete(&self, e: &Evaluation) -> bool {
        (self.problem.budget.is_some() && e.peak_force_n.is_none())
            || (self.problem.constraints.robust.is_some() && e.robust_met.is_none())
    }

    /// The costly checks of a design that meets the cheap ones: the force-budget run, then,
    /// if it still meets every constraint, the robust samples.
    fn complete(&self, pt: &DesignPoint, e: &mut Evaluation) -> Result<(), DesignError> {
        self.run_budget(pt, e, false)?;
        self.run_robust(e, false)
    }

    /// The costly checks of a design whatever it misses already (the search's least
    /// violation, so that it names every constraint it misses).
    fn complete_anyway(&self, e: &mut Evaluation) -> Result<(), DesignError> {
        let pt = self.build(&e.values)?;
        self.run_budget(&pt, e, true)?;
        self.run_robust(e, true)
    }

    /// The robust constraint of a design that meets every other one (and has not had it
    /// yet): how many of the samples keep the decay constraint at every speed.
    fn run_robust(&self, e: &mut Evaluation, anyway: bool) -> Result<(), DesignError> {
        let Some(r) = &self.problem.constraints.robust else {
            return Ok(());
        };
        if e.robust_met.is_some() || (e.violation > 0.0 && !anyway) {
            return Ok(());
        }
        let pb = self.problem;
        let values = e.values.clone();
        let min = pb.constraints.min_decay_rate_1_s;
        let speeds = &pb.speeds_rad_s;
        let tables = self.robust_exponentials(r.samples.len());
        let met = per_speed(r.samples.len(), |k| {
            if self.stop.is_some_and(|s| s.load(Ordering::Relaxed)) {
                return Ok(false);
            }
            let mut params = self.params_of(&values);
            params.extend(r.samples[k].iter().cloned());
            let pt = (pb.build)(&params).map_err(|source| DesignError::Build {
                values: format!(
                    "{} (uncertainty sample {})",
                    describe(&pb.parameters, &values),
                    k + 1
                ),
                source,
            })?;
            let cl = ClosedLoop::new(&pt.system, &pt.control)
                .map_err(self.analysis_err(&values, speeds[0]))?
                .with_shared_exponentials(tables[k].clone());
            let none = vec![0usize; pt.control.controller_ids().len()];
            for &w in speeds {
                let (l, _) =
                    loop_modes(&cl, w, pb.sampled, &none).map_err(self.analysis_err(&values, w))?;
                if l.iter().any(|x| x.im < min) {
                    return Ok(false);
                }
            }
            Ok(true)
        })?;
        if self.stop.is_some_and(|s| s.load(Ordering::Relaxed)) {
            return Err(DesignError::Interrupted(self.record.lock().unwrap().len()));
        }
        e.robust_met = Some((met.iter().filter(|m| **m).count(), met.len()));
        self.summarize(e);
        Ok(())
    }

    /// The shared exponentials of each robust sample's loop (the samples change the plant,
    /// the candidates only the gains).
    fn robust_exponentials(&self, n: usize) -> Vec<Arc<Exponentials>> {
        let mut t = self.robust_tables.lock().unwrap_or_else(|e| e.into_inner());
        if t.len() < n {
            t.resize_with(n, Default::default);
        }
        t.clone()
    }

    /// The nonlinear force-budget run of a design that meets the linear constraints (and has
    /// not had its run yet): its peak force, sized budget and violation added to `e`, and `e`
    /// summarized again. A design that misses a linear constraint is infeasible whatever its
    /// force: it gets no run (its `peak_force_n` stays `None`).
    fn run_budget(
        &self,
        pt: &DesignPoint,
        e: &mut Evaluation,
        anyway: bool,
    ) -> Result<(), DesignError> {
        let Some(b) = &self.problem.budget else {
            return Ok(());
        };
        if e.peak_force_n.is_some() || (e.violation > 0.0 && !anyway) {
            return Ok(());
        }
        let values = e.values.clone();
        let values = &values[..];
        let mut violation = 0.0;
        let (mut boxed, mut stopped) = (false, None);
        let mut spec = pt.control.clone();
        // the QP's exact shortcut where its maps exist (Clarabel then solves only the steps
        // where a limit binds): the same commands, to the solver's tolerance, at a fraction of
        // the cost
        for d in &mut spec.dampers {
            d.qp_shortcut |= d.shortcut_maps().is_some();
        }
        let dspec = &mut spec.dampers[b.damper];
        let configured = dspec.f_total_n;
        dspec.f_total_n = f64::INFINITY;
        let opts = LoopOptions {
            duration_s: b.duration_s,
            // DOP853 takes 12 evaluations a step
            max_rhs_evaluations: b.max_steps.saturating_mul(12),
            ..pt.loop_options.clone()
        };
        let r = run_closed_loop(&pt.system, &pt.initial_state, &spec, &opts)
            .map_err(self.analysis_err(values, f64::NAN))?;
        let name = format!("{}.", spec.dampers[b.damper].name);
        let cols: Vec<usize> = r
            .command_names
            .iter()
            .enumerate()
            .filter(|(_, n)| n.starts_with(&name))
            .map(|(i, _)| i)
            .collect();
        let acts = &spec.dampers[b.damper].actuators;
        let mut p = 0.0f64;
        for row in &r.commands {
            let n2: f64 = cols.iter().map(|&c| row[c] * row[c]).sum();
            p = p.max(n2.sqrt());
            for (j, &c) in cols.iter().enumerate() {
                let a = &acts[j];
                let u = row[c];
                if (a.max_n.is_finite() && u >= a.max_n * (1.0 - 1e-9))
                    || (a.min_n.is_finite() && u <= a.min_n * (1.0 - 1e-9))
                {
                    boxed = true;
                }
            }
        }
        let mut named = Vec::new();
        if let Some((t, why)) = &r.stopped {
            stopped = Some(format!("at {t} s: {why}"));
            violation += 1.0;
            named.push(Violation {
                constraint: "budget".into(),
                required: format!("the nonlinear run over {} s", b.duration_s),
                achieved: format!("stopped at {t} s: {why}"),
                short_by: b.duration_s - t,
            });
        }
        let limit = b.size_within_n.map_or(configured, |(_, hi)| hi);
        if p > limit {
            violation += p / limit - 1.0;
            named.push(Violation {
                constraint: "budget".into(),
                required: format!("peak force at most {limit} N"),
                achieved: format!("{p} N"),
                short_by: p - limit,
            });
        }
        let budget = match b.size_within_n {
            Some((lo, hi)) => lo.max(p).min(hi),
            None => configured,
        };
        if boxed {
            violation += 0.1;
            named.push(Violation {
                constraint: "budget".into(),
                required: "no actuator at its box limit".into(),
                achieved: "an actuator reached its limit".into(),
                short_by: 0.0,
            });
        }
        e.peak_force_n = Some(p);
        e.budget_n = Some(budget);
        e.box_limited = boxed;
        e.run_stopped = stopped;
        e.budget_violation = violation;
        e.budget_violations = named;
        self.summarize(e);
        Ok(())
    }

    /// The objective and the violations of `e` on the speeds the search counts now.
    fn summarize(&self, e: &mut Evaluation) {
        let sc = self.scoring.lock().unwrap_or_else(|e| e.into_inner());
        let pb = self.problem;
        let c = &pb.constraints;
        let speeds = &pb.speeds_rad_s;
        let (mut least, mut at, mut freq) = (f64::INFINITY, f64::NAN, f64::NAN);
        for (i, (_, r, f)) in e.per_speed.iter().enumerate() {
            if sc.active[i] && *r < least {
                (least, at, freq) = (*r, speeds[i], *f);
            }
        }
        let mut violations = Vec::new();
        let mut violation = e.budget_violation;
        // every mode, every speed
        let (mut all, mut all_at) = (f64::INFINITY, f64::NAN);
        for (i, (a, _, _)) in e.per_speed.iter().enumerate() {
            if *a < all {
                (all, all_at) = (*a, speeds[i]);
            }
        }
        if all < c.min_decay_rate_1_s {
            violation += c.min_decay_rate_1_s - all;
            violations.push(Violation {
                constraint: "min_decay_rate_1_s".into(),
                required: format!(
                    "every mode's decay rate at least {} 1/s at every speed",
                    c.min_decay_rate_1_s
                ),
                achieved: format!("{all} 1/s at {all_at} rad/s"),
                short_by: c.min_decay_rate_1_s - all,
            });
        }
        e.delayed_least_decay_1_s = None;
        if !e.delayed_per_speed.is_empty() {
            let jd = e
                .delayed_per_speed
                .iter()
                .zip(&sc.active)
                .filter(|(_, a)| **a)
                .map(|(x, _)| *x)
                .fold(f64::INFINITY, f64::min);
            // the margin holds where the loop is stable with and without the extra delay
            let short = (-least.min(jd)).max(0.0);
            if short > 0.0 {
                violation += short;
                violations.push(Violation {
                    constraint: "min_delay_margin".into(),
                    required: delay_margin_words(c),
                    achieved: format!(
                        "least decay rate of the reached modes {} 1/s with the extra delay, {least} 1/s without",
                        jd
                    ),
                    short_by: short,
                });
            }
            e.delayed_least_decay_1_s = Some(jd);
        }
        e.lagged_least_decay_1_s = None;
        if let (Some(f), false) = (c.actuator_bandwidth_hz, e.lagged_per_speed.is_empty()) {
            let jl = e
                .lagged_per_speed
                .iter()
                .copied()
                .fold(f64::INFINITY, f64::min);
            if jl < 0.0 {
                violation += -jl;
                violations.push(Violation {
                    constraint: "actuator_bandwidth_hz".into(),
                    required: format!("stable at every speed with actuators of {f} Hz bandwidth"),
                    achieved: format!("least decay rate {jl} 1/s with them"),
                    short_by: -jl,
                });
            }
            e.lagged_least_decay_1_s = Some(jl);
        }
        let mut frozen_short = 0.0;
        for &(i, v) in &sc.frozen {
            frozen_short += (v - pb.insensitive_1_s - e.per_speed[i].1).max(0.0);
        }
        if frozen_short > 0.0 {
            violation += frozen_short;
            violations.push(Violation {
                constraint: "frozen_speeds".into(),
                required: format!(
                    "the speeds left to the floor fall by at most {} 1/s",
                    pb.insensitive_1_s
                ),
                achieved: format!("they fall by {frozen_short} 1/s more in all"),
                short_by: frozen_short,
            });
        }
        violations.extend(e.budget_violations.iter().cloned());
        if let (Some(r), Some((met, n))) = (&c.robust, e.robust_met) {
            // as an uncertainty study judges it: the lower end of the probability's interval
            let low = r.lower_bound(met, n);
            if low < r.min_probability {
                violation += ROBUST_WEIGHT * (r.min_probability - low);
                violations.push(Violation {
                    constraint: "required_probability".into(),
                    required: format!(
                        "the probability that every decay rate is at least {} 1/s at every speed at least {} (the lower end of its {} interval over {n} uncertainty samples)",
                        c.min_decay_rate_1_s, r.min_probability, r.sampling.confidence
                    ),
                    achieved: format!("{met} of {n} samples, interval from {low}"),
                    short_by: r.min_probability - low,
                });
            }
        }
        e.least_decay_1_s = least;
        e.worst_speed_rad_s = at;
        e.worst_frequency_rad_s = freq;
        e.violation = violation;
        e.violations = violations;
    }
}

/// Decay over one hyperperiod (`−ln |μ|`) from which a sampled loop's eigenvalue is deadbeat.
const DEADBEAT: f64 = 25.0;

/// Maps a unit coordinate to a parameter value.
fn from_unit(a: &Allowed, t: f64) -> f64 {
    match a {
        Allowed::Interval { lower, upper, log } => {
            let t = t.clamp(0.0, 1.0);
            if *log {
                (lower.ln() + t * (upper.ln() - lower.ln())).exp()
            } else {
                lower + t * (upper - lower)
            }
        }
        Allowed::Values(v) => v[0],
    }
}

/// The unit coordinate of a parameter value (inverse of [`from_unit`]).
fn to_unit(a: &Allowed, v: f64) -> f64 {
    match a {
        Allowed::Interval { lower, upper, log } => if *log {
            (v.ln() - lower.ln()) / (upper.ln() - lower.ln())
        } else {
            (v - lower) / (upper - lower)
        }
        .clamp(0.0, 1.0),
        Allowed::Values(_) => 0.0,
    }
}

/// The argmin problem: cost of a point in unit coordinates of the continuous parameters.
struct Objective<'a, 'e> {
    eval: &'a Evaluator<'e>,
    fixed: Vec<f64>,
    continuous: Vec<usize>,
    error: Mutex<Option<DesignError>>,
}

impl Objective<'_, '_> {
    fn values(&self, t: &[f64]) -> Vec<f64> {
        let mut v = self.fixed.clone();
        for (k, &i) in self.continuous.iter().enumerate() {
            v[i] = from_unit(&self.eval.problem.parameters[i].allowed, t[k]);
        }
        v
    }
    fn cost_of(&self, t: &[f64]) -> f64 {
        // outside the box: the cost at the box plus the distance, so the simplex turns back
        let outside: f64 = t.iter().map(|x| (x - x.clamp(0.0, 1.0)).abs()).sum();
        match self.eval.evaluate(&self.values(t)) {
            Ok(e) => e.cost() + PENALTY * outside,
            Err(e) => {
                let mut slot = self.error.lock().unwrap_or_else(|e| e.into_inner());
                if slot.is_none() {
                    *slot = Some(e);
                }
                f64::INFINITY
            }
        }
    }
}

struct Scalar<'o, 'a, 'e>(&'o Objective<'a, 'e>);

impl argmin::core::CostFunction for Scalar<'_, '_, '_> {
    type Param = f64;
    type Output = f64;
    fn cost(&self, t: &f64) -> Result<f64, argmin::core::Error> {
        Ok(self.0.cost_of(&[*t]))
    }
}

fn better(a: &Evaluation, b: &Evaluation) -> bool {
    a.cost() < b.cost()
}

/// Searches the allowed designs (see the module documentation). `progress` is called with the
/// number of evaluations done; `stop` ends the search early with [`DesignError::Interrupted`].
///
/// The search runs in at most two stages. After the first, each continuous parameter of the
/// optimum is moved one scan step either way; where the optimum's least decay rate is least at a
/// speed that none of these moves changes by [`DesignProblem::insensitive_1_s`] (a mode the
/// parameters barely reach, such as a pointing mode a tilt damper couples to weakly), the
/// speeds no move changes that much are frozen: they join the floor, must not fall by more than
/// that tolerance, and the search runs again on the other speeds (the scan is not solved again).
pub fn design(
    problem: &DesignProblem,
    stop: Option<&AtomicBool>,
    progress: &(dyn Fn(usize) + Sync),
) -> Result<Design, DesignError> {
    let params = &problem.parameters;
    let base_values: Vec<f64> = params.iter().map(|p| p.base_value).collect();
    let (ev, mut floor) = evaluator(problem, stop, progress)?;
    let continuous: Vec<usize> = (0..params.len())
        .filter(|&i| matches!(params[i].allowed, Allowed::Interval { .. }))
        .collect();
    let k = continuous.len();
    let per_dim = if k == 0 {
        1
    } else if k == 1 {
        problem.scan_points.max(3)
    } else {
        ((problem.scan_points as f64).powf(1.0 / k as f64).round() as usize).max(3)
    };
    let mut best = search(&ev, &base_values, &continuous, per_dim, ("scan", "refine"))?;
    let scans = combos(params) * per_dim.pow(k as u32);
    if k > 0 {
        let h = 1.0 / (per_dim - 1) as f64;
        let t: Vec<f64> = continuous
            .iter()
            .map(|&i| to_unit(&params[i].allowed, best.values[i]))
            .collect();
        ev.set_stage("probe");
        let mut moved = vec![0.0f64; problem.speeds_rad_s.len()];
        for d in 0..k {
            for sign in [-1.0, 1.0] {
                let mut u = t.clone();
                u[d] = (u[d] + sign * h).clamp(0.0, 1.0);
                let mut v = best.values.clone();
                for (j, &i) in continuous.iter().enumerate() {
                    v[i] = from_unit(&params[i].allowed, u[j]);
                }
                let e = ev.evaluate(&v)?;
                for (m, (x, y)) in moved
                    .iter_mut()
                    .zip(e.per_speed.iter().zip(&best.per_speed))
                {
                    *m = m.max((x.1 - y.1).abs());
                }
            }
        }
        let insensitive: Vec<bool> = moved.iter().map(|m| *m < problem.insensitive_1_s).collect();
        let worst = problem
            .speeds_rad_s
            .iter()
            .position(|w| *w == best.worst_speed_rad_s);
        if worst.is_some_and(|i| insensitive[i]) && insensitive.iter().any(|x| !x) {
            {
                let mut sc = ev.scoring.lock().unwrap_or_else(|e| e.into_inner());
                sc.active = insensitive.iter().map(|x| !x).collect();
                sc.frozen = (0..insensitive.len())
                    .filter(|&i| insensitive[i])
                    .map(|i| (i, best.per_speed[i].1))
                    .collect();
            }
            let second = search(
                &ev,
                &best.values,
                &continuous,
                per_dim,
                ("rescan", "rerefine"),
            )?;
            let mut first = best.clone();
            ev.summarize(&mut first);
            best = if better(&first, &second) {
                first
            } else {
                second
            };
        }
    }
    // the frozen speeds belong to the floor
    {
        let sc = ev.scoring.lock().unwrap_or_else(|e| e.into_inner());
        for &(i, _) in &sc.frozen {
            let x = best.per_speed[i].1;
            if x < floor.least_decay_1_s {
                floor = Floor {
                    least_decay_1_s: x,
                    speed_rad_s: problem.speeds_rad_s[i],
                    frequency_rad_s: best.per_speed[i].2,
                };
            }
        }
    }
    if !best.feasible() {
        ev.complete_anyway(&mut best)?;
    }
    ev.set_stage("sensitivity");
    let sensitivity = continuous
        .iter()
        .map(|&i| sensitivity_of(&ev, &best, i))
        .collect::<Result<Vec<_>, _>>()?;
    let mut evaluations = std::mem::take(&mut *ev.record.lock().unwrap_or_else(|e| e.into_inner()));
    for e in evaluations.iter_mut() {
        ev.summarize(e);
    }
    let comparison = compare(&ev, &best, &base_values)?;
    let loop_sensitivity = sensitivity_margins(&ev, &best)?;
    let design_loop = &comparison.loops[0].1;
    let stable_over_range = design_loop.all_1_s.iter().all(|d| *d > 0.0);
    let range = format!(
        "{}–{} rad/s",
        problem.speeds_rad_s[0],
        problem.speeds_rad_s[problem.speeds_rad_s.len() - 1]
    );
    let verdict = if floor.least_decay_1_s <= 0.0 {
        format!(
            "no design of the allowed parameters is stable over {range}: modes the parameters do not move, or move by less than {} 1/s, are unstable (least decay rate {:.6} 1/s at {} rad/s, whirl {:.3} rad/s)",
            problem.insensitive_1_s, floor.least_decay_1_s, floor.speed_rad_s, floor.frequency_rad_s
        )
    } else if stable_over_range && best.feasible() {
        format!("the design is stable over {range} within the constraints")
    } else if stable_over_range {
        format!("the design is stable over {range} but violates a constraint; no feasible design was found")
    } else if best.least_decay_1_s.is_finite() {
        format!(
            "no stable design was found over {range}: the best least decay rate of the modes the parameters move is {:.6} 1/s at {} rad/s",
            best.least_decay_1_s, best.worst_speed_rad_s
        )
    } else {
        format!("no stable design was found over {range}, and the parameters move no mode")
    };
    Ok(Design {
        best,
        sensitivity,
        loop_sensitivity,
        evaluations,
        scan_evaluations: scans,
        floor,
        speeds_rad_s: problem.speeds_rad_s.clone(),
        comparison,
        stable_over_range,
        verdict,
    })
}

/// Number of combinations of the listed values.
fn combos(params: &[Parameter]) -> usize {
    params
        .iter()
        .map(|p| match &p.allowed {
            Allowed::Values(v) => v.len(),
            _ => 1,
        })
        .product()
}

/// One stage: every combination of the listed values, each with its scan of the continuous
/// parameters and a refinement from the scan's best point; the best design of them all.
fn search(
    ev: &Evaluator<'_>,
    start: &[f64],
    continuous: &[usize],
    per_dim: usize,
    stages: (&'static str, &'static str),
) -> Result<Evaluation, DesignError> {
    let params = &ev.problem.parameters;
    let listed: Vec<usize> = (0..params.len())
        .filter(|&i| matches!(params[i].allowed, Allowed::Values(_)))
        .collect();
    let k = continuous.len();
    let mut best: Option<Evaluation> = None;
    for mut c in 0..combos(params) {
        let mut fixed = start.to_vec();
        for &i in listed.iter().rev() {
            if let Allowed::Values(v) = &params[i].allowed {
                fixed[i] = v[c % v.len()];
                c /= v.len();
            }
        }
        let obj = Objective {
            eval: ev,
            fixed,
            continuous: continuous.to_vec(),
            error: Mutex::new(None),
        };
        ev.set_stage(stages.0);
        let mut scan_best: Option<(Vec<f64>, Evaluation)> = None;
        for g in 0..per_dim.pow(k as u32) {
            let mut t = vec![0.0; k];
            let mut r = g;
            for tk in t.iter_mut() {
                *tk = (r % per_dim) as f64 / (per_dim - 1).max(1) as f64;
                r /= per_dim;
            }
            let e = ev.evaluate(&obj.values(&t))?;
            if scan_best.as_ref().is_none_or(|(_, b)| better(&e, b)) {
                scan_best = Some((t, e));
            }
        }
        let (t0, e0) = scan_best.expect("the scan has a point");
        if best.as_ref().is_none_or(|b| better(&e0, b)) {
            best = Some(e0);
        }
        if k == 0 {
            continue;
        }
        let h = 1.0 / (per_dim - 1) as f64;
        ev.set_stage(stages.1);
        let found: Vec<f64> = if k == 1 {
            let (a, b) = ((t0[0] - h).max(0.0), (t0[0] + h).min(1.0));
            let solver = argmin::solver::brent::BrentOpt::new(a, b).set_tolerance(1e-8, 1e-7);
            let r = argmin::core::Executor::new(Scalar(&obj), solver)
                .configure(|s| s.max_iters(100))
                .run()
                .map_err(|e| DesignError::Optimizer(e.to_string()))?;
            vec![r.state.best_param.unwrap_or(t0[0])]
        } else {
            let mut simplex = vec![t0.clone()];
            for d in 0..k {
                let mut v = t0.clone();
                v[d] += if v[d] + h <= 1.0 { h } else { -h };
                simplex.push(v);
            }
            let solver = argmin::solver::neldermead::NelderMead::new(simplex)
                .with_sd_tolerance(1e-10)
                .map_err(|e| DesignError::Optimizer(e.to_string()))?;
            let r = argmin::core::Executor::new(ObjRef(&obj), solver)
                .configure(|s| s.max_iters(200))
                .run()
                .map_err(|e| DesignError::Optimizer(e.to_string()))?;
            r.state.best_param.unwrap_or(t0)
        };
        if let Some(e) = obj.error.lock().unwrap_or_else(|e| e.into_inner()).take() {
            return Err(e);
        }
        let clamped: Vec<f64> = found.iter().map(|x| x.clamp(0.0, 1.0)).collect();
        let e = ev.evaluate(&obj.values(&clamped))?;
        if best.as_ref().is_none_or(|b| better(&e, b)) {
            best = Some(e);
        }
    }
    Ok(best.expect("at least one design is evaluated"))
}

struct ObjRef<'o, 'a, 'e>(&'o Objective<'a, 'e>);

impl argmin::core::CostFunction for ObjRef<'_, '_, '_> {
    type Param = Vec<f64>;
    type Output = f64;
    fn cost(&self, t: &Vec<f64>) -> Result<f64, argmin::core::Error> {
        Ok(self.0.cost_of(t))
    }
}

/// Evaluates designs (objective and constraints, with the unreached modes as [`design`] finds
/// them) outside a search: what a comparison with a grid of designs needs.
pub fn evaluate_designs(
    problem: &DesignProblem,
    designs: &[Vec<f64>],
) -> Result<Vec<Evaluation>, DesignError> {
    let (ev, _) = evaluator(problem, None, &|_| {})?;
    designs.iter().map(|v| ev.evaluate(v)).collect()
}

/// The evaluator of a problem: the modes no allowed design moves (the same at the lowest, the
/// highest and the base values of every parameter) found first.
fn evaluator<'a>(
    problem: &'a DesignProblem,
    stop: Option<&'a AtomicBool>,
    progress: &'a (dyn Fn(usize) + Sync),
) -> Result<(Evaluator<'a>, Floor), DesignError> {
    let params = &problem.parameters;
    let probes: Vec<Vec<f64>> = vec![
        params.iter().map(|p| p.extremes().0).collect(),
        params.iter().map(|p| p.extremes().1).collect(),
        params.iter().map(|p| p.base_value).collect(),
    ];
    let n = problem.speeds_rad_s.len();
    let bare = Evaluator {
        problem,
        unreached: vec![Unreached::default(); n],
        record: Mutex::new(Vec::new()),
        cache: Mutex::new(Default::default()),
        scoring: Mutex::new(Scoring {
            active: vec![true; n],
            frozen: Vec::new(),
        }),
        stop,
        progress,
        exponentials: Default::default(),
        robust_tables: Mutex::new(Vec::new()),
        stage: Mutex::new("scan"),
    };
    let (unreached, floor) = unreached_modes(&bare, &probes)?;
    Ok((Evaluator { unreached, ..bare }, floor))
}

fn unreached_modes(
    bare: &Evaluator<'_>,
    probes: &[Vec<f64>],
) -> Result<(Vec<Unreached>, Floor), DesignError> {
    let problem = bare.problem;
    let mut probe_modes = Vec::new();
    for v in probes {
        let pt = bare.build(v)?;
        let nc = linear_controllers(&pt.system, &pt.control, problem.speeds_rad_s[0], 1.0)
            .map_err(bare.analysis_err(v, problem.speeds_rad_s[0]))?
            .len();
        let none = vec![0usize; nc];
        let speeds = &problem.speeds_rad_s;
        let cl = bare.closed_loop(&pt, v)?;
        probe_modes.push(per_speed(speeds.len(), |i| {
            loop_modes(&cl, speeds[i], problem.sampled, &none)
                .map_err(bare.analysis_err(v, speeds[i]))
        })?);
    }
    let mut unreached = Vec::new();
    let mut floor = Floor {
        least_decay_1_s: f64::INFINITY,
        speed_rad_s: f64::NAN,
        frequency_rad_s: f64::NAN,
    };
    for i in 0..problem.speeds_rad_s.len() {
        let (first, alias0) = &probe_modes[0][i];
        let mut alias = *alias0;
        for pm in &probe_modes[1..] {
            alias = alias.min(pm[i].1);
        }
        let lambdas: Vec<C64> = first
            .iter()
            .copied()
            .filter(|l| {
                probe_modes[1..].iter().all(|pm| {
                    pm[i]
                        .0
                        .iter()
                        .any(|m| aliased_distance(*l, *m, alias) <= UNMOVED * l.norm().max(1.0))
                })
            })
            .collect();
        for l in &lambdas {
            if l.im < floor.least_decay_1_s {
                floor = Floor {
                    least_decay_1_s: l.im,
                    speed_rad_s: problem.speeds_rad_s[i],
                    frequency_rad_s: l.re,
                };
            }
        }
        unreached.push(Unreached { lambdas, alias });
    }
    Ok((unreached, floor))
}

/// The design, the base and the passive alternatives, per speed.
fn compare(
    ev: &Evaluator<'_>,
    best: &Evaluation,
    base_values: &[f64],
) -> Result<Comparison, DesignError> {
    let pb = ev.problem;
    let designed = ev.build(&best.values)?;
    let base = ev.build(base_values)?;
    let err = |w: f64| ev.analysis_err(&best.values, w);
    let sys = &designed.system;
    let spec = &designed.control;
    let nonrot = passive_equivalent(sys, spec).map_err(err(f64::NAN))?;
    let rot = passive_rotating(sys, spec).map_err(err(f64::NAN))?;
    let attitude_only = ControlSpec {
        dampers: Vec::new(),
        ..spec.clone()
    };
    let decay = |s: &System, c: &ControlSpec| -> Result<LoopDecay, DesignError> {
        let nc = linear_controllers(s, c, pb.speeds_rad_s[0], 1.0)
            .map_err(err(pb.speeds_rad_s[0]))?
            .len();
        let none = vec![0usize; nc];
        let cl = ClosedLoop::new(s, c)
            .map_err(err(pb.speeds_rad_s[0]))?
            .with_shared_exponentials(ev.exponentials.clone());
        let v = ev.decays(&cl, &best.values, &none)?;
        Ok(LoopDecay {
            all_1_s: v.iter().map(|x| x.0).collect(),
            reached_1_s: v.iter().map(|x| x.1).collect(),
            counted: ev
                .scoring
                .lock()
                .unwrap_or_else(|e| e.into_inner())
                .active
                .clone(),
        })
    };
    let loops = vec![
        ("design".to_string(), decay(sys, spec)?),
        ("base".to_string(), decay(&base.system, &base.control)?),
        (
            "passive_non_rotating".to_string(),
            decay(&nonrot, &attitude_only)?,
        ),
        ("passive_rotating".to_string(), decay(&rot, &attitude_only)?),
        ("no_damper".to_string(), decay(sys, &attitude_only)?),
    ];
    let effective_n_s_m = spec
        .dampers
        .iter()
        .map(|d| {
            let e = effective_damping(d);
            (d.name.clone(), e.lateral_n_s_m())
        })
        .collect();
    Ok(Comparison {
        loops,
        effective_n_s_m,
    })
}
