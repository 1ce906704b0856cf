//! `freerotor modes`: natural frequencies, whirl speeds and critical speeds of a fixed rotor or
//! a system of bodies, in one JSON shape for both.

use crate::common::{ensure_finite, in_range, print_csv, Format, MemoryLimit};
use anyhow::{bail, Context, Result};
use clap::Args;
use freerotor::analysis::linear;
use freerotor::config::ranges::{show, Quantity};
use freerotor::config::{self, Config};
use freerotor::model::system::System;
use freerotor::model::units::{rad_s_to_rpm, rpm_to_rad_s};
use freerotor::output::files::CsvText;
use freerotor::reference::fixed_rotor::FixedRotor;
use serde::Serialize;
use std::path::PathBuf;

/// Natural frequencies at standstill, whirl speeds at given spin speeds, critical speeds.
///
/// Whirl speeds are printed as the paper writes them, lambda = frequency + i*decay rate
/// (motion ~ exp(i lambda t); a negative decay rate grows). Positive frequencies are forward
/// whirl (same sense as the spin).
///
/// --format json prints one shape for a fixed rotor and a system of bodies:
///   system                     "fixed_rotor" or "bodies"
///   natural_frequencies        [{kind, rad_s}], undamped, at standstill
///   critical_speeds            [{kind, rad_s}]
///   critical_speed_definition  how the critical speeds are defined
///   speeds                     [{speed_rad_s, modes, rigid_body}], one per --speed
///     modes                    [{frequency_rad_s, decay_rate_1_s, damping_ratio, kind,
///                               direction, relative_share}]
///     rigid_body               {lateral, axial, torsional}: counts of zero eigenvalues
/// kind is lateral or axial for a fixed rotor; translational, rotational, axial or torsional
/// for bodies. direction is forward, backward or none. relative_share (the share of a mode's
/// kinetic energy in relative motion between bodies) and rigid_body are null for a fixed
/// rotor.
///
/// A file with a [control] section also gets its closed loop at each speed (at the file's
/// spin speed when no --speed is given; with --modes all):
///   closed_loop                {controllers, effective_damping, modes, least_decay_*,
///                               sampled_period_s, c_nr_multiplier, delay_margins}
///     modes                    [{kind, direction, open, continuous, sampled}], each a
///                               {frequency_rad_s, decay_rate_1_s, damping_ratio}: ideal
///                               (continuous) controllers, and sampled with zero-order hold
///                               at the control rates (frequencies aliased modulo
///                               2 pi / sampled_period_s)
///     effective_damping        the non-rotating damping each damper's QP synthesizes:
///                               c_nr times the QP gain beta/(beta + rho) of its effort weight
///     c_nr_multiplier          stable range of a factor on every c_nr, continuous and sampled
///     delay_margins            extra samples of delay each controller tolerates
/// The CSV has a loop column: open, closed (continuous) or sampled.
///
/// --sensitivity (a file with [control]) prints instead the peaks of the sensitivity
/// functions at the plant input, per channel (a controller output: attitude.tau_x, or
/// <damper>.p<k>.f_x, inertial components) and for the whole matrix (sigma_max, its largest
/// singular value), with their ISO 14839-3 zones, for the continuous and the sampled loop.
///
/// Example: freerotor modes config/closed_loop_case2.toml --speed 1000
#[derive(Args)]
#[command(verbatim_doc_comment)]
pub struct ModesArgs {
    /// Configuration file (TOML), e.g. config/fixed_rotor.toml
    config: PathBuf,
    /// Spin speed in rad/s (repeatable)
    #[arg(long = "speed", value_name = "RAD_S")]
    speeds: Vec<f64>,
    /// Spin speed in rpm (repeatable)
    #[arg(long = "speed-rpm", value_name = "RPM")]
    speeds_rpm: Vec<f64>,
    /// Which modes: all (every mode, dense eigen-solves), lowest:K (the K modes of lowest
    /// natural frequency |lambda|, forward and backward whirls apart) or nearest:F:K (the K
    /// modes whose whirl speed is nearest F rad/s). The modes of interest come from
    /// shift-invert Krylov iteration on band factorizations, for systems of many bodies;
    /// natural frequencies and critical speeds (dense) are then left out.
    #[arg(long, value_name = "SPEC", default_value = "all")]
    modes: linear::ModeSelection,
    /// A file with [control]: the closed-loop Campbell diagram over FROM:TO:N (rad/s, N
    /// evenly spaced speeds; e.g. 0:2000:201) instead of single speeds: every closed-loop mode
    /// tracked over the range, continuous and sampled at the control rates, with the speeds
    /// where a decay rate changes sign located (JSON: speeds_rad_s, branches, least decay
    /// rates, thresholds; CSV: a row per speed, branch and loop)
    #[arg(long, value_name = "FROM:TO:N")]
    campbell: Option<crate::closed_loop::Grid>,
    /// A file with [control]: the sensitivity functions at the plant input (the loop broken
    /// at the controllers' outputs) of the continuous and the sampled loop at each speed,
    /// their peaks and ISO 14839-3 zones (A below 3 = 9.5 dB, B below 4 = 12 dB, C below 5 =
    /// 14 dB, D above); writes sensitivity.csv (speed_rad_s, loop, channel, frequency_rad_s,
    /// magnitude, magnitude_db) and sensitivity.svg into --out. The sampled loop needs one
    /// common control rate.
    #[arg(long, conflicts_with = "campbell")]
    sensitivity: bool,
    /// With --sensitivity: the frequencies FROM:TO:N (rad/s, N log-spaced), default from 1
    /// rad/s to the fastest controller's Nyquist frequency, 400 frequencies
    #[arg(long, value_name = "FROM:TO:N", requires = "sensitivity")]
    frequencies: Option<crate::closed_loop::FrequencyGrid>,
    /// With --sensitivity: the output folder; default out/<config file name>
    #[arg(long, value_name = "DIR", requires = "sensitivity")]
    out: Option<PathBuf>,
    /// Output format
    #[arg(long, value_enum, default_value_t = Format::Text)]
    format: Format,
    #[command(flatten)]
    limit: MemoryLimit,
}

