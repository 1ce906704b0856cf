//! Eqs. (16)–(24): the semi-linearized forces of the twin-body rotor, term by term.
//!
//! freerotor's semi-linearized forces are exact functions of the coordinates; the printed
//! eqs. (16)–(24) are first order in the relative coordinates `Δq = q2 − q1`, `Δq̇ = q̇2 − q̇1`,
//! with coefficients that depend on the (large) state of body 1. So the comparison is made on the
//! first-order coefficients, at random large-angle, fast-spinning body-1 states:
//!
//! * freerotor: the complex-step derivative of `Formulation::SemiLinear` with respect to each
//!   coordinate and rate of body 2 (that is, of each `Δq_j`, `Δq̇_j`) at `Δ = 0`, and with respect
//!   to each coordinate and rate of body 1 with body 2 held (which must be the negative: to first
//!   order the forces depend on the differences only);
//! * an independent second route: central finite differences of `Formulation::Nonlinear` (the
//!   exact forces, built from the point kinematics, not from relative coordinates), which must
//!   have the same first-order coefficients;
//! * the paper: `freerotor::reference::eqs16_24`, a transcription of eqs. (16)–(24) as printed,
//!   which is linear in `Δ`, evaluated at unit `Δ` vectors.
//!
//! Four printed terms disagree with both routes; each is corrected by a named flag
//! (`CORRECTION_*`) of `reference::eqs16_24`, and the tests check that (1) the semi-linear
//! coefficients equal the nonlinear ones, (2) the corrected equations equal freerotor to 1e-9,
//! and (3) the equations as printed disagree exactly in the coefficients each correction lists,
//! no more and no fewer. The list and the evidence are in docs/validation.md, section
//! "Semi-linearized forces against eqs. (16)–(24)".

use std::collections::BTreeSet;

use freerotor::model::scalar::COMPLEX_STEP;
use freerotor::model::system::{Formulation, System};
use freerotor::reference::eqs16_24::{
    Corrections, Eqs16To24, ALL_CORRECTIONS, AS_PRINTED, CORRECTION_EQ18_DY, CORRECTION_EQ19_CT,
    CORRECTION_EQ19_GAMMA, CORRECTION_EQ21_SIGN,
};
use freerotor::reference::twin::{paper_case, TABLE2};
use num_complex::Complex64;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Rows: the 12 generalized forces, in freerotor's order.
const ROWS: [&str; 12] = [
    "Q_X1", "Q_Y1", "Q_Z1", "Q_phix1", "Q_phiy1", "Q_theta1", "Q_X2", "Q_Y2", "Q_Z2", "Q_phix2",
    "Q_phiy2", "Q_theta2",
];

/// Columns: the 12 relative coordinates `Δq_j` then `Δq̇_j`.
const COLS: [&str; 12] = [
    "dX",
    "dY",
    "dZ",
    "dphix",
    "dphiy",
    "dtheta",
    "dX_dot",
    "dY_dot",
    "dZ_dot",
    "dphix_dot",
    "dphiy_dot",
    "dtheta_dot",
];

/// First-order coefficients: `coef[r][j] = ∂Q_r/∂Δ_j` at `Δ = 0`, `Δ = [Δq, Δq̇]`.
type Coefs = [[f64; 12]; 12];

/// One correction and the coefficients (row, column) it changes, in the spring part (dampers
/// off) and in the damper part (springs off).
struct Correction {
    flag: Corrections,
    name: &'static str,
    spring: &'static [(usize, usize)],
    damper: &'static [(usize, usize)],
}

