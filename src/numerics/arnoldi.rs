//! The Krylov–Schur eigensolver: a few eigenvalues (of largest magnitude) and their Ritz vectors
//! of a large complex linear operator given as a closure, for shift-invert on band problems.
//!
//! [`eigs`] is the restarted Arnoldi method in the Krylov–Schur form of G. W. Stewart, *A
//! Krylov–Schur algorithm for large eigenproblems* (SIAM J. Matrix Anal. Appl. 23, 2001). It
//! keeps an orthonormal basis `V` of `m + 1` columns and the Krylov relation
//!
//! ```text
//! A V_m = V_m H + v_m r*
//! ```
//!
//! where `H` is the `m × m` Rayleigh quotient and `r*` a row. Each cycle expands the basis to `m`
//! columns by Arnoldi steps (classical Gram–Schmidt and one re-orthogonalization, with the
//! DGKS test for a vector in the span: a breakdown, after which a fresh random direction
//! continues the basis), brings `H` to complex Schur form `H = Q S Q*` with the wanted Ritz values
//! first on the diagonal of `S`, and truncates the relation to the leading `k` Schur vectors:
//! `A (V Q_k) = (V Q_k) S_k + v_m (r* Q_k)`, again a Krylov relation, from which the next
//! expansion starts. There is no implicit shift and no loss of the relation's form: the
//! restart is a truncation of a Schur decomposition.
//!
//! The small dense problems are ours: `faer` (0.24) does not expose its complex Schur
//! decomposition, and the restart needs the Schur vectors, reordered. `schur` reduces `H` to
//! Hessenberg form by Givens rotations and runs single-shift complex QR (Wilkinson shifts,
//! exceptional shifts on stagnation); `Dense::swap_schur` exchanges adjacent diagonal entries
//! of the triangular factor by one rotation, which orders the Schur form.
//!
//! **Shift-invert.** The eigenvalues of `A` nearest a shift `σ` are the eigenvalues `μ` of
//! largest magnitude of `(A − σ I)⁻¹`, with the same eigenvectors: `λ = σ + 1/μ`
//! ([`shift_invert_eigenvalue`]). With a [`BandLu`](super::linalg::BandLu) of `A − σ I`, the
//! operator is one band solve:
//!
//! ```
//! use freerotor::numerics::arnoldi::{eigs, shift_invert_eigenvalue, KrylovOptions};
//! use freerotor::numerics::linalg::{Band, BandLu};
//! use num_complex::Complex64 as C64;
//!
//! let n = 400;
//! let sigma = C64::new(0.3, 0.1);
//! // A tridiagonal complex matrix, and the factorization of A − σ I
//! let a = |i: usize, j: usize| match i as isize - j as isize {
//!     0 => C64::new((i as f64 * 0.7).cos(), 0.2),
//!     1 => C64::new(0.5, 0.1),
//!     _ => C64::new(-0.4, 0.3),
//! };
//! let shifted = Band::from_fn(n, 1, 1, |i, j| if i == j { a(i, j) - sigma } else { a(i, j) });
//! let lu = BandLu::new(&shifted).expect("σ is not an eigenvalue");
//! let op = |x: &[C64], y: &mut [C64]| {
//!     y.copy_from_slice(x);
//!     lu.solve_in_place(y);
//! };
//! let found = eigs(n, op, &[], &KrylovOptions::new(4)).expect("converges");
//! let nearest: Vec<C64> = found.values.iter().map(|&mu| shift_invert_eigenvalue(sigma, mu)).collect();
//! assert_eq!(nearest.len(), 4);
//! ```

use num_complex::Complex64 as C64;
use std::ops::{Index, IndexMut};
use thiserror::Error;

const ZERO: C64 = C64::new(0.0, 0.0);
const ONE: C64 = C64::new(1.0, 0.0);
const EPS: f64 = f64::EPSILON;
/// The DGKS test: a re-orthogonalization that keeps less than this fraction of the norm shows
/// a vector in the span of the basis.
const DGKS_ETA: f64 = std::f64::consts::FRAC_1_SQRT_2;
/// Seed of the generator of start and fresh basis vectors.
const SEED: u64 = 0x5eed_0fa4_0001;

/// Which eigenvalues [`eigs`] computes.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Which {
    /// Largest magnitude `|μ|`: with a shift-invert operator, the eigenvalues nearest the shift.
    #[default]
    LargestMagnitude,
}

impl Which {
    /// The priority of `z`: larger is wanted first.
    fn key(self, z: C64) -> f64 {
        match self {
            Which::LargestMagnitude => z.norm(),
        }
    }
}

/// Options of [`eigs`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct KrylovOptions {
    /// Number of eigenvalues wanted, `1 ≤ nev < n`.
    pub nev: usize,
    /// Basis size (the Krylov subspace's dimension before a restart), `> nev`; capped by the
    /// operator's dimension `n`. When it reaches `n` the projected problem of the whole space is
    /// solved densely, without restarts. [`KrylovOptions::new`] takes `max(2 nev + 1, nev + 16)`;
    /// much smaller bases (`nev + 1`, `nev + 2`) converge slowly and may settle on eigenpairs
    /// other than the wanted ones.
    pub ncv: usize,
    /// Relative residual: a Ritz pair `(μ, x)` with `|x| = 1` has converged when
    /// `|op(x) − μ x| ≤ tol · max(|μ|, ε ‖H‖)`, with `H` the Rayleigh quotient (the second term
    /// only matters for eigenvalues at round-off level of the operator's norm).
    pub tol: f64,
    /// Most restarts before [`KrylovError::NotConverged`].
    pub max_restarts: usize,
    /// Which eigenvalues.
    pub which: Which,
    /// Threads for the basis's orthogonalization (the operator is applied on the caller's);
    /// the results do not depend on it.
    pub threads: usize,
}

impl KrylovOptions {
    /// `nev` eigenvalues of largest magnitude, with the default basis size
    /// `max(2 nev + 1, nev + 16)`, `tol = 1e-12` and 300 restarts.
    pub fn new(nev: usize) -> Self {
        Self {
            nev,
            ncv: (2 * nev + 1).max(nev + 16),
            tol: 1e-12,
            max_restarts: 300,
            which: Which::LargestMagnitude,
            threads: 1,
        }
    }
}

/// Converged eigenpairs of [`eigs`], wanted first (for [`Which::LargestMagnitude`]: by
/// decreasing magnitude).
#[derive(Clone, Debug, PartialEq)]
pub struct Eigs {
    /// Eigenvalues (Ritz values) of the operator.
    pub values: Vec<C64>,
    /// Unit-norm eigenvectors (Ritz vectors), one per value.
    pub vectors: Vec<Vec<C64>>,
    /// Residual norms `|op(x) − μ x|` of the pairs: estimated from the Krylov relation, or, when
    /// the basis spans the whole space, computed by applying the operator.
    pub residuals: Vec<f64>,
    /// Restarts taken.
    pub restarts: usize,
    /// Applications of the operator.
    pub op_applications: usize,
}

