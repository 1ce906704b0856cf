//! `[chain]` configurations: the generated system, its dynamics and modes, and bad chains.
//!
//! Chains of rigid segments (with an optional carrier) generated from a compact description.
//! Checks the generated bodies and joints, that the rest state is undeflected, that a
//! one-segment chain is the equivalent explicit two-body system, conservation of angular
//! momentum in the semi-linearized model with damping on, the linear modes of a 50-segment
//! chain, and the validation errors (key and line, the line computed from the text).

use freerotor::analysis::linear::modes;
use freerotor::config::{self, Config};
use freerotor::model::element::{Anchor, DampingFrame};
use freerotor::model::system::{Formulation, Model, System};
use freerotor::numerics::integrate::{integrate, SimOptions};
use nalgebra::Vector3;
use std::path::Path;

use crate::common::chain_text;

fn parse(text: &str) -> Config {
    config::parse("chain.toml", text).unwrap_or_else(|e| panic!("{e}\n{text}"))
}

fn system(cfg: &Config) -> &System {
    cfg.system.as_ref().expect("a system of bodies")
}

/// Inertial position of an anchor point in the rest state (no rotation).
fn rest_point(sys: &System, a: &Anchor) -> Vector3<f64> {
    match a {
        Anchor::Ground(p) => *p,
        Anchor::Body(b, p) => sys.rest_position(b.index()) + p,
    }
}

#[test]
fn chain_counts_mass_and_inertia() {
    let cfg = parse(&chain_text(50, "lower"));
    let sys = system(&cfg);
    assert_eq!(sys.n_bodies(), 51);
    assert_eq!(sys.springs.len(), 6 * 50);
    assert_eq!(sys.dampers.len(), 6 * 50);
    assert_eq!(sys.rest_positions_m.len(), 51);
    assert_eq!(sys.bodies[0].name, "carrier");
    assert_eq!(sys.bodies[1].name, "seg1");
    assert_eq!(sys.bodies[50].name, "seg50");
    let m: f64 = sys.bodies[1..].iter().map(|b| b.mass_kg).sum();
    let jp: f64 = sys.bodies[1..].iter().map(|b| b.inertia_kg_m2[2]).sum();
    assert!((m - 100.0).abs() < 1e-9, "chain mass {m}");
    assert!((jp - 2.0).abs() < 1e-12, "chain polar moment {jp}");
    assert_eq!(sys.bodies[0].mass_kg, 500.0);
    assert_eq!(sys.bodies[0].inertia_kg_m2, [80.0, 80.0, 120.0]);
    // uniform chain: the segments' J_t, moved to the chain's centre, add up to J_p/2 + M L²/12
    let zc = 2.5;
    let jt: f64 = (1..=50)
        .map(|i| {
            let b = &sys.bodies[i];
            let dz = sys.rest_position(i).z - zc;
            b.inertia_kg_m2[0] + b.mass_kg * dz * dz
        })
        .sum();
    let want = 2.0 / 2.0 + 100.0 * 25.0 / 12.0;
    assert!((jt - want).abs() < 1e-9 * want, "chain J_t {jt} vs {want}");
    // dampers rotate with the lower body of each joint
    for d in &sys.dampers {
        assert_eq!(d.frame, DampingFrame::Body(d.a.body().unwrap()));
    }
    // every body spins at [initial] theta_dot
    let y0 = cfg.initial_state.as_ref().unwrap();
    let nd = sys.n_dof();
    for i in 0..sys.n_bodies() {
        assert_eq!(y0[nd + 6 * i + 5], 100.0);
    }
    assert_eq!(cfg.speed_rad_s, 100.0);
}

