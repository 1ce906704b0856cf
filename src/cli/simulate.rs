//! `freerotor simulate`: one run of a fixed rotor or a system of bodies (open or closed loop),
//! its CSV time history, its SVG and a summary; and the run files `reproduce` shares.

use crate::common::{
    check_system, ensure_finite, in_range, plant_formulation, print_csv, print_key_value_csv,
    Format, RunLimits, Timings, TimingsFlag,
};
use anyhow::{bail, Context, Result};
use clap::Args;
use freerotor::config::control::ControlSpec;
use freerotor::config::ranges::Quantity;
use freerotor::config::{self, Config, Start};
use freerotor::control::closed_loop::{
    channels, relative_lateral_amplitude, run_channels, ClosedLoopResult,
};
use freerotor::control::damper::QpStatus;
use freerotor::control::spin_up;
use freerotor::model::system::{Diagnostics, Equations, Formulation, Model, System};
use freerotor::model::units::rpm_to_rad_s;
use freerotor::numerics::budget::Budget;
use freerotor::numerics::integrate::{integrate, Trajectory};
use freerotor::numerics::stats::percentile;
use freerotor::output::files::{stage_trajectory_csv, AtomicBatch, CsvText};
use freerotor::output::plot::{svg_text, Panel, Series};
use freerotor::reference::fixed_rotor::{FixedRotor, LinearFixedRotor};
use freerotor::reproduce::{self, figures};
use serde_json::json;
use std::path::{Path, PathBuf};

/// Integrates a configuration in time; writes a CSV time history and SVG plots.
///
/// CSV columns: t, then <body>.<coordinate> for X, Y, Z, phi_x, phi_y, theta, their rates
/// <body>.<coordinate>_dot (SI units), dissipated_work, and energies.
#[derive(Args)]
pub struct SimulateArgs {
    /// Configuration file (TOML)
    config: PathBuf,
    /// Which equations to integrate: nonlinear (exact), semi-linear (freerotor's frame-invariant
    /// semi-linearization), semi-linear-paper (the paper's, eqs. 16-24 in general),
    /// semi-linear-paper-as-printed (eqs. 16-24 with their misprints, Figure 3 twin only),
    /// linear, linear-drag (fixed rotor only)
    #[arg(long, value_enum, default_value_t = Equations::Formulation(Formulation::Nonlinear))]
    model: Equations,
    /// Simulated time, s (overrides [simulation].duration_s)
    #[arg(long, value_name = "S")]
    duration: Option<f64>,
    /// Output sampling interval, s (overrides [simulation].sample_dt_s)
    #[arg(long, value_name = "S")]
    sample_dt: Option<f64>,
    /// Unbalance eccentricity, m (overrides [fixed_rotor].eccentricity_m)
    #[arg(long, value_name = "M")]
    eccentricity: Option<f64>,
    /// Initial spin speed, rad/s (overrides [initial])
    #[arg(long, value_name = "RAD_S")]
    speed: Option<f64>,
    /// Initial spin speed, rpm (overrides [initial])
    #[arg(long, value_name = "RPM", conflicts_with = "speed")]
    speed_rpm: Option<f64>,
    /// Initial-state override for systems of bodies, BODY.COORD=VALUE (repeatable), e.g.
    /// --set body1.phi_y=0.1 --set body2.theta_dot=1000
    #[arg(long = "set", value_name = "BODY.COORD=VALUE")]
    sets: Vec<String>,
    /// A file with [control]: also run the plant open loop (controllers off) from the same
    /// state, for the figure's dashed curves and the summary's open-loop amplitude (costs about
    /// as much again as the closed loop)
    #[arg(long)]
    compare_open_loop: bool,
    /// Output folder (created); default out/<config name>
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// Summary format on standard output
    #[arg(long, value_enum, default_value_t = Format::Text)]
    format: Format,
    #[command(flatten)]
    limits: RunLimits,
    #[command(flatten)]
    timings: TimingsFlag,
}

