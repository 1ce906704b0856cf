//! Batch stability studies: the points of a sweep, the analysis of each point (Campbell diagram,
//! thresholds, critical speeds, margins against requirements), resume and shards.
//!
//! A [`Study`] holds the speed grid, the operating speed, the requirements and its points: built-in
//! systems ([`Points::Systems`]) or a grid of swept parameters whose systems a closure builds
//! ([`Points::Grid`]; [`Study::sweep`] from Rust, `crate::config::study` from a study file).
//! [`run`] analyses the points on all cores and hands each finished one to a [`PointStore`]
//! (the output layer's folder of point files gives resume after interruption; [`MemoryStore`]
//! keeps them in memory); [`Report::assemble`] joins them.

pub mod design;
pub mod uncertainty;

use crate::analysis::campbell::{campbell_with, Branch, Campbell, CampbellOptions};
use crate::analysis::linear::{modes, Direction, LinearError, ModeKind};
use crate::config::error::ConfigError;
use crate::control::closed_loop::LoopOptions;
use crate::control::spin_up::{SpinUpSpec, SpinUpSummary};
use crate::control::{ClosedLoopCampbell, ControlSpec, Loop};
use crate::model::system::System;
use serde::{Deserialize, Serialize};
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use thiserror::Error;

/// Study errors.
#[derive(Debug, Error)]
pub enum StudyError {
    /// File access.
    #[error("{path}: {source}")]
    Io {
        /// Path.
        path: String,
        /// Cause.
        source: std::io::Error,
    },
    /// A study or design file's TOML syntax or shape, or a value out of range.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// The run was stopped before every point was done (the done ones are kept).
    #[error("interrupted with {done} of {total} points done")]
    Interrupted {
        /// Points done (saved).
        done: usize,
        /// Points of the run.
        total: usize,
    },
    /// A point of a sweep or a sample gives an invalid system.
    #[error("study point {index} ({params}): {source}")]
    Point {
        /// Point index.
        index: usize,
        /// Parameter values.
        params: String,
        /// Why the point's system is invalid (a configuration error for study files).
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    /// The linear analysis failed.
    #[error("point {index}: {source}")]
    Linear {
        /// Point index.
        index: usize,
        /// Cause.
        source: LinearError,
    },
    /// Output folder belongs to another study, or parts do not fit together.
    #[error("{0}")]
    Mismatch(String),
}

/// The [`StudyError::Io`] of a file.
pub(crate) fn io_error(path: &Path, e: std::io::Error) -> StudyError {
    StudyError::Io {
        path: path.display().to_string(),
        source: e,
    }
}

/// Required margins at the operating speed.
#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq)]
pub struct Requirements {
    /// Least decay rate of any mode, 1/s.
    pub min_decay_rate_1_s: Option<f64>,
    /// Least decay rate of every mode at every speed of the study's range, 1/s: of the
    /// closed loop (the lesser of the continuous and the sampled loop) in a study with
    /// controllers, of the plant otherwise.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub min_decay_rate_over_range_1_s: Option<f64>,
    /// Least damping ratio of any mode.
    pub min_damping_ratio: Option<f64>,
    /// Least ratio of the lowest instability threshold to the operating speed.
    pub min_threshold_ratio: Option<f64>,
    /// Least logarithmic decrement of any whirling mode over the operating speed range (API
    /// 684's stability criterion; 0.1 is its usual screening value).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub min_log_decrement: Option<f64>,
    /// Required separation of the synchronous critical speeds from the operating speed range.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub separation: Option<SeparationRule>,
    /// Largest relative lateral whirl of the centres of mass allowed during the spin-up, m
    /// ([`SpinUpSummary::relative_lateral_m`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_spin_up_whirl_m: Option<f64>,
    /// Largest norm of a damper's actuator commands allowed during the spin-up, N
    /// ([`SpinUpSummary::force_norm_n`], the largest over the dampers).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_spin_up_force_n: Option<f64>,
}

/// The separation margin a synchronous critical speed must keep from the operating speed range.
#[derive(Clone, Copy, Debug, Serialize, Deserialize, PartialEq)]
#[serde(rename_all = "snake_case")]
pub enum SeparationRule {
    /// API 617's rule from the amplification factor `AF ≈ 1/(2ζ)`: none below `AF = 2.5`, else
    /// `17 (1 − 1/(AF − 1.5))` % below the range and `10 + 17 (1 − 1/(AF − 1.5))` % above it.
    Api617,
    /// The same margin, in percent, for every critical speed.
    Percent(f64),
}

impl SeparationRule {
    /// The required margin in percent of a critical speed of damping ratio `zeta`, below
    /// (`below` true) or above the operating range; `None` where none is required.
    pub fn required_percent(&self, zeta: f64, below: bool) -> Option<f64> {
        match *self {
            SeparationRule::Percent(p) => Some(p),
            SeparationRule::Api617 => {
                let af = amplification_factor(zeta);
                if af < 2.5 {
                    None
                } else {
                    let base = 17.0 * (1.0 - 1.0 / (af - 1.5));
                    Some(if below { base } else { 10.0 + base })
                }
            }
        }
    }
}

/// The amplification factor of a mode of damping ratio `zeta`, `1/(2ζ)` (the half-power
/// estimate of API 684; infinite for a neutral or unstable mode).
pub(crate) fn amplification_factor(zeta: f64) -> f64 {
    if zeta > 0.0 {
        1.0 / (2.0 * zeta)
    } else {
        f64::INFINITY
    }
}

/// The logarithmic decrement of a mode of whirl speed `frequency + i decay`: `2π decay /
/// |frequency|` (the log of the ratio of successive peaks of its free response); `None` for a
/// mode that does not oscillate.
pub fn log_decrement(frequency_rad_s: f64, decay_rate_1_s: f64) -> Option<f64> {
    let f = frequency_rad_s.abs();
    (f > 1e-12 * decay_rate_1_s.abs().max(1e-300))
        .then(|| 2.0 * std::f64::consts::PI * decay_rate_1_s / f)
        .filter(|d| d.is_finite())
}

/// A synchronous critical speed against the operating speed range.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Separation {
    /// Critical speed (damped whirl speed equal to the spin), rad/s.
    pub speed_rad_s: f64,
    /// The mode: kind and direction.
    pub mode: String,
    /// Damping ratio of the mode at the critical speed.
    pub damping_ratio: f64,
    /// Amplification factor `1/(2ζ)` (`null` for a neutral or unstable mode).
    pub amplification_factor: Option<f64>,
    /// Separation from the operating range in percent of its nearer end (negative: inside).
    pub margin_percent: f64,
    /// The margin required of it, percent (`None`: no rule given or none required).
    pub required_percent: Option<f64>,
}

