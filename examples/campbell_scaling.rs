//! Cost of a Campbell diagram against the size of the system: times
//! `freerotor::analysis::campbell::campbell` (MAC tracking of every mode, instability thresholds
//! and first-order critical speeds located) on the free chain
//! `freerotor::reference::chain::free_chain(n)` (6 n degrees of freedom) over a uniform speed
//! grid, and prints one JSON line per chain size: `bodies`, `dof`, `speeds`, `range` (rad/s),
//! `threads`, `modes`, `cpu_s` (process CPU time, user + system, of the diagram alone, by
//! `getrusage`), `wall_s`, `peak_rss_mib` (the process's `VmHWM`), `branches`,
//! `modes_per_speed` (the most branches present at one grid speed), `thresholds`, `critical`.
//! Building the chain is not timed.
//!
//! ```text
//! cargo build --release --example campbell_scaling
//! target/release/examples/campbell_scaling [--bodies 10,25,50] [--speeds 200] [--from 0]
//!     [--to 99.5] [--threads T] [--modes all|lowest:K|nearest:F:K]
//! ```
//!
//! The grid is `--speeds` points from `--from` to `--to` inclusive (default 200 speeds,
//! 0–99.5 rad/s, the grid of `cargo bench --bench study`); `--speeds 1` solves the one speed
//! `--from` as `freerotor modes` does (`ModeSolver::at_speed`, the solver built from the
//! system and timed with it, on `T` threads as `ModeSolver::for_system_on`; no diagram, so
//! `thresholds` and `critical` are 0). Without `--threads` the diagram (or the one speed) is
//! solved on all available cores, with it on at most `T` threads (`campbell_with`). With several sizes in `--bodies` the program runs itself once per size
//! as a child process, so that each line's peak memory is that size's alone (`VmHWM` only grows
//! within a process). `--modes` selects the modes the diagram follows: every mode (`all`, dense solves
//! continued along the sweep), or the modes of interest by shift-invert Krylov iteration at
//! each speed: the `K` of lowest natural frequency (`lowest:K`) or those nearest a whirl
//! frequency (`nearest:F:K`).

/// The allocator of the `freerotor` binary, so that the figures are those of `freerotor modes`.
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

use freerotor::analysis::campbell::{campbell_with, Campbell, CampbellOptions};
use freerotor::reference::chain::free_chain;
use std::process::{Command, ExitCode};
use std::time::Instant;

/// Which modes the diagram follows (`--modes all`, `lowest:K`, `nearest:F:K`).
use freerotor::analysis::linear::{LateralPath, ModeSolver};

type Selection = freerotor::analysis::linear::ModeSelection;

/// The command line.
#[derive(Debug)]
struct Args {
    bodies: Vec<usize>,
    speeds: usize,
    from: f64,
    to: f64,
    threads: Option<usize>,
    modes: Selection,
}

const USAGE: &str = "usage: campbell_scaling [--bodies 10,25,50] [--speeds 200] [--from 0] \
                     [--to 99.5] [--threads T] [--modes all|lowest:K|nearest:F:K]";

fn parse_args(args: &[String]) -> Result<Args, String> {
    let mut a = Args {
        bodies: vec![10, 25, 50],
        speeds: 200,
        from: 0.0,
        to: 99.5,
        threads: None,
        modes: Selection::All,
    };
    let mut it = args.iter();
    while let Some(flag) = it.next() {
        let value = it
            .next()
            .ok_or_else(|| format!("{flag} needs a value\n{USAGE}"))?;
        let bad = |e: &dyn std::fmt::Display| format!("{flag} {value}: {e}");
        match flag.as_str() {
            "--bodies" => {
                a.bodies = value
                    .split(',')
                    .map(|s| s.trim().parse::<usize>().map_err(|e| bad(&e)))
                    .collect::<Result<_, _>>()?
            }
            "--speeds" => a.speeds = value.parse().map_err(|e| bad(&e))?,
            "--from" => a.from = value.parse().map_err(|e| bad(&e))?,
            "--to" => a.to = value.parse().map_err(|e| bad(&e))?,
            "--threads" => a.threads = Some(value.parse().map_err(|e| bad(&e))?),
            "--modes" => a.modes = value.parse()?,
            _ => return Err(format!("unknown option {flag}\n{USAGE}")),
        }
    }
    if a.bodies.is_empty() {
        return Err(format!("--bodies: no size given\n{USAGE}"));
    }
    if let Some(&n) = a.bodies.iter().find(|&&n| n < 2) {
        return Err(format!("--bodies {n}: a chain needs at least two bodies"));
    }
    if a.speeds == 0 {
        return Err("--speeds: at least one speed".to_string());
    }
    if !(a.from.is_finite() && a.to.is_finite() && a.to > a.from) {
        return Err(format!(
            "--from {} --to {}: need finite speeds with to > from",
            a.from, a.to
        ));
    }
    if a.threads == Some(0) {
        return Err("--threads 0: at least one thread".to_string());
    }
    Ok(a)
}

