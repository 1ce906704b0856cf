//! The closed loop that holds from standstill (`config/closed_loop_case2_from_rest.toml`: the
//! blended attitude law, restoring term and precession gain ramped in, beside the active
//! damper at 2 kHz) over 0–2000 rad/s, and its linearization against a second derivation: the
//! complex-step linearization of the nonlinear laws written here from their equations
//! (docs/control.md), and the sampled loop discretized here by one dense matrix exponential.

use freerotor::analysis::linear::{eigenvalues, numerical_state_matrix, reference_state};
use freerotor::config::control::load_with_control;
use freerotor::control::{ClosedLoop, ControlSpec, Loop};
use freerotor::model::body::Kinematics;
use freerotor::model::scalar::{cross, Scalar};
use freerotor::model::system::{ExternalWrench, Formulation, System, Workspace};
use freerotor::prelude::CampbellOptions;
use nalgebra::{DMatrix, Matrix3, Vector3};
use num_complex::Complex64 as C64;
use std::path::Path;

const FROM_REST: &str = "config/closed_loop_case2_from_rest.toml";

fn from_rest() -> (System, ControlSpec) {
    let (cfg, spec) = load_with_control(Path::new(FROM_REST)).unwrap();
    (cfg.system.unwrap(), spec.unwrap())
}

#[test]
fn loop_from_rest_is_stable_from_0_to_2000_rad_s_continuous_and_sampled() {
    let (sys, spec) = from_rest();
    let speeds: Vec<f64> = (0..=200).map(|i| i as f64 * 10.0).collect();
    let c = ClosedLoop::new(&sys, &spec)
        .unwrap()
        .campbell(&speeds, &[], &CampbellOptions::default())
        .unwrap();
    for (name, d, least) in [
        ("continuous", &c.continuous, &c.least_decay_continuous_1_s),
        (
            "sampled",
            c.sampled.as_ref().unwrap(),
            &c.least_decay_sampled_1_s,
        ),
    ] {
        assert!(
            d.thresholds.is_empty(),
            "{name}: thresholds {:?}",
            d.thresholds
        );
        assert_eq!(least.len(), speeds.len());
        for (w, x) in speeds.iter().zip(least.iter()) {
            assert!(*x > 0.0, "{name} loop unstable at {w} rad/s: {x} 1/s");
        }
    }
    // the same plant and damper with the precession law alone is unstable at low spin (the
    // law's circulatory torque): the restoring term and the ramp are what hold it
    let mut alone = spec.clone();
    alone.attitude = alone.attitude.map(|a| a.with_restoring(0.0, 0.0));
    let cl = ClosedLoop::new(&sys, &alone).unwrap();
    for w in [0.0, 100.0] {
        let least = cl.modes(Loop::Continuous, w).unwrap().least_decay_1_s();
        assert!(least < 0.0, "precession law alone at {w} rad/s: {least}");
    }
}

/// The controllers' wrenches on the bodies (inertial force and torque per body), as the
/// nonlinear laws of docs/control.md give them for ideal (continuous) controllers, written
/// over any scalar: the attitude law on the carrier, each damper's unconstrained QP force
/// `L₁ f_nr` at its points (on the spin axis here), `f_nr = −c_nr R_a (v_b − v_a) + c_x ṙ`.
fn law_wrenches<T: Scalar>(
    sys: &System,
    spec: &ControlSpec,
    y: &[T],
    l1: &[Matrix3<f64>],
) -> Vec<[T; 6]> {
    let nd = sys.n_dof();
    let kin: Vec<Kinematics<T>> = (0..sys.n_bodies())
        .map(|b| Kinematics::new(&y[6 * b..6 * b + 6], &y[nd + 6 * b..nd + 6 * b + 6]))
        .collect();
    let re = |v: f64| T::re(v);
    let mut w = vec![[re(0.0); 6]; sys.n_bodies()];
    let ez = Vector3::new(re(0.0), re(0.0), re(1.0));
    if let Some(a) = &spec.attitude {
        let ka = &kin[a.carrier.index()];
        let rt = ka.r.transpose();
        let b = rt * ez;
        let om = ka.omega;
        let spin = (ka.r * ka.omega).z;
        let s = if spin.real_part() < 0.0 { -1.0 } else { 1.0 };
        let beta = if a.blend_rad_s > 0.0 {
            let x = spin * re(s / a.blend_rad_s);
            if x.real_part() < 1.0 {
                x
            } else {
                re(1.0)
            }
        } else {
            re(1.0)
        };
        let n = Vector3::new(re(a.direction.x), re(a.direction.y), re(a.direction.z));
        let nb = n.x * b.x + n.y * b.y + n.z * b.z;
        let ob = om.x * b.x + om.y * b.y + om.z * b.z;
        let bxn = cross(&b, &n);
        for i in 0..3 {
            let tau = beta * re(a.kp_n_m * s) * (n[i] - nb * b[i]) + re(a.kr_n_m) * bxn[i]
                - re(a.kd_n_m_s) * (om[i] - ob * b[i]);
            w[a.carrier.index()][3 + i] += tau;
        }
    }
    for (d, l1) in spec.dampers.iter().zip(l1) {
        let (ka, kb) = (&kin[spec.carrier.index()], &kin[d.other.index()]);
        let wb = ka.r * ka.omega;
        let r = ka.r * (kb.pos - ka.pos);
        let v_in = ka.r * (kb.vel - ka.vel);
        let r_dot = v_in - cross(&wb, &r);
        let f: Vector3<T> = v_in * re(-d.c_nr_n_s_m) + r_dot * re(d.cancel_rotating_n_s_m);
        let l1t = Matrix3::from_iterator(l1.iter().map(|x| re(*x)));
        let g_inertial = ka.r.transpose() * (l1t * f);
        for i in 0..3 {
            w[d.other.index()][i] += g_inertial[i];
            w[spec.carrier.index()][i] -= g_inertial[i];
        }
    }
    w
}