/// Why [`eigs`] returned no eigenpairs.
#[derive(Clone, Debug, Error, PartialEq)]
pub enum KrylovError {
    /// `nev` outside `1 ..= n − 1`.
    #[error("{nev} eigenvalues asked of an operator of dimension {n}: need 1 ≤ nev < n")]
    InvalidNev {
        /// Eigenvalues asked.
        nev: usize,
        /// Dimension.
        n: usize,
    },
    /// The basis cannot hold the wanted vectors and one more.
    #[error("basis size ncv = {ncv} must exceed nev = {nev}")]
    InvalidNcv {
        /// Basis size asked.
        ncv: usize,
        /// Eigenvalues asked.
        nev: usize,
    },
    /// The tolerance is not a positive number.
    #[error("tolerance {0} is not a positive finite number")]
    InvalidTolerance(f64),
    /// The start vector has the wrong length.
    #[error("start vector of length {len} for an operator of dimension {n}")]
    StartLength {
        /// Its length.
        len: usize,
        /// Dimension.
        n: usize,
    },
    /// The start vector is zero or not finite.
    #[error("the start vector is zero or not finite")]
    InvalidStart,
    /// The operator returned a vector that is not finite.
    #[error("the operator returned a non-finite vector at application {application}")]
    NonFiniteOperator {
        /// Which application (from 1).
        application: usize,
    },
    /// No vector orthogonal to the basis was found after a breakdown (the basis numerically
    /// spans the space).
    #[error("no new direction orthogonal to a basis of {basis} vectors in dimension {n}")]
    NoNewDirection {
        /// Basis vectors.
        basis: usize,
        /// Dimension.
        n: usize,
    },
    /// A Ritz vector came out of norm other than 1: the basis lost its orthogonality (a guard;
    /// not seen with the re-orthogonalization).
    #[error("the Krylov basis lost orthogonality (a Ritz vector of norm {0})")]
    LostOrthogonality(f64),
    /// The QR iteration of the projected problem did not converge.
    #[error("the QR iteration of the {0} × {0} projected problem did not converge")]
    ProjectedQr(usize),
    /// Fewer than `nev` pairs met the tolerance within `max_restarts`.
    #[error("{converged} of {requested} eigenvalues converged in {restarts} restarts")]
    NotConverged {
        /// Pairs that met the tolerance.
        converged: usize,
        /// Pairs asked.
        requested: usize,
        /// Restarts taken.
        restarts: usize,
    },
}

/// The eigenvalue `λ = σ + 1/μ` of `A` from an eigenvalue `μ` of the shift-invert operator
/// `(A − σ I)⁻¹` (same eigenvector). `μ = 0`, an eigenvalue of `A` at infinity, gives a
/// non-finite `λ`.
pub fn shift_invert_eigenvalue(sigma: C64, mu: C64) -> C64 {
    sigma + mu.inv()
}

/// The `opts.nev` eigenvalues of `op` (a linear operator on `ℂⁿ`: `op(x, y)` sets `y = A x`)
/// that [`KrylovOptions::which`] wants, with unit Ritz vectors and residual norms, by the
/// Krylov–Schur method (see the module documentation).
///
/// `start` starts the Krylov subspace; an empty slice takes a (deterministic) pseudo-random
/// vector. Memory is `O(n · ncv)` besides what `op` holds. The result is deterministic.
///
/// Convergence is tested on the residuals of the wanted Ritz pairs, so the returned pairs are
/// eigenpairs to the tolerance; as with any Krylov method, an eigenvalue whose magnitude is
/// within a fraction of a percent of the last wanted one's may be returned in its place (a
/// larger `nev` or `ncv` settles such a tie). Eigenvalues of multiplicity above one are found
/// through round-off and restarts only: a Krylov subspace holds one direction of an exact
/// eigenspace.
///
/// # Errors
///
/// Bad options or start vector ([`KrylovError::InvalidNev`] for `nev = 0` or `nev ≥ n`), a
/// non-finite operator, and non-convergence within `max_restarts` (with the number of pairs
/// that did converge).
pub fn eigs(
    n: usize,
    mut op: impl FnMut(&[C64], &mut [C64]),
    start: &[C64],
    opts: &KrylovOptions,
) -> Result<Eigs, KrylovError> {
    let nev = opts.nev;
    if nev == 0 || nev >= n {
        return Err(KrylovError::InvalidNev { nev, n });
    }
    if opts.ncv <= nev {
        return Err(KrylovError::InvalidNcv { ncv: opts.ncv, nev });
    }
    if !(opts.tol > 0.0 && opts.tol.is_finite()) {
        return Err(KrylovError::InvalidTolerance(opts.tol));
    }
    if !start.is_empty() && start.len() != n {
        return Err(KrylovError::StartLength {
            len: start.len(),
            n,
        });
    }
    let m = opts.ncv.min(n);
    let full = m == n;
    let mut ks = Krylov::new(n, m);
    ks.threads = opts.threads;
    if start.is_empty() {
        ks.random_start()?;
    } else {
        let norm = nrm2(start);
        if !(norm > 0.0 && norm.is_finite()) {
            return Err(KrylovError::InvalidStart);
        }
        for (v, s) in ks.v[..n].iter_mut().zip(start) {
            *v = s / norm;
        }
    }

    let mut k = 0;
    let mut restarts = 0;
    loop {
        ks.expand(k, &mut op)?;
        let mut s = ks.t.block(m, m);
        let mut q = Dense::identity(m);
        schur(&mut s, &mut q).map_err(|()| KrylovError::ProjectedQr(m))?;
        s.sort_schur(&mut q, |z| opts.which.key(z));
        // r* Q: the residual row in the Schur basis
        let b: Vec<C64> = (0..m)
            .map(|j| (0..m).map(|i| ks.t[(m, i)] * q[(i, j)]).sum())
            .collect();
        let floor = EPS * s.frobenius();
        let mut pairs = Vec::with_capacity(nev);
        let mut converged = 0;
        for i in 0..nev {
            let y = s.triangular_eigenvector(i, floor);
            let res = y.iter().zip(&b).map(|(y, b)| y * b).sum::<C64>().norm();
            let mu = s[(i, i)];
            if res <= opts.tol * mu.norm().max(floor) {
                converged += 1;
            }
            pairs.push((mu, y, res));
        }
        if full || converged == nev {
            return ks.finish(pairs, &q, full, restarts, &mut op);
        }
        if restarts == opts.max_restarts {
            return Err(KrylovError::NotConverged {
                converged,
                requested: nev,
                restarts,
            });
        }
        // keep the converged Schur vectors and half of the others (at least the wanted ones):
        // keeping only the wanted ones stalls between Ritz values of nearly equal magnitude
        k = (converged + (m - converged) / 2).max(nev).min(m - 1);
        ks.truncate(k, &s, &q, &b);
        restarts += 1;
    }
}

