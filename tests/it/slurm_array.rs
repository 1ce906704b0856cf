//! `freerotor report submit --slurm` on a real one-node Slurm (started by `.ci/slurm-up` when
//! `sinfo` does not answer; the test fails if it cannot be started): the array of shards and the
//! merge job give the report of a one-process run, byte for byte, and a task cancelled while it
//! runs is resubmitted by running the same command again, resumes its points, and the report is
//! again the one-process one (requeued by hand with `scontrol requeue`, it is merged by a merge
//! job the same command submits after it); `--shard auto` in a stepped Slurm array takes each
//! task's position.
//!
//! Compared: every file of the one-process report folder (report.json, modes.csv, index.html,
//! the plotly bundle, figures/*.svg, study.json and points/p#####.json) against the same file
//! of the merged folder.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

use crate::common::{freerotor_bin as bin, fresh_temp_dir as tmp};

/// The study the array computes, relative to the repository: the uncertainty study of twin
/// case 2 (the base design and 1000 samples).
const STUDY: &str = "config/twin_case2_uncertainty.study.toml";
/// Samples of the finer copy whose task is cancelled (64 points, 16 per task: the first point
/// file of a task can show a few points after the point was computed, its commit being on a
/// thread of its own).
const SAMPLES_CANCELLED: i64 = 63;
/// Array tasks (shards).
const TASKS: usize = 4;
/// Array tasks of the submission one task of which is cancelled (each has several points more
/// than the two its two threads compute at once: a task stopped by SIGTERM finishes the points
/// it has started).
const TASKS_CANCELLED: usize = TASKS;
/// How long a submission may take to be merged.
const DEADLINE: Duration = Duration::from_secs(300);

