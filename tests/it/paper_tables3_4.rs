//! Tables 3 and 4: every printed number, and the evidence behind each difference.
//!
//! `docs/validation.md` discusses each entry of `KNOWN_DIFFERENCES`; a test fails when a
//! difference appears or disappears, so the list stays complete and true.

use freerotor::model::system::{Formulation, Model};
use freerotor::numerics::integrate::{integrate, SimOptions};
use freerotor::reference::twin::{paper_case, paper_initial_state, TABLE2};
use freerotor::reproduce::{tables34, tables34_with};
use std::collections::BTreeSet;

/// Printed numbers of Tables 3 and 4 that freerotor does not reproduce to the printed digit
/// with the Table 2 data as printed: (table, case, quantity).
const KNOWN_DIFFERENCES: [(&str, &str, &str); 17] = [
    ("table3", "case3", "lambda0_im_1_s"),
    ("table3", "case4", "lambda0_im_1_s"),
    ("table3", "case4", "lambdaB_re_abs_rad_s"),
    ("table3", "case4", "lambdaB_im_1_s"),
    ("table3", "case4", "lambdaF_re_rad_s"),
    ("table3", "case4", "lambdaF_im_1_s"),
    ("table4", "case1", "lambdaB_re_abs_rad_s"),
    ("table4", "case1", "lambdaB_im_1_s"),
    ("table4", "case1", "lambdaF1_im_1_s"),
    ("table4", "case2", "lambdaB_im_1_s"),
    ("table4", "case2", "lambdaF1_re_rad_s"),
    ("table4", "case3", "lambda0_re_rad_s"),
    ("table4", "case3", "lambdaB_im_1_s"),
    ("table4", "case3", "lambdaF1_im_1_s"),
    ("table4", "case3", "lambdaF2_re_rad_s"),
    ("table4", "case4", "lambda0_im_1_s"),
    ("table4", "case4", "lambdaF1_im_1_s"),
];

fn differences(rows: &[freerotor::reproduce::Checked]) -> BTreeSet<(String, String, String)> {
    rows.iter()
        .filter(|c| c.agrees == Some(false))
        .map(|c| {
            (
                c.row.table.clone(),
                c.row.case.clone(),
                c.row.quantity.clone(),
            )
        })
        .collect()
}

#[test]
fn paper_table3_table4_every_printed_number() {
    let (t3, t4) = tables34().unwrap();
    // every printed number has a row: Table 3 has 8 per case (λn and ω_cr share a column),
    // Table 4 has 11 per case
    assert_eq!(t3.len(), 32);
    assert_eq!(t4.len(), 44);
    let rows: Vec<_> = t3.into_iter().chain(t4).collect();
    let got = differences(&rows);
    let known: BTreeSet<_> = KNOWN_DIFFERENCES
        .iter()
        .map(|(a, b, c)| (a.to_string(), b.to_string(), c.to_string()))
        .collect();
    assert_eq!(
        got, known,
        "the set of differences changed; update docs/validation.md"
    );
    // the last-digit differences are small: all but the documented large ones within 0.5 %
    for c in rows.iter().filter(|c| c.agrees == Some(false)) {
        let large =
            c.row.quantity.contains("F1_im") || c.row.case == "case4" && c.row.table == "table3";
        if !large && c.row.quantity != "lambda0_im_1_s" {
            assert!(c.row.rel_diff.unwrap().abs() < 5e-3, "{:?}", c.row);
        }
    }
}

