//! The active damper's QP against the analytic damping force and against Clarabel.
//!
//! Its force is the analytic non-rotating damping force, the unconstrained shortcut gives
//! Clarabel's optimum, and the solves without static regularization are as good.

use freerotor::control::damper::{ActiveDamper, ActuatorSpec, DamperSpec, QpStatus};
use freerotor::control::sensor::{measure_exact, Measurement};
use freerotor::control::Controller;
use freerotor::model::body::BodyId;
use nalgebra::{DVector, Vector3};
use rand::{Rng, SeedableRng};

use crate::common::{ideal_damper, kin_of};

fn random_state(rng: &mut impl Rng) -> Vec<f64> {
    let mut y = vec![0.0; 25];
    for i in 0..2 {
        for k in 0..3 {
            y[6 * i + k] = rng.gen_range(-0.01..0.01);
            y[12 + 6 * i + k] = rng.gen_range(-0.5..0.5);
        }
        y[6 * i + 3] = rng.gen_range(-0.3..0.3);
        y[6 * i + 4] = rng.gen_range(-0.3..0.3);
        y[6 * i + 5] = rng.gen_range(-3.0..3.0);
        y[12 + 6 * i + 3] = rng.gen_range(-20.0..20.0);
        y[12 + 6 * i + 4] = rng.gen_range(-20.0..20.0);
        y[12 + 6 * i + 5] = rng.gen_range(500.0..1500.0);
    }
    y
}

/// The carrier of the dampers of these tests.
const CARRIER: BodyId = BodyId::from_index(0);

/// Unlimited actuators, ρ = σ = 0: the QP force equals the analytic non-rotating
/// damping force, computed here directly from the point velocities, at random states.
#[test]
fn qp_force_equals_analytic_nonrotating_force() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    let pts = [[0.0, 0.0, 0.0], [0.0, 0.0, 0.25], [0.1, -0.2, -0.25]];
    let c_nr = 437.0;
    let spec = ideal_damper(&pts, c_nr);
    let mut d = ActiveDamper::new(spec.clone()).unwrap();
    let mut m = Measurement::default();
    for _ in 0..50 {
        let y = random_state(&mut rng);
        let kin = kin_of(&y, 2);
        measure_exact(0.0, &y[..6], &kin, CARRIER, &d.sensor_points(), &mut m);
        let info = d.step(0.0, &m);
        assert_eq!(info.qp.unwrap().status, QpStatus::Solved);
        let f = d.force();
        for (k, p) in pts.iter().enumerate() {
            let p = Vector3::from(*p);
            let (_, va, _) = kin[0].point(&p);
            let (_, vb, _) = kin[1].point(&p);
            // force on body 2 of a passive inertial damper (A34), in carrier axes
            let want = kin[0].r * (-(vb - va) * c_nr);
            let got = Vector3::new(f[3 * k], f[3 * k + 1], f[3 * k + 2]);
            let rel = (got - want).norm() / want.norm();
            assert!(rel < 1e-6, "point {k}: {got} against {want} ({rel:e})");
        }
    }
    assert_eq!(d.fallback_count, 0);
}

/// With four lateral actuators the force is the analytic force projected on the carrier's
/// x–y plane (what B can produce), again to 1e-6.
#[test]
fn qp_lateral_layout_gives_projected_force() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(55);
    let mut spec = ideal_damper(&[[0.0; 3]], 300.0);
    spec.actuators.retain(|a| a.direction.z == 0.0);
    assert_eq!(spec.actuators.len(), 4);
    let mut d = ActiveDamper::new(spec).unwrap();
    let mut m = Measurement::default();
    for _ in 0..20 {
        let y = random_state(&mut rng);
        let kin = kin_of(&y, 2);
        measure_exact(0.0, &y[..6], &kin, CARRIER, &d.sensor_points(), &mut m);
        d.step(0.0, &m);
        let f = d.force();
        let want = kin[0].r * (-(kin[1].vel - kin[0].vel) * 300.0);
        let got = Vector3::new(f[0], f[1], f[2]);
        assert!(f[2].abs() < 1e-9 * want.norm());
        let rel = (got.xy() - want.xy()).norm() / want.xy().norm();
        assert!(rel < 1e-6, "{rel:e}");
    }
}

use crate::common::closed_loop_case as load;

