//! The ROS 2 plant against the example controller, over DDS.
//!
//! Every test that starts a DDS participant runs the plant and the controller inside one
//! isolated network namespace with loopback only (`unshare -rn`), so no DDS traffic leaves
//! it; the tests run one at a time (a real-time run must not share the two cores with
//! another).

#![cfg(all(feature = "cli", feature = "ros2"))]

use freerotor::config::control::load_with_control;
use freerotor::control::closed_loop::{channels, run_channels};
use freerotor::model::system::Formulation;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Mutex;

static SERIAL: Mutex<()> = Mutex::new(());

const PLANT: &str = env!("CARGO_BIN_EXE_freerotor");
const CONTROLLER: &str = env!("CARGO_BIN_EXE_freerotor-controller");
const CASE2: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/config/closed_loop_case2.toml");

/// Runs a shell script inside a fresh user + network namespace with only loopback up
/// (multicast routed to it), and returns its standard output; panics with its standard error
/// when it fails.
fn in_netns(script: &str) -> String {
    let full = format!(
        "set -e; ip link set lo up; ip link set lo multicast on; \
         ip route add 224.0.0.0/4 dev lo; {script}"
    );
    let out = Command::new("unshare")
        .args(["-rn", "sh", "-c", &full])
        .output()
        .expect("unshare (util-linux) and ip (iproute2) are needed for the ROS 2 tests");
    let stdout = String::from_utf8_lossy(&out.stdout).to_string();
    assert!(
        out.status.success(),
        "namespace script failed ({}):\n{script}\nstdout:\n{stdout}\nstderr:\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    stdout
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("freerotor-ros-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

struct Csv {
    names: Vec<String>,
    rows: Vec<Vec<f64>>,
}

fn read_csv(p: &Path) -> Csv {
    let s = std::fs::read_to_string(p).unwrap();
    let mut lines = s.lines();
    let names = lines
        .next()
        .unwrap()
        .split(',')
        .map(str::to_string)
        .collect();
    let rows = lines
        .map(|l| l.split(',').map(|v| v.parse::<f64>().unwrap()).collect())
        .collect();
    Csv { names, rows }
}

fn summary(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap()
}

/// Runs plant (lockstep, both controllers external) and example controller; returns the
/// output folder and the controller's report.
fn lockstep(dir: &Path, controller_flags: &str) -> serde_json::Value {
    lockstep_env(dir, "", controller_flags)
}

/// As [`lockstep`], the plant in formulation `form` (`--model`).
fn lockstep_model(dir: &Path, form: Formulation) -> serde_json::Value {
    lockstep_run(dir, "", &format!("--model {}", form.name()), "")
}

/// As [`lockstep`], with environment assignments `env` for both processes.
fn lockstep_env(dir: &Path, env: &str, controller_flags: &str) -> serde_json::Value {
    lockstep_run(dir, env, "", controller_flags)
}

/// As [`lockstep_env`], with `plant_flags` for the plant.
fn lockstep_run(
    dir: &Path,
    env: &str,
    plant_flags: &str,
    controller_flags: &str,
) -> serde_json::Value {
    let script = format!(
        "{env} {PLANT} ros {CASE2} {plant_flags} --external all --out {out} --timeout 30 > {out}/plant.json 2> {out}/plant.err & P=$!; \
         {env} {CONTROLLER} {CASE2} {controller_flags} > {out}/controller.json; \
         wait $P",
        out = dir.display()
    );
    in_netns(&script);
    serde_json::from_str(&std::fs::read_to_string(dir.join("controller.json")).unwrap()).unwrap()
}

/// The same closed loop in process, state rows as in the plant's trajectory.
fn in_process() -> (Vec<f64>, Vec<Vec<f64>>) {
    in_process_model(Formulation::Nonlinear)
}

/// [`in_process`] with the plant in formulation `form`.
fn in_process_model(form: Formulation) -> (Vec<f64>, Vec<Vec<f64>>) {
    let (cfg, spec) = load_with_control(Path::new(CASE2)).unwrap();
    let opts = cfg.loop_options(form);
    let sys = cfg.system.unwrap();
    let spec = spec.unwrap();
    let mut ch = channels(&spec).unwrap();
    let res = run_channels(&sys, cfg.initial_state.as_ref().unwrap(), &mut ch, &opts).unwrap();
    (res.traj.t, res.traj.y)
}

/// Largest difference between the plant's states and the in-process ones, each column scaled
/// by its largest magnitude.
fn compare(csv: &Csv, t: &[f64], y: &[Vec<f64>]) -> f64 {
    assert_eq!(csv.rows.len(), t.len(), "same number of periods");
    let n = y[0].len();
    let mut worst: f64 = 0.0;
    for j in 0..n {
        let scale = y.iter().map(|r| r[j].abs()).fold(0.0, f64::max).max(1e-300);
        for (i, row) in csv.rows.iter().enumerate() {
            assert_eq!(row[0], t[i], "same instants");
            worst = worst.max((row[1 + j] - y[i][j]).abs() / scale);
        }
    }
    worst
}

fn relative_whirl(csv: &Csv) -> Vec<f64> {
    let col = |n: &str| csv.names.iter().position(|c| c == n).unwrap();
    let (x1, y1, x2, y2) = (
        col("body1.X"),
        col("body1.Y"),
        col("body2.X"),
        col("body2.Y"),
    );
    csv.rows
        .iter()
        .map(|r| (r[x2] - r[x1]).hypot(r[y2] - r[y1]))
        .collect()
}

#[test]
fn lockstep_over_ros2_equals_the_in_process_closed_loop() {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let dir = tmp("lockstep");
    let report = lockstep(&dir, "");
    assert_eq!(report["steps"], 2001);
    let csv = read_csv(&dir.join("trajectory.csv"));
    let (t, y) = in_process();
    let worst = compare(&csv, &t, &y);
    assert!(worst <= 1e-12, "plant over ROS 2 vs in process: {worst:e}");
    // and the loop does its job: the supercritical whirl dies out
    let a = relative_whirl(&csv);
    assert!(
        a.last().unwrap() < &(0.2 * a[0]),
        "whirl {} -> {}",
        a[0],
        a.last().unwrap()
    );
    let s = summary(&dir);
    assert_eq!(s["periods"], 2001);
    assert_eq!(s["accepted"]["/cmd/wrench"], 2001);
    assert_eq!(s["accepted"]["/cmd/centre"], 2001);
    assert_eq!(s["rejected"], serde_json::json!({}));
}

/// The plant runs the paper's semi-linearization (`--model semi-linear-paper`) over ROS 2 as in
/// process, and it is not the nonlinear plant.
#[test]
fn lockstep_over_ros2_with_the_paper_semi_linearization_equals_the_in_process_loop() {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let dir = tmp("lockstep_paper");
    let report = lockstep_model(&dir, Formulation::SemiLinearPaper);
    assert_eq!(report["steps"], 2001);
    let csv = read_csv(&dir.join("trajectory.csv"));
    let (t, y) = in_process_model(Formulation::SemiLinearPaper);
    let worst = compare(&csv, &t, &y);
    assert!(worst <= 1e-12, "plant over ROS 2 vs in process: {worst:e}");
    let (t, y) = in_process();
    let other = compare(&csv, &t, &y);
    assert!(
        other > 1e-9,
        "the paper plant equals the nonlinear one: {other:e}"
    );
}

#[test]
fn malformed_commands_are_rejected_counted_and_never_reach_the_plant() {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let dir = tmp("malformed");
    // also on another domain, with DDS restricted to loopback by the ROS 2 variables
    let report = lockstep_env(
        &dir,
        "ROS_DOMAIN_ID=17 ROS_LOCALHOST_ONLY=1",
        "--inject-malformed",
    );
    let injected: BTreeMap<String, u64> =
        serde_json::from_value(report["injected"].clone()).unwrap();
    // every kind the plant must reject was sent
    for k in [
        "wrench.non_finite",
        "wrench.from_future",
        "wrench.too_old",
        "wrench.unknown_frame",
        "array.non_finite",
        "array.wrong_length",
    ] {
        assert!(
            injected.get(k).copied().unwrap_or(0) > 0,
            "{k} not injected: {injected:?}"
        );
    }
    let s = summary(&dir);
    let mut counted = BTreeMap::new();
    for (input, kind) in [("/cmd/wrench", "wrench"), ("/cmd/centre", "array")] {
        if let Some(m) = s["rejected"][input].as_object() {
            for (reason, n) in m {
                counted.insert(format!("{kind}.{reason}"), n.as_u64().unwrap());
            }
        }
    }
    assert_eq!(
        counted, injected,
        "rejected per input and reason = injected"
    );
    assert_eq!(s["accepted"]["/cmd/wrench"], 2001);
    assert_eq!(s["accepted"]["/cmd/centre"], 2001);
    // none reached the plant: the trajectory is the clean closed loop's
    let csv = read_csv(&dir.join("trajectory.csv"));
    let (t, y) = in_process();
    let worst = compare(&csv, &t, &y);
    assert!(
        worst <= 1e-12,
        "with malformed commands interleaved: {worst:e}"
    );
    assert!(csv.rows.iter().flatten().all(|v| v.is_finite()));
}

/// A 10 s real-time session at 1 kHz with both controllers external, the controller killed
/// part-way: the plant steps every period of its simulated clock, applies the controller's
/// commands while it runs, and its watchdog zeroes them once the controller is dead. Nothing here
/// depends on how fast the machine is: the periods are counted and the instants checked in
/// simulated time, and the commands are checked by their order in the trajectory. How late the
/// periods start (the plant's lateness and its own overruns) is measured by `benches/ros.rs`.
#[test]
fn real_time_steps_every_period_and_the_watchdog_zeroes_a_dead_controllers_command() {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let dir = tmp("realtime");
    let script = format!(
        "{PLANT} ros {CASE2} --mode realtime --rate 1000 --duration 10 --external all --out {out} \
           --timeout 30 > {out}/plant.json 2> {out}/plant.err & P=$!; \
         {CONTROLLER} {CASE2} --idle-timeout 30 > {out}/controller.json 2>&1 & C=$!; \
         sleep 6; kill -9 $C; wait $P",
        out = dir.display()
    );
    in_netns(&script);
    let s = summary(&dir);
    // every period of the 10 s at 1 kHz was stepped, missed or not
    assert_eq!(s["periods"], 10_001, "{s}");
    let missed = s["missed_periods"].as_u64().unwrap();
    let not_running = s["missed_periods_not_running"].as_u64().unwrap();
    assert!(not_running <= missed && missed <= 10_001, "{s}");
    for input in ["/cmd/wrench", "/cmd/centre"] {
        let accepted = s["accepted"][input].as_u64().unwrap();
        assert!((1..=10_001).contains(&accepted), "{input}: {s}");
        assert!(s["watchdog_zeroed"][input].as_u64().unwrap() >= 1, "{s}");
        assert_eq!(s["stale_at_end"][input], true);
    }
    // one row per period, at the instants of the simulated 1 kHz clock
    let csv = read_csv(&dir.join("trajectory.csv"));
    assert_eq!(csv.rows.len(), 10_001);
    for (k, r) in csv.rows.iter().enumerate() {
        assert!(
            (r[0] - k as f64 * 1e-3).abs() <= 1e-12 * (1.0 + r[0]),
            "row {k} at t = {}",
            r[0]
        );
    }
    // the held commands: non-zero while the controller ran, zero from the watchdog on, to the end
    let cmd_cols: Vec<usize> = csv
        .names
        .iter()
        .enumerate()
        .filter(|(_, n)| n.starts_with("wrench.torque") || n.starts_with("centre."))
        .map(|(i, _)| i)
        .collect();
    assert!(cmd_cols.len() >= 4);
    let active = |r: &Vec<f64>| cmd_cols.iter().any(|&c| r[c] != 0.0);
    let first_active = csv
        .rows
        .iter()
        .position(active)
        .expect("commands were applied");
    let last_active = csv.rows.iter().rposition(active).unwrap();
    assert!(first_active <= last_active);
    assert!(
        last_active + 1 < csv.rows.len(),
        "the commands were never zeroed: held until t = {}",
        csv.rows[last_active][0]
    );
    assert!(csv.rows[last_active + 1..].iter().all(|r| !active(r)));
    assert!(csv.rows.last().unwrap()[0] == 10.0);
}

/// The Python of the virtual environment with Eclipse Cyclone DDS's binding (`.ci/run` makes
/// it: `python3 -m venv target/cyclone-venv`, `pip install cyclonedds`).
/// The Python of a virtual environment with Cyclone DDS's binding (`FREEROTOR_CYCLONE_PYTHON`,
/// or `target/cyclone-venv`, made and filled from PyPI on first use with the version .ci/run
/// pins): the independent DDS peer of the interoperability tests. Set up once per test run.
fn cyclone_python() -> String {
    static PYTHON: std::sync::OnceLock<Result<String, String>> = std::sync::OnceLock::new();
    let setup = || -> Result<String, String> {
        if let Ok(p) = std::env::var("FREEROTOR_CYCLONE_PYTHON") {
            return Ok(p);
        }
        let venv = concat!(env!("CARGO_MANIFEST_DIR"), "/target/cyclone-venv");
        let python = format!("{venv}/bin/python");
        let has_binding = |py: &str| {
            Command::new(py)
                .args(["-c", "import cyclonedds"])
                .output()
                .is_ok_and(|o| o.status.success())
        };
        if has_binding(&python) {
            return Ok(python);
        }
        let run = |cmd: &mut Command| -> Result<(), String> {
            let out = cmd.output().map_err(|e| format!("{cmd:?}: {e}"))?;
            if out.status.success() {
                Ok(())
            } else {
                Err(format!("{cmd:?}: {}", String::from_utf8_lossy(&out.stderr)))
            }
        };
        if !Path::new(&python).exists() {
            run(Command::new("python3").args(["-m", "venv", venv]))?;
        }
        run(Command::new(format!("{venv}/bin/pip")).args(["install", "-q", "cyclonedds==11.0.1"]))?;
        if has_binding(&python) {
            Ok(python)
        } else {
            Err(format!(
                "{python} cannot import cyclonedds after its installation"
            ))
        }
    };
    match PYTHON.get_or_init(setup) {
        Ok(p) => p.clone(),
        Err(e) => panic!(
            "the interoperability tests need Cyclone DDS's Python binding, which could not be \
             set up: {e}"
        ),
    }
}

const PEER: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/ros/cyclone_peer.py");

fn json_file(p: &Path) -> serde_json::Value {
    let s = std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    serde_json::from_str(&s).unwrap_or_else(|e| panic!("{}: {e}\n{s}", p.display()))
}

fn exit_code(dir: &Path) -> i32 {
    std::fs::read_to_string(dir.join("plant.exit"))
        .unwrap()
        .trim()
        .parse()
        .unwrap()
}

/// A real-time run with a `--duration inf` plant and a controller on Cyclone DDS: the peer
/// receives and decodes every topic; its bad commands (non-finite, huge, out of limits, wrong
/// length, from the future, too old, in an unknown frame), sent between good ones, are refused
/// or clamped and counted as sent, and the plant keeps running; SIGTERM from the peer ends the
/// run with exit status 0, a complete summary and the last state, and the peer sees the plant's
/// participant leave within 1 s.
#[test]
fn a_cyclone_dds_peer_reads_every_topic_its_bad_commands_are_counted_and_sigterm_keeps_the_outputs()
{
    cyclone_realtime_run("clamp");
}

/// The same run with `--out-of-limits refuse`: the commands outside the limits are refused and
/// counted as `out_of_limits`, none is clamped, the plant keeps running.
#[test]
fn a_cyclone_dds_peer_s_out_of_limit_commands_are_refused_and_counted_when_the_plant_refuses() {
    cyclone_realtime_run("refuse");
}

/// A real-time run against the Cyclone DDS peer, out-of-limit commands handled by `action`.
fn cyclone_realtime_run(action: &str) {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let dir = tmp(&format!("cyclone_realtime_{action}"));
    // an older run's summary in the same folder must not survive this run
    std::fs::write(dir.join("summary.json"), r#"{"older_run": true}"#).unwrap();
    let py = cyclone_python();
    let script = format!(
        "{PLANT} ros {CASE2} --mode realtime --rate 1000 --duration inf --external all \
           --command-bound 100 --out-of-limits {action} --out {out} --timeout 30 > {out}/plant.json 2> {out}/plant.err & P=$!; \
         {py} {PEER} realtime $P 4 > {out}/peer.json 2> {out}/peer.err; \
         set +e; wait $P; echo $? > {out}/plant.exit",
        out = dir.display()
    );
    in_netns(&script);
    let peer = json_file(&dir.join("peer.json"));
    assert_eq!(exit_code(&dir), 0, "a stop that was asked for: {peer}");
    // every topic arrived and decoded with the layouts of the .msg definitions
    for t in [
        "/body1/imu",
        "/body1/odom",
        "/body2/imu",
        "/body2/odom",
        "/joint_states",
        "/state",
        "/clock",
        "/diagnostics",
        "/tf",
    ] {
        assert!(peer["counts"][t].as_u64().unwrap() > 0, "{t}: {peer}");
    }
    assert_eq!(peer["imu_frame"], "body1");
    assert!((peer["imu_quaternion_norm"].as_f64().unwrap() - 1.0).abs() < 1e-12);
    assert_eq!(peer["odom_frames"], serde_json::json!(["world", "body2"]));
    assert_eq!(peer["state_lengths"], serde_json::json!([12, 12]));
    assert_eq!(peer["state_names"][5], "body1.theta");
    assert_eq!(peer["joint_names"].as_array().unwrap().len(), 6);
    // /tf: world -> each body, the odometry's pose
    assert_eq!(
        peer["tf"],
        serde_json::json!([["world", "body1"], ["world", "body2"]])
    );
    assert!(
        peer["tf_odom_common_periods"].as_u64().unwrap() > 0,
        "{peer}"
    );
    assert_eq!(peer["tf_body2_translation"], peer["odom_body2_position"]);
    // covariances: case 2's sensor has no noise (exact, not the all-zero "unknown"); the
    // acceleration it does not measure is "not provided" (-1)
    let diag = |k: &str| -> Vec<f64> {
        let v: Vec<f64> = serde_json::from_value(peer[k].clone()).unwrap();
        vec![v[0], v[4], v[8]]
    };
    assert_eq!(diag("imu_orientation_covariance"), [1e-30; 3]);
    assert_eq!(diag("imu_angular_velocity_covariance"), [1e-30; 3]);
    assert_eq!(peer["imu_linear_acceleration_covariance"][0], -1.0);
    let keys: Vec<&str> = peer["diagnostic_keys"]
        .as_array()
        .unwrap()
        .iter()
        .map(|k| k.as_str().unwrap())
        .collect();
    for k in ["energy_j", "undecodable_samples", "/cmd/centre.clamped"] {
        assert!(keys.contains(&k), "{k} not in the diagnostics: {keys:?}");
    }
    if action == "refuse" {
        let k = "/cmd/centre.rejected.out_of_limits";
        assert!(keys.contains(&k), "{k} not in the diagnostics: {keys:?}");
    }
    // every bad command counted as what it was
    let s = summary(&dir);
    assert!(s.get("older_run").is_none(), "the older summary survived");
    let sent = &peer["sent"];
    let mut counted = BTreeMap::new();
    for (input, kind) in [("/cmd/wrench", "wrench"), ("/cmd/centre", "array")] {
        for (reason, n) in s["rejected"][input].as_object().into_iter().flatten() {
            counted.insert(format!("{kind}.{reason}"), n.as_u64().unwrap());
        }
        let clamped = s["clamped"][input].as_u64().unwrap_or(0);
        if clamped > 0 {
            counted.insert(format!("{kind}.clamped"), clamped);
        }
    }
    let mut expected: BTreeMap<String, u64> = serde_json::from_value(sent.clone()).unwrap();
    expected.remove("good");
    if action == "refuse" {
        // what a clamping plant clamps, a refusing one refuses
        for kind in ["wrench", "array"] {
            if let Some(n) = expected.remove(&format!("{kind}.clamped")) {
                *expected.entry(format!("{kind}.out_of_limits")).or_insert(0) += n;
            }
        }
    }
    assert_eq!(counted, expected, "counted by the plant = sent by the peer");
    assert!(sent["good"].as_u64().unwrap() > 0);
    assert!(s["accepted"]["/cmd/wrench"].as_u64().unwrap() > 0);
    // the rejections were a WARN while they were new, not for the rest of the run
    let diags: Vec<(u64, String)> = serde_json::from_value(peer["diagnostics"].clone()).unwrap();
    assert!(
        diags
            .iter()
            .any(|(l, m)| *l == 1 && m.contains("commands rejected")),
        "{diags:?}"
    );
    let (_, last) = diags.last().unwrap();
    assert!(!last.contains("rejected"), "the WARN stuck: {diags:?}");
    // the plant kept running to the signal, and kept its last state
    assert_eq!(s["signal"], "SIGTERM", "{s}");
    assert!(s["stopped"].is_null(), "{s}");
    assert!(s["periods"].as_u64().unwrap() > 3000, "{s}");
    let csv = read_csv(&dir.join("trajectory.csv"));
    assert_eq!(
        csv.rows.len(),
        1,
        "a run without end keeps its last instant"
    );
    assert_eq!(csv.rows[0][0], s["sim_time_s"].as_f64().unwrap());
    assert!(csv.rows[0].iter().all(|v| v.is_finite()));
    // the last period's messages reached the peer before the plant left (/clock carries whole
    // nanoseconds: equal to the nanosecond)
    let (last, end) = (
        peer["last_clock_s"].as_f64().unwrap(),
        s["sim_time_s"].as_f64().unwrap(),
    );
    assert!(
        (last - end).abs() < 1e-9,
        "last /clock {last} s, end {end} s: {peer}"
    );
    // the peer saw the participant leave at once, not at the end of its lease
    let left = peer["left_after_s"]
        .as_f64()
        .expect("the plant was seen leaving");
    assert!(left < 1.0, "left {left} s after SIGTERM");
}

/// SIGINT (Ctrl-C) during a `--duration inf` real-time run with the example controller, headers
/// stamped by the system clock: exit status 0, the summary names the signal, the trajectory
/// holds the last state, and nothing of an older run's outputs is left.
#[test]
fn sigint_during_an_endless_run_writes_a_complete_summary_and_the_last_state() {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let dir = tmp("sigint");
    std::fs::write(dir.join("summary.json"), r#"{"older_run": true}"#).unwrap();
    std::fs::write(dir.join("trajectory.csv"), "t_s\n99\n").unwrap();
    let script = format!(
        "{PLANT} ros {CASE2} --mode realtime --rate 1000 --duration inf --external all \
           --header-stamps system --stamp-clock system \
           --out {out} --timeout 30 > {out}/plant.json 2> {out}/plant.err & P=$!; \
         {CONTROLLER} {CASE2} --idle-timeout 2 > {out}/controller.json 2>&1 & C=$!; \
         sleep 4; kill -INT $P; set +e; wait $P; echo $? > {out}/plant.exit; wait $C",
        out = dir.display()
    );
    in_netns(&script);
    assert_eq!(exit_code(&dir), 0);
    let s = summary(&dir);
    assert!(s.get("older_run").is_none());
    assert_eq!(s["signal"], "SIGINT", "{s}");
    // headers stamped by the system clock, and the controller's commands with them, checked
    // against the system clock: a simulated-time stamp would be refused as too old
    assert!(s["accepted"]["/cmd/wrench"].as_u64().unwrap() > 0, "{s}");
    assert_eq!(s["rejected"], serde_json::json!({}), "{s}");
    let csv = read_csv(&dir.join("trajectory.csv"));
    assert_eq!(csv.rows.len(), 1);
    assert_eq!(csv.rows[0][0], s["sim_time_s"].as_f64().unwrap());
    assert!(csv.rows[0][0] > 1.0);
}

/// Lockstep driven from Cyclone DDS with commands stamped by the peer's ROS time (the latest
/// `/clock`, as `now()` of a `use_sim_time` node): the peer takes the example controller's
/// commands from `/ctl/...`, stamps each wrench from its clock and publishes it on the plant's
/// command topics; 2 s of case 2 equal the in-process closed loop.
#[test]
fn lockstep_driven_from_cyclone_dds_with_clock_stamped_commands_equals_the_in_process_loop() {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let dir = tmp("cyclone_lockstep");
    let py = cyclone_python();
    let script = format!(
        "{PLANT} ros {CASE2} --external all --out {out} --timeout 30 > {out}/plant.json 2> {out}/plant.err & P=$!; \
         {py} {PEER} relay 3 > {out}/peer.json 2> {out}/peer.err & R=$!; \
         {CONTROLLER} {CASE2} --remap cmd/wrench:=/ctl/wrench --remap cmd/centre:=/ctl/centre \
           > {out}/controller.json; \
         wait $P; wait $R",
        out = dir.display()
    );
    in_netns(&script);
    let peer = json_file(&dir.join("peer.json"));
    assert_eq!(peer["relayed"], 2001, "{peer}");
    // every period's /clock and IMU, the last one's included, reached the peer
    assert_eq!(peer["counts"]["/clock"], 2001, "{peer}");
    assert_eq!(peer["counts"]["/body1/imu"], 2001, "{peer}");
    let s = summary(&dir);
    assert_eq!(s["accepted"]["/cmd/wrench"], 2001, "{s}");
    assert_eq!(s["accepted"]["/cmd/centre"], 2001, "{s}");
    assert_eq!(s["late"], 0, "{s}");
    let csv = read_csv(&dir.join("trajectory.csv"));
    let (t, y) = in_process();
    let worst = compare(&csv, &t, &y);
    assert!(
        worst <= 1e-12,
        "driven from Cyclone DDS vs in process: {worst:e}"
    );
}

/// A controller on Cyclone DDS that publishes its commands best effort cannot match the plant's
/// reliable command readers: the plant reports the mismatch on `/diagnostics` (ERROR) and
/// refuses to start in lockstep, naming the topic and both QoS; an older summary is gone.
#[test]
fn a_best_effort_controller_is_a_qos_mismatch_the_lockstep_plant_refuses_to_start_with() {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let dir = tmp("best_effort");
    std::fs::write(dir.join("summary.json"), r#"{"older_run": true}"#).unwrap();
    let py = cyclone_python();
    let script = format!(
        "{PLANT} ros {CASE2} --external all --out {out} --timeout 3 > {out}/plant.json 2> {out}/plant.err & P=$!; \
         {py} {PEER} best_effort 5 > {out}/peer.json 2> {out}/peer.err; \
         set +e; wait $P; echo $? > {out}/plant.exit",
        out = dir.display()
    );
    in_netns(&script);
    assert_ne!(exit_code(&dir), 0);
    let err = std::fs::read_to_string(dir.join("plant.err")).unwrap();
    for needle in [
        "QoS mismatch",
        "/cmd/centre",
        "/cmd/wrench",
        "offers best effort",
        "requests reliable",
        "does not start",
    ] {
        assert!(err.contains(needle), "`{needle}` not in:\n{err}");
    }
    let peer = json_file(&dir.join("peer.json"));
    assert!(
        peer["levels"].as_array().unwrap().contains(&2.into()),
        "{peer}"
    );
    let e = peer["errors"][0].as_str().unwrap();
    assert!(
        e.contains("QoS mismatch") && e.contains("best effort"),
        "{e}"
    );
    assert!(
        !dir.join("summary.json").exists(),
        "the older summary survived"
    );
}

/// A plant that cannot go on (a wrench of 1e300 N, let through by `--command-bound 1e300`,
/// makes the integrator fail) publishes an ERROR diagnostic with the reason, writes its
/// outputs and exits non-zero.
#[test]
fn a_plant_that_cannot_go_on_reports_an_error_writes_its_outputs_and_exits_non_zero() {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let dir = tmp("diverge");
    let py = cyclone_python();
    let script = format!(
        "{PLANT} ros {CASE2} --mode realtime --rate 1000 --duration 30 --external attitude \
           --command-bound 1e300 --out {out} --timeout 30 > {out}/plant.json 2> {out}/plant.err & P=$!; \
         {py} {PEER} diverge 4 > {out}/peer.json 2> {out}/peer.err; \
         set +e; wait $P; echo $? > {out}/plant.exit",
        out = dir.display()
    );
    in_netns(&script);
    let err = std::fs::read_to_string(dir.join("plant.err")).unwrap();
    assert_ne!(exit_code(&dir), 0, "{err}");
    assert!(
        err.contains("cannot go on") || err.contains("integrat"),
        "{err}"
    );
    let s = summary(&dir);
    assert!(s["stopped"].is_string(), "{s}");
    assert!(s["sim_time_s"].as_f64().unwrap() < 30.0);
    let csv = read_csv(&dir.join("trajectory.csv"));
    assert!(!csv.rows.is_empty());
    let peer = json_file(&dir.join("peer.json"));
    assert!(
        peer["levels"].as_array().unwrap().contains(&2.into()),
        "no ERROR diagnostic: {peer}"
    );
}

/// In real time, an input that never delivered is an ERROR on `/diagnostics` for as long as it
/// has not, and one that went stale a WARN while it is: the peer on Cyclone DDS never sends an
/// actuator array, and sends wrenches for the first half of its run only.
#[test]
fn an_input_never_delivered_is_an_error_and_a_stale_one_a_warning_while_it_lasts() {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let dir = tmp("inputs");
    let py = cyclone_python();
    let script = format!(
        "{PLANT} ros {CASE2} --mode realtime --rate 1000 --duration inf --external all \
           --out {out} --timeout 30 > {out}/plant.json 2> {out}/plant.err & P=$!; \
         {py} {PEER} inputs 4 > {out}/peer.json 2> {out}/peer.err; \
         kill -TERM $P; wait $P",
        out = dir.display()
    );
    in_netns(&script);
    let peer = json_file(&dir.join("peer.json"));
    let diags: Vec<(f64, u64, String)> =
        serde_json::from_value(peer["diagnostics"].clone()).unwrap();
    let first_half: Vec<_> = diags.iter().filter(|d| d.0 > 0.5 && d.0 < 1.8).collect();
    let second_half: Vec<_> = diags.iter().filter(|d| d.0 > 2.5).collect();
    assert!(
        !first_half.is_empty() && !second_half.is_empty(),
        "{diags:?}"
    );
    for (_, level, m) in first_half.iter().chain(&second_half) {
        assert_eq!(*level, 2, "{m}");
        assert!(m.contains("no command ever received on /cmd/centre"), "{m}");
    }
    assert!(
        first_half
            .iter()
            .all(|d| !d.2.contains("/cmd/wrench stale")),
        "{first_half:?}"
    );
    assert!(
        second_half
            .iter()
            .all(|d| d.2.contains("/cmd/wrench stale")),
        "{second_half:?}"
    );
    let s = summary(&dir);
    assert_eq!(s["accepted"]["/cmd/centre"], 0);
    assert!(
        s["watchdog_zeroed"]["/cmd/wrench"].as_u64().unwrap() >= 1,
        "{s}"
    );
}

/// The spin-up from rest through the critical speed (`config/spin_up_case2.toml`: the spin
/// torque an input of the plant's loop, the attitude law that holds from standstill and the
/// damper driven by the example controller over DDS) equals the same loop in process.
#[test]
fn lockstep_spin_up_over_ros2_equals_the_in_process_spin_up() {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let cfg_path = concat!(env!("CARGO_MANIFEST_DIR"), "/config/spin_up_case2.toml");
    let dir = tmp("spin-up");
    let script = format!(
        "{PLANT} ros {cfg_path} --external all --out {out} --timeout 30 > {out}/plant.json 2> {out}/plant.err & P=$!; \
         {CONTROLLER} {cfg_path} > {out}/controller.json; \
         wait $P",
        out = dir.display()
    );
    in_netns(&script);
    let (cfg, spec) = load_with_control(Path::new(cfg_path)).unwrap();
    let opts = cfg.loop_options(Formulation::Nonlinear);
    let sys = cfg.system.clone().unwrap();
    let mut ch = channels(&spec.unwrap()).unwrap();
    ch.push(freerotor::control::spin_up::channel(cfg.spin_up.as_ref().unwrap(), &sys).unwrap());
    let res = run_channels(&sys, cfg.initial_state.as_ref().unwrap(), &mut ch, &opts).unwrap();
    let csv = read_csv(&dir.join("trajectory.csv"));
    let worst = compare(&csv, &res.traj.t, &res.traj.y);
    assert!(
        worst <= 1e-12,
        "spin-up over ROS 2 vs in process: {worst:e}"
    );
    // and it spun up: body1's spin rate from rest to the stop speed
    let col = csv
        .names
        .iter()
        .position(|c| c == "body1.theta_dot")
        .unwrap();
    let (first, last) = (csv.rows[0][col], csv.rows.last().unwrap()[col]);
    assert!(first.abs() < 1.0 && last > 990.0, "spin {first} -> {last}");
}