/// One swept parameter.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Sweep {
    /// Path of the field in the base configuration.
    pub path: String,
    /// Values.
    pub values: Vec<f64>,
}

/// One point of a study given as a system.
#[derive(Clone, Debug)]
pub struct StudyPoint {
    /// Label in reports.
    pub label: String,
    /// The system.
    pub system: System,
    /// Its controllers, if the closed loop is analysed too.
    pub control: Option<ControlSpec>,
}

/// A point's spin-up: the run `freerotor simulate` makes of the point's configuration (its
/// `[spin_up]` section, its initial state and its `[simulation]` settings).
#[derive(Clone, Debug)]
pub struct SpinUpSetup {
    /// The spin torque.
    pub spec: SpinUpSpec,
    /// The initial state (layout of [`System::state_names`]).
    pub initial_state: Vec<f64>,
    /// Duration, tolerances and step budget of the run (the nonlinear plant).
    pub options: LoopOptions,
}

/// What a point of a study is: its system, its controllers and, where its configuration spins
/// the rotor up, the spin-up to run.
#[derive(Clone, Debug)]
pub struct PointSetup {
    /// The system.
    pub system: System,
    /// Its controllers (enabled or not: [`Study::system_and_control`] keeps the enabled ones).
    pub control: Option<ControlSpec>,
    /// Its spin-up, run in the nonlinear closed loop beside the linear analyses.
    pub spin_up: Option<SpinUpSetup>,
}

impl PointSetup {
    /// A point of `system` and `control` without a spin-up.
    pub fn new(system: System, control: Option<ControlSpec>) -> Self {
        Self {
            system,
            control,
            spin_up: None,
        }
    }
}

/// Builds the system, controllers and spin-up of a grid point from its parameter values (sweep
/// path, value), in sweep order.
pub type PointBuilder = Arc<
    dyn Fn(&[(String, f64)]) -> Result<PointSetup, Box<dyn std::error::Error + Send + Sync>>
        + Send
        + Sync,
>;

/// The systems a study analyses.
#[derive(Clone)]
pub enum Points {
    /// Given systems.
    Systems(Vec<StudyPoint>),
    /// The Cartesian product of [`Study::sweeps`] (first sweep slowest), each point built by
    /// the closure.
    Grid(PointBuilder),
}

impl std::fmt::Debug for Points {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Points::Systems(v) => f.debug_tuple("Systems").field(v).finish(),
            Points::Grid(_) => f.write_str("Grid(..)"),
        }
    }
}

/// A validated study.
#[derive(Clone, Debug)]
pub struct Study {
    /// Title.
    pub title: String,
    /// Where the systems come from.
    pub points: Points,
    /// Speed grid, rad/s.
    pub speeds_rad_s: Vec<f64>,
    /// Operating speed, rad/s.
    pub operating_rad_s: f64,
    /// Operating speed range (minimum operating to maximum continuous speed), rad/s; both ends
    /// the operating speed where none is given.
    pub operating_range_rad_s: [f64; 2],
    /// Top of the frequency range the report's diagrams show, rad/s (`None`: from the speed
    /// range and the excitation orders).
    pub frequency_max_rad_s: Option<f64>,
    /// Excitation orders for critical speeds.
    pub orders: Vec<f64>,
    /// Which modes the Campbell diagrams follow (all, or the modes of interest).
    pub modes: crate::analysis::linear::ModeSelection,
    /// Swept parameters (grid = Cartesian product).
    pub sweeps: Vec<Sweep>,
    /// Required margins.
    pub requirements: Requirements,
    /// A hash of everything the results depend on.
    pub signature: String,
    /// Where given: an uncertainty study, whose points are the base design (point 0) and
    /// random samples of its parameters (points 1 ..= samples) instead of a grid.
    pub uncertainty: Option<uncertainty::Sampling>,
}

/// Rounds to 12 significant digits (grids computed through logarithms then print as 1000, not
/// 999.9999999999998).
fn round_sig(x: f64) -> f64 {
    if x == 0.0 || !x.is_finite() {
        return x;
    }
    let e = x.abs().log10().floor() as i32;
    if !(-280..=280).contains(&e) {
        return x;
    }
    let f = 10f64.powi(11 - e);
    (x * f).round() / f
}

/// `n` speeds or values from `from` to `to`, evenly or logarithmically spaced (rounded to 12
/// significant digits).
pub fn grid(from: f64, to: f64, n: usize, log: bool) -> Vec<f64> {
    if n == 1 {
        return vec![from];
    }
    (0..n)
        .map(|i| {
            let t = i as f64 / (n - 1) as f64;
            round_sig(if log {
                (from.ln() + t * (to.ln() - from.ln())).exp()
            } else {
                from + t * (to - from)
            })
        })
        .collect()
}

impl Study {
    /// Number of points (systems) of the study.
    pub fn n_points(&self) -> usize {
        if let Some(u) = &self.uncertainty {
            return u.samples + 1;
        }
        match &self.points {
            Points::Systems(v) => v.len(),
            Points::Grid(_) => self.sweeps.iter().map(|s| s.values.len()).product(),
        }
    }

    /// Parameter values of point `i` (sweep order, first sweep slowest).
    pub fn params(&self, mut i: usize) -> Vec<(String, f64)> {
        if let Some(u) = &self.uncertainty {
            // the base design as written, then the samples
            if i == 0 {
                return Vec::new();
            }
            return u
                .parameters
                .iter()
                .map(|p| p.path.clone())
                .zip(u.values(i))
                .collect();
        }
        let mut out = vec![(String::new(), 0.0); self.sweeps.len()];
        for (k, s) in self.sweeps.iter().enumerate().rev() {
            let n = s.values.len();
            out[k] = (s.path.clone(), s.values[i % n]);
            i /= n;
        }
        out
    }

    /// Label of point `i`.
    pub fn label(&self, i: usize) -> String {
        if self.uncertainty.is_some() {
            return if i == 0 {
                "base".into()
            } else {
                format!("sample {i}")
            };
        }
        match &self.points {
            Points::Systems(v) => v[i].label.clone(),
            Points::Grid(_) => {
                let p = self.params(i);
                if p.is_empty() {
                    "base".into()
                } else {
                    p.iter()
                        .map(|(k, v)| format!("{k}={v}"))
                        .collect::<Vec<_>>()
                        .join(", ")
                }
            }
        }
    }

    /// The system of point `i`.
    pub fn system(&self, i: usize) -> Result<System, StudyError> {
        Ok(self.system_and_control(i)?.0)
    }

    /// The system of point `i` and its enabled controllers.
    pub fn system_and_control(
        &self,
        i: usize,
    ) -> Result<(System, Option<ControlSpec>), StudyError> {
        let p = self.setup(i)?;
        Ok((p.system, p.control))
    }

