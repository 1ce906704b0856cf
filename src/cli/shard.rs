//! `--shard`: which points of a study one process computes. `K/N` given, or `auto` / `auto/N`
//! taken from the environment of an array task: a Slurm job array (`SLURM_ARRAY_TASK_ID` and
//! the array's bounds), a Kubernetes Indexed Job (`JOB_COMPLETION_INDEX`, 0-based; the count is
//! not in the environment, so `auto/N`) or an AWS Batch array job (`AWS_BATCH_JOB_ARRAY_INDEX`,
//! 0-based; `auto/N` or `AWS_BATCH_JOB_ARRAY_SIZE`).
//!
//! The environment is read through a lookup function, so that the parsing is tested on explicit
//! maps of variables.

use anyhow::{bail, Context, Result};

/// A shard: the process computes points `i` with `i % n == k - 1`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Shard {
    /// 1-based position of this shard, `1 <= k <= n`.
    pub k: usize,
    /// Number of shards.
    pub n: usize,
    /// Where `k` and `n` came from, for the log (`None`: given as `K/N`).
    pub source: Option<String>,
}

const SLURM_ID: &str = "SLURM_ARRAY_TASK_ID";
const K8S_INDEX: &str = "JOB_COMPLETION_INDEX";
const AWS_INDEX: &str = "AWS_BATCH_JOB_ARRAY_INDEX";
const AWS_SIZE: &str = "AWS_BATCH_JOB_ARRAY_SIZE";

/// The variables `--shard auto` looks for, for the error when none is set.
const LOOKED_FOR: &str = "SLURM_ARRAY_TASK_ID (Slurm job array, with SLURM_ARRAY_TASK_MIN and \
SLURM_ARRAY_TASK_MAX), JOB_COMPLETION_INDEX (Kubernetes Indexed Job) and AWS_BATCH_JOB_ARRAY_INDEX \
(AWS Batch array job)";

/// Parses `--shard` (`K/N`, `auto` or `auto/N`), reading the environment through `env` for
/// `auto`.
pub fn parse(s: &str, env: &dyn Fn(&str) -> Option<String>) -> Result<Shard> {
    let t = s.trim();
    if t == "auto" {
        return auto(s, None, env);
    }
    let (k, n) = t
        .split_once('/')
        .with_context(|| format!("--shard {s}: expected K/N (e.g. 1/2), auto or auto/N"))?;
    let n: usize = n.trim().parse().with_context(|| {
        format!("--shard {s}: N is not a whole number (allowed: K/N, auto, auto/N)")
    })?;
    if n == 0 {
        bail!("--shard {s}: N must be at least 1");
    }
    if k.trim() == "auto" {
        return auto(s, Some(n), env);
    }
    let k: usize = k.trim().parse().with_context(|| {
        format!("--shard {s}: K is not a whole number (allowed: K/N, auto, auto/N)")
    })?;
    if k == 0 || k > n {
        bail!("--shard {s}: allowed 1 <= K <= N");
    }
    Ok(Shard { k, n, source: None })
}

/// A variable as a whole number, `None` if it is not set; an error naming it if it is not one.
fn number(s: &str, env: &dyn Fn(&str) -> Option<String>, name: &str) -> Result<Option<usize>> {
    match env(name) {
        None => Ok(None),
        Some(v) => v
            .trim()
            .parse()
            .map(Some)
            .map_err(|_| anyhow::anyhow!("--shard {s}: {name}={v:?} is not a whole number")),
    }
}

fn auto(s: &str, n_given: Option<usize>, env: &dyn Fn(&str) -> Option<String>) -> Result<Shard> {
    let found: Vec<&str> = [SLURM_ID, K8S_INDEX, AWS_INDEX]
        .into_iter()
        .filter(|v| env(v).is_some())
        .collect();
    match found.as_slice() {
        [] => {
            let hint = if env("SLURM_JOB_ID").is_some() {
                " (this is a Slurm job, but not an array task: submit it with sbatch --array=1-N)"
            } else {
                ""
            };
            bail!(
                "--shard {s}: not an array task: none of {LOOKED_FOR} is set{hint}; give the shard as --shard K/N"
            )
        }
        [one] if *one == SLURM_ID => slurm(s, n_given, env),
        [one] if *one == K8S_INDEX => indexed(s, n_given, None, env, K8S_INDEX, "Kubernetes Indexed Job", "the Job's spec.completions"),
        [_] => indexed(s, n_given, number(s, env, AWS_SIZE)?, env, AWS_INDEX, "AWS Batch array job", "the array size"),
        many => bail!(
            "--shard {s}: {} are all set, so which array this task belongs to is ambiguous; give the shard as --shard K/N",
            many.join(" and ")
        ),
    }
}

