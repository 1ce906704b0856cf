//! CLI commands for systems of bodies (free rotors and general systems).

use anyhow::{bail, Context, Result};
use freerotor::analysis::linear;
use freerotor::config::Config;
use freerotor::model::system::{Formulation, Model, System};
use freerotor::numerics::integrate::integrate;
use freerotor::output::files::{trajectory_csv, write_atomic};
use freerotor::output::plot::write_svg;
use freerotor::reproduce::figures::{self, ModelRun};
use freerotor::reproduce::{self, Checked};
use serde_json::json;
use std::path::Path;

use crate::Format;

/// `freerotor modes` for a system of bodies.
pub fn modes(sys: &System, speeds: &[f64], format: Format) -> Result<()> {
    let nat = linear::natural_frequencies(sys)?;
    let crit = linear::critical_speeds(sys)?;
    let sets: Vec<_> = speeds
        .iter()
        .map(|&w| linear::modes(sys, w))
        .collect::<Result<_, _>>()?;
    let def = "undamped critical speed: spin speed at which a forward whirl speed of the undamped \
               linearized lateral model equals the spin speed";
    match format {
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
                    c * 30.0 / std::f64::consts::PI
                );
            }
            for s in &sets {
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
        Format::Json => println!(
            "{}",
            serde_json::to_string_pretty(&json!({
                "natural_frequencies": nat.iter().map(|(k, f)| json!({"kind": k.name(), "rad_s": f})).collect::<Vec<_>>(),
                "critical_speeds": crit.iter().map(|(k, f)| json!({"kind": k.name(), "rad_s": f})).collect::<Vec<_>>(),
                "critical_speed_definition": def,
                "speeds": sets,
            }))?
        ),
        Format::Csv => {
            println!("speed_rad_s,kind,direction,frequency_rad_s,decay_rate_1_s,damping_ratio,relative_share");
            for s in &sets {
                for m in &s.modes {
                    println!(
                        "{},{},{},{:.12e},{:.12e},{:.12e},{:.6e}",
                        s.speed_rad_s,
                        m.kind.name(),
                        m.direction.name(),
                        m.frequency_rad_s,
                        m.decay_rate_1_s,
                        m.damping_ratio,
                        m.relative_share
                    );
                }
            }
        }
    }
    Ok(())
}

/// Applies `--set body.coord=value` overrides to an initial state.
pub fn apply_sets(sys: &System, y: &mut [f64], sets: &[String]) -> Result<()> {
    let names = sys.state_names();
    for s in sets {
        let Some((k, v)) = s.split_once('=') else {
            bail!("--set {s}: expected BODY.COORD=VALUE, e.g. body1.phi_y=0.1")
        };
        let v: f64 = v
            .trim()
            .parse()
            .with_context(|| format!("--set {s}: `{v}` is not a number"))?;
        if !v.is_finite() {
            bail!("--set {s}: the value must be finite");
        }
        let Some(i) = names.iter().position(|n| n == k.trim()) else {
            bail!(
                "--set {s}: unknown state `{k}` (allowed: <body>.<X|Y|Z|phi_x|phi_y|theta>[_dot], bodies: {})",
                sys.bodies.iter().map(|b| b.name.as_str()).collect::<Vec<_>>().join(", ")
            )
        };
        if i == names.len() - 1 {
            bail!("--set {s}: the dissipated work cannot be set");
        }
        y[i] = v;
    }
    Ok(())
}

fn diag_columns(
    sys: &System,
    form: Option<Formulation>,
    run: &ModelRun,
) -> Vec<(String, Vec<f64>)> {
    let f = form.unwrap_or(Formulation::Nonlinear);
    let d: Vec<_> = run.traj.y.iter().map(|y| sys.diagnostics(f, y)).collect();
    let col = |g: &dyn Fn(&freerotor::model::system::Diagnostics) -> f64| {
        d.iter().map(g).collect::<Vec<_>>()
    };
    vec![
        ("kinetic_energy".into(), col(&|d| d.kinetic_j)),
        ("potential_energy".into(), col(&|d| d.potential_j)),
        ("total_energy".into(), col(&|d| d.total_j())),
        ("momentum_cm_x".into(), col(&|d| d.momentum_cm[0])),
        ("momentum_cm_y".into(), col(&|d| d.momentum_cm[1])),
        ("momentum_cm_z".into(), col(&|d| d.momentum_cm[2])),
    ]
}

fn form_of(model: &str) -> Option<Formulation> {
    match model {
        "nonlinear" => Some(Formulation::Nonlinear),
        "semi-linear" => Some(Formulation::SemiLinear),
        _ => None,
    }
}

