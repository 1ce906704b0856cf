//! The paper's semi-linearization (`Formulation::SemiLinearPaper`) as a model: eqs. (16)–(24)
//! integrated as a Dynamics, its refusal of other systems, its first order for general elements,
//! and its angular-momentum drift against the frame-invariant semi-linearization.

use freerotor::analysis::linear::numerical_state_matrix;
use freerotor::model::system::{Equations, Formulation, Model};
use freerotor::numerics::integrate::{Dynamics, SimOptions};
use freerotor::reference::chain::free_chain;
use freerotor::reference::eqs16_24::{Eqs16To24, PaperEquations, ALL_CORRECTIONS, AS_PRINTED};
use freerotor::reference::fixed_rotor::FixedRotor;
use freerotor::reference::twin::paper_case;
use freerotor::reproduce::figures::{run_figure, spec};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A random twin state near coincidence: large body-1 motion, small differences.
fn random_twin_state(r: &mut ChaCha8Rng) -> Vec<f64> {
    let mut y = vec![0.0; 25];
    for i in 0..6 {
        let (q, v) = if i < 3 { (0.01, 1.0) } else { (1.0, 200.0) };
        y[i] = r.gen_range(-q..q);
        y[12 + i] = r.gen_range(-v..v);
        y[6 + i] = y[i] + r.gen_range(-0.02..0.02);
        y[18 + i] = y[12 + i] + r.gen_range(-5.0..5.0);
    }
    y[5] = r.gen_range(-50.0..50.0);
    y[11] = y[5] + 0.01;
    y[17] = r.gen_range(500.0..1500.0);
    y[23] = y[17] + 3.0;
    y
}

/// Eqs. (16)–(24) with the corrections, integrated as printed through generalized forces, have
/// the right-hand side of the generally derived model (accelerations and dissipated power), while
/// the equations as printed do not.
#[test]
fn paper_equations_corrected_have_the_right_hand_side_of_the_general_derivation() {
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    for case in 1..=4 {
        let sys = paper_case(case);
        let general = Model::new(&sys, Formulation::SemiLinearPaper);
        let corrected = PaperEquations::new(&sys, ALL_CORRECTIONS).unwrap();
        let printed = PaperEquations::new(&sys, AS_PRINTED).unwrap();
        let mut largest_misprint = 0.0f64;
        for _ in 0..20 {
            let y = random_twin_state(&mut rng);
            let (mut a, mut b, mut c) = (vec![0.0; 25], vec![0.0; 25], vec![0.0; 25]);
            general.rhs(0.0, &y, &mut a);
            corrected.rhs(0.0, &y, &mut b);
            printed.rhs(0.0, &y, &mut c);
            let scale = |i: usize| a[i].abs().max(b[i].abs()).max(1.0);
            for i in 0..25 {
                assert!(
                    (a[i] - b[i]).abs() <= 1e-9 * scale(i),
                    "case {case}: component {i}: {} (general) vs {} (corrected eqs.)",
                    a[i],
                    b[i]
                );
                largest_misprint = largest_misprint.max((c[i] - a[i]).abs() / scale(i));
            }
        }
        assert!(
            largest_misprint > 1e-6,
            "case {case}: as printed = corrected?"
        );
    }
}

/// Eqs. (16)–(24) describe the Figure 3 twin only: the fixed rotor, a chain and a twin whose
/// dampers rotate with body 2 are refused with a reason.
#[test]
fn eqs16_24_refuse_systems_other_than_the_figure3_twin() {
    let ok = Eqs16To24::from_system(&paper_case(2)).unwrap();
    assert_eq!((ok.k_n_m, ok.a_m, ok.c_n_s_m), (2000.0, 0.25, 1.01));
    let fixed = FixedRotor::paper(1e-6).system();
    let e = Eqs16To24::from_system(&fixed).unwrap_err().to_string();
    assert!(e.contains("1 bodies"), "{e}");
    let e = Eqs16To24::from_system(&free_chain(3))
        .unwrap_err()
        .to_string();
    assert!(e.contains("3 bodies"), "{e}");
    let e = Eqs16To24::from_system(&free_chain(2))
        .unwrap_err()
        .to_string();
    assert!(e.contains("centres of mass"), "{e}");
    let mut upper = paper_case(1);
    for d in &mut upper.dampers {
        d.frame = freerotor::model::element::DampingFrame::Body(
            freerotor::model::body::BodyId::from_index(1),
        );
    }
    let e = Eqs16To24::from_system(&upper).unwrap_err().to_string();
    assert!(e.contains("rotate with body 1"), "{e}");
    assert!(PaperEquations::new(&upper, AS_PRINTED).is_err());
}

