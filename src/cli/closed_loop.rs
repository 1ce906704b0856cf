//! The closed loop of a `[control]` file in `freerotor modes`: open- and closed-loop whirl
//! speeds side by side (continuous, and sampled at the control rates), the damping each
//! damper synthesizes, the stable range of `c_nr` and the delay margins.

use anyhow::Result;

use freerotor::control::report::{ClosedLoopReport as ClosedLoop, Whirl};
use freerotor::control::ControlSpec;
use freerotor::model::system::System;
use freerotor::output::files::CsvText;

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
    // without a controller there are no sample instants: no period to print
    let sampled_head = if cl.sampled_period_s.is_finite() {
        format!("closed, sampled T = {} ms", 1e3 * cl.sampled_period_s)
    } else {
        "closed, sampled: none".to_string()
    };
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

/// `freerotor modes CONFIG --campbell FROM:TO:N` of a `[control]` file: the closed-loop
/// Campbell diagram, continuous and sampled.
pub fn campbell(
    sys: &System,
    spec: &ControlSpec,
    grid: Grid,
    format: crate::common::Format,
) -> Result<()> {
    use crate::common::Format;
    use freerotor::analysis::campbell::CampbellOptions;
    use freerotor::control::{ClosedLoop, Loop};
    let speeds = grid.speeds();
    let c = ClosedLoop::new(sys, spec)?.campbell(&speeds, &[1.0], &CampbellOptions::default())?;
    let loops = [
        (Loop::Continuous, Some(&c.continuous)),
        (Loop::Sampled, c.sampled.as_ref()),
    ];
    crate::common::ensure_finite(
        "the closed-loop Campbell diagram",
        loops
            .iter()
            .flat_map(|(_, d)| d.iter().flat_map(|d| &d.branches))
            .flat_map(|b| b.frequency_rad_s.iter().zip(&b.decay_rate_1_s))
            .flat_map(|(&f, &d)| [("frequency_rad_s", f), ("decay_rate_1_s", d)]),
    )?;
    match format {
        Format::Text => {
            println!(
                "closed-loop Campbell diagram, {} speeds over {}–{} rad/s, {} branches continuous, {} sampled",
                speeds.len(),
                grid.from,
                grid.to,
                c.continuous.branches.len(),
                c.sampled.as_ref().map_or(0, |s| s.branches.len()),
            );
            for (of, v) in [
                (Loop::Continuous, &c.least_decay_continuous_1_s),
                (Loop::Sampled, &c.least_decay_sampled_1_s),
            ] {
                if v.is_empty() {
                    continue;
                }
                let (i, d) =
                    v.iter().enumerate().fold(
                        (0, f64::INFINITY),
                        |a, (i, &d)| if d < a.1 { (i, d) } else { a },
                    );
                let unstable = v.iter().filter(|d| **d < 0.0).count();
                println!(
                    "  {:<10} least decay rate {d:+.6} 1/s at {} rad/s; unstable at {unstable} of {} speeds",
                    of.name(),
                    speeds[i],
                    speeds.len()
                );
            }
            let thresholds: Vec<_> = loops
                .iter()
                .flat_map(|(of, d)| {
                    d.iter()
                        .flat_map(move |d| d.thresholds.iter().map(move |t| (*of, *d, t)))
                })
                .collect();
            if thresholds.is_empty() {
                println!("  no thresholds: no decay rate changes sign on the grid");
            } else {
                println!("  thresholds (a branch's decay rate changes sign):");
            }
            for (of, d, t) in thresholds {
                let b = &d.branches[t.branch];
                let what = if t.becomes_unstable() {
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
                    of.name(),
                    b.kind.name(),
                    b.direction.name(),
                    b.id,
                    t.frequency_rad_s
                );
            }
        }
        Format::Json => println!("{}", serde_json::to_string_pretty(&c)?),
        Format::Csv => {
            let nb = loops
                .iter()
                .flat_map(|(_, d)| d.iter())
                .map(|d| d.branches.len())
                .sum::<usize>();
            let mut out = CsvText::with_capacity(96 * speeds.len() * (1 + nb));
            out.record([
                "speed_rad_s",
                "branch",
                "kind",
                "direction",
                "loop",
                "frequency_rad_s",
                "decay_rate_1_s",
            ])?;
            for (of, d) in loops {
                for b in d.iter().flat_map(|d| &d.branches) {
                    for (k, &si) in b.speed_index.iter().enumerate() {
                        out.fmt(format_args!("{}", speeds[si]))?;
                        out.fmt(format_args!("{}", b.id))?;
                        out.field(b.kind.name())?;
                        out.field(b.direction.name())?;
                        out.field(of.name())?;
                        out.fmt(format_args!("{:.12e}", b.frequency_rad_s[k]))?;
                        out.fmt(format_args!("{:.12e}", b.decay_rate_1_s[k]))?;
                        out.end()?;
                    }
                }
            }
            crate::common::print_csv(out)?;
        }
    }
    Ok(())
}

