//! The co-rotating complex coordinates of the lateral motion: the quarter turn about the spin
//! axis on each body's lateral coordinates `(X, Y, φx, φy)`, the test that a matrix commutes
//! with it (isotropic supports and couplings), and the change between the real lateral
//! coordinates and the complex ones `z`, `φ` of each body in which the mode solver's lateral
//! block is half the size; in the real lateral formulation, the co-rotating projections that
//! split a double eigenvalue of a circular whirl and tell its counter-rotating image apart.

use super::sparse::Entries;
use num_complex::Complex64 as C64;

/// Quarter turn about the spin axis on the lateral coordinates `(X, Y, φx, φy)` of a body, row
/// `i`: `(Rv)_i = sign · v_partner`.
fn quarter_turn(i: usize) -> (usize, f64) {
    match i % 4 {
        0 | 2 => (i + 1, -1.0),
        _ => (i - 1, 1.0),
    }
}

/// Whether the lateral part of a matrix of the model (entries by model coordinates; lateral
/// coordinates `(X, Y, φx, φy)` of each body) commutes with the quarter turn, to
/// rounding: `(R A)_ij = (A R)_ij` wherever either side has an entry.
pub(super) fn isotropic_entries(e: &Entries) -> bool {
    // lateral index (4 per body) of a model coordinate
    let lateral = |c: usize| match c % 6 {
        0 => Some(4 * (c / 6)),
        1 => Some(4 * (c / 6) + 1),
        3 => Some(4 * (c / 6) + 2),
        4 => Some(4 * (c / 6) + 3),
        _ => None,
    };
    // the lateral coordinates keep the order of the model's, so the entries stay sorted
    let lat = Entries::from_sorted(
        4 * e.n_rows().div_ceil(6),
        e.entries.len(),
        e.iter()
            .filter_map(|((i, j), v)| Some(((lateral(i)?, lateral(j)?), v))),
    );
    let scale = lat.entries.iter().fold(0.0, |m: f64, e| m.max(e.1.abs()));
    if scale == 0.0 {
        return true;
    }
    let partner = |i: usize| quarter_turn(i).0;
    let sign = |i: usize| quarter_turn(i).1;
    // `R A − A R` at `(partner(r), c)` and at `(r, partner(c))` beside an entry `v` at `(r, c)`:
    // both combine `v` with the entry `w` at `(partner(r), partner(c))`
    (0..lat.n_rows()).all(|r| {
        lat.row(r).iter().all(|&(c, v)| {
            let w = lat.get(partner(r), partner(c));
            (sign(partner(r)) * v + sign(c) * w).abs() <= 1e-12 * scale
                && (sign(r) * w + sign(partner(c)) * v).abs() <= 1e-12 * scale
        })
    })
}

/// Entries of the co-rotating basis vector `p` (complex coordinate `z` or `φ` of body `p / 2`)
/// in the real lateral coordinates: `(row, value)` twice.
pub(super) fn corotating(p: usize) -> [(usize, C64); 2] {
    let h = std::f64::consts::FRAC_1_SQRT_2;
    let b = p / 2;
    if p % 2 == 0 {
        [(4 * b, C64::new(h, 0.0)), (4 * b + 1, C64::new(0.0, -h))]
    } else {
        [(4 * b + 2, C64::new(0.0, h)), (4 * b + 3, C64::new(h, 0.0))]
    }
}

/// Real lateral shape `E u` of a complex-coordinate shape `u`.
pub(super) fn complex_to_real(u: &[C64]) -> Vec<C64> {
    let mut v = vec![C64::new(0.0, 0.0); 2 * u.len()];
    for (p, &up) in u.iter().enumerate() {
        for (i, e) in corotating(p) {
            v[i] += e * up;
        }
    }
    v
}

/// Complex-coordinate shape `Eᴴ v` of a real lateral shape `v`.
pub(super) fn real_to_complex(v: &[C64]) -> Vec<C64> {
    (0..v.len() / 2)
        .map(|p| corotating(p).iter().map(|&(i, e)| e.conj() * v[i]).sum())
        .collect()
}

