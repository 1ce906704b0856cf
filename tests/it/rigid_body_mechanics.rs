//! The rigid-body core against the paper's equations (1), (A10) and independent derivatives.

use approx::assert_relative_eq;
use freerotor::model::body::{Kinematics, RigidBody};
use freerotor::model::scalar::COMPLEX_STEP;
use freerotor::model::system::{Formulation, System};
use freerotor::reference::equations::{a10_lhs, eq1_accelerations};
use nalgebra::{Matrix3, Vector3};
use num_complex::Complex64 as C64;

/// Torque (inertial) whose generalized rotational force is `qr`: solves `Eᵀ τ = qr`.
fn torque_from_generalized(kin: &Kinematics<f64>, qr: &[f64]) -> Vector3<f64> {
    let et: Matrix3<f64> = kin.e.transpose();
    et.try_inverse().unwrap() * Vector3::new(qr[0], qr[1], qr[2])
}

fn accelerations(b: &RigidBody, q: &[f64], qd: &[f64], qf: &[f64]) -> [f64; 6] {
    let kin = Kinematics::new(q, qd);
    let f = Vector3::new(qf[0], qf[1], qf[2]);
    let t = torque_from_generalized(&kin, &qf[3..6]);
    let mut qdd = [0.0; 6];
    b.accelerations(q, qd, &kin, &f, &t, &mut qdd);
    qdd
}

#[test]
fn eq1_equals_a10_and_newton_euler_axisymmetric() {
    let mut r = crate::common::rng(1);
    let b = RigidBody::axisymmetric("r", 10.0, 0.1, 0.15);
    for _ in 0..200 {
        let (q, qd) = crate::common::random_state(&mut r, 1);
        let qf: Vec<f64> = (0..6)
            .map(|_| rand::Rng::gen_range(&mut r, -100.0..100.0))
            .collect();
        let ours = accelerations(&b, &q, &qd, &qf);
        let eq1 = eq1_accelerations(10.0, 0.1, 0.15, &q, &qd, &qf);
        for i in 0..6 {
            assert_relative_eq!(ours[i], eq1[i], epsilon = 1e-9, max_relative = 1e-10);
        }
        // eq. (1)'s accelerations satisfy the general (A10) with Jx = Jy
        let lhs = a10_lhs([0.1, 0.1, 0.15], &q, &qd, &eq1);
        for i in 0..3 {
            assert_relative_eq!(lhs[i], qf[3 + i], epsilon = 1e-8, max_relative = 1e-10);
        }
    }
}

#[test]
fn newton_euler_satisfies_a10_three_different_moments() {
    let mut r = crate::common::rng(2);
    let j = [0.02, 0.03, 0.045];
    let b = RigidBody {
        name: "r".into(),
        mass_kg: 4.0,
        inertia_kg_m2: j,
    };
    for _ in 0..200 {
        let (q, qd) = crate::common::random_state(&mut r, 1);
        let qf: Vec<f64> = (0..6)
            .map(|_| rand::Rng::gen_range(&mut r, -10.0..10.0))
            .collect();
        let ours = accelerations(&b, &q, &qd, &qf);
        let lhs = a10_lhs(j, &q, &qd, &ours);
        for i in 0..3 {
            assert_relative_eq!(lhs[i], qf[3 + i], epsilon = 1e-8, max_relative = 1e-9);
        }
        for i in 0..3 {
            assert_relative_eq!(ours[i], qf[i] / 4.0, max_relative = 1e-14);
        }
    }
}

fn kin_c(sys: &System, q: &[C64], qd: &[C64]) -> Vec<Kinematics<C64>> {
    (0..sys.n_bodies())
        .map(|i| Kinematics::new(&q[6 * i..6 * i + 6], &qd[6 * i..6 * i + 6]))
        .collect()
}

fn potential(sys: &System, form: Formulation, q: &[C64], qd: &[C64]) -> C64 {
    let kin = kin_c(sys, q, qd);
    sys.springs
        .iter()
        .map(|s| match form {
            Formulation::Nonlinear => s.energy(&kin),
            Formulation::SemiLinear => s.energy_semi(&kin),
            Formulation::SemiLinearPaper => unreachable!("not a gradient model (paper_eqs16_24)"),
        })
        .sum()
}