/// The basis and the Krylov relation `A V_m = V_m T[..m, ..] + v_m T[m, ..]`.
struct Krylov {
    n: usize,
    m: usize,
    /// `n × (m + 1)`, by columns.
    v: Vec<C64>,
    /// `(m + 1) × m`.
    t: Dense,
    /// Gram–Schmidt coefficients.
    h: Vec<C64>,
    /// Scratch of [`orthogonalize`]: the second pass's coefficients, the blocks' sums.
    h2: Vec<C64>,
    slots: Vec<C64>,
    /// Threads of [`orthogonalize`].
    threads: usize,
    rng: SplitMix,
    applications: usize,
}

impl Krylov {
    fn new(n: usize, m: usize) -> Self {
        Self {
            n,
            m,
            v: vec![ZERO; n * (m + 1)],
            t: Dense::zeros(m + 1, m),
            h: vec![ZERO; m + 1],
            h2: vec![ZERO; m + 1],
            slots: Vec::new(),
            threads: 1,
            rng: SplitMix(SEED),
            applications: 0,
        }
    }

    /// A pseudo-random unit first column.
    fn random_start(&mut self) -> Result<(), KrylovError> {
        self.fresh_direction(0)
    }

    /// Arnoldi steps from column `k`: columns `k + 1 ..= m` of the basis, columns `k .. m` of
    /// `T`. In a breakdown (`A v_j` in the span of the basis) the next column is a fresh random
    /// vector orthogonal to the basis and `T[j + 1, j] = 0`; when the basis is the whole space
    /// there is no next column.
    fn expand(
        &mut self,
        k: usize,
        op: &mut impl FnMut(&[C64], &mut [C64]),
    ) -> Result<(), KrylovError> {
        let n = self.n;
        for j in k..self.m {
            let (basis, rest) = self.v.split_at_mut((j + 1) * n);
            let w = &mut rest[..n];
            op(&basis[j * n..], w);
            self.applications += 1;
            let h = &mut self.h[..=j];
            let scratch = (&mut self.h2[..=j], &mut self.slots);
            let norm = orthogonalize(basis, w, h, scratch, self.threads).map_err(|()| {
                KrylovError::NonFiniteOperator {
                    application: self.applications,
                }
            })?;
            for (i, hi) in h.iter().enumerate() {
                self.t[(i, j)] = *hi;
            }
            match norm {
                Some(beta) => {
                    self.t[(j + 1, j)] = C64::new(beta, 0.0);
                    let inv = 1.0 / beta;
                    w.iter_mut().for_each(|x| *x *= inv);
                }
                None => {
                    self.t[(j + 1, j)] = ZERO;
                    if j + 1 < n {
                        self.fresh_direction(j + 1)?;
                    }
                }
            }
        }
        Ok(())
    }

    /// Column `j` of the basis: a pseudo-random unit vector orthogonal to columns `..j`.
    fn fresh_direction(&mut self, j: usize) -> Result<(), KrylovError> {
        let n = self.n;
        let (basis, rest) = self.v.split_at_mut(j * n);
        let w = &mut rest[..n];
        for _ in 0..5 {
            w.iter_mut().for_each(|x| *x = self.rng.complex());
            if let Ok(Some(norm)) = orthogonalize(
                basis,
                w,
                &mut self.h[..j],
                (&mut self.h2[..j], &mut self.slots),
                self.threads,
            ) {
                let inv = 1.0 / norm;
                w.iter_mut().for_each(|x| *x *= inv);
                return Ok(());
            }
        }
        Err(KrylovError::NoNewDirection { basis: j, n })
    }

    /// The restart: `V_k ← V_m Q[.., ..k]`, `v_k ← v_m`, `T ← [S_k; b_k]`.
    fn truncate(&mut self, k: usize, s: &Dense, q: &Dense, b: &[C64]) {
        let (n, m) = (self.n, self.m);
        combine_columns(&mut self.v, n, m, q, k);
        self.v.copy_within(m * n..(m + 1) * n, k * n);
        self.t = Dense::zeros(m + 1, m);
        for j in 0..k {
            for i in 0..=j {
                self.t[(i, j)] = s[(i, j)];
            }
            self.t[(k, j)] = b[j];
        }
    }

    /// The eigenpairs: Ritz vectors `V_m Q y`, normalized; in the full space the residuals are
    /// computed by applying `op`.
    fn finish(
        mut self,
        pairs: Vec<(C64, Vec<C64>, f64)>,
        q: &Dense,
        full: bool,
        restarts: usize,
        op: &mut impl FnMut(&[C64], &mut [C64]),
    ) -> Result<Eigs, KrylovError> {
        let (n, m) = (self.n, self.m);
        let mut values = Vec::with_capacity(pairs.len());
        let mut vectors = Vec::with_capacity(pairs.len());
        let mut residuals = Vec::with_capacity(pairs.len());
        let mut ax = vec![ZERO; n];
        // Ritz vectors of all pairs at once: X = V_m (Q Y)
        let p = pairs.len();
        let mut qy = vec![ZERO; m * p];
        for (c, (_, y, _)) in pairs.iter().enumerate() {
            for i in 0..m {
                qy[c * m + i] = (0..m).map(|j| q[(i, j)] * y[j]).sum();
            }
        }
        let mut xs = vec![ZERO; n * p];
        {
            use faer::linalg::matmul::matmul;
            use faer::{Accum, MatMut, MatRef, Par};
            matmul(
                MatMut::from_column_major_slice_mut(&mut xs, n, p),
                Accum::Replace,
                MatRef::from_column_major_slice(&self.v[..n * m], n, m),
                MatRef::from_column_major_slice(&qy, m, p),
                C64::new(1.0, 0.0),
                Par::Seq,
            );
        }
        for ((mu, _, res), x) in pairs.into_iter().zip(xs.chunks_exact(n)) {
            let mut x = x.to_vec();
            // V Q y is a unit vector as long as the basis is orthonormal
            let norm = nrm2(&x);
            let deviation = (norm - 1.0).abs();
            if deviation.is_nan() || deviation > 1e-8 {
                return Err(KrylovError::LostOrthogonality(norm));
            }
            let inv = 1.0 / norm;
            x.iter_mut().for_each(|xi| *xi *= inv);
            let res = if full {
                op(&x, &mut ax);
                self.applications += 1;
                ax.iter()
                    .zip(&x)
                    .map(|(a, x)| (a - mu * x).norm_sqr())
                    .sum::<f64>()
                    .sqrt()
            } else {
                res * inv
            };
            values.push(mu);
            vectors.push(x);
            residuals.push(res);
        }
        Ok(Eigs {
            values,
            vectors,
            residuals,
            restarts,
            op_applications: self.applications,
        })
    }
}

