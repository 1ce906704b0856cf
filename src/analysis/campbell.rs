//! Campbell diagrams with mode tracking, instability thresholds and critical speeds.
//!
//! The linear model and its sub-problems are prepared once ([`ModeSolver`]: the speed enters as
//! a factor on the speed-proportional parts), the modes are swept along the speed grid (each
//! speed continued from the ones before, [`ModeSolver::sweep_at`]; contiguous parts of the grid
//! on separate threads), and modes at neighbouring speeds are joined into branches by their
//! shapes: the modal assurance criterion
//! `MAC(a, b) = |aᴴ b|² / (|a|² |b|²)`, with a penalty on the jump of the whirl speed, between
//! modes of the same family (lateral, axial, torsional) and whirl direction. Shape continuity is
//! what keeps a branch right through a crossing (the frequencies cross, the shapes stay apart)
//! and through a veering (the frequencies repel and the shapes rotate into each other smoothly,
//! so each branch stays continuous in frequency).
//!
//! Instability thresholds (a decay rate crossing zero along a branch) and critical speeds (a
//! whirl speed crossing `k ω` along a forward branch with damping ratio at most 0.3) are
//! bracketed on the grid and located by regula falsi (Illinois) to a relative width of 1e-9; at
//! each trial speed only the branch's eigenpair is refined ([`ModeSolver::refine`], from the
//! shapes at the bracket ends, which the tracking keeps), with a full solve and MAC following as
//! the fallback.

use crate::analysis::linear::{
    Direction, Family, LateralPath, LinearError, Mode, ModeKind, ModeSelection, ModeSolver, Sweep,
};
use crate::analysis::plant::{aliased_distance, LinearPlant, PlantModes};
use crate::model::system::System;
use num_complex::Complex64 as C64;
use std::collections::HashMap;

/// A tracked branch of the Campbell diagram.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize, PartialEq)]
pub struct Branch {
    /// Branch number.
    pub id: usize,
    /// Kind at the branch's first speed.
    pub kind: ModeKind,
    /// Whirl direction.
    pub direction: Direction,
    /// Index into the speed grid of each point of the branch.
    pub speed_index: Vec<usize>,
    /// Frequency (rad/s) at each point.
    pub frequency_rad_s: Vec<f64>,
    /// Decay rate (1/s) at each point.
    pub decay_rate_1_s: Vec<f64>,
    /// MAC between consecutive points (first entry 1).
    pub mac: Vec<f64>,
}

/// What a crossing is.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum CrossingKind {
    /// An instability threshold: a branch's decay rate crosses zero; `becomes_unstable` when
    /// it turns negative with increasing speed.
    Threshold {
        /// The mode becomes unstable (true) or stable again (false) with increasing speed.
        becomes_unstable: bool,
    },
    /// A critical speed: the damped whirl speed of a forward branch equals `order × ω`.
    Critical {
        /// The excitation order `k` of `λ = k ω`.
        order: f64,
    },
}

/// A located crossing.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize, PartialEq)]
#[serde(into = "CrossingRecord", from = "CrossingRecord")]
pub struct Crossing {
    /// Branch number.
    pub branch: usize,
    /// Speed of the crossing, rad/s.
    pub speed_rad_s: f64,
    /// Frequency of the branch there, rad/s.
    pub frequency_rad_s: f64,
    /// Threshold or critical speed.
    pub kind: CrossingKind,
    /// Whether the crossing was located by root-finding (true) or the decay rate only rises
    /// out of the numerical noise band here (false: the mode is neutral within precision at
    /// lower speeds and this is the first grid speed where it is clearly unstable).
    pub resolved: bool,
}

impl Crossing {
    /// A threshold where the mode becomes unstable with increasing speed.
    pub fn becomes_unstable(&self) -> bool {
        matches!(
            self.kind,
            CrossingKind::Threshold {
                becomes_unstable: true
            }
        )
    }

    /// The excitation order of a critical speed (`None` for a threshold).
    pub fn order(&self) -> Option<f64> {
        match self.kind {
            CrossingKind::Critical { order } => Some(order),
            CrossingKind::Threshold { .. } => None,
        }
    }
}

/// The flat form of a [`Crossing`] in report files (`becomes_unstable` false and `order` the
/// excitation order for critical speeds, `order` 0 for thresholds: orders are never zero).
#[derive(serde::Serialize, serde::Deserialize)]
struct CrossingRecord {
    branch: usize,
    speed_rad_s: f64,
    frequency_rad_s: f64,
    becomes_unstable: bool,
    order: f64,
    resolved: bool,
}

