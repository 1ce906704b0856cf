//! Design of active dampers (`freerotor design`, `study::design`): the shipped case-2 design
//! study against a grid of c_nr values, the verdict on stability over the range, the files the
//! command writes, and the errors of design files.

use freerotor::config::design::{load, parse};
use freerotor::study::design::{design, evaluate_designs, Allowed};
use std::path::{Path, PathBuf};

fn config(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("config")
        .join(name)
}

/// The shipped damper-only case-2 design study (the precession law's base) with its speed grid
/// changed (`from`, `points`) and, where given, its least decay rate required.
fn case2_with_speeds(
    from: f64,
    points: usize,
    min_decay: Option<f64>,
) -> freerotor::config::design::DesignFile {
    let path = config("design_case2_damper_only.design.toml");
    let mut text = std::fs::read_to_string(&path)
        .unwrap()
        .replace("from_rad_s = 0.0", &format!("from_rad_s = {from:?}"))
        .replace("points = 101", &format!("points = {points}"));
    if let Some(m) = min_decay {
        text = text.replace(
            "[constraints]\n",
            &format!("[constraints]\nmin_decay_rate_1_s = {m:?}\n"),
        );
    }
    parse(&path, &text).unwrap()
}

#[test]
fn case2_design_is_at_least_every_c_nr_of_a_50_value_grid_within_the_constraints() {
    // the pointing modes below 171 rad/s are unstable whatever c_nr: the damper's design is
    // compared with the grid under the delay and budget constraints, any decay rate allowed
    let file = case2_with_speeds(0.0, 41, Some(-100.0));
    let pb = &file.problem;
    let d = design(pb, None, &|_| {}).unwrap();
    assert!(d.best.feasible(), "the case-2 design meets its constraints");
    // 50 values of c_nr over the allowed interval (log), at each allowed rate
    let (lo, hi) = match pb.parameters[0].allowed {
        Allowed::Interval { lower, upper, .. } => (lower, upper),
        _ => panic!("c_nr is searched on an interval"),
    };
    let rates = match &pb.parameters[1].allowed {
        Allowed::Values(v) => v.clone(),
        _ => panic!("the rate is listed"),
    };
    let grid = freerotor::study::grid(lo, hi, 50, true);
    let designs: Vec<Vec<f64>> = rates
        .iter()
        .flat_map(|r| grid.iter().map(move |c| vec![*c, *r]))
        .collect();
    let evals = evaluate_designs(pb, &designs).unwrap();
    let feasible: Vec<_> = evals.iter().filter(|e| e.feasible()).collect();
    assert!(
        !feasible.is_empty(),
        "some grid designs meet the constraints"
    );
    // at 1 kHz no c_nr keeps the extra sample of delay
    assert!(evals
        .iter()
        .filter(|e| e.values[1] == 1000.0)
        .all(|e| !e.feasible()));
    let grid_best = feasible
        .iter()
        .map(|e| e.least_decay_1_s)
        .fold(f64::NEG_INFINITY, f64::max);
    // Brent stops within 3e-7 of its optimum in the unit coordinate of c_nr; where the optimum is
    // a kink of the least decay rate the objective is off by at most its slope there (below
    // 30 1/s per unit coordinate on the scan) times that: 1e-5 1/s
    assert!(
        d.best.least_decay_1_s >= grid_best - 1e-5,
        "design {} < grid {}",
        d.best.least_decay_1_s,
        grid_best
    );
    // every mode (the unmoved floor included): the same floor for all, to round-off
    let grid_all = feasible
        .iter()
        .map(|e| e.least_decay_all_1_s)
        .fold(f64::NEG_INFINITY, f64::max);
    assert!(d.best.least_decay_all_1_s >= grid_all - 1e-9);
    // the floor: the attitude controller's pointing mode at low speed, unstable whatever c_nr
    assert!(d.floor.least_decay_1_s < 0.0);
    assert!(d.floor.speed_rad_s < 171.0);
    assert!(!d.stable_over_range);
    assert!(d
        .verdict
        .starts_with("no design of the allowed parameters is stable"));
    // the active design beats the passive rotating damper of its coefficient by far, and is the
    // passive non-rotating one where sampling is fast enough
    let least = |name: &str| {
        d.comparison
            .loops
            .iter()
            .find(|(n, _)| n == name)
            .unwrap()
            .1
            .least_reached()
    };
    assert!(least("passive_rotating") < 0.0);
    assert!((least("design") - least("passive_non_rotating")).abs() < 0.1 * least("design").abs());
}