/// `V[.., ..k] ← V[.., ..m] Q[.., ..k]` in place (`V` is `n × ≥m`, by columns), by blocks of
/// rows (a row of the result depends on that row of `V` only), each one matrix product of
/// faer's kernels into a block-sized scratch: no second basis-sized array.
fn combine_columns(v: &mut [C64], n: usize, m: usize, q: &Dense, k: usize) {
    use faer::linalg::matmul::matmul;
    use faer::{Accum, MatMut, MatRef, Par};
    let rows = BLOCK_ROWS.min(n);
    let mut tmp = vec![ZERO; rows * k];
    let q = MatRef::from_column_major_slice(&q.a, q.rows, q.a.len() / q.rows)
        .subcols(0, k)
        .subrows(0, m);
    for r0 in (0..n).step_by(BLOCK_ROWS) {
        let rows = BLOCK_ROWS.min(n - r0);
        let tmp = &mut tmp[..rows * k];
        matmul(
            MatMut::from_column_major_slice_mut(tmp, rows, k),
            Accum::Replace,
            MatRef::from_column_major_slice(&v[..n * m], n, m).subrows(r0, rows),
            q,
            C64::new(1.0, 0.0),
            Par::Seq,
        );
        for (j, col) in tmp.chunks_exact(rows).enumerate() {
            v[j * n + r0..j * n + r0 + rows].copy_from_slice(col);
        }
    }
}

/// Euclidean norm.
fn nrm2(x: &[C64]) -> f64 {
    x.iter().map(|z| z.norm_sqr()).sum::<f64>().sqrt()
}

/// Rows of the basis per block of [`orthogonalize`] and [`combine_columns`]: few enough that a
/// block's rows of `w` stay in cache between its two products, many enough that a step makes
/// few calls to the kernels (256, 1024 and 4096 measured alike at 10 000 bodies).
const BLOCK_ROWS: usize = 4096;

/// `f(rows, w_rows, slot)` for each block of [`BLOCK_ROWS`] rows of `w`, ascending, with the
/// block's own slot of `width` values in `slots`; on up to `threads` threads, each a contiguous
/// run of blocks. Which thread runs a block changes nothing: a reduction over the blocks sums
/// the slots in their order afterwards, so the results do not depend on the number of threads.
fn by_blocks<F>(threads: usize, w: &mut [C64], slots: &mut [C64], width: usize, f: F)
where
    F: Fn(std::ops::Range<usize>, &mut [C64], &mut [C64]) + Sync,
{
    let blocks = w.len().div_ceil(BLOCK_ROWS);
    let run = |first: usize, w: &mut [C64], slots: &mut [C64]| {
        for (i, (wb, sb)) in w
            .chunks_mut(BLOCK_ROWS)
            .zip(slots.chunks_mut(width))
            .enumerate()
        {
            let r0 = (first + i) * BLOCK_ROWS;
            f(r0..r0 + wb.len(), wb, sb);
        }
    };
    // a thread is worth its start-up only for some thousands of rows
    let threads = threads.clamp(1, blocks.div_ceil(8).max(1));
    if threads == 1 {
        run(0, w, &mut slots[..blocks * width]);
        return;
    }
    let per = blocks.div_ceil(threads);
    std::thread::scope(|s| {
        let (mut w, mut slots, mut first) = (w, &mut slots[..blocks * width], 0);
        let run = &run;
        while first < blocks {
            let take = per.min(blocks - first);
            let rows = (take * BLOCK_ROWS).min(w.len());
            let (wa, wb) = std::mem::take(&mut w).split_at_mut(rows);
            let (sa, sb) = std::mem::take(&mut slots).split_at_mut(take * width);
            (w, slots) = (wb, sb);
            if first + take == blocks {
                run(first, wa, sa);
            } else {
                s.spawn(move || run(first, wa, sa));
            }
            first += take;
        }
    });
}

/// Orthogonalizes `w` against the orthonormal columns of `basis` by classical Gram–Schmidt
/// and one re-orthogonalization, with the coefficients in `h` (scratch: `h2`, as long as `h`,
/// and `slots`, `k + 1` values per block of rows, `k` the basis's columns), on up to
/// `threads` threads. Returns the
/// remaining norm, `None` if `w` is numerically in the span (the second pass removed more
/// than `1 − 1/√2` of what the first left, the DGKS test, or left round-off only), and `Err`
/// if `w` is not finite.
///
/// The second pass is unconditional: skipping it when the first pass kept `1/√2` of the norm
/// (the DGKS criterion) passes the basis's own round-off on, amplified, to the new column;
/// over restarts on a strongly non-normal operator (a Grcar matrix) that grew by some `×5` a
/// restart until the basis collapsed.
///
/// The passes are `h = Vᴴ w`, `w ← w − V h`, `h₂ = Vᴴ w`, `w ← w − V h₂`, by blocks of rows,
/// each product one of faer's SIMD kernels: the middle two run together (`h₂` sums over the
/// rows of the `w` just updated, block by block), so that a long basis, which only the shared
/// cache or memory holds, is read three times a column instead of four. The sums over the
/// blocks are taken in the blocks' order, whatever the number of threads.
fn orthogonalize(
    basis: &[C64],
    w: &mut [C64],
    h: &mut [C64],
    (h2, slots): (&mut [C64], &mut Vec<C64>),
    threads: usize,
) -> Result<Option<f64>, ()> {
    use faer::linalg::matmul::matmul;
    use faer::{Accum, MatMut, MatRef, Par};
    let norm0 = nrm2(w);
    if !norm0.is_finite() {
        return Err(());
    }
    let n = w.len();
    let k = basis.len() / n;
    if k == 0 {
        return Ok((norm0 > 0.0).then_some(norm0));
    }
    let (h, h2) = (&mut h[..k], &mut h2[..k]);
    let width = k + 1;
    slots.resize(n.div_ceil(BLOCK_ROWS) * width, ZERO);
    let v = MatRef::from_column_major_slice(basis, n, k);
    // the slots' sum, and the squared norms kept in each slot's last entry
    let total = |slots: &[C64], out: &mut [C64]| -> f64 {
        out.fill(ZERO);
        let mut sq = 0.0;
        for sb in slots.chunks_exact(width) {
            for (o, x) in out.iter_mut().zip(sb) {
                *o += x;
            }
            sq += sb[k].re;
        }
        sq
    };
    let project = |rows: std::ops::Range<usize>, w: &[C64], slot: &mut [C64]| {
        let len = rows.len();
        matmul(
            MatMut::from_column_major_slice_mut(&mut slot[..k], k, 1),
            Accum::Replace,
            v.subrows(rows.start, len).adjoint(),
            MatRef::from_column_major_slice(w, len, 1),
            ONE,
            Par::Seq,
        );
    };
    let remove = |rows: std::ops::Range<usize>, w: &mut [C64], c: &[C64]| {
        let len = rows.len();
        matmul(
            MatMut::from_column_major_slice_mut(w, len, 1),
            Accum::Add,
            v.subrows(rows.start, len),
            MatRef::from_column_major_slice(c, k, 1),
            -ONE,
            Par::Seq,
        );
    };
    by_blocks(threads, w, slots, width, |rows, wb, sb| {
        project(rows, wb, sb);
        sb[k] = ZERO;
    });
    total(slots, h);
    by_blocks(threads, w, slots, width, |rows, wb, sb| {
        remove(rows.clone(), wb, h);
        project(rows, wb, sb);
        sb[k] = C64::new(nrm2(wb).powi(2), 0.0);
    });
    let norm1 = total(slots, h2).sqrt();
    by_blocks(threads, w, slots, width, |rows, wb, sb| {
        remove(rows, wb, h2);
        sb[k] = C64::new(nrm2(wb).powi(2), 0.0);
    });
    let norm2 = slots
        .chunks_exact(width)
        .map(|sb| sb[k].re)
        .sum::<f64>()
        .sqrt();
    for (a, b) in h.iter_mut().zip(h2.iter()) {
        *a += b;
    }
    // what is left of a vector in the span is round-off, of order √n ε |w|
    if norm2 > DGKS_ETA * norm1 && norm2 > (n as f64).sqrt() * EPS * norm0 {
        Ok(Some(norm2))
    } else {
        Ok(None)
    }
}

