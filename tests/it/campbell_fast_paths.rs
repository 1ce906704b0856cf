//! The fast paths of the Campbell diagram give the diagram of the plain ones.
//!
//! The lateral problem in complex coordinates against the real lateral problem, modes continued
//! along a sweep of speeds against dense eigen-solves at every speed, one eigenpair refined by
//! inverse iteration against the dense solve, and the diagram on one thread against several.

use freerotor::analysis::campbell::mac;
use freerotor::analysis::linear::{
    modes_of, modes_real_lateral, Direction, LateralPath, LinearModel, ModeSet, ModeSolver, Sweep,
};
use freerotor::model::system::System;
use freerotor::reference::chain::free_chain;
use freerotor::reference::twin::paper_case;
use num_complex::Complex64 as C64;

fn lambda(m: &freerotor::analysis::linear::Mode) -> C64 {
    C64::new(m.frequency_rad_s, m.decay_rate_1_s)
}

/// Both mode sets hold the same modes: the same number, kinds, directions and rigid-body
/// counts, whirl speeds within `tol` times the largest one (the normwise accuracy of a
/// backward-stable eigen-solver), and shapes with MAC 1 to `1e-8` wherever the whirl speed is
/// apart from the others (a shape is defined only up to its eigenspace).
fn same_modes(a: &ModeSet, b: &ModeSet, tol: f64, what: &str) {
    assert_eq!(a.modes.len(), b.modes.len(), "{what}: number of modes");
    let (ra, rb) = (a.rigid_body, b.rigid_body);
    assert_eq!(
        (ra.lateral, ra.axial, ra.torsional),
        (rb.lateral, rb.axial, rb.torsional),
        "{what}: rigid-body zeros"
    );
    let scale = a.modes.iter().map(|m| lambda(m).norm()).fold(0.0, f64::max);
    for x in &a.modes {
        // the nearest mode of the same kind and direction
        let y = b
            .modes
            .iter()
            .filter(|y| y.kind == x.kind && y.direction == x.direction)
            .min_by(|p, q| {
                (lambda(p) - lambda(x))
                    .norm()
                    .total_cmp(&(lambda(q) - lambda(x)).norm())
            })
            .unwrap_or_else(|| panic!("{what}: no {:?} {:?} mode", x.kind, x.direction));
        let err = (lambda(x) - lambda(y)).norm();
        assert!(
            err <= tol * scale,
            "{what}: {} vs {}: {:.2e} of {scale:.3e}",
            lambda(x),
            lambda(y),
            err / scale
        );
        let gap = a
            .modes
            .iter()
            .filter(|z| !std::ptr::eq(*z, x))
            .map(|z| (lambda(z) - lambda(x)).norm())
            .fold(f64::INFINITY, f64::min);
        if gap > 1e-6 * scale {
            let m = mac(&x.shape, &y.shape);
            assert!(
                m >= 1.0 - 1e-8,
                "{what}: shape of {} has MAC {m}",
                lambda(x)
            );
        }
    }
}

fn chain_config() -> System {
    let text = crate::common::chain_text(50, "lower");
    let cfg = freerotor::config::parse("chain.toml", &text).expect("a valid chain");
    cfg.system.expect("a system of bodies")
}

#[test]
fn complex_lateral_equals_real_lateral_twin_and_chains() {
    let mut cases: Vec<(String, System, Vec<f64>)> = (1..=4)
        .map(|c| {
            (
                format!("twin case {c}"),
                paper_case(c),
                vec![150.0, 1000.0, 2500.0],
            )
        })
        .collect();
    cases.push(("free chain".into(), free_chain(50), vec![2.0, 50.0]));
    cases.push((
        "chain on a carrier".into(),
        chain_config(),
        vec![10.0, 100.0],
    ));
    for (name, sys, speeds) in cases {
        for w in speeds {
            let lm = LinearModel::new(&sys, w).unwrap();
            let a = modes_of(&sys, &lm, w).unwrap();
            let b = modes_real_lateral(&sys, &lm, w).unwrap();
            same_modes(&a, &b, 1e-10, &format!("{name} at {w} rad/s"));
            // the complex formulation gives each whirl once: forward and backward by sign
            for m in a.modes.iter().filter(|m| m.direction != Direction::None) {
                assert_eq!(m.direction == Direction::Forward, m.frequency_rad_s >= 0.0);
            }
        }
    }
}

