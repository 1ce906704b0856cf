//! Reproduction of the paper's tables and figures, side by side with the printed values.
//!
//! Table 1 conventions (see `docs/validation.md`): both models start on the steady whirl orbit of
//! the linear model at the initial speed (θ = 0, Z = 0, Ż = 0); the run lasts 1 s; the orbit
//! radius is the largest `|X + iY|` of the centre of mass G over the run; `Δω` is the initial
//! speed minus the mean spin speed over the last revolution before t = 1 s; `z_max` is the
//! largest `|Z|` of G. The "linear" model is eq. (2) with the drag of eq. (3).

pub mod figures;

use crate::model::system::{Formulation, Model};
use crate::numerics::integrate::{integrate, IntegrateError, SimOptions, Trajectory};
use crate::output::files::Row;
use crate::reference::fixed_rotor::{FixedRotor, LinearFixedRotor};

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
pub(crate) fn fixed_case(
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

/// A printed number of the paper with its precision (from the way it is printed).
#[derive(Clone, Copy, Debug)]
pub struct Printed {
    /// Value.
    pub value: f64,
    /// Half a unit of the last printed digit.
    pub half_unit: f64,
}

impl Printed {
    /// Parses a printed number such as `"18.1"`, `"1.15e-8"`, `"14 140"`.
    pub fn parse(s: &str) -> Self {
        let t: String = s.chars().filter(|c| !c.is_whitespace()).collect();
        let value: f64 = t.parse().expect("printed number");
        let (mant, exp) = match t.find(['e', 'E']) {
            Some(i) => (&t[..i], t[i + 1..].parse::<i32>().unwrap_or(0)),
            None => (t.as_str(), 0),
        };
        // digits after the point; for an integer, trailing zeros are not significant ("1550")
        let decimals = match mant.find('.') {
            Some(i) => (mant.len() - i - 1) as i32,
            None => -((mant.len() - mant.trim_end_matches('0').len()) as i32),
        };
        Self {
            value,
            half_unit: 0.5 * 10f64.powi(exp - decimals),
        }
    }
    /// Whether `x` rounds to the printed value.
    pub fn agrees(&self, x: f64) -> bool {
        (x - self.value).abs() <= self.half_unit * (1.0 + 1e-9)
    }
}

/// Table 3 as printed: per case `[λn = ω_cr, Re λ(0), Im λ(0), Re λB, Im λB, Re λF, Im λF]`
/// (backward whirl printed with a positive frequency).
pub const TABLE3: [[&str; 7]; 4] = [
    ["1550", "1549", "18.1", "1549", "29.8", "1549", "6.4"],
    ["34.64", "34.64", "0.41", "36.38", "11.5", "36.38", "-10.7"],
    ["1550", "1549", "19.13", "1549", "31.7", "1549", "6.8"],
    ["48.99", "48.99", "0.68", "50.78", "14.1", "50.78", "-12.7"],
];

/// Table 4 as printed: per case `[λn, λnt, ω_cr (or "-"), Re λ(0), Im λ(0), Re λB, Im λB,
/// Re λF1, Im λF1, Re λF2, Im λF2]`.
pub const TABLE4: [[&str; 11]; 4] = [
    [
        "14140", "11751", "-", "14071", "1414", "13360", "1442", "1450", "1.15e-8", "14815", "1386",
    ],
    [
        "316", "263", "-", "315", "31.6", "65.5", "42.6", "1425", "3.9", "1541", "16.6",
    ],
    [
        "11751", "14140", "21213", "11692", "1175", "11352", "1241", "690", "-1.49e-9", "12043",
        "1109",
    ],
    [
        "372", "447", "671", "369.8", "37.2", "163", "85", "687", "-0.44", "857", "-10.3",
    ],
];

/// A comparison row with the printed precision's verdict.
#[derive(Clone, Debug)]
pub struct Checked {
    /// The row.
    pub row: Row,
    /// Whether freerotor's value rounds to the printed one (None where the paper prints none).
    pub agrees: Option<bool>,
}

fn checked(table: &str, case: &str, q: &str, printed: &str, value: f64) -> Checked {
    if printed == "-" {
        return Checked {
            row: Row::new(table, case, q, "linear", None, value),
            agrees: None,
        };
    }
    let p = Printed::parse(printed);
    Checked {
        row: Row::new(table, case, q, "linear", Some(p.value), value),
        agrees: Some(p.agrees(value)),
    }
}

/// The linear-analysis results of one twin-body case used by Tables 3 and 4.
#[derive(Clone, Debug)]
pub struct TwinLinear {
    /// Undamped natural frequencies at standstill.
    pub natural: Vec<(crate::analysis::linear::ModeKind, f64)>,
    /// Undamped critical speeds.
    pub critical: Vec<(crate::analysis::linear::ModeKind, f64)>,
    /// Modes at standstill.
    pub at0: crate::analysis::linear::ModeSet,
    /// Modes at 1000 rad/s.
    pub at1000: crate::analysis::linear::ModeSet,
}

/// Linear analysis of `sys` at 0 and 1000 rad/s.
pub(crate) fn twin_linear(
    sys: &crate::model::system::System,
) -> Result<TwinLinear, crate::analysis::linear::LinearError> {
    use crate::analysis::linear::{critical_speeds, modes, natural_frequencies};
    Ok(TwinLinear {
        natural: natural_frequencies(sys)?,
        critical: critical_speeds(sys)?,
        at0: modes(sys, 0.0)?,
        at1000: modes(sys, 1000.0)?,
    })
}

fn pick(
    ms: &crate::analysis::linear::ModeSet,
    kind: crate::analysis::linear::ModeKind,
    dir: crate::analysis::linear::Direction,
) -> Vec<&crate::analysis::linear::Mode> {
    let mut v: Vec<_> = ms
        .modes
        .iter()
        .filter(|m| m.kind == kind && m.direction == dir)
        .collect();
    v.sort_by(|a, b| a.frequency_rad_s.abs().total_cmp(&b.frequency_rad_s.abs()));
    v
}

/// Tables 3 and 4 for the four cases of Table 2 as printed: every printed number beside
/// freerotor's.
pub fn tables34() -> Result<(Vec<Checked>, Vec<Checked>), crate::analysis::linear::LinearError> {
    tables34_with(&crate::reference::twin::TABLE2)
}

/// Tables 3 and 4 computed with the given Table 2 data (for what-if checks).
pub fn tables34_with(
    data: &[crate::reference::twin::TwinData; 4],
) -> Result<(Vec<Checked>, Vec<Checked>), crate::analysis::linear::LinearError> {
    use crate::analysis::linear::{Direction as D, ModeKind as K};
    let (mut t3, mut t4) = (Vec::new(), Vec::new());
    for case in 1..=4 {
        let sys = data[case - 1].system();
        let r = twin_linear(&sys)?;
        let c = format!("case{case}");
        let nat = |k: K| {
            r.natural
                .iter()
                .filter(|x| x.0 == k)
                .map(|x| x.1)
                .collect::<Vec<_>>()
        };
        let p3 = TABLE3[case - 1];
        let tr0 = pick(&r.at0, K::Translational, D::Forward);
        let trb = pick(&r.at1000, K::Translational, D::Backward);
        let trf = pick(&r.at1000, K::Translational, D::Forward);
        let crit_tr: Vec<f64> = r
            .critical
            .iter()
            .filter(|x| x.0 == K::Translational)
            .map(|x| x.1)
            .collect();
        let mut push3 = |q: &str, p: &str, v: Option<f64>| {
            if let Some(v) = v {
                t3.push(checked("table3", &c, q, p, v));
            }
        };
        push3(
            "lambda_n_rad_s",
            p3[0],
            nat(K::Translational).first().copied(),
        );
        push3("omega_cr_rad_s", p3[0], crit_tr.first().copied());
        push3(
            "lambda0_re_rad_s",
            p3[1],
            tr0.first().map(|m| m.frequency_rad_s),
        );
        push3(
            "lambda0_im_1_s",
            p3[2],
            tr0.first().map(|m| m.decay_rate_1_s),
        );
        push3(
            "lambdaB_re_abs_rad_s",
            p3[3],
            trb.first().map(|m| m.frequency_rad_s.abs()),
        );
        push3(
            "lambdaB_im_1_s",
            p3[4],
            trb.first().map(|m| m.decay_rate_1_s),
        );
        push3(
            "lambdaF_re_rad_s",
            p3[5],
            trf.first().map(|m| m.frequency_rad_s),
        );
        push3(
            "lambdaF_im_1_s",
            p3[6],
            trf.first().map(|m| m.decay_rate_1_s),
        );
        let p4 = TABLE4[case - 1];
        let rot0 = pick(&r.at0, K::Rotational, D::Forward);
        let rotb = pick(&r.at1000, K::Rotational, D::Backward);
        let rotf = pick(&r.at1000, K::Rotational, D::Forward);
        let crit_rot: Vec<f64> = r
            .critical
            .iter()
            .filter(|x| x.0 == K::Rotational)
            .map(|x| x.1)
            .collect();
        let mut push4 = |q: &str, p: &str, v: Option<f64>| {
            if let Some(v) = v {
                t4.push(checked("table4", &c, q, p, v));
            }
        };
        push4("lambda_n_rad_s", p4[0], nat(K::Rotational).first().copied());
        push4("lambda_nt_rad_s", p4[1], nat(K::Torsional).first().copied());
        if p4[2] == "-" {
            // the paper prints no rotational critical speed: count ours
            t4.push(Checked {
                row: Row::new(
                    "table4",
                    &c,
                    "omega_cr_count",
                    "linear",
                    Some(0.0),
                    crit_rot.len() as f64,
                ),
                agrees: Some(crit_rot.is_empty()),
            });
        } else if let Some(v) = crit_rot.first() {
            t4.push(checked("table4", &c, "omega_cr_rad_s", p4[2], *v));
        }
        let mut push4 = |q: &str, p: &str, v: Option<f64>| {
            if let Some(v) = v {
                t4.push(checked("table4", &c, q, p, v));
            }
        };
        push4(
            "lambda0_re_rad_s",
            p4[3],
            rot0.first().map(|m| m.frequency_rad_s),
        );
        push4(
            "lambda0_im_1_s",
            p4[4],
            rot0.first().map(|m| m.decay_rate_1_s),
        );
        push4(
            "lambdaB_re_abs_rad_s",
            p4[5],
            rotb.first().map(|m| m.frequency_rad_s.abs()),
        );
        push4(
            "lambdaB_im_1_s",
            p4[6],
            rotb.first().map(|m| m.decay_rate_1_s),
        );
        push4(
            "lambdaF1_re_rad_s",
            p4[7],
            rotf.first().map(|m| m.frequency_rad_s),
        );
        push4(
            "lambdaF1_im_1_s",
            p4[8],
            rotf.first().map(|m| m.decay_rate_1_s),
        );
        push4(
            "lambdaF2_re_rad_s",
            p4[9],
            rotf.get(1).map(|m| m.frequency_rad_s),
        );
        push4(
            "lambdaF2_im_1_s",
            p4[10],
            rotf.get(1).map(|m| m.decay_rate_1_s),
        );
    }
    Ok((t3, t4))
}
