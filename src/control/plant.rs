//! The closed loop as a linear plant like any other: one Campbell engine
//! ([`crate::analysis::campbell::campbell_of`]) for the open and the closed loop.
//!
//! * **Continuous loop** (ideal controllers): linear feedback of displacements and velocities
//!   only adds to the plant's matrices, `C_cl = C − ∂Q/∂q̇`, `K_cl = K − ∂Q/∂q` for the attitude
//!   law's pointing stiffness (independent of the speed, except the precession term on its
//!   ramp from standstill, which grows as the speed and joins `K_c`) and `K_c,cl = K_c − ∂Q/∂q`
//!   for the dampers' (proportional to the speed: their targets are inertial velocities of
//!   points of spinning bodies). The matrices are affine in the speed on each piece of the
//!   speed axis (each sense, and below and above the ramp's end), each piece with its solver. The loop is therefore a [`ModeSolver`] built on the plant's sparse model
//!   with the controllers' entries added, and it has everything the open loop has: continuation
//!   along the speed grid, modes of interest by shift-invert Krylov iteration on long chains,
//!   one eigenpair refined for the thresholds.
//! * **Sampled loop** (zero-order hold at the control rates, configured delays): its eigenvalues
//!   are those of the monodromy matrix over the hyperperiod `T_h`
//!   ([`super::analysis::discrete_modes`]), frequencies known modulo `2π/T_h`. Each is paired
//!   with the continuous-loop mode nearest it (frequencies compared modulo the aliasing) and
//!   takes that mode's kind, direction and shape, so the engine tracks it by the same shape
//!   continuity; eigenvalues no mode pairs with (hold, delay and actuator-lag states) count for
//!   the least decay rate ([`PlantModes::unpaired`]).

use super::analysis::{
    attitude_target, bias_response, hyperperiod, quantizer_gain, BiasResponse, ControllerMaps,
    QuantizationLimit, SampledModel, StableRange,
};
use super::{ControlError, ControlSpec, ControllerId};
use crate::analysis::campbell::{campbell_of, Campbell, CampbellOptions};
use crate::analysis::linear::{
    LateralPath, Mode, ModeKind, ModeSelection, ModeSet, ModeSolver, SparseModel, Sweep,
};
use crate::analysis::plant::{aliased_distance, pair_nearest, LinearPlant, PlantModes};
use crate::model::system::System;
use nalgebra::DMatrix;
use num_complex::Complex64 as C64;
use serde::{Deserialize, Serialize};
use std::sync::OnceLock;

/// Which loop: ideal controllers, or sampled ones.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Loop {
    /// Ideal (continuous-time) controllers.
    Continuous,
    /// Sampled controllers, zero-order hold, configured delays.
    Sampled,
}

impl Loop {
    /// Lower-case name, as written in reports.
    pub fn name(self) -> &'static str {
        match self {
            Loop::Continuous => "continuous",
            Loop::Sampled => "sampled",
        }
    }
}

/// A closed loop about steady spin: the plant with its controllers linearized (constraints
/// inactive), prepared once for any speed.
pub struct ClosedLoop {
    sys: System,
    spec: ControlSpec,
    selection: ModeSelection,
    threads: usize,
    /// The continuous loop's solvers, built at ±1 rad/s, one per piece of the speed axis on
    /// which its matrices are affine in the speed ([`Piece`]); the first speed's on
    /// construction, the others on first use.
    solvers: [OnceLock<ModeSolver>; 4],
    /// The sampled loop's plant and controllers, prepared for any speed.
    sampled_model: SampledModel,
}

impl std::fmt::Debug for ClosedLoop {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ClosedLoop")
            .field("bodies", &self.sys.n_bodies())
            .field("controllers", &self.controllers())
            .field("selection", &self.selection)
            .finish()
    }
}

