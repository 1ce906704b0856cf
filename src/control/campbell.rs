//! Closed-loop Campbell diagrams: the modes of the loop linearized about steady spin
//! ([`super::analysis`]) over a range of spin speeds, continuous (ideal controllers) and sampled
//! (zero-order hold at the control rates), tracked into branches, with the speeds where a
//! branch's decay rate changes sign located by root-finding.
//!
//! The closed loop is solved densely at each speed (it is meant for the systems a controller is
//! designed on: a few bodies). A branch follows one continuous-loop mode: from one speed to the
//! next it takes the mode of the same kind and direction nearest the branch's linear
//! extrapolation (greedy, nearest pairs first); its sampled counterpart at each speed is the
//! sampled-loop eigenvalue nearest it (frequencies compared modulo the aliasing `2π/T_h`).
//! A threshold is bracketed where a branch's decay rate changes sign between grid speeds and
//! located by the Illinois variant of regula falsi on the decay rate of the mode nearest the
//! interpolated whirl speed, to a relative speed tolerance of `1e-10`.

use super::analysis::{closed_loop_modes, discrete_modes, hyperperiod};
use super::{ControlError, ControlSpec};
use crate::analysis::linear::{Direction, ModeKind};
use crate::model::system::System;
use num_complex::Complex64 as C64;

/// Which loop.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Loop {
    /// Ideal (continuous-time) controllers.
    Continuous,
    /// Sampled controllers, zero-order hold, configured delays.
    Sampled,
}

/// One tracked closed-loop mode.
#[derive(Clone, Debug)]
pub struct Branch {
    /// Branch number.
    pub id: usize,
    /// Kind of the continuous-loop mode.
    pub kind: ModeKind,
    /// Whirl direction.
    pub direction: Direction,
    /// Grid speeds where the branch exists (indices into the diagram's speeds).
    pub speed_index: Vec<usize>,
    /// Continuous loop: whirl speed `λ = frequency + i decay rate` at those speeds.
    pub continuous: Vec<C64>,
    /// Sampled loop at the same speeds (`None` where no sampled eigenvalue was paired).
    pub sampled: Vec<Option<C64>>,
}

/// A speed where a branch's decay rate changes sign.
#[derive(Clone, Copy, Debug, serde::Serialize)]
pub struct Threshold {
    /// Branch.
    pub branch: usize,
    /// Loop.
    pub of: Loop,
    /// Spin speed, rad/s.
    pub speed_rad_s: f64,
    /// Frequency of the mode there, rad/s.
    pub frequency_rad_s: f64,
    /// Whether the mode turns unstable with rising speed (else it turns stable).
    pub becomes_unstable: bool,
    /// Whether the root-finding converged (else the grid bracket's midpoint).
    pub resolved: bool,
}

/// A closed-loop Campbell diagram.
#[derive(Clone, Debug)]
pub struct ClosedLoopCampbell {
    /// Grid speeds, rad/s.
    pub speeds_rad_s: Vec<f64>,
    /// Branches.
    pub branches: Vec<Branch>,
    /// Least decay rate at each speed, continuous loop, 1/s.
    pub least_decay_continuous_1_s: Vec<f64>,
    /// Least decay rate at each speed, sampled loop, 1/s (`None` without controllers).
    pub least_decay_sampled_1_s: Vec<Option<f64>>,
    /// Thresholds of both loops, by speed.
    pub thresholds: Vec<Threshold>,
}

/// The modes of both loops at one speed.
struct AtSpeed {
    cont: Vec<(ModeKind, Direction, C64)>,
    sampled: Vec<C64>,
}

fn solve(sys: &System, spec: &ControlSpec, w: f64, sampled: bool) -> Result<AtSpeed, ControlError> {
    let cont = closed_loop_modes(sys, spec, w)?
        .modes
        .into_iter()
        .map(|m| {
            (
                m.kind,
                m.direction,
                C64::new(m.frequency_rad_s, m.decay_rate_1_s),
            )
        })
        .collect();
    let nc = spec.dampers.len() + spec.attitude.is_some() as usize;
    let sampled = if sampled && nc > 0 {
        discrete_modes(sys, spec, w, 1.0, &vec![0; nc])?
            .into_iter()
            .map(|m| m.lambda)
            .collect()
    } else {
        Vec::new()
    };
    Ok(AtSpeed { cont, sampled })
}

