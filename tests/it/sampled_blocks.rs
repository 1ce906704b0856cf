//! The sampled loop's eigenvalues by its two quarter-turn blocks (a complex lateral block and
//! a real axial one) against those of the whole real monodromy matrix, in the loops the
//! shipped studies analyse: the case-2 and case-4 loops at their configured and at higher
//! control rates, with delays and the hold compensation, the attitude controller alone on the
//! passive alternatives' plants, speeds of both senses.

use freerotor::config::control::load_with_control;
use freerotor::control::analysis::{discrete_modes, monodromy, passive_rotating};
use freerotor::control::ControlSpec;
use freerotor::model::system::System;
use freerotor::numerics::linalg::real_eigenvalues_faer;
use nalgebra::DMatrix;
use num_complex::Complex64 as C64;
use std::path::Path;

fn load(case: usize) -> (System, ControlSpec) {
    let (cfg, spec) =
        load_with_control(Path::new(&format!("config/closed_loop_case{case}.toml"))).unwrap();
    (cfg.system.unwrap(), spec.unwrap())
}

/// The whole monodromy and its non-rigid eigenvalues, as `discrete_modes` filters them.
fn whole(sys: &System, spec: &ControlSpec, w: f64, extra: &[usize]) -> (DMatrix<f64>, Vec<C64>) {
    let (phi, _) = monodromy(sys, spec, w, 1.0, extra).unwrap();
    let mu = real_eigenvalues_faer(&phi)
        .unwrap()
        .into_iter()
        .filter(|mu| (mu - C64::new(1.0, 0.0)).norm() > 1e-6 && mu.norm() > 1e-300)
        .collect();
    (phi, mu)
}

/// The backward error of `mu` as an eigenvalue of `phi`: the least singular value of
/// `Φ − μI` over `‖Φ‖₂` (`μ` is an exact eigenvalue of a matrix that far from `Φ`).
fn backward_error(phi: &DMatrix<f64>, mu: C64) -> f64 {
    let n = phi.nrows();
    let m = DMatrix::from_fn(n, n, |i, j| {
        C64::new(phi[(i, j)], 0.0) - if i == j { mu } else { C64::new(0.0, 0.0) }
    });
    let s = m.singular_values();
    s.min() / phi.clone().singular_values().max()
}

/// Every eigenvalue of `a` has one of `b` within `tol` (matched one to one, nearest first),
/// among those above 1e-6 in modulus: a reset leaves deadbeat states (an output row the
/// controller never sets, the attitude torque about the spin axis, a delay line), whose zero
/// eigenvalues one computation finds as exact zeros and the other as rounding-sized ones (to
/// `ε^{1/k}` for a chain of `k`).
fn same_set(a: &[C64], b: &[C64], tol: f64) -> Result<(), String> {
    let keep = |v: &[C64]| -> Vec<C64> { v.iter().copied().filter(|m| m.norm() > 1e-6).collect() };
    let (a, b) = (&keep(a)[..], &keep(b)[..]);
    if a.len() != b.len() {
        let near1 = |v: &[C64]| -> Vec<String> {
            v.iter()
                .filter(|m| (*m - C64::new(1.0, 0.0)).norm() < 1e-3)
                .map(|m| format!("{:e}", (m - C64::new(1.0, 0.0)).norm()))
                .collect()
        };
        return Err(format!(
            "{} eigenvalues against {} (near 1: {:?} against {:?})",
            a.len(),
            b.len(),
            near1(a),
            near1(b)
        ));
    }
    for (x, y) in crate::common::partners(a, b) {
        if (x - y).norm() > tol {
            return Err(format!("{x} has no partner within {tol:e} (nearest {y})"));
        }
    }
    Ok(())
}

#[test]
fn sampled_loop_blocks_equal_the_whole_monodromy() {
    let mut checked = 0;
    for case in [2, 4] {
        let (sys, spec) = load(case);
        let mut fast = spec.clone();
        for d in &mut fast.dampers {
            d.rate_hz = 4000.0;
            d.compensate_hold = true;
            d.delay_samples = 1;
        }
        let mut attitude_only = spec.clone();
        attitude_only.dampers.clear();
        let rot = passive_rotating(&sys, &spec).unwrap();
        let loops = [
            (&sys, &spec),
            (&sys, &fast),
            (&rot, &attitude_only),
            (&sys, &attitude_only),
        ];
        for (s, c) in loops {
            let nc = c.controller_ids().len();
            for extra in [vec![0; nc], vec![1; nc]] {
                for w in [-700.0, 0.0, 20.0, 500.0, 1000.0, 2000.0] {
                    let mu: Vec<C64> = discrete_modes(s, c, w, 1.0, &extra)
                        .unwrap()
                        .iter()
                        .map(|m| m.mu)
                        .collect();
                    let (phi, reference) = whole(s, c, w, &extra);
                    // each block eigenvalue is an eigenvalue of the whole monodromy to
                    // rounding (backward error), and the two sets are the same eigenvalues:
                    // forward agreement is limited by the whole real matrix's conditioning,
                    // where a forward and a backward whirl nearly coincide (low speeds), to
                    // about √ε
                    for m in &mu {
                        let e = backward_error(&phi, *m);
                        assert!(
                            e < 1e-13,
                            "case {case} at {w} rad/s, {extra:?}: {m} backward error {e:e}"
                        );
                    }
                    let scale = reference.iter().map(|z| z.norm()).fold(1.0, f64::max);
                    same_set(&mu, &reference, 2e-8 * scale)
                        .unwrap_or_else(|e| panic!("case {case} at {w} rad/s, {extra:?}: {e}"));
                    checked += 1;
                }
            }
        }
    }
    assert_eq!(checked, 96);
}
