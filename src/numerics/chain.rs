//! Solves with the quadratic `Q(s) = s² I + s D + E` of a free chain of bodies by recursion
//! from the tip to the base, in the split form that keeps the low modes of long chains
//! accurate.
//!
//! A free chain's matrices are sums of a part per body and a part per joint, each joint's
//! part vanishing on rigid motions of the two bodies it joins: with `x_j` the `b` coordinates of
//! body `j` and `R_j` the rigid transport from body `j` to body `j + 1` (the coordinates of
//! body `j + 1` in a rigid motion of both, from those of body `j`), the joint deforms by
//! `δ_j = x_{j+1} − R_j x_j` and
//!
//! ```text
//! xᴴ Q(s) x = Σ_j x_jᴴ N_j(s) x_j + Σ_j δ_jᴴ Z_j(s) δ_j
//! ```
//!
//! (`N_j` the body's own part of `Q`, `Z_j` the joint's). A band LU of the assembled `Q`
//! subtracts the joints' stiffness from itself in every Schur complement (`Z − Z (A + Z)⁻¹ Z`
//! for a joint of stiffness `Z` ahead of a sub-chain of dynamic stiffness `A`) and so
//! determines the chain's lowest bending eigenvalues only to about `ε |E|`: its condition
//! grows like the fourth power of the number of bodies, and at ten thousand bodies that is
//! the eigenvalue itself. Eliminating from the tip in the split form, the sub-chain beyond
//! joint `j` seen at body `j` is `R_jᴴ Z_j (A + Z_j)⁻¹ A R_j` (`A` the dynamic stiffness of
//! the sub-chain at body `j + 1`): the joint and the sub-chain in series, formed without
//! cancellation, so every quantity of the recursion keeps its relative accuracy (as in the
//! articulated-body recursions of multibody dynamics). `O(n b³)` to factor, `O(n b²)` per
//! solve.

use num_complex::Complex64 as C64;

const ZERO: C64 = C64 { re: 0.0, im: 0.0 };
const ONE: C64 = C64 { re: 1.0, im: 0.0 };

/// Row-major `b × b` product `a · c`.
#[inline(always)]
pub(crate) fn mul(b: usize, a: &[C64], c: &[C64], out: &mut [C64]) {
    for i in 0..b {
        for j in 0..b {
            out[i * b + j] = (0..b).map(|k| a[i * b + k] * c[k * b + j]).sum();
        }
    }
}

/// Row-major `b × b` product `aᴴ · c`.
#[inline(always)]
pub(crate) fn mul_h(b: usize, a: &[C64], c: &[C64], out: &mut [C64]) {
    for i in 0..b {
        for j in 0..b {
            out[i * b + j] = (0..b).map(|k| a[k * b + i].conj() * c[k * b + j]).sum();
        }
    }
}

/// `y += a x` for a row-major `b × b` matrix.
#[inline(always)]
fn mul_add_vec(b: usize, a: &[C64], x: &[C64], y: &mut [C64]) {
    for i in 0..b {
        y[i] += (0..b).map(|k| a[i * b + k] * x[k]).sum::<C64>();
    }
}

/// A `b × b` block, row-major, `b ≤ 6`.
pub(crate) type Small = [C64; 36];

/// LU with partial pivoting of a row-major `b × b` matrix in place (the multipliers below the
/// diagonal, `U` on and above it) and its row interchanges. `None` where a pivot is exactly
/// zero or not finite.
#[inline(always)]
fn lu(b: usize, a: &mut [C64]) -> Option<[usize; 6]> {
    let mut piv = [0; 6];
    for j in 0..b {
        let p = (j..b)
            .max_by(|&x, &y| a[x * b + j].norm_sqr().total_cmp(&a[y * b + j].norm_sqr()))
            .unwrap_or(j);
        piv[j] = p;
        if a[p * b + j] == ZERO || !a[p * b + j].is_finite() {
            return None;
        }
        if p != j {
            for k in 0..b {
                a.swap(j * b + k, p * b + k);
            }
        }
        let d = ONE / a[j * b + j];
        for r in j + 1..b {
            let f = a[r * b + j] * d;
            a[r * b + j] = f;
            for k in j + 1..b {
                let u = a[j * b + k];
                a[r * b + k] -= f * u;
            }
        }
    }
    Some(piv)
}

