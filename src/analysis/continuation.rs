//! Continuation of a block's eigenpairs along a sweep of speeds and refinement of single
//! eigenpairs: the predicted rate of change of each eigenvalue with the speed, inverse and
//! Rayleigh-quotient iteration through the block's band (or chain) factorization, clusters
//! resolved together, the continued set accepted only if complete ([`super::solver::Sweep`]).

use super::assembly::LinearError;
use super::modes::mac;
use super::shift_invert::*;
use super::solver::{Block, Sweep};
use crate::numerics::linalg::Band;
use nalgebra::DMatrix;
use num_complex::Complex64 as C64;
impl Block {
    pub(super) fn pencil(&self, r: f64) -> Pencil {
        let n = self.sqrt_m.len();
        let (kl, ku) = self.band;
        let d = Band::from_fn(n, kl, ku, |i, j| self.c.get(i, j) + self.g.get(i, j) * r);
        let e = Band::from_fn(n, kl, ku, |i, j| self.k.get(i, j) + self.kc.get(i, j) * r);
        let (dmax, emax) = (d.amax(), e.amax());
        Pencil {
            d,
            e,
            dmax,
            emax,
            chain: None,
        }
    }

    /// [`Block::pencil`] with its quadratic also in the split form of a free chain, where the
    /// block is one ([`Block::split_chain`]): then [`ShiftInvert`] solves in that form.
    pub(super) fn split_pencil(&self, r: f64) -> Pencil {
        let mut p = self.pencil(r);
        p.chain = self.chain().map(|c| c.quadratic(r));
        p
    }

    /// Rate of change `ds/dr` of the eigenvalue `s` (displacement `x`) of `p` with the speed
    /// factor, to first order: `−xᴴ (s G + K_c) x / xᴴ (2 s + D) x`, the derivative of
    /// `det Q(s, r) = 0` with the right eigenvector standing in for the left one (exact where
    /// the damping vanishes: the undamped gyroscopic quadratic is Hermitian on the imaginary
    /// axis). `O(n · bandwidth)`.
    pub(super) fn rate(&self, p: &Pencil, s: C64, x: &[C64]) -> C64 {
        // row by row, without temporaries: the products G x, K_c x, D x of the same band rows
        let (mut num, mut den) = (C64::new(0.0, 0.0), C64::new(0.0, 0.0));
        for i in 0..x.len() {
            let xc = x[i].conj();
            let (j0, g) = self.g.row(i);
            let (_, kc) = self.kc.row(i);
            let (_, d) = p.d.row(i);
            let xs = &x[j0..];
            let gx: C64 = g.iter().zip(xs).map(|(a, b)| a * b).sum();
            let kx: C64 = kc.iter().zip(xs).map(|(a, b)| a * b).sum();
            let dx: C64 = d.iter().zip(xs).map(|(a, b)| a * b).sum();
            num += xc * (s * gx + kx);
            den += xc * (s * 2.0 * x[i] + dx);
        }
        if den.norm() > 0.0 {
            -num / den
        } else {
            C64::new(0.0, 0.0)
        }
    }

    /// All eigenpairs at speed factor `r`, continued from those of `sw` (a nearby speed): each
    /// non-zero eigenvalue predicted from its rate of change ([`Block::rate`]) and refined with
    /// its eigenvector ([`Block::refine_pair`]); where two refinements meet one eigenvalue, the
    /// cluster around it is solved together ([`Block::resolve_cluster`]); an eigenvalue that
    /// the last dense solve counted among the zeros and that has grown since is found at the
    /// trace defect. The continued set is accepted only if every pair converged, no two are
    /// one eigenpair found twice (eigenvalues within 1e-8 of the largest and parallel
    /// eigenvectors) and their sum, with the zeros, is the trace of the state matrix (`−tr D`,
    /// to 1e-9 of the sum of magnitudes and to half the zero threshold, `0.5e-7 max|s|`): then
    /// they are distinct eigenpairs of the right number, the whole spectrum, and no eigenvalue
    /// that a dense solve would count as non-zero is missing. A refused step is tried again in
    /// halves ([`Block::continue_to`]); then (and at the first speed) a dense eigen-solve.
    /// Each step costs `O(n · bandwidth²)` per eigenpair. Returns the eigenvalues and
    /// displacements as [`Block::dense_pairs`], zeros included.
    pub(super) fn continued_pairs(
        &self,
        r: f64,
        sw: &mut Sweep,
    ) -> Result<(Vec<C64>, Vec<Vec<C64>>), LinearError> {
        let nb = self.sqrt_m.len();
        let zero = C64::new(0.0, 0.0);
        let with_zeros = |sw: &Sweep| {
            let eig: Vec<C64> = sw
                .pairs
                .iter()
                .map(|p| p.0)
                .chain(std::iter::repeat_n(zero, sw.zeros))
                .collect();
            let vecs: Vec<Vec<C64>> = sw
                .pairs
                .iter()
                .map(|p| p.1.clone())
                .chain(std::iter::repeat_n(vec![zero; nb], sw.zeros))
                .collect();
            (eig, vecs)
        };
        if !sw.pairs.is_empty() && r != sw.r && self.continue_to(r, sw, 0) {
            sw.continued += 1;
            return Ok(with_zeros(sw));
        }
        let (eig, vecs) = self.dense_pairs(r)?;
        let scale = eig.iter().map(|v| v.norm()).fold(0.0, f64::max).max(1.0);
        sw.r = r;
        sw.zeros = eig.iter().filter(|s| s.norm() < 1e-7 * scale).count();
        sw.zero_vecs = eig
            .iter()
            .zip(&vecs)
            .filter(|(s, _)| s.norm() < 1e-7 * scale)
            .map(|(_, v)| v.clone())
            .collect();
        sw.pairs = eig
            .iter()
            .zip(&vecs)
            .filter(|(s, _)| s.norm() >= 1e-7 * scale)
            .map(|(s, v)| (*s, v.clone(), zero))
            .collect();
        let p = self.pencil(r);
        for q in &mut sw.pairs {
            q.2 = self.rate(&p, q.0, &q.1);
        }
        sw.dense += 1;
        Ok((eig, vecs))
    }

