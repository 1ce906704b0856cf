//! The linear model by its non-zero entries ([`SparseModel`]): assembled by tiles of each
//! body's rows (on two threads by halves of the rows), and checked for independence of the
//! spin angle by its products with two fixed pseudo-random vectors (Freivalds' test) instead
//! of a second stored assembly.

use super::assembly::{assemble, Assembly, LinearError, LinearModel, Part};
use crate::model::system::System;
use nalgebra::DMatrix;

/// The matrices of a [`LinearModel`] by their non-zero entries, `O(bodies + elements)` in
/// memory: what the band solvers of [`ModeSolver`](crate::analysis::linear::ModeSolver) are
/// built from, for systems of any size.
#[derive(Clone, Debug)]
pub struct SparseModel {
    /// Spin speed, rad/s.
    pub omega_rad_s: f64,
    /// Diagonal of the mass matrix.
    pub m: Vec<f64>,
    g: Entries,
    c: Entries,
    k: Entries,
    kc: Entries,
}

/// Entries of a sparse matrix row by row: row `i` holds its `(column, value)` pairs by
/// ascending column in `entries[rows[i]..rows[i + 1]]`.
#[derive(Clone, Debug)]
pub(super) struct Entries {
    rows: Vec<usize>,
    pub(super) entries: Vec<(usize, f64)>,
}

impl Entries {
    /// The entries of `n` rows, given sorted by `(row, column)`, with room for `capacity` of
    /// them reserved.
    pub(super) fn from_sorted(
        n: usize,
        capacity: usize,
        sorted: impl IntoIterator<Item = ((usize, usize), f64)>,
    ) -> Self {
        let mut rows = Vec::with_capacity(n + 1);
        rows.push(0);
        let mut entries = Vec::with_capacity(capacity);
        for ((i, j), v) in sorted {
            debug_assert!(i < n && i + 1 >= rows.len());
            while rows.len() <= i {
                rows.push(entries.len());
            }
            entries.push((j, v));
        }
        while rows.len() <= n {
            rows.push(entries.len());
        }
        Self { rows, entries }
    }

    /// The rows of `self` before row `split` and those of `other` from it on (each empty in
    /// the other's rows).
    fn followed_by(mut self, other: Entries, split: usize) -> Self {
        debug_assert!(self.rows[split..].iter().all(|&r| r == self.entries.len()));
        debug_assert!(other.rows[..=split].iter().all(|&r| r == 0));
        let base = self.entries.len();
        self.rows.truncate(split + 1);
        self.rows
            .extend(other.rows[split + 1..].iter().map(|r| r + base));
        self.entries.extend(other.entries);
        self
    }

    /// Number of rows.
    pub(super) fn n_rows(&self) -> usize {
        self.rows.len() - 1
    }

    /// Row `i`: `(column, value)` by ascending column.
    pub(super) fn row(&self, i: usize) -> &[(usize, f64)] {
        &self.entries[self.rows[i]..self.rows[i + 1]]
    }

    /// All entries `((row, column), value)`, sorted by position.
    pub(super) fn iter(&self) -> impl Iterator<Item = ((usize, usize), f64)> + '_ {
        (0..self.n_rows()).flat_map(move |i| self.row(i).iter().map(move |&(j, v)| ((i, j), v)))
    }

    /// Entry `(i, j)` (zero where there is none).
    pub(super) fn get(&self, i: usize, j: usize) -> f64 {
        let row = self.row(i);
        row.binary_search_by_key(&j, |e| e.0)
            .map_or(0.0, |k| row[k].1)
    }
}

/// `f(column, x, y)` for each column of either of two sorted rows, ascending (an entry missing
/// from one row counts as zero there).
fn for_union(x: &[(usize, f64)], y: &[(usize, f64)], mut f: impl FnMut(usize, f64, f64)) {
    let (mut i, mut j) = (0, 0);
    while i < x.len() || j < y.len() {
        let cx = x.get(i).map_or(usize::MAX, |e| e.0);
        let cy = y.get(j).map_or(usize::MAX, |e| e.0);
        if cx == cy {
            f(cx, x[i].1, y[j].1);
            i += 1;
            j += 1;
        } else if cx < cy {
            f(cx, x[i].1, 0.0);
            i += 1;
        } else {
            f(cy, 0.0, y[j].1);
            j += 1;
        }
    }
}

/// The entries of a matrix in the rows of one body and the columns of body `body` (`6 × 6`
/// coordinates, row by row): which have an entry, and their values.
#[derive(Clone, Copy, Debug)]
struct Tile {
    body: usize,
    /// Bit `6 r + c`: entry `(r, c)` is held.
    held: u64,
    /// Values, from `−0` (to which adding `v` gives `v` itself, where `+0` would turn `−0` into
    /// `+0`).
    values: [f64; 36],
}

