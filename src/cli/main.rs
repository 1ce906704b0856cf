//! The `freerotor` command line.

use anyhow::{bail, Context, Result};
use clap::{Parser, Subcommand, ValueEnum};
use freerotor::config::{self, Config, Start};
use freerotor::model::system::{Formulation, Model};
use freerotor::numerics::integrate::{integrate, Trajectory};
use freerotor::output::files::{rows_csv, rows_text, trajectory_csv, write_atomic};
use freerotor::output::plot::{write_svg, Panel, Series};
use freerotor::reference::fixed_rotor::{FixedRotor, LinearFixedRotor};
use freerotor::reproduce;
use serde_json::json;
use std::path::{Path, PathBuf};

mod free_cmd;
mod report_cmd;
mod ros_cmd;

#[derive(Parser)]
#[command(
    name = "freerotor",
    version,
    about = "Attitude-vibration coupling of spinning spacecraft and rotors",
    long_about = "freerotor simulates and analyses rigid rotors joined by springs and dampers, fixed \
(on bearings) or free (spacecraft), in nonlinear, semi-linearized and linearized form, after \
Genta, Delprete & Busa, 'Some considerations on the basic assumptions in rotordynamics'.\n\n\
Units are SI throughout (m, kg, s, rad); speeds may be given in rpm where marked.",
    after_help = "Examples:\n  \
freerotor reproduce table1                 Table 1 of the paper, side by side\n  \
freerotor modes config/fixed_rotor.toml --speed 0 --speed 1000\n  \
freerotor simulate config/fixed_rotor.toml --model nonlinear --out out/fixed\n  \
freerotor reproduce fig2 --out out/fig2     Figure 2 as SVG + CSV\n  \
freerotor simulate config/closed_loop_case2.toml --out out/cl2   active damper: whirl open vs closed loop\n  \
freerotor report config/twin_case2_sweep.study.toml --out out/sweep   batch stability report\n  \
freerotor ros config/closed_loop_case2.toml --check    the plant as a ROS 2 node (dry run)"
)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Clone, Copy, ValueEnum, PartialEq, Eq)]
pub(crate) enum Format {
    Text,
    Json,
    Csv,
}

#[derive(Clone, Copy, ValueEnum, PartialEq, Eq)]
enum ModelArg {
    /// Appendix A in full (eq. 1 with the exact element forces)
    Nonlinear,
    /// Nonlinear body motion, elements linear in the relative coordinates (bodies only)
    SemiLinear,
    /// Small motion about steady spin, constant spin (eq. 2 for the fixed rotor)
    Linear,
    /// Eq. (2) with the rotordynamic drag of eq. (3): the spin decays (fixed rotor only)
    LinearDrag,
}