/// A piece of the speed axis on which the continuous loop's matrices are affine in the speed:
/// each sense of the spin (the attitude law takes it), and below and above the speed where the
/// attitude law's precession gain reaches its full value (below, that gain grows with the
/// speed like the gyroscopic terms; with no ramp, one piece per sense).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Piece {
    reverse: bool,
    ramped: bool,
}

impl Piece {
    fn of(spec: &ControlSpec, omega: f64) -> Self {
        let ramp = spec.attitude.as_ref().map_or(0.0, |a| a.blend_rad_s);
        Piece {
            reverse: omega < 0.0,
            ramped: ramp > 0.0 && omega.abs() < ramp,
        }
    }
    fn index(self) -> usize {
        2 * usize::from(self.reverse) + usize::from(self.ramped)
    }
    /// The speed the piece's model is built at, rad/s.
    fn omega0(self) -> f64 {
        if self.reverse {
            -1.0
        } else {
            1.0
        }
    }
}

/// The continuous loop's sparse model on `piece` (built at ±1 rad/s).
fn closed_sparse(
    sys: &System,
    spec: &ControlSpec,
    piece: Piece,
    threads: usize,
    maps: &ControllerMaps,
) -> Result<SparseModel, ControlError> {
    let omega0 = piece.omega0();
    let sp = SparseModel::new_on(sys, omega0, threads)?;
    let nd = sys.n_dof();
    let (mut c, mut k, mut kc) = (Vec::new(), Vec::new(), Vec::new());
    for ctl in maps.at(sys, spec, omega0, 1.0) {
        if let (ControllerId::Attitude, Some(a)) = (ctl.id, &spec.attitude) {
            // τ = F x on the carrier's rotations: the restoring and rate terms do not depend
            // on the speed, the precession term is constant on a full piece and grows as
            // the speed on a ramped one (`k_p ω / Ω_b`), as `K_c` does
            let cr = a.carrier.index();
            let kp_full = if piece.ramped { 0.0 } else { a.kp_n_m * omega0 };
            let fixed = attitude_target(cr, nd, kp_full, a.kr_n_m, a.kd_n_m_s);
            let ramp = if piece.ramped {
                attitude_target(cr, nd, a.kp_n_m * omega0 / a.blend_rad_s, 0.0, 0.0)
            } else {
                DMatrix::zeros(3, 2 * nd)
            };
            for r in 0..3 {
                for j in 0..2 * nd {
                    let i = 6 * cr + 3 + r;
                    if fixed[(r, j)] != 0.0 {
                        if j >= nd {
                            c.push(((i, j - nd), -fixed[(r, j)]));
                        } else {
                            k.push(((i, j), -fixed[(r, j)]));
                        }
                    }
                    if ramp[(r, j)] != 0.0 {
                        kc.push(((i, j), -ramp[(r, j)]));
                    }
                }
            }
            continue;
        }
        // Q = B_q L₁ F x, by the rows B_q touches and the columns F touches
        let p = &ctl.bq * &ctl.l1_cont;
        let rows: Vec<usize> = (0..nd)
            .filter(|&i| p.row(i).iter().any(|v| *v != 0.0))
            .collect();
        let cols: Vec<usize> = (0..2 * nd)
            .filter(|&j| ctl.f.column(j).iter().any(|v| *v != 0.0))
            .collect();
        for &i in &rows {
            for &j in &cols {
                let g: f64 = (0..p.ncols()).map(|o| p[(i, o)] * ctl.f[(o, j)]).sum();
                if g == 0.0 {
                    continue;
                }
                if j >= nd {
                    c.push(((i, j - nd), -g));
                } else {
                    kc.push(((i, j), -g));
                }
            }
        }
    }
    Ok(sp.with_added(&c, &k, &kc))
}

impl ClosedLoop {
    /// The loop of `spec` around `sys`, all modes.
    pub fn new(sys: &System, spec: &ControlSpec) -> Result<Self, ControlError> {
        Self::with_options(sys, spec, ModeSelection::All, 1)
    }

