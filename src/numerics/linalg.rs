//! Small numerical helpers: polynomial roots and dense eigenvalues.

use nalgebra::{DMatrix, Schur};
use num_complex::Complex64 as C64;

/// Roots of the real polynomial `p[0] xⁿ + … + p[n]`.
pub(crate) fn poly_roots(p: &[f64]) -> Vec<C64> {
    let pc: Vec<C64> = p.iter().map(|&x| C64::new(x, 0.0)).collect();
    poly_roots_c(&pc)
}

/// Roots of the complex polynomial `p[0] xⁿ + … + p[n]`: eigenvalues of the companion matrix
/// (complex Schur), each polished by Newton steps on the polynomial.
pub(crate) fn poly_roots_c(p: &[C64]) -> Vec<C64> {
    let mut start = 0;
    while start < p.len() && p[start].norm() == 0.0 {
        start += 1;
    }
    let p = &p[start..];
    let n = p.len().saturating_sub(1);
    if n == 0 {
        return vec![];
    }
    let lead = p[0];
    let mut comp = DMatrix::<C64>::zeros(n, n);
    for j in 0..n {
        comp[(0, j)] = -p[j + 1] / lead;
    }
    for i in 1..n {
        comp[(i, i - 1)] = C64::new(1.0, 0.0);
    }
    let roots: Vec<C64> = match Schur::try_new(comp.clone(), 1e-15, 100_000) {
        Some(s) => {
            let (_, t) = s.unpack();
            (0..n).map(|i| t[(i, i)]).collect()
        }
        None => aberth(p),
    };
    roots.into_iter().map(|r| polish(p, r)).collect()
}

fn eval(p: &[C64], x: C64) -> (C64, C64) {
    let mut f = C64::new(0.0, 0.0);
    let mut df = C64::new(0.0, 0.0);
    for &c in p {
        df = df * x + f;
        f = f * x + c;
    }
    (f, df)
}

fn polish(p: &[C64], mut x: C64) -> C64 {
    for _ in 0..4 {
        let (f, df) = eval(p, x);
        if df.norm() == 0.0 {
            break;
        }
        let step = f / df;
        let nx = x - step;
        if !(nx.re.is_finite() && nx.im.is_finite()) {
            break;
        }
        if eval(p, nx).0.norm() > f.norm() {
            break;
        }
        x = nx;
        if step.norm() <= 1e-16 * x.norm() {
            break;
        }
    }
    x
}

fn aberth(p: &[C64]) -> Vec<C64> {
    let n = p.len() - 1;
    let r0 = p
        .iter()
        .skip(1)
        .map(|c| (c / p[0]).norm())
        .fold(0.0, f64::max)
        + 1.0;
    let mut z: Vec<C64> = (0..n)
        .map(|k| C64::from_polar(r0, 0.4 + 2.0 * std::f64::consts::PI * k as f64 / n as f64))
        .collect();
    for _ in 0..500 {
        let mut maxstep: f64 = 0.0;
        for i in 0..n {
            let (f, df) = eval(p, z[i]);
            let ratio = f / df;
            let s: C64 = (0..n)
                .filter(|&j| j != i)
                .map(|j| C64::new(1.0, 0.0) / (z[i] - z[j]))
                .sum();
            let w = ratio / (C64::new(1.0, 0.0) - ratio * s);
            z[i] -= w;
            maxstep = maxstep.max(w.norm() / z[i].norm().max(1e-300));
        }
        if maxstep < 1e-15 {
            break;
        }
    }
    z
}

/// Eigenvalues and eigenvectors (columns) of a real square matrix, by `faer`'s dense
/// nonsymmetric eigendecomposition (Hessenberg reduction and shifted QR with aggressive early
/// deflation). Returns `None` if the iteration does not converge.
pub fn real_eigen(a: &DMatrix<f64>) -> Option<(Vec<C64>, Vec<Vec<C64>>)> {
    let n = a.nrows();
    let m = faer::Mat::<f64>::from_fn(n, n, |i, j| a[(i, j)]);
    Some(unpack(&m.eigen().ok()?))
}

