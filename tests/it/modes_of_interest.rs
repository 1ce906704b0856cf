//! Modes of interest (shift-invert Krylov iteration on band factorizations) against dense
//! solves of the same system: the same modes, to the normwise accuracy of the dense solver.

use freerotor::analysis::campbell::{campbell_with, CampbellOptions};
use freerotor::analysis::linear::{
    LateralPath, LinearModel, Mode, ModeSelection, ModeSolver, Sweep,
};
use freerotor::reference::chain::free_chain;
use num_complex::Complex64 as C64;

fn lambda(m: &Mode) -> C64 {
    C64::new(m.frequency_rad_s, m.decay_rate_1_s)
}

/// The `k` modes of `all` nearest `centre` in whirl speed against the selected `modes`: the
/// same kinds, directions and whirl speeds to `tol` of the largest whirl speed of `all`.
fn same_as_nearest(all: &[Mode], modes: &[Mode], centre: C64, tol: f64, what: &str) {
    let scale = all.iter().map(|m| lambda(m).norm()).fold(0.0, f64::max);
    let by = |ms: &[Mode]| {
        let mut v: Vec<Mode> = ms.to_vec();
        v.sort_by(|a, b| {
            (lambda(a) - centre)
                .norm()
                .total_cmp(&(lambda(b) - centre).norm())
        });
        v
    };
    let (want, got) = (by(all), by(modes));
    assert!(!got.is_empty(), "{what}: no modes");
    for (i, (x, y)) in got.iter().zip(&want).enumerate() {
        assert_eq!(
            (x.kind, x.direction),
            (y.kind, y.direction),
            "{what}: mode {i} at {}",
            lambda(x)
        );
        let err = (lambda(x) - lambda(y)).norm();
        assert!(
            err <= tol * scale,
            "{what}: mode {i}: {} vs dense {}: {:.2e} of {scale:.3e}",
            lambda(x),
            lambda(y),
            err / scale
        );
    }
}

#[test]
fn lowest_20_modes_of_a_500_body_chain_equal_dense_solves() {
    let sys = free_chain(500);
    let lm = LinearModel::new(&sys, 1.0).unwrap();
    let dense = ModeSolver::new(&sys, &lm, LateralPath::Auto);
    let lowest =
        ModeSolver::new(&sys, &lm, LateralPath::Auto).with_selection(ModeSelection::Lowest(20));
    let w = 30.0;
    let all = dense.at_speed(w).unwrap();
    let few = lowest.at_speed(w).unwrap();
    assert_eq!(few.modes.len(), 20);
    same_as_nearest(
        &all.modes,
        &few.modes,
        C64::new(0.0, 0.0),
        1e-9,
        "lowest 20 at 30 rad/s",
    );
    // the rigid-body zeros beside them, as the dense solve counts them
    assert_eq!(few.rigid_body.lateral, all.rigid_body.lateral);
    // modes nearest a whirl frequency, forward and backward
    for f in [150.0, -400.0] {
        let near =
            ModeSolver::new(&sys, &lm, LateralPath::Auto).with_selection(ModeSelection::Nearest {
                frequency_rad_s: f,
                count: 8,
            });
        let got = near.at_speed(w).unwrap();
        assert_eq!(got.modes.len(), 8);
        same_as_nearest(
            &all.modes,
            &got.modes,
            C64::new(f, 0.0),
            1e-9,
            &format!("nearest {f}"),
        );
    }
}