#[test]
fn non_isotropic_lateral_matrices_fall_back_to_the_real_formulation() {
    // closed-loop matrices need not commute with the quarter turn: a stiffness on X alone
    let sys = paper_case(2);
    let mut lm = LinearModel::new(&sys, 1000.0).unwrap();
    lm.k[(0, 0)] += 500.0;
    let a = modes_of(&sys, &lm, 1000.0).unwrap();
    let b = modes_real_lateral(&sys, &lm, 1000.0).unwrap();
    same_modes(&a, &b, 1e-12, "anisotropic twin");
    // the anisotropy matters: the spectrum is not the isotropic one
    let iso = modes_of(&sys, &LinearModel::new(&sys, 1000.0).unwrap(), 1000.0).unwrap();
    let moved = a
        .modes
        .iter()
        .zip(&iso.modes)
        .map(|(x, y)| (lambda(x) - lambda(y)).norm())
        .fold(0.0, f64::max);
    assert!(moved > 1e-3, "{moved}");
}

#[test]
fn modes_continued_along_a_sweep_equal_dense_solves() {
    for (name, sys, speeds) in [
        (
            "free chain",
            free_chain(30),
            (0..60).map(|i| i as f64 * 0.5).collect::<Vec<_>>(),
        ),
        (
            "twin case 2",
            paper_case(2),
            (0..80).map(|i| i as f64 * 2.5).collect(),
        ),
    ] {
        let lm1 = LinearModel::new(&sys, 1.0).unwrap();
        let solver = ModeSolver::new(&sys, &lm1, LateralPath::Auto);
        let mut sw = Sweep::default();
        for &w in &speeds {
            let a = solver.sweep_at(w, &mut sw).unwrap();
            let b = solver.at_speed(w).unwrap();
            same_modes(&a, &b, 1e-10, &format!("{name} at {w} rad/s"));
        }
        assert!(
            sw.continued > speeds.len() / 2,
            "{name}: only {} of {} speeds continued",
            sw.continued,
            speeds.len()
        );
    }
}

#[test]
fn refined_eigenpair_equals_the_dense_one() {
    // from the mode at 50 rad/s, with its whirl speed off by 1 %, to the mode at 50.7 rad/s
    let sys = free_chain(20);
    let lm1 = LinearModel::new(&sys, 1.0).unwrap();
    let solver = ModeSolver::new(&sys, &lm1, LateralPath::Auto);
    let before = solver.at_speed(50.0).unwrap();
    let after = solver.at_speed(50.7).unwrap();
    let scale = after
        .modes
        .iter()
        .map(|m| lambda(m).norm())
        .fold(0.0, f64::max);
    let mut checked = 0;
    for m in before.modes.iter().filter(|m| lambda(m).norm() > 1.0) {
        let (l, shape) = solver
            .refine(50.7, m.kind, lambda(m) * 1.01, &m.shape)
            .expect("converged");
        let exact = after
            .modes
            .iter()
            .min_by(|p, q| (lambda(p) - l).norm().total_cmp(&(lambda(q) - l).norm()))
            .unwrap();
        assert!(
            (lambda(exact) - l).norm() <= 1e-10 * scale,
            "{l} vs {}",
            lambda(exact)
        );
        assert!(mac(&shape, &exact.shape) >= 1.0 - 1e-8);
        checked += 1;
    }
    assert!(checked > 50);
}

#[test]
fn campbell_on_one_thread_equals_campbell_on_several() {
    use freerotor::analysis::campbell::campbell_threads;
    for (sys, speeds) in [
        (
            paper_case(2),
            (0..=40).map(|i| i as f64 * 2.5).collect::<Vec<_>>(),
        ),
        (free_chain(20), (0..60).map(|i| i as f64 * 0.5).collect()),
    ] {
        let one = campbell_threads(&sys, &speeds, &[1.0], 1).unwrap();
        assert!(!one.thresholds.is_empty());
        // whirl speeds to 1e-10 of the largest (normwise, as in `same_modes`), crossings to
        // 1e-9 of their speed
        let scale = one
            .branches
            .iter()
            .flat_map(|b| b.frequency_rad_s.iter().zip(&b.decay_rate_1_s))
            .fold(0.0, |m: f64, (f, d)| m.max(f.hypot(*d)));
        let close = |a: f64, b: f64, what: &str| {
            let tol = if what == "crossing" {
                1e-9 * a.abs()
            } else {
                1e-10 * scale
            };
            assert!((a - b).abs() <= tol, "{what}: {a} vs {b}");
        };
        for t in [2, 3] {
            // the parts start afresh where each thread begins: the same diagram to rounding
            let par = campbell_threads(&sys, &speeds, &[1.0], t).unwrap();
            assert_eq!(one.branches.len(), par.branches.len(), "{t} threads");
            for (a, b) in one.branches.iter().zip(&par.branches) {
                assert_eq!((a.kind, a.direction), (b.kind, b.direction));
                assert_eq!(a.speed_index, b.speed_index, "{t} threads, branch {}", a.id);
                for j in 0..a.speed_index.len() {
                    close(a.frequency_rad_s[j], b.frequency_rad_s[j], "frequency");
                    close(a.decay_rate_1_s[j], b.decay_rate_1_s[j], "decay rate");
                }
            }
            for (x, y) in [
                (&one.thresholds, &par.thresholds),
                (&one.critical, &par.critical),
            ] {
                assert_eq!(x.len(), y.len(), "{t} threads");
                for (a, b) in x.iter().zip(y.iter()) {
                    assert_eq!((a.branch, a.resolved), (b.branch, b.resolved));
                    close(a.speed_rad_s, b.speed_rad_s, "crossing");
                }
            }
        }
    }
}