    /// The loop of `spec` around `sys`, computing the modes of `selection` (the modes of
    /// interest of a long chain, by shift-invert Krylov iteration as for the open loop),
    /// prepared and solved on up to `threads` threads.
    pub fn with_options(
        sys: &System,
        spec: &ControlSpec,
        selection: ModeSelection,
        threads: usize,
    ) -> Result<Self, ControlError> {
        let threads = threads.max(1);
        let sampled_model = SampledModel::new(sys, spec)?;
        let first = Piece::of(spec, 0.0);
        let solvers: [OnceLock<ModeSolver>; 4] = Default::default();
        let _ = solvers[first.index()].set(Self::solver(
            sys,
            spec,
            first,
            selection,
            threads,
            sampled_model.maps(),
        )?);
        Ok(Self {
            sys: sys.clone(),
            spec: spec.clone(),
            selection,
            threads,
            solvers,
            sampled_model,
        })
    }

    fn solver(
        sys: &System,
        spec: &ControlSpec,
        piece: Piece,
        selection: ModeSelection,
        threads: usize,
        maps: &ControllerMaps,
    ) -> Result<ModeSolver, ControlError> {
        let sp = closed_sparse(sys, spec, piece, threads, maps)?;
        Ok(ModeSolver::of_sparse(sys, sp, LateralPath::Auto)
            .with_selection(selection)
            .with_threads(threads))
    }

    /// The same loop recalling the matrix exponentials of its sampled loop from `shared` (and
    /// adding its own): loops that differ only in their damper gains share them all.
    pub(crate) fn with_shared_exponentials(
        mut self,
        shared: std::sync::Arc<super::analysis::Exponentials>,
    ) -> Self {
        self.sampled_model.share_exponentials(shared);
        self
    }

    /// The plant.
    pub fn system(&self) -> &System {
        &self.sys
    }

    /// The controllers.
    pub fn spec(&self) -> &ControlSpec {
        &self.spec
    }

    /// The controllers of the loop, attitude first, then the dampers in order.
    pub fn controllers(&self) -> Vec<ControllerId> {
        self.spec.controller_ids()
    }

    /// The continuous loop's solver for speed `omega`.
    fn solver_at(&self, omega: f64) -> Result<&ModeSolver, ControlError> {
        let piece = Piece::of(&self.spec, omega);
        let slot = &self.solvers[piece.index()];
        if let Some(s) = slot.get() {
            return Ok(s);
        }
        let s = Self::solver(
            &self.sys,
            &self.spec,
            piece,
            self.selection,
            self.threads,
            self.sampled_model.maps(),
        )?;
        Ok(slot.get_or_init(|| s))
    }

    /// The solver built on construction (the one of standstill's piece).
    fn first_solver(&self) -> &ModeSolver {
        self.solvers[Piece::of(&self.spec, 0.0).index()]
            .get()
            .expect("the first piece's solver is built with the loop")
    }

