//! The twin-body free rotor in the time domain: invariants and the φy singularity.
//!
//! Momentum, and energy plus dissipated work, are conserved on the Figure 4 run; a run reaching
//! the φy singularity stops with its time, body and angle.

use freerotor::model::system::{Formulation, Model};
use freerotor::numerics::integrate::{integrate, SimOptions};
use freerotor::reference::twin::{initial_state, paper_case, paper_initial_state};
use nalgebra::Vector3;

fn tight(duration: f64) -> SimOptions {
    SimOptions {
        duration_s: duration,
        sample_dt_s: 1e-4,
        rtol: 1e-12,
        atol: 1e-15,
        ..Default::default()
    }
}

fn check_invariants(damped: bool) {
    let mut sys = paper_case(1);
    if !damped {
        sys.dampers.clear();
    }
    let y0 = paper_initial_state(1);
    for form in [Formulation::Nonlinear, Formulation::SemiLinear] {
        let tr = integrate(&Model::new(&sys, form), 0.0, &y0, &tight(0.1)).unwrap();
        let d0 = sys.diagnostics(form, &tr.y[0]);
        let e0 = d0.total_j();
        let h0 = Vector3::from(d0.momentum_cm);
        let (mut de, mut dh): (f64, f64) = (0.0, 0.0);
        for y in &tr.y {
            let d = sys.diagnostics(form, y);
            de = de.max((d.total_j() + d.dissipated_j - e0).abs() / e0);
            dh = dh.max((Vector3::from(d.momentum_cm) - h0).norm() / h0.norm());
        }
        assert!(de < 1e-9, "{form:?} damped={damped}: energy drift {de:e}");
        assert!(dh < 1e-9, "{form:?} damped={damped}: momentum drift {dh:e}");
        let w = tr.last()[24];
        if damped {
            // the relative motion dissipates a large part of its energy: the check is not vacuous
            assert!(w > 10.0, "dissipated {w} J");
        } else {
            assert_eq!(w, 0.0);
        }
    }
}

#[test]
fn fig4_run_conserves_momentum_and_energy_plus_work_damped() {
    check_invariants(true);
}

#[test]
fn fig4_run_conserves_momentum_and_energy_undamped() {
    check_invariants(false);
}

#[test]
fn run_reaching_the_singularity_stops_with_time_body_and_angle() {
    // case 4 is unstable; a large initial tilt rate drives φy past the guard quickly
    let sys = paper_case(2);
    let y0 = initial_state(1.2, 1.1, -1500.0, 1000.0);
    let mut m = Model::new(&sys, Formulation::Nonlinear);
    m.phi_y_limit_rad = 80f64.to_radians();
    let tr = integrate(&m, 0.0, &y0, &tight(0.5)).unwrap();
    let (t, msg) = tr.stopped.clone().expect("the run must stop at the guard");
    assert!(t > 0.0 && t < 0.5);
    assert!(msg.contains("body1") || msg.contains("body2"), "{msg}");
    assert!(msg.contains("80.000 deg"), "{msg}");
    assert!(msg.contains(&format!("t = {t:.6} s")), "{msg}");
    // what was computed up to then is kept, and ends at the stop
    assert!(tr.t.len() > 10);
    assert!(*tr.t.last().unwrap() <= t + 1e-12);
    assert!(tr.y.iter().all(|y| y[4].abs() < 80f64.to_radians() + 0.05));
}