/// Eigenvalues and eigenvector columns of a `faer` eigendecomposition.
fn unpack(e: &faer::linalg::solvers::Eigen<f64>) -> (Vec<C64>, Vec<Vec<C64>>) {
    let (s, u) = (e.S(), e.U());
    let n = u.nrows();
    let c = |z: faer::c64| C64::new(z.re, z.im);
    let vals = (0..n).map(|i| c(s.column_vector()[i])).collect();
    let vecs = (0..n)
        .map(|j| (0..n).map(|i| c(u[(i, j)])).collect())
        .collect();
    (vals, vecs)
}

/// Eigenvalues only (see [`real_eigen`]).
pub fn real_eigenvalues_faer(a: &DMatrix<f64>) -> Option<Vec<C64>> {
    let n = a.nrows();
    let m = faer::Mat::<f64>::from_fn(n, n, |i, j| a[(i, j)]);
    m.eigenvalues()
        .ok()
        .map(|v| v.into_iter().map(|z| C64::new(z.re, z.im)).collect())
}

/// Eigenvalues and eigenvectors (columns) of a complex square matrix, by `faer`'s dense
/// eigendecomposition (Hessenberg reduction and complex shifted QR). Returns `None` if the
/// iteration does not converge.
pub fn complex_eigen(a: &DMatrix<C64>) -> Option<(Vec<C64>, Vec<Vec<C64>>)> {
    let n = a.nrows();
    let m =
        faer::Mat::<faer::c64>::from_fn(n, n, |i, j| faer::c64::new(a[(i, j)].re, a[(i, j)].im));
    Some(unpack(&m.eigen().ok()?))
}

/// A complex band matrix with `kl` sub- and `ku` super-diagonals, stored by rows: row `i`
/// holds columns `i − kl ..= i + ku`.
#[derive(Clone, Debug)]
pub struct Band {
    n: usize,
    kl: usize,
    ku: usize,
    a: Vec<C64>,
}

impl Band {
    /// The band part of `f(i, j)`.
    pub fn from_fn(n: usize, kl: usize, ku: usize, f: impl Fn(usize, usize) -> C64) -> Self {
        let w = kl + ku + 1;
        let mut a = vec![C64::new(0.0, 0.0); n * w];
        for i in 0..n {
            for j in i.saturating_sub(kl)..=(i + ku).min(n - 1) {
                a[i * w + j + kl - i] = f(i, j);
            }
        }
        Self { n, kl, ku, a }
    }

    /// A band matrix holding `entries` (positions inside the band).
    pub(crate) fn from_entries(
        n: usize,
        kl: usize,
        ku: usize,
        entries: impl IntoIterator<Item = ((usize, usize), C64)>,
    ) -> Self {
        let w = kl + ku + 1;
        let mut a = vec![C64::new(0.0, 0.0); n * w];
        for ((i, j), v) in entries {
            debug_assert!(j + kl >= i && j <= i + ku);
            a[i * w + j + kl - i] += v;
        }
        Self { n, kl, ku, a }
    }

    /// Dimension.
    pub fn n(&self) -> usize {
        self.n
    }

    /// Bandwidths `(kl, ku)`.
    pub fn bandwidths(&self) -> (usize, usize) {
        (self.kl, self.ku)
    }

    /// Entry `(i, j)` (zero outside the band).
    pub fn get(&self, i: usize, j: usize) -> C64 {
        if j + self.kl < i || j > i + self.ku {
            C64::new(0.0, 0.0)
        } else {
            self.a[i * (self.kl + self.ku + 1) + j + self.kl - i]
        }
    }

    /// Row `i`: the first column held and the entries.
    pub fn row(&self, i: usize) -> (usize, &[C64]) {
        let w = self.kl + self.ku + 1;
        let j0 = i.saturating_sub(self.kl);
        let j1 = (i + self.ku).min(self.n - 1);
        let base = i * w + self.kl - i;
        (j0, &self.a[base + j0..=base + j1])
    }