    /// The continuous loop (ideal controllers) as a plant.
    pub fn continuous(&self) -> ContinuousLoop<'_> {
        ContinuousLoop { cl: self }
    }

    /// The sampled loop as configured, as a plant (`None` without any controller: an open loop
    /// has no sample instants).
    pub fn sampled(&self) -> Option<SampledLoop<'_>> {
        self.sampled_with(1.0, &[])
    }

    /// The sampled loop with `extra_delay[i]` samples of delay added to controller `i` (in the
    /// order of [`ClosedLoop::controllers`]; missing entries add none, and the added delay is
    /// not compensated): what a delay margin asks of the loop.
    pub fn sampled_with_delays(&self, extra_delay: &[usize]) -> Option<SampledLoop<'_>> {
        self.sampled_with(1.0, extra_delay)
    }

    /// The sampled loop with every damper's `c_nr` multiplied by `c_scale` and `extra_delay[i]`
    /// samples of delay added to controller `i` (in the order of
    /// [`ClosedLoop::controllers`]; missing entries add none).
    pub(crate) fn sampled_with(
        &self,
        c_scale: f64,
        extra_delay: &[usize],
    ) -> Option<SampledLoop<'_>> {
        let period = hyperperiod(&self.spec)?;
        let n = self.controllers().len();
        let mut extra = extra_delay.to_vec();
        extra.resize(n, 0);
        Some(SampledLoop {
            cl: self,
            c_scale,
            extra_delay: extra,
            period_s: period,
            continuous_modes: None,
        })
    }

    /// The modes of loop `of` at `omega` (the sampled loop of a loop without controllers is
    /// its continuous one, the open loop).
    pub fn modes(&self, of: Loop, omega: f64) -> Result<PlantModes, ControlError> {
        match (of, self.sampled()) {
            (Loop::Sampled, Some(s)) => s.modes_at(omega),
            _ => self.continuous().modes_at(omega),
        }
    }

    /// The closed-loop Campbell diagram over `speeds` (ascending): both loops by the one
    /// engine, with critical speeds of the continuous loop for the excitation `orders` (a
    /// sampled loop's frequencies are aliased: no critical speeds there).
    pub fn campbell(
        &self,
        speeds: &[f64],
        orders: &[f64],
        opts: &CampbellOptions,
    ) -> Result<ClosedLoopCampbell, ControlError> {
        // the continuous loop's modes, solved once per speed for both diagrams
        let recorded = Recorded {
            inner: self.continuous(),
            modes: Default::default(),
        };
        let continuous = campbell_of(&recorded, speeds, orders, opts)?;
        let sampled = match self.sampled() {
            Some(mut s) => {
                s.continuous_modes = Some(&recorded);
                Some(campbell_of(&s, speeds, &[], opts)?)
            }
            None => None,
        };
        Ok(ClosedLoopCampbell::new(continuous, sampled))
    }
}

/// The continuous loop of a [`ClosedLoop`] as a [`LinearPlant`].
#[derive(Clone, Copy)]
pub struct ContinuousLoop<'a> {
    cl: &'a ClosedLoop,
}

impl LinearPlant for ContinuousLoop<'_> {
    type Error = ControlError;

    fn n_bodies(&self) -> usize {
        self.cl.sys.n_bodies()
    }

    fn modes_at(&self, omega: f64) -> Result<PlantModes, ControlError> {
        Ok(self.cl.solver_at(omega)?.modes_at(omega)?)
    }

    fn sweep_at(&self, omega: f64, sweep: &mut Sweep) -> Result<PlantModes, ControlError> {
        Ok(LinearPlant::sweep_at(
            self.cl.solver_at(omega)?,
            omega,
            sweep,
        )?)
    }

    fn continues(&self) -> bool {
        self.cl.first_solver().continues()
    }

    fn refine(
        &self,
        omega: f64,
        kind: ModeKind,
        lambda: C64,
        shape: &[C64],
    ) -> Option<(C64, Vec<C64>)> {
        LinearPlant::refine(self.cl.solver_at(omega).ok()?, omega, kind, lambda, shape)
    }

    fn decay_noise_1_s(&self, top_speed: f64) -> f64 {
        self.cl.first_solver().decay_noise_1_s(top_speed)
    }
}

/// The sampled loop of a [`ClosedLoop`] as a [`LinearPlant`]: zero-order hold at the control
/// rates, the configured delays (plus any extra), every `c_nr` scaled.
#[derive(Clone)]
pub struct SampledLoop<'a> {
    cl: &'a ClosedLoop,
    c_scale: f64,
    extra_delay: Vec<usize>,
    period_s: f64,
    /// The continuous loop's modes already solved at speeds of the grid (by the bits of the
    /// speed), which the pairing takes instead of solving them again.
    continuous_modes: Option<&'a Recorded<'a>>,
}