    /// Point `i`: its system, its enabled controllers and its spin-up.
    pub fn setup(&self, i: usize) -> Result<PointSetup, StudyError> {
        let mut p = match &self.points {
            Points::Systems(v) => PointSetup::new(v[i].system.clone(), v[i].control.clone()),
            Points::Grid(build) => build(&self.params(i)).map_err(|e| StudyError::Point {
                index: i,
                params: self.label(i),
                source: e,
            })?,
        };
        p.control = p.control.filter(|c| c.enabled);
        Ok(p)
    }

    /// Checks that every point gives a valid system (before any work is started).
    pub(crate) fn check_points(&self) -> Result<(), StudyError> {
        for i in 0..self.n_points() {
            self.setup(i)?;
        }
        Ok(())
    }
}

/// The built-in default study: the paper's four twin-body free rotors (Table 2) from 0 to
/// 2000 rad/s, operating at 1000 rad/s, margins reported without requirements.
pub fn default_study() -> Study {
    let systems = (1..=4)
        .map(|c| StudyPoint {
            label: format!("case{c}"),
            system: crate::reference::twin::paper_case(c),
            control: None,
        })
        .collect();
    Study {
        title: "Built-in study: the four twin-body free rotors of Table 2, 0-2000 rad/s".into(),
        points: Points::Systems(systems),
        speeds_rad_s: grid(0.0, 2000.0, 401, false),
        operating_rad_s: 1000.0,
        operating_range_rad_s: [1000.0, 1000.0],
        frequency_max_rad_s: None,
        orders: vec![1.0],
        modes: crate::analysis::linear::ModeSelection::All,
        sweeps: Vec::new(),
        requirements: Requirements::default(),
        signature: format!("builtin-default-{}", env!("CARGO_PKG_VERSION")),
        uncertainty: None,
    }
}

/// FNV-1a hash of bytes (study signatures).
pub(crate) fn fnv(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf29ce484222325;
    for b in bytes {
        h ^= *b as u64;
        h = h.wrapping_mul(0x100000001b3);
    }
    h
}

impl Study {
    /// A study of the given systems on the speed grid `speeds_rad_s` (increasing), operating
    /// at its top speed, excitation order 1, no requirements.
    pub fn of_systems(title: &str, speeds_rad_s: Vec<f64>, points: Vec<StudyPoint>) -> Self {
        let mut s = Self::empty(title, speeds_rad_s, Points::Systems(points));
        s.sign();
        s
    }

    /// A study of one swept parameter named `name`: the system of each value is built by
    /// `build` (any error becomes that point's [`StudyError::Point`]). Operating speed, orders
    /// and requirements as in [`Study::of_systems`]; change them with the `with_*` methods.
    ///
    /// The resume signature covers the title, the grid and the values, not the closure: give a
    /// new title when the builder changes and results are kept in a folder.
    pub fn sweep<F, E>(
        title: &str,
        speeds_rad_s: Vec<f64>,
        name: &str,
        values: Vec<f64>,
        build: F,
    ) -> Self
    where
        F: Fn(f64) -> Result<System, E> + Send + Sync + 'static,
        E: std::error::Error + Send + Sync + 'static,
    {
        let builder: PointBuilder = Arc::new(move |p: &[(String, f64)]| {
            build(p[0].1)
                .map(|s| PointSetup::new(s, None))
                .map_err(|e| Box::new(e) as _)
        });
        let mut s = Self::empty(title, speeds_rad_s, Points::Grid(builder));
        s.sweeps = vec![Sweep {
            path: name.into(),
            values,
        }];
        s.sign();
        s
    }

    /// The operating speed, rad/s.
    pub fn with_operating_rad_s(mut self, w: f64) -> Self {
        self.operating_rad_s = w;
        self.operating_range_rad_s = [w, w];
        self.sign();
        self
    }

    /// The operating speed range `[minimum operating, maximum continuous]`, rad/s (the
    /// operating speed must lie in it).
    pub fn with_operating_range_rad_s(mut self, range: [f64; 2]) -> Self {
        self.operating_range_rad_s = range;
        self.sign();
        self
    }

    /// The required margins.
    pub fn with_requirements(mut self, r: Requirements) -> Self {
        self.requirements = r;
        self.sign();
        self
    }

    /// The excitation orders of the critical speeds.
    pub fn with_orders(mut self, orders: Vec<f64>) -> Self {
        self.orders = orders;
        self.sign();
        self
    }

    fn empty(title: &str, speeds_rad_s: Vec<f64>, points: Points) -> Self {
        Study {
            title: title.into(),
            points,
            operating_rad_s: speeds_rad_s.last().copied().unwrap_or(0.0),
            operating_range_rad_s: [speeds_rad_s.last().copied().unwrap_or(0.0); 2],
            frequency_max_rad_s: None,
            speeds_rad_s,
            orders: vec![1.0],
            modes: crate::analysis::linear::ModeSelection::All,
            sweeps: Vec::new(),
            requirements: Requirements::default(),
            signature: String::new(),
            uncertainty: None,
        }
    }

    fn sign(&mut self) {
        let mut h = self.header();
        h.signature.clear();
        let text = serde_json::to_string(&h).unwrap_or_default();
        self.signature = format!(
            "{:016x}",
            fnv(format!(
                "{}\u{0}{text}\u{0}{:?}",
                env!("CARGO_PKG_VERSION"),
                self.orders
            )
            .as_bytes())
        );
    }
}

/// Margins of one point at the operating speed.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Margins {
    /// Least decay rate of any mode at the operating speed, 1/s (negative: unstable).
    pub min_decay_rate_1_s: f64,
    /// Least damping ratio at the operating speed.
    pub min_damping_ratio: f64,
    /// The mode with the least decay rate: kind and direction.
    pub weakest_mode: String,
    /// Lowest speed at which a mode becomes unstable, rad/s (None: none in the range).
    pub threshold_rad_s: Option<f64>,
    /// `threshold / operating` (None: no threshold in the range).
    pub threshold_ratio: Option<f64>,
    /// Where the threshold was not located by root-finding: the grid speeds it lies between
    /// (`[s0, s0]`: unstable already at the lowest speed `s0`); `None` for a located threshold.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub threshold_bracket_rad_s: Option<[f64; 2]>,
    /// Least logarithmic decrement of any whirling mode over the operating speed range, with the
    /// mode and the speed (`None`: no whirling mode).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub min_log_decrement: Option<(f64, String, f64)>,
    /// The synchronous critical speeds in the speed range against the operating range.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub separation: Vec<Separation>,
    /// With controllers in the study: the closed loop at the operating speed.
    pub closed_loop: Option<ClosedLoopMargins>,
    /// Pass/fail of each requirement: (name, required, actual, pass). With controllers, the
    /// decay-rate and damping-ratio requirements apply to the closed loop (the sampled loop for
    /// the decay rate), the threshold to the plant.
    pub checks: Vec<(String, f64, f64, bool)>,
    /// All requirements pass.
    pub pass: bool,
}

