//! Issue 5: the closed loop (attitude controller and active non-rotating damper).

use freerotor::analysis::linear::{eigenvalues, modes, Direction, LinearModel, ModeKind};
use freerotor::config::control::{load_with_control, parse_control, ControlSpec};
use freerotor::control::analysis::{
    c_nr_range, closed_loop_model, closed_loop_modes, delay_margins, discrete_modes,
    linear_controllers,
};
use freerotor::control::closed_loop::{
    channels, relative_lateral_amplitude, relative_tilt_amplitude, run_channels, LoopOptions,
};
use freerotor::control::damper::{ActiveDamper, ActuatorSpec, DamperSpec, QpStatus};
use freerotor::control::sensor::{measure_exact, Measurement};
use freerotor::control::Controller;
use freerotor::model::body::Kinematics;
use freerotor::model::element::{Anchor, Damper, DampingFrame};
use freerotor::reference::twin::paper_case;
use nalgebra::{DVector, Vector3};
use rand::{Rng, SeedableRng};
use std::path::Path;

use crate::common::match_eigs;

const OMEGA: f64 = 1000.0;

fn actuator(name: &str, p: [f64; 3], d: [f64; 3]) -> ActuatorSpec {
    ActuatorSpec {
        name: name.into(),
        point_m: Vector3::from(p),
        direction: Vector3::from(d),
        min_n: f64::NEG_INFINITY,
        max_n: f64::INFINITY,
        slew_n_s: f64::INFINITY,
    }
}

/// Six unlimited actuators (±x, ±y, ±z of the carrier) at each of `points`.
fn ideal_damper(points: &[[f64; 3]], c_nr: f64) -> DamperSpec {
    let mut acts = Vec::new();
    for (k, p) in points.iter().enumerate() {
        for (n, d) in [
            ("px", [1.0, 0.0, 0.0]),
            ("mx", [-1.0, 0.0, 0.0]),
            ("py", [0.0, 1.0, 0.0]),
            ("my", [0.0, -1.0, 0.0]),
            ("pz", [0.0, 0.0, 1.0]),
            ("mz", [0.0, 0.0, -1.0]),
        ] {
            acts.push(actuator(&format!("p{k}_{n}"), *p, d));
        }
    }
    DamperSpec {
        name: "ideal".into(),
        carrier: 0,
        other: 1,
        actuators: acts,
        c_nr_n_s_m: c_nr,
        cancel_rotating_n_s_m: 0.0,
        rho: 0.0,
        sigma: 0.0,
        weights: [1.0; 3],
        f_total_n: f64::INFINITY,
        rate_hz: 1000.0,
        delay_samples: 0,
        qp_max_iter: 100,
        compensate_hold: false,
        qp_shortcut: false,
    }
}

fn spec_of(dampers: Vec<DamperSpec>) -> ControlSpec {
    ControlSpec {
        carrier: 0,
        enabled: true,
        noise: Default::default(),
        attitude: None,
        dampers,
    }
}

fn kin_of(y: &[f64], n: usize) -> Vec<Kinematics<f64>> {
    let nd = 6 * n;
    (0..n)
        .map(|i| Kinematics::new(&y[6 * i..6 * i + 6], &y[nd + 6 * i..nd + 6 * i + 6]))
        .collect()
}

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

/// Must hold 1: unlimited actuators, ρ = σ = 0: the QP force equals the analytic non-rotating
/// damping force, computed here directly from the point velocities, at random states.
#[test]
fn issue_5_qp_force_equals_analytic_nonrotating_force() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    let pts = [[0.0, 0.0, 0.0], [0.0, 0.0, 0.25], [0.1, -0.2, -0.25]];
    let c_nr = 437.0;
    let spec = ideal_damper(&pts, c_nr);
    let mut d = ActiveDamper::new(spec.clone()).unwrap();
    let mut m = Measurement::default();
    for _ in 0..50 {
        let y = random_state(&mut rng);
        let kin = kin_of(&y, 2);
        measure_exact(0.0, &y[..6], &kin, 0, &d.sensor_points(), &mut m);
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
fn issue_5_qp_lateral_layout_gives_projected_force() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(55);
    let mut spec = ideal_damper(&[[0.0; 3]], 300.0);
    spec.actuators.retain(|a| a.direction.z == 0.0);
    assert_eq!(spec.actuators.len(), 4);
    let mut d = ActiveDamper::new(spec).unwrap();
    let mut m = Measurement::default();
    for _ in 0..20 {
        let y = random_state(&mut rng);
        let kin = kin_of(&y, 2);
        measure_exact(0.0, &y[..6], &kin, 0, &d.sensor_points(), &mut m);
        d.step(0.0, &m);
        let f = d.force();
        let want = kin[0].r * (-(kin[1].vel - kin[0].vel) * 300.0);
        let got = Vector3::new(f[0], f[1], f[2]);
        assert!(f[2].abs() < 1e-9 * want.norm());
        let rel = (got.xy() - want.xy()).norm() / want.xy().norm();
        assert!(rel < 1e-6, "{rel:e}");
    }
}