/// The continuous loop, keeping the modes it solves along a diagram's grid for the sampled
/// loop's pairing.
struct Recorded<'a> {
    inner: ContinuousLoop<'a>,
    modes: std::sync::Mutex<std::collections::HashMap<u64, ModeSet>>,
}

impl Recorded<'_> {
    fn keep(&self, omega: f64, m: &PlantModes) {
        self.modes
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .insert(omega.to_bits(), m.modes.clone());
    }
}

impl LinearPlant for Recorded<'_> {
    type Error = ControlError;

    fn n_bodies(&self) -> usize {
        self.inner.n_bodies()
    }

    fn modes_at(&self, omega: f64) -> Result<PlantModes, ControlError> {
        let m = self.inner.modes_at(omega)?;
        self.keep(omega, &m);
        Ok(m)
    }

    fn sweep_at(&self, omega: f64, sweep: &mut Sweep) -> Result<PlantModes, ControlError> {
        let m = self.inner.sweep_at(omega, sweep)?;
        self.keep(omega, &m);
        Ok(m)
    }

    fn continues(&self) -> bool {
        self.inner.continues()
    }

    fn refine(
        &self,
        omega: f64,
        kind: ModeKind,
        lambda: C64,
        shape: &[C64],
    ) -> Option<(C64, Vec<C64>)> {
        self.inner.refine(omega, kind, lambda, shape)
    }

    fn decay_noise_1_s(&self, top_speed: f64) -> f64 {
        self.inner.decay_noise_1_s(top_speed)
    }
}

impl SampledLoop<'_> {
    /// The hyperperiod of the control rates, s.
    pub(crate) fn period_s(&self) -> f64 {
        self.period_s
    }

    /// Least decay rate of every eigenvalue of the sampled loop at `omega` (the monodromy's,
    /// rigid-body motions apart), 1/s; infinite without any.
    pub fn least_decay_1_s(&self, omega: f64) -> Result<f64, ControlError> {
        Ok(self
            .eigenvalues(omega)?
            .first()
            .map_or(f64::INFINITY, |l| l.im))
    }

    /// Whirl speeds of the sampled loop at `omega`, least decay first (frequencies aliased).
    pub fn eigenvalues(&self, omega: f64) -> Result<Vec<C64>, ControlError> {
        Ok(self
            .cl
            .sampled_model
            .augmented(
                &self.cl.sys,
                &self.cl.spec,
                omega,
                self.c_scale,
                &self.extra_delay,
            )?
            .modes(self.cl.sampled_model.axial_cache())?
            .into_iter()
            .map(|m| m.lambda)
            .collect())
    }
}

impl LinearPlant for SampledLoop<'_> {
    type Error = ControlError;

    fn n_bodies(&self) -> usize {
        self.cl.sys.n_bodies()
    }

    fn modes_at(&self, omega: f64) -> Result<PlantModes, ControlError> {
        if let Some(m) = self.recalled(omega) {
            return self.paired(omega, m);
        }
        self.paired(omega, self.cl.continuous().modes_at(omega)?.modes)
    }

    fn sweep_at(&self, omega: f64, sweep: &mut Sweep) -> Result<PlantModes, ControlError> {
        if let Some(m) = self.recalled(omega) {
            return self.paired(omega, m);
        }
        // the continuous loop's modes continued along the sweep, as its own diagram has them
        self.paired(omega, self.cl.continuous().sweep_at(omega, sweep)?.modes)
    }

    fn continues(&self) -> bool {
        self.cl.continuous().continues()
    }

    fn alias_rad_s(&self) -> Option<f64> {
        Some(std::f64::consts::TAU / self.period_s)
    }

    fn decay_noise_1_s(&self, top_speed: f64) -> f64 {
        // the monodromy's eigenvalues to about ε of its norm: ε / T_h in the decay rates
        self.cl
            .first_solver()
            .decay_noise_1_s(top_speed)
            .max(10.0 * f64::EPSILON / self.period_s)
    }
}

