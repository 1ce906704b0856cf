//! The controller keys of a configuration: what they do, and bad settings.
//!
//! `qp_shortcut` and `[simulation] rate_atol_scale_1_s` do what the API does, and bad
//! controller settings give errors naming the key and the line.

use freerotor::config::control::load_with_control;
use freerotor::control::closed_loop::{channels, rate_atol_scale, run_channels, LoopOptions};
use freerotor::control::damper::QpStatus;
use std::path::Path;

use crate::common::closed_loop_case as load;

use crate::common::run_closed_loop as run;

/// `qp_shortcut = true` in a damper's table starts the damper with the shortcut on: the 2 s
/// case-2 closed loop then takes it at every step (no Clarabel solve), and the trajectory is
/// the one of the run with the shortcut turned on through the API.
#[test]
fn qp_shortcut_config_key_starts_the_shortcut() {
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
    // every sampled step of the damper (its status column; None where it did not sample)
    let sampled: Vec<QpStatus> = keyed.qp_status.iter().filter_map(|row| row[0]).collect();
    assert!(sampled.len() >= 500);
    assert!(sampled.iter().all(|v| *v == QpStatus::Unconstrained));
}

/// `[simulation] rate_atol_scale_1_s` gives the closed loop the rate-scaled tolerances of
/// `rate_atol_scale` (the same run as through the API, to the bit); a non-positive value is an
/// error naming the key and its line.
#[test]
fn rate_atol_scale_config_key_gives_rate_scaled_tolerances() {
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
    let e = match freerotor::config::parse(path, &bad) {
        Ok(_) => panic!("`{with}` was accepted"),
        Err(e) => e,
    };
    (e.to_string(), line)
}

/// Bad controller settings give errors naming the key and the line.
#[test]
fn bad_controller_settings_name_key_and_line() {
    let cases = [
        (
            "kd_n_m_s = 0.02",
            "kd_n_m_s = -0.02",
            "control.attitude.kd_n_m_s",
            "0 or 1e-12 ..= 1e12 N m",
        ),
        (
            "kp_n_m = 5.0",
            "kp_n_m = -5.0",
            "control.attitude.kp_n_m",
            "0 or 1e-12 ..= 1e12 N m",
        ),
        (
            "c_nr_n_s_m = 500.0",
            "c_nr_n_s_m = -1.0",
            "control.damper[0].c_nr_n_s_m",
            "0 or 1e-9 ..= 1e9 N s/m",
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
            "1e-3 ..= 1e6 Hz",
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
            "0 or 1e-12 ..= 1e6",
        ),
        // a coefficient that would overflow the analysis: refused at its line
        (
            "cancel_rotating_n_s_m = 0.0",
            "cancel_rotating_n_s_m = 1e308",
            "control.damper[0].cancel_rotating_n_s_m",
            "0 or 1e-9 ..= 1e9 N s/m",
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
    // the actuator bandwidth (the shipped file writes `bandwidth_hz = inf`): zero, negative, NaN
    for bad in ["0.0", "-5.0", "nan"] {
        let (msg, line) = config_error("bandwidth_hz = inf", &format!("bandwidth_hz = {bad}"));
        assert!(
            msg.contains("key `control.damper[0].bandwidth_hz`")
                && msg.contains(&format!(":{line}:")),
            "{msg}"
        );
    }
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
