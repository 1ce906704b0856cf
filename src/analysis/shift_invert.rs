//! The balanced state matrix `[[0, w0 I], [−E/w0, −D]]` of one sub-problem's quadratic at one
//! speed ([`Pencil`]), `(A − σ)⁻¹` through one factorization of the quadratic
//! ([`ShiftInvert`]), the exact removal of the rigid-body zeros from an iteration
//! ([`Deflation`]), and the small vector routines the eigensolvers share.

use crate::numerics::chain::{ChainLu, ChainQuadratic};
use nalgebra::{DMatrix, DVector};
use num_complex::Complex64 as C64;

/// A block's quadratic at one speed: the mass-normalized `D = C + r G` and `E = K + r K_c` in
/// band storage.
#[derive(Debug)]
pub(super) struct Pencil {
    pub(super) d: crate::numerics::linalg::Band,
    pub(super) e: crate::numerics::linalg::Band,
    pub(super) dmax: f64,
    pub(super) emax: f64,
    /// The same quadratic in the split form of a free chain, where the block is one and the
    /// solves are to use it.
    pub(super) chain: Option<ChainQuadratic>,
}

/// `(A − σ)⁻¹` of the balanced state matrix `A = [[0, w0 I], [−E/w0, −D]]` of a pencil, applied
/// through one factorization of the quadratic `Q(σ) = σ² + σ D + E` (a band LU, or the
/// recursion of [`crate::numerics::chain`] where the pencil has the split form of a free
/// chain): `Q(σ) y₁ = −w0 x₂ − (D + σ) x₁`, `y₂ = (x₁ + σ y₁) / w0`.
pub(super) struct ShiftInvert<'a> {
    p: &'a Pencil,
    lu: Factor,
    sigma: C64,
    w0: f64,
    dx: Vec<C64>,
}

/// A factorization of `Q(σ)`.
enum Factor {
    Band(crate::numerics::linalg::BandLu),
    Chain(Box<ChainLu>),
}

impl<'a> ShiftInvert<'a> {
    pub(super) fn new(p: &'a Pencil, w0: f64, sigma: C64) -> Option<Self> {
        let lu = match &p.chain {
            Some(q) => Factor::Chain(Box::new(ChainLu::new(q, sigma)?)),
            None => Factor::Band(crate::numerics::linalg::BandLu::quadratic(
                &p.d, &p.e, sigma,
            )?),
        };
        Some(Self {
            p,
            lu,
            sigma,
            w0,
            dx: vec![C64::new(0.0, 0.0); p.d.n()],
        })
    }

    /// Moves the shift to `sigma` (one new factorization). False where `Q(σ)` is singular.
    pub(super) fn reshift(&mut self, sigma: C64) -> bool {
        self.sigma = sigma;
        match (&mut self.lu, &self.p.chain) {
            (Factor::Band(lu), _) => lu.refactor_quadratic(&self.p.d, &self.p.e, sigma),
            (Factor::Chain(lu), Some(q)) => lu.refactor(q, sigma),
            (Factor::Chain(_), None) => false,
        }
    }

    /// `y = (A − σ)⁻¹ x`.
    pub(super) fn apply(&mut self, x: &[C64], y: &mut [C64]) {
        let nb = self.dx.len();
        let (x1, x2) = x.split_at(nb);
        self.p.d.mul(x1, &mut self.dx);
        for i in 0..nb {
            y[i] = -(x2[i] * self.w0 + self.dx[i] + x1[i] * self.sigma);
        }
        match &self.lu {
            Factor::Band(lu) => lu.solve_in_place(&mut y[..nb]),
            Factor::Chain(lu) => lu.solve_in_place(&mut y[..nb]),
        }
        for i in 0..nb {
            y[nb + i] = (x1[i] + self.sigma * y[i]) / self.w0;
        }
    }
}