#[test]
fn lowest_k_modes_of_a_56_body_chain_along_a_sweep_are_the_lowest_k_of_all_modes() {
    // every K from 1 to 60 (of the lateral block's 224 eigenvalues): the few by the Krylov
    // iteration at each speed, a large share of them picked from the whole spectrum continued
    // along the sweep, as for every mode; the same modes either way
    let sys = free_chain(56);
    let solver = || ModeSolver::for_system(&sys, LateralPath::Auto).unwrap();
    let speeds = [10.0, 20.0, 45.0, 99.5];
    let all: Vec<_> = speeds
        .iter()
        .map(|&w| solver().at_speed(w).unwrap())
        .collect();
    for k in 1..=60 {
        let few = solver().with_selection(ModeSelection::Lowest(k));
        let mut sw = Sweep::default();
        for (&w, all) in speeds.iter().zip(&all) {
            let got = few.sweep_at(w, &mut sw).unwrap();
            assert_eq!(got.modes.len(), k, "lowest:{k} at {w} rad/s");
            assert_eq!(got.rigid_body, all.rigid_body, "lowest:{k} at {w} rad/s");
            same_as_nearest(
                &all.modes,
                &got.modes,
                C64::new(0.0, 0.0),
                1e-9,
                &format!("lowest:{k} at {w} rad/s"),
            );
        }
        // from 28 modes on the iteration costs more than continuing all of them (and from 32
        // a dense solve at every speed was six times as much): those are continued
        assert_eq!(
            sw.continued > 0,
            few.continues_selection(),
            "lowest:{k}: {} continued, {} dense",
            sw.continued,
            sw.dense
        );
        if k >= 28 {
            assert_eq!(sw.continued, speeds.len() - 1, "lowest:{k}");
        }
    }
}

#[test]
fn campbell_of_the_lowest_modes_follows_the_lowest_of_all_modes_at_every_speed() {
    let sys = free_chain(30);
    let speeds: Vec<f64> = (0..=30).map(|i| i as f64 * 2.0).collect();
    let opts = |modes| CampbellOptions {
        threads: 1,
        modes,
        ..CampbellOptions::default()
    };
    let all = campbell_with(&sys, &speeds, &[1.0], &opts(ModeSelection::All)).unwrap();
    let few = campbell_with(&sys, &speeds, &[1.0], &opts(ModeSelection::Lowest(6))).unwrap();
    let scale = all
        .branches
        .iter()
        .flat_map(|b| b.frequency_rad_s.iter().zip(&b.decay_rate_1_s))
        .fold(0.0, |m: f64, (f, d)| m.max(f.hypot(*d)));
    let at = |c: &freerotor::analysis::campbell::Campbell, i: usize| -> Vec<C64> {
        let mut v: Vec<C64> = c
            .branches
            .iter()
            .filter_map(|b| {
                let j = b.speed_index.iter().position(|&s| s == i)?;
                Some(C64::new(b.frequency_rad_s[j], b.decay_rate_1_s[j]))
            })
            .collect();
        v.sort_by(|a, b| a.norm().total_cmp(&b.norm()));
        v
    };
    for (i, w) in speeds.iter().enumerate() {
        let (a, b) = (at(&all, i), at(&few, i));
        assert_eq!(b.len(), 6, "at {w} rad/s");
        for (x, y) in b.iter().zip(&a) {
            assert!((x - y).norm() <= 1e-9 * scale, "at {w} rad/s: {x} vs {y}");
        }
    }
    // a threshold of the lowest branches is located as in the whole diagram (the onsets not
    // resolved, where a decay rate leaves the rounding band of a near-neutral mode, the
    // nutation of the whole chain, lie at a grid speed that rounding decides)
    assert!(few.thresholds.iter().filter(|t| t.resolved).count() >= 2);
    for t in few.thresholds.iter().filter(|t| t.resolved) {
        assert!(
            all.thresholds
                .iter()
                .any(|u| (u.speed_rad_s - t.speed_rad_s).abs() <= 1e-9 * t.speed_rad_s.abs()),
            "threshold at {} rad/s not in the whole diagram",
            t.speed_rad_s
        );
    }
}