/// A frequency or speed of one kind.
#[derive(Serialize)]
struct Speed {
    kind: &'static str,
    rad_s: f64,
}

/// One mode at one spin speed.
#[derive(Serialize)]
struct ModeJson {
    frequency_rad_s: f64,
    decay_rate_1_s: f64,
    damping_ratio: f64,
    kind: &'static str,
    direction: &'static str,
    relative_share: Option<f64>,
}

/// The modes at one spin speed.
#[derive(Serialize)]
struct AtSpeed {
    speed_rad_s: f64,
    modes: Vec<ModeJson>,
    rigid_body: Option<linear::RigidCounts>,
    /// The closed loop of a `[control]` file.
    #[serde(skip_serializing_if = "Option::is_none")]
    closed_loop: Option<freerotor::control::report::ClosedLoopReport>,
}

/// The JSON of `freerotor modes`.
#[derive(Serialize)]
struct ModesJson {
    system: &'static str,
    natural_frequencies: Vec<Speed>,
    critical_speeds: Vec<Speed>,
    critical_speed_definition: &'static str,
    speeds: Vec<AtSpeed>,
}

/// Runs `freerotor modes`.
pub fn run(a: ModesArgs) -> Result<i32> {
    let cfg = config::load(&a.config)?;
    let budget = a.limit.budget()?;
    let mut w: Vec<f64> = Vec::new();
    for s in &a.speeds {
        w.push(in_range("--speed", *s, Quantity::AngularRate)?);
    }
    for r in &a.speeds_rpm {
        if !Quantity::AngularRate.range().contains(rpm_to_rad_s(*r)) {
            let max = rad_s_to_rpm(Quantity::AngularRate.range().max);
            bail!(
                "--speed-rpm {}: out of range (allowed: -{max:e} ..= {max:e} rpm)",
                show(*r)
            );
        }
        w.push(rpm_to_rad_s(*r));
    }
    if let Some(sys) = &cfg.system {
        // all modes: dense eigen-solves; modes of interest: band factorizations only
        if a.modes == linear::ModeSelection::All {
            budget.check_dense(sys.state_len(), &format!("{} bodies", sys.n_bodies()))?;
        }
        let control = cfg.control.as_ref();
        if let Some(grid) = a.campbell {
            let Some(spec) = control else {
                bail!(
                    "--campbell: {} has no [control] section (open-loop Campbell diagrams: \
                     freerotor report with a study)",
                    a.config.display()
                );
            };
            if !w.is_empty() {
                bail!("--campbell: give either --speed or --campbell");
            }
            crate::closed_loop::campbell(sys, spec, grid, a.format).with_context(|| {
                format!("{}: the closed-loop Campbell diagram", a.config.display())
            })?;
            return Ok(0);
        }
        if a.sensitivity {
            let Some(spec) = control else {
                bail!(
                    "--sensitivity: {} has no [control] section (no loop to break)",
                    a.config.display()
                );
            };
            if w.is_empty() {
                w.push(cfg.speed_rad_s);
            }
            budget.check_dense(sys.state_len(), &format!("{} bodies", sys.n_bodies()))?;
            let out = a.out.clone().unwrap_or_else(|| {
                std::path::Path::new("out").join(a.config.file_stem().unwrap_or_default())
            });
            crate::closed_loop::sensitivity(sys, spec, &w, a.frequencies, &out, a.format)
                .with_context(|| format!("{}: the loop's sensitivity", a.config.display()))?;
            return Ok(0);
        }
        if control.is_some() && w.is_empty() {
            // the controllers are designed for the file's spin speed
            w.push(cfg.speed_rad_s);
        }
        bodies(sys, control, &w, a.modes, a.format)
            .with_context(|| format!("{}: the modes of its system", a.config.display()))?;
    } else {
        if a.modes != linear::ModeSelection::All {
            bail!(
                "--modes {}: a fixed rotor has five modes; give --modes all",
                a.modes
            );
        }
        fixed(&cfg, &w, a.format)
            .with_context(|| format!("{}: the modes of its rotor", a.config.display()))?;
    }
    Ok(0)
}