impl From<Crossing> for CrossingRecord {
    fn from(c: Crossing) -> Self {
        let (becomes_unstable, order) = match c.kind {
            CrossingKind::Threshold { becomes_unstable } => (becomes_unstable, 0.0),
            CrossingKind::Critical { order } => (false, order),
        };
        CrossingRecord {
            branch: c.branch,
            speed_rad_s: c.speed_rad_s,
            frequency_rad_s: c.frequency_rad_s,
            becomes_unstable,
            order,
            resolved: c.resolved,
        }
    }
}

impl From<CrossingRecord> for Crossing {
    fn from(r: CrossingRecord) -> Self {
        Crossing {
            branch: r.branch,
            speed_rad_s: r.speed_rad_s,
            frequency_rad_s: r.frequency_rad_s,
            kind: if r.order == 0.0 {
                CrossingKind::Threshold {
                    becomes_unstable: r.becomes_unstable,
                }
            } else {
                CrossingKind::Critical { order: r.order }
            },
            resolved: r.resolved,
        }
    }
}

/// Campbell diagram of one system.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize, PartialEq)]
pub struct Campbell {
    /// Speed grid, rad/s.
    pub speeds_rad_s: Vec<f64>,
    /// Branches.
    pub branches: Vec<Branch>,
    /// Instability thresholds.
    pub thresholds: Vec<Crossing>,
    /// Critical speeds (damped whirl speed equal to `k ω`) found along forward branches.
    pub critical: Vec<Crossing>,
    /// Decay rates smaller than this in magnitude are within the rounding error of the
    /// eigen-solution (`10 ε max|A|` at the top speed), 1/s: their sign is not significant.
    pub decay_noise_1_s: f64,
    /// For a sampled loop: the frequencies are known modulo this aliasing frequency `2π/T_h`,
    /// rad/s (absent for a continuous-time plant).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub alias_rad_s: Option<f64>,
    /// At each grid speed, the least decay rate of the plant's eigenvalues that lie on no
    /// branch (a sampled loop's hold, delay and actuator-lag states), 1/s (`None` at a speed
    /// without any); empty for a plant whose eigenvalues are all modes.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub unpaired_least_decay_1_s: Vec<Option<f64>>,
    /// How the grid speeds were solved (not part of the diagram's data).
    #[serde(skip)]
    pub solves: Solves,
}

impl Campbell {
    /// The least decay rate at each grid speed, of the branches' modes and the unpaired
    /// eigenvalues together, 1/s (infinite at a speed without any).
    pub fn least_decay_1_s(&self) -> Vec<f64> {
        let mut least: Vec<f64> = (0..self.speeds_rad_s.len())
            .map(|i| {
                self.unpaired_least_decay_1_s
                    .get(i)
                    .copied()
                    .flatten()
                    .unwrap_or(f64::INFINITY)
            })
            .collect();
        for b in &self.branches {
            for (&i, &d) in b.speed_index.iter().zip(&b.decay_rate_1_s) {
                least[i] = least[i].min(d);
            }
        }
        least
    }

    /// The least decay rate over the grid and the speed where it is (`None` for an empty
    /// diagram).
    pub fn least_decay(&self) -> Option<(f64, f64)> {
        self.least_decay_1_s()
            .into_iter()
            .zip(&self.speeds_rad_s)
            .fold(None, |acc, (d, &w)| match acc {
                Some((x, _)) if x <= d => acc,
                _ if d.is_finite() => Some((d, w)),
                _ => acc,
            })
    }
}

/// How the speeds of a Campbell diagram were solved.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Solves {
    /// Speeds whose lateral eigenpairs were continued from the speed before.
    pub continued: usize,
    /// Speeds solved by a dense eigen-solve of the lateral block.
    pub dense: usize,
}

impl Solves {
    /// Adds the `(continued, dense)` counts of finished sweep threads.
    fn add_joined(&mut self, handles: Vec<std::thread::ScopedJoinHandle<'_, (usize, usize)>>) {
        for h in handles {
            let (c, d) = h.join().unwrap_or((0, 0));
            self.continued += c;
            self.dense += d;
        }
    }
}

/// How [`campbell_with`] solves the speeds of a grid.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CampbellOptions {
    /// Threads, each sweeping a contiguous part of the grid (at least 1).
    pub threads: usize,
    /// Continue the eigenpairs from one speed to the next (`O(n · bandwidth²)` per mode and
    /// speed); false solves every speed by dense eigen-solves (`O(n³)`), the reference the
    /// continuation is tested against.
    pub continuation: bool,
    /// Which modes the diagram follows: all (the default), or the modes of interest, solved
    /// at each speed by shift-invert Krylov iteration ([`ModeSelection`]).
    pub modes: ModeSelection,
}