    /// `y = A x`.
    pub(crate) fn mul(&self, x: &[C64], y: &mut [C64]) {
        for (i, yi) in y.iter_mut().enumerate().take(self.n) {
            let (j0, r) = self.row(i);
            *yi = r.iter().zip(&x[j0..]).map(|(a, b)| a * b).sum();
        }
    }

    /// Largest entry magnitude.
    pub fn amax(&self) -> f64 {
        self.a.iter().fold(0.0, |m, z| m.max(z.norm()))
    }
}

/// LU factorization with partial pivoting of a [`Band`] matrix: `O(n kl (kl + ku))`
/// operations instead of `O(n³)`. Row interchanges widen the upper band of `U` to `kl + ku`,
/// as in LAPACK's `gbtrf`; rows are stored from column `i − kl` to `i + kl + ku`.
#[derive(Clone, Debug)]
pub struct BandLu {
    n: usize,
    kl: usize,
    ku: usize,
    lu: Vec<C64>,
    piv: Vec<usize>,
}

impl BandLu {
    /// Factorizes `a`. Returns `None` for an exactly singular matrix.
    pub fn new(a: &Band) -> Option<Self> {
        let mut lu = Self::empty(a.n, a.kl, a.ku);
        lu.fill(|i, r| {
            let (j0, row) = a.row(i);
            r[j0 + a.kl - i..j0 + a.kl - i + row.len()].copy_from_slice(row);
        });
        lu.factor().then_some(lu)
    }

    /// Storage for an `n × n` band matrix (`kl`, `ku`).
    fn empty(n: usize, kl: usize, ku: usize) -> Self {
        let w = 2 * kl + ku + 1;
        Self {
            n,
            kl,
            ku,
            lu: vec![C64::new(0.0, 0.0); n * w],
            piv: vec![0; n],
        }
    }

    /// Sets the rows: `f(i, row)` writes row `i`, whose entry `k` is column `i − kl + k`, into
    /// a zeroed row.
    fn fill(&mut self, f: impl Fn(usize, &mut [C64])) {
        let w = 2 * self.kl + self.ku + 1;
        for (i, r) in self.lu.chunks_exact_mut(w).enumerate() {
            r.fill(C64::new(0.0, 0.0));
            f(i, r);
        }
    }

    /// Factorizes `s² I + s D + E` in place (band matrices of one shape), reusing the storage.
    /// Returns false for an exactly singular matrix.
    pub fn refactor_quadratic(&mut self, d: &Band, e: &Band, s: C64) -> bool {
        assert!(d.n == self.n && d.kl == self.kl && d.ku == self.ku);
        assert!(e.n == self.n && e.kl == self.kl && e.ku == self.ku);
        let wb = d.kl + d.ku + 1;
        let s2 = s * s;
        self.fill(|i, r| {
            let (dr, er) = (&d.a[i * wb..(i + 1) * wb], &e.a[i * wb..(i + 1) * wb]);
            for ((x, dv), ev) in r[..wb].iter_mut().zip(dr).zip(er) {
                *x = ev + dv * s;
            }
            r[d.kl] += s2;
        });
        self.factor()
    }

    /// The factorization of `s² I + s D + E` (see [`BandLu::refactor_quadratic`]).
    pub fn quadratic(d: &Band, e: &Band, s: C64) -> Option<Self> {
        let mut lu = Self::empty(d.n, d.kl, d.ku);
        lu.refactor_quadratic(d, e, s).then_some(lu)
    }

