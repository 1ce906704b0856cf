//! Linear analysis of the closed loop, with the Table 3 rotors open loop as reference.
//!
//! The ideal damper is a passive non-rotating damper, the Table 3 rotors unstable open loop are
//! stable closed loop, and the linear controller maps are the derivatives of the nonlinear
//! control laws.

use crate::common::{closed_loop_modes, ideal_damper, kin_of, match_eigs, spec_of};
use freerotor::analysis::linear::{eigenvalues, modes, Direction, LinearModel, ModeKind};
use freerotor::config::control::{load_with_control, ControlSpec};
use freerotor::control::analysis::{closed_loop_model, discrete_modes, linear_controllers};
use freerotor::control::sensor::{measure_exact, Measurement};
use freerotor::control::{ClosedLoop, Loop};
use freerotor::model::body::BodyId;
use freerotor::model::element::{Anchor, Damper, DampingFrame};
use freerotor::reference::twin::paper_case;
use nalgebra::{DVector, Vector3};
use std::path::Path;

const OMEGA: f64 = 1000.0;

/// The ideal damper (continuous, unlimited) gives the closed-loop eigenvalues of
/// the same rotor with passive non-rotating dampers of coefficient c_nr at the same points.
#[test]
fn ideal_damper_equals_passive_nonrotating_damper() {
    for case in [2, 4] {
        let sys = paper_case(case);
        let pts = [[0.0, 0.0, 0.0], [0.0, 0.0, 0.25], [0.0, 0.0, -0.25]];
        let c_nr = 350.0;
        let spec = spec_of(vec![ideal_damper(&pts, c_nr)]);
        let cl = closed_loop_model(&sys, &spec, OMEGA, 1.0).unwrap();
        let mut passive = sys.clone();
        for p in pts {
            passive.dampers.push(Damper {
                name: "nr".into(),
                a: Anchor::Body(BodyId::from_index(0), Vector3::from(p)),
                b: Anchor::Body(BodyId::from_index(1), Vector3::from(p)),
                damping_n_s_m: c_nr,
                frame: DampingFrame::Inertial,
            });
        }
        let pm = LinearModel::new(&passive, OMEGA).unwrap();
        let dc = (&cl.c - &pm.c).amax() / pm.c.amax();
        let dk = (&cl.kc - &pm.kc).amax() / pm.kc.amax().max(1.0);
        assert!(dc < 1e-12 && dk < 1e-12, "case {case}: {dc:e} {dk:e}");
        match_eigs(
            &eigenvalues(&cl.state_matrix()).unwrap(),
            &eigenvalues(&pm.state_matrix()).unwrap(),
            1e-8,
        );
    }
}

