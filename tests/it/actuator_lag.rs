//! Actuators with a finite bandwidth (a first-order lag sampled at the control rate): the
//! sampled loop's margins fall as the bandwidth falls, and the linear analysis of the lagged
//! loop predicts the decay of the nonlinear plant's whirl under the lagged damper.

use crate::common::closed_loop_modes;
use freerotor::analysis::linear::{Direction, ModeKind};
use freerotor::config::control::load_with_control;
use freerotor::control::analysis::discrete_modes;
use freerotor::control::ControlSpec;
use freerotor::model::system::System;
use num_complex::Complex64 as C64;
use std::path::Path;

fn case2() -> (System, ControlSpec, freerotor::config::Config) {
    let (cfg, spec) = load_with_control(Path::new("config/closed_loop_case2.toml")).unwrap();
    let mut spec = spec.unwrap();
    spec.attitude = None;
    (cfg.system.clone().unwrap(), spec, cfg)
}

/// The sampled loop's forward translational whirl (the mode the damper acts on): the sampled
/// eigenvalue nearest the continuous loop's.
fn forward_translational(sys: &System, spec: &ControlSpec, w: f64) -> C64 {
    let c = closed_loop_modes(sys, spec, w)
        .unwrap()
        .modes
        .into_iter()
        .find(|m| m.kind == ModeKind::Translational && m.direction == Direction::Forward)
        .unwrap();
    let c = C64::new(c.frequency_rad_s, c.decay_rate_1_s);
    discrete_modes(sys, spec, w, 1.0, &[0])
        .unwrap()
        .into_iter()
        .map(|m| m.lambda)
        .min_by(|a, b| (a - c).norm().total_cmp(&(b - c).norm()))
        .unwrap()
}

/// At 300 rad/s (where the ideal damper tolerates 4 extra samples of delay), slower actuators
/// give a less damped forward whirl and a smaller delay margin: 20.82 1/s and 4 samples ideal,
/// 13.2 1/s and 3 samples at 100 Hz, 3.6 1/s and 1 sample at 30 Hz.
#[test]
fn margins_fall_as_the_actuator_bandwidth_falls() {
    let (sys, spec, _) = case2();
    let w = 300.0;
    let mut last: Option<(f64, usize)> = None;
    let mut ideal = None;
    for bw in [f64::INFINITY, 1000.0, 300.0, 100.0, 30.0] {
        let mut s = spec.clone();
        s.dampers[0].bandwidth_hz = bw;
        let decay = forward_translational(&sys, &s, w).im;
        let margin = freerotor::control::ClosedLoop::new(&sys, &s)
            .unwrap()
            .delay_margins(w, 20)
            .unwrap()[0]
            .extra_samples
            .unwrap();
        if let Some((d0, m0)) = last {
            assert!(decay < d0, "{bw} Hz: decay {decay} not below {d0}");
            assert!(margin <= m0, "{bw} Hz: margin {margin} above {m0}");
        }
        ideal.get_or_insert((decay, margin));
        last = Some((decay, margin));
    }
    let (ideal, last) = (ideal.unwrap(), last.unwrap());
    assert!(
        last.0 < 0.25 * ideal.0 && last.1 + 2 < ideal.1,
        "{ideal:?} {last:?}"
    );
}

/// The nonlinear plant under the lagged damper (100 Hz actuators, 1 kHz control, 300 rad/s):
/// the relative whirl of the centres, started as a 1 µm offset, decays at the rate the linear
/// analysis of the sampled, lagged loop gives for the forward translational mode (13.2 1/s),
/// fitted by least squares to the logarithm of its amplitude over 0.3–0.9 s, within 2 %; with
/// ideal actuators both give 20.8 1/s.
#[test]
fn nonlinear_whirl_decays_as_the_lagged_linear_analysis_predicts() {
    use freerotor::control::closed_loop::{
        channels, relative_lateral_amplitude, run_channels, LoopOptions,
    };
    let (sys, spec, cfg) = case2();
    let w = 300.0;
    let nd = sys.n_dof();
    let mut y0 = cfg.initial_state.clone().unwrap();
    for b in 0..sys.n_bodies() {
        y0[6 * b + 4] = 0.0; // no initial tilt
        y0[nd + 6 * b + 5] = w;
    }
    y0[6] += 1e-6; // body 2 offset along X
    for bw in [100.0, f64::INFINITY] {
        let mut s = spec.clone();
        s.dampers[0].bandwidth_hz = bw;
        let predicted = forward_translational(&sys, &s, w).im;
        let opts = LoopOptions {
            duration_s: 0.9,
            rtol: cfg.sim.rtol,
            atol: cfg.sim.atol,
            ..LoopOptions::default()
        };
        let mut ch = channels(&s).unwrap();
        let r = run_channels(&sys, &y0, &mut ch, &opts).unwrap();
        assert!(r.stopped.is_none());
        let amp = relative_lateral_amplitude(&sys, &r.traj, 0, 1);
        let pts: Vec<(f64, f64)> = r
            .traj
            .t
            .iter()
            .zip(&amp)
            .filter(|(t, _)| **t >= 0.3)
            .map(|(t, a)| (*t, a.ln()))
            .collect();
        let n = pts.len() as f64;
        let (mt, my) = pts
            .iter()
            .fold((0.0, 0.0), |a, p| (a.0 + p.0 / n, a.1 + p.1 / n));
        let (sxy, sxx) = pts.iter().fold((0.0, 0.0), |a, p| {
            (a.0 + (p.0 - mt) * (p.1 - my), a.1 + (p.0 - mt) * (p.0 - mt))
        });
        let fitted = -sxy / sxx;
        let rel = (fitted - predicted).abs() / predicted;
        println!("{bw} Hz: fitted {fitted} 1/s, linear {predicted} 1/s ({rel:e})");
        assert!(
            rel < 0.02,
            "{bw} Hz: fitted {fitted} 1/s, linear {predicted} 1/s ({rel:e})"
        );
    }
}