const FIXED_DEFINITION: &str = "undamped critical speed: spin speed at which the forward whirl \
                                speed of the linearized (eq. 2) lateral model equals the spin speed";

const BODIES_DEFINITION: &str = "undamped critical speed: spin speed at which a forward whirl \
                                 speed of the undamped linearized lateral model equals the spin speed";

fn direction(l: f64) -> &'static str {
    if l > 0.0 {
        "forward"
    } else {
        "backward"
    }
}

/// The modes of the fixed rotor at the speeds: the four lateral whirl speeds, then the axial
/// mode.
fn fixed_modes(r: &FixedRotor, w: f64) -> Vec<ModeJson> {
    let mut out: Vec<ModeJson> = r
        .whirl_speeds(w)
        .iter()
        .map(|l| ModeJson {
            frequency_rad_s: l.re,
            decay_rate_1_s: l.im,
            // a zero whirl speed (a neutral mode) neither grows nor decays
            damping_ratio: if l.norm() > 0.0 { l.im / l.norm() } else { 0.0 },
            kind: "lateral",
            direction: direction(l.re),
            relative_share: None,
        })
        .collect();
    let wn = (2.0 * r.stiffness_n_m / r.mass_kg).sqrt();
    let zeta = 2.0 * r.damping_n_s_m / (2.0 * r.mass_kg * wn);
    // underdamped: ω_n √(1 − ζ²) ± i ζ ω_n; overdamped: no frequency, the slower of the two
    // real decay rates ω_n (ζ − √(ζ² − 1)), written as ω_n / (ζ + √(ζ² − 1)) to keep its digits
    let (frequency_rad_s, decay_rate_1_s) = if zeta < 1.0 {
        (wn * (1.0 - zeta * zeta).sqrt(), zeta * wn)
    } else {
        (0.0, wn / (zeta + (zeta * zeta - 1.0).sqrt()))
    };
    out.push(ModeJson {
        frequency_rad_s,
        decay_rate_1_s,
        damping_ratio: zeta,
        kind: "axial",
        direction: "none",
        relative_share: None,
    });
    out
}

