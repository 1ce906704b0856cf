//! What the commands share: the output format, the checks of the model choice, option checks
//! and CSV on standard output.

use anyhow::{bail, Result};
use clap::ValueEnum;
use freerotor::config::ranges::Quantity;
use freerotor::model::system::{Equations, Formulation, System};
use freerotor::numerics::budget::{Budget, BudgetError, Limit};
use freerotor::output::files::CsvText;

/// Output format of a command's summary on standard output.
#[derive(Clone, Copy, ValueEnum, PartialEq, Eq)]
pub enum Format {
    Text,
    Json,
    Csv,
}

/// The formulation of a plant (closed loop, ROS 2), or why this model cannot be one.
pub fn plant_formulation(model: Equations, what: &str) -> Result<Formulation> {
    match model.formulation() {
        Some(f) => Ok(f),
        None => bail!(
            "--model {}: {what} runs the nonlinear, semi-linear or semi-linear-paper model \
             (eqs. (16)-(24) as printed are a check of the paper, for `simulate` and \
             `reproduce` of the Figure 3 twin)",
            model.name()
        ),
    }
}

/// Refuses the paper's semi-linearization for a system without an element between two
/// bodies: it expands exactly those elements (ground elements stay exact), so there it
/// would silently be the nonlinear model.
pub fn check_system(model: Equations, sys: &System) -> Result<()> {
    let paper = matches!(
        model,
        Equations::Formulation(Formulation::SemiLinearPaper) | Equations::SemiLinearPaperAsPrinted
    );
    let between_bodies = sys
        .springs
        .iter()
        .map(|s| (&s.a, &s.b))
        .chain(sys.dampers.iter().map(|d| (&d.a, &d.b)))
        .any(|(a, b)| a.body().is_some() && b.body().is_some());
    if paper && !between_bodies {
        bail!(
            "--model {}: the paper's semi-linearization expands the elements between two \
             bodies in the differences of their coordinates; this system has none (use \
             nonlinear)",
            model.name()
        );
    }
    Ok(())
}

/// Checks that an option's value is finite and positive.
pub fn positive(flag: &str, v: f64) -> Result<()> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        bail!("{flag} {v}: must be a finite number > 0")
    }
}

/// Checks that an option's value is in the allowed range of its kind of quantity.
pub fn in_range(flag: &str, v: f64, q: Quantity) -> Result<f64> {
    let r = q.range();
    if r.contains(v) {
        Ok(v)
    } else {
        bail!(
            "{flag} {}: out of range (allowed: {})",
            freerotor::config::ranges::show(v),
            r.describe()
        )
    }
}

/// The limits on a time run's work, refused before it starts when exceeded.
#[derive(clap::Args, Clone, Copy)]
pub struct RunLimits {
    /// Refuse a run that would write more samples (rows of its time history) than this
    #[arg(long, value_name = "N", default_value_t = Budget::default().max_samples)]
    pub max_samples: u64,
    /// Refuse a run estimated to need more integration or controller steps than this (at least
    /// 8 steps per period of its fastest motion: the stiffest element or twice the spin), and
    /// stop one that takes more as it runs (its motion grew faster than its start promised)
    #[arg(long, value_name = "N", default_value_t = Budget::default().max_steps)]
    pub max_steps: u64,
    /// Refuse a run whose time history would need more memory than this, GiB
    #[arg(long, value_name = "GIB", default_value_t = 4.0)]
    pub max_memory: f64,
}

impl RunLimits {
    /// The budget these options give.
    pub fn budget(&self) -> Result<Budget> {
        positive("--max-memory", self.max_memory)?;
        Ok(Budget {
            max_samples: self.max_samples,
            max_steps: self.max_steps,
            ..Budget::default()
        }
        .with_max_memory_gib(self.max_memory))
    }
}

/// What the command line says of a limit that refused a run: the option that raises it and how
/// else to make the work smaller.
pub fn raise_limit(limit: Limit) -> &'static str {
    match limit {
        Limit::Samples => {
            "raise it with --max-samples, or sample less often (--sample-dt) or for less time \
             (--duration)"
        }
        Limit::Steps => "raise it with --max-steps, or simulate less time (--duration)",
        Limit::RunMemory => "raise it with --max-memory (GiB), or sample less often (--sample-dt)",
        Limit::AnalysisMemory => "raise it with --max-memory (GiB)",
    }
}

