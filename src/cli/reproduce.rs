//! `freerotor reproduce`: a table or figure of the paper beside the printed values.

use crate::common::Format;
use crate::simulate::{fixed_panels, print_runs, run_fixed, write_runs};

use anyhow::{Context, Result};
use clap::{Args, ValueEnum};
use freerotor::config::{Config, Start};
use freerotor::model::system::{Equations, Formulation};
use freerotor::output::files::{rows_csv, rows_text, trajectory_csv, write_atomic, Row};
use freerotor::output::plot::write_svg;
use freerotor::reference::fixed_rotor::FixedRotor;
use freerotor::reproduce::{self, figures, Checked};
use serde_json::json;
use std::path::{Path, PathBuf};

/// Reproduces a table or figure of the paper beside the printed values.
#[derive(Args)]
pub struct ReproduceArgs {
    /// What to reproduce
    #[arg(value_enum)]
    what: Target,
    /// Output folder for figures (SVG + CSV)
    #[arg(long, value_name = "DIR", default_value = "out")]
    out: PathBuf,
    /// Output format
    #[arg(long, value_enum, default_value_t = Format::Text)]
    format: Format,
    /// Figures 4-9: also run eqs. (16)-(24) exactly as printed (misprints kept), beside the
    /// nonlinear, semi-linear (freerotor's), semi-linear-paper (eqs. 16-24 corrected) and
    /// linear models
    #[arg(long)]
    as_printed: bool,
    /// Interval of the samples written to the figures' CSV and SVG files, s (a multiple of the
    /// integration's output interval, 2e-5 s for Figure 2 and 1e-5 s for Figures 4-9; the
    /// metrics are always computed on every sample). Default: 2e-4 s for Figure 2 (~31 samples
    /// per whirl period at 1000 rad/s, ~5 MB of CSV), 1e-4 s for Figures 4-9 (~2 MB). 0 writes
    /// every sample.
    #[arg(long, value_name = "S")]
    sample_dt: Option<f64>,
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
    /// Figure 4: case 1, nonlinear, both semi-linearized, linear
    Fig4,
    /// Figure 5: case 2, nonlinear, both semi-linearized, linear
    Fig5,
    /// Figure 6: case 2, initial conditions divided by 10
    Fig6,
    /// Figure 7: case 3, nonlinear, both semi-linearized, linear
    Fig7,
    /// Figure 8: case 4, nonlinear, both semi-linearized, linear
    Fig8,
    /// Figure 9: case 2 at large amplitude
    Fig9,
}

/// Runs `freerotor reproduce`.
pub fn run(a: ReproduceArgs) -> Result<i32> {
    let (out, format) = (&a.out, a.format);
    match a.what {
        Target::Table1 => {
            let rows = reproduce::table1(&reproduce::table1_options())?;
            print_rows(&rows, format)?;
        }
        Target::Fig2 => fig2(out, format, stride(a.sample_dt, 2e-4, 2e-5)?)?,
        Target::Table3 => tables(3, format)?,
        Target::Table4 => tables(4, format)?,
        fig => {
            // figures 4-9, by the name they have on the command line (`fig4` …)
            let name = fig.to_possible_value().map(|v| v.get_name().to_string());
            let name = name.unwrap_or_default();
            let every = stride(a.sample_dt, 1e-4, 1e-5)?;
            figure(&name, out, format, a.as_printed, every)?
        }
    }
    Ok(0)
}

/// The stride of the written samples: `sample_dt` (or `default`) over the integration's output
/// interval `native`; an error names `--sample-dt` if it is not a multiple of it.
fn stride(sample_dt: Option<f64>, default: f64, native: f64) -> Result<usize> {
    let dt = sample_dt.unwrap_or(default);
    if dt == 0.0 {
        return Ok(1);
    }
    let k = (dt / native).round();
    if !(dt.is_finite() && dt > 0.0 && k >= 1.0 && (k * native - dt).abs() <= 1e-9 * dt && k <= 1e6)
    {
        anyhow::bail!(
            "--sample-dt {dt}: must be 0 (every sample) or a multiple of the figure's output interval {native} s, at most {} s",
            1e6 * native
        );
    }
    Ok(k as usize)
}

fn print_rows(rows: &[Row], format: Format) -> Result<()> {
    match format {
        Format::Text => print!("{}", rows_text(rows)),
        Format::Json => println!("{}", serde_json::to_string_pretty(rows)?),
        Format::Csv => print!("{}", rows_csv(rows)?),
    }
    Ok(())
}

fn fig2(out: &Path, format: Format, stride: usize) -> Result<()> {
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
        spin_up: None,
    };
    let nl = run_fixed(&cfg, &r, Equations::Formulation(Formulation::Nonlinear))?;
    let lin = run_fixed(&cfg, &r, Equations::LinearDrag)?;
    // the amplitude ratio from every sample; the files at the written interval
    let zr = nl.y.iter().map(|y| y[2].abs()).fold(0.0, f64::max)
        / nl.y.iter().map(|y| y[0].hypot(y[1])).fold(0.0, f64::max);
    let (nl, lin) = (nl.every(stride), lin.every(stride));
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let svg = out.join("fig2.svg");
    write_svg(
        &svg,
        "Figure 2: fixed rotor, eps = 1 mm, from 1000 rad/s (solid: nonlinear, dashed: linear + drag)",
        &fixed_panels(&[("nonlinear", &nl), ("linear + drag (eq. 3)", &lin)]),
        2,
    )
    .with_context(|| format!("writing {}", svg.display()))?;
    let names = r.system().state_names();
    for (name, traj) in [("fig2_nonlinear.csv", &nl), ("fig2_linear.csv", &lin)] {
        let p = out.join(name);
        write_atomic(&p, trajectory_csv(traj, &names, &[])?.as_bytes())
            .with_context(|| format!("writing {}", p.display()))?;
    }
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

/// `freerotor reproduce fig4` … `fig9`.
fn figure(name: &str, out: &Path, format: Format, as_printed: bool, stride: usize) -> Result<()> {
    let spec = figures::spec(name)?;
    let mut models = figures::DEFAULT_MODELS.to_vec();
    if as_printed {
        models.insert(3, Equations::SemiLinearPaperAsPrinted);
    }
    let mut runs = figures::run_figure(&spec, &figures::figure_options(), &models)?;
    // the metrics were taken on every sample; the files at the written interval
    for r in &mut runs {
        r.traj = r.traj.every(stride);
    }
    let sys = freerotor::reference::twin::paper_case(spec.case);
    let title = format!(
        "Figure {}: case {} (solid: nonlinear; dashed: semi-linear = freerotor's, \
         semi-linear-paper = the paper's eqs. 16-24, linear)",
        &name[3..],
        spec.case
    );
    let mut v = write_runs(&sys, &runs, out, name, &title)?;
    v["paper"] = json!(spec.paper_note);
    print_runs(&v, format)
}

/// `freerotor reproduce table3` / `table4`.
fn tables(which: u8, format: Format) -> Result<()> {
    let (t3, t4) = reproduce::tables34()?;
    let rows: &[Checked] = if which == 3 { &t3 } else { &t4 };
    match format {
        Format::Json => {
            let r: Vec<_> = rows.iter().map(|c| &c.row).collect();
            println!("{}", serde_json::to_string_pretty(&r)?)
        }
        Format::Csv => {
            let r: Vec<_> = rows.iter().map(|c| c.row.clone()).collect();
            print!("{}", rows_csv(&r)?);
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
