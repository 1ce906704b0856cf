//! `freerotor report submit --slurm`: a study as a Slurm job array of shards and a merge job.
//!
//! Writes two batch scripts into `DIR/slurm/` and submits them with `sbatch --parsable`:
//! `array.sh`, an array of N tasks, task K running `freerotor report STUDY --shard K/N --out
//! DIR/shards/task_K`, and `merge.sh`, `freerotor report merge` of the N shard folders into
//! DIR, submitted with `--dependency=afterok:<array job>` and `--kill-on-invalid-dep=yes`.
//! The jobs submitted are recorded in `DIR/slurm/jobs.txt`.
//!
//! Run again with the same arguments (after a task failed, was cancelled or timed out), it
//! submits only the shards that are not complete and not queued any more, and a new merge job
//! after them and the tasks still queued: a dependency that failed stays failed in Slurm even if
//! its job is requeued, so the merge job is replaced rather than kept. Slurm is driven through
//! its commands (`sbatch`, `squeue`, `scancel`), not a library.

use anyhow::{bail, Context, Result};
use clap::Args;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::Command;

/// Submits a study to a batch scheduler: a job array of shards and a merge job after it.
///
/// Writes DIR/slurm/array.sh (a Slurm job array of --tasks N tasks; task K computes shard K/N
/// of the study into DIR/shards/task_K) and DIR/slurm/merge.sh (`freerotor report merge` of
/// the shards into DIR), submits the array with `sbatch --parsable` and the merge job with
/// `--dependency=afterok:<array job>`, and prints both job ids and how to watch them. The
/// scripts call this freerotor binary and the study by their absolute paths; logs go to
/// DIR/slurm/logs/ (appended, so a task run again keeps its earlier log).
///
/// A task that fails, is cancelled or runs out of time leaves its finished points in its shard
/// folder, and Slurm cancels the merge job (its dependency can no longer be satisfied). Run the
/// same command again: it submits the shards that are not complete (they resume their points)
/// and a new merge job after them and the tasks still queued; with everything complete it
/// submits nothing.
#[derive(Args)]
#[command(after_help = "Examples:\n  \
freerotor report submit config/twin_case2_sweep.study.toml --out /scratch/case2 --slurm --tasks 4 --dry-run\n      \
print the two batch scripts and the sbatch commands, submit nothing\n  \
freerotor report submit config/twin_case2_sweep.study.toml --out /scratch/case2 --slurm --tasks 4 --partition short --time 00:30:00\n      \
submit; watch with `squeue -j <array>,<merge>`; the report is /scratch/case2/index.html\n  \
freerotor report submit config/twin_case2_sweep.study.toml --out /scratch/case2 --slurm --tasks 4\n      \
the same again after a task failed or was cancelled: resubmits what is missing\n\n\
By hand instead: `scontrol requeue <array>_<K>` runs task K again (it resumes its points; a task\n\
cancelled before it started cannot be requeued: `sbatch --array=K DIR/slurm/array.sh`), then\n\
`sbatch --dependency=afterok:<job> DIR/slurm/merge.sh` submits the merge again.")]
pub struct SubmitArgs {
    /// Study file (config/*.study.toml)
    study: PathBuf,
    /// Output folder: the merged report, with shards/ and slurm/ (scripts, logs, jobs) inside
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// Submit to Slurm (sbatch); the only scheduler so far, to be given explicitly
    #[arg(long, required = true)]
    slurm: bool,
    /// Number of array tasks (shards), 1 ..= the study's points
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u32).range(1..))]
    tasks: u32,
    /// Slurm partition (sbatch --partition); default: the cluster's default
    #[arg(long, value_name = "P")]
    partition: Option<String>,
    /// Time limit of each task and of the merge (sbatch --time, e.g. 00:30:00 or 2-00:00:00)
    #[arg(long, value_name = "T")]
    time: Option<String>,
    /// CPUs of each task (sbatch --cpus-per-task); a task computes its points on all of them
    #[arg(long, value_name = "C", default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..))]
    cpus_per_task: u32,
    /// Print the scripts and the sbatch commands; write and submit nothing
    #[arg(long)]
    dry_run: bool,
}

/// The submission's files in DIR.
struct Layout {
    out: PathBuf,
    n: usize,
}