/// Writes the runs' CSV files and the figure SVG; returns the summary JSON.
fn write_runs(
    sys: &System,
    runs: &[ModelRun],
    out: &Path,
    stem: &str,
    title: &str,
) -> Result<serde_json::Value> {
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let names = sys.state_names();
    let mut files = Vec::new();
    for r in runs {
        let p = out.join(format!("{stem}_{}.csv", r.model));
        write_atomic(
            &p,
            trajectory_csv(&r.traj, &names, &diag_columns(sys, form_of(r.model), r)).as_bytes(),
        )?;
        files.push(p.display().to_string());
    }
    let svg = out.join(format!("{stem}.svg"));
    write_svg(&svg, title, &figures::panels(sys, runs), 2)?;
    Ok(json!({
        "csv": files,
        "svg": svg.display().to_string(),
        "runs": runs.iter().map(|r| json!({
            "model": r.model,
            "whirl_frequency_rad_s": r.whirl_rad_s,
            "peak_to_peak_phi_x1_rad": r.ptp_phi_x1_rad,
            "energy_plus_work_drift_rel": r.energy_drift,
            "momentum_drift_rel": r.momentum_drift,
            "rhs_evaluations": r.traj.n_eval,
            "stopped": r.traj.stopped.as_ref().map(|s| s.1.clone()),
        })).collect::<Vec<_>>(),
    }))
}

fn print_summary(v: &serde_json::Value, format: Format) -> Result<()> {
    match format {
        Format::Json => println!("{}", serde_json::to_string_pretty(v)?),
        Format::Csv => {
            println!("model,whirl_frequency_rad_s,peak_to_peak_phi_x1_rad,energy_plus_work_drift_rel,momentum_drift_rel,rhs_evaluations");
            for r in v["runs"].as_array().unwrap() {
                println!(
                    "{},{},{},{},{},{}",
                    r["model"].as_str().unwrap_or(""),
                    r["whirl_frequency_rad_s"],
                    r["peak_to_peak_phi_x1_rad"],
                    r["energy_plus_work_drift_rel"],
                    r["momentum_drift_rel"],
                    r["rhs_evaluations"]
                );
            }
        }
        Format::Text => {
            if let Some(n) = v.get("paper") {
                println!("paper: {}", n.as_str().unwrap_or(""));
            }
            println!(
                "{:<12} {:>16} {:>16} {:>18} {:>16} {:>10}",
                "model",
                "whirl [rad/s]",
                "p-p phi_x1 [rad]",
                "(T+U+W) drift",
                "|H| drift",
                "rhs evals"
            );
            for r in v["runs"].as_array().unwrap() {
                let f = |x: &serde_json::Value| {
                    x.as_f64()
                        .map(|v| format!("{v:.3e}"))
                        .unwrap_or_else(|| "-".into())
                };
                println!(
                    "{:<12} {:>16.3} {:>16.4} {:>18} {:>16} {:>10}",
                    r["model"].as_str().unwrap_or(""),
                    r["whirl_frequency_rad_s"].as_f64().unwrap_or(f64::NAN),
                    r["peak_to_peak_phi_x1_rad"].as_f64().unwrap_or(f64::NAN),
                    f(&r["energy_plus_work_drift_rel"]),
                    f(&r["momentum_drift_rel"]),
                    r["rhs_evaluations"]
                );
                if let Some(s) = r["stopped"].as_str() {
                    println!("  stopped: {s}");
                }
            }
            println!("wrote {} and {}", v["svg"].as_str().unwrap_or(""), v["csv"]);
        }
    }
    Ok(())
}

