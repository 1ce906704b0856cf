//! Mutated inputs: every shipped configuration and study, mutated a few hundred times each
//! (seeded), run through the binary with a bound on the time of each case. No case may panic,
//! abort, hang past its bound, or exit 0 with a non-finite number in what it printed or wrote;
//! a refused case exits 2 with a message naming the file or the option.
//!
//! Mutations: a number replaced by an extreme or out-of-range value (±1e308, 5e-324, NaN, ±inf,
//! 9.2e18, 1e12, …) or by a value of another type, an array lengthened or emptied, a line
//! deleted or doubled (a table given twice, a name taken twice), the file cut short. What each
//! case runs: `modes` (one speed, each output format) or a short `simulate` of a configuration,
//! `report` of a study (its speed grid cut to three speeds and a chain base to eight segments, so
//! that a case takes well under a second). `FREEROTOR_FUZZ_CASES` sets the mutations per file
//! (default 200).

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use rand::seq::SliceRandom;
use rand::Rng;

use crate::common::{freerotor_bin, fresh_temp_dir, rng};

/// The longest a case may run before it counts as a hang.
const CASE_BOUND: Duration = Duration::from_secs(30);

const EXTREMES: &[&str] = &[
    "0",
    "0.0",
    "-1",
    "-0.5",
    "1e308",
    "-1e308",
    "5e-324",
    "1e-300",
    "1e300",
    "nan",
    "inf",
    "-inf",
    "9.2e18",
    "1e12",
    "123456789012",
    "2.5",
    "1e-17",
    "10000",
    "1e9",
    "\"junk\"",
    "true",
    "[]",
    "[0.0, 0.0, 0.25, 99.0, \"junk\", true]",
    "[1.0, 2.0]",
    "{}",
];

/// The byte ranges of the numbers written as values (after `=` or inside an array), outside
/// strings and comments.
fn number_spans(text: &str) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut off = 0;
    for line in text.split_inclusive('\n') {
        let code = line.split('#').next().unwrap_or("");
        if let Some(eq) = code.find('=') {
            let b = code.as_bytes();
            let mut i = eq + 1;
            let mut in_str = false;
            while i < b.len() {
                let c = b[i];
                if c == b'"' {
                    in_str = !in_str;
                }
                let starts = !in_str
                    && (c.is_ascii_digit() || c == b'-' || c == b'+')
                    && (i == 0 || matches!(b[i - 1], b' ' | b'=' | b'[' | b','));
                if starts {
                    let mut j = i + 1;
                    while j < b.len() && (b[j].is_ascii_alphanumeric() || b"._+-".contains(&b[j])) {
                        j += 1;
                    }
                    out.push((off + i, off + j));
                    i = j;
                    continue;
                }
                i += 1;
            }
        }
        off += line.len();
    }
    out
}

/// One mutation of `text`, and what it did (for the failure message).
fn mutate(text: &str, r: &mut impl Rng) -> (String, String) {
    let lines: Vec<&str> = text.lines().collect();
    let spans = number_spans(text);
    let op = r.gen_range(0..100);
    if op < 70 && !spans.is_empty() {
        let (a, b) = *spans.choose(r).unwrap();
        let v = *EXTREMES.choose(r).unwrap();
        let line = text[..a].matches('\n').count() + 1;
        let m = format!("{}{v}{}", &text[..a], &text[b..]);
        return (m, format!("line {line}: `{}` -> `{v}`", &text[a..b]));
    }
    let i = r.gen_range(0..lines.len());
    let mut l: Vec<&str> = lines.clone();
    let what = if op < 82 {
        l.remove(i);
        format!("line {} deleted: `{}`", i + 1, lines[i])
    } else if op < 95 {
        l.insert(i, lines[i]);
        format!("line {} doubled: `{}`", i + 1, lines[i])
    } else {
        l.truncate(i);
        format!("cut after line {i}")
    };
    (l.join("\n") + "\n", what)
}

/// Whether a study or a design asks for more than 1000 samples or speeds (a valid long run:
/// its cost grows with them by design).
fn many_samples(text: &str) -> bool {
    text.lines().any(|l| {
        let mut kv = l.split('#').next().unwrap_or("").splitn(2, '=');
        kv.next()
            .is_some_and(|k| k.trim() == "samples" || k.trim() == "points")
            && kv
                .next()
                .and_then(|v| v.trim().parse::<f64>().ok())
                .is_some_and(|n| n > 1000.0 && n <= 1e6)
    })
}

