//! Spin-up runs in studies: a study whose base has `[spin_up]` spins each point up by the
//! runner of `freerotor simulate` and keeps its peaks (the same numbers as `simulate`'s
//! `spin_up.json`), checks the spin-up margins per point (a failing one exits 3 and is named),
//! and resumes keeping its finished points.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use crate::common::{freerotor_bin as bin, fresh_temp_dir as tmp};

fn shipped(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("config")
        .join(name)
}

fn freerotor(args: &[&str]) -> Output {
    Command::new(bin()).args(args).output().unwrap()
}

fn arg(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// A study of the shipped biased spin-up base in `dir`: the velocity bias swept over `values`,
/// with the margins `margins` (TOML lines).
fn study(dir: &Path, values: &str, margins: &str) -> PathBuf {
    std::fs::copy(
        shipped("spin_up_case2_bias.toml"),
        dir.join("spin_up_case2_bias.toml"),
    )
    .unwrap();
    let s = dir.join("spin.study.toml");
    std::fs::write(
        &s,
        format!(
            "title = \"spin-up study\"\nbase = \"spin_up_case2_bias.toml\"\n[speed]\nfrom_rad_s = 0.0\n\
             to_rad_s = 1200.0\npoints = 13\noperating_rad_s = 1000.0\n[[sweep]]\n\
             path = \"control.sensor.bias_velocity_m_s[0]\"\nvalues = {values}\n[margins]\n{margins}\n"
        ),
    )
    .unwrap();
    s
}

fn report_json(out: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(out.join("report.json")).unwrap()).unwrap()
}

#[test]
fn a_points_spin_up_peaks_are_those_of_simulate_of_the_same_file() {
    let dir = tmp("spin-up-study-same");
    let s = study(&dir, "[1.0e-3, 2.0e-3]", "max_spin_up_whirl_m = 1.0");
    let out = dir.join("out");
    let o = freerotor(&["report", arg(&s), "--out", arg(&out)]);
    assert_eq!(o.status.code(), Some(0), "{o:?}");
    let r = report_json(&out);
    // the second point's file, written out: the base with the bias 2 mm/s
    let base = std::fs::read_to_string(dir.join("spin_up_case2_bias.toml")).unwrap();
    let line = "bias_velocity_m_s = [1.0e-3, 0.0, 0.0]";
    assert!(base.contains(line));
    let point = dir.join("point1.toml");
    std::fs::write(
        &point,
        base.replace(line, "bias_velocity_m_s = [2.0e-3, 0.0, 0.0]"),
    )
    .unwrap();
    let sim = dir.join("sim");
    let o = freerotor(&["simulate", arg(&point), "--out", arg(&sim)]);
    assert_eq!(o.status.code(), Some(0), "{o:?}");
    let expected: serde_json::Value =
        serde_json::from_slice(&std::fs::read(sim.join("spin_up.json")).unwrap()).unwrap();
    let got = &r["points"][1]["spin_up"]["summary"];
    // the same runner on the same file: the same numbers, bit for bit
    assert_eq!(got, &expected);
    assert!(r["points"][1]["spin_up"].get("stopped").is_none());
    // the forcing doubled between the points doubles the whirl at the crossing
    let whirl = |k: usize| {
        r["points"][k]["spin_up"]["summary"]["relative_lateral_m"]["value"]
            .as_f64()
            .unwrap()
    };
    let ratio = whirl(1) / whirl(0);
    assert!((ratio - 2.0).abs() < 1e-3, "{ratio}");
    // the crossing of the critical speed, 34.6 rad/s, decides the peak
    let at = got["relative_lateral_m"]["speed_rad_s"].as_f64().unwrap();
    assert!((25.0..40.0).contains(&at), "{at}");
    // the check is the peak against its bound
    let check = &r["points"][1]["margins"]["checks"][0];
    assert_eq!(check[0], "max_spin_up_whirl_m");
    assert_eq!(check[2].as_f64().unwrap(), whirl(1));
    assert_eq!(check[3], true);
}

