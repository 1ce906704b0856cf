//! Uncertainty studies: the probability of meeting a margin against a closed form, samples
//! that do not depend on the sharding, worst samples that re-run on their own, and errors that
//! name the key.
//!
//! Case 2 of Table 2 (twin-body free rotor, rotating damping only) turns unstable exactly at the
//! undamped critical speed of its forward translational whirl, √(K/μ) with K = 2k + 4k_t (= 6k:
//! every spring takes the sampled k) and μ = m/2 = 10 kg, whatever the damping. With k normal
//! (mean 2000 N/m, sd 200 N/m), P(threshold < 33 rad/s) = P(k < 10 · 33² / 6) = Φ(−0.925).

use crate::common::{assert_exit, fresh_temp_dir as tmp, run_report};
use freerotor::study::{MemoryStore, PointResult, Report, Study};
use statrs::distribution::{ContinuousCDF, Normal};
use std::path::{Path, PathBuf};

fn shipped() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("config/twin_case2_uncertainty.study.toml")
}

/// The shipped study with `samples` samples (same seed and distributions).
fn with_samples(samples: usize) -> Study {
    let src = std::fs::read_to_string(shipped()).unwrap();
    let src = src.replace("samples = 1000", &format!("samples = {samples}"));
    freerotor::config::study::parse(&shipped(), &src).unwrap()
}

#[test]
fn case2_probability_of_a_threshold_below_33_rad_s_agrees_with_the_closed_form() {
    let study = freerotor::config::study::load(&shipped()).unwrap();
    assert_eq!(study.n_points(), 1001);
    let r: Report = study.run_in_memory().unwrap();
    let u = r.uncertainty.as_ref().expect("an uncertainty summary");
    assert_eq!(u.samples, 1000);
    // physics first: every sample's threshold is sqrt(6 k / 10 kg), whatever its damping
    let mut below = 0;
    let mut k_below = 0;
    for p in r.points.iter().skip(1) {
        let (path, k) = &p.params[0];
        assert_eq!(path, "spring[*].stiffness_n_m");
        let t = p
            .margins
            .threshold_rad_s
            .expect("a threshold in 0-200 rad/s");
        let exact = (6.0 * k / 10.0).sqrt();
        assert!(
            (t - exact).abs() < 1e-7 * exact,
            "{}: threshold {t} against sqrt(6k/mu) = {exact}",
            p.label
        );
        below += usize::from(t < 33.0);
        k_below += usize::from(*k < 10.0 * 33.0 * 33.0 / 6.0);
    }
    assert_eq!(below, k_below);
    // the reported probability of meeting the threshold margin (ratio >= 1.1: threshold >= 33)
    let p = u
        .probabilities
        .iter()
        .find(|p| p.requirement == "min_threshold_ratio")
        .unwrap();
    assert_eq!(p.samples, 1000);
    assert_eq!(p.samples - p.met, below);
    let (p_below, lo, hi) = (
        1.0 - p.probability,
        1.0 - p.interval[1],
        1.0 - p.interval[0],
    );
    let closed = Normal::new(2000.0, 200.0)
        .unwrap()
        .cdf(10.0 * 33.0 * 33.0 / 6.0);
    assert!((closed - 0.17748).abs() < 1e-4, "{closed}");
    assert!(
        lo <= closed && closed <= hi,
        "P(threshold < 33) = {p_below} in [{lo}, {hi}] against the closed form {closed}"
    );
    // a 95 % interval of 1000 samples is about +-2.4 points wide here
    assert!(hi - lo > 0.03 && hi - lo < 0.06, "[{lo}, {hi}]");
    // the threshold follows the stiffness, not the damping
    let s = &u.sensitivities;
    let by = |path: &str| s.iter().find(|x| x.path == path).unwrap();
    assert!(by("spring[*].stiffness_n_m").threshold.unwrap() > 0.999);
    assert!(by("damper[*].damping_n_s_m").threshold.unwrap().abs() < 0.1);
    // the base design meets the margins, the required 95 % is not reached
    assert!(r.points[0].margins.pass);
    assert!(!r.pass);
    // histograms count every sample
    let h = &u.threshold_rad_s.as_ref().unwrap().histogram;
    assert_eq!(h.counts.iter().sum::<usize>(), 1000);
}