    /// Continues the pairs of `sw` to speed factor `r`: in one step, or where that step is
    /// refused, in two halves (recursively, down to 1/16 of the step). Leaves `sw` at the last
    /// speed factor reached and returns whether it is `r`.
    pub(super) fn continue_to(&self, r: f64, sw: &mut Sweep, depth: u32) -> bool {
        if self.continue_step(r, sw) {
            return true;
        }
        if depth >= 4 {
            return false;
        }
        let mid = 0.5 * (sw.r + r);
        self.continue_to(mid, sw, depth + 1) && self.continue_to(r, sw, depth + 1)
    }

    /// One continuation step of the pairs of `sw` to speed factor `r`: each eigenvalue
    /// predicted from its rate ([`Block::rate`]) and refined with its eigenvector
    /// ([`Block::refine_pair`]); the set accepted if complete.
    pub(super) fn continue_step(&self, r: f64, sw: &mut Sweep) -> bool {
        let p = self.pencil(r);
        let dr = r - sw.r;
        let mut next = Vec::with_capacity(sw.pairs.len());
        for (s, x, ds) in &sw.pairs {
            let Some((t, y)) = self.refine_pair(&p, s + ds * dr, x) else {
                return false;
            };
            let rate = self.rate(&p, t, &y);
            next.push((t, y, rate));
        }
        // where two refinements met one eigenvalue (a tight cluster), the cluster is solved
        // together
        for _ in 0..64 {
            let dups = duplicates(&next);
            let Some(&(i, _)) = dups.first() else {
                break;
            };
            if !self.resolve_cluster(&p, sw, dr, next[i].0, &mut next) {
                return false;
            }
        }
        let mut zeros = sw.zeros;
        if duplicates(&next).is_empty() && zeros > 0 {
            // an eigenvalue that the last dense solve counted among the zeros and that has
            // grown since: it is what the sum of the others misses of the trace
            let missing = trace_defect(&next, &p);
            let scale = next.iter().map(|q| q.0.norm()).fold(1.0, f64::max);
            if missing.norm() > 0.5e-7 * scale && missing.norm() < 1e-5 * scale {
                let found = sw.zero_vecs.iter().find_map(|v| {
                    let (t, y) = self.refine_pair(&p, missing, v)?;
                    ((t - missing).norm() <= 0.1 * missing.norm()).then_some((t, y))
                });
                if let Some((t, y)) = found {
                    let rate = self.rate(&p, t, &y);
                    next.push((t, y, rate));
                    zeros -= 1;
                }
            }
        }
        if complete(&next, &p) {
            sw.r = r;
            sw.pairs = next;
            sw.zeros = zeros;
            true
        } else {
            false
        }
    }

