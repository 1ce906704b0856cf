//! General `[[body]]`/`[[spring]]`/`[[damper]]` files: what they accept; bad files rejected.
//!
//! Bad files are rejected with messages that name the key and the correct line; the expected
//! line is computed from the edited text, never hard-coded.

use freerotor::config::{self};
use freerotor::model::element::{Anchor, DampingFrame};
use std::path::{Path, PathBuf};

fn case_path(n: usize) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("config/twin_case{n}.toml"))
}

fn case_text(n: usize) -> String {
    let p = case_path(n);
    std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("reading {}: {e}", p.display()))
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
    assert!(e.contains("0 or 1e-9 ..= 1e9 N s/m"), "{e}");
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