/// The shipped file, made quick to run as a fuzz case (studies: three speeds, four samples;
/// designs: three speeds, three scan points, a 20 ms budget run, four robust samples; a chain
/// base: eight segments).
fn quick(name: &str, text: &str) -> String {
    let mut t = String::new();
    for line in text.lines() {
        let key = line.split('=').next().unwrap_or("").trim();
        if (name.ends_with(".study.toml") || name.ends_with(".design.toml")) && key == "points" {
            t += "points = 3\n";
        } else if key == "samples" {
            // a study's, or a robust design's
            t += "samples = 4\n";
        } else if name.ends_with(".design.toml") && key == "scan_points" {
            t += "scan_points = 3\n";
        } else if name.ends_with(".design.toml") && key == "duration_s" {
            t += "duration_s = 0.02\n";
        } else {
            t += line;
            t += "\n";
        }
    }
    if name.ends_with(".design.toml") && !t.contains("[search]") {
        t += "\n[search]\nscan_points = 3\n";
    }
    t
}

/// Runs one case; `Err` says what went wrong.
fn run_case(
    dir: &Path,
    file: &Path,
    study: bool,
    pick: u32,
    has_chain: bool,
) -> Result<(), String> {
    let out = dir.join("out");
    let _ = std::fs::remove_dir_all(&out);
    let mut cmd = Command::new(freerotor_bin());
    let name = file.file_name().unwrap().to_str().unwrap();
    if name.ends_with(".design.toml") {
        let fmt = ["text", "json", "csv"][(pick % 3) as usize];
        // a design runs its nonlinear budget run once per design evaluated (a hundred or more):
        // each run gets 2000 steps, so that a mutated budget.duration_s is refused up front
        // (a 2.5 s run at 1 kHz needs 2500 control steps) and a disturbance the plant cannot
        // follow stops early, within the time bound
        cmd.arg("design")
            .arg(file)
            .args(["--format", fmt, "--max-steps", "2000", "--out"])
            .arg(&out);
    } else if study {
        cmd.arg("report").arg(file).arg("--out").arg(&out);
    } else if pick % 2 == 0 {
        let fmt = ["text", "json", "csv"][(pick / 2 % 3) as usize];
        cmd.arg("modes")
            .arg(file)
            .args(["--speed", "0", "--speed", "700", "--format", fmt]);
    } else {
        let dur = if has_chain { "2e-4" } else { "2e-3" };
        let fmt = ["text", "json", "csv"][(pick / 2 % 3) as usize];
        // a tenth of the default step budget: a mutated file may ask for a run that the budget
        // admits but that takes it all (a spring anchored 10 km away needs ~2e6 steps for
        // 2 ms, ~16 s); the case must still end cleanly, and within the time bound
        cmd.arg("simulate").arg(file).args([
            "--duration",
            dur,
            "--format",
            fmt,
            "--max-steps",
            "200000",
        ]);
        cmd.arg("--out").arg(&out);
    }
    let mut child = cmd
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(|e| e.to_string())?;
    let t0 = Instant::now();
    // read the pipes on their own threads so that a talkative case cannot block on them
    let mut so = child.stdout.take().unwrap();
    let mut se = child.stderr.take().unwrap();
    let ro = std::thread::spawn(move || {
        let mut s = String::new();
        std::io::Read::read_to_string(&mut so, &mut s).ok();
        s
    });
    let re = std::thread::spawn(move || {
        let mut s = String::new();
        std::io::Read::read_to_string(&mut se, &mut s).ok();
        s
    });
    let status = loop {
        if let Some(st) = child.try_wait().map_err(|e| e.to_string())? {
            break st;
        }
        if t0.elapsed() > CASE_BOUND {
            let _ = child.kill();
            let _ = child.wait();
            return Err(format!("hung past {CASE_BOUND:?}"));
        }
        std::thread::sleep(Duration::from_millis(5));
    };
    let (stdout, stderr) = (ro.join().unwrap(), re.join().unwrap());
    let Some(code) = status.code() else {
        return Err(format!("killed by a signal (abort?): {status:?}\n{stderr}"));
    };
    if stderr.contains("panicked") {
        return Err(format!("panicked:\n{stderr}"));
    }
    match code {
        0 | 3 => {
            let mut text = stdout;
            if out.is_dir() {
                for e in walk(&out) {
                    if e.extension().is_some_and(|x| x == "csv" || x == "json") {
                        text += &std::fs::read_to_string(&e).unwrap_or_default();
                    }
                }
            }
            if let Some(tok) = non_finite(&text) {
                return Err(format!(
                    "exit {code} with a non-finite number `{tok}` in its output"
                ));
            }
            Ok(())
        }
        2 => {
            let named = stderr.contains("--")
                || stderr.contains(file.file_name().unwrap().to_str().unwrap())
                || stderr.contains(".toml");
            if stderr.trim().is_empty() || !named {
                return Err(format!(
                    "refused without naming the file or option: {stderr}"
                ));
            }
            Ok(())
        }
        c => Err(format!("exit status {c}:\n{stderr}")),
    }
}

