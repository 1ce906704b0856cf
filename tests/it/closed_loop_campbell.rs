//! Closed-loop Campbell diagram of the shipped case-2 loop (attitude controller and damper,
//! 1 kHz) over 0–2000 rad/s, against dense closed-loop solves at single speeds.
//!
//! What the single-speed analysis shows (docs/control.md): with ideal controllers the pointing
//! controller's forward rotational mode is unstable at low spin (−0.71 1/s at 100 rad/s: its
//! torque `τ = k_p (−φy, φx)` is circulatory, and only gyroscopic stiffness makes it
//! stable) and every mode decays at 2000 rad/s (+0.086 1/s); sampled at 1 kHz the forward
//! translational mode turns unstable towards 2000 rad/s (−1.06 1/s).

use freerotor::analysis::linear::{Direction, ModeKind};
use freerotor::config::control::load_with_control;
use freerotor::control::analysis::{closed_loop_modes, discrete_modes};
use freerotor::control::campbell::{closed_loop_campbell, Loop};
use num_complex::Complex64 as C64;
use std::path::Path;

fn round2(x: f64) -> f64 {
    (x * 100.0).round() / 100.0
}

#[test]
fn case2_closed_loop_campbell_thresholds_agree_with_single_speed_solves() {
    let (cfg, spec) = load_with_control(Path::new("config/closed_loop_case2.toml")).unwrap();
    let (sys, spec) = (cfg.system.unwrap(), spec.unwrap());
    let speeds: Vec<f64> = (0..=200).map(|i| i as f64 * 10.0).collect();
    let c = closed_loop_campbell(&sys, &spec, &speeds, true).unwrap();
    // every continuous mode tracked over the whole range (8: no mode lost or split)
    assert_eq!(c.branches.len(), 8);
    assert!(c
        .branches
        .iter()
        .all(|b| b.speed_index.len() == speeds.len()));
    // the grid values are the single-speed analysis
    let least = |w: f64| {
        closed_loop_modes(&sys, &spec, w)
            .unwrap()
            .modes
            .iter()
            .map(|m| m.decay_rate_1_s)
            .fold(f64::INFINITY, f64::min)
    };
    assert_eq!(c.least_decay_continuous_1_s[10], least(100.0));
    assert_eq!(round2(c.least_decay_continuous_1_s[10]), -0.71);
    assert_eq!(round2(c.least_decay_continuous_1_s[200]), 0.09);
    assert_eq!(round2(c.least_decay_sampled_1_s[200].unwrap()), -1.06);
    let unstable_at_100 = closed_loop_modes(&sys, &spec, 100.0)
        .unwrap()
        .modes
        .into_iter()
        .min_by(|a, b| a.decay_rate_1_s.total_cmp(&b.decay_rate_1_s))
        .unwrap();
    assert_eq!(
        (unstable_at_100.kind, unstable_at_100.direction),
        (ModeKind::Rotational, Direction::Forward)
    );

    // one threshold per loop of the pointing mode (stable from ~171 rad/s on), one of the
    // sampled loop's forward translational mode (unstable from ~1903 rad/s on)
    let of = |l: Loop| {
        c.thresholds
            .iter()
            .filter(|t| t.of == l)
            .collect::<Vec<_>>()
    };
    let (cont, samp) = (of(Loop::Continuous), of(Loop::Sampled));
    assert_eq!(cont.len(), 1, "{:?}", c.thresholds);
    assert_eq!(samp.len(), 2, "{:?}", c.thresholds);
    assert!(c.thresholds.iter().all(|t| t.resolved));
    let br = |t: &freerotor::control::campbell::Threshold| &c.branches[t.branch];
    assert_eq!(br(cont[0]).kind, ModeKind::Rotational);
    assert!(!cont[0].becomes_unstable);
    let late = samp.iter().find(|t| t.becomes_unstable).unwrap();
    assert_eq!(
        (br(late).kind, br(late).direction),
        (ModeKind::Translational, Direction::Forward)
    );
    assert!(late.speed_rad_s > 1800.0 && late.speed_rad_s < 2000.0);

    // each threshold located to 1e-6: dense solves at 1e-6 either side give decay rates of the
    // mode (nearest the threshold's frequency, same kind and direction) of opposite signs, the
    // sign change in the stated sense
    for t in &c.thresholds {
        let b = br(t);
        let decay = |w: f64| -> f64 {
            let target = C64::new(t.frequency_rad_s, 0.0);
            match t.of {
                Loop::Continuous => {
                    closed_loop_modes(&sys, &spec, w)
                        .unwrap()
                        .modes
                        .into_iter()
                        .filter(|m| m.kind == b.kind && m.direction == b.direction)
                        .min_by(|x, y| {
                            (x.frequency_rad_s - t.frequency_rad_s)
                                .abs()
                                .total_cmp(&(y.frequency_rad_s - t.frequency_rad_s).abs())
                        })
                        .unwrap()
                        .decay_rate_1_s
                }
                Loop::Sampled => {
                    discrete_modes(&sys, &spec, w, 1.0, &[0, 0])
                        .unwrap()
                        .into_iter()
                        .min_by(|x, y| {
                            (x.lambda - target)
                                .re
                                .abs()
                                .total_cmp(&(y.lambda - target).re.abs())
                        })
                        .unwrap()
                        .lambda
                        .im
                }
            }
        };
        let (below, above) = (
            decay(t.speed_rad_s * (1.0 - 1e-6)),
            decay(t.speed_rad_s * (1.0 + 1e-6)),
        );
        if t.becomes_unstable {
            assert!(below > 0.0 && above < 0.0, "{t:?}: {below:e} {above:e}");
        } else {
            assert!(below < 0.0 && above > 0.0, "{t:?}: {below:e} {above:e}");
        }
    }
}