#[test]
fn solver_from_the_sparse_model_equals_the_solver_from_dense_matrices() {
    // the band path never forms the dense matrices: the same modes, twin and chains
    for (name, sys) in [
        ("twin case 2", freerotor::reference::twin::paper_case(2)),
        ("twin case 4", freerotor::reference::twin::paper_case(4)),
        ("free chain", free_chain(25)),
    ] {
        let lm = LinearModel::new(&sys, 1.0).unwrap();
        let dense = ModeSolver::new(&sys, &lm, LateralPath::Auto);
        let sparse = ModeSolver::for_system(&sys, LateralPath::Auto).unwrap();
        for w in [0.0, 40.0, 900.0] {
            let (a, b) = (dense.at_speed(w).unwrap(), sparse.at_speed(w).unwrap());
            assert_eq!(a.modes.len(), b.modes.len(), "{name} at {w}");
            assert_eq!(a.rigid_body, b.rigid_body, "{name} at {w}");
            for (x, y) in a.modes.iter().zip(&b.modes) {
                assert_eq!(
                    (x.kind, x.direction),
                    (y.kind, y.direction),
                    "{name} at {w}"
                );
                assert_eq!(lambda(x), lambda(y), "{name} at {w}");
            }
        }
    }
}

#[test]
fn campbell_of_the_lowest_modes_is_the_same_on_any_number_of_threads() {
    // the speeds are handed to whichever thread is free, so the order they are solved in
    // changes from run to run; the diagram must not
    let sys = free_chain(60);
    let speeds: Vec<f64> = (0..=24).map(|i| i as f64 * 4.0).collect();
    let run = |threads| {
        let opts = CampbellOptions {
            threads,
            modes: ModeSelection::Lowest(8),
            ..CampbellOptions::default()
        };
        campbell_with(&sys, &speeds, &[1.0], &opts).unwrap()
    };
    let one = run(1);
    assert!(one.branches.len() >= 8);
    for t in [2, 3] {
        let par = run(t);
        assert_eq!(one.branches.len(), par.branches.len(), "{t} threads");
        for (a, b) in one.branches.iter().zip(&par.branches) {
            assert_eq!(a.speed_index, b.speed_index, "{t} threads, branch {}", a.id);
            assert_eq!(
                a.frequency_rad_s, b.frequency_rad_s,
                "{t} threads, branch {}",
                a.id
            );
            assert_eq!(
                a.decay_rate_1_s, b.decay_rate_1_s,
                "{t} threads, branch {}",
                a.id
            );
        }
        let key = |c: &freerotor::analysis::campbell::Campbell| -> Vec<(usize, u64)> {
            c.thresholds
                .iter()
                .chain(&c.critical)
                .map(|x| (x.branch, x.speed_rad_s.to_bits()))
                .collect()
        };
        assert_eq!(key(&one), key(&par), "{t} threads: crossings");
    }
}

#[test]
fn modes_of_one_speed_are_the_same_on_any_number_of_threads() {
    // one speed on several threads: the Krylov basis orthogonalized by blocks of rows on
    // each, the pairs refined side by side, the axial and torsional blocks beside each other;
    // the sums are taken in one order whatever the threads, so the modes are the same bits
    let sys = free_chain(3000);
    let run = |threads| {
        ModeSolver::for_system_on(&sys, LateralPath::Auto, threads)
            .unwrap()
            .with_selection(ModeSelection::Lowest(20))
            .at_speed(30.0)
            .unwrap()
    };
    let one = run(1);
    assert_eq!(one.modes.len(), 20);
    for t in [2, 3] {
        let par = run(t);
        assert_eq!(one.rigid_body, par.rigid_body, "{t} threads");
        assert_eq!(one.modes.len(), par.modes.len(), "{t} threads");
        for (i, (a, b)) in one.modes.iter().zip(&par.modes).enumerate() {
            assert_eq!(
                (a.kind, a.direction),
                (b.kind, b.direction),
                "{t} threads, mode {i}"
            );
            assert_eq!(
                (a.frequency_rad_s.to_bits(), a.decay_rate_1_s.to_bits()),
                (b.frequency_rad_s.to_bits(), b.decay_rate_1_s.to_bits()),
                "{t} threads, mode {i}: {} vs {}",
                lambda(a),
                lambda(b)
            );
        }
    }
}