#[test]
fn chain_rest_state_is_undeflected() {
    for frame in ["lower", "upper", "inertial"] {
        let cfg = parse(&chain_text(7, frame));
        let sys = system(&cfg);
        // segment i centred at (i - 1/2) L/N, the carrier at -half_length
        assert!((sys.rest_position(0) - Vector3::new(0.0, 0.0, -0.5)).norm() < 1e-15);
        for i in 1..=7 {
            let z = (i as f64 - 0.5) * 5.0 / 7.0;
            assert!((sys.rest_position(i) - Vector3::new(0.0, 0.0, z)).norm() < 1e-12);
        }
        for s in &sys.springs {
            let (pa, pb) = (rest_point(sys, &s.a), rest_point(sys, &s.b));
            assert!(
                (pa - pb).norm() < 1e-12,
                "spring {} stretched: {pa} vs {pb}",
                s.name
            );
            // joints are between consecutive bodies
            assert_eq!(
                s.b.body().unwrap().index(),
                s.a.body().unwrap().index() + 1,
                "{}",
                s.name
            );
        }
        for d in &sys.dampers {
            let (pa, pb) = (rest_point(sys, &d.a), rest_point(sys, &d.b));
            assert!((pa - pb).norm() < 1e-12, "damper {} stretched", d.name);
            let want = match frame {
                "lower" => DampingFrame::Body(d.a.body().unwrap()),
                "upper" => DampingFrame::Body(d.b.body().unwrap()),
                _ => DampingFrame::Inertial,
            };
            assert_eq!(d.frame, want);
        }
        // the initial state starts at the rest positions
        let y0 = cfg.initial_state.as_ref().unwrap();
        for i in 0..sys.n_bodies() {
            let r = sys.rest_position(i);
            assert_eq!(&y0[6 * i..6 * i + 3], r.as_slice());
        }
        // the linearization accepts it (it checks every element is unstretched and not sliding)
        modes(sys, 10.0).unwrap_or_else(|e| panic!("frame {frame}: {e}"));
    }
}

#[test]
fn initial_offsets_add_to_rest_positions_and_per_body_spin_wins() {
    let text =
        chain_text(3, "lower") + "\n[initial.seg2]\nX = 0.01\nZ = 0.002\ntheta_dot_rpm = 60.0\n";
    let cfg = parse(&text);
    let sys = system(&cfg);
    let y0 = cfg.initial_state.as_ref().unwrap();
    let r = sys.rest_position(2);
    assert_eq!(y0[12], 0.01);
    assert!((y0[14] - (r.z + 0.002)).abs() < 1e-15);
    let nd = sys.n_dof();
    assert!((y0[nd + 12 + 5] - 2.0 * std::f64::consts::PI).abs() < 1e-12);
    assert_eq!(y0[nd + 5], 100.0);
}

/// The two-body system equivalent to `chain_text(1, ..)`: the carrier and one segment, with the
/// Figure 3 joint written out at the interface z = 0.
fn explicit_two_body() -> String {
    // segment: L = 5 m, m = 100 kg, J_p = 2, J_t = J_p/2 + m L²/12
    let jt = 1.0 + 100.0 * 25.0 / 12.0;
    let mut t = format!(
        r#"[[body]]
name = "carrier"
mass_kg = 500.0
jt_kg_m2 = 80.0
jp_kg_m2 = 120.0
position_m = [0.0, 0.0, -0.5]

[[body]]
name = "boom"
mass_kg = 100.0
jt_kg_m2 = {jt:?}
jp_kg_m2 = 2.0
position_m = [0.0, 0.0, 2.5]
"#
    );
    let pts = [
        ([0.0, 0.0, 0.05], 2e5, 5.0),
        ([0.0, 0.0, -0.05], 2e5, 5.0),
        ([0.05, 0.0, 0.0], 2e5, 5.0),
        ([-0.05, 0.0, 0.0], 2e5, 5.0),
        ([0.0, 0.05, 0.0], 2e5, 5.0),
        ([0.0, -0.05, 0.0], 2e5, 5.0),
    ];
    for (p, k, c) in pts {
        let (pa, pb) = ([p[0], p[1], p[2] + 0.5], [p[0], p[1], p[2] - 2.5]);
        t += &format!(
            "\n[[spring]]\na = {{ body = \"carrier\", point_m = {pa:?} }}\n\
             b = {{ body = \"boom\", point_m = {pb:?} }}\nstiffness_n_m = {k:?}\n\
             \n[[damper]]\na = {{ body = \"carrier\", point_m = {pa:?} }}\n\
             b = {{ body = \"boom\", point_m = {pb:?} }}\ndamping_n_s_m = {c:?}\n\
             frame = \"carrier\"\n"
        );
    }
    t
}

