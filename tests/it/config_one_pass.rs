//! A configuration is read in one pass, `[control]` included: every command that reads a file
//! refuses the same bad `[control]` with the same message.

use std::process::Command;

fn freerotor(args: &[&str]) -> (i32, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_freerotor"))
        .args(args)
        .output()
        .unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn modes_and_simulate_refuse_the_same_bad_control_section() {
    let src = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/config/closed_loop_case2.toml"
    ))
    .unwrap();
    let line = src
        .lines()
        .position(|l| l.starts_with("carrier = \"body1\""))
        .unwrap()
        + 1;
    let bad = src.replacen("carrier = \"body1\"", "carrier = \"no_such_body\"", 1);
    let dir = std::env::temp_dir().join(format!("freerotor-one-pass-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("bad_control.toml");
    std::fs::write(&path, bad).unwrap();
    let p = path.to_str().unwrap();
    let (code_modes, err_modes) = freerotor(&["modes", p, "--speed", "0"]);
    let (code_sim, err_sim) = freerotor(&["simulate", p, "--out", dir.to_str().unwrap()]);
    assert_ne!(code_modes, 0, "modes accepted it: {err_modes}");
    assert_ne!(code_sim, 0, "simulate accepted it: {err_sim}");
    assert!(
        err_modes.contains("control.carrier") && err_modes.contains(&format!(":{line}")),
        "{err_modes}"
    );
    assert_eq!(err_modes, err_sim);
    std::fs::remove_dir_all(&dir).ok();
}
