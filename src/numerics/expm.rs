//! The matrix exponential of a small dense matrix, real or complex: the scaling and squaring
//! method with the diagonal Padé approximants of degree 3, 5, 7, 9 and 13 (Higham, "The
//! scaling and squaring method for the matrix exponential revisited", SIAM J. Matrix Anal.
//! Appl. 26 (2005) 1179–1193, Algorithm 2.3): the degree is the least whose bound `θ_m` holds
//! for `‖A‖₁`, else `A` is scaled by `2^{−s}` to `‖A‖₁ ≤ θ₁₃` and the result squared `s` times.
//! The backward error is then at most the unit roundoff in exact arithmetic.
//!
//! Products are `faer`'s matrix multiplication (its small-matrix kernels): the sampled loop's
//! monodromy takes one exponential per speed and block, of order 10 to 50.

use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, MatRef, Par};
use num_complex::Complex64 as C64;

/// A real or complex scalar of [`expm`].
pub(crate) trait ExpScalar:
    faer::traits::ComplexField
    + Copy
    + From<f64>
    + std::ops::Add<Output = Self>
    + std::ops::AddAssign
    + std::ops::MulAssign
    + std::ops::Sub<Output = Self>
    + std::ops::Mul<Output = Self>
{
    /// `|x|`.
    fn modulus(self) -> f64;
    /// `|Re x| + |Im x|`, within `√2` of `|x|` and without its square root: the size LAPACK
    /// balances and pivots by.
    fn abs1(self) -> f64;
}

impl ExpScalar for f64 {
    fn modulus(self) -> f64 {
        self.abs()
    }
    fn abs1(self) -> f64 {
        self.abs()
    }
}

impl ExpScalar for C64 {
    fn modulus(self) -> f64 {
        self.norm()
    }
    fn abs1(self) -> f64 {
        self.re.abs() + self.im.abs()
    }
}

/// `a b`.
pub(crate) fn mul<T: ExpScalar>(a: MatRef<'_, T>, b: MatRef<'_, T>) -> Mat<T> {
    let mut c = Mat::<T>::zeros(a.nrows(), b.ncols());
    matmul(c.as_mut(), Accum::Replace, a, b, T::from(1.0), Par::Seq);
    c
}

/// The induced 1-norm (largest column sum of moduli).
fn norm1<T: ExpScalar>(a: MatRef<'_, T>) -> f64 {
    (0..a.ncols())
        .map(|j| (0..a.nrows()).map(|i| a[(i, j)].modulus()).sum::<f64>())
        .fold(0.0, f64::max)
}

/// `Σ c_k P_k` (+ `c_I I`) of equally sized square matrices.
fn combine<T: ExpScalar>(terms: &[(f64, &Mat<T>)], identity: f64) -> Mat<T> {
    let n = terms[0].1.nrows();
    Mat::from_fn(n, n, |i, j| {
        let mut v = T::from(if i == j { identity } else { 0.0 });
        for (c, p) in terms {
            v += T::from(*c) * p[(i, j)];
        }
        v
    })
}

const THETA: [(usize, f64); 4] = [
    (3, 1.495585217958292e-2),
    (5, 2.539_398_330_063_23e-1),
    (7, 9.504178996162932e-1),
    (9, 2.097847961257068e0),
];
const THETA_13: f64 = 5.371920351148152;

/// Padé coefficients `b_0 … b_m` of degree `m`.
fn pade(m: usize) -> &'static [f64] {
    match m {
        3 => &[120.0, 60.0, 12.0, 1.0],
        5 => &[30240.0, 15120.0, 3360.0, 420.0, 30.0, 1.0],
        7 => &[
            17297280.0, 8648640.0, 1995840.0, 277200.0, 25200.0, 1512.0, 56.0, 1.0,
        ],
        9 => &[
            17643225600.0,
            8821612800.0,
            2075673600.0,
            302702400.0,
            30270240.0,
            2162160.0,
            110880.0,
            3960.0,
            90.0,
            1.0,
        ],
        _ => &[
            64764752532480000.0,
            32382376266240000.0,
            7771770303897600.0,
            1187353796428800.0,
            129060195264000.0,
            10559470521600.0,
            670442572800.0,
            33522128640.0,
            1323241920.0,
            40840800.0,
            960960.0,
            16380.0,
            182.0,
            1.0,
        ],
    }
}