/// Distance of whirl speeds with frequencies compared modulo `alias` (none where infinite).
pub fn aliased_distance(x: C64, y: C64, alias: f64) -> f64 {
    let mut df = x.re - y.re;
    if alias.is_finite() {
        df -= alias * (df / alias).round();
    }
    df.hypot(x.im - y.im)
}

/// Greedy pairing of `a` with `b`: nearest pairs first, where `ok`.
pub fn pair_nearest(
    a: &[C64],
    b: &[C64],
    dist: impl Fn(C64, C64) -> f64,
    ok: impl Fn(usize, usize) -> bool,
) -> Vec<Option<usize>> {
    let mut cand: Vec<(f64, usize, usize)> = Vec::new();
    for (i, x) in a.iter().enumerate() {
        for (j, y) in b.iter().enumerate() {
            if ok(i, j) {
                cand.push((dist(*x, *y), i, j));
            }
        }
    }
    cand.sort_by(|p, q| p.0.total_cmp(&q.0));
    let mut out = vec![None; a.len()];
    let mut used = vec![false; b.len()];
    for (_, i, j) in cand {
        if out[i].is_none() && !used[j] {
            out[i] = Some(j);
            used[j] = true;
        }
    }
    out
}

/// The closed-loop Campbell diagram of `spec` on `sys` over `speeds` (ascending), with the
/// sampled loop when `sampled`.
pub fn closed_loop_campbell(
    sys: &System,
    spec: &ControlSpec,
    speeds: &[f64],
    sampled: bool,
) -> Result<ClosedLoopCampbell, ControlError> {
    let alias = hyperperiod(spec).map_or(f64::INFINITY, |t| std::f64::consts::TAU / t);
    let mut branches: Vec<Branch> = Vec::new();
    let mut least_c = Vec::with_capacity(speeds.len());
    let mut least_s = Vec::with_capacity(speeds.len());
    let mut live: Vec<usize> = Vec::new(); // branches present at the previous speed
    for (si, &w) in speeds.iter().enumerate() {
        let at = solve(sys, spec, w, sampled)?;
        least_c.push(at.cont.iter().map(|m| m.2.im).fold(f64::INFINITY, f64::min));
        least_s.push((!at.sampled.is_empty()).then(|| {
            at.sampled
                .iter()
                .map(|l| l.im)
                .fold(f64::INFINITY, f64::min)
        }));
        // predicted whirl speed of each live branch at this speed
        let pred: Vec<C64> = live
            .iter()
            .map(|&b| {
                let br = &branches[b];
                let n = br.continuous.len();
                if n >= 2 && br.speed_index[n - 2] + 1 == br.speed_index[n - 1] {
                    let (i1, i0) = (br.speed_index[n - 1], br.speed_index[n - 2]);
                    let t = (w - speeds[i1]) / (speeds[i1] - speeds[i0]);
                    br.continuous[n - 1] + (br.continuous[n - 1] - br.continuous[n - 2]) * t
                } else {
                    br.continuous[n - 1]
                }
            })
            .collect();
        let lam: Vec<C64> = at.cont.iter().map(|m| m.2).collect();
        let pairs = pair_nearest(
            &pred,
            &lam,
            |x, y| (x - y).norm(),
            |i, j| {
                let br = &branches[live[i]];
                br.kind == at.cont[j].0 && br.direction == at.cont[j].1
            },
        );
        let to_sampled = pair_nearest(
            &lam,
            &at.sampled,
            |x, y| aliased_distance(x, y, alias),
            |_, _| true,
        );
        let mut taken = vec![None; lam.len()];
        for (i, p) in pairs.iter().enumerate() {
            if let Some(j) = p {
                taken[*j] = Some(live[i]);
            }
        }
        let mut next_live = Vec::with_capacity(lam.len());
        for (j, m) in at.cont.iter().enumerate() {
            let b = match taken[j] {
                Some(b) => b,
                None => {
                    branches.push(Branch {
                        id: branches.len(),
                        kind: m.0,
                        direction: m.1,
                        speed_index: Vec::new(),
                        continuous: Vec::new(),
                        sampled: Vec::new(),
                    });
                    branches.len() - 1
                }
            };
            let br = &mut branches[b];
            br.speed_index.push(si);
            br.continuous.push(m.2);
            br.sampled.push(to_sampled[j].map(|k| at.sampled[k]));
            next_live.push(b);
        }
        live = next_live;
    }
    let mut thresholds = Vec::new();
    for br in &branches {
        for p in 1..br.speed_index.len() {
            let (i0, i1) = (br.speed_index[p - 1], br.speed_index[p]);
            if i1 != i0 + 1 {
                continue;
            }
            let ends = [
                (
                    Loop::Continuous,
                    Some(br.continuous[p - 1]),
                    Some(br.continuous[p]),
                ),
                (Loop::Sampled, br.sampled[p - 1], br.sampled[p]),
            ];
            for (of, a, b) in ends {
                let (Some(a), Some(b)) = (a, b) else { continue };
                if a.im.signum() == b.im.signum() || a.im == 0.0 || b.im == 0.0 {
                    continue;
                }
                let t = locate(sys, spec, br, of, alias, (speeds[i0], a), (speeds[i1], b))?;
                thresholds.push(t);
            }
        }
    }
    thresholds.sort_by(|a, b| a.speed_rad_s.total_cmp(&b.speed_rad_s));
    Ok(ClosedLoopCampbell {
        speeds_rad_s: speeds.to_vec(),
        branches,
        least_decay_continuous_1_s: least_c,
        least_decay_sampled_1_s: least_s,
        thresholds,
    })
}