/// Must hold 2: the ideal damper (continuous, unlimited) gives the closed-loop eigenvalues of
/// the same rotor with passive non-rotating dampers of coefficient c_nr at the same points.
#[test]
fn issue_5_ideal_damper_equals_passive_nonrotating_damper() {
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
                a: Anchor::Body(
                    freerotor::model::body::BodyId::from_index(0),
                    Vector3::from(p),
                ),
                b: Anchor::Body(
                    freerotor::model::body::BodyId::from_index(1),
                    Vector3::from(p),
                ),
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

/// Must hold 3, linear part: open loop, the forward translational mode is unstable
/// (Table 3: −10.7 1/s for case 2); closed loop with the configured gains every mode decays,
/// continuous and sampled (1 kHz, zero-order hold).
#[test]
fn issue_5_paper_table3_closed_loop_linear_stability() {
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
        let r = c_nr_range(&sys, &spec, OMEGA, true).unwrap();
        assert!(r.nominal_stable && r.lower < 1.0 && r.upper > 1.0, "{r:?}");
        // the threshold of non-rotating damping: below the lower end the whirl is unstable
        let rc = c_nr_range(&sys, &spec, OMEGA, false).unwrap();
        assert!(rc.lower > 0.2 && rc.lower < 1.0, "{rc:?}");
        let dmg = delay_margins(&sys, &spec, OMEGA, 5).unwrap();
        assert!(dmg.iter().all(|(_, m, _)| m.is_some()));
    }
}

/// The linear controller maps of the analysis agree with the nonlinear control laws (sensor
/// model, target, attitude law) differentiated by central differences about steady spin.
#[test]
fn issue_5_linear_maps_match_nonlinear_laws() {
    use freerotor::control::attitude::AttitudeController;
    let (cfg, spec) = load(4);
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
        measure_exact(0.0, &y[..6], &kin, 0, &[], &mut m);
        let tau = att.law(&m);
        measure_exact(0.0, &y[..6], &kin, 0, &pts, &mut m);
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
                "row {i} col {j}: numerical {num}, analysis {ana}"
            );
        }
    }
}

fn run(
    case: usize,
    closed: bool,
    duration: f64,
) -> (
    freerotor::control::ClosedLoopResult,
    freerotor::model::system::System,
) {
    let (cfg, spec) = load(case);
    let sys = cfg.system.clone().unwrap();
    let y0 = cfg.initial_state.unwrap();
    let opts = LoopOptions {
        duration_s: duration,
        rtol: cfg.sim.rtol,
        atol: cfg.sim.atol,
        ..LoopOptions::default()
    };
    let mut ch = if closed {
        channels(&spec).unwrap()
    } else {
        Vec::new()
    };
    (run_channels(&sys, &y0, &mut ch, &opts).unwrap(), sys)
}

fn tail_max(v: &[f64]) -> f64 {
    v[v.len() * 9 / 10..].iter().cloned().fold(0.0, f64::max)
}