/// `y = A x` for the balanced state matrix `A = [[0, w0 I], [−E/w0, −D]]` of `p`.
pub(super) fn apply_state(p: &Pencil, w0: f64, x: &[C64], y: &mut [C64]) {
    let nb = x.len() / 2;
    let (x1, x2) = x.split_at(nb);
    let (y1, y2) = y.split_at_mut(nb);
    p.e.mul(x1, y2);
    let mut dx = vec![C64::new(0.0, 0.0); nb];
    p.d.mul(x2, &mut dx);
    for i in 0..nb {
        y1[i] = x2[i] * w0;
        y2[i] = -y2[i] / w0 - dx[i];
    }
}

/// Orthonormalizes `basis` in place (modified Gram–Schmidt, twice). False if the vectors are
/// dependent.
pub(super) fn orthonormalize(basis: &mut [Vec<C64>]) -> bool {
    for i in 0..basis.len() {
        let (done, rest) = basis.split_at_mut(i);
        let v = &mut rest[0];
        let n0: f64 = v.iter().map(|x| x.norm_sqr()).sum::<f64>().sqrt();
        for _ in 0..2 {
            for q in done.iter() {
                let d: C64 = q.iter().zip(v.iter()).map(|(a, b)| a.conj() * b).sum();
                v.iter_mut().zip(q).for_each(|(x, a)| *x -= a * d);
            }
        }
        let n: f64 = v.iter().map(|x| x.norm_sqr()).sum::<f64>().sqrt();
        if n.is_nan() || n <= 1e-10 * n0 || !n.is_finite() {
            return false;
        }
        v.iter_mut().for_each(|x| *x /= n);
    }
    true
}

/// The combinations `Σ c_j b_j` of the orthonormal vectors `basis` that the columns `r_j = R b_j`
/// of a map `R` send below `tol` (right singular vectors of the `r_j` with singular values at
/// most `tol`), orthonormal.
pub(super) fn null_combinations(r: &DMatrix<C64>, basis: &[Vec<C64>], tol: f64) -> Vec<Vec<C64>> {
    if basis.is_empty() {
        return Vec::new();
    }
    let svd = r.clone().svd(false, true);
    let Some(vt) = svd.v_t else {
        return Vec::new();
    };
    let n = basis[0].len();
    (0..svd.singular_values.len())
        .filter(|&i| svd.singular_values[i] <= tol)
        .map(|i| {
            (0..n)
                .map(|e| {
                    basis
                        .iter()
                        .enumerate()
                        .map(|(j, b)| vt[(i, j)].conj() * b[e])
                        .sum()
                })
                .collect()
        })
        .collect()
}

/// The invariant subspace of the rigid-body zeros of a block's state matrix
/// `A = [[0, w0 I], [−E/w0, −D]]` at one speed, removed exactly from the selected-mode
/// iteration (orthogonal deflation): for each rigid-body displacement `n` (`E n = 0`) the
/// eigenvector `[n, 0]`, and where also `D n = 0` (a rigid translation, or any rigid motion
/// without gyroscopic coupling) the second vector `[0, n]` of its Jordan chain
/// (`A [0, n] = w0 [n, 0]`). These span an invariant subspace `X` (orthonormal), so on its
/// orthogonal complement `Π = I − X Xᴴ` the operator `Π (A − σ)⁻¹ Π` has the other
/// eigenvalues of `(A − σ)⁻¹` and none of the zeros; each of its eigenvectors `z` gives the
/// eigenvector `z + X w` of `(A − σ)⁻¹`, `(μ − T) w = Xᴴ (A − σ)⁻¹ z`, `T = Xᴴ (A − σ)⁻¹ X`.
/// A free chain's lowest bending modes lie at `~1e-8 |A|`, below the `√ε |A|` to which any
/// backward-stable solver spreads the rigid-body Jordan block: only removed exactly can they
/// be told from it.
pub(super) struct Deflation {
    /// Orthonormal state vectors of the rigid-body subspace.
    pub(super) x: Vec<Vec<C64>>,
    /// The same by their non-zero half: `(offset, entries)` (displacement or velocity part).
    halves: Vec<(usize, Vec<C64>)>,
}

