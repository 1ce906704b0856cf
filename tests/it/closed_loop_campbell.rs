//! Closed-loop Campbell diagram of the shipped case-2 loop (attitude controller and damper,
//! 1 kHz) over 0–2000 rad/s, against dense closed-loop solves at single speeds.
//!
//! What the single-speed analysis shows (docs/control.md): with ideal controllers the pointing
//! controller's forward rotational mode is unstable at low spin (−0.71 1/s at 100 rad/s: its
//! torque `τ = k_p (−φy, φx)` is circulatory, and only gyroscopic stiffness makes it
//! stable) and every mode decays at 2000 rad/s (+0.086 1/s); sampled at 1 kHz the forward
//! translational mode turns unstable towards 2000 rad/s (−1.06 1/s).

use crate::common::closed_loop_modes;
use freerotor::analysis::campbell::{campbell_with, Campbell, CampbellOptions, Crossing};
use freerotor::analysis::linear::{Direction, ModeKind};
use freerotor::config::control::load_with_control;
use freerotor::control::analysis::discrete_modes;
use freerotor::control::{ClosedLoop, ControlSpec, Loop};
use num_complex::Complex64 as C64;
use std::path::Path;

fn round2(x: f64) -> f64 {
    (x * 100.0).round() / 100.0
}

#[test]
fn case2_closed_loop_campbell_thresholds_agree_with_single_speed_solves() {
    let (cfg, spec) = load_with_control(Path::new("config/closed_loop_case2.toml")).unwrap();
    let (sys, spec) = (cfg.system.unwrap(), spec.unwrap());
    let speeds: Vec<f64> = (0..=200).map(|i| i as f64 * 10.0).collect();
    let c = ClosedLoop::new(&sys, &spec)
        .unwrap()
        .campbell(&speeds, &[], &CampbellOptions::default())
        .unwrap();
    // every mode of either loop tracked over the whole range (8: no mode lost or split)
    for d in [&c.continuous, c.sampled.as_ref().unwrap()] {
        assert_eq!(d.branches.len(), 8);
        assert!(d
            .branches
            .iter()
            .all(|b| b.speed_index.len() == speeds.len()));
    }
    // the grid values are the single-speed analysis
    let cl = ClosedLoop::new(&sys, &spec).unwrap();
    let least = |w: f64| {
        cl.modes(Loop::Continuous, w)
            .unwrap()
            .modes
            .modes
            .iter()
            .map(|m| m.decay_rate_1_s)
            .fold(f64::INFINITY, f64::min)
    };
    // (the diagram continues the eigenpairs along the grid: equal to rounding, 1e-12 of the
    // largest whirl speed)
    let tol = 1e-12 * 2000.0;
    assert!((c.least_decay_continuous_1_s[10] - least(100.0)).abs() < tol);
    assert_eq!(round2(c.least_decay_continuous_1_s[10]), -0.71);
    assert_eq!(round2(c.least_decay_continuous_1_s[200]), 0.09);
    assert_eq!(round2(c.least_decay_sampled_1_s[200]), -1.06);
    // the sampled loop's least decay rate counts every eigenvalue of the monodromy
    let sampled_least = |w: f64| {
        discrete_modes(&sys, &spec, w, 1.0, &[0, 0]).unwrap()[0]
            .lambda
            .im
    };
    assert_eq!(c.least_decay_sampled_1_s[200], sampled_least(2000.0));
    assert_eq!(c.least_decay_sampled_1_s[10], sampled_least(100.0));
    let unstable_at_100 = closed_loop_modes(&sys, &spec, 100.0)
        .unwrap()
        .modes
        .into_iter()
        .min_by(|a, b| a.decay_rate_1_s.total_cmp(&b.decay_rate_1_s))
        .unwrap();
    assert_eq!(
        (unstable_at_100.kind, unstable_at_100.direction),
        (ModeKind::Rotational, Direction::Forward)
    );

    // one threshold per loop of the pointing mode (stable from ~171 rad/s on), one of the
    // sampled loop's forward translational mode (unstable from ~1903 rad/s on)
    let of = |l: Loop| c.of(l).unwrap().thresholds.iter().collect::<Vec<_>>();
    let (cont, samp) = (of(Loop::Continuous), of(Loop::Sampled));
    assert_eq!(cont.len(), 1, "{cont:?}");
    assert_eq!(samp.len(), 2, "{samp:?}");
    assert!(cont.iter().chain(&samp).all(|t| t.resolved));
    let br = |l: Loop, t: &Crossing| &c.of(l).unwrap().branches[t.branch];
    assert_eq!(br(Loop::Continuous, cont[0]).kind, ModeKind::Rotational);
    assert!(!cont[0].becomes_unstable());
    let late = *samp.iter().find(|t| t.becomes_unstable()).unwrap();
    let br_late = br(Loop::Sampled, late);
    assert_eq!(
        (br_late.kind, br_late.direction),
        (ModeKind::Translational, Direction::Forward)
    );
    assert!(late.speed_rad_s > 1800.0 && late.speed_rad_s < 2000.0);

    // each threshold located to 1e-6: dense solves at 1e-6 either side give decay rates of the
    // mode (nearest the threshold's frequency, same kind and direction) of opposite signs, the
    // sign change in the stated sense
    let all = cont
        .iter()
        .map(|t| (Loop::Continuous, *t))
        .chain(samp.iter().map(|t| (Loop::Sampled, *t)));
    for (lp, t) in all {
        let b = br(lp, t);
        let decay = |w: f64| -> f64 {
            let target = C64::new(t.frequency_rad_s, 0.0);
            match lp {
                Loop::Continuous => {
                    closed_loop_modes(&sys, &spec, w)
                        .unwrap()
                        .modes
                        .into_iter()
                        .filter(|m| m.kind == b.kind && m.direction == b.direction)
                        .min_by(|x, y| {
                            (x.frequency_rad_s - t.frequency_rad_s)
                                .abs()
                                .total_cmp(&(y.frequency_rad_s - t.frequency_rad_s).abs())
                        })
                        .unwrap()
                        .decay_rate_1_s
                }
                Loop::Sampled => {
                    discrete_modes(&sys, &spec, w, 1.0, &[0, 0])
                        .unwrap()
                        .into_iter()
                        .min_by(|x, y| {
                            (x.lambda - target)
                                .re
                                .abs()
                                .total_cmp(&(y.lambda - target).re.abs())
                        })
                        .unwrap()
                        .lambda
                        .im
                }
            }
        };
        let (below, above) = (
            decay(t.speed_rad_s * (1.0 - 1e-6)),
            decay(t.speed_rad_s * (1.0 + 1e-6)),
        );
        if t.becomes_unstable() {
            assert!(below > 0.0 && above < 0.0, "{t:?}: {below:e} {above:e}");
        } else {
            assert!(below < 0.0 && above > 0.0, "{t:?}: {below:e} {above:e}");
        }
    }
}

