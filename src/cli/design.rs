//! `freerotor design`: chooses an active damper's parameters from a design file.

use crate::common::{stop_on_ctrl_c, Format, RunLimits};
use anyhow::{Context, Result};
use clap::Args;
use freerotor::output::design::{least_decay_panels, write_design_page};
use freerotor::output::files::{write_atomic, CsvText};
use freerotor::output::plot::write_svg;
use freerotor::study::design::{describe, design, Design, DesignError, Evaluation};
use std::io::IsTerminal;
use std::path::{Path, PathBuf};

/// Designs the closed loop: the parameters of its active dampers and of its attitude law
/// (any numeric field of the base: c_nr, control rate, force budget, the attitude gains k_p,
/// k_d, k_r and the ramp) to maximize the least closed-loop decay rate over a speed range.
///
/// The design file (config/*.design.toml, keys in docs/config.md) names a base configuration
/// with a [control] section, the parameters and their allowed values, the speed range, the loop
/// analysed (sampled at the control rates, or continuous) and the constraints a designer
/// states: the least decay rate of every mode at every speed (default 0: stable over the
/// range), a delay margin in samples (every damper) or in seconds (every controller), the
/// stability with lagged actuators, a force budget that an initial disturbance does not exceed
/// in a nonlinear run (or sized), and, with an [uncertainty] table, the probability of keeping
/// the decay rate over its samples (a robust design, judged by the lower end of its interval).
///
/// The objective counts the modes the parameters move; modes no allowed design moves are
/// reported apart. Intervals are scanned on a grid, then refined with Brent's method (one
/// parameter) or Nelder-Mead (several), from the argmin crate; listed values are enumerated.
/// Each designed value is printed to the digits its sensitivity justifies: the interval where
/// the objective stays within 1 % (and 5 %) of the optimum.
///
/// Writes into the output folder: designed.toml (the base with the designed values, ready for
/// `freerotor simulate` or `modes`), design.json (the design, its constraints and violations,
/// the sensitivity, the per-speed comparison and every evaluation), least_decay.csv (per speed:
/// the design, the base, passive non-rotating and rotating dampers of the design's effective
/// coefficient, no damper), evaluations.csv, least_decay.svg (an alternative far off the
/// design's axis is drawn in a panel of every alternative, its real range named in the design's
/// panel) and index.html, the interactive page of all of it (with plotly-cartesian.min.js, written
/// once per folder; NOT A DESIGN in a banner when infeasible). When the best design misses any
/// constraint: exit status 3, no designed.toml, and least_violation.toml instead (headed NOT A
/// DESIGN, with each constraint it misses and by how much).
///
/// Example: freerotor design config/design_case2.design.toml --out out/design2
#[derive(Args)]
pub struct DesignArgs {
    /// Design file (config/*.design.toml)
    design: PathBuf,
    /// Output folder; default out/<design file name>
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// Summary format on standard output
    #[arg(long, value_enum, default_value_t = Format::Text)]
    format: Format,
    /// Limits of each nonlinear budget run
    #[command(flatten)]
    limits: RunLimits,
}

/// Exit status when no design meets the constraints.
pub const EXIT_INFEASIBLE: i32 = 3;