/// Closed-loop margins at the operating speed (constraints inactive).
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct ClosedLoopMargins {
    /// Least decay rate, continuous-time (ideal) controllers, 1/s.
    pub min_decay_rate_1_s: f64,
    /// Least damping ratio, continuous time.
    pub min_damping_ratio: f64,
    /// The weakest closed-loop mode.
    pub weakest_mode: String,
    /// Least decay rate of the sampled loop (zero-order hold at the control rates), 1/s.
    pub sampled_min_decay_rate_1_s: f64,
    /// With sensor biases, where the sampled loop is stable: the largest 2-norm of a damper's
    /// steady actuator forces (sampled loop), N, and its share of that damper's budget (`None`:
    /// no budget).
    #[serde(default)]
    pub bias_force_n: Option<(f64, Option<f64>)>,
    /// With command resolutions: the largest limit-cycle command amplitude a damper's
    /// resolution leaves (describing function), N.
    #[serde(default)]
    pub quantization_command_n: Option<f64>,
    /// Least decay rate of every mode at every speed of the range, the lesser of the
    /// continuous and the sampled loop, 1/s (`None` where neither the point's diagrams nor a
    /// requirement asked for it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub least_decay_over_range_1_s: Option<f64>,
    /// The loop's sensitivity functions at the plant input at the operating speed: their
    /// peaks and ISO 14839-3 zones (sampled with one control rate, else continuous).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sensitivity: Option<crate::control::sensitivity::LoopSensitivity>,
}

/// The closed loop of a point over the study's speed range (linearized, constraints inactive):
/// its Campbell diagram, continuous and sampled at the control rates, by the one engine
/// ([`crate::control::ClosedLoop::campbell`]), and the non-rotating damping each damper's QP
/// synthesizes.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct ClosedLoopRange {
    /// Per damper: name, synthesized non-rotating damping laterally and axially, N s/m.
    pub effective_damping: Vec<(String, f64, f64)>,
    /// The closed-loop Campbell diagram (the schema of `freerotor modes --campbell`).
    pub campbell: ClosedLoopCampbell,
    /// Least decay rate over the range and its speed, continuous loop.
    pub least_continuous: (f64, f64),
    /// Least decay rate over the range and its speed, sampled loop.
    pub least_sampled: Option<(f64, f64)>,
}

impl ClosedLoopRange {
    /// The closed loop of `sys` under `spec` over `speeds`, with critical speeds for the
    /// excitation `orders`, the speeds solved on one thread (a study runs its points side by
    /// side).
    pub fn of(
        sys: &System,
        spec: &ControlSpec,
        speeds: &[f64],
        orders: &[f64],
    ) -> Result<Self, crate::control::ControlError> {
        let opts = crate::analysis::campbell::CampbellOptions {
            threads: 1,
            ..Default::default()
        };
        let c = crate::control::ClosedLoop::new(sys, spec)?.campbell(speeds, orders, &opts)?;
        Ok(Self {
            effective_damping: spec
                .dampers
                .iter()
                .map(|d| {
                    let e = crate::control::analysis::effective_damping(d);
                    (d.name.clone(), e.lateral_n_s_m(), e.axial_n_s_m())
                })
                .collect(),
            least_continuous: c
                .least(Loop::Continuous)
                .unwrap_or((f64::INFINITY, f64::NAN)),
            least_sampled: c.least(Loop::Sampled),
            campbell: c,
        })
    }
}

/// Result of one point.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct PointResult {
    /// Index in the study.
    pub index: usize,
    /// Label.
    pub label: String,
    /// Swept parameter values.
    pub params: Vec<(String, f64)>,
    /// Campbell diagram, thresholds and critical speeds.
    pub campbell: Campbell,
    /// Undamped critical speeds (λ = k ω), rad/s, for each order: (order, kind, speed).
    pub undamped_critical: Vec<(f64, ModeKind, f64)>,
    /// Margins at the operating speed.
    pub margins: Margins,
    /// With controllers: the closed loop over the speed range.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub closed_loop: Option<ClosedLoopRange>,
    /// Where the point's configuration has a `[spin_up]` section: its spin-up in the nonlinear
    /// closed loop.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub spin_up: Option<SpinUpResult>,
    /// For a system of three bodies or more: the lateral shapes of its lowest lightly damped
    /// whirling modes at the operating speed, along the bodies.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub shapes: Vec<ModeShape>,
}

/// A point's spin-up from rest through its critical speeds in the nonlinear closed loop, by the
/// runner of `freerotor simulate` ([`crate::control::spin_up::run`]).
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct SpinUpResult {
    /// Its peaks with their times and speeds, the speed reached, the critical speeds crossed
    /// (what `freerotor simulate` writes to `spin_up.json`).
    pub summary: SpinUpSummary,
    /// Where the run stopped before its end: the time, s, and why (`None`: it ran its
    /// duration). A spin-up requirement of a run stopped early fails.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stopped: Option<(f64, String)>,
}

impl SpinUpResult {
    /// The largest relative lateral whirl of the centres of mass, m (`None`: no pair of bodies).
    pub fn whirl_m(&self) -> Option<f64> {
        self.summary.relative_lateral_m.map(|p| p.value)
    }

    /// The largest norm of a damper's actuator commands, N, over the dampers (`None`: no
    /// damper).
    pub fn force_n(&self) -> Option<f64> {
        self.summary
            .force_norm_n
            .iter()
            .map(|p| p.peak.value)
            .reduce(f64::max)
    }
}

/// Runs the spin-up of point `i` (system `sys`, enabled controllers `control`) and checks its
/// numbers: a NaN or infinite peak is an error naming it, never a silent pass or fail.
fn spin_up_of(
    study: &Study,
    i: usize,
    sys: &System,
    control: Option<&ControlSpec>,
    setup: &SpinUpSetup,
) -> Result<SpinUpResult, StudyError> {
    let fail = |what: String| {
        StudyError::Mismatch(format!(
            "point {i} ({}): the spin-up: {what}",
            study.label(i)
        ))
    };
    let run = crate::control::spin_up::run(
        sys,
        &setup.initial_state,
        control,
        &setup.spec,
        &setup.options,
    )
    .map_err(|e| fail(e.to_string()))?;
    if let Some((name, x)) = run
        .summary
        .numbers()
        .into_iter()
        .find(|(_, x)| !x.is_finite())
    {
        return Err(fail(format!(
            "`{name}` is not a finite number ({x}): the run overflowed (check the ranges in \
             docs/config.md)"
        )));
    }
    Ok(SpinUpResult {
        summary: run.summary,
        stopped: run.result.stopped,
    })
}