fn walk(d: &Path) -> Vec<PathBuf> {
    let mut v = Vec::new();
    if let Ok(rd) = std::fs::read_dir(d) {
        for e in rd.flatten() {
            let p = e.path();
            if p.is_dir() {
                v.extend(walk(&p));
            } else {
                v.push(p);
            }
        }
    }
    v
}

/// A non-finite number written as a value (`NaN`, `inf`, `-inf`, …), not inside a word.
fn non_finite(text: &str) -> Option<String> {
    for w in text.split(|c: char| !(c.is_ascii_alphanumeric() || c == '-' || c == '+' || c == '.'))
    {
        let t = w.trim_start_matches(['-', '+']).to_ascii_lowercase();
        if matches!(t.as_str(), "nan" | "inf" | "infinity") {
            return Some(w.to_string());
        }
    }
    None
}

#[test]
fn fuzzed_configs_and_studies_never_panic_hang_or_print_non_finite_numbers() {
    let cases: usize = std::env::var("FREEROTOR_FUZZ_CASES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(200);
    let cfg_dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("config");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&cfg_dir)
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    files.sort();
    assert!(files.len() >= 8, "{files:?}");
    let work: Vec<(usize, &PathBuf)> = files.iter().enumerate().collect();
    let failures = std::sync::Mutex::new(Vec::new());
    let next = std::sync::atomic::AtomicUsize::new(0);
    std::thread::scope(|s| {
        for w in 0..2 {
            let (work, failures, next, cfg_dir) = (&work, &failures, &next, &cfg_dir);
            s.spawn(move || {
                let dir = fresh_temp_dir(&format!("fuzz{w}"));
                // every shipped file beside the case, made quick (a study's base is found there)
                for (_, f) in work.iter() {
                    let name = f.file_name().unwrap().to_str().unwrap();
                    let text = std::fs::read_to_string(f).unwrap();
                    std::fs::write(dir.join(name), quick(name, &text)).unwrap();
                }
                let boom = std::fs::read_to_string(cfg_dir.join("spacecraft_boom.toml")).unwrap();
                loop {
                    let j = next.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
                    let Some(&(k, f)) = work.get(j) else { break };
                    let name = f.file_name().unwrap().to_str().unwrap();
                    let study = name.ends_with(".study.toml");
                    let base = quick(name, &std::fs::read_to_string(f).unwrap());
                    // a study of the boom: the base cut to eight segments for the time bound
                    let small_boom = boom
                        .replace("n_segments = 50", "n_segments = 8")
                        .replace("seg50", "seg8");
                    std::fs::write(
                        dir.join("spacecraft_boom.toml"),
                        if study { small_boom } else { boom.clone() },
                    )
                    .unwrap();
                    let mut r = rng(1000 + k as u64);
                    let case_file = dir.join(format!("case_{name}"));
                    for c in 0..cases {
                        let (text, what) = mutate(&base, &mut r);
                        if many_samples(&text) {
                            // a valid study or design of thousands of samples or speeds is a
                            // long run by design (10 000 samples: 40 s, BENCHMARKS.md), not a
                            // hang: not a case
                            continue;
                        }
                        // a mutated study keeps its base beside it under its own name
                        std::fs::write(&case_file, &text).unwrap();
                        let pick = r.gen::<u32>();
                        let chain = text.contains("[chain]");
                        if let Err(e) = run_case(&dir, &case_file, study, pick, chain) {
                            failures
                                .lock()
                                .unwrap()
                                .push(format!("{name} case {c} ({what}): {e}"));
                        }
                    }
                    std::fs::write(dir.join("spacecraft_boom.toml"), &boom).unwrap();
                }
                let _ = std::fs::remove_dir_all(&dir);
            });
        }
    });
    let f = failures.into_inner().unwrap();
    assert!(f.is_empty(), "{} failing cases:\n{}", f.len(), f.join("\n"));
}

#[test]
fn the_fuzz_mutates_values_not_text_in_strings() {
    let t = "title = \"a 50-segment boom\"\nk = 1.5e3\np = [0.0, -2, 3]\n# 7 = 8\n";
    let spans: Vec<&str> = number_spans(t).iter().map(|&(a, b)| &t[a..b]).collect();
    assert_eq!(spans, vec!["1.5e3", "0.0", "-2", "3"]);
    assert_eq!(non_finite("x = -inf, y"), Some("-inf".into()));
    assert_eq!(non_finite("information nan-free infinite"), None);
    assert_eq!(non_finite("1.0,NaN\n"), Some("NaN".into()));
}