impl SampledLoop<'_> {
    /// The continuous loop's modes at `omega` as its diagram solved them, if it did.
    fn recalled(&self, omega: f64) -> Option<ModeSet> {
        self.continuous_modes?
            .modes
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .get(&omega.to_bits())
            .cloned()
    }

    /// The sampled loop's eigenvalues at `omega`, each paired with the nearest mode of the
    /// continuous loop's `cont` (frequencies compared modulo the aliasing), whose kind,
    /// direction and shape it takes.
    fn paired(&self, omega: f64, cont: ModeSet) -> Result<PlantModes, ControlError> {
        let sampled = self.eigenvalues(omega)?;
        let alias = std::f64::consts::TAU / self.period_s;
        let cl: Vec<C64> = cont
            .modes
            .iter()
            .map(|m| C64::new(m.frequency_rad_s, m.decay_rate_1_s))
            .collect();
        let to_sampled = pair_nearest(
            &cl,
            &sampled,
            |x, y| aliased_distance(x, y, alias),
            |_, _| true,
        );
        let mut used = vec![false; sampled.len()];
        let mut modes = Vec::with_capacity(cont.modes.len());
        for (m, j) in cont.modes.iter().zip(&to_sampled) {
            let Some(j) = *j else { continue };
            used[j] = true;
            let l = sampled[j];
            modes.push(Mode {
                frequency_rad_s: l.re,
                decay_rate_1_s: l.im,
                damping_ratio: if l.norm() > 0.0 { l.im / l.norm() } else { 0.0 },
                kind: m.kind,
                direction: m.direction,
                relative_share: m.relative_share,
                shape: m.shape.clone(),
            });
        }
        let unpaired = sampled
            .iter()
            .zip(&used)
            .filter(|(_, u)| !**u)
            .map(|(l, _)| *l)
            .collect();
        Ok(PlantModes {
            modes: ModeSet {
                speed_rad_s: omega,
                modes,
                rigid_body: cont.rigid_body,
            },
            unpaired,
        })
    }
}

/// A closed loop's Campbell diagram: the continuous and the sampled loop, each a [`Campbell`]
/// of the one engine (branches tracked by shape, thresholds and critical speeds on the refined
/// eigenpair), with the least decay rate at each speed. `freerotor modes --campbell --format
/// json` writes it, and a study's `report.json` holds it for every point with controllers.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct ClosedLoopCampbell {
    /// Ideal controllers.
    pub continuous: Campbell,
    /// Sampled controllers (absent without any controller).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sampled: Option<Campbell>,
    /// Least decay rate at each speed, continuous loop, 1/s.
    pub least_decay_continuous_1_s: Vec<f64>,
    /// Least decay rate at each speed, sampled loop (every eigenvalue of the monodromy), 1/s.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub least_decay_sampled_1_s: Vec<f64>,
}

impl ClosedLoopCampbell {
    /// The diagram of the two loops' Campbell diagrams (on one grid).
    pub fn new(continuous: Campbell, sampled: Option<Campbell>) -> Self {
        Self {
            least_decay_continuous_1_s: continuous.least_decay_1_s(),
            least_decay_sampled_1_s: sampled
                .as_ref()
                .map(Campbell::least_decay_1_s)
                .unwrap_or_default(),
            continuous,
            sampled,
        }
    }

    /// Grid speeds, rad/s.
    pub fn speeds_rad_s(&self) -> &[f64] {
        &self.continuous.speeds_rad_s
    }

    /// The diagram of loop `of` (`None`: the sampled loop of a loop without controllers).
    pub fn of(&self, of: Loop) -> Option<&Campbell> {
        match of {
            Loop::Continuous => Some(&self.continuous),
            Loop::Sampled => self.sampled.as_ref(),
        }
    }

