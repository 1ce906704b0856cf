//! `freerotor report`: batch stability studies, run or sharded and merged.

use crate::common::{print_csv, Format, MemoryLimit, Timings, TimingsFlag};
use anyhow::{bail, Context, Result};
use clap::{Args, Subcommand};
use freerotor::numerics::budget::Budget;
use freerotor::output::files::CsvText;
use freerotor::output::style::{plain, ratio_text, sig, threshold_text};
use freerotor::study::{self, Report, Study};
use std::io::IsTerminal;
use std::path::{Path, PathBuf};

/// Batch stability-margin report of a study (default: the built-in study of the paper's
/// four free rotors, 0-2000 rad/s).
///
/// Writes report.json, modes.csv (one row per point, speed and mode branch) and a
/// self-contained index.html (Campbell diagrams, decay rates with the unstable region
/// shaded and the thresholds marked, a stability map for two swept parameters, and the
/// margins against the requirements) into the output folder. A study with an [uncertainty]
/// table samples its parameters instead of sweeping them: the report gives the probability of
/// meeting each margin with its confidence interval, histograms, the worst samples (each
/// re-runnable from worst/) and the parameters the margins follow (docs/study.md); samples.csv
/// has one row per sample. Each analysed point is saved
/// at once under points/: a study started again skips finished points. Exit status 3 when a
/// required margin fails, so pipelines can gate on it.
#[derive(Args)]
#[command(args_conflicts_with_subcommands = true)]
pub struct ReportArgs {
    #[command(subcommand)]
    merge: Option<ReportSub>,
    /// Study file (config/*.study.toml); omit for the built-in default study
    study: Option<PathBuf>,
    /// Output folder; default out/<study name>
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// Compute only every N-th point starting at K (1-based), e.g. --shard 1/2; `auto` or
    /// `auto/N`: K and N from the array task's environment (Slurm job array, Kubernetes
    /// Indexed Job, AWS Batch array job)
    #[arg(long, value_name = "K/N|auto[/N]")]
    shard: Option<String>,
    /// Summary format on standard output
    #[arg(long, value_enum, default_value_t = Format::Text)]
    format: Format,
    #[command(flatten)]
    limit: MemoryLimit,
    #[command(flatten)]
    timings: TimingsFlag,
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
    Submit(crate::submit::SubmitArgs),
}

/// Runs `freerotor report` or `freerotor report merge`; returns the exit status.
pub fn run(a: ReportArgs) -> Result<i32> {
    match a.merge {
        Some(ReportSub::Merge { dirs, out, format }) => merge(&dirs, &out, format),
        Some(ReportSub::Submit(s)) => crate::submit::run(s),
        None => {
            let mut tm = Timings::new(a.timings);
            let done = report(
                a.study.as_deref(),
                a.out,
                a.shard.as_deref(),
                a.format,
                (&a.limit.budget()?, &mut tm),
            );
            tm.print();
            done
        }
    }
}

/// Exit status when a required margin fails.
pub const EXIT_MARGIN_FAIL: i32 = 3;

