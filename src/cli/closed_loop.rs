//! The closed loop of a `[control]` file in `freerotor modes`: open- and closed-loop whirl
//! speeds side by side (continuous, and sampled at the control rates), the damping each
//! damper synthesizes, the stable range of `c_nr` and the delay margins.

use anyhow::Result;
use freerotor::analysis::linear::{Mode, ModeSet};
use freerotor::control::analysis::{
    c_nr_range, closed_loop_modes, delay_margins, discrete_modes, effective_damping, hyperperiod,
    StableRange,
};
use freerotor::control::campbell::{aliased_distance, pair_nearest};
use freerotor::control::ControlSpec;
use freerotor::model::system::System;
use freerotor::output::files::CsvText;
use num_complex::Complex64 as C64;
use serde::Serialize;

/// Extra samples of delay searched for the delay margins.
const MAX_EXTRA_DELAY: usize = 20;

/// A whirl speed `λ = frequency + i decay rate`.
#[derive(Clone, Copy, Serialize)]
pub struct Whirl {
    frequency_rad_s: f64,
    decay_rate_1_s: f64,
    damping_ratio: f64,
}

impl Whirl {
    fn of(l: C64) -> Self {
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
    kind: &'static str,
    direction: &'static str,
    /// The open-loop mode of the same kind and direction nearest it.
    open: Option<Whirl>,
    /// Continuous (ideal) controllers.
    continuous: Whirl,
    /// Sampled controllers (zero-order hold, configured delays); frequencies aliased modulo
    /// `2π / sampled_period_s`.
    sampled: Option<Whirl>,
}

/// A controller of the loop.
#[derive(Serialize)]
pub struct Controller {
    name: String,
    kind: &'static str,
    rate_hz: f64,
    delay_samples: usize,
    /// Actuator bandwidth, Hz (null: ideal actuators).
    bandwidth_hz: Option<f64>,
}

/// The damping a damper synthesizes (no constraint binding).
#[derive(Serialize)]
pub struct Effective {
    damper: String,
    c_nr_n_s_m: f64,
    /// `κ` of `L₁ = B (BᵀWB + ρI)⁺ BᵀW` in the lateral plane.
    qp_gain_lateral: f64,
    /// `κ` along the spin axis.
    qp_gain_axial: f64,
    /// `β` with `κ = β / (β + ρ)` (null for `ρ = 0`).
    beta_lateral: Option<f64>,
    /// `κ c_nr`, N s/m.
    lateral_n_s_m: f64,
    /// `κ_z c_nr`, N s/m.
    axial_n_s_m: f64,
    /// Whether the loop is exactly a passive damper of these coefficients.
    isotropic: bool,
}

/// A stable interval of the multiplier of every `c_nr`.
#[derive(Serialize)]
pub struct Range {
    /// Null when the configured loop is unstable.
    lower: Option<f64>,
    upper: Option<f64>,
    /// The search runs over `[1e-4, 1e4]`: a bound there means "at least as far".
    lower_at_search_limit: bool,
    upper_at_search_limit: bool,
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