#[derive(Subcommand)]
enum Cmd {
    /// Natural frequencies at standstill, whirl speeds at given spin speeds, critical speeds.
    ///
    /// Whirl speeds are printed as the paper writes them, lambda = frequency + i*decay rate
    /// (motion ~ exp(i lambda t); a negative decay rate grows). Positive frequencies are forward
    /// whirl (same sense as the spin).
    Modes {
        /// Configuration file (TOML), e.g. config/fixed_rotor.toml
        config: PathBuf,
        /// Spin speed in rad/s (repeatable)
        #[arg(long = "speed", value_name = "RAD_S")]
        speeds: Vec<f64>,
        /// Spin speed in rpm (repeatable)
        #[arg(long = "speed-rpm", value_name = "RPM")]
        speeds_rpm: Vec<f64>,
        /// Output format
        #[arg(long, value_enum, default_value_t = Format::Text)]
        format: Format,
    },
    /// Runs a free-rotor configuration as a ROS 2 node: state out, commands in.
    ///
    /// Publishes per body sensor_msgs/Imu (<body>/imu) and nav_msgs/Odometry (<body>/odom),
    /// sensor_msgs/JointState with the relative coordinates of connected bodies (joint_states)
    /// and with the generalized state (state), rosgraph_msgs/Clock (/clock) and
    /// diagnostic_msgs/DiagnosticArray (/diagnostics). With --external, takes the attitude
    /// controller's wrench (geometry_msgs/WrenchStamped on cmd/wrench) and each damper's
    /// actuator forces (std_msgs/Float64MultiArray on cmd/<damper>) from outside, in place of
    /// the built-in controllers. Honours ROS_DOMAIN_ID, ROS_LOCALHOST_ONLY=1 and
    /// ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST. Writes trajectory.csv and summary.json into
    /// --out. See docs/ros2.md and launch_free/README.md.
    #[command(after_help = "Examples:\n  \
freerotor ros config/closed_loop_case2.toml --check          the plan: topics, QoS, controllers\n  \
freerotor ros config/closed_loop_case2.toml --external all & freerotor-controller config/closed_loop_case2.toml\n  \
freerotor ros config/twin_case2.toml --mode realtime --rate 500 --duration inf\n\n\
DDS discovery uses UDP multicast: on shared machines run inside an isolated network namespace.")]
    Ros {
        /// Configuration file (TOML) with [[body]] tables, optionally [control]
        config: PathBuf,
        /// Plant equations
        #[arg(long, value_enum, default_value_t = ModelArg::Nonlinear)]
        model: ModelArg,
        #[command(flatten)]
        args: freerotor::ros::RosArgs,
    },
    /// Integrates a configuration in time; writes a CSV time history and SVG plots.
    ///
    /// CSV columns: t, then <body>.<coordinate> for X, Y, Z, phi_x, phi_y, theta, their rates
    /// <body>.<coordinate>_dot (SI units), dissipated_work, and energies.
    Simulate {
        /// Configuration file (TOML)
        config: PathBuf,
        /// Which equations to integrate
        #[arg(long, value_enum, default_value_t = ModelArg::Nonlinear)]
        model: ModelArg,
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
        /// Output folder (created); default out/<config name>
        #[arg(long, value_name = "DIR")]
        out: Option<PathBuf>,
        /// Summary format on standard output
        #[arg(long, value_enum, default_value_t = Format::Text)]
        format: Format,
    },
    /// Batch stability-margin report of a study (default: the built-in study of the paper's
    /// four free rotors, 0-2000 rad/s).
    ///
    /// Writes report.json, modes.csv (one row per point, speed and mode branch) and a
    /// self-contained index.html (Campbell diagrams, decay rates with the unstable region
    /// shaded and the thresholds marked, a stability map for two swept parameters, and the
    /// margins against the requirements) into the output folder. Each analysed point is saved
    /// at once under points/: a study started again skips finished points. Exit status 3 when a
    /// required margin fails, so pipelines can gate on it.
    #[command(args_conflicts_with_subcommands = true)]
    Report {
        #[command(subcommand)]
        merge: Option<ReportSub>,
        /// Study file (config/*.study.toml); omit for the built-in default study
        study: Option<PathBuf>,
        /// Output folder; default out/<study name>
        #[arg(long, value_name = "DIR")]
        out: Option<PathBuf>,
        /// Compute only every N-th point starting at K (1-based), e.g. --shard 1/2
        #[arg(long, value_name = "K/N")]
        shard: Option<String>,
        /// Summary format on standard output
        #[arg(long, value_enum, default_value_t = Format::Text)]
        format: Format,
    },
    /// Reproduces a table or figure of the paper beside the printed values.
    Reproduce {
        /// What to reproduce
        #[arg(value_enum)]
        what: Target,
        /// Output folder for figures (SVG + CSV)
        #[arg(long, value_name = "DIR", default_value = "out")]
        out: PathBuf,
        /// Output format
        #[arg(long, value_enum, default_value_t = Format::Text)]
        format: Format,
    },
}

#[derive(Subcommand)]
enum ReportSub {
    /// Joins the folders of shards (`--shard K/N` runs) into one report.
    Merge {
        /// Shard output folders
        dirs: Vec<PathBuf>,
        /// Folder of the joined report
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
        /// Summary format on standard output
        #[arg(long, value_enum, default_value_t = Format::Text)]
        format: Format,
    },
}

#[derive(Clone, Copy, ValueEnum, PartialEq, Eq)]
enum Target {
    /// Table 1: fixed rotor, orbit radius, speed loss in 1 s, axial amplitude
    Table1,
    /// Figure 2: fixed rotor, eps = 1 mm from 1000 rad/s, nonlinear vs linear
    Fig2,
    /// Table 3: twin-body free rotors, translational modes
    Table3,
    /// Table 4: twin-body free rotors, rotational modes
    Table4,
    /// Figure 4: case 1, three models
    Fig4,
    /// Figure 5: case 2, three models
    Fig5,
    /// Figure 6: case 2, initial conditions divided by 10
    Fig6,
    /// Figure 7: case 3, three models
    Fig7,
    /// Figure 8: case 4, three models
    Fig8,
    /// Figure 9: case 2 at large amplitude
    Fig9,
}

