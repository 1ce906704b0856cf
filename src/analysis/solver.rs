//! The mode solver: a linear model split once into lateral, axial and torsional sub-problems
//! (or one general problem where they couple), each solved at any speed ([`ModeSolver`]) by a
//! dense eigen-solve, by continuation from the previous speed of a sweep ([`Sweep`]) or, for
//! the modes of a [`ModeSelection`], by shift-invert Krylov–Schur iteration; eigenpairs
//! classified into [`Mode`]s, single eigenpairs refined; [`modes`] and its variants.

use super::assembly::{coord, LinearError, LinearModel, Part};
use super::corotating::{
    complex_to_real, corotating, counter_rotating, isotropic_entries, real_to_complex,
    split_degenerate,
};
use super::modes::{whirl_speed, Direction, Family, Mode, ModeKind, ModeSet, RigidCounts};
use super::selection::ModeSelection;
use super::shift_invert::{null_combinations, orthonormalize, Deflation, ShiftInvert};
use super::sparse::{Entries, EntryPairs, SparseModel};
use crate::model::system::System;
use crate::numerics::chain::ChainQuadratic;
use crate::numerics::linalg::Band;
use nalgebra::DMatrix;
use num_complex::Complex64 as C64;
use std::sync::OnceLock;

/// Whirl speeds and modes of an axisymmetric system at spin speed `omega`.
///
/// The linearized system splits into lateral (`X, Y, φx, φy`), axial (`Z`) and torsional (`ψ`)
/// sub-problems (checked). Where the lateral matrices are isotropic (each commutes with the
/// quarter turn `(X, Y) → (−Y, X)`, `(φx, φy) → (−φy, φx)` applied to every body: axisymmetric
/// bodies and an axisymmetric element layout, checked), the lateral problem is solved in the
/// complex coordinates `z = (X + iY)/√2`, `φ = (φy − iφx)/√2` of each body: half the dimension
/// of the real lateral problem, every circular whirl once, `λ = Im s − i Re s` and `Re λ > 0` for
/// forward whirl. Otherwise the real lateral problem is solved: its eigenvalues come in
/// conjugate pairs, the two members being one circular whirl seen in `z` and in its conjugate,
/// and keeping the member whose eigenvector lives in the co-rotating components gives the same
/// spectrum (tested). At standstill the lateral problem is that of one plane (`X, φy`), whose
/// spectrum is the complex one. Axial and torsional modes keep `Re λ ≥ 0`.
pub fn modes(sys: &System, omega: f64) -> Result<ModeSet, LinearError> {
    let lm = LinearModel::new(sys, omega)?;
    modes_of(sys, &lm, omega)
}

/// As [`modes`], for given matrices.
pub fn modes_of(sys: &System, lm: &LinearModel, omega: f64) -> Result<ModeSet, LinearError> {
    ModeSolver::new(sys, lm, LateralPath::Auto).solve(omega, 1.0, None)
}

/// As [`modes_of`], with the lateral problem always in the real formulation (conjugate images
/// dropped), even where the complex coordinates apply; it must give the same modes (tested).
pub fn modes_real_lateral(
    sys: &System,
    lm: &LinearModel,
    omega: f64,
) -> Result<ModeSet, LinearError> {
    ModeSolver::new(sys, lm, LateralPath::Real).solve(omega, 1.0, None)
}

/// As [`modes_of`], always in the general real formulation on all coordinates (the one used
/// when lateral, axial and torsional motions are coupled); for decoupled systems at non-zero
/// speed it must give the same modes as the block formulation (tested).
pub fn modes_general(sys: &System, lm: &LinearModel, omega: f64) -> Result<ModeSet, LinearError> {
    ModeSolver::new(sys, lm, LateralPath::General).solve(omega, 1.0, None)
}

/// How [`ModeSolver`] formulates the lateral motion.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LateralPath {
    /// Complex coordinates where the lateral matrices are isotropic, the real lateral problem
    /// otherwise; the general formulation when the motions are coupled.
    Auto,
    /// The real lateral problem even where the complex coordinates apply.
    Real,
    /// The general real formulation on all coordinates.
    General,
}

/// The coordinates of one eigen-problem block: one family, or all coordinates together (the
/// general formulation of coupled systems).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Coords {
    One(Family),
    All,
}

/// At which speeds a block is solved.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Use {
    Rest,
    Spinning,
    Always,
}

/// One sub-problem `(s² M + s (C + r G) + K + r K_c) u = 0` in its own coordinates: real
/// model coordinates `idx`, or (`complex`) the co-rotating complex coordinates of the lateral
/// coordinates `idx`, two per body. The matrices are kept mass-normalized,
/// `M^{-1/2} (·) M^{-1/2}` (`M` is diagonal), so that translations and tilts, whose stiffnesses
/// differ by the squares of the lever arms, come out alike in size: this balancing keeps the
/// rounding error of the eigenvalues at `ε` times the largest frequency squared instead of the
/// largest entry of `M⁻¹K`.
#[derive(Debug)]
pub(super) struct Block {
    /// Which coordinates.
    pub(super) family: Coords,
    pub(super) idx: Vec<usize>,
    pub(super) complex: bool,
    pub(super) when: Use,
    /// Square roots of the diagonal of the mass matrix.
    pub(super) sqrt_m: Vec<f64>,
    /// Velocity scale of the state `[M^{1/2} u, M^{1/2} u̇ / w0]`: the square root of the
    /// largest entry of the normalized stiffness, rad/s.
    pub(super) w0: f64,
    pub(super) c: Band,
    pub(super) g: Band,
    pub(super) k: Band,
    pub(super) kc: Band,
    /// Lower and upper bandwidths of the block's matrices.
    pub(super) band: (usize, usize),
    /// Rigid-body motions of the block: an orthonormal basis of the (mass-normalized)
    /// displacements that both `K` and `K_c` annihilate, found among the rigid translations and
    /// rotations of the whole system ([`Block::with_rigid_motion`]); empty for a block held in
    /// place, and for the general formulation.
    pub(super) rigid: Vec<Vec<C64>>,
    /// The block's matrices split into parts per body and per joint, for a free chain
    /// ([`Block::split_chain`]): what the selected-mode iteration solves with.
    pub(super) chain: OnceLock<Option<ChainSplit>>,
    /// The body of each block coordinate (for [`Block::split_chain`]).
    pub(super) bodies: Vec<usize>,
    /// The modes, for a block whose matrices do not depend on the speed (`G = K_c = 0`).
    pub(super) cache: Option<OnceLock<Result<BlockModes, LinearError>>>,
    /// The selected modes of such a block (for the selection of its [`ModeSolver`]).
    pub(super) selected_cache: Option<OnceLock<Result<BlockModes, LinearError>>>,
}

#[derive(Clone, Debug)]
pub(super) struct BlockModes {
    modes: Vec<Mode>,
    /// Zero (rigid-body) eigenvalues by family (lateral ones as in the complex formulation).
    zeros: RigidCounts,
}

/// Eigenvalues, mass-normalized displacements and the magnitude below which an eigenvalue of
/// a partial set counts as a rigid-body zero ([`Block::selected_pairs`]).
type SelectedPairs = (Vec<C64>, Vec<Vec<C64>>, f64);

