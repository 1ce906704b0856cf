//! The closed loop at one speed as a report: what `freerotor modes` of a `[control]` file
//! prints and writes as JSON, computed by [`ClosedLoop::report`].

use super::analysis::{discrete_modes, effective_damping, hyperperiod, StableRange};
use super::plant::{ClosedLoop, Loop};
use super::ControlError;
use crate::analysis::linear::{Mode, ModeSet};
use crate::analysis::plant::{aliased_distance, pair_nearest};
use num_complex::Complex64 as C64;
use serde::Serialize;

/// Extra samples of delay searched for the delay margins.
const MAX_EXTRA_DELAY: usize = 20;

/// A whirl speed `λ = frequency + i decay rate`.
#[derive(Clone, Copy, Serialize)]
pub struct Whirl {
    /// Frequency, rad/s.
    pub frequency_rad_s: f64,
    /// Decay rate, 1/s.
    pub decay_rate_1_s: f64,
    /// Damping ratio `Im λ / |λ|`.
    pub damping_ratio: f64,
}

impl Whirl {
    /// The whirl speed `l` with its damping ratio.
    pub fn of(l: C64) -> Self {
        Self {
            frequency_rad_s: l.re,
            decay_rate_1_s: l.im,
            damping_ratio: if l.norm() > 0.0 { l.im / l.norm() } else { 0.0 },
        }
    }

    fn of_mode(m: &Mode) -> Self {
        Self {
            frequency_rad_s: m.frequency_rad_s,
            decay_rate_1_s: m.decay_rate_1_s,
            damping_ratio: m.damping_ratio,
        }
    }
}

/// One closed-loop mode with the open-loop mode it comes from and its sampled counterpart.
#[derive(Serialize)]
pub struct ModeRow {
    /// Kind.
    pub kind: &'static str,
    /// Whirl direction.
    pub direction: &'static str,
    /// The open-loop mode of the same kind and direction nearest it.
    pub open: Option<Whirl>,
    /// Continuous (ideal) controllers.
    pub continuous: Whirl,
    /// Sampled controllers (zero-order hold, configured delays); frequencies aliased modulo
    /// `2π / sampled_period_s`.
    pub sampled: Option<Whirl>,
}

/// A controller of the loop.
#[derive(Serialize)]
pub struct Controller {
    /// Name.
    pub name: String,
    /// Kind.
    pub kind: &'static str,
    /// Sample rate, Hz.
    pub rate_hz: f64,
    /// Configured delay, samples.
    pub delay_samples: usize,
    /// Actuator bandwidth, Hz (null: ideal actuators).
    pub bandwidth_hz: Option<f64>,
}

/// The damping a damper synthesizes (no constraint binding).
#[derive(Serialize)]
pub struct Effective {
    /// Damper name.
    pub damper: String,
    /// Configured `c_nr`, N s/m.
    pub c_nr_n_s_m: f64,
    /// `κ` of `L₁ = B (BᵀWB + ρI)⁺ BᵀW` in the lateral plane.
    pub qp_gain_lateral: f64,
    /// `κ` along the spin axis.
    pub qp_gain_axial: f64,
    /// `β` with `κ = β / (β + ρ)` (null for `ρ = 0`).
    pub beta_lateral: Option<f64>,
    /// `κ c_nr`, N s/m.
    pub lateral_n_s_m: f64,
    /// `κ_z c_nr`, N s/m.
    pub axial_n_s_m: f64,
    /// Whether the loop is exactly a passive damper of these coefficients.
    pub isotropic: bool,
}

/// A stable interval of the multiplier of every `c_nr`.
#[derive(Serialize)]
pub struct Range {
    /// Null when the configured loop is unstable.
    pub lower: Option<f64>,
    /// Largest stable multiplier (null when the configured loop is unstable).
    pub upper: Option<f64>,
    /// The search runs over `[1e-4, 1e4]`: a bound there means "at least as far".
    pub lower_at_search_limit: bool,
    /// Whether the upper bound is the search limit.
    pub upper_at_search_limit: bool,
}

impl Range {
    fn of(r: &StableRange) -> Self {
        let ok = r.nominal_stable;
        Self {
            lower: ok.then_some(r.lower),
            upper: ok.then_some(r.upper),
            lower_at_search_limit: ok && r.lower == 0.0,
            upper_at_search_limit: ok && r.upper >= 1e4 / 10f64.powf(0.25),
        }
    }

    /// The range as text (`[lower, upper]`, `≥` at the search limit).
    pub fn text(&self) -> String {
        match (self.lower, self.upper) {
            (Some(l), Some(u)) => {
                let lo = if self.lower_at_search_limit {
                    "0".to_string()
                } else {
                    format!("{l:.3}")
                };
                let hi = if self.upper_at_search_limit {
                    format!("≥ {u:.0}")
                } else {
                    format!("{u:.3}")
                };
                format!("[{lo}, {hi}]")
            }
            _ => "none: the configured loop is unstable".into(),
        }
    }
}

