//! Undamped natural frequencies at standstill and undamped critical speeds (of any excitation
//! order) from small dense eigenproblems of the lateral plane, axial and torsional coordinates.

use super::assembly::{coord, eigenvalues, LinearError, LinearModel};
use super::modes::ModeKind;
use crate::model::system::System;
use nalgebra::{DMatrix, DVector};
use num_complex::Complex64 as C64;

/// Undamped natural frequencies at standstill of each kind, rad/s (non-zero, ascending): the
/// square roots of the positive eigenvalues of `M⁻¹K` on the lateral plane (`X, φy`, split into
/// translational and rotational by the mode shape), axial (`Z`) and torsional (`ψ`) coordinates.
pub fn natural_frequencies(sys: &System) -> Result<Vec<(ModeKind, f64)>, LinearError> {
    let lm = LinearModel::new(sys, 0.0)?;
    let n = sys.n_bodies();
    let plane: Vec<usize> = (0..n).flat_map(|b| [0, 4].map(|k| coord(b, k))).collect();
    let ax: Vec<usize> = (0..n).map(|b| coord(b, 2)).collect();
    let tor: Vec<usize> = (0..n).map(|b| coord(b, 5)).collect();
    let mut out = Vec::new();
    for (family, idx) in [(0, plane), (1, ax), (2, tor)] {
        let m = sub(&lm.m, &idx);
        let k = sub(&lm.k, &idx);
        let minv = DMatrix::from_diagonal(&m.diagonal().map(|v| 1.0 / v));
        let a = &minv * &k;
        let (vals, vecs) =
            crate::numerics::linalg::real_eigen(&a).ok_or(LinearError::NoConvergence)?;
        let scale = vals
            .iter()
            .map(|v| v.norm())
            .fold(0.0, f64::max)
            .max(1e-300);
        for (mu, v) in vals.into_iter().zip(vecs) {
            if mu.re <= 1e-9 * scale {
                continue;
            }
            let kind = match family {
                0 => {
                    let (mut tr, mut rot) = (0.0, 0.0);
                    for (j, &c) in idx.iter().enumerate() {
                        let e = m[(j, j)] * v[j].norm_sqr();
                        if c % 6 < 3 {
                            tr += e;
                        } else {
                            rot += e;
                        }
                    }
                    if tr >= rot {
                        ModeKind::Translational
                    } else {
                        ModeKind::Rotational
                    }
                }
                1 => ModeKind::Axial,
                _ => ModeKind::Torsional,
            };
            out.push((kind, mu.re.sqrt()));
        }
    }
    out.sort_by(|a, b| (a.0 as u8, a.1).partial_cmp(&(b.0 as u8, b.1)).unwrap());
    Ok(out)
}

/// Undamped critical speeds: spin speeds ω at which a forward lateral whirl speed equals ω.
///
/// In complex coordinates the undamped lateral equation is `M z̈ + ω G₁ ż + K z = 0` with
/// `G₁ = −i J_p` on each tilt coordinate. Setting `λ = ω` gives `(K − ω² M_eff) x = 0` with
/// `M_eff = diag(m, J_t − J_p)` per body: the positive eigenvalues `ω²` of `M_eff⁻¹ K` (zero ones
/// are rigid-body motions). Returns (kind of the critical mode, speed), ascending.
pub fn critical_speeds(sys: &System) -> Result<Vec<(ModeKind, f64)>, LinearError> {
    critical_speeds_order(sys, 1.0)
}