/// Entries gathered while [`assemble`] runs, by the tiles of each body's rows (sorted by the
/// body of their columns): an element touches two bodies, so its entries fall in a few tiles,
/// and a body's rows touch the body and its neighbours in a chain, so a tile is found in a few
/// steps; the rows come out sorted into [`Entries`] at the end.
struct RowEntries {
    m: Vec<f64>,
    parts: [Vec<Vec<Tile>>; 4],
    /// The bodies whose rows are kept (the others' entries are dropped).
    keep: std::ops::Range<usize>,
}

impl RowEntries {
    /// Keeping the rows of the bodies `keep` only: the assembly of one part of the rows, in
    /// the order the elements come, so that the entries of each row are the same sums as a
    /// whole assembly's.
    fn of_rows(n_dof: usize, keep: std::ops::Range<usize>) -> Self {
        Self {
            m: vec![0.0; n_dof],
            parts: std::array::from_fn(|_| vec![Vec::new(); n_dof.div_ceil(6)]),
            keep,
        }
    }

    /// The entries of each part (in the order of [`Part`]).
    fn entries(&self) -> [Entries; 4] {
        let n = self.m.len();
        std::array::from_fn(|part| {
            let tiles = &self.parts[part];
            let count = tiles
                .iter()
                .flatten()
                .map(|t| t.held.count_ones())
                .sum::<u32>();
            let mut rows = Vec::with_capacity(n + 1);
            rows.push(0);
            let mut entries = Vec::with_capacity(count as usize);
            for i in 0..n {
                let r = i % 6;
                for t in &tiles[i / 6] {
                    // the columns held in row `r` of the tile, ascending
                    let mut held = (t.held >> (6 * r)) & 0x3f;
                    while held != 0 {
                        let c = held.trailing_zeros() as usize;
                        held &= held - 1;
                        entries.push((6 * t.body + c, t.values[6 * r + c]));
                    }
                }
                rows.push(entries.len());
            }
            Entries { rows, entries }
        })
    }
}

impl Assembly for RowEntries {
    fn mass(&mut self, i: usize, v: f64) {
        if self.keep.contains(&(i / 6)) {
            self.m[i] = v;
        }
    }
    fn add(&mut self, part: Part, i: usize, j: usize, v: f64) {
        self.add_row(part, i, &[(j, v)]);
    }
    fn add_row(&mut self, part: Part, i: usize, entries: &[(usize, f64)]) {
        if !self.keep.contains(&(i / 6)) {
            return;
        }
        let tiles = &mut self.parts[part as usize][i / 6];
        let r = i % 6;
        // the columns ascend, so each body's tile is at or after the previous one's
        let (mut at, mut e) = (0, 0);
        while e < entries.len() {
            let body = entries[e].0 / 6;
            while at < tiles.len() && tiles[at].body < body {
                at += 1;
            }
            if tiles.get(at).is_none_or(|t| t.body != body) {
                let new = Tile {
                    body,
                    held: 0,
                    values: [-0.0; 36],
                };
                tiles.insert(at, new);
            }
            let t = &mut tiles[at];
            // the entries in the body's columns (their bits gathered apart from the values, so
            // that the additions do not wait on one another)
            let mut held = 0;
            while let Some(&(j, v)) = entries.get(e).filter(|x| x.0 < 6 * body + 6) {
                let k = 6 * r + j - 6 * body;
                held |= 1 << k;
                t.values[k] += v;
                e += 1;
            }
            t.held |= held;
        }
    }
    fn diss(&mut self, _: usize, _: usize, _: f64) {}
    const DISSIPATION: bool = false;
}

/// The products `A x` of the model's parts with the vectors `x`, accumulated as [`assemble`]
/// runs, no entry stored.
struct Products<'a> {
    x: &'a [[f64; 2]],
    /// By [`Part`].
    y: [Vec<[f64; 2]>; 4],
}

impl Assembly for Products<'_> {
    fn mass(&mut self, _: usize, _: f64) {}
    fn add(&mut self, part: Part, i: usize, j: usize, v: f64) {
        self.add_row(part, i, &[(j, v)]);
    }
    fn add_row(&mut self, part: Part, i: usize, row: &[(usize, f64)]) {
        let mut s = [0.0; 2];
        for &(j, v) in row {
            s[0] += v * self.x[j][0];
            s[1] += v * self.x[j][1];
        }
        let y = &mut self.y[part as usize][i];
        y[0] += s[0];
        y[1] += s[1];
    }
    fn diss(&mut self, _: usize, _: usize, _: f64) {}
    const DISSIPATION: bool = false;
}

