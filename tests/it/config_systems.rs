//! General `[[body]]` / `[[spring]]` / `[[damper]]` configuration files: the four twin-body
//! cases of Table 2 load into the Figure 3 system with the section 3.2 initial conditions, and bad
//! files are rejected with messages that name the key and the correct line (computed from the
//! edited text, never hard-coded).

use freerotor::config::{self, Config};
use freerotor::model::element::{Anchor, DampingFrame};
use std::path::{Path, PathBuf};

fn case_path(n: usize) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("config/twin_case{n}.toml"))
}

fn load_case(n: usize) -> Config {
    let p = case_path(n);
    config::load(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

fn case_text(n: usize) -> String {
    let p = case_path(n);
    std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("reading {}: {e}", p.display()))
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
        assert_eq!(
            a.body(),
            Some(freerotor::model::body::BodyId::from_index(0)),
            "anchor a on body1"
        );
        assert_eq!(
            b.body(),
            Some(freerotor::model::body::BodyId::from_index(1)),
            "anchor b on body2"
        );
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
                DampingFrame::Body(freerotor::model::body::BodyId::from_index(0)),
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
fn fixed_rotor_file_still_loads() {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("config/fixed_rotor.toml");
    let cfg = config::load(&p).unwrap();
    assert!(cfg.fixed_rotor.is_some());
    assert!(cfg.system.is_none());
    assert!(cfg.initial_state.is_none());
    assert!((cfg.speed_rad_s - 9000.0 * std::f64::consts::PI / 30.0).abs() < 1e-9);
}

#[test]
fn inertia_triple_and_rpm_and_ground() {
    let text = r#"
[[body]]
name = "sat"
mass_kg = 100.0
inertia_kg_m2 = [10.0, 12.0, 15.0]
[[spring]]
a = { body = "sat", point_m = [0.0, 0.0, 1.0] }
b = { ground = true, point_m = [0.0, 0.0, 1.0] }
stiffness_n_m = 10.0
[[damper]]
a = { ground = true, point_m = [0.0, 0.0, 1.0] }
b = { body = "sat", point_m = [0.0, 0.0, 1.0] }
damping_n_s_m = 0.0
frame = "inertial"
[initial.sat]
theta_dot_rpm = -60.0
Z = 0.5
"#;
    let cfg = config::parse("t.toml", text).unwrap();
    let sys = cfg.system.unwrap();
    assert_eq!(sys.bodies[0].inertia_kg_m2, [10.0, 12.0, 15.0]);
    assert_eq!(sys.springs[0].b, Anchor::Ground([0.0, 0.0, 1.0].into()));
    assert_eq!(sys.dampers[0].frame, DampingFrame::Inertial);
    assert!(sys.is_grounded());
    let y = cfg.initial_state.unwrap();
    assert_eq!(y[2], 0.5);
    assert!((y[11] + 2.0 * std::f64::consts::PI).abs() < 1e-12);
    assert!((cfg.speed_rad_s - 2.0 * std::f64::consts::PI).abs() < 1e-12);
}

// ---------------------------------------------------------------------------------------------
// Bad files.

/// Replaces the `nth` (0-based) occurrence of `from` in `text` by `to`; returns the new text and
/// the 1-based line of the replacement.
fn edit(text: &str, from: &str, to: &str, nth: usize) -> (String, usize) {
    let (at, _) = text
        .match_indices(from)
        .nth(nth)
        .unwrap_or_else(|| panic!("occurrence {nth} of `{from}` not found"));
    let line = text[..at].matches('\n').count() + 1;
    let new = format!("{}{}{}", &text[..at], to, &text[at + from.len()..]);
    (new, line)
}

/// Parses an edited twin_case1 file, expects an error naming `key` at `line`.
fn expect_error(text: &str, key: &str, line: usize) -> String {
    let e = match config::parse("bad.toml", text) {
        Ok(_) => panic!("accepted a bad file (expected an error at `{key}`)"),
        Err(e) => e.to_string(),
    };
    let want = format!("bad.toml:{line}: key `{key}`");
    assert!(e.contains(&want), "expected `{want}` in: {e}");
    e
}

#[test]
fn bad_unknown_body_in_anchor() {
    let (t, line) = edit(
        &case_text(1),
        r#"b = { body = "body2""#,
        r#"b = { body = "body3""#,
        1,
    );
    let e = expect_error(&t, "spring[1].b.body", line);
    assert!(
        e.contains("body3") && e.contains("\"body1\", \"body2\""),
        "{e}"
    );
}

#[test]
fn bad_duplicate_body_name() {
    let (t, line) = edit(&case_text(1), r#"name = "body2""#, r#"name = "body1""#, 0);
    let e = expect_error(&t, "body[1].name", line);
    assert!(e.contains("duplicate"), "{e}");
}

#[test]
fn bad_negative_damping() {
    let (t, line) = edit(
        &case_text(1),
        "damping_n_s_m = 68.0",
        "damping_n_s_m = -68.0",
        1,
    );
    let e = expect_error(&t, "damper[3].damping_n_s_m", line);
    assert!(e.contains(">= 0"), "{e}");
}

#[test]
fn bad_frame_name() {
    let (t, line) = edit(&case_text(1), r#"frame = "body1""#, r#"frame = "rotor""#, 5);
    let e = expect_error(&t, "damper[5].frame", line);
    assert!(e.contains("\"inertial\""), "{e}");
}

#[test]
fn bad_anchor_with_body_and_ground() {
    let (t, line) = edit(
        &case_text(1),
        r#"a = { body = "body1", point_m = [0.0, 0.0, -0.25] }"#,
        r#"a = { body = "body1", ground = true, point_m = [0.0, 0.0, -0.25] }"#,
        0,
    );
    let e = expect_error(&t, "spring[1].a", line);
    assert!(e.contains("exactly one of body"), "{e}");
}

#[test]
fn bad_nan_point_coordinate() {
    let (t, line) = edit(
        &case_text(1),
        r#"b = { body = "body2", point_m = [0.0, 0.25, 0.0] }"#,
        r#"b = { body = "body2", point_m = [0.0, nan, 0.0] }"#,
        1,
    );
    let e = expect_error(&t, "damper[4].b.point_m[1]", line);
    assert!(e.contains("finite"), "{e}");
}

#[test]
fn bad_element_joining_a_body_to_itself() {
    let (t, line) = edit(
        &case_text(1),
        r#"b = { body = "body2", point_m = [0.25, 0.0, 0.0] }"#,
        r#"b = { body = "body1", point_m = [0.25, 0.0, 0.0] }"#,
        0,
    );
    let e = expect_error(&t, "spring[2].b", line);
    assert!(e.contains("itself"), "{e}");
}

#[test]
fn bad_frame_not_of_the_dampers_bodies() {
    let (t, line) = edit(
        &case_text(1),
        r#"a = { body = "body1", point_m = [0.0, 0.0, 0.25] }"#,
        r#"a = { ground = true, point_m = [0.0, 0.0, 0.25] }"#,
        1,
    );
    assert_eq!(
        line,
        t.lines().position(|l| l.contains("ground")).unwrap() + 1
    );
    let frame_line = t[..t.find(r#"frame = "body1""#).unwrap()]
        .matches('\n')
        .count()
        + 1;
    let e = expect_error(&t, "damper[0].frame", frame_line);
    assert!(e.contains("one of the two bodies"), "{e}");
}

#[test]
fn bad_initial_phi_y_and_unknown_initial_body() {
    let (t, line) = edit(&case_text(1), "phi_y = 0.08", "phi_y = 1.5", 0);
    let e = expect_error(&t, "initial.body2.phi_y", line);
    assert!(e.contains("phi_y_limit_deg"), "{e}");
    let (t, line) = edit(&case_text(1), "[initial.body2]", "[initial.body3]", 0);
    expect_error(&t, "initial.body3", line);
}

#[test]
fn bad_inertia_given_twice_and_unknown_key_and_missing_system() {
    let (t, line) = edit(
        &case_text(1),
        "jp_kg_m2 = 0.014",
        "jp_kg_m2 = 0.014\ninertia_kg_m2 = [0.01, 0.01, 0.014]",
        0,
    );
    expect_error(&t, "body[1].inertia_kg_m2", line + 1);
    let (t, _) = edit(
        &case_text(1),
        "theta_dot = 1000.0",
        "theta_rate = 1000.0",
        0,
    );
    let e = config::parse("bad.toml", &t).unwrap_err().to_string();
    assert!(e.contains("theta_rate"), "{e}");
    let e = config::parse("bad.toml", "title = \"x\"\n")
        .unwrap_err()
        .to_string();
    assert!(e.contains("either [fixed_rotor] or [[body]]"), "{e}");
}