/// Both diagrams hold the same branches (kinds, directions, speed indices; whirl speeds to
/// `1e-10` of the largest, the normwise accuracy of either solver) and the same thresholds and
/// critical speeds (to 1e-9 of their speed, with the same resolved flags). Thresholds are
/// compared on the branches whose decay rates rise well above that accuracy: where a decay
/// rate stays below it, its sign is rounding (returns how many branches those were).
fn same_diagram(
    a: &freerotor::analysis::campbell::Campbell,
    b: &freerotor::analysis::campbell::Campbell,
    what: &str,
) -> usize {
    let scale = a
        .branches
        .iter()
        .flat_map(|b| b.frequency_rad_s.iter().zip(&b.decay_rate_1_s))
        .fold(0.0, |m: f64, (f, d)| m.max(f.hypot(*d)));
    assert_eq!(a.branches.len(), b.branches.len(), "{what}: branches");
    for (x, y) in a.branches.iter().zip(&b.branches) {
        assert_eq!((x.kind, x.direction), (y.kind, y.direction), "{what}");
        assert_eq!(x.speed_index, y.speed_index, "{what}: branch {}", x.id);
        for j in 0..x.speed_index.len() {
            for (p, q) in [
                (x.frequency_rad_s[j], y.frequency_rad_s[j]),
                (x.decay_rate_1_s[j], y.decay_rate_1_s[j]),
            ] {
                assert!(
                    (p - q).abs() <= 1e-10 * scale,
                    "{what}: branch {} at speed {}: {p} vs {q}",
                    x.id,
                    x.speed_index[j]
                );
            }
        }
    }
    let neutral: Vec<usize> = a
        .branches
        .iter()
        .filter(|br| br.decay_rate_1_s.iter().all(|d| d.abs() <= 1e-8 * scale))
        .map(|br| br.id)
        .collect();
    let significant = |cs: &[freerotor::analysis::campbell::Crossing]| {
        cs.iter()
            .filter(|c| !neutral.contains(&c.branch))
            .cloned()
            .collect::<Vec<_>>()
    };
    let (ta, tb) = (significant(&a.thresholds), significant(&b.thresholds));
    for (name, x, y) in [
        ("thresholds", &ta, &tb),
        ("critical speeds", &a.critical, &b.critical),
    ] {
        assert_eq!(x.len(), y.len(), "{what}: {name}");
        for (p, q) in x.iter().zip(y.iter()) {
            assert_eq!(
                (p.branch, p.resolved),
                (q.branch, q.resolved),
                "{what}: {name}"
            );
            assert!(
                (p.speed_rad_s - q.speed_rad_s).abs() <= 1e-9 * p.speed_rad_s.abs(),
                "{what}: {name}: {} vs {}",
                p.speed_rad_s,
                q.speed_rad_s
            );
        }
    }
    neutral.len()
}

#[test]
fn campbell_of_an_80_body_chain_continued_equals_dense_solves_at_every_speed() {
    use freerotor::analysis::campbell::{campbell_with, CampbellOptions};
    // 80 bodies: beyond the size where the continuation used to be refused at every speed
    // (tight clusters of the chain's high tilting modes, the whole-chain nutation growing
    // out of the rigid-body zeros), on a grid coarse enough to make it work
    let sys = free_chain(80);
    let speeds: Vec<f64> = (0..=40).map(|i| i as f64 * 1.0).collect();
    let continued = campbell_with(
        &sys,
        &speeds,
        &[1.0],
        &CampbellOptions {
            threads: 1,
            continuation: true,
            ..CampbellOptions::default()
        },
    )
    .unwrap();
    let dense = campbell_with(
        &sys,
        &speeds,
        &[1.0],
        &CampbellOptions {
            threads: 2,
            continuation: false,
            ..CampbellOptions::default()
        },
    )
    .unwrap();
    assert!(
        continued.solves.continued >= speeds.len() - 3,
        "continued {:?}",
        continued.solves
    );
    assert_eq!(dense.solves.continued, 0);
    assert!(!dense.thresholds.is_empty() && !dense.critical.is_empty());
    // the one neutral branch: the nutation of the whole chain, an eigenvalue next to the
    // rigid-body zeros (whirl speed ∝ J_p / J_t of the chain, decay rate ~1e-9 1/s), whose
    // decay rate's sign is rounding in both solvers
    assert!(same_diagram(&continued, &dense, "80-body chain") <= 1);
    assert!(continued.thresholds.len() >= 10);
}
