//! The rotordynamics margins of a study report checked against hand computations for the Table
//! 2 case 2 twin rotor: the logarithmic decrement (API 684's stability criterion) and the
//! separation margin of the synchronous critical speed from the operating range (API 617).
//!
//! By hand: the relative translation `z = z1 − z2` of the twin (reduced mass μ = m/2 = 10 kg,
//! six isotropic springs of k = 2000 N/m, K = 6k; six isotropic dampers of c each, dissipating
//! in the frame of body 1, C = 6c) obeys `μ z'' + C z' + (K − iωC) z = 0`, decoupled from the
//! tilting. Its roots `s` give the whirl speeds `λ = −i s` (frequency Im s, decay rate −Re s),
//! the log decrement `2π decay / |frequency|`, and the forward critical speed: `s = iω` is a
//! root exactly when `K = μω²`, so the critical speed is `√(K/μ)` with zero damping there, an
//! unbounded amplification factor and API 617's largest margin above the range, 10 + 17 = 27 %.

use num_complex::Complex64 as C;
use serde_json::Value;
use std::path::Path;
use std::process::Command;

use crate::common::{freerotor_bin as bin, fresh_temp_dir as tmp};

const MU: f64 = 10.0;
const K: f64 = 6.0 * 2000.0;

/// The translational whirl speeds (forward, backward) at spin `w` with dampers of `c` each.
fn translational(w: f64, c: f64) -> [(f64, f64); 2] {
    let cc = 6.0 * c;
    let a = C::new(MU, 0.0);
    let b = C::new(cc, 0.0);
    let k = C::new(K, -w * cc);
    let disc = (b * b - 4.0 * a * k).sqrt();
    let roots = [(-b + disc) / (2.0 * a), (-b - disc) / (2.0 * a)];
    let mut l: Vec<(f64, f64)> = roots.iter().map(|s| (s.im, -s.re)).collect();
    l.sort_by(|x, y| y.0.total_cmp(&x.0)); // forward (positive frequency) first
    [l[0], l[1]]
}

fn log_dec((f, d): (f64, f64)) -> f64 {
    2.0 * std::f64::consts::PI * d / f.abs()
}