fn rayleigh(sys: &System, form: Formulation, q: &[C64], qd: &[C64]) -> C64 {
    let kin = kin_c(sys, q, qd);
    sys.dampers
        .iter()
        .map(|d| match form {
            Formulation::Nonlinear => d.rayleigh(&kin),
            Formulation::SemiLinear => d.power_semi(&kin) * 0.5,
            Formulation::SemiLinearPaper => unreachable!("not a gradient model (paper_eqs16_24)"),
        })
        .sum()
}

/// Complex-step gradient of `f` with respect to `x` (the other argument held).
fn gradient(f: &dyn Fn(&[C64], &[C64]) -> C64, q: &[f64], qd: &[f64], wrt_rates: bool) -> Vec<f64> {
    let n = q.len();
    (0..n)
        .map(|i| {
            let mut qc: Vec<C64> = q.iter().map(|&x| C64::new(x, 0.0)).collect();
            let mut qdc: Vec<C64> = qd.iter().map(|&x| C64::new(x, 0.0)).collect();
            if wrt_rates {
                qdc[i].im = COMPLEX_STEP;
            } else {
                qc[i].im = COMPLEX_STEP;
            }
            f(&qc, &qdc).im / COMPLEX_STEP
        })
        .collect()
}

fn check_forces(form: Formulation) {
    let sys = crate::common::mixed_system();
    let mut r = crate::common::rng(3);
    for _ in 0..50 {
        let (q, qd) = crate::common::random_state(&mut r, 2);
        let qs = sys.generalized_forces::<f64>(form, &q, &qd, true, false);
        let du = gradient(&|a, b| potential(&sys, form, a, b), &q, &qd, false);
        let scale = qs.iter().map(|x| x.abs()).fold(0.0, f64::max);
        for i in 0..12 {
            assert!(
                (qs[i] + du[i]).abs() <= 1e-10 * scale,
                "{form:?} spring Q[{i}] = {} but -dU/dq = {}",
                qs[i],
                -du[i]
            );
        }
        let qdmp = sys.generalized_forces::<f64>(form, &q, &qd, false, true);
        let df = gradient(&|a, b| rayleigh(&sys, form, a, b), &q, &qd, true);
        let scale = qdmp.iter().map(|x| x.abs()).fold(0.0, f64::max);
        for i in 0..12 {
            assert!(
                (qdmp[i] + df[i]).abs() <= 1e-10 * scale,
                "{form:?} damper Q[{i}] = {} but -dF/dqdot = {}",
                qdmp[i],
                -df[i]
            );
        }
    }
}

#[test]
fn spring_and_damper_forces_are_gradients_nonlinear() {
    check_forces(Formulation::Nonlinear);
}

#[test]
fn spring_and_damper_forces_are_gradients_semilinear() {
    check_forces(Formulation::SemiLinear);
}

#[test]
fn rayleigh_power_is_twice_rayleigh_function() {
    // Q · q̇ = −(dissipated power) for every formulation, = −2F for the gradient ones
    let sys = crate::common::mixed_system();
    let mut r = crate::common::rng(4);
    for form in Formulation::ALL {
        for _ in 0..20 {
            let (q, qd) = crate::common::random_state(&mut r, 2);
            let qdmp = sys.generalized_forces::<f64>(form, &q, &qd, false, true);
            let work: f64 = qdmp.iter().zip(&qd).map(|(a, b)| a * b).sum();
            let mut y = q.clone();
            y.extend(&qd);
            y.push(0.0);
            let mut dy = vec![0.0; y.len()];
            let mut ws = freerotor::model::system::Workspace::new(2);
            sys.rhs(form, &y, &mut dy, None, &mut ws);
            assert_relative_eq!(-work, dy[24], max_relative = 1e-10);
            // the paper's expanded damper forces are not a Rayleigh function's gradient: their
            // power can change sign
            assert!(dy[24] >= 0.0 || form == Formulation::SemiLinearPaper);
        }
    }
}