/// The branches of two diagrams agree to `tol` of each diagram's largest whirl speed.
fn same_branches(a: &Campbell, b: &Campbell, tol: f64) {
    assert_eq!(a.speeds_rad_s, b.speeds_rad_s);
    assert_eq!(a.branches.len(), b.branches.len());
    let scale = a
        .branches
        .iter()
        .flat_map(|x| x.frequency_rad_s.iter().zip(&x.decay_rate_1_s))
        .map(|(f, d)| f.hypot(*d))
        .fold(0.0, f64::max);
    for (x, y) in a.branches.iter().zip(&b.branches) {
        assert_eq!((x.kind, x.direction), (y.kind, y.direction));
        assert_eq!(x.speed_index, y.speed_index);
        for (p, q) in x.frequency_rad_s.iter().zip(&y.frequency_rad_s) {
            assert!((p - q).abs() <= tol * scale, "{p} vs {q}");
        }
        for (p, q) in x.decay_rate_1_s.iter().zip(&y.decay_rate_1_s) {
            assert!((p - q).abs() <= tol * scale, "{p} vs {q}");
        }
    }
    assert_eq!(a.thresholds.len(), b.thresholds.len());
    assert_eq!(a.critical.len(), b.critical.len());
    for (x, y) in a.critical.iter().zip(&b.critical) {
        assert!((x.speed_rad_s - y.speed_rad_s).abs() <= 1e-8 * x.speed_rad_s);
    }
}

#[test]
fn closed_loop_without_controllers_or_damper_gain_is_the_open_loop_diagram() {
    // the shipped case-2 loop's plant: the open-loop engine's diagram equals the closed-loop
    // engine's with the controllers removed, and with the damper's gains set to zero (no
    // attitude controller): the same branches, thresholds and critical speeds
    let (cfg, spec) = load_with_control(Path::new("config/closed_loop_case2.toml")).unwrap();
    let (sys, spec) = (cfg.system.unwrap(), spec.unwrap());
    let speeds: Vec<f64> = (0..=100).map(|i| i as f64 * 20.0).collect();
    let opts = CampbellOptions::default();
    let open = campbell_with(&sys, &speeds, &[1.0], &opts).unwrap();
    assert!(
        !open.thresholds.is_empty(),
        "case 2 has a threshold in 0-2000 rad/s"
    );
    let none = ControlSpec::new(spec.carrier);
    let cl = ClosedLoop::new(&sys, &none).unwrap();
    let c = cl.campbell(&speeds, &[1.0], &opts).unwrap();
    assert!(c.sampled.is_none(), "no controller, no sampled loop");
    same_branches(&open, &c.continuous, 1e-12);
    let mut d = spec.dampers[0].clone();
    d.c_nr_n_s_m = 0.0;
    d.cancel_rotating_n_s_m = 0.0;
    let zero_gain = ControlSpec::new(spec.carrier).with_damper(d);
    let c0 = ClosedLoop::new(&sys, &zero_gain)
        .unwrap()
        .campbell(&speeds, &[1.0], &opts)
        .unwrap();
    same_branches(&open, &c0.continuous, 1e-12);
    for (x, y) in open.thresholds.iter().zip(&c0.continuous.thresholds) {
        assert!((x.speed_rad_s - y.speed_rad_s).abs() <= 1e-8 * x.speed_rad_s);
    }
}

