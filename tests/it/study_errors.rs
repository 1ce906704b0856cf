//! Bad studies: `freerotor report` exits 2, names the field and line, leaves no output.

use std::path::Path;
use std::process::Command;

use crate::common::{freerotor_bin as bin, fresh_temp_dir as tmp};

/// Runs `freerotor report` on a bad study; the error must exit 2 without a panic, contain every
/// needle, name the line of `line_of` when given, and leave no output behind.
fn bad_study(name: &str, body: &str, needles: &[&str], line_of: Option<&str>) {
    let err = refused_study_of(name, "twin_case2.toml", body);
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
fn bad_study_rotordynamics_margins_and_operating_range() {
    bad_study(
        "logdec",
        &format!("{HEAD}[margins]\nmin_log_decrement = -0.1\n"),
        &["margins.min_log_decrement", ">= 0"],
        Some("min_log_decrement"),
    );
    bad_study(
        "separation",
        &format!("{HEAD}[margins]\nseparation = \"api618\"\n"),
        &["margins.separation", "api617"],
        Some("separation"),
    );
    bad_study(
        "separation-percent",
        &format!("{HEAD}[margins]\nseparation = 150.0\n"),
        &["margins.separation", "0 <= margin < 100"],
        Some("separation"),
    );
    // the range must hold the operating speed (here the top speed, 100 rad/s)
    bad_study(
        "range",
        &format!("{HEAD}operating_range_rad_s = [20.0, 50.0]\n"),
        &[
            "speed.operating_range_rad_s",
            "min <= operating_rad_s <= max",
        ],
        Some("operating_range_rad_s"),
    );
}

#[test]
fn bad_study_swept_value_makes_the_system_invalid() {
    // a negative mass at the second point: the error names the point, the value and the key
    bad_study(
        "invalid",
        &format!("{HEAD}[[sweep]]\npath = \"body[*].mass_kg\"\nvalues = [20.0, -5.0]\n"),
        &["study point 1", "mass_kg", "-5"],
        None,
    );
}

/// Runs `freerotor report` on a study of `base` (copied beside it) and returns its stderr,
/// checking exit 2, no panic and no output left behind.
fn refused_study_of(name: &str, base: &str, body: &str) -> String {
    let dir = tmp(name);
    let from = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("config")
        .join(base);
    std::fs::copy(from, dir.join(base)).unwrap();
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
    let err = String::from_utf8_lossy(&st.stderr).to_string();
    assert_eq!(st.status.code(), Some(2), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    assert!(
        !out.join("report.json").exists() && !out.join("points").exists(),
        "partial output"
    );
    let _ = std::fs::remove_dir_all(&dir);
    err
}

/// The line of the first line of `text` containing `needle` (1-based), after line `after`.
fn line_in(text: &str, needle: &str, after: usize) -> usize {
    after
        + text
            .lines()
            .skip(after)
            .position(|x| x.contains(needle))
            .unwrap()
        + 1
}

#[test]
fn bad_swept_value_names_the_sweep_entry_and_the_base_line_of_the_field() {
    // the second body's mass, written on its own line of the base, swept to a negative value
    let body = format!(
        "{HEAD}[[sweep]]\npath = \"spring[*].stiffness_n_m\"\nvalues = [1.0e5]\n\
         [[sweep]]\npath = \"body[1].mass_kg\"\nvalues = [20.0, -3.0]\n"
    );
    let err = refused_study_of("swept-line", "twin_case2.toml", &body);
    let base = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("config/twin_case2.toml"),
    )
    .unwrap();
    let second_body = line_in(&base, "[[body]]", line_in(&base, "[[body]]", 0));
    let mass_line = line_in(&base, "mass_kg", second_body);
    let sweep_line = line_in(&body, "body[1].mass_kg", 0);
    assert!(
        err.contains(&format!(
            "bad.study.toml:{sweep_line}: sweep[1] `body[1].mass_kg` = -3"
        )),
        "{err}"
    );
    assert!(
        err.contains(&format!(
            "twin_case2.toml:{mass_line}: key `body[1].mass_kg`"
        )),
        "{err}"
    );
    // only the entry whose field is wrong is named
    assert!(!err.contains("sweep[0]"), "{err}");
}

#[test]
fn bad_swept_control_value_names_the_base_line_of_the_control_field() {
    let base_name = "closed_loop_case2.toml";
    let body = format!(
        "base = \"{base_name}\"\n[speed]\nfrom_rad_s = 0.0\nto_rad_s = 100.0\npoints = 3\n\
         [[sweep]]\npath = \"control.damper[0].rho\"\nvalues = [-1.0]\n"
    );
    let err = refused_study_of("swept-control-line", base_name, &body);
    let base = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("config")
            .join(base_name),
    )
    .unwrap();
    let rho_line = line_in(&base, "rho =", 0);
    assert!(
        err.contains(&format!(
            "{base_name}:{rho_line}: key `control.damper[0].rho`"
        )),
        "{err}"
    );
    assert!(err.contains("bad.study.toml:7: sweep[0]"), "{err}");
}

#[test]
fn fractional_value_of_a_counted_field_is_refused_at_its_sweep() {
    let body = "base = \"spacecraft_boom.toml\"\n[speed]\nfrom_rad_s = 0.0\nto_rad_s = 10.0\n\
                points = 3\n[[sweep]]\npath = \"chain.n_segments\"\nvalues = [4.0, 2.5]\n";
    let err = refused_study_of("swept-count", "spacecraft_boom.toml", body);
    assert!(err.contains("bad.study.toml:8:"), "{err}");
    assert!(err.contains("2.5 is not a whole number"), "{err}");
}

#[test]
fn bad_study_mode_selection() {
    for (name, v) in [
        ("lowest0", "lowest:0"),
        ("unknown", "lowermost:3"),
        ("nan", "nearest:x:4"),
    ] {
        bad_study(
            name,
            &format!("{HEAD}modes = \"{v}\"\n"),
            &["speed.modes", "lowest:K"],
            Some("modes ="),
        );
    }
}
