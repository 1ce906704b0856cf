//! `freerotor design` of the whole loop from standstill: a design that cannot meet a stated
//! constraint exits 3, writes no `designed.toml` (its least violation apart, named so) and
//! names the constraint and by how much, for each kind of constraint; the optimum's
//! sensitivity intervals.

use crate::common::{freerotor_bin, fresh_temp_dir, run_design_command, shipped_design};
use std::path::{Path, PathBuf};

fn config(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("config")
        .join(name)
}

/// The shipped whole-loop design of case 2 (`config/design_case2.design.toml`) on 11 speeds,
/// its base by absolute path, with `edit` applied to its text; run by the command line into a
/// fresh folder: (exit status, standard output, output folder).
fn run_design(name: &str, edit: &dyn Fn(String) -> String) -> (Option<i32>, String, PathBuf) {
    let dir = fresh_temp_dir(name);
    let f = shipped_design(
        "design_case2.design.toml",
        "closed_loop_case2_from_rest.toml",
        11,
        &dir,
        edit,
    );
    let out = dir.join("out");
    let r = run_design_command(&f, &out);
    let stdout = String::from_utf8_lossy(&r.stdout).to_string();
    assert!(
        r.status.code().is_some(),
        "{}",
        String::from_utf8_lossy(&r.stderr)
    );
    (r.status.code(), stdout, out)
}

/// Only the damper's c_nr on its interval, the rate listed as `rates`: a quick search.
fn damper_only(t: String, rates: &str) -> String {
    let kr = "[[parameter]]\npath = \"control.attitude.kr_n_m\"\nfrom = 0.001\nto = 1.0\nspacing = \"log\"\n\n";
    assert!(t.contains(kr));
    t.replace(kr, "").replace(
        "values = [1000.0, 2000.0, 4000.0]",
        &format!("values = {rates}"),
    )
}

fn assert_infeasible(name: &str, key: &str, edit: &dyn Fn(String) -> String) {
    let (code, stdout, out) = run_design(name, edit);
    assert_eq!(code, Some(3), "{stdout}");
    assert!(!out.join("designed.toml").exists(), "{stdout}");
    let kept = std::fs::read_to_string(out.join("least_violation.toml")).unwrap();
    assert!(kept.starts_with("# NOT A DESIGN"), "{kept}");
    assert!(kept.contains(&format!("MISSES {key}")), "{kept}");
    // named with how much it misses, in the summary and in design.json
    assert!(stdout.contains(&format!("{key} misses by ")), "{stdout}");
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("design.json")).unwrap()).unwrap();
    let v = json["design"]["best"]["violations"].as_array().unwrap();
    let mine = v
        .iter()
        .find(|x| x["constraint"] == key)
        .unwrap_or_else(|| panic!("{key} not among {v:?}"));
    assert!(mine["short_by"].as_f64().unwrap() >= 0.0, "{mine}");
    // the least violation still loads as a configuration
    freerotor::config::load(&out.join("least_violation.toml")).unwrap();
}

#[test]
fn shipped_whole_loop_design_is_feasible_and_writes_designed_toml() {
    let (code, stdout, out) = run_design("design-ok", &|t| damper_only(t, "[2000.0, 4000.0]"));
    assert_eq!(code, Some(0), "{stdout}");
    assert!(out.join("designed.toml").exists());
    assert!(!out.join("least_violation.toml").exists());
    // the designed loop holds from standstill over the grid, continuous and sampled
    let cfg = freerotor::config::load(&out.join("designed.toml")).unwrap();
    let (sys, spec) = (cfg.system.unwrap(), cfg.control.unwrap());
    let cl = freerotor::control::ClosedLoop::new(&sys, &spec).unwrap();
    for w in (0..=10).map(|i| i as f64 * 200.0) {
        for l in [
            freerotor::control::Loop::Continuous,
            freerotor::control::Loop::Sampled,
        ] {
            let x = cl.modes(l, w).unwrap().least_decay_1_s();
            assert!(x >= 0.05, "{l:?} at {w}: {x}");
        }
    }
    // and over the whole range: its closed-loop Campbell diagram has no threshold in either loop
    let speeds: Vec<f64> = (0..=200).map(|i| i as f64 * 10.0).collect();
    let c = cl
        .campbell(
            &speeds,
            &[],
            &freerotor::prelude::CampbellOptions::default(),
        )
        .unwrap();
    for d in [&c.continuous, c.sampled.as_ref().unwrap()] {
        assert!(d.thresholds.is_empty(), "thresholds {:?}", d.thresholds);
    }
    for x in c
        .least_decay_continuous_1_s
        .iter()
        .chain(&c.least_decay_sampled_1_s)
    {
        assert!(*x > 0.0, "{x}");
    }
    // the printed value has the digits its 1 % interval justifies
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("design.json")).unwrap()).unwrap();
    let s = &json["design"]["sensitivity"][0];
    let (v, lo, hi) = (
        s["value"].as_f64().unwrap(),
        s["within_1_percent"][0].as_f64().unwrap(),
        s["within_1_percent"][1].as_f64().unwrap(),
    );
    assert!(lo <= v && v <= hi, "{s}");
    let (lo5, hi5) = (
        s["within_5_percent"][0].as_f64().unwrap(),
        s["within_5_percent"][1].as_f64().unwrap(),
    );
    assert!(lo5 <= lo && hi <= hi5, "{s}");
    let shown = s["shown"].as_f64().unwrap();
    assert!((shown - v).abs() <= hi - lo, "{s}");
    assert!(stdout.contains("to the "), "{stdout}");
}

