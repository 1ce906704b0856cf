//! The ROS 2 launch files of `launch_free/`: valid, and the commands they start parse.
//!
//! Valid XML in the ROS 2 launch format, every configuration they name exists, and the command
//! each would start parses (`--check`, no DDS started).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

/// Tags and attributes of the ROS 2 XML launch format used here.
const TAGS: &[(&str, &[&str])] = &[
    ("launch", &[]),
    ("arg", &["name", "default", "description"]),
    (
        "executable",
        &["cmd", "name", "output", "if", "unless", "cwd", "shell"],
    ),
    ("group", &["if", "unless", "scoped"]),
    ("let", &["name", "value"]),
    ("set_env", &["name", "value"]),
];

/// Expands `$(var X)`, `$(dirname)` and `$(env X [default])`.
fn substitute(s: &str, vars: &BTreeMap<String, String>, dir: &Path) -> String {
    let mut out = String::new();
    let mut rest = s;
    while let Some(i) = rest.find("$(") {
        out.push_str(&rest[..i]);
        let j = rest[i..].find(')').expect("unclosed substitution") + i;
        let inner: Vec<&str> = rest[i + 2..j].split_whitespace().collect();
        let v = match inner.as_slice() {
            ["var", name] => vars
                .get(*name)
                .unwrap_or_else(|| panic!("$(var {name}) names no <arg>"))
                .clone(),
            ["dirname"] => dir.display().to_string(),
            ["env", name] => std::env::var(name).unwrap_or_default(),
            ["env", name, default] => std::env::var(name).unwrap_or_else(|_| default.to_string()),
            other => panic!("unsupported substitution {other:?}"),
        };
        out.push_str(&v);
        rest = &rest[j + 1..];
    }
    out.push_str(rest);
    out
}

fn launch_files() -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(Path::new(ROOT).join("launch_free"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.to_string_lossy().ends_with(".launch.xml"))
        .collect();
    v.sort();
    v
}

/// The commands a launch file starts, with its argument defaults.
fn commands(path: &Path) -> Vec<Vec<String>> {
    let text = std::fs::read_to_string(path).unwrap();
    let doc = roxmltree::Document::parse(&text)
        .unwrap_or_else(|e| panic!("{}: not well-formed XML: {e}", path.display()));
    let root = doc.root_element();
    assert_eq!(
        root.tag_name().name(),
        "launch",
        "{}: root must be <launch>",
        path.display()
    );
    let dir = path.parent().unwrap();
    let mut vars = BTreeMap::new();
    let mut cmds = Vec::new();
    for n in root.descendants().filter(|n| n.is_element()) {
        let tag = n.tag_name().name();
        let allowed = TAGS
            .iter()
            .find(|(t, _)| *t == tag)
            .unwrap_or_else(|| {
                panic!(
                    "{}: <{tag}> is not a ROS 2 launch action used here",
                    path.display()
                )
            })
            .1;
        for a in n.attributes() {
            assert!(
                tag == "launch" || allowed.contains(&a.name()),
                "{}: <{tag}> has no attribute `{}`",
                path.display(),
                a.name()
            );
        }
        match tag {
            "arg" => {
                let name = n.attribute("name").expect("<arg> needs a name");
                let default = n.attribute("default").unwrap_or_else(|| {
                    panic!("{}: <arg {name}> needs a default here", path.display())
                });
                assert!(
                    n.attribute("description").is_some(),
                    "<arg {name}> has no description"
                );
                let v = substitute(default, &vars, dir);
                vars.insert(name.to_string(), v);
            }
            "executable" => {
                let cmd = substitute(
                    n.attribute("cmd").expect("<executable> needs cmd"),
                    &vars,
                    dir,
                );
                if let Some(c) = n.attribute("if") {
                    let c = substitute(c, &vars, dir);
                    assert!(c == "true" || c == "false", "condition `{c}`");
                }
                cmds.push(cmd.split_whitespace().map(str::to_string).collect());
            }
            _ => {}
        }
    }
    cmds
}

#[test]
fn launch_files_are_valid_and_their_commands_parse() {
    let files = launch_files();
    assert!(files.len() >= 3, "launch files in launch_free/: {files:?}");
    let mut checked = 0;
    for f in &files {
        let cmds = commands(f);
        assert!(!cmds.is_empty(), "{} starts nothing", f.display());
        for argv in cmds {
            for a in argv.iter().filter(|a| a.ends_with(".toml")) {
                assert!(
                    Path::new(a).exists(),
                    "{}: config `{a}` does not exist",
                    f.display()
                );
            }
            let exe = match argv[0].as_str() {
                "freerotor" => env!("CARGO_BIN_EXE_freerotor"),
                #[cfg(feature = "ros2")]
                "freerotor-controller" => env!("CARGO_BIN_EXE_freerotor-controller"),
                #[cfg(not(feature = "ros2"))]
                "freerotor-controller" => continue,
                other => panic!("{}: starts `{other}`, not a freerotor binary", f.display()),
            };
            let out = Command::new(exe)
                .args(&argv[1..])
                .arg("--check")
                .output()
                .unwrap();
            assert!(
                out.status.success(),
                "{}: `{}` --check failed:\n{}",
                f.display(),
                argv.join(" "),
                String::from_utf8_lossy(&out.stderr)
            );
            let plan: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
            assert!(plan.is_object());
            checked += 1;
        }
    }
    assert!(checked >= files.len());
}

