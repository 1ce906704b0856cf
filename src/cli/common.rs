//! What the commands share: the output format, the model choice, option checks and CSV on
//! standard output.

use anyhow::{bail, Result};
use clap::ValueEnum;
use freerotor::model::system::Formulation;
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