#[test]
fn modes_campbell_and_report_json_carry_the_same_closed_loop_diagram() {
    // the study's third point is the shipped loop (c_nr = 500 N s/m) on 0-1200 rad/s, 241 speeds
    let dir = crate::common::fresh_temp_dir("closed_loop_schema");
    let st = crate::common::run_report(Path::new("config/closed_loop_case2.study.toml"), &dir);
    // (its first point, c_nr = 0, fails the decay requirement on purpose: exit 3)
    crate::common::assert_exit(&st, 3);
    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("report.json")).unwrap()).unwrap();
    let from_report = &report["points"][2]["closed_loop"]["campbell"];
    let out = std::process::Command::new(crate::common::freerotor_bin())
        .args([
            "modes",
            "config/closed_loop_case2.toml",
            "--campbell",
            "0:1200:241",
        ])
        .args(["--format", "json"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let from_modes: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    // one schema: the same keys everywhere, the same numbers (the two runs sweep the grid on
    // different numbers of threads: equal to the eigen-solvers' rounding)
    fn same(a: &serde_json::Value, b: &serde_json::Value, at: &str) {
        use serde_json::Value::*;
        match (a, b) {
            (Number(x), Number(y)) => {
                let (x, y) = (x.as_f64().unwrap(), y.as_f64().unwrap());
                assert!(
                    (x - y).abs() <= 1e-9 * x.abs().max(y.abs()).max(1.0),
                    "{at}: {x} {y}"
                );
            }
            (Array(x), Array(y)) => {
                assert_eq!(x.len(), y.len(), "{at}");
                for (i, (p, q)) in x.iter().zip(y).enumerate() {
                    same(p, q, &format!("{at}[{i}]"));
                }
            }
            (Object(x), Object(y)) => {
                assert_eq!(
                    x.keys().collect::<Vec<_>>(),
                    y.keys().collect::<Vec<_>>(),
                    "{at}"
                );
                for (k, p) in x {
                    same(p, &y[k], &format!("{at}.{k}"));
                }
            }
            _ => assert_eq!(a, b, "{at}"),
        }
    }
    assert!(from_report["sampled"]["branches"].as_array().unwrap().len() >= 8);
    same(&from_modes, from_report, "closed-loop diagram");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn closed_loop_lowest_modes_of_a_chain_equal_the_dense_solve() {
    // a 100-body free chain with a continuous damper between its first two bodies: the lowest
    // 20 closed-loop modes by shift-invert Krylov iteration, as the open loop's, against the
    // 20 of least |λ| among all modes of the dense solve
    use freerotor::analysis::linear::ModeSelection;
    use freerotor::control::damper::{ActuatorSpec, DamperSpec};
    let sys = freerotor::reference::chain::free_chain(100);
    let ids: Vec<_> = sys.body_ids().collect();
    let d = DamperSpec::new("joint1", ids[0], ids[1], 50.0, 1000.0)
        .with_weights(1e-3, 0.0)
        .actuator(ActuatorSpec::new("x", [0.0; 3], [1.0, 0.0, 0.0]))
        .actuator(ActuatorSpec::new("y", [0.0; 3], [0.0, 1.0, 0.0]));
    let spec = ControlSpec::new(ids[0]).with_damper(d);
    let w = 500.0;
    let lowest = ClosedLoop::with_options(&sys, &spec, ModeSelection::Lowest(20), 1)
        .unwrap()
        .modes(Loop::Continuous, w)
        .unwrap()
        .modes
        .modes;
    let mut all = ClosedLoop::new(&sys, &spec)
        .unwrap()
        .modes(Loop::Continuous, w)
        .unwrap()
        .modes
        .modes;
    let lam = |m: &freerotor::analysis::linear::Mode| C64::new(m.frequency_rad_s, m.decay_rate_1_s);
    all.sort_by(|a, b| lam(a).norm().total_cmp(&lam(b).norm()));
    assert_eq!(lowest.len(), 20);
    let mut got: Vec<C64> = lowest.iter().map(lam).collect();
    got.sort_by(|a, b| a.norm().total_cmp(&b.norm()));
    let top = got.last().unwrap().norm();
    for (g, m) in got.iter().zip(&all[..20]) {
        assert!((g - lam(m)).norm() <= 1e-9 * top, "{g} vs {}", lam(m));
    }
    // the damper acts: some lowest mode differs from the open loop's
    let open = freerotor::analysis::linear::modes(&sys, w).unwrap().modes;
    assert!(all[..20]
        .iter()
        .any(|m| open.iter().all(|o| (lam(o) - lam(m)).norm() > 1e-6)));
}
