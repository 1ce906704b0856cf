//! Closed-loop runs of the nonlinear plant with the attitude controller and active damper.
//!
//! The whirl grows open loop and dies closed loop, the hold segments equal `integrate`, the
//! actuator limits hold, a failing QP runs on its fallback, and seeded noise is reproducible.

use freerotor::config::control::{load_with_control, ControlSpec};
use freerotor::control::closed_loop::{
    channels, relative_lateral_amplitude, relative_tilt_amplitude, run_channels, LoopOptions,
};
use freerotor::control::damper::{ActiveDamper, DamperSpec, QpStatus};
use freerotor::control::Controller;
use nalgebra::DVector;
use std::path::Path;

fn load(case: usize) -> (freerotor::config::Config, ControlSpec) {
    let (cfg, spec) =
        load_with_control(Path::new(&format!("config/closed_loop_case{case}.toml"))).unwrap();
    (cfg, spec.unwrap())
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

/// 2 s of the nonlinear plant; the relative whirl of the centres
/// grows open loop and dies closed loop (and case 4's relative tilt likewise).
#[test]
fn nonlinear_whirl_grows_open_and_decays_closed() {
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
fn hold_segments_agree_with_integrate() {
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

/// With the limits active the commands respect every constraint, step by step,
/// over a long run (5 s, 5000 QP steps).
#[test]
fn actuator_limits_respected_over_a_long_run() {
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
        .filter(|r| r[0] == Some(QpStatus::Solved))
        .count();
    assert!(solved + res.fallback_counts[0] as usize >= res.steps[1] as usize - 1);
}

/// A forced solver failure (an iteration limit of one) leaves the loop running on
/// the fallback command, which still respects the constraints; a non-finite measurement is
/// refused without a solve.
#[test]
fn forced_qp_failure_runs_on_the_fallback_command() {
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
    assert!(res
        .qp_status
        .iter()
        .any(|r| r[0] == Some(QpStatus::MaxIterations)));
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
fn seeded_noise_is_reproducible() {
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

/// A run without a log (a plant without end) keeps only its latest instant, overwritten in place,
/// and that instant is the last of the logged run to the bit.
#[test]
fn a_run_without_a_log_keeps_the_latest_instant_of_the_logged_run() {
    let (cfg, spec) = load(2);
    let sys = cfg.system.clone().unwrap();
    let y0 = cfg.initial_state.clone().unwrap();
    let opts = LoopOptions {
        duration_s: 0.05,
        ..cfg.loop_options(freerotor::model::system::Formulation::Nonlinear)
    };
    let run = |logging: bool| {
        let mut ch = freerotor::control::closed_loop::channels(&spec).unwrap();
        let mut st =
            freerotor::control::closed_loop::Stepper::new(&sys, &y0, &mut ch, opts.clone())
                .unwrap();
        st.set_logging(logging);
        loop {
            st.sample();
            if !st.advance().unwrap() {
                break;
            }
        }
        st.finish()
    };
    let (logged, latest) = (run(true), run(false));
    assert!(logged.traj.t.len() > 40);
    assert_eq!(latest.traj.t.len(), 1);
    assert_eq!(latest.traj.t[0], *logged.traj.t.last().unwrap());
    assert_eq!(latest.traj.y[0], *logged.traj.y.last().unwrap());
    assert_eq!(latest.commands[0], *logged.commands.last().unwrap());
    assert_eq!(latest.qp_status[0], *logged.qp_status.last().unwrap());
    assert_eq!(latest.steps, logged.steps);
}