fn fixed(cfg: &Config, speeds: &[f64], format: Format) -> Result<()> {
    let Some(r) = &cfg.fixed_rotor else {
        bail!("no system to analyse")
    };
    let (lat, axial) = r.standstill_frequencies();
    let crit = r.critical_speeds();
    let def = FIXED_DEFINITION;
    let sets: Vec<(f64, Vec<ModeJson>)> = speeds.iter().map(|&w| (w, fixed_modes(r, w))).collect();
    ensure_finite(
        "natural and critical speeds",
        lat.iter()
            .chain(std::iter::once(&axial))
            .chain(&crit)
            .map(|f| ("rad_s", *f)),
    )?;
    for (w, modes) in &sets {
        ensure_finite(
            &format!("modes at {w} rad/s"),
            modes.iter().flat_map(|m| {
                [
                    ("frequency_rad_s", m.frequency_rad_s),
                    ("decay_rate_1_s", m.decay_rate_1_s),
                    ("damping_ratio", m.damping_ratio),
                ]
            }),
        )?;
    }
    match format {
        Format::Text => {
            println!("standstill natural frequencies (undamped):");
            for (i, f) in lat.iter().enumerate() {
                println!(
                    "  lateral {}: {:10.4} rad/s  ({:.4} Hz)",
                    i + 1,
                    f,
                    f / (2.0 * std::f64::consts::PI)
                );
            }
            println!(
                "  axial:     {axial:10.4} rad/s  ({:.4} Hz)",
                axial / (2.0 * std::f64::consts::PI)
            );
            println!("  torsional: none (the rotor is free to spin)");
            println!("critical speeds ({def}):");
            for c in &crit {
                println!("  {c:10.4} rad/s  ({:.1} rpm)", rad_s_to_rpm(*c));
            }
            for (w, modes) in &sets {
                println!("whirl speeds at {w} rad/s (lambda = frequency + i decay rate):");
                for m in modes {
                    let label = if m.kind == "axial" {
                        "axial"
                    } else {
                        m.direction
                    };
                    println!(
                        "  {:>8}: {:12.4} {:+12.4}i  1/s   zeta = {:.5}",
                        label, m.frequency_rad_s, m.decay_rate_1_s, m.damping_ratio
                    );
                }
            }
        }
        Format::Json => {
            let j = ModesJson {
                system: "fixed_rotor",
                natural_frequencies: lat
                    .iter()
                    .map(|&f| Speed {
                        kind: "lateral",
                        rad_s: f,
                    })
                    .chain(std::iter::once(Speed {
                        kind: "axial",
                        rad_s: axial,
                    }))
                    .collect(),
                critical_speeds: crit
                    .iter()
                    .map(|&c| Speed {
                        kind: "lateral",
                        rad_s: c,
                    })
                    .collect(),
                critical_speed_definition: def,
                speeds: sets
                    .into_iter()
                    .map(|(w, modes)| AtSpeed {
                        speed_rad_s: w,
                        modes,
                        rigid_body: None,
                        closed_loop: None,
                    })
                    .collect(),
            };
            println!("{}", serde_json::to_string_pretty(&j)?);
        }
        Format::Csv => {
            let mut c = CsvText::with_capacity(128 * (1 + 5 * sets.len()));
            c.record([
                "speed_rad_s",
                "mode",
                "frequency_rad_s",
                "decay_rate_1_s",
                "kind",
                "damping_ratio",
            ])?;
            for (w, modes) in &sets {
                for (i, m) in modes.iter().enumerate() {
                    let kind = if m.kind == "axial" {
                        "axial"
                    } else {
                        m.direction
                    };
                    c.fmt(format_args!("{w}"))?;
                    c.fmt(format_args!("{i}"))?;
                    c.fmt(format_args!("{:.9e}", m.frequency_rad_s))?;
                    c.fmt(format_args!("{:.9e}", m.decay_rate_1_s))?;
                    c.field(kind)?;
                    c.fmt(format_args!("{:.9e}", m.damping_ratio))?;
                    c.end()?;
                }
            }
            print_csv(c)?;
        }
    }
    Ok(())
}