#[test]
fn a_layout_that_turns_with_the_spin_is_refused_by_the_sparse_model_as_by_the_dense_one() {
    use freerotor::analysis::linear::LinearError;
    use freerotor::model::body::BodyId;
    use freerotor::model::element::{Anchor, Spring};
    use nalgebra::Vector3;
    // the 40-body chain, and the same with one spring beside a joint, off the spin axis (the
    // matrices then change with the spin angle): the sparse model's check by two random
    // products at a second angle must refuse it as the dense model's entry-by-entry check does
    let sys = free_chain(40);
    assert!(LinearModel::new(&sys, 1.0).is_ok());
    for threads in [1, 2] {
        assert!(ModeSolver::for_system_on(&sys, LateralPath::Auto, threads).is_ok());
    }
    for k in [1e3, 1.0] {
        let mut off = sys.clone();
        let (lower, upper) = (BodyId::from_index(10), BodyId::from_index(11));
        off.springs.push(Spring {
            name: "off-axis".into(),
            a: Anchor::Body(lower, Vector3::new(0.05, 0.0, 0.05)),
            b: Anchor::Body(upper, Vector3::new(0.05, 0.0, -0.05)),
            stiffness_n_m: k,
        });
        let dense = match LinearModel::new(&off, 1.0) {
            Err(LinearError::NotAxisymmetricLayout { rel }) => rel,
            other => panic!("k = {k}: dense: {other:?}"),
        };
        for threads in [1, 2] {
            match ModeSolver::for_system_on(&off, LateralPath::Auto, threads) {
                Err(LinearError::NotAxisymmetricLayout { rel }) => {
                    // the products' measure is relative to rows of entries, the dense one to
                    // the largest entry: within a few rows' width of each other
                    assert!(
                        rel > 1e-9 && rel > dense / 100.0 && rel < dense * 100.0,
                        "k = {k}: sparse {rel:.3e} against dense {dense:.3e}"
                    );
                }
                Err(e) => panic!("k = {k}: sparse: {e}"),
                Ok(_) => panic!("k = {k}: sparse model accepted (dense: {dense:.3e})"),
            }
        }
    }
}

/// The whole chain's nutation as a rigid body: `Ω J_p / J_t` about its centre of mass
/// (segments of 2 kg, `J_t` 0.004, `J_p` 0.005 kg m², 0.1 m apart).
fn rigid_chain_nutation(n: usize, omega: f64) -> f64 {
    let nf = n as f64;
    let jt = nf * 0.004 + 2.0 * 0.1 * 0.1 * nf * (nf * nf - 1.0) / 12.0;
    omega * nf * 0.005 / jt
}

#[test]
fn lowest_modes_of_a_long_free_chain_carry_no_linear_momentum() {
    // 1200 bodies, beyond a dense solve: with the rigid-body motion removed exactly from the
    // iteration, no selected mode may hold any of it. Free of external forces, a mode of
    // non-zero eigenvalue carries no linear momentum (equal masses: the lateral displacements
    // sum to zero). The rigid-body zeros: the translations' and the twist's Jordan pairs
    // axially and torsionally; laterally (co-rotating coordinates) the translation's pair and
    // the tilt. The whole chain's nutation (Ω J_p / J_t of the rigid chain, 6.2e-5 rad/s at
    // 30 rad/s) lies below 1e-7 of the largest eigenvalue, where a dense solve counts it among
    // the zeros; the chain's solves in split form resolve it: it is the rigid chain's to
    // within its flexibility, of order (its frequency / the first bending frequency)²
    let n = 1200;
    let sys = free_chain(n);
    let lowest = ModeSolver::for_system(&sys, LateralPath::Auto)
        .unwrap()
        .with_selection(ModeSelection::Lowest(20));
    let got = lowest.at_speed(30.0).unwrap();
    let nutation = rigid_chain_nutation(n, 30.0);
    let found = got
        .modes
        .iter()
        .map(|m| m.frequency_rad_s)
        .filter(|f| *f > 0.0)
        .fold(f64::INFINITY, f64::min);
    let bending = got
        .modes
        .iter()
        .map(|m| m.frequency_rad_s.abs())
        .filter(|f| *f > 2.0 * nutation)
        .fold(f64::INFINITY, f64::min);
    let rel = (found - nutation).abs() / nutation;
    assert!(
        rel <= (nutation / bending).powi(2),
        "nutation {found:.9e} against the rigid chain's {nutation:.9e}: {rel:.2e}"
    );
    assert_eq!(got.modes.len(), 20);
    assert_eq!(
        (
            got.rigid_body.lateral,
            got.rigid_body.axial,
            got.rigid_body.torsional
        ),
        (3, 2, 2)
    );
    for mode in &got.modes {
        let s = &mode.shape;
        let (mut px, mut py, mut size) = (C64::new(0.0, 0.0), C64::new(0.0, 0.0), 0.0);
        for b in 0..n {
            px += s[4 * b];
            py += s[4 * b + 1];
            size += s[4 * b].norm() + s[4 * b + 1].norm();
        }
        assert!(
            px.norm().max(py.norm()) <= 1e-6 * size,
            "mode at {}: momentum {:.2e} of {size:.2e}",
            lambda(mode),
            px.norm().max(py.norm())
        );
    }
}