/// The stable ranges, continuous and sampled.
#[derive(Serialize)]
pub struct Ranges {
    /// Ideal controllers.
    pub continuous: Range,
    /// Sampled controllers.
    pub sampled: Range,
}

/// A delay margin.
#[derive(Serialize)]
pub struct DelayMargin {
    /// Controller name.
    pub controller: String,
    /// Largest extra delay (samples, uncompensated, others unchanged) that keeps the sampled
    /// loop stable; null when the configured loop is unstable.
    pub extra_samples: Option<usize>,
    /// Whether the search stopped at its limit (`searched_to`) still stable.
    pub at_search_limit: bool,
    /// Extra samples searched.
    pub searched_to: usize,
    /// Sample period, s.
    pub period_s: f64,
}

/// The closed loop at one speed.
#[derive(Serialize)]
pub struct ClosedLoopReport {
    /// Spin speed, rad/s.
    pub speed_rad_s: f64,
    /// The controllers of the loop.
    pub controllers: Vec<Controller>,
    /// The damping each damper synthesizes.
    pub effective_damping: Vec<Effective>,
    /// The closed-loop modes.
    pub modes: Vec<ModeRow>,
    /// Least decay rate of the continuous and of the sampled loop, 1/s.
    pub least_decay_continuous_1_s: f64,
    /// Least decay rate of the sampled loop, 1/s (null without controllers).
    pub least_decay_sampled_1_s: Option<f64>,
    /// Hyperperiod of the control rates, s.
    pub sampled_period_s: f64,
    /// Stable multipliers of every damper's `c_nr` (null without dampers).
    pub c_nr_multiplier: Option<Ranges>,
    /// Delay margin of each controller.
    pub delay_margins: Vec<DelayMargin>,
    /// With sensor biases, where the sampled loop is stable: its steady response (null
    /// otherwise).
    pub bias_response: Option<BiasSteady>,
    /// Per damper with a command resolution: the limit cycle it leaves.
    pub quantization: Vec<Quantization>,
}

/// The steady response to the sensor biases, per damper.
#[derive(Serialize)]
pub struct BiasSteady {
    /// Per damper.
    pub dampers: Vec<BiasDamper>,
    /// Steady tilt of the carrier's spin axis, rad.
    pub carrier_tilt_rad: f64,
}

#[derive(Serialize)]
/// The steady bias response of one damper.
pub struct BiasDamper {
    /// Damper name.
    pub damper: String,
    /// Steady relative displacement at each point, carrier axes, m.
    pub offset_m: Vec<[f64; 3]>,
    /// Steady actuator forces, N, and their 2-norm (the share of the force budget the bias
    /// takes).
    pub actuator_forces_n: Vec<f64>,
    /// 2-norm of the steady actuator forces, N.
    pub force_norm_n: f64,
    /// The damper's force budget, N (null: none).
    pub f_total_n: Option<f64>,
}

#[derive(Serialize)]
/// The limit cycle a damper's command resolution leaves.
pub struct Quantization {
    /// Damper name.
    pub damper: String,
    /// Command resolution, N.
    pub quantum_n: f64,
    /// Least stable multiplier of c_nr (sampled loop).
    pub gain_floor: Option<f64>,
    /// Actuator command amplitude of the limit cycle, N (null: none predicted).
    pub limit_cycle_command_n: Option<f64>,
}

fn lambda(m: &Mode) -> C64 {
    C64::new(m.frequency_rad_s, m.decay_rate_1_s)
}