/// The general derivation holds for any element between two bodies: for a chain (bodies at
/// different heights, so the reference pose of body b is carried by body a) and for dampers
/// rotating with either body or with none, the model linearized about steady spin equals the
/// nonlinear model's linearization (complex step of both right-hand sides).
#[test]
fn paper_semilinear_linearizes_like_the_nonlinear_model_for_general_joints() {
    use freerotor::model::body::BodyId;
    use freerotor::model::element::DampingFrame;
    let mut systems = vec![("chain of 4".to_string(), free_chain(4))];
    for (name, frame) in [
        (
            "twin, dampers on body 2",
            DampingFrame::Body(BodyId::from_index(1)),
        ),
        ("twin, inertial dampers", DampingFrame::Inertial),
    ] {
        let mut s = paper_case(1);
        s.dampers.iter_mut().for_each(|d| d.frame = frame);
        systems.push((name.to_string(), s));
    }
    for (name, sys) in &systems {
        for omega in [0.0, 1000.0] {
            let a = numerical_state_matrix(sys, Formulation::Nonlinear, omega);
            let b = numerical_state_matrix(sys, Formulation::SemiLinearPaper, omega);
            let scale = a.amax();
            let d = (&a - &b).amax();
            assert!(
                d <= 1e-12 * scale,
                "{name} at {omega} rad/s: differs by {d:e} of {scale:e}"
            );
        }
    }
}

/// Figures 4, 5, 7 and 8: the paper's semi-linearization does not conserve the angular momentum
/// (its forces depend on coordinate differences, not on quantities invariant under a common
/// rotation): the drift is many times the integration error, the same at two tolerances, while
/// the frame-invariant semi-linearization and the nonlinear model conserve it to the integration
/// error. With the initial conditions divided by 10 the paper's drift falls by about 100: it is
/// of second order in the amplitude (the model agrees with the exact one to first order).
#[test]
fn paper_semilinear_drifts_in_angular_momentum_frame_invariant_does_not() {
    let models = Formulation::ALL.map(Equations::Formulation);
    for fig in ["fig4", "fig5", "fig7", "fig8"] {
        let mut s = spec(fig).unwrap();
        let mut drifts = Vec::new();
        for rtol in [1e-10, 1e-12] {
            let opts = SimOptions {
                duration_s: 0.1,
                sample_dt_s: 1e-4,
                rtol,
                atol: rtol * 1e-3,
                ..Default::default()
            };
            let runs = run_figure(&s, &opts, &models).unwrap();
            let h: Vec<f64> = runs.iter().map(|r| r.momentum_drift.unwrap()).collect();
            let (nl, semi, paper) = (h[0], h[1], h[2]);
            println!("{fig} rtol {rtol:e}: |H| drift nonlinear {nl:.3e}, semi-linear {semi:.3e}, semi-linear-paper {paper:.3e}; whirl paper {:.3}", runs[2].whirl_rad_s);
            assert!(nl < 1e-8 && semi < 1e-8, "{fig}: {nl:e} {semi:e}");
            assert!(
                paper > 1e-6 && paper > 1e3 * semi.max(nl),
                "{fig}: paper drift {paper:e}"
            );
            drifts.push(paper);
        }
        assert!(
            (drifts[0] - drifts[1]).abs() <= 1e-3 * drifts[1],
            "{fig}: the drift is not converged: {drifts:?}"
        );
        // a tenth of the amplitude
        for i in 0..12 {
            if i % 6 != 5 {
                s.y0[i] /= 10.0;
                s.y0[12 + i] /= 10.0;
            }
        }
        let opts = SimOptions {
            duration_s: 0.1,
            sample_dt_s: 1e-4,
            rtol: 1e-12,
            atol: 1e-16,
            ..Default::default()
        };
        let small = run_figure(&s, &opts, &models).unwrap()[2]
            .momentum_drift
            .unwrap();
        println!("{fig} / 10: paper drift {small:.3e}");
        let ratio = drifts[1] / small;
        assert!(
            (50.0..200.0).contains(&ratio),
            "{fig}: drift {small:e} at a tenth of the amplitude, {:e} at full (ratio {ratio})",
            drifts[1]
        );
    }
}
