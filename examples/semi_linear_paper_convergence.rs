//! The two semi-linearizations beside the nonlinear model in Figures 4–9, at two tolerances:
//! whirl frequency, peak-to-peak φx1 and the drifts of `T + U + W` and of the angular momentum
//! about the centre of mass (the table of docs/validation.md, "The paper's semi-linearization").
//!
//! `cargo run --release --example semi_linear_paper_convergence -- [--as-printed]`

use freerotor::model::system::{Equations, Formulation};
use freerotor::reproduce::figures::{figure_options, run_figure, spec};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let as_printed = std::env::args().any(|a| a == "--as-printed");
    let mut models = Formulation::ALL.map(Equations::Formulation).to_vec();
    if as_printed {
        models.push(Equations::SemiLinearPaperAsPrinted);
    }
    println!("figure,rtol,model,whirl_rad_s,ptp_phi_x1_rad,energy_plus_work_drift,momentum_drift,rhs_evaluations");
    for fig in ["fig4", "fig5", "fig6", "fig7", "fig8", "fig9"] {
        let s = spec(fig)?;
        for rtol in [1e-10, 1e-12] {
            let mut opts = figure_options();
            opts.rtol = rtol;
            opts.atol = rtol * 1e-3;
            opts.max_steps = u32::MAX;
            for r in run_figure(&s, &opts, &models)? {
                println!(
                    "{fig},{rtol:e},{},{:.3},{:.4},{:.3e},{:.3e},{}",
                    r.model,
                    r.whirl_rad_s,
                    r.ptp_phi_x1_rad,
                    r.energy_drift.unwrap_or(f64::NAN),
                    r.momentum_drift.unwrap_or(f64::NAN),
                    r.traj.n_eval
                );
            }
        }
    }
    Ok(())
}