impl Default for CampbellOptions {
    /// All cores, with continuation.
    fn default() -> Self {
        Self {
            threads: std::thread::available_parallelism()
                .map(|x| x.get())
                .unwrap_or(1),
            continuation: true,
            modes: ModeSelection::All,
        }
    }
}

/// Shapes of lateral modes at standstill are in the one-plane coordinates `(X, φy)`; this maps
/// them to the co-rotating circular shape in `(X, Y, φx, φy)`: `Y = −iX`, `φx = iφy`.
fn lateral_shape(n: usize, m: &Mode) -> Vec<C64> {
    if m.kind.family() != Family::Lateral || m.shape.len() == 4 * n {
        return m.shape.clone();
    }
    let i = C64::new(0.0, 1.0);
    let mut v = Vec::with_capacity(4 * n);
    for b in 0..n {
        let (x, py) = (m.shape[2 * b], m.shape[2 * b + 1]);
        v.extend([x, -i * x, i * py, py]);
    }
    v
}

pub use super::linear::mac;

struct Live {
    branch: usize,
    kind: ModeKind,
    dir: Direction,
    shape: Vec<C64>,
    lambda: C64,
    /// Speed of the last point, rad/s.
    speed: f64,
}

/// Groups of at most this many live branches and modes are scored in full (one matrix
/// product); larger ones against a window of the nearest modes in whirl speed.
const FULL_SCORES: usize = 256;

/// Modes in the window of a live branch of a large group: the nearest in whirl speed.
const WINDOW: usize = 12;

/// The scores `MAC − ½ |Δλ| / (|λ₁| + |λ₂|)` (and the MACs) of pairs of a live branch and a mode
/// of the same family and direction, best first. Groups of up to [`FULL_SCORES`] branches
/// score every pair, the inner products of the group's shapes from one matrix product. Larger
/// groups (chains of many bodies) score each branch against the [`WINDOW`] modes nearest its
/// whirl speed, and against every mode of the group only where none of those matches its shape
/// (MAC < 0.9): `O(window · n)` per branch instead of `O(n²)`.
fn scores(
    live: &[Live],
    ms: &[Mode],
    shapes: &[Vec<C64>],
    alias: f64,
) -> Vec<(f64, f64, usize, usize)> {
    let mut pairs = Vec::new();
    let key = |k: ModeKind, d: Direction| (k.family(), d as u8);
    let mut groups: Vec<(Family, u8)> = live.iter().map(|l| key(l.kind, l.dir)).collect();
    groups.sort_unstable();
    groups.dedup();
    let nsq = |v: &[C64]| v.iter().map(|x| x.norm_sqr()).sum::<f64>();
    let abs = |z: C64| z.norm_sqr().sqrt();
    for g in groups {
        let ls: Vec<usize> = (0..live.len())
            .filter(|&i| key(live[i].kind, live[i].dir) == g)
            .collect();
        let mm: Vec<usize> = (0..ms.len())
            .filter(|&i| key(ms[i].kind, ms[i].direction) == g)
            .collect();
        if ls.is_empty() || mm.is_empty() {
            continue;
        }
        let len = live[ls[0]].shape.len();
        let mm: Vec<usize> = mm.into_iter().filter(|&i| shapes[i].len() == len).collect();
        let ls: Vec<usize> = ls
            .into_iter()
            .filter(|&i| live[i].shape.len() == len)
            .collect();
        let na: Vec<f64> = ls.iter().map(|&i| nsq(&live[i].shape)).collect();
        let nb: Vec<f64> = mm.iter().map(|&i| nsq(&shapes[i])).collect();
        let lm: Vec<C64> = mm
            .iter()
            .map(|&i| C64::new(ms[i].frequency_rad_s, ms[i].decay_rate_1_s))
            .collect();
        let am: Vec<f64> = lm.iter().map(|&z| abs(z)).collect();
        let mac_of = |p: usize, q: usize, d: C64| {
            let den = na[p] * nb[q];
            if den == 0.0 {
                0.0
            } else {
                (d.re * d.re + d.im * d.im) / den
            }
        };
        let mut push = |p: usize, q: usize, mac: f64| {
            let a = live[ls[p]].lambda;
            let dl = if alias.is_finite() {
                aliased_distance(lm[q], a, alias)
            } else {
                abs(lm[q] - a)
            };
            let jump = dl / (abs(a) + am[q] + 1e-300);
            let score = mac - 0.5 * jump;
            // pairs below 0.2 are never assigned
            if score >= 0.2 {
                pairs.push((score, mac, ls[p], mm[q]));
            }
        };
        if ls.len().max(mm.len()) <= FULL_SCORES {
            let cx = |z: C64| faer::c64::new(z.re, z.im);
            let a = faer::Mat::<faer::c64>::from_fn(len, ls.len(), |r, c| cx(live[ls[c]].shape[r]));
            let b = faer::Mat::<faer::c64>::from_fn(len, mm.len(), |r, c| cx(shapes[mm[c]][r]));
            let dots = a.adjoint() * &b;
            for p in 0..ls.len() {
                for q in 0..mm.len() {
                    let d = dots[(p, q)];
                    push(p, q, mac_of(p, q, C64::new(d.re, d.im)));
                }
            }
            continue;
        }
        // modes of the group by frequency, to find each branch's nearest
        let mut by_re: Vec<usize> = (0..mm.len()).collect();
        by_re.sort_by(|&a, &b| lm[a].re.total_cmp(&lm[b].re));
        let dot =
            |x: &[C64], y: &[C64]| -> C64 { x.iter().zip(y).map(|(a, b)| a.conj() * b).sum() };
        for (p, &li) in ls.iter().enumerate() {
            let a = live[li].lambda;
            let near = nearest(&by_re, &lm, a, WINDOW);
            let mut best: f64 = 0.0;
            for &q in &near {
                let m = mac_of(p, q, dot(&live[li].shape, &shapes[mm[q]]));
                best = best.max(m);
                push(p, q, m);
            }
            if best < 0.9 {
                for q in (0..mm.len()).filter(|q| !near.contains(q)) {
                    push(p, q, mac_of(p, q, dot(&live[li].shape, &shapes[mm[q]])));
                }
            }
        }
    }
    pairs.sort_by(|a, b| b.0.total_cmp(&a.0));
    pairs
}

