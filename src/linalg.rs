//! Small numerical helpers: polynomial roots and dense eigenvalues.

use nalgebra::{DMatrix, Schur};
use num_complex::Complex64 as C64;

/// Roots of the real polynomial `p[0] xⁿ + … + p[n]`.
pub fn poly_roots(p: &[f64]) -> Vec<C64> {
    let pc: Vec<C64> = p.iter().map(|&x| C64::new(x, 0.0)).collect();
    poly_roots_c(&pc)
}

/// Roots of the complex polynomial `p[0] xⁿ + … + p[n]`: eigenvalues of the companion matrix
/// (complex Schur), each polished by Newton steps on the polynomial.
pub fn poly_roots_c(p: &[C64]) -> Vec<C64> {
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

/// Eigenvalues of a real square matrix.
pub fn real_eigenvalues(a: &DMatrix<f64>) -> Vec<C64> {
    a.complex_eigenvalues().iter().copied().collect()
}

/// Eigenvalues and eigenvectors (columns) of a real square matrix, by `faer`'s dense
/// nonsymmetric eigendecomposition (Hessenberg reduction and shifted QR with aggressive early
/// deflation). Returns `None` if the iteration does not converge.
pub fn real_eigen(a: &DMatrix<f64>) -> Option<(Vec<C64>, Vec<Vec<C64>>)> {
    let n = a.nrows();
    let m = faer::Mat::<f64>::from_fn(n, n, |i, j| a[(i, j)]);
    let e = m.eigen().ok()?;
    let s = e.S();
    let u = e.U();
    let vals: Vec<C64> = (0..n)
        .map(|i| {
            let z = s.column_vector()[i];
            C64::new(z.re, z.im)
        })
        .collect();
    let vecs: Vec<Vec<C64>> = (0..n)
        .map(|j| {
            (0..n)
                .map(|i| {
                    let z = u[(i, j)];
                    C64::new(z.re, z.im)
                })
                .collect()
        })
        .collect();
    Some((vals, vecs))
}

/// Eigenvalues only (see [`real_eigen`]).
pub fn real_eigenvalues_faer(a: &DMatrix<f64>) -> Option<Vec<C64>> {
    let n = a.nrows();
    let m = faer::Mat::<f64>::from_fn(n, n, |i, j| a[(i, j)]);
    m.eigenvalues()
        .ok()
        .map(|v| v.into_iter().map(|z| C64::new(z.re, z.im)).collect())
}
