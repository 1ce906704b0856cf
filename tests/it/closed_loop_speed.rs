//! Issue 5, speed: the damper's exact unconstrained shortcut gives the QP's optimum, and the
//! per-component tolerances of the hold segments (rates against `atol · Ω`) converge to the
//! same closed-loop trajectory as a much tighter uniform tolerance.

use freerotor::config::control::{load_with_control, ControlSpec};
use freerotor::control::closed_loop::{
    channels, rate_atol_scale, relative_lateral_amplitude, run_channels, LoopOptions,
};
use freerotor::control::damper::{ActiveDamper, ActuatorSpec, DamperSpec, QpStatus};
use freerotor::control::{ClosedLoopResult, Controller};
use freerotor::model::system::System;
use nalgebra::{DVector, Vector3};
use rand::{Rng, SeedableRng};
use std::path::Path;

fn load(case: usize) -> (System, Vec<f64>, ControlSpec, (f64, f64)) {
    let (cfg, spec) =
        load_with_control(Path::new(&format!("config/closed_loop_case{case}.toml"))).unwrap();
    (
        cfg.system.unwrap(),
        cfg.initial_state.unwrap(),
        spec.unwrap(),
        (cfg.sim.rtol, cfg.sim.atol),
    )
}

fn run(
    sys: &System,
    y0: &[f64],
    spec: &ControlSpec,
    opts: &LoopOptions,
    shortcut: bool,
) -> ClosedLoopResult {
    let mut ch = channels(spec).unwrap();
    for c in ch.iter_mut() {
        c.controller.set_unconstrained_shortcut(shortcut);
    }
    run_channels(sys, y0, &mut ch, opts).unwrap()
}

/// Relative lateral displacement of the centres, `(X₂ − X₁, Y₂ − Y₁)`, per row.
fn rel_disp(res: &ClosedLoopResult) -> Vec<[f64; 2]> {
    res.traj
        .y
        .iter()
        .map(|y| [y[6] - y[0], y[7] - y[1]])
        .collect()
}

/// Largest difference of two runs' relative displacements, over `|r(0)|`; and the largest
/// difference relative to `|r(t)|` while `|r(t)| > 1e-3 |r(0)|`.
fn difference(a: &ClosedLoopResult, b: &ClosedLoopResult) -> (f64, f64) {
    let (ra, rb) = (rel_disp(a), rel_disp(b));
    assert_eq!(ra.len(), rb.len());
    let r0 = ra[0][0].hypot(ra[0][1]);
    let (mut e0, mut erel) = (0.0f64, 0.0f64);
    for (p, q) in ra.iter().zip(&rb) {
        let d = (p[0] - q[0]).hypot(p[1] - q[1]);
        let r = p[0].hypot(p[1]);
        e0 = e0.max(d / r0);
        if r > 1e-3 * r0 {
            erel = erel.max(d / r);
        }
    }
    (e0, erel)
}

