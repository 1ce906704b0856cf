//! A study's output folder is owned by one study: a second writer is refused with the holder's
//! pid and host, a merge into another study's folder and a point file of another study are
//! refused naming the file, a point with non-finite margins never wedges the folder, and a full
//! disk gives a clear error naming the path and leaves no temporary file.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use crate::common::{freerotor_bin as bin, fresh_temp_dir as tmp};

/// A study of case 2 with `points` speeds and two damper levels, operating at `op` rad/s.
fn study(dir: &Path, name: &str, points: usize, op: &str) -> PathBuf {
    let base = Path::new(env!("CARGO_MANIFEST_DIR")).join("config/twin_case2.toml");
    std::fs::copy(base, dir.join("twin_case2.toml")).unwrap();
    let s = dir.join(format!("{name}.study.toml"));
    std::fs::write(
        &s,
        format!(
            "title = \"{name}\"\nbase = \"twin_case2.toml\"\n[speed]\nfrom_rad_s = 0.0\nto_rad_s = 200.0\n\
             points = {points}\noperating_rad_s = {op}\n[[sweep]]\npath = \"damper[*].damping_n_s_m\"\n\
             values = [0.5, 1.0, 2.0, 4.0]\n"
        ),
    )
    .unwrap();
    s
}

fn report(args: &[&Path]) -> Output {
    let mut c = Command::new(bin());
    c.arg("report");
    for a in args {
        c.arg(a);
    }
    c.output().unwrap()
}

fn run(study: &Path, out: &Path) -> Output {
    report(&[study, Path::new("--out"), out])
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).to_string()
}

#[test]
fn a_second_writer_of_a_folder_is_refused_with_the_holders_pid() {
    let dir = tmp("folder-lock");
    let big = study(&dir, "big", 20000, "30.0");
    let out = dir.join("out");
    let mut first = Command::new(bin())
        .arg("report")
        .arg(&big)
        .arg("--out")
        .arg(&out)
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    // the lock exists as soon as the first run owns the folder
    let lock = out.join(".lock");
    let t0 = std::time::Instant::now();
    while !lock.exists() {
        assert!(t0.elapsed().as_secs() < 60, "no lock file appeared");
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let small = study(&dir, "small", 11, "30.0");
    for s in [&big, &small] {
        let second = run(s, &out);
        let e = stderr(&second);
        assert_eq!(second.status.code(), Some(2), "{e}");
        assert!(
            e.contains(&format!("is being written by process {}", first.id())),
            "{e}"
        );
        assert!(e.contains(".lock"), "{e}");
    }
    first.kill().unwrap();
    first.wait().unwrap();
    // the killed writer's lock is stale: the next run of the same study takes it and finishes
    // (the first run's points kept), and removes it at the end
    let again = run(&big, &out);
    assert!(
        again.status.code() == Some(0) || again.status.code() == Some(3),
        "{}",
        stderr(&again)
    );
    assert!(!lock.exists(), "the lock is removed when the run ends");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_merge_into_another_study_and_a_point_of_another_study_are_refused() {
    let dir = tmp("folder-owner");
    let a = study(&dir, "a", 11, "30.0");
    let b = study(&dir, "b", 21, "30.0");
    let (xa, xb) = (dir.join("xa"), dir.join("xb"));
    for (s, x) in [(&a, &xa), (&b, &xb)] {
        let o = run(s, x);
        assert!(
            o.status.code() == Some(0) || o.status.code() == Some(3),
            "{}",
            stderr(&o)
        );
    }
    let header_a = std::fs::read(xa.join("study.json")).unwrap();
    let report_a = std::fs::read(xa.join("report.json")).unwrap();
    // merging b's folder into a's
    let m = report(&[Path::new("merge"), &xb, Path::new("--out"), &xa]);
    let e = stderr(&m);
    assert_eq!(m.status.code(), Some(2), "{e}");
    assert!(e.contains("holds the results of another study"), "{e}");
    assert_eq!(std::fs::read(xa.join("study.json")).unwrap(), header_a);
    assert_eq!(std::fs::read(xa.join("report.json")).unwrap(), report_a);
    // a point file of b put into a's folder: the resume names it
    std::fs::copy(xb.join("points/p00001.json"), xa.join("points/p00001.json")).unwrap();
    let r = run(&a, &xa);
    let e = stderr(&r);
    assert_eq!(r.status.code(), Some(2), "{e}");
    assert!(
        e.contains("p00001.json") && e.contains("a point of another study"),
        "{e}"
    );
    // and so does a merge reading it
    let m = report(&[
        Path::new("merge"),
        &xa,
        Path::new("--out"),
        &dir.join("merged"),
    ]);
    let e = stderr(&m);
    assert_eq!(m.status.code(), Some(2), "{e}");
    assert!(
        e.contains("p00001.json") && e.contains("a point of another study"),
        "{e}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_point_with_non_finite_margins_resumes() {
    // an operating speed of the smallest subnormal: ratios to it overflow
    let dir = tmp("folder-nonfinite");
    let s = study(&dir, "tiny", 11, "5e-324");
    let out = dir.join("out");
    for _ in 0..2 {
        let o = run(&s, &out);
        assert!(
            o.status.code() == Some(0) || o.status.code() == Some(3),
            "{}",
            stderr(&o)
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_full_disk_is_a_clear_error_and_leaves_no_temporary_file() {
    // a 96 KiB tmpfs in a private mount namespace (unshare -rm: no privileges needed)
    let dir = tmp("folder-full");
    let s = study(&dir, "full", 401, "30.0");
    let disk = dir.join("disk");
    std::fs::create_dir_all(&disk).unwrap();
    let script = format!(
        "mount -t tmpfs -o size=96k tmpfs '{d}' && '{bin}' report '{s}' --out '{d}/out'; \
         code=$?; ls -a '{d}/out' '{d}/out/points' 2>/dev/null; exit $code",
        d = disk.display(),
        bin = bin(),
        s = s.display()
    );
    let o = Command::new("unshare")
        .args(["-rm", "sh", "-c", &script])
        .output()
        .expect("unshare (util-linux)");
    let e = stderr(&o);
    let listing = String::from_utf8_lossy(&o.stdout);
    assert_eq!(o.status.code(), Some(2), "{e}\n{listing}");
    assert!(e.contains("No space left on device"), "{e}");
    assert!(
        e.contains(&disk.join("out").display().to_string()),
        "the path is named: {e}"
    );
    assert!(!listing.contains(".tmp"), "temporary files left: {listing}");
    assert!(!e.contains("panicked"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}
