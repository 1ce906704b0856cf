//! Sensor biases and command quantization: what the linear analysis says of each, against the
//! nonlinear plant under the sampled loop (case 2, the damper alone, no attitude controller).

use freerotor::config::control::load_with_control;
use freerotor::control::analysis::quantizer_gain;
use freerotor::control::closed_loop::{channels, run_channels, LoopOptions};
use freerotor::control::ControlSpec;
use freerotor::model::system::System;
use nalgebra::Vector3;
use std::path::Path;

fn case2() -> (System, ControlSpec, freerotor::config::Config) {
    let (cfg, spec) = load_with_control(Path::new("config/closed_loop_case2.toml")).unwrap();
    let mut spec = spec.unwrap();
    spec.attitude = None;
    (cfg.system.clone().unwrap(), spec, cfg)
}

/// Steady spin at `w` (no offset, no tilt).
fn steady(sys: &System, cfg: &freerotor::config::Config, w: f64) -> Vec<f64> {
    let nd = sys.n_dof();
    let mut y0 = cfg.initial_state.clone().unwrap();
    for b in 0..sys.n_bodies() {
        // lateral offsets and tilts cleared (the twin's centres coincide at rest), rates zero
        for c in [0, 1, 3, 4] {
            y0[6 * b + c] = 0.0;
        }
        for c in 0..5 {
            y0[nd + 6 * b + c] = 0.0;
        }
        y0[nd + 6 * b + 5] = w;
    }
    y0
}

/// The relative displacement of body 2's centre from body 1's, in body 1's frame, at the end
/// of a run (what the damper's sensor sees, bias aside).
fn relative_in_carrier(y: &[f64]) -> Vector3<f64> {
    let d = Vector3::new(y[6] - y[0], y[7] - y[1], y[8] - y[2]);
    // body 1's rotation (A1-A3): nearly a turn by its spin angle about Z
    let th = y[5];
    let (s, c) = th.sin_cos();
    Vector3::new(c * d.x + s * d.y, -s * d.x + c * d.y, d.z)
}

#[test]
fn a_sensor_bias_leaves_the_steady_offset_and_force_the_linear_analysis_predicts() {
    let (sys, mut spec, cfg) = case2();
    let w = 1000.0;
    spec.noise.bias.velocity_m_s = Vector3::new(1e-4, -5e-5, 0.0);
    spec.noise.bias.displacement_m = Vector3::new(0.0, 2e-7, 0.0);
    let cl = freerotor::control::ClosedLoop::new(&sys, &spec).unwrap();
    let pred = cl
        .bias_response(freerotor::control::Loop::Sampled, w)
        .unwrap();
    let cont = cl
        .bias_response(freerotor::control::Loop::Continuous, w)
        .unwrap();
    println!("continuous {:?}", cont.dampers[0].1[0]);
    let (r_pred, g_pred) = pred.dampers[0].1[0];
    let y0 = steady(&sys, &cfg, w);
    let opts = LoopOptions {
        duration_s: 2.0,
        rtol: cfg.sim.rtol,
        atol: cfg.sim.atol,
        ..LoopOptions::default()
    };
    let mut ch = channels(&spec).unwrap();
    let r = run_channels(&sys, &y0, &mut ch, &opts).unwrap();
    assert!(r.stopped.is_none());
    let y = r.traj.y.last().unwrap();
    let r_sim = relative_in_carrier(y);
    let u_sim: Vec<f64> = r.commands.last().unwrap().clone();
    let u_norm = u_sim.iter().map(|u| u * u).sum::<f64>().sqrt();
    println!(
        "predicted r {r_pred:?} g {g_pred:?} |u| {}; simulated r {r_sim:?} u {u_sim:?} |u| {u_norm}",
        pred.actuator_forces_n[0].2
    );
    let rel = (r_sim - r_pred).norm() / r_pred.norm();
    assert!(rel < 1e-6, "offset {r_sim:?} vs {r_pred:?} ({rel:e})");
    let rel_u = (u_norm - pred.actuator_forces_n[0].2).abs() / u_norm;
    assert!(
        rel_u < 1e-6,
        "force {u_norm} vs {} ({rel_u:e})",
        pred.actuator_forces_n[0].2
    );
}

/// The describing function of the quantizer by hand: nothing below half a step; on the first
/// level `N(a) = (4q/(πa)) √(1 − (q/2a)²)`, whose peak `4/π` is at `a = q/√2`; 1 far above.
#[test]
fn quantizer_describing_function_by_hand() {
    let q = 0.3;
    assert_eq!(quantizer_gain(0.49 * q, q), 0.0);
    let a = q / 2f64.sqrt();
    assert!((quantizer_gain(a, q) - 4.0 / std::f64::consts::PI).abs() < 1e-12);
    let a = 1.2 * q;
    let hand = 4.0 * q / (std::f64::consts::PI * a) * (1.0 - (q / (2.0 * a)).powi(2)).sqrt();
    assert!((quantizer_gain(a, q) - hand).abs() < 1e-12);
    assert!((quantizer_gain(1000.0 * q, q) - 1.0).abs() < 1e-3);
    assert_eq!(quantizer_gain(1e-9, 0.0), 1.0);
}

