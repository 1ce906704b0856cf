//! Bad configuration files through the real `freerotor` binary: exit code 2, key and line.
//!
//! Every case starts from the good `config/fixed_rotor.toml`, changes exactly one line (or
//! removes it), and checks that `freerotor modes <file>` exits with code 2 (an error, not a
//! panic) and that the message names the key and the correct line. The expected line is
//! computed from the edited text, never hard-coded.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The good configuration shipped with the crate.
fn good_config_path() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("config/fixed_rotor.toml")
}

fn good_config_text() -> String {
    let p = good_config_path();
    std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("reading {}: {e}", p.display()))
}

/// A fresh, empty folder for one test.
fn temp_case_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!(
        "freerotor-config-errors-{}-{name}",
        std::process::id()
    ));
    if dir.exists() {
        std::fs::remove_dir_all(&dir).unwrap();
    }
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// How to change the line of a key.
enum Edit<'a> {
    /// `key = <value>` (the value as TOML text).
    Set(&'a str),
    /// `<new key> = <old value>`.
    Rename(&'a str),
    /// Delete the line.
    Remove,
}

/// An edited configuration file.
struct Case {
    dir: PathBuf,
    path: PathBuf,
    /// 1-based line of the edited key; for [`Edit::Remove`], the line of its `[section]` header.
    line: usize,
}

impl Drop for Case {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

/// The key of a `key = value` line, if it is one.
fn key_of(line: &str) -> Option<&str> {
    let t = line.trim_start();
    if t.starts_with('#') || t.starts_with('[') {
        return None;
    }
    t.split_once('=').map(|(k, _)| k.trim())
}

/// The section of a `[section]` header line, if it is one (`""` is the top level).
fn section_of(line: &str) -> Option<&str> {
    let t = line.trim();
    t.strip_prefix('[')
        .and_then(|s| s.split_once(']'))
        .map(|(s, _)| s.trim())
}

/// Writes the good configuration with the line of `section.key` edited to `<name>.toml` in a
/// fresh temporary folder.
fn write_case(name: &str, section: &str, key: &str, edit: Edit) -> Case {
    let good = good_config_text();
    let mut out: Vec<String> = Vec::new();
    let mut current = "";
    let mut header_line = if section.is_empty() { Some(1) } else { None };
    let mut line = None;
    for l in good.lines() {
        if let Some(s) = section_of(l) {
            current = s;
            out.push(l.to_string());
            if s == section {
                header_line = Some(out.len());
            }
            continue;
        }
        if current == section && key_of(l) == Some(key) {
            assert!(
                line.is_none(),
                "`{section}.{key}` appears twice in the good config"
            );
            match edit {
                Edit::Set(v) => {
                    out.push(format!("{key} = {v}"));
                    line = Some(out.len());
                }
                Edit::Rename(k) => {
                    let (_, value) = l.split_once('=').unwrap();
                    out.push(format!("{k} ={value}"));
                    line = Some(out.len());
                }
                Edit::Remove => line = header_line,
            }
            continue;
        }
        out.push(l.to_string());
    }
    let line = line.unwrap_or_else(|| {
        panic!(
            "`[{section}] {key}` not found in {}",
            good_config_path().display()
        )
    });
    let dir = temp_case_dir(name);
    let path = dir.join(format!("{name}.toml"));
    let mut text = out.join("\n");
    text.push('\n');
    std::fs::write(&path, text).unwrap();
    Case { dir, path, line }
}

fn run_modes(path: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_freerotor"))
        .arg("modes")
        .arg(path)
        .output()
        .expect("running the freerotor binary")
}

/// Runs `modes` on the case and checks: exit code 2, no panic, the key and the right line named.
/// `named` is the key the message must name (the bare key: validation messages write it dotted,
/// `fixed_rotor.mass_kg`, the TOML parser writes `mass_kg`). Returns stderr.
fn expect_config_error(case: &Case, named: &str) -> String {
    let out = run_modes(&case.path);
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    let stdout = String::from_utf8_lossy(&out.stdout);
    let text = std::fs::read_to_string(&case.path).unwrap();
    let ctx = format!(
        "file {}:\n{text}\n--- stdout:\n{stdout}\n--- stderr:\n{stderr}",
        case.path.display()
    );
    assert!(!out.status.success(), "bad config accepted\n{ctx}");
    assert!(!stderr.contains("panicked"), "the binary panicked\n{ctx}");
    assert_eq!(
        out.status.code(),
        Some(2),
        "expected exit code 2 (error), got {:?}\n{ctx}",
        out.status
    );
    assert!(
        stderr.starts_with("error: "),
        "stderr does not start with `error: `\n{ctx}"
    );
    assert!(
        stderr.contains(named),
        "stderr does not name the key `{named}`\n{ctx}"
    );
    // Validation errors: `<path>:<line>: key ...`; TOML parser errors:
    // `<path>: TOML parse error at line <line>, column <col>`.
    let validation = format!("{}:{}: ", case.path.display(), case.line);
    let parser = format!("at line {}, column ", case.line);
    assert!(
        stderr.contains(&validation) || stderr.contains(&parser),
        "stderr does not give line {} (expected `{validation}` or `{parser}`)\n{ctx}",
        case.line
    );
    stderr
}

#[test]
fn good_config_exits_zero() {
    let out = run_modes(&good_config_path());
    assert!(
        out.status.success(),
        "status {:?}\nstderr:\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(String::from_utf8_lossy(&out.stdout).contains("critical speeds"));
}

#[test]
fn good_config_rewritten_by_helper_exits_zero() {
    // The helper itself must not break a good file: set a key to its own good value.
    let case = write_case(
        "good_rewritten",
        "fixed_rotor",
        "mass_kg",
        Edit::Set("10.0"),
    );
    let out = run_modes(&case.path);
    assert!(
        out.status.success(),
        "status {:?}\nstderr:\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn bad_config_negative_mass() {
    let case = write_case(
        "negative_mass",
        "fixed_rotor",
        "mass_kg",
        Edit::Set("-10.0"),
    );
    let e = expect_config_error(&case, "mass_kg");
    assert!(e.contains("fixed_rotor.mass_kg"), "{e}");
    assert!(e.contains("1e-6 ..= 1e9 kg"), "allowed range missing: {e}");
}

#[test]
fn bad_config_zero_transversal_inertia() {
    let case = write_case("zero_jt", "fixed_rotor", "jt_kg_m2", Edit::Set("0.0"));
    let e = expect_config_error(&case, "jt_kg_m2");
    assert!(
        e.contains("1e-12 ..= 1e12 kg m²"),
        "allowed range missing: {e}"
    );
}

#[test]
fn bad_config_negative_polar_inertia() {
    let case = write_case("negative_jp", "fixed_rotor", "jp_kg_m2", Edit::Set("-0.15"));
    let e = expect_config_error(&case, "jp_kg_m2");
    assert!(
        e.contains("1e-12 ..= 1e12 kg m²"),
        "allowed range missing: {e}"
    );
}

#[test]
fn bad_config_triangle_inequality() {
    // jt = 0.1 in the good file: Jz = 0.5 > Jx + Jy = 0.2.
    let case = write_case("triangle", "fixed_rotor", "jp_kg_m2", Edit::Set("0.5"));
    let e = expect_config_error(&case, "jp_kg_m2");
    assert!(e.contains("triangle inequality"), "{e}");
}

#[test]
fn bad_config_unknown_key() {
    let case = write_case(
        "unknown_key",
        "fixed_rotor",
        "damping_n_s_m",
        Edit::Rename("dampning_n_s_m"),
    );
    let e = expect_config_error(&case, "dampning_n_s_m");
    assert!(e.contains("unknown field"), "{e}");
}

#[test]
fn bad_config_unknown_key_in_simulation() {
    let case = write_case(
        "unknown_key_simulation",
        "simulation",
        "rtol",
        Edit::Rename("relative_tolerance"),
    );
    let e = expect_config_error(&case, "relative_tolerance");
    assert!(e.contains("unknown field"), "{e}");
}

#[test]
fn bad_config_missing_mass() {
    let case = write_case("missing_mass", "fixed_rotor", "mass_kg", Edit::Remove);
    let e = expect_config_error(&case, "mass_kg");
    assert!(e.contains("missing"), "{e}");
}

#[test]
fn bad_config_wrong_type() {
    let case = write_case("wrong_type", "fixed_rotor", "mass_kg", Edit::Set("\"ten\""));
    let e = expect_config_error(&case, "mass_kg");
    assert!(e.contains("invalid type"), "{e}");
}

#[test]
fn bad_config_nan_value() {
    let case = write_case("nan", "fixed_rotor", "stiffness_n_m", Edit::Set("nan"));
    let e = expect_config_error(&case, "stiffness_n_m");
    assert!(e.contains("finite"), "{e}");
}

#[test]
fn bad_config_infinite_value() {
    let case = write_case("inf", "fixed_rotor", "mass_kg", Edit::Set("inf"));
    let e = expect_config_error(&case, "mass_kg");
    assert!(e.contains("finite"), "{e}");
}

#[test]
fn bad_config_zero_rtol() {
    let case = write_case("zero_rtol", "simulation", "rtol", Edit::Set("0"));
    let e = expect_config_error(&case, "rtol");
    assert!(e.contains("simulation.rtol"), "{e}");
}

#[test]
fn bad_config_negative_atol() {
    let case = write_case("negative_atol", "simulation", "atol", Edit::Set("-1"));
    let e = expect_config_error(&case, "atol");
    assert!(e.contains("simulation.atol"), "{e}");
}