/// A lateral mode shape along the bodies of a system at the operating speed.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct ModeShape {
    /// The mode: kind and direction.
    pub mode: String,
    /// Whirl speed, rad/s.
    pub frequency_rad_s: f64,
    /// Decay rate, 1/s.
    pub decay_rate_1_s: f64,
    /// Body names, in order.
    pub bodies: Vec<String>,
    /// Lateral displacement of each body, scaled so that the largest is 1 and seen at its phase
    /// (the real part of the complex amplitude over the largest one).
    pub lateral: Vec<f64>,
}

/// How many mode shapes a point keeps.
const SHAPES: usize = 4;

/// The lateral shapes of the lowest lightly damped (damping ratio at most 0.3) whirling modes
/// of `op`, for a system of three bodies or more.
fn mode_shapes(sys: &System, op: &crate::analysis::linear::ModeSet) -> Vec<ModeShape> {
    let n = sys.n_bodies();
    if n < 3 {
        return Vec::new();
    }
    let mut lateral: Vec<&crate::analysis::linear::Mode> = op
        .modes
        .iter()
        .filter(|m| {
            matches!(m.kind, ModeKind::Translational | ModeKind::Rotational)
                && m.damping_ratio <= 0.3
                && m.frequency_rad_s != 0.0
        })
        .collect();
    lateral.sort_by(|a, b| a.frequency_rad_s.abs().total_cmp(&b.frequency_rad_s.abs()));
    lateral
        .into_iter()
        .filter_map(|m| {
            // complex coordinates: (z, φ) per body; real ones: (X, Y, φx, φy) per body
            let z: Vec<num_complex::Complex64> = match m.shape.len() {
                l if l == 2 * n => (0..n).map(|b| m.shape[2 * b]).collect(),
                l if l == 4 * n => (0..n)
                    .map(|b| m.shape[4 * b] + num_complex::Complex64::i() * m.shape[4 * b + 1])
                    .collect(),
                _ => return None,
            };
            let big = z
                .iter()
                .copied()
                .max_by(|a, b| a.norm().total_cmp(&b.norm()))?;
            (big.norm() > 0.0).then(|| ModeShape {
                mode: mode_label(m),
                frequency_rad_s: m.frequency_rad_s,
                decay_rate_1_s: m.decay_rate_1_s,
                bodies: sys.bodies.iter().map(|b| b.name.clone()).collect(),
                lateral: z.iter().map(|v| (v / big).re).collect(),
            })
        })
        .take(SHAPES)
        .collect()
}

/// "rotational forward", "axial", …
fn mode_label(m: &crate::analysis::linear::Mode) -> String {
    branch_label(m.kind, m.direction)
}

/// The least logarithmic decrement of the whirling modes over the operating range `[lo, hi]`:
/// along every branch at the grid speeds in the range, and at the operating speed; with the mode
/// and the speed.
fn least_log_decrement(
    c: &Campbell,
    op: &crate::analysis::linear::ModeSet,
    operating: f64,
    [lo, hi]: [f64; 2],
) -> Option<(f64, String, f64)> {
    let ws = &c.speeds_rad_s;
    let along = c.branches.iter().flat_map(|b| {
        b.speed_index
            .iter()
            .enumerate()
            .filter(move |(_, &si)| ws[si] >= lo && ws[si] <= hi)
            .filter_map(move |(j, &si)| {
                log_decrement(b.frequency_rad_s[j], b.decay_rate_1_s[j])
                    .map(|d| (d, branch_label(b.kind, b.direction), ws[si]))
            })
    });
    let at_op = op.modes.iter().filter_map(|m| {
        log_decrement(m.frequency_rad_s, m.decay_rate_1_s).map(|d| (d, mode_label(m), operating))
    });
    along
        .chain(at_op)
        .min_by(|a, b| a.0.total_cmp(&b.0).then(a.2.total_cmp(&b.2)))
}

/// The grid speeds `[previous, w]` that bracket a crossing at the grid speed `w` not located by
/// root-finding (`None` for a located one: `resolved`).
pub fn grid_bracket(ws: &[f64], w: f64, resolved: bool) -> Option<[f64; 2]> {
    (!resolved).then(|| {
        let j = ws.partition_point(|&x| x < w);
        [ws[j.saturating_sub(1)], w]
    })
}

/// The frequency and decay rate of branch `b` at speed `w`, linear between its grid speeds.
fn branch_at(b: &Branch, ws: &[f64], w: f64) -> Option<(f64, f64)> {
    let k = b.speed_index.iter().position(|&si| ws[si] >= w)?;
    if k == 0 || ws[b.speed_index[k]] == w {
        return Some((b.frequency_rad_s[k], b.decay_rate_1_s[k]));
    }
    let (w0, w1) = (ws[b.speed_index[k - 1]], ws[b.speed_index[k]]);
    let t = (w - w0) / (w1 - w0);
    let lerp = |v: &[f64]| v[k - 1] + t * (v[k] - v[k - 1]);
    Some((lerp(&b.frequency_rad_s), lerp(&b.decay_rate_1_s)))
}

/// The synchronous (order 1) critical speeds of `c` against the operating range, with the
/// margin `rule` requires of each.
fn separations(c: &Campbell, [lo, hi]: [f64; 2], rule: Option<&SeparationRule>) -> Vec<Separation> {
    let ws = &c.speeds_rad_s;
    c.critical
        .iter()
        .filter(|cr| cr.order() == Some(1.0))
        .filter_map(|cr| {
            let b = c.branches.iter().find(|b| b.id == cr.branch)?;
            let (f, d) = branch_at(b, ws, cr.speed_rad_s)?;
            let zeta = d / f.hypot(d);
            let n = cr.speed_rad_s;
            let (margin, below) = if n < lo {
                (100.0 * (lo - n) / lo, true)
            } else if n > hi {
                (100.0 * (n - hi) / hi, false)
            } else if n - lo <= hi - n {
                (-100.0 * (n - lo) / lo, true)
            } else {
                (-100.0 * (hi - n) / hi, false)
            };
            // a range ending at (almost) zero speed gives no percentage: no margin to report
            if !(margin.is_finite() && zeta.is_finite()) {
                return None;
            }
            let af = amplification_factor(zeta);
            Some(Separation {
                speed_rad_s: n,
                mode: branch_label(b.kind, b.direction),
                damping_ratio: zeta,
                amplification_factor: af.is_finite().then_some(af),
                margin_percent: margin,
                required_percent: rule.and_then(|r| r.required_percent(zeta, below)),
            })
        })
        .collect()
}