    /// LU with partial pivoting of the rows as filled; the diagonal of `U` is kept inverted.
    fn factor(&mut self) -> bool {
        let (n, kl, ku) = (self.n, self.kl, self.ku);
        let w = 2 * kl + ku + 1;
        let at = |i: usize, j: usize| i * w + j + kl - i;
        let lu = &mut self.lu;
        for j in 0..n {
            let last = (j + kl).min(n - 1);
            let mut p = j;
            let mut best = lu[at(j, j)].norm_sqr();
            for r in j + 1..=last {
                let v = lu[at(r, j)].norm_sqr();
                if v > best {
                    p = r;
                    best = v;
                }
            }
            self.piv[j] = p;
            let width = (j + kl + ku).min(n - 1);
            let len = width - j + 1;
            if p != j {
                let (top, bottom) = lu.split_at_mut(at(p, j));
                top[at(j, j)..at(j, j) + len].swap_with_slice(&mut bottom[..len]);
            }
            if best == 0.0 {
                return false;
            }
            let dinv = C64::new(1.0, 0.0) / lu[at(j, j)];
            lu[at(j, j)] = dinv;
            for r in j + 1..=last {
                let f = lu[at(r, j)] * dinv;
                lu[at(r, j)] = f;
                if f != C64::new(0.0, 0.0) {
                    // rows are contiguous over their columns: row r -= f · row j, columns
                    // j + 1 ..= width
                    let (top, bottom) = lu.split_at_mut(at(r, j + 1));
                    let src = &top[at(j, j + 1)..at(j, j + 1) + len - 1];
                    for (x, u) in bottom[..len - 1].iter_mut().zip(src) {
                        *x -= f * u;
                    }
                }
            }
        }
        true
    }

    /// Solves `A x = b` in place.
    pub fn solve_in_place(&self, b: &mut [C64]) {
        let (n, kl, ku) = (self.n, self.kl, self.ku);
        let w = 2 * kl + ku + 1;
        let at = |i: usize, j: usize| i * w + j + kl - i;
        for j in 0..n {
            b.swap(j, self.piv[j]);
            let bj = b[j];
            let last = (j + kl).min(n - 1);
            if last > j {
                // the multipliers of column j, rows j + 1 ..= last, lie w − 1 apart
                let l = self.lu[at(j + 1, j)..].iter().step_by(w - 1);
                for (x, m) in b[j + 1..=last].iter_mut().zip(l) {
                    *x -= m * bj;
                }
            }
        }
        for j in (0..n).rev() {
            let end = (j + kl + ku).min(n - 1);
            let row = &self.lu[at(j, j)..];
            let mut s = b[j];
            for (u, x) in row[1..=end - j].iter().zip(&b[j + 1..=end]) {
                s -= u * x;
            }
            b[j] = s * row[0];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::{Band, BandLu};
    use nalgebra::{DMatrix, DVector};
    use num_complex::Complex64 as C64;
    use rand::{Rng, SeedableRng};

    #[test]
    fn band_lu_solves_like_a_dense_lu() {
        let mut r = rand_chacha::ChaCha8Rng::seed_from_u64(4);
        for (n, kl, ku) in [(1, 0, 0), (7, 1, 2), (40, 3, 3), (25, 5, 1)] {
            let dense = DMatrix::<C64>::from_fn(n, n, |i, j| {
                if j + kl < i || j > i + ku {
                    C64::new(0.0, 0.0)
                } else {
                    // small diagonal: pivoting is needed
                    C64::new(r.gen_range(-1.0..1.0), r.gen_range(-1.0..1.0))
                        * if i == j { 1e-3 } else { 1.0 }
                }
            });
            let band = Band::from_fn(n, kl, ku, |i, j| dense[(i, j)]);
            let lu = BandLu::new(&band).expect("regular");
            let b = DVector::<C64>::from_fn(n, |i, _| C64::new(1.0 + i as f64, -0.5));
            let mut x: Vec<C64> = b.iter().copied().collect();
            lu.solve_in_place(&mut x);
            let res = (&dense * DVector::from_vec(x) - &b).camax();
            assert!(res <= 1e-11 * b.camax(), "n {n} kl {kl} ku {ku}: {res}");
        }
    }
}