/// Case 2 at 1000 rad/s, damper alone: without its damper the forward translational whirl is
/// unstable, so a command resolution `q` leaves a limit cycle instead of a decay. The linear
/// analysis (c_nr may fall to 0.467 of its value before the loop turns unstable; the quantizer's
/// describing function equals that on its rising branch at 0.509 q) predicts the command
/// amplitude within 10 % of the nonlinear run (a quantized force is no pure sinusoid: the
/// describing function's approximation). A quantizer in a loop that is linear at these
/// amplitudes is scale-free: twice the step and twice the initial offset give twice the
/// motion. Without quantization the whirl dies out.
#[test]
fn quantized_commands_leave_the_limit_cycle_the_describing_function_predicts() {
    let (sys, spec, cfg) = case2();
    let w = 1000.0;
    let run = |q: f64, offset: f64| {
        let mut s = spec.clone();
        s.dampers[0].quantum_n = q;
        let mut y0 = steady(&sys, &cfg, w);
        y0[6] += offset;
        let opts = LoopOptions {
            duration_s: 3.0,
            rtol: cfg.sim.rtol,
            atol: cfg.sim.atol,
            ..LoopOptions::default()
        };
        let mut ch = channels(&s).unwrap();
        let r = run_channels(&sys, &y0, &mut ch, &opts).unwrap();
        assert!(r.stopped.is_none());
        let n = r.traj.t.len();
        let umax = r.commands[n * 2 / 3..]
            .iter()
            .map(|row| row.iter().map(|u| u.abs()).fold(0.0, f64::max))
            .fold(0.0, f64::max);
        let tail = &r.traj.y[n * 2 / 3..];
        let whirl = (tail
            .iter()
            .map(|y| relative_in_carrier(y).xy().norm_squared())
            .sum::<f64>()
            / tail.len() as f64)
            .sqrt();
        (umax, whirl)
    };
    let q = 0.02;
    let lim = freerotor::control::ClosedLoop::new(&sys, &spec)
        .unwrap()
        .quantization_limit(freerotor::control::Loop::Sampled, w, q)
        .unwrap()
        .unwrap();
    assert!((lim.gain_floor - 0.4668).abs() < 1e-3, "{lim:?}");
    let predicted = lim.command_amplitude_n.unwrap();
    let (u1, x1) = run(q, 1e-5);
    let (u2, x2) = run(2.0 * q, 2e-5);
    let rel = (u1 - predicted).abs() / predicted;
    assert!(
        rel < 0.1,
        "command amplitude {u1} N vs {predicted} N ({rel:e})"
    );
    // the command amplitude scales to 3e-5; the whirl's RMS over the last second to 0.6 %:
    // the rounding of each sample decides the next, so the cycle wanders and a 1e-9 difference
    // of the two runs (the plant's nonlinearity) grows into a different path of the same size
    assert!((u2 / u1 - 2.0).abs() < 1e-3, "commands {u1} N and {u2} N");
    assert!((x2 / x1 - 2.0).abs() < 0.02, "whirl {x1} m and {x2} m");
    let (_, x0) = run(0.0, 1e-5);
    assert!(x0 < 1e-3 * x1, "no quantization: {x0} m left");
}

/// The new keys are checked like the others: the key, the line and the allowed range.
#[test]
fn bias_and_resolution_keys_name_the_key_the_line_and_the_range() {
    let path = "config/closed_loop_case2.toml";
    let good = std::fs::read_to_string(path).unwrap();
    let bad = |from: &str, to: &str, key: &str, allowed: &str| {
        assert!(good.contains(from), "{from}");
        let text = good.replacen(from, to, 1);
        let e = freerotor::config::parse(path, &text)
            .unwrap_err()
            .to_string();
        let line = text[..text.find(to).unwrap()].lines().count() + 1;
        assert!(e.contains(&format!("{path}:{line}")), "{e}");
        assert!(e.contains(key) && e.contains(allowed), "{e}");
    };
    bad(
        "bias_velocity_m_s = [0.0, 0.0, 0.0]",
        "bias_velocity_m_s = [0.0, 1.0e9, 0.0]",
        "control.sensor.bias_velocity_m_s",
        "within ±1e2",
    );
    bad(
        "bias_displacement_m = [0.0, 0.0, 0.0]",
        "bias_displacement_m = [nan, 0.0, 0.0]",
        "control.sensor.bias_displacement_m",
        "real numbers",
    );
    bad(
        "quantum_n = 0.0",
        "quantum_n = -0.5",
        "control.damper[0].quantum_n",
        "0 (none) ..= 1e6 N",
    );
    // and the shipped file loads them as zeros: ideal sensors and actuators
    let (_, spec) = load_with_control(Path::new(path)).unwrap();
    let spec = spec.unwrap();
    assert!(spec.noise.bias.is_zero());
    assert_eq!(spec.dampers[0].quantum_n, 0.0);
}
