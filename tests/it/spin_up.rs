//! Spin-up from rest through the critical speed in the nonlinear closed loop
//! (`control::spin_up`, `[spin_up]`).
//!
//! * With the active non-rotating damper (`config/spin_up_case2.toml`: case 2 with a static
//!   unbalance), the relative whirl stays under the steady synchronous response's peak, peaks
//!   near or after the critical speed, and self-centres above it as the linear theory says.
//! * Without it, the damping that rotates with body 1 destabilizes the supercritical whirl: the
//!   amplitude grows far above its value at the crossing, at the linear analysis's rate.
//! * Without dampers and controllers, the spin torque's angular impulse is the change of the
//!   total angular momentum about the axis.
//! * `[spin_up]` errors name the key and the line; `simulate` writes the spin-up's files.

use freerotor::analysis::linear::{critical_speeds, modes, Direction, ModeKind};
use freerotor::config::{self, Config};
use freerotor::control::closed_loop::{channels, run_channels, ClosedLoopResult};
use freerotor::control::scenario::Scenario;
use freerotor::control::spin_up::{self, SpinUpHistory, SpinUpSpec, TorqueProfile, Watch};
use freerotor::model::state::Coord;
use freerotor::model::system::{Formulation, System};
use freerotor::reference::twin::TABLE2;
use std::path::Path;

const CASE: &str = "config/spin_up_case2.toml";

/// The critical speed of case 2's relative translation, rad/s (the balanced rotor's: the
/// linear model of an unbalanced one has no steady reference state).
fn critical_speed() -> f64 {
    critical_speeds(&TABLE2[1].system())
        .unwrap()
        .into_iter()
        .find(|(k, _)| *k == ModeKind::Translational)
        .unwrap()
        .1
}

/// The run of a configuration with its controllers and its spin-up, as `simulate` runs it.
fn run_config(cfg: &Config) -> ClosedLoopResult {
    let sys = cfg.system.as_ref().unwrap();
    let mut ch = match cfg.control.as_ref().filter(|c| c.enabled) {
        Some(c) => channels(c).unwrap(),
        None => Vec::new(),
    };
    ch.push(spin_up::channel(cfg.spin_up.as_ref().unwrap(), sys).unwrap());
    let opts = cfg.loop_options(Formulation::Nonlinear);
    run_channels(sys, cfg.initial_state.as_ref().unwrap(), &mut ch, &opts).unwrap()
}

/// `|1 − s² + 2iζs|⁻¹`: the relative displacement of the centres of mass in steady synchronous
/// whirl over the unbalance `e`, at `s = Ω / ω_n` (the springs relaxed at rest with the
/// centres `e` apart; the relative deflection is `e s² / (1 − s² + 2iζs)`).
fn synchronous_ratio(s: f64, zeta: f64) -> f64 {
    1.0 / (1.0 - s * s).hypot(2.0 * zeta * s)
}

