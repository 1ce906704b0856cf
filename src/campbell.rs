//! Campbell diagrams with mode tracking, instability thresholds and critical speeds.
//!
//! The linear model is built once ([`LinearModel::at_speed`] rescales its speed-proportional
//! parts), the modes are computed at every speed of a grid, and modes at neighbouring speeds are
//! joined into branches by their shapes: the modal assurance criterion
//! `MAC(a, b) = |aᴴ b|² / (|a|² |b|²)`, with a penalty on the jump of the whirl speed, between
//! modes of the same family (lateral, axial, torsional) and whirl direction. Shape continuity is
//! what keeps a branch right through a crossing (the frequencies cross, the shapes stay apart)
//! and through a veering (the frequencies repel and the shapes rotate into each other smoothly,
//! so each branch stays continuous in frequency).
//!
//! Instability thresholds (a decay rate crossing zero along a branch) and critical speeds (a
//! whirl speed crossing `k ω` along a forward branch with damping ratio at most 0.3) are
//! bracketed on the grid and located by regula falsi (Illinois) to a relative width of 1e-9,
//! re-solving the eigenproblem at each trial speed and following the branch by MAC.

use crate::linear::{modes_of, Direction, LinearError, LinearModel, Mode, ModeKind};
use crate::system::System;
use num_complex::Complex64 as C64;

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

/// A located crossing.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize, PartialEq)]
pub struct Crossing {
    /// Branch number.
    pub branch: usize,
    /// Speed of the crossing, rad/s.
    pub speed_rad_s: f64,
    /// Frequency of the branch there, rad/s.
    pub frequency_rad_s: f64,
    /// For thresholds: true when the mode becomes unstable with increasing speed.
    pub becomes_unstable: bool,
    /// For critical speeds: the excitation order `k` of `λ = k ω`.
    pub order: f64,
    /// Whether the crossing was located by root-finding (true) or the decay rate only rises
    /// out of the numerical noise band here (false: the mode is neutral within precision at
    /// lower speeds and this is the first grid speed where it is clearly unstable).
    pub resolved: bool,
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
}

fn family(k: ModeKind) -> u8 {
    match k {
        ModeKind::Translational | ModeKind::Rotational => 0,
        ModeKind::Axial => 1,
        ModeKind::Torsional => 2,
    }
}

