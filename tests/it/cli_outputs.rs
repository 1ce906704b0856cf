//! What the commands print for machines: CSV that a CSV parser reads back with one field per
//! column, and one JSON shape of `modes` for a fixed rotor and a system of bodies.

use std::path::Path;
use std::process::Command;

fn freerotor(args: &[&str]) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_freerotor"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("freerotor runs");
    assert!(
        out.status.success(),
        "freerotor {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).expect("UTF-8 output")
}

/// Parses CSV text strictly (every record as long as the header); returns header and records.
fn parse_csv(text: &str) -> (Vec<String>, Vec<Vec<String>>) {
    let mut r = csv::ReaderBuilder::new()
        .flexible(false)
        .from_reader(text.as_bytes());
    let header: Vec<String> = r.headers().unwrap().iter().map(String::from).collect();
    let rows: Vec<Vec<String>> = r
        .records()
        .map(|rec| {
            let rec = rec.unwrap_or_else(|e| panic!("a record with the wrong field count: {e}"));
            rec.iter().map(String::from).collect()
        })
        .collect();
    for row in &rows {
        assert_eq!(row.len(), header.len());
    }
    (header, rows)
}

#[test]
fn reproduce_table1_csv_has_one_field_per_column() {
    let text = freerotor(&["reproduce", "table1", "--format", "csv"]);
    let (header, rows) = parse_csv(&text);
    assert_eq!(
        header,
        ["table", "case", "quantity", "model", "paper", "value", "rel_diff"]
    );
    assert!(!rows.is_empty());
    for row in &rows {
        assert_eq!(row[0], "table1");
        // the freerotor value is always a number
        row[5]
            .parse::<f64>()
            .unwrap_or_else(|_| panic!("value `{}` in {row:?}", row[5]));
    }
    // some quantity or case of Table 1 holds a comma: it must arrive in one field
    assert!(
        rows.iter().any(|r| r.iter().any(|f| f.contains(','))),
        "no field with a comma: the test would not see a quoting error"
    );
}

#[test]
fn modes_csv_parses_for_both_kinds_of_system() {
    let fixed = freerotor(&[
        "modes",
        "config/fixed_rotor.toml",
        "--speed",
        "0",
        "--speed",
        "1000",
        "--format",
        "csv",
    ]);
    let (h, rows) = parse_csv(&fixed);
    assert_eq!(h[0], "speed_rad_s");
    assert_eq!(
        rows.len(),
        10,
        "four whirl speeds and the axial mode at each speed"
    );
    let bodies = freerotor(&[
        "modes",
        "config/twin_case2.toml",
        "--speed",
        "1000",
        "--format",
        "csv",
    ]);
    let (h, rows) = parse_csv(&bodies);
    assert_eq!(h.len(), 8);
    assert_eq!(h[1], "loop");
    assert!(!rows.is_empty());
    assert!(rows.iter().all(|r| r[1] == "open"));
}