    /// The least decay rate of loop `of` over the grid and its speed.
    pub fn least(&self, of: Loop) -> Option<(f64, f64)> {
        self.of(of)?.least_decay()
    }
}

impl ClosedLoop {
    /// The sensitivity functions of loop `of` at spin speed `speed_rad_s` over `frequencies`
    /// (rad/s, positive, strictly ascending), the loop broken at the plant input (the
    /// controllers' outputs): per channel `S_ii` and its peak, `σ̄(S)` and its peak, and their
    /// ISO 14839-3 zones ([`super::sensitivity`]). The sampled loop needs one common control
    /// rate.
    pub fn sensitivity(
        &self,
        speed_rad_s: f64,
        frequencies: &[f64],
        of: Loop,
    ) -> Result<super::sensitivity::Sensitivity, ControlError> {
        super::sensitivity::sensitivity(
            &self.sys,
            &self.spec,
            &self.sampled_model,
            speed_rad_s,
            frequencies,
            of,
        )
    }
}

/// A delay margin of one controller.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DelayMargin {
    /// The controller.
    pub controller: ControllerId,
    /// Largest extra delay (whole samples of this controller, the others unchanged, not
    /// compensated) that keeps the sampled loop stable, up to the searched limit; `None` when
    /// the configured loop is unstable.
    pub extra_samples: Option<usize>,
    /// The controller's sample period, s.
    pub period_s: f64,
}

impl ClosedLoop {
    /// The same loop with every damper's `c_nr` multiplied by `k`.
    fn with_damper_gain(&self, k: f64) -> Result<ClosedLoop, ControlError> {
        let mut spec = self.spec.clone();
        for d in &mut spec.dampers {
            d.c_nr_n_s_m *= k;
        }
        Self::with_options(&self.sys, &spec, self.selection, self.threads)
    }

    /// Least decay rate of loop `of` at `omega` (negative: unstable), 1/s, over every
    /// eigenvalue (the sampled loop's controller states included).
    pub fn least_decay(&self, of: Loop, omega: f64) -> Result<f64, ControlError> {
        self.least_decay_scaled(of, omega, 1.0)
    }

    /// As [`ClosedLoop::least_decay`], every damper's `c_nr` multiplied by `k`.
    fn least_decay_scaled(&self, of: Loop, omega: f64, k: f64) -> Result<f64, ControlError> {
        match of {
            Loop::Sampled if self.sampled().is_some() => self
                .sampled_with(k, &[])
                .map_or(Ok(f64::INFINITY), |s| s.least_decay_1_s(omega)),
            _ if k == 1.0 => Ok(self.continuous().modes_at(omega)?.least_decay_1_s()),
            _ => Ok(self
                .with_damper_gain(k)?
                .continuous()
                .modes_at(omega)?
                .least_decay_1_s()),
        }
    }

    /// The range of the multiplier `κ` of every damper's `c_nr` that keeps loop `of` stable
    /// at `omega`, searched on `[1e-4, 1e4]` in quarter decades and refined by bisection to
    /// 1e-6 (bounds at the ends of that interval mean "at least as far").
    pub fn c_nr_range(&self, of: Loop, omega: f64) -> Result<StableRange, ControlError> {
        let stable = |k: f64| -> Result<bool, ControlError> {
            Ok(self.least_decay_scaled(of, omega, k)? > 0.0)
        };
        if !stable(1.0)? {
            return Ok(StableRange {
                lower: f64::NAN,
                upper: f64::NAN,
                nominal_stable: false,
            });
        }
        let edge = |mut good: f64, mut bad: f64| -> Result<f64, ControlError> {
            for _ in 0..40 {
                let mid = (good * bad).sqrt();
                if stable(mid)? {
                    good = mid;
                } else {
                    bad = mid;
                }
                if (bad / good - 1.0).abs() < 1e-6 {
                    break;
                }
            }
            Ok(good)
        };
        let step = 10f64.powf(0.25);
        let mut lo = 1.0;
        let lower = loop {
            let next = lo / step;
            if next < 1e-4 {
                break if stable(0.0)? { 0.0 } else { lo };
            }
            if !stable(next)? {
                break edge(lo, next)?;
            }
            lo = next;
        };
        let mut hi = 1.0;
        let upper = loop {
            let next = hi * step;
            if next > 1e4 {
                break hi;
            }
            if !stable(next)? {
                break edge(hi, next)?;
            }
            hi = next;
        };
        Ok(StableRange {
            lower,
            upper,
            nominal_stable: true,
        })
    }