/// Solves with the factors of [`lu`] in place.
#[inline(always)]
fn lu_solve(b: usize, f: &[C64], piv: &[usize], x: &mut [C64]) {
    // whole rows were interchanged, multipliers included: `P A = L U`
    for (j, &p) in piv.iter().enumerate().take(b) {
        x.swap(j, p);
    }
    for j in 0..b {
        let xj = x[j];
        for r in j + 1..b {
            x[r] -= f[r * b + j] * xj;
        }
    }
    for j in (0..b).rev() {
        let s: C64 = x[j] - (j + 1..b).map(|k| f[j * b + k] * x[k]).sum::<C64>();
        x[j] = s / f[j * b + j];
    }
}

/// The inverse of a row-major `b × b` matrix, `None` if exactly singular.
#[inline(always)]
pub(crate) fn inverse(b: usize, a: &[C64]) -> Option<Small> {
    let mut f: Small = [ZERO; 36];
    f[..b * b].copy_from_slice(&a[..b * b]);
    let piv = lu(b, &mut f)?;
    let mut out: Small = [ZERO; 36];
    let mut col = [ZERO; 6];
    for j in 0..b {
        col.fill(ZERO);
        col[j] = ONE;
        lu_solve(b, &f, &piv, &mut col[..b]);
        for i in 0..b {
            out[i * b + j] = col[i];
        }
    }
    Some(out)
}

/// The quadratic `Q(s) = s² I + s D + E` of a free chain in split form: per body the parts of
/// `D` and `E` that are the body's own, per joint the rigid transport `R_j` and the joint's
/// parts of `D` and `E` (all `b × b`, row-major, `b` coordinates per body).
#[derive(Clone, Debug)]
pub struct ChainQuadratic {
    b: usize,
    n: usize,
    /// Per body: its own parts of `D` and `E`.
    body_d: Vec<C64>,
    body_e: Vec<C64>,
    /// Per joint `j` (bodies `j`, `j + 1`): `R_j`, and the joint's parts of `D` and `E`.
    transport: Vec<C64>,
    joint_d: Vec<C64>,
    joint_e: Vec<C64>,
}

impl ChainQuadratic {
    /// A chain of `n` bodies of `b` coordinates each from its parts, row-major `b × b` blocks
    /// one after another: the transports `R_j` (`n − 1`), the bodies' own parts of `D` and
    /// `E` (`n` each) and the joints' parts of `D` and `E` (`n − 1` each).
    pub(crate) fn from_parts(
        b: usize,
        n: usize,
        transport: Vec<C64>,
        [body_d, body_e]: [Vec<C64>; 2],
        [joint_d, joint_e]: [Vec<C64>; 2],
    ) -> Self {
        let bb = b * b;
        assert!((1..=6).contains(&b) && n >= 1);
        assert!(body_d.len() == n * bb && body_e.len() == n * bb);
        assert!(transport.len() == (n - 1) * bb);
        assert!(joint_d.len() == (n - 1) * bb && joint_e.len() == (n - 1) * bb);
        Self {
            b,
            n,
            body_d,
            body_e,
            transport,
            joint_d,
            joint_e,
        }
    }

    /// `y = Q(s) x`, from the split form (the tests' reference).
    #[cfg(test)]
    fn mul(&self, s: C64, x: &[C64], y: &mut [C64]) {
        let b = self.b;
        let bb = b * b;
        let mut a: Small = [ZERO; 36];
        let mut delta = [ZERO; 6];
        let mut f = [ZERO; 6];
        y.fill(ZERO);
        for j in 0..self.n {
            self.body_at(j, s, &mut a);
            mul_add_vec(b, &a, &x[j * b..][..b], &mut y[j * b..][..b]);
        }
        for j in 0..self.n - 1 {
            let r = &self.transport[j * bb..][..bb];
            // δ = x_{j+1} − R x_j; f = Z δ; y_{j+1} += f, y_j −= Rᴴ f
            delta[..b].copy_from_slice(&x[(j + 1) * b..][..b]);
            for i in 0..b {
                delta[i] -= (0..b).map(|k| r[i * b + k] * x[j * b + k]).sum::<C64>();
            }
            self.joint_at(j, s, &mut a);
            f.fill(ZERO);
            mul_add_vec(b, &a, &delta, &mut f);
            for i in 0..b {
                y[(j + 1) * b + i] += f[i];
                y[j * b + i] -= (0..b).map(|k| r[k * b + i].conj() * f[k]).sum::<C64>();
            }
        }
    }