/// The (at most) `k` entries of `lm` nearest `a`, given `order`, the indices of `lm` by
/// ascending real part: the window grows outward from `a`'s place in that order while the
/// real parts alone are nearer than the `k`-th nearest found.
fn nearest(order: &[usize], lm: &[C64], a: C64, k: usize) -> Vec<usize> {
    let start = order.partition_point(|&i| lm[i].re < a.re);
    let (mut lo, mut hi) = (start, start);
    // (distance, index), kept sorted, at most k
    let mut best: Vec<(f64, usize)> = Vec::with_capacity(k + 1);
    let kth = |best: &Vec<(f64, usize)>| {
        if best.len() < k {
            f64::INFINITY
        } else {
            best[k - 1].0
        }
    };
    loop {
        let dl = (lo > 0).then(|| a.re - lm[order[lo - 1]].re);
        let dh = (hi < order.len()).then(|| lm[order[hi]].re - a.re);
        let take_low = match (dl, dh) {
            (None, None) => break,
            (Some(l), Some(h)) => l <= h,
            (Some(_), None) => true,
            (None, Some(_)) => false,
        };
        let (gap, i) = if take_low {
            lo -= 1;
            (dl.unwrap_or(0.0), order[lo])
        } else {
            hi += 1;
            (dh.unwrap_or(0.0), order[hi - 1])
        };
        if gap > kth(&best) {
            break;
        }
        let d = (lm[i] - a).norm();
        let at = best.partition_point(|e| e.0 <= d);
        best.insert(at, (d, i));
        best.truncate(k);
    }
    best.into_iter().map(|e| e.1).collect()
}

/// Builds the Campbell diagram of `sys` on the speed grid `speeds` (ascending), with critical
/// speeds for the excitation `orders`, solving the grid speeds on all available cores.
pub fn campbell(sys: &System, speeds: &[f64], orders: &[f64]) -> Result<Campbell, LinearError> {
    campbell_with(sys, speeds, orders, &CampbellOptions::default())
}

/// The shapes at both ends of a grid interval of a branch where a threshold or a critical speed
/// may lie, kept while tracking for the root-finding.
type Ends = HashMap<(usize, usize), Shapes>;

/// The shapes at the lower and upper end of a grid interval.
type Shapes = (Vec<C64>, Vec<C64>);