/// Case 2 with the active damper, from rest to 1000 rad/s in 3 s. The unbalanced rotor's
/// relative whirl of the centres is, in steady synchronous whirl, `e` times
/// [`synchronous_ratio`], whose largest value is `1 / (2ζ√(1 − ζ²))` at
/// `s* = √(1 − 2ζ²)` (`ζ = c_nr / (2 μ ω_n)`, the rotating damping doing nothing to a
/// synchronous whirl). An accelerated passage lowers and delays that peak, so the run's peak
/// stays under it (10 % for the sampled damper and the tilt's coupling) and comes at or past
/// `s*`; above the critical speed the rotor self-centres to the steady value at its speed.
#[test]
fn spin_up_case2_through_the_critical_speed_with_the_active_damper() {
    let cfg = config::load(Path::new(CASE)).unwrap();
    let sys = cfg.system.clone().unwrap();
    let control = cfg.control.clone().unwrap();
    let spec = cfg.spin_up.clone().unwrap();
    let r = run_config(&cfg);
    assert!(r.stopped.is_none(), "{:?}", r.stopped);
    let h = SpinUpHistory::of(&sys, &r, &spec, &Watch::of(&sys, Some(&control)));
    let s = h.summary(&sys, &spec);

    // the ramp: from rest to 1000 rad/s in its duration, then off
    let TorqueProfile::Ramp {
        to_rad_s,
        duration_s,
    } = spec.profile
    else {
        panic!("the study spins up by a ramp")
    };
    let reached = s.reached_at_s.expect("the operating speed is reached");
    assert!(
        (reached - duration_s).abs() <= 0.01 * duration_s,
        "reached at {reached} s"
    );
    let polar: f64 = sys.bodies.iter().map(|b| b.inertia_kg_m2[2]).sum();
    assert!((s.angular_impulse_n_m_s / (polar * to_rad_s) - 1.0).abs() < 1e-3);
    assert!(s.initial_speed_rad_s.abs() < 1e-12 && s.final_speed_rad_s >= to_rad_s);
    let wc = critical_speed();
    assert!(
        s.max_speed_rad_s > 20.0 * wc,
        "the critical speed is crossed"
    );

    // the unbalance: the centres' distance at rest, springs relaxed
    let e = h.relative_lateral_m[0];
    assert!(e > 0.0);
    let (m1, m2) = (sys.bodies[0].mass_kg, sys.bodies[1].mass_kg);
    let mu = m1 * m2 / (m1 + m2);
    let zeta = control.dampers[0].c_nr_n_s_m / (2.0 * mu * wc);
    assert!(
        zeta < 0.5f64.sqrt(),
        "the study's damper leaves a resonance peak"
    );
    let h_max = 1.0 / (2.0 * zeta * (1.0 - zeta * zeta).sqrt());
    let s_star = (1.0 - 2.0 * zeta * zeta).sqrt();
    let peak = s.relative_lateral_m.unwrap();
    println!(
        "spin-up with the damper: peak relative whirl {:.4e} m = {:.3} e at t = {:.4} s, \
         {:.2} rad/s (critical {wc:.2}); steady peak {h_max:.3} e at {:.2} rad/s",
        peak.value,
        peak.value / e,
        peak.t_s,
        peak.speed_rad_s,
        s_star * wc
    );
    assert!(peak.value <= 1.1 * h_max * e, "peak {} > bound", peak.value);
    assert!(
        peak.speed_rad_s >= s_star * wc && peak.speed_rad_s <= 3.0 * wc,
        "the peak at {} rad/s belongs to the crossing",
        peak.speed_rad_s
    );
    // self-centring at the operating speed: the last 0.2 s against the steady value
    let n = h.t_s.len();
    let tail = &h.relative_lateral_m[n - 200..];
    let mean = tail.iter().sum::<f64>() / tail.len() as f64;
    let w_end = h.speed_rad_s[n - 100];
    let steady = e * synchronous_ratio(w_end / wc, zeta);
    println!("at {w_end:.1} rad/s: {mean:.4e} m against the steady {steady:.4e} m");
    assert!((mean / steady - 1.0).abs() < 0.1, "{mean} vs {steady}");

    // the actuators within their limits, and working
    for p in &s.actuator_n {
        assert!(p.peak.value > 0.0 && p.peak.value <= 50.0, "{p:?}");
    }
    let norm = &s.force_norm_n[0].peak;
    assert!(norm.value > 0.0 && norm.value <= control.dampers[0].f_total_n);
    // the torque acts about the spin axis: it cannot tilt it, the internal motion moves it
    // by at most about the bodies' initial misalignment (body2's 1e-6 rad)
    let tilt0 = h.relative_tilt_rad[0];
    assert!(s.carrier_tilt_rad.unwrap().value <= 2.0 * tilt0);
    assert!(s.pointing_error_rad.unwrap().value <= 2.0 * tilt0);
}

/// The least decay rate (most negative: fastest growth) of the forward translational whirl at
/// `w` rad/s, 1/s.
fn forward_decay(sys: &System, w: f64) -> f64 {
    modes(sys, w)
        .unwrap()
        .modes
        .iter()
        .filter(|m| m.kind == ModeKind::Translational && m.direction == Direction::Forward)
        .map(|m| m.decay_rate_1_s)
        .fold(f64::INFINITY, f64::min)
}