#[test]
fn case2_design_above_the_pointing_instability_is_stable_over_the_range() {
    // above 171 rad/s the pointing modes are stable: the verdict turns
    let file = case2_with_speeds(200.0, 19, None);
    let d = design(&file.problem, None, &|_| {}).unwrap();
    assert!(d.floor.least_decay_1_s > 0.0, "{:?}", d.floor);
    assert!(d.stable_over_range, "{}", d.verdict);
    assert!(d.best.feasible());
    assert!(d.verdict.contains("is stable over"), "{}", d.verdict);
}

#[cfg(feature = "cli")]
#[test]
fn design_command_writes_a_config_that_loads_with_the_designed_values() {
    let dir = crate::common::fresh_temp_dir("design-cli");
    let f = crate::common::shipped_design(
        "design_case2_damper_only.design.toml",
        "closed_loop_case2.toml",
        11,
        &dir,
        &|t| {
            t.replace("from_rad_s = 0.0", "from_rad_s = 200.0")
                .replace("values = [1000.0, 2000.0, 4000.0]", "values = [4000.0]")
        },
    );
    let out = dir.join("out");
    let r = crate::common::run_design_command(&f, &out);
    assert_eq!(
        r.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&r.stderr)
    );
    let summary = String::from_utf8_lossy(&r.stdout);
    assert!(summary.contains("passive_rotating"), "{summary}");
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("design.json")).unwrap()).unwrap();
    let c = json["design"]["best"]["values"][0].as_f64().unwrap();
    let cfg = freerotor::config::load(&out.join("designed.toml")).unwrap();
    let spec = cfg.control.unwrap();
    assert_eq!(spec.dampers[0].c_nr_n_s_m, c);
    assert_eq!(spec.dampers[0].rate_hz, 4000.0);
    // the rest of the base is unchanged
    assert_eq!(spec.dampers[0].f_total_n, 80.0);
    let csv = std::fs::read_to_string(out.join("least_decay.csv")).unwrap();
    assert_eq!(csv.lines().count(), 12);
    assert!(csv.starts_with("speed_rad_s,counted,design_moved_1_s,"));
    let svg = std::fs::read_to_string(out.join("least_decay.svg")).unwrap();
    roxmltree::Document::parse(&svg).unwrap();
    let ev = std::fs::read_to_string(out.join("evaluations.csv")).unwrap();
    assert!(ev.lines().count() > 24);
}

#[test]
fn design_file_errors_name_the_key_the_line_and_the_range() {
    let path = config("design_case2.design.toml");
    let good = std::fs::read_to_string(&path).unwrap();
    let bad = |from: &str, to: &str, key: &str, allowed: &str| {
        assert!(good.contains(from), "{from}");
        let text = good.replacen(from, to, 1);
        let e = parse(&path, &text).unwrap_err().to_string();
        let line = text[..text.find(to).unwrap()].lines().count() + 1;
        assert!(
            e.contains(&format!("design_case2.design.toml:{line}")),
            "{e}"
        );
        assert!(e.contains(key), "{e}");
        assert!(e.contains(allowed), "{e}");
    };
    bad(
        "loop = \"sampled\"",
        "loop = \"fast\"",
        "`loop`",
        "continuous",
    );
    bad("to = 10000.0", "to = 5.0", "parameter[0].to", "to > from");
    bad(
        "path = \"control.damper[0].c_nr_n_s_m\"",
        "path = \"control.damper[0].c_nr_typo\"",
        "parameter[0].path",
        "dotted path",
    );
    bad(
        "damper = \"centre\"",
        "damper = \"middle\"",
        "budget.damper",
        "one of centre",
    );
    bad(
        "duration_s = 0.5",
        "duration_s = -1.0",
        "budget.duration_s",
        "0 < duration_s",
    );
    bad(
        "min_delay_margin_samples = 1",
        "min_delay_margin_samples = 99",
        "constraints.min_delay_margin_samples",
        "0 ..= 20",
    );
    bad(
        "min_decay_rate_1_s = 0.05",
        "min_decay_rate_1_s = 1e9",
        "constraints.min_decay_rate_1_s",
        "-1e6 ..= 1e6",
    );
    // a listed value the base's validation refuses: the design file's entry and the base's key
    let e = parse(
        &path,
        &good.replace(
            "values = [1000.0, 2000.0, 4000.0]",
            "values = [1000.0, -5.0]",
        ),
    )
    .unwrap_err();
    let chain = format!(
        "{e}: {}",
        std::error::Error::source(&e)
            .map(|s| s.to_string())
            .unwrap_or_default()
    );
    assert!(chain.contains("parameter[2]"), "{chain}");
    assert!(chain.contains("rate_hz"), "{chain}");
    // a base without an active damper
    let e = parse(
        &path,
        &good.replace("closed_loop_case2_from_rest.toml", "twin_case2.toml"),
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("no enabled active damper"), "{e}");
    // the shipped files load
    load(&config("design_case4.design.toml")).unwrap();
}