impl ClosedLoop {
    /// The closed loop at the speed of the open-loop modes `open`, beside them: the modes of
    /// both loops paired with the open loop's, the damping each damper synthesizes, the stable
    /// range of the damper gain, the delay margins, the bias response and the quantization
    /// limit cycles (what `freerotor modes` of a `[control]` file prints).
    pub fn report(&self, open: &ModeSet) -> Result<ClosedLoopReport, ControlError> {
        let (sys, spec) = (self.system(), self.spec());
        let omega = open.speed_rad_s;
        let cont = self.modes(Loop::Continuous, omega)?.modes;
        let mut controllers = Vec::new();
        if let Some(a) = &spec.attitude {
            controllers.push(Controller {
                name: "attitude".into(),
                kind: "attitude",
                rate_hz: a.rate_hz,
                delay_samples: a.delay_samples,
                bandwidth_hz: None,
            });
        }
        for d in &spec.dampers {
            controllers.push(Controller {
                name: d.name.clone(),
                kind: "damper",
                rate_hz: d.rate_hz,
                delay_samples: d.delay_samples,
                bandwidth_hz: d.bandwidth_hz.is_finite().then_some(d.bandwidth_hz),
            });
        }
        let nc = controllers.len();
        let sampled = if nc > 0 {
            discrete_modes(sys, spec, omega, 1.0, &vec![0; nc])?
        } else {
            Vec::new()
        };
        let hyper = hyperperiod(spec).unwrap_or(f64::INFINITY);
        let cl: Vec<C64> = cont.modes.iter().map(lambda).collect();
        let ol: Vec<C64> = open.modes.iter().map(lambda).collect();
        let to_open = pair_nearest(
            &cl,
            &ol,
            |x, y| (x - y).norm(),
            |i, j| {
                cont.modes[i].kind == open.modes[j].kind
                    && cont.modes[i].direction == open.modes[j].direction
            },
        );
        // sampled frequencies are aliased modulo 2π / T_h: compare them so
        let alias = std::f64::consts::TAU / hyper;
        let sl: Vec<C64> = sampled.iter().map(|m| m.lambda).collect();
        let to_sampled = pair_nearest(&cl, &sl, |x, y| aliased_distance(x, y, alias), |_, _| true);
        let modes = cont
            .modes
            .iter()
            .enumerate()
            .map(|(i, m)| ModeRow {
                kind: m.kind.name(),
                direction: m.direction.name(),
                open: to_open[i].map(|j| Whirl::of_mode(&open.modes[j])),
                continuous: Whirl::of_mode(m),
                sampled: to_sampled[i].map(|j| Whirl::of(sl[j])),
            })
            .collect();
        let c_nr_multiplier = if spec.dampers.is_empty() {
            None
        } else {
            Some(Ranges {
                continuous: Range::of(&self.c_nr_range(Loop::Continuous, omega)?),
                sampled: Range::of(&self.c_nr_range(Loop::Sampled, omega)?),
            })
        };
        let delay_margins = if nc > 0 {
            self.delay_margins(omega, MAX_EXTRA_DELAY)?
                .into_iter()
                .map(|m| DelayMargin {
                    controller: spec.controller_name(m.controller).to_string(),
                    extra_samples: m.extra_samples,
                    at_search_limit: m.extra_samples == Some(MAX_EXTRA_DELAY),
                    searched_to: MAX_EXTRA_DELAY,
                    period_s: m.period_s,
                })
                .collect()
        } else {
            Vec::new()
        };
        let effective_damping = spec
            .dampers
            .iter()
            .map(|d| {
                let e = effective_damping(d);
                Effective {
                    damper: e.damper.clone(),
                    c_nr_n_s_m: e.c_nr_n_s_m,
                    qp_gain_lateral: e.lateral_gain,
                    qp_gain_axial: e.axial_gain,
                    beta_lateral: e.lateral_beta,
                    lateral_n_s_m: e.lateral_n_s_m(),
                    axial_n_s_m: e.axial_n_s_m(),
                    isotropic: e.isotropic,
                }
            })
            .collect();
        // a steady state exists only where the sampled loop is stable
        let stable = sampled.first().is_none_or(|m| m.lambda.im > 0.0);
        let bias_response = if spec.noise.bias.is_zero() || spec.dampers.is_empty() || !stable {
            None
        } else {
            let b = self.bias_response(Loop::Sampled, omega)?;
            Some(BiasSteady {
                dampers: b
                    .dampers
                    .iter()
                    .zip(&b.actuator_forces_n)
                    .map(|((name, pts), (_, u, norm))| BiasDamper {
                        damper: name.clone(),
                        offset_m: pts.iter().map(|(r, _)| [r.x, r.y, r.z]).collect(),
                        actuator_forces_n: u.clone(),
                        force_norm_n: *norm,
                        f_total_n: spec
                            .dampers
                            .iter()
                            .find(|d| &d.name == name)
                            .map(|d| d.f_total_n)
                            .filter(|f| f.is_finite()),
                    })
                    .collect(),
                carrier_tilt_rad: b.carrier_tilt_rad,
            })
        };
        let mut quantization = Vec::new();
        for d in spec.dampers.iter().filter(|d| d.quantum_n > 0.0) {
            let lim = self.quantization_limit(Loop::Sampled, omega, d.quantum_n)?;
            quantization.push(Quantization {
                damper: d.name.clone(),
                quantum_n: d.quantum_n,
                gain_floor: lim.map(|l| l.gain_floor),
                limit_cycle_command_n: lim.and_then(|l| l.command_amplitude_n),
            });
        }
        Ok(ClosedLoopReport {
            bias_response,
            quantization,
            speed_rad_s: omega,
            controllers,
            effective_damping,
            modes,
            least_decay_continuous_1_s: cont
                .modes
                .iter()
                .map(|m| m.decay_rate_1_s)
                .fold(f64::INFINITY, f64::min),
            least_decay_sampled_1_s: sampled.first().map(|m| m.lambda.im),
            sampled_period_s: hyper,
            c_nr_multiplier,
            delay_margins,
        })
    }
}
