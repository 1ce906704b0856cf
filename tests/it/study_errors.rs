//! Bad studies: `freerotor report` exits 2, names the field and line, leaves no output.

use std::path::Path;
use std::process::Command;

use crate::common::{freerotor_bin as bin, fresh_temp_dir as tmp};

/// Runs `freerotor report` on a bad study; the error must exit 2 without a panic, contain every
/// needle, name the line of `line_of` when given, and leave no output behind.
fn bad_study(name: &str, body: &str, needles: &[&str], line_of: Option<&str>) {
    let dir = tmp(name);
    let base = Path::new(env!("CARGO_MANIFEST_DIR")).join("config/twin_case2.toml");
    std::fs::copy(base, dir.join("twin_case2.toml")).unwrap();
    let s = dir.join("bad.study.toml");
    std::fs::write(&s, body).unwrap();
    let out = dir.join("out");
    let st = Command::new(bin())
        .arg("report")
        .arg(&s)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&st.stderr);
    assert_eq!(st.status.code(), Some(2), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    for n in needles {
        assert!(err.contains(n), "{name}: `{n}` not named in: {err}");
    }
    if let Some(l) = line_of {
        let line = body.lines().position(|x| x.contains(l)).unwrap() + 1;
        assert!(
            err.contains(&format!(":{line}:")),
            "{name}: line {line} not named in: {err}"
        );
    }
    assert!(
        !out.join("report.json").exists() && !out.join("points").exists(),
        "partial output"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

const HEAD: &str =
    "base = \"twin_case2.toml\"\n[speed]\nfrom_rad_s = 0.0\nto_rad_s = 100.0\npoints = 11\n";

#[test]
fn bad_study_path_names_no_field() {
    bad_study(
        "nofield",
        &format!("{HEAD}[[sweep]]\npath = \"spring[*].stifness_n_m\"\nvalues = [1.0]\n"),
        &["sweep[0].path"],
        Some("stifness"),
    );
}

#[test]
fn bad_study_empty_range() {
    bad_study(
        "empty",
        &format!("{HEAD}[[sweep]]\npath = \"spring[*].stiffness_n_m\"\nvalues = []\n"),
        &["sweep[0].values"],
        Some("values = []"),
    );
    bad_study(
        "emptyspeed",
        "base = \"twin_case2.toml\"\n[speed]\nfrom_rad_s = 100.0\nto_rad_s = 100.0\npoints = 11\n",
        &["speed.to_rad_s"],
        Some("to_rad_s"),
    );
}

#[test]
fn bad_study_margin_of_the_wrong_sign() {
    bad_study(
        "sign",
        &format!("{HEAD}[margins]\nmin_threshold_ratio = -1.2\n"),
        &["margins.min_threshold_ratio"],
        Some("min_threshold_ratio"),
    );
    bad_study(
        "zeta",
        &format!("{HEAD}[margins]\nmin_damping_ratio = -0.1\n"),
        &["margins.min_damping_ratio"],
        Some("min_damping_ratio"),
    );
}

#[test]
fn bad_study_swept_value_makes_the_system_invalid() {
    // a negative mass at the second point: the error names the point, the value and the key
    bad_study(
        "invalid",
        &format!("{HEAD}[[sweep]]\npath = \"body[*].mass_kg\"\nvalues = [20.0, -5.0]\n"),
        &["sweep point 1", "mass_kg", "-5"],
        None,
    );
}