/// As [`campbell`], on at most `threads` threads: the grid is split into contiguous parts, each
/// swept by a thread of its own, while the calling thread tracks the modes in order and then
/// locates the crossings.
pub fn campbell_threads(
    sys: &System,
    speeds: &[f64],
    orders: &[f64],
    threads: usize,
) -> Result<Campbell, LinearError> {
    let opts = CampbellOptions {
        threads,
        ..CampbellOptions::default()
    };
    campbell_with(sys, speeds, orders, &opts)
}

/// As [`campbell`], solved as `opts` says.
pub fn campbell_with(
    sys: &System,
    speeds: &[f64],
    orders: &[f64],
    opts: &CampbellOptions,
) -> Result<Campbell, LinearError> {
    // prepared on the diagram's threads; each speed then on one (the speeds run side by side)
    let solver = ModeSolver::for_system_on(sys, LateralPath::Auto, opts.threads)?
        .with_selection(opts.modes)
        .with_threads(1);
    campbell_of(&solver, speeds, orders, opts)
}

/// The Campbell diagram of any linear plant (an open loop's [`ModeSolver`], a closed loop,
/// continuous or sampled) on the speed grid `speeds` (ascending), with critical speeds for the
/// excitation `orders`; `opts.threads` and `opts.continuation` say how the speeds are solved
/// (`opts.modes` is the plant's own: a [`ModeSolver`] is built with its selection).
pub fn campbell_of<P: LinearPlant>(
    plant: &P,
    speeds: &[f64],
    orders: &[f64],
    opts: &CampbellOptions,
) -> Result<Campbell, P::Error> {
    let threads = opts.threads;
    let n = plant.n_bodies();
    let alias = plant.alias_rad_s().unwrap_or(f64::INFINITY);
    let mut branches: Vec<Branch> = Vec::new();
    let mut live: Vec<Live> = Vec::new();
    let mut ends: Ends = HashMap::new();
    let mut unpaired: Vec<Option<f64>> = Vec::with_capacity(speeds.len());
    let mut track_at = |si: usize, pm: PlantModes| {
        unpaired.push(pm.unpaired.iter().map(|l| l.im).reduce(f64::min));
        track(
            n,
            alias,
            &mut branches,
            &mut live,
            &mut ends,
            speeds,
            si,
            pm.modes.modes,
            orders,
        )
    };
    let t = threads.clamp(1, speeds.len().max(1));
    let continuation = opts.continuation;
    // one speed of a sweep: continued from the speed before, or solved afresh
    let step = |w: f64, sw: &mut Sweep| {
        if continuation {
            plant.sweep_at(w, sw)
        } else {
            sw.dense += 1;
            plant.modes_at(w)
        }
    };
    let mut solves = Solves::default();
    if t == 1 {
        // one sweep, tracked as it goes
        let mut sw = Sweep::default();
        for (si, &w) in speeds.iter().enumerate() {
            track_at(si, step(w, &mut sw)?);
        }
        solves.continued += sw.continued;
        solves.dense += sw.dense;
    } else if !continuation || !plant.continues() {
        // every speed solved on its own (dense, or modes of interest): speeds handed out one
        // at a time to whichever thread is free (their cost varies along the grid: at low
        // speed a long chain's lowest modes crowd and take a larger Krylov basis), tracked in
        // order as they arrive
        let next = std::sync::atomic::AtomicUsize::new(0);
        std::thread::scope(|s| -> Result<(), P::Error> {
            let (tx, rx) = std::sync::mpsc::channel();
            let handles: Vec<_> = (0..t)
                .map(|_| {
                    let (tx, step, next) = (tx.clone(), &step, &next);
                    s.spawn(move || {
                        let mut sw = Sweep::default();
                        loop {
                            let si = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                            let Some(&w) = speeds.get(si) else { break };
                            let r = step(w, &mut sw);
                            let failed = r.is_err();
                            if tx.send((si, r)).is_err() || failed {
                                break;
                            }
                        }
                        (sw.continued, sw.dense)
                    })
                })
                .collect();
            drop(tx);
            // results that arrived ahead of their turn (at most about one per thread)
            let mut ahead = std::collections::BTreeMap::new();
            let mut si = 0;
            for (i, r) in rx {
                ahead.insert(i, r);
                while let Some(r) = ahead.remove(&si) {
                    track_at(si, r?);
                    si += 1;
                }
            }
            solves.add_joined(handles);
            Ok(())
        })?;
    } else {
        // one sweep per thread over contiguous parts of the grid, each speed sent on as it is
        // solved and tracked in order while the sweeps go on
        let seg = speeds.len().div_ceil(t);
        std::thread::scope(|s| -> Result<(), P::Error> {
            let (rxs, handles): (Vec<_>, Vec<_>) = speeds
                .chunks(seg)
                .map(|ws| {
                    let (tx, rx) = std::sync::mpsc::channel();
                    let step = &step;
                    let h = s.spawn(move || {
                        let mut sw = Sweep::default();
                        for &w in ws {
                            let r = step(w, &mut sw);
                            let failed = r.is_err();
                            // a closed channel: the tracking stopped at an error
                            if tx.send(r).is_err() || failed {
                                break;
                            }
                        }
                        (sw.continued, sw.dense)
                    });
                    (rx, h)
                })
                .unzip();
            let mut si = 0;
            for rx in rxs {
                for r in rx {
                    track_at(si, r?);
                    si += 1;
                }
            }
            solves.add_joined(handles);
            Ok(())
        })?;
    }
    let top = speeds.iter().fold(0.0, |a: f64, b| a.max(b.abs()));
    if unpaired.iter().all(Option::is_none) {
        unpaired.clear();
    }
    let mut c = Campbell {
        speeds_rad_s: speeds.to_vec(),
        branches,
        thresholds: Vec::new(),
        critical: Vec::new(),
        decay_noise_1_s: plant.decay_noise_1_s(top),
        alias_rad_s: plant.alias_rad_s(),
        unpaired_least_decay_1_s: unpaired,
        solves,
    };
    locate(plant, &mut c, orders, &ends)?;
    Ok(c)
}

