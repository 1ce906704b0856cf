//! What the commands share: the output format, the model choice, option checks and CSV on
//! standard output.

use anyhow::{bail, Result};
use clap::ValueEnum;
use freerotor::model::system::{Formulation, System};
use freerotor::output::files::CsvText;
use freerotor::reproduce::figures::FigureModel;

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
    /// freerotor's semi-linearization: nonlinear body motion, elements linear in frame-invariant
    /// relative coordinates (conserves angular momentum exactly; bodies only)
    SemiLinear,
    /// The paper's semi-linearization (eqs. 16-24 as corrected, derived for any element between
    /// two bodies): element forces first order in the coordinate differences q_b - q_a about
    /// body a's state (angular momentum conserved to first order only; two or more bodies)
    SemiLinearPaper,
    /// Eqs. (16)-(24) exactly as printed, misprints kept (the twin rotor of Figure 3 only)
    SemiLinearPaperAsPrinted,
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
            ModelArg::SemiLinearPaper => Some(Formulation::SemiLinearPaper),
            ModelArg::SemiLinearPaperAsPrinted | ModelArg::Linear | ModelArg::LinearDrag => None,
        }
    }

    /// The model of a system of bodies' open-loop run; `None` for `linear-drag`.
    pub fn figure_model(self) -> Option<FigureModel> {
        match self {
            ModelArg::Nonlinear => Some(FigureModel::Nonlinear),
            ModelArg::SemiLinear => Some(FigureModel::SemiLinear),
            ModelArg::SemiLinearPaper => Some(FigureModel::SemiLinearPaper),
            ModelArg::SemiLinearPaperAsPrinted => Some(FigureModel::SemiLinearPaperAsPrinted),
            ModelArg::Linear => Some(FigureModel::Linear),
            ModelArg::LinearDrag => None,
        }
    }

    /// The formulation of a plant (closed loop, ROS 2), or why this model cannot be one.
    pub fn plant_formulation(self, what: &str) -> Result<Formulation> {
        match self.formulation() {
            Some(f) => Ok(f),
            None => bail!(
                "--model {}: {what} runs the nonlinear, semi-linear or semi-linear-paper model \
                 (eqs. (16)-(24) as printed are a check of the paper, for `simulate` and \
                 `reproduce` of the Figure 3 twin)",
                self.name()
            ),
        }
    }

    /// Refuses the paper's semi-linearization for a system without an element between two
    /// bodies: it expands exactly those elements (ground elements stay exact), so there it
    /// would silently be the nonlinear model.
    pub fn check_system(self, sys: &System) -> Result<()> {
        let paper = matches!(
            self,
            ModelArg::SemiLinearPaper | ModelArg::SemiLinearPaperAsPrinted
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
                self.name()
            );
        }
        Ok(())
    }

    /// The name printed in summaries (as on the command line).
    pub fn name(self) -> &'static str {
        match self {
            ModelArg::Nonlinear => "nonlinear",
            ModelArg::SemiLinear => "semi-linear",
            ModelArg::SemiLinearPaper => "semi-linear-paper",
            ModelArg::SemiLinearPaperAsPrinted => "semi-linear-paper-as-printed",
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