/// Shapes of lateral modes at standstill are in the one-plane coordinates `(X, φy)`; this maps
/// them to the co-rotating circular shape in `(X, Y, φx, φy)`: `Y = −iX`, `φx = iφy`.
fn lateral_shape(sys: &System, m: &Mode) -> Vec<C64> {
    let n = sys.n_bodies();
    if family(m.kind) != 0 || m.shape.len() == 4 * n {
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

/// Modal assurance criterion of two complex shapes.
pub fn mac(a: &[C64], b: &[C64]) -> f64 {
    if a.len() != b.len() {
        return 0.0;
    }
    let dot: C64 = a.iter().zip(b).map(|(x, y)| x.conj() * y).sum();
    let na: f64 = a.iter().map(|x| x.norm_sqr()).sum();
    let nb: f64 = b.iter().map(|x| x.norm_sqr()).sum();
    if na == 0.0 || nb == 0.0 {
        0.0
    } else {
        dot.norm_sqr() / (na * nb)
    }
}

struct Live {
    branch: usize,
    kind: ModeKind,
    dir: Direction,
    shape: Vec<C64>,
    lambda: C64,
}

fn score(a: &Live, m: &Mode, shape: &[C64]) -> Option<f64> {
    if family(a.kind) != family(m.kind) || a.dir != m.direction {
        return None;
    }
    let l = C64::new(m.frequency_rad_s, m.decay_rate_1_s);
    let jump = (l - a.lambda).norm() / (a.lambda.norm() + l.norm() + 1e-300);
    Some(mac(&a.shape, shape) - 0.5 * jump)
}

/// The modes of `lm1` (built at any non-zero speed) at speed `omega`.
pub fn modes_at(sys: &System, lm1: &LinearModel, omega: f64) -> Result<Vec<Mode>, LinearError> {
    let lm = lm1.at_speed(omega);
    Ok(modes_of(sys, &lm, omega)?.modes)
}

/// Builds the Campbell diagram of `sys` on the speed grid `speeds` (ascending), with critical
/// speeds for the excitation `orders`.
pub fn campbell(sys: &System, speeds: &[f64], orders: &[f64]) -> Result<Campbell, LinearError> {
    let lm1 = LinearModel::new(sys, 1.0)?;
    let mut branches: Vec<Branch> = Vec::new();
    let mut live: Vec<Live> = Vec::new();
    for (si, &w) in speeds.iter().enumerate() {
        let ms = modes_at(sys, &lm1, w)?;
        let shapes: Vec<Vec<C64>> = ms.iter().map(|m| lateral_shape(sys, m)).collect();
        // greedy assignment by descending score
        let mut pairs: Vec<(f64, usize, usize)> = Vec::new();
        for (li, l) in live.iter().enumerate() {
            for (mi, m) in ms.iter().enumerate() {
                if let Some(s) = score(l, m, &shapes[mi]) {
                    pairs.push((s, li, mi));
                }
            }
        }
        pairs.sort_by(|a, b| b.0.total_cmp(&a.0));
        let mut used_l = vec![false; live.len()];
        let mut used_m = vec![false; ms.len()];
        let mut next_live = Vec::new();
        for (s, li, mi) in pairs {
            if used_l[li] || used_m[mi] || s < 0.2 {
                continue;
            }
            used_l[li] = true;
            used_m[mi] = true;
            let m = &ms[mi];
            let b = &mut branches[live[li].branch];
            b.speed_index.push(si);
            b.frequency_rad_s.push(m.frequency_rad_s);
            b.decay_rate_1_s.push(m.decay_rate_1_s);
            b.mac.push(mac(&live[li].shape, &shapes[mi]));
            next_live.push(Live {
                branch: live[li].branch,
                kind: live[li].kind,
                dir: m.direction,
                shape: shapes[mi].clone(),
                lambda: C64::new(m.frequency_rad_s, m.decay_rate_1_s),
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
                shape: shapes[mi].clone(),
                lambda: C64::new(m.frequency_rad_s, m.decay_rate_1_s),
            });
        }
        live = next_live;
    }
    let top = lm1
        .at_speed(speeds.iter().fold(0.0, |a: f64, b| a.max(b.abs())))
        .state_matrix();
    let mut c = Campbell {
        speeds_rad_s: speeds.to_vec(),
        branches,
        thresholds: Vec::new(),
        critical: Vec::new(),
        decay_noise_1_s: 10.0 * f64::EPSILON * top.amax(),
    };
    locate(sys, &lm1, &mut c, orders)?;
    Ok(c)
}

/// Follows branch `b` from its point `j` (speed index) to speed `w`: the mode of the same
/// family and direction with the largest MAC to the shape at `j`.
fn follow(
    sys: &System,
    lm1: &LinearModel,
    reference: &[C64],
    kind: ModeKind,
    dir: Direction,
    w: f64,
) -> Result<Option<(Mode, Vec<C64>)>, LinearError> {
    let ms = modes_at(sys, lm1, w)?;
    let mut best: Option<(f64, Mode, Vec<C64>)> = None;
    for m in ms {
        if family(m.kind) != family(kind) || m.direction != dir {
            continue;
        }
        let sh = lateral_shape(sys, &m);
        let s = mac(reference, &sh);
        if best.as_ref().map(|b| s > b.0).unwrap_or(true) {
            best = Some((s, m, sh));
        }
    }
    Ok(best.map(|(_, m, s)| (m, s)))
}

/// Root of `g(ω)` along a branch between grid speeds `a` (value `ga`) and `b` (value `gb`), by
/// the Illinois variant of regula falsi (superlinear, keeps the bracket), to a relative bracket
/// width of 1e-9 or a vanishing `g`; the eigenproblem is re-solved at every trial speed and the
/// branch followed by MAC from the bracket end on its side.
#[allow(clippy::too_many_arguments)]
fn bisect(
    sys: &System,
    lm1: &LinearModel,
    mut shape: Vec<C64>,
    kind: ModeKind,
    dir: Direction,
    (mut a, mut ga): (f64, f64),
    (mut b, mut gb): (f64, f64),
    g: &dyn Fn(&Mode, f64) -> f64,
) -> Result<(f64, f64), LinearError> {
    let mut freq = f64::NAN;
    let mut side = 0i32;
    for _ in 0..100 {
        if (b - a).abs() <= 1e-9 * b.abs().max(a.abs()).max(1e-300) {
            break;
        }
        let mut x = b - gb * (b - a) / (gb - ga);
        if !x.is_finite() || x <= a.min(b) || x >= a.max(b) {
            x = 0.5 * (a + b);
        }
        let Some((m, sh)) = follow(sys, lm1, &shape, kind, dir, x)? else {
            break;
        };
        let gx = g(&m, x);
        freq = m.frequency_rad_s;
        if gx == 0.0 {
            return Ok((x, freq));
        }
        if gx.signum() == ga.signum() {
            a = x;
            ga = gx;
            shape = sh;
            if side == -1 {
                gb *= 0.5;
            }
            side = -1;
        } else {
            b = x;
            gb = gx;
            if side == 1 {
                ga *= 0.5;
            }
            side = 1;
        }
    }
    Ok((0.5 * (a + b), freq))
}

fn locate(
    sys: &System,
    lm1: &LinearModel,
    c: &mut Campbell,
    orders: &[f64],
) -> Result<(), LinearError> {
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
                    becomes_unstable: true,
                    order: 0.0,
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
            // the shape at the lower end: re-solve there (branches store no shapes)
            let start = |w: f64, f0: f64| -> Result<Option<Vec<C64>>, LinearError> {
                let ms = modes_at(sys, lm1, w)?;
                Ok(ms
                    .iter()
                    .filter(|m| family(m.kind) == family(br.kind) && m.direction == br.direction)
                    .min_by(|a, b| {
                        (a.frequency_rad_s - f0)
                            .abs()
                            .total_cmp(&(b.frequency_rad_s - f0).abs())
                    })
                    .map(|m| lateral_shape(sys, m)))
            };
            let (d0, d1) = (br.decay_rate_1_s[p - 1], br.decay_rate_1_s[p]);
            if d0.abs() > noise && d1.abs() > noise && d0.signum() != d1.signum() {
                if let Some(sh) = start(w0, br.frequency_rad_s[p - 1])? {
                    let (ws, f) = bisect(
                        sys,
                        lm1,
                        sh,
                        br.kind,
                        br.direction,
                        (w0, d0),
                        (w1, d1),
                        &|m, _| m.decay_rate_1_s,
                    )?;
                    thresholds.push(Crossing {
                        branch: br.id,
                        speed_rad_s: ws,
                        frequency_rad_s: f,
                        becomes_unstable: d1 < 0.0,
                        order: 0.0,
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
                && family(br.kind) == 0
                && zeta(p - 1) <= 0.3
                && zeta(p) <= 0.3
            {
                for &k in orders {
                    let g0 = br.frequency_rad_s[p - 1] - k * w0;
                    let g1 = br.frequency_rad_s[p] - k * w1;
                    if g0 != 0.0 && g0.signum() != g1.signum() {
                        if let Some(sh) = start(w0, br.frequency_rad_s[p - 1])? {
                            let (ws, f) = bisect(
                                sys,
                                lm1,
                                sh,
                                br.kind,
                                br.direction,
                                (w0, g0),
                                (w1, g1),
                                &|m, w| m.frequency_rad_s - k * w,
                            )?;
                            critical.push(Crossing {
                                branch: br.id,
                                speed_rad_s: ws,
                                frequency_rad_s: f,
                                becomes_unstable: false,
                                order: k,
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
