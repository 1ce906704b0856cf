//! How much the optimum's parameters matter ([`ParameterSensitivity`]: the intervals within
//! 1 % and 5 % of its objective, and the digits they justify), and the designed loop's
//! sensitivity functions at the plant input over the range (their ISO 14839-3 zones).

use super::{from_unit, to_unit, DesignError, Evaluation, Evaluator};
use serde::Serialize;

/// How far one continuous parameter of the optimum may move, the others held, before the
/// objective falls by 1 % and by 5 % of its magnitude: the digits of the designed value that
/// matter.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ParameterSensitivity {
    /// The parameter's path.
    pub path: String,
    /// Its designed value.
    pub value: f64,
    /// The interval about it (within the allowed ones) where the objective stays within 1 %
    /// of the optimum's.
    pub within_1_percent: [f64; 2],
    /// The same within 5 %.
    pub within_5_percent: [f64; 2],
    /// The value rounded to the significant digits the 1 % interval justifies.
    pub shown: f64,
    /// Those digits.
    pub digits: usize,
}

/// Unit-coordinate steps of the march along a parameter, and bisections of each end.
const SENSITIVITY_STEP: f64 = 0.02;
const SENSITIVITY_BISECTIONS: usize = 12;

/// The sensitivity of the optimum `best` to its continuous parameter `i` (the objective
/// alone, from the linear analysis: the costly constraints are not run again).
pub(super) fn sensitivity_of(
    ev: &Evaluator<'_>,
    best: &Evaluation,
    i: usize,
) -> Result<ParameterSensitivity, DesignError> {
    let a = &ev.problem.parameters[i].allowed;
    let t0 = to_unit(a, best.values[i]);
    let f0 = best.least_decay_1_s;
    let at = |t: f64| -> Result<f64, DesignError> {
        let mut v = best.values.clone();
        v[i] = from_unit(a, t);
        Ok(ev.evaluate_with(&v, false)?.least_decay_1_s)
    };
    let mut ends = [[t0; 2]; 2];
    for (k, frac) in [0.01, 0.05].into_iter().enumerate() {
        let keeps = |f: f64| f.is_finite() && f >= f0 - frac * f0.abs();
        for (side, dir) in [-1.0f64, 1.0].into_iter().enumerate() {
            // march out until the objective falls below the level or the end is reached
            let (mut inside, mut outside) = (t0, None);
            let mut t = t0;
            loop {
                let next = (t + dir * SENSITIVITY_STEP).clamp(0.0, 1.0);
                if next == t {
                    break;
                }
                if keeps(at(next)?) {
                    inside = next;
                    t = next;
                } else {
                    outside = Some(next);
                    break;
                }
            }
            if let Some(mut out) = outside {
                for _ in 0..SENSITIVITY_BISECTIONS {
                    let mid = 0.5 * (inside + out);
                    if keeps(at(mid)?) {
                        inside = mid;
                    } else {
                        out = mid;
                    }
                }
            }
            ends[k][side] = inside;
        }
    }
    let interval = |e: [f64; 2]| {
        let (x, y) = (from_unit(a, e[0]), from_unit(a, e[1]));
        [x.min(y), x.max(y)]
    };
    let w1 = interval(ends[0]);
    let value = best.values[i];
    let width = w1[1] - w1[0];
    let digits = if width > 0.0 && value != 0.0 {
        (((value.abs() / width).log10().ceil()) as i64 + 1).clamp(1, 17) as usize
    } else {
        17
    };
    let shown = format!("{:.*e}", digits - 1, value)
        .parse::<f64>()
        .unwrap_or(value);
    Ok(ParameterSensitivity {
        path: ev.problem.parameters[i].path.clone(),
        value,
        within_1_percent: w1,
        within_5_percent: interval(ends[1]),
        shown,
        digits,
    })
}

/// The designed loop's sensitivity peaks at the first, a quarter, half, three quarters and
/// the last speed of the range, and at the worst speed.
pub(super) fn sensitivity_margins(
    ev: &Evaluator<'_>,
    best: &Evaluation,
) -> Result<Vec<crate::control::sensitivity::LoopSensitivity>, DesignError> {
    let pb = ev.problem;
    let n = pb.speeds_rad_s.len();
    let mut speeds: Vec<f64> = [0, n / 4, n / 2, 3 * n / 4, n - 1]
        .iter()
        .map(|&i| pb.speeds_rad_s[i])
        .collect();
    if best.worst_speed_rad_s.is_finite() {
        speeds.push(best.worst_speed_rad_s);
    }
    speeds.sort_by(f64::total_cmp);
    speeds.dedup();
    let pt = ev.build(&best.values)?;
    let cl = ev.closed_loop(&pt, &best.values)?;
    speeds
        .iter()
        .map(|&w| {
            crate::control::sensitivity::LoopSensitivity::of(&cl, w, pb.sampled)
                .map_err(ev.analysis_err(&best.values, w))
        })
        .collect()
}