/// Must hold 3, nonlinear part: 2 s of the nonlinear plant; the relative whirl of the centres
/// grows open loop and dies closed loop (and case 4's relative tilt likewise).
#[test]
fn issue_5_nonlinear_whirl_grows_open_and_decays_closed() {
    for case in [2, 4] {
        let (open, sys) = run(case, false, 2.0);
        let (closed, _) = run(case, true, 2.0);
        assert!(open.stopped.is_none() && closed.stopped.is_none());
        assert!((closed.traj.t.last().unwrap() - 2.0).abs() < 1e-9);
        let ao = relative_lateral_amplitude(&sys, &open.traj, 0, 1);
        let ac = relative_lateral_amplitude(&sys, &closed.traj, 0, 1);
        assert!(
            tail_max(&ao) > 1e5 * ao[0],
            "case {case} open: {} -> {}",
            ao[0],
            tail_max(&ao)
        );
        assert!(
            tail_max(&ac) < 1e-3 * ac[0],
            "case {case} closed: {} -> {}",
            ac[0],
            tail_max(&ac)
        );
        if case == 4 {
            let to = relative_tilt_amplitude(&open.traj, 0, 1);
            let tc = relative_tilt_amplitude(&closed.traj, 0, 1);
            assert!(
                tail_max(&to) > 10.0 * to[0],
                "tilt open {} -> {}",
                to[0],
                tail_max(&to)
            );
            assert!(
                tail_max(&tc) < 1e-2 * tc[0],
                "tilt closed {} -> {}",
                tc[0],
                tail_max(&tc)
            );
        }
        assert!(closed.fallback_counts.iter().all(|&n| n == 0));
    }
}

/// The hold segments integrated directly equal `integrate::integrate` over the same segment.
#[test]
fn issue_5_segments_agree_with_integrate() {
    let (cfg, _) = load(2);
    let sys = cfg.system.unwrap();
    let y0 = cfg.initial_state.unwrap();
    let opts = LoopOptions {
        duration_s: 0.05,
        rtol: 1e-11,
        atol: 1e-15,
        ..LoopOptions::default()
    };
    // open loop through run_channels uses integrate(); a closed loop with a zero-gain damper
    // uses the segments
    let open = run_channels(&sys, &y0, &mut [], &opts).unwrap();
    let mut spec = load(2).1;
    spec.attitude = None;
    spec.dampers[0].c_nr_n_s_m = 0.0;
    let mut ch = channels(&spec).unwrap();
    let seg = run_channels(&sys, &y0, &mut ch, &opts).unwrap();
    let (a, b) = (open.traj.last(), seg.traj.last());
    for i in 0..24 {
        assert!(
            (a[i] - b[i]).abs() < 1e-8 * (1.0 + a[i].abs()),
            "{i}: {} {}",
            a[i],
            b[i]
        );
    }
}

fn limited_spec() -> (freerotor::model::system::System, Vec<f64>, ControlSpec) {
    let (cfg, mut spec) = load(2);
    let mut y0 = cfg.initial_state.unwrap();
    y0[6] = 2e-3; // 2 mm: the targets exceed the limits below
    for a in &mut spec.dampers[0].actuators {
        a.min_n = -1.5;
        a.max_n = 2.0;
        a.slew_n_s = 300.0;
    }
    spec.dampers[0].f_total_n = 2.5;
    spec.dampers[0].sigma = 0.1;
    (cfg.system.unwrap(), y0, spec)
}

fn check_constraints(
    res: &freerotor::control::ClosedLoopResult,
    d: &DamperSpec,
    off: usize,
) -> usize {
    let m = d.actuators.len();
    let dt = 1.0 / d.rate_hz;
    let tol = 1e-6;
    let mut active = 0;
    for k in 1..res.commands.len() {
        let (u, up) = (
            &res.commands[k][off..off + m],
            &res.commands[k - 1][off..off + m],
        );
        let norm = u.iter().map(|v| v * v).sum::<f64>().sqrt();
        assert!(norm <= d.f_total_n * (1.0 + tol), "step {k}: |u| = {norm}");
        if norm > d.f_total_n * (1.0 - 1e-3) {
            active += 1;
        }
        for j in 0..m {
            let a = &d.actuators[j];
            assert!(
                u[j] >= a.min_n - tol && u[j] <= a.max_n + tol,
                "step {k}: u{j} = {}",
                u[j]
            );
            assert!(
                (u[j] - up[j]).abs() <= a.slew_n_s * dt + tol,
                "step {k}: slew of u{j}"
            );
            if u[j] >= a.max_n - 1e-3
                || u[j] <= a.min_n + 1e-3
                || (u[j] - up[j]).abs() >= a.slew_n_s * dt - 1e-3
            {
                active += 1;
            }
        }
    }
    active
}