/// The eigenpairs of the complex lateral sub-problem carried from one speed of a sweep to the
/// next by [`ModeSolver::sweep_at`].
#[derive(Clone, Debug, Default)]
pub struct Sweep {
    /// Speed factor of the last solve.
    pub(super) r: f64,
    /// Non-zero eigenvalues, mass-normalized displacements and the rates of change of the
    /// eigenvalues with the speed factor.
    pub(super) pairs: Vec<(C64, Vec<C64>, C64)>,
    /// Zero (rigid-body) eigenvalues.
    pub(super) zeros: usize,
    /// Displacements of the zero eigenvalues' eigenvectors at the last dense solve: where an
    /// eigenvalue counted among them grows away from zero along the sweep, the start of its
    /// refinement.
    pub(super) zero_vecs: Vec<Vec<C64>>,
    /// Speeds solved by continuation.
    pub continued: usize,
    /// Speeds solved by a dense eigen-solve.
    pub dense: usize,
}

/// The sub-problems of one linear model, split once and solved at any speed: the speed enters
/// through a factor `r` on `G` and `K_c` (as in [`LinearModel::at_speed`]), so a Campbell
/// diagram prepares its blocks once. Sub-problems that do not depend on the speed (axial and
/// torsional motion with rotating damping) are solved once and reused.
#[derive(Debug)]
pub struct ModeSolver {
    n: usize,
    path: LateralPath,
    sp: SparseModel,
    blocks: Vec<Block>,
    /// Positions of the non-zero entries of `K`, `K_c`, `C` or `G` that couple lateral, axial
    /// and torsional coordinates.
    cross: Vec<(usize, usize)>,
    /// `(K, K_c)` and `(C, G)` entry pairs, all and the coupling ones (for
    /// [`ModeSolver::coupling`]).
    pairs: [(EntryPairs, EntryPairs); 2],
    /// Which modes.
    selection: ModeSelection,
    /// Whether `(C, K)` and `(G, K_c)` couple the lateral planes: then the standstill plane
    /// block does not hold the lateral problem, and the whole lateral block is solved.
    planes_coupled: [bool; 2],
    /// Threads one speed's selected modes may use ([`ModeSolver::with_threads`]).
    threads: usize,
}

impl Block {
    fn new(sp: &SparseModel, family: Coords, idx: Vec<usize>, complex: bool, when: Use) -> Self {
        // local index of each model coordinate in the block
        let mut local = vec![usize::MAX; sp.n_dof()];
        for (l, &i) in idx.iter().enumerate() {
            local[i] = l;
        }
        let sqrt_m: Vec<f64> = if complex {
            idx.iter().step_by(2).map(|&i| sp.m[i].sqrt()).collect()
        } else {
            idx.iter().map(|&i| sp.m[i].sqrt()).collect()
        };
        let nb = sqrt_m.len();
        // the block's entries of one matrix (co-rotating complex ones: `Eᴴ A E`, as
        // `to_complex`), mass-normalized
        let conv = |part: Part| -> Vec<((usize, usize), C64)> {
            // block coordinates keep the order of the model's, so the entries stay sorted
            let local = &local;
            let real = Entries::from_sorted(
                idx.len(),
                idx.iter().map(|&i| sp.part(part).row(i).len()).sum(),
                idx.iter().enumerate().flat_map(|(l, &i)| {
                    sp.part(part)
                        .row(i)
                        .iter()
                        .filter(move |(j, _)| local[*j] != usize::MAX)
                        .map(move |&(j, v)| ((l, local[j]), v))
                }),
            );
            let mut out = Vec::new();
            if complex {
                // real lateral row `l` belongs to complex coordinate 2 (l / 4) + (l % 4) / 2:
                // complex row `p` gathers real rows `corotating(p)`
                let of = |l: usize| 2 * (l / 4) + (l % 4) / 2;
                let mut cols = Vec::new();
                for pp in 0..nb {
                    cols.clear();
                    for (i, _) in corotating(pp) {
                        cols.extend(real.row(i).iter().map(|&(j, _)| of(j)));
                    }
                    cols.sort_unstable();
                    cols.dedup();
                    for &qq in &cols {
                        let mut z = C64::new(0.0, 0.0);
                        for (i, ei) in corotating(pp) {
                            for (j, ej) in corotating(qq) {
                                z += ei.conj() * real.get(i, j) * ej;
                            }
                        }
                        if z != C64::new(0.0, 0.0) {
                            out.push(((pp, qq), z / (sqrt_m[pp] * sqrt_m[qq])));
                        }
                    }
                }
            } else {
                for ((i, j), v) in real.iter() {
                    out.push(((i, j), C64::new(v, 0.0) / (sqrt_m[i] * sqrt_m[j])));
                }
            }
            out
        };
        let parts = [conv(Part::C), conv(Part::G), conv(Part::K), conv(Part::Kc)];
        let (mut kl, mut ku) = (0, 0);
        for ((i, j), _) in parts.iter().flatten() {
            kl = kl.max(i.saturating_sub(*j));
            ku = ku.max(j.saturating_sub(*i));
        }
        let band = |p: &[((usize, usize), C64)]| Band::from_entries(nb, kl, ku, p.iter().copied());
        let kmax = parts[2]
            .iter()
            .chain(&parts[3])
            .fold(0.0, |a: f64, (_, z)| a.max(z.norm()));
        let w0 = if kmax > 0.0 { kmax.sqrt() } else { 1.0 };
        let fixed = parts[1].is_empty() && parts[3].is_empty();
        Self {
            family,
            idx,
            complex,
            when,
            sqrt_m,
            w0,
            c: band(&parts[0]),
            g: band(&parts[1]),
            k: band(&parts[2]),
            kc: band(&parts[3]),
            band: (kl, ku),
            rigid: Vec::new(),
            chain: OnceLock::new(),
            bodies: Vec::new(),
            cache: fixed.then(OnceLock::new),
            selected_cache: fixed.then(OnceLock::new),
        }
    }

    /// The block with its rigid-body motions found: of the rigid motions of the whole system
    /// (a translation along each coordinate direction the block holds, a rotation about each
    /// lateral axis: translations growing with the axial positions `axial_m` of the bodies
    /// together with equal tilts), the combinations that both `K` and `K_c` annihilate to
    /// rounding (`1e-10` of their largest entry): those of a free system, none of one held
    /// in place. Their eigenvalues are exactly zero at every speed, and the selected-mode
    /// iteration removes them exactly ([`Deflation`]).
    fn with_rigid_motion(mut self, axial_m: &[f64]) -> Self {
        let nb = self.sqrt_m.len();
        // (body, kind) of each block coordinate; kinds 0, 1 translate laterally, 2 axially,
        // 3, 4 tilt, 5 twist (a complex block: the co-rotating `z` as 0, `φ` as 3)
        let of: Vec<(usize, usize)> = (0..nb)
            .map(|l| {
                if self.complex {
                    (self.idx[4 * (l / 2)] / 6, if l % 2 == 0 { 0 } else { 3 })
                } else {
                    (self.idx[l] / 6, self.idx[l] % 6)
                }
            })
            .collect();
        let mut kinds: Vec<usize> = of.iter().map(|&(_, k)| k).collect();
        kinds.sort_unstable();
        kinds.dedup();
        let mut found: Vec<Vec<C64>> = Vec::new();
        for &k in &kinds {
            let along = |f: &dyn Fn(usize) -> f64| -> Vec<C64> {
                (0..nb)
                    .map(|l| {
                        let (b, kl) = of[l];
                        let v = if kl == k { f(b) } else { 0.0 };
                        C64::new(v * self.sqrt_m[l], 0.0)
                    })
                    .collect()
            };
            found.push(along(&|_| 1.0));
            if k < 2 {
                found.push(along(&|b| axial_m.get(b).copied().unwrap_or(0.0)));
            }
        }
        // orthonormal, without those the others span (all bodies at one axial position)
        let mut candidates: Vec<Vec<C64>> = Vec::new();
        for v in found {
            candidates.push(v);
            if !orthonormalize(&mut candidates) {
                candidates.pop();
            }
        }
        // [K w; K_c w] of each candidate, and the combinations it vanishes on
        let q = candidates.len();
        let mut r = DMatrix::<C64>::zeros(2 * nb, q);
        let mut y = vec![C64::new(0.0, 0.0); nb];
        for (j, w) in candidates.iter().enumerate() {
            for (half, a) in [&self.k, &self.kc].into_iter().enumerate() {
                a.mul(w, &mut y);
                for i in 0..nb {
                    r[(half * nb + i, j)] = y[i];
                }
            }
        }
        let scale = self.k.amax().max(self.kc.amax());
        self.rigid = null_combinations(&r, &candidates, 1e-10 * scale);
        let bodies: Vec<usize> = of.iter().map(|&(b, _)| b).collect();
        self.bodies = bodies;
        self
    }

