//! Time-domain runs of free rotors with the models side by side (Figures 4–9).
//!
//! Each figure of section 3.2 is a twin-body case with given initial conditions, integrated with
//! the nonlinear model, both semi-linearized models (freerotor's frame-invariant one and the
//! paper's, eqs. 16–24; optionally also eqs. 16–24 as printed) and the linearized model. From each time history freerotor
//! measures the whirl frequency (the slope of the unwrapped phase of `φ = φy − iφx` of body 1,
//! about its mean, over the second half of the run, after the relative motion has died out) and
//! the peak-to-peak amplitude of `φx` of body 1, and records the energies, the dissipated work
//! and the angular momentum about the centre of mass.

use crate::model::system::{Equations, Formulation, System};
use crate::numerics::integrate::SimOptions;
pub use crate::reference::runs::{run_models, whirl_frequency, ModelRun, RunError};
use crate::reference::twin::{initial_state, paper_case, paper_initial_state};
use thiserror::Error;

/// Errors of a figure run.
#[derive(Debug, Error)]
pub enum FigureError {
    /// A model's run failed.
    #[error(transparent)]
    Run(#[from] RunError),
    /// Unknown figure.
    #[error("unknown figure `{0}` (allowed: fig4 … fig9)")]
    Unknown(String),
}

/// One figure of section 3.2.
#[derive(Clone, Debug)]
pub struct FigureSpec {
    /// `fig4` … `fig9`.
    pub name: String,
    /// Table 2 case.
    pub case: usize,
    /// Initial state.
    pub y0: Vec<f64>,
    /// What the paper says about it.
    pub paper_note: &'static str,
}

/// The paper's initial conditions for Figures 4–9.
pub fn spec(name: &str) -> Result<FigureSpec, FigureError> {
    let (case, y0, note) = match name {
        "fig4" => (
            1,
            paper_initial_state(1),
            "case 1: whirl at 1436 rad/s (nonlinear, semi-linearized) and 1450 rad/s (linear), \
             about 0.2 rad peak to peak; relative motion quickly damped",
        ),
        "fig5" => (
            2,
            paper_initial_state(2),
            "case 2: decaying whirl, initial peak to peak about 0.2 rad, a beat between two close \
             frequencies; linear overestimates the frequency by about 1 %",
        ),
        "fig6" => {
            let mut y = paper_initial_state(2);
            for i in 0..12 {
                if i % 6 != 5 {
                    y[i] /= 10.0;
                    y[12 + i] /= 10.0;
                }
            }
            (
                2,
                y,
                "case 2 with initial conditions divided by 10: peak to peak about 1 deg; the \
                 nonlinear and semi-linearized energies are very close",
            )
        }
        "fig7" => (
            3,
            paper_initial_state(3),
            "case 3: whirl at about 690 rad/s, peak to peak about 0.2 rad, build-up so slow the \
             motion looks undamped",
        ),
        "fig8" => (
            4,
            paper_initial_state(4),
            "case 4: initial peak to peak about 0.2 rad, growing quickly (unstable)",
        ),
        "fig9" => (
            2,
            initial_state(0.48, 0.32, -570.0, 1000.0),
            "case 2 at large amplitude (about 60 deg peak to peak): linear quantitatively wrong, \
             semi-linearized reliable",
        ),
        other => return Err(FigureError::Unknown(other.into())),
    };
    Ok(FigureSpec {
        name: name.into(),
        case,
        y0,
        paper_note: note,
    })
}

/// The models of a figure by default: all but eqs. (16)–(24) as printed.
pub const DEFAULT_MODELS: [Equations; 4] = [
    Equations::Formulation(Formulation::Nonlinear),
    Equations::Formulation(Formulation::SemiLinear),
    Equations::Formulation(Formulation::SemiLinearPaper),
    Equations::Linear,
];

/// The label of a model in plot legends, which says which curve is the paper's.
fn legend(kind: Equations) -> &'static str {
    match kind {
        Equations::Formulation(Formulation::SemiLinear) => {
            "semi-linear (frame-invariant, freerotor)"
        }
        Equations::Formulation(Formulation::SemiLinearPaper) => {
            "semi-linear-paper (the paper's eqs. 16-24, corrected)"
        }
        Equations::SemiLinearPaperAsPrinted => "semi-linear-paper-as-printed (eqs. 16-24)",
        other => other.name(),
    }
}

/// Integration settings of the figure runs: 0.1 s, output every 10 µs, rtol 1e-10.
pub fn figure_options() -> SimOptions {
    SimOptions {
        duration_s: 0.1,
        sample_dt_s: 1e-5,
        rtol: 1e-10,
        atol: 1e-13,
        ..Default::default()
    }
}

/// Runs one figure in `models` ([`DEFAULT_MODELS`] for the figure as freerotor draws it).
pub fn run_figure(
    spec: &FigureSpec,
    opts: &SimOptions,
    models: &[Equations],
) -> Result<Vec<ModelRun>, FigureError> {
    Ok(run_models(
        &paper_case(spec.case),
        &spec.y0,
        opts,
        85f64.to_radians(),
        models,
    )?)
}

/// Plot panels of a figure: (a) φx_i, (b) φy_i, (c) θ̇_i, (d) total and kinetic energy.
pub fn panels(sys: &System, runs: &[ModelRun]) -> Vec<crate::output::plot::Panel> {
    use crate::output::plot::{Panel, Series};
    let nd = sys.n_dof();
    let coord = |title: &str, ylab: &str, k: usize, rate: bool, with_linear: bool| Panel {
        title: title.into(),
        x_label: "t [s]".into(),
        y_label: ylab.into(),
        series: runs
            .iter()
            .filter(|r| with_linear || r.kind != Equations::Linear)
            .flat_map(|r| {
                (0..sys.n_bodies()).map(move |b| Series {
                    label: format!("{} {}", legend(r.kind), sys.bodies[b].name),
                    x: r.traj.t.clone(),
                    y: r.traj
                        .y
                        .iter()
                        .map(|y| y[if rate { nd } else { 0 } + 6 * b + k])
                        .collect(),
                    dashed: r.kind != Equations::Formulation(Formulation::Nonlinear),
                })
            })
            .collect(),
    };
    let mut energy = Panel {
        title: "(d) total and kinetic energy".into(),
        x_label: "t [s]".into(),
        y_label: "energy [J]".into(),
        series: Vec::new(),
    };
    for r in runs {
        let Some(form) = r.kind.diagnostics_formulation() else {
            continue;
        };
        let d: Vec<_> = r.traj.y.iter().map(|y| sys.diagnostics(form, y)).collect();
        let dashed = r.kind != Equations::Formulation(Formulation::Nonlinear);
        energy.series.push(Series {
            label: format!("{} total", legend(r.kind)),
            x: r.traj.t.clone(),
            y: d.iter().map(|d| d.total_j()).collect(),
            dashed,
        });
        energy.series.push(Series {
            label: format!("{} kinetic", legend(r.kind)),
            x: r.traj.t.clone(),
            y: d.iter().map(|d| d.kinetic_j).collect(),
            dashed,
        });
    }
    vec![
        coord("(a) phi_x of each body", "phi_x [rad]", 3, false, true),
        coord("(b) phi_y of each body", "phi_y [rad]", 4, false, true),
        coord(
            "(c) spin speed of each body",
            "dtheta/dt [rad/s]",
            5,
            true,
            false,
        ),
        energy,
    ]
}