#[test]
fn sample_values_and_results_do_not_depend_on_the_shard_layout() {
    let study = with_samples(24);
    let whole = MemoryStore::default();
    freerotor::study::run(&study, &whole, (1, 1), &|_, _| {}).unwrap();
    let whole = whole.into_points();
    let mut sharded: Vec<PointResult> = Vec::new();
    for k in 1..=3 {
        let s = MemoryStore::default();
        freerotor::study::run(&study, &s, (k, 3), &|_, _| {}).unwrap();
        sharded.extend(s.into_points());
    }
    sharded.sort_by_key(|p| p.index);
    assert_eq!(whole.len(), 25);
    assert_eq!(whole, sharded);
    // a study of more samples has the same first ones
    let more = with_samples(40);
    for i in 1..=24 {
        assert_eq!(more.params(i), study.params(i));
    }
    assert_ne!(study.params(1), study.params(2));
}

#[test]
fn worst_samples_rerun_on_their_own_and_samples_csv_reads_back() {
    let dir = tmp("uncertainty_worst");
    std::fs::copy(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("config/twin_case2.toml"),
        dir.join("twin_case2.toml"),
    )
    .unwrap();
    let src = std::fs::read_to_string(shipped())
        .unwrap()
        .replace("samples = 1000", "samples = 60");
    let study = dir.join("u.study.toml");
    std::fs::write(&study, src).unwrap();
    let out = dir.join("out");
    let st = run_report(&study, &out);
    // the required probability of 95 % fails: exit 3
    assert_exit(&st, 3);
    let text = String::from_utf8_lossy(&st.stdout);
    assert!(text.contains("every requirement"), "{text}");
    let r: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("report.json")).unwrap()).unwrap();
    let worst = r["uncertainty"]["worst"].as_array().unwrap();
    assert_eq!(worst.len(), 5);
    // the worst first: least decay rates in increasing order among the failing ones
    let w0 = &worst[0];
    let index = w0["index"].as_u64().unwrap() as usize;
    let config = out.join(w0["config"].as_str().unwrap());
    assert!(config.exists(), "{config:?}");
    let again = dir.join("again");
    let st = run_report(&config, &again);
    assert!(st.status.code().is_some(), "{st:?}");
    let r2: serde_json::Value =
        serde_json::from_slice(&std::fs::read(again.join("report.json")).unwrap()).unwrap();
    assert_eq!(
        r2["points"][0]["margins"], r["points"][index]["margins"],
        "sample {index} re-run from {config:?}"
    );
    // samples.csv: a header and one row per point, every row as wide as the header
    let csv = std::fs::read_to_string(out.join("samples.csv")).unwrap();
    let mut rd = csv::Reader::from_reader(csv.as_bytes());
    let header = rd.headers().unwrap().clone();
    assert!(header.iter().any(|h| h == "spring[*].stiffness_n_m"));
    assert!(header.iter().any(|h| h == "min_threshold_ratio_pass"));
    let rows: Vec<csv::StringRecord> = rd.records().map(|x| x.unwrap()).collect();
    assert_eq!(rows.len(), 61);
    assert_eq!(&rows[0][1], "base");
    assert_eq!(&rows[0][2], "2.000000000e3");
    assert!(out.join("figures/histogram_threshold.svg").exists());
}

#[test]
fn bad_uncertainty_tables_name_the_key_and_line() {
    let src = std::fs::read_to_string(shipped()).unwrap();
    let bad = |from: &str, to: &str, key: &str, allowed: &str| {
        assert!(src.contains(from), "{from}");
        let e = freerotor::config::study::parse(&shipped(), &src.replacen(from, to, 1))
            .err()
            .unwrap_or_else(|| panic!("{to}: accepted"))
            .to_string();
        assert!(
            e.contains(key) && e.contains(allowed) && e.contains(".study.toml:"),
            "{to}: {e}"
        );
    };
    bad(
        "distribution = \"normal\"",
        "distribution = \"weibull\"",
        "uncertainty.parameter[0].distribution",
        "lognormal",
    );
    bad(
        "samples = 1000",
        "samples = 0",
        "uncertainty.samples",
        "1 ..= 1000000",
    );
    bad(
        "confidence = 0.95",
        "confidence = 1.5",
        "uncertainty.confidence",
        "0 < confidence < 1",
    );
    bad(
        "relative_sd = 0.10          # mean: the base value",
        "min = 1.0 # ",
        "uncertainty.parameter[0].min",
        "mean, sd or relative_sd",
    );
    bad(
        "relative_sd = 0.10          # mean: the base value",
        "sd = -3.0 # ",
        "uncertainty.parameter[0].distribution",
        "a proper distribution",
    );
    bad(
        "path = \"spring[*].stiffness_n_m\"",
        "path = \"spring[*].nothing_n_m\"",
        "uncertainty.parameter[0].path",
        "dotted path",
    );
    bad(
        "scale = true ",
        "# ",
        "uncertainty.parameter[1].path",
        "scale = true",
    );
    bad(
        "[uncertainty]",
        "[[sweep]]\npath = \"spring[*].stiffness_n_m\"\nvalues = [1000.0]\n[uncertainty]",
        "sweep[0].path",
        "an [uncertainty] table",
    );
    // a spread that gives negative stiffnesses: the sample and the parameter are named
    let e = freerotor::config::study::parse(
        &shipped(),
        &src.replacen("relative_sd = 0.10 ", "relative_sd = 0.6 ", 1),
    )
    .expect_err("negative stiffness samples")
    .to_string();
    assert!(
        e.contains("sample ") && e.contains("uncertainty.parameter[0]"),
        "{e}"
    );
}