    /// Body `j`'s part of `Q(s)`: `s² I + s D_j + E_j`.
    fn body_at(&self, j: usize, s: C64, out: &mut [C64]) {
        let bb = self.b * self.b;
        let (d, e) = (&self.body_d[j * bb..][..bb], &self.body_e[j * bb..][..bb]);
        for k in 0..bb {
            out[k] = e[k] + s * d[k];
        }
        for i in 0..self.b {
            out[i * self.b + i] += s * s;
        }
    }

    /// Joint `j`'s part of `Q(s)`: `s D + E`.
    fn joint_at(&self, j: usize, s: C64, out: &mut [C64]) {
        let bb = self.b * self.b;
        let (d, e) = (&self.joint_d[j * bb..][..bb], &self.joint_e[j * bb..][..bb]);
        for k in 0..bb {
            out[k] = e[k] + s * d[k];
        }
    }
}

/// The factorization of `Q(s)` of a [`ChainQuadratic`] by elimination from the tip (see the
/// module documentation).
#[derive(Clone, Debug)]
pub struct ChainLu {
    b: usize,
    n: usize,
    /// Per joint `j`: `F_j⁻¹` (`F_j = A_{j+1} + Z_j`), `R_jᴴ Z_j F_j⁻¹` and `F_j⁻¹ Z_j R_j`.
    f_inv: Vec<C64>,
    up: Vec<C64>,
    down: Vec<C64>,
    /// LU of the base's dynamic stiffness `A_0`.
    base: Small,
    base_piv: [usize; 6],
}

impl ChainLu {
    /// Factorizes `Q(s)` of `q`. `None` where a pivot block is exactly singular (or not
    /// finite).
    pub fn new(q: &ChainQuadratic, s: C64) -> Option<Self> {
        let (b, n) = (q.b, q.n);
        let bb = b * b;
        let mut out = Self {
            b,
            n,
            f_inv: vec![ZERO; (n - 1) * bb],
            up: vec![ZERO; (n - 1) * bb],
            down: vec![ZERO; (n - 1) * bb],
            base: [ZERO; 36],
            base_piv: [0; 6],
        };
        out.refactor(q, s).then_some(out)
    }

    /// Factorizes `Q(s)` of `q` (the chain this factorization was made for) in place,
    /// reusing the storage. False where a pivot block is exactly singular (or not finite).
    pub fn refactor(&mut self, q: &ChainQuadratic, s: C64) -> bool {
        assert!(q.b == self.b && q.n == self.n);
        // the block size a constant of each instance, so that the small products unroll
        match q.b {
            1 => self.refactor_with::<1>(q, s),
            2 => self.refactor_with::<2>(q, s),
            3 => self.refactor_with::<3>(q, s),
            4 => self.refactor_with::<4>(q, s),
            5 => self.refactor_with::<5>(q, s),
            _ => self.refactor_with::<6>(q, s),
        }
    }

    /// [`ChainLu::refactor`] for blocks of `B` coordinates.
    fn refactor_with<const B: usize>(&mut self, q: &ChainQuadratic, s: C64) -> bool {
        let (b, n) = (B, q.n);
        let bb = b * b;
        let out = self;
        let mut a: Small = [ZERO; 36];
        let mut z: Small = [ZERO; 36];
        let mut f: Small = [ZERO; 36];
        let mut w: Small = [ZERO; 36];
        let mut t: Small = [ZERO; 36];
        q.body_at(n - 1, s, &mut a);
        for j in (0..n - 1).rev() {
            // `a` is the dynamic stiffness of the sub-chain from body j + 1, seen there
            let r = &q.transport[j * bb..][..bb];
            q.joint_at(j, s, &mut z);
            for k in 0..bb {
                f[k] = a[k] + z[k];
            }
            let Some(fi) = inverse(b, &f) else {
                return false;
            };
            // the sub-chain and the joint in series: S = Z F⁻¹ A, without Z − Z F⁻¹ Z
            mul(b, &fi, &a, &mut w);
            mul(b, &z, &w, &mut t);
            // A_j = N_j + Rᴴ S R
            mul(b, &t, r, &mut w);
            q.body_at(j, s, &mut a);
            mul_h(b, r, &w, &mut t);
            for k in 0..bb {
                a[k] += t[k];
            }
            // Rᴴ Z F⁻¹ and F⁻¹ Z R for the solves
            mul(b, &z, &fi, &mut w);
            mul_h(b, r, &w, &mut out.up[j * bb..][..bb]);
            mul(b, &z, r, &mut w);
            mul(b, &fi, &w, &mut out.down[j * bb..][..bb]);
            out.f_inv[j * bb..][..bb].copy_from_slice(&fi[..bb]);
        }
        out.base = a;
        match lu(b, &mut out.base[..bb]) {
            Some(piv) => {
                out.base_piv = piv;
                true
            }
            None => false,
        }
    }