/// Must hold 4a: with the limits active the commands respect every constraint, step by step,
/// over a long run (5 s, 5000 QP steps).
#[test]
fn issue_5_limits_respected_over_long_run() {
    let (sys, y0, spec) = limited_spec();
    let opts = LoopOptions {
        duration_s: 5.0,
        rtol: 1e-8,
        atol: 1e-12,
        ..LoopOptions::default()
    };
    let mut ch = channels(&spec).unwrap();
    let res = run_channels(&sys, &y0, &mut ch, &opts).unwrap();
    assert!(res.stopped.is_none());
    let active = check_constraints(&res, &spec.dampers[0], 3);
    assert!(active > 100, "the limits were active only {active} times");
    let solved = res
        .qp_status
        .iter()
        .filter(|r| r[0] == QpStatus::Solved.code() as f64)
        .count();
    assert!(solved + res.fallback_counts[0] as usize >= res.steps[1] as usize - 1);
}

/// Must hold 4b: a forced solver failure (an iteration limit of one) leaves the loop running on
/// the fallback command, which still respects the constraints; a non-finite measurement is
/// refused without a solve.
#[test]
fn issue_5_forced_solver_failure_runs_on_fallback() {
    let (sys, y0, mut spec) = limited_spec();
    spec.dampers[0].qp_max_iter = 1;
    let opts = LoopOptions {
        duration_s: 0.3,
        rtol: 1e-8,
        atol: 1e-12,
        ..LoopOptions::default()
    };
    let mut ch = channels(&spec).unwrap();
    let res = run_channels(&sys, &y0, &mut ch, &opts).unwrap();
    assert!((res.traj.t.last().unwrap() - 0.3).abs() < 1e-9);
    assert!(
        res.fallback_counts[0] > 100,
        "fallbacks: {}",
        res.fallback_counts[0]
    );
    let max_it = QpStatus::MaxIterations.code() as f64;
    assert!(res.qp_status.iter().any(|r| r[0] == max_it));
    check_constraints(&res, &spec.dampers[0], 3);

    let mut d = ActiveDamper::new(spec.dampers[0].clone()).unwrap();
    let out = d.solve_for(&DVector::from_element(3, f64::NAN));
    assert_eq!(out.status, QpStatus::InvalidInput);
    assert!(out.fallback && d.command().iter().all(|v| *v == 0.0));
    // after restoring the iteration limit the same damper solves again
    d.set_max_iter(100).unwrap();
    let out = d.solve_for(&DVector::from_vec(vec![0.1, -0.05, 0.0]));
    assert_eq!(out.status, QpStatus::Solved);
    assert_eq!(d.fallback_count, 1);
}

/// Noise and delay change the run but keep it deterministic (same seed, same commands).
#[test]
fn issue_5_seeded_noise_is_reproducible() {
    let (cfg, mut spec) = load(2);
    let sys = cfg.system.unwrap();
    let y0 = cfg.initial_state.unwrap();
    spec.noise.displacement_m = 1e-10;
    spec.noise.velocity_m_s = 1e-9;
    spec.noise.rate_rad_s = 1e-4;
    spec.noise.seed = 42;
    spec.dampers[0].delay_samples = 1;
    let opts = LoopOptions {
        duration_s: 0.05,
        ..LoopOptions::default()
    };
    let a = freerotor::control::run_closed_loop(&sys, &y0, &spec, &opts).unwrap();
    let b = freerotor::control::run_closed_loop(&sys, &y0, &spec, &opts).unwrap();
    assert_eq!(a.commands, b.commands);
    spec.noise.seed = 43;
    let c = freerotor::control::run_closed_loop(&sys, &y0, &spec, &opts).unwrap();
    assert_ne!(a.commands, c.commands);
}