#[test]
fn every_distribution_samples_within_its_support_and_its_folder_resumes() {
    let dir = tmp("uncertainty_kinds");
    std::fs::copy(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("config/twin_case2.toml"),
        dir.join("twin_case2.toml"),
    )
    .unwrap();
    let study = dir.join("kinds.study.toml");
    std::fs::write(
        &study,
        "title = \"every kind\"\nbase = \"twin_case2.toml\"\n[speed]\nfrom_rad_s = 0.0\nto_rad_s = 200.0\npoints = 41\noperating_rad_s = 30.0\n\
         [margins]\nmin_threshold_ratio = 1.1\n[uncertainty]\nsamples = 300\n\
         [[uncertainty.parameter]]\npath = \"spring[*].stiffness_n_m\"\ndistribution = \"lognormal\"\nrelative_sd = 0.5\n\
         [[uncertainty.parameter]]\npath = \"body[0].mass_kg\"\ndistribution = \"truncated_normal\"\nsd = 2.0\nmin = 18.0\n\
         [[uncertainty.parameter]]\npath = \"body[1].mass_kg\"\ndistribution = \"normal\"\nsd = 0.5\n\
         [[uncertainty.parameter]]\npath = \"damper[*].damping_n_s_m\"\ndistribution = \"uniform\"\nmin = 0.5\nmax = 2.0\n",
    )
    .unwrap();
    let out = dir.join("out");
    let first = run_report(&study, &out);
    assert!(
        matches!(first.status.code(), Some(0 | 3)),
        "{}",
        String::from_utf8_lossy(&first.stderr)
    );
    // the folder (its study.json keeps the one-sided truncation) reads back: a second run resumes
    let again = run_report(&study, &out);
    assert_eq!(again.status.code(), first.status.code());
    assert!(
        String::from_utf8_lossy(&again.stdout).contains("(301 already done, resumed)"),
        "{}",
        String::from_utf8_lossy(&again.stdout)
    );
    let csv = std::fs::read_to_string(out.join("samples.csv")).unwrap();
    let mut rd = csv::Reader::from_reader(csv.as_bytes());
    let col = |name: &str, h: &csv::StringRecord| h.iter().position(|x| x == name).unwrap();
    let h = rd.headers().unwrap().clone();
    let (k, m0, m1, c) = (
        col("spring[*].stiffness_n_m", &h),
        col("body[0].mass_kg", &h),
        col("body[1].mass_kg", &h),
        col("damper[*].damping_n_s_m", &h),
    );
    let rows: Vec<Vec<f64>> = rd
        .records()
        .skip(1)
        .map(|r| {
            let r = r.unwrap();
            [k, m0, m1, c]
                .iter()
                .map(|&j| r[j].parse().unwrap())
                .collect()
        })
        .collect();
    assert_eq!(rows.len(), 300);
    assert!(
        rows.iter().all(|r| r[0] > 0.0),
        "log-normal values are positive"
    );
    assert!(
        rows.iter().all(|r| r[1] >= 18.0),
        "truncated below at 18 kg"
    );
    assert!(
        rows.iter().all(|r| (0.5..=2.0).contains(&r[3])),
        "uniform in [0.5, 2]"
    );
    // the log-normal's mean and spread are those asked for (2000 N/m, 50 %), within sampling error
    let mean = rows.iter().map(|r| r[0]).sum::<f64>() / 300.0;
    assert!((mean / 2000.0 - 1.0).abs() < 0.1, "{mean}");
    assert!(rows.iter().any(|r| r[2] < 20.0) && rows.iter().any(|r| r[2] > 20.0));
}