/// Case 2 as the paper has it (damping rotating with body 1, no active damper), spun up from
/// rest to 1000 rad/s in 2 s and held there: above the critical speed the forward whirl grows,
/// at the end far above its amplitude at the crossing; at speed at the linear analysis's rate
/// (`λ_F = 36.38 − 10.7i` at 1000 rad/s), and over the ramp by the linear rates integrated
/// along the speed.
#[test]
fn spin_up_case2_without_the_active_damper_grows_above_the_critical_speed() {
    let sys = TABLE2[1].system();
    let (b1, b2) = (sys.body_id("body1").unwrap(), sys.body_id("body2").unwrap());
    let mut sc = Scenario::new(sys.clone());
    sc.initial_mut().set(b2, Coord::X, 1e-10);
    sc.options.duration_s = 2.6;
    sc.options.rtol = 1e-10;
    sc.options.atol = 1e-18;
    let spec = SpinUpSpec::new(
        b1,
        TorqueProfile::Ramp {
            to_rad_s: 1000.0,
            duration_s: 2.0,
        },
    );
    sc.spin_up(&spec).unwrap();
    let r = sc.run().unwrap();
    assert!(r.stopped.is_none());
    let h = SpinUpHistory::of(&sys, &r, &spec, &Watch::of(&sys, None));
    let s = h.summary(&sys, &spec);
    let wc = s.critical_crossings[0].critical_speed_rad_s;
    assert!((wc - critical_speed()).abs() < 1e-9);
    let tc = s.critical_crossings[0].t_s.unwrap();
    let a = &h.relative_lateral_m;
    let at_crossing = h
        .speed_rad_s
        .iter()
        .zip(a)
        .filter(|(w, _)| **w <= 2.0 * wc)
        .map(|(_, a)| *a)
        .fold(0.0, f64::max);
    let end = *a.last().unwrap();
    println!("without the damper: {at_crossing:.3e} m up to 2 w_c, {end:.3e} m at the end");
    assert!(end > 1e4 * at_crossing, "{end} vs {at_crossing}");
    assert!(
        end < 1e-2,
        "the run stays in the small-motion range its check assumes"
    );

    // at speed: the slope of ln|Δr| over the hold against the linear growth rate
    let t0 = s.reached_at_s.unwrap() + 0.1;
    let (mut n, mut sx, mut sy, mut sxx, mut sxy) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for (t, a) in h.t_s.iter().zip(a).filter(|(t, _)| **t >= t0) {
        let y = a.ln();
        n += 1.0;
        sx += t;
        sy += y;
        sxx += t * t;
        sxy += t * y;
    }
    let slope = (n * sxy - sx * sy) / (n * sxx - sx * sx);
    let w_end = s.final_speed_rad_s;
    let rate = -forward_decay(&sys, w_end);
    println!("growth at {w_end:.1} rad/s: {slope:.4} 1/s, linear analysis {rate:.4} 1/s");
    assert!(rate > 10.0, "case 2 is unstable at 1000 rad/s");
    assert!((slope / rate - 1.0).abs() < 0.03, "{slope} vs {rate}");

    // over the ramp, from twice the critical speed to the top: ∫ g(Ω(t)) dt
    let i0 = h.speed_rad_s.iter().position(|w| *w >= 4.0 * wc).unwrap();
    let i1 = h
        .t_s
        .iter()
        .position(|t| *t >= s.reached_at_s.unwrap())
        .unwrap();
    let grid: Vec<f64> = (0..=20)
        .map(|k| 4.0 * wc + (1000.0 - 4.0 * wc) * k as f64 / 20.0)
        .collect();
    let g: Vec<f64> = grid.iter().map(|w| -forward_decay(&sys, *w)).collect();
    let g_at = |w: f64| {
        let k = (((w - grid[0]) / (grid[1] - grid[0])) as usize).min(19);
        let f = (w - grid[k]) / (grid[k + 1] - grid[k]);
        g[k] + f * (g[k + 1] - g[k])
    };
    let predicted: f64 = (i0..i1)
        .map(|i| g_at(h.speed_rad_s[i].min(1000.0)) * (h.t_s[i + 1] - h.t_s[i]))
        .sum();
    let grown = (a[i1] / a[i0]).ln();
    println!("over the ramp after {tc:.3} s: ln growth {grown:.3}, linear rates {predicted:.3}");
    assert!(
        (grown / predicted - 1.0).abs() < 0.1,
        "{grown} vs {predicted}"
    );
}