#[test]
fn one_segment_chain_equals_the_explicit_two_body_system() {
    let chain = parse(&chain_text(1, "lower"));
    let explicit = parse(&explicit_two_body());
    let (a, b) = (system(&chain), system(&explicit));
    assert_eq!(a.n_bodies(), 2);
    assert_eq!(a.rest_positions_m, b.rest_positions_m);
    for speed in [0.0, 7.5, 30.0, 200.0] {
        let (ma, mb) = (modes(a, speed).unwrap(), modes(b, speed).unwrap());
        assert_eq!(ma.modes.len(), mb.modes.len(), "speed {speed}");
        for (x, y) in ma.modes.iter().zip(&mb.modes) {
            let scale = x.frequency_rad_s.abs().max(x.decay_rate_1_s.abs()).max(1.0);
            assert_eq!(x.kind, y.kind);
            assert_eq!(x.direction, y.direction);
            assert!(
                (x.frequency_rad_s - y.frequency_rad_s).abs() < 1e-9 * scale
                    && (x.decay_rate_1_s - y.decay_rate_1_s).abs() < 1e-9 * scale,
                "speed {speed}: chain {} {}i vs explicit {} {}i",
                x.frequency_rad_s,
                x.decay_rate_1_s,
                y.frequency_rad_s,
                y.decay_rate_1_s
            );
        }
    }
}

#[test]
fn chain_combines_with_explicit_payload() {
    let text = chain_text(4, "lower")
        + r#"
[[body]]
name = "tip_mass"
mass_kg = 2.0
jt_kg_m2 = 0.01
jp_kg_m2 = 0.015
position_m = [0.0, 0.0, 5.2]

[[spring]]
a = { body = "seg4", point_m = [0.0, 0.0, 0.625] }
b = { body = "tip_mass", point_m = [0.0, 0.0, -0.2] }
stiffness_n_m = 1e5

[[damper]]
a = { body = "seg4", point_m = [0.0, 0.0, 0.625] }
b = { body = "tip_mass", point_m = [0.0, 0.0, -0.2] }
damping_n_s_m = 3.0
frame = "seg4"
"#;
    let cfg = parse(&text);
    let sys = system(&cfg);
    assert_eq!(sys.n_bodies(), 6);
    assert_eq!(sys.bodies[5].name, "tip_mass");
    assert_eq!(sys.rest_position(5), Vector3::new(0.0, 0.0, 5.2));
    assert_eq!(sys.springs.len(), 6 * 4 + 1);
    let s = sys.springs.last().unwrap();
    assert!((rest_point(sys, &s.a) - rest_point(sys, &s.b)).norm() < 1e-12);
    assert_eq!(cfg.initial_state.as_ref().unwrap()[6 * 5 + 2], 5.2);
    modes(sys, 10.0).unwrap();
}

#[test]
fn ten_segment_chain_conserves_angular_momentum_with_damping() {
    let mut text = chain_text(10, "lower");
    text += "\n[initial.seg10]\nX_dot = 0.05\nphi_y_dot = 0.3\n";
    text += "\n[initial.carrier]\nphi_x_dot = -0.02\n";
    let cfg = parse(&text);
    let sys = system(&cfg);
    let y0 = cfg.initial_state.clone().unwrap();
    let model = Model::new(sys, Formulation::SemiLinear);
    let opts = SimOptions {
        duration_s: 0.2,
        sample_dt_s: 0.01,
        rtol: 1e-12,
        atol: 1e-14,
        ..SimOptions::default()
    };
    let traj = integrate(&model, 0.0, &y0, &opts).unwrap();
    assert!(traj.stopped.is_none(), "{:?}", traj.stopped);
    let h0 = Vector3::from(sys.diagnostics(Formulation::SemiLinear, &y0).momentum_cm);
    let mut moved = 0.0f64;
    for y in &traj.y {
        let d = sys.diagnostics(Formulation::SemiLinear, y);
        let h = Vector3::from(d.momentum_cm);
        let rel = (h - h0).norm() / h0.norm();
        assert!(rel < 1e-9, "angular momentum drift {rel:e}");
        moved = moved.max((y[6 * 10] - y0[6 * 10]).abs());
    }
    // the run did something: the tip moved and the dampers dissipated energy
    assert!(moved > 1e-3, "tip moved {moved}");
    let last = sys.diagnostics(Formulation::SemiLinear, traj.last());
    assert!(last.dissipated_j > 0.0);
}

#[test]
fn fifty_segment_chain_modes() {
    let cfg = parse(&chain_text(50, "lower"));
    let sys = system(&cfg);
    let m = modes(sys, 10.0).unwrap();
    // 51 bodies: 4 lateral coordinates each in the complex formulation give 2 × 2 × 51 whirl
    // roots (forward and backward images of one circular whirl counted once), 51 axial and 51
    // torsional degrees of freedom; the free system keeps its rigid-body zeros
    let counted =
        m.modes.len() + 2 * m.rigid_body.lateral + m.rigid_body.axial + m.rigid_body.torsional;
    assert!(m.rigid_body.lateral >= 1 && m.rigid_body.axial >= 1 && m.rigid_body.torsional >= 1);
    assert!(counted >= 4 * 51, "{counted} roots");
    assert!(m.modes.iter().all(|x| x.decay_rate_1_s.is_finite()));
}