impl Layout {
    fn slurm(&self) -> PathBuf {
        self.out.join("slurm")
    }
    fn logs(&self) -> PathBuf {
        self.slurm().join("logs")
    }
    fn array_script(&self) -> PathBuf {
        self.slurm().join("array.sh")
    }
    fn merge_script(&self) -> PathBuf {
        self.slurm().join("merge.sh")
    }
    fn jobs(&self) -> PathBuf {
        self.slurm().join("jobs.txt")
    }
    fn shard(&self, k: usize) -> PathBuf {
        self.out.join("shards").join(format!("task_{k}"))
    }
}

/// `'text'` for the shell, whatever it holds.
fn sh(p: &Path) -> String {
    format!("'{}'", p.display().to_string().replace('\'', r"'\''"))
}

/// Refuses a value that a `#SBATCH` line cannot carry as it is.
fn sbatch_safe(option: &str, v: &str) -> Result<()> {
    if v.is_empty()
        || v.chars()
            .any(|c| c.is_whitespace() || "\"'%\\#".contains(c))
    {
        bail!(
            "{option} {v:?}: a #SBATCH line cannot carry it; allowed: a non-empty value without spaces, quotes, %, \\ or #"
        );
    }
    Ok(())
}

/// A job name from the study file's name: letters, digits, `-`, `_`, `.`.
fn job_name(study: &Path) -> String {
    let stem = study
        .file_name()
        .map(|n| n.to_string_lossy().to_string())
        .unwrap_or_default();
    let stem = stem.trim_end_matches(".toml").trim_end_matches(".study");
    let clean: String = stem
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || "-_.".contains(c) {
                c
            } else {
                '_'
            }
        })
        .collect();
    format!("freerotor-{clean}")
}

/// The `#SBATCH` lines every job of the submission shares.
fn common_options(a: &SubmitArgs) -> String {
    let mut s = String::new();
    if let Some(p) = &a.partition {
        let _ = writeln!(s, "#SBATCH --partition={p}");
    }
    if let Some(t) = &a.time {
        let _ = writeln!(s, "#SBATCH --time={t}");
    }
    s
}

fn array_script(a: &SubmitArgs, l: &Layout, bin: &Path, study: &Path) -> String {
    let n = l.n;
    let name = job_name(study);
    format!(
        "#!/bin/bash
# Written by `freerotor report submit`: one shard of the study per array task. Task K computes
# the points i with i % {n} == K - 1 into {out}/shards/task_K; run again (scontrol requeue, or
# sbatch --array=K this script) it resumes the points it had finished.
#SBATCH --job-name={name}
#SBATCH --array=1-{n}
#SBATCH --cpus-per-task={cpus}
{common}#SBATCH --requeue
#SBATCH --open-mode=append
#SBATCH --output={logs}/task_%a.log
set -u
echo \"== $(date -u +%Y-%m-%dT%H:%M:%SZ) shard ${{SLURM_ARRAY_TASK_ID}}/{n}: job ${{SLURM_JOB_ID}} (array ${{SLURM_ARRAY_JOB_ID}}) on $(hostname), restart ${{SLURM_RESTART_COUNT:-0}}\"
# the shard is the task id (not its position in this array), so that `sbatch --array=K` redoes shard K
exec {bin} report {study} --shard \"${{SLURM_ARRAY_TASK_ID}}/{n}\" --out {shards}/task_\"${{SLURM_ARRAY_TASK_ID}}\"
",
        out = l.out.display(),
        cpus = a.cpus_per_task,
        common = common_options(a),
        logs = l.logs().display(),
        bin = sh(bin),
        study = sh(study),
        shards = sh(&l.out.join("shards")),
    )
}