#[test]
fn unreachable_decay_rate_exits_3_and_is_named() {
    assert_infeasible("design-decay", "min_decay_rate_1_s", &|t| {
        damper_only(t, "[4000.0]").replace("min_decay_rate_1_s = 0.05", "min_decay_rate_1_s = 5.0")
    });
}

#[test]
fn delay_margin_a_slow_damper_cannot_keep_exits_3_and_is_named() {
    // at 1 kHz the carrier turns 2 rad per sample at 2000 rad/s: no c_nr keeps an extra one
    assert_infeasible("design-delay", "min_delay_margin", &|t| {
        damper_only(t, "[1000.0]")
            .replace("min_decay_rate_1_s = 0.05", "min_decay_rate_1_s = -1000.0")
            .replace("to_rad_s = 2000.0", "to_rad_s = 1800.0")
    });
}

#[test]
fn actuator_lag_the_loop_cannot_hold_exits_3_and_is_named() {
    assert_infeasible("design-lag", "actuator_bandwidth_hz", &|t| {
        damper_only(t, "[4000.0]").replace(
            "min_delay_margin_samples = 1",
            "min_delay_margin_samples = 1\nactuator_bandwidth_hz = 2.0",
        )
    });
}

#[test]
fn force_budget_a_large_offset_exceeds_exits_3_and_is_named() {
    assert_infeasible("design-budget", "budget", &|t| {
        damper_only(t, "[4000.0]")
            .replace(
                "min_delay_margin_samples = 1",
                "min_delay_margin_samples = 0",
            )
            .replace("\"initial.body2.X\" = 1.0e-3", "\"initial.body2.X\" = 0.05")
    });
}

#[test]
fn probability_twenty_samples_cannot_prove_exits_3_and_is_named() {
    // 20 samples: even if all keep the margin, the lower end of the 95 % interval is 0.84
    assert_infeasible("design-robust", "required_probability", &|t| {
        damper_only(t, "[4000.0]")
            .replace("min_delay_margin_samples = 1", "min_delay_margin_samples = 0")
            + "\n[uncertainty]\nsamples = 20\nseed = 7\nconfidence = 0.95\nrequired_probability = 0.9\n\n[[uncertainty.parameter]]\npath = \"spring[*].stiffness_n_m\"\ndistribution = \"normal\"\nrelative_sd = 0.1\n"
    });
}

#[test]
fn robust_design_over_200_samples_meets_its_probability_in_a_separate_uncertainty_study() {
    let dir = fresh_temp_dir("design-robust-check");
    let src = std::fs::read_to_string(config("design_case2_robust.design.toml")).unwrap();
    let f = shipped_design(
        "design_case2_robust.design.toml",
        "closed_loop_case2_from_rest.toml",
        101,
        &dir,
        &|t| t,
    );
    let out = dir.join("design");
    let r = run_design_command(&f, &out);
    assert_eq!(
        r.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&r.stdout)
    );
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("design.json")).unwrap()).unwrap();
    let met = &json["design"]["best"]["robust_met"];
    let (k, n) = (met[0].as_u64().unwrap(), met[1].as_u64().unwrap());
    assert_eq!(n, 200);
    // the designed file, studied on its own: the same samples (the design file's
    // [uncertainty] tables as written), the same speeds, the decay constraint as a margin
    let unc = &src[src.find("[uncertainty]").unwrap()..];
    let study = format!(
        "title = \"the robust design, studied\"\nbase = \"designed.toml\"\n\n[speed]\nfrom_rad_s = 0.0\nto_rad_s = 2000.0\npoints = 101\noperating_rad_s = 1000.0\n\n[margins]\nmin_decay_rate_over_range_1_s = 0.08\n\n{unc}"
    );
    let sf = out.join("check.study.toml");
    std::fs::write(&sf, study).unwrap();
    let rep = dir.join("study");
    let r = std::process::Command::new(freerotor_bin())
        .args([
            "report",
            sf.to_str().unwrap(),
            "--out",
            rep.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert_eq!(
        r.status.code(),
        Some(0),
        "the study of the designed file passes: {}{}",
        String::from_utf8_lossy(&r.stdout),
        String::from_utf8_lossy(&r.stderr)
    );
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(rep.join("report.json")).unwrap()).unwrap();
    let all = &report["uncertainty"]["probabilities"][0];
    assert_eq!(all["samples"].as_u64(), Some(200), "{all}");
    // the study counts the samples the design counted
    assert_eq!(all["met"].as_u64(), Some(k), "{all}");
    assert!(k < n, "some samples miss the margin: {k} of {n}");
    assert!(all["interval"][0].as_f64().unwrap() >= 0.85, "{all}");
}
