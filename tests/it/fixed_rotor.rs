//! The section 2 fixed rotor in the time domain: energy balance, linear against nonlinear.
//!
//! Energy and dissipated work, and the linearized model against the nonlinear one in the small.

use approx::assert_relative_eq;
use freerotor::model::system::{Formulation, Model};
use freerotor::numerics::integrate::{integrate, SimOptions};
use freerotor::reference::fixed_rotor::{FixedRotor, LinearFixedRotor};
use freerotor::reproduce::fixed_metrics;

const RPM: f64 = std::f64::consts::PI / 30.0;

fn tight() -> SimOptions {
    SimOptions {
        duration_s: 1.0,
        sample_dt_s: 1e-4,
        rtol: 1e-12,
        atol: 1e-15,
        ..Default::default()
    }
}

#[test]
fn undamped_balanced_rotor_conserves_energy() {
    let mut r = FixedRotor::paper(0.0);
    r.damping_n_s_m = 0.0;
    let sys = r.system();
    let mut y0 = vec![0.0; 13];
    y0[0] = 2e-4;
    y0[4] = 1e-3;
    y0[7] = 0.1;
    y0[9] = 0.5;
    y0[11] = 942.0;
    let tr = integrate(
        &Model::new(&sys, Formulation::Nonlinear),
        0.0,
        &y0,
        &tight(),
    )
    .unwrap();
    let e = |y: &[f64]| {
        let (t, u) = sys.energies(Formulation::Nonlinear, y);
        t + u
    };
    let e0 = e(&tr.y[0]);
    let worst =
        tr.y.iter()
            .map(|y| (e(y) - e0).abs() / e0)
            .fold(0.0, f64::max);
    assert!(worst < 1e-9, "energy drift {worst:e}");
    assert_eq!(tr.last()[12], 0.0);
}

#[test]
fn damped_unbalanced_rotor_energy_plus_dissipated_work_is_constant() {
    let r = FixedRotor::paper(1e-3);
    let sys = r.system();
    let y0 = r.steady_state(963.4, 0.0);
    let tr = integrate(
        &Model::new(&sys, Formulation::Nonlinear),
        0.0,
        &y0,
        &tight(),
    )
    .unwrap();
    let e = |y: &[f64]| {
        let (t, u) = sys.energies(Formulation::Nonlinear, y);
        t + u + y[12]
    };
    let e0 = e(&tr.y[0]);
    let worst =
        tr.y.iter()
            .map(|y| (e(y) - e0).abs() / e0)
            .fold(0.0, f64::max);
    assert!(worst < 1e-9, "energy + work drift {worst:e}");
    // and the dissipation is real: the rotor lost several per cent of its energy
    assert!(tr.last()[12] > 0.05 * e0);
}

#[test]
fn small_unbalance_nonlinear_and_linear_orbits_agree() {
    let r = FixedRotor::paper(1e-6);
    let w0 = 9000.0 * RPM;
    let y0 = r.steady_state(w0, 0.0);
    let opts = SimOptions {
        rtol: 1e-11,
        atol: 1e-15,
        ..tight()
    };
    let sys = r.system();
    let nl = integrate(&Model::new(&sys, Formulation::Nonlinear), 0.0, &y0, &opts).unwrap();
    let lin = integrate(&LinearFixedRotor::new(r.clone(), true), 0.0, &y0, &opts).unwrap();
    assert_eq!(nl.t.len(), lin.t.len());
    let rmax = fixed_metrics(&lin, w0).orbit_radius_m;
    for (a, b) in nl.y.iter().zip(&lin.y) {
        let (ra, rb) = (a[0].hypot(a[1]), b[0].hypot(b[1]));
        assert!((ra - rb).abs() <= 1e-3 * rmax, "{ra} vs {rb}");
    }
    let (mn, ml) = (fixed_metrics(&nl, w0), fixed_metrics(&lin, w0));
    assert_relative_eq!(mn.orbit_radius_m, ml.orbit_radius_m, max_relative = 1e-3);
}

#[test]
fn linear_model_keeps_the_analytic_steady_orbit() {
    let r = FixedRotor::paper(100e-6);
    let w0 = 9000.0 * RPM;
    let (z0, _) = r.steady_response(w0);
    let tr = integrate(
        &LinearFixedRotor::new(r.clone(), false),
        0.0,
        &r.steady_state(w0, 0.0),
        &tight(),
    )
    .unwrap();
    for y in &tr.y {
        assert_relative_eq!(y[0].hypot(y[1]), z0.norm(), max_relative = 1e-8);
        assert_relative_eq!(y[11], w0, max_relative = 1e-15);
    }
}

#[test]
fn linear_drag_speed_loss_matches_drag_torque() {
    // at 1 µm the speed barely changes, so Δω ≈ T_d(ω₀) t / J_p
    let r = FixedRotor::paper(1e-6);
    let w0 = 9200.0 * RPM;
    let tr = integrate(
        &LinearFixedRotor::new(r.clone(), true),
        0.0,
        &r.steady_state(w0, 0.0),
        &tight(),
    )
    .unwrap();
    let expected = r.drag_torque(w0) / r.jp_kg_m2 / w0; // per second, at t = 1 s
    let got = (w0 - tr.last()[11]) / w0;
    assert_relative_eq!(got, expected, max_relative = 1e-3);
    // the drag equals the power dissipated on the orbit over the speed (energy balance)
    let mut dy = vec![0.0; 13];
    freerotor::numerics::integrate::Dynamics::rhs(
        &LinearFixedRotor::new(r.clone(), true),
        0.0,
        &r.steady_state(w0, 0.0),
        &mut dy,
    );
    assert_relative_eq!(dy[12] / w0, r.drag_torque(w0), max_relative = 1e-9);
}
