//! Sensitivity functions of the closed loop, and their ISO 14839-3 zones.
//!
//! The loop is broken at the plant input: the controllers' outputs `g_c` as the linearization
//! of [`super::analysis`] represents them (the attitude torque, inertial components; each
//! damper's force at each of its points, inertial components). With `u` those outputs stacked
//! and `r` an input added to them, the sensitivity is the transfer from `r` to `u` with every
//! loop closed,
//!
//! ```text
//! S = (I + L)⁻¹,   L = −K (sI − A)⁻¹ B   (the return ratio at the plant input)
//! ```
//!
//! * **Continuous loop** (ideal controllers): the plant `M q̈ + (C + G) q̇ + (K + K_c) q = B_q u`
//!   and the controllers `u = L₁ F x` give, by the push-through identity,
//!   `S(jω) = I + L₁F [q̂; jω q̂]`, `(−ω² M + jω C_cl + K_cl) q̂ = B_q`, with the closed-loop
//!   matrices `C_cl = C + G − ∂Q/∂q̇`, `K_cl = K + K_c − ∂Q/∂q`: one complex solve per
//!   frequency, well defined wherever the closed loop has no pole at `jω` (an open loop's
//!   rigid-body poles at 0 are no obstacle above 0).
//! * **Sampled loop** (zero-order hold, delays, actuator lags, one common control rate): with
//!   `ζ⁻_k` the augmented state just before sample `k`, `E = exp(G_aug T)` and `R` the resets
//!   of a sample, the loop is `ζ⁻_{k+1} = E R ζ⁻_k`. Broken at the held outputs, the value a
//!   controller writes into its held output at sample `k` is `v_k = R_H ζ⁻_k` (`R_H` the held
//!   rows of `R`), and the plant receives `u_k = v_k + r_k`, so that
//!   `S(z) = I + R_H (zI − E R)⁻¹ E J` at `z = e^{jωT}` (`J` injects into the held rows). The
//!   channel is the held output at the sample instant in inertial components: the damper's
//!   force, held fixed in the turning carrier, turns between samples (`S_c = Ω [e_z]×` in the
//!   generator), but at the instants `kT` its inertial components are the coordinates in
//!   which the augmented generator is constant and the sampled loop is time-invariant. An
//!   actuator lag belongs to the held output (the channel is the applied force). `S(e^{jωT})`
//!   is periodic in `ω` with period `2π/T` and `|S|` symmetric about the Nyquist frequency
//!   `π/T`.
//!   Controllers at different rates make the loop periodic over the hyperperiod only, with no
//!   transfer function per channel: the sampled sensitivity is refused for them
//!   ([`SensitivityError::SeveralRates`]); their continuous sensitivity is defined.
//!
//! A channel without feedback (its row of `L₁ F` zero in both loops: the torque about the
//! spin axis, a force along an axis no actuator spans) has `S_ii ≡ 1` and is no loop: it is
//! left out. Per channel the diagonal element `|S_ii|`, and for the whole matrix its largest
//! singular value `σ̄(S)`, are reported with their peaks over the frequency grid, refined by a
//! golden-section search between the grid's neighbours of the largest value (a peak at an end
//! of the grid is flagged: the supremum may lie beyond).
//!
//! **ISO 14839-3** (active magnetic bearings, stability margin by the sensitivity peak): zone A
//! below 3 (9.5 dB), B below 4 (12 dB), C below 5 (14 dB), D from 5 up ([`Zone`]). The
//! standard grades each control axis by its own sensitivity: the loop's zone is its worst
//! channel's. The peak of `σ̄(S)` gets a zone too, the MIMO reading: it bounds every channel's
//! and also counts how an input at one controller's output drives another's (dampers that
//! see the same motion), but it mixes the channels' units (N m for the attitude torque, N for
//! the damper forces) and so depends on them where the attitude controller and a damper
//! interact.