    /// Re-solves the eigenpairs of a cluster around `c`, where two continued pairs of `next`
    /// converged to one eigenvalue: the previous eigenvectors of the pairs whose predictions
    /// lie near `c` span the cluster's invariant subspace to first order; two steps of block
    /// inverse iteration at `c` sharpen it, the Rayleigh–Ritz projection of the state matrix on
    /// it separates the eigenvalues, and each Ritz pair is refined ([`Block::refine_pair`]).
    /// The results replace the cluster's entries of `next`. Returns false when the cluster is
    /// too large or a refinement fails.
    pub(super) fn resolve_cluster(
        &self,
        p: &Pencil,
        sw: &Sweep,
        dr: f64,
        c: C64,
        next: &mut [(C64, Vec<C64>, C64)],
    ) -> bool {
        let nb = self.sqrt_m.len();
        let w0 = self.w0;
        let pred: Vec<C64> = sw.pairs.iter().map(|q| q.0 + q.2 * dr).collect();
        // radius: how far the members that met at `c` travelled from their predictions
        let travel = next
            .iter()
            .zip(&pred)
            .filter(|(q, _)| (q.0 - c).norm() <= 1e-8 * c.norm().max(1.0))
            .map(|(_, &s)| (s - c).norm())
            .fold(0.0, f64::max);
        let radius = 3.0 * travel + 1e-8 * c.norm().max(1.0);
        let members: Vec<usize> = (0..pred.len())
            .filter(|&m| (pred[m] - c).norm() <= radius || (next[m].0 - c).norm() <= radius)
            .collect();
        let k = members.len();
        if !(2..=64).contains(&k) {
            return false;
        }
        // state vectors [x, s x / w0] of the previous pairs
        let mut basis: Vec<Vec<C64>> = members
            .iter()
            .map(|&m| {
                let (s, x, _) = &sw.pairs[m];
                x.iter()
                    .copied()
                    .chain(x.iter().map(|v| v * s / w0))
                    .collect()
            })
            .collect();
        // the shift at the centre of the predictions, not on the eigenvalue found twice (whose
        // direction would swamp the others)
        let sigma = members.iter().map(|&m| pred[m]).sum::<C64>() / k as f64;
        let Some(mut op) = ShiftInvert::new(p, w0, sigma) else {
            return false;
        };
        let mut y = vec![C64::new(0.0, 0.0); 2 * nb];
        for _ in 0..2 {
            if !orthonormalize(&mut basis) {
                return false;
            }
            for v in basis.iter_mut() {
                op.apply(v, &mut y);
                v.copy_from_slice(&y);
            }
        }
        if !orthonormalize(&mut basis) {
            return false;
        }
        // H = Qᴴ A Q
        let av: Vec<Vec<C64>> = basis
            .iter()
            .map(|v| {
                let mut out = vec![C64::new(0.0, 0.0); 2 * nb];
                apply_state(p, w0, v, &mut out);
                out
            })
            .collect();
        let h = DMatrix::from_fn(k, k, |i, j| {
            basis[i]
                .iter()
                .zip(&av[j])
                .map(|(a, b)| a.conj() * b)
                .sum::<C64>()
        });
        let Some((theta, z)) = crate::numerics::linalg::complex_eigen(&h) else {
            return false;
        };
        for ((&m, t), zj) in members.iter().zip(theta).zip(z) {
            let x1: Vec<C64> = (0..nb)
                .map(|i| (0..k).map(|q| basis[q][i] * zj[q]).sum())
                .collect();
            let Some((s, x)) = self.refine_pair(p, t, &x1) else {
                return false;
            };
            let rate = self.rate(p, s, &x);
            next[m] = (s, x, rate);
        }
        true
    }

    /// One eigenpair of the balanced state matrix `[[0, w0 I], [−E/w0, −D]]` near `sigma0`,
    /// from the (mass-normalized) displacement `start`: three steps of inverse iteration at the
    /// shift `sigma0`, then Rayleigh quotient steps (the shift updated to the quotient
    /// `θ = σ + 1/(xᴴ y)`, `y = (A − σ)⁻¹ x`), until the backward error of the eigenpair,
    /// `|x − (θ − σ) y| / (|y| |A|)`, is at rounding level (1e-13). `(A − σ)⁻¹` is applied by
    /// [`ShiftInvert`] (one band LU of `Q(σ)`, refactored when the shift moves). Returns the
    /// eigenvalue `s` and the normalized displacement part, or `None` without convergence.
    pub(super) fn refine_pair(
        &self,
        p: &Pencil,
        sigma0: C64,
        start: &[C64],
    ) -> Option<(C64, Vec<C64>)> {
        self.refine_pair_reusing(p, &mut None, sigma0, start)
    }

