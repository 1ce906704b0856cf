//! Controllers are named by what they are ([`ControllerId`]), never by a reserved string: a
//! damper named `attitude`, or a loop without an attitude controller, analyses like any other.

use crate::common::{freerotor_bin, fresh_temp_dir};
use freerotor::config::control::load_with_control;
use freerotor::control::{ClosedLoop, ControllerId, Loop};
use serde_json::Value;
use std::path::Path;

/// The shipped case-2 loop with a 1 mm/s sensor velocity bias, its damper named `name`, with
/// or without the attitude controller, written to `dir`.
fn variant(dir: &Path, name: &str, attitude: bool) -> std::path::PathBuf {
    let base = std::fs::read_to_string("config/closed_loop_case2.toml").unwrap();
    let mut s = base
        .replace("name = \"centre\"", &format!("name = \"{name}\""))
        .replace(
            "bias_velocity_m_s = [0.0, 0.0, 0.0]",
            "bias_velocity_m_s = [1.0e-3, 0.0, 0.0]",
        );
    if !attitude {
        let a = s.find("[control.attitude]").unwrap();
        let b = s.find("# Four actuators").unwrap();
        s.replace_range(a..b, "");
    }
    let p = dir.join(format!("{name}_{attitude}.toml"));
    std::fs::write(&p, s).unwrap();
    p
}

/// `freerotor modes FILE --speed 1000 --format json`, which must succeed.
fn modes_json(file: &Path) -> Value {
    let out = std::process::Command::new(freerotor_bin())
        .args([
            "modes",
            file.to_str().unwrap(),
            "--speed",
            "1000",
            "--format",
            "json",
        ])
        .output()
        .unwrap();
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

#[test]
fn a_damper_named_attitude_and_a_loop_without_attitude_control_analyse_correctly() {
    let dir = fresh_temp_dir("controller_ids");
    let reference = modes_json(&variant(&dir, "centre", true));
    let bias = |v: &Value| v["speeds"][0]["closed_loop"]["bias_response"].clone();
    let r = bias(&reference);
    assert_eq!(r["dampers"].as_array().unwrap().len(), 1, "{r}");
    assert!(r["dampers"][0]["force_norm_n"].as_f64().unwrap() > 0.0);
    for attitude in [true, false] {
        let v = modes_json(&variant(&dir, "attitude", attitude));
        let b = bias(&v);
        let d = &b["dampers"][0];
        assert_eq!(d["damper"], "attitude", "{b}");
        // the damper's steady response does not depend on its name
        for k in ["offset_m", "actuator_forces_n", "force_norm_n", "f_total_n"] {
            assert_eq!(d[k], r["dampers"][0][k], "{k}");
        }
        let kinds: Vec<&str> = v["speeds"][0]["closed_loop"]["controllers"]
            .as_array()
            .unwrap()
            .iter()
            .map(|c| c["kind"].as_str().unwrap())
            .collect();
        assert_eq!(
            kinds,
            if attitude {
                vec!["attitude", "damper"]
            } else {
                vec!["damper"]
            }
        );
    }
    // in the library: the ids, and the bias response of the loop without attitude control
    let (_, spec) = load_with_control(&variant(&dir, "attitude", false)).unwrap();
    let spec = spec.unwrap();
    assert_eq!(spec.controller_ids(), [ControllerId::Damper(0)]);
    assert_eq!(spec.controller_name(ControllerId::Damper(0)), "attitude");
    let (cfg, _) = load_with_control(&variant(&dir, "attitude", false)).unwrap();
    let b = ClosedLoop::new(&cfg.system.unwrap(), &spec)
        .unwrap()
        .bias_response(Loop::Sampled, 1000.0)
        .unwrap();
    assert_eq!(b.actuator_forces_n.len(), 1);
    assert_eq!(b.actuator_forces_n[0].0, "attitude");
    let _ = std::fs::remove_dir_all(&dir);
}