#[test]
fn an_ideal_damper_at_a_chain_joint_equals_a_passive_damper_between_the_joints_two_ends() {
    // a free chain's segments are 0.1 m long: the joint between the first two is the point
    // (0, 0, +0.05) of the first and (0, 0, −0.05) of the second; actuators there, each end in
    // its own body's coordinates, make the ideal loop a non-rotating damper between those ends
    use freerotor::control::damper::{ActuatorSpec, DamperSpec};
    let sys = freerotor::reference::chain::free_chain(4);
    let (lower, upper) = (BodyId::from_index(0), BodyId::from_index(1));
    let c_nr = 40.0;
    let mut d = DamperSpec::new("joint", lower, upper, c_nr, 1000.0);
    for (name, dir) in [
        ("x", [1.0, 0.0, 0.0]),
        ("y", [0.0, 1.0, 0.0]),
        ("z", [0.0, 0.0, 1.0]),
    ] {
        d = d.actuator(
            ActuatorSpec::new(name, [0.0, 0.0, 0.05], dir).with_other_point_m([0.0, 0.0, -0.05]),
        );
    }
    let spec = ControlSpec::new(lower).with_damper(d);
    let mut passive = sys.clone();
    passive.dampers.push(Damper {
        name: "nr".into(),
        a: Anchor::Body(lower, Vector3::new(0.0, 0.0, 0.05)),
        b: Anchor::Body(upper, Vector3::new(0.0, 0.0, -0.05)),
        damping_n_s_m: c_nr,
        frame: DampingFrame::Inertial,
    });
    let cl = closed_loop_model(&sys, &spec, OMEGA, 1.0).unwrap();
    let pm = LinearModel::new(&passive, OMEGA).unwrap();
    let dc = (&cl.c - &pm.c).amax() / pm.c.amax();
    let dk = (&cl.kc - &pm.kc).amax() / pm.kc.amax().max(1.0);
    assert!(dc < 1e-12 && dk < 1e-12, "{dc:e} {dk:e}");
    // and the one engine's modes of the loop are those of the passive system
    let closed = ClosedLoop::new(&sys, &spec)
        .unwrap()
        .modes(Loop::Continuous, OMEGA)
        .unwrap();
    let open = modes(&passive, OMEGA).unwrap();
    let lam = |m: &freerotor::analysis::linear::Mode| {
        num_complex::Complex64::new(m.frequency_rad_s, m.decay_rate_1_s)
    };
    let a: Vec<_> = closed.modes.modes.iter().map(lam).collect();
    let b: Vec<_> = open.modes.iter().map(lam).collect();
    match_eigs(&a, &b, 1e-8);
    // the same actuators with one point for both bodies are another damper
    let mut d1 = DamperSpec::new("joint", lower, upper, c_nr, 1000.0);
    for (name, dir) in [
        ("x", [1.0, 0.0, 0.0]),
        ("y", [0.0, 1.0, 0.0]),
        ("z", [0.0, 0.0, 1.0]),
    ] {
        d1 = d1.actuator(ActuatorSpec::new(name, [0.0, 0.0, 0.05], dir));
    }
    let other =
        closed_loop_model(&sys, &ControlSpec::new(lower).with_damper(d1), OMEGA, 1.0).unwrap();
    assert!((&other.c - &pm.c).amax() > 1e-6 * pm.c.amax());
}

fn forward_translational(ms: &freerotor::analysis::linear::ModeSet) -> f64 {
    ms.modes
        .iter()
        .filter(|m| m.kind == ModeKind::Translational && m.direction == Direction::Forward)
        .map(|m| m.decay_rate_1_s)
        .fold(f64::INFINITY, f64::min)
}

fn load(case: usize) -> (freerotor::config::Config, ControlSpec) {
    let (cfg, spec) =
        load_with_control(Path::new(&format!("config/closed_loop_case{case}.toml"))).unwrap();
    (cfg, spec.unwrap())
}