/// The shortcut, where it is taken, returns the QP's optimum (Clarabel's command to its
/// accuracy, every constraint satisfied, zero gradient), and hands the steps where a
/// constraint binds to Clarabel; with `ρ = σ = 0` and redundant actuators it is unavailable.
#[test]
fn issue_5_unconstrained_shortcut_equals_clarabel() {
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

/// Case 2, 2 s closed loop: with the shortcut every step of the small whirl is unconstrained,
/// and the trajectory is that of Clarabel at every step (to Clarabel's accuracy).
#[test]
fn issue_5_shortcut_closed_loop_matches_clarabel() {
    let (sys, y0, spec, (rtol, atol)) = load(2);
    let opts = LoopOptions {
        duration_s: 2.0,
        rtol,
        atol,
        atol_scale: rate_atol_scale(&sys, 1000.0),
        ..LoopOptions::default()
    };
    let qp = run(&sys, &y0, &spec, &opts, false);
    let fast = run(&sys, &y0, &spec, &opts, true);
    let code = |s: QpStatus| s.code() as f64;
    assert!(qp.qp_status.iter().all(|r| r[0] == code(QpStatus::Solved)));
    assert!(fast
        .qp_status
        .iter()
        .all(|r| r[0] == code(QpStatus::Unconstrained)));
    let (e0, erel) = difference(&qp, &fast);
    assert!(e0 < 1e-8 && erel < 1e-5, "{e0:e} {erel:e}");
    let a = relative_lateral_amplitude(&sys, &fast.traj, 0, 1);
    assert!(a[a.len() - 1] < 1e-6 * a[0]);
}

/// The convergence check of docs/control.md: case 2, 2 s closed loop. The configured
/// tolerances with the rates measured against `atol · Ω` (`Ω` = 1000 rad/s) give the
/// trajectory of a uniform `rtol = 1e-12, atol = 1e-18` run to 1e-8 of the initial offset
/// (and to 1e-5 of the current whirl while it exceeds 1e-3 of the initial offset), like the
/// configured uniform tolerances, with about 40 % fewer right-hand-side evaluations.
#[test]
fn issue_5_rate_scaled_atol_converges() {
    let (sys, y0, spec, (rtol, atol)) = load(2);
    let uniform = LoopOptions {
        duration_s: 2.0,
        rtol,
        atol,
        ..LoopOptions::default()
    };
    let scaled = LoopOptions {
        atol_scale: rate_atol_scale(&sys, 1000.0),
        ..uniform.clone()
    };
    let tight = LoopOptions {
        rtol: 1e-12,
        atol: 1e-18,
        ..uniform.clone()
    };
    let reference = run(&sys, &y0, &spec, &tight, true);
    let u = run(&sys, &y0, &spec, &uniform, true);
    let s = run(&sys, &y0, &spec, &scaled, true);
    let (eu0, eurel) = difference(&reference, &u);
    let (es0, esrel) = difference(&reference, &s);
    assert!(eu0 < 1e-8 && eurel < 1e-5, "uniform: {eu0:e} {eurel:e}");
    assert!(es0 < 1e-8 && esrel < 1e-5, "scaled: {es0:e} {esrel:e}");
    assert!(
        (s.n_eval as f64) < 0.7 * u.n_eval as f64,
        "evaluations: scaled {}, uniform {}",
        s.n_eval,
        u.n_eval
    );
}

/// Clarabel's static KKT regularization is off for the study dampers (`H` positive definite,
/// ρ > 0), on for a singular `H` (ρ = σ = 0, opposed actuators). Off, every step is solved as
/// well as with it: the same status, an objective within Clarabel's gap tolerances (1e-8
/// relative plus 1e-8 absolute, for each of the two), the constraints within 1e-8 (its
/// feasibility tolerance) where the box and the budget bind; and the same command to 1e-6
/// where no constraint binds (there the optimum is well determined; where two constraints
/// bind at once, objectives within the tolerance allow commands apart by ~1e-5 N).
#[test]
fn issue_5_static_regularization_off_solves_as_well() {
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

/// `qp_shortcut = true` in a damper's table starts the damper with the shortcut on: the 2 s
/// case-2 closed loop then takes it at every step (no Clarabel solve), and the trajectory is
/// the one of the run with the shortcut turned on through the API.
#[test]
fn issue_5_qp_shortcut_config_key() {
    let path = "config/closed_loop_case2.toml";
    let src = std::fs::read_to_string(path).unwrap();
    assert!(src.contains("rho = 1.0e-3"));
    let with_key = src.replacen("rho = 1.0e-3", "rho = 1.0e-3\nqp_shortcut = true", 1);
    let (sys, y0, plain, (rtol, atol)) = load(2);
    assert!(!plain.dampers[0].qp_shortcut);
    let spec = freerotor::config::parse(path, &with_key)
        .unwrap()
        .control
        .unwrap();
    assert!(spec.dampers[0].qp_shortcut);
    let opts = LoopOptions {
        duration_s: 0.5,
        rtol,
        atol,
        ..LoopOptions::default()
    };
    let mut ch = channels(&spec).unwrap();
    let keyed = run_channels(&sys, &y0, &mut ch, &opts).unwrap();
    let api = run(&sys, &y0, &plain, &opts, true);
    assert_eq!(keyed.traj.y, api.traj.y);
    // every sampled step of the damper (its status column; NaN where it did not sample)
    let sampled: Vec<f64> = keyed
        .qp_status
        .iter()
        .map(|row| row[0])
        .filter(|v| !v.is_nan())
        .collect();
    assert!(sampled.len() >= 500);
    assert!(sampled
        .iter()
        .all(|v| *v == QpStatus::Unconstrained.code() as f64));
}

/// `[simulation] rate_atol_scale_1_s` gives the closed loop the rate-scaled tolerances of
/// `rate_atol_scale` (the same run as through the API, to the bit); a non-positive value is an
/// error naming the key and its line.
#[test]
fn issue_5_rate_atol_scale_config_key() {
    let path = "config/closed_loop_case2.toml";
    let src = std::fs::read_to_string(path).unwrap();
    let at = src.find("[simulation]").expect("a [simulation] table");
    let keyed = format!(
        "{}[simulation]\nrate_atol_scale_1_s = 1000.0{}",
        &src[..at],
        &src[at + "[simulation]".len()..]
    );
    let form = freerotor::model::system::Formulation::Nonlinear;
    let cfg = freerotor::config::parse(path, &keyed).unwrap();
    let (sys, y0, spec, (rtol, atol)) = load(2);
    let from_key = LoopOptions {
        duration_s: 0.3,
        ..cfg.loop_options(form)
    };
    assert_eq!(from_key.atol_scale, rate_atol_scale(&sys, 1000.0));
    let by_api = LoopOptions {
        duration_s: 0.3,
        rtol,
        atol,
        atol_scale: rate_atol_scale(&sys, 1000.0),
        ..LoopOptions::default()
    };
    let (a, b) = (
        run(&sys, &y0, &spec, &from_key, false),
        run(&sys, &y0, &spec, &by_api, false),
    );
    assert_eq!(a.traj.y, b.traj.y);
    assert_eq!(a.n_eval, b.n_eval);
    // without the key: uniform tolerances, and more work
    let (plain, _) = load_with_control(Path::new(path)).unwrap();
    let uniform = LoopOptions {
        duration_s: 0.3,
        ..plain.loop_options(form)
    };
    assert!(uniform.atol_scale.is_empty());
    assert!(run(&sys, &y0, &spec, &uniform, false).n_eval > a.n_eval);

    let bad = keyed.replace("rate_atol_scale_1_s = 1000.0", "rate_atol_scale_1_s = -1.0");
    let line = bad[..bad.find("rate_atol_scale_1_s").unwrap()]
        .matches('\n')
        .count()
        + 1;
    let msg = freerotor::config::parse(path, &bad)
        .unwrap_err()
        .to_string();
    assert!(
        msg.contains("simulation.rate_atol_scale_1_s") && msg.contains(&format!(":{line}:")),
        "{msg}"
    );
}