/// One Slurm test at a time: they share the node's two CPUs, and the cancelled task must be
/// caught while it runs.
static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn repo() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn text(o: &Output) -> String {
    format!(
        "{}\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

fn sh(cmd: &str, args: &[&str]) -> Output {
    Command::new(cmd)
        .args(args)
        .output()
        .unwrap_or_else(|e| panic!("cannot run {cmd}: {e}"))
}

/// Slurm answering, started with `.ci/slurm-up` if `sinfo` does not answer.
fn slurm_up() {
    static UP: std::sync::OnceLock<()> = std::sync::OnceLock::new();
    UP.get_or_init(|| {
        // bounded: sinfo retries for long when no controller answers
        let answers = Command::new("timeout")
            .args(["10", "sinfo", "--noheader", "--format=%t"])
            .output()
            .is_ok_and(|o| o.status.success() && !o.stdout.is_empty());
        if !answers {
            let o = sh("bash", &[repo().join(".ci/slurm-up").to_str().unwrap()]);
            assert!(
                o.status.success(),
                "Slurm is not running and .ci/slurm-up could not start it (this test needs a real \
                 Slurm: packages slurm-wlm and munge, root):\n{}",
                text(&o)
            );
            // started here: stopped when the test process exits (the harness ends with
            // `exit`, which runs the handlers registered with atexit)
            // SAFETY: `stop_slurm` is an `extern "C" fn()` that neither unwinds nor returns
            // anything; registering it has no other precondition
            let _ = unsafe { libc::atexit(stop_slurm) };
        }
    });
}

/// Stops the Slurm daemons this test process started (`.ci/slurm-up --stop`).
extern "C" fn stop_slurm() {
    let _ = Command::new("bash")
        .arg(repo().join(".ci/slurm-up"))
        .arg("--stop")
        .stdout(std::process::Stdio::null())
        .status();
}

/// Runs `freerotor report submit STUDY --out OUT --slurm --tasks N`; the array and merge job
/// ids it printed (the array's is `None` when it had nothing to submit).
fn submit(study: &Path, out: &Path, tasks: usize) -> (Option<String>, String) {
    let o = Command::new(bin())
        .args(["report", "submit"])
        .arg(study)
        .arg("--out")
        .arg(out)
        .args(["--slurm", "--tasks", &tasks.to_string()])
        .output()
        .unwrap();
    let t = text(&o);
    assert_eq!(o.status.code(), Some(0), "report submit: {t}");
    let id = |what: &str| {
        t.lines()
            .find_map(|l| l.strip_prefix(what))
            .and_then(|r| r.split(':').next())
            .map(|s| s.trim().to_string())
    };
    let merge = id("merge job ").unwrap_or_else(|| panic!("no merge job printed: {t}"));
    (id("array job "), merge)
}

/// `JobState` of each job `scontrol show job` lists for `id` (an array job: its tasks), by
/// job id; empty once Slurm forgot the job.
fn states(id: &str) -> Vec<(String, String)> {
    let o = sh("scontrol", &["show", "job", "--oneliner", id]);
    let out = String::from_utf8_lossy(&o.stdout);
    let field = |l: &str, k: &str| {
        l.split_whitespace()
            .find_map(|w| w.strip_prefix(k))
            .unwrap_or("?")
            .to_string()
    };
    out.lines()
        .filter(|l| l.contains("JobState="))
        .map(|l| {
            let task = field(l, "ArrayTaskId=");
            let name = if task == "?" {
                field(l, "JobId=")
            } else {
                format!("{}_{task}", field(l, "ArrayJobId="))
            };
            (name, field(l, "JobState="))
        })
        .collect()
}

fn finished(state: &str) -> bool {
    !matches!(
        state,
        "PENDING"
            | "RUNNING"
            | "CONFIGURING"
            | "COMPLETING"
            | "REQUEUED"
            | "RESIZING"
            | "SUSPENDED"
    )
}

/// Everything the jobs left to read: their logs and what Slurm says of them.
fn diagnostics(out: &Path, ids: &[&str]) -> String {
    let mut s = String::new();
    for id in ids {
        s += &text(&sh("scontrol", &["show", "job", id]));
    }
    s += &text(&sh("squeue", &[]));
    if let Ok(rd) = std::fs::read_dir(out.join("slurm/logs")) {
        let mut logs: Vec<PathBuf> = rd.flatten().map(|e| e.path()).collect();
        logs.sort();
        for l in logs {
            s += &format!(
                "--- {}\n{}\n",
                l.display(),
                std::fs::read_to_string(&l).unwrap_or_default()
            );
        }
    }
    s
}

/// Waits for job `id` to end within the deadline; its final state.
fn wait(id: &str, out: &Path, t0: Instant) -> String {
    loop {
        let st = states(id);
        if let Some((_, s)) = st.first() {
            // a cancelled job is CANCELLED at once, while its processes may still run
            // (squeue: CG, completing)
            let listed = sh("squeue", &["--noheader", "--jobs", id]);
            if finished(s) && listed.stdout.is_empty() {
                return s.clone();
            }
        }
        assert!(
            t0.elapsed() < DEADLINE,
            "job {id} not done after {DEADLINE:?}: {st:?}\n{}",
            diagnostics(out, &[id])
        );
        std::thread::sleep(Duration::from_millis(250));
    }
}

/// The study run in one process into `out` (exit 0, or 3 when a required margin fails).
fn one_process(study: &Path, out: &Path) {
    let o = Command::new(bin())
        .arg("report")
        .arg(study)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap();
    assert!(
        matches!(o.status.code(), Some(0 | 3)),
        "one-process run: {}",
        text(&o)
    );
}

/// The files of `dir`, relative, sorted (`.lock` aside).
fn files(dir: &Path) -> Vec<PathBuf> {
    let mut v = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap().flatten() {
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
            } else if e.file_name() != ".lock" {
                v.push(p.strip_prefix(dir).unwrap().to_path_buf());
            }
        }
    }
    v.sort();
    v
}

/// Every file of the one-process folder `reference` is byte-equal in `merged`.
fn assert_same_report(reference: &Path, merged: &Path, ids: &[&str]) {
    let fs = files(reference);
    for must in ["report.json", "modes.csv", "index.html", "study.json"] {
        assert!(fs.contains(&PathBuf::from(must)), "{must} in {fs:?}");
    }
    for f in &fs {
        let a = std::fs::read(reference.join(f)).unwrap();
        let b = std::fs::read(merged.join(f)).unwrap_or_else(|e| {
            panic!(
                "{}: {e}\n{}",
                merged.join(f).display(),
                diagnostics(merged, ids)
            )
        });
        assert!(
            a == b,
            "{} differs from the one-process run's",
            merged.join(f).display()
        );
    }
}

/// The study as an absolute-path copy in `dir` with `[speed] points` times `factor` (a point
/// then takes long enough for a task to be caught while it runs) and, for an uncertainty
/// study, [`SAMPLES_CANCELLED`] samples.
fn finer_copy(dir: &Path, factor: i64) -> PathBuf {
    let src = repo().join(STUDY);
    let mut t: toml::Table = std::fs::read_to_string(&src).unwrap().parse().unwrap();
    let base = t["base"].as_str().unwrap().to_string();
    t.insert(
        "base".into(),
        toml::Value::String(src.parent().unwrap().join(base).display().to_string()),
    );
    let speed = t.get_mut("speed").and_then(|s| s.as_table_mut()).unwrap();
    let n = speed["points"].as_integer().unwrap();
    speed.insert("points".into(), toml::Value::Integer(n * factor));
    // fewer samples: each point is slower, the study not
    if let Some(u) = t.get_mut("uncertainty").and_then(|s| s.as_table_mut()) {
        u.insert("samples".into(), toml::Value::Integer(SAMPLES_CANCELLED));
    }
    let p = dir.join("finer.study.toml");
    std::fs::write(&p, toml::to_string(&t).unwrap()).unwrap();
    p
}