/// The list of corrections. Rows 0–5 are body 1, 6–11 body 2 (eqs. 22–24: `Q2 = −Q1`, so each
/// misprint shows in both); columns 0–5 `Δq`, 6–11 `Δq̇`.
const CORRECTIONS: [Correction; 4] = [
    Correction {
        flag: CORRECTION_EQ18_DY,
        name: "CORRECTION_EQ18_DY",
        spring: &[],
        // Q_Z1, Q_Z2 on dY (missing) and dZ (spurious)
        damper: &[(2, 1), (2, 2), (8, 1), (8, 2)],
    },
    Correction {
        flag: CORRECTION_EQ19_CT,
        name: "CORRECTION_EQ19_CT",
        // as printed, a k_t b² [1 + sin²] Δφ̇x term appears among the spring forces ...
        spring: &[(3, 9), (9, 9)],
        // ... and the c_t b² [1 + sin²] Δφ̇x term is missing from the damper forces
        damper: &[(3, 9), (9, 9)],
    },
    Correction {
        flag: CORRECTION_EQ19_GAMMA,
        name: "CORRECTION_EQ19_GAMMA",
        spring: &[],
        // Q_phix1, Q_phix2 on dphix
        damper: &[(3, 3), (9, 3)],
    },
    Correction {
        flag: CORRECTION_EQ21_SIGN,
        name: "CORRECTION_EQ21_SIGN",
        spring: &[],
        // Q_theta1, Q_theta2 on dphix
        damper: &[(5, 3), (11, 3)],
    },
];

/// Which elements are on.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Part {
    /// Springs only (dampers off).
    Spring,
    /// Dampers only (springs off).
    Damper,
}

impl Part {
    fn flags(self) -> (bool, bool) {
        match self {
            Part::Spring => (true, false),
            Part::Damper => (false, true),
        }
    }
    fn entries(self, c: &Correction) -> &'static [(usize, usize)] {
        match self {
            Part::Spring => c.spring,
            Part::Damper => c.damper,
        }
    }
}

/// A random large-angle, fast body-1 state: |φy1| < 1 rad, |φx1| < 1.5 rad, θ1 anywhere, rates
/// up to 200 rad/s in tilt and 1500 rad/s in spin.
fn random_body1_state(r: &mut ChaCha8Rng) -> ([f64; 6], [f64; 6]) {
    let q = [
        r.gen_range(-1.0..1.0),
        r.gen_range(-1.0..1.0),
        r.gen_range(-1.0..1.0),
        r.gen_range(-1.5..1.5),
        r.gen_range(-1.0..1.0),
        r.gen_range(-50.0..50.0),
    ];
    let qd = [
        r.gen_range(-10.0..10.0),
        r.gen_range(-10.0..10.0),
        r.gen_range(-10.0..10.0),
        r.gen_range(-200.0..200.0),
        r.gen_range(-200.0..200.0),
        r.gen_range(-1500.0..1500.0),
    ];
    (q, qd)
}

/// The twin-body state `[q1, q1], [qd1, qd1]` (body 2 on top of body 1: `Δ = 0`).
fn coincident<T: Copy + From<f64>>(q1: &[f64; 6], qd1: &[f64; 6]) -> (Vec<T>, Vec<T>) {
    let q = q1.iter().chain(q1).map(|&x| T::from(x)).collect();
    let qd = qd1.iter().chain(qd1).map(|&x| T::from(x)).collect();
    (q, qd)
}

/// freerotor's semi-linearized coefficients by the complex step, returning
/// (coefficients in body-2 coordinates = `Δ`, coefficients in body-1 coordinates with body 2
/// held, `Q` at `Δ = 0`).
fn semilinear_coefs(
    sys: &System,
    part: Part,
    q1: &[f64; 6],
    qd1: &[f64; 6],
) -> (Coefs, Coefs, [f64; 12]) {
    coefs_of(Formulation::SemiLinear, sys, part, q1, qd1)
}

/// The complex-step coefficients of formulation `form` (see [`semilinear_coefs`]).
fn coefs_of(
    form: Formulation,
    sys: &System,
    part: Part,
    q1: &[f64; 6],
    qd1: &[f64; 6],
) -> (Coefs, Coefs, [f64; 12]) {
    let (springs, dampers) = part.flags();
    let mut d2 = [[0.0; 12]; 12];
    let mut d1 = [[0.0; 12]; 12];
    let mut q0 = [0.0; 12];
    for (body, out) in [(1usize, &mut d2), (0usize, &mut d1)] {
        for j in 0..12 {
            let (mut q, mut qd) = coincident::<Complex64>(q1, qd1);
            let slot = 6 * body + j % 6;
            if j < 6 {
                q[slot].im = COMPLEX_STEP;
            } else {
                qd[slot].im = COMPLEX_STEP;
            }
            let f = sys.generalized_forces(form, &q, &qd, springs, dampers);
            for ((row, q0r), fr) in out.iter_mut().zip(q0.iter_mut()).zip(&f) {
                row[j] = fr.im / COMPLEX_STEP;
                *q0r = fr.re;
            }
        }
    }
    (d2, d1, q0)
}