#[test]
fn case2_log_decrement_and_api617_separation_equal_hand_computations() {
    let dir = tmp("report-margins");
    let base = Path::new(env!("CARGO_MANIFEST_DIR")).join("config/twin_case2.toml");
    std::fs::copy(base, dir.join("twin_case2.toml")).unwrap();
    let study = dir.join("margins.study.toml");
    std::fs::write(
        &study,
        "title = \"case 2 margins\"\nbase = \"twin_case2.toml\"\n\
         [speed]\nfrom_rad_s = 0.0\nto_rad_s = 60.0\npoints = 241\noperating_rad_s = 20.0\n\
         operating_range_rad_s = [18.0, 25.0]\n\
         [[sweep]]\npath = \"damper[*].damping_n_s_m\"\nvalues = [1.0, 40.0]\n\
         [margins]\nmin_log_decrement = 0.1\nseparation = \"api617\"\n",
    )
    .unwrap();
    let out = dir.join("out");
    let st = crate::common::run_report(&study, &out);
    // the free rotor's nutation (rotational forward) is far below API 684's 0.1: exit 3
    crate::common::assert_exit(&st, 3);
    let report: Value =
        serde_json::from_slice(&std::fs::read(out.join("report.json")).unwrap()).unwrap();
    let modes = std::fs::read_to_string(out.join("modes.csv")).unwrap();
    let header: Vec<&str> = modes.lines().next().unwrap().split(',').collect();
    let col = |n: &str| header.iter().position(|h| *h == n).unwrap();
    let (ip, ilp, iw, ik, idr, iff, idd, ild) = (
        col("point"),
        col("loop"),
        col("speed_rad_s"),
        col("kind"),
        col("direction"),
        col("frequency_rad_s"),
        col("decay_rate_1_s"),
        col("log_decrement"),
    );
    for (point, c) in [(0usize, 1.0), (1, 40.0)] {
        let p = &report["points"][point];
        let m = &p["margins"];
        // log decrement of the translational modes at every grid speed of the operating range,
        // and the least of all modes there
        let mut checked = 0;
        let mut least_in_csv = f64::INFINITY;
        for line in modes.lines().skip(1) {
            // the label is quoted and holds no comma here
            let f: Vec<&str> = line.split(',').collect();
            if f[ip] != point.to_string() || f[ilp] != "open" {
                continue;
            }
            let w: f64 = f[iw].parse().unwrap();
            if !(18.0..=25.0).contains(&w) || f[ild].is_empty() {
                continue;
            }
            let ld: f64 = f[ild].parse().unwrap();
            least_in_csv = least_in_csv.min(ld);
            if f[ik] == "translational" {
                let hand = translational(w, c);
                let mode = if f[idr] == "forward" {
                    hand[0]
                } else {
                    hand[1]
                };
                let (fr, dr): (f64, f64) = (f[iff].parse().unwrap(), f[idd].parse().unwrap());
                assert!(
                    (fr - mode.0).abs() < 1e-9 * mode.0.abs(),
                    "frequency at {w}: {fr} vs {mode:?}"
                );
                assert!(
                    (dr - mode.1).abs() < 1e-8 * mode.1.abs().max(1e-3),
                    "decay at {w}: {dr} vs {mode:?}"
                );
                let want = log_dec(mode);
                assert!(
                    (ld - want).abs() < 1e-6 * want.abs(),
                    "log decrement at {w} rad/s ({}): {ld} vs hand {want}",
                    f[idr]
                );
                checked += 1;
            }
        }
        // 18..25 rad/s on a 0.25 rad/s grid: 29 speeds, forward and backward
        assert_eq!(checked, 58, "translational rows in the operating range");
        let (least, _, _) = (
            m["min_log_decrement"][0].as_f64().unwrap(),
            m["min_log_decrement"][1].as_str().unwrap(),
            m["min_log_decrement"][2].as_f64().unwrap(),
        );
        // the least over the range is at most the least on its grid speeds (the operating speed
        // is a grid speed here, so equal)
        assert!(
            (least - least_in_csv).abs() <= 1e-6 * least_in_csv.abs(),
            "least log decrement {least} vs the grid's {least_in_csv}"
        );
        let checks = m["checks"].as_array().unwrap();
        let ld_check = checks
            .iter()
            .find(|c| c[0] == "min_log_decrement")
            .expect("the log decrement criterion is checked");
        assert_eq!(ld_check[1].as_f64().unwrap(), 0.1);
        assert_eq!(ld_check[3].as_bool().unwrap(), least >= 0.1);
        // the synchronous critical speed of the translational forward whirl: √(K/μ), zero
        // damping, API 617's 27 % above the range
        let sep = m["separation"]
            .as_array()
            .unwrap()
            .iter()
            .find(|s| s["mode"] == "translational forward")
            .expect("the translational forward critical speed");
        let nc = (K / MU).sqrt();
        let speed = sep["speed_rad_s"].as_f64().unwrap();
        assert!(
            (speed - nc).abs() < 1e-9 * nc,
            "critical speed {speed} vs {nc}"
        );
        let margin = sep["margin_percent"].as_f64().unwrap();
        let want = 100.0 * (nc - 25.0) / 25.0;
        assert!(
            (margin - want).abs() < 1e-7,
            "separation {margin} vs {want} %"
        );
        // the damping ratio there is read off the grid (linear between speeds 0.25 rad/s apart),
        // so it is zero to the grid's interpolation error, and the required margin 27 % to that
        let zeta = sep["damping_ratio"].as_f64().unwrap();
        assert!(
            zeta.abs() < 1e-4,
            "damping ratio at the critical speed: {zeta}"
        );
        let req = sep["required_percent"].as_f64().unwrap();
        let af = 1.0 / (2.0 * zeta.max(1e-300));
        let want_req = if zeta > 0.0 {
            10.0 + 17.0 * (1.0 - 1.0 / (af - 1.5))
        } else {
            27.0
        };
        assert!(
            (req - want_req).abs() < 1e-9,
            "required {req} vs {want_req}"
        );
        assert!((req - 27.0).abs() < 0.01, "API 617 above the range: {req}");
        let sep_check = checks
            .iter()
            .find(|c| c[0] == "separation_margin_percent")
            .expect("the separation margin is checked");
        assert_eq!(sep_check[3].as_bool().unwrap(), margin >= req);
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// Every number of `text` with more decimals than `max_decimals` that lies within `half` of `x`.
fn over_precise(text: &str, x: f64, half: f64, max_decimals: usize) -> Vec<String> {
    let mut found = Vec::new();
    let b = text.as_bytes();
    let mut i = 0;
    while i < b.len() {
        if b[i].is_ascii_digit()
            && (i == 0 || !(b[i - 1].is_ascii_alphanumeric() || b[i - 1] == b'.'))
        {
            let start = i;
            while i < b.len() && (b[i].is_ascii_digit() || b[i] == b'.') {
                i += 1;
            }
            let tok = text[start..i].trim_end_matches('.');
            if let Ok(v) = tok.parse::<f64>() {
                let decimals = tok.split_once('.').map(|(_, d)| d.len()).unwrap_or(0);
                if (v - x).abs() < half && decimals > max_decimals {
                    found.push(tok.to_string());
                }
            }
        } else {
            i += 1;
        }
    }
    found
}

#[test]
fn thresholds_the_grid_only_brackets_are_printed_to_the_grid_digits() {
    let dir = tmp("report-precision");
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    // the built-in study (case 3's threshold near 350 rad/s on a 5 rad/s grid) and the boom
    // (16.16 rad/s on a 0.404 rad/s grid): neither is located by root-finding
    let mut unresolved_seen = 0;
    for (name, study) in [
        ("builtin", None),
        ("boom", Some(root.join("config/spacecraft_boom.study.toml"))),
    ] {
        let out = dir.join(name);
        let mut c = Command::new(bin());
        c.arg("report");
        if let Some(s) = &study {
            c.arg(s);
        }
        let st = c.arg("--out").arg(&out).output().unwrap();
        assert!(st.status.code() == Some(0) || st.status.code() == Some(3));
        let text = String::from_utf8_lossy(&st.stdout).to_string();
        let html = std::fs::read_to_string(out.join("index.html")).unwrap();
        // the page without its scripts (the diagrams' data keeps 7 digits)
        let page: String = html
            .split("<script")
            .enumerate()
            .map(|(k, part)| {
                if k == 0 {
                    part
                } else {
                    part.split_once("</script>").map(|x| x.1).unwrap_or("")
                }
            })
            .collect();
        let report: Value =
            serde_json::from_slice(&std::fs::read(out.join("report.json")).unwrap()).unwrap();
        let ws: Vec<f64> = report["study"]["speeds_rad_s"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect();
        for p in report["points"].as_array().unwrap() {
            for t in p["campbell"]["thresholds"].as_array().unwrap() {
                if t["resolved"].as_bool().unwrap() {
                    continue;
                }
                unresolved_seen += 1;
                let w = t["speed_rad_s"].as_f64().unwrap();
                let j = ws.iter().position(|x| *x >= w).unwrap();
                let spacing = ws[j] - ws[j.saturating_sub(1)];
                let allowed = (-spacing.log10()).ceil().max(0.0) as usize;
                for (what, s) in [("text output", &text), ("index.html", &page)] {
                    let bad = over_precise(s, w, spacing / 2.0, allowed);
                    assert!(
                        bad.is_empty(),
                        "{name}: unresolved threshold {w} (grid spacing {spacing}) printed as {bad:?} in the {what}"
                    );
                }
            }
        }
        // a margin decided on a bracketed threshold says so
        if name == "boom" {
            assert!(page.contains("decided on a threshold the grid only brackets"));
            assert!(text.contains("onset between 15.8 and 16.2 rad/s"), "{text}");
        }
    }
    assert!(
        unresolved_seen >= 3,
        "the studies hold unresolved thresholds: {unresolved_seen}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