/// Runs `freerotor simulate`.
pub fn run(a: SimulateArgs) -> Result<i32> {
    let mut tm = Timings::new(a.timings);
    let mut cfg = config::load(&a.config)?;
    tm.lap("reading");
    let budget = a.limits.budget()?;
    // the same budget bounds the steps the integrator may take as it runs
    cfg.sim.max_steps = budget.max_steps.min(u64::from(u32::MAX)) as u32;
    let mut bar = None;
    let done = run_inner(a, cfg, &budget, &mut bar, &mut tm);
    // the bar's line is ended whatever happened
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    tm.print();
    done
}

fn run_inner(
    a: SimulateArgs,
    mut cfg: Config,
    budget: &Budget,
    bar: &mut Option<indicatif::ProgressBar>,
    tm: &mut Timings,
) -> Result<i32> {
    if let Some(d) = a.duration {
        cfg.sim.duration_s = in_range("--duration", d, Quantity::Duration)?;
    }
    if let Some(d) = a.sample_dt {
        cfg.sim.sample_dt_s = in_range("--sample-dt", d, Quantity::SampleInterval)?;
    }
    if cfg.sim.sample_dt_s > cfg.sim.duration_s {
        bail!(
            "the sample interval {} s exceeds the duration {} s (--sample-dt, --duration or \
             [simulation])",
            cfg.sim.sample_dt_s,
            cfg.sim.duration_s
        );
    }
    if let (Some(e), Some(r)) = (a.eccentricity, cfg.fixed_rotor.as_mut()) {
        if !(e.is_finite() && e >= 0.0 && e < r.a_m.min(r.b_m)) {
            bail!("--eccentricity {e}: allowed 0 <= eccentricity < min(a_m, b_m)");
        }
        r.eccentricity_m = e;
    }
    if let Some(s) = a.speed.or(a.speed_rpm.map(rpm_to_rad_s)) {
        let flag = if a.speed.is_some() {
            "--speed"
        } else {
            "--speed-rpm"
        };
        if s < 0.0 {
            bail!("{flag}: the fixed rotor's spin is given >= 0");
        }
        cfg.speed_rad_s = in_range(flag, s, Quantity::AngularRate)?;
    }
    let (progress, shown) = crate::common::run_progress(cfg.sim.duration_s);
    cfg.sim.progress = progress;
    *bar = shown;
    let out = a
        .out
        .unwrap_or_else(|| Path::new("out").join(a.config.file_stem().unwrap_or_default()));
    if let Some(sys) = cfg.system.clone() {
        if a.eccentricity.is_some() || a.speed.is_some() || a.speed_rpm.is_some() {
            bail!("--eccentricity/--speed apply to [fixed_rotor] files; use --set BODY.theta_dot=... for systems of bodies");
        }
        if a.model == Equations::LinearDrag {
            bail!("--model linear-drag applies to the fixed rotor only");
        }
        check_system(a.model, &sys)?;
        let spec = cfg.control.clone().filter(|s| s.enabled);
        if spec.is_some() || cfg.spin_up.is_some() {
            closed(
                &cfg,
                &sys,
                spec.as_ref(),
                a.model,
                &a.sets,
                &out,
                (a.format, a.compare_open_loop),
                budget,
                tm,
            )
            .with_context(|| format!("{}: the closed-loop run", a.config.display()))?;
            return Ok(0);
        }
        bodies(&cfg, &sys, a.model, &a.sets, &out, (a.format, budget), tm)
            .with_context(|| format!("{}: the run", a.config.display()))?;
        return Ok(0);
    }
    if !a.sets.is_empty() {
        bail!("--set applies to systems of bodies; for [fixed_rotor] files use --eccentricity and --speed");
    }
    if a.model == Equations::Formulation(Formulation::SemiLinear) {
        bail!(
            "--model semi-linear applies to systems of bodies: it linearizes the elements between \
             bodies, and the fixed rotor is one body on bearings (its nonlinear model is exact; \
             use --model nonlinear, linear or linear-drag)"
        );
    }
    if let Some(r) = &cfg.fixed_rotor {
        budget.check_run(
            cfg.sim.duration_s,
            cfg.sim.sample_dt_s,
            r.system().state_names().len(),
            r.fastest_rate_rad_s(cfg.speed_rad_s),
            &[],
        )?;
    }
    fixed(&cfg, a.model, &out, a.format, tm)
        .with_context(|| format!("{}: the run", a.config.display()))?;
    Ok(0)
}