/// A Slurm job array `--array=MIN-MAX[:STEP]`: the task's position in it and its length.
fn slurm(s: &str, n_given: Option<usize>, env: &dyn Fn(&str) -> Option<String>) -> Result<Shard> {
    let need = |name: &str| -> Result<usize> {
        number(s, env, name)?.with_context(|| {
            format!(
                "--shard {s}: {SLURM_ID} is set but {name} is not (Slurm sets both in an array task); give the shard as --shard K/N"
            )
        })
    };
    let id = need(SLURM_ID)?;
    let min = need("SLURM_ARRAY_TASK_MIN")?;
    let max = need("SLURM_ARRAY_TASK_MAX")?;
    let step = number(s, env, "SLURM_ARRAY_TASK_STEP")?.unwrap_or(1);
    let count = number(s, env, "SLURM_ARRAY_TASK_COUNT")?;
    let bounds = format!(
        "SLURM_ARRAY_TASK_ID={id}, SLURM_ARRAY_TASK_MIN={min}, SLURM_ARRAY_TASK_MAX={max}, SLURM_ARRAY_TASK_STEP={step}"
    );
    if step == 0 || min > max || id < min || id > max || (id - min) % step != 0 {
        bail!("--shard {s}: inconsistent Slurm array variables ({bounds}): the task is not in MIN..=MAX by STEP");
    }
    let n = (max - min) / step + 1;
    if let Some(c) = count {
        if c != n {
            bail!(
                "--shard {s}: the Slurm array is not an evenly spaced range ({bounds}, SLURM_ARRAY_TASK_COUNT={c}, not {n}), \
                 so a task's position in it is not known: submit it as --array=A-B or --array=A-B:S, or give --shard K/N"
            );
        }
    }
    if let Some(g) = n_given {
        if g != n {
            bail!("--shard {s}: the Slurm array has {n} tasks ({bounds}), not {g}: submit it with --array=1-{g} or use --shard auto");
        }
    }
    let k = (id - min) / step + 1;
    Ok(Shard {
        k,
        n,
        source: Some(format!("Slurm array task {id} of {min}-{max}:{step}")),
    })
}

