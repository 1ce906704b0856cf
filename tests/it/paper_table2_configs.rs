//! Table 2: the twin-body configuration files hold the printed data and initial conditions.
//!
//! The four cases load into the Figure 3 system with the printed data and the section 3.2
//! initial conditions.

use freerotor::config::{self, Config};
use freerotor::model::body::BodyId;
use freerotor::model::element::{Anchor, DampingFrame};
use std::path::{Path, PathBuf};

fn case_path(n: usize) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("config/twin_case{n}.toml"))
}

fn load_case(n: usize) -> Config {
    let p = case_path(n);
    config::load(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// Table 2 as printed: (k = k_t, K, χ, C, Γ), with a = b = 0.25 m.
const PRINTED: [(f64, f64, f64, f64, f64); 4] = [
    (4e6, 24e6, 1e6, 362.2, 14.14),
    (2000.0, 12_000.0, 500.0, 8.1, 0.316),
    (4e6, 24e6, 1e6, 385.6, 17.02),
    (4000.0, 24_000.0, 1000.0, 13.6, 0.538),
];

/// Σ over springs (or dampers) of the coefficient, and of coefficient × (y² + z²) at the anchor
/// (the tilt stiffness/damping about x; equal to the one about y for the Figure 3 layout).
fn sums<'a>(elems: impl Iterator<Item = (f64, &'a Anchor, &'a Anchor)>) -> (f64, f64, f64) {
    let (mut s, mut tx, mut ty) = (0.0, 0.0, 0.0);
    for (c, a, b) in elems {
        assert_eq!(a.body(), Some(BodyId::from_index(0)), "anchor a on body1");
        assert_eq!(b.body(), Some(BodyId::from_index(1)), "anchor b on body2");
        assert_eq!(a.point(), b.point(), "coincident points (zero rest length)");
        let p = a.point();
        s += c;
        tx += c * (p.y * p.y + p.z * p.z);
        ty += c * (p.x * p.x + p.z * p.z);
    }
    (s, tx, ty)
}

/// `x` equals the printed `printed` to its printed digits (half a unit of the last digit).
fn to_printed_digits(x: f64, printed: f64, last_digit: f64) -> bool {
    (x - printed).abs() <= 0.5 * last_digit * (1.0 + 1e-9)
}

#[test]
fn twin_cases_load_with_the_figure_3_layout() {
    for n in 1..=4 {
        let cfg = load_case(n);
        assert!(cfg.fixed_rotor.is_none());
        let sys = cfg.system.as_ref().expect("a [[body]] system");
        assert_eq!(sys.bodies.len(), 2, "case {n}");
        assert_eq!(sys.springs.len(), 6, "case {n}");
        assert_eq!(sys.dampers.len(), 6, "case {n}");
        assert_eq!(sys.bodies[0].name, "body1");
        assert_eq!(sys.bodies[1].name, "body2");
        for b in &sys.bodies {
            assert_eq!(b.mass_kg, 20.0);
            assert!(b.is_axisymmetric());
        }
        let (jt, jp) = if n <= 2 {
            (0.010, 0.015)
        } else {
            (0.015, 0.010)
        };
        assert_eq!(sys.bodies[0].inertia_kg_m2, [jt, jt, jp], "case {n}");
        let (jt2, jp2) = if n <= 2 {
            (0.010, 0.014)
        } else {
            (0.014, 0.010)
        };
        assert_eq!(sys.bodies[1].inertia_kg_m2, [jt2, jt2, jp2], "case {n}");
        for d in &sys.dampers {
            assert_eq!(
                d.frame,
                DampingFrame::Body(BodyId::from_index(0)),
                "rotating with body1"
            );
        }
        assert!(!sys.is_grounded());
        let (k, big_k, chi, _, _) = PRINTED[n - 1];
        for s in &sys.springs {
            assert_eq!(s.stiffness_n_m, k, "k = k_t, case {n}");
        }
        let (ks, kx, ky) = sums(sys.springs.iter().map(|s| (s.stiffness_n_m, &s.a, &s.b)));
        assert!((ks - big_k).abs() <= 1e-12 * big_k, "K case {n}: {ks}");
        assert!((kx - chi).abs() <= 1e-12 * chi, "chi case {n}: {kx}");
        assert!(
            (ky - chi).abs() <= 1e-12 * chi,
            "chi (about y) case {n}: {ky}"
        );
        assert_eq!(cfg.sim.duration_s, 0.1);
        assert_eq!(cfg.sim.sample_dt_s, 1e-5);
        assert_eq!(cfg.sim.rtol, 1e-10);
        assert_eq!(cfg.sim.atol, 1e-13);
    }
}

#[test]
fn twin_case_damping_against_table_2() {
    let damping = |n: usize| {
        let cfg = load_case(n);
        let sys = cfg.system.unwrap();
        let (c, gx, gy) = sums(sys.dampers.iter().map(|d| (d.damping_n_s_m, &d.a, &d.b)));
        assert!((gx - gy).abs() <= 1e-12 * gx);
        (c, gx)
    };
    // Cases 1 and 2: C and Γ agree with the printed values to their printed digits.
    for (n, dc, dg) in [(1, 0.1, 0.01), (2, 0.1, 0.001)] {
        let (c, g) = damping(n);
        let (_, _, _, pc, pg) = PRINTED[n - 1];
        assert!(to_printed_digits(c, pc, dc), "C case {n}: {c} vs {pc}");
        assert!(to_printed_digits(g, pg, dg), "Gamma case {n}: {g} vs {pg}");
    }
    // Case 3: the printed c = 79.5, c_t = 56.6 give C = 385.4 and Γ = 17.0125 against the
    // printed 385.6 and 17.02: the printed c, c_t are rounded (c ≈ 79.6 reproduces both). Agree
    // to 0.1 %.
    let (c, g) = damping(3);
    assert!(
        (c - 385.4).abs() < 1e-9 && (g - 17.0125).abs() < 1e-9,
        "{c} {g}"
    );
    assert!((c / 385.6 - 1.0).abs() < 1e-3 && (g / 17.02 - 1.0).abs() < 1e-3);
    // Case 4: the printed c = 2.51, c_t = 1.79 (used in the file) reproduce the printed
    // Γ = 0.538 but not C = 13.6 (they give 12.18; swapped they would give 13.62).
    let (c, g) = damping(4);
    assert!((c - 12.18).abs() < 1e-9, "{c}");
    assert!(to_printed_digits(g, 0.538, 0.001), "{g}");
    assert!(!to_printed_digits(c, 13.6, 0.1));
}

#[test]
fn twin_case_initial_states() {
    for (n, pxd) in [(1, -145.0), (2, -142.5), (3, -69.0), (4, -69.0)] {
        let cfg = load_case(n);
        let sys = cfg.system.as_ref().unwrap();
        let y = cfg.initial_state.as_ref().unwrap();
        let names = sys.state_names();
        assert_eq!(y.len(), sys.state_len());
        assert_eq!(y.len(), 25);
        let at = |name: &str| {
            let i = names.iter().position(|s| s == name).unwrap();
            y[i]
        };
        assert_eq!(y[4], 0.12);
        assert_eq!(at("body1.phi_y"), 0.12);
        assert_eq!(y[10], 0.08);
        assert_eq!(at("body2.phi_y"), 0.08);
        assert_eq!(y[15], pxd);
        assert_eq!(at("body1.phi_x_dot"), pxd);
        assert_eq!(y[21], pxd);
        assert_eq!(at("body2.phi_x_dot"), pxd);
        assert_eq!(y[17], 1000.0);
        assert_eq!(at("body1.theta_dot"), 1000.0);
        assert_eq!(y[23], 1000.0);
        assert_eq!(at("body2.theta_dot"), 1000.0);
        let nonzero = y.iter().filter(|v| **v != 0.0).count();
        assert_eq!(nonzero, 6, "case {n}: everything else zero: {y:?}");
        assert_eq!(*y.last().unwrap(), 0.0);
        assert_eq!(cfg.speed_rad_s, 1000.0);
    }
}

#[test]
fn paper_table2_damping_is_the_design_damping_ratio_of_section_3_2() {
    // section 3.2: c and c_t give ζ = 0.1 to the rotational flexural and torsional vibrations
    // at standstill; Table 2 prints them to three digits (case 4 as printed: the swap of
    // docs/validation.md is in the paper's Table 3 computation, not in its Table 2)
    use freerotor::reference::twin::TABLE2;
    // one unit of the last printed digit (the table rounds some values and truncates others)
    let unit = |x: f64| {
        let text = format!("{x}");
        let decimals = text.split('.').nth(1).map_or(0, str::len);
        10f64.powi(-(decimals as i32))
    };
    for (i, t) in TABLE2.iter().enumerate() {
        let d = t.with_design_damping(0.1);
        let printed = (t.c_n_s_m, t.ct_n_s_m);
        for (got, p) in [(d.c_n_s_m, printed.0), (d.ct_n_s_m, printed.1)] {
            assert!(
                (got - p).abs() <= unit(p),
                "case {}: {got} against printed {p}",
                i + 1
            );
        }
    }
}