/// The message of one error of a chain as the command line prints it: its own, and for a
/// budget's refusal the option that raises the limit ([`raise_limit`]).
pub fn message(e: &(dyn std::error::Error + 'static)) -> String {
    use freerotor::numerics::integrate::IntegrateError;
    if let Some(b) = e.downcast_ref::<BudgetError>() {
        return format!("{b}: {}", raise_limit(b.limit()));
    }
    match e.downcast_ref::<IntegrateError>() {
        Some(i @ IntegrateError::StepBudget { .. }) => {
            format!("{i}: {}", raise_limit(Limit::Steps))
        }
        _ => e.to_string(),
    }
}

/// The memory limit of an eigen-analysis, refused before it starts when exceeded.
#[derive(clap::Args, Clone, Copy)]
pub struct MemoryLimit {
    /// Refuse an eigen-analysis whose dense solve would need more memory than this, GiB (its
    /// state matrix has 12 rows per body; memory grows as their square, time as their cube)
    #[arg(long, value_name = "GIB", default_value_t = 4.0)]
    pub max_memory: f64,
}

impl MemoryLimit {
    /// The budget this option gives.
    pub fn budget(&self) -> Result<Budget> {
        positive("--max-memory", self.max_memory)?;
        Ok(Budget::default().with_max_memory_gib(self.max_memory))
    }
}

/// Refuses to report a result that is not a finite number, naming it: an overflow or an
/// undefined quantity is an error, never a `NaN` printed with exit status 0.
pub fn ensure_finite<'a>(
    what: &str,
    values: impl IntoIterator<Item = (&'a str, f64)>,
) -> Result<()> {
    for (name, x) in values {
        if !x.is_finite() {
            bail!(
                "{what}: the result `{name}` is not a finite number ({x}): the run or analysis \
                 overflowed or is too short to define it (check the ranges in docs/config.md)"
            );
        }
    }
    Ok(())
}

/// Exit status of a command stopped by Ctrl-C (128 + SIGINT, as shells report it).
pub const EXIT_INTERRUPTED: i32 = 130;

static CTRL_C: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

extern "C" fn on_ctrl_c(_: libc::c_int) {
    if CTRL_C.swap(true, std::sync::atomic::Ordering::SeqCst) {
        // a second Ctrl-C ends the process at once
        // SAFETY: signal and raise are async-signal-safe.
        unsafe {
            libc::signal(libc::SIGINT, libc::SIG_DFL);
            libc::raise(libc::SIGINT);
        }
    }
}

/// Makes Ctrl-C (SIGINT) set a flag instead of ending the process, so that long work can stop
/// cleanly between its pieces; returns the flag. A second Ctrl-C ends the process.
pub fn stop_on_ctrl_c() -> &'static std::sync::atomic::AtomicBool {
    // SAFETY: the handler only touches an atomic and async-signal-safe calls.
    unsafe {
        libc::signal(
            libc::SIGINT,
            on_ctrl_c as extern "C" fn(libc::c_int) as libc::sighandler_t,
        );
    }
    &CTRL_C
}

/// [`stop_on_ctrl_c`], and SIGTERM likewise: a batch scheduler ending a job (`scancel`, a time
/// limit, preemption) sends SIGTERM and, some seconds later, SIGKILL; the work stops between
/// its pieces in between, keeping what it finished and removing its locks. A second SIGTERM ends
/// the process at once.
pub fn stop_on_ctrl_c_or_term() -> &'static std::sync::atomic::AtomicBool {
    // SAFETY: as in stop_on_ctrl_c.
    unsafe {
        libc::signal(
            libc::SIGTERM,
            on_term as extern "C" fn(libc::c_int) as libc::sighandler_t,
        );
    }
    stop_on_ctrl_c()
}