/// Undamped critical speeds for excitation order `k`: spin speeds ω at which a lateral whirl
/// speed equals `k ω` (`k = 1`: synchronous forward whirl; negative `k`: backward). With
/// `λ = kω` the undamped complex equation becomes `(K − ω² (k² M − k J_p-terms)) x = 0`, i.e.
/// `M_eff = diag(k² m, k² J_t − k J_p)` per body.
pub(crate) fn critical_speeds_order(
    sys: &System,
    k_order: f64,
) -> Result<Vec<(ModeKind, f64)>, LinearError> {
    let mut undamped = sys.clone();
    undamped.dampers.clear();
    let l1 = LinearModel::new(&undamped, 0.0)?;
    let n = sys.n_bodies();
    // lateral complex coordinates: (X, Y) → z; (φy, −φx) → φ; the real X-plane block suffices
    // for an isotropic layout: K_lat = K restricted to (X, φy) of every body.
    let idx: Vec<usize> = (0..n)
        .map(|b| 6 * b)
        .chain((0..n).map(|b| 6 * b + 4))
        .collect();
    let k = sub(&l1.k, &idx);
    let mut meff = DMatrix::<f64>::zeros(2 * n, 2 * n);
    for (j, b) in sys.bodies.iter().enumerate() {
        let [jt, _, jp] = b.inertia_kg_m2;
        meff[(j, j)] = k_order * k_order * b.mass_kg;
        meff[(n + j, n + j)] = k_order * k_order * jt - k_order * jp;
    }
    let mut out = Vec::new();
    if (0..2 * n).any(|i| meff[(i, i)].abs() < 1e-12 * meff[(i, i)].abs().max(1.0)) {
        // J_t = J_p: that tilt never becomes critical; drop it from the pencil
        let keep: Vec<usize> = (0..2 * n)
            .filter(|&i| meff[(i, i)].abs() >= 1e-12)
            .collect();
        let k2 = sub(&k, &keep);
        let m2 = sub(&meff, &keep);
        return crit_from(&k2, &m2, &keep, n);
    }
    out.extend(crit_from(&k, &meff, &(0..2 * n).collect::<Vec<_>>(), n)?);
    Ok(out)
}

fn sub(a: &DMatrix<f64>, idx: &[usize]) -> DMatrix<f64> {
    DMatrix::from_fn(idx.len(), idx.len(), |r, c| a[(idx[r], idx[c])])
}

fn crit_from(
    k: &DMatrix<f64>,
    meff: &DMatrix<f64>,
    keep: &[usize],
    n: usize,
) -> Result<Vec<(ModeKind, f64)>, LinearError> {
    let minv = DMatrix::from_diagonal(&meff.diagonal().map(|v| 1.0 / v));
    let a = &minv * k;
    let scale = a.amax().max(1e-300);
    let mut out = Vec::new();
    for mu in eigenvalues(&a)? {
        if mu.re <= 1e-9 * scale || mu.im.abs() > 1e-9 * mu.norm() {
            continue;
        }
        let v = eigvec(&a, mu);
        let (mut tr, mut rot) = (0.0, 0.0);
        for (j, &g) in keep.iter().enumerate() {
            let e = meff[(j, j)].abs() * v[j].norm_sqr();
            if g < n {
                tr += e;
            } else {
                rot += e;
            }
        }
        let kind = if tr >= rot {
            ModeKind::Translational
        } else {
            ModeKind::Rotational
        };
        out.push((kind, mu.re.sqrt()));
    }
    out.sort_by(|a, b| a.1.total_cmp(&b.1));
    Ok(out)
}

/// Eigenvector of the real matrix `a` for eigenvalue `s` by complex inverse iteration.
fn eigvec(a: &DMatrix<f64>, s: C64) -> Vec<C64> {
    let n = a.nrows();
    let scale = a.amax().max(1.0);
    let shift = s + C64::new(1e-11 * scale, 1e-11 * scale);
    let mut b = a.map(|v| C64::new(v, 0.0));
    for i in 0..n {
        b[(i, i)] -= shift;
    }
    let lu = b.lu();
    let mut x = DVector::from_fn(n, |i, _| {
        C64::new(1.0 + 0.1 * i as f64, 0.3 - 0.01 * i as f64)
    });
    for _ in 0..3 {
        match lu.solve(&x) {
            Some(y) => {
                let nrm = y.iter().map(|v| v.norm_sqr()).sum::<f64>().sqrt();
                if nrm == 0.0 || !nrm.is_finite() {
                    break;
                }
                x = y / C64::new(nrm, 0.0);
            }
            None => break,
        }
    }
    x.iter().copied().collect()
}