/// "rotational forward", "axial", … of a branch.
pub(crate) fn branch_label(kind: ModeKind, direction: Direction) -> String {
    match direction {
        Direction::None => kind.name().to_string(),
        d => format!("{} {}", kind.name(), d.name()),
    }
}

/// Analyses point `i`.
pub fn analyse(study: &Study, i: usize) -> Result<PointResult, StudyError> {
    let PointSetup {
        system: sys,
        control,
        spin_up,
    } = study.setup(i)?;
    let spin_up = spin_up
        .map(|s| spin_up_of(study, i, &sys, control.as_ref(), &s))
        .transpose()?;
    let lin = |e| StudyError::Linear {
        index: i,
        source: e,
    };
    // the points already run in parallel on all cores: each diagram gets the cores left over
    let cores = std::thread::available_parallelism()
        .map(|x| x.get())
        .unwrap_or(1);
    let threads = (cores / study.n_points().max(1)).max(1);
    let opts = CampbellOptions {
        threads,
        modes: study.modes,
        ..CampbellOptions::default()
    };
    let c = campbell_with(&sys, &study.speeds_rad_s, &study.orders, &opts).map_err(lin)?;
    let mut undamped = Vec::new();
    for &k in &study.orders {
        for (kind, w) in crate::analysis::linear::critical_speeds_order(&sys, k).map_err(lin)? {
            if w >= study.speeds_rad_s[0] && w <= *study.speeds_rad_s.last().unwrap() {
                undamped.push((k, kind, w));
            }
        }
    }
    let op = modes(&sys, study.operating_rad_s).map_err(lin)?;
    let weakest = op
        .modes
        .iter()
        .min_by(|a, b| a.decay_rate_1_s.total_cmp(&b.decay_rate_1_s));
    let min_decay = weakest.map(|m| m.decay_rate_1_s).unwrap_or(f64::INFINITY);
    let min_zeta = op
        .modes
        .iter()
        .map(|m| m.damping_ratio)
        .fold(f64::INFINITY, f64::min);
    let ws = &study.speeds_rad_s;
    let lowest = c
        .thresholds
        .iter()
        .filter(|t| t.becomes_unstable())
        .min_by(|a, b| a.speed_rad_s.total_cmp(&b.speed_rad_s));
    let threshold = lowest.map(|t| t.speed_rad_s);
    // a threshold not located by root-finding lies between its grid speed and the one before
    let mut bracket = lowest.and_then(|t| grid_bracket(ws, t.speed_rad_s, t.resolved));
    // unstable already at the lowest speed of the range: the threshold is at or below it
    let unstable_at_start = c
        .branches
        .iter()
        .any(|b| b.speed_index.first() == Some(&0) && b.decay_rate_1_s[0] < 0.0);
    let threshold = if unstable_at_start {
        bracket = Some([ws[0], ws[0]]);
        Some(ws[0])
    } else {
        threshold
    };
    let [lo, hi] = study.operating_range_rad_s;
    let min_log_decrement = least_log_decrement(&c, &op, study.operating_rad_s, [lo, hi]);
    let separation = separations(&c, [lo, hi], study.requirements.separation.as_ref());
    // a ratio to a zero operating speed is undefined: no ratio (and no pass on it) then
    let ratio = threshold
        .map(|t| t / study.operating_rad_s)
        .filter(|x| x.is_finite());
    let closed_loop = match &control {
        None => None,
        Some(spec) => {
            let ctl = |e: crate::control::ControlError| {
                StudyError::Mismatch(format!("point {i}: closed loop: {e}"))
            };
            let op = study.operating_rad_s;
            let loop_ = crate::control::ClosedLoop::new(&sys, spec).map_err(ctl)?;
            let cl = loop_.modes(Loop::Continuous, op).map_err(ctl)?.modes;
            let sampled = loop_.least_decay(Loop::Sampled, op).map_err(ctl)?;
            let w = cl
                .modes
                .iter()
                .min_by(|a, b| a.decay_rate_1_s.total_cmp(&b.decay_rate_1_s));
            Some(ClosedLoopMargins {
                min_decay_rate_1_s: w.map(|m| m.decay_rate_1_s).unwrap_or(f64::INFINITY),
                min_damping_ratio: cl
                    .modes
                    .iter()
                    .map(|m| m.damping_ratio)
                    .fold(f64::INFINITY, f64::min),
                weakest_mode: w.map(mode_label).unwrap_or_default(),
                sampled_min_decay_rate_1_s: sampled,
                // a steady state exists only where the sampled loop is stable
                bias_force_n: if spec.noise.bias.is_zero()
                    || spec.dampers.is_empty()
                    || sampled <= 0.0
                {
                    None
                } else {
                    let b = loop_.bias_response(Loop::Sampled, op).map_err(ctl)?;
                    b.actuator_forces_n
                        .iter()
                        .map(|(name, _, norm)| {
                            let budget = spec
                                .dampers
                                .iter()
                                .find(|d| &d.name == name)
                                .map(|d| d.f_total_n)
                                .filter(|f| f.is_finite());
                            (*norm, budget.map(|f| norm / f))
                        })
                        .max_by(|a, b| a.0.total_cmp(&b.0))
                },
                quantization_command_n: {
                    let mut worst: Option<f64> = None;
                    for d in spec.dampers.iter().filter(|d| d.quantum_n > 0.0) {
                        let lim = loop_
                            .quantization_limit(Loop::Sampled, op, d.quantum_n)
                            .map_err(ctl)?;
                        if let Some(a) = lim.and_then(|l| l.command_amplitude_n) {
                            worst = Some(worst.map_or(a, |w: f64| w.max(a)));
                        }
                    }
                    worst
                },
                least_decay_over_range_1_s: match study.requirements.min_decay_rate_over_range_1_s {
                    None => None,
                    Some(_) => {
                        let mut least = f64::INFINITY;
                        for &w in &study.speeds_rad_s {
                            for l in [Loop::Continuous, Loop::Sampled] {
                                least = least.min(loop_.least_decay(l, w).map_err(ctl)?);
                            }
                        }
                        Some(least)
                    }
                },
                // a loop whose sensitivity is unbounded at a grid frequency (a pole on the
                // axis) has no peak to report
                sensitivity: crate::control::sensitivity::LoopSensitivity::of(&loop_, op, true)
                    .ok(),
            })
        }
    };
    // a sample of an uncertainty study keeps its margins, thresholds and critical speeds, not
    // its diagrams (thousands of them would not be read; the base design keeps its own)
    let diagrams = study.uncertainty.is_none() || i == 0;
    let range = match &control {
        Some(spec) if diagrams => Some(
            ClosedLoopRange::of(&sys, spec, &study.speeds_rad_s, &study.orders).map_err(|e| {
                StudyError::Mismatch(format!("point {i}: closed loop over the speed range: {e}"))
            })?,
        ),
        _ => None,
    };
    let mut checks_over_range = None;
    let mut closed_loop = closed_loop;
    if let (Some(m), Some(rg)) = (closed_loop.as_mut(), range.as_ref()) {
        if m.least_decay_over_range_1_s.is_none() {
            m.least_decay_over_range_1_s = Some(
                rg.least_continuous
                    .0
                    .min(rg.least_sampled.map_or(f64::INFINITY, |x| x.0)),
            );
        }
    }
    let r = &study.requirements;
    if let Some(req) = r.min_decay_rate_over_range_1_s {
        let actual = match &closed_loop {
            Some(m) => m.least_decay_over_range_1_s.unwrap_or(f64::NEG_INFINITY),
            // the plant: every branch at every speed of the diagram
            None => c
                .branches
                .iter()
                .flat_map(|b| b.decay_rate_1_s.iter().copied())
                .fold(f64::INFINITY, f64::min),
        };
        checks_over_range = Some((
            "min_decay_rate_over_range_1_s".to_string(),
            req,
            actual,
            actual >= req,
        ));
    }
    let mut checks = Vec::new();
    checks.extend(checks_over_range);
    let (decay_req, zeta_req) = match &closed_loop {
        Some(c) => (
            c.sampled_min_decay_rate_1_s.min(c.min_decay_rate_1_s),
            c.min_damping_ratio,
        ),
        None => (min_decay, min_zeta),
    };
    if let Some(req) = r.min_decay_rate_1_s {
        checks.push((
            "min_decay_rate_1_s".into(),
            req,
            decay_req,
            decay_req >= req,
        ));
    }
    if let Some(req) = r.min_damping_ratio {
        checks.push(("min_damping_ratio".into(), req, zeta_req, zeta_req >= req));
    }
    if let Some(req) = r.min_log_decrement {
        // no whirling mode in the operating range: nothing can fail the criterion
        if let Some((d, _, _)) = &min_log_decrement {
            checks.push(("min_log_decrement".into(), req, *d, *d >= req));
        }
    }
    if r.separation.is_some() {
        // the critical speed nearest to failing its required margin decides
        let worst = separation
            .iter()
            .filter_map(|s| s.required_percent.map(|q| (q, s.margin_percent)))
            .min_by(|a, b| (a.1 - a.0).total_cmp(&(b.1 - b.0)));
        if let Some((q, m)) = worst {
            checks.push(("separation_margin_percent".into(), q, m, m >= q));
        }
    }
    if let Some(req) = r.min_threshold_ratio {
        // no threshold in the range proves the margin only if the range reaches far enough
        let top = *study.speeds_rad_s.last().unwrap() / study.operating_rad_s;
        let top = if top.is_finite() { top } else { 0.0 };
        // a threshold only bracketed by the grid is checked at the bracket's lower end
        let ratio = match (ratio, bracket) {
            (Some(_), Some([a, _])) => Some(a / study.operating_rad_s),
            (r, _) => r,
        };
        let actual = ratio.unwrap_or(top);
        let pass = match ratio {
            Some(x) => x >= req,
            None => top >= req,
        };
        checks.push(("min_threshold_ratio".into(), req, actual, pass));
    }
    // the spin-up's peaks; a run stopped early proves no bound on them
    if let Some(su) = &spin_up {
        let done = su.stopped.is_none();
        let bounds = [
            ("max_spin_up_whirl_m", r.max_spin_up_whirl_m, su.whirl_m()),
            ("max_spin_up_force_n", r.max_spin_up_force_n, su.force_n()),
        ];
        for (name, req, actual) in bounds {
            if let Some(req) = req {
                // no damper: no actuator force at all
                let actual = actual.unwrap_or(0.0);
                checks.push((name.into(), req, actual, done && actual <= req));
            }
        }
    }
    let pass = checks.iter().all(|c| c.3);
    Ok(PointResult {
        index: i,
        label: study.label(i),
        params: study.params(i),
        campbell: if diagrams {
            c
        } else {
            Campbell {
                branches: Vec::new(),
                ..c
            }
        },
        undamped_critical: undamped,
        margins: Margins {
            min_decay_rate_1_s: min_decay,
            min_damping_ratio: min_zeta,
            weakest_mode: weakest.map(mode_label).unwrap_or_default(),
            closed_loop,
            threshold_rad_s: threshold,
            threshold_ratio: ratio,
            threshold_bracket_rad_s: bracket,
            min_log_decrement,
            separation,
            checks,
            pass,
        },
        closed_loop: range,
        spin_up,
        shapes: if diagrams {
            mode_shapes(&sys, &op)
        } else {
            Vec::new()
        },
    })
}