extern "C" fn on_term(_: libc::c_int) {
    if CTRL_C.swap(true, std::sync::atomic::Ordering::SeqCst) {
        // SAFETY: signal and raise are async-signal-safe.
        unsafe {
            libc::signal(libc::SIGTERM, libc::SIG_DFL);
            libc::raise(libc::SIGTERM);
        }
    }
}

/// A time run's progress: a bar over the simulated time on a terminal (updated at most 20
/// times a second), and Ctrl-C stopping the run at its next step (the samples up to then are
/// kept). Returns the callback for [`freerotor::numerics::integrate::SimOptions::progress`] and
/// the bar, to be cleared when the run ends.
pub fn run_progress(
    duration_s: f64,
) -> (
    freerotor::numerics::integrate::Progress,
    Option<indicatif::ProgressBar>,
) {
    use std::io::IsTerminal;
    let stop = stop_on_ctrl_c();
    let bar = std::io::stderr().is_terminal().then(|| {
        let b = indicatif::ProgressBar::new(1000);
        b.set_style(
            indicatif::ProgressStyle::with_template(
                "{bar:40.cyan/blue} {msg} simulated  {elapsed} (eta {eta})",
            )
            .expect("a valid template"),
        );
        b
    });
    let shown = bar.clone();
    let last = std::sync::Mutex::new(std::time::Instant::now());
    let f = move |t: f64| {
        if let Some(b) = &shown {
            if let Ok(mut l) = last.try_lock() {
                if l.elapsed().as_millis() >= 50 {
                    *l = std::time::Instant::now();
                    b.set_position((1000.0 * t / duration_s).clamp(0.0, 1000.0) as u64);
                    b.set_message(format!("{t:.4} of {duration_s} s"));
                }
            }
        }
        !stop.load(std::sync::atomic::Ordering::SeqCst)
    };
    (
        freerotor::numerics::integrate::Progress(Some(std::sync::Arc::new(f))),
        bar,
    )
}

/// Prints CSV text to standard output.
pub fn print_csv(c: CsvText) -> Result<()> {
    print!("{}", c.finish()?);
    Ok(())
}

/// A `key,value` CSV of a JSON object: strings as they are, other values as JSON.
pub fn print_key_value_csv(v: &serde_json::Value) -> Result<()> {
    let mut c = CsvText::with_capacity(1024);
    c.record(["key", "value"])?;
    if let Some(o) = v.as_object() {
        for (k, x) in o {
            match x {
                serde_json::Value::String(s) => c.record([k.as_str(), s.as_str()])?,
                other => c.record([k.clone(), other.to_string()])?,
            }
        }
    }
    print_csv(c)
}

/// `--timings`: print the time each phase of the command takes to standard error.
#[derive(clap::Args, Clone, Copy)]
pub struct TimingsFlag {
    /// Print the time each phase takes to standard error when the command ends: reading (the
    /// input files), building (what the run needs), the run, writing (the output files and the
    /// summary)
    #[arg(long)]
    pub timings: bool,
}

/// The phases of a command timed one after the other (`--timings`).
pub struct Timings {
    on: bool,
    start: std::time::Instant,
    last: std::time::Instant,
    phases: Vec<(&'static str, std::time::Duration)>,
}

impl Timings {
    /// Starts timing (nothing is printed unless `flag` is set).
    pub fn new(flag: TimingsFlag) -> Self {
        let now = std::time::Instant::now();
        Self {
            on: flag.timings,
            start: now,
            last: now,
            phases: Vec::new(),
        }
    }

    /// Ends the phase `name`: the time since the previous phase ended (or since the start).
    pub fn lap(&mut self, name: &'static str) {
        let now = std::time::Instant::now();
        self.phases.push((name, now - self.last));
        self.last = now;
    }

    /// Prints the phases and their total to standard error, if asked for.
    pub fn print(&self) {
        if !self.on {
            return;
        }
        let ms = |d: std::time::Duration| d.as_secs_f64() * 1e3;
        let phases: Vec<String> = self
            .phases
            .iter()
            .map(|(n, d)| format!("{n} {:.1} ms", ms(*d)))
            .collect();
        eprintln!(
            "timings: {} (total {:.1} ms)",
            phases.join(", "),
            ms(self.last - self.start)
        );
    }
}