/// In the real lateral formulation a circular whirl whose forward and backward images coincide
/// (non-gyroscopic isotropic modes) gives a double eigenvalue whose eigenvectors mix the
/// co-rotating (`z`) and counter-rotating (`w`) components arbitrarily. For every cluster of
/// equal eigenvalues this keeps the independent co-rotating projections
/// (`X' = (X + iY)/2, Y' = −iX'`, `φy' = (φy − iφx)/2, φx' = iφy'`), one per whirl.
pub(super) fn split_degenerate(
    idx: &[usize],
    masses: &[f64],
    eig: Vec<C64>,
    vecs: Vec<Vec<C64>>,
    nb: usize,
) -> (Vec<C64>, Vec<Vec<C64>>) {
    let scale = eig.iter().map(|v| v.norm()).fold(0.0, f64::max).max(1.0);
    let pos = |c: usize| idx.iter().position(|&x| x == c);
    let i = C64::new(0.0, 1.0);
    let project = |v: &[C64]| -> Vec<C64> {
        let mut u = v.to_vec();
        for b in 0..idx.iter().map(|c| c / 6).max().map_or(0, |m| m + 1) {
            if let (Some(ix), Some(iy), Some(ipx), Some(ipy)) =
                (pos(6 * b), pos(6 * b + 1), pos(6 * b + 3), pos(6 * b + 4))
            {
                let x = (v[ix] + i * v[iy]) * 0.5;
                let py = (v[ipy] - i * v[ipx]) * 0.5;
                u[ix] = x;
                u[iy] = -i * x;
                u[ipy] = py;
                u[ipx] = i * py;
            }
        }
        u
    };
    let dot =
        |a: &[C64], b: &[C64]| -> C64 { (0..nb).map(|j| a[j].conj() * b[j] * masses[j]).sum() };
    let (mut e_out, mut v_out) = (Vec::new(), Vec::new());
    let mut taken = vec![false; eig.len()];
    for k in 0..eig.len() {
        if taken[k] {
            continue;
        }
        // zero (rigid-body) eigenvalues are counted, not classified: leave them as they are
        let g: Vec<usize> = if eig[k].norm() < 1e-7 * scale {
            vec![k]
        } else {
            (k..eig.len())
                .filter(|&j| !taken[j] && (eig[j] - eig[k]).norm() <= 1e-7 * scale)
                .collect()
        };
        for &j in &g {
            taken[j] = true;
        }
        if g.len() == 1 {
            e_out.push(eig[g[0]]);
            v_out.push(vecs[g[0]].clone());
            continue;
        }
        let mut basis: Vec<Vec<C64>> = Vec::new();
        for &j in &g {
            let v = &vecs[j];
            let n0 = dot(v, v).re.sqrt();
            let mut u = project(v);
            for q in &basis {
                let c = dot(q, &u) / dot(q, q);
                for (x, y) in u.iter_mut().zip(q) {
                    *x -= c * y;
                }
            }
            if dot(&u, &u).re.sqrt() > 0.1 * n0 {
                basis.push(u);
            }
        }
        for u in basis {
            e_out.push(eig[g[0]]);
            let mut full = u;
            full.resize(vecs[g[0]].len(), C64::new(0.0, 0.0));
            v_out.push(full);
        }
    }
    (e_out, v_out)
}

/// Whether an eigenvector of the real lateral problem lives mostly in the counter-rotating
/// components (`X − iY`, `φy + iφx`): the conjugate image of a circular whirl.
pub(super) fn counter_rotating(idx: &[usize], n: usize, masses: &[f64], v: &[C64]) -> bool {
    let i = C64::new(0.0, 1.0);
    let pos = |c: usize| idx.iter().position(|&x| x == c).unwrap();
    let (mut zp, mut wp) = (0.0, 0.0);
    for b in 0..n {
        let (ix, iy, ipx, ipy) = (pos(6 * b), pos(6 * b + 1), pos(6 * b + 3), pos(6 * b + 4));
        let z = v[ix] + i * v[iy];
        let w = v[ix] - i * v[iy];
        let pz = v[ipy] - i * v[ipx];
        let pw = v[ipy] + i * v[ipx];
        zp += masses[ix] * z.norm_sqr() + masses[ipx] * pz.norm_sqr();
        wp += masses[ix] * w.norm_sqr() + masses[ipx] * pw.norm_sqr();
    }
    wp > zp
}