/// `modes` of a `[control]` file: the closed loop beside the open loop. Case 2 at 1000 rad/s
/// (docs/control.md): the forward translational whirl speed 36.38 − 10.73i open loop becomes
/// 27.72 + 10.78i with ideal controllers and 28.60 + 10.54i sampled at 1 kHz; the continuous
/// value equals the rotor with passive non-rotating dampers of the damping the QP synthesizes
/// (`c_nr · 2/(2 + ρ)`), computed here through the library.
#[test]
fn modes_of_a_control_file_show_the_closed_loop_beside_the_open_loop() {
    use freerotor::control::analysis::passive_equivalent;
    let json = freerotor(&[
        "modes",
        "config/closed_loop_case2.toml",
        "--speed",
        "1000",
        "--format",
        "json",
    ]);
    let v: serde_json::Value = serde_json::from_str(&json).unwrap();
    let cl = &v["speeds"][0]["closed_loop"];
    let fwd = cl["modes"]
        .as_array()
        .unwrap()
        .iter()
        .find(|m| m["kind"] == "translational" && m["direction"] == "forward")
        .expect("forward translational mode");
    let num = |x: &serde_json::Value| x.as_f64().unwrap();
    let round2 = |x: f64| (x * 100.0).round() / 100.0;
    let (f, d) = (
        num(&fwd["continuous"]["frequency_rad_s"]),
        num(&fwd["continuous"]["decay_rate_1_s"]),
    );
    assert_eq!((round2(f), round2(d)), (27.72, 10.78));
    assert_eq!(
        (
            round2(num(&fwd["open"]["frequency_rad_s"])),
            round2(num(&fwd["open"]["decay_rate_1_s"]))
        ),
        (36.38, -10.73)
    );
    assert_eq!(
        (
            round2(num(&fwd["sampled"]["frequency_rad_s"])),
            round2(num(&fwd["sampled"]["decay_rate_1_s"]))
        ),
        (28.60, 10.54)
    );
    let (cfg, spec) =
        freerotor::config::control::load_with_control(Path::new("config/closed_loop_case2.toml"))
            .unwrap();
    let sys = cfg.system.unwrap();
    let passive = passive_equivalent(&sys, &spec.unwrap()).unwrap();
    let p = freerotor::analysis::linear::modes(&passive, 1000.0)
        .unwrap()
        .modes
        .into_iter()
        .find(|m| {
            m.kind == freerotor::analysis::linear::ModeKind::Translational
                && m.direction == freerotor::analysis::linear::Direction::Forward
        })
        .unwrap();
    let rel = (f - p.frequency_rad_s).hypot(d - p.decay_rate_1_s) / f.hypot(d);
    assert!(rel < 1e-8, "{rel:e}");
    let e = &cl["effective_damping"][0];
    assert!((num(&e["lateral_n_s_m"]) - 1000.0 / 2.001).abs() < 1e-9);
    assert_eq!(cl["delay_margins"][1]["extra_samples"], 0);
    assert!(num(&cl["c_nr_multiplier"]["sampled"]["upper"]) > 40.0);

    // the same in text and CSV
    let text = freerotor(&["modes", "config/closed_loop_case2.toml", "--speed", "1000"]);
    assert!(text.contains("closed loop at 1000 rad/s"), "{text}");
    assert!(text.contains("27.7240"), "{text}");
    let csv = freerotor(&[
        "modes",
        "config/closed_loop_case2.toml",
        "--speed",
        "1000",
        "--format",
        "csv",
    ]);
    let (h, rows) = parse_csv(&csv);
    assert_eq!(h[1], "loop");
    for lp in ["open", "closed", "sampled"] {
        assert!(rows.iter().any(|r| r[1] == lp), "no {lp} rows");
    }
}

#[test]
fn a_trajectory_csv_quotes_names_with_commas() {
    use freerotor::numerics::integrate::Trajectory;
    let traj = Trajectory {
        t: vec![0.0, 0.5],
        y: vec![vec![1.0, 2.0], vec![3.0, 4.0]],
        ..Default::default()
    };
    let names = vec!["a,b".to_string(), "c \"d\"".to_string()];
    let extra = vec![("e".to_string(), vec![5.0, 6.0])];
    let text = freerotor::output::files::trajectory_csv(&traj, &names, &extra).unwrap();
    let (h, rows) = parse_csv(&text);
    assert_eq!(h, ["t", "a,b", "c \"d\"", "e"]);
    assert_eq!(rows.len(), 2);
    assert_eq!(rows[1][0].parse::<f64>().unwrap(), 0.5);
    assert_eq!(rows[1][3].parse::<f64>().unwrap(), 6.0);
    // the numbers in their shortest exact form (they read back to the same f64)
    assert_eq!(rows[0][1], "1.0");
    let x = 0.1 + 0.2;
    let traj = Trajectory {
        t: vec![0.0],
        y: vec![vec![x, 1e-300]],
        ..Default::default()
    };
    let text = freerotor::output::files::trajectory_csv(&traj, &names, &[]).unwrap();
    let (_, rows) = parse_csv(&text);
    assert_eq!(rows[0][1].parse::<f64>().unwrap(), x);
    assert_eq!(rows[0][2].parse::<f64>().unwrap(), 1e-300);
}

fn keys(v: &serde_json::Value) -> Vec<String> {
    let mut k: Vec<String> = v.as_object().unwrap().keys().cloned().collect();
    k.sort();
    k
}

