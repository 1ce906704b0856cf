//! The fast paths of the closed loop give the trajectory of the plain ones.
//!
//! The damper's unconstrained shortcut gives that of Clarabel, and the rate-scaled tolerances
//! (rates against `atol · Ω`) that of a much tighter uniform tolerance.

use freerotor::control::closed_loop::{rate_atol_scale, relative_lateral_amplitude, LoopOptions};
use freerotor::control::damper::QpStatus;
use freerotor::control::ClosedLoopResult;

use crate::common::closed_loop_case as load;

use crate::common::run_closed_loop as run;

/// Relative lateral displacement of the centres, `(X₂ − X₁, Y₂ − Y₁)`, per row.
fn rel_disp(res: &ClosedLoopResult) -> Vec<[f64; 2]> {
    res.traj
        .y
        .iter()
        .map(|y| [y[6] - y[0], y[7] - y[1]])
        .collect()
}

/// Largest difference of two runs' relative displacements, over `|r(0)|`; and the largest
/// difference relative to `|r(t)|` while `|r(t)| > 1e-3 |r(0)|`.
fn difference(a: &ClosedLoopResult, b: &ClosedLoopResult) -> (f64, f64) {
    let (ra, rb) = (rel_disp(a), rel_disp(b));
    assert_eq!(ra.len(), rb.len());
    let r0 = ra[0][0].hypot(ra[0][1]);
    let (mut e0, mut erel) = (0.0f64, 0.0f64);
    for (p, q) in ra.iter().zip(&rb) {
        let d = (p[0] - q[0]).hypot(p[1] - q[1]);
        let r = p[0].hypot(p[1]);
        e0 = e0.max(d / r0);
        if r > 1e-3 * r0 {
            erel = erel.max(d / r);
        }
    }
    (e0, erel)
}

/// Case 2, 2 s closed loop: with the shortcut every step of the small whirl is unconstrained,
/// and the trajectory is that of Clarabel at every step (to Clarabel's accuracy).
#[test]
fn shortcut_closed_loop_matches_clarabel() {
    let (sys, y0, spec, (rtol, atol)) = load(2);
    let opts = LoopOptions {
        duration_s: 2.0,
        rtol,
        atol,
        atol_scale: rate_atol_scale(&sys, 1000.0),
        ..LoopOptions::default()
    };
    let qp = run(&sys, &y0, &spec, &opts, false);
    let fast = run(&sys, &y0, &spec, &opts, true);
    assert!(qp.qp_status.iter().all(|r| r[0] == Some(QpStatus::Solved)));
    assert!(fast
        .qp_status
        .iter()
        .all(|r| r[0] == Some(QpStatus::Unconstrained)));
    let (e0, erel) = difference(&qp, &fast);
    assert!(e0 < 1e-8 && erel < 1e-5, "{e0:e} {erel:e}");
    let a = relative_lateral_amplitude(&sys, &fast.traj, 0, 1);
    assert!(a[a.len() - 1] < 1e-6 * a[0]);
}

/// The convergence check of docs/control.md: case 2, 2 s closed loop. The configured
/// tolerances with the rates measured against `atol · Ω` (`Ω` = 1000 rad/s) give the
/// trajectory of a uniform `rtol = 1e-12, atol = 1e-18` run to 1e-8 of the initial offset
/// (and to 1e-5 of the current whirl while it exceeds 1e-3 of the initial offset), like the
/// configured uniform tolerances, with about 40 % fewer right-hand-side evaluations.
#[test]
fn rate_scaled_atol_converges() {
    let (sys, y0, spec, (rtol, atol)) = load(2);
    let uniform = LoopOptions {
        duration_s: 2.0,
        rtol,
        atol,
        ..LoopOptions::default()
    };
    let scaled = LoopOptions {
        atol_scale: rate_atol_scale(&sys, 1000.0),
        ..uniform.clone()
    };
    let tight = LoopOptions {
        rtol: 1e-12,
        atol: 1e-18,
        ..uniform.clone()
    };
    let reference = run(&sys, &y0, &spec, &tight, true);
    let u = run(&sys, &y0, &spec, &uniform, true);
    let s = run(&sys, &y0, &spec, &scaled, true);
    let (eu0, eurel) = difference(&reference, &u);
    let (es0, esrel) = difference(&reference, &s);
    assert!(eu0 < 1e-8 && eurel < 1e-5, "uniform: {eu0:e} {eurel:e}");
    assert!(es0 < 1e-8 && esrel < 1e-5, "scaled: {es0:e} {esrel:e}");
    assert!(
        (s.n_eval as f64) < 0.7 * u.n_eval as f64,
        "evaluations: scaled {}, uniform {}",
        s.n_eval,
        u.n_eval
    );
}