#[test]
fn spacecraft_boom_file_loads() {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("config/spacecraft_boom.toml");
    let cfg = config::load(&p).unwrap_or_else(|e| panic!("{e}"));
    let sys = system(&cfg);
    assert_eq!(sys.n_bodies(), 51);
    assert_eq!(cfg.speed_rad_s, 10.0);
    // the first bending critical speed is inside 0-40 rad/s
    let crit = freerotor::analysis::linear::critical_speeds(sys).unwrap();
    assert!(crit.iter().any(|(_, w)| *w > 0.0 && *w < 40.0), "{crit:?}");
}

// ---------------------------------------------------------------------------------------------
// Validation errors: each edits one line of a good chain and expects the key and that line.

/// Replaces the line `section` / `key = ...` of `text` by `key = value`; returns the new text and
/// the 1-based line.
fn set(text: &str, section: &str, key: &str, value: &str) -> (String, usize) {
    let mut cur = String::new();
    let mut out = Vec::new();
    let mut at = None;
    for l in text.lines() {
        let t = l.trim();
        if t.starts_with('[') {
            cur = t.trim_matches(|c| c == '[' || c == ']').to_string();
        }
        if cur == section && t.split('=').next().map(str::trim) == Some(key) && at.is_none() {
            out.push(format!("{key} = {value}"));
            at = Some(out.len());
        } else {
            out.push(l.to_string());
        }
    }
    (out.join("\n") + "\n", at.expect("key found"))
}

/// Parses `text`, expects a validation error naming `key` on `line`; returns the message.
fn expect_error(text: &str, key: &str, line: usize) -> String {
    let e = config::parse("bad.toml", text)
        .err()
        .unwrap_or_else(|| panic!("expected an error for `{key}`\n{text}"))
        .to_string();
    let want = format!("bad.toml:{line}: key `{key}`");
    assert!(e.starts_with(&want), "expected `{want}...`, got: {e}");
    e
}

#[test]
fn bad_n_segments() {
    for v in ["0", "-3", "10001"] {
        let (t, line) = set(&chain_text(5, "lower"), "chain", "n_segments", v);
        let e = expect_error(&t, "chain.n_segments", line);
        assert!(e.contains("1 ..= 10000"), "{e}");
    }
    // a float is a type error from the parser, with the line
    let (t, line) = set(&chain_text(5, "lower"), "chain", "n_segments", "5.0");
    let e = config::parse("bad.toml", &t).unwrap_err().to_string();
    assert!(e.contains(&format!("line {line}")), "{e}");
}

#[test]
fn bad_chain_length_mass_inertia() {
    for (key, v) in [
        ("length_m", "0.0"),
        ("length_m", "-5.0"),
        ("total_mass_kg", "-100.0"),
        ("total_jp_kg_m2", "0"),
        ("total_jp_kg_m2", "nan"),
    ] {
        let (t, line) = set(&chain_text(5, "lower"), "chain", key, v);
        expect_error(&t, &format!("chain.{key}"), line);
    }
    for (key, v) in [("mass_kg", "0"), ("jt_kg_m2", "-1"), ("half_length_m", "0")] {
        let (t, line) = set(&chain_text(5, "lower"), "chain.carrier", key, v);
        expect_error(&t, &format!("chain.carrier.{key}"), line);
    }
}

#[test]
fn bad_segment_triangle_inequality_says_what_to_change() {
    // J_t of the whole chain too small for its length: the segments' J_t would be < J_p/2
    let (t, _) = set(&chain_text(5, "lower"), "chain", "total_jp_kg_m2", "2.0");
    let t = t.replace(
        "total_jp_kg_m2 = 2.0\n",
        "total_jp_kg_m2 = 2.0\ntotal_jt_kg_m2 = 200.0\n",
    );
    let line = t
        .lines()
        .position(|l| l.starts_with("total_jt_kg_m2"))
        .unwrap()
        + 1;
    let e = expect_error(&t, "chain.total_jt_kg_m2", line);
    assert!(e.contains("triangle inequality"), "{e}");
    assert!(e.contains("increase total_jt_kg_m2 to at least"), "{e}");
    // the least allowed value is accepted
    let least = 2.0 / 2.0 + 100.0 * 25.0 * 24.0 / (12.0 * 25.0);
    let ok = t.replace(
        "total_jt_kg_m2 = 200.0",
        &format!("total_jt_kg_m2 = {least:?}"),
    );
    parse(&ok);
    // the carrier's moments are checked too
    let (t, line) = set(
        &chain_text(5, "lower"),
        "chain.carrier",
        "jp_kg_m2",
        "170.0",
    );
    let e = expect_error(&t, "chain.carrier.jp_kg_m2", line);
    assert!(e.contains("triangle inequality"), "{e}");
}