/// Open loop, the forward translational mode is unstable
/// (Table 3: −10.7 1/s for case 2); closed loop with the configured gains every mode decays,
/// continuous and sampled (1 kHz, zero-order hold).
#[test]
fn paper_table3_closed_loop_linear_stability() {
    for case in [2, 4] {
        let (cfg, spec) = load(case);
        let sys = cfg.system.unwrap();
        let open = modes(&sys, OMEGA).unwrap();
        let ft = forward_translational(&open);
        // the plant of the config file is Table 2's rotor: same decay as the reference model
        let reference = forward_translational(&modes(&paper_case(case), OMEGA).unwrap());
        assert!(
            (ft - reference).abs() <= 1e-9 * reference.abs(),
            "case {case}: {ft} vs {reference}"
        );
        assert!(
            ft < 0.0,
            "case {case}: open loop must be unstable, decay {ft}"
        );
        if case == 2 {
            // Table 3 prints −10.7: agreement to the printed digit
            assert!(
                (ft + 10.7).abs() <= 0.05,
                "case 2: open-loop forward decay {ft}"
            );
        } else {
            // Table 3's −12.7 for case 4 was computed with c and c_t swapped (docs/validation.md,
            // test paper_table3_case4_was_computed_with_c_and_ct_swapped); with Table 2 as
            // printed the decay is −11.462 1/s
            assert!(
                (ft - (-11.462)).abs() < 5e-4,
                "case 4: open-loop forward decay {ft}"
            );
        }
        let cl = closed_loop_modes(&sys, &spec, OMEGA).unwrap();
        let worst = cl
            .modes
            .iter()
            .map(|m| m.decay_rate_1_s)
            .fold(f64::INFINITY, f64::min);
        assert!(
            worst > 0.1,
            "case {case}: continuous closed loop least decay {worst}"
        );
        assert!(forward_translational(&cl) > 5.0);
        let nc = spec.dampers.len() + 1;
        let dm = discrete_modes(&sys, &spec, OMEGA, 1.0, &vec![0; nc]).unwrap();
        assert!(
            dm[0].lambda.im > 0.1,
            "case {case}: sampled loop {:?}",
            dm[0]
        );
        assert!(dm.iter().all(|m| m.mu.norm() < 1.0));
        // margins: the configured c_nr lies inside a finite stable range
        let cl = ClosedLoop::new(&sys, &spec).unwrap();
        let r = cl.c_nr_range(Loop::Sampled, OMEGA).unwrap();
        assert!(r.nominal_stable && r.lower < 1.0 && r.upper > 1.0, "{r:?}");
        // the threshold of non-rotating damping: below the lower end the whirl is unstable
        let rc = cl.c_nr_range(Loop::Continuous, OMEGA).unwrap();
        assert!(rc.lower > 0.2 && rc.lower < 1.0, "{rc:?}");
        let dmg = cl.delay_margins(OMEGA, 5).unwrap();
        assert!(dmg.iter().all(|m| m.extra_samples.is_some()));
    }
}

/// The linear controller maps of the analysis agree with the nonlinear control laws (sensor
/// model, target, attitude law) differentiated by central differences about steady spin.
#[test]
fn linear_controller_maps_match_nonlinear_laws() {
    use freerotor::control::attitude::AttitudeController;
    // as configured, and with each actuator's point on the other body 0.1 m lower in that
    // body's coordinates (the two ends of a joint's interface)
    for shift in [0.0, -0.1] {
        let (cfg, mut spec) = load(4);
        for a in &mut spec.dampers[1].actuators {
            a.other_point_m.z += shift;
        }
        let sys = cfg.system.unwrap();
        let lin = linear_controllers(&sys, &spec, OMEGA, 1.0).unwrap();
        let y0 = freerotor::analysis::linear::reference_state(&sys, OMEGA, 0.0);
        let att = AttitudeController::new(spec.attitude.clone().unwrap());
        let mut d = spec.dampers[1].clone();
        d.compensate_hold = false;
        let pts = d.sensor_points();
        let eval = |y: &[f64]| -> Vec<f64> {
            let kin = kin_of(y, 2);
            let mut m = Measurement::default();
            measure_exact(0.0, &y[..6], &kin, BodyId::from_index(0), &[], &mut m);
            let tau = att.law(&m);
            measure_exact(0.0, &y[..6], &kin, BodyId::from_index(0), &pts, &mut m);
            let mut f = DVector::zeros(3 * pts.len());
            d.target(&m, &mut f);
            // carrier axes → inertial
            let mut out = vec![tau.x, tau.y, tau.z];
            for k in 0..pts.len() {
                let v = kin[0].r.transpose() * Vector3::new(f[3 * k], f[3 * k + 1], f[3 * k + 2]);
                out.extend_from_slice(&[v.x, v.y, v.z]);
            }
            out
        };
        let h = 1e-6;
        for j in 0..24 {
            let (mut yp, mut ym) = (y0.clone(), y0.clone());
            yp[j] += h;
            ym[j] -= h;
            let (fp, fm) = (eval(&yp), eval(&ym));
            for i in 0..fp.len() {
                let num = (fp[i] - fm[i]) / (2.0 * h);
                let ana = if i < 3 {
                    lin[0].f[(i, j)]
                } else {
                    lin[2].f[(i - 3, j)]
                };
                assert!(
                    (num - ana).abs() < 1e-6 * (1.0 + ana.abs()),
                    "shift {shift}: row {i} col {j}: numerical {num}, analysis {ana}"
                );
            }
        }
    }
}

