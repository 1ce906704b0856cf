//! The linearized twin-body rotor against the complex-step linearization of the nonlinear one.

use freerotor::analysis::linear::{eigenvalues, numerical_state_matrix, LinearModel};
use freerotor::model::system::Formulation;
use freerotor::reference::twin::paper_case;
use num_complex::Complex64 as C64;

use crate::common::match_eigs;

#[test]
fn analytic_linearization_equals_numerical_all_cases_several_speeds() {
    for case in 1..=4 {
        let sys = paper_case(case);
        for omega in [0.0, 150.0, 1000.0, 2500.0] {
            let lm = LinearModel::new(&sys, omega).unwrap();
            let aa = lm.state_matrix();
            let an = numerical_state_matrix(&sys, Formulation::Nonlinear, omega);
            let diff = (&aa - &an).amax() / an.amax();
            assert!(
                diff < 1e-12,
                "case {case} at {omega}: matrices differ by {diff:e}"
            );
            let ea = eigenvalues(&aa).unwrap();
            let en = eigenvalues(&an).unwrap();
            match_eigs(&ea, &en, 1e-8);
            // semi-linearized model: the same linearization
            let asl = numerical_state_matrix(&sys, Formulation::SemiLinear, omega);
            let diff = (&asl - &an).amax() / an.amax();
            assert!(diff < 1e-12, "semi-linear case {case} at {omega}: {diff:e}");
        }
    }
}

#[test]
fn general_real_formulation_equals_block_formulation() {
    use freerotor::analysis::linear::{modes_general, modes_of};
    for case in 1..=4 {
        let sys = paper_case(case);
        for omega in [300.0, 1000.0] {
            let lm = LinearModel::new(&sys, omega).unwrap();
            let a = modes_of(&sys, &lm, omega).unwrap();
            let b = modes_general(&sys, &lm, omega).unwrap();
            assert_eq!(a.modes.len(), b.modes.len(), "case {case} at {omega}");
            for (x, y) in a.modes.iter().zip(&b.modes) {
                assert_eq!((x.kind, x.direction), (y.kind, y.direction));
                let (lx, ly) = (
                    C64::new(x.frequency_rad_s, x.decay_rate_1_s),
                    C64::new(y.frequency_rad_s, y.decay_rate_1_s),
                );
                assert!((lx - ly).norm() <= 1e-8 * lx.norm(), "{lx} vs {ly}");
            }
        }
    }
}

#[test]
fn non_axisymmetric_body_is_refused_with_a_reason() {
    let mut sys = paper_case(1);
    sys.bodies[0].inertia_kg_m2 = [0.010, 0.011, 0.015];
    let e = freerotor::analysis::linear::modes(&sys, 1000.0).unwrap_err();
    assert!(
        e.to_string().contains("body1") && e.to_string().contains("time-periodic"),
        "{e}"
    );
}

#[test]
fn rigid_body_eigenvalues_of_the_free_rotor_are_counted_apart() {
    // a free twin rotor: lateral translation of the centre of mass (position and velocity),
    // axial translation (2), free spin (2); in the lateral plane at standstill also the rigid
    // tilt (2); spinning, the complex lateral problem keeps one zero for the tilt of the spin
    // axis (a steady new direction of the angular momentum)
    for case in 1..=4 {
        let sys = paper_case(case);
        let r0 = freerotor::analysis::linear::modes(&sys, 0.0)
            .unwrap()
            .rigid_body;
        assert_eq!(
            (r0.lateral, r0.axial, r0.torsional),
            (4, 2, 2),
            "case {case} at rest"
        );
        let r1 = freerotor::analysis::linear::modes(&sys, 1000.0)
            .unwrap()
            .rigid_body;
        assert_eq!(
            (r1.lateral, r1.axial, r1.torsional),
            (3, 2, 2),
            "case {case} spinning"
        );
    }
}