#[test]
fn bad_joint_stiffness_damping_geometry_frame() {
    for key in ["k_n_m", "kt_n_m", "c_n_s_m", "ct_n_s_m"] {
        let (t, line) = set(&chain_text(5, "lower"), "chain.joint", key, "-1.0");
        let e = expect_error(&t, &format!("chain.joint.{key}"), line);
        assert!(e.contains("allowed: 0 or "), "{e}");
    }
    // zero stiffness and damping are allowed
    let (t, _) = set(&chain_text(5, "lower"), "chain.joint", "c_n_s_m", "0.0");
    parse(&t);
    for key in ["a_m", "b_m"] {
        let (t, line) = set(&chain_text(5, "lower"), "chain.joint", key, "0.0");
        expect_error(&t, &format!("chain.joint.{key}"), line);
    }
    let (t, line) = set(&chain_text(5, "lower"), "chain.joint", "frame", "\"outer\"");
    let e = expect_error(&t, "chain.joint.frame", line);
    assert!(e.contains("\"lower\"") && e.contains("\"inertial\""), "{e}");
}

#[test]
fn bad_unknown_keys_are_rejected_with_their_line() {
    for (section, key) in [
        ("chain", "n_segments"),
        ("chain.joint", "k_n_m"),
        ("chain.carrier", "mass_kg"),
    ] {
        let good = chain_text(5, "lower");
        let (t, line) = set(&good, section, key, "1");
        let t = t
            .lines()
            .enumerate()
            .map(|(i, l)| {
                if i + 1 == line {
                    format!("{}\nstifness = 3.0", good.lines().nth(i).unwrap())
                } else {
                    l.to_string()
                }
            })
            .collect::<Vec<_>>()
            .join("\n");
        let e = config::parse("bad.toml", &t).unwrap_err().to_string();
        assert!(e.contains("unknown field `stifness`"), "{e}");
        assert!(e.contains(&format!("line {}", line + 1)), "{section}: {e}");
    }
}

#[test]
fn bad_names_and_combinations() {
    // an explicit body with the name of a chain body
    let t = chain_text(3, "lower")
        + "\n[[body]]\nname = \"seg2\"\nmass_kg = 1.0\njt_kg_m2 = 1.0\njp_kg_m2 = 1.0\n";
    let line = t.lines().position(|l| l == "name = \"seg2\"").unwrap() + 1;
    let e = expect_error(&t, "body[0].name", line);
    assert!(e.contains("[chain]"), "{e}");
    // the carrier named like a segment
    let (t, line) = set(&chain_text(3, "lower"), "chain.carrier", "name", "\"seg3\"");
    expect_error(&t, "chain.carrier.name", line);
    // a chain and a fixed rotor in one file
    let t = chain_text(3, "lower").replace("[initial]\ntheta_dot = 100.0\n", "")
        + "\n[fixed_rotor]\nmass_kg = 1.0\njt_kg_m2 = 1.0\njp_kg_m2 = 1.0\na_m = 0.1\nb_m = 0.1\n\
           stiffness_n_m = 1.0\ndamping_n_s_m = 0.0\neccentricity_m = 0.0\n";
    let line = t.lines().position(|l| l.starts_with("n_segments")).unwrap() + 1;
    expect_error(&t, "chain.n_segments", line);
    // the common spin given twice
    let t = chain_text(3, "lower") + "theta_dot_rpm = 100.0\n";
    let line = t.lines().count();
    expect_error(&t, "initial.theta_dot_rpm", line);
    // a bad explicit rest position
    let t = chain_text(3, "lower")
        + "\n[[body]]\nname = \"p\"\nmass_kg = 1.0\njt_kg_m2 = 1.0\njp_kg_m2 = 1.0\n\
           position_m = [0.0, inf, 0.0]\n";
    let line = t.lines().count();
    expect_error(&t, "body[0].position_m[1]", line);
}