/// A free rotor without dampers and controllers under a spin torque split over both bodies (a
/// table profile): the change of its total angular momentum about the axis is the torque's
/// angular impulse (the table's integral, applied exactly by the zero-order hold of interval
/// means), and across the axis at most the impulse times the largest tilt of a body's axis.
#[test]
fn spin_torque_impulse_is_the_change_of_angular_momentum() {
    let mut sys = TABLE2[1].system();
    sys.dampers.clear();
    let (b1, b2) = (sys.body_id("body1").unwrap(), sys.body_id("body2").unwrap());
    let table = vec![(0.0, 0.0), (0.2, 5.0), (0.8, 5.0), (1.0, 0.0)];
    let exact: f64 = 0.5 * 0.2 * 5.0 + 0.6 * 5.0 + 0.5 * 0.2 * 5.0;
    let spec = SpinUpSpec {
        profile: TorqueProfile::Table(table),
        bodies: vec![(b1, 0.7), (b2, 0.3)],
        stop_at_rad_s: None,
        rate_hz: 800.0,
    };
    let mut sc = Scenario::new(sys.clone());
    sc.initial_mut()
        .set(b2, Coord::X, 1e-6)
        .set(b2, Coord::PhiY, 1e-4)
        .set(b1, Coord::PhiXDot, 0.01);
    sc.options.duration_s = 1.2;
    sc.options.rtol = 1e-11;
    sc.options.atol = 1e-16;
    sc.spin_up(&spec).unwrap();
    assert_eq!(sc.n_controllers(), 1);
    let r = sc.run().unwrap();
    let h = SpinUpHistory::of(&sys, &r, &spec, &Watch::of(&sys, None));
    let s = h.summary(&sys, &spec);
    assert!(
        (s.angular_impulse_n_m_s - exact).abs() < 1e-12 * exact,
        "{} vs {exact}",
        s.angular_impulse_n_m_s
    );
    let h0 = sys.angular_momentum_cm(&r.traj.y[0]);
    let h1 = sys.angular_momentum_cm(r.traj.y.last().unwrap());
    let dh = h1 - h0;
    println!("ΔH = {dh:?}, impulse {exact}");
    // each body's axis b within `tilt` of Z: ∫τ b_z dt in [J cos(tilt), J], |∫τ b_⊥ dt| ≤ J sin(tilt)
    let tilt = r
        .traj
        .y
        .iter()
        .flat_map(|y| [0, 1].map(|i| (y[6 * i + 3].cos() * y[6 * i + 4].cos()).acos()))
        .fold(0.0, f64::max);
    println!("largest tilt of a body's axis {tilt:.3e} rad");
    assert!(
        tilt > 1e-5,
        "the axes move: the check is not about a fixed axis"
    );
    let tol = 1e-9 * exact;
    assert!(
        dh.z <= exact + tol && dh.z >= exact * tilt.cos() - tol,
        "{} vs {exact}",
        dh.z
    );
    assert!(dh.xy().norm() <= exact * tilt.sin() + tol, "{dh:?}");
    // the speed rose by about the impulse over the polar moments
    let polar: f64 = sys.bodies.iter().map(|b| b.inertia_kg_m2[2]).sum();
    let w = s.final_speed_rad_s - s.initial_speed_rad_s;
    assert!((w * polar / exact - 1.0).abs() < 0.05, "{w}");
    assert!(s.critical_crossings[0].t_s.is_some());
}