fn points_in(shard: &Path) -> usize {
    std::fs::read_dir(shard.join("points"))
        .map(|d| {
            d.flatten()
                .filter(|e| {
                    let n = e.file_name().to_string_lossy().to_string();
                    n.starts_with('p') && n.ends_with(".json")
                })
                .count()
        })
        .unwrap_or(0)
}

#[test]
fn slurm_array_and_merge_job_give_the_one_process_report() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    slurm_up();
    let dir = tmp("slurm-array");
    let study = repo().join(STUDY);
    let t0 = Instant::now();
    let out = dir.join("cluster");
    let (array, merge) = submit(&study, &out, TASKS);
    let array = array.expect("an array job");
    for s in ["slurm/array.sh", "slurm/merge.sh", "slurm/jobs.txt"] {
        assert!(out.join(s).exists(), "{s}");
    }
    let state = wait(&merge, &out, t0);
    assert_eq!(
        state,
        "COMPLETED",
        "merge job {merge}\n{}",
        diagnostics(&out, &[&array, &merge])
    );
    let tasks = states(&array);
    assert_eq!(tasks.len(), TASKS, "{tasks:?}");
    assert!(tasks.iter().all(|(_, s)| s == "COMPLETED"), "{tasks:?}");
    eprintln!("array {array} and merge {merge}: {:?}", t0.elapsed());
    let reference = dir.join("one");
    one_process(&study, &reference);
    assert_same_report(&reference, &out, &[&array, &merge]);
    // run again, everything is there: nothing is submitted
    let o = Command::new(bin())
        .args(["report", "submit"])
        .arg(&study)
        .arg("--out")
        .arg(&out)
        .args(["--slurm", "--tasks", &TASKS.to_string()])
        .output()
        .unwrap();
    assert!(
        String::from_utf8_lossy(&o.stdout).contains("nothing to submit"),
        "{}",
        text(&o)
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// A submission of the finer study one task of which was cancelled while it ran.
struct Cancelled {
    dir: PathBuf,
    study: PathBuf,
    reference: PathBuf,
    out: PathBuf,
    array: String,
    /// Points of the cancelled shard (task 1), and how many it had finished.
    shard_points: usize,
    done: usize,
    t0: Instant,
}

/// Submits the study with ten times its speeds (a point then takes about a tenth of a second)
/// in TASKS_CANCELLED tasks and cancels task 1 as soon as its first point file is written: it
/// is running, and of its other points only the two or three it has started when SIGTERM comes
/// are finished (asserted: at least one and not all). The merge job is then cancelled by Slurm,
/// and the other tasks complete.
fn cancel_task_1(name: &str) -> Cancelled {
    let dir = tmp(name);
    let study = finer_copy(&dir, 10);
    let reference = dir.join("one");
    one_process(&study, &reference);
    // shard 1: points 0, N, 2 N, ...
    let shard_points = points_in(&reference).div_ceil(TASKS_CANCELLED);
    assert!(
        shard_points >= 6,
        "shard 1 has {shard_points} points: too few to cancel between them"
    );
    let t0 = Instant::now();
    let out = dir.join("cluster");
    let (array, merge) = submit(&study, &out, TASKS_CANCELLED);
    let array = array.expect("an array job");
    let victim = format!("{array}_1");
    let shard = out.join("shards/task_1");
    while points_in(&shard) == 0 {
        assert!(
            t0.elapsed() < DEADLINE,
            "task {victim} wrote no point\n{}",
            diagnostics(&out, &[&array, &merge])
        );
        std::thread::sleep(Duration::from_millis(2));
    }
    let o = sh("scancel", &[&victim]);
    assert!(o.status.success(), "scancel {victim}: {}", text(&o));
    assert_eq!(wait(&victim, &out, t0), "CANCELLED");
    let done = points_in(&shard);
    assert!(
        (1..shard_points).contains(&done),
        "cancelled with {done} of its {shard_points} points done: not while it ran"
    );
    // the merge job's dependency failed: Slurm ends it (--kill-on-invalid-dep)
    assert_eq!(wait(&merge, &out, t0), "CANCELLED");
    for k in 2..=TASKS_CANCELLED {
        let s = wait(&format!("{array}_{k}"), &out, t0);
        assert_eq!(s, "COMPLETED", "task {k}");
    }
    Cancelled {
        dir,
        study,
        reference,
        out,
        array,
        shard_points,
        done,
        t0,
    }
}

impl Cancelled {
    /// Waits for the merge job, checks that task 1 resumed its points (its appended log, which
    /// also holds `log_has`) and that the report is the one-process one.
    fn merged_by(&self, merge: &str, jobs: &[&str], log_has: &str) {
        let state = wait(merge, &self.out, self.t0);
        assert_eq!(
            state,
            "COMPLETED",
            "{}",
            diagnostics(&self.out, &[jobs, &[merge]].concat())
        );
        let log = std::fs::read_to_string(self.out.join("slurm/logs/task_1.log")).unwrap();
        let (c, d) = (self.shard_points - self.done, self.done);
        assert!(
            log.contains(&format!("({c} computed, {d} resumed)")),
            "{log}"
        );
        assert!(log.contains(log_has), "{log_has}: {log}");
        eprintln!(
            "cancelled with {d} points, resumed and merged: {:?}",
            self.t0.elapsed()
        );
        assert_same_report(&self.reference, &self.out, &[jobs, &[merge]].concat());
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

#[test]
fn slurm_task_cancelled_while_it_runs_resumes_when_submitted_again() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    slurm_up();
    let c = cancel_task_1("slurm-cancel");
    // the same command resubmits task 1 alone, and a new merge
    let (again, merge) = submit(&c.study, &c.out, TASKS_CANCELLED);
    let again = again.expect("task 1 resubmitted");
    assert_eq!(states(&again).len(), 1, "only the incomplete shard");
    c.merged_by(&merge, &[&again], &format!("(array {again})"));
}

#[test]
fn slurm_task_cancelled_and_requeued_is_merged_after_submit_again() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    slurm_up();
    let c = cancel_task_1("slurm-requeue");
    let task = format!("{}_1", c.array);
    for args in [
        vec!["requeue", task.as_str()],
        // Slurm holds a requeued job for about two minutes (BeginTime)
        vec!["update", &format!("JobId={task}"), "StartTime=now"],
    ] {
        let o = sh(
            "scontrol",
            &args.iter().map(|a| a.as_ref()).collect::<Vec<&str>>(),
        );
        assert!(o.status.success(), "scontrol {args:?}: {}", text(&o));
    }
    // the requeued task is queued: only a merge job after it is submitted
    let (none, merge) = submit(&c.study, &c.out, TASKS_CANCELLED);
    assert_eq!(none, None, "nothing but the merge submitted");
    c.merged_by(&merge, &[&task], "restart 1");
}

#[test]
fn slurm_shard_auto_takes_the_tasks_position_in_a_stepped_array() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    slurm_up();
    let dir = tmp("slurm-auto");
    let study = repo().join(STUDY);
    // tasks 2, 4, 6: shards 1/3, 2/3, 3/3, each into shard_<task id>
    let script = format!(
        "'{}' report '{}' --shard auto/3 --out '{}'/shard_$SLURM_ARRAY_TASK_ID",
        bin(),
        study.display(),
        dir.display()
    );
    let log = format!("{}/auto_%a.log", dir.display());
    let o = sh(
        "sbatch",
        &[
            "--parsable",
            "--array=2-6:2",
            "--output",
            &log,
            "--wrap",
            &script,
        ],
    );
    assert!(o.status.success(), "sbatch: {}", text(&o));
    let id = String::from_utf8_lossy(&o.stdout).trim().to_string();
    let t0 = Instant::now();
    for k in [2, 4, 6] {
        let s = wait(&format!("{id}_{k}"), &dir, t0);
        let log = std::fs::read_to_string(dir.join(format!("auto_{k}.log"))).unwrap_or_default();
        assert_eq!(s, "COMPLETED", "task {k}: {log}");
        assert!(
            log.contains(&format!(
                "shard {}/3 (Slurm array task {k} of 2-6:2)",
                k / 2
            )),
            "{log}"
        );
    }
    let merged = dir.join("merged");
    let mut c = Command::new(bin());
    c.args(["report", "merge"]);
    for k in [2, 4, 6] {
        c.arg(dir.join(format!("shard_{k}")));
    }
    let o = c.arg("--out").arg(&merged).output().unwrap();
    assert!(matches!(o.status.code(), Some(0 | 3)), "{}", text(&o));
    let reference = dir.join("one");
    one_process(&study, &reference);
    let a = std::fs::read(reference.join("report.json")).unwrap();
    assert!(a == std::fs::read(merged.join("report.json")).unwrap());
    let _ = std::fs::remove_dir_all(&dir);
}
