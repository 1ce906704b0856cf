//! Shipped outputs against the outputs recorded with the binary of commit 34f7862, before
//! `ode_solvers::Dop853` was replaced by freerotor's own DOP853 (`tests/data/recorded/`, made
//! by `tests/data/recorded/record.sh`; its README says how).
//!
//! * Outputs that do not integrate the open loop must be unchanged: `reproduce table3` and
//!   `table4` (JSON), `report`'s `report.json`, and `simulate` of the closed-loop
//!   configurations (their hold segments always used freerotor's DOP853) equal the recorded
//!   values to 1e-12 relative, number by number; the whirl speeds of the report's Campbell
//!   diagrams (continued along the sweep) to 1e-12 relative or 1e-10 of the diagram's largest
//!   whirl speed, the normwise accuracy of the eigen-solvers.
//! * Outputs of the open-loop integrator (`reproduce table1`, `simulate` of the open-loop
//!   configurations) may change, but only within the recorded run's own error. That error is
//!   measured against a tight run recorded with the same old binary (rtol and atol divided by
//!   1000): for every CSV column `j`, over the recorded rows `k`,
//!   `max_k |new − rec| ≤ max_k |rec − tight| + 1e-12 · max_k max(|rec|, |new|)` (the last
//!   term is the CSV's print resolution, 13 significant digits); for every Table 1 value,
//!   `|new − rec| ≤ |rec − tight| + 1e-12 · s`, with `s = |rec|` for the orbit radius and the
//!   axial amplitude and `s = 1` for the speed loss `Δω/ω = 1 − ω(1 s)/ω₀` (a difference of two
//!   numbers near 1: its resolution is that of `ω(1 s)/ω₀`, and a recorded and a tight run can
//!   agree to the last bit, an error of 0 that says nothing below that resolution).
//!
//! Time histories are compared at the recorded rows only (about 100 per run and the last one:
//! every `⌈rows / 100⌉`-th row), arrays of `report.json` longer than 50 at every
//! `⌈len / 40⌉`-th element and the last; the same reduction is applied to the new output.

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;

const BIN: &str = env!("CARGO_BIN_EXE_freerotor");

fn repo() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn recorded(rel: &str) -> PathBuf {
    repo().join("tests/data/recorded").join(rel)
}