#[test]
fn lowest_bending_modes_of_ten_thousand_bodies_converge_like_the_shorter_chains() {
    // The free chain's bending whirl speeds fall as 1/n² with a correction in 1/n²: n² λ_k(n)
    // = L_k + c_k / n² + …, so the limit extrapolated from 2500 and 5000 bodies and the one
    // from 5000 and 10 000 bodies agree to the next order (observed 1e-8 relative). In
    // absolute coordinates a band solve determines these modes only to ε |K| (the stiffness's
    // condition grows like n⁴): at 10 000 bodies that is the eigenvalue itself, and they came
    // out wrong by factors; the solves in split form keep them to rounding of their own size.
    // Also the whole chain's nutation, against the rigid chain's.
    let omega = 30.0;
    let sizes = [2500, 5000, 10_000];
    let sets: Vec<Vec<Mode>> = sizes
        .iter()
        .map(|&n| {
            let got = ModeSolver::for_system(&free_chain(n), LateralPath::Auto)
                .unwrap()
                .with_selection(ModeSelection::Lowest(20))
                .at_speed(omega)
                .unwrap();
            assert_eq!(got.modes.len(), 20, "{n} bodies");
            assert_eq!(got.rigid_body.lateral, 3, "{n} bodies");
            let mut modes = got.modes;
            modes.sort_by(|a, b| a.frequency_rad_s.abs().total_cmp(&b.frequency_rad_s.abs()));
            modes
        })
        .collect();
    for (&n, modes) in sizes.iter().zip(&sets) {
        let nutation = rigid_chain_nutation(n, omega);
        let found = modes[0].frequency_rad_s;
        let bending = modes[1].frequency_rad_s.abs();
        let rel = (found - nutation).abs() / nutation;
        assert!(
            rel <= (nutation / bending).powi(2),
            "{n} bodies: nutation {found:.9e} against {nutation:.9e}"
        );
    }
    // the first three backward and forward bending whirls (after the nutation)
    for direction in [-1.0, 1.0] {
        for k in 0..3 {
            let scaled: Vec<f64> = sizes
                .iter()
                .zip(&sets)
                .map(|(&n, modes)| {
                    let f = modes
                        .iter()
                        .skip(1)
                        .filter(|m| m.frequency_rad_s * direction > 0.0)
                        .nth(k)
                        .expect("bending whirl")
                        .frequency_rad_s;
                    f * (n as f64).powi(2)
                })
                .collect();
            let limit = |a: f64, b: f64| (4.0 * b - a) / 3.0;
            let (coarse, fine) = (limit(scaled[0], scaled[1]), limit(scaled[1], scaled[2]));
            let rel = (coarse - fine).abs() / fine.abs();
            assert!(
                rel <= 1e-6,
                "direction {direction}, whirl {k}: n² λ = {scaled:?}, limits {coarse} and {fine}"
            );
        }
    }
}