    /// Delay margin of each controller at `omega`, in whole samples, searched up to
    /// `max_extra` (the sampled loop; empty without controllers).
    pub fn delay_margins(
        &self,
        omega: f64,
        max_extra: usize,
    ) -> Result<Vec<DelayMargin>, ControlError> {
        let ids = self.controllers();
        let mut out = Vec::with_capacity(ids.len());
        for (ci, &id) in ids.iter().enumerate() {
            let mut extra = vec![0usize; ids.len()];
            let mut margin = None;
            for e in 0..=max_extra {
                extra[ci] = e;
                let Some(s) = self.sampled_with(1.0, &extra) else {
                    break;
                };
                if s.least_decay_1_s(omega)? > 0.0 {
                    margin = Some(e);
                } else {
                    break;
                }
            }
            let period_s = match id {
                ControllerId::Attitude => self
                    .spec
                    .attitude
                    .as_ref()
                    .map_or(f64::NAN, |a| 1.0 / a.rate_hz),
                ControllerId::Damper(i) => 1.0 / self.spec.dampers[i].rate_hz,
            };
            out.push(DelayMargin {
                controller: id,
                extra_samples: margin,
                period_s,
            });
        }
        Ok(out)
    }

    /// The steady response of loop `of` at `omega` to the sensor biases of the loop's spec
    /// ([`BiasResponse`]; for the sampled loop exact for the dampers, see
    /// `control::analysis`).
    pub fn bias_response(&self, of: Loop, omega: f64) -> Result<BiasResponse, ControlError> {
        bias_response(&self.sys, &self.spec, omega, of == Loop::Sampled)
    }

    /// The limit cycle a resolution of `quantum_n` on every damper's commands leaves at `omega`:
    /// below a command amplitude of about half a step the quantizer outputs nothing, the damper is
    /// off and an unstable whirl grows; at large amplitudes its gain is 1. The motion settles
    /// where the describing function equals the least stable multiplier of `c_nr` ([`ClosedLoop::c_nr_range`]).
    /// The amplitude scales with `quantum_n`. `None` where the configured loop is unstable.
    pub fn quantization_limit(
        &self,
        of: Loop,
        omega: f64,
        quantum_n: f64,
    ) -> Result<Option<QuantizationLimit>, ControlError> {
        let r = self.c_nr_range(of, omega)?;
        if !r.nominal_stable {
            return Ok(None);
        }
        if r.lower == 0.0 {
            return Ok(Some(QuantizationLimit {
                gain_floor: 0.0,
                command_amplitude_n: None,
            }));
        }
        // the rising branch: from q/2 up to the peak of N near 0.707 q (bisection on N = floor)
        let q = quantum_n;
        let peak = q / 2f64.sqrt();
        if quantizer_gain(peak, q) < r.lower {
            return Ok(Some(QuantizationLimit {
                gain_floor: r.lower,
                command_amplitude_n: None,
            }));
        }
        let (mut lo, mut hi) = (0.5 * q, peak);
        for _ in 0..100 {
            let mid = 0.5 * (lo + hi);
            if quantizer_gain(mid, q) < r.lower {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        Ok(Some(QuantizationLimit {
            gain_floor: r.lower,
            command_amplitude_n: Some(0.5 * (lo + hi)),
        }))
    }
}
