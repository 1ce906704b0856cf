//! Inputs at and past their limits through the binary: out-of-range values refused with the
//! file, the line, the key and the allowed range (huge values in exponent form); work that
//! would exceed a budget refused before it starts, with its estimate and the option that raises
//! the limit; options that do not apply refused with the reason; arrays of the wrong length and
//! names taken twice refused; an overdamped rotor analysed to finite numbers; a study stopped
//! by Ctrl-C resumable to the same report.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use crate::common::{freerotor_bin, fresh_temp_dir};

fn shipped(name: &str) -> String {
    std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("config")
            .join(name),
    )
    .unwrap()
}

/// `text` with the first line starting with `key =` (after `after`, a line that must exist)
/// set to `key = value`; returns the text and the 1-based line.
fn set_key(text: &str, after: &str, key: &str, value: &str) -> (String, usize) {
    let lines: Vec<&str> = text.lines().collect();
    let from = lines.iter().position(|l| l.trim() == after).unwrap_or(0);
    let i = (from..lines.len())
        .find(|&i| lines[i].trim_start().starts_with(&format!("{key} =")))
        .unwrap_or_else(|| panic!("`{key}` after `{after}`"));
    let mut out: Vec<String> = lines.iter().map(|s| s.to_string()).collect();
    out[i] = format!("{key} = {value}");
    (out.join("\n") + "\n", i + 1)
}

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

fn freerotor(args: &[&str]) -> Output {
    Command::new(freerotor_bin()).args(args).output().unwrap()
}

/// Exit 2 without a panic; returns stderr.
fn refused(o: &Output) -> String {
    let e = String::from_utf8_lossy(&o.stderr).to_string();
    assert_eq!(o.status.code(), Some(2), "{e}");
    assert!(!e.contains("panicked"), "{e}");
    e
}

#[test]
fn huge_and_vanishing_fixed_rotor_values_are_refused_at_their_line() {
    let dir = fresh_temp_dir("fixed-extremes");
    let good = shipped("fixed_rotor.toml");
    for (key, v, shown) in [
        ("jt_kg_m2", "1e308", "1e308"),
        ("a_m", "1e308", "1e308"),
        ("stiffness_n_m", "1e300", "1e300"),
        ("stiffness_n_m", "5e-324", "5e-324"),
        ("damping_n_s_m", "1e300", "1e300"),
        ("mass_kg", "1e-300", "1e-300"),
    ] {
        let (t, line) = set_key(&good, "[fixed_rotor]", key, v);
        let p = write(&dir, "f.toml", &t);
        let e = refused(&freerotor(&[
            "modes",
            p.to_str().unwrap(),
            "--speed",
            "1000",
        ]));
        assert!(
            e.contains(&format!(
                "f.toml:{line}: key `fixed_rotor.{key}` = {shown}: out of range"
            )),
            "{key} = {v}: {e}"
        );
        assert!(e.contains("allowed: "), "{e}");
        assert!(e.len() < 400, "a value printed in full: {e}");
    }
}

#[test]
fn speeds_out_of_range_are_refused_naming_the_option() {
    let f = Path::new(env!("CARGO_MANIFEST_DIR")).join("config/fixed_rotor.toml");
    let f = f.to_str().unwrap();
    let e = refused(&freerotor(&["modes", f, "--speed", "1e308"]));
    assert!(
        e.contains("--speed 1e308: out of range (allowed: -1e6 ..= 1e6 rad/s)"),
        "{e}"
    );
    let e = refused(&freerotor(&["modes", f, "--speed-rpm", "1e12"]));
    assert!(e.contains("--speed-rpm 1000000000000: out of range"), "{e}");
}

#[test]
fn sampling_finer_than_the_time_can_resolve_is_refused_before_any_work() {
    let f = Path::new(env!("CARGO_MANIFEST_DIR")).join("config/twin_case1.toml");
    let dir = fresh_temp_dir("fine-sampling");
    let out = dir.join("out");
    let (f, out) = (f.to_str().unwrap(), out.to_str().unwrap());
    for dt in ["1e-17", "1e-14"] {
        let e = refused(&freerotor(&[
            "simulate",
            f,
            "--sample-dt",
            dt,
            "--out",
            out,
        ]));
        assert!(
            e.contains(&format!("--sample-dt {dt}: out of range")),
            "{e}"
        );
    }
    // inside the range, the sample budget refuses it, naming the option that raises it
    let e = refused(&freerotor(&[
        "simulate",
        f,
        "--sample-dt",
        "1e-12",
        "--out",
        out,
    ]));
    assert!(
        e.contains("1.000e11 samples") && e.contains("--max-samples"),
        "{e}"
    );
    assert!(!Path::new(out).exists(), "output written by a refused run");
}