/// SplitMix64: the deterministic generator of start and fresh vectors.
struct SplitMix(u64);

impl SplitMix {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// Uniform in `[−1, 1)`.
    fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (2.0 / (1u64 << 53) as f64) - 1.0
    }

    fn complex(&mut self) -> C64 {
        C64::new(self.uniform(), self.uniform())
    }
}

/// A small dense complex matrix, by columns.
#[derive(Clone, Debug)]
struct Dense {
    rows: usize,
    a: Vec<C64>,
}

impl Index<(usize, usize)> for Dense {
    type Output = C64;
    fn index(&self, (i, j): (usize, usize)) -> &C64 {
        &self.a[i + j * self.rows]
    }
}

impl IndexMut<(usize, usize)> for Dense {
    fn index_mut(&mut self, (i, j): (usize, usize)) -> &mut C64 {
        &mut self.a[i + j * self.rows]
    }
}

/// The unitary `G = [c −s̄; s c̄]` (`|c|² + |s|² = 1`), applied as the similarity `G* M G`.
#[derive(Clone, Copy, Debug)]
struct Rotation {
    c: C64,
    s: C64,
}

impl Rotation {
    /// The rotation with first column `(x, y)/|(x, y)|`: `G* (x, y) = (|(x, y)|, 0)`.
    /// `None` for `x = y = 0`.
    fn from_column(x: C64, y: C64) -> Option<Self> {
        let r = x.norm().hypot(y.norm());
        (r > 0.0).then(|| Self { c: x / r, s: y / r })
    }

    /// Rows `i`, `j` of `m` ← `G*` times them, over columns `cols`.
    fn left(self, m: &mut Dense, i: usize, j: usize, cols: std::ops::Range<usize>) {
        let (cc, sc) = (self.c.conj(), self.s.conj());
        for p in cols {
            let (a, b) = (m[(i, p)], m[(j, p)]);
            m[(i, p)] = cc * a + sc * b;
            m[(j, p)] = self.c * b - self.s * a;
        }
    }

    /// Columns `i`, `j` of `m` ← them times `G`, over rows `rows`.
    fn right(self, m: &mut Dense, i: usize, j: usize, rows: std::ops::Range<usize>) {
        let (cc, sc) = (self.c.conj(), self.s.conj());
        for p in rows {
            let (a, b) = (m[(p, i)], m[(p, j)]);
            m[(p, i)] = a * self.c + b * self.s;
            m[(p, j)] = b * cc - a * sc;
        }
    }
}

impl Dense {
    fn zeros(rows: usize, cols: usize) -> Self {
        Self {
            rows,
            a: vec![ZERO; rows * cols],
        }
    }

    fn identity(n: usize) -> Self {
        let mut m = Self::zeros(n, n);
        for i in 0..n {
            m[(i, i)] = ONE;
        }
        m
    }

    /// The leading `rows × cols` block.
    fn block(&self, rows: usize, cols: usize) -> Self {
        let mut b = Self::zeros(rows, cols);
        for j in 0..cols {
            for i in 0..rows {
                b[(i, j)] = self[(i, j)];
            }
        }
        b
    }

    fn frobenius(&self) -> f64 {
        nrm2(&self.a)
    }

    /// Exchanges the diagonal entries `i`, `i + 1` of an upper triangular `self` by a unitary
    /// similarity, accumulated into `q`: the rotation whose first column is the eigenvector of
    /// the `2 × 2` block `[a b; 0 d]` for `d`, `(b, d − a)`.
    fn swap_schur(&mut self, q: &mut Dense, i: usize) {
        let n = self.rows;
        let (a, b, d) = (self[(i, i)], self[(i, i + 1)], self[(i + 1, i + 1)]);
        let Some(g) = Rotation::from_column(b, d - a) else {
            return; // a = d and b = 0: nothing to exchange
        };
        g.right(self, i, i + 1, 0..i + 2);
        g.left(self, i, i + 1, i..n);
        g.right(q, i, i + 1, 0..q.rows);
        self[(i, i)] = d;
        self[(i + 1, i + 1)] = a;
        self[(i + 1, i)] = ZERO;
    }

    /// Orders the diagonal of an upper triangular `self` by decreasing `key` (a stable selection
    /// by adjacent exchanges), accumulating the similarity into `q`.
    fn sort_schur(&mut self, q: &mut Dense, key: impl Fn(C64) -> f64) {
        let n = self.rows;
        for p in 0..n {
            let mut best = p;
            for i in p + 1..n {
                if key(self[(i, i)]) > key(self[(best, best)]) {
                    best = i;
                }
            }
            for i in (p..best).rev() {
                self.swap_schur(q, i);
            }
        }
    }

    /// The unit eigenvector of an upper triangular `self` for its diagonal entry `i` (zero
    /// below `i`), by back substitution; denominators smaller than `floor` are raised to it.
    fn triangular_eigenvector(&self, i: usize, floor: f64) -> Vec<C64> {
        const BIG: f64 = 1e150;
        let lambda = self[(i, i)];
        let small = floor.max(EPS * lambda.norm()).max(f64::MIN_POSITIVE.sqrt());
        let mut y = vec![ZERO; self.rows];
        y[i] = ONE;
        for p in (0..i).rev() {
            let num: C64 = (p + 1..=i).map(|q| self[(p, q)] * y[q]).sum();
            // −num / den, scaled against underflow in |den|²
            let den = self[(p, p)] - lambda;
            let d = den.norm();
            y[p] = if d < small {
                -num / small
            } else {
                -(num / d) * (den.conj() / d)
            };
            if y[p].norm() > BIG {
                y[..=i].iter_mut().for_each(|z| *z /= BIG);
            }
        }
        let inv = 1.0 / nrm2(&y);
        y.iter_mut().for_each(|z| *z *= inv);
        y
    }
}