fn read(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// A fresh scratch folder for one test.
fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("freerotor-recorded-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Runs the current binary in the repository root; its stdout.
fn run(args: &[&str]) -> String {
    let out = Command::new(BIN)
        .args(args)
        .current_dir(repo())
        .output()
        .expect("run freerotor");
    assert!(
        out.status.success(),
        "freerotor {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

/// Every `k`-th index (`k = ⌈len / per⌉`) and the last one.
fn picks(len: usize, per: usize) -> Vec<usize> {
    let k = len.div_ceil(per).max(1);
    let mut idx: Vec<usize> = (0..len).step_by(k).collect();
    if len > 0 && idx.last() != Some(&(len - 1)) {
        idx.push(len - 1);
    }
    idx
}

/// A CSV time history: header and rows, with wall-clock columns (`*_solve_s`) dropped.
struct Csv {
    head: Vec<String>,
    rows: Vec<Vec<f64>>,
}

fn parse_csv(text: &str) -> Csv {
    let mut lines = text.lines();
    let head: Vec<String> = lines
        .next()
        .unwrap()
        .split(',')
        .map(str::to_string)
        .collect();
    let keep: Vec<usize> = (0..head.len())
        .filter(|&i| !head[i].ends_with("_solve_s"))
        .collect();
    let rows = lines
        .map(|l| {
            let cells: Vec<&str> = l.split(',').collect();
            keep.iter().map(|&i| cells[i].parse().unwrap()).collect()
        })
        .collect();
    Csv {
        head: keep.iter().map(|&i| head[i].clone()).collect(),
        rows,
    }
}

/// The rows `record.sh` keeps of a full time history.
fn reduce_csv(full: Csv) -> Csv {
    let idx = picks(full.rows.len(), 100);
    Csv {
        head: full.head,
        rows: idx.iter().map(|&i| full.rows[i].clone()).collect(),
    }
}

/// The CSV that `simulate … --out dir` wrote (the only one in `dir`).
fn simulated_csv(dir: &Path) -> Csv {
    let csv: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "csv"))
        .collect();
    assert_eq!(csv.len(), 1, "one CSV in {}", dir.display());
    parse_csv(&read(&csv[0]))
}

/// `simulate config/<cfg>.toml --model <model> [--duration <d>]`, reduced as recorded.
fn simulate(cfg: &str, model: &str, duration: Option<&str>) -> Csv {
    let name = format!(
        "{cfg}_{model}{}",
        duration.map_or(String::new(), |d| format!("_{d}s"))
    );
    let dir = scratch(&name);
    let config = format!("config/{cfg}.toml");
    let mut args = vec![
        "simulate",
        config.as_str(),
        "--model",
        model,
        "--format",
        "json",
    ];
    if let Some(d) = duration {
        args.extend(["--duration", d]);
    }
    let out = dir.to_str().unwrap().to_string();
    args.extend(["--out", out.as_str()]);
    run(&args);
    let csv = reduce_csv(simulated_csv(&dir));
    let _ = std::fs::remove_dir_all(&dir);
    csv
}

fn rel_close(a: f64, b: f64, rel: f64) -> bool {
    a == b || (a - b).abs() <= rel * a.abs().max(b.abs())
}

/// Every number of `new` within `rel` of `rec`, every string and key equal.
fn json_close(new: &Value, rec: &Value, rel: f64, at: &str) {
    json_close_floor(new, rec, rel, 0.0, at)
}

/// As [`json_close`], numbers also equal when within `floor` of each other.
fn json_close_floor(new: &Value, rec: &Value, rel: f64, floor: f64, at: &str) {
    match (new, rec) {
        (Value::Number(a), Value::Number(b)) => {
            let (a, b) = (a.as_f64().unwrap(), b.as_f64().unwrap());
            assert!(
                rel_close(a, b, rel) || (a - b).abs() <= floor,
                "{at}: {a} != recorded {b}"
            );
        }
        (Value::Array(a), Value::Array(b)) => {
            assert_eq!(a.len(), b.len(), "{at}: length");
            for (i, (x, y)) in a.iter().zip(b).enumerate() {
                json_close_floor(x, y, rel, floor, &format!("{at}[{i}]"));
            }
        }
        (Value::Object(a), Value::Object(b)) => {
            let ka: Vec<_> = a.keys().collect();
            let kb: Vec<_> = b.keys().collect();
            assert_eq!(ka, kb, "{at}: keys");
            for (k, x) in a {
                json_close_floor(x, &b[k], rel, floor, &format!("{at}.{k}"));
            }
        }
        _ => assert_eq!(new, rec, "{at}"),
    }
}

/// `report.json` as `record.sh` keeps it: arrays longer than 50 thinned to about 40 elements.
fn reduce_json(v: Value) -> Value {
    match v {
        Value::Array(a) => {
            let a = if a.len() > 50 {
                picks(a.len(), 40)
                    .into_iter()
                    .map(|i| a[i].clone())
                    .collect()
            } else {
                a
            };
            Value::Array(a.into_iter().map(reduce_json).collect())
        }
        Value::Object(o) => {
            Value::Object(o.into_iter().map(|(k, x)| (k, reduce_json(x))).collect())
        }
        x => x,
    }
}

fn json(text: &str) -> Value {
    serde_json::from_str(text).expect("JSON")
}

#[test]
fn reproduce_table3_and_table4_json_as_recorded() {
    for t in ["table3", "table4"] {
        let new = json(&run(&["reproduce", t, "--format", "json"]));
        let rec = json(&read(&recorded(&format!("{t}.json"))));
        json_close(&new, &rec, 1e-12, t);
    }
}

#[test]
fn report_json_as_recorded() {
    let dir = scratch("report");
    run(&["report", "--out", dir.to_str().unwrap(), "--format", "json"]);
    let new = reduce_json(json(&read(&dir.join("report.json"))));
    let mut rec = json(&read(&recorded("report.reduced.json")));
    let mut new = new;
    // fields added after the recording (the rotordynamics margins and the operating range, checked
    // against hand computations in `report_margins`): compared where the recording has them
    for k in ["operating_range_rad_s", "orders", "frequency_max_rad_s"] {
        if rec["study"].get(k).is_none() {
            new["study"].as_object_mut().unwrap().remove(k);
        }
    }
    for (p, q) in new["points"]
        .as_array_mut()
        .unwrap()
        .iter_mut()
        .zip(rec["points"].as_array().unwrap())
    {
        for k in ["min_log_decrement", "separation", "threshold_bracket_rad_s"] {
            if q["margins"].get(k).is_none() {
                p["margins"].as_object_mut().unwrap().remove(k);
            }
        }
    }
    // the Campbell diagrams' whirl speeds: to 1e-10 of each diagram's largest, the normwise
    // accuracy of the eigen-solvers (the continuation along the sweep converges each eigenpair
    // to rounding level, where the digits of a decay rate near zero are rounding); the rest
    // of the report as recorded
    let points = |v: &mut Value| -> Vec<Value> {
        v["points"]
            .as_array_mut()
            .expect("points")
            .iter_mut()
            .map(|p| p["campbell"]["branches"].take())
            .collect()
    };
    let (bn, br) = (points(&mut new), points(&mut rec));
    assert_eq!(bn.len(), br.len(), "report.json: points");
    for (i, (x, y)) in bn.iter().zip(&br).enumerate() {
        let scale = y
            .as_array()
            .expect("branches")
            .iter()
            .flat_map(|b| {
                let f = b["frequency_rad_s"]
                    .as_array()
                    .expect("frequencies")
                    .clone();
                let d = b["decay_rate_1_s"].as_array().expect("decay rates").clone();
                f.into_iter().zip(d)
            })
            .map(|(f, d)| f.as_f64().unwrap_or(0.0).hypot(d.as_f64().unwrap_or(0.0)))
            .fold(0.0, f64::max);
        let at = format!("report.json.points[{i}].campbell.branches");
        json_close_floor(x, y, 1e-12, 1e-10 * scale, &at);
    }
    json_close(&new, &rec, 1e-12, "report.json");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn simulate_closed_loop_configs_as_recorded() {
    for cfg in ["closed_loop_case2", "closed_loop_case4"] {
        let new = simulate(cfg, "nonlinear", None);
        let rec = parse_csv(&read(&recorded(&format!("sim/{cfg}_nonlinear.csv"))));
        assert_eq!(new.head, rec.head, "{cfg}: columns");
        assert_eq!(new.rows.len(), rec.rows.len(), "{cfg}: rows");
        for (r, (a, b)) in new.rows.iter().zip(&rec.rows).enumerate() {
            for (j, (x, y)) in a.iter().zip(b).enumerate() {
                assert!(
                    rel_close(*x, *y, 1e-12),
                    "{cfg} row {r} {}: {x} != recorded {y}",
                    new.head[j]
                );
            }
        }
    }
}

/// The open-loop runs of `record.sh`: configuration, model, `--duration` (None: the config's).
const OPEN_LOOP: &[(&str, &str, Option<&str>)] = &[
    ("fixed_rotor", "nonlinear", None),
    ("fixed_rotor", "linear", None),
    ("fixed_rotor", "linear-drag", None),
    ("twin_case1", "nonlinear", None),
    ("twin_case1", "semi-linear", None),
    ("twin_case1", "linear", None),
    ("twin_case2", "nonlinear", None),
    ("twin_case2", "semi-linear", None),
    ("twin_case2", "linear", None),
    ("twin_case3", "nonlinear", None),
    ("twin_case3", "semi-linear", None),
    ("twin_case3", "linear", None),
    ("twin_case4", "nonlinear", None),
    ("twin_case4", "semi-linear", None),
    ("twin_case4", "linear", None),
];

#[test]
fn simulate_open_loop_configs_within_recorded_error() {
    let mut failures = Vec::new();
    for &(cfg, model, duration) in OPEN_LOOP {
        let name = format!(
            "{cfg}_{model}{}",
            duration.map_or(String::new(), |d| format!("_{d}s"))
        );
        let new = simulate(cfg, model, duration);
        let rec = parse_csv(&read(&recorded(&format!("sim/{name}.csv"))));
        let tight = parse_csv(&read(&recorded(&format!("sim/{name}.tight.csv"))));
        assert_eq!(new.head, rec.head, "{name}: columns");
        assert_eq!(new.rows.len(), rec.rows.len(), "{name}: rows");
        assert_eq!(tight.rows.len(), rec.rows.len(), "{name}: tight rows");
        for j in 0..rec.head.len() {
            let (mut diff, mut err, mut scale) = (0.0f64, 0.0f64, 0.0f64);
            for k in 0..rec.rows.len() {
                let (n, r, t) = (new.rows[k][j], rec.rows[k][j], tight.rows[k][j]);
                diff = diff.max((n - r).abs());
                err = err.max((r - t).abs());
                scale = scale.max(r.abs()).max(n.abs());
            }
            let bound = err + 1e-12 * scale;
            if diff > bound {
                failures.push(format!(
                    "{name} {}: max |new - recorded| = {diff:e} > recorded error {err:e} \
                     + print resolution {:e}",
                    rec.head[j],
                    1e-12 * scale
                ));
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn reproduce_table1_within_recorded_error() {
    let new = json(&run(&["reproduce", "table1", "--format", "json"]));
    let rec = json(&read(&recorded("table1.json")));
    let tight = json(&read(&recorded("table1.tight.json")));
    let tight_value = |case: &str, quantity: &str, model: &str| -> f64 {
        let model = if model == "linear" {
            "linear-drag"
        } else {
            model
        };
        let run = tight
            .as_array()
            .unwrap()
            .iter()
            .find(|r| r["case"] == case && r["model"] == model)
            .unwrap_or_else(|| panic!("tight run {case} {model}"));
        let (key, scale) = match quantity {
            "orbit_radius_um" => ("orbit_radius_max_m", 1e6),
            "dw_over_w_1s" => ("dw_over_w", 1.0),
            "z_max_um" => ("z_max_m", 1e6),
            q => panic!("quantity {q}"),
        };
        run["summary"][key].as_f64().unwrap() * scale
    };
    let (new, rec) = (new.as_array().unwrap(), rec.as_array().unwrap());
    assert_eq!(new.len(), rec.len());
    let mut failures = Vec::new();
    for (n, r) in new.iter().zip(rec) {
        for k in ["table", "case", "quantity", "model", "paper"] {
            assert_eq!(n[k], r[k], "table1 row {r}");
        }
        let (case, quantity, model) = (
            r["case"].as_str().unwrap(),
            r["quantity"].as_str().unwrap(),
            r["model"].as_str().unwrap(),
        );
        let (vn, vr) = (n["value"].as_f64().unwrap(), r["value"].as_f64().unwrap());
        let err = (vr - tight_value(case, quantity, model)).abs();
        let scale = if quantity == "dw_over_w_1s" {
            1.0
        } else {
            vr.abs()
        };
        if (vn - vr).abs() > err + 1e-12 * scale {
            failures.push(format!(
                "table1 {case} {quantity} {model}: new {vn} recorded {vr}: difference {:e} > \
                 recorded error {err:e}",
                (vn - vr).abs()
            ));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn simulate_sampled_every_5_us_ends_at_the_end_time() {
    let dir = scratch("sample_dt");
    run(&[
        "simulate",
        "config/twin_case1.toml",
        "--sample-dt",
        "5e-6",
        "--format",
        "json",
        "--out",
        dir.to_str().unwrap(),
    ]);
    let csv = simulated_csv(&dir);
    assert_eq!(csv.rows.len(), 20_001, "samples at 0, 5 us, …, 0.1 s");
    let t_last = csv.rows.last().unwrap()[0];
    assert!((t_last - 0.1).abs() < 1e-12, "last sample at {t_last} s");
    let t_mid = csv.rows[12_345][0];
    assert!(
        (t_mid - 12_345.0 * 5e-6).abs() < 1e-15,
        "sample 12345 at {t_mid} s"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