#[test]
fn a_stiffness_that_makes_the_run_too_fast_is_refused_with_the_steps_option() {
    let dir = fresh_temp_dir("stiff");
    let (t, _) = set_key(&shipped("twin_case1.toml"), "", "stiffness_n_m", "1e12");
    let p = write(&dir, "stiff.toml", &t);
    let out = dir.join("out");
    let e = refused(&freerotor(&[
        "simulate",
        p.to_str().unwrap(),
        "--duration",
        "100",
        "--sample-dt",
        "0.01",
        "--out",
        out.to_str().unwrap(),
    ]));
    assert!(
        e.contains("--max-steps") && e.contains("fastest motion"),
        "{e}"
    );
    assert!(!out.exists(), "output written by a refused run");
    // out of range, it is refused at its line
    let (t, line) = set_key(&shipped("twin_case1.toml"), "", "stiffness_n_m", "9.2e18");
    let p = write(&dir, "stiffer.toml", &t);
    let e = refused(&freerotor(&["modes", p.to_str().unwrap()]));
    assert!(e.contains(&format!("stiffer.toml:{line}:")), "{e}");
}

#[test]
fn semi_linear_on_the_fixed_rotor_is_refused_with_the_reason() {
    let f = Path::new(env!("CARGO_MANIFEST_DIR")).join("config/fixed_rotor.toml");
    let dir = fresh_temp_dir("semi-fixed");
    let e = refused(&freerotor(&[
        "simulate",
        f.to_str().unwrap(),
        "--model",
        "semi-linear",
        "--out",
        dir.join("o").to_str().unwrap(),
    ]));
    assert!(
        e.contains("--model semi-linear applies to systems of bodies"),
        "{e}"
    );
}

#[test]
fn a_point_of_six_numbers_is_refused_at_its_line() {
    let dir = fresh_temp_dir("six-numbers");
    let good = shipped("twin_case1.toml");
    let line = good
        .lines()
        .position(|l| l.contains("point_m = ["))
        .unwrap()
        + 1;
    let old = good.lines().nth(line - 1).unwrap();
    let start = old.find("point_m = [").unwrap();
    let end = start + old[start..].find(']').unwrap() + 1;
    let new = format!(
        "{}point_m = [0.0, 0.0, 0.25, 99.0]{}",
        &old[..start],
        &old[end..]
    );
    let t = good.replacen(old, &new, 1);
    let p = write(&dir, "six.toml", &t);
    let e = refused(&freerotor(&["modes", p.to_str().unwrap()]));
    assert!(e.contains(&format!("line {line}")), "{e}");
    assert!(e.contains("exactly three numbers"), "{e}");
    // and a mixed array is refused too
    let t = good.replacen(old, &new.replace("99.0]", "99.0, \"junk\", true]"), 1);
    let p = write(&dir, "mixed.toml", &t);
    let e = refused(&freerotor(&["modes", p.to_str().unwrap()]));
    assert!(e.contains(&format!("line {line}")), "{e}");
}

#[test]
fn actuator_names_taken_twice_and_too_many_actuators_are_refused() {
    let dir = fresh_temp_dir("actuators");
    let good = shipped("closed_loop_case2.toml");
    let names: Vec<(usize, &str)> = good
        .lines()
        .enumerate()
        .skip_while(|(_, l)| !l.contains("[[control.damper.actuator]]"))
        .filter(|(_, l)| l.trim_start().starts_with("name = "))
        .collect();
    assert!(names.len() >= 2, "the shipped damper names its actuators");
    let (l1, first) = names[1];
    let taken = names[0].1.trim();
    let t = good.replacen(first, taken, 1);
    let p = write(&dir, "dup.toml", &t);
    let e = refused(&freerotor(&["modes", p.to_str().unwrap()]));
    assert!(e.contains(&format!("dup.toml:{}:", l1 + 1)), "{e}");
    assert!(e.contains("duplicate actuator name"), "{e}");
    // 65 actuators: the 65th is refused, naming the limit
    let mut t = good.clone();
    for k in 0..65 {
        t += &format!(
            "\n[[control.damper.actuator]]\nname = \"extra{k}\"\npoint_m = [0.0, 0.0, 0.0]\n\
             direction = [1.0, 0.0, 0.0]\n"
        );
    }
    let p = write(&dir, "many.toml", &t);
    let e = refused(&freerotor(&["modes", p.to_str().unwrap()]));
    assert!(
        e.contains("too many actuators") && e.contains("1 ..= 64"),
        "{e}"
    );
}