fn summary(
    r: &Report,
    out: &Path,
    format: Format,
    computed: Option<&study::RunSummary>,
) -> Result<()> {
    match format {
        Format::Json => {
            let v = serde_json::json!({
                "out": out.display().to_string(),
                "pass": r.pass,
                "points": r.points.len(),
                "run": computed,
                "uncertainty": r.uncertainty,
                "margins": r.points.iter().map(|p| serde_json::json!({
                    "label": p.label,
                    "margins": p.margins,
                "spin_up": p.spin_up,
                    "closed_loop_over_range": p.closed_loop.as_ref().map(|c| serde_json::json!({
                        "least_decay_continuous": c.least_continuous,
                        "least_decay_sampled": c.least_sampled,
                        "thresholds_continuous": c.campbell.continuous.thresholds,
                        "thresholds_sampled": c.campbell.sampled.as_ref().map(|s| &s.thresholds),
                        "effective_damping": c.effective_damping,
                    })),
                })).collect::<Vec<_>>(),
            });
            println!("{}", serde_json::to_string_pretty(&v)?);
        }
        Format::Csv => {
            let mut c = CsvText::with_capacity(128 * (r.points.len() + 1));
            c.record([
                "point",
                "label",
                "min_decay_rate_1_s",
                "min_damping_ratio",
                "threshold_rad_s",
                "threshold_ratio",
                "pass",
            ])?;
            for p in &r.points {
                let m = &p.margins;
                c.fmt(format_args!("{}", p.index))?;
                c.field(&p.label)?;
                c.fmt(format_args!("{:.9e}", m.min_decay_rate_1_s))?;
                c.fmt(format_args!("{:.9e}", m.min_damping_ratio))?;
                match m.threshold_rad_s {
                    Some(x) => c.fmt(format_args!("{x:.9e}"))?,
                    None => c.field("")?,
                }
                match m.threshold_ratio {
                    Some(x) => c.fmt(format_args!("{x:.9e}"))?,
                    None => c.field("")?,
                }
                c.fmt(format_args!("{}", m.pass))?;
                c.end()?;
            }
            print_csv(c)?;
        }
        Format::Text => {
            println!("{}", r.study.title);
            let none = r.study.requirements == Default::default();
            // the swept fields by their last name where that is unambiguous
            let short = short_names(&r.study.sweeps);
            let mut table = vec![[
                "point".to_string(),
                "decay [1/s]".into(),
                "weakest mode".into(),
                "log dec".into(),
                "threshold".into(),
                "ratio".into(),
                "verdict".into(),
            ]];
            // an uncertainty study: the base design and the worst samples (all in samples.csv)
            if let Some(u) = &r.uncertainty {
                uncertainty_summary(r, u);
            }
            let shown = r.listed_points();
            for p in &shown {
                let m = &p.margins;
                let verdict = if none {
                    "-".to_string()
                } else if m.pass {
                    "PASS".to_string()
                } else {
                    let failed: Vec<&str> = m
                        .checks
                        .iter()
                        .filter(|c| !c.3)
                        .map(|c| c.0.as_str())
                        .collect();
                    format!("FAIL ({})", failed.join(", "))
                };
                let ratio = ratio_text(
                    m.threshold_ratio,
                    m.threshold_bracket_rad_s,
                    r.study.operating_rad_s,
                );
                table.push([
                    short_label(p, &short),
                    sig(m.min_decay_rate_1_s, 4),
                    m.weakest_mode.clone(),
                    m.min_log_decrement
                        .as_ref()
                        .map(|x| sig(x.0, 3))
                        .unwrap_or_else(|| "-".into()),
                    m.threshold_rad_s
                        .map(|x| threshold_text(x, m.threshold_bracket_rad_s))
                        .unwrap_or_else(|| "none".into()),
                    ratio,
                    verdict,
                ]);
            }
            let width: Vec<usize> = (0..7)
                .map(|k| {
                    table
                        .iter()
                        .map(|row| row[k].chars().count())
                        .max()
                        .unwrap_or(0)
                })
                .collect();
            // text columns left, numbers right
            let right = [false, true, false, true, false, true, false];
            let line = |row: &[String; 7]| {
                let cells: Vec<String> = row
                    .iter()
                    .zip(&width)
                    .zip(right)
                    .map(|((c, &w), r)| {
                        let pad = " ".repeat(w - c.chars().count());
                        if r {
                            format!("{pad}{c}")
                        } else {
                            format!("{c}{pad}")
                        }
                    })
                    .collect();
                cells.join("  ").trim_end().to_string()
            };
            let indent = width[0] + 2;
            for (k, row) in table.iter().enumerate() {
                println!("{}", line(row));
                if k == 0 {
                    continue;
                }
                let p = shown[k - 1];
                let m = &p.margins;
                for sp in &m.separation {
                    println!(
                        "{:indent$}critical speed {} rad/s ({}): separation margin {} %{}",
                        "",
                        sig(sp.speed_rad_s, 6),
                        sp.mode,
                        sig(sp.margin_percent, 3),
                        sp.required_percent
                            .map(|q| format!(" (required {} %)", sig(q, 3)))
                            .unwrap_or_default()
                    );
                }
                if let Some(c) = &m.closed_loop {
                    println!(
                        "{:indent$}closed loop at the operating speed: least decay {} 1/s, {} (sampled: {} 1/s){}",
                        "",
                        sig(c.min_decay_rate_1_s, 4),
                        c.weakest_mode,
                        sig(c.sampled_min_decay_rate_1_s, 4),
                        c.sensitivity
                            .as_ref()
                            .map(sensitivity_text)
                            .unwrap_or_default()
                    );
                    if let Some((f, share)) = c.bias_force_n {
                        println!(
                            "{:indent$}sensor bias: steady actuator forces {} N{}",
                            "",
                            sig(f, 4),
                            share
                                .map(|s| format!(" ({:.2} % of the budget)", 100.0 * s))
                                .unwrap_or_default()
                        );
                    }
                    if let Some(a) = c.quantization_command_n {
                        println!(
                            "{:indent$}command resolution: limit cycle of command amplitude ~{} N",
                            "",
                            sig(a, 3)
                        );
                    }
                }
                if let Some(c) = &p.closed_loop {
                    let at = |v: Option<(f64, f64)>| {
                        v.filter(|x| x.0.is_finite())
                            .map(|(d, w)| format!("{} at {} rad/s", sig(d, 4), plain(w)))
                            .unwrap_or_else(|| "none".into())
                    };
                    let turns: Vec<String> = c
                        .campbell
                        .sampled
                        .iter()
                        .flat_map(|s| &s.thresholds)
                        .filter(|t| t.becomes_unstable())
                        .map(|t| {
                            let br = study::grid_bracket(
                                &r.study.speeds_rad_s,
                                t.speed_rad_s,
                                t.resolved,
                            );
                            threshold_text(t.speed_rad_s, br)
                        })
                        .collect();
                    let eff: Vec<String> = c
                        .effective_damping
                        .iter()
                        .map(|(n, lat, _)| format!("{n} synthesizes {} N s/m", sig(*lat, 6)))
                        .collect();
                    println!(
                        "{:indent$}closed loop over the range: least decay {} (sampled {}); the sampled loop turns unstable at {}; {}",
                        "",
                        at(Some(c.least_continuous)),
                        at(c.least_sampled),
                        if turns.is_empty() {
                            "no speed".to_string()
                        } else {
                            turns.join(", ")
                        },
                        eff.join(", ")
                    );
                }
                if let Some(su) = &p.spin_up {
                    for l in spin_up_lines(su) {
                        println!("{:indent$}{l}", "");
                    }
                }
            }
            if let Some(c) = computed {
                println!(
                    "computed {} points ({} already done, resumed)",
                    c.computed, c.already_done
                );
            }
            println!("report: {}", out.join("index.html").display());
        }
    }
    Ok(())
}