/// The exact nonlinear model's coefficients in `Δ` by central finite differences (body 2
/// perturbed), and its `Q` at `Δ = 0`.
fn nonlinear_coefs_fd(
    sys: &System,
    part: Part,
    q1: &[f64; 6],
    qd1: &[f64; 6],
) -> (Coefs, [f64; 12]) {
    let (springs, dampers) = part.flags();
    let eval = |j: usize, h: f64| {
        let (mut q, mut qd) = coincident::<f64>(q1, qd1);
        if j < 6 {
            q[6 + j] += h;
        } else {
            qd[j] += h;
        }
        sys.generalized_forces(Formulation::Nonlinear, &q, &qd, springs, dampers)
    };
    let mut out = [[0.0; 12]; 12];
    for j in 0..12 {
        // The forces are linear in the rates, so the rate step only has to beat rounding.
        let h = if j < 6 { 1e-5 } else { 1e-3 };
        let (p, m) = (eval(j, h), eval(j, -h));
        for ((row, pr), mr) in out.iter_mut().zip(&p).zip(&m) {
            row[j] = (pr - mr) / (2.0 * h);
        }
    }
    let z = eval(0, 0.0);
    (out, std::array::from_fn(|r| z[r]))
}

/// The printed (with corrections `fix`) coefficients: the printed forces at unit `Δ` vectors.
fn paper_coefs(fix: Corrections, case: usize, part: Part, q1: &[f64; 6], qd1: &[f64; 6]) -> Coefs {
    let eqs = paper_eqs(case, Some(part));
    let mut out = [[0.0; 12]; 12];
    for j in 0..12 {
        let mut dq = [0.0; 6];
        let mut dqd = [0.0; 6];
        if j < 6 {
            dq[j] = 1.0;
        } else {
            dqd[j - 6] = 1.0;
        }
        let f = eqs.generalized_forces(fix, q1, qd1, &dq, &dqd);
        for r in 0..12 {
            out[r][j] = f[r];
        }
    }
    out
}

/// The parameters of eqs. (16)–(24) of Table 2 case `case` (read from its system), with only
/// the elements of `part` (`None`: all).
fn paper_eqs(case: usize, part: Option<Part>) -> Eqs16To24 {
    let full = Eqs16To24::from_system(&paper_case(case)).unwrap();
    match part {
        None => full,
        Some(Part::Spring) => full.springs_only(),
        Some(Part::Damper) => Eqs16To24 {
            k_n_m: 0.0,
            kt_n_m: 0.0,
            ..full
        },
    }
}

/// The largest coefficient of each row.
fn row_scales(m: &Coefs) -> [f64; 12] {
    std::array::from_fn(|r| m[r].iter().fold(0.0f64, |s, x| s.max(x.abs())))
}

/// The coefficients where `x` and `reference` differ by more than `tol` times the row's largest
/// reference coefficient, and the largest such relative difference overall.
fn differences(x: &Coefs, reference: &Coefs, tol: f64) -> (BTreeSet<(usize, usize)>, f64) {
    let scales = row_scales(reference);
    let mut set = BTreeSet::new();
    let mut worst = 0.0f64;
    for r in 0..12 {
        for j in 0..12 {
            let rel = (x[r][j] - reference[r][j]).abs() / scales[r];
            worst = worst.max(rel);
            if rel > tol {
                set.insert((r, j));
            }
        }
    }
    (set, worst)
}

fn names(set: &BTreeSet<(usize, usize)>) -> Vec<String> {
    set.iter()
        .map(|&(r, j)| format!("{}/{}", ROWS[r], COLS[j]))
        .collect()
}