#[test]
fn a_chain_too_large_for_a_dense_solve_is_refused_with_the_memory_option() {
    let dir = fresh_temp_dir("big-chain");
    for n in [2000, 10_000] {
        let t = shipped("spacecraft_boom.toml")
            .replace("n_segments = 50", &format!("n_segments = {n}"))
            .replace("seg50", &format!("seg{n}"));
        let p = write(&dir, "big.toml", &t);
        let e = refused(&freerotor(&["modes", p.to_str().unwrap(), "--speed", "10"]));
        assert!(e.contains("GiB") && e.contains("--max-memory"), "{n}: {e}");
    }
}

#[test]
fn an_overdamped_fixed_rotor_has_finite_modes() {
    // k = 2.5 N/m under c = 100 N s/m: the axial mode is overdamped (no frequency)
    let dir = fresh_temp_dir("overdamped");
    let (t, _) = set_key(
        &shipped("fixed_rotor.toml"),
        "[fixed_rotor]",
        "stiffness_n_m",
        "2.5",
    );
    let p = write(&dir, "soft.toml", &t);
    let o = freerotor(&[
        "modes",
        p.to_str().unwrap(),
        "--speed",
        "0",
        "--format",
        "json",
    ]);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let axial = j["speeds"][0]["modes"]
        .as_array()
        .unwrap()
        .iter()
        .find(|m| m["kind"] == "axial")
        .unwrap()
        .clone();
    // the slower real root of 10 s² + 200 s + 5 = 0
    let (m, c, k) = (10.0f64, 200.0f64, 5.0f64);
    let slow = (c - (c * c - 4.0 * m * k).sqrt()) / (2.0 * m);
    assert_eq!(axial["frequency_rad_s"], 0.0);
    let got = axial["decay_rate_1_s"].as_f64().unwrap();
    assert!((got - slow).abs() < 1e-12 * slow, "{got} against {slow}");
}