/// The closed-loop line's sensitivity part: the loop's ISO 14839-3 zone and its worst peak.
fn sensitivity_text(s: &freerotor::control::sensitivity::LoopSensitivity) -> String {
    let worst = s.worst_channel();
    match worst {
        Some((name, p)) => format!(
            "; sensitivity ({} loop) zone {}, worst peak {} ({} dB) at {} rad/s in {name}{}, MIMO peak {}",
            s.of,
            s.zone.name(),
            sig(p.magnitude, 4),
            sig(p.magnitude_db(), 3),
            sig(p.frequency_rad_s, 4),
            if p.at_grid_end { " (at the grid's end)" } else { "" },
            sig(s.mimo_peak.magnitude, 4)
        ),
        None => format!("; sensitivity zone {}", s.zone.name()),
    }
}

/// The text lines of a point's spin-up: the speeds, each peak with its time and speed, and
/// where the run stopped early.
fn spin_up_lines(su: &study::SpinUpResult) -> Vec<String> {
    let s = &su.summary;
    let at = |p: &freerotor::control::spin_up::Peak, unit: &str| {
        format!(
            "{} {unit} at {} rad/s (t = {} s)",
            sig(p.value, 4),
            sig(p.speed_rad_s, 4),
            sig(p.t_s, 4)
        )
    };
    let mut peaks = Vec::new();
    for (what, unit, p) in [
        ("relative whirl", "m", &s.relative_lateral_m),
        ("relative tilt", "rad", &s.relative_tilt_rad),
        ("carrier tilt", "rad", &s.carrier_tilt_rad),
        ("pointing error", "rad", &s.pointing_error_rad),
    ] {
        if let Some(p) = p {
            peaks.push(format!("{what} {}", at(p, unit)));
        }
    }
    for p in &s.force_norm_n {
        peaks.push(format!("force {} {}", p.name, at(&p.peak, "N")));
    }
    let mut v = vec![format!(
        "spin-up of {}: {} -> {} rad/s{}; max {}",
        s.speed_body,
        sig(s.initial_speed_rad_s, 4),
        sig(s.final_speed_rad_s, 4),
        match (s.stop_at_rad_s, s.reached_at_s) {
            (Some(w), Some(t)) =>
                format!(" (torque off at {} rad/s, t = {} s)", sig(w, 4), sig(t, 4)),
            (Some(w), None) => format!(" ({} rad/s NOT reached)", sig(w, 4)),
            _ => String::new(),
        },
        peaks.join(", ")
    )];
    if let Some((t, why)) = &su.stopped {
        v.push(format!(
            "spin-up stopped early at t = {} s: {why}",
            sig(*t, 4)
        ));
    }
    v
}