/// Agreement tolerance of the exact routes (complex step against an analytic transcription).
const TOL_EXACT: f64 = 1e-9;
/// Agreement tolerance of the finite differences of the nonlinear model.
const TOL_FD: f64 = 1e-6;
/// Random body-1 states per Table 2 case.
const STATES_PER_CASE: usize = 25;

fn check_part(part: Part, seed: u64) {
    // The list of corrections must be a list of distinct flags, each needed somewhere.
    let mut seen = 0;
    for c in &CORRECTIONS {
        assert_eq!(seen & c.flag, 0, "{} listed twice", c.name);
        seen |= c.flag;
        assert!(
            !c.spring.is_empty() || !c.damper.is_empty(),
            "{} changes nothing",
            c.name
        );
    }
    assert_eq!(seen, ALL_CORRECTIONS);
    let expected_all: BTreeSet<(usize, usize)> = CORRECTIONS
        .iter()
        .flat_map(|c| part.entries(c).iter().copied())
        .collect();

    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (mut worst_fd, mut worst_paper) = (0.0f64, 0.0f64);
    let mut smallest_misprint = f64::INFINITY;
    for case in 1..=4 {
        let sys = paper_case(case);
        for n in 0..STATES_PER_CASE {
            let (q1, qd1) = random_body1_state(&mut rng);
            let at = format!("{part:?} part, case {case}, state {n}: q1 = {q1:?}, qd1 = {qd1:?}");
            let (semi, semi_body1, semi_q0) = semilinear_coefs(&sys, part, &q1, &qd1);
            let scales = row_scales(&semi);
            assert!(scales.iter().all(|&s| s > 0.0), "{at}: a zero row");

            // Q vanishes at Δ = 0, in both formulations
            let (nonlin, nonlin_q0) = nonlinear_coefs_fd(&sys, part, &q1, &qd1);
            for r in 0..12 {
                // (Q in N or N m; the coefficient times a relative coordinate of 1e-12)
                assert!(
                    semi_q0[r].abs() <= 1e-12 * scales[r]
                        && nonlin_q0[r].abs() <= 1e-12 * scales[r],
                    "{at}: {} at Δ = 0 is {} (semi-linear), {} (nonlinear)",
                    ROWS[r],
                    semi_q0[r],
                    nonlin_q0[r]
                );
            }

            // to first order Q depends on q2 − q1 only: ∂Q/∂q1 = −∂Q/∂q2 at Δ = 0
            let neg: Coefs = std::array::from_fn(|r| std::array::from_fn(|j| -semi_body1[r][j]));
            let (d, w) = differences(&neg, &semi, TOL_EXACT);
            assert!(
                d.is_empty(),
                "{at}: dQ/dq1 != -dQ/dq2 in {:?} ({w:e})",
                names(&d)
            );

            // (1) semi-linear first order == exact nonlinear first order (finite differences)
            let (d, w) = differences(&nonlin, &semi, TOL_FD);
            worst_fd = worst_fd.max(w);
            assert!(
                d.is_empty(),
                "{at}: semi-linear and nonlinear first-order coefficients differ in {:?} \
                 (largest relative difference {w:e})",
                names(&d)
            );

            // (2) corrected printed equations == freerotor
            let corrected = paper_coefs(ALL_CORRECTIONS, case, part, &q1, &qd1);
            let (d, w) = differences(&corrected, &semi, TOL_EXACT);
            worst_paper = worst_paper.max(w);
            assert!(
                d.is_empty(),
                "{at}: the corrected eqs. (16)-(24) differ from freerotor in {:?} ({w:e})",
                names(&d)
            );

            // ... and, by the second route, == the nonlinear model's coefficients
            let (d, w) = differences(&corrected, &nonlin, TOL_FD);
            assert!(
                d.is_empty(),
                "{at}: the corrected eqs. (16)-(24) differ from the nonlinear model in {:?} ({w:e})",
                names(&d)
            );

            // (3) as printed, they differ exactly where the corrections say, from freerotor ...
            let printed = paper_coefs(AS_PRINTED, case, part, &q1, &qd1);
            let (d, _) = differences(&printed, &semi, TOL_EXACT);
            assert_eq!(
                names(&d),
                names(&expected_all),
                "{at}: eqs. (16)-(24) as printed"
            );
            // ... and from the nonlinear model, by a margin far above the finite-difference error
            let (d, _) = differences(&printed, &nonlin, TOL_FD);
            assert_eq!(
                names(&d),
                names(&expected_all),
                "{at}: eqs. (16)-(24) as printed, against the nonlinear model"
            );
            let nl_scales = row_scales(&nonlin);
            for &(r, j) in &expected_all {
                let rel = (printed[r][j] - nonlin[r][j]).abs() / nl_scales[r];
                smallest_misprint = smallest_misprint.min(rel);
            }
            // ... and each correction is needed for exactly its own coefficients
            for c in &CORRECTIONS {
                let without = paper_coefs(ALL_CORRECTIONS & !c.flag, case, part, &q1, &qd1);
                let (d, _) = differences(&without, &semi, TOL_EXACT);
                let expected: BTreeSet<(usize, usize)> = part.entries(c).iter().copied().collect();
                assert_eq!(
                    names(&d),
                    names(&expected),
                    "{at}: all corrections but {}",
                    c.name
                );
            }
        }
    }
    println!(
        "{part:?} part: largest relative difference semi-linear vs nonlinear (FD) {worst_fd:.2e}, \
         freerotor vs corrected eqs. (16)-(24) {worst_paper:.2e}, smallest misprint (printed vs \
         nonlinear) {smallest_misprint:.2e}"
    );
}