/// Joins the modes `ms` at grid speed `si` to the live branches (greedy assignment by
/// descending score), starting new branches for the modes left over; keeps the shapes at both
/// ends of every grid interval where a decay rate or a whirl speed less `k ω` changes sign.
#[allow(clippy::too_many_arguments)]
fn track(
    n: usize,
    alias: f64,
    branches: &mut Vec<Branch>,
    live: &mut Vec<Live>,
    ends: &mut Ends,
    speeds: &[f64],
    si: usize,
    ms: Vec<Mode>,
    orders: &[f64],
) {
    let w = speeds[si];
    let shapes: Vec<Vec<C64>> = ms.iter().map(|m| lateral_shape(n, m)).collect();
    let pairs = scores(live, &ms, &shapes, alias);
    let mut used_l = vec![false; live.len()];
    let mut used_m = vec![false; ms.len()];
    let mut next_live = Vec::new();
    let mut shapes: Vec<Option<Vec<C64>>> = shapes.into_iter().map(Some).collect();
    for (s, mac, li, mi) in pairs {
        if used_l[li] || used_m[mi] || s < 0.2 {
            continue;
        }
        used_l[li] = true;
        used_m[mi] = true;
        let m = &ms[mi];
        let sh = shapes[mi].take().expect("each mode assigned once");
        let b = &mut branches[live[li].branch];
        b.speed_index.push(si);
        b.frequency_rad_s.push(m.frequency_rad_s);
        b.decay_rate_1_s.push(m.decay_rate_1_s);
        b.mac.push(mac);
        let l0 = live[li].lambda;
        let w0 = live[li].speed;
        let d_change = l0.im.signum() != m.decay_rate_1_s.signum();
        let k_change = m.kind.family() == Family::Lateral
            && orders.iter().any(|&k| {
                let g0 = l0.re - k * w0;
                g0 != 0.0 && g0.signum() != (m.frequency_rad_s - k * w).signum()
            });
        if d_change || k_change {
            ends.insert(
                (live[li].branch, b.speed_index.len() - 1),
                (live[li].shape.clone(), sh.clone()),
            );
        }
        next_live.push(Live {
            branch: live[li].branch,
            kind: live[li].kind,
            dir: m.direction,
            shape: sh,
            lambda: C64::new(m.frequency_rad_s, m.decay_rate_1_s),
            speed: w,
        });
    }
    for (mi, m) in ms.iter().enumerate() {
        if used_m[mi] {
            continue;
        }
        let id = branches.len();
        branches.push(Branch {
            id,
            kind: m.kind,
            direction: m.direction,
            speed_index: vec![si],
            frequency_rad_s: vec![m.frequency_rad_s],
            decay_rate_1_s: vec![m.decay_rate_1_s],
            mac: vec![1.0],
        });
        next_live.push(Live {
            branch: id,
            kind: m.kind,
            dir: m.direction,
            shape: shapes[mi].take().expect("each mode once"),
            lambda: C64::new(m.frequency_rad_s, m.decay_rate_1_s),
            speed: w,
        });
    }
    *live = next_live;
}