    fn text(&self) -> String {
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
    continuous: Range,
    sampled: Range,
}

/// A delay margin.
#[derive(Serialize)]
pub struct DelayMargin {
    controller: String,
    /// Largest extra delay (samples, uncompensated, others unchanged) that keeps the sampled
    /// loop stable; null when the configured loop is unstable.
    extra_samples: Option<usize>,
    /// Whether the search stopped at its limit (`searched_to`) still stable.
    at_search_limit: bool,
    searched_to: usize,
    period_s: f64,
}

/// The closed loop at one speed.
#[derive(Serialize)]
pub struct ClosedLoop {
    speed_rad_s: f64,
    controllers: Vec<Controller>,
    effective_damping: Vec<Effective>,
    modes: Vec<ModeRow>,
    /// Least decay rate of the continuous and of the sampled loop, 1/s.
    least_decay_continuous_1_s: f64,
    least_decay_sampled_1_s: Option<f64>,
    /// Hyperperiod of the control rates, s.
    sampled_period_s: f64,
    /// Stable multipliers of every damper's `c_nr` (null without dampers).
    c_nr_multiplier: Option<Ranges>,
    delay_margins: Vec<DelayMargin>,
    /// With sensor biases, where the sampled loop is stable: its steady response (null
    /// otherwise).
    bias_response: Option<BiasSteady>,
    /// Per damper with a command resolution: the limit cycle it leaves.
    quantization: Vec<Quantization>,
}

/// The steady response to the sensor biases, per damper.
#[derive(Serialize)]
struct BiasSteady {
    dampers: Vec<BiasDamper>,
    carrier_tilt_rad: f64,
}

#[derive(Serialize)]
struct BiasDamper {
    damper: String,
    /// Steady relative displacement at each point, carrier axes, m.
    offset_m: Vec<[f64; 3]>,
    /// Steady actuator forces, N, and their 2-norm (the share of the force budget the bias
    /// takes).
    actuator_forces_n: Vec<f64>,
    force_norm_n: f64,
    f_total_n: Option<f64>,
}

#[derive(Serialize)]
struct Quantization {
    damper: String,
    quantum_n: f64,
    /// Least stable multiplier of c_nr (sampled loop).
    gain_floor: Option<f64>,
    /// Actuator command amplitude of the limit cycle, N (null: none predicted).
    limit_cycle_command_n: Option<f64>,
}

fn lambda(m: &Mode) -> C64 {
    C64::new(m.frequency_rad_s, m.decay_rate_1_s)
}

/// The closed loop of `spec` on `sys` at `omega`, beside the open-loop modes `open`.
pub fn analyse(sys: &System, spec: &ControlSpec, open: &ModeSet) -> Result<ClosedLoop> {
    let omega = open.speed_rad_s;
    let cont = closed_loop_modes(sys, spec, omega)?;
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
            continuous: Range::of(&c_nr_range(sys, spec, omega, false)?),
            sampled: Range::of(&c_nr_range(sys, spec, omega, true)?),
        })
    };
    let delay_margins = if nc > 0 {
        delay_margins(sys, spec, omega, MAX_EXTRA_DELAY)?
            .into_iter()
            .map(|(controller, m, period_s)| DelayMargin {
                controller,
                extra_samples: m,
                at_search_limit: m == Some(MAX_EXTRA_DELAY),
                searched_to: MAX_EXTRA_DELAY,
                period_s,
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
        let b = freerotor::control::analysis::bias_response(sys, spec, omega, true)?;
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
        let lim =
            freerotor::control::analysis::quantization_limit(sys, spec, omega, d.quantum_n, true)?;
        quantization.push(Quantization {
            damper: d.name.clone(),
            quantum_n: d.quantum_n,
            gain_floor: lim.map(|l| l.gain_floor),
            limit_cycle_command_n: lim.and_then(|l| l.command_amplitude_n),
        });
    }
    Ok(ClosedLoop {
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

impl ClosedLoop {
    /// Spin speed, rad/s.
    pub fn speed_rad_s(&self) -> f64 {
        self.speed_rad_s
    }
}

/// Every number of `cl` is finite (a bound at the search limit is finite too).
pub fn finite_values(cl: &ClosedLoop) -> impl Iterator<Item = (&'static str, f64)> + '_ {
    cl.modes
        .iter()
        .flat_map(|m| {
            [Some(m.continuous), m.open, m.sampled]
                .into_iter()
                .flatten()
                .flat_map(|w| {
                    [
                        ("frequency_rad_s", w.frequency_rad_s),
                        ("decay_rate_1_s", w.decay_rate_1_s),
                    ]
                })
        })
        .chain(cl.effective_damping.iter().flat_map(|e| {
            [
                ("qp_gain_lateral", e.qp_gain_lateral),
                ("qp_gain_axial", e.qp_gain_axial),
            ]
        }))
}

fn whirl_text(w: Option<Whirl>) -> String {
    match w {
        Some(w) => format!("{:11.4} {:+10.4}i", w.frequency_rad_s, w.decay_rate_1_s),
        None => format!("{:>23}", "–"),
    }
}

/// `cl` as text.
pub fn print_text(cl: &ClosedLoop) {
    let ctrl: Vec<String> = cl
        .controllers
        .iter()
        .map(|c| {
            let name = if c.kind == "damper" {
                format!("damper {}", c.name)
            } else {
                c.name.clone()
            };
            let lag = c
                .bandwidth_hz
                .map_or(String::new(), |b| format!(", actuators {b} Hz"));
            format!("{name} ({} Hz, delay {}{lag})", c.rate_hz, c.delay_samples)
        })
        .collect();
    println!(
        "closed loop at {} rad/s: {}",
        cl.speed_rad_s,
        if ctrl.is_empty() {
            "no controllers".to_string()
        } else {
            ctrl.join(", ")
        }
    );
    for e in &cl.effective_damping {
        let why = match e.beta_lateral {
            Some(b) => format!(" = c_nr · β/(β + ρ), β = {b:.6}"),
            None => String::new(),
        };
        println!(
            "  damper {} synthesizes non-rotating damping {:.6} N s/m laterally, {:.6} N s/m \
             axially (c_nr {} N s/m × QP gain {:.8}{why}){}",
            e.damper,
            e.lateral_n_s_m,
            e.axial_n_s_m,
            e.c_nr_n_s_m,
            e.qp_gain_lateral,
            if e.isotropic {
                ""
            } else {
                "; not isotropic: no passive damper equals it"
            }
        );
    }
    let sampled_head = format!("closed, sampled T = {} ms", 1e3 * cl.sampled_period_s);
    println!(
        "  {:<13} {:<8} {:>23}   {:>23}   {:>23}",
        "kind", "whirl", "open loop", "closed, continuous", sampled_head
    );
    for m in &cl.modes {
        let unstable =
            m.continuous.decay_rate_1_s < 0.0 || m.sampled.is_some_and(|s| s.decay_rate_1_s < 0.0);
        println!(
            "  {:<13} {:<8} {}   {}   {}{}",
            m.kind,
            m.direction,
            whirl_text(m.open),
            whirl_text(Some(m.continuous)),
            whirl_text(m.sampled),
            if unstable { "  UNSTABLE" } else { "" }
        );
    }
    let least = |d: Option<f64>| d.map_or("–".to_string(), |d| format!("{d:+.6}"));
    println!(
        "  least decay rate: continuous {:+.6} 1/s, sampled {} 1/s",
        cl.least_decay_continuous_1_s,
        least(cl.least_decay_sampled_1_s)
    );
    if let Some(r) = &cl.c_nr_multiplier {
        println!(
            "  stable multipliers of every c_nr: continuous {}, sampled {}",
            r.continuous.text(),
            r.sampled.text()
        );
    }
    if !cl.delay_margins.is_empty() {
        let dm: Vec<String> = cl
            .delay_margins
            .iter()
            .map(|d| match d.extra_samples {
                None => format!("{}: unstable as configured", d.controller),
                Some(n) if d.at_search_limit => format!("{} ≥ {n}", d.controller),
                Some(n) => format!("{} {n}", d.controller),
            })
            .collect();
        println!(
            "  delay margins (extra samples beyond the configured delay, uncompensated, the \
             other controllers unchanged): {}",
            dm.join(", ")
        );
    }
    if let Some(b) = &cl.bias_response {
        for d in &b.dampers {
            let off = d
                .offset_m
                .iter()
                .map(|r| format!("{:.4e}", r[0].hypot(r[1])))
                .collect::<Vec<_>>()
                .join(", ");
            println!(
                "  sensor bias, steady state (sampled loop): damper {} offset {off} m, actuator forces {:.4e} N (2-norm){}",
                d.damper,
                d.force_norm_n,
                d.f_total_n
                    .map(|f| format!(" of the {f} N budget ({:.2} %)", 100.0 * d.force_norm_n / f))
                    .unwrap_or_default()
            );
        }
        println!(
            "  sensor bias: steady tilt of the carrier's spin axis {:.4e} rad",
            b.carrier_tilt_rad
        );
    }
    for q in &cl.quantization {
        match (q.gain_floor, q.limit_cycle_command_n) {
            (_, Some(a)) => println!(
                "  command resolution {} N of damper {}: limit cycle of command amplitude ~{:.4e} N (describing function; c_nr may fall to {:.4} of its value)",
                q.quantum_n,
                q.damper,
                a,
                q.gain_floor.unwrap_or(f64::NAN)
            ),
            (Some(0.0), None) => println!(
                "  command resolution {} N of damper {}: the loop is stable without the damper, motion decays into the dead zone",
                q.quantum_n, q.damper
            ),
            _ => println!(
                "  command resolution {} N of damper {}: no limit cycle predicted",
                q.quantum_n, q.damper
            ),
        }
    }
}

/// The rows of `cl` in the CSV of `freerotor modes` (`loop` = closed or sampled).
pub fn csv_rows(c: &mut CsvText, cl: &ClosedLoop) -> Result<()> {
    for m in &cl.modes {
        for (lp, w) in [("closed", Some(m.continuous)), ("sampled", m.sampled)] {
            let Some(w) = w else { continue };
            c.fmt(format_args!("{}", cl.speed_rad_s))?;
            c.field(lp)?;
            c.field(m.kind)?;
            c.field(m.direction)?;
            c.fmt(format_args!("{:.12e}", w.frequency_rad_s))?;
            c.fmt(format_args!("{:.12e}", w.decay_rate_1_s))?;
            c.fmt(format_args!("{:.12e}", w.damping_ratio))?;
            c.field("")?;
            c.end()?;
        }
    }
    Ok(())
}

/// A speed grid `FROM:TO:N` (rad/s, `N` ≥ 2 speeds, evenly spaced).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Grid {
    from: f64,
    to: f64,
    n: usize,
}

impl std::str::FromStr for Grid {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let bad = || format!("`{s}`: expected FROM:TO:N (rad/s, N ≥ 2 speeds), e.g. 0:2000:201");
        let p: Vec<&str> = s.split(':').collect();
        let [a, b, n] = p.as_slice() else {
            return Err(bad());
        };
        let (from, to): (f64, f64) = (a.parse().map_err(|_| bad())?, b.parse().map_err(|_| bad())?);
        let n: usize = n.parse().map_err(|_| bad())?;
        let max = freerotor::config::ranges::Quantity::AngularRate.range().max;
        if !(from.is_finite() && to.is_finite() && from < to && (2..=100_000).contains(&n))
            || from.abs() > max
            || to.abs() > max
        {
            return Err(format!(
                "{}; FROM < TO within ±{max:e} rad/s, 2 ≤ N ≤ 100000",
                bad()
            ));
        }
        Ok(Self { from, to, n })
    }
}

impl Grid {
    fn speeds(&self) -> Vec<f64> {
        let h = (self.to - self.from) / (self.n - 1) as f64;
        (0..self.n)
            .map(|i| {
                if i + 1 == self.n {
                    self.to
                } else {
                    self.from + i as f64 * h
                }
            })
            .collect()
    }
}

#[derive(Serialize)]
struct BranchJson {
    id: usize,
    kind: &'static str,
    direction: &'static str,
    speed_index: Vec<usize>,
    continuous: Vec<Whirl>,
    sampled: Vec<Option<Whirl>>,
}

#[derive(Serialize)]
struct CampbellJson<'a> {
    speeds_rad_s: &'a [f64],
    branches: Vec<BranchJson>,
    least_decay_continuous_1_s: &'a [f64],
    least_decay_sampled_1_s: &'a [Option<f64>],
    thresholds: &'a [freerotor::control::campbell::Threshold],
}

/// `freerotor modes CONFIG --campbell FROM:TO:N` of a `[control]` file: the closed-loop
/// Campbell diagram, continuous and sampled.
pub fn campbell(
    sys: &System,
    spec: &ControlSpec,
    grid: Grid,
    format: crate::common::Format,
) -> Result<()> {
    use crate::common::Format;
    use freerotor::control::campbell::{closed_loop_campbell, Loop};
    let speeds = grid.speeds();
    let c = closed_loop_campbell(sys, spec, &speeds, true)?;
    crate::common::ensure_finite(
        "the closed-loop Campbell diagram",
        c.branches
            .iter()
            .flat_map(|b| b.continuous.iter().chain(b.sampled.iter().flatten()))
            .flat_map(|l| [("frequency_rad_s", l.re), ("decay_rate_1_s", l.im)]),
    )?;
    match format {
        Format::Text => {
            println!(
                "closed-loop Campbell diagram, {} speeds over {}–{} rad/s, {} branches",
                speeds.len(),
                grid.from,
                grid.to,
                c.branches.len()
            );
            for (name, v) in [
                ("continuous", c.least_decay_continuous_1_s.clone()),
                (
                    "sampled",
                    c.least_decay_sampled_1_s
                        .iter()
                        .map(|d| d.unwrap_or(f64::INFINITY))
                        .collect(),
                ),
            ] {
                let (i, d) =
                    v.iter().enumerate().fold(
                        (0, f64::INFINITY),
                        |a, (i, &d)| if d < a.1 { (i, d) } else { a },
                    );
                let unstable = v.iter().filter(|d| **d < 0.0).count();
                println!(
                    "  {name:<10} least decay rate {d:+.6} 1/s at {} rad/s; unstable at {unstable} of {} speeds",
                    speeds[i],
                    speeds.len()
                );
            }
            if c.thresholds.is_empty() {
                println!("  no thresholds: no decay rate changes sign on the grid");
            } else {
                println!("  thresholds (a branch's decay rate changes sign):");
            }
            for t in &c.thresholds {
                let b = &c.branches[t.branch];
                let what = if t.becomes_unstable {
                    "turns unstable"
                } else {
                    "turns stable"
                };
                let at = if t.resolved {
                    format!("at {:.6} rad/s", t.speed_rad_s)
                } else {
                    format!("near {:.1} rad/s (not resolved)", t.speed_rad_s)
                };
                println!(
                    "    {:<10} {} {} (branch {}, {:.2} rad/s) {what} {at}",
                    match t.of {
                        Loop::Continuous => "continuous",
                        Loop::Sampled => "sampled",
                    },
                    b.kind.name(),
                    b.direction.name(),
                    b.id,
                    t.frequency_rad_s
                );
            }
        }
        Format::Json => {
            let j = CampbellJson {
                speeds_rad_s: &c.speeds_rad_s,
                branches: c
                    .branches
                    .iter()
                    .map(|b| BranchJson {
                        id: b.id,
                        kind: b.kind.name(),
                        direction: b.direction.name(),
                        speed_index: b.speed_index.clone(),
                        continuous: b.continuous.iter().map(|l| Whirl::of(*l)).collect(),
                        sampled: b.sampled.iter().map(|l| l.map(Whirl::of)).collect(),
                    })
                    .collect(),
                least_decay_continuous_1_s: &c.least_decay_continuous_1_s,
                least_decay_sampled_1_s: &c.least_decay_sampled_1_s,
                thresholds: &c.thresholds,
            };
            println!("{}", serde_json::to_string_pretty(&j)?);
        }
        Format::Csv => {
            let mut out = CsvText::with_capacity(96 * speeds.len() * (1 + c.branches.len()));
            out.record([
                "speed_rad_s",
                "branch",
                "kind",
                "direction",
                "loop",
                "frequency_rad_s",
                "decay_rate_1_s",
            ])?;
            for b in &c.branches {
                for (k, &si) in b.speed_index.iter().enumerate() {
                    for (lp, l) in [
                        ("continuous", Some(b.continuous[k])),
                        ("sampled", b.sampled[k]),
                    ] {
                        let Some(l) = l else { continue };
                        out.fmt(format_args!("{}", speeds[si]))?;
                        out.fmt(format_args!("{}", b.id))?;
                        out.field(b.kind.name())?;
                        out.field(b.direction.name())?;
                        out.field(lp)?;
                        out.fmt(format_args!("{:.12e}", l.re))?;
                        out.fmt(format_args!("{:.12e}", l.im))?;
                        out.end()?;
                    }
                }
            }
            crate::common::print_csv(out)?;
        }
    }
    Ok(())
}