#[test]
fn paper_table3_case4_was_computed_with_c_and_ct_swapped() {
    // Table 2 prints c = 2.51, c_t = 1.79 for case 4, which give C = 2c + 4c_t = 12.18, not the
    // printed 13.6; swapped, C = 13.62 and Γ is unchanged (a = b). With the swap, Table 3's
    // case 4 decay rates are reproduced to the printed digit.
    let mut d = TABLE2;
    let case4 = &mut d[3];
    std::mem::swap(&mut case4.c_n_s_m, &mut case4.ct_n_s_m);
    assert!(((2.0 * d[3].c_n_s_m + 4.0 * d[3].ct_n_s_m) - 13.6).abs() < 0.05);
    let (t3, _) = tables34_with(&d).unwrap();
    for r in t3.iter().filter(|r| r.row.case == "case4") {
        if r.row.quantity.ends_with("im_1_s") {
            assert_eq!(r.agrees, Some(true), "{:?}", r.row);
        } else {
            // frequencies: within one unit of the last printed digit (50.787 printed as 50.78)
            assert!(
                (r.row.value - r.row.paper.unwrap()).abs() <= 0.01 + 1e-9,
                "{:?}",
                r.row
            );
        }
    }
}

#[test]
fn paper_table3_case3_standstill_decay_is_c_over_2_reduced_mass() {
    // λ(0) = ω_n + i C/(2 m_red) with m_red = m/2: the printed C = 385.6 gives 19.28, our C
    // (from the printed c, c_t: 385.4) 19.27; the printed 19.13 matches neither.
    let (t3, _) = tables34().unwrap();
    let r = t3
        .iter()
        .find(|r| r.row.case == "case3" && r.row.quantity == "lambda0_im_1_s")
        .unwrap();
    let d = TABLE2[2];
    let c_tot = 2.0 * d.c_n_s_m + 4.0 * d.ct_n_s_m;
    assert!((r.row.value - c_tot / (2.0 * d.mass_kg / 2.0)).abs() < 1e-9 * r.row.value);
}

/// Nutation angle of body 1: angle between its symmetry axis and the total angular momentum.
fn nutation_angle(
    sys: &freerotor::model::system::System,
    y: &[f64],
    h: &nalgebra::Vector3<f64>,
) -> f64 {
    let _ = sys;
    let (px, py) = (y[3], y[4]);
    let e3 = nalgebra::Vector3::new(py.sin(), -px.sin() * py.cos(), px.cos() * py.cos());
    e3.dot(h).clamp(-1.0, 1.0).acos()
}

#[test]
fn paper_table4_precession_decay_rates_confirmed_in_time_domain() {
    // Table 4 prints 1.15e-8 (case 1) and -1.49e-9 1/s (case 3) for the decay rate of the
    // rigid-body precession; the linear analysis gives 1.153e-4 and -1.494e-5. A third route:
    // integrate the nonlinear model at small amplitude and measure the exponential change of
    // the nutation angle once the relative motion has died out (decay rates > 1000 1/s).
    let (_, t4) = tables34().unwrap();
    for case in [1usize, 3] {
        let linear = t4
            .iter()
            .find(|r| r.row.case == format!("case{case}") && r.row.quantity == "lambdaF1_im_1_s")
            .unwrap()
            .row
            .value;
        let sys = paper_case(case);
        let mut y0 = paper_initial_state(case);
        for i in 0..12 {
            if i % 6 != 5 {
                y0[i] *= 0.01;
                y0[12 + i] *= 0.01;
            }
        }
        let opts = SimOptions {
            duration_s: 3.0,
            sample_dt_s: 1e-3,
            rtol: 1e-12,
            atol: 1e-15,
            ..Default::default()
        };
        let tr = integrate(&Model::new(&sys, Formulation::Nonlinear), 0.0, &y0, &opts).unwrap();
        let h = sys.angular_momentum_cm(&tr.y[0]).normalize();
        let a = nutation_angle(&sys, &tr.y[200], &h);
        let b = nutation_angle(&sys, &tr.y[2900], &h);
        let measured = (a / b).ln() / 2.7;
        assert!(
            (measured - linear).abs() < 2e-3 * linear.abs(),
            "case {case}: time domain {measured:e} vs linear {linear:e}"
        );
        // and four orders of magnitude from the printed value
        let printed = if case == 1 { 1.15e-8 } else { -1.49e-9 };
        assert!((measured / printed).abs() > 5e3);
    }
}