fn config_error(replace: &str, with: &str) -> (String, usize) {
    let path = "config/closed_loop_case2.toml";
    let src = std::fs::read_to_string(path).unwrap();
    assert!(src.contains(replace), "{replace}");
    let bad = src.replacen(replace, with, 1);
    // the line where the replacement first differs from the original
    let common = replace
        .bytes()
        .zip(with.bytes())
        .take_while(|(a, b)| a == b)
        .count();
    let at = bad.find(with).unwrap() + common;
    let line = bad[..at].matches('\n').count() + 1;
    let (cfg, _) = load(2);
    let e = match parse_control(path, &bad, &cfg.system.unwrap()) {
        Ok(_) => panic!("`{with}` was accepted"),
        Err(e) => e,
    };
    (e.to_string(), line)
}

/// Must hold 5: bad controller settings give errors naming the key and the line.
#[test]
fn issue_5_bad_settings_name_key_and_line() {
    let cases = [
        (
            "kd_n_m_s = 0.02",
            "kd_n_m_s = -0.02",
            "control.attitude.kd_n_m_s",
            ">= 0",
        ),
        (
            "kp_n_m = 5.0",
            "kp_n_m = -5.0",
            "control.attitude.kp_n_m",
            ">= 0",
        ),
        (
            "c_nr_n_s_m = 500.0",
            "c_nr_n_s_m = -1.0",
            "control.damper[0].c_nr_n_s_m",
            ">= 0",
        ),
        (
            "min_n = -50.0",
            "min_n = 60.0",
            "control.damper[0].actuator[0].min_n",
            "min_n <= max_n",
        ),
        (
            "rate_hz = 1000.0\ndelay",
            "rate_hz = 0.0\ndelay",
            "control.attitude.rate_hz",
            "> 0 Hz",
        ),
        (
            "\"centre\"\nbody = \"body2\"",
            "\"centre\"\nbody = \"body3\"",
            "control.damper[0].body",
            "`body1`, `body2`",
        ),
        (
            "carrier = \"body1\"",
            "carrier = \"rotor\"",
            "control.carrier",
            "`body1`",
        ),
        (
            "slew_n_s = 1.0e5",
            "slew_n_s = 0.0",
            "control.damper[0].actuator[0].slew_n_s",
            "> 0 N/s",
        ),
        (
            "f_total_n = 80.0",
            "f_total_n = -3.0",
            "control.damper[0].f_total_n",
            "> 0 N",
        ),
        (
            "rho = 1.0e-3",
            "rho = -1.0",
            "control.damper[0].rho",
            ">= 0",
        ),
    ];
    for (from, to, key, allowed) in cases {
        let (msg, line) = config_error(from, to);
        assert!(msg.contains(&format!("key `{key}`")), "{msg}");
        assert!(msg.contains(&format!(":{line}:")), "line {line}: {msg}");
        assert!(msg.contains(allowed), "{msg}");
    }
    // damper rate: a second rate_hz key
    let (msg, line) = config_error(
        "rate_hz = 1000.0\ndelay_samples = 0\nc_nr",
        "rate_hz = -10.0\ndelay_samples = 0\nc_nr",
    );
    assert!(
        msg.contains("control.damper[0].rate_hz") && msg.contains(&format!(":{line}:")),
        "{msg}"
    );
    // the shortcut asked for where H = BᵀWB is singular (ρ = σ = 0, opposed actuators): the
    // error is on the qp_shortcut line, one below the changed rho
    let (msg, line) = config_error("rho = 1.0e-3", "rho = 0.0\nqp_shortcut = true");
    assert!(
        msg.contains("key `control.damper[0].qp_shortcut`")
            && msg.contains(&format!(":{}:", line + 1))
            && msg.contains("rho > 0 or sigma > 0"),
        "{msg}"
    );
    // unknown keys are refused by the raw mirror, with the line
    let (msg, _) = config_error("kp_n_m = 5.0", "kp_n_m = 5.0\nkp_gain = 1.0");
    assert!(msg.contains("kp_gain") && msg.contains("line"), "{msg}");
    // a damper on the carrier itself
    let (msg, _) = config_error(
        "\"centre\"\nbody = \"body2\"",
        "\"centre\"\nbody = \"body1\"",
    );
    assert!(
        msg.contains("control.damper[0].body") && msg.contains("another body"),
        "{msg}"
    );
}
