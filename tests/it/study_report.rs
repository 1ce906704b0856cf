//! `freerotor report`: resume after SIGKILL and shards.
//!
//! A killed study resumes to the same report, and shards merge to it (the report page in a
//! browser: `report_browser`).

use std::path::{Path, PathBuf};
use std::process::Command;

use crate::common::{freerotor_bin as bin, fresh_temp_dir as tmp};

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
    // killed once 4 points are written, while it still runs (no clock involved: the study's
    // progress decides; a study that ended first fails the range check below)
    while points_done(&out) < 4 && child.try_wait().unwrap().is_none() {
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