use super::analysis::{close_continuous, ControllerMaps, LinearController, SampledModel};
use super::{ControlError, ControlSpec, ControllerId, Loop};
use crate::analysis::linear::LinearModel;
use crate::model::system::System;
use nalgebra::DMatrix;
use num_complex::Complex64 as C64;
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Errors of the sensitivity functions.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum SensitivityError {
    /// No frequency was given.
    #[error("sensitivity: no frequency given")]
    NoFrequencies,
    /// A frequency is not a positive finite number.
    #[error("sensitivity: frequency {frequency_rad_s} rad/s is not a positive finite number")]
    BadFrequency {
        /// The frequency, rad/s.
        frequency_rad_s: f64,
    },
    /// The frequencies are not strictly ascending.
    #[error("sensitivity: the frequencies must be strictly ascending ({next_rad_s} rad/s follows {previous_rad_s} rad/s)")]
    NotAscending {
        /// The earlier frequency, rad/s.
        previous_rad_s: f64,
        /// The one after it, rad/s.
        next_rad_s: f64,
    },
    /// The spin speed is not finite.
    #[error("sensitivity: spin speed {speed_rad_s} rad/s is not finite")]
    BadSpeed {
        /// The speed, rad/s.
        speed_rad_s: f64,
    },
    /// No controller output carries feedback.
    #[error("sensitivity: no controller output carries feedback (no loop to break)")]
    NoChannels,
    /// The sampled sensitivity of controllers at different rates.
    #[error(
        "sampled sensitivity: the controllers sample at different rates ({}); the loop is \
         periodic over their hyperperiod only and has no transfer function per channel: give \
         them one rate, or take the continuous loop's sensitivity",
        .rates_hz.iter().map(|r| format!("{r} Hz")).collect::<Vec<_>>().join(", ")
    )]
    SeveralRates {
        /// The controllers' rates, Hz.
        rates_hz: Vec<f64>,
    },
    /// The closed loop has a pole at the frequency (on the imaginary axis, or on the unit
    /// circle for the sampled loop): the sensitivity is unbounded there.
    #[error(
        "{loop_name} sensitivity at {frequency_rad_s} rad/s: the closed loop has a pole there \
         (the sensitivity is unbounded)"
    )]
    Singular {
        /// Which loop.
        loop_name: &'static str,
        /// The frequency, rad/s.
        frequency_rad_s: f64,
    },
}

/// A zone of ISO 14839-3 by the peak of the sensitivity.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub enum Zone {
    /// Peak below 3 (9.5 dB): newly commissioned machines.
    A,
    /// Peak from 3 to below 4 (12 dB): unrestricted long-term operation.
    B,
    /// Peak from 4 to below 5 (14 dB): restricted operation.
    C,
    /// Peak 5 or more: damage possible.
    D,
}

impl Zone {
    /// The zone of a sensitivity peak (`D` for a non-finite one).
    pub fn of(peak: f64) -> Zone {
        match peak {
            p if p < 3.0 => Zone::A,
            p if p < 4.0 => Zone::B,
            p if p < 5.0 => Zone::C,
            _ => Zone::D,
        }
    }

    /// The peak below which the zone ends (`+∞` for D).
    pub fn upper_bound(self) -> f64 {
        match self {
            Zone::A => 3.0,
            Zone::B => 4.0,
            Zone::C => 5.0,
            Zone::D => f64::INFINITY,
        }
    }

    /// The zone's letter.
    pub fn name(self) -> &'static str {
        match self {
            Zone::A => "A",
            Zone::B => "B",
            Zone::C => "C",
            Zone::D => "D",
        }
    }
}

/// One channel of the loop broken at the plant input: a component of a controller's output.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Channel {
    /// The controller.
    pub controller: ControllerId,
    /// The component of its output `g_c`: for the attitude controller 0, 1 (torque about the
    /// inertial x, y axes); for a damper `3 p + a`, the force at its point `p` along the
    /// inertial axis `a` (x, y, z).
    pub component: usize,
    /// Its name in outputs: `attitude.tau_x`, or `<damper>.p<k>.f_x`.
    pub name: String,
}