impl Deflation {
    /// The rigid-body subspace of a block whose rigid-body displacements are `rigid`
    /// (mass-normalized, orthonormal) at the pencil `p`, or `None` for a block without
    /// rigid-body motion.
    pub(super) fn new(rigid: &[Vec<C64>], p: &Pencil) -> Option<Self> {
        if rigid.is_empty() {
            return None;
        }
        let nb = p.d.n();
        let zero = C64::new(0.0, 0.0);
        // D n of each rigid displacement, and the combinations it vanishes on
        let mut r = DMatrix::<C64>::zeros(nb, rigid.len());
        let mut y = vec![zero; nb];
        for (j, n) in rigid.iter().enumerate() {
            p.d.mul(n, &mut y);
            for i in 0..nb {
                r[(i, j)] = y[i];
            }
        }
        let jordan = null_combinations(&r, rigid, 1e-10 * p.dmax.max(f64::MIN_POSITIVE));
        let x = rigid
            .iter()
            .map(|n| {
                n.iter()
                    .copied()
                    .chain(std::iter::repeat_n(zero, nb))
                    .collect()
            })
            .chain(jordan.iter().map(|n| {
                std::iter::repeat_n(zero, nb)
                    .chain(n.iter().copied())
                    .collect()
            }))
            .collect();
        let halves = rigid
            .iter()
            .map(|n| (0, n.clone()))
            .chain(jordan.into_iter().map(|n| (nb, n)))
            .collect();
        Some(Self { x, halves })
    }

    /// `v ← Π v`, in `passes` passes (two for orthogonality to rounding where `v` has large
    /// components in the subspace).
    pub(super) fn project(&self, v: &mut [C64], passes: usize) {
        for _ in 0..passes {
            for (off, h) in &self.halves {
                let part = &mut v[*off..*off + h.len()];
                let c: C64 = h.iter().zip(part.iter()).map(|(a, b)| a.conj() * b).sum();
                part.iter_mut().zip(h).for_each(|(b, a)| *b -= c * a);
            }
        }
    }

    /// The eigenvector of `(A − σ)⁻¹` (eigenvalue `mu`) from the eigenvector `z` of
    /// `Π (A − σ)⁻¹ Π`: `z + X w` (see [`Deflation`]); `z` itself where `μ − T` is singular.
    pub(super) fn lift(
        &self,
        op: &mut ShiftInvert<'_>,
        t: &DMatrix<C64>,
        mu: C64,
        z: &[C64],
    ) -> Vec<C64> {
        let k = self.x.len();
        let mut u = vec![C64::new(0.0, 0.0); z.len()];
        op.apply(z, &mut u);
        let g = DVector::from_iterator(
            k,
            self.x
                .iter()
                .map(|x| x.iter().zip(&u).map(|(a, b)| a.conj() * b).sum::<C64>()),
        );
        let m = DMatrix::from_fn(k, k, |i, j| {
            let d = if i == j { mu } else { C64::new(0.0, 0.0) };
            d - t[(i, j)]
        });
        let Some(w) = m.lu().solve(&g) else {
            return z.to_vec();
        };
        let mut v = z.to_vec();
        for (x, wj) in self.x.iter().zip(w.iter()) {
            v.iter_mut().zip(x).for_each(|(b, a)| *b += wj * a);
        }
        v
    }

    /// `T = Xᴴ (A − σ)⁻¹ X`.
    pub(super) fn restricted(&self, op: &mut ShiftInvert<'_>) -> DMatrix<C64> {
        let k = self.x.len();
        let mut t = DMatrix::<C64>::zeros(k, k);
        let mut u = vec![C64::new(0.0, 0.0); self.x[0].len()];
        for (j, xj) in self.x.iter().enumerate() {
            op.apply(xj, &mut u);
            for (i, xi) in self.x.iter().enumerate() {
                t[(i, j)] = xi.iter().zip(&u).map(|(a, b)| a.conj() * b).sum();
            }
        }
        t
    }
}