/// The torque stops at the stop speed, once, and a spin-down stops from above.
#[test]
fn spin_torque_stops_at_the_stop_speed_from_either_side() {
    let sys = TABLE2[1].system();
    let b1 = sys.body_id("body1").unwrap();
    for (w0, tau, stop) in [(0.0, 2.0, 40.0), (60.0, -2.0, 40.0)] {
        let mut spec = SpinUpSpec::new(b1, TorqueProfile::Constant { torque_n_m: tau });
        spec.stop_at_rad_s = Some(stop);
        let mut sc = Scenario::new(sys.clone());
        for b in [b1, sys.body_id("body2").unwrap()] {
            sc.initial_mut().set(b, Coord::ThetaDot, w0);
        }
        sc.options.duration_s = 1.0;
        sc.spin_up(&spec).unwrap();
        let r = sc.run().unwrap();
        let h = SpinUpHistory::of(&sys, &r, &spec, &Watch::of(&sys, None));
        let s = h.summary(&sys, &spec);
        let t = s.reached_at_s.expect("the stop speed is reached");
        let i = h.t_s.iter().position(|x| *x >= t).unwrap();
        assert!(h.torque_n_m[..i].iter().all(|x| *x == tau));
        assert!(h.torque_n_m[i..].iter().all(|x| *x == 0.0));
        // the rotor spins on at the stop speed, up to one interval's gain and the torsion
        let polar: f64 = sys.bodies.iter().map(|b| b.inertia_kg_m2[2]).sum();
        let gain = tau.abs() / spec.rate_hz / polar;
        let mean_end =
            sys.bodies.iter().enumerate().map(|(k, b)| {
                b.inertia_kg_m2[2] * r.traj.y.last().unwrap()[sys.n_dof() + 6 * k + 5]
            });
        let mean_end = mean_end.sum::<f64>() / polar;
        assert!((mean_end - stop).abs() <= gain + 1e-6, "{mean_end}");
    }
}

/// `[spin_up]` mistakes: the message names the key and its line.
#[test]
fn spin_up_config_errors_name_key_and_line() {
    let base = std::fs::read_to_string(CASE).unwrap();
    let start = base.find("\n[spin_up]\n").unwrap() + 1;
    let end = start + base[start..].find("\n\n").unwrap();
    let cases: [(&str, &str, &str); 7] = [
        (
            "torque_n_m = 5.0\nto_rad_s = 10.0",
            "spin_up.to_rad_s",
            "to_rad_s",
        ),
        (
            "body = \"nobody\"\ntorque_n_m = 1.0",
            "spin_up.body",
            "body =",
        ),
        (
            "profile = [[0.0, 1.0], [0.5, 2.0], [0.5, 3.0]]",
            "spin_up.profile[2][0]",
            "profile",
        ),
        (
            "to_rad_s = 100.0\nduration_s = 1.0\nstop_at_rad_s = 50.0",
            "spin_up.stop_at_rad_s",
            "stop_at_rad_s",
        ),
        (
            "to_rad_s = 1.0e7\nduration_s = 1.0",
            "spin_up.to_rad_s",
            "to_rad_s",
        ),
        (
            "bodies = [\"body1\", \"body2\"]\nshares = [1.0]\ntorque_n_m = 1.0",
            "spin_up.shares",
            "shares",
        ),
        ("rate_hz = 1000.0", "spin_up.torque_n_m", "[spin_up]"),
    ];
    for (body, key, at) in cases {
        let text = format!("{}[spin_up]\n{body}{}", &base[..start], &base[end..]);
        let line = text[..text.find(&format!("\n{at}")).unwrap() + 1]
            .matches('\n')
            .count()
            + 1;
        let err = config::parse("case.toml", &text).unwrap_err().to_string();
        assert!(err.contains(&format!("`{key}`")), "{key}: {err}");
        assert!(
            err.contains(&format!("case.toml:{line}")),
            "line {line}: {err}"
        );
    }
}

/// `freerotor simulate` of the study writes the spin-up's JSON and figure and its speed column.
#[cfg(feature = "cli")]
#[test]
fn simulate_writes_the_spin_up_files() {
    let out = crate::common::fresh_temp_dir("spin-up-simulate");
    let st = std::process::Command::new(crate::common::freerotor_bin())
        .args(["simulate", CASE, "--duration", "0.3", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    crate::common::assert_exit(&st, 0);
    let stdout = String::from_utf8_lossy(&st.stdout);
    assert!(stdout.contains("max relative lateral whirl"), "{stdout}");
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("spin_up.json")).unwrap()).unwrap();
    let t = json["relative_lateral_m"]["t_s"].as_f64().unwrap();
    assert!((0.0..=0.3).contains(&t));
    assert!(out.join("spin_up.svg").exists());
    let csv = std::fs::read_to_string(out.join("closed_loop.csv")).unwrap();
    let header = csv.lines().next().unwrap();
    assert!(header.contains("spin_up.speed_rad_s") && header.contains("spin_up.torque_n_m"));
    let _ = std::fs::remove_dir_all(&out);
}