/// The complex Schur form of a square `s`: `s ← Z* s Z` upper triangular and `q ← q Z`, by a
/// reduction to Hessenberg form (Givens rotations) and single-shift QR. `Err` if the QR
/// iteration does not converge in `30 · max(10, n)` sweeps.
fn schur(s: &mut Dense, q: &mut Dense) -> Result<(), ()> {
    let n = s.rows;
    let qn = q.rows;
    // Hessenberg: zero column k below the subdiagonal, bottom up
    for k in 0..n.saturating_sub(2) {
        for i in (k + 2..n).rev() {
            if s[(i, k)] == ZERO {
                continue;
            }
            let Some(g) = Rotation::from_column(s[(i - 1, k)], s[(i, k)]) else {
                continue;
            };
            g.left(s, i - 1, i, k..n);
            s[(i, k)] = ZERO;
            g.right(s, i - 1, i, 0..n);
            g.right(q, i - 1, i, 0..qn);
        }
    }
    let norm = s.frobenius();
    if !norm.is_finite() {
        return Err(());
    }
    let mut budget = 30 * n.max(10);
    let mut its = 0;
    let mut hi = n.saturating_sub(1);
    let mut rotations = Vec::with_capacity(n);
    while hi > 0 {
        // the active window lo ..= hi: the last negligible subdiagonal entry
        let mut lo = hi;
        while lo > 0 {
            let sub = s[(lo, lo - 1)].norm();
            let mut scale = s[(lo, lo)].norm() + s[(lo - 1, lo - 1)].norm();
            if scale == 0.0 {
                scale = norm;
            }
            if sub <= EPS * scale || sub <= f64::MIN_POSITIVE {
                s[(lo, lo - 1)] = ZERO;
                break;
            }
            lo -= 1;
        }
        if lo == hi {
            hi -= 1;
            its = 0;
            continue;
        }
        if budget == 0 {
            return Err(());
        }
        budget -= 1;
        its += 1;
        let sigma = if its % 10 == 0 {
            // exceptional shift after stagnation
            s[(hi, hi)] + C64::new(0.75 * s[(hi, hi - 1)].norm(), 0.0)
        } else {
            wilkinson(
                s[(hi - 1, hi - 1)],
                s[(hi - 1, hi)],
                s[(hi, hi - 1)],
                s[(hi, hi)],
            )
        };
        // explicit shifted QR of the window: S − σ = G R, S ← R G + σ
        for i in lo..=hi {
            s[(i, i)] -= sigma;
        }
        rotations.clear();
        for k in lo..hi {
            let g = Rotation::from_column(s[(k, k)], s[(k + 1, k)])
                .unwrap_or(Rotation { c: ONE, s: ZERO });
            g.left(s, k, k + 1, k..n);
            s[(k + 1, k)] = ZERO;
            rotations.push(g);
        }
        for (k, g) in (lo..hi).zip(&rotations) {
            g.right(s, k, k + 1, 0..k + 2);
            g.right(q, k, k + 1, 0..qn);
        }
        for i in lo..=hi {
            s[(i, i)] += sigma;
        }
    }
    // below the diagonal only round-off of the Hessenberg part remains
    for j in 0..n {
        for i in j + 1..n {
            s[(i, j)] = ZERO;
        }
    }
    Ok(())
}