#[test]
fn a_failing_spin_up_margin_exits_3_naming_it() {
    let dir = tmp("spin-up-study-fail");
    // 1 mm/s whirls about 2.8e-5 m at the crossing and pushes 0.25 N
    let s = study(
        &dir,
        "[1.0e-3]",
        "max_spin_up_whirl_m = 1.0e-5\nmax_spin_up_force_n = 1.0",
    );
    let out = dir.join("out");
    let o = freerotor(&["report", arg(&s), "--out", arg(&out)]);
    assert_eq!(o.status.code(), Some(3), "{o:?}");
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.contains("FAIL (max_spin_up_whirl_m)"), "{text}");
    assert!(text.contains("spin-up of body1: 0 -> 1000 rad/s"), "{text}");
    assert!(text.contains("sensitivity (sampled loop) zone "), "{text}");
    let r = report_json(&out);
    let checks = r["points"][0]["margins"]["checks"].as_array().unwrap();
    let by = |n: &str| checks.iter().find(|c| c[0] == n).unwrap().clone();
    assert_eq!(by("max_spin_up_whirl_m")[3], false);
    let force = by("max_spin_up_force_n");
    assert_eq!(force[3], true);
    let f = force[2].as_f64().unwrap();
    assert!((0.2..0.3).contains(&f), "{f}");
    let html = std::fs::read_to_string(out.join("index.html")).unwrap();
    assert!(html.contains(r#"<table id="spin-up">"#));
    // a spin-up margin on a base without [spin_up] is refused, naming the key and the line
    let plain = dir.join("plain.study.toml");
    std::fs::copy(
        shipped("closed_loop_case2.toml"),
        dir.join("closed_loop_case2.toml"),
    )
    .unwrap();
    std::fs::write(
        &plain,
        "base = \"closed_loop_case2.toml\"\n[speed]\nfrom_rad_s = 0.0\nto_rad_s = 100.0\npoints = 3\n\
         [margins]\nmax_spin_up_whirl_m = 1e-4\n",
    )
    .unwrap();
    let o = freerotor(&["report", arg(&plain), "--out", arg(&dir.join("p"))]);
    assert_eq!(o.status.code(), Some(2), "{o:?}");
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(
        e.contains("margins.max_spin_up_whirl_m")
            && e.contains("plain.study.toml:7")
            && e.contains("[spin_up]"),
        "{e}"
    );
}

#[test]
fn a_resumed_spin_up_study_keeps_its_finished_points() {
    let dir = tmp("spin-up-study-resume");
    let s = study(
        &dir,
        "[0.5e-3, 1.0e-3, 2.0e-3]",
        "max_spin_up_whirl_m = 4.0e-5",
    );
    let out = dir.join("out");
    let args = |fmt: bool| {
        let mut v: Vec<&str> = vec!["report", arg(&s), "--out", arg(&out)];
        if fmt {
            v.extend(["--format", "json"]);
        }
        v
    };
    let o = freerotor(&args(false));
    assert_eq!(o.status.code(), Some(3), "{o:?}");
    let reference = std::fs::read(out.join("report.json")).unwrap();
    // an interrupted run: the last point never saved, no report
    let points = out.join("points");
    std::fs::remove_file(points.join("p00002.json")).unwrap();
    std::fs::remove_file(out.join("report.json")).unwrap();
    // a finished point is read back, not computed again: a mark in its file survives
    let kept = std::fs::read_to_string(points.join("p00001.json")).unwrap();
    let marked = kept.replacen("\"label\":\"", "\"label\":\"kept ", 1);
    assert_ne!(marked, kept);
    std::fs::write(points.join("p00001.json"), &marked).unwrap();
    let p1 = std::fs::read(points.join("p00001.json")).unwrap();
    let o = freerotor(&args(true));
    assert_eq!(o.status.code(), Some(3), "{o:?}");
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["run"]["already_done"], 2);
    assert_eq!(v["run"]["computed"], 1);
    assert_eq!(std::fs::read(points.join("p00001.json")).unwrap(), p1);
    let r = report_json(&out);
    assert!(r["points"][1]["label"]
        .as_str()
        .unwrap()
        .starts_with("kept "));
    // the recomputed point is the one of the uninterrupted run
    let full: serde_json::Value = serde_json::from_slice(&reference).unwrap();
    assert_eq!(r["points"][2], full["points"][2]);
    assert_eq!(r["points"][0], full["points"][0]);
    assert!(r["points"][2]["spin_up"]["summary"]["relative_lateral_m"].is_object());
}