/// One run of the fixed rotor: the nonlinear equations (also for `semi-linear`: one body has
/// no relative coordinates) or eq. (2), with the drag of eq. (3) for `linear-drag`.
pub fn run_fixed(cfg: &Config, r: &FixedRotor, model: Equations) -> Result<Trajectory> {
    let w0 = cfg.speed_rad_s;
    let y0 = match cfg.start {
        Start::Steady => r.steady_state(w0, 0.0),
        Start::Rest => {
            let mut y = vec![0.0; 13];
            y[11] = w0;
            y
        }
    };
    let traj = match model {
        Equations::Formulation(Formulation::Nonlinear | Formulation::SemiLinear) => {
            let sys = r.system();
            let mut m = Model::new(&sys, Formulation::Nonlinear);
            m.phi_y_limit_rad = cfg.phi_y_limit_rad;
            integrate(&m, 0.0, &y0, &cfg.sim)?
        }
        Equations::Linear | Equations::LinearDrag => integrate(
            &LinearFixedRotor::new(r.clone(), model == Equations::LinearDrag),
            0.0,
            &y0,
            &cfg.sim,
        )?,
        Equations::Formulation(Formulation::SemiLinearPaper)
        | Equations::SemiLinearPaperAsPrinted => bail!(
            "--model {}: the fixed rotor is one body, held by bearings to the ground; the \
             paper's semi-linearization expands elements between two bodies in the differences \
             of their coordinates, so it has nothing to expand here (use nonlinear)",
            model.name()
        ),
    };
    Ok(traj)
}

fn energy_columns(r: &FixedRotor, traj: &Trajectory) -> Vec<(String, Vec<f64>)> {
    let sys = r.system();
    let (mut ke, mut pe) = (Vec::new(), Vec::new());
    for y in &traj.y {
        let (t, u) = sys.energies(Formulation::Nonlinear, y);
        ke.push(t);
        pe.push(u);
    }
    let tot: Vec<f64> = ke.iter().zip(&pe).map(|(a, b)| a + b).collect();
    vec![
        ("kinetic_energy".into(), ke),
        ("potential_energy".into(), pe),
        ("total_energy".into(), tot),
    ]
}