/// The eigenvalue of `[a b; c d]` nearer `d`.
fn wilkinson(a: C64, b: C64, c: C64, d: C64) -> C64 {
    let t = (a - d) * 0.5;
    let bc = b * c;
    let mut r = (t * t + bc).sqrt();
    if (t.conj() * r).re < 0.0 {
        r = -r;
    }
    let den = t + r;
    if den == ZERO {
        d
    } else {
        d - bc / den
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::numerics::linalg::{complex_eigen, Band, BandLu};
    use nalgebra::DMatrix;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn crand(r: &mut ChaCha8Rng) -> C64 {
        C64::new(r.gen_range(-1.0..1.0), r.gen_range(-1.0..1.0))
    }

    /// `y = A x` for a dense `A`.
    fn dense_op(a: &DMatrix<C64>) -> impl FnMut(&[C64], &mut [C64]) + '_ {
        |x, y| {
            for (i, yi) in y.iter_mut().enumerate() {
                *yi = (0..a.ncols()).map(|j| a[(i, j)] * x[j]).sum();
            }
        }
    }

    /// Every one of `want` is matched by one of `got` to `rel` relative, and the `got` are
    /// as many and distinct.
    fn assert_match(got: &[C64], want: &[C64], rel: f64) {
        assert_eq!(got.len(), want.len());
        let mut used = vec![false; got.len()];
        for w in want {
            let (best, err) = got
                .iter()
                .enumerate()
                .filter(|(i, _)| !used[*i])
                .map(|(i, g)| (i, (g - w).norm() / w.norm()))
                .min_by(|a, b| a.1.total_cmp(&b.1))
                .expect("one left");
            assert!(err <= rel, "{w} matched by {} to {err:e}", got[best]);
            used[best] = true;
        }
    }

    /// The Ritz pairs are unit vectors, meet the tolerance, and their estimated residuals are
    /// the true ones (to round-off of the operator's norm).
    fn assert_pairs(e: &Eigs, mut op: impl FnMut(&[C64], &mut [C64]), tol: f64, op_norm: f64) {
        let n = e.vectors[0].len();
        let mut y = vec![ZERO; n];
        for ((mu, x), res) in e.values.iter().zip(&e.vectors).zip(&e.residuals) {
            assert!((nrm2(x) - 1.0).abs() < 1e-12);
            assert!(*res <= tol * mu.norm(), "{mu}: residual {res:e}");
            op(x, &mut y);
            let true_res = y
                .iter()
                .zip(x)
                .map(|(y, x)| (y - mu * x).norm_sqr())
                .sum::<f64>()
                .sqrt();
            assert!(
                true_res <= tol * mu.norm() + 1e-13 * op_norm,
                "{mu}: true residual {true_res:e}, estimated {res:e}"
            );
        }
    }

    #[test]
    fn largest_magnitude_of_a_random_dense_matrix() {
        let n = 200;
        let mut r = ChaCha8Rng::seed_from_u64(1);
        let a = DMatrix::<C64>::from_fn(n, n, |_, _| crand(&mut r));
        let mut want = complex_eigen(&a).expect("dense").0;
        want.sort_by(|x, y| y.norm().total_cmp(&x.norm()));
        // the wanted set is well defined
        assert!(want[7].norm() - want[8].norm() > 1e-3 * want[7].norm());
        let opts = KrylovOptions::new(8);
        let e = eigs(n, dense_op(&a), &[], &opts).expect("converges");
        assert_match(&e.values, &want[..8], 1e-10);
        let norm = a.iter().map(|z| z.norm_sqr()).sum::<f64>().sqrt();
        assert_pairs(&e, dense_op(&a), opts.tol, norm);
        // by decreasing magnitude
        assert!(e.values.windows(2).all(|w| w[0].norm() >= w[1].norm()));
        assert!(e.restarts > 0, "a real restart test");
    }

    /// The tridiagonal `D T D⁻¹`, `T` Toeplitz complex symmetric (`a` on the diagonal, `g`
    /// beside it), `D` diagonal with varying moduli and phases: non-normal, with the exact
    /// eigenvalues `a + 2 g cos(jπ/(n + 1))`.
    fn similar_toeplitz(n: usize, a: C64, g: C64) -> (Band, Vec<C64>) {
        let d = |k: usize| C64::from_polar(1.0 + 0.5 * (0.013 * k as f64).sin(), 0.3 * k as f64);
        let band = Band::from_fn(n, 1, 1, |i, j| if i == j { a } else { g * d(i) / d(j) });
        let exact = (1..=n)
            .map(|j| a + 2.0 * g * (j as f64 * std::f64::consts::PI / (n + 1) as f64).cos())
            .collect();
        (band, exact)
    }

    /// The eigenvalues of a dense matrix by `faer` (no eigenvectors: half the work of
    /// [`complex_eigen`]).
    fn dense_eigenvalues(a: &DMatrix<C64>) -> Vec<C64> {
        let m = faer::Mat::from_fn(a.nrows(), a.ncols(), |i, j| {
            faer::c64::new(a[(i, j)].re, a[(i, j)].im)
        });
        let values = m.eigenvalues().expect("dense");
        values.into_iter().map(|z| C64::new(z.re, z.im)).collect()
    }

    /// `(A − σ)⁻¹` by a band LU, and the eigenvalues of `A` nearest `σ`.
    fn shift_invert(a: &Band, sigma: C64, nev: usize) -> (Eigs, Vec<C64>) {
        let (kl, ku) = a.bandwidths();
        let shifted = Band::from_fn(a.n(), kl, ku, |i, j| {
            a.get(i, j) - if i == j { sigma } else { ZERO }
        });
        let lu = BandLu::new(&shifted).expect("σ is no eigenvalue");
        let e = eigs(
            a.n(),
            |x, y| {
                y.copy_from_slice(x);
                lu.solve_in_place(y);
            },
            &[],
            &KrylovOptions::new(nev),
        )
        .expect("converges");
        let lambda = e
            .values
            .iter()
            .map(|&mu| shift_invert_eigenvalue(sigma, mu))
            .collect();
        (e, lambda)
    }

    /// The `nev` of `all` nearest `sigma`, checking that the next is farther by a margin.
    fn nearest(mut all: Vec<C64>, sigma: C64, nev: usize) -> Vec<C64> {
        all.sort_by(|x, y| (x - sigma).norm().total_cmp(&(y - sigma).norm()));
        let (d, d_next) = ((all[nev - 1] - sigma).norm(), (all[nev] - sigma).norm());
        assert!(d_next - d > 1e-3 * d, "the nearest set is well defined");
        all.truncate(nev);
        all
    }

    /// The eigenpairs of `A` (not of the shift-invert operator) have small residuals.
    fn assert_band_residuals(a: &Band, e: &Eigs, lambda: &[C64], rel: f64) {
        let mut y = vec![ZERO; a.n()];
        for (l, x) in lambda.iter().zip(&e.vectors) {
            a.mul(x, &mut y);
            let res = nrm2(&y.iter().zip(x).map(|(y, x)| y - l * x).collect::<Vec<_>>());
            assert!(res <= rel * a.amax(), "{l}: residual {res:e}");
        }
    }

    #[test]
    fn shift_invert_on_a_band_matrix_finds_the_exact_eigenvalues_nearest_the_shift() {
        let n = 2000;
        let (a, g) = (C64::new(0.5, 0.2), C64::from_polar(0.8, 0.5));
        let (band, exact) = similar_toeplitz(n, a, g);
        // near the segment of eigenvalues, off it
        let sigma = a + 0.6 * g + C64::new(0.0, 0.004) * g / g.norm();
        let nev = 6;
        let want = nearest(exact, sigma, nev);
        let (e, lambda) = shift_invert(&band, sigma, nev);
        assert_match(&lambda, &want, 1e-9);
        assert_band_residuals(&band, &e, &lambda, 1e-10);
    }

    /// A tridiagonal with random diagonal and off-diagonal pairs of one modulus (so that its
    /// eigenvalues are well conditioned and a dense solve is a reference), compared with the
    /// dense solve of the same matrix.
    fn band_against_dense(n: usize) {
        let mut r = ChaCha8Rng::seed_from_u64(n as u64);
        let diag: Vec<C64> = (0..n).map(|_| crand(&mut r)).collect();
        let off: Vec<(C64, C64)> = (0..n)
            .map(|_| {
                let rho = r.gen_range(0.3..1.0);
                let (p, q) = (r.gen_range(0.0..6.3), r.gen_range(0.0..6.3));
                (C64::from_polar(rho, p), C64::from_polar(rho, q))
            })
            .collect();
        let band = Band::from_fn(n, 1, 1, |i, j| match (i as isize) - (j as isize) {
            0 => diag[i],
            -1 => off[i].0,
            _ => off[j].1,
        });
        let dense = DMatrix::from_fn(n, n, |i, j| band.get(i, j));
        let sigma = C64::new(0.1, 0.05);
        let nev = 6;
        let (e, lambda) = shift_invert(&band, sigma, nev);
        let want = nearest(dense_eigenvalues(&dense), sigma, nev);
        assert_match(&lambda, &want, 1e-9);
        assert_band_residuals(&band, &e, &lambda, 1e-10);
    }

    #[test]
    fn shift_invert_on_a_band_matrix_matches_a_dense_solve() {
        band_against_dense(500);
    }

    /// The same at n = 2000: the dense reference alone takes some ten seconds.
    #[test]
    #[ignore = "the dense reference takes ~10 s"]
    fn shift_invert_on_a_large_band_matrix_matches_a_dense_solve() {
        band_against_dense(2000);
    }

    #[test]
    fn finds_both_of_a_clustered_pair() {
        let n = 300;
        let mut r = ChaCha8Rng::seed_from_u64(3);
        let top = C64::from_polar(10.0, 0.4);
        let mut d: Vec<C64> = (0..n).map(|_| 5.0 * crand(&mut r) / 2f64.sqrt()).collect();
        (d[17], d[230], d[5], d[99]) = (top, top, C64::new(8.0, 0.0), C64::new(0.0, -7.0));
        let a = DMatrix::from_fn(n, n, |i, j| {
            1e-8 * crand(&mut r) + if i == j { d[i] } else { ZERO }
        });
        let mut want = complex_eigen(&a).expect("dense").0;
        want.sort_by(|x, y| y.norm().total_cmp(&x.norm()));
        let split = (want[0] - want[1]).norm();
        assert!(
            split < 1e-7 && (want[0] - top).norm() < 1e-7,
            "a cluster of two"
        );
        let opts = KrylovOptions::new(4);
        let e = eigs(n, dense_op(&a), &[], &opts).expect("converges");
        assert_match(&e.values, &want[..4], 1e-10);
        assert_pairs(&e, dense_op(&a), opts.tol, 10.0);
        // two directions for the pair
        let overlap: C64 = e.vectors[0]
            .iter()
            .zip(&e.vectors[1])
            .map(|(x, y)| x.conj() * y)
            .sum();
        assert!(overlap.norm() < 0.99, "overlap {overlap}");
    }

    #[test]
    fn an_exactly_repeated_eigenvalue_in_a_full_space() {
        // ncv ≥ n: the dense projected problem of the whole space
        let d = [3.0, -2.0, 3.0, 1.0, 0.5, 0.25].map(|x| C64::new(x, 0.0));
        let a = DMatrix::from_fn(6, 6, |i, j| if i == j { d[i] } else { ZERO });
        let e = eigs(6, dense_op(&a), &[], &KrylovOptions::new(3)).expect("dense");
        assert_match(&e.values, &d[..3], 1e-14);
        assert_eq!(e.restarts, 0);
        assert!(e.residuals.iter().all(|r| *r < 1e-14));
    }

    #[test]
    fn invariant_subspaces_restart_with_fresh_directions() {
        // the start is an eigenvector: the first step breaks down
        let n = 100;
        let d: Vec<C64> = (0..n).map(|i| C64::new(1.0 + i as f64, 0.5)).collect();
        let a = DMatrix::from_fn(n, n, |i, j| if i == j { d[i] } else { ZERO });
        let mut start = vec![ZERO; n];
        start[5] = ONE;
        let e = eigs(n, dense_op(&a), &start, &KrylovOptions::new(3)).expect("converges");
        assert_match(&e.values, &[d[99], d[98], d[97]], 1e-12);
        // every step breaks down: the identity
        let e = eigs(50, |x, y| y.copy_from_slice(x), &[], &KrylovOptions::new(4)).expect("I");
        assert_match(&e.values, &[ONE; 4], 1e-14);
        assert_eq!(e.restarts, 0);
        // and the zero operator
        let e = eigs(50, |_, y| y.fill(ZERO), &[], &KrylovOptions::new(2)).expect("0");
        assert!(e.values.iter().all(|v| *v == ZERO));
    }

    /// The Grcar matrix (−1 below the diagonal, 1 on it and three above): strongly non-normal.
    /// A conditional re-orthogonalization let the basis collapse here within 25 restarts, and
    /// "converged" Ritz values of magnitude 75 came out; now the basis stays orthonormal and
    /// the result is either true eigenpairs or non-convergence.
    #[test]
    fn a_strongly_non_normal_operator_keeps_the_basis_orthonormal() {
        let n = 300;
        let g = DMatrix::from_fn(n, n, |i, j| {
            if i == j + 1 {
                -ONE
            } else if j >= i && j <= i + 3 {
                ONE
            } else {
                ZERO
            }
        });
        let opts = KrylovOptions {
            ncv: 60,
            max_restarts: 60,
            tol: 1e-10,
            ..KrylovOptions::new(4)
        };
        match eigs(n, dense_op(&g), &[], &opts) {
            Ok(e) => assert_pairs(&e, dense_op(&g), opts.tol, 5.0),
            Err(KrylovError::NotConverged { .. }) => {}
            Err(other) => panic!("{other}"),
        }
    }

    #[test]
    fn bad_input_is_an_error() {
        let id = |x: &[C64], y: &mut [C64]| y.copy_from_slice(x);
        let opts = |nev| KrylovOptions::new(nev);
        let err = |n, start: &[C64], o: &KrylovOptions| eigs(n, id, start, o).unwrap_err();
        assert_eq!(
            err(10, &[], &opts(0)),
            KrylovError::InvalidNev { nev: 0, n: 10 }
        );
        assert_eq!(
            err(10, &[], &opts(10)),
            KrylovError::InvalidNev { nev: 10, n: 10 }
        );
        assert_eq!(
            err(0, &[], &opts(1)),
            KrylovError::InvalidNev { nev: 1, n: 0 }
        );
        let o = KrylovOptions { ncv: 3, ..opts(3) };
        assert_eq!(err(10, &[], &o), KrylovError::InvalidNcv { ncv: 3, nev: 3 });
        for tol in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            let o = KrylovOptions { tol, ..opts(2) };
            assert!(matches!(err(10, &[], &o), KrylovError::InvalidTolerance(_)));
        }
        let o = opts(2);
        assert_eq!(
            err(10, &[ONE; 3], &o),
            KrylovError::StartLength { len: 3, n: 10 }
        );
        assert_eq!(err(10, &[ZERO; 10], &o), KrylovError::InvalidStart);
        let nan = C64::new(f64::NAN, 0.0);
        assert_eq!(err(10, &[nan; 10], &o), KrylovError::InvalidStart);
        let e = eigs(100, |_, y| y.fill(nan), &[], &o).unwrap_err();
        assert_eq!(e, KrylovError::NonFiniteOperator { application: 1 });
        // too few restarts for a random matrix and a small basis
        let n = 200;
        let mut r = ChaCha8Rng::seed_from_u64(5);
        let a = DMatrix::<C64>::from_fn(n, n, |_, _| crand(&mut r));
        let o = KrylovOptions {
            ncv: 8,
            max_restarts: 2,
            ..opts(6)
        };
        match eigs(n, dense_op(&a), &[], &o).unwrap_err() {
            KrylovError::NotConverged {
                converged,
                requested: 6,
                restarts: 2,
            } => assert!(converged < 6),
            other => panic!("{other}"),
        }
    }

    #[test]
    fn the_projected_schur_form_is_ordered_and_unitary() {
        let m = 30;
        let mut r = ChaCha8Rng::seed_from_u64(6);
        let mut h = Dense::zeros(m, m);
        h.a.iter_mut().for_each(|z| *z = crand(&mut r));
        let mut s = h.clone();
        let mut q = Dense::identity(m);
        schur(&mut s, &mut q).expect("converges");
        s.sort_schur(&mut q, |z| z.norm());
        for j in 0..m {
            for i in 0..m {
                // Q S Q* = H, Q* Q = I
                let qsq: C64 = (0..m)
                    .flat_map(|k| (0..m).map(move |l| (k, l)))
                    .map(|(k, l)| q[(i, k)] * s[(k, l)] * q[(j, l)].conj())
                    .sum();
                assert!((qsq - h[(i, j)]).norm() < 1e-12, "({i}, {j})");
                let qq: C64 = (0..m).map(|k| q[(k, i)].conj() * q[(k, j)]).sum();
                let id = if i == j { ONE } else { ZERO };
                assert!((qq - id).norm() < 1e-13);
                if i > j {
                    assert_eq!(s[(i, j)], ZERO);
                }
            }
        }
        assert!((1..m).all(|i| s[(i - 1, i - 1)].norm() >= s[(i, i)].norm()));
    }

    #[test]
    fn shift_invert_maps_back() {
        let (sigma, lambda) = (C64::new(1.0, 2.0), C64::new(-0.5, 3.0));
        let mu = (lambda - sigma).inv();
        assert!((shift_invert_eigenvalue(sigma, mu) - lambda).norm() < 1e-15);
    }
}