/// Runs `freerotor design`; returns the exit status.
pub fn run(a: DesignArgs) -> Result<i32> {
    let mut file = freerotor::config::design::load(&a.design)
        .with_context(|| format!("design file {}", a.design.display()))?;
    let budget = a.limits.budget()?;
    if let Some(b) = file.problem.budget.as_mut() {
        b.max_steps = budget.max_steps;
    }
    // the budget run's cost, estimated before any work starts (the base design)
    if let Some(b) = &file.problem.budget {
        let base: Vec<(String, f64)> = file
            .problem
            .parameters
            .iter()
            .map(|p| (p.path.clone(), p.base_value))
            .chain(b.disturbance.iter().cloned())
            .collect();
        let pt = (file.problem.build)(&base)
            .map_err(|e| anyhow::anyhow!("{e}"))
            .with_context(|| format!("design file {}", a.design.display()))?;
        let rates: Vec<f64> = pt
            .control
            .attitude
            .iter()
            .map(|x| x.rate_hz)
            .chain(pt.control.dampers.iter().map(|d| d.rate_hz))
            .collect();
        budget
            .check_run(
                b.duration_s,
                pt.loop_options.open_loop_dt_s,
                pt.initial_state.len(),
                pt.system.fastest_rate_rad_s(&pt.initial_state),
                &rates,
            )
            .with_context(|| {
                format!(
                    "design file {}: the force-budget run (budget.duration_s = {} s)",
                    a.design.display(),
                    b.duration_s
                )
            })?;
    }
    let pb = &file.problem;
    let out = a.out.clone().unwrap_or_else(|| {
        let stem = a
            .design
            .file_name()
            .and_then(|s| s.to_str())
            .unwrap_or("design")
            .trim_end_matches(".toml")
            .trim_end_matches(".design")
            .to_string();
        Path::new("out").join(stem)
    });
    let stop = stop_on_ctrl_c();
    let bar = std::io::stderr().is_terminal().then(|| {
        let b = indicatif::ProgressBar::new_spinner();
        b.set_style(
            indicatif::ProgressStyle::with_template("{spinner} {msg}  {elapsed}")
                .expect("a valid template"),
        );
        b
    });
    let shown = bar.clone();
    let n_speeds = pb.speeds_rad_s.len();
    let progress = move |n: usize| {
        if let Some(b) = &shown {
            b.set_message(format!("{n} designs evaluated ({n_speeds} speeds each)"));
            b.tick();
        }
    };
    let d = match design(pb, Some(stop), &progress) {
        Ok(d) => d,
        Err(DesignError::Interrupted(n)) => {
            if let Some(b) = &bar {
                b.finish_and_clear();
            }
            anyhow::bail!("interrupted after {n} evaluations; nothing written");
        }
        Err(e) => {
            return Err(anyhow::Error::new(e).context(format!("design file {}", a.design.display())))
        }
    };
    if let Some(b) = &bar {
        b.finish_and_clear();
    }
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let header = format!(
        "Designed by `freerotor design {}` from the base {}:\n{}\n{}",
        a.design.display(),
        file.base_path,
        describe(&pb.parameters, &d.best.values)
            + &d.best
                .budget_n
                .map(|b| format!(", budget {b} N"))
                .unwrap_or_default(),
        d.verdict
    );
    // a design that misses a constraint is not a design: it is kept apart, named so, and no
    // designed.toml (not even one of an earlier run) is left in the folder
    let (name, header) = if d.best.feasible() {
        ("designed.toml", header)
    } else {
        let missed: Vec<String> = d
            .best
            .violations
            .iter()
            .map(|v| {
                format!(
                    "MISSES {}: {}; reaches {}",
                    v.constraint, v.required, v.achieved
                )
            })
            .collect();
        (
            "least_violation.toml",
            format!(
                "NOT A DESIGN: the least violation of the constraints found.\n{header}\n{}",
                missed.join("\n")
            ),
        )
    };
    let designed = file.designed_text(&d.best, &header);
    // it must load as the base does
    freerotor::config::parse(&out.join(name).display().to_string(), &designed)
        .context("the designed configuration does not load (a bug: please report it)")?;
    for stale in ["designed.toml", "least_violation.toml"] {
        if stale != name {
            match std::fs::remove_file(out.join(stale)) {
                Ok(()) => {}
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
                Err(e) => {
                    return Err(e)
                        .with_context(|| format!("removing {}", out.join(stale).display()))
                }
            }
        }
    }
    write_atomic(&out.join(name), designed.as_bytes())?;
    let json = serde_json::json!({
        "title": pb.title,
        "base": file.base_path,
        "loop": if pb.sampled { "sampled" } else { "continuous" },
        "parameters": pb.parameters,
        "constraints": {
            "min_decay_rate_1_s": pb.constraints.min_decay_rate_1_s,
            "min_delay_margin_samples": pb.constraints.min_delay_margin_samples,
            "min_delay_margin_s": pb.constraints.min_delay_margin_s,
            "actuator_bandwidth_hz": pb.constraints.actuator_bandwidth_hz,
            "robust": pb.constraints.robust.as_ref().map(|r| serde_json::json!({
                "required_probability": r.min_probability,
                "samples": r.sampling.samples,
                "seed": r.sampling.seed,
                "confidence": r.sampling.confidence,
                "parameters": r.sampling.parameters,
            })),
            "budget": pb.budget,
        },
        "design": d,
    });
    write_atomic(
        &out.join("design.json"),
        serde_json::to_string_pretty(&json)?.as_bytes(),
    )?;
    write_atomic(&out.join("least_decay.csv"), decay_csv(&d)?.as_bytes())?;
    write_atomic(
        &out.join("evaluations.csv"),
        evaluations_csv(&d, &pb.parameters)?.as_bytes(),
    )?;
    write_svg(
        &out.join("least_decay.svg"),
        &pb.title,
        &least_decay_panels(&d),
        2,
    )?;
    write_design_page(&out, pb, &d, &file.base_path)
        .with_context(|| format!("writing {}", out.join("index.html").display()))?;
    match a.format {
        Format::Json => println!("{}", serde_json::to_string_pretty(&json)?),
        Format::Csv => print!("{}", decay_csv(&d)?),
        Format::Text => print!("{}", summary(&d, pb, &out, name)),
    }
    Ok(if d.best.feasible() {
        0
    } else {
        EXIT_INFEASIBLE
    })
}