/// The shipped case-2 damper (four opposed actuators at the centres, effort weight
/// `rho = 1e-3`): its QP synthesizes `c_nr · 2 / (2 + rho)` of non-rotating damping, not
/// `c_nr`. By hand: `B` holds `±e_x`, `±e_y`, so `BᵀWB` has the eigenvalue 2 on the differences
/// of each opposed pair, and `L₁ = B (BᵀWB + ρ)⁻¹ Bᵀ = 2 / (2 + ρ)` on the lateral plane, 0
/// axially. The damper's closed loop (no attitude controller) equals the rotor with passive
/// non-rotating dampers of that coefficient, and differs from dampers of `c_nr` itself.
#[test]
fn shipped_case2_damper_acts_as_passive_damping_of_its_effective_coefficient() {
    use freerotor::control::analysis::{effective_damping, passive_equivalent};
    let (cfg, mut spec) = load(2);
    let sys = cfg.system.unwrap();
    spec.attitude = None;
    let d = &spec.dampers[0];
    let e = effective_damping(d);
    let rho = d.rho;
    assert_eq!(rho, 1e-3);
    assert!(e.isotropic);
    assert!(
        (e.lateral_gain - 2.0 / (2.0 + rho)).abs() < 1e-12,
        "{:e}",
        e.lateral_gain - 2.0 / (2.0 + rho)
    );
    assert!(e.axial_gain.abs() < 1e-12);
    assert!((e.lateral_beta.unwrap() - 2.0).abs() < 1e-9);
    assert!((e.lateral_n_s_m() - 500.0 * 2.0 / 2.001).abs() < 1e-9);

    let lateral = |ms: &freerotor::analysis::linear::ModeSet| -> Vec<num_complex::Complex64> {
        ms.modes
            .iter()
            .filter(|m| m.kind.family() == freerotor::analysis::linear::Family::Lateral)
            .map(|m| num_complex::Complex64::new(m.frequency_rad_s, m.decay_rate_1_s))
            .collect()
    };
    let cl = lateral(&closed_loop_modes(&sys, &spec, OMEGA).unwrap());
    let passive = passive_equivalent(&sys, &spec).unwrap();
    let pm = lateral(&modes(&passive, OMEGA).unwrap());
    assert_eq!(cl.len(), pm.len());
    match_eigs(&cl, &pm, 1e-8);
    // the forward translational whirl speed of the damped rotor (docs/control.md)
    let fwd = closed_loop_modes(&sys, &spec, OMEGA)
        .unwrap()
        .modes
        .into_iter()
        .find(|m| m.kind == ModeKind::Translational && m.direction == Direction::Forward)
        .unwrap();
    assert!(fwd.decay_rate_1_s > 10.0, "{}", fwd.decay_rate_1_s);

    // dampers of the configured c_nr are a different rotor: the largest change of a lateral
    // whirl speed is far above the 1e-8 the equivalence holds to
    let mut nominal = passive.clone();
    for x in nominal
        .dampers
        .iter_mut()
        .filter(|x| x.name.contains("_passive"))
    {
        x.damping_n_s_m = d.c_nr_n_s_m;
    }
    let nm = lateral(&modes(&nominal, OMEGA).unwrap());
    let worst = cl
        .iter()
        .map(|x| {
            nm.iter()
                .map(|y| (x - y).norm() / x.norm())
                .fold(f64::INFINITY, f64::min)
        })
        .fold(0.0, f64::max);
    assert!(worst > 1e-6, "{worst:e}");
}