    /// [`Block::refine_pair`] with the factorization in `op` refactored in place (made there on
    /// first use), so that refining many pairs allocates it once.
    pub(super) fn refine_pair_reusing<'p>(
        &self,
        p: &'p Pencil,
        op: &mut Option<ShiftInvert<'p>>,
        sigma0: C64,
        start: &[C64],
    ) -> Option<(C64, Vec<C64>)> {
        let nb = self.sqrt_m.len();
        let w0 = self.w0;
        let nrm = |x: &[C64]| x.iter().map(|v| v.norm_sqr()).sum::<f64>().sqrt();
        let mut sigma = sigma0;
        let mut x: Vec<C64> = start
            .iter()
            .copied()
            .chain(start.iter().map(|v| v * sigma / w0))
            .collect();
        let n0 = nrm(&x);
        if n0 == 0.0 || !n0.is_finite() {
            return None;
        }
        x.iter_mut().for_each(|v| *v /= n0);
        let op = match op {
            Some(op) => {
                if !op.reshift(sigma) {
                    return None;
                }
                op
            }
            None => op.insert(ShiftInvert::new(p, w0, sigma)?),
        };
        let mut prev = sigma;
        let mut y = vec![C64::new(0.0, 0.0); 2 * nb];
        // size of the balanced state matrix [[0, w0 I], [−E/w0, −D]]
        let anorm = w0.max(p.dmax).max(p.emax / w0);
        for it in 0..30 {
            op.apply(&x, &mut y);
            let xy: C64 = x.iter().zip(&y).map(|(a, b)| a.conj() * b).sum();
            let ny = nrm(&y);
            if xy.norm() == 0.0 || ny == 0.0 || !ny.is_finite() {
                return None;
            }
            let theta = sigma + C64::new(1.0, 0.0) / xy;
            if !(theta.re.is_finite() && theta.im.is_finite()) {
                return None;
            }
            // backward error of (θ, y/|y|) for the state matrix, without a product by it:
            // (A − θ) y = x − (θ − σ) y
            let inv = C64::new(1.0, 0.0) / xy;
            let res = x
                .iter()
                .zip(&y)
                .map(|(a, b)| (a - b * inv).norm_sqr())
                .sum::<f64>()
                .sqrt()
                / ny;
            let berr = res / anorm;
            for (a, b) in x.iter_mut().zip(&y) {
                *a = b / ny;
            }
            // near the rigid-body zeros (`|θ| ≪ w0`) the residual does not see the
            // rigid-body part of the iterate, which biases the quotient: there the quotient
            // itself must settle too
            let t = theta.norm();
            let step = (theta - prev).norm();
            prev = theta;
            // solves in split form resolve small eigenvalues to their own size, and the
            // quotient must settle to that
            let settled = match &p.chain {
                Some(_) => step <= 1e-13 * t,
                None => t >= 1e-2 * w0 || step <= 1e-12 * w0,
            };
            if berr <= 1e-13 && settled {
                return Some((theta, x[..nb].to_vec()));
            }
            if it >= 2 {
                sigma = theta;
                if !op.reshift(sigma) {
                    return None;
                }
            }
        }
        None
    }
}

/// Whether continued eigenpairs are the whole non-zero spectrum (see
/// [`Block::continued_pairs`]).
pub(super) fn complete(pairs: &[(C64, Vec<C64>, C64)], p: &Pencil) -> bool {
    if !duplicates(pairs).is_empty() {
        return false;
    }
    let scale = pairs.iter().map(|q| q.0.norm()).fold(1.0, f64::max);
    let abs: f64 = pairs.iter().map(|q| q.0.norm()).sum();
    // rounding leaves the sum at the trace to well below this; a missing eigenvalue (one that
    // collapsed onto a zero, or one that the last dense solve counted among the zeros,
    // `|s| < 1e-7 max|s|`, and that has grown beyond half that bound) does not
    trace_defect(pairs, p).norm() <= (1e-9 * abs.max(1.0)).min(0.5e-7 * scale)
}

/// What the sum of the eigenvalues of `pairs` misses of the trace of the state matrix, `−tr D`.
pub(super) fn trace_defect(pairs: &[(C64, Vec<C64>, C64)], p: &Pencil) -> C64 {
    let sum: C64 = pairs.iter().map(|q| q.0).sum();
    let trace: C64 = (0..p.d.n()).map(|i| -p.d.get(i, i)).sum();
    trace - sum
}

/// Pairs of entries of `pairs` that are one eigenpair found twice: eigenvalues within 1e-8 of
/// the largest and parallel eigenvectors (a cluster of distinct eigenvalues, or a semisimple
/// multiple one, has independent eigenvectors).
pub(super) fn duplicates(pairs: &[(C64, Vec<C64>, C64)]) -> Vec<(usize, usize)> {
    let scale = pairs.iter().map(|q| q.0.norm()).fold(1.0, f64::max);
    let mut order: Vec<usize> = (0..pairs.len()).collect();
    order.sort_by(|&a, &b| pairs[a].0.re.total_cmp(&pairs[b].0.re));
    let tol = 1e-8 * scale;
    let mut out = Vec::new();
    for (k, &i) in order.iter().enumerate() {
        for &j in &order[k + 1..] {
            if pairs[j].0.re - pairs[i].0.re >= tol {
                break;
            }
            if (pairs[j].0 - pairs[i].0).norm() < tol && mac(&pairs[i].1, &pairs[j].1) > 0.5 {
                out.push((i, j));
            }
        }
    }
    out
}