/// Header of an output folder.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Header {
    /// Study title.
    pub title: String,
    /// Study signature.
    pub signature: String,
    /// Number of points.
    pub n_points: usize,
    /// Speed grid.
    pub speeds_rad_s: Vec<f64>,
    /// Operating speed.
    pub operating_rad_s: f64,
    /// Operating speed range, rad/s.
    #[serde(default)]
    pub operating_range_rad_s: [f64; 2],
    /// Top of the frequency range the report shows, rad/s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub frequency_max_rad_s: Option<f64>,
    /// Excitation orders of the critical speeds.
    #[serde(default)]
    pub orders: Vec<f64>,
    /// Requirements.
    pub requirements: Requirements,
    /// Sweeps.
    pub sweeps: Vec<Sweep>,
    /// The modes the Campbell diagrams follow, where not all (`lowest:K`, `nearest:F:K`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub modes: Option<String>,
    /// An uncertainty study's sampling.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub uncertainty: Option<uncertainty::Sampling>,
}

impl Study {
    /// The header written to `study.json`.
    pub fn header(&self) -> Header {
        Header {
            title: self.title.clone(),
            signature: self.signature.clone(),
            n_points: self.n_points(),
            speeds_rad_s: self.speeds_rad_s.clone(),
            operating_rad_s: self.operating_rad_s,
            operating_range_rad_s: self.operating_range_rad_s,
            frequency_max_rad_s: self.frequency_max_rad_s,
            orders: self.orders.clone(),
            requirements: self.requirements.clone(),
            sweeps: self.sweeps.clone(),
            modes: (self.modes != crate::analysis::linear::ModeSelection::All)
                .then(|| self.modes.to_string()),
            uncertainty: self.uncertainty.clone(),
        }
    }
}