/// A frequency grid `FROM:TO:N` (rad/s, `0 < FROM < TO`, `N` ≥ 2 frequencies, evenly spaced on
/// a logarithmic scale).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FrequencyGrid {
    from: f64,
    to: f64,
    n: usize,
}

impl std::str::FromStr for FrequencyGrid {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let bad = || {
            format!(
                "`{s}`: expected FROM:TO:N (rad/s, 0 < FROM < TO, 2 ≤ N ≤ 100000 frequencies, \
                 log-spaced), e.g. 1:3000:400"
            )
        };
        let p: Vec<&str> = s.split(':').collect();
        let [a, b, n] = p.as_slice() else {
            return Err(bad());
        };
        let (from, to): (f64, f64) = (a.parse().map_err(|_| bad())?, b.parse().map_err(|_| bad())?);
        let n: usize = n.parse().map_err(|_| bad())?;
        let ordered = from.is_finite() && to.is_finite() && 0.0 < from && from < to;
        if !(ordered && (2..=100_000).contains(&n)) {
            return Err(bad());
        }
        Ok(Self { from, to, n })
    }
}

impl FrequencyGrid {
    fn frequencies(&self) -> Vec<f64> {
        freerotor::control::sensitivity::log_frequencies(self.from, self.to, self.n)
    }
}

/// The tidy CSV of sensitivity functions: a row per speed, loop, channel and frequency
/// (`sigma_max` is the whole matrix's largest singular value).
pub fn sensitivity_csv(all: &[freerotor::control::sensitivity::Sensitivity]) -> Result<String> {
    let rows: usize = all
        .iter()
        .map(|s| s.frequencies_rad_s.len() * (1 + s.channels.len()))
        .sum();
    let mut c = CsvText::with_capacity(80 * (rows + 1));
    c.record([
        "speed_rad_s",
        "loop",
        "channel",
        "frequency_rad_s",
        "magnitude",
        "magnitude_db",
    ])?;
    for s in all {
        let mut curves: Vec<(&str, Vec<f64>)> = s
            .channels
            .iter()
            .enumerate()
            .map(|(i, ch)| (ch.name.as_str(), s.magnitude(i)))
            .collect();
        curves.push(("sigma_max", s.largest_singular_value()));
        for (name, mag) in &curves {
            for (w, m) in s.frequencies_rad_s.iter().zip(mag) {
                c.fmt(format_args!("{}", s.speed_rad_s))?;
                c.field(s.of.name())?;
                c.field(name)?;
                c.fmt(format_args!("{w:.12e}"))?;
                c.fmt(format_args!("{m:.12e}"))?;
                c.fmt(format_args!("{:.12e}", 20.0 * m.log10()))?;
                c.end()?;
            }
        }
    }
    Ok(c.finish()?)
}

/// The figure of sensitivity functions: a panel per speed and loop, `|S_ii|` of each channel
/// and `σ̄(S)` (dashed) in dB over the frequency (log scale), with the ISO 14839-3 zone
/// bounds (9.5, 12 and 14 dB, dashed).
fn sensitivity_panels(
    all: &[freerotor::control::sensitivity::Sensitivity],
) -> Vec<freerotor::output::plot::Panel> {
    use freerotor::output::plot::{Panel, Series};
    all.iter()
        .map(|s| {
            let x: Vec<f64> = s.frequencies_rad_s.iter().map(|w| w.log10()).collect();
            let db = |v: Vec<f64>| v.into_iter().map(|m| 20.0 * m.log10()).collect();
            let mut series: Vec<Series> = s
                .channels
                .iter()
                .enumerate()
                .map(|(i, ch)| Series {
                    label: ch.name.clone(),
                    x: x.clone(),
                    y: db(s.magnitude(i)),
                    dashed: false,
                })
                .collect();
            series.push(Series {
                label: "σ̄(S)".into(),
                x: x.clone(),
                y: db(s.largest_singular_value()),
                dashed: true,
            });
            for (zone, bound) in [("A", 3.0f64), ("B", 4.0), ("C", 5.0)] {
                series.push(Series {
                    label: format!("zone {zone} limit"),
                    x: vec![x[0], x[x.len() - 1]],
                    y: vec![20.0 * bound.log10(); 2],
                    dashed: true,
                });
            }
            Panel {
                title: format!(
                    "{} loop at {} rad/s: zone {}",
                    s.of.name(),
                    s.speed_rad_s,
                    s.zone().name()
                ),
                x_label: "log10 frequency (rad/s)".into(),
                y_label: "|S| (dB)".into(),
                series,
            }
        })
        .collect()
}