    /// The block's split form ([`Block::split_chain`]), found on first use.
    pub(super) fn chain(&self) -> Option<&ChainSplit> {
        self.chain.get_or_init(|| self.split_chain()).as_ref()
    }

    /// The block's `C`, `G`, `K` and `K_c` split into a part per body and a part per joint,
    /// where the block is a free chain: its coordinates grouped by body in the bodies' order,
    /// `b` per body, as many rigid-body motions as that (so that they fix the rigid transport
    /// `R_j = W_{j+1} W_j⁻¹` between neighbours, `W_j` the rigid motions' coordinates at body
    /// `j`), and matrices that couple neighbours only, through joints that do not resist a
    /// rigid motion of the two: the block `(j + 1, j)` of a matrix is `−Z_j R_j`, the block
    /// `(j, j + 1)` then `−R_jᴴ Z_j`, and what the diagonal block holds beyond `Z_{j−1}` and
    /// `R_jᴴ Z_j R_j` is the body's own part (set to zero below `1e-10` of the matrix's
    /// largest entry, the bound below which [`Block::with_rigid_motion`] counts a stiffness
    /// as none). `None` for any other block. See [`crate::numerics::chain`].
    fn split_chain(&self) -> Option<ChainSplit> {
        let bodies = &self.bodies;
        let nb = self.sqrt_m.len();
        let b = self.rigid.len();
        if b == 0 || b > 6 || nb % b != 0 || nb / b < 2 {
            return None;
        }
        let n = nb / b;
        if bodies.iter().enumerate().any(|(l, &body)| body != l / b) {
            return None;
        }
        use crate::numerics::chain::{inverse, mul, mul_h, Small};
        let zero = C64::new(0.0, 0.0);
        let bb = b * b;
        // rigid transports between neighbours
        let w = |j: usize| -> Small {
            std::array::from_fn(|e| {
                if e < bb {
                    self.rigid[e % b][j * b + e / b]
                } else {
                    zero
                }
            })
        };
        let mut transport: Vec<Small> = Vec::with_capacity(n - 1);
        let mut transport_inv: Vec<Small> = Vec::with_capacity(n - 1);
        let mut w_inv = inverse(b, &w(0))?;
        for j in 0..n - 1 {
            let next = w(j + 1);
            let mut r = [zero; 36];
            mul(b, &next, &w_inv, &mut r);
            transport_inv.push(inverse(b, &r)?);
            transport.push(r);
            w_inv = inverse(b, &next)?;
        }
        let mut body = Vec::with_capacity(4);
        let mut joint = Vec::with_capacity(4);
        let (mut t, mut u) = ([zero; 36], [zero; 36]);
        for a in [&self.c, &self.g, &self.k, &self.kc] {
            let scale = a.amax();
            let tol2 = (1e-10 * scale).powi(2);
            // nothing beyond the neighbours
            for i in 0..nb {
                let (j0, row) = a.row(i);
                let far = row
                    .iter()
                    .enumerate()
                    .any(|(c, v)| (i / b).abs_diff((j0 + c) / b) > 1 && v.norm_sqr() > tol2);
                if far {
                    return None;
                }
            }
            let at = |bi: usize, bj: usize| -> Small {
                std::array::from_fn(|e| {
                    if e < bb {
                        a.get(bi * b + e / b, bj * b + e % b)
                    } else {
                        zero
                    }
                })
            };
            let mut zs: Vec<Small> = Vec::with_capacity(n - 1);
            for j in 0..n - 1 {
                // Z = −L R⁻¹, and the upper block must be −Rᴴ Z
                let mut z = [zero; 36];
                mul(b, &at(j + 1, j), &transport_inv[j], &mut z);
                z.iter_mut().for_each(|v| *v = -*v);
                mul_h(b, &transport[j], &z, &mut t);
                let upper = at(j, j + 1);
                if (0..bb).any(|e| (upper[e] + t[e]).norm_sqr() > tol2) {
                    return None;
                }
                zs.push(z);
            }
            let mut own: Vec<C64> = Vec::with_capacity(n * bb);
            for j in 0..n {
                let mut p = at(j, j);
                if j > 0 {
                    (0..bb).for_each(|e| p[e] -= zs[j - 1][e]);
                }
                if j + 1 < n {
                    mul(b, &zs[j], &transport[j], &mut t);
                    mul_h(b, &transport[j], &t, &mut u);
                    (0..bb).for_each(|e| p[e] -= u[e]);
                }
                p.iter_mut()
                    .filter(|v| v.norm_sqr() <= tol2)
                    .for_each(|v| *v = zero);
                own.extend_from_slice(&p[..bb]);
            }
            body.push(own);
            joint.push(zs.iter().flat_map(|z| z[..bb].iter().copied()).collect());
        }
        Some(ChainSplit {
            b,
            n,
            transport: transport
                .iter()
                .flat_map(|r| r[..bb].iter().copied())
                .collect(),
            body,
            joint,
        })
    }

    /// `(C + r G, K + r K_c)` as dense matrices (for a dense eigen-solve).
    fn damping_stiffness(&self, r: f64) -> (DMatrix<C64>, DMatrix<C64>) {
        let n = self.sqrt_m.len();
        (
            DMatrix::from_fn(n, n, |i, j| self.c.get(i, j) + self.g.get(i, j) * r),
            DMatrix::from_fn(n, n, |i, j| self.k.get(i, j) + self.kc.get(i, j) * r),
        )
    }

    /// Masses of the block's real coordinates (the lateral ones for a complex block).
    fn real_masses(&self, m: &[f64]) -> Vec<f64> {
        self.idx.iter().map(|&i| m[i]).collect()
    }

    /// The modes at speed factor `r` by a dense eigen-solve (once, for a speed-independent
    /// block).
    fn modes(&self, m: &[f64], n: usize, omega: f64, r: f64) -> Result<BlockModes, LinearError> {
        let solve = || {
            let (eig, vecs) = self.dense_pairs(r)?;
            Ok(self.classify(m, n, omega, eig, vecs, None))
        };
        match &self.cache {
            Some(cell) => cell.get_or_init(solve).clone(),
            None => solve(),
        }
    }

    /// All eigenpairs of the balanced state matrix `[[0, w0 I], [−E/w0, −D]]` of
    /// `x = [M^{1/2} u, M^{1/2} u̇ / w0]` by a dense eigen-solve: the eigenvalues and the
    /// (mass-normalized) displacement parts of the eigenvectors.
    pub(super) fn dense_pairs(&self, r: f64) -> Result<(Vec<C64>, Vec<Vec<C64>>), LinearError> {
        let (d, e) = self.damping_stiffness(r);
        let nb = self.sqrt_m.len();
        let w0 = self.w0;
        let mut a = DMatrix::<C64>::zeros(2 * nb, 2 * nb);
        for i in 0..nb {
            a[(i, nb + i)] = C64::new(w0, 0.0);
            for j in 0..nb {
                a[(nb + i, j)] = -e[(i, j)] / w0;
                a[(nb + i, nb + j)] = -d[(i, j)];
            }
        }
        let (eig, vecs) = if self.complex {
            crate::numerics::linalg::complex_eigen(&a).ok_or(LinearError::NoConvergence)?
        } else {
            crate::numerics::linalg::real_eigen(&a.map(|z| z.re))
                .ok_or(LinearError::NoConvergence)?
        };
        Ok((
            eig,
            vecs.into_iter()
                .map(|mut v| {
                    v.truncate(nb);
                    v
                })
                .collect(),
        ))
    }