/// A number to four significant digits.
fn g4(x: f64) -> String {
    if x.is_finite() && x != 0.0 {
        format!("{:.3e}", x)
            .parse::<f64>()
            .map_or_else(|_| x.to_string(), |v| v.to_string())
    } else {
        x.to_string()
    }
}

/// A number with 6 decimals, or `none` where there is none (no moved mode at any speed).
fn f6(x: f64) -> String {
    if x.is_finite() {
        format!("{x:.6}")
    } else {
        "none".into()
    }
}

fn summary(
    d: &Design,
    pb: &freerotor::study::design::DesignProblem,
    out: &Path,
    written: &str,
) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    let b = &d.best;
    let range = format!(
        "{}-{} rad/s ({} speeds)",
        pb.speeds_rad_s[0],
        pb.speeds_rad_s[pb.speeds_rad_s.len() - 1],
        pb.speeds_rad_s.len()
    );
    let _ = writeln!(s, "{}", pb.title);
    let _ = writeln!(
        s,
        "  {} loop over {range}; {} designs evaluated ({} on the scan grid)",
        if pb.sampled { "sampled" } else { "continuous" },
        d.evaluations.len(),
        d.scan_evaluations
    );
    let _ = writeln!(
        s,
        "{}: {}",
        if b.feasible() {
            "designed"
        } else {
            "least violation (NOT a design)"
        },
        describe(&pb.parameters, &b.values)
    );
    for p in &d.sensitivity {
        let _ = writeln!(
            s,
            "  {} = {} to the {} digit{} that matter: the objective stays within 1 % over {}..{} and within 5 % over {}..{}",
            p.path,
            p.shown,
            p.digits,
            if p.digits == 1 { "" } else { "s" },
            g4(p.within_1_percent[0]),
            g4(p.within_1_percent[1]),
            g4(p.within_5_percent[0]),
            g4(p.within_5_percent[1]),
        );
    }
    let _ = writeln!(
        s,
        "  least decay rate of the modes the parameters move: {} 1/s at {} rad/s (whirl {} rad/s)",
        f6(b.least_decay_1_s),
        f6(b.worst_speed_rad_s),
        f6(b.worst_frequency_rad_s)
    );
    let _ = writeln!(
        s,
        "  least decay rate of every mode: {} 1/s",
        f6(b.least_decay_all_1_s)
    );
    let c = &pb.constraints;
    let _ = writeln!(
        s,
        "  least decay rate >= {} 1/s at every speed: {}",
        c.min_decay_rate_1_s,
        if b.least_decay_all_1_s >= c.min_decay_rate_1_s {
            "holds"
        } else {
            "FAILS"
        }
    );
    if let (Some(f), Some(x)) = (c.actuator_bandwidth_hz, b.lagged_least_decay_1_s) {
        let _ = writeln!(
            s,
            "  stable with {f} Hz actuators: {} (least decay rate with them {} 1/s)",
            if x >= 0.0 { "holds" } else { "FAILS" },
            f6(x)
        );
    }
    if let (Some(r), Some((met, n))) = (&c.robust, b.robust_met) {
        let low = r.lower_bound(met, n);
        let _ = writeln!(
            s,
            "  robust: {met} of {n} uncertainty samples keep the decay rate; probability >= {} (lower end of its {} interval) against {} required: {}",
            f6(low),
            r.sampling.confidence,
            r.min_probability,
            if low >= r.min_probability { "holds" } else { "FAILS" }
        );
    }
    if c.min_delay_margin_samples > 0 || c.min_delay_margin_s > 0.0 {
        let _ = writeln!(
            s,
            "  delay margin ({} samples on every damper, {} s on every controller): {} (least decay rate with the extra delay {})",
            c.min_delay_margin_samples,
            c.min_delay_margin_s,
            if b.delayed_least_decay_1_s.is_none_or(|x| x > 0.0) {
                "holds"
            } else {
                "FAILS"
            },
            b.delayed_least_decay_1_s
                .map(|x| format!("{} 1/s", f6(x)))
                .unwrap_or_else(|| "not defined: no stable speed".into())
        );
    }
    if let (Some(p), Some(bud)) = (b.peak_force_n, b.budget_n) {
        let _ = writeln!(
            s,
            "  force budget: peak {} N of {bud} N in the nonlinear run from the disturbance{}{}",
            f6(p),
            if b.box_limited {
                ", an actuator at its box limit"
            } else {
                ""
            },
            b.run_stopped
                .as_ref()
                .map(|r| format!(", run stopped {r}"))
                .unwrap_or_default()
        );
    }
    if !b.feasible() {
        let _ = writeln!(
            s,
            "  NO design meets the constraints; the least violation is shown:"
        );
        for v in &b.violations {
            let _ = writeln!(
                s,
                "    {} misses by {}: asks {}; reaches {}",
                v.constraint,
                g4(v.short_by),
                v.required,
                v.achieved
            );
        }
    }
    if d.floor.least_decay_1_s.is_finite() {
        let _ = writeln!(
            s,
            "modes the parameters do not move (or move by less than {} 1/s): least decay rate {:.6} 1/s at {} rad/s (whirl {:.3} rad/s)",
            pb.insensitive_1_s, d.floor.least_decay_1_s, d.floor.speed_rad_s, d.floor.frequency_rad_s
        );
    }
    let _ = writeln!(s, "{}", d.verdict);
    if !d.loop_sensitivity.is_empty() {
        let _ = writeln!(
            s,
            "loop sensitivity at the plant input (ISO 14839-3: zone A below 3, B below 4, C below 5, D above):"
        );
        // by speed, as the design gives them
        for l in &d.loop_sensitivity {
            let worst = l.worst_channel();
            let _ = writeln!(
                s,
                "  at {} rad/s ({} loop): zone {}, {}",
                g4(l.speed_rad_s),
                l.of,
                l.zone.name(),
                worst.map_or_else(
                    || "no channel".to_string(),
                    |(n, p)| format!(
                        "worst channel {n} peak {} at {} rad/s{}",
                        g4(p.magnitude),
                        g4(p.frequency_rad_s),
                        if p.at_grid_end { " (grid end)" } else { "" }
                    )
                )
            );
        }
    }
    let _ = writeln!(
        s,
        "against the alternatives (the attitude controller kept):"
    );
    for (name, k) in &d.comparison.effective_n_s_m {
        let _ = writeln!(
            s,
            "  damper {name}: effective non-rotating coefficient {} N s/m, the passive dampers' coefficient",
            f6(*k)
        );
    }
    let _ = writeln!(
        s,
        "  {:<22} {:>16} {:>16} {:>18}",
        "loop", "least (moved)", "least (all)", "unstable speeds"
    );
    for (name, l) in &d.comparison.loops {
        let _ = writeln!(
            s,
            "  {:<22} {:>16} {:>16} {:>12} of {}",
            name,
            f6(l.least_reached()),
            f6(l.least_all()),
            l.unstable_count(),
            l.all_1_s.len()
        );
    }
    let _ = writeln!(
        s,
        "wrote {}/{written}, design.json, least_decay.csv, evaluations.csv, least_decay.svg, index.html",
        out.display()
    );
    s
}

