//! A linear plant about steady spin: what the Campbell engine ([`crate::analysis::campbell`])
//! asks of a system, whether an open loop or a closed one.
//!
//! [`ModeSolver`] is the open-loop plant (and, built on a closed loop's matrices, the closed loop
//! with ideal continuous-time controllers: linear feedback of displacements and velocities only
//! adds to the damping and stiffness). A sampled loop is a plant of its own
//! (`crate::control::plant::SampledLoop`): its eigenvalues come from the monodromy matrix over
//! the hyperperiod of its control rates, their frequencies known only modulo the aliasing
//! frequency [`LinearPlant::alias_rad_s`].

use crate::analysis::linear::{LinearError, ModeKind, ModeSet, ModeSolver, Sweep};
use num_complex::Complex64 as C64;

/// The modes of a plant at one speed.
#[derive(Clone, Debug)]
pub struct PlantModes {
    /// The classified modes (kind, direction, shape), rigid-body eigenvalues apart.
    pub modes: ModeSet,
    /// Whirl speeds of the plant's other eigenvalues, which are no mode of [`PlantModes::modes`]
    /// (a sampled loop's hold, delay and actuator-lag states that no plant mode pairs with):
    /// they count for the least decay rate, not for the branches of a diagram.
    pub unpaired: Vec<C64>,
}

impl PlantModes {
    /// Least decay rate of every eigenvalue, modes and unpaired ones, 1/s (infinite without
    /// any).
    pub fn least_decay_1_s(&self) -> f64 {
        self.modes
            .modes
            .iter()
            .map(|m| m.decay_rate_1_s)
            .chain(self.unpaired.iter().map(|l| l.im))
            .fold(f64::INFINITY, f64::min)
    }
}

/// A linear plant about steady spin, as the Campbell engine sees it: its modes at any speed,
/// optionally continued along a sweep and refined one at a time.
pub trait LinearPlant: Sync {
    /// The plant's error.
    type Error: From<LinearError> + Send;

    /// Bodies of the system (lateral shapes hold four coordinates per body).
    fn n_bodies(&self) -> usize;

    /// The modes at spin speed `omega`, rad/s.
    fn modes_at(&self, omega: f64) -> Result<PlantModes, Self::Error>;

    /// The modes at `omega` as the next speed of a sweep (continued from the speed before where
    /// the plant can; by default solved afresh, counted in [`Sweep::dense`]).
    fn sweep_at(&self, omega: f64, sweep: &mut Sweep) -> Result<PlantModes, Self::Error> {
        sweep.dense += 1;
        self.modes_at(omega)
    }

    /// Whether [`LinearPlant::sweep_at`] continues the modes from one speed to the next (a
    /// diagram then sweeps contiguous parts of its grid; otherwise it hands out single speeds).
    fn continues(&self) -> bool {
        false
    }

    /// One mode refined at `omega` from an approximate whirl speed and shape, without solving
    /// the whole problem (`None`: the plant cannot; the engine then solves the speed and
    /// follows the shape).
    fn refine(
        &self,
        omega: f64,
        kind: ModeKind,
        lambda: C64,
        shape: &[C64],
    ) -> Option<(C64, Vec<C64>)> {
        let _ = (omega, kind, lambda, shape);
        None
    }

    /// The frequency modulo which the plant's frequencies are known (a sampled loop's
    /// `2π / T_h`), rad/s; `None` for a continuous-time plant.
    fn alias_rad_s(&self) -> Option<f64> {
        None
    }

    /// Decay rates smaller than this in magnitude are within the rounding error of the
    /// eigen-solution at speeds up to `top_speed`, 1/s.
    fn decay_noise_1_s(&self, top_speed: f64) -> f64;
}

impl LinearPlant for ModeSolver {
    type Error = LinearError;

    fn n_bodies(&self) -> usize {
        self.model().m.len() / 6
    }

    fn modes_at(&self, omega: f64) -> Result<PlantModes, LinearError> {
        Ok(PlantModes {
            modes: self.at_speed(omega)?,
            unpaired: Vec::new(),
        })
    }

    fn sweep_at(&self, omega: f64, sweep: &mut Sweep) -> Result<PlantModes, LinearError> {
        Ok(PlantModes {
            modes: ModeSolver::sweep_at(self, omega, sweep)?,
            unpaired: Vec::new(),
        })
    }

    fn continues(&self) -> bool {
        self.continues_selection()
    }

    fn refine(
        &self,
        omega: f64,
        kind: ModeKind,
        lambda: C64,
        shape: &[C64],
    ) -> Option<(C64, Vec<C64>)> {
        ModeSolver::refine(self, omega, kind, lambda, shape)
    }

    fn decay_noise_1_s(&self, top_speed: f64) -> f64 {
        let sp = self.model();
        let top: f64 = if sp.n_dof() > 0 { 1.0 } else { 0.0 };
        10.0 * f64::EPSILON * top.max(sp.state_amax(top_speed))
    }
}

/// Distance of whirl speeds with frequencies compared modulo `alias` (none where infinite).
pub(crate) fn aliased_distance(x: C64, y: C64, alias: f64) -> f64 {
    let mut df = x.re - y.re;
    if alias.is_finite() {
        df -= alias * (df / alias).round();
    }
    df.hypot(x.im - y.im)
}

/// Greedy pairing of `a` with `b`: nearest pairs first, where `ok`.
pub(crate) fn pair_nearest(
    a: &[C64],
    b: &[C64],
    dist: impl Fn(C64, C64) -> f64,
    ok: impl Fn(usize, usize) -> bool,
) -> Vec<Option<usize>> {
    let mut cand: Vec<(f64, usize, usize)> = Vec::new();
    for (i, x) in a.iter().enumerate() {
        for (j, y) in b.iter().enumerate() {
            if ok(i, j) {
                cand.push((dist(*x, *y), i, j));
            }
        }
    }
    cand.sort_by(|p, q| p.0.total_cmp(&q.0));
    let mut out = vec![None; a.len()];
    let mut used = vec![false; b.len()];
    for (_, i, j) in cand {
        if out[i].is_none() && !used[j] {
            out[i] = Some(j);
            used[j] = true;
        }
    }
    out
}