fn peak_json(p: &freerotor::control::sensitivity::Peak) -> serde_json::Value {
    serde_json::json!({
        "magnitude": p.magnitude,
        "magnitude_db": p.magnitude_db(),
        "frequency_rad_s": p.frequency_rad_s,
        "at_grid_end": p.at_grid_end,
        "zone": p.zone.name(),
    })
}

/// `freerotor modes CONFIG --sensitivity` of a `[control]` file: the sensitivity functions of
/// the continuous and the sampled loop at each speed, their peaks and ISO 14839-3 zones
/// printed, `sensitivity.csv` and `sensitivity.svg` written into `out`.
pub fn sensitivity(
    sys: &System,
    spec: &ControlSpec,
    speeds: &[f64],
    grid: Option<FrequencyGrid>,
    out: &std::path::Path,
    format: crate::common::Format,
) -> Result<()> {
    use crate::common::Format;
    use anyhow::Context;
    use freerotor::control::sensitivity::SensitivityError;
    use freerotor::control::{ClosedLoop, ControlError, Loop};
    let w = match grid
        .map(|g| g.frequencies())
        .or_else(|| freerotor::control::sensitivity::default_frequencies(spec))
    {
        Some(w) => w,
        None => anyhow::bail!("--sensitivity: the [control] section has no controller"),
    };
    let cl = ClosedLoop::new(sys, spec)?;
    let mut all = Vec::new();
    let mut notes = Vec::new();
    for &speed in speeds {
        for of in [Loop::Continuous, Loop::Sampled] {
            match cl.sensitivity(speed, &w, of) {
                Ok(s) => all.push(s),
                Err(e @ ControlError::Sensitivity(SensitivityError::SeveralRates { .. })) => {
                    if speed == speeds[0] {
                        notes.push(format!("no sampled sensitivity: {e}"));
                    }
                }
                Err(e) => {
                    return Err(e).with_context(|| {
                        format!("the {} loop's sensitivity at {speed} rad/s", of.name())
                    })
                }
            }
        }
    }
    crate::common::ensure_finite(
        "the sensitivity functions",
        all.iter()
            .flat_map(|s| s.peaks.iter().chain([&s.mimo_peak]))
            .map(|p| ("peak", p.magnitude)),
    )?;
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let csv = sensitivity_csv(&all)?;
    let csv_path = out.join("sensitivity.csv");
    freerotor::output::files::write_atomic(&csv_path, csv.as_bytes())
        .with_context(|| format!("writing {}", csv_path.display()))?;
    let svg_path = out.join("sensitivity.svg");
    freerotor::output::plot::write_svg(
        &svg_path,
        "sensitivity at the plant input (ISO 14839-3 zones)",
        &sensitivity_panels(&all),
        2,
    )
    .with_context(|| format!("writing {}", svg_path.display()))?;
    match format {
        Format::Text => {
            for n in &notes {
                println!("{n}");
            }
            for s in &all {
                let period = s
                    .period_s
                    .map_or(String::new(), |t| format!(", T = {} ms", 1e3 * t));
                println!(
                    "sensitivity at the plant input, {} loop at {} rad/s{period}, {} frequencies \
                     over {:.4}–{:.4} rad/s: zone {}",
                    s.of.name(),
                    s.speed_rad_s,
                    s.frequencies_rad_s.len(),
                    w[0],
                    w[w.len() - 1],
                    s.zone().name()
                );
                let rows = s
                    .channels
                    .iter()
                    .map(|c| c.name.as_str())
                    .zip(&s.peaks)
                    .chain(std::iter::once(("sigma_max", &s.mimo_peak)));
                for (name, p) in rows {
                    println!(
                        "  {name:<24} peak {:9.4} ({:+7.2} dB) at {:12.4} rad/s{}  zone {}",
                        p.magnitude,
                        p.magnitude_db(),
                        p.frequency_rad_s,
                        if p.at_grid_end {
                            " (grid end)"
                        } else {
                            "           "
                        },
                        p.zone.name()
                    );
                }
            }
            println!("wrote {} and {}", csv_path.display(), svg_path.display());
        }
        Format::Json => {
            let j: Vec<serde_json::Value> = all
                .iter()
                .map(|s| {
                    serde_json::json!({
                        "speed_rad_s": s.speed_rad_s,
                        "loop": s.of.name(),
                        "period_s": s.period_s,
                        "zone": s.zone().name(),
                        "channels": s.channels.iter().zip(&s.peaks).map(|(c, p)| {
                            serde_json::json!({"channel": c.name, "controller": c.controller,
                                               "component": c.component, "peak": peak_json(p)})
                        }).collect::<Vec<_>>(),
                        "sigma_max": peak_json(&s.mimo_peak),
                    })
                })
                .collect();
            println!(
                "{}",
                serde_json::to_string_pretty(&serde_json::json!({
                    "sensitivity": j,
                    "notes": notes,
                }))?
            );
        }
        Format::Csv => print!("{csv}"),
    }
    Ok(())
}