fn merge_script(a: &SubmitArgs, l: &Layout, bin: &Path, study: &Path) -> String {
    let dirs: Vec<String> = (1..=l.n).map(|k| sh(&l.shard(k))).collect();
    format!(
        "#!/bin/bash
# Written by `freerotor report submit`: joins the {n} shards into the report in {out}.
# `freerotor report merge` refuses shards with missing points (a task that did not finish).
#SBATCH --job-name={name}-merge
#SBATCH --cpus-per-task=1
{common}#SBATCH --open-mode=append
#SBATCH --output={logs}/merge.log
set -u
echo \"== $(date -u +%Y-%m-%dT%H:%M:%SZ) merge: job ${{SLURM_JOB_ID}} on $(hostname)\"
{bin} report merge \\
  {dirs} \\
  --out {outq}
rc=$?
if [ \"$rc\" -eq 3 ]; then
  # the report is complete; its verdict is that a required margin fails
  echo \"report written: {out}/index.html; a required margin FAILS (report merge exit status 3)\"
  exit 0
fi
[ \"$rc\" -eq 0 ] && echo \"report written: {out}/index.html; the required margins pass\"
exit \"$rc\"
",
        n = l.n,
        out = l.out.display(),
        name = job_name(study),
        common = common_options(a),
        logs = l.logs().display(),
        bin = sh(bin),
        dirs = dirs.join(" \\\n  "),
        outq = sh(&l.out),
    )
}

/// Jobs of earlier submissions into DIR (`DIR/slurm/jobs.txt`): the shard count, each array
/// job with its task ids, each merge job.
#[derive(Default)]
struct Record {
    tasks: Option<usize>,
    arrays: Vec<(u64, Vec<usize>)>,
    merges: Vec<u64>,
}

impl Record {
    fn read(path: &Path) -> Result<Self> {
        let mut r = Record::default();
        let text = match std::fs::read_to_string(path) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(r),
            Err(e) => return Err(e).with_context(|| format!("cannot read {}", path.display())),
        };
        let bad = |line: &str| format!("{}: cannot read the line {line:?}", path.display());
        for line in text
            .lines()
            .filter(|l| !l.trim().is_empty() && !l.starts_with('#'))
        {
            let w: Vec<&str> = line.split_whitespace().collect();
            match w.as_slice() {
                ["tasks", n] => r.tasks = Some(n.parse().with_context(|| bad(line))?),
                ["array", id, tasks] => {
                    let ks = tasks
                        .split(',')
                        .map(|k| k.parse::<usize>())
                        .collect::<Result<Vec<_>, _>>()
                        .with_context(|| bad(line))?;
                    r.arrays.push((id.parse().with_context(|| bad(line))?, ks));
                }
                ["merge", id] => r.merges.push(id.parse().with_context(|| bad(line))?),
                _ => bail!(bad(line)),
            }
        }
        Ok(r)
    }
}

/// A comma-separated list of task ids, ranges folded (`1-4,7`), as `--array` takes it.
fn id_list(ks: &[usize]) -> String {
    let mut parts = Vec::new();
    let mut i = 0;
    while i < ks.len() {
        let mut j = i;
        while j + 1 < ks.len() && ks[j + 1] == ks[j] + 1 {
            j += 1;
        }
        parts.push(if j > i {
            format!("{}-{}", ks[i], ks[j])
        } else {
            ks[i].to_string()
        });
        i = j + 1;
    }
    parts.join(",")
}

/// Runs a Slurm command; its standard output, or an error with its standard error.
fn slurm_command(args: &[String]) -> Result<String> {
    let o = Command::new(&args[0])
        .args(&args[1..])
        .output()
        .map_err(|e| {
            if e.kind() == std::io::ErrorKind::NotFound {
                anyhow::anyhow!(
                    "{} not found: run this where Slurm's commands are (a login node), or give --dry-run to see the scripts",
                    args[0]
                )
            } else {
                anyhow::anyhow!("cannot run {}: {e}", args[0])
            }
        })?;
    if !o.status.success() {
        bail!(
            "`{}` failed ({}): {}",
            args.join(" "),
            o.status,
            String::from_utf8_lossy(&o.stderr).trim()
        );
    }
    Ok(String::from_utf8_lossy(&o.stdout).to_string())
}

/// The job id `sbatch --parsable` printed (`123` or `123;cluster`).
fn job_id(out: &str) -> Result<u64> {
    let t = out.trim();
    t.split(';')
        .next()
        .and_then(|s| s.trim().parse().ok())
        .with_context(|| format!("sbatch --parsable printed {t:?}, not a job id"))
}

/// The jobs in Slurm's queue: (job or array job id, array task id if any).
fn queue() -> Result<Vec<(u64, Option<usize>)>> {
    let text = slurm_command(&[
        "squeue".into(),
        "--noheader".into(),
        "--array".into(),
        "--format=%F|%K".into(),
    ])?;
    Ok(text
        .lines()
        .filter_map(|l| {
            let (j, k) = l.trim().split_once('|')?;
            Some((j.trim().parse().ok()?, k.trim().parse().ok()))
        })
        .collect())
}

/// Runs `freerotor report submit`; returns the exit status.
pub fn run(a: SubmitArgs) -> Result<i32> {
    debug_assert!(a.slurm);
    let study_path =
        std::fs::canonicalize(&a.study).with_context(|| format!("study {}", a.study.display()))?;
    let study = freerotor::config::study::load(&study_path)?;
    let points = study.n_points();
    let n = a.tasks as usize;
    if n > points {
        bail!(
            "--tasks {n}: the study has {points} points, so at most {points} tasks (allowed: 1 ..= {points})"
        );
    }
    for (opt, v) in [("--partition", &a.partition), ("--time", &a.time)] {
        if let Some(v) = v {
            sbatch_safe(opt, v)?;
        }
    }
    let bin = std::env::current_exe().context("the path of this freerotor binary")?;
    let out = if a.dry_run {
        std::path::absolute(&a.out)
    } else {
        std::fs::create_dir_all(&a.out).and_then(|()| std::fs::canonicalize(&a.out))
    }
    .with_context(|| format!("--out {}", a.out.display()))?;
    sbatch_safe("--out", &out.display().to_string())?;
    let l = Layout { out, n };
    let record = Record::read(&l.jobs())?;
    if let Some(m) = record.tasks {
        if m != n {
            bail!(
                "--tasks {n}: {} was submitted with --tasks {m} (its shards are split that way); give --tasks {m}, or another --out",
                l.out.display()
            );
        }
    }
    // what earlier submissions have still queued
    let queued = if record.arrays.is_empty() && record.merges.is_empty() {
        Vec::new()
    } else {
        match queue() {
            Ok(q) => q,
            Err(e) if a.dry_run => {
                eprintln!("note: {e:#}; assuming none of the earlier jobs is queued");
                Vec::new()
            }
            Err(e) => {
                return Err(e.context("which jobs of the earlier submission are still queued"))
            }
        }
    };
    let queued_task = |k: usize| {
        record.arrays.iter().find_map(|(id, ks)| {
            (ks.contains(&k) && queued.contains(&(*id, Some(k)))).then_some((*id, k))
        })
    };
    let complete = |k: usize| {
        (0..points)
            .filter(|i| i % n == k - 1)
            .all(|i| freerotor::output::study::point_file(&l.shard(k), i).exists())
    };
    let still: Vec<(u64, usize)> = (1..=n).filter_map(queued_task).collect();
    let todo: Vec<usize> = (1..=n)
        .filter(|&k| queued_task(k).is_none() && !complete(k))
        .collect();
    let old_merge: Vec<u64> = record
        .merges
        .iter()
        .copied()
        .filter(|m| queued.contains(&(*m, None)))
        .collect();
    let report = l.out.join("report.json");
    if todo.is_empty() && still.is_empty() && report.exists() && old_merge.is_empty() {
        println!(
            "nothing to submit: every shard is complete and merged ({})",
            l.out.join("index.html").display()
        );
        return Ok(0);
    }
    if todo.is_empty() && !old_merge.is_empty() {
        let tasks: Vec<String> = still.iter().map(|(j, k)| format!("{j}_{k}")).collect();
        if tasks.is_empty() {
            println!(
                "nothing to submit: every shard is complete and the merge job {} is queued",
                old_merge[0]
            );
        } else {
            println!(
                "nothing to submit: the tasks {} and the merge job {} after them are queued",
                tasks.join(","),
                old_merge[0]
            );
        }
        return Ok(0);
    }
    let array_sh = array_script(&a, &l, &bin, &study_path);
    let merge_sh = merge_script(&a, &l, &bin, &study_path);
    let mut array_cmd = vec!["sbatch".to_string(), "--parsable".into()];
    // the script's own --array=1-N unless some shards are complete or queued already
    if todo.len() != n {
        array_cmd.push(format!("--array={}", id_list(&todo)));
    }
    array_cmd.push(l.array_script().display().to_string());
    // afterok on the whole new array, and on each task of an earlier one still queued (its
    // array's own dependency may have failed already, with another task)
    let deps = |array: Option<&str>| -> Option<String> {
        let mut d: Vec<String> = array.map(String::from).into_iter().collect();
        d.extend(still.iter().map(|(j, k)| format!("{j}_{k}")));
        (!d.is_empty()).then(|| format!("--dependency=afterok:{}", d.join(":")))
    };
    let merge_cmd = |array: Option<&str>| -> Vec<String> {
        let mut c = vec!["sbatch".to_string(), "--parsable".into()];
        if let Some(d) = deps(array) {
            c.push(d);
            c.push("--kill-on-invalid-dep=yes".into());
        }
        c.push(l.merge_script().display().to_string());
        c
    };
    if a.dry_run {
        println!("# {}\n{array_sh}", l.array_script().display());
        println!("# {}\n{merge_sh}", l.merge_script().display());
        println!("# the commands (not run: --dry-run)");
        if !todo.is_empty() {
            println!("{}", array_cmd.join(" "));
        }
        let placeholder = (!todo.is_empty()).then_some("<array job id>");
        println!("{}", merge_cmd(placeholder).join(" "));
        return Ok(0);
    }
    std::fs::create_dir_all(l.logs())
        .with_context(|| format!("cannot create {}", l.logs().display()))?;
    for (p, text) in [(l.array_script(), &array_sh), (l.merge_script(), &merge_sh)] {
        std::fs::write(&p, text).with_context(|| format!("cannot write {}", p.display()))?;
    }
    let mut jobs_txt = String::new();
    if record.tasks.is_none() {
        let _ = writeln!(jobs_txt, "tasks {n}");
    }
    // the old merge job waits on a dependency that is replaced below
    for m in &old_merge {
        slurm_command(&["scancel".into(), m.to_string()])?;
        println!("cancelled the earlier merge job {m}");
    }
    let array_id = if todo.is_empty() {
        None
    } else {
        for &k in &todo {
            // no task of shard K is queued, so a lock left in its folder is of one that is gone
            // (killed with its node, say); the next task would be refused by it
            let lock = l.shard(k).join(".lock");
            if lock.exists() {
                std::fs::remove_file(&lock)
                    .with_context(|| format!("cannot remove {}", lock.display()))?;
                println!("removed {} (its task is no longer queued)", lock.display());
            }
        }
        let id = job_id(&slurm_command(&array_cmd)?)?;
        let _ = writeln!(
            jobs_txt,
            "array {id} {}",
            todo.iter()
                .map(|k| k.to_string())
                .collect::<Vec<_>>()
                .join(",")
        );
        println!(
            "array job {id}: tasks {} of {n} ({points} points; shard K into {}/shards/task_K)",
            id_list(&todo),
            l.out.display()
        );
        Some(id)
    };
    let merge_id = job_id(&slurm_command(&merge_cmd(
        array_id.map(|i| i.to_string()).as_deref(),
    ))?)?;
    let _ = writeln!(jobs_txt, "merge {merge_id}");
    {
        use std::io::Write;
        std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(l.jobs())
            .and_then(|mut f| f.write_all(jobs_txt.as_bytes()))
            .with_context(|| format!("cannot write {}", l.jobs().display()))?;
    }
    let waits: Vec<String> = array_id
        .map(|i| format!("job {i}"))
        .into_iter()
        .chain(still.iter().map(|(j, k)| format!("task {j}_{k}")))
        .collect();
    println!(
        "merge job {merge_id}: {} into {}",
        if waits.is_empty() {
            "joins the shards".to_string()
        } else {
            format!(
                "joins the shards, once {} ended successfully,",
                waits.join(" and ")
            )
        },
        l.out.join("index.html").display()
    );
    let mut ids: Vec<String> = array_id.map(|i| i.to_string()).into_iter().collect();
    ids.extend(still.iter().map(|(j, _)| j.to_string()));
    ids.push(merge_id.to_string());
    ids.dedup();
    let ids = ids.join(",");
    println!("watch:   squeue -j {ids}");
    println!(
        "         sacct -j {ids} --format=JobID,JobName,State,ExitCode,Elapsed   (with accounting)"
    );
    println!("logs:    {}/", l.logs().display());
    println!(
        "if a task fails or is cancelled, run this command again: it submits the shards not complete (they resume) and a new merge job"
    );
    Ok(0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn id_lists_fold_ranges() {
        assert_eq!(id_list(&[1, 2, 3, 4]), "1-4");
        assert_eq!(id_list(&[2]), "2");
        assert_eq!(id_list(&[1, 3, 4, 5, 9]), "1,3-5,9");
    }

    #[test]
    fn shell_quoting_and_sbatch_values() {
        assert_eq!(sh(Path::new("/a b/it's")), r"'/a b/it'\''s'");
        assert!(sbatch_safe("--time", "2-00:00:00").is_ok());
        let e = sbatch_safe("--partition", "a b").unwrap_err().to_string();
        assert!(
            e.contains("--partition") && e.contains("without spaces"),
            "{e}"
        );
        assert!(sbatch_safe("--out", "/x/100%").is_err());
        assert_eq!(job_id("4242\n").unwrap(), 4242);
        assert_eq!(job_id("17;cluster2").unwrap(), 17);
        assert!(job_id("Submitted batch job 3").is_err());
        assert_eq!(
            job_name(Path::new("/c/twin case2.study.toml")),
            "freerotor-twin_case2"
        );
    }
}