fn bodies(
    sys: &System,
    control: Option<&freerotor::control::ControlSpec>,
    speeds: &[f64],
    sel: linear::ModeSelection,
    format: Format,
) -> Result<()> {
    let all = sel == linear::ModeSelection::All;
    let (nat, crit) = if all {
        (
            linear::natural_frequencies(sys)?,
            linear::critical_speeds(sys)?,
        )
    } else {
        (Vec::new(), Vec::new())
    };
    let sets: Vec<_> = if all {
        speeds
            .iter()
            .map(|&w| linear::modes(sys, w))
            .collect::<Result<_, _>>()?
    } else {
        // one speed after the other, each on all the cores
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        let solver = linear::ModeSolver::for_system_on(sys, linear::LateralPath::Auto, cores)?
            .with_selection(sel);
        speeds
            .iter()
            .map(|&w| solver.at_speed(w))
            .collect::<Result<_, _>>()?
    };
    ensure_finite(
        "natural and critical speeds",
        nat.iter().chain(&crit).map(|(k, f)| (k.name(), *f)),
    )?;
    for s in &sets {
        ensure_finite(
            &format!("modes at {} rad/s", s.speed_rad_s),
            s.modes.iter().flat_map(|m| {
                [
                    ("frequency_rad_s", m.frequency_rad_s),
                    ("decay_rate_1_s", m.decay_rate_1_s),
                    ("damping_ratio", m.damping_ratio),
                ]
            }),
        )?;
    }
    // the closed loop (dense: with all modes only)
    let closed: Vec<freerotor::control::report::ClosedLoopReport> = match control {
        Some(spec) if all => {
            let cl = freerotor::control::ClosedLoop::new(sys, spec)
                .context("the closed loop's linearization")?;
            sets.iter()
                .map(|s| {
                    cl.report(s)
                        .with_context(|| format!("the closed loop at {} rad/s", s.speed_rad_s))
                })
                .collect::<Result<_>>()?
        }
        _ => Vec::new(),
    };
    for cl in &closed {
        ensure_finite(
            &format!("the closed loop at {} rad/s", cl.speed_rad_s),
            crate::closed_loop::finite_values(cl),
        )?;
    }
    let def = BODIES_DEFINITION;
    match format {
        Format::Text if !all => {
            println!("modes {sel} (natural frequencies and critical speeds: run with --modes all)");
            print_whirls(&sets);
            if control.is_some() {
                println!("closed loop: analysed with --modes all only (dense)");
            }
        }
        Format::Text => {
            println!("undamped natural frequencies at standstill:");
            for (k, f) in &nat {
                println!(
                    "  {:<13} {f:12.4} rad/s  ({:.4} Hz)",
                    k.name(),
                    f / std::f64::consts::TAU
                );
            }
            println!("critical speeds ({def}):");
            if crit.is_empty() {
                println!("  none");
            }
            for (k, c) in &crit {
                println!(
                    "  {:<13} {c:12.4} rad/s  ({:.1} rpm)",
                    k.name(),
                    rad_s_to_rpm(*c)
                );
            }
            print_whirls(&sets);
            for cl in &closed {
                crate::closed_loop::print_text(cl);
            }
        }
        Format::Json => {
            let mut closed = closed.into_iter();
            let speed = |(k, f): &(linear::ModeKind, f64)| Speed {
                kind: k.name(),
                rad_s: *f,
            };
            let j = ModesJson {
                system: "bodies",
                natural_frequencies: nat.iter().map(speed).collect(),
                critical_speeds: crit.iter().map(speed).collect(),
                critical_speed_definition: def,
                speeds: sets
                    .iter()
                    .map(|s| AtSpeed {
                        speed_rad_s: s.speed_rad_s,
                        modes: s
                            .modes
                            .iter()
                            .map(|m| ModeJson {
                                frequency_rad_s: m.frequency_rad_s,
                                decay_rate_1_s: m.decay_rate_1_s,
                                damping_ratio: m.damping_ratio,
                                kind: m.kind.name(),
                                direction: m.direction.name(),
                                relative_share: Some(m.relative_share),
                            })
                            .collect(),
                        rigid_body: Some(s.rigid_body),
                        closed_loop: closed.next(),
                    })
                    .collect(),
            };
            println!("{}", serde_json::to_string_pretty(&j)?);
        }
        Format::Csv => {
            let mut c = CsvText::with_capacity(4096);
            c.record([
                "speed_rad_s",
                "loop",
                "kind",
                "direction",
                "frequency_rad_s",
                "decay_rate_1_s",
                "damping_ratio",
                "relative_share",
            ])?;
            for s in &sets {
                for m in &s.modes {
                    c.fmt(format_args!("{}", s.speed_rad_s))?;
                    c.field("open")?;
                    c.field(m.kind.name())?;
                    c.field(m.direction.name())?;
                    c.fmt(format_args!("{:.12e}", m.frequency_rad_s))?;
                    c.fmt(format_args!("{:.12e}", m.decay_rate_1_s))?;
                    c.fmt(format_args!("{:.12e}", m.damping_ratio))?;
                    c.fmt(format_args!("{:.6e}", m.relative_share))?;
                    c.end()?;
                }
            }
            for cl in &closed {
                crate::closed_loop::csv_rows(&mut c, cl)?;
            }
            print_csv(c)?;
        }
    }
    Ok(())
}

/// The whirl speeds of each speed's mode set, as text.
fn print_whirls(sets: &[linear::ModeSet]) {
    for s in sets {
        println!(
            "whirl speeds at {} rad/s (lambda = frequency + i decay rate; negative decay grows):",
            s.speed_rad_s
        );
        for m in &s.modes {
            let flag = if m.decay_rate_1_s < 0.0 {
                "  UNSTABLE"
            } else {
                ""
            };
            println!(
                        "  {:<13} {:<8} {:14.4} {:+14.6e}i 1/s  zeta = {:+.5}  relative motion {:>5.1}%{flag}",
                        m.kind.name(),
                        m.direction.name(),
                        m.frequency_rad_s,
                        m.decay_rate_1_s,
                        m.damping_ratio,
                        100.0 * m.relative_share
                    );
        }
        println!(
            "  rigid-body (zero) eigenvalues: lateral {}, axial {}, torsional {}",
            s.rigid_body.lateral, s.rigid_body.axial, s.rigid_body.torsional
        );
    }
}