#[test]
fn paper_eq16_24_spring_terms() {
    check_part(Part::Spring, 16);
}

#[test]
fn paper_eq16_24_damper_terms() {
    check_part(Part::Damper, 24);
}

/// Eq. (16) has no `φ̇x1` terms and this is right, not an omission: freerotor's coefficients of
/// `Q_X1` do not change with `φ̇x1`, while those of `Q_Y1` and `Q_Z1` (eqs. 17–18) do.
#[test]
fn paper_eq16_has_no_phix_rate_terms() {
    let sys = paper_case(1);
    let mut rng = ChaCha8Rng::seed_from_u64(1616);
    for _ in 0..10 {
        let (q1, mut qd1) = random_body1_state(&mut rng);
        let (base, _, _) = semilinear_coefs(&sys, Part::Damper, &q1, &qd1);
        qd1[3] += 100.0;
        let (moved, _, _) = semilinear_coefs(&sys, Part::Damper, &q1, &qd1);
        let scale = row_scales(&base);
        for r in [0, 6] {
            for j in 0..12 {
                assert!((moved[r][j] - base[r][j]).abs() <= TOL_EXACT * scale[r]);
            }
        }
        // Q_Y1 on dZ and Q_Z1 on dY change by ±(4c_t + 2c) × 100
        let cc = 4.0 * TABLE2[0].ct_n_s_m + 2.0 * TABLE2[0].c_n_s_m;
        assert!((moved[1][2] - base[1][2] - 100.0 * cc).abs() <= 1e-9 * cc * 100.0);
        assert!((moved[2][1] - base[2][1] + 100.0 * cc).abs() <= 1e-9 * cc * 100.0);
    }
}