/// Follows a branch to speed `w` by a full solve: the mode of the same family and direction
/// with the largest MAC to the reference shape.
fn follow<P: LinearPlant>(
    plant: &P,
    reference: &[C64],
    kind: ModeKind,
    dir: Direction,
    w: f64,
) -> Result<Option<(C64, Vec<C64>)>, P::Error> {
    let ms = plant.modes_at(w)?.modes.modes;
    let n = plant.n_bodies();
    let mut best: Option<(f64, C64, Vec<C64>)> = None;
    for m in ms {
        if m.kind.family() != kind.family() || m.direction != dir {
            continue;
        }
        let sh = lateral_shape(n, &m);
        let s = mac(reference, &sh);
        if best.as_ref().map(|b| s > b.0).unwrap_or(true) {
            best = Some((s, C64::new(m.frequency_rad_s, m.decay_rate_1_s), sh));
        }
    }
    Ok(best.map(|(_, l, s)| (l, s)))
}

/// Follows a branch to speed `w` from the bracket ends `a` and `b` (speeds, whirl speeds and
/// shapes): the one eigenpair refined from the whirl speed interpolated between the ends and the
/// shape at `a` ([`ModeSolver::refine`]), accepted when its shape matches one end's (MAC ≥ 0.8)
/// and its direction is the branch's; otherwise the full eigenproblem is solved
/// ([`follow`]).
#[allow(clippy::too_many_arguments)]
fn follow_fast<P: LinearPlant>(
    plant: &P,
    kind: ModeKind,
    dir: Direction,
    a: (f64, C64, &[C64]),
    b: (f64, C64, &[C64]),
    w: f64,
) -> Result<Option<(C64, Vec<C64>)>, P::Error> {
    let t = (w - a.0) / (b.0 - a.0);
    let guess = a.1 + (b.1 - a.1) * t;
    if let Some((l, sh)) = plant.refine(w, kind, guess, a.2) {
        let same_dir = match dir {
            Direction::Forward => l.re >= 0.0,
            Direction::Backward => l.re < 0.0,
            Direction::None => true,
        };
        if same_dir && mac(&sh, a.2).max(mac(&sh, b.2)) >= 0.8 {
            return Ok(Some((l, sh)));
        }
    }
    follow(plant, a.2, kind, dir, w)
}

/// One end of a bracket: speed (rad/s), value of the function, whirl speed and shape.
type End = (f64, f64, C64, Vec<C64>);

/// Root of `g(λ, ω)` along a branch between grid speeds `a` and `b`, by the Illinois variant of
/// regula falsi (superlinear, keeps the bracket), to a relative bracket width of 1e-9 or a
/// vanishing `g`; at every trial speed the branch's eigenpair is refined from the bracket ends
/// ([`follow_fast`]).
fn bisect<P: LinearPlant>(
    plant: &P,
    kind: ModeKind,
    dir: Direction,
    mut a: End,
    mut b: End,
    g: &dyn Fn(C64, f64) -> f64,
) -> Result<(f64, f64), P::Error> {
    let mut freq = f64::NAN;
    let mut side = 0i32;
    for _ in 0..100 {
        if (b.0 - a.0).abs() <= 1e-9 * b.0.abs().max(a.0.abs()).max(1e-300) {
            break;
        }
        let mut x = b.0 - b.1 * (b.0 - a.0) / (b.1 - a.1);
        if !x.is_finite() || x <= a.0.min(b.0) || x >= a.0.max(b.0) {
            x = 0.5 * (a.0 + b.0);
        }
        let Some((l, sh)) = follow_fast(plant, kind, dir, (a.0, a.2, &a.3), (b.0, b.2, &b.3), x)?
        else {
            break;
        };
        let gx = g(l, x);
        freq = l.re;
        if gx == 0.0 {
            return Ok((x, freq));
        }
        if gx.signum() == a.1.signum() {
            a = (x, gx, l, sh);
            if side == -1 {
                b.1 *= 0.5;
            }
            side = -1;
        } else {
            b = (x, gx, l, sh);
            if side == 1 {
                a.1 *= 0.5;
            }
            side = 1;
        }
    }
    Ok((0.5 * (a.0 + b.0), freq))
}