/// `freerotor simulate` for a system of bodies.
pub fn simulate(
    cfg: &Config,
    sys: &System,
    model: &str,
    sets: &[String],
    out: &Path,
    format: Format,
) -> Result<()> {
    let mut y0 = cfg
        .initial_state
        .clone()
        .unwrap_or_else(|| vec![0.0; sys.state_len()]);
    apply_sets(sys, &mut y0, sets)?;
    for (i, b) in sys.bodies.iter().enumerate() {
        if y0[6 * i + 4].abs() >= cfg.phi_y_limit_rad {
            bail!(
                "initial phi_y of body `{}` is at or beyond the singularity guard ({:.1} deg)",
                b.name,
                cfg.phi_y_limit_rad.to_degrees()
            );
        }
    }
    let traj = match model {
        "nonlinear" | "semi-linear" => {
            let mut m = Model::new(sys, form_of(model).unwrap());
            m.phi_y_limit_rad = cfg.phi_y_limit_rad;
            integrate(&m, 0.0, &y0, &cfg.sim)?
        }
        "linear" => {
            let nd = sys.n_dof();
            let omega = (0..sys.n_bodies()).map(|i| y0[nd + 6 * i + 5]).sum::<f64>()
                / sys.n_bodies() as f64;
            integrate(&linear::LinearSim::new(sys, omega)?, 0.0, &y0, &cfg.sim)?
        }
        other => {
            bail!("--model {other}: a system of bodies takes nonlinear, semi-linear or linear")
        }
    };
    let run = ModelRun {
        model: match model {
            "nonlinear" => "nonlinear",
            "semi-linear" => "semi-linear",
            _ => "linear",
        },
        whirl_rad_s: figures::whirl_frequency(&traj, 0),
        ptp_phi_x1_rad: {
            let v: Vec<f64> = traj.y.iter().map(|y| y[3]).collect();
            v.iter().cloned().fold(f64::NEG_INFINITY, f64::max)
                - v.iter().cloned().fold(f64::INFINITY, f64::min)
        },
        energy_drift: None,
        momentum_drift: None,
        traj,
    };
    let mut run = run;
    if let Some(f) = form_of(model) {
        let d0 = sys.diagnostics(f, &run.traj.y[0]);
        let e0 = d0.total_j() + d0.dissipated_j;
        let h0 = nalgebra::Vector3::from(d0.momentum_cm);
        let (mut de, mut dh): (f64, f64) = (0.0, 0.0);
        for y in &run.traj.y {
            let d = sys.diagnostics(f, y);
            de = de.max((d.total_j() + d.dissipated_j - e0).abs() / e0.abs().max(1e-300));
            dh = dh
                .max((nalgebra::Vector3::from(d.momentum_cm) - h0).norm() / h0.norm().max(1e-300));
        }
        run.energy_drift = Some(de);
        run.momentum_drift = Some(dh);
    }
    let stopped = run.traj.stopped.clone();
    let v = write_runs(
        sys,
        std::slice::from_ref(&run),
        out,
        "trajectory",
        &format!("{} ({model})", cfg.title),
    )?;
    print_summary(&v, format)?;
    if let Some((t, msg)) = stopped {
        bail!("run stopped at t = {t} s: {msg}; the samples up to then are written");
    }
    Ok(())
}

/// `freerotor reproduce fig4` … `fig9`.
pub fn figure(name: &str, out: &Path, format: Format) -> Result<()> {
    let spec = figures::spec(name)?;
    let runs = figures::run_figure(&spec, &figures::figure_options())?;
    let sys = freerotor::reference::twin::paper_case(spec.case);
    let title = format!(
        "Figure {}: case {} (solid: nonlinear, dashed: semi-linearized and linear)",
        &name[3..],
        spec.case
    );
    let mut v = write_runs(&sys, &runs, out, name, &title)?;
    v["paper"] = json!(spec.paper_note);
    print_summary(&v, format)
}

/// `freerotor reproduce table3` / `table4`.
pub fn tables(which: u8, format: Format) -> Result<()> {
    let (t3, t4) = reproduce::tables34()?;
    let rows: &[Checked] = if which == 3 { &t3 } else { &t4 };
    match format {
        Format::Json => {
            let r: Vec<_> = rows.iter().map(|c| &c.row).collect();
            println!("{}", serde_json::to_string_pretty(&r)?)
        }
        Format::Csv => {
            let r: Vec<_> = rows.iter().map(|c| c.row.clone()).collect();
            print!("{}", freerotor::output::files::rows_csv(&r));
        }
        Format::Text => {
            println!(
                "{:<7} {:<22} {:>14} {:>16} {:>9}  printed digits",
                "case", "quantity", "paper", "freerotor", "rel.diff"
            );
            for c in rows {
                let p = c
                    .row
                    .paper
                    .map(|x| format!("{x}"))
                    .unwrap_or_else(|| "-".into());
                let d = c
                    .row
                    .rel_diff
                    .map(|x| format!("{:+.3}%", 100.0 * x))
                    .unwrap_or_else(|| "-".into());
                let verdict = match c.agrees {
                    Some(true) => "agree",
                    Some(false) => "DIFFER (docs/validation.md)",
                    None => "-",
                };
                println!(
                    "{:<7} {:<22} {:>14} {:>16.6} {:>9}  {verdict}",
                    c.row.case, c.row.quantity, p, c.row.value, d
                );
            }
        }
    }
    Ok(())
}