    /// The modes of `sel` at speed factor `r`, as far as `limit` from its centre (see
    /// [`Block::selected_pairs`]); a speed-independent block solved once in a sweep.
    fn selected_modes(
        &self,
        m: &[f64],
        n: usize,
        omega: f64,
        r: f64,
        (sel, limit, sweep, threads): (ModeSelection, f64, bool, usize),
    ) -> Result<BlockModes, LinearError> {
        let solve = |limit| {
            let (eig, vecs, zero_below) = self.selected_pairs(r, sel, limit, threads)?;
            Ok(self.classify(m, n, omega, eig, vecs, Some(zero_below)))
        };
        // a speed-independent block is solved whole, once, for a diagram (a limited solve
        // would depend on the speed's other blocks, and a cached one on the order the speeds
        // are solved in); at a single speed it is solved as far as the limit, uncached, so
        // that the result depends on the speed alone
        match &self.selected_cache {
            Some(cell) if sweep || limit == f64::INFINITY => {
                cell.get_or_init(|| solve(f64::INFINITY)).clone()
            }
            _ => solve(limit),
        }
    }

    /// The eigenvalues of the block's state matrix that `sel` asks for: a real block gives each
    /// mode twice (its conjugate), a complex one once.
    fn wanted_count(&self, sel: ModeSelection) -> usize {
        let dim = 2 * self.sqrt_m.len();
        let k = sel.count().unwrap_or(dim);
        if self.complex {
            k
        } else {
            2 * k
        }
    }

    /// Whether [`Block::selected_pairs`] solves this block densely for `sel`.
    fn dense_sized(&self, sel: ModeSelection) -> bool {
        2 * self.sqrt_m.len() <= 4 * (self.wanted_count(sel) + 24)
    }

    /// Whether a sweep finds the modes of `sel` of this block among all its eigenpairs
    /// continued from the previous speed, as for every mode ([`Block::continued_pairs`]),
    /// instead of solving each speed afresh: for the speed-dependent complex lateral block where
    /// the selection asks for a large share of its eigenvalues (a tenth or more), or where the
    /// block would be solved densely anyway. Continuing the whole spectrum costs `O(n ·
    /// bandwidth²)` per pair and step; the Krylov–Schur iteration for `k` pairs costs the cube
    /// of its basis (about `2 k`) per restart in the projected Schur form, and the dense solve
    /// is `O(n³)` at every speed. Measured on
    /// a 56-body free chain (224 eigenvalues, 100 speeds, BENCHMARKS.md): the iteration for 28
    /// and more modes cost more than continuing all of them, and the dense solve (32 and more)
    /// six times as much.
    pub(super) fn continued_for(&self, sel: ModeSelection) -> bool {
        self.complex
            && self.cache.is_none()
            && self.when == Use::Spinning
            && (self.dense_sized(sel) || 2 * self.sqrt_m.len() <= 10 * self.wanted_count(sel))
    }

    /// The modes of `sel` at speed factor `r`, the next speed of the sweep `sw`: picked from all
    /// the block's eigenpairs continued from the previous speed ([`Block::continued_for`]).
    fn continued_selected_modes(
        &self,
        m: &[f64],
        n: usize,
        omega: f64,
        r: f64,
        sel: ModeSelection,
        sw: &mut Sweep,
    ) -> Result<BlockModes, LinearError> {
        let (eig, vecs) = self.continued_pairs(r, sw)?;
        let (eig, vecs, zero_below) = self.picked(r, sel, &eig, &vecs);
        Ok(self.classify(m, n, omega, eig, vecs, Some(zero_below)))
    }

    /// The pairs of `sel` among all eigenpairs `eig`, `vecs` of the block at speed factor `r`
    /// (a dense solve's, or the continued ones): the wanted nearest the selection's centre,
    /// with the rigid-body zeros beside them (as [`Block::selected_pairs`] returns them).
    fn picked(&self, r: f64, sel: ModeSelection, eig: &[C64], vecs: &[Vec<C64>]) -> SelectedPairs {
        let p = self.pencil(r);
        let anorm = self.w0.max(p.dmax).max(p.emax / self.w0);
        let scale = eig.iter().map(|v| v.norm()).fold(0.0, f64::max).max(1.0);
        let keep = nearest(eig, sel.target(), self.wanted_count(sel), 1e-7 * anorm);
        let (mut e, mut v): (Vec<C64>, Vec<Vec<C64>>) =
            keep.iter().map(|&i| (eig[i], vecs[i].clone())).unzip();
        for (s, x) in eig
            .iter()
            .zip(vecs)
            .filter(|(s, _)| s.norm() < 1e-7 * scale)
        {
            e.push(*s);
            v.push(x.clone());
        }
        (e, v, 1e-7 * scale)
    }

    /// The eigenpairs of `sel` at speed factor `r`: those nearest the selection's centre (with
    /// the rigid-body zeros found beside them), by shift-invert Krylov–Schur iteration
    /// ([`crate::numerics::arnoldi`]) on `(A − σ)⁻¹` of the balanced state matrix, applied by
    /// band solves ([`ShiftInvert`]), each pair then refined ([`Block::refine_pair`]). The
    /// shift `σ` sits beside the centre (by `1e-4 |A|`, off the imaginary axis, so that it is
    /// no eigenvalue and the band solves stay well conditioned beside the rigid-body zeros).
    /// The found set is accepted when it provably holds the wanted pairs: the iteration finds
    /// the eigenvalues nearest `σ`, so every eigenvalue left out lies farther from `σ` than the
    /// farthest found, `R`; the wanted ones must lie within `R − |σ − c|` of the centre `c`;
    /// otherwise more are asked for. A block small enough is solved densely. Each speed starts
    /// from the same seeded vector: starting from the previous speed's eigenvectors was
    /// slower (measured, BENCHMARKS.md). A block with rigid-body motion has it removed
    /// exactly ([`Deflation`]), its zeros returned as exact zeros (an eigenvalue found below
    /// the rigid-body threshold is still counted with them), and the shift then sits at
    /// `1e-7 |A|` beside the centre; this is the fallback where the iteration without it
    /// does not converge (measured: on chains of 1000–3000 bodies the iteration at the usual
    /// shift is faster over a Campbell diagram). Modes farther than `limit` from the centre are not
    /// needed (the selection over all blocks already holds as many nearer ones): the found set
    /// is also accepted when it provably holds every eigenvalue within `limit`. Returns the
    /// eigenvalues, the mass-normalized
    /// displacements and the magnitude below which an eigenvalue is a rigid-body zero.
    fn selected_pairs(
        &self,
        r: f64,
        sel: ModeSelection,
        limit: f64,
        threads: usize,
    ) -> Result<SelectedPairs, LinearError> {
        if self.chain().is_some() {
            return self.selected_pairs_with(r, sel, limit, true, threads);
        }
        match self.selected_pairs_with(r, sel, limit, false, threads) {
            Err(LinearError::NoConvergence) if !self.rigid.is_empty() => {
                self.selected_pairs_with(r, sel, limit, true, threads)
            }
            found => found,
        }
    }