/// The whirl speed at `w` of the branch's mode: the mode of `of` nearest `guess` (of the same
/// kind and direction in the continuous loop).
fn mode_at(
    sys: &System,
    spec: &ControlSpec,
    br: &Branch,
    of: Loop,
    alias: f64,
    w: f64,
    guess: C64,
) -> Result<Option<C64>, ControlError> {
    Ok(match of {
        Loop::Continuous => solve(sys, spec, w, false)?
            .cont
            .into_iter()
            .filter(|m| m.0 == br.kind && m.1 == br.direction)
            .map(|m| m.2)
            .min_by(|x, y| (x - guess).norm().total_cmp(&(y - guess).norm())),
        Loop::Sampled => {
            let nc = spec.dampers.len() + spec.attitude.is_some() as usize;
            discrete_modes(sys, spec, w, 1.0, &vec![0; nc])?
                .into_iter()
                .map(|m| m.lambda)
                .min_by(|x, y| {
                    aliased_distance(*x, guess, alias)
                        .total_cmp(&aliased_distance(*y, guess, alias))
                })
        }
    })
}

/// Illinois regula falsi on the decay rate between `(w0, l0)` and `(w1, l1)` of opposite signs.
fn locate(
    sys: &System,
    spec: &ControlSpec,
    br: &Branch,
    of: Loop,
    alias: f64,
    (mut w0, mut l0): (f64, C64),
    (mut w1, mut l1): (f64, C64),
) -> Result<Threshold, ControlError> {
    let becomes_unstable = l0.im > 0.0;
    let (mut f0, mut f1) = (l0.im, l1.im);
    let mut side = 0;
    for _ in 0..100 {
        if (w1 - w0).abs() <= 1e-10 * w0.abs().max(w1.abs()).max(1e-300) {
            let w = 0.5 * (w0 + w1);
            return Ok(Threshold {
                branch: br.id,
                of,
                speed_rad_s: w,
                frequency_rad_s: 0.5 * (l0.re + l1.re),
                becomes_unstable,
                resolved: true,
            });
        }
        let w = (w0 * f1 - w1 * f0) / (f1 - f0);
        let w = if w > w0.min(w1) && w < w0.max(w1) {
            w
        } else {
            0.5 * (w0 + w1)
        };
        let t = (w - w0) / (w1 - w0);
        let guess = l0 + (l1 - l0) * t;
        let Some(l) = mode_at(sys, spec, br, of, alias, w, guess)? else {
            break;
        };
        let f = l.im;
        if f == 0.0 {
            return Ok(Threshold {
                branch: br.id,
                of,
                speed_rad_s: w,
                frequency_rad_s: l.re,
                becomes_unstable,
                resolved: true,
            });
        }
        if f.signum() == f0.signum() {
            (w0, l0, f0) = (w, l, f);
            if side == -1 {
                f1 *= 0.5;
            }
            side = -1;
        } else {
            (w1, l1, f1) = (w, l, f);
            if side == 1 {
                f0 *= 0.5;
            }
            side = 1;
        }
    }
    Ok(Threshold {
        branch: br.id,
        of,
        speed_rad_s: 0.5 * (w0 + w1),
        frequency_rad_s: 0.5 * (l0.re + l1.re),
        becomes_unstable,
        resolved: false,
    })
}