/// `freerotor simulate` for a configuration with `[control]`: the closed loop (nonlinear or
/// semi-linearized plant) beside the same run open loop.
pub fn simulate_closed(
    cfg: &Config,
    sys: &System,
    spec: &freerotor::config::control::ControlSpec,
    model: &str,
    sets: &[String],
    out: &Path,
    format: Format,
) -> Result<()> {
    use freerotor::control::closed_loop::{relative_lateral_amplitude, run_channels};
    let form = form_of(model).ok_or_else(|| {
        anyhow::anyhow!("--model {model}: a closed loop runs the nonlinear or semi-linear plant")
    })?;
    let mut y0 = cfg
        .initial_state
        .clone()
        .unwrap_or_else(|| vec![0.0; sys.state_len()]);
    apply_sets(sys, &mut y0, sets)?;
    let opts = cfg.loop_options(form);
    let closed = freerotor::control::run_closed_loop(sys, &y0, spec, &opts)?;
    let open = run_channels(sys, &y0, &mut [], &opts)?;
    let other = spec
        .dampers
        .first()
        .map(|d| d.other)
        .unwrap_or(spec.carrier);
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    freerotor::output::closed_loop::write_outputs(
        out,
        "closed_loop",
        sys,
        &closed,
        Some(&open),
        (spec.carrier, other),
    )?;
    let amp = |r: &freerotor::control::closed_loop::ClosedLoopResult| {
        let a = relative_lateral_amplitude(sys, &r.traj, spec.carrier, other);
        (
            a.first().copied().unwrap_or(0.0),
            a.last().copied().unwrap_or(0.0),
        )
    };
    let ((o0, o1), (c0, c1)) = (amp(&open), amp(&closed));
    let solve: Vec<f64> = closed
        .qp_solve_s
        .iter()
        .flatten()
        .copied()
        .filter(|x| x.is_finite())
        .collect();
    let shortcut_code = freerotor::control::damper::QpStatus::Unconstrained.code() as f64;
    let shortcut_steps = closed
        .qp_status
        .iter()
        .flatten()
        .filter(|c| **c == shortcut_code)
        .count();
    let mut sorted = solve.clone();
    sorted.sort_by(|a, b| a.total_cmp(b));
    let pct = |p: f64| {
        sorted
            .get(((sorted.len() as f64 - 1.0) * p) as usize)
            .copied()
            .unwrap_or(f64::NAN)
    };
    let v = serde_json::json!({
        "model": model,
        "relative_whirl_open_loop_m": [o0, o1],
        "relative_whirl_closed_loop_m": [c0, c1],
        "qp_steps": solve.len(),
        "qp_shortcut_steps": shortcut_steps,
        "qp_clarabel_steps": solve.len() - shortcut_steps,
        "qp_fallbacks": closed.fallback_counts,
        "qp_step_time_median_s": pct(0.5),
        "qp_step_time_p99_s": pct(0.99),
        "rhs_evaluations_closed": closed.n_eval,
        "csv": out.join("closed_loop.csv").display().to_string(),
        "svg": out.join("closed_loop.svg").display().to_string(),
        "stopped": closed.stopped.as_ref().map(|s| s.1.clone()),
    });
    match format {
        Format::Json => println!("{}", serde_json::to_string_pretty(&v)?),
        Format::Csv => {
            println!("key,value");
            for (k, x) in v.as_object().unwrap() {
                println!("{k},{x}");
            }
        }
        Format::Text => {
            println!("closed loop ({model} plant), {} s:", cfg.sim.duration_s);
            println!("  relative whirl amplitude, open loop:   {o0:.3e} m -> {o1:.3e} m");
            println!("  relative whirl amplitude, closed loop: {c0:.3e} m -> {c1:.3e} m");
            println!(
                "  QP: {} steps ({} by Clarabel, {} by the exact shortcut), step time median \
                 {:.1} us, p99 {:.1} us, fallbacks {:?}",
                solve.len(),
                solve.len() - shortcut_steps,
                shortcut_steps,
                pct(0.5) * 1e6,
                pct(0.99) * 1e6,
                closed.fallback_counts
            );
            println!(
                "  wrote {} and {}",
                v["csv"].as_str().unwrap_or(""),
                v["svg"].as_str().unwrap_or("")
            );
        }
    }
    if let Some((t, msg)) = &closed.stopped {
        bail!("closed-loop run stopped at t = {t} s: {msg}");
    }
    Ok(())
}