/// What a run did.
#[derive(Clone, Debug, Serialize)]
pub struct RunSummary {
    /// Points of the study (or of the shard).
    pub points_in_scope: usize,
    /// Points already in the folder (resumed).
    pub already_done: usize,
    /// Points computed by this run.
    pub computed: usize,
}

/// Where finished points go: a folder of point files (the output layer's, which resumes an
/// interrupted study) or memory ([`MemoryStore`]).
pub trait PointStore: Sync {
    /// Whether point `i` is already finished (and is skipped).
    fn is_done(&self, i: usize) -> bool;
    /// Keeps a finished point; called from the analysing threads as each point finishes.
    fn save(&self, r: &PointResult) -> Result<(), StudyError>;
}

/// Finished points kept in memory.
#[derive(Debug, Default)]
pub struct MemoryStore(std::sync::Mutex<std::collections::BTreeMap<usize, PointResult>>);

impl MemoryStore {
    /// The finished points, by index.
    pub fn into_points(self) -> Vec<PointResult> {
        self.0
            .into_inner()
            .unwrap_or_else(|e| e.into_inner())
            .into_values()
            .collect()
    }
}

impl PointStore for MemoryStore {
    fn is_done(&self, i: usize) -> bool {
        self.0.lock().map(|m| m.contains_key(&i)).unwrap_or(false)
    }
    fn save(&self, r: &PointResult) -> Result<(), StudyError> {
        self.0
            .lock()
            .map_err(|_| StudyError::Mismatch("a study thread panicked".into()))?
            .insert(r.index, r.clone());
        Ok(())
    }
}

/// Computes the points of shard `shard = (k, n)` (1-based `k`; `(1, 1)` = all) that `store`
/// does not hold yet, on all cores, handing each to `store` as it finishes. `progress` is called
/// after every point with (done, total).
pub fn run(
    study: &Study,
    store: &dyn PointStore,
    shard: (usize, usize),
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<RunSummary, StudyError> {
    run_until(study, store, shard, progress, &AtomicBool::new(false))
}

/// [`run`], stopping when `stop` is set (by a Ctrl-C handler, say): no new point starts, the
/// points in progress finish and are saved, and the result is [`StudyError::Interrupted`]
/// unless every point was done anyway. A later run with the same store resumes.
pub fn run_until(
    study: &Study,
    store: &dyn PointStore,
    shard: (usize, usize),
    progress: &(dyn Fn(usize, usize) + Sync),
    stop: &AtomicBool,
) -> Result<RunSummary, StudyError> {
    let (k, n) = shard;
    if n == 0 || k == 0 || k > n {
        return Err(StudyError::Mismatch(format!(
            "shard {k}/{n}: K must be in 1..=N"
        )));
    }
    let scope: Vec<usize> = (0..study.n_points()).filter(|i| i % n == k - 1).collect();
    let todo: Vec<usize> = scope
        .iter()
        .copied()
        .filter(|&i| !store.is_done(i))
        .collect();
    let already = scope.len() - todo.len();
    let next = std::sync::atomic::AtomicUsize::new(0);
    let done = std::sync::atomic::AtomicUsize::new(already);
    let threads = std::thread::available_parallelism()
        .map(|x| x.get())
        .unwrap_or(1)
        .min(todo.len().max(1));
    let err: std::sync::Mutex<Option<StudyError>> = std::sync::Mutex::new(None);
    let failed = || err.lock().map(|e| e.is_some()).unwrap_or(true);
    let fail = |e: StudyError| {
        if let Ok(mut slot) = err.lock() {
            slot.get_or_insert(e);
        }
    };
    std::thread::scope(|s| {
        for _ in 0..threads {
            s.spawn(|| loop {
                if failed() || stop.load(Ordering::SeqCst) {
                    return;
                }
                let j = next.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
                let Some(&i) = todo.get(j) else { return };
                match analyse(study, i).and_then(|r| store.save(&r)) {
                    Ok(()) => {
                        let d = done.fetch_add(1, std::sync::atomic::Ordering::SeqCst) + 1;
                        progress(d, scope.len());
                    }
                    Err(e) => {
                        fail(e);
                        return;
                    }
                }
            });
        }
    });
    if let Some(e) = err.into_inner().unwrap_or_else(|e| e.into_inner()) {
        return Err(e);
    }
    let finished = done.load(Ordering::SeqCst);
    if finished < scope.len() {
        return Err(StudyError::Interrupted {
            done: finished,
            total: scope.len(),
        });
    }
    Ok(RunSummary {
        points_in_scope: scope.len(),
        already_done: already,
        computed: todo.len(),
    })
}

impl Study {
    /// Runs every point in memory and assembles the report.
    pub fn run_in_memory(&self) -> Result<Report, StudyError> {
        let store = MemoryStore::default();
        run(self, &store, (1, 1), &|_, _| {})?;
        Report::assemble(self.header(), store.into_points())
    }
}

/// The assembled report.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Report {
    /// Study header.
    pub study: Header,
    /// Every point, by index.
    pub points: Vec<PointResult>,
    /// Every requirement of every point passes (an uncertainty study: see
    /// [`uncertainty::Summary::pass`]).
    pub pass: bool,
    /// An uncertainty study's statistics over its samples.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub uncertainty: Option<uncertainty::Summary>,
}

impl Report {
    /// The points a report lists in its tables: every point, or for an uncertainty study the
    /// base design and the worst samples (all samples are in `samples.csv`).
    pub fn listed_points(&self) -> Vec<&PointResult> {
        match &self.uncertainty {
            None => self.points.iter().collect(),
            Some(u) => self
                .points
                .first()
                .into_iter()
                .chain(u.worst.iter().filter_map(|w| self.points.get(w.index)))
                .collect(),
        }
    }

    /// Joins the points of one study (in any order) into a report; errors if points are missing.
    pub fn assemble(header: Header, points: Vec<PointResult>) -> Result<Report, StudyError> {
        let points: std::collections::BTreeMap<usize, PointResult> =
            points.into_iter().map(|p| (p.index, p)).collect();
        let missing: Vec<usize> = (0..header.n_points)
            .filter(|i| !points.contains_key(i))
            .collect();
        if !missing.is_empty() {
            return Err(StudyError::Mismatch(format!(
                "{} of {} points are missing (first: {}); run the remaining shards or resume the study",
                missing.len(),
                header.n_points,
                missing[0]
            )));
        }
        let points: Vec<PointResult> = points.into_values().collect();
        let summary = header
            .uncertainty
            .as_ref()
            .map(|u| uncertainty::Summary::of(u, &points));
        let pass = match (&header.uncertainty, &summary) {
            (Some(u), Some(s)) => s.pass(u),
            _ => points.iter().all(|p| p.margins.pass),
        };
        Ok(Report {
            study: header,
            points,
            pass,
            uncertainty: summary,
        })
    }
}