#[test]
fn modes_json_has_one_shape_for_a_fixed_rotor_and_a_system_of_bodies() {
    let parse = |config: &str| -> serde_json::Value {
        let text = freerotor(&["modes", config, "--speed", "1000", "--format", "json"]);
        serde_json::from_str(&text).unwrap()
    };
    let fixed = parse("config/fixed_rotor.toml");
    let bodies = parse("config/twin_case2.toml");
    assert_eq!(fixed["system"], "fixed_rotor");
    assert_eq!(bodies["system"], "bodies");
    assert_eq!(keys(&fixed), keys(&bodies));
    for v in [&fixed, &bodies] {
        assert_eq!(keys(&v["natural_frequencies"][0]), ["kind", "rad_s"]);
        let at = &v["speeds"][0];
        assert_eq!(keys(at), ["modes", "rigid_body", "speed_rad_s"]);
        assert_eq!(at["speed_rad_s"], 1000.0);
        assert_eq!(
            keys(&at["modes"][0]),
            [
                "damping_ratio",
                "decay_rate_1_s",
                "direction",
                "frequency_rad_s",
                "kind",
                "relative_share"
            ]
        );
    }
    // the fixed rotor: four lateral whirl speeds and the axial mode
    let modes = fixed["speeds"][0]["modes"].as_array().unwrap();
    assert_eq!(modes.len(), 5);
    assert_eq!(modes[4]["kind"], "axial");
    assert!(Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("config/twin_case2.toml")
        .exists());
}

/// The paper's semi-linearization from the command line: `simulate` runs it for a twin (the
/// summary names it and reports a non-zero momentum drift) and refuses it, with the reason, for
/// the fixed rotor (one body, nothing between two bodies); eqs. (16)-(24) as printed are refused
/// for a system other than the Figure 3 twin and for a closed loop.
#[test]
fn simulate_semi_linear_paper_runs_a_twin_and_refuses_what_it_does_not_describe() {
    let out = crate::common::fresh_temp_dir("semi_linear_paper_cli");
    let dir = out.join("twin");
    let text = freerotor(&[
        "simulate",
        "config/twin_case1.toml",
        "--model",
        "semi-linear-paper",
        "--duration",
        "0.01",
        "--format",
        "json",
        "--out",
        dir.to_str().unwrap(),
    ]);
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    let run = &v["runs"][0];
    assert_eq!(run["model"], "semi-linear-paper");
    assert!(run["momentum_drift_rel"].as_f64().unwrap() > 1e-6, "{run}");
    let refused = |args: &[&str], reason: &str| {
        let o = Command::new(env!("CARGO_BIN_EXE_freerotor"))
            .args(args)
            .args([
                "--duration",
                "0.01",
                "--out",
                out.join("refused").to_str().unwrap(),
            ])
            .current_dir(env!("CARGO_MANIFEST_DIR"))
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(
            !o.status.success() && err.contains(reason),
            "{args:?}: {err}"
        );
    };
    refused(
        &[
            "simulate",
            "config/fixed_rotor.toml",
            "--model",
            "semi-linear-paper",
        ],
        "the fixed rotor is one body",
    );
    refused(
        &[
            "simulate",
            "config/spacecraft_boom.toml",
            "--model",
            "semi-linear-paper-as-printed",
        ],
        "describe only the twin rotor of Figure 3",
    );
    refused(
        &[
            "simulate",
            "config/closed_loop_case2.toml",
            "--model",
            "semi-linear-paper-as-printed",
        ],
        "a closed loop runs the nonlinear, semi-linear or semi-linear-paper model",
    );
}

/// `modes --campbell` of a `[control]` file: the closed-loop Campbell diagram as JSON and CSV
/// (the diagram itself is checked in closed_loop_campbell.rs).
#[test]
fn modes_campbell_of_a_control_file_gives_the_closed_loop_diagram() {
    let json = freerotor(&[
        "modes",
        "config/closed_loop_case2.toml",
        "--campbell",
        "0:2000:101",
        "--format",
        "json",
    ]);
    let v: serde_json::Value = serde_json::from_str(&json).unwrap();
    for lp in ["continuous", "sampled"] {
        assert_eq!(v[lp]["speeds_rad_s"].as_array().unwrap().len(), 101);
        assert_eq!(v[lp]["branches"].as_array().unwrap().len(), 8);
    }
    assert_eq!(v["least_decay_sampled_1_s"].as_array().unwrap().len(), 101);
    assert!(v["sampled"]["alias_rad_s"].as_f64().unwrap() > 0.0);
    assert!(v["continuous"].get("alias_rad_s").is_none());
    let th = |lp: &str| v[lp]["thresholds"].as_array().unwrap().clone();
    assert_eq!(th("continuous").len() + th("sampled").len(), 3);
    assert!(th("sampled").iter().any(|t| t["becomes_unstable"] == true));
    let csv = freerotor(&[
        "modes",
        "config/closed_loop_case2.toml",
        "--campbell",
        "0:2000:11",
        "--format",
        "csv",
    ]);
    let (h, rows) = parse_csv(&csv);
    assert_eq!(h[4], "loop");
    // 8 branches at 11 speeds, continuous and sampled
    assert_eq!(rows.len(), 8 * 11 * 2);
}