    /// [`Block::selected_pairs`], with the rigid-body motion removed (`deflate`) or not, on up
    /// to `threads` threads (the basis's orthogonalization, the refinements).
    fn selected_pairs_with(
        &self,
        r: f64,
        sel: ModeSelection,
        limit: f64,
        deflate: bool,
        threads: usize,
    ) -> Result<SelectedPairs, LinearError> {
        use crate::numerics::arnoldi::{eigs, shift_invert_eigenvalue, KrylovOptions};
        let nb = self.sqrt_m.len();
        let dim = 2 * nb;
        // a free chain, its rigid-body motion removed, is solved in split form: then no
        // eigenvalue but the removed zeros is a rigid-body one
        let p = if deflate {
            self.split_pencil(r)
        } else {
            self.pencil(r)
        };
        let anorm = self.w0.max(p.dmax).max(p.emax / self.w0);
        let want = self.wanted_count(sel);
        let c = sel.target();
        let zero_tol = if p.chain.is_some() { 0.0 } else { 1e-7 * anorm };
        let wanted = |eig: &[C64], zero_tol: f64| nearest(eig, c, want, zero_tol);
        if self.dense_sized(sel) {
            let (eig, vecs) = self.dense_pairs(r)?;
            return Ok(self.picked(r, sel, &eig, &vecs));
        }
        // with the rigid-body zeros removed exactly, the shift can sit at the low end of the
        // spectrum (a real shift keeps the order of the eigenvalues near the imaginary axis by
        // magnitude); its rounding, `ε |A|² / σ²` along the rigid-body motion, is then removed
        // with it
        let deflation = if deflate {
            Deflation::new(&self.rigid, &p)
        } else {
            None
        };
        let (sigma, zero_tol) = match &deflation {
            Some(_) => (c + C64::new(1e-7 * anorm, 0.0), zero_tol),
            None => (c + C64::new(1e-4 * anorm, 0.0), zero_tol),
        };
        let mut op = ShiftInvert::new(&p, self.w0, sigma).ok_or(LinearError::NoConvergence)?;
        let restricted = deflation.as_ref().map(|d| d.restricted(&mut op));
        let mut scratch = vec![C64::new(0.0, 0.0); dim];
        // 16 beyond the wanted: with the default basis (2 nev + 1) the wanted pairs of a long
        // chain converge without a restart, and the set usually passes the test below at once
        // (with 8, the crowded low speeds needed a second, larger iteration)
        // a block only asked for what lies within `limit` starts small: usually its nearest
        // eigenvalues already lie beyond it
        let mut nev = if limit.is_finite() {
            want.min(4)
        } else if p.chain.is_some() {
            // in split form, with the rigid-body motion removed, the low spectrum is resolved
            // and 4 beyond converge at the cost of one restart: measured cheaper than 16 at
            // 10 000 bodies, the same modes to 2e-12 rad/s
            want + 4
        } else {
            want + 16
        }
        .min(dim - 1);
        loop {
            // a few dozen restarts converge a well-separated set; more mean a cluster too
            // tight for this shift (the modes of a very long chain crowd at zero)
            let opts = KrylovOptions {
                max_restarts: 60,
                threads,
                ..KrylovOptions::new(nev)
            };
            let found = match &deflation {
                None => eigs(dim, |x, y| op.apply(x, y), &[], &opts),
                Some(d) => eigs(
                    dim,
                    |x, y| {
                        // the basis vectors lie in the complement but for the start and
                        // fresh directions: one pass; the result has the rigid-body parts
                        // of the solve's rounding, `ε |A|² / σ²` of it: two
                        scratch.copy_from_slice(x);
                        d.project(&mut scratch, 1);
                        op.apply(&scratch, y);
                        d.project(y, 2);
                    },
                    &[],
                    &opts,
                ),
            }
            .map_err(|_| LinearError::NoConvergence)?;
            let eig: Vec<C64> = found
                .values
                .iter()
                .map(|&mu| shift_invert_eigenvalue(sigma, mu))
                .collect();
            let reach = eig.iter().map(|s| (s - sigma).norm()).fold(0.0, f64::max);
            let keep = wanted(&eig, zero_tol);
            let sure = reach - (sigma - c).norm();
            let enough = keep.len() == want && keep.iter().all(|&i| (eig[i] - c).norm() < sure)
                || sure >= limit;
            if enough || nev == dim - 1 {
                let lifted: Vec<Vec<C64>> = keep
                    .iter()
                    .map(|&i| match (&deflation, &restricted) {
                        (Some(d), Some(t)) => {
                            d.lift(&mut op, t, found.values[i], &found.vectors[i])
                        }
                        _ => found.vectors[i].clone(),
                    })
                    .collect();
                // polished to the accuracy of the other paths (the band solves at a shift
                // beside the zeros lose digits to their conditioning): kept where the
                // refinement stays nearer this eigenvalue than any other found; each pair on
                // its own, so on the threads at hand
                let polish = |op: &mut _, (&i, lifted): &(&usize, &Vec<C64>)| {
                    let x1 = &lifted[..nb];
                    let gap = (0..eig.len())
                        .filter(|&j| j != i)
                        .map(|j| (eig[j] - eig[i]).norm())
                        .fold(f64::INFINITY, f64::min);
                    match self.refine_pair_reusing(&p, op, eig[i], x1) {
                        Some((t, y)) if (t - eig[i]).norm() < 0.5 * gap => (t, y),
                        _ => (eig[i], x1.to_vec()),
                    }
                };
                let pairs: Vec<(&usize, &Vec<C64>)> = keep.iter().zip(&lifted).collect();
                let (mut e, mut v): (Vec<C64>, Vec<Vec<C64>>) =
                    crate::numerics::par_map_with(threads, &pairs, || None, polish)
                        .into_iter()
                        .unzip();
                // the rigid-body zeros as found: only counted, and a refinement, whose
                // quotient does not settle beside a zero, ran out its iterations there
                for i in (0..eig.len()).filter(|&i| eig[i].norm() < zero_tol) {
                    e.push(eig[i]);
                    v.push(found.vectors[i][..nb].to_vec());
                }
                // removed exactly: the zeros of the rigid-body subspace, beside any eigenvalue
                // found below the threshold (which a dense solve counts among them too: its
                // rounding, `ε |A|² / |s|`, is a few per cent of it there)
                if let Some(d) = &deflation {
                    for x in &d.x {
                        e.push(C64::new(0.0, 0.0));
                        v.push(x[..nb].to_vec());
                    }
                }
                return Ok((e, v, zero_tol));
            }
            // a quarter more (at least 8): what was missing is usually a few pairs at the edge,
            // and the cost grows with the square of the basis; a limited start that did not
            // reach the limit grows faster, twice and 8 more, up to the full basis (the limit
            // usually holds a few of the block's modes: going to the full basis at once cost
            // a 10 000-body chain's torsional block seven times its four modes' iteration)
            nev = if nev < want {
                (2 * nev + 8).min(want + 16)
            } else {
                nev + 8.max(nev / 4)
            }
            .min(dim - 1);
        }
    }