#[test]
fn a_bad_launch_argument_is_caught_by_the_check() {
    // the dry run rejects what the node would reject, so a launch typo fails before DDS starts
    let out = Command::new(env!("CARGO_BIN_EXE_freerotor"))
        .args([
            "ros",
            &format!("{ROOT}/config/closed_loop_case2.toml"),
            "--rate=-5",
            "--check",
        ])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("--rate") && err.contains("allowed"), "{err}");
    let out = Command::new(env!("CARGO_BIN_EXE_freerotor"))
        .args([
            "ros",
            &format!("{ROOT}/config/closed_loop_case2.toml"),
            "--external",
            "nozzle",
            "--check",
        ])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("nozzle") && err.contains("allowed"), "{err}");
}

#[test]
fn the_ros_2_environment_is_honoured() {
    let plan = |env: &[(&str, &str)]| {
        let mut c = Command::new(env!("CARGO_BIN_EXE_freerotor"));
        c.args(["ros", &format!("{ROOT}/config/twin_case2.toml"), "--check"]);
        for v in [
            "ROS_DOMAIN_ID",
            "ROS_LOCALHOST_ONLY",
            "ROS_AUTOMATIC_DISCOVERY_RANGE",
        ] {
            c.env_remove(v);
        }
        for (k, v) in env {
            c.env(k, v);
        }
        c.output().unwrap()
    };
    let json = |o: std::process::Output| -> serde_json::Value {
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        serde_json::from_slice(&o.stdout).unwrap()
    };
    let p = json(plan(&[]));
    assert_eq!(
        (p["domain_id"].as_u64(), p["localhost_only"].as_bool()),
        (Some(0), Some(false))
    );
    let p = json(plan(&[
        ("ROS_DOMAIN_ID", "42"),
        ("ROS_LOCALHOST_ONLY", "1"),
    ]));
    assert_eq!(
        (p["domain_id"].as_u64(), p["localhost_only"].as_bool()),
        (Some(42), Some(true))
    );
    let p = json(plan(&[("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")]));
    assert_eq!(p["localhost_only"].as_bool(), Some(true));
    let o = plan(&[("ROS_DOMAIN_ID", "300")]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("ROS_DOMAIN_ID"));
}

/// `--check` shows what the node will announce and enforce: each topic's REP-2011 type hash,
/// the enclave, the limits of each command input and the covariances from the sensor noise.
#[test]
fn the_ros_2_check_shows_type_hashes_limits_enclave_and_covariances() {
    let out = Command::new(env!("CARGO_BIN_EXE_freerotor"))
        .args([
            "ros",
            &format!("{ROOT}/config/closed_loop_case2.toml"),
            "--external",
            "all",
            "--check",
        ])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let p: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(p["enclave"], "/");
    let topics = p["topics"].as_array().unwrap();
    assert!(topics.iter().any(|t| t["name"] == "/tf"));
    for t in topics {
        let h = t["type_hash"].as_str().unwrap();
        assert!(h.starts_with("RIHS01_") && h.len() == 71, "{t}");
    }
    // the configuration's limits: max_torque_n_m = 2, actuators at ±50 N
    assert_eq!(p["limits"]["/cmd/wrench"]["wrench"]["max_torque_n_m"], 2.0);
    assert_eq!(
        p["limits"]["/cmd/centre"]["actuators"]["max_n"],
        serde_json::json!([50.0, 50.0, 50.0, 50.0])
    );
    assert_eq!(p["out_of_limits"], "clamp");
    // case 2 has no sensor noise: exact, not the all-zero "unknown"
    assert_eq!(p["covariance"]["attitude_rad2"], 1e-30);
}

/// Two bodies whose names make the same ROS 2 token are named as the cause, not `--remap`.
#[test]
fn a_body_name_collision_names_the_bodies() {
    let dir = std::env::temp_dir().join(format!("freerotor-collide-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let cfg = std::fs::read_to_string(format!("{ROOT}/config/twin_case2.toml"))
        .unwrap()
        .replace("\"body1\"", "\"body 1\"")
        .replace("\"body2\"", "\"body_1\"")
        .replace("[initial.body1]", "[initial.\"body 1\"]")
        .replace("[initial.body2]", "[initial.\"body_1\"]");
    let path = dir.join("collide.toml");
    std::fs::write(&path, cfg).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_freerotor"))
        .args(["ros", path.to_str().unwrap(), "--check"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("`body 1`") && err.contains("`body_1`") && !err.contains("--remap"),
        "{err}"
    );
}

/// Bad values of the plant's limit and stamp options are refused with the option and what is
/// allowed, before any DDS participant starts.
#[test]
fn bad_limit_and_stamp_options_name_the_option_and_the_allowed_values() {
    for (args, option, allowed) in [
        (
            &["--command-bound", "0"][..],
            "--command-bound",
            "allowed a finite value > 0",
        ),
        (
            &["--command-bound", "inf"][..],
            "--command-bound",
            "allowed a finite value > 0",
        ),
        (
            &["--header-stamps", "system"][..],
            "--header-stamps",
            "allowed in lockstep: sim",
        ),
    ] {
        let out = Command::new(env!("CARGO_BIN_EXE_freerotor"))
            .args([
                "ros",
                &format!("{ROOT}/config/closed_loop_case2.toml"),
                "--check",
            ])
            .args(args)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(
            err.contains(option) && err.contains(allowed),
            "{args:?}: {err}"
        );
    }
}
