//! Figures 4–9: the nonlinear, both semi-linearized and the linearized models agree in the small.
//!
//! The runs of the figures, for every Table 2 case, at initial conditions scaled
//! down a hundredfold.

use freerotor::numerics::integrate::SimOptions;
use freerotor::reference::twin::{paper_case, paper_initial_state};
use freerotor::reproduce::figures::{run_models, whirl_frequency, DEFAULT_MODELS};

#[test]
fn all_models_agree_in_the_small() {
    for case in 1..=4 {
        let sys = paper_case(case);
        let mut y0 = paper_initial_state(case);
        for i in 0..12 {
            if i % 6 != 5 {
                y0[i] /= 100.0;
                y0[12 + i] /= 100.0;
            }
        }
        let opts = SimOptions {
            duration_s: 0.1,
            sample_dt_s: 1e-5,
            rtol: 1e-11,
            atol: 1e-15,
            ..Default::default()
        };
        let runs = run_models(&sys, &y0, &opts, 85f64.to_radians(), &DEFAULT_MODELS).unwrap();
        let (nl, rest) = runs.split_first().unwrap();
        let amp = nl
            .traj
            .y
            .iter()
            .flat_map(|y| [y[3].abs(), y[4].abs(), y[9].abs(), y[10].abs()])
            .fold(0.0, f64::max);
        for r in rest {
            let f = r.whirl_rad_s;
            assert!(
                (f - nl.whirl_rad_s).abs() <= 1e-3 * nl.whirl_rad_s.abs(),
                "case {case} {}: whirl {f} vs nonlinear {}",
                r.model,
                nl.whirl_rad_s
            );
            assert_eq!(r.traj.t.len(), nl.traj.t.len());
            for (a, b) in nl.traj.y.iter().zip(&r.traj.y) {
                for k in [3, 4, 9, 10] {
                    assert!(
                        (a[k] - b[k]).abs() <= 0.01 * amp,
                        "case {case} {}: coordinate {k} differs by {} (amplitude {amp})",
                        r.model,
                        (a[k] - b[k]).abs()
                    );
                }
            }
        }
        // the measurement is meaningful: the whirl is the forward precession
        assert!(whirl_frequency(&nl.traj, 0) > 0.0);
    }
}