/// The shortcut, where it is taken, returns the QP's optimum (Clarabel's command to its
/// accuracy, every constraint satisfied, zero gradient), and hands the steps where a
/// constraint binds to Clarabel; with `ρ = σ = 0` and redundant actuators it is unavailable.
#[test]
fn unconstrained_shortcut_equals_clarabel() {
    let (_, _, spec, _) = load(2);
    let mut d = spec.dampers[0].clone();
    // smoothing on, so that u_prev enters the minimizer, and limits that bind for large targets
    d.sigma = 0.05;
    for a in &mut d.actuators {
        a.min_n = -15.0;
        a.max_n = 20.0;
        a.slew_n_s = 8000.0;
    }
    d.f_total_n = 25.0;
    let mut qp = ActiveDamper::new(d.clone()).unwrap();
    let mut fast = ActiveDamper::new(d.clone()).unwrap();
    assert!(fast.set_unconstrained_shortcut(true));
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(17);
    let b = qp.b_matrix().clone();
    let w = DVector::from_fn(3, |i, _| d.weights[i]);
    let (mut taken, mut passed) = (0, 0);
    for k in 0..400 {
        let scale = if k % 4 == 3 { 40.0 } else { 2.0 };
        let f = DVector::from_fn(3, |_, _| scale * rng.gen_range(-1.0..1.0));
        let u_prev = fast.command().to_vec();
        let a = qp.solve_for(&f);
        let o = fast.solve_for(&f);
        assert_eq!(a.status, QpStatus::Solved);
        assert!(!o.fallback);
        let (ua, uo) = (qp.command(), fast.command());
        for j in 0..ua.len() {
            assert!(
                (ua[j] - uo[j]).abs() <= 1e-6 * (1.0 + ua[j].abs()),
                "step {k}: u{j} {} (Clarabel) against {} ({:?})",
                ua[j],
                uo[j],
                o.status
            );
        }
        if o.status == QpStatus::Unconstrained {
            taken += 1;
            // stationarity of the unconstrained objective: 2 Bᵀ W (B u − f) + 2ρ u + 2σ (u − u_prev)
            let u = DVector::from_column_slice(uo);
            let up = DVector::from_column_slice(&u_prev);
            let r = &b * &u - &f;
            let g = b.transpose() * r.component_mul(&w) + &u * d.rho + (&u - &up) * d.sigma;
            assert!(g.amax() < 1e-9 * (1.0 + f.amax()), "step {k}: gradient {g}");
            let (lb, ub) = fast.last_bounds();
            assert!(uo
                .iter()
                .zip(lb.iter().zip(ub))
                .all(|(v, (l, h))| v >= l && v <= h));
            assert!(u.norm() <= d.f_total_n);
        } else {
            assert_eq!(o.status, QpStatus::Solved);
            passed += 1;
        }
    }
    assert!(
        taken > 100 && passed > 100,
        "shortcut {taken}, Clarabel {passed}"
    );
    assert_eq!(fast.solves, passed as u64);
    assert_eq!(
        fast.status_counts[QpStatus::Unconstrained.code()],
        taken as u64
    );

    // ρ = σ = 0 with opposed actuators: H = BᵀWB is singular, no shortcut, Clarabel every step
    let act = |name: &str, d: [f64; 3]| ActuatorSpec {
        name: name.into(),
        point_m: Vector3::zeros(),
        other_point_m: Vector3::zeros(),
        direction: Vector3::from(d),
        min_n: f64::NEG_INFINITY,
        max_n: f64::INFINITY,
        slew_n_s: f64::INFINITY,
    };
    let ideal = DamperSpec {
        actuators: vec![act("px", [1.0, 0.0, 0.0]), act("mx", [-1.0, 0.0, 0.0])],
        rho: 0.0,
        sigma: 0.0,
        f_total_n: f64::INFINITY,
        ..d
    };
    let mut di = ActiveDamper::new(ideal).unwrap();
    assert!(!di.set_unconstrained_shortcut(true));
    let out = di.solve_for(&DVector::from_vec(vec![1.0, 0.0, 0.0]));
    assert_eq!(out.status, QpStatus::Solved);
}