fn main() {
    // like other Unix tools, end quietly when the reader of stdout goes away (`| head`)
    // instead of panicking on the broken pipe
    #[cfg(unix)]
    // SAFETY: restoring the default action of one signal before any thread starts.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    let cli = Cli::parse();
    if let Cmd::Report {
        merge,
        study,
        out,
        shard,
        format,
    } = &cli.cmd
    {
        let r = match merge {
            Some(ReportSub::Merge { dirs, out, format }) => report_cmd::merge(dirs, out, *format),
            None => report_cmd::report(study.as_deref(), out.clone(), shard.as_deref(), *format),
        };
        match r {
            Ok(code) => std::process::exit(code),
            Err(e) => {
                eprintln!("error: {e}");
                std::process::exit(2);
            }
        }
    }
    if let Err(e) = run(cli) {
        let head = e.to_string();
        eprintln!("error: {head}");
        for cause in e.chain().skip(1) {
            let c = cause.to_string();
            if !head.contains(&c) {
                eprintln!("  caused by: {c}");
            }
        }
        std::process::exit(2);
    }
}

fn run(cli: Cli) -> Result<()> {
    match cli.cmd {
        Cmd::Modes {
            config,
            speeds,
            speeds_rpm,
            format,
        } => {
            let cfg = config::load(&config)?;
            let mut w: Vec<f64> = speeds;
            w.extend(speeds_rpm.iter().map(|r| r * std::f64::consts::PI / 30.0));
            for s in &w {
                if !s.is_finite() {
                    bail!("--speed {s}: not a finite number (allowed: finite spin speeds)");
                }
            }
            if let Some(sys) = &cfg.system {
                return free_cmd::modes(sys, &w, format);
            }
            modes(&cfg, &w, format)
        }
        Cmd::Ros {
            config,
            model,
            args,
        } => {
            let m = match model {
                ModelArg::Nonlinear => "nonlinear",
                ModelArg::SemiLinear => "semi-linear",
                ModelArg::Linear | ModelArg::LinearDrag => {
                    bail!("--model: the ROS 2 plant runs the nonlinear or semi-linear model")
                }
            };
            ros_cmd::ros(&config, m, &args)
        }
        Cmd::Simulate {
            config,
            model,
            duration,
            sample_dt,
            eccentricity,
            speed,
            speed_rpm,
            sets,
            out,
            format,
        } => {
            let mut cfg = config::load(&config)?;
            if let Some(d) = duration {
                positive("--duration", d)?;
                cfg.sim.duration_s = d;
            }
            if let Some(d) = sample_dt {
                positive("--sample-dt", d)?;
                cfg.sim.sample_dt_s = d;
            }
            if let (Some(e), Some(r)) = (eccentricity, cfg.fixed_rotor.as_mut()) {
                if !(e.is_finite() && e >= 0.0 && e < r.a_m.min(r.b_m)) {
                    bail!("--eccentricity {e}: allowed 0 <= eccentricity < min(a_m, b_m)");
                }
                r.eccentricity_m = e;
            }
            if let Some(s) = speed.or(speed_rpm.map(|r| r * std::f64::consts::PI / 30.0)) {
                if !(s.is_finite() && s >= 0.0) {
                    bail!("--speed {s}: allowed finite speeds >= 0");
                }
                cfg.speed_rad_s = s;
            }
            let out = out
                .unwrap_or_else(|| Path::new("out").join(config.file_stem().unwrap_or_default()));
            if let Some(sys) = cfg.system.clone() {
                if eccentricity.is_some() || speed.is_some() || speed_rpm.is_some() {
                    bail!("--eccentricity/--speed apply to [fixed_rotor] files; use --set BODY.theta_dot=... for systems of bodies");
                }
                let m = match model {
                    ModelArg::Nonlinear => "nonlinear",
                    ModelArg::SemiLinear => "semi-linear",
                    ModelArg::Linear => "linear",
                    ModelArg::LinearDrag => {
                        bail!("--model linear-drag applies to the fixed rotor only")
                    }
                };
                if let (_, Some(spec)) = freerotor::config::control::load_with_control(&config)? {
                    if spec.enabled {
                        return free_cmd::simulate_closed(
                            &cfg, &sys, &spec, m, &sets, &out, format,
                        );
                    }
                }
                return free_cmd::simulate(&cfg, &sys, m, &sets, &out, format);
            }
            if !sets.is_empty() {
                bail!("--set applies to systems of bodies; for [fixed_rotor] files use --eccentricity and --speed");
            }
            simulate(&cfg, model, &out, format)
        }
        Cmd::Report { .. } => unreachable!("handled in main"),
        Cmd::Reproduce { what, out, format } => match what {
            Target::Table1 => {
                let rows = reproduce::table1(&reproduce::table1_options())?;
                print_rows(&rows, format)
            }
            Target::Fig2 => fig2(&out, format),
            Target::Table3 => free_cmd::tables(3, format),
            Target::Table4 => free_cmd::tables(4, format),
            Target::Fig4 => free_cmd::figure("fig4", &out, format),
            Target::Fig5 => free_cmd::figure("fig5", &out, format),
            Target::Fig6 => free_cmd::figure("fig6", &out, format),
            Target::Fig7 => free_cmd::figure("fig7", &out, format),
            Target::Fig8 => free_cmd::figure("fig8", &out, format),
            Target::Fig9 => free_cmd::figure("fig9", &out, format),
        },
    }
}