/// A 0-based array index (Kubernetes, AWS Batch) and the count, given (`auto/N`) or from the
/// environment (`size`).
fn indexed(
    s: &str,
    n_given: Option<usize>,
    size: Option<usize>,
    env: &dyn Fn(&str) -> Option<String>,
    var: &str,
    what: &str,
    count: &str,
) -> Result<Shard> {
    let i = number(s, env, var)?.unwrap_or_default();
    let n = match (n_given, size) {
        (Some(g), Some(z)) if g != z => {
            bail!("--shard {s}: the {what} has {AWS_SIZE}={z} tasks, not {g}")
        }
        (Some(g), _) => g,
        (None, Some(z)) => z,
        (None, None) => bail!(
            "--shard {s}: a {what} ({var}={i}) does not tell the number of tasks: give it as --shard auto/N, N = {count}"
        ),
    };
    if n == 0 {
        bail!("--shard {s}: the {what} has no tasks ({AWS_SIZE}=0)");
    }
    if i >= n {
        bail!("--shard {s}: {var}={i} is not below the number of tasks {n} (the index is 0-based)");
    }
    Ok(Shard {
        k: i + 1,
        n,
        source: Some(format!("{what}, {var}={i}")),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn with<'a>(vars: &'a [(&'a str, &'a str)]) -> impl Fn(&str) -> Option<String> + 'a {
        move |k: &str| {
            vars.iter()
                .find(|(n, _)| *n == k)
                .map(|(_, v)| v.to_string())
        }
    }

    fn kn(s: &str, vars: &[(&str, &str)]) -> (usize, usize) {
        let r = parse(s, &with(vars)).unwrap();
        (r.k, r.n)
    }

    fn err(s: &str, vars: &[(&str, &str)]) -> String {
        format!("{:#}", parse(s, &with(vars)).unwrap_err())
    }

    #[test]
    fn given_k_n_and_its_errors() {
        assert_eq!(kn("2/3", &[]), (2, 3));
        assert_eq!(kn(" 1 / 1 ", &[]), (1, 1));
        assert!(err("3/2", &[]).contains("1 <= K <= N"));
        assert!(err("0/2", &[]).contains("1 <= K <= N"));
        assert!(err("1/0", &[]).contains("at least 1"));
        assert!(err("x/2", &[]).contains("K is not a whole number"));
        assert!(err("2", &[]).contains("expected K/N"));
        assert!(err("autox", &[]).contains("auto or auto/N"));
        // K/N ignores the environment
        assert_eq!(kn("1/2", &[(SLURM_ID, "7")]), (1, 2));
    }

    #[test]
    fn slurm_array_position_and_length() {
        let arr = [
            ("SLURM_ARRAY_TASK_ID", "3"),
            ("SLURM_ARRAY_TASK_MIN", "1"),
            ("SLURM_ARRAY_TASK_MAX", "4"),
            ("SLURM_ARRAY_TASK_COUNT", "4"),
            ("SLURM_JOB_ID", "103"),
        ];
        assert_eq!(kn("auto", &arr), (3, 4));
        assert_eq!(kn("auto/4", &arr), (3, 4));
        let e = err("auto/5", &arr);
        assert!(e.contains("has 4 tasks") && e.contains("not 5"), "{e}");
        // an array from 0, and one with a step: 10,13,16,19
        let zero = [
            ("SLURM_ARRAY_TASK_ID", "0"),
            ("SLURM_ARRAY_TASK_MIN", "0"),
            ("SLURM_ARRAY_TASK_MAX", "7"),
        ];
        assert_eq!(kn("auto", &zero), (1, 8));
        let step = [
            ("SLURM_ARRAY_TASK_ID", "16"),
            ("SLURM_ARRAY_TASK_MIN", "10"),
            ("SLURM_ARRAY_TASK_MAX", "19"),
            ("SLURM_ARRAY_TASK_STEP", "3"),
            ("SLURM_ARRAY_TASK_COUNT", "4"),
        ];
        assert_eq!(kn("auto", &step), (3, 4));
        let r = parse("auto", &with(&step)).unwrap();
        assert!(r.source.unwrap().contains("Slurm array task 16"));
    }

    #[test]
    fn slurm_variables_missing_invalid_or_inconsistent() {
        let e = err("auto", &[("SLURM_ARRAY_TASK_ID", "2")]);
        assert!(
            e.contains("SLURM_ARRAY_TASK_MIN") && e.contains("is not"),
            "{e}"
        );
        let e = err(
            "auto",
            &[
                ("SLURM_ARRAY_TASK_ID", "two"),
                ("SLURM_ARRAY_TASK_MIN", "1"),
                ("SLURM_ARRAY_TASK_MAX", "4"),
            ],
        );
        assert!(
            e.contains("SLURM_ARRAY_TASK_ID=\"two\" is not a whole number"),
            "{e}"
        );
        let e = err(
            "auto",
            &[
                ("SLURM_ARRAY_TASK_ID", "9"),
                ("SLURM_ARRAY_TASK_MIN", "1"),
                ("SLURM_ARRAY_TASK_MAX", "4"),
            ],
        );
        assert!(e.contains("inconsistent"), "{e}");
        let e = err(
            "auto",
            &[
                ("SLURM_ARRAY_TASK_ID", "2"),
                ("SLURM_ARRAY_TASK_MIN", "1"),
                ("SLURM_ARRAY_TASK_MAX", "7"),
                ("SLURM_ARRAY_TASK_STEP", "3"),
            ],
        );
        assert!(e.contains("inconsistent"), "{e}");
        // --array=1,3,8: three tasks, not an evenly spaced range
        let e = err(
            "auto",
            &[
                ("SLURM_ARRAY_TASK_ID", "3"),
                ("SLURM_ARRAY_TASK_MIN", "1"),
                ("SLURM_ARRAY_TASK_MAX", "8"),
                ("SLURM_ARRAY_TASK_COUNT", "3"),
            ],
        );
        assert!(e.contains("not an evenly spaced range"), "{e}");
    }

    #[test]
    fn kubernetes_indexed_job_needs_the_count() {
        assert_eq!(kn("auto/5", &[(K8S_INDEX, "0")]), (1, 5));
        assert_eq!(kn("auto/5", &[(K8S_INDEX, "4")]), (5, 5));
        let e = err("auto", &[(K8S_INDEX, "2")]);
        assert!(
            e.contains("--shard auto/N") && e.contains("completions"),
            "{e}"
        );
        let e = err("auto/5", &[(K8S_INDEX, "5")]);
        assert!(e.contains("0-based"), "{e}");
        let e = err("auto/5", &[(K8S_INDEX, "-1")]);
        assert!(e.contains("not a whole number"), "{e}");
    }

    #[test]
    fn aws_batch_array_index_with_size_or_count() {
        assert_eq!(kn("auto/3", &[(AWS_INDEX, "2")]), (3, 3));
        assert_eq!(kn("auto", &[(AWS_INDEX, "0"), (AWS_SIZE, "10")]), (1, 10));
        assert_eq!(
            kn("auto/10", &[(AWS_INDEX, "9"), (AWS_SIZE, "10")]),
            (10, 10)
        );
        let e = err("auto/4", &[(AWS_INDEX, "0"), (AWS_SIZE, "10")]);
        assert!(
            e.contains("AWS_BATCH_JOB_ARRAY_SIZE=10") && e.contains("not 4"),
            "{e}"
        );
        let e = err("auto", &[(AWS_INDEX, "1")]);
        assert!(e.contains("--shard auto/N"), "{e}");
    }

    #[test]
    fn no_array_or_two_arrays_is_an_error_naming_the_variables() {
        let e = err("auto", &[]);
        for v in [
            SLURM_ID,
            "SLURM_ARRAY_TASK_MIN",
            K8S_INDEX,
            AWS_INDEX,
            "--shard K/N",
        ] {
            assert!(e.contains(v), "{v}: {e}");
        }
        let e = err("auto", &[("SLURM_JOB_ID", "12")]);
        assert!(
            e.contains("not an array task") && e.contains("--array"),
            "{e}"
        );
        let e = err("auto/2", &[(K8S_INDEX, "0"), (AWS_INDEX, "1")]);
        assert!(e.contains("ambiguous"), "{e}");
    }
}