/// The peak of a sensitivity magnitude over frequency.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Peak {
    /// Peak magnitude (dimensionless).
    pub magnitude: f64,
    /// Its frequency, rad/s.
    pub frequency_rad_s: f64,
    /// Whether it lies at an end of the frequency grid (the supremum may lie beyond).
    pub at_grid_end: bool,
    /// Its ISO 14839-3 zone.
    pub zone: Zone,
}

impl Peak {
    /// The peak magnitude in dB, `20 log₁₀ |S|`.
    pub fn magnitude_db(&self) -> f64 {
        20.0 * self.magnitude.log10()
    }
}

/// The sensitivity functions of one loop at one spin speed over a frequency grid.
#[derive(Clone, Debug, PartialEq)]
pub struct Sensitivity {
    /// Spin speed, rad/s.
    pub speed_rad_s: f64,
    /// Which loop.
    pub of: Loop,
    /// The sample period of the sampled loop, s (`None`: continuous).
    pub period_s: Option<f64>,
    /// The channels (controller outputs with feedback), attitude first, then the dampers.
    pub channels: Vec<Channel>,
    /// The frequency grid, rad/s.
    pub frequencies_rad_s: Vec<f64>,
    /// `S` at each frequency (`jω`, or `e^{jωT}` for the sampled loop), channels × channels.
    pub values: Vec<DMatrix<C64>>,
    /// Per channel the peak of `|S_ii|`.
    pub peaks: Vec<Peak>,
    /// The peak of the largest singular value `σ̄(S)`.
    pub mimo_peak: Peak,
}

impl Sensitivity {
    /// `S_ii` of channel `i` over the grid.
    pub fn diagonal(&self, i: usize) -> Vec<C64> {
        self.values.iter().map(|s| s[(i, i)]).collect()
    }

    /// `|S_ii|` of channel `i` over the grid.
    pub fn magnitude(&self, i: usize) -> Vec<f64> {
        self.values.iter().map(|s| s[(i, i)].norm()).collect()
    }

    /// `σ̄(S)` over the grid.
    pub fn largest_singular_value(&self) -> Vec<f64> {
        self.values.iter().map(sigma_max).collect()
    }

    /// The loop's ISO 14839-3 zone: its worst channel's (the standard grades each control
    /// axis by its own sensitivity; [`Sensitivity::mimo_peak`] carries the zone of `σ̄(S)`,
    /// stricter, and dependent on the channels' units).
    pub fn zone(&self) -> Zone {
        self.peaks.iter().map(|p| p.zone).fold(Zone::A, Zone::max)
    }
}

/// Frequencies log-spaced from `from` to `to` rad/s (`n ≥ 2`, both ends exact).
pub fn log_frequencies(from: f64, to: f64, n: usize) -> Vec<f64> {
    let (a, b) = (from.ln(), to.ln());
    (0..n)
        .map(|i| {
            if i + 1 == n {
                to
            } else if i == 0 {
                from
            } else {
                (a + (b - a) * i as f64 / (n - 1) as f64).exp()
            }
        })
        .collect()
}

/// The default grid of a loop: 400 frequencies log-spaced from 1 rad/s (or a thousandth of
/// the Nyquist frequency, if lower) to the fastest controller's Nyquist frequency `π f`
/// (`None` without a controller).
pub fn default_frequencies(spec: &ControlSpec) -> Option<Vec<f64>> {
    let fastest = spec
        .attitude
        .iter()
        .map(|a| a.rate_hz)
        .chain(spec.dampers.iter().map(|d| d.rate_hz))
        .fold(0.0, f64::max);
    let to = std::f64::consts::PI * fastest;
    (to.is_finite() && to > 0.0).then(|| log_frequencies((1e-3 * to).min(1.0), to, 400))
}