fn positive(flag: &str, v: f64) -> Result<()> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        bail!("{flag} {v}: must be a finite number > 0")
    }
}

fn print_rows(rows: &[freerotor::output::files::Row], format: Format) -> Result<()> {
    match format {
        Format::Text => print!("{}", rows_text(rows)),
        Format::Json => println!("{}", serde_json::to_string_pretty(rows)?),
        Format::Csv => print!("{}", rows_csv(rows)),
    }
    Ok(())
}

fn direction(l: f64) -> &'static str {
    if l > 0.0 {
        "forward"
    } else {
        "backward"
    }
}

fn modes(cfg: &Config, speeds: &[f64], format: Format) -> Result<()> {
    let Some(r) = &cfg.fixed_rotor else {
        bail!("no system to analyse")
    };
    let (lat, axial) = r.standstill_frequencies();
    let crit = r.critical_speeds();
    let def = "undamped critical speed: spin speed at which the forward whirl speed of the \
               linearized (eq. 2) lateral model equals the spin speed";
    let mut table = Vec::new();
    for &w in speeds {
        for (i, l) in r.whirl_speeds(w).iter().enumerate() {
            let zeta = l.im / l.norm();
            table.push((w, i, l.re, l.im, direction(l.re), zeta));
        }
        let zd = 2.0 * r.stiffness_n_m;
        let wn = (zd / r.mass_kg).sqrt();
        let zeta = 2.0 * r.damping_n_s_m / (2.0 * r.mass_kg * wn);
        table.push((
            w,
            4,
            wn * (1.0 - zeta * zeta).sqrt(),
            zeta * wn,
            "axial",
            zeta,
        ));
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
                println!(
                    "  {c:10.4} rad/s  ({:.1} rpm)",
                    c * 30.0 / std::f64::consts::PI
                );
            }
            for &w in speeds {
                println!("whirl speeds at {w} rad/s (lambda = frequency + i decay rate):");
                for row in table.iter().filter(|t| t.0 == w) {
                    println!(
                        "  {:>8}: {:12.4} {:+12.4}i  1/s   zeta = {:.5}",
                        row.4, row.2, row.3, row.5
                    );
                }
            }
        }
        Format::Json => {
            let sp: Vec<_> = speeds
                .iter()
                .map(|&w| {
                    json!({"speed_rad_s": w, "modes": table.iter().filter(|t| t.0 == w).map(|t| json!({
                        "frequency_rad_s": t.2, "decay_rate_1_s": t.3, "kind": t.4, "damping_ratio": t.5
                    })).collect::<Vec<_>>()})
                })
                .collect();
            println!(
                "{}",
                serde_json::to_string_pretty(&json!({
                    "standstill": {"lateral_rad_s": lat, "axial_rad_s": axial},
                    "critical_speeds_rad_s": crit,
                    "critical_speed_definition": def,
                    "speeds": sp,
                }))?
            );
        }
        Format::Csv => {
            println!("speed_rad_s,mode,frequency_rad_s,decay_rate_1_s,kind,damping_ratio");
            for t in &table {
                println!(
                    "{},{},{:.9e},{:.9e},{},{:.9e}",
                    t.0, t.1, t.2, t.3, t.4, t.5
                );
            }
        }
    }
    Ok(())
}

