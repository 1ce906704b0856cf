//! Reference models and helpers shared by the test modules.
//!
//! (System, exact answer) pairs, random states, chain configurations, and ideal actuators and
//! dampers.
#![allow(dead_code)]

use freerotor::config::control::ControlSpec;
use freerotor::control::damper::{ActuatorSpec, DamperSpec};
use freerotor::model::body::BodyId;
use freerotor::model::body::{Kinematics, RigidBody};
use freerotor::model::element::{Anchor, Damper, DampingFrame, Spring};
use freerotor::model::system::System;
use nalgebra::Vector3;
use num_complex::Complex64 as C64;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Seeded generator.
pub fn rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}

/// A random large-angle state of `n` bodies (|φy| < 1.2 rad).
pub fn random_state(r: &mut ChaCha8Rng, n: usize) -> (Vec<f64>, Vec<f64>) {
    let mut q = Vec::new();
    let mut qd = Vec::new();
    for _ in 0..n {
        q.extend([
            r.gen_range(-0.1..0.1),
            r.gen_range(-0.1..0.1),
            r.gen_range(-0.1..0.1),
            r.gen_range(-1.5..1.5),
            r.gen_range(-1.2..1.2),
            r.gen_range(-6.0..6.0),
        ]);
        qd.extend([
            r.gen_range(-3.0..3.0),
            r.gen_range(-3.0..3.0),
            r.gen_range(-3.0..3.0),
            r.gen_range(-50.0..50.0),
            r.gen_range(-50.0..50.0),
            r.gen_range(-1000.0..1000.0),
        ]);
    }
    (q, qd)
}

/// Two non-axisymmetric bodies, with springs and dampers of every kind at off-axis points,
/// including ground elements and dampers rotating with either body or fixed in space.
pub fn mixed_system() -> System {
    let mut s = System::default();
    s.bodies.push(RigidBody {
        name: "a".into(),
        mass_kg: 3.0,
        inertia_kg_m2: [0.02, 0.03, 0.04],
    });
    s.bodies.push(RigidBody {
        name: "b".into(),
        mass_kg: 2.0,
        inertia_kg_m2: [0.015, 0.01, 0.02],
    });
    let pts = [
        Vector3::new(0.1, -0.05, 0.2),
        Vector3::new(-0.07, 0.12, -0.03),
        Vector3::new(0.0, 0.0, 0.25),
    ];
    for (i, p) in pts.iter().enumerate() {
        let q = p + Vector3::new(0.01, 0.02 * i as f64, -0.015);
        s.springs.push(Spring {
            name: format!("s{i}"),
            a: Anchor::Body(freerotor::model::body::BodyId::from_index(0), *p),
            b: Anchor::Body(freerotor::model::body::BodyId::from_index(1), q),
            stiffness_n_m: 1e4 * (i + 1) as f64,
        });
        let frame = match i {
            0 => DampingFrame::Body(freerotor::model::body::BodyId::from_index(0)),
            1 => DampingFrame::Body(freerotor::model::body::BodyId::from_index(1)),
            _ => DampingFrame::Inertial,
        };
        s.dampers.push(Damper {
            name: format!("d{i}"),
            a: Anchor::Body(freerotor::model::body::BodyId::from_index(0), *p),
            b: Anchor::Body(freerotor::model::body::BodyId::from_index(1), q),
            damping_n_s_m: 10.0 * (i + 1) as f64,
            frame,
        });
    }
    s.springs.push(Spring {
        name: "g".into(),
        a: Anchor::Body(
            freerotor::model::body::BodyId::from_index(1),
            Vector3::new(0.05, 0.0, -0.1),
        ),
        b: Anchor::Ground(Vector3::new(0.0, 0.02, -0.1)),
        stiffness_n_m: 5e3,
    });
    s.dampers.push(Damper {
        name: "gd".into(),
        a: Anchor::Ground(Vector3::new(0.0, 0.02, -0.1)),
        b: Anchor::Body(
            freerotor::model::body::BodyId::from_index(0),
            Vector3::new(0.05, 0.0, -0.1),
        ),
        damping_n_s_m: 7.0,
        frame: DampingFrame::Inertial,
    });
    s
}

/// Matches two spectra. The rigid-body eigenvalues are zero with Jordan blocks (free rotor:
/// positions grow linearly under constant velocity), which rounding splits by about
/// `sqrt(eps) * |A|`; those are matched as a cluster: the same number below `1e-7 |λ|max` in each.
pub fn match_eigs(a: &[C64], b: &[C64], tol: f64) {
    assert_eq!(a.len(), b.len());
    let scale = a.iter().map(|v| v.norm()).fold(0.0, f64::max);
    let zero = 1e-7 * scale;
    let za = a.iter().filter(|v| v.norm() < zero).count();
    let zb = b.iter().filter(|v| v.norm() < zero).count();
    assert_eq!(za, zb, "different numbers of rigid-body eigenvalues");
    let a: Vec<C64> = a.iter().copied().filter(|v| v.norm() >= zero).collect();
    let b: Vec<C64> = b.iter().copied().filter(|v| v.norm() >= zero).collect();
    for (x, y) in partners(&a, &b) {
        let d = (x - y).norm();
        assert!(
            d <= tol * x.norm(),
            "eigenvalue {x} unmatched: nearest differs by {d:e}"
        );
    }
}