fn fixed(
    cfg: &Config,
    model: Equations,
    out: &Path,
    format: Format,
    tm: &mut Timings,
) -> Result<()> {
    let Some(r) = &cfg.fixed_rotor else {
        bail!("no system to simulate")
    };
    tm.lap("building");
    let traj = run_fixed(cfg, r, model)?;
    tm.lap("run");
    let names = r.system().state_names();
    let extra = energy_columns(r, &traj);
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    // one naming scheme with systems of bodies: trajectory_<model>.csv beside trajectory.svg
    let label = model.name();
    let mut batch = AtomicBatch::new();
    let csv = out.join(format!("trajectory_{label}.csv"));
    let svg = out.join("trajectory.svg");
    batch.write_beside(
        &svg,
        || {
            let title = format!("fixed rotor, {label}");
            svg_text(&title, &fixed_panels(&[(label, &traj)]), 2)
        },
        |b| Ok::<_, anyhow::Error>(stage_trajectory_csv(b, &csv, &traj, &names, &extra)?),
    )?;
    commit(batch)?;
    let m = reproduce::fixed_metrics(&traj, cfg.speed_rad_s.max(1e-300));
    let e0 = extra[2].1[0] + traj.y[0][12];
    let e1 = extra[2].1.last().copied().unwrap_or(e0) + traj.last()[12];
    let drift = (e1 - e0) / e0.abs().max(1e-300);
    ensure_finite(
        &format!("{label} run of the fixed rotor"),
        [
            ("orbit_radius_max_m", m.orbit_radius_m),
            ("dw_over_w", m.dw_over_w),
            ("z_max_m", m.z_max_m),
            ("energy_plus_dissipated_work_drift_rel", drift),
        ],
    )?;
    let summary = json!({
        "model": label,
        "samples": traj.t.len(),
        "rhs_evaluations": traj.n_eval,
        "orbit_radius_max_m": m.orbit_radius_m,
        "dw_over_w": m.dw_over_w,
        "z_max_m": m.z_max_m,
        "energy_plus_dissipated_work_drift_rel": drift,
        "stopped": traj.stopped.as_ref().map(|s| s.1.clone()),
        "csv": csv.display().to_string(),
        "svg": svg.display().to_string(),
    });
    match format {
        Format::Json => println!("{}", serde_json::to_string_pretty(&summary)?),
        Format::Csv => print_key_value_csv(&summary)?,
        Format::Text => {
            println!(
                "{label} run: {} samples, {} right-hand-side evaluations",
                traj.t.len(),
                traj.n_eval
            );
            println!("  max orbit radius of G: {:.6e} m", m.orbit_radius_m);
            println!("  speed loss dw/w:       {:.6e}", m.dw_over_w);
            println!("  max |Z|:               {:.6e} m", m.z_max_m);
            println!(
                "  energy + dissipated work drift: {:.3e} (relative)",
                summary["energy_plus_dissipated_work_drift_rel"]
                    .as_f64()
                    .unwrap_or(f64::NAN)
            );
            println!("  wrote {} and {}", csv.display(), svg.display());
        }
    }
    tm.lap("writing");
    if let Some((t, msg)) = &traj.stopped {
        let msg = if msg.contains("step budget") {
            format!(
                "{msg}; {}",
                crate::common::raise_limit(freerotor::numerics::budget::Limit::Steps)
            )
        } else {
            msg.clone()
        };
        bail!(
            "run stopped at t = {t} s: {msg} (samples up to then are in {})",
            csv.display()
        );
    }
    Ok(())
}

/// The four panels of the fixed rotor's figures (lateral X, orbit radius, axial Z, spin
/// speed), one series per run, the runs after the first dashed.
pub fn fixed_panels(runs: &[(&str, &Trajectory)]) -> Vec<Panel> {
    let mk = |title: &str, ylab: &str, f: &dyn Fn(&[f64]) -> f64| Panel {
        title: title.into(),
        x_label: "t [s]".into(),
        y_label: ylab.into(),
        series: runs
            .iter()
            .enumerate()
            .map(|(i, (name, tr))| Series {
                label: (*name).into(),
                x: tr.t.clone(),
                y: tr.y.iter().map(|y| f(y)).collect(),
                dashed: i > 0,
            })
            .collect(),
    };
    vec![
        mk("(a) lateral displacement X", "X [m]", &|y| y[0]),
        mk("(b) orbit radius", "|X + iY| [m]", &|y| y[0].hypot(y[1])),
        mk("(c) axial displacement Z", "Z [m]", &|y| y[2]),
        mk("(d) spin speed", "dtheta/dt [rad/s]", &|y| y[11]),
    ]
}