    /// The modes of eigenpairs (eigenvalues `s` of `ẋ = A x`, mass-normalized displacements).
    fn classify(
        &self,
        m: &[f64],
        n: usize,
        omega: f64,
        eig: Vec<C64>,
        vecs: Vec<Vec<C64>>,
        zero_below: Option<f64>,
    ) -> BlockModes {
        let nb = self.sqrt_m.len();
        // displacement part of an eigenvector in model units
        let unscale =
            |x: Vec<C64>| -> Vec<C64> { (0..nb).map(|i| x[i] / self.sqrt_m[i]).collect() };
        let idx = &self.idx;
        let masses = self.real_masses(m);
        let kinds: Vec<usize> = idx.iter().map(|&i| i % 6).collect();
        let mut out = BlockModes {
            modes: Vec::new(),
            zeros: RigidCounts::default(),
        };
        let vecs: Vec<Vec<C64>> = vecs.into_iter().map(unscale).collect();
        let (eig, vecs) = if !self.complex
            && (self.family == Coords::One(Family::Lateral) && omega != 0.0
                || self.family == Coords::All)
        {
            split_degenerate(idx, &masses, eig, vecs, idx.len())
        } else {
            (eig, vecs)
        };
        // the rigid-body threshold is relative to the largest eigenvalue (of a partial set:
        // given, relative to the norm of the state matrix, or zero where the rigid-body motion
        // was removed exactly and its zeros are exact)
        let zero_below = zero_below
            .unwrap_or_else(|| 1e-7 * eig.iter().map(|v| v.norm()).fold(0.0, f64::max).max(1.0));
        let general = self.family == Coords::All;
        // the real lateral problem sees every circular whirl twice (in `z` and its conjugate)
        let real_pairs = !self.complex && (omega != 0.0 || general);
        for (s, u) in eig.into_iter().zip(vecs) {
            let v: Vec<C64> = if self.complex {
                complex_to_real(&u[..nb])
            } else {
                u[..nb].to_vec()
            };
            // family of this mode: the block's, or (general formulation) the dominant one
            let family = if let Coords::One(f) = self.family {
                f
            } else {
                let e = |k: &[usize]| -> f64 {
                    idx.iter()
                        .enumerate()
                        .filter(|(_, &c)| k.contains(&(c % 6)))
                        .map(|(j, _)| masses[j] * v[j].norm_sqr())
                        .sum()
                };
                let f = [e(&[0, 1, 3, 4]), e(&[2]), e(&[5])];
                let dominant = (0..3).max_by(|a, b| f[*a].total_cmp(&f[*b])).unwrap_or(0);
                [Family::Lateral, Family::Axial, Family::Torsional][dominant]
            };
            if s.norm() < zero_below || s == C64::new(0.0, 0.0) {
                match family {
                    Family::Lateral => out.zeros.lateral += 1,
                    Family::Axial => out.zeros.axial += 1,
                    Family::Torsional => out.zeros.torsional += 1,
                }
                continue;
            }
            let l = whirl_speed(s);
            let (kind, direction) = if family == Family::Lateral {
                let (mut tr, mut rot) = (0.0, 0.0);
                for (j, &c) in idx.iter().enumerate() {
                    let e = masses[j] * v[j].norm_sqr();
                    match c % 6 {
                        0 | 1 => tr += e,
                        3 | 4 => rot += e,
                        _ => {}
                    }
                }
                if real_pairs && counter_rotating(idx, n, &masses, &v) {
                    continue; // the conjugate image of a circular whirl
                }
                (
                    if tr >= rot {
                        ModeKind::Translational
                    } else {
                        ModeKind::Rotational
                    },
                    if l.re >= 0.0 {
                        Direction::Forward
                    } else {
                        Direction::Backward
                    },
                )
            } else {
                if l.re < 0.0 {
                    continue;
                }
                (
                    if family == Family::Axial {
                        ModeKind::Axial
                    } else {
                        ModeKind::Torsional
                    },
                    Direction::None,
                )
            };
            out.modes.push(Mode {
                frequency_rad_s: l.re,
                decay_rate_1_s: l.im,
                // a zero whirl speed (a neutral mode) neither grows nor decays
                damping_ratio: if l.norm() > 0.0 { l.im / l.norm() } else { 0.0 },
                kind,
                direction,
                relative_share: relative_share(&v, &masses, &kinds),
                shape: v,
            });
        }
        if real_pairs {
            out.zeros.lateral /= 2;
        }
        out
    }
}

/// Indices of the `want` eigenvalues of `eig` nearest `c`, nearest first, among those of
/// magnitude at least `zero_tol`.
fn nearest(eig: &[C64], c: C64, want: usize, zero_tol: f64) -> Vec<usize> {
    let mut idx: Vec<usize> = (0..eig.len())
        .filter(|&i| eig[i].norm() >= zero_tol)
        .collect();
    idx.sort_by(|&a, &b| (eig[a] - c).norm().total_cmp(&(eig[b] - c).norm()));
    idx.truncate(want);
    idx
}

/// A free chain block's `C`, `G`, `K` and `K_c` in parts per body and per joint
/// ([`Block::split_chain`]), `b × b` row-major each, one after another.
#[derive(Clone, Debug)]
pub(super) struct ChainSplit {
    b: usize,
    n: usize,
    /// Rigid transport from each body to the next.
    transport: Vec<C64>,
    /// Per matrix (`C`, `G`, `K`, `K_c`): the bodies' own parts and the joints' parts.
    body: Vec<Vec<C64>>,
    joint: Vec<Vec<C64>>,
}

impl ChainSplit {
    /// The quadratic `s² + s (C + r G) + K + r K_c` in split form.
    pub(super) fn quadratic(&self, r: f64) -> ChainQuadratic {
        let comb = |parts: &[Vec<C64>], x: usize, y: usize| -> Vec<C64> {
            parts[x]
                .iter()
                .zip(&parts[y])
                .map(|(a, g)| a + g * r)
                .collect()
        };
        ChainQuadratic::from_parts(
            self.b,
            self.n,
            self.transport.clone(),
            [comb(&self.body, 0, 1), comb(&self.body, 2, 3)],
            [comb(&self.joint, 0, 1), comb(&self.joint, 2, 3)],
        )
    }
}

/// Share of a block eigenvector's kinetic energy in motion relative to the bodies' weighted
/// mean, for coordinates `idx` with masses `m`, grouped by coordinate kind `kinds`.
fn relative_share(v: &[C64], m: &[f64], kinds: &[usize]) -> f64 {
    // per coordinate kind: total mass and mass-weighted mean
    let mut msum = [0.0; 6];
    let mut mean = [C64::new(0.0, 0.0); 6];
    for ((&k, &mi), &vi) in kinds.iter().zip(m).zip(v) {
        msum[k] += mi;
        mean[k] += vi * mi;
    }
    for k in 0..6 {
        if msum[k] > 0.0 {
            mean[k] /= msum[k];
        }
    }
    let (mut tot, mut rel) = (0.0, 0.0);
    for ((&k, &mi), &vi) in kinds.iter().zip(m).zip(v) {
        tot += mi * vi.norm_sqr();
        rel += mi * (vi - mean[k]).norm_sqr();
    }
    if tot > 0.0 {
        rel / tot
    } else {
        0.0
    }
}

impl ModeSolver {
    /// Prepares the sub-problems of `lm` (matrices of `sys`).
    pub fn new(sys: &System, lm: &LinearModel, path: LateralPath) -> Self {
        Self::of_sparse(sys, SparseModel::from_dense(lm), path)
    }

    /// Prepares the sub-problems of `sys` from its sparse model at 1 rad/s
    /// ([`SparseModel::new`]): memory and work linear in the number of bodies, where
    /// [`ModeSolver::new`] starts from dense matrices.
    pub fn for_system(sys: &System, path: LateralPath) -> Result<Self, LinearError> {
        Self::for_system_on(sys, path, 1)
    }

    /// As [`ModeSolver::for_system`], prepared on up to `threads` threads, and solving a speed's
    /// selected modes on as many ([`ModeSolver::with_threads`]).
    pub fn for_system_on(
        sys: &System,
        path: LateralPath,
        threads: usize,
    ) -> Result<Self, LinearError> {
        let sp = SparseModel::new_on(sys, 1.0, threads)?;
        Ok(Self::of_sparse_on(sys, sp, path, threads))
    }