/// Clarabel's static KKT regularization is off for the study dampers (`H` positive definite,
/// ρ > 0), on for a singular `H` (ρ = σ = 0, opposed actuators). Off, every step is solved as
/// well as with it: the same status, an objective within Clarabel's gap tolerances (1e-8
/// relative plus 1e-8 absolute, for each of the two), the constraints within 1e-8 (its
/// feasibility tolerance) where the box and the budget bind; and the same command to 1e-6
/// where no constraint binds (there the optimum is well determined; where two constraints
/// bind at once, objectives within the tolerance allow commands apart by ~1e-5 N).
#[test]
fn static_regularization_off_solves_as_well() {
    for case in [2, 4] {
        let (_, _, spec, _) = load(case);
        let d = spec.dampers.last().unwrap().clone();
        let dim = 3 * d.points().0.len();
        let mut off = ActiveDamper::new(d.clone()).unwrap();
        assert!(!off.static_regularization(), "case {case}");
        let mut on = ActiveDamper::with_static_regularization(d.clone(), true).unwrap();
        let b = on.b_matrix().clone();
        let w = DVector::from_fn(dim, |i, _| d.weights[i % 3]);
        // σ = 0 in both studies, so the objective does not depend on the previous command
        assert_eq!(d.sigma, 0.0);
        let objective = |u: &[f64], f: &DVector<f64>| {
            let u = DVector::from_column_slice(u);
            let r = &b * &u - f;
            r.component_mul(&r).dot(&w) + d.rho * u.norm_squared()
        };
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(23 + case as u64);
        let (mut binding, mut free) = (0, 0);
        for k in 0..1500 {
            // every third target large enough for the box or the budget to bind
            let scale = if k % 3 == 2 { 2.4 } else { 0.8 } * d.actuators[0].max_n;
            let a = 0.96 * k as f64;
            let f = DVector::from_fn(dim, |i, _| {
                let base = [a.cos(), a.sin(), 0.0][i % 3];
                scale * (base + 0.3 * rng.gen_range(-1.0..1.0))
            });
            let (o_on, o_off) = (on.solve_for(&f), off.solve_for(&f));
            assert_eq!(o_on.status, QpStatus::Solved, "case {case} step {k}");
            assert_eq!(o_off.status, QpStatus::Solved, "case {case} step {k}");
            let (ua, ub) = (on.command(), off.command());
            let (ja, jb) = (objective(ua, &f), objective(ub, &f));
            assert!(
                (ja - jb).abs() <= 2e-8 * ja.abs().max(jb.abs()) + 2e-8,
                "case {case} step {k}: objective {ja} (regularized) against {jb}"
            );
            let (lb, hb) = off.last_bounds();
            for (j, v) in ub.iter().enumerate() {
                assert!(
                    *v >= lb[j] - 1e-8 * (1.0 + lb[j].abs())
                        && *v <= hb[j] + 1e-8 * (1.0 + hb[j].abs()),
                    "case {case} step {k}: u{j} = {v} outside [{}, {}]",
                    lb[j],
                    hb[j]
                );
            }
            let norm = ub.iter().map(|v| v * v).sum::<f64>().sqrt();
            assert!(
                norm <= d.f_total_n * (1.0 + 1e-8),
                "case {case} step {k}: |u| {norm}"
            );
            let at_limit = |u: &[f64]| {
                u.iter().enumerate().any(|(j, v)| {
                    (v - lb[j]).abs() < 1e-6 * (1.0 + lb[j].abs())
                        || (v - hb[j]).abs() < 1e-6 * (1.0 + hb[j].abs())
                }) || u.iter().map(|v| v * v).sum::<f64>().sqrt() > d.f_total_n * (1.0 - 1e-6)
            };
            if at_limit(ua) || at_limit(ub) {
                binding += 1;
                continue;
            }
            free += 1;
            for j in 0..ua.len() {
                assert!(
                    (ua[j] - ub[j]).abs() <= 1e-6 * (1.0 + ua[j].abs()),
                    "case {case} step {k}: u{j} {} (regularized) against {}",
                    ua[j],
                    ub[j]
                );
            }
        }
        assert!(
            binding > 100 && free > 100,
            "case {case}: {binding} binding steps, {free} free"
        );
    }

    let (_, _, spec, _) = load(2);
    let act = |name: &str, d: [f64; 3]| ActuatorSpec {
        name: name.into(),
        point_m: Vector3::zeros(),
        other_point_m: Vector3::zeros(),
        direction: Vector3::from(d),
        min_n: -10.0,
        max_n: 10.0,
        slew_n_s: f64::INFINITY,
    };
    let singular = DamperSpec {
        actuators: vec![act("px", [1.0, 0.0, 0.0]), act("mx", [-1.0, 0.0, 0.0])],
        rho: 0.0,
        sigma: 0.0,
        ..spec.dampers[0].clone()
    };
    assert!(ActiveDamper::new(singular).unwrap().static_regularization());
}