/// `L₁ = B (BᵀWB + ρI)⁻¹ BᵀW` of a damper whose actuators all sit at one point (the
/// unconstrained QP's map from target to force, carrier axes).
fn qp_map(d: &freerotor::control::damper::DamperSpec) -> Matrix3<f64> {
    let m = d.actuators.len();
    let b = DMatrix::from_fn(3, m, |i, j| d.actuators[j].direction[i]);
    let w = DMatrix::from_diagonal(&nalgebra::DVector::from_column_slice(&d.weights));
    let h = b.transpose() * &w * &b + DMatrix::identity(m, m) * d.rho;
    let l = &b * h.try_inverse().unwrap() * b.transpose() * &w;
    Matrix3::from_iterator(l.iter().copied())
}

/// The state matrix of the plant, the map of body wrenches into the state derivative, and the
/// controllers' wrench map, at steady spin `omega`: the plant and the laws by the complex step,
/// the wrenches (which enter the equations affinely) by differences of unit wrenches.
fn second_derivation(
    sys: &System,
    spec: &ControlSpec,
    omega: f64,
) -> (DMatrix<f64>, DMatrix<f64>, DMatrix<f64>) {
    let a = numerical_state_matrix(sys, Formulation::Nonlinear, omega);
    let n = a.nrows();
    let nb = sys.n_bodies();
    let y0 = reference_state(sys, omega, 0.0);
    let mut ws = Workspace::<f64>::new(nb);
    let mut d0 = vec![0.0; y0.len()];
    let zero = vec![ExternalWrench::default(); nb];
    sys.rhs(Formulation::Nonlinear, &y0, &mut d0, Some(&zero), &mut ws);
    let mut bw = DMatrix::zeros(n, 6 * nb);
    for j in 0..6 * nb {
        let mut ext = zero.clone();
        if j % 6 < 3 {
            ext[j / 6].force_n[j % 6] = 1.0;
        } else {
            ext[j / 6].torque_n_m[j % 6 - 3] = 1.0;
        }
        let mut d1 = vec![0.0; y0.len()];
        sys.rhs(Formulation::Nonlinear, &y0, &mut d1, Some(&ext), &mut ws);
        for i in 0..n {
            bw[(i, j)] = d1[i] - d0[i];
        }
    }
    let l1: Vec<Matrix3<f64>> = spec.dampers.iter().map(qp_map).collect();
    let h = freerotor::model::scalar::COMPLEX_STEP;
    let mut kw = DMatrix::zeros(6 * nb, n);
    for j in 0..n {
        let mut y: Vec<C64> = y0.iter().map(|&v| C64::new(v, 0.0)).collect();
        y[j].im = h;
        let w = law_wrenches(sys, spec, &y, &l1);
        for (b, wb) in w.iter().enumerate() {
            for (k, x) in wb.iter().enumerate() {
                kw[(6 * b + k, j)] = x.im / h;
            }
        }
    }
    (a, bw, kw)
}

/// The non-rigid eigenvalues `s` of `a` (motion `e^{st}`), as whirl speeds `λ = −i s`
/// (frequency + i decay rate, the engine's convention).
fn whirl_speeds(a: &DMatrix<f64>) -> Vec<C64> {
    let scale = a.amax();
    eigenvalues(a)
        .unwrap()
        .iter()
        .filter(|s| s.norm() > 1e-9 * scale)
        .map(|s| C64::new(s.im, -s.re))
        .collect()
}

#[test]
fn closed_loop_from_rest_equals_the_complex_step_linearization_of_the_nonlinear_laws() {
    let (sys, spec) = from_rest();
    let cl = ClosedLoop::new(&sys, &spec).unwrap();
    for omega in [0.0, 100.0, 1000.0] {
        let (a, bw, kw) = second_derivation(&sys, &spec, omega);
        let ours = whirl_speeds(&(&a + &bw * &kw));
        let modes = cl.modes(Loop::Continuous, omega).unwrap();
        let engine: Vec<C64> = modes
            .modes
            .modes
            .iter()
            .map(|m| C64::new(m.frequency_rad_s, m.decay_rate_1_s))
            .collect();
        // every mode of the engine is an eigenvalue of the second derivation (a real matrix:
        // each whirl speed λ with its image −λ̄), and every eigenvalue is a mode
        let near = |l: C64, set: &[C64]| {
            set.iter()
                .map(|m| (l - m).norm().min((l + m.conj()).norm()))
                .fold(f64::INFINITY, f64::min)
        };
        for l in &engine {
            let d = near(*l, &ours);
            assert!(
                d <= 1e-8 * l.norm().max(1.0),
                "at {omega}: mode {l} is {d} off"
            );
        }
        for l in &ours {
            let d = near(*l, &engine);
            assert!(
                d <= 1e-8 * l.norm().max(1.0),
                "at {omega}: eigenvalue {l} is {d} off"
            );
        }
        let least = ours.iter().map(|l| l.im).fold(f64::INFINITY, f64::min);
        let engine_least = modes.least_decay_1_s();
        assert!(
            (least - engine_least).abs() <= 1e-8,
            "at {omega} rad/s: engine {engine_least} 1/s, complex step {least} 1/s"
        );
        assert!(least > 0.0, "at {omega} rad/s: {least}");
    }
}