/// Two fixed pseudo-random vectors of `n` entries (moduli 0.5 to 1, random signs), by entry.
fn probe_vectors(n: usize) -> Vec<[f64; 2]> {
    let u = |h: u64| {
        let v = 0.5 + 0.5 * (h >> 11) as f64 / (1u64 << 53) as f64;
        if h & 1 == 1 {
            -v
        } else {
            v
        }
    };
    (0..n as u64)
        .map(|i| [u(split_mix(2 * i)), u(split_mix(2 * i + 1))])
        .collect()
}

/// The products with `x` of the parts of the model of `sys` at spin speed `omega` and spin
/// angle `theta`, element by element as [`assemble`] runs, the model itself never stored.
fn products_at(
    sys: &System,
    omega: f64,
    theta: f64,
    x: &[[f64; 2]],
) -> Result<[Vec<[f64; 2]>; 4], LinearError> {
    let mut out = Products {
        x,
        y: std::array::from_fn(|_| vec![[0.0; 2]; x.len()]),
    };
    assemble(sys, omega, theta, &mut out)?;
    Ok(out.y)
}

/// SplitMix64's output function: a well-mixed pseudo-random word of `i`.
fn split_mix(i: u64) -> u64 {
    let mut z = i.wrapping_add(1).wrapping_mul(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// Entries `(a_ij, b_ij)` of two matrices at the same positions.
pub(super) type EntryPairs = Vec<(f64, f64)>;

impl SparseModel {
    pub(super) fn part(&self, part: Part) -> &Entries {
        match part {
            Part::G => &self.g,
            Part::C => &self.c,
            Part::K => &self.k,
            Part::Kc => &self.kc,
        }
    }

    /// The model of `sys` at spin speed `omega`, checking (as [`LinearModel::new`]) that the
    /// matrices do not depend on the spin angle.
    pub fn new(sys: &System, omega: f64) -> Result<Self, LinearError> {
        Self::new_on(sys, omega, 1)
    }

    /// As [`SparseModel::new`], on up to `threads` threads (the check at a second spin angle
    /// beside the assembly); the same model.
    pub(crate) fn new_on(sys: &System, omega: f64, threads: usize) -> Result<Self, LinearError> {
        let x = probe_vectors(sys.n_dof());
        let nd = sys.n_dof();
        let rows_of = |keep: std::ops::Range<usize>| -> Result<_, LinearError> {
            let mut rows = RowEntries::of_rows(nd, keep);
            assemble(sys, omega, 0.0, &mut rows)?;
            Ok((rows.entries(), rows.m))
        };
        let model = |[g, c, k, kc]: [Entries; 4], m: Vec<f64>| Self {
            omega_rad_s: omega,
            m,
            g,
            c,
            k,
            kc,
        };
        let turned = || products_at(sys, omega, 0.731, &x);
        let bodies = nd.div_ceil(6);
        let (model, turned) = if threads > 1 && bodies >= 64 {
            // the rows of the two halves of the bodies on two threads (every element's
            // Jacobians on both), the check at the second angle on a third
            let half = bodies / 2;
            std::thread::scope(|s| {
                let other = s.spawn(turned);
                let upper = s.spawn(|| rows_of(half..bodies));
                let lower = rows_of(0..half);
                let upper = upper.join().expect("an assembly thread panicked");
                let turned = other
                    .join()
                    .expect("the assembly at a second angle panicked");
                let joined = lower.and_then(|(a, mut m)| {
                    let (b, mb) = upper?;
                    m[6 * half..].copy_from_slice(&mb[6 * half..]);
                    let mut b = b.into_iter();
                    let parts = a.map(|a| {
                        let b = b.next().expect("four parts");
                        a.followed_by(b, 6 * half)
                    });
                    Ok(model(parts, m))
                });
                (joined, turned)
            })
        } else {
            let whole = rows_of(0..bodies).map(|(parts, m)| model(parts, m));
            (whole, turned())
        };
        let model = model?;
        let rel = model.angle_change(&x, &turned?);
        if rel > 1e-9 {
            return Err(LinearError::NotAxisymmetricLayout { rel });
        }
        Ok(model)
    }

    /// How much the matrices `K`, `C`, `K_c` change when the layout is built at another spin
    /// angle, from their products `turned` with the vectors `x` of [`probe_vectors`] there
    /// ([`products_at`]): the largest difference from the stored model's products, relative to
    /// the largest `Σ_j |a_ij x_j|`. A change `Δ` of the matrices that both products miss
    /// would need each of its rows to cancel against both vectors: the randomized test of a
    /// matrix identity (Freivalds'), at a fraction of the cost of a second assembly compared
    /// entry by entry, as the dense model does.
    fn angle_change(&self, x: &[[f64; 2]], turned: &[Vec<[f64; 2]>; 4]) -> f64 {
        let mut rel: f64 = 0.0;
        for part in [Part::K, Part::C, Part::Kc] {
            let a = self.part(part);
            let (mut diff, mut scale): (f64, f64) = (0.0, 0.0);
            for (i, y) in turned[part as usize].iter().enumerate() {
                for v in 0..2 {
                    let (ax, size) = a.row(i).iter().fold((0.0, 0.0), |(s, t), &(j, aij)| {
                        (s + aij * x[j][v], t + (aij * x[j][v]).abs())
                    });
                    diff = diff.max((y[v] - ax).abs());
                    scale = scale.max(size);
                }
            }
            rel = rel.max(diff / scale.max(1e-300));
        }
        rel
    }

    /// The non-zero entries of a dense model.
    pub(crate) fn from_dense(lm: &LinearModel) -> Self {
        let n = lm.m.nrows();
        let of = |a: &DMatrix<f64>| {
            Entries::from_sorted(
                n,
                0,
                (0..n)
                    .flat_map(|i| (0..n).map(move |j| (i, j)))
                    .filter(|&(i, j)| a[(i, j)] != 0.0)
                    .map(|(i, j)| ((i, j), a[(i, j)])),
            )
        };
        Self {
            omega_rad_s: lm.omega_rad_s,
            m: (0..n).map(|i| lm.m[(i, i)]).collect(),
            g: of(&lm.g),
            c: of(&lm.c),
            k: of(&lm.k),
            kc: of(&lm.kc),
        }
    }

    /// This model with entries `((row, column), value)` added to its damping `C`, stiffness
    /// `K` and circulatory `K_c` (at the model's own speed): what linear feedback of
    /// displacements and velocities adds to the plant (a closed loop's controllers). Entries
    /// at one place are summed, each after the model's own.
    pub(crate) fn with_added(
        &self,
        c: &[((usize, usize), f64)],
        k: &[((usize, usize), f64)],
        kc: &[((usize, usize), f64)],
    ) -> Self {
        let n = self.n_dof();
        let merge = |a: &Entries, extra: &[((usize, usize), f64)]| -> Entries {
            if extra.is_empty() {
                return a.clone();
            }
            let mut all: Vec<((usize, usize), f64)> = a.iter().collect();
            let mut more = extra.to_vec();
            // stable: the model's entry first, then the added ones in their order
            more.sort_by_key(|e| e.0);
            all.extend(more);
            all.sort_by_key(|e| e.0);
            let mut summed: Vec<((usize, usize), f64)> = Vec::with_capacity(all.len());
            for (at, v) in all {
                match summed.last_mut() {
                    Some(last) if last.0 == at => last.1 += v,
                    _ => summed.push((at, v)),
                }
            }
            Entries::from_sorted(n, summed.len(), summed.into_iter().filter(|e| e.1 != 0.0))
        };
        Self {
            omega_rad_s: self.omega_rad_s,
            m: self.m.clone(),
            g: self.g.clone(),
            c: merge(&self.c, c),
            k: merge(&self.k, k),
            kc: merge(&self.kc, kc),
        }
    }

    /// Degrees of freedom.
    pub fn n_dof(&self) -> usize {
        self.m.len()
    }

    /// Largest entry magnitude of `M⁻¹(K + w K_c)` and `M⁻¹(C + w G)` (the lower blocks of
    /// the state matrix at speed `w`, for a model built at 1 rad/s).
    pub(crate) fn state_amax(&self, w: f64) -> f64 {
        let mut top: f64 = 0.0;
        for (a, b) in [(Part::K, Part::Kc), (Part::C, Part::G)] {
            let (a, b) = (self.part(a), self.part(b));
            for i in 0..self.n_dof() {
                for_union(a.row(i), b.row(i), |_, x, y| {
                    let v = (1.0 / self.m[i]) * (x + y * w);
                    top = top.max(v.abs());
                });
            }
        }
        top
    }

    /// The entries `(a_ij, b_ij)` of `a` and `b` at the positions where either has one, sorted
    /// by position.
    pub(super) fn pairs(&self, a: Part, b: Part) -> EntryPairs {
        let (a, b) = (self.part(a), self.part(b));
        let mut out = Vec::with_capacity(a.entries.len().max(b.entries.len()));
        for i in 0..self.n_dof() {
            for_union(a.row(i), b.row(i), |_, x, y| out.push((x, y)));
        }
        out
    }
}