    /// Solves `Q(s) x = y` in place: the right-hand side gathered from the tip to the base,
    /// the base solved, the bodies found from the base to the tip.
    pub fn solve_in_place(&self, y: &mut [C64]) {
        match self.b {
            1 => self.solve_with::<1>(y),
            2 => self.solve_with::<2>(y),
            3 => self.solve_with::<3>(y),
            4 => self.solve_with::<4>(y),
            5 => self.solve_with::<5>(y),
            _ => self.solve_with::<6>(y),
        }
    }

    /// [`ChainLu::solve_in_place`] for blocks of `B` coordinates.
    fn solve_with<const B: usize>(&self, y: &mut [C64]) {
        let (b, n) = (B, self.n);
        let bb = b * b;
        assert_eq!(y.len(), n * b);
        for j in (0..n - 1).rev() {
            let (head, tail) = y.split_at_mut((j + 1) * b);
            mul_add_vec(b, &self.up[j * bb..][..bb], &tail[..b], &mut head[j * b..]);
        }
        lu_solve(b, &self.base, &self.base_piv, &mut y[..b]);
        let mut next = [ZERO; 6];
        for j in 0..n - 1 {
            next.fill(ZERO);
            mul_add_vec(
                b,
                &self.f_inv[j * bb..][..bb],
                &y[(j + 1) * b..][..b],
                &mut next,
            );
            mul_add_vec(b, &self.down[j * bb..][..bb], &y[j * b..][..b], &mut next);
            y[(j + 1) * b..][..b].copy_from_slice(&next[..b]);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::{ChainLu, ChainQuadratic, C64, ZERO};
    use rand::{Rng, SeedableRng};

    fn random(r: &mut impl Rng, b: usize, scale: f64) -> [C64; 36] {
        let mut out = [ZERO; 36];
        for v in out.iter_mut().take(b * b) {
            *v = C64::new(r.gen_range(-1.0..1.0), r.gen_range(-1.0..1.0)) * scale;
        }
        out
    }

    #[test]
    fn chain_solve_inverts_the_split_quadratic() {
        let mut r = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        for (b, n) in [(1, 1), (1, 9), (2, 2), (2, 30), (4, 12)] {
            let body: Vec<_> = (0..n)
                .map(|_| (random(&mut r, b, 0.3), random(&mut r, b, 0.1)))
                .collect();
            let joint: Vec<_> = (0..n)
                .map(|_| {
                    let mut t = random(&mut r, b, 0.2);
                    for i in 0..b {
                        t[i * b + i] += C64::new(1.0, 0.0);
                    }
                    (t, random(&mut r, b, 0.5), random(&mut r, b, 50.0))
                })
                .collect();
            let flat = |v: Vec<[C64; 36]>| -> Vec<C64> {
                v.iter().flat_map(|m| m[..b * b].iter().copied()).collect()
            };
            let q = ChainQuadratic::from_parts(
                b,
                n,
                flat(joint[..n - 1].iter().map(|j| j.0).collect()),
                [
                    flat(body.iter().map(|p| p.0).collect()),
                    flat(body.iter().map(|p| p.1).collect()),
                ],
                [
                    flat(joint[..n - 1].iter().map(|j| j.1).collect()),
                    flat(joint[..n - 1].iter().map(|j| j.2).collect()),
                ],
            );
            let x: Vec<C64> = (0..n * b)
                .map(|i| C64::new(1.0 + i as f64, -0.5 * i as f64))
                .collect();
            let xmax = x.iter().map(|v| v.norm()).fold(0.0, f64::max);
            let mut lu = ChainLu::new(&q, C64::new(0.3, 1.7)).expect("regular");
            // a new factorization, and one in the same storage at another shift
            for s in [C64::new(0.3, 1.7), C64::new(-0.8, 0.4)] {
                assert!(lu.refactor(&q, s), "b {b} n {n}: singular at {s}");
                let mut y = vec![ZERO; n * b];
                q.mul(s, &x, &mut y);
                lu.solve_in_place(&mut y);
                let err = x
                    .iter()
                    .zip(&y)
                    .map(|(a, c)| (a - c).norm())
                    .fold(0.0, f64::max);
                assert!(err <= 1e-9 * xmax, "b {b} n {n} s {s}: {err}");
            }
        }
    }
}