/// The text summary of an uncertainty study: probabilities with their intervals, the spread of
/// the margins and the sensitivities.
fn uncertainty_summary(r: &Report, u: &study::uncertainty::Summary) {
    let pct = freerotor::output::style::percent;
    println!(
        "{} samples: probability of meeting (confidence interval at {}):",
        u.samples,
        pct(u.confidence)
    );
    let width = u
        .probabilities
        .iter()
        .map(|p| p.requirement.len())
        .max()
        .unwrap_or(0)
        .max("every requirement".len());
    for p in &u.probabilities {
        let name = if p.requirement == "all" {
            "every requirement"
        } else {
            p.requirement.as_str()
        };
        println!(
            "  {name:width$}  {:>8}  [{} – {}]  ({} of {})",
            pct(p.probability),
            pct(p.interval[0]),
            pct(p.interval[1]),
            p.met,
            p.samples
        );
    }
    if let Some(q) = r
        .study
        .uncertainty
        .as_ref()
        .and_then(|s| s.required_probability)
    {
        println!(
            "  required: every requirement with a probability of at least {} (the interval's lower end): {}",
            pct(q),
            if r.pass { "PASS" } else { "FAIL" }
        );
    }
    if let Some(d) = &u.least_decay_rate_1_s {
        let [a, b, c] = d.percentiles_5_50_95;
        println!(
            "least decay rate [1/s]: 5 / 50 / 95 % {} / {} / {}, range {} to {}",
            sig(a, 4),
            sig(b, 4),
            sig(c, 4),
            sig(d.min, 4),
            sig(d.max, 4)
        );
    }
    if let Some(d) = &u.threshold_rad_s {
        let [a, b, c] = d.percentiles_5_50_95;
        println!(
            "threshold [rad/s]: 5 / 50 / 95 % {} / {} / {}, range {} to {} ({} samples without one in range)",
            sig(a, 5),
            sig(b, 5),
            sig(c, 5),
            sig(d.min, 5),
            sig(d.max, 5),
            u.without_threshold
        );
    }
    for t in &u.sensitivities {
        let f = |x: Option<f64>| x.map(|v| sig(v, 3)).unwrap_or_else(|| "-".into());
        println!(
            "rank correlation of {}: least decay rate {}, threshold {}",
            t.path,
            f(t.least_decay_rate),
            f(t.threshold)
        );
    }
    if !u.worst.is_empty() {
        println!("the base design and the worst samples (each re-runs on its own: worst/sample_NNNNN.study.toml):");
    }
}

/// The names the text table gives the swept fields: the last part of each path
/// (`bandwidth_hz` for `control.damper[0].bandwidth_hz`) where those are unique, else the paths.
fn short_names(sweeps: &[study::Sweep]) -> Vec<(String, String)> {
    let last = |p: &str| p.rsplit('.').next().unwrap_or(p).to_string();
    let names: Vec<String> = sweeps.iter().map(|s| last(&s.path)).collect();
    let unique = names
        .iter()
        .all(|n| names.iter().filter(|m| *m == n).count() == 1);
    sweeps
        .iter()
        .zip(names)
        .map(|(s, n)| (s.path.clone(), if unique { n } else { s.path.clone() }))
        .collect()
}

/// A point's label in the text table: its swept values under their short names.
fn short_label(p: &study::PointResult, short: &[(String, String)]) -> String {
    if p.params.is_empty() || short.is_empty() {
        return p.label.clone();
    }
    p.params
        .iter()
        .map(|(k, v)| {
            let name = short
                .iter()
                .find(|(path, _)| path == k)
                .map(|(_, n)| n.as_str())
                .unwrap_or(k);
            format!("{name}={}", plain(*v))
        })
        .collect::<Vec<_>>()
        .join(", ")
}