/// The peaks of a loop's sensitivity functions at one speed ([`crate::control::ClosedLoop::sensitivity`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LoopSensitivity {
    /// Spin speed, rad/s.
    pub speed_rad_s: f64,
    /// Which loop: `sampled`, or `continuous` (asked for, or a sampled loop of several control
    /// rates, whose sensitivity is not defined here).
    #[serde(rename = "loop")]
    pub of: String,
    /// Per channel (a controller output component): its name and the peak of `|S_ii|`.
    pub channels: Vec<(String, Peak)>,
    /// The peak of `σ̄(S)`.
    pub mimo_peak: Peak,
    /// The loop's zone: its worst channel's.
    pub zone: Zone,
}

impl LoopSensitivity {
    /// The channel of the highest peak, and that peak (`None`: no channel).
    pub fn worst_channel(&self) -> Option<&(String, Peak)> {
        self.channels
            .iter()
            .max_by(|a, b| a.1.magnitude.total_cmp(&b.1.magnitude))
    }

    /// The peaks of `cl`'s sensitivity at `speed` on the default grid, the sampled loop where
    /// `sampled` and defined (one control rate), else the continuous one.
    pub fn of(
        cl: &crate::control::ClosedLoop,
        speed: f64,
        sampled: bool,
    ) -> Result<Self, ControlError> {
        let w = default_frequencies(cl.spec()).ok_or(ControlError::NoChannels)?;
        let s = match cl.sensitivity(
            speed,
            &w,
            if sampled {
                Loop::Sampled
            } else {
                Loop::Continuous
            },
        ) {
            Err(ControlError::Sensitivity(SensitivityError::SeveralRates { .. })) => {
                cl.sensitivity(speed, &w, Loop::Continuous)?
            }
            r => r?,
        };
        Ok(Self {
            speed_rad_s: speed,
            of: s.of.name().to_string(),
            channels: s
                .channels
                .iter()
                .map(|c| c.name.clone())
                .zip(s.peaks.iter().copied())
                .collect(),
            mimo_peak: s.mimo_peak,
            zone: s.zone(),
        })
    }
}

fn sigma_max(s: &DMatrix<C64>) -> f64 {
    s.singular_values().iter().copied().fold(0.0, f64::max)
}

/// How `S` is evaluated at one frequency.
enum Evaluator {
    /// `S(jω) = I + K_q q̂ + jω K_v q̂`, `(K_cl + jω C_cl − ω² M) q̂ = B_q`.
    Continuous {
        m: DMatrix<f64>,
        c: DMatrix<f64>,
        k: DMatrix<f64>,
        /// `L₁F` rows of the channels on `q` and on `q̇`.
        kq: DMatrix<f64>,
        kv: DMatrix<f64>,
        /// `B_q` columns of the channels.
        bq: DMatrix<f64>,
    },
    /// `S(z) = I + R_H (zI − E R)⁻¹ E J`.
    Sampled {
        period_s: f64,
        closed: DMatrix<f64>,
        rh: DMatrix<f64>,
        ej: DMatrix<f64>,
    },
}

fn complex(m: &DMatrix<f64>) -> DMatrix<C64> {
    m.map(|x| C64::new(x, 0.0))
}