fn locate<P: LinearPlant>(
    plant: &P,
    c: &mut Campbell,
    orders: &[f64],
    ends: &Ends,
) -> Result<(), P::Error> {
    let n = plant.n_bodies();
    let mut thresholds = Vec::new();
    let mut critical = Vec::new();
    let noise = c.decay_noise_1_s;
    for br in &c.branches {
        // unresolved onsets: decay leaves the noise band downwards after being inside it
        let mut last_clear: Option<f64> = None; // sign of the last clearly signed point
        for p in 0..br.speed_index.len() {
            let d = br.decay_rate_1_s[p];
            if d.abs() <= noise {
                continue;
            }
            let sg = d.signum();
            let prev_in_band = p > 0 && br.decay_rate_1_s[p - 1].abs() <= noise;
            if sg < 0.0 && prev_in_band && last_clear != Some(-1.0) {
                thresholds.push(Crossing {
                    branch: br.id,
                    speed_rad_s: c.speeds_rad_s[br.speed_index[p]],
                    frequency_rad_s: br.frequency_rad_s[p],
                    kind: CrossingKind::Threshold {
                        becomes_unstable: true,
                    },
                    resolved: false,
                });
            }
            last_clear = Some(sg);
        }
        for p in 1..br.speed_index.len() {
            let (i0, i1) = (br.speed_index[p - 1], br.speed_index[p]);
            if i1 != i0 + 1 {
                continue;
            }
            let (w0, w1) = (c.speeds_rad_s[i0], c.speeds_rad_s[i1]);
            // the shapes at both ends, kept by the tracking (or, failing that, the shape at the
            // lower end by a re-solve there)
            let start = |w: f64, f0: f64| -> Result<Option<Shapes>, P::Error> {
                if let Some(e) = ends.get(&(br.id, p)) {
                    return Ok(Some(e.clone()));
                }
                let ms = plant.modes_at(w)?.modes.modes;
                Ok(ms
                    .iter()
                    .filter(|m| m.kind.family() == br.kind.family() && m.direction == br.direction)
                    .min_by(|a, b| {
                        (a.frequency_rad_s - f0)
                            .abs()
                            .total_cmp(&(b.frequency_rad_s - f0).abs())
                    })
                    .map(|m| (lateral_shape(n, m), lateral_shape(n, m))))
            };
            let lam = |j: usize| C64::new(br.frequency_rad_s[j], br.decay_rate_1_s[j]);
            let (d0, d1) = (br.decay_rate_1_s[p - 1], br.decay_rate_1_s[p]);
            if d0.abs() > noise && d1.abs() > noise && d0.signum() != d1.signum() {
                if let Some((sh0, sh1)) = start(w0, br.frequency_rad_s[p - 1])? {
                    let (ws, f) = bisect(
                        plant,
                        br.kind,
                        br.direction,
                        (w0, d0, lam(p - 1), sh0),
                        (w1, d1, lam(p), sh1),
                        &|l, _| l.im,
                    )?;
                    thresholds.push(Crossing {
                        branch: br.id,
                        speed_rad_s: ws,
                        frequency_rad_s: f,
                        kind: CrossingKind::Threshold {
                            becomes_unstable: d1 < 0.0,
                        },
                        resolved: true,
                    });
                }
            }
            // critical speeds matter for whirls that can resonate: skip heavily damped modes
            // (ζ > 0.3 at either end), whose frequency may hug k ω without a resonance
            let zeta = |j: usize| {
                let (f, d) = (br.frequency_rad_s[j], br.decay_rate_1_s[j]);
                d.abs() / f.hypot(d).max(1e-300)
            };
            if br.direction == Direction::Forward
                && br.kind.family() == Family::Lateral
                && zeta(p - 1) <= 0.3
                && zeta(p) <= 0.3
            {
                for &k in orders {
                    let g0 = br.frequency_rad_s[p - 1] - k * w0;
                    let g1 = br.frequency_rad_s[p] - k * w1;
                    if g0 != 0.0 && g0.signum() != g1.signum() {
                        if let Some((sh0, sh1)) = start(w0, br.frequency_rad_s[p - 1])? {
                            let (ws, f) = bisect(
                                plant,
                                br.kind,
                                br.direction,
                                (w0, g0, lam(p - 1), sh0),
                                (w1, g1, lam(p), sh1),
                                &|l, w| l.re - k * w,
                            )?;
                            critical.push(Crossing {
                                branch: br.id,
                                speed_rad_s: ws,
                                frequency_rad_s: f,
                                kind: CrossingKind::Critical { order: k },
                                resolved: true,
                            });
                        }
                    }
                }
            }
        }
    }
    thresholds.sort_by(|a, b| a.speed_rad_s.total_cmp(&b.speed_rad_s));
    critical.sort_by(|a, b| a.speed_rad_s.total_cmp(&b.speed_rad_s));
    c.thresholds = thresholds;
    c.critical = critical;
    Ok(())
}