/// Runs a study (or the built-in one) into `out`; returns the process exit code.
fn report(
    study_path: Option<&Path>,
    out: Option<PathBuf>,
    shard: Option<&str>,
    format: Format,
    (budget, tm): (&Budget, &mut Timings),
) -> Result<i32> {
    let study: Study = match study_path {
        Some(p) => freerotor::config::study::load(p)?,
        None => study::default_study(),
    };
    tm.lap("reading");
    // the largest point's dense eigen-analysis must fit before any point starts
    if let Some((i, n)) = (0..study.n_points())
        .map(|i| Ok((i, study.system_and_control(i)?.0.state_len())))
        .collect::<Result<Vec<_>, freerotor::study::StudyError>>()?
        .into_iter()
        .max_by_key(|&(_, n)| n)
    {
        budget.check_dense(n, &format!("study point {i} ({})", study.label(i)))?;
    }
    tm.lap("building");
    let out = out.unwrap_or_else(|| {
        let stem = study_path
            .and_then(|p| p.file_name())
            .map(|n| {
                n.to_string_lossy()
                    .trim_end_matches(".toml")
                    .trim_end_matches(".study")
                    .to_string()
            })
            .unwrap_or_else(|| "default_study".into());
        Path::new("out").join(stem)
    });
    let shard = match shard {
        Some(s) => {
            let sh = crate::shard::parse(s, &|v| std::env::var(v).ok())?;
            if let Some(from) = &sh.source {
                eprintln!("shard {}/{} ({from})", sh.k, sh.n);
            }
            (sh.k, sh.n)
        }
        None => (1, 1),
    };
    let total = study.n_points();
    eprintln!(
        "study: {} ({} points x {} speeds) -> {}",
        study.title,
        total,
        study.speeds_rad_s.len(),
        out.display()
    );
    let tty = std::io::stderr().is_terminal();
    let bar = if tty {
        let b = indicatif::ProgressBar::new(total as u64);
        b.set_style(
            indicatif::ProgressStyle::with_template(
                "{bar:40.cyan/blue} {pos}/{len} points  {elapsed} (eta {eta})",
            )
            .unwrap(),
        );
        Some(b)
    } else {
        None
    };
    let progress = |done: usize, n: usize| match &bar {
        Some(b) => {
            b.set_length(n as u64);
            b.set_position(done as u64);
        }
        None => eprintln!("point {done}/{n} done"),
    };
    let store = freerotor::output::study::PointFolder::open(&out, &study)?;
    // the folder's finished points, read and checked
    tm.lap("reading points");
    let stop = crate::common::stop_on_ctrl_c_or_term();
    let run = study::run_until(&study, &store, shard, &progress, stop);
    if let Some(b) = &bar {
        b.finish_and_clear();
    }
    tm.lap("run");
    let run = match run {
        Err(study::StudyError::Interrupted { done, total }) => {
            eprintln!(
                "interrupted: {done} of {total} points are done and kept in {}; run the same \
                 command again to resume (finished points are not computed again)",
                out.join("points").display()
            );
            return Ok(crate::common::EXIT_INTERRUPTED);
        }
        other => other.with_context(|| match study_path {
            Some(p) => format!("study {}", p.display()),
            None => "the built-in study".to_string(),
        })?,
    };
    if shard.1 > 1 {
        store.close()?;
        eprintln!(
            "shard {}/{}: {} points here ({} computed, {} resumed); join the shards with `freerotor report merge`",
            shard.0, shard.1, run.points_in_scope, run.computed, run.already_done
        );
        if format == Format::Json {
            println!("{}", serde_json::to_string_pretty(&run)?);
        }
        return Ok(0);
    }
    // the points as their files read back, kept by the folder: not read again
    let r = store.finish()?;
    summary(&r, &out, format, Some(&run))?;
    tm.lap("writing");
    Ok(if r.pass { 0 } else { EXIT_MARGIN_FAIL })
}

/// `freerotor report merge DIR... --out OUT`.
fn merge(dirs: &[PathBuf], out: &Path, format: Format) -> Result<i32> {
    if dirs.is_empty() {
        bail!("report merge: give the folders of the shards");
    }
    let r = freerotor::output::study::merge_into(dirs, out)?;
    summary(&r, out, format, None)?;
    Ok(if r.pass { 0 } else { EXIT_MARGIN_FAIL })
}