impl Evaluator {
    fn loop_name(&self) -> &'static str {
        match self {
            Evaluator::Continuous { .. } => Loop::Continuous.name(),
            Evaluator::Sampled { .. } => Loop::Sampled.name(),
        }
    }

    fn at(&self, w: f64) -> Result<DMatrix<C64>, SensitivityError> {
        let singular = || SensitivityError::Singular {
            loop_name: self.loop_name(),
            frequency_rad_s: w,
        };
        let jw = C64::new(0.0, w);
        let s = match self {
            Evaluator::Continuous {
                m,
                c,
                k,
                kq,
                kv,
                bq,
            } => {
                let z = complex(k) + complex(c) * jw - complex(m) * C64::new(w * w, 0.0);
                let q = z.lu().solve(&complex(bq)).ok_or_else(singular)?;
                let n = kq.nrows();
                DMatrix::identity(n, n) + complex(kq) * &q + complex(kv) * &q * jw
            }
            Evaluator::Sampled {
                period_s,
                closed,
                rh,
                ej,
            } => {
                let z = (jw * *period_s).exp();
                let n = closed.nrows();
                let a = DMatrix::<C64>::identity(n, n) * z - complex(closed);
                let x = a.lu().solve(&complex(ej)).ok_or_else(singular)?;
                let nc = rh.nrows();
                DMatrix::identity(nc, nc) + complex(rh) * x
            }
        };
        if s.iter().all(|v| v.re.is_finite() && v.im.is_finite()) {
            Ok(s)
        } else {
            Err(singular())
        }
    }
}

/// The channels of `ctrls` with feedback: `(controller index, component, channel)`.
fn channels_of(spec: &ControlSpec, ctrls: &[LinearController]) -> Vec<(usize, usize, Channel)> {
    let mut out = Vec::new();
    for (ci, c) in ctrls.iter().enumerate() {
        let maps = [&c.l1_cont * &c.f, &c.l1_disc * &c.f];
        let scale = maps.iter().map(|m| m.amax()).fold(0.0, f64::max);
        for i in 0..c.f.nrows() {
            let fed = maps
                .iter()
                .any(|m| m.row(i).amax() > 1e-12 * scale && scale > 0.0);
            if !fed {
                continue;
            }
            let axis = ["x", "y", "z"][i % 3];
            let name = match c.id {
                ControllerId::Attitude => format!("attitude.tau_{axis}"),
                ControllerId::Damper(_) => {
                    format!("{}.p{}.f_{axis}", spec.controller_name(c.id), i / 3)
                }
            };
            out.push((
                ci,
                i,
                Channel {
                    controller: c.id,
                    component: i,
                    name,
                },
            ));
        }
    }
    out
}

/// The largest of `f` near the grid's largest value `vals[i]` (golden section between the
/// grid's neighbours), and whether it is at an end of the grid.
fn refine(
    f: &dyn Fn(f64) -> Result<f64, SensitivityError>,
    grid: &[f64],
    vals: &[f64],
) -> Result<Peak, SensitivityError> {
    let (i, &v) =
        vals.iter().enumerate().fold(
            (0, &f64::NEG_INFINITY),
            |a, b| if *b.1 > *a.1 { b } else { a },
        );
    let mut best = (grid[i], v);
    let interior = i > 0 && i + 1 < grid.len();
    if interior {
        let (mut a, mut b) = (grid[i - 1], grid[i + 1]);
        let g = 0.5 * (5f64.sqrt() - 1.0);
        let mut x1 = b - g * (b - a);
        let mut x2 = a + g * (b - a);
        let (mut f1, mut f2) = (f(x1)?, f(x2)?);
        for _ in 0..200 {
            if b - a <= 1e-13 * b.abs() {
                break;
            }
            if f1 >= f2 {
                b = x2;
                x2 = x1;
                f2 = f1;
                x1 = b - g * (b - a);
                f1 = f(x1)?;
            } else {
                a = x1;
                x1 = x2;
                f1 = f2;
                x2 = a + g * (b - a);
                f2 = f(x2)?;
            }
            for (x, fx) in [(x1, f1), (x2, f2)] {
                if fx > best.1 {
                    best = (x, fx);
                }
            }
        }
    }
    Ok(Peak {
        magnitude: best.1,
        frequency_rad_s: best.0,
        at_grid_end: !interior,
        zone: Zone::of(best.1),
    })
}

