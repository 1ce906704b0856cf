//! Reproduction of the paper's tables and figures, side by side with the printed values.
//!
//! Table 1 conventions (see `docs/validation.md`): both models start on the steady whirl orbit of
//! the linear model at the initial speed (θ = 0, Z = 0, Ż = 0); the run lasts 1 s; the orbit
//! radius is the largest `|X + iY|` of the centre of mass G over the run; `Δω` is the initial
//! speed minus the mean spin speed over the last revolution before t = 1 s; `z_max` is the
//! largest `|Z|` of G. The "linear" model is eq. (2) with the drag of eq. (3).

use crate::fixed_rotor::{FixedRotor, LinearFixedRotor};
use crate::integrate::{integrate, IntegrateError, SimOptions, Trajectory};
use crate::report::Row;
use crate::system::{Formulation, Model};

/// Metrics of one fixed-rotor run.
#[derive(Clone, Copy, Debug, serde::Serialize)]
pub struct FixedRunMetrics {
    /// Largest orbit radius of G, m.
    pub orbit_radius_m: f64,
    /// `Δω/ω₀` after the run.
    pub dw_over_w: f64,
    /// Largest |Z|, m.
    pub z_max_m: f64,
}

/// Metrics of a fixed-rotor trajectory started at speed `w0`.
pub fn fixed_metrics(traj: &Trajectory, w0: f64) -> FixedRunMetrics {
    let n = traj.t.len();
    let period = 2.0 * std::f64::consts::PI / w0;
    let t_end = traj.t[n - 1];
    let j = traj
        .t
        .iter()
        .rposition(|t| *t <= t_end - period + 1e-12)
        .unwrap_or(0);
    let w_mean = (traj.y[n - 1][5] - traj.y[j][5]) / (t_end - traj.t[j]);
    FixedRunMetrics {
        orbit_radius_m: traj.y.iter().map(|y| y[0].hypot(y[1])).fold(0.0, f64::max),
        dw_over_w: (w0 - w_mean) / w0,
        z_max_m: traj.y.iter().map(|y| y[2].abs()).fold(0.0, f64::max),
    }
}

/// The six rows of Table 1: (ε in m, speed in rpm, paper values
/// `r_lin, r_nl` (µm), `dw_lin, dw_nl`, `z_lin, z_nl` (µm)).
pub const TABLE1: [(f64, f64, [f64; 6]); 6] = [
    (1e-6, 9000.0, [28.8, 28.8, 0.94e-6, 1.12e-6, 0.0, 1.14e-4]),
    (1e-6, 9200.0, [42.6, 42.6, 2.11e-6, 2.35e-6, 0.0, 3.07e-4]),
    (100e-6, 9000.0, [2880.0, 2880.0, 6.8e-3, 7.7e-3, 0.0, 1.14]),
    (
        100e-6,
        9200.0,
        [4260.0, 4260.0, 21.1e-3, 23.5e-3, 0.0, 3.08],
    ),
    (1e-3, 9000.0, [28800.0, 28800.0, 0.074, 0.074, 0.0, 114.0]),
    (1e-3, 9200.0, [45500.0, 44200.0, 0.094, 0.108, 0.0, 308.0]),
];

/// Integration settings of the Table 1 runs.
pub fn table1_options() -> SimOptions {
    SimOptions {
        duration_s: 1.0,
        sample_dt_s: 1e-5,
        rtol: 1e-11,
        atol: 1e-14,
        ..Default::default()
    }
}

/// Runs one fixed-rotor case in the nonlinear and linear-drag models.
pub fn fixed_case(
    rotor: &FixedRotor,
    w0: f64,
    opts: &SimOptions,
) -> Result<(Trajectory, Trajectory), IntegrateError> {
    let y0 = rotor.steady_state(w0, 0.0);
    let sys = rotor.system();
    let nl = integrate(&Model::new(&sys, Formulation::Nonlinear), 0.0, &y0, opts)?;
    let lin = integrate(&LinearFixedRotor::new(rotor.clone(), true), 0.0, &y0, opts)?;
    Ok((nl, lin))
}

/// Table 1, every printed number beside freerotor's.
pub fn table1(opts: &SimOptions) -> Result<Vec<Row>, IntegrateError> {
    let results: Vec<_> = std::thread::scope(|s| {
        let handles: Vec<_> = TABLE1
            .iter()
            .map(|(eps, rpm, _)| {
                s.spawn(move || {
                    let w0 = rpm * std::f64::consts::PI / 30.0;
                    let rotor = FixedRotor::paper(*eps);
                    fixed_case(&rotor, w0, opts)
                        .map(|(nl, lin)| (fixed_metrics(&lin, w0), fixed_metrics(&nl, w0)))
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().expect("worker"))
            .collect()
    });
    let mut rows = Vec::new();
    for ((eps, rpm, paper), res) in TABLE1.iter().zip(results) {
        let (lin, nl) = res?;
        let case = format!("eps={}um,{}rpm", eps * 1e6, rpm);
        let q = [
            (
                "orbit_radius_um",
                lin.orbit_radius_m * 1e6,
                nl.orbit_radius_m * 1e6,
            ),
            ("dw_over_w_1s", lin.dw_over_w, nl.dw_over_w),
            ("z_max_um", lin.z_max_m * 1e6, nl.z_max_m * 1e6),
        ];
        for (i, (name, vl, vn)) in q.iter().enumerate() {
            rows.push(Row::new(
                "table1",
                &case,
                name,
                "linear",
                Some(paper[2 * i]),
                *vl,
            ));
            rows.push(Row::new(
                "table1",
                &case,
                name,
                "nonlinear",
                Some(paper[2 * i + 1]),
                *vn,
            ));
        }
    }
    Ok(rows)
}