/// Each eigenvalue of `a` with its partner in `b` (`b` at least as long): the nearest not yet
/// taken, in the order of `a`.
pub fn partners(a: &[C64], b: &[C64]) -> Vec<(C64, C64)> {
    let mut used = vec![false; b.len()];
    a.iter()
        .map(|x| {
            let (j, _) = b
                .iter()
                .enumerate()
                .filter(|(j, _)| !used[*j])
                .map(|(j, y)| (j, (x - y).norm()))
                .min_by(|p, q| p.1.total_cmp(&q.1))
                .expect("a partner left");
            used[j] = true;
            (*x, b[j])
        })
        .collect()
}

/// A `[chain]` configuration: `n` segments on a carrier, joints with damping in `frame`.
pub fn chain_text(n: usize, frame: &str) -> String {
    format!(
        r#"title = "test chain"

[chain]
n_segments = {n}
name_prefix = "seg"
length_m = 5.0
total_mass_kg = 100.0
total_jp_kg_m2 = 2.0

[chain.joint]
k_n_m = 2e5
kt_n_m = 2e5
a_m = 0.05
b_m = 0.05
c_n_s_m = 5.0
ct_n_s_m = 5.0
frame = "{frame}"

[chain.carrier]
name = "carrier"
mass_kg = 500.0
jt_kg_m2 = 80.0
jp_kg_m2 = 120.0
half_length_m = 0.5

[initial]
theta_dot = 100.0
"#
    )
}

// Closed-loop helpers: actuators, dampers and kinematics of the twin-body rotor.

/// An actuator without limits (force, slew rate) at `p`, pushing along `d`.
pub fn actuator(name: &str, p: [f64; 3], d: [f64; 3]) -> ActuatorSpec {
    ActuatorSpec {
        name: name.into(),
        point_m: Vector3::from(p),
        other_point_m: Vector3::from(p),
        direction: Vector3::from(d),
        min_n: f64::NEG_INFINITY,
        max_n: f64::INFINITY,
        slew_n_s: f64::INFINITY,
    }
}

/// Six unlimited actuators (±x, ±y, ±z of the carrier) at each of `points`.
pub fn ideal_damper(points: &[[f64; 3]], c_nr: f64) -> DamperSpec {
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
        carrier: BodyId::from_index(0),
        other: BodyId::from_index(1),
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
        bandwidth_hz: f64::INFINITY,
        quantum_n: 0.0,
    }
}

/// A control specification of `dampers` on carrier body 0, without attitude control or noise.
pub fn spec_of(dampers: Vec<DamperSpec>) -> ControlSpec {
    ControlSpec {
        carrier: BodyId::from_index(0),
        enabled: true,
        noise: Default::default(),
        attitude: None,
        dampers,
    }
}

/// The kinematics of the `n` bodies of the state `y` (coordinates, then rates).
pub fn kin_of(y: &[f64], n: usize) -> Vec<Kinematics<f64>> {
    let nd = 6 * n;
    (0..n)
        .map(|i| Kinematics::new(&y[6 * i..6 * i + 6], &y[nd + 6 * i..nd + 6 * i + 6]))
        .collect()
}

/// A shipped closed-loop configuration (`config/closed_loop_case{case}.toml`): its system,
/// initial state, controllers and (rtol, atol).
pub fn closed_loop_case(case: usize) -> (System, Vec<f64>, ControlSpec, (f64, f64)) {
    let (cfg, spec) = freerotor::config::control::load_with_control(std::path::Path::new(
        &format!("config/closed_loop_case{case}.toml"),
    ))
    .unwrap();
    (
        cfg.system.unwrap(),
        cfg.initial_state.unwrap(),
        spec.unwrap(),
        (cfg.sim.rtol, cfg.sim.atol),
    )
}

/// A closed-loop run of `spec`, with the damper's exact unconstrained shortcut on or off.
pub fn run_closed_loop(
    sys: &System,
    y0: &[f64],
    spec: &ControlSpec,
    opts: &freerotor::control::closed_loop::LoopOptions,
    shortcut: bool,
) -> freerotor::control::closed_loop::ClosedLoopResult {
    let mut ch = freerotor::control::closed_loop::channels(spec).unwrap();
    for c in ch.iter_mut() {
        c.controller.set_unconstrained_shortcut(shortcut);
    }
    freerotor::control::closed_loop::run_channels(sys, y0, &mut ch, opts).unwrap()
}

/// The `freerotor` binary built for these tests (the modules that run it need feature `cli`).
#[cfg(feature = "cli")]
pub fn freerotor_bin() -> &'static str {
    env!("CARGO_BIN_EXE_freerotor")
}

/// An empty folder under the system's temporary folder, unique to this test process and `name`.
pub fn fresh_temp_dir(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("freerotor-{}-{}", name, std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Runs `freerotor report STUDY --out OUT` and returns what it printed and its status.
#[cfg(feature = "cli")]
pub fn run_report(study: &std::path::Path, out: &std::path::Path) -> std::process::Output {
    std::process::Command::new(freerotor_bin())
        .arg("report")
        .arg(study)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap()
}

/// Asserts the exit status of a run, showing its standard error otherwise.
#[cfg(feature = "cli")]
pub fn assert_exit(st: &std::process::Output, code: i32) {
    assert_eq!(
        st.status.code(),
        Some(code),
        "{}",
        String::from_utf8_lossy(&st.stderr)
    );
}

/// The continuous closed loop's modes at `w` (ideal controllers), by the one engine.
pub fn closed_loop_modes(
    sys: &System,
    spec: &ControlSpec,
    w: f64,
) -> Result<freerotor::analysis::linear::ModeSet, freerotor::control::ControlError> {
    use freerotor::control::{ClosedLoop, Loop};
    Ok(ClosedLoop::new(sys, spec)?
        .modes(Loop::Continuous, w)?
        .modes)
}