/// Process CPU time so far, user + system, s.
fn cpu_time_s() -> f64 {
    // SAFETY: getrusage only writes the struct it is given.
    let mut ru: libc::rusage = unsafe { std::mem::zeroed() };
    // SAFETY: a valid pointer to a rusage of our own.
    let rc = unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut ru) };
    if rc != 0 {
        return f64::NAN;
    }
    let tv = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    tv(ru.ru_utime) + tv(ru.ru_stime)
}

/// Peak resident set size of this process (`VmHWM`), MiB.
fn peak_rss_mib() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmHWM:"))
                .and_then(|l| l.split_whitespace().nth(1))
                .and_then(|kb| kb.parse::<f64>().ok())
        })
        .map_or(f64::NAN, |kb| kb / 1024.0)
}

/// The diagram of the selected modes.
fn diagram(
    sys: &freerotor::model::system::System,
    speeds: &[f64],
    threads: Option<usize>,
    modes: Selection,
) -> Result<Campbell, String> {
    let mut opts = CampbellOptions {
        modes,
        ..CampbellOptions::default()
    };
    if let Some(t) = threads {
        opts.threads = t;
    }
    campbell_with(sys, speeds, &[1.0], &opts).map_err(|e| e.to_string())
}

/// Times one chain size in this process and prints its JSON line.
fn run_one(a: &Args, bodies: usize) -> Result<(), String> {
    let sys = free_chain(bodies);
    let step = (a.to - a.from) / (a.speeds.max(2) - 1) as f64;
    let speeds: Vec<f64> = (0..a.speeds)
        .map(|i| {
            if i + 1 == a.speeds && a.speeds > 1 {
                a.to
            } else {
                a.from + i as f64 * step
            }
        })
        .collect();
    let threads = a.threads.unwrap_or_else(|| {
        std::thread::available_parallelism()
            .map(|x| x.get())
            .unwrap_or(1)
    });
    let (cpu0, wall0) = (cpu_time_s(), Instant::now());
    // branches, thresholds, critical speeds, and the modes at each speed
    let (counts, per_speed) = if speeds.len() == 1 {
        let ms = ModeSolver::for_system_on(&sys, LateralPath::Auto, threads)
            .and_then(|s| s.with_selection(a.modes).at_speed(speeds[0]))
            .map_err(|e| e.to_string())?;
        ((ms.modes.len(), 0, 0), vec![ms.modes.len()])
    } else {
        let cb = diagram(&sys, &speeds, a.threads, a.modes)?;
        let mut per_speed = vec![0usize; speeds.len()];
        for b in &cb.branches {
            for &i in &b.speed_index {
                per_speed[i] += 1;
            }
        }
        (
            (cb.branches.len(), cb.thresholds.len(), cb.critical.len()),
            per_speed,
        )
    };
    let (cpu_s, wall_s) = (cpu_time_s() - cpu0, wall0.elapsed().as_secs_f64());
    // written by hand to keep the fields in this order (serde_json sorts its map's keys)
    let num = |x: f64| serde_json::Value::from(x).to_string();
    let line = format!(
        "{{\"bodies\":{bodies},\"dof\":{},\"speeds\":{},\"range\":[{},{}],\
         \"threads\":{},\"modes\":\"{}\",\"cpu_s\":{},\"wall_s\":{},\"peak_rss_mib\":{},\
         \"branches\":{},\"modes_per_speed\":{},\"thresholds\":{},\"critical\":{}}}",
        6 * bodies,
        a.speeds,
        num(a.from),
        num(a.to),
        if a.speeds == 1 {
            threads
        } else {
            threads.min(a.speeds)
        },
        a.modes,
        num(cpu_s),
        num(wall_s),
        num(peak_rss_mib()),
        counts.0,
        per_speed.iter().copied().max().unwrap_or(0),
        counts.1,
        counts.2,
    );
    println!("{line}");
    Ok(())
}

/// Runs this program once per size as a child process, each with `--bodies` of its own.
fn run_children(a: &Args, args: &[String]) -> Result<(), String> {
    let exe = std::env::current_exe().map_err(|e| format!("own executable: {e}"))?;
    // the arguments less --bodies and its value
    let mut rest = Vec::new();
    let mut it = args.iter();
    while let Some(x) = it.next() {
        if x == "--bodies" {
            it.next();
        } else {
            rest.push(x.clone());
        }
    }
    for &n in &a.bodies {
        let status = Command::new(&exe)
            .arg("--bodies")
            .arg(n.to_string())
            .args(&rest)
            .status()
            .map_err(|e| format!("running {}: {e}", exe.display()))?;
        if !status.success() {
            return Err(format!("--bodies {n}: child process failed ({status})"));
        }
    }
    Ok(())
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.iter().any(|x| x == "-h" || x == "--help") {
        println!("{USAGE}");
        return ExitCode::SUCCESS;
    }
    let result = parse_args(&args).and_then(|a| {
        if a.bodies.len() == 1 {
            run_one(&a, a.bodies[0])
        } else {
            run_children(&a, &args)
        }
    });
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("campbell_scaling: {e}");
            ExitCode::FAILURE
        }
    }
}