/// Starts `cmd`, sends it SIGINT (Ctrl-C) once `ready` holds (polled every 10 ms, at most
/// 120 s), and returns its output and stderr.
#[cfg(unix)]
fn interrupted(mut cmd: Command, ready: impl Fn() -> bool) -> (Output, String) {
    let child = cmd
        .stderr(std::process::Stdio::piped())
        .stdout(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let t0 = std::time::Instant::now();
    while !ready() {
        assert!(t0.elapsed().as_secs() < 120, "never ready to interrupt");
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    // SAFETY: sending SIGINT to our own child.
    unsafe {
        libc::kill(child.id() as libc::pid_t, libc::SIGINT);
    }
    let o = child.wait_with_output().unwrap();
    let e = String::from_utf8_lossy(&o.stderr).to_string();
    (o, e)
}

#[cfg(unix)]
#[test]
fn a_study_stopped_by_ctrl_c_says_how_to_resume_and_resumes_to_the_same_report() {
    let dir = fresh_temp_dir("ctrl-c");
    let study = Path::new(env!("CARGO_MANIFEST_DIR")).join("config/twin_case2_sweep.study.toml");
    let out = dir.join("out");
    let mut cmd = Command::new(freerotor_bin());
    cmd.arg("report").arg(&study).arg("--out").arg(&out);
    // interrupt once the first point is saved
    let points = out.join("points");
    let (o, e) = interrupted(cmd, || {
        std::fs::read_dir(&points).map_or(0, |d| d.count()) > 0
    });
    if o.status.code() == Some(0) {
        // the study finished before the signal arrived: nothing to resume
        return;
    }
    assert_eq!(o.status.code(), Some(130), "{e}");
    assert!(
        e.contains("interrupted: ") && e.contains("run the same command again"),
        "{e}"
    );
    assert!(!e.contains("panicked"), "{e}");
    // the progress line is ended: the message starts a line of its own
    assert!(e.lines().any(|l| l.starts_with("interrupted: ")), "{e}");
    let again = freerotor(&[
        "report",
        study.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(
        matches!(again.status.code(), Some(0) | Some(3)),
        "{:?}",
        again
    );
    let whole = dir.join("whole");
    let fresh = freerotor(&[
        "report",
        study.to_str().unwrap(),
        "--out",
        whole.to_str().unwrap(),
    ]);
    assert_eq!(fresh.status.code(), again.status.code());
    assert_eq!(
        std::fs::read(out.join("report.json")).unwrap(),
        std::fs::read(whole.join("report.json")).unwrap()
    );
}

#[test]
fn every_fixed_rotor_inside_the_documented_ranges_runs_or_is_refused_by_a_work_limit() {
    use freerotor::config::ranges::Quantity;
    use rand::Rng;
    let mut r = crate::common::rng(77);
    // log-uniform inside a range (its positive part)
    let pick = |q: Quantity, r: &mut rand_chacha::ChaCha8Rng| {
        let g = q.range();
        let lo = if g.min > 0.0 { g.min } else { 1e-6 * g.max };
        (r.gen_range(lo.ln()..g.max.ln())).exp()
    };
    let dir = fresh_temp_dir("in-range");
    let p = dir.join("rotor.toml");
    for case in 0..40 {
        let m = pick(Quantity::Mass, &mut r);
        let jt = pick(Quantity::Inertia, &mut r);
        // the polar moment inside the range and the triangle inequality
        let jp = (jt * r.gen_range(0.01..2.0)).clamp(1e-12, 1e12);
        let (a, b) = (
            pick(Quantity::Length, &mut r),
            pick(Quantity::Length, &mut r),
        );
        let k = pick(Quantity::BearingStiffness, &mut r);
        let c = if r.gen_bool(0.3) {
            0.0
        } else {
            pick(Quantity::Damping, &mut r)
        };
        let e = if r.gen_bool(0.5) {
            0.0
        } else {
            (0.5 * a.min(b)).min(1.0)
        };
        let w = pick(Quantity::AngularRate, &mut r);
        let text = format!(
            "[fixed_rotor]\nmass_kg = {m:e}\njt_kg_m2 = {jt:e}\njp_kg_m2 = {jp:e}\na_m = {a:e}\n\
             b_m = {b:e}\nstiffness_n_m = {k:e}\ndamping_n_s_m = {c:e}\neccentricity_m = {e:e}\n\
             [initial]\nspeed_rad_s = {w:e}\n[simulation]\nduration_s = 1e-3\nsample_dt_s = 1e-5\n"
        );
        std::fs::write(&p, &text).unwrap();
        let (ps, out) = (p.to_str().unwrap(), dir.join("out"));
        for args in [
            vec![
                "modes",
                ps,
                "--speed",
                &format!("{w:e}"),
                "--format",
                "json",
            ],
            vec![
                "simulate",
                ps,
                "--format",
                "json",
                "--out",
                out.to_str().unwrap(),
            ],
        ] {
            let o = freerotor(&args);
            let (so, se) = (
                String::from_utf8_lossy(&o.stdout),
                String::from_utf8_lossy(&o.stderr),
            );
            match o.status.code() {
                Some(0) => assert!(
                    !so.contains("NaN") && !so.contains("inf"),
                    "case {case} {}: {so}\n{text}",
                    args[0]
                ),
                Some(2) => assert!(
                    se.contains("--max-"),
                    "case {case} {}: refused without a work limit: {se}\n{text}",
                    args[0]
                ),
                c => panic!("case {case} {}: exit {c:?}: {se}\n{text}", args[0]),
            }
        }
    }
}

#[cfg(unix)]
#[test]
fn a_run_stopped_by_ctrl_c_keeps_its_samples_up_to_then() {
    let dir = fresh_temp_dir("ctrl-c-run");
    let f = Path::new(env!("CARGO_MANIFEST_DIR")).join("config/twin_case1.toml");
    let out = dir.join("out");
    let mut cmd = Command::new(freerotor_bin());
    cmd.arg("simulate")
        .arg(&f)
        .args(["--duration", "100", "--sample-dt", "1e-2", "--out"])
        .arg(&out);
    // interrupt half a second into the run (it takes several seconds)
    let t0 = std::time::Instant::now();
    let (o, e) = interrupted(cmd, || t0.elapsed().as_millis() >= 500);
    assert_eq!(o.status.code(), Some(2), "{e}");
    assert!(e.contains("stopped by the caller (Ctrl-C)"), "{e}");
    // the samples up to the stop are written, and end before the requested 100 s
    let csv = std::fs::read_to_string(out.join("trajectory_nonlinear.csv"))
        .or_else(|_| std::fs::read_to_string(out.join("trajectory_linear.csv")))
        .unwrap_or_else(|_| panic!("no CSV in {}: {e}", out.display()));
    let last = csv.lines().last().unwrap();
    let t: f64 = last.split(',').next().unwrap().parse().unwrap();
    assert!(t > 0.0 && t < 100.0, "{t}");
}
