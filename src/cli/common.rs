//! What the commands share: the output format, the model choice, option checks and CSV on
//! standard output.

use anyhow::{bail, Result};
use clap::ValueEnum;
use freerotor::config::ranges::Quantity;
use freerotor::model::system::Formulation;
use freerotor::numerics::budget::Budget;
use freerotor::output::files::CsvText;

/// Output format of a command's summary on standard output.
#[derive(Clone, Copy, ValueEnum, PartialEq, Eq)]
pub enum Format {
    Text,
    Json,
    Csv,
}

/// Which equations to integrate (`--model`).
#[derive(Clone, Copy, ValueEnum, PartialEq, Eq)]
pub enum ModelArg {
    /// Appendix A in full (eq. 1 with the exact element forces)
    Nonlinear,
    /// Nonlinear body motion, elements linear in the relative coordinates (bodies only)
    SemiLinear,
    /// Small motion about steady spin, constant spin (eq. 2 for the fixed rotor)
    Linear,
    /// Eq. (2) with the rotordynamic drag of eq. (3): the spin decays (fixed rotor only)
    LinearDrag,
}

impl ModelArg {
    /// The formulation of the nonlinear models of a system of bodies; `None` for the linear
    /// ones.
    pub fn formulation(self) -> Option<Formulation> {
        match self {
            ModelArg::Nonlinear => Some(Formulation::Nonlinear),
            ModelArg::SemiLinear => Some(Formulation::SemiLinear),
            ModelArg::Linear | ModelArg::LinearDrag => None,
        }
    }

    /// The name printed in summaries (as on the command line).
    pub fn name(self) -> &'static str {
        match self {
            ModelArg::Nonlinear => "nonlinear",
            ModelArg::SemiLinear => "semi-linear",
            ModelArg::Linear => "linear",
            ModelArg::LinearDrag => "linear-drag",
        }
    }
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
    /// 8 steps per period of its fastest motion: the stiffest element or twice the spin)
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