/// `exp(a)` of a square matrix (`None` when a Padé denominator is singular, which the bounds
/// rule out for finite input: a matrix with a non-finite entry).
pub(crate) fn expm<T: ExpScalar>(a: MatRef<'_, T>) -> Option<Mat<T>> {
    let n = a.nrows();
    let norm = norm1(a);
    if !norm.is_finite() {
        return None;
    }
    if n == 0 {
        return Some(Mat::zeros(0, 0));
    }
    let (m, s) = match THETA.iter().find(|(_, t)| norm <= *t) {
        Some(&(m, _)) => (m, 0),
        None => (13, (norm / THETA_13).log2().ceil().max(0.0) as i32),
    };
    let scale = T::from(0.5f64.powi(s));
    let x = Mat::from_fn(n, n, |i, j| scale * a[(i, j)]);
    let b = pade(m);
    let x2 = mul(x.as_ref(), x.as_ref());
    let (u, v) = if m < 13 {
        // powers x², x⁴, …, x^{m−1}
        let mut pows = vec![x2];
        while 2 * (pows.len() + 1) < m + 1 {
            let last = pows.last().expect("x² is there");
            let next = mul(last.as_ref(), pows[0].as_ref());
            pows.push(next);
        }
        let odd: Vec<(f64, &Mat<T>)> = pows
            .iter()
            .enumerate()
            .map(|(k, p)| (b[2 * k + 3], p))
            .collect();
        let even: Vec<(f64, &Mat<T>)> = pows
            .iter()
            .enumerate()
            .map(|(k, p)| (b[2 * k + 2], p))
            .collect();
        let inner = combine(&odd, b[1]);
        (mul(x.as_ref(), inner.as_ref()), combine(&even, b[0]))
    } else {
        let x4 = mul(x2.as_ref(), x2.as_ref());
        let x6 = mul(x4.as_ref(), x2.as_ref());
        let w1 = combine(&[(b[13], &x6), (b[11], &x4), (b[9], &x2)], 0.0);
        let w = combine(
            &[
                (1.0, &mul(x6.as_ref(), w1.as_ref())),
                (b[7], &x6),
                (b[5], &x4),
                (b[3], &x2),
            ],
            b[1],
        );
        let z1 = combine(&[(b[12], &x6), (b[10], &x4), (b[8], &x2)], 0.0);
        let v = combine(
            &[
                (1.0, &mul(x6.as_ref(), z1.as_ref())),
                (b[6], &x6),
                (b[4], &x4),
                (b[2], &x2),
            ],
            b[0],
        );
        (mul(x.as_ref(), w.as_ref()), v)
    };
    let p = Mat::from_fn(n, n, |i, j| v[(i, j)] + u[(i, j)]);
    let q = Mat::from_fn(n, n, |i, j| v[(i, j)] - u[(i, j)]);
    let lu = q.partial_piv_lu();
    let mut r = faer::linalg::solvers::Solve::solve(&lu, p.as_ref());
    if !(0..n).all(|j| (0..n).all(|i| r[(i, j)].modulus().is_finite())) {
        return None;
    }
    for _ in 0..s {
        r = mul(r.as_ref(), r.as_ref());
    }
    Some(r)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::DMatrix;

    /// Against nalgebra's own exponential (an independent implementation), real and complex,
    /// at every degree and with squarings.
    #[test]
    fn expm_matches_nalgebra_exp_at_every_degree() {
        for (k, scale) in [1e-3, 0.1, 0.8, 2.0, 5.0, 40.0, 900.0]
            .into_iter()
            .enumerate()
        {
            let a = DMatrix::<f64>::from_fn(7, 7, |i, j| {
                scale * (((3 * i + 5 * j + k) % 11) as f64 - 5.0) / 7.0
            });
            let ours = expm(Mat::from_fn(7, 7, |i, j| a[(i, j)]).as_ref()).unwrap();
            let theirs = a.exp();
            let tol = 1e-12 * theirs.amax();
            for i in 0..7 {
                for j in 0..7 {
                    assert!(
                        (ours[(i, j)] - theirs[(i, j)]).abs() <= tol,
                        "scale {scale}"
                    );
                }
            }
            let c = DMatrix::<C64>::from_fn(6, 6, |i, j| {
                C64::new(a[(i, j)], scale * ((i * j + k) % 5) as f64 / 9.0)
            });
            let ours = expm(Mat::from_fn(6, 6, |i, j| c[(i, j)]).as_ref()).unwrap();
            let theirs = c.exp();
            let tol = 1e-12 * theirs.iter().map(|z| z.norm()).fold(0.0, f64::max);
            for i in 0..6 {
                for j in 0..6 {
                    assert!(
                        (ours[(i, j)] - theirs[(i, j)]).norm() <= tol,
                        "scale {scale}"
                    );
                }
            }
        }
    }

    /// exp of a rotation generator is the rotation; of a non-finite matrix, `None`.
    #[test]
    fn expm_of_a_rotation_generator_and_of_non_finite_input() {
        let t = 2.7;
        let g = Mat::from_fn(2, 2, |i, j| match (i, j) {
            (0, 1) => -t,
            (1, 0) => t,
            _ => 0.0,
        });
        let r = expm(g.as_ref()).unwrap();
        assert!((r[(0, 0)] - t.cos()).abs() < 1e-14 && (r[(1, 0)] - t.sin()).abs() < 1e-14);
        let bad = Mat::from_fn(2, 2, |i, _| if i == 0 { f64::NAN } else { 1.0 });
        assert!(expm(bad.as_ref()).is_none());
    }
}