/// The sensitivity of loop `of` of `spec` around `sys` at `omega` over `frequencies` (rad/s,
/// positive; [`ClosedLoop::sensitivity`](super::ClosedLoop::sensitivity)).
pub(crate) fn sensitivity(
    sys: &System,
    spec: &ControlSpec,
    sampled: &SampledModel,
    omega: f64,
    frequencies: &[f64],
    of: Loop,
) -> Result<Sensitivity, ControlError> {
    if !omega.is_finite() {
        return Err(SensitivityError::BadSpeed { speed_rad_s: omega }.into());
    }
    if frequencies.is_empty() {
        return Err(SensitivityError::NoFrequencies.into());
    }
    if let Some(&w) = frequencies.iter().find(|w| !(w.is_finite() && **w > 0.0)) {
        return Err(SensitivityError::BadFrequency { frequency_rad_s: w }.into());
    }
    if let Some(w) = frequencies.windows(2).find(|w| w[1] <= w[0]) {
        return Err(SensitivityError::NotAscending {
            previous_rad_s: w[0],
            next_rad_s: w[1],
        }
        .into());
    }
    let maps: &ControllerMaps = sampled.maps();
    let ctrls = maps.at(sys, spec, omega, 1.0);
    let chans = channels_of(spec, &ctrls);
    if chans.is_empty() {
        return Err(SensitivityError::NoChannels.into());
    }
    let nc = chans.len();
    let eval = match of {
        Loop::Continuous => {
            let mut lm = LinearModel::new(sys, omega)?;
            close_continuous(&mut lm, &ctrls);
            let nd = lm.m.nrows();
            let mut kq = DMatrix::zeros(nc, nd);
            let mut kv = DMatrix::zeros(nc, nd);
            let mut bq = DMatrix::zeros(nd, nc);
            for (r, (ci, i, _)) in chans.iter().enumerate() {
                let c = &ctrls[*ci];
                let row = (&c.l1_cont * &c.f).row(*i).into_owned();
                kq.row_mut(r).copy_from(&row.columns(0, nd));
                kv.row_mut(r).copy_from(&row.columns(nd, nd));
                bq.column_mut(r).copy_from(&c.bq.column(*i));
            }
            Evaluator::Continuous {
                m: lm.m.clone(),
                c: &lm.c + &lm.g,
                k: &lm.k + &lm.kc,
                kq,
                kv,
                bq,
            }
        }
        Loop::Sampled => {
            let one = sampled
                .augmented(sys, spec, omega, 1.0, &[])?
                .one_rate()?
                .ok_or_else(|| SensitivityError::SeveralRates {
                    rates_hz: ctrls.iter().map(|c| 1.0 / c.period_s).collect(),
                })?;
            let rows: Vec<usize> = chans
                .iter()
                .map(|(ci, i, _)| one.held_rows[*ci].start + i)
                .collect();
            Evaluator::Sampled {
                period_s: one.period_s,
                closed: &one.propagator * &one.reset,
                rh: one.reset.select_rows(&rows),
                ej: one.propagator.select_columns(&rows),
            }
        }
    };
    let values: Vec<DMatrix<C64>> = frequencies
        .iter()
        .map(|&w| eval.at(w))
        .collect::<Result<_, _>>()
        .map_err(ControlError::from)?;
    let mut peaks = Vec::with_capacity(nc);
    for i in 0..nc {
        let vals: Vec<f64> = values.iter().map(|s| s[(i, i)].norm()).collect();
        peaks.push(refine(
            &|w| Ok(eval.at(w)?[(i, i)].norm()),
            frequencies,
            &vals,
        )?);
    }
    let sig: Vec<f64> = values.iter().map(sigma_max).collect();
    let mimo_peak = refine(&|w| Ok(sigma_max(&eval.at(w)?)), frequencies, &sig)?;
    Ok(Sensitivity {
        speed_rad_s: omega,
        of,
        period_s: match &eval {
            Evaluator::Sampled { period_s, .. } => Some(*period_s),
            Evaluator::Continuous { .. } => None,
        },
        channels: chans.into_iter().map(|(_, _, c)| c).collect(),
        frequencies_rad_s: frequencies.to_vec(),
        values,
        peaks,
        mimo_peak,
    })
}