/// The generally derived paper model (`Formulation::SemiLinearPaper`: the exact element forces
/// expanded to first order in `Δq`, `Δq̇` about body 1's state, by directional derivatives of the
/// point kinematics) equals eqs. (16)–(24) with the four corrections term by term: every one of
/// the 144 first-order coefficients of each part (springs, dampers), and the forces themselves at
/// random non-zero `Δ` (the model is linear in `Δ`, with no constant term), for all four cases.
#[test]
fn paper_eqs16_24_general_derivation_equals_corrected_equations() {
    let mut rng = ChaCha8Rng::seed_from_u64(1624);
    let mut worst = 0.0f64;
    for case in 1..=4 {
        let sys = paper_case(case);
        let eqs = paper_eqs(case, None);
        for n in 0..STATES_PER_CASE {
            let (q1, qd1) = random_body1_state(&mut rng);
            let at = format!("case {case}, state {n}");
            for part in [Part::Spring, Part::Damper] {
                let (paper, paper_body1, q0) =
                    coefs_of(Formulation::SemiLinearPaper, &sys, part, &q1, &qd1);
                let scales = row_scales(&paper);
                let corrected = paper_coefs(ALL_CORRECTIONS, case, part, &q1, &qd1);
                let (diff, w) = differences(&paper, &corrected, TOL_EXACT);
                worst = worst.max(w);
                assert!(
                    diff.is_empty(),
                    "{at}, {part:?}: the general derivation differs from the corrected eqs. \
                     (16)-(24) in {:?} ({w:e})",
                    names(&diff)
                );
                // the coefficients are those of the differences: dQ/dq1 = -dQ/dq2
                let neg: Coefs =
                    std::array::from_fn(|r| std::array::from_fn(|j| -paper_body1[r][j]));
                let (diff, w) = differences(&neg, &paper, TOL_EXACT);
                assert!(
                    diff.is_empty(),
                    "{at}: dQ/dq1 != -dQ/dq2 in {:?} ({w:e})",
                    names(&diff)
                );
                for r in 0..12 {
                    assert!(
                        q0[r].abs() <= 1e-12 * scales[r],
                        "{at}: {} at Δ = 0",
                        ROWS[r]
                    );
                }
            }
            // the forces at a random Δ, springs and dampers together
            let dq: [f64; 6] = std::array::from_fn(|_| rng.gen_range(-0.05..0.05));
            let dqd: [f64; 6] = std::array::from_fn(|_| rng.gen_range(-20.0..20.0));
            let q: Vec<f64> = q1
                .iter()
                .chain(&std::array::from_fn::<f64, 6, _>(|i| q1[i] + dq[i]))
                .copied()
                .collect();
            let qd: Vec<f64> = qd1
                .iter()
                .chain(&std::array::from_fn::<f64, 6, _>(|i| qd1[i] + dqd[i]))
                .copied()
                .collect();
            let model = sys.generalized_forces(Formulation::SemiLinearPaper, &q, &qd, true, true);
            let printed = eqs.generalized_forces(ALL_CORRECTIONS, &q1, &qd1, &dq, &dqd);
            let scale = printed.iter().fold(0.0f64, |s, x| s.max(x.abs()));
            for r in 0..12 {
                assert!(
                    (model[r] - printed[r]).abs() <= 1e-10 * scale,
                    "{at}: {} = {} (general derivation) vs {} (corrected eqs. 16-24)",
                    ROWS[r],
                    model[r],
                    printed[r]
                );
            }
        }
    }
    println!(
        "general derivation vs corrected eqs. (16)-(24): largest relative difference {worst:.2e}"
    );
}

/// Eqs. (16)–(24) as printed differ from the generally derived paper model in exactly the
/// coefficients of the four misprints (each correction's own list) and nowhere else.
#[test]
fn paper_eqs16_24_as_printed_differs_from_general_derivation_in_exactly_the_four_misprints() {
    let mut rng = ChaCha8Rng::seed_from_u64(2416);
    for case in 1..=4 {
        let sys = paper_case(case);
        for n in 0..10 {
            let (q1, qd1) = random_body1_state(&mut rng);
            for part in [Part::Spring, Part::Damper] {
                let (paper, _, _) = coefs_of(Formulation::SemiLinearPaper, &sys, part, &q1, &qd1);
                let printed = paper_coefs(AS_PRINTED, case, part, &q1, &qd1);
                let expected: BTreeSet<(usize, usize)> = CORRECTIONS
                    .iter()
                    .flat_map(|c| part.entries(c).iter().copied())
                    .collect();
                let (diff, _) = differences(&printed, &paper, TOL_EXACT);
                assert_eq!(
                    names(&diff),
                    names(&expected),
                    "case {case}, state {n}, {part:?} part"
                );
            }
        }
    }
}