fn decay_csv(d: &Design) -> Result<String> {
    let mut c = CsvText::with_capacity(256 * d.speeds_rad_s.len());
    let mut head = vec!["speed_rad_s".to_string(), "counted".to_string()];
    for (n, _) in &d.comparison.loops {
        head.push(format!("{n}_moved_1_s"));
        head.push(format!("{n}_all_1_s"));
    }
    c.record(&head)?;
    for (i, w) in d.speeds_rad_s.iter().enumerate() {
        let mut row = vec![
            format!("{w}"),
            d.comparison.loops[0].1.counted[i].to_string(),
        ];
        for (_, l) in &d.comparison.loops {
            row.push(num(l.reached_1_s[i]));
            row.push(num(l.all_1_s[i]));
        }
        c.record(&row)?;
    }
    Ok(c.finish()?)
}

/// A number for CSV: empty where there is none (no mode moved at that speed).
fn num(x: f64) -> String {
    if x.is_finite() {
        format!("{x}")
    } else {
        String::new()
    }
}

fn evaluations_csv(d: &Design, params: &[freerotor::study::design::Parameter]) -> Result<String> {
    let mut c = CsvText::with_capacity(256 * d.evaluations.len());
    let mut head = vec!["index".to_string(), "stage".to_string()];
    head.extend(params.iter().map(|p| p.path.clone()));
    head.extend(
        [
            "budget_n",
            "least_decay_moved_1_s",
            "worst_speed_rad_s",
            "least_decay_all_1_s",
            "delayed_least_decay_1_s",
            "peak_force_n",
            "box_limited",
            "feasible",
            "violation",
        ]
        .map(String::from),
    );
    c.record(&head)?;
    let opt = |x: Option<f64>| x.map(num).unwrap_or_default();
    for (i, e) in d.evaluations.iter().enumerate() {
        let e: &Evaluation = e;
        let mut row = vec![i.to_string(), e.stage.clone()];
        row.extend(e.values.iter().map(|v| format!("{v}")));
        row.extend([
            opt(e.budget_n),
            num(e.least_decay_1_s),
            num(e.worst_speed_rad_s),
            num(e.least_decay_all_1_s),
            opt(e.delayed_least_decay_1_s),
            opt(e.peak_force_n),
            e.box_limited.to_string(),
            e.feasible().to_string(),
            format!("{}", e.violation),
        ]);
        c.record(&row)?;
    }
    Ok(c.finish()?)
}
