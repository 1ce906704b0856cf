//! Batch studies: the paper's stability statements, resume after SIGKILL, shards, bad studies,
//! and the HTML report in a real browser.

use freerotor::analysis::linear::{Direction, ModeKind};
use freerotor::study::{analyse, default_study};
use std::path::{Path, PathBuf};
use std::process::Command;

fn bin() -> &'static str {
    env!("CARGO_BIN_EXE_freerotor")
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("freerotor-{}-{}", name, std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn default_study_reproduces_the_papers_stability_statements() {
    let st = default_study();
    assert_eq!(st.n_points(), 4);
    let r: Vec<_> = (0..4).map(|i| analyse(&st, i).unwrap()).collect();
    let at_op =
        |i: usize| freerotor::analysis::linear::modes(&st.system(i).unwrap(), 1000.0).unwrap();
    // case 1: stable up to its translational critical speed (1549 rad/s), so over the paper's
    // range and at 1000 rad/s; above it rotating damping destabilizes the translational whirl
    let c1 = &r[0];
    let first = c1
        .campbell
        .thresholds
        .iter()
        .filter(|t| t.becomes_unstable)
        .map(|t| t.speed_rad_s)
        .fold(f64::INFINITY, f64::min);
    assert!(
        (first - 1549.193338).abs() < 1e-3,
        "case 1 first threshold {first}"
    );
    assert!(c1.margins.min_decay_rate_1_s > 0.0);
    // case 2: translational forward mode unstable above its critical speed 34.64 rad/s
    let t2 = r[1]
        .campbell
        .thresholds
        .iter()
        .find(|t| t.becomes_unstable && t.resolved)
        .unwrap();
    assert!(
        (t2.speed_rad_s - 34.641016151377).abs() < 1e-6 * 34.64,
        "{}",
        t2.speed_rad_s
    );
    let b = &r[1].campbell.branches[t2.branch];
    assert_eq!(
        (b.kind, b.direction),
        (ModeKind::Translational, Direction::Forward)
    );
    // case 3: the first forward rotational mode weakly unstable at 1000 rad/s
    let m3 = at_op(2);
    let weakest = m3
        .modes
        .iter()
        .min_by(|a, b| a.decay_rate_1_s.total_cmp(&b.decay_rate_1_s))
        .unwrap();
    assert_eq!(
        (weakest.kind, weakest.direction),
        (ModeKind::Rotational, Direction::Forward)
    );
    assert!(weakest.decay_rate_1_s < 0.0 && weakest.decay_rate_1_s > -1e-3);
    assert!((r[2].margins.min_decay_rate_1_s - weakest.decay_rate_1_s).abs() < 1e-12);
    // case 4: every forward mode unstable at 1000 rad/s
    let m4 = at_op(3);
    let fwd: Vec<_> = m4
        .modes
        .iter()
        .filter(|m| m.direction == Direction::Forward)
        .collect();
    assert_eq!(fwd.len(), 3);
    assert!(fwd.iter().all(|m| m.decay_rate_1_s < 0.0), "{fwd:?}");
}

/// A study big enough to interrupt: 36 points of case 2 at 1500 speeds.
fn big_study(dir: &Path) -> PathBuf {
    let base = Path::new(env!("CARGO_MANIFEST_DIR")).join("config/twin_case2.toml");
    std::fs::copy(base, dir.join("twin_case2.toml")).unwrap();
    let s = dir.join("big.study.toml");
    std::fs::write(
        &s,
        "title = \"resume test\"\nbase = \"twin_case2.toml\"\n[speed]\nfrom_rad_s = 0.0\nto_rad_s = 200.0\npoints = 1500\noperating_rad_s = 30.0\n\
         [[sweep]]\npath = \"spring[*].stiffness_n_m\"\nfrom = 1000.0\nto = 8000.0\npoints = 6\n\
         [[sweep]]\npath = \"damper[*].damping_n_s_m\"\nfrom = 0.5\nto = 4.0\npoints = 6\nspacing = \"log\"\n",
    )
    .unwrap();
    s
}

fn points_done(out: &Path) -> usize {
    std::fs::read_dir(out.join("points"))
        .map(|d| {
            d.filter(|e| {
                let n = e
                    .as_ref()
                    .unwrap()
                    .file_name()
                    .to_string_lossy()
                    .to_string();
                n.starts_with('p') && n.ends_with(".json")
            })
            .count()
        })
        .unwrap_or(0)
}

#[test]
fn killed_study_resumes_to_the_same_report_and_shards_merge_to_it() {
    let dir = tmp("resume");
    let study = big_study(&dir);
    // uninterrupted reference
    let full = dir.join("full");
    let st = Command::new(bin())
        .arg("report")
        .arg(&study)
        .arg("--out")
        .arg(&full)
        .output()
        .unwrap();
    assert!(
        st.status.code() == Some(0) || st.status.code() == Some(3),
        "{st:?}"
    );
    let reference = std::fs::read(full.join("report.json")).unwrap();
    // killed part-way with SIGKILL
    let out = dir.join("killed");
    let mut child = Command::new(bin())
        .arg("report")
        .arg(&study)
        .arg("--out")
        .arg(&out)
        .stderr(std::process::Stdio::null())
        .stdout(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let t0 = std::time::Instant::now();
    while points_done(&out) < 4 && t0.elapsed().as_secs() < 120 {
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    child.kill().unwrap(); // SIGKILL on Unix
    child.wait().unwrap();
    let done = points_done(&out);
    assert!((4..36).contains(&done), "killed after {done} points");
    assert!(
        !out.join("report.json").exists(),
        "no report may be passed off as complete"
    );
    // resume: computes exactly the missing points
    let st = Command::new(bin())
        .args(["report", "--format", "json"])
        .arg(&study)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        st.status.code() == Some(0) || st.status.code() == Some(3),
        "{st:?}"
    );
    let v: serde_json::Value = serde_json::from_slice(&st.stdout).unwrap();
    assert_eq!(v["run"]["already_done"].as_u64().unwrap() as usize, done);
    assert_eq!(v["run"]["computed"].as_u64().unwrap() as usize, 36 - done);
    assert_eq!(std::fs::read(out.join("report.json")).unwrap(), reference);
    // shards 1/2 and 2/2, merged
    let (a, b, m) = (dir.join("s1"), dir.join("s2"), dir.join("merged"));
    for (k, d) in [("1/2", &a), ("2/2", &b)] {
        let st = Command::new(bin())
            .arg("report")
            .arg(&study)
            .args(["--shard", k, "--out"])
            .arg(d)
            .output()
            .unwrap();
        assert_eq!(st.status.code(), Some(0), "{st:?}");
        assert_eq!(points_done(d), 18);
    }
    let st = Command::new(bin())
        .args(["report", "merge"])
        .arg(&a)
        .arg(&b)
        .arg("--out")
        .arg(&m)
        .output()
        .unwrap();
    assert!(
        st.status.code() == Some(0) || st.status.code() == Some(3),
        "{st:?}"
    );
    assert_eq!(std::fs::read(m.join("report.json")).unwrap(), reference);
    // one shard alone cannot be merged into a complete report
    let st = Command::new(bin())
        .args(["report", "merge"])
        .arg(&a)
        .arg("--out")
        .arg(dir.join("half"))
        .output()
        .unwrap();
    assert_eq!(st.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&st.stderr).contains("missing"));
    let _ = std::fs::remove_dir_all(&dir);
}

/// Runs `freerotor report` on a bad study; the error must exit 2 without a panic, contain every
/// needle, name the line of `line_of` when given, and leave no output behind.
fn bad_study(name: &str, body: &str, needles: &[&str], line_of: Option<&str>) {
    let dir = tmp(name);
    let base = Path::new(env!("CARGO_MANIFEST_DIR")).join("config/twin_case2.toml");
    std::fs::copy(base, dir.join("twin_case2.toml")).unwrap();
    let s = dir.join("bad.study.toml");
    std::fs::write(&s, body).unwrap();
    let out = dir.join("out");
    let st = Command::new(bin())
        .arg("report")
        .arg(&s)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&st.stderr);
    assert_eq!(st.status.code(), Some(2), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    for n in needles {
        assert!(err.contains(n), "{name}: `{n}` not named in: {err}");
    }
    if let Some(l) = line_of {
        let line = body.lines().position(|x| x.contains(l)).unwrap() + 1;
        assert!(
            err.contains(&format!(":{line}:")),
            "{name}: line {line} not named in: {err}"
        );
    }
    assert!(
        !out.join("report.json").exists() && !out.join("points").exists(),
        "partial output"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

const HEAD: &str =
    "base = \"twin_case2.toml\"\n[speed]\nfrom_rad_s = 0.0\nto_rad_s = 100.0\npoints = 11\n";

#[test]
fn bad_study_path_names_no_field() {
    bad_study(
        "nofield",
        &format!("{HEAD}[[sweep]]\npath = \"spring[*].stifness_n_m\"\nvalues = [1.0]\n"),
        &["sweep[0].path"],
        Some("stifness"),
    );
}

#[test]
fn bad_study_empty_range() {
    bad_study(
        "empty",
        &format!("{HEAD}[[sweep]]\npath = \"spring[*].stiffness_n_m\"\nvalues = []\n"),
        &["sweep[0].values"],
        Some("values = []"),
    );
    bad_study(
        "emptyspeed",
        "base = \"twin_case2.toml\"\n[speed]\nfrom_rad_s = 100.0\nto_rad_s = 100.0\npoints = 11\n",
        &["speed.to_rad_s"],
        Some("to_rad_s"),
    );
}

#[test]
fn bad_study_margin_of_the_wrong_sign() {
    bad_study(
        "sign",
        &format!("{HEAD}[margins]\nmin_threshold_ratio = -1.2\n"),
        &["margins.min_threshold_ratio"],
        Some("min_threshold_ratio"),
    );
    bad_study(
        "zeta",
        &format!("{HEAD}[margins]\nmin_damping_ratio = -0.1\n"),
        &["margins.min_damping_ratio"],
        Some("min_damping_ratio"),
    );
}

#[test]
fn bad_study_swept_value_makes_the_system_invalid() {
    // a negative mass at the second point: the error names the point, the value and the key
    bad_study(
        "invalid",
        &format!("{HEAD}[[sweep]]\npath = \"body[*].mass_kg\"\nvalues = [20.0, -5.0]\n"),
        &["sweep point 1", "mass_kg", "-5"],
        None,
    );
}

fn chromium() -> Option<PathBuf> {
    ["chromium", "chromium-browser", "google-chrome"]
        .iter()
        .find_map(|n| {
            std::env::var_os("PATH").and_then(|p| {
                std::env::split_paths(&p)
                    .map(|d| d.join(n))
                    .find(|c| c.exists())
            })
        })
}

#[test]
fn html_report_opens_in_headless_chromium_with_its_plots() {
    let Some(browser) = chromium() else {
        // CI installs Chromium (.ci/run); on a developer machine without it this test says so
        assert!(
            std::env::var_os("CI").is_none(),
            "CI must provide chromium for this test"
        );
        eprintln!("skipping: no chromium on PATH (apt-get install chromium)");
        return;
    };
    let dir = tmp("html");
    let out = dir.join("rep");
    let study = Path::new(env!("CARGO_MANIFEST_DIR")).join("config/twin_case2_sweep.study.toml");
    let st = Command::new(bin())
        .arg("report")
        .arg(&study)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert_eq!(
        st.status.code(),
        Some(3),
        "this study fails its margins by design: {st:?}"
    );
    let page = format!("file://{}", out.join("index.html").display());
    let profile = dir.join("profile");
    let run = Command::new(&browser)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
        ])
        .arg(format!("--user-data-dir={}", profile.display()))
        .arg("--dump-dom")
        .arg(&page)
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "chromium failed: {}",
        String::from_utf8_lossy(&run.stderr)
    );
    let dom = String::from_utf8_lossy(&run.stdout);
    // the DOM the browser built: margins table, stability map, Campbell and decay plots of all
    // 16 points, forward and backward branches, synchronous line, thresholds, shaded region
    assert!(dom.contains("id=\"margins\""));
    assert_eq!(dom.matches("class=\"stability-map\"").count(), 1);
    assert_eq!(dom.matches("class=\"campbell\"").count(), 16);
    assert_eq!(dom.matches("class=\"decay\"").count(), 16);
    assert!(dom.contains("branch forward") && dom.contains("branch backward"));
    assert!(
        dom.contains("class=\"sync\"")
            && dom.contains("class=\"threshold\"")
            && dom.contains("class=\"unstable-region\"")
    );
    assert!(dom.contains("FAIL") && dom.contains("PASS"));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn study_with_controllers_reports_open_and_closed_loop_side_by_side() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("config/closed_loop_case2.study.toml");
    let st = freerotor::config::study::load(&path).unwrap();
    assert_eq!(st.n_points(), 3);
    let r: Vec<_> = (0..3).map(|i| analyse(&st, i).unwrap()).collect();
    for p in &r {
        // the plant (open loop) is the same at every point: unstable at 1000 rad/s
        assert!(
            (p.margins.min_decay_rate_1_s + 10.7265).abs() < 1e-3,
            "{}",
            p.margins.min_decay_rate_1_s
        );
    }
    let cl: Vec<_> = r
        .iter()
        .map(|p| p.margins.closed_loop.clone().expect("closed-loop margins"))
        .collect();
    // c_nr = 0: the controller adds nothing, closed loop = open loop
    assert!((cl[0].min_decay_rate_1_s - r[0].margins.min_decay_rate_1_s).abs() < 1e-9);
    // more non-rotating damping, more decay; the default c_nr = 500 stabilizes the rotor,
    // continuous and sampled
    assert!(cl[1].min_decay_rate_1_s > cl[0].min_decay_rate_1_s);
    assert!(cl[2].min_decay_rate_1_s > 0.0 && cl[2].sampled_min_decay_rate_1_s > 0.0);
    // the requirement (decay >= 0) is checked on the closed loop
    assert_eq!(
        r.iter().map(|p| p.margins.pass).collect::<Vec<_>>(),
        [false, false, true]
    );
}