/// Applies `--set body.coord=value` overrides to an initial state.
fn apply_sets(sys: &System, y: &mut [f64], sets: &[String]) -> Result<()> {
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
    run: &freerotor::reference::runs::ModelRun,
) -> Vec<(String, Vec<f64>)> {
    let f = form.unwrap_or(Formulation::Nonlinear);
    let d: Vec<_> = run.traj.y.iter().map(|y| sys.diagnostics(f, y)).collect();
    let col = |g: &dyn Fn(&Diagnostics) -> f64| d.iter().map(g).collect::<Vec<_>>();
    vec![
        ("kinetic_energy".into(), col(&|d| d.kinetic_j)),
        ("potential_energy".into(), col(&|d| d.potential_j)),
        ("total_energy".into(), col(&|d| d.total_j())),
        ("momentum_cm_x".into(), col(&|d| d.momentum_cm[0])),
        ("momentum_cm_y".into(), col(&|d| d.momentum_cm[1])),
        ("momentum_cm_z".into(), col(&|d| d.momentum_cm[2])),
    ]
}

/// Writes the runs' CSV files and the figure SVG; returns the summary JSON.
pub fn write_runs(
    sys: &System,
    runs: &[freerotor::reference::runs::ModelRun],
    out: &Path,
    stem: &str,
    title: &str,
) -> Result<serde_json::Value> {
    for r in runs {
        ensure_finite(
            &format!("{} run", r.model),
            [
                ("whirl_frequency_rad_s", r.whirl_rad_s),
                ("peak_to_peak_phi_x1_rad", r.ptp_phi_x1_rad),
            ]
            .into_iter()
            .chain(r.energy_drift.map(|x| ("energy_plus_work_drift_rel", x)))
            .chain(r.momentum_drift.map(|x| ("momentum_drift_rel", x))),
        )?;
    }
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let names = sys.state_names();
    let mut files = Vec::new();
    let mut batch = AtomicBatch::new();
    let svg = out.join(format!("{stem}.svg"));
    // the figure drawn while the tables are written
    batch.write_beside(
        &svg,
        || svg_text(title, &figures::panels(sys, runs), 2),
        |b| {
            for r in runs {
                let p = out.join(format!("{stem}_{}.csv", r.model));
                let diag = diag_columns(sys, r.kind.diagnostics_formulation(), r);
                stage_trajectory_csv(b, &p, &r.traj, &names, &diag)?;
                files.push(p.display().to_string());
            }
            Ok::<_, anyhow::Error>(())
        },
    )?;
    commit(batch)?;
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

/// Commits the files of `batch` (synced and renamed together, each folder synced once).
fn commit(batch: AtomicBatch) -> Result<()> {
    batch
        .commit()
        .map_err(|(p, e)| anyhow::Error::new(e).context(format!("writing {}", p.display())))
}

/// Prints the summary of [`write_runs`].
pub fn print_runs(v: &serde_json::Value, format: Format) -> Result<()> {
    let runs = v["runs"].as_array().map(Vec::as_slice).unwrap_or(&[]);
    match format {
        Format::Json => println!("{}", serde_json::to_string_pretty(v)?),
        Format::Csv => {
            let mut c = CsvText::with_capacity(256 * (runs.len() + 1));
            c.record([
                "model",
                "whirl_frequency_rad_s",
                "peak_to_peak_phi_x1_rad",
                "energy_plus_work_drift_rel",
                "momentum_drift_rel",
                "rhs_evaluations",
            ])?;
            for r in runs {
                c.field(r["model"].as_str().unwrap_or(""))?;
                for k in [
                    "whirl_frequency_rad_s",
                    "peak_to_peak_phi_x1_rad",
                    "energy_plus_work_drift_rel",
                    "momentum_drift_rel",
                    "rhs_evaluations",
                ] {
                    c.fmt(format_args!("{}", r[k]))?;
                }
                c.end()?;
            }
            print_csv(c)?;
        }
        Format::Text => {
            if let Some(n) = v.get("paper") {
                println!("paper: {}", n.as_str().unwrap_or(""));
            }
            println!(
                "{:<28} {:>16} {:>16} {:>18} {:>16} {:>10}",
                "model",
                "whirl [rad/s]",
                "p-p phi_x1 [rad]",
                "(T+U+W) drift",
                "|H| drift",
                "rhs evals"
            );
            for r in runs {
                let f = |x: &serde_json::Value| {
                    x.as_f64()
                        .map(|v| format!("{v:.3e}"))
                        .unwrap_or_else(|| "-".into())
                };
                println!(
                    "{:<28} {:>16.3} {:>16.4} {:>18} {:>16} {:>10}",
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
            let csv: Vec<&str> = v["csv"]
                .as_array()
                .map(|a| a.iter().filter_map(|x| x.as_str()).collect())
                .unwrap_or_default();
            println!(
                "wrote {} and {}",
                v["svg"].as_str().unwrap_or(""),
                csv.join(", ")
            );
        }
    }
    Ok(())
}

/// A system of bodies, open loop.
fn bodies(
    cfg: &Config,
    sys: &System,
    model: Equations,
    sets: &[String],
    out: &Path,
    (format, budget): (Format, &Budget),
    tm: &mut Timings,
) -> Result<()> {
    let mut y0 = cfg
        .initial_state
        .clone()
        .unwrap_or_else(|| vec![0.0; sys.state_len()]);
    apply_sets(sys, &mut y0, sets)?;
    budget.check_run(
        cfg.sim.duration_s,
        cfg.sim.sample_dt_s,
        y0.len(),
        sys.fastest_rate_rad_s(&y0),
        &[],
    )?;
    for (i, b) in sys.bodies.iter().enumerate() {
        if y0[6 * i + 4].abs() >= cfg.phi_y_limit_rad {
            bail!(
                "initial phi_y of body `{}` is at or beyond the singularity guard ({:.1} deg)",
                b.name,
                cfg.phi_y_limit_rad.to_degrees()
            );
        }
    }
    tm.lap("building");
    let run =
        freerotor::reference::runs::run_models(sys, &y0, &cfg.sim, cfg.phi_y_limit_rad, &[model])?
            .pop()
            .context("no run")?;
    tm.lap("run");
    let stopped = run.traj.stopped.clone();
    let v = write_runs(
        sys,
        std::slice::from_ref(&run),
        out,
        "trajectory",
        &format!("{} ({})", cfg.title, model.name()),
    )?;
    print_runs(&v, format)?;
    tm.lap("writing");
    if let Some((t, msg)) = stopped {
        bail!("run stopped at t = {t} s: {msg}; the samples up to then are written");
    }
    Ok(())
}

/// A configuration with `[control]` or `[spin_up]`: the closed loop (nonlinear or
/// semi-linearized plant; the spin torque an input of it, after the controllers), with
/// `compare` beside the same run open loop (without controllers, with the spin torque).
#[allow(clippy::too_many_arguments)]
fn closed(
    cfg: &Config,
    sys: &System,
    spec: Option<&ControlSpec>,
    model: Equations,
    sets: &[String],
    out: &Path,
    (format, compare): (Format, bool),
    budget: &Budget,
    tm: &mut Timings,
) -> Result<()> {
    let form = plant_formulation(model, "a closed loop")?;
    let model = model.name();
    let mut y0 = cfg
        .initial_state
        .clone()
        .unwrap_or_else(|| vec![0.0; sys.state_len()]);
    apply_sets(sys, &mut y0, sets)?;
    // without [control] (or with it disabled): a loop of the spin torque alone
    let control = spec;
    let none = ControlSpec::new(freerotor::model::body::BodyId::from_index(0));
    let spec = spec.unwrap_or(&none);
    let rates: Vec<f64> = spec
        .attitude
        .iter()
        .map(|a| a.rate_hz)
        .chain(spec.dampers.iter().map(|d| d.rate_hz))
        .chain(cfg.spin_up.iter().map(|s| s.rate_hz))
        .collect();
    budget.check_run(
        cfg.sim.duration_s,
        cfg.sim.sample_dt_s,
        // the closed (and the open) loop, and the commands
        (1 + compare as usize) * y0.len() + 3 * rates.len(),
        // a spin-up runs at its top speed at the end: nutation up to twice it
        cfg.spin_up
            .as_ref()
            .map_or(0.0, |s| {
                let w0 = y0[sys.n_dof() + 6 * s.speed_body().index() + 5];
                2.0 * s.speed_bound_rad_s(sys, w0, cfg.sim.duration_s)
            })
            .max(sys.fastest_rate_rad_s(&y0)),
        &rates,
    )?;
    let opts = cfg.loop_options(form);
    let spin_channel = || {
        cfg.spin_up
            .as_ref()
            .map(|s| spin_up::channel(s, sys))
            .transpose()
    };
    tm.lap("building");
    // a spin-up by the one runner the studies call too; else the controllers' loop
    let (closed, spun) = match &cfg.spin_up {
        Some(s) => {
            let r = spin_up::run(sys, &y0, control, s, &opts)?;
            (r.result, Some((r.history, r.summary)))
        }
        None => (run_channels(sys, &y0, &mut channels(spec)?, &opts)?, None),
    };
    let open = if compare {
        let mut inputs: Vec<_> = spin_channel()?.into_iter().collect();
        Some(run_channels(sys, &y0, &mut inputs, &opts)?)
    } else {
        None
    };
    tm.lap("run");
    let watch = spin_up::Watch::of(sys, control);
    let (carrier, other) = watch.pair.unwrap_or((watch.carrier, watch.carrier));
    if let Some((_, s)) = &spun {
        ensure_finite(
            &format!("{model} spin-up"),
            s.numbers().iter().map(|(k, v)| (k.as_str(), *v)),
        )?;
    }
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    freerotor::output::closed_loop::write_outputs(
        out,
        "closed_loop",
        sys,
        &closed,
        open.as_ref(),
        (carrier.index(), other.index()),
        spun.as_ref()
            .map(|(history, summary)| freerotor::output::spin_up::SpinUpFiles { history, summary }),
    )?;
    let amp = |r: &ClosedLoopResult| {
        let a = relative_lateral_amplitude(sys, &r.traj, spec.carrier.index(), other.index());
        (
            a.first().copied().unwrap_or(0.0),
            a.last().copied().unwrap_or(0.0),
        )
    };
    let (open_amp, (c0, c1)) = (open.as_ref().map(amp), amp(&closed));
    ensure_finite(
        &format!("{model} closed-loop run"),
        [
            (
                "relative_whirl_open_loop_m",
                open_amp.map_or(0.0, |(o0, o1)| o0.max(o1)),
            ),
            ("relative_whirl_closed_loop_m", c0.max(c1)),
        ],
    )?;
    let mut solve: Vec<f64> = closed
        .qp_solve_s
        .iter()
        .flatten()
        .copied()
        .filter(|x| x.is_finite())
        .collect();
    let shortcut_steps = closed
        .qp_status
        .iter()
        .flatten()
        .filter(|c| **c == Some(QpStatus::Unconstrained))
        .count();
    solve.sort_by(f64::total_cmp);
    let (median, p99) = (percentile(&solve, 0.5), percentile(&solve, 0.99));
    let v = json!({
        "model": model,
        "relative_whirl_open_loop_m": open_amp.map(|(o0, o1)| [o0, o1]),
        "relative_whirl_closed_loop_m": [c0, c1],
        "qp_steps": solve.len(),
        "qp_shortcut_steps": shortcut_steps,
        "qp_clarabel_steps": solve.len() - shortcut_steps,
        "qp_fallbacks": closed.fallback_counts,
        "qp_step_time_median_s": median,
        "qp_step_time_p99_s": p99,
        "rhs_evaluations_closed": closed.n_eval,
        "csv": out.join("closed_loop.csv").display().to_string(),
        "svg": out.join("closed_loop.svg").display().to_string(),
        "stopped": closed.stopped.as_ref().map(|s| s.1.clone()),
    });
    let mut v = v;
    if let Some((_, s)) = &spun {
        v["spin_up"] = serde_json::to_value(s)?;
        v["spin_up_json"] = json!(out.join("spin_up.json").display().to_string());
    }
    match format {
        Format::Json => println!("{}", serde_json::to_string_pretty(&v)?),
        Format::Csv => print_key_value_csv(&v)?,
        Format::Text => {
            println!("closed loop ({model} plant), {} s:", cfg.sim.duration_s);
            if let Some((_, s)) = &spun {
                print_spin_up(s, &out.join("spin_up.json"));
            }
            if let Some((o0, o1)) = open_amp {
                println!("  relative whirl amplitude, open loop:   {o0:.3e} m -> {o1:.3e} m");
            }
            println!("  relative whirl amplitude, closed loop: {c0:.3e} m -> {c1:.3e} m");
            println!(
                "  QP: {} steps ({} by Clarabel, {} by the exact shortcut), step time median \
                 {:.1} us, p99 {:.1} us, fallbacks {:?}",
                solve.len(),
                solve.len() - shortcut_steps,
                shortcut_steps,
                median * 1e6,
                p99 * 1e6,
                closed.fallback_counts
            );
            println!(
                "  wrote {} and {}",
                v["csv"].as_str().unwrap_or(""),
                v["svg"].as_str().unwrap_or("")
            );
        }
    }
    tm.lap("writing");
    if let Some((t, msg)) = &closed.stopped {
        bail!("closed-loop run stopped at t = {t} s: {msg}");
    }
    Ok(())
}

/// The spin-up's summary lines: speeds, stop, critical crossings, and each peak with the time
/// and the spin speed at which it happened.
fn print_spin_up(s: &spin_up::SpinUpSummary, json: &Path) {
    println!(
        "  spin-up of {}: {:.3} -> {:.3} rad/s (max {:.3}), angular impulse {:.6e} N m s",
        s.speed_body,
        s.initial_speed_rad_s,
        s.final_speed_rad_s,
        s.max_speed_rad_s,
        s.angular_impulse_n_m_s
    );
    match (s.stop_at_rad_s, s.reached_at_s) {
        (Some(w), Some(t)) => println!("    torque off at {w} rad/s, reached at t = {t:.4} s"),
        (Some(w), None) => println!("    torque off at {w} rad/s: NOT reached within the run"),
        _ => {}
    }
    if let Some(why) = &s.critical_speeds_unavailable {
        println!("    critical speeds unknown: {why}");
    }
    for c in &s.critical_crossings {
        match c.t_s {
            Some(t) => println!(
                "    critical speed {:.3} rad/s crossed at t = {t:.4} s",
                c.critical_speed_rad_s
            ),
            None => println!(
                "    critical speed {:.3} rad/s not reached",
                c.critical_speed_rad_s
            ),
        }
    }
    let line = |what: &str, unit: &str, p: &Option<spin_up::Peak>| {
        if let Some(p) = p {
            println!(
                "    max {what:<34} {:.4e} {unit:<3} at t = {:.4} s, {:.3} rad/s",
                p.value, p.t_s, p.speed_rad_s
            );
        }
    };
    line("relative lateral whirl", "m", &s.relative_lateral_m);
    line("relative tilt", "rad", &s.relative_tilt_rad);
    line("carrier tilt", "rad", &s.carrier_tilt_rad);
    line(
        "pointing error of the spin axis",
        "rad",
        &s.pointing_error_rad,
    );
    for p in s.force_norm_n.iter().chain(&s.actuator_n) {
        line(&format!("force {}", p.name), "N", &Some(p.peak));
    }
    println!("    wrote {}", json.display());
}