    /// Prepares the sub-problems of the model `sp` of `sys`.
    pub fn of_sparse(sys: &System, sp: SparseModel, path: LateralPath) -> Self {
        Self::of_sparse_on(sys, sp, path, 1)
    }

    /// As [`ModeSolver::of_sparse`], the sub-problems prepared side by side on up to `threads`
    /// threads, which the solver then uses for a speed's selected modes.
    fn of_sparse_on(sys: &System, sp: SparseModel, path: LateralPath, threads: usize) -> Self {
        let threads = threads.max(1);
        let n = sys.n_bodies();
        let lat: Vec<usize> = (0..n)
            .flat_map(|b| [0, 1, 3, 4].map(|k| coord(b, k)))
            .collect();
        let ax: Vec<usize> = (0..n).map(|b| coord(b, 2)).collect();
        let tor: Vec<usize> = (0..n).map(|b| coord(b, 5)).collect();
        let plane: Vec<usize> = (0..n).flat_map(|b| [0, 4].map(|k| coord(b, k))).collect();
        let axial: Vec<f64> = (0..n).map(|b| sys.rest_position(b).z).collect();
        let complex = path == LateralPath::Auto
            && [Part::C, Part::G, Part::K, Part::Kc]
                .iter()
                .all(|&part| isotropic_entries(sp.part(part)));
        let blocks = if path == LateralPath::General {
            vec![Block::new(
                &sp,
                Coords::All,
                (0..6 * n).collect(),
                false,
                Use::Always,
            )]
        } else {
            let sp = &sp;
            let axial = &axial;
            // the lateral block is the largest: on a thread of its own
            let specs = [
                (Family::Lateral, lat, complex, Use::Spinning),
                (Family::Lateral, plane, false, Use::Rest),
                (Family::Axial, ax, false, Use::Always),
                (Family::Torsional, tor, false, Use::Always),
            ];
            let build = |(family, idx, complex, when): &(Family, Vec<usize>, bool, Use)| {
                Block::new(sp, Coords::One(*family), idx.clone(), *complex, *when)
                    .with_rigid_motion(axial)
            };
            let mut blocks = if threads > 1 {
                let (first, rest) = specs.split_at(1);
                std::thread::scope(|s| {
                    let others = s.spawn(|| rest.iter().map(build).collect::<Vec<_>>());
                    let mut blocks = vec![build(&first[0])];
                    blocks.extend(others.join().expect("a block's preparation panicked"));
                    blocks
                })
            } else {
                specs.iter().map(build).collect()
            };
            // in the order the solver takes them: the standstill plane, the lateral block, the
            // axial and the torsional one
            blocks.swap(0, 1);
            blocks
        };
        let scan = || {
            // at standstill the lateral problem is one plane (X, φy) twice, unless the matrices
            // couple the planes (a circulatory stiffness such as a pointing controller's
            // τ = k (e_z × φ) does)
            let plane_of = |c: usize| match c % 6 {
                0 | 4 => Some(0),
                1 | 3 => Some(1),
                _ => None,
            };
            let couple = |part: Part| {
                sp.part(part).iter().any(|((i, j), v)| {
                    v != 0.0 && matches!((plane_of(i), plane_of(j)), (Some(a), Some(b)) if a != b)
                })
            };
            let planes_coupled = [
                couple(Part::C) || couple(Part::K),
                couple(Part::G) || couple(Part::Kc),
            ];
            // entries that couple lateral, axial and torsional coordinates
            let group = |c: usize| match c % 6 {
                0 | 1 | 3 | 4 => 0,
                2 => 1,
                _ => 2,
            };
            let mut cross: Vec<(usize, usize)> = Vec::new();
            let mut cols = Vec::new();
            for i in 0..sp.n_dof() {
                cols.clear();
                for part in [Part::K, Part::Kc, Part::C, Part::G] {
                    let row = sp.part(part).row(i).iter().map(|e| e.0);
                    cols.extend(row.filter(|&j| group(i) != group(j)));
                }
                cols.sort_unstable();
                cols.dedup();
                cross.extend(cols.iter().map(|&j| (i, j)));
            }
            // (without coupling entries not needed: the coupling is then zero)
            let pairs = [(Part::K, Part::Kc), (Part::C, Part::G)].map(|(a, b)| {
                if cross.is_empty() {
                    return (Vec::new(), Vec::new());
                }
                let at = |&(i, j): &(usize, usize)| (sp.part(a).get(i, j), sp.part(b).get(i, j));
                (sp.pairs(a, b), cross.iter().map(at).collect())
            });
            (planes_coupled, cross, pairs)
        };
        // with threads to spare, the lateral block's split form (a free chain's, else found on
        // first use) beside the scans
        let lateral = blocks.iter().find(|b| b.when == Use::Spinning);
        let (planes_coupled, cross, pairs) = match lateral {
            Some(lateral) if threads > 1 => std::thread::scope(|s| {
                let split = s.spawn(|| {
                    lateral.chain();
                });
                let found = scan();
                split.join().expect("the split form's search panicked");
                found
            }),
            _ => scan(),
        };
        Self {
            n,
            path,
            sp,
            blocks,
            cross,
            pairs,
            selection: ModeSelection::All,
            planes_coupled,
            threads,
        }
    }

    /// The sparse model the solver was prepared from (at 1 rad/s for
    /// [`ModeSolver::for_system`]).
    pub fn model(&self) -> &SparseModel {
        &self.sp
    }

    /// The same solver computing only the modes of `selection` (for every speed; a sweep then
    /// solves each speed afresh, without continuation, unless the selection asks for a large
    /// share of the lateral modes: see [`ModeSolver::continues_selection`]).
    pub fn with_selection(mut self, selection: ModeSelection) -> Self {
        self.selection = selection;
        self
    }

    /// Whether [`ModeSolver::sweep_at`] continues the lateral eigenpairs from one speed to the
    /// next: for every mode, and for a selection that asks for a large share of the complex
    /// lateral block's modes (a tenth or more, or as many as the block would be solved
    /// densely for), which it then picks from the whole continued spectrum; continuing all of
    /// them costs less than the Krylov iteration for that many, or a dense solve at every
    /// speed. Otherwise a sweep solves each speed of a selection afresh.
    pub fn continues_selection(&self) -> bool {
        self.selection == ModeSelection::All
            || self.blocks.iter().any(|b| b.continued_for(self.selection))
    }

    /// Which modes the solver computes.
    pub fn selection(&self) -> ModeSelection {
        self.selection
    }

    /// The same solver computing one speed's selected modes on up to `threads` threads (the
    /// Krylov basis's orthogonalization, the refinements of the pairs, the axial and torsional
    /// sub-problems side by side); the modes do not depend on it. A diagram, which solves its
    /// speeds on several threads already, keeps one per speed.
    pub fn with_threads(mut self, threads: usize) -> Self {
        self.threads = threads.max(1);
        self
    }

    /// Speed factor on `G` and `K_c` at spin speed `omega` (the prepared model's matrices are
    /// those of its own speed).
    fn factor(&self, omega: f64) -> f64 {
        if self.sp.omega_rad_s != 0.0 {
            omega / self.sp.omega_rad_s
        } else {
            0.0
        }
    }

    /// The modes at spin speed `omega` (as [`modes_of`] of [`LinearModel::at_speed`]).
    pub fn at_speed(&self, omega: f64) -> Result<ModeSet, LinearError> {
        self.solve(omega, self.factor(omega), None)
    }