fn run_fixed(cfg: &Config, r: &FixedRotor, model: ModelArg) -> Result<Trajectory> {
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
        ModelArg::Nonlinear | ModelArg::SemiLinear => {
            let sys = r.system();
            let mut m = Model::new(&sys, Formulation::Nonlinear);
            m.phi_y_limit_rad = cfg.phi_y_limit_rad;
            integrate(&m, 0.0, &y0, &cfg.sim)?
        }
        ModelArg::Linear | ModelArg::LinearDrag => integrate(
            &LinearFixedRotor::new(r.clone(), model == ModelArg::LinearDrag),
            0.0,
            &y0,
            &cfg.sim,
        )?,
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

fn simulate(cfg: &Config, model: ModelArg, out: &Path, format: Format) -> Result<()> {
    let Some(r) = &cfg.fixed_rotor else {
        bail!("no system to simulate")
    };
    let traj = run_fixed(cfg, r, model)?;
    let names = r.system().state_names();
    let extra = energy_columns(r, &traj);
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let csv = out.join("trajectory.csv");
    write_atomic(&csv, trajectory_csv(&traj, &names, &extra).as_bytes())?;
    let label = match model {
        ModelArg::Nonlinear => "nonlinear",
        ModelArg::SemiLinear => "semi-linear",
        ModelArg::Linear => "linear",
        ModelArg::LinearDrag => "linear-drag",
    };
    let svg = out.join("fixed_rotor.svg");
    write_svg(
        &svg,
        &format!("fixed rotor, {label}"),
        &fixed_panels(&[(label, &traj)]),
        2,
    )?;
    let m = reproduce::fixed_metrics(&traj, cfg.speed_rad_s.max(1e-300));
    let e0 = extra[2].1[0] + traj.y[0][12];
    let e1 = extra[2].1.last().copied().unwrap_or(e0) + traj.last()[12];
    let summary = json!({
        "model": label,
        "samples": traj.t.len(),
        "rhs_evaluations": traj.n_eval,
        "orbit_radius_max_m": m.orbit_radius_m,
        "dw_over_w": m.dw_over_w,
        "z_max_m": m.z_max_m,
        "energy_plus_dissipated_work_drift_rel": (e1 - e0) / e0.abs().max(1e-300),
        "stopped": traj.stopped.as_ref().map(|s| s.1.clone()),
        "csv": csv.display().to_string(),
        "svg": svg.display().to_string(),
    });
    match format {
        Format::Json => println!("{}", serde_json::to_string_pretty(&summary)?),
        Format::Csv => {
            println!("key,value");
            for (k, v) in summary.as_object().unwrap() {
                println!("{k},{v}");
            }
        }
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
    if let Some((t, msg)) = &traj.stopped {
        bail!(
            "run stopped at t = {t} s: {msg} (samples up to then are in {})",
            csv.display()
        );
    }
    Ok(())
}

fn fixed_panels(runs: &[(&str, &Trajectory)]) -> Vec<Panel> {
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

fn fig2(out: &Path, format: Format) -> Result<()> {
    let r = FixedRotor::paper(1e-3);
    let cfg = Config {
        title: "Figure 2".into(),
        fixed_rotor: Some(r.clone()),
        speed_rad_s: 1000.0,
        start: Start::Steady,
        sim: freerotor::numerics::integrate::SimOptions {
            duration_s: 2.0,
            sample_dt_s: 2e-5,
            rtol: 1e-10,
            atol: 1e-13,
            ..Default::default()
        },
        phi_y_limit_rad: 85f64.to_radians(),
        rate_atol_scale_1_s: None,
        system: None,
        initial_state: None,
        control: None,
    };
    let nl = run_fixed(&cfg, &r, ModelArg::Nonlinear)?;
    let lin = run_fixed(&cfg, &r, ModelArg::LinearDrag)?;
    std::fs::create_dir_all(out)?;
    let svg = out.join("fig2.svg");
    write_svg(
        &svg,
        "Figure 2: fixed rotor, eps = 1 mm, from 1000 rad/s (solid: nonlinear, dashed: linear + drag)",
        &fixed_panels(&[("nonlinear", &nl), ("linear + drag (eq. 3)", &lin)]),
        2,
    )?;
    let names = r.system().state_names();
    write_atomic(
        &out.join("fig2_nonlinear.csv"),
        trajectory_csv(&nl, &names, &[]).as_bytes(),
    )?;
    write_atomic(
        &out.join("fig2_linear.csv"),
        trajectory_csv(&lin, &names, &[]).as_bytes(),
    )?;
    let zr = nl.y.iter().map(|y| y[2].abs()).fold(0.0, f64::max)
        / nl.y.iter().map(|y| y[0].hypot(y[1])).fold(0.0, f64::max);
    let summary = json!({
        "svg": svg.display().to_string(),
        "final_speed_nonlinear_rad_s": nl.last()[11],
        "final_speed_linear_rad_s": lin.last()[11],
        "axial_over_lateral_amplitude": zr,
    });
    match format {
        Format::Json => println!("{}", serde_json::to_string_pretty(&summary)?),
        _ => {
            println!("wrote {}", svg.display());
            println!(
                "final spin speed: nonlinear {:.3} rad/s, linear+drag {:.3} rad/s",
                nl.last()[11],
                lin.last()[11]
            );
            println!(
                "max axial / max lateral amplitude (nonlinear): {:.3}% (paper: about 0.26%)",
                100.0 * zr
            );
        }
    }
    Ok(())
}