    /// The modes at spin speed `omega`, the next speed of a sweep: the eigenpairs of the
    /// complex lateral sub-problem are continued from the previous speed of `sweep`
    /// (each refined by inverse iteration from its predicted value,
    /// the set accepted only if complete), the other sub-problems solved as in
    /// [`ModeSolver::at_speed`]; a selection's modes are picked from them where
    /// [`ModeSolver::continues_selection`], solved afresh otherwise. Gives the modes of
    /// [`ModeSolver::at_speed`] (tested).
    pub fn sweep_at(&self, omega: f64, sweep: &mut Sweep) -> Result<ModeSet, LinearError> {
        self.solve(omega, self.factor(omega), Some(sweep))
    }

    /// The modes with `G` and `K_c` scaled by `r`, labelled with speed `omega`.
    fn solve(
        &self,
        omega: f64,
        r: f64,
        mut sweep: Option<&mut Sweep>,
    ) -> Result<ModeSet, LinearError> {
        let n = self.n;
        let mut out = ModeSet {
            speed_rad_s: omega,
            modes: Vec::new(),
            rigid_body: RigidCounts::default(),
        };
        let add = |out: &mut ModeSet, bm: BlockModes| {
            out.modes.extend(bm.modes);
            out.rigid_body.lateral += bm.zeros.lateral;
            out.rigid_body.axial += bm.zeros.axial;
            out.rigid_body.torsional += bm.zeros.torsional;
        };
        // Decoupled (the usual axisymmetric case): three sub-problems. Coupled (an element
        // layout that couples lateral, axial and torsional motion): the general real
        // formulation on all coordinates, each mode classified by where its kinetic energy is.
        let sel = self.selection;
        if self.path != LateralPath::General && self.coupling(r) > 1e-10 {
            let all = Block::new(
                &self.sp,
                Coords::All,
                (0..6 * n).collect(),
                false,
                Use::Always,
            );
            if sel == ModeSelection::All {
                add(&mut out, all.modes(&self.sp.m, n, omega, r)?);
            } else {
                add(
                    &mut out,
                    all.selected_modes(
                        &self.sp.m,
                        n,
                        omega,
                        r,
                        (sel, f64::INFINITY, true, self.threads),
                    )?,
                );
            }
        } else {
            let rest =
                omega == 0.0 && !self.planes_coupled[0] && (r == 0.0 || !self.planes_coupled[1]);
            let used = self.blocks.iter().filter(|b| match b.when {
                Use::Always => true,
                Use::Rest => rest,
                Use::Spinning => !rest,
            });
            let in_sweep = sweep.is_some();
            if sel != ModeSelection::All {
                // the lateral block first; the axial and torsional ones then, both as far as
                // the selection needs beyond the lateral modes (one limit for both, so that
                // they can run side by side and the result does not depend on the threads)
                let (lateral, others): (Vec<&Block>, Vec<&Block>) =
                    used.partition(|b| b.when != Use::Always);
                for b in lateral {
                    let found = match sweep.as_deref_mut() {
                        Some(sw) if b.continued_for(sel) => {
                            b.continued_selected_modes(&self.sp.m, n, omega, r, sel, sw)?
                        }
                        _ => {
                            let limit = self.selection_limit(&out.modes);
                            let opts = (sel, limit, in_sweep, self.threads);
                            b.selected_modes(&self.sp.m, n, omega, r, opts)?
                        }
                    };
                    add(&mut out, found);
                }
                let limit = self.selection_limit(&out.modes);
                let each = (self.threads / others.len().max(1)).max(1);
                let opts = (sel, limit, in_sweep, each);
                let found = crate::numerics::par_map(self.threads, &others, |b| {
                    b.selected_modes(&self.sp.m, n, omega, r, opts)
                });
                for bm in found {
                    add(&mut out, bm?);
                }
            } else {
                for b in used {
                    match sweep.as_deref_mut() {
                        Some(sw) if b.complex && b.cache.is_none() => {
                            let (eig, vecs) = b.continued_pairs(r, sw)?;
                            add(&mut out, b.classify(&self.sp.m, n, omega, eig, vecs, None));
                        }
                        _ => add(&mut out, b.modes(&self.sp.m, n, omega, r)?),
                    }
                }
            }
        }
        if let Some(k) = sel.count() {
            // the selection over all sub-problems
            let d = |m: &Mode| sel.distance(C64::new(m.frequency_rad_s, m.decay_rate_1_s));
            out.modes.sort_by(|a, b| d(a).total_cmp(&d(b)));
            out.modes.truncate(k);
        }
        out.modes.sort_by(|a, b| {
            (a.kind as u8, a.frequency_rad_s)
                .partial_cmp(&(b.kind as u8, b.frequency_rad_s))
                .unwrap_or(std::cmp::Ordering::Equal)
        });
        Ok(out)
    }

    /// Distance from the selection's centre beyond which another block's modes cannot be
    /// selected: that of the `k`-th nearest of `modes` (infinite while fewer are known).
    fn selection_limit(&self, modes: &[Mode]) -> f64 {
        let Some(k) = self.selection.count() else {
            return f64::INFINITY;
        };
        if modes.len() < k {
            return f64::INFINITY;
        }
        let mut d: Vec<f64> = modes
            .iter()
            .map(|m| {
                self.selection
                    .distance(C64::new(m.frequency_rad_s, m.decay_rate_1_s))
            })
            .collect();
        d.sort_by(f64::total_cmp);
        d[k - 1]
    }

    /// Largest coupling (relative) between the lateral, axial and torsional coordinates of
    /// `K + r K_c` and `C + r G`.
    fn coupling(&self, r: f64) -> f64 {
        if self.cross.is_empty() {
            return 0.0;
        }
        let mut worst: f64 = 0.0;
        for (all, cross) in &self.pairs {
            let top = |v: &[(f64, f64)]| {
                v.iter()
                    .fold(0.0, |m: f64, (x, y)| m.max((x + r * y).abs()))
            };
            worst = worst.max(top(cross) / top(all).max(1e-300));
        }
        worst
    }

    /// Refines one mode at spin speed `omega` from an approximate whirl speed `lambda` and
    /// shape (in the coordinates of [`Mode::shape`]; lateral shapes in `(X, Y, φx, φy)` per
    /// body), without solving the whole eigenproblem (shifted inverse
    /// and Rayleigh quotient iteration on the sub-problem that holds the mode, through band LU
    /// factorizations of its quadratic). It converges to the eigenvalue nearest the shift, so
    /// the caller checks the result (by MAC). Returns the whirl speed and the shape; `None` at
    /// standstill, in the general formulation or without convergence.
    pub fn refine(
        &self,
        omega: f64,
        kind: ModeKind,
        lambda: C64,
        shape: &[C64],
    ) -> Option<(C64, Vec<C64>)> {
        let r = self.factor(omega);
        if omega == 0.0 || self.path == LateralPath::General || self.coupling(r) > 1e-10 {
            return None;
        }
        let b = self
            .blocks
            .iter()
            .find(|b| b.family == Coords::One(kind.family()) && b.when != Use::Rest)?;
        let start: Vec<C64> = if b.complex {
            real_to_complex(shape)
        } else {
            shape.to_vec()
        };
        if start.len() != b.sqrt_m.len() {
            return None;
        }
        let start: Vec<C64> = start.iter().zip(&b.sqrt_m).map(|(u, s)| u * s).collect();
        let p = b.pencil(r);
        let (s, x1) = b.refine_pair(&p, C64::new(-lambda.im, lambda.re), &start)?;
        let u: Vec<C64> = x1.iter().zip(&b.sqrt_m).map(|(x, s)| x / s).collect();
        let v = if b.complex { complex_to_real(&u) } else { u };
        Some((whirl_speed(s), v))
    }
}
